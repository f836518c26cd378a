//! The thing under test: a board on a serial port, or the emulator in-process — behind one
//! driver client, so every experiment runs unchanged on both.
//!
//! On the emulator the bench also holds the shared [`meshworm_sim::Sim`] for ground truth
//! (segment lengths, body position, temperatures, energy), read through the sim's own Rust API,
//! never through the board protocol.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context as _, Result};
use meshworm_driver::tap::{Purpose, Tapped};
use meshworm_driver::{Event, Meshworm, SerialTransport, SimTransport, Transport};
use meshworm_protocol::BoardInfo;
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use meshworm_sim::{SharedSim, Sim, shared};

use crate::bail_usage;
use crate::cli::GlobalArgs;
use crate::output::provenance::{self, SceneOrigin};

/// The board's events, summarised one line per kind: "safety trip HeatBudget × 12 on
/// channels 0, 1, 4". Gait completions are left out (they are expected).
pub fn summarize_events(events: &[Event]) -> Vec<String> {
    let mut groups: Vec<(String, usize, Vec<u8>)> = Vec::new();
    for event in events {
        let (key, channel) = match event {
            Event::SafetyTrip(trip) => {
                (format!("safety trip {:?}", trip.reason), Some(trip.channel))
            }
            Event::WatchdogTripped(_) => ("link watchdog tripped".to_string(), None),
            Event::ClosedLoopDone(done) => (
                format!("closed loop done (reached: {})", done.reached),
                Some(done.channel),
            ),
            Event::Booted(boot) => (format!("board reset ({:?})", boot.cause), None),
            Event::Reconnected(gap) => (format!("session lost and reopened: {gap}"), None),
            Event::GaitDone(_) => continue,
        };
        let slot = match groups.iter().position(|g| g.0 == key) {
            Some(i) => i,
            None => {
                groups.push((key, 0, Vec::new()));
                groups.len() - 1
            }
        };
        let group = &mut groups[slot];
        group.1 += 1;
        if let Some(c) = channel
            && !group.2.contains(&c)
        {
            group.2.push(c);
        }
    }
    groups
        .into_iter()
        .map(|(key, n, mut channels)| {
            channels.sort_unstable();
            let on = if channels.is_empty() {
                String::new()
            } else {
                let list: Vec<String> = channels
                    .iter()
                    .map(|c| {
                        if *c == u8::MAX {
                            "all".to_string()
                        } else {
                            c.to_string()
                        }
                    })
                    .collect();
                format!(" on channel(s) {}", list.join(", "))
            };
            format!("{key} × {n}{on}")
        })
        .collect()
}

/// Set by the hidden `--test-unprotected-board` flag: emulated boards are built without their
/// thermal protection ([`Sim::without_thermal_protection`]), for the test that shows the
/// damage report and the non-zero exit.
static UNPROTECTED: AtomicBool = AtomicBool::new(false);

/// Builds every emulated board of this run without thermal protection (tests only).
pub fn disable_thermal_protection_for_tests() {
    UNPROTECTED.store(true, Ordering::SeqCst);
}

/// Damage the emulator saw, collected from every emulated target when it closes.
static DAMAGE: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// Records damage seen by an emulated board that is not a [`Target`] (e.g. `serve`).
pub fn record_damage(description: &str, damage: &[meshworm_sim::physics::Damage]) {
    if let Ok(mut all) = DAMAGE.lock() {
        for d in damage {
            all.push(format!("{description}: {d}"));
        }
    }
}

/// The damage reports of every emulated target closed so far (one line each: which target,
/// which coil, peak and when), emptied.
pub fn take_damage() -> Vec<String> {
    DAMAGE
        .lock()
        .map(|mut d| std::mem::take(&mut *d))
        .unwrap_or_default()
}

/// The driver client over any transport.
pub type Board = Meshworm<Box<dyn Transport>>;

/// The emulator side of a target: the shared board and its scene.
#[derive(Debug, Clone)]
pub struct SimSide {
    /// The emulated board (ground truth through `lock_sim(&sim).truth()`).
    pub sim: SharedSim,
    /// The scene it runs.
    pub scene: Scene,
    /// Where the scene came from and what the bench changed in it.
    pub loaded: LoadedScene,
}

/// A scene with its provenance: where it came from and the bench's overrides.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    /// The effective scene.
    pub scene: Scene,
    /// Built-in or file.
    pub origin: SceneOrigin,
    /// What the bench changed after loading ("wire.resistivity_austenite = martensite").
    pub overrides: Vec<String>,
}

impl LoadedScene {
    /// The same scene with one more override, described by `what`.
    pub fn overridden(mut self, what: impl Into<String>, change: impl FnOnce(&mut Scene)) -> Self {
        change(&mut self.scene);
        self.overrides.push(what.into());
        self
    }

    /// "built-in scene `paper`" / "scene `paper` from x.toml (sha256 …)".
    pub fn description(&self) -> String {
        provenance::scene_description(&self.scene, &self.origin, &self.overrides)
    }
}

/// An open session with a board or the emulator. Dropping it stops any gait and switches
/// every channel off (best effort), whatever path the command took out.
pub struct Target {
    /// The driver session.
    pub board: Board,
    /// The emulator, when the target is the emulator.
    pub sim: Option<SimSide>,
    /// What the target is, for table headers ("emulator, scene paper, seed 1").
    pub description: String,
    /// Why requests are being sent, for the recording (`--record`); experiments set it.
    pub purpose: Purpose,
    /// The recording and this target's session in it, when recording.
    recording: Option<(crate::record::Recorder, u32)>,
}

impl std::fmt::Debug for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Target")
            .field("description", &self.description)
            .finish_non_exhaustive()
    }
}

impl Drop for Target {
    fn drop(&mut self) {
        self.safe_off();
        if let Some((recorder, session)) = &self.recording {
            self.purpose
                .set("end of session: the board's counters for the recording");
            let counters = self.board.counters().ok();
            let _ = crate::record::write_summary(
                recorder,
                *session,
                self.board.now(),
                &self.board.stats(),
                counters.as_ref(),
            );
        }
        // damage is never silent: whatever path the command took, it reaches `main`
        if let Some(side) = &self.sim {
            let damage = lock_sim(&side.sim).truth().damage;
            if !damage.is_empty()
                && let Ok(mut all) = DAMAGE.lock()
            {
                for d in damage {
                    all.push(format!("{}: {d}", self.description));
                }
            }
        }
    }
}

/// The transport, tapped into the recording when `--record` is active.
type Tap = (Box<dyn Transport>, Option<(crate::record::Recorder, u32)>);

fn tap_if_recording(
    transport: Box<dyn Transport>,
    meta: impl FnOnce() -> Result<serde_json::Value>,
    sim: Option<SharedSim>,
    purpose: &Purpose,
) -> Result<Tap> {
    let Some(recorder) = crate::record::active() else {
        return Ok((transport, None));
    };
    let session = recorder.open_session(meta()?, transport.now())?;
    let tap = crate::record::SessionTap::new(recorder.clone(), session, sim);
    let tapped: Box<dyn Transport> = Box::new(Tapped::new(transport, tap, purpose.clone()));
    Ok((tapped, Some((recorder.clone(), session))))
}

/// Loads the scene for `--sim VALUE` (absent: `default`): a built-in name or a TOML file. A
/// bad file's error names the file, line and field.
pub fn load_scene(value: Option<&str>, default: &str) -> Result<LoadedScene> {
    let name = value.unwrap_or(default);
    let scene = meshworm_sim::serve::load_scene(name).map_err(|e| anyhow::anyhow!("{e}"))?;
    let origin = if Scene::builtin_names().contains(&name) {
        SceneOrigin::Builtin(name.to_string())
    } else {
        SceneOrigin::File(std::path::PathBuf::from(name))
    };
    Ok(LoadedScene {
        scene,
        origin,
        overrides: Vec::new(),
    })
}

/// Most telemetry frames the driver holds between two drains (the bench drains every 100 ms
/// of device time, so this is never reached at the sampling periods it accepts; a loss is
/// reported, never silent).
const TELEMETRY_CAPACITY: usize = 65_536;

/// Most samples of one series the bench keeps in memory (telemetry frames and ground-truth
/// samples, each): about 10⁴ s at the 10 ms default. A longer run is refused before it starts.
pub const MAX_SAMPLES: u64 = 1_000_000;

/// Refuses, up front, a recording of `record_ms` sampled every `sample_ms` that would not fit
/// in memory (flags named for the message).
pub fn check_samples(
    record_ms: u32,
    sample_ms: u16,
    record_flag: &str,
    sample_flag: &str,
) -> Result<()> {
    let samples = u64::from(record_ms) / u64::from(sample_ms.max(1)) + 1;
    if samples > MAX_SAMPLES {
        let min_period = u64::from(record_ms).div_ceil(MAX_SAMPLES);
        bail_usage!(
            "{record_flag} {record_ms} at {sample_flag} {sample_ms} is {samples} samples; the bench \
             keeps at most {MAX_SAMPLES} per series in memory: shorten {record_flag} or give \
             {sample_flag} {min_period} or more"
        );
    }
    Ok(())
}

/// Takes the driver's telemetry as a run goes and fails if any frame was lost (by the host's
/// ring or by the board), so a truncated record is never reported as a whole one.
#[derive(Debug)]
pub struct TelemetryDrain {
    host_dropped: u64,
}

impl TelemetryDrain {
    /// Starts counting losses from now.
    pub fn new(target: &Target) -> TelemetryDrain {
        TelemetryDrain {
            host_dropped: target.board.telemetry_dropped(),
        }
    }

    /// The frames received since the last call.
    ///
    /// # Errors
    /// When frames were dropped since [`TelemetryDrain::new`].
    pub fn take(&mut self, target: &Target) -> Result<Vec<meshworm_protocol::Telemetry>> {
        let frames = target.board.take_telemetry();
        let host = target
            .board
            .telemetry_dropped()
            .saturating_sub(self.host_dropped);
        let board: u64 = frames.iter().map(|f| u64::from(f.dropped)).sum();
        if host > 0 || board > 0 {
            anyhow::bail!(
                "telemetry lost: {host} frame(s) dropped by the host's buffer, {board} by the \
                 board; the record would be incomplete"
            );
        }
        Ok(frames)
    }
}

/// The link watchdog of the board opened in this run (ms; 0: no board), for the message
/// when the board vanishes: it says when the board switches its channels off by itself.
static BOARD_WATCHDOG_MS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

/// The board's link watchdog (ms), when this run opened a board.
pub fn board_watchdog_ms() -> Option<u32> {
    match BOARD_WATCHDOG_MS.load(std::sync::atomic::Ordering::Relaxed) {
        0 => None,
        ms => Some(ms),
    }
}

/// What to add to an error that lost the link to a board: when its watchdog switches every
/// channel off (nothing to add for other errors, or on the emulator).
pub fn link_loss_note(error: &anyhow::Error) -> Option<String> {
    let watchdog = board_watchdog_ms()?;
    let lost = error.chain().any(|cause| {
        matches!(
            cause.downcast_ref::<meshworm_driver::Error>(),
            Some(meshworm_driver::Error::Disconnected(_) | meshworm_driver::Error::Timeout { .. })
        )
    });
    lost.then(|| {
        format!(
            "the board's watchdog switches every channel off {watchdog} ms after the last frame \
             it received (run.json records the failure)"
        )
    })
}

/// Checks that `path` can be a serial port: it exists and is a character device.
fn check_port_path(path: &std::path::Path) -> Result<()> {
    let text = path.display();
    let meta = match std::fs::metadata(path) {
        Ok(meta) => meta,
        Err(_) => {
            bail_usage!("--port {text}: no such serial port (see `meshworm-bench ports`)")
        }
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let kind = meta.file_type();
        if !kind.is_char_device() {
            let what = if kind.is_dir() {
                "a directory"
            } else if kind.is_file() {
                "a regular file"
            } else {
                "not a character device"
            };
            bail_usage!(
                "--port {text}: {what}, not a serial port (a serial device such as \
                 /dev/ttyUSB0, or the pty printed by `meshworm-bench serve`)"
            );
        }
    }
    #[cfg(not(unix))]
    let _ = meta;
    Ok(())
}

impl Target {
    /// Opens what the global options select: `--port` → the board, otherwise the emulator
    /// with `--sim`'s scene (or `default_scene`).
    pub fn open(global: &GlobalArgs, default_scene: &str) -> Result<Target> {
        if let Some(path) = &global.port {
            let baud = global.baud.unwrap_or(meshworm_driver::DEFAULT_BAUD);
            let text = path.to_string_lossy().to_string();
            check_port_path(path)?;
            let transport =
                SerialTransport::open(&text, baud).map_err(|e| anyhow::anyhow!("{e}"))?;
            let transport: Box<dyn Transport> = Box::new(transport);
            let purpose = Purpose::new("open the session");
            let (transport, recording) = tap_if_recording(
                transport,
                || Ok(crate::record::board_session(&text, baud)),
                None,
                &purpose,
            )?;
            let board = Meshworm::builder()
                .transport(transport)
                .telemetry_capacity(TELEMETRY_CAPACITY)
                .open()
                .with_context(|| format!("no Meshworm session on {text}"))?;
            provenance::record_target(provenance::board_record(&board.info(), &text, baud));
            BOARD_WATCHDOG_MS.store(
                u32::from(board.limits().watchdog_ms),
                std::sync::atomic::Ordering::Relaxed,
            );
            purpose.set("experiment");
            return Ok(Target {
                board,
                sim: None,
                description: format!("board on {text} @ {baud} baud"),
                purpose,
                recording,
            });
        }
        let scene = load_scene(global.sim.as_deref(), default_scene)?;
        Target::emulator(scene, global.seed)
    }

    /// Opens the emulator on `scene` (ignoring `--port`/`--sim`).
    pub fn emulator(loaded: LoadedScene, seed: u64) -> Result<Target> {
        let scene = loaded.scene.clone();
        let built = if UNPROTECTED.load(Ordering::SeqCst) {
            Sim::without_thermal_protection(&scene, seed)
        } else {
            Sim::new(&scene, seed)
        };
        let sim =
            shared(built.with_context(|| {
                format!("cannot build the emulator for scene `{}`", scene.name)
            })?);
        let transport: Box<dyn Transport> = Box::new(SimTransport::from_sim(sim.clone()));
        let purpose = Purpose::new("open the session");
        let camera = crate::record::active().map(|_| {
            // --sim runs record the emulated camera directly (ground truth, not the protocol)
            let spec = meshworm_sim::camera::CameraSpec::default();
            lock_sim(&sim).attach_camera(spec);
            serde_json::json!({
                "fps": spec.fps, "pixel_mm": spec.pixel_m * 1000.0,
                "noise_px": spec.noise_px, "sigma_mm": spec.sigma_m() * 1000.0,
            })
        });
        let (transport, recording) = tap_if_recording(
            transport,
            || crate::record::emulator_session(&scene, seed, camera.as_ref()),
            Some(sim.clone()),
            &purpose,
        )?;
        let board = Meshworm::builder()
            .transport(transport)
            .telemetry_capacity(TELEMETRY_CAPACITY)
            .open()
            .context("no session with the emulator")?;
        provenance::record_target(provenance::scene_record(
            &scene,
            &loaded.origin,
            &loaded.overrides,
            seed,
        ));
        let description = format!("emulator, {}, seed {seed}", loaded.description());
        purpose.set("experiment");
        Ok(Target {
            board,
            sim: Some(SimSide { sim, scene, loaded }),
            description,
            purpose,
            recording,
        })
    }

    /// Whether this is the emulator.
    pub fn is_sim(&self) -> bool {
        self.sim.is_some()
    }

    /// The board's self-description from the handshake.
    pub fn info(&self) -> BoardInfo {
        self.board.info()
    }

    /// The emulator's scene, if any.
    pub fn scene(&self) -> Option<&Scene> {
        self.sim.as_ref().map(|s| &s.scene)
    }

    /// Ground truth now (emulator only).
    pub fn truth(&self) -> Option<meshworm_sim::physics::Truth> {
        self.sim.as_ref().map(|s| lock_sim(&s.sim).truth())
    }

    /// The transport's clock (device time).
    pub fn now(&self) -> Duration {
        self.board.now()
    }

    /// Stops the gait and telemetry and switches every channel off, ignoring errors.
    pub fn safe_off(&self) {
        let _ = self.board.stop_gait();
        let _ = self.board.all_off();
        let _ = self.board.unsubscribe();
    }

    /// Runs `f` on the board in a helper thread while this thread watches for Ctrl-C; on Ctrl-C
    /// it sends an emergency stop (every channel off at once, the running call fails on the
    /// next request) and returns [`crate::interrupt::Interrupted`] once `f` has returned.
    pub fn interruptible<R: Send>(&self, f: impl FnOnce(&Board) -> R + Send) -> Result<R> {
        let board = self.board.clone();
        std::thread::scope(|scope| {
            let worker = scope.spawn(move || f(&board));
            let mut stopped = false;
            while !worker.is_finished() {
                if !stopped && crate::interrupt::requested() {
                    let _ = self.board.emergency_stop();
                    stopped = true;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let result = worker
                .join()
                .map_err(|_| anyhow::anyhow!("the experiment thread failed"))?;
            crate::interrupt::check()?;
            Ok(result)
        })
    }

    /// Waits `duration` of device time in slices, calling `tick` after each slice and stopping
    /// early with [`crate::interrupt::Interrupted`] on Ctrl-C.
    pub fn wait(
        &self,
        duration: Duration,
        slice: Duration,
        mut tick: impl FnMut(&Target) -> Result<()>,
    ) -> Result<()> {
        let end = self.now() + duration;
        loop {
            crate::interrupt::check()?;
            let now = self.now();
            if now >= end {
                return Ok(());
            }
            self.board.sleep((end - now).min(slice))?;
            tick(self)?;
        }
    }
}

#[cfg(test)]
mod tests {
    use meshworm_protocol::{GaitDone, SafetyTrip, TripReason};

    use super::*;

    #[test]
    fn events_are_grouped_by_kind() {
        let trip = |channel| {
            Event::SafetyTrip(SafetyTrip {
                channel,
                reason: TripReason::HeatBudget,
                timestamp_ms: 0,
            })
        };
        let events = [
            trip(4),
            trip(0),
            trip(4),
            Event::GaitDone(GaitDone { cycles: 3 }),
        ];
        assert_eq!(
            summarize_events(&events),
            ["safety trip HeatBudget × 3 on channel(s) 0, 4"]
        );
        assert!(summarize_events(&[]).is_empty());
    }
}
