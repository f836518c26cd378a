//! The client: [`Meshworm`], opened through a [`Builder`].
//!
//! # How a call works
//!
//! Each typed method builds one [`Request`], gives it the next sequence number and sends it as
//! one frame. Exactly one request is in flight at a time. The client then reads frames until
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
    BoardInfo, ChannelSelect, ClosedLoopDone, ClosedLoopPulse, Counters, DUPLICATE_WINDOW, Decoder,
    Duty, ErrorCode, Gait, GaitDone, Hello, Limits, PROTOCOL_VERSION, Pulse, REQUEST_FRAME_MAX,
    Request, SCHEMA_HASH, SafetyTrip, SensorWindow, Sensors, Seq, Subscription, Telemetry,
    UPLINK_FRAME_MAX, Uplink, WatchdogTrip, encode_frame,
};
use meshworm_protocol::{Boot, BootInfo, Provisioning, ResetCause};

use crate::error::{ConnectError, Error, ProtocolError};
use crate::serial::{DEFAULT_BAUD, SerialTransport};
use crate::transport::{Clock, Transport, TransportError};

pub mod reconnect;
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

/// The state of the session.
#[derive(Debug, Clone, PartialEq, Eq)]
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
    /// Events the board sent that never arrived (gaps in the board's event counter).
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
        reply: format!("{reply:?}"),
    })
}

fn ms(duration: Duration, what: &str) -> Result<u16, Error> {
    u16::try_from(duration.as_millis())
        .map_err(|_| Error::InvalidArgument(format!("{what} of {duration:?} exceeds 65535 ms")))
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

impl<T: Transport> Inner<T> {
    fn check_session(&self) -> Result<(), Error> {
        match &self.session {
            SessionState::Open => Ok(()),
            SessionState::BoardReset(cause) => Err(Error::BoardReset { cause: *cause }),
            SessionState::Disconnected(why) => Err(Error::Disconnected(why.clone())),
        }
    }

    fn transport_error(&mut self, error: TransportError) -> Error {
        if let TransportError::Disconnected(why) = &error {
            self.session = SessionState::Disconnected(why.clone());
        }
        Error::from(error)
    }

    /// Sends `request` and waits for its reply, with retries. Does not check the session.
    fn exchange(&mut self, request: &Request) -> Result<Uplink, Error> {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1);
        let mut frame = [0u8; REQUEST_FRAME_MAX];
        let len = encode_frame(seq, request, &mut frame).map_err(ProtocolError::from)?;
        let frame = &frame[..len];
        self.stats.requests += 1;
        let start = self.transport.now();
        let mut attempts = 0;
        while attempts <= self.options.retries {
            if attempts > 0 {
                self.stats.retries += 1;
            }
            attempts += 1;
            if let Err(e) = self.transport.send(frame) {
                return Err(self.transport_error(e));
            }
            self.stats.frames_sent += 1;
            self.last_tx = self.transport.now();
            let deadline = self.last_tx + self.options.timeout;
            loop {
                let now = self.transport.now();
                if now >= deadline {
                    break;
                }
                if let Some(reply) = self.read_once(deadline - now, Some(seq))? {
                    self.stats.replies += 1;
                    if let Uplink::Refused(_) = reply {
                        self.stats.refused += 1;
                    }
                    if let Uplink::Nack(code) = reply {
                        self.stats.refused += 1;
                        if code == ErrorCode::NoSession && !self.handshaking {
                            self.session = SessionState::BoardReset(None);
                            return Err(Error::BoardReset { cause: None });
                        }
                    }
                    return Ok(reply);
                }
                if let (false, SessionState::BoardReset(cause)) = (self.handshaking, &self.session)
                {
                    return Err(Error::BoardReset { cause: *cause });
                }
            }
        }
        self.stats.timeouts += 1;
        Err(Error::Timeout {
            seq,
            waited: self.transport.now().saturating_sub(start),
            attempts,
        })
    }

    /// One `recv` of at most `wait`; handles every frame in it. Returns the reply to `awaiting`
    /// if it came.
    fn read_once(
        &mut self,
        wait: Duration,
        awaiting: Option<Seq>,
    ) -> Result<Option<Uplink>, Error> {
        let mut buf = [0u8; 256];
        let n = match self.transport.recv(&mut buf, wait) {
            Ok(n) => n,
            Err(e) => return Err(self.transport_error(e)),
        };
        let mut found = None;
        for &byte in buf.iter().take(n) {
            match self.decoder.push::<Uplink>(byte) {
                None => {}
                Some(Err(_)) => self.stats.bad_frames += 1,
                Some(Ok(envelope)) => {
                    if envelope.body.is_reply() {
                        if found.is_none() && Some(envelope.seq) == awaiting {
                            found = Some(envelope.body);
                        } else {
                            self.stats.stale_replies += 1;
                        }
                    } else {
                        self.on_event(envelope.seq, envelope.body);
                    }
                }
            }
        }
        Ok(found)
    }

    fn on_event(&mut self, seq: Seq, event: Uplink) {
        // A reboot restarts the board's event counter: always accept it.
        let booted = matches!(event, Uplink::Booted(_));
        if let (false, Some(last)) = (booted, self.last_event_seq) {
            let ahead = seq.wrapping_sub(last);
            if ahead == 0 || ahead >= 0x8000 {
                self.stats.duplicate_events += 1;
                return;
            }
            self.stats.events_lost += u64::from(ahead - 1);
        }
        self.last_event_seq = Some(seq);
        self.stats.events += 1;
        let event = match event {
            Uplink::Telemetry(t) => {
                self.recovery.telemetry_received += 1;
                self.recovery.last_telemetry_ms = Some(t.timestamp_ms);
                if self.telemetry.len() >= self.options.telemetry_capacity {
                    self.telemetry.pop_front();
                    self.telemetry_dropped += 1;
                }
                self.telemetry.push_back(t);
                return;
            }
            Uplink::SafetyTrip(t) => Event::SafetyTrip(t),
            Uplink::WatchdogTripped(w) => Event::WatchdogTripped(w),
            Uplink::ClosedLoopDone(c) => Event::ClosedLoopDone(c),
            Uplink::GaitDone(g) => Event::GaitDone(g),
            Uplink::Booted(b) => {
                if !self.handshaking && self.session == SessionState::Open {
                    self.session = SessionState::BoardReset(Some(b.cause));
                }
                Event::Booted(b)
            }
            // replies are never routed here
            _ => return,
        };
        if self.events.len() >= self.options.event_capacity {
            self.events.pop_front();
            self.stats.events_overflowed += 1;
        }
        self.events.push_back(event);
    }

    fn handshake(&mut self) -> Result<BoardInfo, ConnectError> {
        self.decoder.reset();
        self.handshaking = true;
        // A lone delimiter flushes any half frame the board holds from before.
        let flushed = self.transport.send(&[0x00]);
        let result = match flushed {
            Ok(()) => self.exchange(&Request::Hello(Hello {
                protocol_version: self.options.host_version,
                schema_hash: self.options.host_hash,
            })),
            Err(e) => Err(Error::from(e)),
        };
        self.handshaking = false;
        let mismatch = |board_version, board_hash| ConnectError::VersionMismatch {
            host_version: self.options.host_version,
            host_hash: self.options.host_hash,
            board_version,
            board_hash,
        };
        let info = match result.map_err(ConnectError::from_call)? {
            Uplink::HelloReply(info) => {
                if info.protocol_version != self.options.host_version
                    || info.schema_hash != self.options.host_hash
                {
                    return Err(mismatch(
                        Some(info.protocol_version),
                        Some(info.schema_hash),
                    ));
                }
                info
            }
            Uplink::Nack(ErrorCode::VersionMismatch) => return Err(mismatch(None, None)),
            Uplink::Nack(code) => return Err(ConnectError::Refused(code)),
            other => return Err(ConnectError::Protocol(format!("{other:?}"))),
        };
        // what the board's thermal protection is built for: part of knowing the board, so
        // the session opens only once it is known
        self.handshaking = true;
        let provisioning = self.exchange(&Request::GetProvisioning);
        self.handshaking = false;
        let provisioning = match provisioning.map_err(ConnectError::from_call) {
            Ok(Uplink::Provisioning(p)) => p,
            Ok(other) => {
                self.session = SessionState::Disconnected("handshake incomplete".into());
                return Err(ConnectError::Protocol(format!("{other:?}")));
            }
            Err(e) => {
                self.session = SessionState::Disconnected("handshake incomplete".into());
                return Err(e);
            }
        };
        self.provisioning = provisioning;
        self.info = info;
        self.limits = info.limits;
        self.session = SessionState::Open;
        self.last_event_seq = None;
        self.heartbeat = self.options.heartbeat.unwrap_or_else(|| {
            (Duration::from_millis(u64::from(info.limits.watchdog_ms)) / 4).max(MIN_HEARTBEAT)
        });
        Ok(info)
    }

    fn call(&mut self, request: &Request) -> Result<Uplink, Error> {
        if self.options.reconnect.is_some() {
            return self.call_riding_out(request);
        }
        self.check_session()?;
        self.exchange(request)
    }

    fn call_ack(&mut self, request: &Request, name: &'static str) -> Result<(), Error> {
        match self.call(request)? {
            Uplink::Ack => Ok(()),
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected(name, &other)),
        }
    }

    fn send_heartbeat(&mut self) -> bool {
        self.stats.heartbeats += 1;
        let ok = matches!(self.call(&Request::Heartbeat), Ok(Uplink::Ack));
        if !ok {
            self.stats.heartbeat_failures += 1;
        }
        ok
    }

    /// Waits until `deadline` (transport time) at most, feeding the watchdog and collecting
    /// events; stops early when `stop` matches a queued event (which is then removed).
    fn pump_until(
        &mut self,
        deadline: Duration,
        stop: &mut dyn FnMut(&Event) -> bool,
    ) -> Result<Option<Event>, Error> {
        loop {
            if let Some(index) = self.events.iter().position(&mut *stop) {
                return Ok(self.events.remove(index));
            }
            let now = self.transport.now();
            if now >= deadline {
                return Ok(None);
            }
            self.check_session()?;
            let next_beat = self.last_tx + self.heartbeat;
            if now >= next_beat {
                self.send_heartbeat();
                continue;
            }
            let wait = (deadline.min(next_beat) - now).min(SLEEP_SLICE);
            if self.read_once(wait, None)?.is_some() {
                self.stats.stale_replies += 1;
            }
        }
    }
}

impl<T: Transport> Drop for Inner<T> {
    fn drop(&mut self) {
        if !matches!(self.session, SessionState::Disconnected(_)) {
            // Best effort: one attempt with its reply awaited; errors are ignored.
            self.options.retries = self.options.retries.min(1);
            let _ = self.exchange(&Request::ChannelOff(ChannelSelect::All));
        }
    }
}

impl<T: Transport> Meshworm<T> {
    fn lock(&self) -> MutexGuard<'_, Inner<T>> {
        lock(&self.inner)
    }

    fn call(&self, request: &Request) -> Result<Uplink, Error> {
        self.lock().call(request)
    }

    fn call_ack(&self, request: &Request, name: &'static str) -> Result<(), Error> {
        self.lock().call_ack(request, name)
    }

    /// The hardware the board's thermal protection is built for, read at the handshake
    /// (`GetProvisioning`). Its model is [`crate::thermal::ThermalModel`]: the same code the
    /// board runs, so a host can predict what the board will admit.
    ///
    /// ```
    /// # #[cfg(feature = "sim")] {
    /// use meshworm_driver::{thermal::ThermalModel, Meshworm, SimTransport};
    /// let (transport, _sim) = SimTransport::builtin("paper", 1)?;
    /// let board = Meshworm::builder().transport(transport).open()?;
    /// let model = ThermalModel::new(&board.provisioning())?;
    /// let (ms, _) = model.allowed_on_ms(model.cold(), 1.0, 1.0, 2000);
    /// assert!(ms > 200); // the paper's 200 ms pulse fits from cold
    /// # }
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn provisioning(&self) -> Provisioning {
        self.lock().provisioning
    }

    /// Why the board last reset and how long it has run since (`GetBootInfo`; works even
    /// when the `Booted` event was sent before this host opened the port).
    ///
    /// # Errors
    /// Link errors.
    pub fn boot_info(&self) -> Result<BootInfo, Error> {
        match self.call(&Request::GetBootInfo)? {
            Uplink::BootInfo(info) => Ok(info),
            Uplink::Nack(code) => Err(Error::Refused(code)),
            other => Err(unexpected("GetBootInfo", &other)),
        }
    }

    /// What the board said about itself at the handshake.
    pub fn info(&self) -> BoardInfo {
        self.lock().info
    }

    /// The limits in force as last reported by the board (handshake, `get_limits`, `set_limits`).
    pub fn limits(&self) -> Limits {
        self.lock().limits
    }

    /// The session state.
    pub fn session(&self) -> SessionState {
        self.lock().session.clone()
    }

    /// The transport's clock now (wall time for serial, virtual time for the emulator).
    pub fn now(&self) -> Duration {
        self.lock().transport.now()
    }

    /// Link statistics so far.
    pub fn stats(&self) -> LinkStats {
        self.lock().stats
    }

    /// Runs `f` on the transport (e.g. to point a serial transport at a new path before
    /// [`Meshworm::reconnect`]). The client's lock is held meanwhile.
    pub fn with_transport<R>(&self, f: impl FnOnce(&mut T) -> R) -> R {
        f(&mut self.lock().transport)
    }

    /// Sends any request and returns the board's reply as it came (`Nack`s and `Refused`
    /// included). The typed methods are built on this; use it for raw protocol tests.
    ///
    /// # Errors
    /// [`Error::Timeout`], [`Error::Disconnected`], [`Error::BoardReset`], [`Error::Io`].
    pub fn request(&self, request: &Request) -> Result<Uplink, Error> {
        self.call(request)
    }

    /// Feeds the watchdog now.
    ///
    /// # Errors
    /// As [`Meshworm::request`], and [`Error::Refused`].
    pub fn heartbeat(&self) -> Result<(), Error> {
        let mut inner = self.lock();
        inner.stats.heartbeats += 1;
        inner.call_ack(&Request::Heartbeat, "Heartbeat")
    }

    /// Switches `channel` on for `on` at `duty` (bounded by the board's interlocks).
    ///
    /// # Errors
    /// [`Error::Limit`] when a limit refuses it, naming the limit and what would have been
    /// admitted (max on-time, max duty, cool-down, channel budget, heat budget, the thermal
    /// protection's `Overheat`: a pulse is refused, never shortened), [`Error::Refused`] for
    /// other refusals (`UnknownChannel`, `Busy`, `InvalidArgument`, `EmergencyStopped` …),
    /// [`Error::InvalidArgument`] above 65 535 ms, and link errors.
    pub fn pulse(&self, channel: u8, on: Duration, duty: Duty) -> Result<(), Error> {
        let duration_ms = ms(on, "pulse")?;
        self.call_ack(
            &Request::Pulse(Pulse {
                channel,
                duration_ms,
                duty,
            }),
            "Pulse",
        )
    }

    /// Switches one channel off now (also cancels its pending pulse or closed loop).
    ///
    /// # Errors
    /// [`Error::Refused`] (`UnknownChannel`) and link errors.
    pub fn channel_off(&self, channel: u8) -> Result<(), Error> {
        self.call_ack(
            &Request::ChannelOff(ChannelSelect::One(channel)),
            "ChannelOff",
        )
    }

    /// Switches every channel off now.
    ///
    /// # Errors
    /// Link errors.
    pub fn all_off(&self) -> Result<(), Error> {
        self.call_ack(&Request::ChannelOff(ChannelSelect::All), "ChannelOff")
    }

    /// Starts a gait (paper Fig. 9); see [`crate::gait`] for the short and long wave.
    ///
    /// # Errors
    /// [`Error::Limit`] (max on-time, max duty, channel budget, a schedule inside the
    /// cool-down), [`Error::Refused`] (`InvalidArgument`, `Busy` …) and link errors.
    pub fn start_gait(&self, gait: &Gait) -> Result<(), Error> {
        self.call_ack(&Request::StartGait(*gait), "StartGait")
    }

    /// Stops the running gait and switches its channels off.
    ///
    /// # Errors
    /// Link errors.
    pub fn stop_gait(&self) -> Result<(), Error> {
        self.call_ack(&Request::StopGait, "StopGait")
    }

    /// Reads `count` hall channels from `first`.
    ///
    /// # Errors
    /// [`Error::Refused`] (`UnknownChannel`, `InvalidArgument`) and link errors.
    pub fn read_sensors(&self, first: u8, count: u8) -> Result<Sensors, Error> {
        match self.call(&Request::ReadSensors(SensorWindow { first, count }))? {
            Uplink::Sensors(sensors) => Ok(sensors),
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected("ReadSensors", &other)),
        }
    }

    /// Reads one hall channel.
    ///
    /// # Errors
    /// As [`Meshworm::read_sensors`].
    pub fn read_sensor(&self, channel: u8) -> Result<u16, Error> {
        let sensors = self.read_sensors(channel, 1)?;
        sensors.counts.as_slice().first().copied().ok_or_else(|| {
            Error::Protocol(ProtocolError::UnexpectedReply {
                request: "ReadSensors",
                reply: "no reading in the reply".into(),
            })
        })
    }

    /// Subscribes to periodic telemetry (replaces any earlier subscription).
    ///
    /// # Errors
    /// [`Error::Refused`] (`InvalidArgument`, `UnknownChannel`) and link errors.
    pub fn subscribe(&self, subscription: &Subscription) -> Result<(), Error> {
        self.call_ack(&Request::Subscribe(*subscription), "Subscribe")
    }

    /// Stops telemetry.
    ///
    /// # Errors
    /// Link errors.
    pub fn unsubscribe(&self) -> Result<(), Error> {
        self.call_ack(&Request::Unsubscribe, "Unsubscribe")
    }

    /// Runs a closed-loop pulse and waits (feeding the watchdog) for its `ClosedLoopDone`
    /// event, which it returns (and removes from the event queue).
    ///
    /// # Errors
    /// [`Error::Limit`] / [`Error::Refused`] if the board refuses to start it (a closed loop
    /// with any thermal headroom starts, and is cut at the last admissible tick with a
    /// `SafetyTrip`), link errors, and [`Error::Timeout`] if the event does not come within
    /// `max_on_ms` plus one request timeout per retry.
    pub fn closed_loop_pulse(&self, pulse: &ClosedLoopPulse) -> Result<ClosedLoopDone, Error> {
        let mut inner = self.lock();
        inner.call_ack(&Request::ClosedLoopPulse(*pulse), "ClosedLoopPulse")?;
        let grace = inner.options.timeout * (inner.options.retries + 1);
        let start = inner.transport.now();
        let deadline = start + Duration::from_millis(u64::from(pulse.max_on_ms)) + grace;
        let channel = pulse.channel;
        drop(inner);
        // a session ridden out meanwhile (reconnect policy) ended the closed loop
        let found = self.wait_until(deadline, &mut |e| {
            matches!(e, Event::ClosedLoopDone(d) if d.channel == channel)
                || matches!(e, Event::Reconnected(gap) if gap.lost_at >= start)
        })?;
        match found {
            Some(Event::ClosedLoopDone(done)) => Ok(done),
            Some(Event::Reconnected(gap)) => {
                // the application sees the event too
                self.lock()
                    .events
                    .push_front(Event::Reconnected(gap.clone()));
                Err(Error::Interrupted(Box::new(gap)))
            }
            _ => {
                let waited = self.now().saturating_sub(start);
                Err(Error::Timeout {
                    seq: self.lock().next_seq.wrapping_sub(1),
                    waited,
                    attempts: 1,
                })
            }
        }
    }

    /// Reads the limits in force.
    ///
    /// # Errors
    /// Link errors.
    pub fn get_limits(&self) -> Result<Limits, Error> {
        let mut inner = self.lock();
        match inner.call(&Request::GetLimits)? {
            Uplink::Limits(limits) => {
                inner.limits = limits;
                Ok(limits)
            }
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected("GetLimits", &other)),
        }
    }

    /// Lowers the safety limits; returns the limits now in force.
    ///
    /// # Errors
    /// [`Error::Limit`]`(LimitExceeded)` past a hard cap (naming the first field above its cap
    /// and the cap), [`Error::Refused`]`(Busy)` below what is running now, and link errors.
    pub fn set_limits(&self, limits: &Limits) -> Result<Limits, Error> {
        let mut inner = self.lock();
        match inner.call(&Request::SetLimits(*limits))? {
            Uplink::Limits(limits) => {
                inner.limits = limits;
                let watchdog = Duration::from_millis(u64::from(limits.watchdog_ms));
                if inner.options.heartbeat.is_none() {
                    inner.heartbeat = (watchdog / 4).max(MIN_HEARTBEAT);
                }
                Ok(limits)
            }
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected("SetLimits", &other)),
        }
    }

    /// Every channel off, gait stopped, closed loops aborted; latched on the board until the
    /// next `Hello` ([`Meshworm::reconnect`]).
    ///
    /// # Errors
    /// Link errors.
    pub fn emergency_stop(&self) -> Result<(), Error> {
        self.call_ack(&Request::EmergencyStop, "EmergencyStop")
    }

    /// Reads the board's counters.
    ///
    /// # Errors
    /// Link errors.
    pub fn counters(&self) -> Result<Counters, Error> {
        match self.call(&Request::GetCounters)? {
            Uplink::Counters(counters) => Ok(counters),
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected("GetCounters", &other)),
        }
    }

    /// Waits `duration` in the transport's time (virtual on the emulator, wall on a board),
    /// feeding the watchdog and collecting telemetry and events.
    ///
    /// # Errors
    /// Link errors, and [`Error::BoardReset`] if the board reset meanwhile.
    pub fn sleep(&self, duration: Duration) -> Result<(), Error> {
        let deadline = self.now() + duration;
        self.wait_until(deadline, &mut |_| false).map(|_| ())
    }

    /// Waits at most `timeout` (transport time) for an event matching `matches`, feeding the
    /// watchdog meanwhile; returns it (removed from the queue), or `None` on timeout. Events
    /// already queued are considered first.
    ///
    /// # Errors
    /// Link errors, and [`Error::BoardReset`].
    pub fn wait_event(
        &self,
        timeout: Duration,
        mut matches: impl FnMut(&Event) -> bool,
    ) -> Result<Option<Event>, Error> {
        let deadline = self.now() + timeout;
        self.wait_until(deadline, &mut matches)
    }

    fn wait_until(
        &self,
        deadline: Duration,
        matches: &mut dyn FnMut(&Event) -> bool,
    ) -> Result<Option<Event>, Error> {
        loop {
            // Slices keep other handles (facade objects, the heartbeat thread) responsive.
            let mut inner = self.lock();
            let now = inner.transport.now();
            let slice_end = deadline.min(now + SLEEP_SLICE);
            match inner.pump_until(slice_end, matches) {
                Ok(Some(event)) => return Ok(Some(event)),
                Ok(None) => {}
                // the reconnect policy rides it out (or gives up with the error)
                Err(lost) if inner.rides_out(&lost) => {
                    inner.ride_out(lost)?;
                    continue;
                }
                Err(e) => return Err(e),
            }
            if inner.transport.now() >= deadline {
                return Ok(None);
            }
        }
    }

    /// Reads whatever the board has sent by now without waiting (events and telemetry).
    ///
    /// # Errors
    /// Link errors.
    pub fn poll(&self) -> Result<(), Error> {
        let mut inner = self.lock();
        if inner.read_once(Duration::ZERO, None)?.is_some() {
            inner.stats.stale_replies += 1;
        }
        Ok(())
    }

    /// Takes every queued event.
    pub fn take_events(&self) -> Vec<Event> {
        self.lock().events.drain(..).collect()
    }

    /// Takes the oldest queued event.
    pub fn next_event(&self) -> Option<Event> {
        self.lock().events.pop_front()
    }

    /// Takes every buffered telemetry frame, oldest first.
    pub fn take_telemetry(&self) -> Vec<Telemetry> {
        self.lock().telemetry.drain(..).collect()
    }

    /// Telemetry frames the host dropped because its ring was full (the board's own drops are
    /// in [`Telemetry::dropped`] and [`Counters::telemetry_dropped`]).
    pub fn telemetry_dropped(&self) -> u64 {
        self.lock().telemetry_dropped
    }

    /// Re-opens the transport if it was disconnected, then handshakes again. Works after a
    /// disconnect, a board reset, or on an open session (a fresh `Hello` also clears an
    /// emergency stop).
    ///
    /// # Errors
    /// As [`Builder::open`].
    pub fn reconnect(&self) -> Result<BoardInfo, ConnectError> {
        let mut inner = self.lock();
        if matches!(inner.session, SessionState::Disconnected(_)) {
            inner.transport.reopen()?;
        }
        let result = inner.handshake();
        if let Err(ConnectError::Transport(TransportError::Disconnected(why))) = &result {
            inner.session = SessionState::Disconnected(why.clone());
        }
        if result.is_ok() {
            // a Hello the application asked for: its earlier limits and subscription are gone
            // on purpose, so the reconnect policy does not put them back later
            inner.recovery.forget_settings();
        }
        result
    }

    /// Switches every channel off and closes this handle (the session ends when the last
    /// handle is dropped).
    ///
    /// # Errors
    /// Link errors from the final `ChannelOff(All)`.
    pub fn close(self) -> Result<(), Error> {
        self.all_off()
    }
}
