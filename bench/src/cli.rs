//! The command line: global target/output options and one subcommand per experiment.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::args;

/// `paper --cycles`: 2 to 65,535.
fn paper_cycles(s: &str) -> Result<u16, String> {
    let v = args::count_u16(s)?;
    if v < 2 {
        return Err("must be a whole number from 2 to 65535 (the first cycle is start-up)".into());
    }
    Ok(v)
}

/// HIL experiments against the Meshworm board or its emulator, and the paper's results.
///
/// Without `--port`, every command runs on the built-in emulator (the `paper` scene unless the
/// command needs another, e.g. `sweep` uses `segment-bench`). Global options go before or
/// after the subcommand: `--sim paper gait` = `gait --sim paper` = `gait --sim=paper`.
///
/// Units: times in ms (`--*-ms`) or s (`--*-s`), currents in mA, drive levels as a duty
/// fraction in (0, 1]. Exit codes: 0 done, 1 the run failed, 2 bad arguments, 130 Ctrl-C.
#[derive(Debug, Parser)]
#[command(name = "meshworm-bench", version, about, long_about = None)]
pub struct Cli {
    /// Global options (target, seed, output).
    #[command(flatten)]
    pub global: GlobalArgs,
    /// The experiment to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Options every subcommand takes (one struct, flattened into [`Cli`]; a new global option is
/// one more field here, marked `global = true`).
#[derive(Debug, Args, Clone)]
#[command(next_help_heading = "Global options (before or after the subcommand)")]
pub struct GlobalArgs {
    /// Serial port of a real board (e.g. /dev/ttyUSB0, or the pty of `serve`).
    #[arg(long, value_name = "PATH", global = true, conflicts_with = "sim")]
    pub port: Option<PathBuf>,
    /// Baud rate for --port (default 115200); with `serve`, overrides the scene's UART pacing.
    #[arg(long, value_name = "N", global = true, value_parser = args::baud)]
    pub baud: Option<u32>,
    /// Run on the in-process emulator with this scene: a built-in name (`meshworm-bench scenes`
    /// lists them) or a scene TOML file. Without --port and --sim: the command's default scene
    /// (`paper`; `sweep` and `calibrate`: `segment-bench`).
    #[arg(long, value_name = "SCENE|FILE", global = true, value_parser = args::scene)]
    pub sim: Option<String>,
    /// Seed of the emulator's noise and fault injection (the hall sensors' noise; the
    /// ground-truth figures do not depend on it). Recorded in run.json.
    #[arg(long, value_name = "N", global = true, default_value_t = 1, value_parser = args::seed)]
    pub seed: u64,
    /// Print one machine-readable JSON result on stdout instead of tables.
    #[arg(long, global = true)]
    pub json: bool,
    /// Directory for CSV files and plots (default: ./out/SUBCOMMAND).
    #[arg(long, value_name = "DIR", global = true)]
    pub out: Option<PathBuf>,
    /// No progress bars or chatter; results only.
    #[arg(long, short, global = true)]
    pub quiet: bool,
    /// Record every session of the command (frames, decoded messages, why each request was
    /// sent, the target's identity, ground truth and camera on the emulator) into an MCAP
    /// file (docs/recording.md).
    #[arg(long, value_name = "FILE", global = true)]
    pub record: Option<PathBuf>,
    /// Tests only: build emulated boards without their thermal protection, to check the
    /// damage report and the non-zero exit.
    #[arg(long, global = true, hide = true)]
    pub test_unprotected_board: bool,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// List serial ports.
    Ports,
    /// Handshake, board info and limits.
    Info,
    /// List the built-in scenes (`--sim NAME`) with their channels and active models.
    Scenes,
    /// One pulse on a channel and the hall deflection response over time.
    Pulse(PulseArgs),
    /// Run a gait (short-wave, long-wave or custom) and summarise it.
    Gait(GaitArgs),
    /// Fig. 12: drive levels × pulse widths on one segment → deflection against time, energy.
    Sweep(SweepArgs),
    /// Fig. 19: steepest descent on f_obj = (1 − t/t_max)·δ for the optimum pulse time τ.
    Calibrate(CalibrateArgs),
    /// Eq. 6's theoretical speed against the measured speed of a gait over N cycles.
    Speed(SpeedArgs),
    /// Every experiment on the paper scene, as one side-by-side table with the paper's values.
    Paper(PaperArgs),
    /// Numerical error against run time of the emulator's integrators (work-precision).
    Accuracy(AccuracyArgs),
    /// Serve the emulator on a pseudo-terminal (prints `pty: /dev/pts/N`).
    Serve(ServeArgs),
    /// Measured budgets: protocol, link, emulator speed, numerics, memory (see BENCHMARKS.md).
    Perf(crate::commands::perf::PerfArgs),
    /// Re-issue a recording's requests to the emulator and compare (or --summary).
    Replay(crate::commands::replay::ReplayArgs),
    /// Fit scene parameters (dotted keys) to recordings by Levenberg–Marquardt.
    Fit(crate::commands::fit::FitArgs),
    /// Merge the shard result files of a sharded fit into its result.
    Merge(crate::commands::fit::MergeArgs),
    /// Import a camera's marker track (CSV) into a recording, aligned in time.
    ImportTrack(crate::commands::import_track::ImportTrackArgs),
}

/// How hard a pulse drives its coil: one of the two is required (no silent full drive).
#[derive(Debug, Args, Clone, Copy)]
#[group(required = true, multiple = false)]
pub struct DriveArgs {
    /// Drive level as a PWM duty fraction in (0, 1] (1 = full drive).
    #[arg(long, value_name = "D", value_parser = args::duty)]
    pub duty: Option<f64>,
    /// Drive level as a coil current in mA (converted to a duty with the full-duty current:
    /// --full-scale-ma, the scene's, or the one the board is provisioned for).
    #[arg(long, value_name = "I", value_parser = args::positive)]
    pub current_ma: Option<f64>,
}

/// `pulse` options.
#[derive(Debug, Args, Clone)]
pub struct PulseArgs {
    /// MOSFET channel (its hall sensor is the ADC channel of the same number).
    #[arg(long, default_value_t = 0, value_parser = args::channel)]
    pub channel: u8,
    /// Pulse on-time in milliseconds.
    #[arg(long = "ms", value_name = "T", default_value_t = 200, value_parser = args::ms_u16)]
    pub ms: u16,
    /// Drive level (required: --duty or --current-ma).
    #[command(flatten)]
    pub drive: DriveArgs,
    /// Coil current at full duty in mA, for --current-ma (default: the scene's, or the
    /// board's provisioned drive current).
    #[arg(long, value_name = "I", value_parser = args::positive)]
    pub full_scale_ma: Option<f64>,
    /// How long to record the response after the pulse starts, in ms (default: pulse + 3000;
    /// at most what memory holds, see `meshworm-bench --help`).
    #[arg(long, value_name = "MS", value_parser = args::ms_u32)]
    pub record_ms: Option<u32>,
    /// Sampling period of the hall reading, in ms.
    #[arg(long, value_name = "MS", default_value_t = 10, value_parser = args::ms_u16)]
    pub sample_ms: u16,
}

/// Gait modes of the paper (Fig. 13) or a custom wave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GaitMode {
    /// N_w = 1, l_w = 1.
    Short,
    /// N_w = 1, l_w = 2.
    Long,
    /// --waves and --wave-length as given.
    Custom,
}

/// Gait parameters shared by `gait` and `speed`.
#[derive(Debug, Args, Clone)]
pub struct GaitParams {
    /// Gait mode.
    #[arg(long, value_enum, default_value_t = GaitMode::Short)]
    pub mode: GaitMode,
    /// Number of waves N_w (custom mode).
    #[arg(long, value_name = "N", value_parser = args::count_u8)]
    pub waves: Option<u8>,
    /// Segments contracted per wave l_w (custom mode).
    #[arg(long, value_name = "L", value_parser = args::count_u8)]
    pub wave_length: Option<u8>,
    /// Period of one wave cycle in ms (1/f).
    #[arg(long, value_name = "P", default_value_t = 2500, value_parser = args::ms_u16)]
    pub period_ms: u16,
    /// Pulse width per contraction in ms.
    #[arg(long, value_name = "W", default_value_t = 200, value_parser = args::ms_u16)]
    pub pulse_ms: u16,
    /// Drive level of each pulse as a duty fraction in (0, 1] (the paper: 1 = 400 mA).
    #[arg(long, value_name = "D", default_value_t = 1.0, value_parser = args::duty)]
    pub duty: f64,
    /// Number of cycles to run.
    #[arg(long, value_name = "K", default_value_t = 8, value_parser = args::count_u16)]
    pub cycles: u16,
    /// Cycles at the start left out of the δ and speed figures (start-up transient).
    #[arg(long, value_name = "K", default_value_t = 2, value_parser = args::count0_u16)]
    pub settle_cycles: u16,
    /// Telemetry period in ms.
    #[arg(long, value_name = "MS", default_value_t = 20, value_parser = args::ms_u16)]
    pub telemetry_ms: u16,
    /// Run the wave backwards (from the last segment towards segment 0).
    #[arg(long)]
    pub backward: bool,
    /// Segments (channels 0..N) the gait runs over (default: the scene's segments on the
    /// emulator, 5 on a board, as on the paper's worm).
    #[arg(long, value_name = "N", value_parser = args::count_u8)]
    pub segments: Option<u8>,
}

/// `gait` options.
#[derive(Debug, Args, Clone)]
pub struct GaitArgs {
    /// The gait.
    #[command(flatten)]
    pub gait: GaitParams,
}

/// `speed` options.
#[derive(Debug, Args, Clone)]
pub struct SpeedArgs {
    /// The gait.
    #[command(flatten)]
    pub gait: GaitParams,
}

/// `sweep` options.
#[derive(Debug, Args, Clone)]
pub struct SweepArgs {
    /// Drive levels in mA (comma separated).
    #[arg(long, value_name = "MA,..", value_delimiter = ',', default_values_t = [200.0, 400.0], value_parser = args::positive)]
    pub currents_ma: Vec<f64>,
    /// Pulse widths in ms (comma separated; default: those of 100, 200, 300, 500, 1000, 1500
    /// and 2000 ms that the board's max on-time and heat budget allow at each drive level).
    #[arg(long, value_name = "MS,..", value_delimiter = ',', value_parser = args::ms_u16)]
    pub pulses_ms: Vec<u16>,
    /// Channel of the segment.
    #[arg(long, default_value_t = 0, value_parser = args::channel)]
    pub channel: u8,
    /// Fraction of the smallest level's peak contraction that counts as "reached".
    #[arg(long, value_name = "F", default_value_t = 0.9, value_parser = args::fraction)]
    pub target_fraction: f64,
    /// How long to record each run in ms.
    #[arg(long, value_name = "MS", default_value_t = 4000, value_parser = args::ms_u32)]
    pub record_ms: u32,
    /// Coil current at full duty in mA (default: the scene's, or the board's provisioned
    /// drive current).
    #[arg(long, value_name = "I", value_parser = args::positive)]
    pub full_scale_ma: Option<f64>,
}

/// `calibrate` options.
#[derive(Debug, Args, Clone)]
pub struct CalibrateArgs {
    /// Channel of the segment.
    #[arg(long, default_value_t = 0, value_parser = args::channel)]
    pub channel: u8,
    /// Starting pulse time τ in ms (default: the driver's paper setting).
    #[arg(long, value_name = "MS", value_parser = args::positive)]
    pub start_ms: Option<f64>,
    /// Most iterations.
    #[arg(long, value_name = "N", default_value_t = 20, value_parser = args::iterations)]
    pub iterations: u32,
    /// Drive level as a duty fraction in (0, 1] (default: the scene's calibration drive).
    #[arg(long, value_name = "D", value_parser = args::duty)]
    pub duty: Option<f64>,
    /// t_max of f_obj = (1 − t/t_max)·δ, in ms (default: the scene's, else 2000).
    #[arg(long, value_name = "MS", value_parser = args::positive)]
    pub t_max_ms: Option<f64>,
}

/// `paper` options.
#[derive(Debug, Args, Clone)]
pub struct PaperArgs {
    /// Gait cycles per mode (at least 2: the first is the start-up transient).
    #[arg(long, value_name = "K", default_value_t = 8, value_parser = paper_cycles)]
    pub cycles: u16,
    /// Calibration iterations.
    #[arg(long, value_name = "N", default_value_t = 20, value_parser = args::iterations)]
    pub iterations: u32,
    /// The coil current at full duty in mA, for Fig. 12's drive levels (default: the scene's,
    /// or the board's provisioned drive current).
    #[arg(long, value_name = "I", value_parser = args::positive)]
    pub full_scale_ma: Option<f64>,
    /// On a board: the drive duty (0, 1] of the Fig. 19 calibration (the emulator takes the
    /// scene's).
    #[arg(long, value_name = "D", value_parser = args::duty)]
    pub calibration_duty: Option<f64>,
    /// Skip the sensitivity study (each uncertain scene parameter moved ±20 % on its own;
    /// emulator only).
    #[arg(long)]
    pub no_sensitivity: bool,
}

/// `accuracy` options.
#[derive(Debug, Args, Clone)]
pub struct AccuracyArgs {
    /// Scenes (built-in names or files; `stiff-k1e6` / `stiff-k1e7` are `stiff` with that rate
    /// constant; comma separated); `--sim SCENE` runs just that one.
    #[arg(long, value_delimiter = ',', default_values_t = ["paper".to_string(), "stiff".to_string(), "stiff-k1e6".to_string(), "stiff-k1e7".to_string(), "worm-100".to_string(), "thin-wire".to_string()])]
    pub scenes: Vec<String>,
    /// Methods (comma separated: exprb43, exp-euler, rk4, diffsol-bdf, diffsol-esdirk34,
    /// diffsol-tr-bdf2).
    #[arg(long, value_delimiter = ',', default_values_t = ["exprb43".to_string(), "exp-euler".to_string(), "rk4".to_string(), "diffsol-bdf".to_string(), "diffsol-esdirk34".to_string(), "diffsol-tr-bdf2".to_string()])]
    pub methods: Vec<String>,
    /// Relative tolerances of the error-controlled methods (comma separated; the scene's own
    /// is added).
    #[arg(long, value_delimiter = ',', default_values_t = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10], value_parser = args::positive)]
    pub tolerances: Vec<f64>,
    /// Steps of the fixed-step methods in ms (comma separated).
    #[arg(long, value_delimiter = ',', default_values_t = [10.0, 1.0, 0.1, 0.03, 0.01, 0.003], value_parser = args::positive)]
    pub steps_ms: Vec<f64>,
    /// Simulated time per run in seconds (a short-wave gait drives the coils).
    #[arg(long, value_name = "S", default_value_t = 2.5, value_parser = args::positive)]
    pub duration_s: f64,
    /// Repeats per configuration (the minimum wall time is reported).
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = args::repeats)]
    pub repeats: u32,
    /// Leave out the production rows (the whole robot through the world).
    #[arg(long)]
    pub no_production: bool,
}

/// `serve` options.
#[derive(Debug, Args, Clone)]
pub struct ServeArgs {
    /// Time-speed factor (1 = real time).
    #[arg(long, value_name = "X", default_value_t = 1.0, value_parser = args::positive)]
    pub speed: f64,
    /// Stop after this many seconds of wall time (default: until Ctrl-C).
    #[arg(long, value_name = "S", value_parser = args::positive)]
    pub for_s: Option<f64>,
    /// Film the body with the emulated camera and write its marker track (CSV, board
    /// clock; docs/recording.md) to FILE while serving.
    #[arg(long, value_name = "FILE")]
    pub camera: Option<PathBuf>,
    /// Camera frame rate (with --camera).
    #[arg(long, value_name = "FPS", default_value_t = 15.0, value_parser = args::positive)]
    pub camera_fps: f64,
    /// Camera pixel size on the body's plane, in mm (with --camera).
    #[arg(long, value_name = "MM", default_value_t = 0.125, value_parser = args::positive)]
    pub camera_pixel_mm: f64,
    /// Camera noise per marker coordinate, in pixels (with --camera).
    #[arg(long, value_name = "PX", default_value_t = 0.5)]
    pub camera_noise_px: f64,
    /// Also stop when standard input reaches end of file (for a parent process that owns
    /// the server's stdin).
    #[arg(long)]
    pub exit_on_stdin_eof: bool,
}
