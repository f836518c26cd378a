//! The target abstraction: one [`Target`] per test run, whatever sits at the other end.
//!
//! | kind | link | clock | ground truth |
//! |---|---|---|---|
//! | [`TargetKind::Sim`] | `SimTransport` (in-process) | virtual | [`Target::sim`] (exact, in device time) |
//! | [`TargetKind::Pty`] | `SerialTransport` on the PTY of a [`PtyServer`] thread | wall | [`Target::emulator`] (the server's board, running concurrently) |
//! | [`TargetKind::Board`] | `SerialTransport` on `MESHWORM_PORT` | wall | none |
//!
//! Every link is wrapped in a [`FaultyLink`] (no faults unless asked), so cutting and
//! repairing the link, or dropping every reply, works the same on every target.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use meshworm_driver::{
    ConnectError, DEFAULT_BAUD, FaultConfig, FaultHandle, FaultyLink, Meshworm, RawExchange,
    SerialTransport, SimTransport, Transport, TransportError,
};
use meshworm_protocol::Seq;
use meshworm_sim::scene::Scene;
use meshworm_sim::serve::{PtyServer, ServeError, ServeOptions, ServeSummary};
use meshworm_sim::{SharedSim, Sim, SimError};

use crate::tolerance::{RETRIES, SIM_REPLY_TIMEOUT, TICK, WALL_REPLY_TIMEOUT, WALL_SLACK};
use crate::wire;

/// Environment variable naming a real board's serial port.
pub const PORT_ENV: &str = "MESHWORM_PORT";
/// Environment variable with the real board's baud rate (default [`DEFAULT_BAUD`]).
pub const BAUD_ENV: &str = "MESHWORM_BAUD";
/// Environment variable overriding the seed of seeded tests.
pub const SEED_ENV: &str = "MESHWORM_SEED";
/// Environment variable overriding the default scene of the emulated targets (`paper`).
pub const SCENE_ENV: &str = "MESHWORM_SCENE";

/// The transport every target uses: a fault-injecting wrapper around the real link.
pub type Link = FaultyLink<Box<dyn Transport>>;

/// The driver session every test talks through.
pub type Board = Meshworm<Link>;

/// What is at the other end of the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TargetKind {
    /// The emulator in-process (`SimTransport`), in virtual time.
    Sim,
    /// The emulator behind a pseudo-terminal, through `serialport`, in wall time.
    Pty,
    /// A real board on `MESHWORM_PORT`, in wall time.
    Board,
}

impl TargetKind {
    /// Every kind, in the order the suite runs them.
    pub const ALL: [TargetKind; 3] = [TargetKind::Sim, TargetKind::Pty, TargetKind::Board];

    /// Short name (the generated test's name).
    pub const fn name(self) -> &'static str {
        match self {
            TargetKind::Sim => "sim",
            TargetKind::Pty => "pty",
            TargetKind::Board => "board",
        }
    }

    /// Whether the host's clock is the wall clock (PTY and board).
    pub const fn wall_clock(self) -> bool {
        !matches!(self, TargetKind::Sim)
    }
}

impl std::fmt::Display for TargetKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TargetKind::Sim => "emulator in-process",
            TargetKind::Pty => "emulator over a PTY",
            TargetKind::Board => "real board",
        })
    }
}

/// How to open a target.
#[derive(Debug, Clone)]
pub struct TargetOptions {
    /// Built-in scene of the emulated targets (ignored on a board). Default: `paper`, or
    /// the scene named by `MESHWORM_SCENE`.
    pub scene: String,
    /// Emulator noise seed (also the fault seed unless [`TargetOptions::fault_seed`] is set).
    pub seed: u64,
    /// UART baud of the emulated line (`None` = unpaced). Default: the board's
    /// [`DEFAULT_BAUD`], so the emulator's line is as slow as the real one.
    pub baud: Option<u32>,
    /// Faults injected from the start.
    pub faults: FaultConfig,
    /// Seed of the fault injector (default: [`TargetOptions::seed`]).
    pub fault_seed: Option<u64>,
    /// Reply timeout (default per kind: [`SIM_REPLY_TIMEOUT`] / [`WALL_REPLY_TIMEOUT`]).
    pub timeout: Option<Duration>,
    /// Resends after a timeout (default [`RETRIES`]).
    pub retries: u32,
    /// Telemetry ring capacity of the client.
    pub telemetry_capacity: usize,
}

impl Default for TargetOptions {
    fn default() -> Self {
        TargetOptions {
            scene: std::env::var(SCENE_ENV)
                .ok()
                .filter(|s| !s.trim().is_empty())
                .unwrap_or_else(|| "paper".into()),
            seed: 1,
            baud: Some(DEFAULT_BAUD),
            faults: FaultConfig::default(),
            fault_seed: None,
            timeout: None,
            retries: RETRIES,
            telemetry_capacity: 1 << 16,
        }
    }
}

impl TargetOptions {
    /// Default options on another scene.
    pub fn scene(name: &str) -> TargetOptions {
        TargetOptions {
            scene: name.into(),
            ..TargetOptions::default()
        }
    }
}

/// Why a target could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    /// The scene does not exist or is invalid.
    #[error("scene: {0}")]
    Scene(#[from] meshworm_sim::scene::SceneError),
    /// The emulated board could not be built.
    #[error("emulator: {0}")]
    Sim(#[from] SimError),
    /// The PTY server could not start.
    #[error("PTY server: {0}")]
    Serve(#[from] ServeError),
    /// The serial port could not be opened.
    #[error("serial port: {0}")]
    Transport(#[from] TransportError),
    /// The handshake failed.
    #[error("handshake: {0}")]
    Connect(#[from] ConnectError),
    /// `MESHWORM_BAUD` is not a number.
    #[error("{BAUD_ENV}={0} is not a baud rate")]
    Baud(String),
}

/// The PTY server's thread; stopped and joined on drop.
struct PtyThread {
    stop: Arc<AtomicBool>,
    join: Option<JoinHandle<Result<ServeSummary, ServeError>>>,
}

impl Drop for PtyThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(join) = self.join.take() {
            let _ = join.join();
        }
    }
}

/// An open session on one target, with what the target offers beyond the protocol.
pub struct Target {
    // Field order matters: the session is dropped (ChannelOff(All) sent) before the PTY
    // server thread is stopped.
    board: Board,
    kind: TargetKind,
    faults: FaultHandle,
    emulator: Option<SharedSim>,
    scene: Option<Scene>,
    seed: u64,
    _server: Option<PtyThread>,
}

impl std::fmt::Debug for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Target")
            .field("kind", &self.kind)
            .field("seed", &self.seed)
            .finish_non_exhaustive()
    }
}

/// The skip line printed for a board case when no board is attached.
pub fn board_skip_line(case: &str) -> String {
    format!("skipped: real board (set {PORT_ENV}=/dev/ttyUSB0) — {case}")
}

/// The port of the attached board, if `MESHWORM_PORT` is set (and not empty).
pub fn board_port() -> Option<String> {
    std::env::var(PORT_ENV)
        .ok()
        .filter(|p| !p.trim().is_empty())
}

/// The seed of a seeded test: `MESHWORM_SEED` if set, else `default`.
pub fn seed_or(default: u64) -> u64 {
    std::env::var(SEED_ENV)
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(default)
}

/// How long [`open_serial`] keeps trying while the port is still held.
const OPEN_RETRY_FOR: Duration = Duration::from_secs(3);

/// Opens a serial port, retrying for a while if it is still locked: a dropped session may hold
/// the port a little longer (its heartbeat thread can hold the last reference for a moment).
fn open_serial(path: &str, baud: u32) -> Result<SerialTransport, TransportError> {
    let start = std::time::Instant::now();
    loop {
        match SerialTransport::open(path, baud) {
            Err(TransportError::Open { source, .. })
                if source.to_string().contains("lock") && start.elapsed() < OPEN_RETRY_FOR =>
            {
                std::thread::sleep(Duration::from_millis(50));
            }
            other => return other,
        }
    }
}

impl Target {
    /// Opens `kind` with `options`. `Ok(None)` for [`TargetKind::Board`] when no board is
    /// attached (`MESHWORM_PORT` unset).
    ///
    /// # Errors
    /// The scene, the emulator, the PTY, the port or the handshake failed.
    pub fn open(kind: TargetKind, options: &TargetOptions) -> Result<Option<Target>, TargetError> {
        let fault_seed = options.fault_seed.unwrap_or(options.seed);
        let (transport, emulator, scene, server): (Box<dyn Transport>, _, _, _) = match kind {
            TargetKind::Sim => {
                let mut scene = Scene::builtin(&options.scene)?;
                scene.board.baud = options.baud;
                let sim = meshworm_sim::shared(Sim::new(&scene, options.seed)?);
                (
                    Box::new(SimTransport::from_sim(sim.clone())),
                    Some(sim),
                    Some(scene),
                    None,
                )
            }
            TargetKind::Pty => {
                let mut scene = Scene::builtin(&options.scene)?;
                scene.board.baud = options.baud;
                let serve = ServeOptions {
                    seed: options.seed,
                    ..ServeOptions::default()
                };
                let mut server = PtyServer::open(&scene, &serve)?;
                let path = server.path().to_owned();
                let sim = server.sim().clone();
                let stop = Arc::new(AtomicBool::new(false));
                let flag = Arc::clone(&stop);
                let join = std::thread::Builder::new()
                    .name("meshworm-pty-server".into())
                    .spawn(move || server.run(&flag))
                    .map_err(|e| TargetError::Transport(TransportError::Io(e)))?;
                let thread = PtyThread {
                    stop,
                    join: Some(join),
                };
                let serial = open_serial(&path, options.baud.unwrap_or(DEFAULT_BAUD))?;
                (Box::new(serial), Some(sim), Some(scene), Some(thread))
            }
            TargetKind::Board => {
                let Some(port) = board_port() else {
                    return Ok(None);
                };
                let baud = match std::env::var(BAUD_ENV) {
                    Ok(text) => text.trim().parse().map_err(|_| TargetError::Baud(text))?,
                    Err(_) => DEFAULT_BAUD,
                };
                (Box::new(open_serial(&port, baud)?), None, None, None)
            }
        };
        let link = FaultyLink::new(transport, options.faults, fault_seed);
        let faults = link.handle();
        let timeout = options.timeout.unwrap_or(if kind.wall_clock() {
            WALL_REPLY_TIMEOUT
        } else {
            SIM_REPLY_TIMEOUT
        });
        let board = Meshworm::builder()
            .transport(link)
            .timeout(timeout)
            .retries(options.retries)
            .telemetry_capacity(options.telemetry_capacity)
            .open()?;
        if let Some(sim) = &emulator {
            meshworm_sim::link::lock_sim(sim).record_gate_history();
        }
        Ok(Some(Target {
            board,
            kind,
            faults,
            emulator,
            scene,
            seed: options.seed,
            _server: server,
        }))
    }

    /// What this target is.
    pub fn kind(&self) -> TargetKind {
        self.kind
    }

    /// The driver session.
    pub fn board(&self) -> &Board {
        &self.board
    }

    /// The fault injector on the link (cut, repair, rates, statistics).
    pub fn faults(&self) -> &FaultHandle {
        &self.faults
    }

    /// The emulated board in-process, whose clock *is* the session's clock: exact ground truth
    /// in device time. `None` on the PTY and on a board.
    pub fn sim(&self) -> Option<&SharedSim> {
        if self.kind == TargetKind::Sim {
            self.emulator.as_ref()
        } else {
            None
        }
    }

    /// The emulated board behind the link (in-process or the PTY server's), for ground truth
    /// that does not depend on timing. `None` on a board.
    pub fn emulator(&self) -> Option<&SharedSim> {
        self.emulator.as_ref()
    }

    /// The scene of an emulated target.
    pub fn scene(&self) -> Option<&Scene> {
        self.scene.as_ref()
    }

    /// The emulator (and default fault) seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// How far a host-observed instant may be from the device's: one tick in virtual time,
    /// [`WALL_SLACK`] on wall-clock targets.
    pub fn slack(&self) -> Duration {
        if self.kind.wall_clock() {
            WALL_SLACK
        } else {
            TICK
        }
    }

    /// Lets `duration` pass with no host traffic at all (no heartbeats): the emulator
    /// in-process is advanced directly; on wall-clock targets the thread sleeps.
    ///
    /// # Errors
    /// The emulator's physics failed.
    pub fn idle(&self, duration: Duration) -> Result<(), SimError> {
        match self.sim() {
            Some(sim) => meshworm_sim::link::lock_sim(sim).advance(duration),
            None => {
                std::thread::sleep(duration);
                Ok(())
            }
        }
    }

    /// The emulator's virtual time now (in-process or PTY), `None` on a board.
    pub fn device_now(&self) -> Option<Duration> {
        self.emulator
            .as_ref()
            .map(|sim| meshworm_sim::link::lock_sim(sim).now())
    }

    /// The heat account's leak time constant of this target's firmware (ms): on the emulator
    /// the one its board is configured with (the scene's coil's own C/G, or the scene's
    /// `heat_tau_ms`); on a board the ATmega88PA default (the protocol does not report it).
    pub fn heat_tau_ms(&self) -> u16 {
        self.scene.as_ref().map_or(
            meshworm_firmware::Config::ATMEGA88PA.heat_time_constant_ms,
            |scene| meshworm_sim::board::firmware_config(scene).heat_time_constant_ms,
        )
    }

    /// The board's thermal model (the firmware's own code, `meshworm_driver::thermal`), built
    /// from the provisioning it reported at the handshake; `None` if that cannot protect its
    /// hardware (such a board never switches a channel on).
    pub fn thermal_model(&self) -> Option<meshworm_driver::thermal::ThermalModel> {
        meshworm_driver::thermal::ThermalModel::new(&self.board.provisioning()).ok()
    }

    /// Sends raw bytes on the link (bypassing the client's framing, not its request/reply
    /// loop: [`meshworm_driver::Meshworm::raw_exchange`]) and reads until a reply with
    /// sequence number `seq` arrives or `timeout` (transport time) elapses. Every byte read
    /// meanwhile is returned too; events among them are queued by the client as always.
    ///
    /// # Errors
    /// The link failed.
    pub fn raw_exchange(
        &self,
        bytes: &[u8],
        seq: Seq,
        timeout: Duration,
    ) -> Result<RawExchange, meshworm_driver::Error> {
        self.board.raw_exchange(bytes, seq, timeout)
    }

    /// Sends raw bytes on the link without waiting for anything.
    ///
    /// # Errors
    /// The link failed.
    pub fn raw_send(&self, bytes: &[u8]) -> Result<(), TransportError> {
        self.board.with_transport(|link| link.send(bytes))
    }

    /// A request as a raw frame (see [`Target::raw_exchange`]).
    ///
    /// # Errors
    /// The link failed.
    pub fn raw_request(
        &self,
        seq: Seq,
        request: &meshworm_protocol::Request,
        timeout: Duration,
    ) -> Result<RawExchange, meshworm_driver::Error> {
        self.raw_exchange(&wire::request_frame(seq, request), seq, timeout)
    }
}
