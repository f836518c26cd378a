//! `meshworm-sim`: the emulated Meshworm board on the command line.
//!
//! * `meshworm-sim serve --sim paper [--camera track.csv]` — serve the board on a
//!   pseudo-terminal (prints `pty: /dev/pts/N`), paced to the wall clock × `--speed`; with
//!   `--camera` the emulated camera's marker track is written while serving.
//! * `meshworm-sim scenes` — list the built-in scenes and their active models.
//! * `meshworm-sim run --sim paper --seconds 10 [--gait short]` — run in virtual time and
//!   print a ground-truth summary.
//!
//! The scene and seed flags are those of `meshworm-bench`: `--sim SCENE|FILE` (default
//! `paper`; `--scene` is accepted as an alias) and `--seed N` (default 1).
//! * `meshworm-sim rtf` — measure the real-time factor (simulated s per wall s).

use std::io::Write;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use meshworm_sim::camera::CameraSpec;
use meshworm_sim::host::{GaitKind, measure_rtf, run_gait};
use meshworm_sim::scene::Scene;
use meshworm_sim::serve::{PtyServer, ServeOptions, load_scene};

/// The default noise seed: the same as `meshworm-bench --seed`'s.
const DEFAULT_SEED: u64 = 1;

/// The emulated Meshworm board: firmware core + emulated peripherals + physics.
#[derive(Debug, Parser)]
#[command(name = "meshworm-sim", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Serve the board on a pseudo-terminal; prints `pty: /dev/pts/N`.
    Serve {
        /// Built-in scene name or scene TOML file (as `meshworm-bench --sim`).
        #[arg(
            long = "sim",
            visible_alias = "scene",
            value_name = "SCENE|FILE",
            default_value = "paper"
        )]
        scene: String,
        /// Noise seed (as `meshworm-bench --seed`).
        #[arg(long, value_name = "N", default_value_t = DEFAULT_SEED)]
        seed: u64,
        /// Virtual seconds per wall second (1 = real time).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// UART baud rate (overrides the scene's; 10 bits per byte).
        #[arg(long)]
        baud: Option<u32>,
        /// Stop after this many virtual seconds.
        #[arg(long)]
        seconds: Option<f64>,
        /// Also stop when standard input reaches end of file (for a parent process that owns
        /// the server's stdin).
        #[arg(long)]
        exit_on_stdin_eof: bool,
        /// Film the body with the emulated camera and write its marker track (CSV, board
        /// clock) to FILE while serving (format: docs/recording.md).
        #[arg(long, value_name = "FILE")]
        camera: Option<std::path::PathBuf>,
        /// Camera frame rate.
        #[arg(long, value_name = "FPS", default_value_t = 15.0)]
        camera_fps: f64,
        /// Camera pixel size on the body's plane, in mm.
        #[arg(long, value_name = "MM", default_value_t = 0.125)]
        camera_pixel_mm: f64,
        /// Camera noise per marker coordinate, in pixels.
        #[arg(long, value_name = "PX", default_value_t = 0.5)]
        camera_noise_px: f64,
    },
    /// List the built-in scenes with their active models.
    Scenes,
    /// Run a scene in virtual time (as fast as possible) and print a ground-truth summary.
    Run {
        /// Built-in scene name or scene TOML file (as `meshworm-bench --sim`).
        #[arg(
            long = "sim",
            visible_alias = "scene",
            value_name = "SCENE|FILE",
            default_value = "paper"
        )]
        scene: String,
        /// Virtual seconds to run.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Noise seed (as `meshworm-bench --seed`).
        #[arg(long, value_name = "N", default_value_t = DEFAULT_SEED)]
        seed: u64,
        /// Gait to run through the firmware (sent as a protocol frame).
        #[arg(long, value_enum, default_value_t = GaitArg::Short)]
        gait: GaitArg,
    },
    /// Measure the real-time factor (simulated s per wall s) running a gait, link included.
    Rtf {
        /// Scenes to measure.
        #[arg(long, value_delimiter = ',', default_value = "paper,worm-100,stiff")]
        scenes: Vec<String>,
        /// Virtual seconds per scene.
        #[arg(long, default_value_t = 25.0)]
        seconds: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum GaitArg {
    /// No gait: the board idles.
    None,
    /// Short wave: N_w = 1, l_w = 1.
    Short,
    /// Long wave: N_w = 1, l_w = 2.
    Long,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        // the damage lines are already printed
        Err(Failure::Damaged) => ExitCode::from(3),
        Err(Failure::Message(e)) => {
            eprintln!("meshworm-sim: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Why a command failed.
enum Failure {
    /// One line for stderr.
    Message(String),
    /// An emulated coil or its mesh passed its limit (exit code 3, as `meshworm-bench`).
    Damaged,
}

impl From<String> for Failure {
    fn from(message: String) -> Failure {
        Failure::Message(message)
    }
}

fn seconds(s: f64) -> Result<Duration, String> {
    Duration::try_from_secs_f64(s).map_err(|_| format!("seconds must be ≥ 0 and finite, got {s}"))
}

fn run(command: Command) -> Result<(), Failure> {
    match command {
        Command::Serve {
            scene,
            seed,
            speed,
            baud,
            seconds: secs,
            exit_on_stdin_eof,
            camera,
            camera_fps,
            camera_pixel_mm,
            camera_noise_px,
        } => {
            let scene = load_scene(&scene).map_err(|e| e.to_string())?;
            let duration = secs.map(seconds).transpose()?;
            let options = ServeOptions {
                seed,
                speed,
                baud,
                duration,
            };
            let mut server = PtyServer::open(&scene, &options).map_err(|e| e.to_string())?;
            if let Some(path) = camera {
                let spec = CameraSpec {
                    fps: camera_fps,
                    pixel_m: camera_pixel_mm / 1000.0,
                    noise_px: camera_noise_px,
                };
                let file = std::fs::File::create(&path)
                    .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
                let source = format!(
                    "meshworm-sim emulated camera, scene {}, seed {seed}",
                    scene.name
                );
                server
                    .attach_camera_track(spec, std::io::BufWriter::new(file), source)
                    .map_err(|e| e.to_string())?;
            }
            let stop = Arc::new(AtomicBool::new(false));
            {
                let stop = Arc::clone(&stop);
                ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
                    .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))?;
            }
            if exit_on_stdin_eof {
                let stop = Arc::clone(&stop);
                std::thread::spawn(move || {
                    let mut sink = Vec::new();
                    let _ = std::io::Read::read_to_end(&mut std::io::stdin(), &mut sink);
                    stop.store(true, Ordering::Relaxed);
                });
            }
            let mut out = std::io::stdout().lock();
            writeln!(out, "pty: {}", server.path()).map_err(|e| e.to_string())?;
            out.flush().map_err(|e| e.to_string())?;
            drop(out);
            let summary = server.run(&stop).map_err(|e| e.to_string())?;
            eprintln!(
                "meshworm-sim: served {:.3} s of virtual time ({} bytes in, {} out, {} dropped; \
                 max lag behind the pace {:.3} s)",
                summary.virtual_time.as_secs_f64(),
                summary.bytes_in,
                summary.bytes_out,
                summary.bytes_dropped,
                summary.max_lag.as_secs_f64()
            );
            // damage is never silent
            for d in &summary.damage {
                eprintln!("meshworm-sim: error: damage: {d}");
            }
            if !summary.damage.is_empty() {
                return Err(Failure::Damaged);
            }
            Ok(())
        }
        Command::Scenes => {
            for name in Scene::builtin_names() {
                let scene = Scene::builtin(name).map_err(|e| e.to_string())?;
                println!(
                    "{name:<16} channels {:>3}  models: {}  — {}",
                    scene.board.channels,
                    scene.active_models().join(","),
                    scene.description
                );
            }
            Ok(())
        }
        Command::Run {
            scene,
            seconds: secs,
            seed,
            gait,
        } => {
            let scene = load_scene(&scene).map_err(|e| e.to_string())?;
            let kind = match gait {
                GaitArg::None => None,
                GaitArg::Short => Some(GaitKind::Short),
                GaitArg::Long => Some(GaitKind::Long),
            };
            let report = run_gait(&scene, seed, kind, seconds(secs)?).map_err(|e| e.to_string())?;
            print!("{report}");
            Ok(())
        }
        Command::Rtf {
            scenes,
            seconds: secs,
        } => {
            let duration = seconds(secs)?;
            for name in scenes {
                let scene = load_scene(&name).map_err(|e| e.to_string())?;
                let rtf = measure_rtf(&scene, DEFAULT_SEED, duration).map_err(|e| e.to_string())?;
                println!(
                    "rtf {name:<12} {:>12.0} x  ({:.1} s simulated in {:.3} s wall, one core, firmware + link)",
                    rtf.factor(),
                    rtf.simulated.as_secs_f64(),
                    rtf.wall.as_secs_f64()
                );
            }
            Ok(())
        }
    }
}
