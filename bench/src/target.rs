//! The thing under test: a board on a serial port, or the emulator in-process — behind one
//! driver client, so every experiment runs unchanged on both.
//!
//! On the emulator the bench also holds the shared [`meshworm_sim::Sim`] for ground truth
//! (segment lengths, body position, temperatures, energy), read through the sim's own Rust API,
//! never through the board protocol.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context as _, Result, bail};
use meshworm_driver::{Event, Meshworm, SerialTransport, SimTransport, Transport};
use meshworm_protocol::BoardInfo;
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use meshworm_sim::{SharedSim, Sim, shared};

use crate::cli::GlobalArgs;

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

/// Loads the scene for `--sim VALUE` (empty or absent: `default`): a built-in name or a TOML
/// file. A bad file's error names the file, line and field.
pub fn load_scene(value: Option<&str>, default: &str) -> Result<Scene> {
    let name = match value {
        Some(v) if !v.is_empty() => v,
        _ => default,
    };
    meshworm_sim::serve::load_scene(name).map_err(|e| anyhow::anyhow!("{e}"))
}

impl Target {
    /// Opens what the global options select: `--port` → the board, otherwise the emulator
    /// with `--sim`'s scene (or `default_scene`).
    pub fn open(global: &GlobalArgs, default_scene: &str) -> Result<Target> {
        if let Some(path) = &global.port {
            let baud = global.baud.unwrap_or(meshworm_driver::DEFAULT_BAUD);
            let text = path.to_string_lossy().to_string();
            if !path.exists() {
                bail!("cannot open {text}: no such serial port (see `meshworm-bench ports`)");
            }
            let transport =
                SerialTransport::open(&text, baud).map_err(|e| anyhow::anyhow!("{e}"))?;
            let transport: Box<dyn Transport> = Box::new(transport);
            let board = Meshworm::builder()
                .transport(transport)
                .telemetry_capacity(16_384)
                .open()
                .with_context(|| format!("no Meshworm session on {text}"))?;
            return Ok(Target {
                board,
                sim: None,
                description: format!("board on {text} @ {baud} baud"),
            });
        }
        let scene = load_scene(global.sim.as_deref(), default_scene)?;
        Target::emulator(scene, global.seed)
    }

    /// Opens the emulator on `scene` (ignoring `--port`/`--sim`).
    pub fn emulator(scene: Scene, seed: u64) -> Result<Target> {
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
        let board = Meshworm::builder()
            .transport(transport)
            .telemetry_capacity(65_536)
            .open()
            .context("no session with the emulator")?;
        let description = format!("emulator, scene `{}`, seed {seed}", scene.name);
        Ok(Target {
            board,
            sim: Some(SimSide { sim, scene }),
            description,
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
