//! The client: [`Meshworm`], opened through a [`Builder`].
//!
//! # How a call works
//!
//! Each typed method builds one [`Request`](meshworm_protocol::Request), gives it the next
//! sequence number and sends it as one frame. Exactly one request is in flight at a time. The client then reads frames until
//! the reply **with the same sequence number** arrives or the per-request timeout (in the
//! transport's time) elapses; on a timeout it resends the **same frame** (same sequence number,
//! same CRC) up to `retries` times (at most [`MAX_RETRIES`]). That is safe: the board
//! remembers its last 8 requests' `(seq, CRC)` pairs with their outcome and answers a retried
//! frame again without executing it again, and one request in flight resent at most 7 times
//! stays inside that window (`in flight × (retries + 1) ≤ 8`, docs/wire-format.md §8.2).
//! Replies with any other sequence number (late answers to an earlier attempt, duplicates) are
//! counted in [`LinkStats::stale_replies`] and dropped — they never complete or hang a call.
//!
//! Events arriving meanwhile are sorted out: [`Telemetry`] goes into a bounded ring (oldest
//! dropped first, counted in [`Meshworm::telemetry_dropped`]); the others go into an event
//! queue read with [`Meshworm::take_events`] / [`Meshworm::wait_event`]. Event frames carry the
//! board's event counter, so duplicated event frames are dropped and lost ones counted.
//!
//! # Board reset policy
//!
//! A `Booted` event in the middle of a session (or a `Nack(NoSession)`) means the board reset:
//! its gait, subscription and lowered limits are gone. By default the client marks the session
//! lost and every call returns [`Error::BoardReset`] (or [`Error::Disconnected`] for a port
//! that went away) until the application calls [`Meshworm::reconnect`]. With the opt-in
//! [`ReconnectPolicy`] ([`Builder::reconnect`]) it reopens and re-handshakes on its own, puts
//! back the limits and the telemetry subscription, and tells the application with
//! [`Event::Reconnected`] and a gap in the telemetry stream; it never restarts a gait or a
//! pulse: resuming a robot that reset is the application's decision.
//!
//! # Sharing and the watchdog
//!
//! `Meshworm` is a cheap handle (`Clone`: an `Arc<Mutex<..>>` inside), so the embedded-hal
//! facade objects ([`crate::RemoteChannel`], [`crate::RemoteHall`]) hold clones of it. On a
//! wall-clock transport ([`Clock::Wall`]) a background thread sends a `Heartbeat` whenever no
//! frame was sent for the heartbeat interval, so the board's watchdog is fed while a session is
//! open even if the application is busy. On a virtual-time transport nothing runs unless the
//! application calls in, so heartbeats are sent from [`Meshworm::sleep`],
//! [`Meshworm::wait_event`] and the calls themselves. When the last handle is dropped, the
//! client sends `ChannelOff(All)` (best effort) and the thread stops.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard, Weak, mpsc};
use std::time::Duration;

use meshworm_protocol::{
    BoardInfo, ClosedLoopDone, DUPLICATE_WINDOW, Decoder, Duty, GaitDone, Limits, PROTOCOL_VERSION,
    SCHEMA_HASH, SafetyTrip, Seq, Telemetry, UPLINK_FRAME_MAX, Uplink, WatchdogTrip,
};
use meshworm_protocol::{Boot, Provisioning, ResetCause};

use crate::error::{ConnectError, Error, ProtocolError};
use crate::serial::{DEFAULT_BAUD, SerialTransport};
use crate::transport::{Clock, Transport, TransportError};

pub mod reconnect;
mod requests;
mod session;
mod telemetry;
pub use reconnect::{Gap, GapCause, ReconnectPolicy, TelemetryItem};

/// Default time to wait for one reply (transport time).
pub const DEFAULT_TIMEOUT: Duration = Duration::from_millis(200);
/// Default number of resends after a timeout.
pub const DEFAULT_RETRIES: u32 = 3;
/// Most resends after a timeout: one request in flight, resent at most this often, never leaves
/// the board's duplicate window ([`DUPLICATE_WINDOW`]): `1 × (MAX_RETRIES + 1) ≤ DUPLICATE_WINDOW`.
pub const MAX_RETRIES: u32 = DUPLICATE_WINDOW as u32 - 1;
/// Default telemetry ring capacity (frames).
pub const DEFAULT_TELEMETRY_CAPACITY: usize = 1024;
/// Default event queue capacity.
pub const DEFAULT_EVENT_CAPACITY: usize = 256;
/// Longest the client holds its lock in one piece of a [`Meshworm::sleep`].
const SLEEP_SLICE: Duration = Duration::from_millis(20);
/// Shortest heartbeat interval the client accepts.
const MIN_HEARTBEAT: Duration = Duration::from_millis(5);

/// An event from the board (everything but telemetry, which has its own ring).
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum Event {
    /// An interlock switched a channel off.
    SafetyTrip(SafetyTrip),
    /// The link watchdog fired while the host was silent.
    WatchdogTripped(WatchdogTrip),
    /// A closed-loop pulse ended.
    ClosedLoopDone(ClosedLoopDone),
    /// A gait with a cycle count finished.
    GaitDone(GaitDone),
    /// The board (re)started.
    Booted(Boot),
    /// The reconnect policy ([`Builder::reconnect`]) rode out a lost session: the session is
    /// open again, every channel is off, the limits and telemetry are put back as the [`Gap`]
    /// says.
    Reconnected(Gap),
}

/// What [`Meshworm::raw_exchange`] saw.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct RawExchange {
    /// The reply echoing the awaited sequence number, if it came in time.
    pub reply: Option<Uplink>,
    /// Every byte received meanwhile (the reply's frame included).
    pub bytes: Vec<u8>,
}

/// The state of the session.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum SessionState {
    /// Handshaken; calls go through.
    Open,
    /// The board reset; calls fail with [`Error::BoardReset`] until [`Meshworm::reconnect`].
    BoardReset(Option<ResetCause>),
    /// The link is gone; calls fail with [`Error::Disconnected`] until [`Meshworm::reconnect`].
    Disconnected(String),
}

/// Link statistics kept by the client.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Requests issued (each counted once, however many times it was sent).
    pub requests: u64,
    /// Request frames sent (requests + retries).
    pub frames_sent: u64,
    /// Resends after a timeout.
    pub retries: u64,
    /// Requests answered with their reply.
    pub replies: u64,
    /// Requests that got no reply after every retry.
    pub timeouts: u64,
    /// Requests the board refused (`Nack`).
    pub refused: u64,
    /// Replies whose sequence number was not the one awaited (late, duplicated, unknown).
    pub stale_replies: u64,
    /// Received frames that failed COBS, CRC or decoding.
    pub bad_frames: u64,
    /// Events received (telemetry included; duplicates excluded).
    pub events: u64,
    /// Duplicated or out-of-order event frames dropped (by the board's event counter).
    pub duplicate_events: u64,
    /// Event numbers that never arrived: the gaps in the board's event counter. That is the
    /// events lost **on the link plus the telemetry frames the board itself dropped** — a
    /// telemetry frame the board could not send still takes an event number
    /// (docs/wire-format.md §5, §8.8), and the board reports those drops in the next frame's
    /// [`Telemetry::dropped`] and in `Counters::telemetry_dropped`. On a clean link it equals
    /// the board's telemetry drops; what the link lost is `events_lost` minus the sum of the
    /// received frames' `dropped`.
    pub events_lost: u64,
    /// Non-telemetry events dropped because the event queue was full.
    pub events_overflowed: u64,
    /// Heartbeats sent (by the thread, `sleep` and `heartbeat`).
    pub heartbeats: u64,
    /// Heartbeats that failed (timeout, refusal).
    pub heartbeat_failures: u64,
    /// Lost sessions the reconnect policy rode out ([`Event::Reconnected`]).
    pub reconnects: u64,
}

/// Options shared by the builder and the session.
#[derive(Debug, Clone, Copy)]
struct Options {
    timeout: Duration,
    retries: u32,
    heartbeat: Option<Duration>,
    background_heartbeat: Option<bool>,
    telemetry_capacity: usize,
    event_capacity: usize,
    host_version: u16,
    host_hash: u64,
    reconnect: Option<ReconnectPolicy>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            timeout: DEFAULT_TIMEOUT,
            retries: DEFAULT_RETRIES,
            heartbeat: None,
            background_heartbeat: None,
            telemetry_capacity: DEFAULT_TELEMETRY_CAPACITY,
            event_capacity: DEFAULT_EVENT_CAPACITY,
            host_version: PROTOCOL_VERSION,
            host_hash: SCHEMA_HASH,
            reconnect: None,
        }
    }
}

type Opener<T> = fn(&str, u32) -> Result<T, TransportError>;

/// Opens a [`Meshworm`] session. Made by [`Meshworm::builder`].
///
/// ```
/// use std::time::Duration;
/// let builder = meshworm_driver::Meshworm::builder()
///     .port("/dev/ttyUSB0")
///     .baud(115_200)
///     .timeout(Duration::from_millis(300))
///     .retries(5);
/// # let _ = builder;
/// ```
#[derive(Debug)]
pub struct Builder<T> {
    transport: Option<T>,
    opener: Option<Opener<T>>,
    port: Option<String>,
    baud: u32,
    options: Options,
}

impl Builder<SerialTransport> {
    /// The serial port to open (a board's USB-UART, or the emulator's PTY).
    #[must_use]
    pub fn port(mut self, path: impl Into<String>) -> Self {
        self.port = Some(path.into());
        self
    }

    /// The serial baud rate (default [`DEFAULT_BAUD`]).
    #[must_use]
    pub fn baud(mut self, baud: u32) -> Self {
        self.baud = baud;
        self
    }
}

impl<T> Builder<T> {
    /// Uses an already-open transport instead of a serial port.
    #[must_use]
    pub fn transport<U: Transport>(self, transport: U) -> Builder<U> {
        Builder {
            transport: Some(transport),
            opener: None,
            port: self.port,
            baud: self.baud,
            options: self.options,
        }
    }

    /// How long to wait for each reply, in the transport's time (default [`DEFAULT_TIMEOUT`]).
    #[must_use]
    pub fn timeout(mut self, timeout: Duration) -> Self {
        self.options.timeout = timeout;
        self
    }

    /// How many times a request is resent after a timeout (default [`DEFAULT_RETRIES`]), at
    /// most [`MAX_RETRIES`]: with one request in flight and `retries` resends the client stays
    /// inside the duplicate-window bound `in flight × (retries + 1) ≤ DUPLICATE_WINDOW`, so no
    /// retry can make the board execute a request twice. [`Builder::open`] refuses more.
    #[must_use]
    pub fn retries(mut self, retries: u32) -> Self {
        self.options.retries = retries;
        self
    }

    /// Heartbeat interval (default: a quarter of the board's watchdog time).
    #[must_use]
    pub fn heartbeat_interval(mut self, interval: Duration) -> Self {
        self.options.heartbeat = Some(interval.max(MIN_HEARTBEAT));
        self
    }

    /// Whether a background thread feeds the watchdog (default: yes on wall-clock transports,
    /// no on virtual-time ones).
    #[must_use]
    pub fn background_heartbeat(mut self, enabled: bool) -> Self {
        self.options.background_heartbeat = Some(enabled);
        self
    }

    /// Telemetry ring capacity in frames (default [`DEFAULT_TELEMETRY_CAPACITY`], at least 1).
    #[must_use]
    pub fn telemetry_capacity(mut self, frames: usize) -> Self {
        self.options.telemetry_capacity = frames.max(1);
        self
    }

    /// Event queue capacity (default [`DEFAULT_EVENT_CAPACITY`], at least 1).
    #[must_use]
    pub fn event_capacity(mut self, events: usize) -> Self {
        self.options.event_capacity = events.max(1);
        self
    }

    /// **For testing**: claim another schema hash in the `Hello` (to exercise the mismatch path).
    #[must_use]
    pub fn schema_hash_override(mut self, hash: u64) -> Self {
        self.options.host_hash = hash;
        self
    }

    /// **For testing**: claim another protocol version in the `Hello`.
    #[must_use]
    pub fn protocol_version_override(mut self, version: u16) -> Self {
        self.options.host_version = version;
        self
    }
}

impl<T: Transport + 'static> Builder<T> {
    /// Opens the transport (if a port was given) and handshakes.
    ///
    /// # Errors
    /// [`ConnectError::InvalidOption`] for more than [`MAX_RETRIES`] retries or a zero
    /// reconnect interval, [`ConnectError::NoTransport`], [`ConnectError::Transport`] if the
    /// port does not open,
    /// [`ConnectError::VersionMismatch`] (naming both sides) if host and board disagree,
    /// [`ConnectError::Timeout`] if the board does not answer.
    pub fn open(self) -> Result<Meshworm<T>, ConnectError> {
        if self.options.retries > MAX_RETRIES {
            return Err(ConnectError::InvalidOption {
                option: "retries",
                reason: format!(
                    "{} resends of one request in flight exceed the board's duplicate window of \
                     {DUPLICATE_WINDOW} requests (at most {MAX_RETRIES})",
                    self.options.retries
                ),
            });
        }
        if let Some(policy) = self.options.reconnect
            && policy.retry_every.is_zero()
        {
            return Err(ConnectError::InvalidOption {
                option: "reconnect",
                reason: "ReconnectPolicy::retry_every must be longer than zero".into(),
            });
        }
        let transport = match (self.transport, self.opener, self.port) {
            (Some(transport), _, _) => transport,
            (None, Some(opener), Some(port)) => opener(&port, self.baud)?,
            _ => return Err(ConnectError::NoTransport),
        };
        Meshworm::connect(transport, self.options)
    }
}

/// A session with a Meshworm board (real or emulated). See the [crate docs](crate).
///
/// ```
/// # #[cfg(feature = "sim")] {
/// use std::time::Duration;
/// use meshworm_driver::{Meshworm, SimTransport};
/// use meshworm_driver::protocol::Duty;
///
/// let (transport, sim) = SimTransport::builtin("pins-only", 1)?;
/// let board = Meshworm::builder().transport(transport).open()?;
/// assert!(board.info().channels >= 1);
/// board.pulse(0, Duration::from_millis(100), Duty::FULL)?;
/// board.sleep(Duration::from_millis(20))?;
/// assert!(meshworm_driver::emulator::link::lock_sim(&sim).gate_duties()[0] > 0.0); // ground truth: on
/// board.sleep(Duration::from_millis(200))?;
/// assert_eq!(meshworm_driver::emulator::link::lock_sim(&sim).gate_duties()[0], 0.0); // and off again
/// # }
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Meshworm<T: Transport> {
    inner: Arc<Mutex<Inner<T>>>,
}

impl<T: Transport> Clone for Meshworm<T> {
    fn clone(&self) -> Self {
        Meshworm {
            inner: Arc::clone(&self.inner),
        }
    }
}

impl<T: Transport> std::fmt::Debug for Meshworm<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let inner = self.lock();
        f.debug_struct("Meshworm")
            .field("info", &inner.info)
            .field("session", &inner.session)
            .field("stats", &inner.stats)
            .finish_non_exhaustive()
    }
}

impl Meshworm<SerialTransport> {
    /// A builder (for a serial port by default; `.transport(t)` switches to any transport).
    pub fn builder() -> Builder<SerialTransport> {
        Builder {
            transport: None,
            opener: Some(SerialTransport::open),
            port: None,
            baud: DEFAULT_BAUD,
            options: Options::default(),
        }
    }
}

struct Inner<T: Transport> {
    transport: T,
    options: Options,
    info: BoardInfo,
    /// What the board's thermal protection is built for (read at every handshake).
    provisioning: Provisioning,
    limits: Limits,
    session: SessionState,
    next_seq: Seq,
    decoder: Decoder<UPLINK_FRAME_MAX>,
    telemetry: VecDeque<Telemetry>,
    telemetry_dropped: u64,
    events: VecDeque<Event>,
    last_event_seq: Option<Seq>,
    stats: LinkStats,
    last_tx: Duration,
    heartbeat: Duration,
    /// Whether the current exchange is a `Hello` (a `Booted` then is the start, not a reset).
    handshaking: bool,
    /// The reconnect policy's bookkeeping.
    recovery: reconnect::Recovery,
    /// Dropping this stops the heartbeat thread.
    _heartbeat_stop: Option<mpsc::Sender<()>>,
}

/// What the board answered, as the typed methods need it.
fn unexpected(request: &'static str, reply: &Uplink) -> Error {
    Error::Protocol(ProtocolError::UnexpectedReply {
        request,
        reply: Box::new(reply.clone()),
    })
}

fn ms(duration: Duration, what: &'static str) -> Result<u16, Error> {
    u16::try_from(duration.as_millis()).map_err(|_| Error::InvalidArgument { what, duration })
}

impl<T: Transport + 'static> Meshworm<T> {
    fn connect(transport: T, options: Options) -> Result<Meshworm<T>, ConnectError> {
        let placeholder = Limits {
            max_on_ms: 0,
            heat_budget_ms: 0,
            min_cooldown_ms: 0,
            max_channels_on: 0,
            watchdog_ms: 0,
            max_duty: Duty::OFF,
        };
        let clock = transport.clock();
        let mut inner = Inner {
            transport,
            options,
            info: BoardInfo {
                firmware_version: meshworm_protocol::FirmwareVersion {
                    major: 0,
                    minor: 0,
                    patch: 0,
                },
                protocol_version: 0,
                schema_hash: 0,
                channels: 0,
                adc_channels: 0,
                adc_bits: 0,
                limits: placeholder,
                caps: placeholder,
            },
            provisioning: Provisioning {
                drive_current_ma: 0,
                resistance_martensite_mohm: 0,
                resistance_austenite_mohm: 0,
                heat_capacity_uj_per_k: 0,
                conductance_uw_per_k: 0,
                latent_heat_uj: 0,
                austenite_finish_dc: 0,
                wire_limit_dc: 0,
                rated_ambient_dc: 0,
                mesh_coupling_permille: 0,
                mesh_time_constant_ms: 0,
                mesh_limit_dc: 0,
                pwm_hz: 0,
                mesh_contact_uw_per_k: 0,
            },
            limits: placeholder,
            session: SessionState::Disconnected("not yet connected".into()),
            next_seq: 1,
            decoder: Decoder::new(),
            telemetry: VecDeque::new(),
            telemetry_dropped: 0,
            events: VecDeque::new(),
            last_event_seq: None,
            stats: LinkStats::default(),
            last_tx: Duration::ZERO,
            heartbeat: Duration::from_millis(250),
            handshaking: false,
            recovery: reconnect::Recovery::default(),
            _heartbeat_stop: None,
        };
        inner.handshake()?;
        let background = options.background_heartbeat.unwrap_or(clock == Clock::Wall);
        let inner = Arc::new(Mutex::new(inner));
        if background {
            let (stop, stopped) = mpsc::channel();
            let weak = Arc::downgrade(&inner);
            let spawned = std::thread::Builder::new()
                .name("meshworm-heartbeat".into())
                .spawn(move || heartbeat_thread(&weak, &stopped));
            if spawned.is_ok() {
                lock(&inner)._heartbeat_stop = Some(stop);
            }
        }
        Ok(Meshworm { inner })
    }
}

fn lock<T: Transport>(inner: &Mutex<Inner<T>>) -> MutexGuard<'_, Inner<T>> {
    inner
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn heartbeat_thread<T: Transport>(inner: &Weak<Mutex<Inner<T>>>, stopped: &mpsc::Receiver<()>) {
    loop {
        let interval = match inner.upgrade() {
            Some(strong) => lock(&strong).heartbeat,
            None => return,
        };
        match stopped.recv_timeout((interval / 2).max(MIN_HEARTBEAT)) {
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            _ => return,
        }
        let Some(strong) = inner.upgrade() else {
            return;
        };
        let mut guard = lock(&strong);
        if guard.session == SessionState::Open {
            let idle = guard.transport.now().saturating_sub(guard.last_tx);
            if idle >= guard.heartbeat {
                guard.send_heartbeat();
            }
        }
    }
}
