//! The emulated board: the real [`meshworm_firmware::Firmware`] core, unchanged, on emulated
//! MOSFET gates, hall-sensor ADC, UART and clock, driving the physics [`World`] in virtual time.
//!
//! # How the board runs
//!
//! Virtual time is an integer count of nanoseconds ([`VirtualTime`]). The firmware runs at two
//! kinds of instants, as on the real board:
//!
//! * **Frame received** (the UART RX interrupt and the main loop that drains it): when a host
//!   frame is complete — on an unpaced line at the instant [`Sim::write_uart`] is called, on a
//!   paced line at the arrival of the frame's delimiter byte — the board advances the physics
//!   exactly to that instant with the gates as they were, calls `Firmware::receive` with
//!   `Millis(⌊now in ms⌋)` and at once drains the firmware's transmit queue into the board →
//!   host UART (on a paced line the bytes still leave at the line rate) and reads the gates
//!   back. A gate switched by that frame switches *at that instant* in the physics. An
//!   unpaced request/reply exchange therefore costs no virtual time at all.
//! * **Firmware ticks** (the 1 kHz timer): time-driven work — pulse ends, gait slots,
//!   closed-loop sampling, telemetry, the link watchdog — runs in `Firmware::poll` at whole
//!   millisecond ticks, at the tick of the firmware's `next_deadline()`. Bytes of a frame
//!   still arriving on a paced line are handed over at the first tick at or after their
//!   arrival (the firmware buffers them until the delimiter).
//!
//! The firmware's clock is monotonic: a receive inside millisecond *k* sees `Millis(k)`, the
//! same value as the tick at *k* (before or after it), and the next poll comes at tick *k + 1*
//! or later. Between firmware calls the gate duties are constant and the physics is
//! integrated over the interval in one `World::advance` call, so physics steps land exactly on
//! switching instants. Idle ticks are skipped: the next event is the earliest of the next
//! frame delimiter's arrival, the first tick after a partial frame's arrival, the firmware's
//! `next_deadline()`, a pending transmit backlog, a recorder sample and the end of the run.
//!
//! ## Edge timing: within one tick of the schedule
//!
//! Because a frame is handled when it arrives and the firmware's clock counts whole
//! milliseconds, an *on* edge caused by a request lands at the frame's arrival instant, while
//! the matching *off* edge (a time-driven deadline) lands on a whole tick. A `Pulse` of 200 ms
//! whose frame completes at t = 12.4 ms switches on at 12.4 ms (firmware time 12) and off at
//! the poll at 212 ms: 199.6 ms on. Every request-caused on-time is therefore within one
//! firmware tick (1 ms) *short* of the requested duration, never longer — exactly as on the
//! ATmega88PA, whose RX interrupt is not aligned to its 1 ms timer. Edges the firmware
//! schedules itself (gait slots, pulse ends, watchdog and safety cut-offs) stay on whole ticks.
//!
//! # Hardware emulation choices
//!
//! * **Gates**: [`Gate`] implements `embedded_hal::pwm::SetDutyCycle` with a top count of
//!   [`PWM_TOP`]; the board reads the duties back through `Firmware::gates()` after each call.
//! * **ADC**: [`Adc`] implements the firmware's `HallAdc` and samples `World::hall_counts` *at
//!   the moment of the read*: it holds the world behind `Arc<Mutex<World>>`. The board never
//!   holds that lock while it calls the firmware (the lock is taken only inside `Adc::read`
//!   during firmware calls, and by the board itself between them), so there is no deadlock, and
//!   [`Sim`] is `Send`.
//! * **UART**: see [`crate::uart`]. A host frame reaches the firmware when its delimiter
//!   arrives (see above). Board bytes leave at the line's pace; if the line cannot take the
//!   whole queue before the next tick the board comes back at that tick to take more (the
//!   UART's TX interrupt), so a slow line backs up into the firmware's own queue exactly as on
//!   the real board.
//! * **Channel count**: the firmware's channel count is a const generic; the scene's channel
//!   count picks the smallest of N = 8, 32, 128, 256 that fits. Gates beyond the scene's
//!   channels are unconnected.
//!
//! # Example: a Hello exchange on the pins-only scene
//!
//! ```
//! use std::time::Duration;
//! use meshworm_protocol::{encode_frame, Decoder, Hello, Request, Uplink, PROTOCOL_VERSION,
//!     REQUEST_FRAME_MAX, SCHEMA_HASH, UPLINK_FRAME_MAX};
//! use meshworm_sim::{scene::Scene, Sim};
//!
//! let scene = Scene::builtin("pins-only")?;
//! let mut sim = Sim::new(&scene, 1)?;
//! let mut frame = [0u8; REQUEST_FRAME_MAX];
//! let hello = Request::Hello(Hello { protocol_version: PROTOCOL_VERSION, schema_hash: SCHEMA_HASH });
//! let n = encode_frame(7, &hello, &mut frame)?;
//! sim.write_uart(&frame[..n]);
//! sim.advance(Duration::from_millis(20))?;
//!
//! let mut bytes = [0u8; 256];
//! let got = sim.read_uart(&mut bytes);
//! let mut decoder = Decoder::<UPLINK_FRAME_MAX>::new();
//! let mut reply = None;
//! for &b in &bytes[..got] {
//!     if let Some(Ok(envelope)) = decoder.push::<Uplink>(b) {
//!         if envelope.seq == 7 { reply = Some(envelope.body); }
//!     }
//! }
//! assert!(matches!(reply, Some(Uplink::HelloReply(_))));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use meshworm_firmware::{Config, Firmware, HallAdc, Millis};
use meshworm_protocol::{Counters, ResetCause};

use crate::camera::{Camera, CameraFrame, CameraSpec, MAX_QUEUED_FRAMES};
use crate::clock::{NS_PER_TICK, VirtualTime, deadline_tick, firmware_millis};
use crate::physics::{PhysicsError, Truth, World};
use crate::scene::Scene;
use crate::uart::UartLine;

/// Top count of the emulated PWM timers: a duty of `PWM_TOP` is fully on.
pub const PWM_TOP: u16 = 1000;

/// The largest channel count the board can be built with.
pub const MAX_CHANNELS: usize = 256;

/// Longest stretch the board integrates the physics in one `World::advance` call when nothing
/// happens (keeps a long idle advance responsive for [`Sim::advance_until`] conditions).
const IDLE_CHUNK_NS: u64 = 10 * NS_PER_TICK;

/// Most bytes taken from the firmware's transmit queue in one go.
const TX_CHUNK: usize = 256;

/// Why the emulated board could not be built or run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The physics model reported an error (a model violation, not a rounding overshoot).
    #[error("physics: {0}")]
    Physics(#[from] PhysicsError),
    /// The scene asks for more MOSFET channels than any firmware build supports.
    #[error("scene has {channels} channels; the board supports at most {MAX_CHANNELS}")]
    TooManyChannels {
        /// Channels the scene asked for.
        channels: usize,
    },
    /// The scene asks for more hall channels than the firmware can address.
    #[error("scene has {adc_channels} ADC channels; the board supports at most {MAX_CHANNELS}")]
    TooManyAdcChannels {
        /// ADC channels the scene asked for.
        adc_channels: usize,
    },
    /// No provisioning can protect the scene's hardware (a scene built in code; files are
    /// refused when loaded).
    #[error("scene field `{field}`: {message}")]
    Unprotectable {
        /// The field.
        field: String,
        /// Why.
        message: String,
    },
}

/// An emulated MOSFET gate driven by a PWM output: the board reads its duty after each firmware
/// call.
///
/// ```
/// use embedded_hal::pwm::SetDutyCycle;
/// use meshworm_sim::board::{Gate, PWM_TOP};
/// let mut gate = Gate::default();
/// gate.set_duty_cycle_fraction(1, 2).unwrap();
/// assert_eq!(gate.duty(), PWM_TOP / 2);
/// assert_eq!(gate.fraction(), 0.5);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Gate {
    duty: u16,
}

impl Gate {
    /// The duty now, in counts of [`PWM_TOP`].
    pub fn duty(&self) -> u16 {
        self.duty
    }

    /// The duty now as a fraction in [0, 1].
    pub fn fraction(&self) -> f64 {
        f64::from(self.duty.min(PWM_TOP)) / f64::from(PWM_TOP)
    }
}

impl embedded_hal::pwm::ErrorType for Gate {
    type Error = core::convert::Infallible;
}

impl embedded_hal::pwm::SetDutyCycle for Gate {
    fn max_duty_cycle(&self) -> u16 {
        PWM_TOP
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> {
        self.duty = duty.min(PWM_TOP);
        Ok(())
    }
}

/// Why an emulated ADC read failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum AdcError {
    /// The channel is not wired on this board.
    #[error("ADC channel {channel} is not wired (board has {channels})")]
    NoSuchChannel {
        /// Channel asked for.
        channel: u8,
        /// Channels wired.
        channels: usize,
    },
}

/// The emulated 10-bit hall-sensor ADC: each read samples the world at that instant.
#[derive(Debug, Clone)]
pub struct Adc {
    world: Arc<Mutex<World>>,
    channels: usize,
}

impl HallAdc for Adc {
    type Error = AdcError;

    fn read(&mut self, channel: u8) -> Result<u16, Self::Error> {
        if usize::from(channel) >= self.channels {
            return Err(AdcError::NoSuchChannel {
                channel,
                channels: self.channels,
            });
        }
        Ok(lock(&self.world).hall_counts(usize::from(channel)))
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// One gate switching edge, for the gate history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateEdge {
    /// When (virtual time since power-on).
    pub time: Duration,
    /// Which channel.
    pub channel: usize,
    /// The duty from then on, in [0, 1].
    pub duty: f64,
}

/// Statistics of the gate history, for interlock tests.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GateStats {
    /// Longest single on-time observed per channel (a channel still on counts up to now).
    pub max_on: Vec<Duration>,
    /// Most channels on at the same time.
    pub max_channels_on: usize,
    /// On-edges per channel.
    pub pulses: Vec<u32>,
    /// ∫ duty dt per channel: full-duty-equivalent on-time (mean power ∝ duty under PWM).
    pub full_duty_equivalent: Vec<Duration>,
}

/// One recorder sample.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The ground truth at the sample instant.
    pub truth: Truth,
    /// The gate duties at the sample instant.
    pub duties: Vec<f64>,
}

/// Ground truth sampled at a fixed virtual-time interval, plus peaks seen at the samples.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Sampling interval.
    pub interval: Duration,
    /// The samples, in time order (the first at the instant recording started).
    pub samples: Vec<Sample>,
    /// Hottest coil temperature seen at any sample (°C).
    pub peak_coil_temperature_c: f64,
    /// Hottest mesh contact temperature seen at any sample (°C).
    pub peak_mesh_temperature_c: f64,
}

/// What the event loop watches besides the firmware's own events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Watch {
    /// Nothing: run to the end.
    None,
    /// A caller's condition: board → host arrivals are events, and at least every
    /// [`IDLE_CHUNK_NS`].
    Condition,
    /// Board → host bytes available: arrivals are events.
    Uart,
}

/// The firmware instantiations the board can run (the channel count is a const generic).
enum Core {
    N8(Box<Firmware<Gate, Adc, 8>>),
    N32(Box<Firmware<Gate, Adc, 32>>),
    N128(Box<Firmware<Gate, Adc, 128>>),
    N256(Box<Firmware<Gate, Adc, 256>>),
}

macro_rules! with_core {
    ($core:expr, $fw:ident => $body:expr) => {
        match $core {
            Core::N8($fw) => $body,
            Core::N32($fw) => $body,
            Core::N128($fw) => $body,
            Core::N256($fw) => $body,
        }
    };
}

impl Core {
    fn new(
        scene: &Scene,
        config: Config,
        adc: Adc,
        now: Millis,
        cause: ResetCause,
    ) -> Result<Core, SimError> {
        let channels = scene.board.channels;
        Ok(if channels <= 8 {
            Core::N8(Box::new(Firmware::new(
                [Gate::default(); 8],
                adc,
                config,
                now,
                cause,
            )))
        } else if channels <= 32 {
            Core::N32(Box::new(Firmware::new(
                [Gate::default(); 32],
                adc,
                config,
                now,
                cause,
            )))
        } else if channels <= 128 {
            Core::N128(Box::new(Firmware::new(
                [Gate::default(); 128],
                adc,
                config,
                now,
                cause,
            )))
        } else if channels <= MAX_CHANNELS {
            Core::N256(Box::new(Firmware::new(
                [Gate::default(); 256],
                adc,
                config,
                now,
                cause,
            )))
        } else {
            return Err(SimError::TooManyChannels { channels });
        })
    }

    fn receive(&mut self, now: Millis, bytes: &[u8]) {
        with_core!(self, fw => fw.receive(now, bytes));
    }

    fn poll(&mut self, now: Millis) {
        with_core!(self, fw => fw.poll(now));
    }

    fn transmit(&mut self, out: &mut [u8]) -> usize {
        with_core!(self, fw => fw.transmit(out))
    }

    fn next_deadline(&self) -> Option<Millis> {
        with_core!(self, fw => fw.next_deadline())
    }

    fn tx_pending(&self) -> usize {
        with_core!(self, fw => fw.tx_pending())
    }

    fn counters(&self) -> Counters {
        with_core!(self, fw => fw.counters())
    }

    fn gates(&self) -> &[Gate] {
        with_core!(self, fw => fw.gates().as_slice())
    }

    fn thermal_bounds_c(&self, channel: u8, now: Millis) -> Option<(f64, f64)> {
        with_core!(self, fw => fw.thermal_bounds_c(channel, now))
    }
}

/// The firmware configuration for a scene: [`Config::ATMEGA88PA`] (the 8-channel board's caps,
/// limits and heat time constant) provisioned for the scene's coil ([`crate::provision`]),
/// with the scene's `BoardSpec` overrides applied — its hall channel count, its supply budget
/// (`max_channels_on`, as cap and boot limit: a bigger supply for a longer worm), and, if the
/// scene sets them, the optional I²t heat budget (as cap and boot limit) and its leak time
/// constant (default: the wire's own, C/G). Every other limit is the ATmega88PA default.
///
/// ```
/// let scene = meshworm_sim::scene::Scene::builtin("paper")?;
/// let config = meshworm_sim::board::firmware_config(&scene);
/// assert_eq!(config.provisioning.drive_current_ma, 400);
/// # Ok::<(), meshworm_sim::scene::SceneError>(())
/// ```
pub fn firmware_config(scene: &Scene) -> Config {
    let spec = &scene.board;
    let mut config =
        Config::ATMEGA88PA.with_adc_channels(u8::try_from(spec.adc_channels).unwrap_or(u8::MAX));
    // a loaded scene was checked, so this is Ok; a scene built by hand that fails keeps the
    // default provisioning and is refused by Sim::new
    if let Ok(Some(p)) = crate::provision::provisioning(scene) {
        config = config.with_provisioning(p);
        let tau_ms =
            f64::from(p.heat_capacity_uj_per_k) / f64::from(p.conductance_uw_per_k.max(1)) * 1000.0;
        config = config.with_heat_time_constant_ms(tau_ms.round().clamp(1.0, 65535.0) as u16);
    }
    if let Some(max_on) = spec.max_channels_on {
        config = config.with_max_channels_on(max_on);
    }
    if let Some(budget) = spec.heat_budget_ms {
        let mut caps = config.caps;
        let mut limits = config.limits;
        caps.heat_budget_ms = budget;
        limits.heat_budget_ms = budget;
        config = config.with_caps(caps).with_limits(limits);
    }
    if let Some(tau) = spec.heat_tau_ms {
        config = config.with_heat_time_constant_ms(tau.max(1));
    }
    config
}

/// The emulated board: firmware core + emulated peripherals + physics, in virtual time.
///
/// See the [module documentation](self) for how it runs and an example.
pub struct Sim {
    scene: Scene,
    config: Config,
    seed: u64,
    world: Arc<Mutex<World>>,
    core: Core,
    now: VirtualTime,
    /// The firmware's clock (whole ms) at its last call, `receive` or `poll`: the board never
    /// polls again at or before it.
    last_tick: u64,
    /// Whether the firmware may still have bytes queued that the line could not take.
    tx_backlog: bool,
    host_to_board: UartLine,
    board_to_host: UartLine,
    rx_scratch: Vec<u8>,
    tx_scratch: Box<[u8; TX_CHUNK]>,
    channels: usize,
    duties: Vec<f64>,
    on_since: Vec<Option<u64>>,
    stats: GateStats,
    history: Option<Vec<GateEdge>>,
    recording: Option<Recording>,
    next_sample: Option<VirtualTime>,
    link_cut: bool,
    resets: u32,
    camera: Option<Camera>,
    camera_frames: VecDeque<CameraFrame>,
    camera_dropped: u64,
}

impl std::fmt::Debug for Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sim")
            .field("scene", &self.scene.name)
            .field("seed", &self.seed)
            .field("now", &self.now)
            .field("channels", &self.channels)
            .field("duties", &self.duties)
            .finish_non_exhaustive()
    }
}

impl Sim {
    /// Builds the board for `scene` with noise seed `seed` and powers it on at virtual time 0
    /// (the firmware boots with [`ResetCause::PowerOn`] and queues its `Booted` event).
    ///
    /// ```
    /// let scene = meshworm_sim::scene::Scene::builtin("pins-only")?;
    /// let sim = meshworm_sim::Sim::new(&scene, 42)?;
    /// assert_eq!(sim.now(), std::time::Duration::ZERO);
    /// assert!(sim.gate_duties().iter().all(|&d| d == 0.0));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(scene: &Scene, seed: u64) -> Result<Sim, SimError> {
        let config = firmware_config(scene);
        if let Err((field, message)) = crate::provision::check(scene) {
            return Err(SimError::Unprotectable { field, message });
        }
        Sim::with_config(scene, seed, config)
    }

    /// **For tests only**: the board of [`Sim::new`] with its thermal protection disabled (its
    /// wire limit raised to 3276.7 °C and no mesh model: [`crate::provision::unprotected`]),
    /// to show what the damage report in [`Sim::truth`] says when a coil overheats. Never use
    /// it to run a real experiment.
    ///
    /// # Errors
    /// As [`Sim::new`].
    pub fn without_thermal_protection(scene: &Scene, seed: u64) -> Result<Sim, SimError> {
        let config = firmware_config(scene);
        let config = config.with_provisioning(crate::provision::unprotected(config.provisioning));
        Sim::with_config(scene, seed, config)
    }

    /// The firmware configuration the board runs (its caps, limits and provisioning).
    pub fn firmware_config(&self) -> &Config {
        &self.config
    }

    fn with_config(scene: &Scene, seed: u64, config: Config) -> Result<Sim, SimError> {
        let channels = scene.board.channels;
        if channels > MAX_CHANNELS {
            return Err(SimError::TooManyChannels { channels });
        }
        if scene.board.adc_channels > MAX_CHANNELS {
            return Err(SimError::TooManyAdcChannels {
                adc_channels: scene.board.adc_channels,
            });
        }
        let world = Arc::new(Mutex::new(World::new(scene, seed)?));
        let adc = Adc {
            world: Arc::clone(&world),
            channels: scene.board.adc_channels,
        };
        // coils warmer than the ambient at the start: the firmware boots as after a brown-out
        // (a power-on would take them to be cold)
        let warm = scene
            .environment
            .initial_temperature_c
            .is_some_and(|t| t > scene.environment.ambient_c);
        let cause = if warm {
            ResetCause::BrownOut
        } else {
            ResetCause::PowerOn
        };
        let core = Core::new(scene, config, adc, Millis(0), cause)?;
        let mut sim = Sim {
            scene: scene.clone(),
            config,
            seed,
            world,
            core,
            now: VirtualTime::ZERO,
            last_tick: 0,
            tx_backlog: false,
            host_to_board: UartLine::new(scene.board.baud),
            board_to_host: UartLine::new(scene.board.baud),
            rx_scratch: Vec::with_capacity(1024),
            tx_scratch: Box::new([0; TX_CHUNK]),
            channels,
            duties: vec![0.0; channels],
            on_since: vec![None; channels],
            stats: GateStats {
                max_on: vec![Duration::ZERO; channels],
                max_channels_on: 0,
                pulses: vec![0; channels],
                full_duty_equivalent: vec![Duration::ZERO; channels],
            },
            history: None,
            recording: None,
            next_sample: None,
            link_cut: false,
            resets: 0,
            camera: None,
            camera_frames: VecDeque::new(),
            camera_dropped: 0,
        };
        sim.run_firmware();
        Ok(sim)
    }

    /// The scene this board was built from.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The noise seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Virtual time since power-on.
    pub fn now(&self) -> Duration {
        self.now.as_duration()
    }

    /// Virtual time since power-on as a [`VirtualTime`].
    pub fn virtual_time(&self) -> VirtualTime {
        self.now
    }

    /// Number of MOSFET channels wired (the scene's channel count).
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The firmware build's channel count (the const generic N: 8, 32, 128 or 256).
    pub fn firmware_channels(&self) -> usize {
        self.core.gates().len()
    }

    /// Host → board: queue bytes on the UART at the current virtual time. On an unpaced line
    /// they arrive at once: the firmware receives them now, and its reply is ready to
    /// [`Sim::read_uart`] without any virtual time passing. On a paced line they arrive one byte
    /// time (10 bits) after another, and the firmware takes a frame when its delimiter arrives
    /// (see the [module documentation](self)). Dropped while the link is cut.
    ///
    /// ```
    /// use meshworm_protocol::{encode_frame, Request, REQUEST_FRAME_MAX};
    /// let scene = meshworm_sim::scene::Scene::builtin("pins-only")?;
    /// let mut sim = meshworm_sim::Sim::new(&scene, 0)?;
    /// sim.advance(std::time::Duration::from_micros(2500))?;
    /// let mut sink = [0u8; 256];
    /// sim.read_uart(&mut sink); // the Booted event
    /// let mut frame = [0u8; REQUEST_FRAME_MAX];
    /// let n = encode_frame(1, &Request::Heartbeat, &mut frame)?;
    /// let before = sim.now();
    /// sim.write_uart(&frame[..n]);
    /// assert!(sim.uart_available() > 0); // the reply (a Nack: no session yet), at once
    /// assert_eq!(sim.now(), before);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn write_uart(&mut self, bytes: &[u8]) {
        if self.link_cut || bytes.is_empty() {
            return;
        }
        self.host_to_board.write(self.now.ns(), bytes);
        if self.host_to_board.byte_time_ns().is_none() {
            // unpaced: every byte has arrived at this instant (the physics is already here)
            self.run_firmware();
        }
    }

    /// When the next thing a host could observe on the link happens, as virtual time since
    /// power-on: the next board → host byte arrival or the arrival of the next host frame's
    /// delimiter (after which the firmware answers). `None` if neither is in flight. For a
    /// server pacing the board to a wall clock: it needs to look again no later than this.
    ///
    /// ```
    /// let scene = meshworm_sim::scene::Scene::builtin("pins-only")?;
    /// let sim = meshworm_sim::Sim::new(&scene, 0)?;
    /// // the Booted event is on the (unpaced) line already: nothing *later* is in flight
    /// assert_eq!(sim.next_link_event(), None);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn next_link_event(&self) -> Option<Duration> {
        let now = self.now.ns();
        let out = self.board_to_host.next_arrival_after(now);
        let rx = self.host_to_board.delimiter_arrival_ns();
        match (out, rx) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
        .map(Duration::from_nanos)
    }

    /// Board → host: moves the bytes that have arrived by now into `out`; returns how many.
    pub fn read_uart(&mut self, out: &mut [u8]) -> usize {
        self.board_to_host.read_arrived(self.now.ns(), out)
    }

    /// Board → host bytes that have arrived and not been read.
    pub fn uart_available(&self) -> usize {
        self.board_to_host.arrived(self.now.ns())
    }

    /// Cuts (`true`) or restores (`false`) the serial link: while cut, bytes in both directions
    /// are lost (those already in flight too).
    pub fn set_link_cut(&mut self, cut: bool) {
        if cut && !self.link_cut {
            self.host_to_board.clear(self.now.ns());
            self.board_to_host.clear(self.now.ns());
        }
        self.link_cut = cut;
    }

    /// Whether the link is cut.
    pub fn link_cut(&self) -> bool {
        self.link_cut
    }

    /// Advances virtual time by `dt`, running the firmware and the physics.
    ///
    /// ```
    /// let scene = meshworm_sim::scene::Scene::builtin("pins-only")?;
    /// let mut sim = meshworm_sim::Sim::new(&scene, 0)?;
    /// sim.advance(std::time::Duration::from_millis(1500))?;
    /// assert_eq!(sim.now(), std::time::Duration::from_millis(1500));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn advance(&mut self, dt: Duration) -> Result<(), SimError> {
        let end = self.now.saturating_add(dt);
        self.run(end, Watch::None, &mut |_| false).map(|_| ())
    }

    /// Advances virtual time until `cond` holds or `limit` (a duration from now) has elapsed.
    /// `cond` is checked now, after every event (firmware tick, board → host byte arrival,
    /// recorder sample) and at least every 10 ms of virtual time. Returns whether `cond` held.
    ///
    /// ```
    /// let scene = meshworm_sim::scene::Scene::builtin("pins-only")?;
    /// let mut sim = meshworm_sim::Sim::new(&scene, 0)?;
    /// // the Booted event is on the wire after power-on
    /// let got = sim.advance_until(std::time::Duration::from_secs(1), |s| s.uart_available() > 0)?;
    /// assert!(got);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn advance_until(
        &mut self,
        limit: Duration,
        mut cond: impl FnMut(&Sim) -> bool,
    ) -> Result<bool, SimError> {
        let end = self.now.saturating_add(limit);
        self.run(end, Watch::Condition, &mut cond)
    }

    /// Advances virtual time until board → host bytes are available to [`Sim::read_uart`] or
    /// `limit` has elapsed; returns whether bytes are available. Purely event-driven (it stops
    /// exactly at the arrival of the first byte), so idle stretches cost one physics call.
    ///
    /// ```
    /// let scene = meshworm_sim::scene::Scene::builtin("pins-only")?;
    /// let mut sim = meshworm_sim::Sim::new(&scene, 0)?;
    /// assert!(sim.advance_until_uart(std::time::Duration::from_millis(10))?); // Booted
    /// let mut buf = [0u8; 64];
    /// assert!(sim.read_uart(&mut buf) > 0);
    /// assert!(!sim.advance_until_uart(std::time::Duration::from_millis(500))?);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn advance_until_uart(&mut self, limit: Duration) -> Result<bool, SimError> {
        let end = self.now.saturating_add(limit);
        self.run(end, Watch::Uart, &mut |s| s.uart_available() > 0)
    }

    /// The event loop.
    fn run(
        &mut self,
        end: VirtualTime,
        watch: Watch,
        cond: &mut dyn FnMut(&Sim) -> bool,
    ) -> Result<bool, SimError> {
        let check = watch != Watch::None;
        if check && cond(self) {
            return Ok(true);
        }
        while self.now < end {
            let next = self.next_event(end, watch);
            if next > self.now {
                let until = next.seconds();
                lock(&self.world).advance(until, &self.duties)?;
                self.account_gates(next);
                self.now = next;
            }
            if self.firmware_due() {
                self.run_firmware();
            }
            if let Some(t) = self.next_sample
                && t <= self.now
            {
                self.take_sample();
            }
            self.take_camera_frame();
            if check && cond(self) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The earliest instant something happens, capped at `end`.
    fn next_event(&self, end: VirtualTime, watch: Watch) -> VirtualTime {
        let now = self.now.ns();
        let first_free_tick = self.last_tick + 1;
        let mut next = end.ns();
        if watch == Watch::Condition {
            next = next.min(now.saturating_add(IDLE_CHUNK_NS));
        }
        if watch != Watch::None
            && let Some(t) = self.board_to_host.next_arrival_after(now)
        {
            next = next.min(t);
        }
        // a poll runs at a whole tick after the firmware's last call, never in the past
        let first_free_tick = first_free_tick.max(self.now.tick_ceil());
        if let Some(t) = self.host_to_board.delimiter_arrival_ns() {
            // a complete frame: the firmware takes it at once
            next = next.min(t);
        }
        if let Some(t) = self.host_to_board.front_arrival_ns() {
            let tick = t.div_ceil(NS_PER_TICK).max(first_free_tick);
            next = next.min(tick.saturating_mul(NS_PER_TICK));
        }
        if let Some(Millis(d)) = self.core.next_deadline() {
            let tick = deadline_tick(self.last_tick, d).max(first_free_tick);
            next = next.min(tick.saturating_mul(NS_PER_TICK));
        }
        if self.tx_backlog {
            next = next.min(first_free_tick.saturating_mul(NS_PER_TICK));
        }
        if let Some(t) = self.next_sample {
            next = next.min(t.ns());
        }
        if let Some(camera) = &self.camera {
            next = next.min(u64::try_from(camera.next_time().as_nanos()).unwrap_or(u64::MAX));
        }
        VirtualTime::from_ns(next.max(now))
    }

    fn tick_due(&self, tick: u64) -> bool {
        let tick_ns = tick.saturating_mul(NS_PER_TICK);
        self.tx_backlog
            || self
                .host_to_board
                .front_arrival_ns()
                .is_some_and(|t| t <= tick_ns)
            || self
                .core
                .next_deadline()
                .is_some_and(|Millis(d)| deadline_tick(self.last_tick, d) <= tick)
    }

    /// Whether the firmware runs at the current instant: a host frame's delimiter has arrived
    /// (RX), or this is a whole tick after the firmware's last call at which a deadline, a
    /// transmit backlog or a partial frame's bytes are due (timer).
    fn firmware_due(&self) -> bool {
        let now = self.now.ns();
        if self
            .host_to_board
            .delimiter_arrival_ns()
            .is_some_and(|t| t <= now)
        {
            return true;
        }
        self.now.is_tick() && {
            let tick = self.now.tick_floor();
            tick > self.last_tick && self.tick_due(tick)
        }
    }

    /// Runs the firmware at the current instant (the physics is already here): `receive` with
    /// every host byte that has arrived, else `poll`, at firmware time `Millis(⌊now⌋)`; then
    /// drains its transmit queue and reads the gates back, both at this instant.
    fn run_firmware(&mut self) {
        let now_ns = self.now.ns();
        let tick = self.now.tick_floor();
        let now = Millis(firmware_millis(tick));
        self.rx_scratch.clear();
        if self
            .host_to_board
            .drain_arrived_into(now_ns, &mut self.rx_scratch)
            > 0
        {
            // `receive` also runs everything `poll` runs, before and after the frames
            self.core.receive(now, &self.rx_scratch);
        } else {
            self.core.poll(now);
        }
        self.last_tick = self.last_tick.max(tick);
        self.drain_tx(now_ns);
        self.read_gates(now_ns);
    }

    /// Takes what the board → host line can carry before the next tick from the firmware; if
    /// the firmware still has bytes queued, the board comes back at the next tick for more.
    fn drain_tx(&mut self, now_ns: u64) {
        let horizon = (now_ns / NS_PER_TICK)
            .saturating_add(1)
            .saturating_mul(NS_PER_TICK);
        while self.core.tx_pending() > 0 {
            let room = self
                .board_to_host
                .room_before(now_ns, horizon)
                .min(TX_CHUNK);
            if room == 0 {
                break;
            }
            let n = self.core.transmit(&mut self.tx_scratch[..room]);
            if n == 0 {
                break;
            }
            if !self.link_cut {
                self.board_to_host.write(now_ns, &self.tx_scratch[..n]);
            }
        }
        self.tx_backlog = self.core.tx_pending() > 0;
    }

    /// Reads the gate duties back from the firmware's HAL objects and records edges.
    fn read_gates(&mut self, at_ns: u64) {
        let gates = self.core.gates();
        let mut on = 0;
        for (ch, gate) in gates.iter().enumerate().take(self.channels) {
            let duty = gate.fraction();
            if duty > 0.0 {
                on += 1;
            }
            let old = self.duties[ch];
            if duty != old {
                self.duties[ch] = duty;
                if old == 0.0 {
                    self.on_since[ch] = Some(at_ns);
                    self.stats.pulses[ch] += 1;
                } else if duty == 0.0
                    && let Some(start) = self.on_since[ch].take()
                {
                    let on = Duration::from_nanos(at_ns.saturating_sub(start));
                    if on > self.stats.max_on[ch] {
                        self.stats.max_on[ch] = on;
                    }
                }
                if let Some(h) = self.history.as_mut() {
                    h.push(GateEdge {
                        time: Duration::from_nanos(at_ns),
                        channel: ch,
                        duty,
                    });
                }
            }
        }
        self.stats.max_channels_on = self.stats.max_channels_on.max(on);
    }

    /// Integrates duty (mean coil power of a PWM-switched current source ∝ duty) over the interval that ends at `next` (gates constant over it).
    fn account_gates(&mut self, next: VirtualTime) {
        let dt = next.ns().saturating_sub(self.now.ns());
        for (ch, &duty) in self.duties.iter().enumerate() {
            if duty > 0.0 {
                let add = Duration::from_nanos((duty * dt as f64).round() as u64);
                self.stats.full_duty_equivalent[ch] += add;
            }
        }
    }

    /// Ground truth now: per-segment temperature, phase, radius, length, position; energy drawn.
    pub fn truth(&self) -> Truth {
        lock(&self.world).truth()
    }

    /// Electrical energy drawn from the supply since power-on (J), from the ground truth.
    pub fn energy_j(&self) -> f64 {
        lock(&self.world).truth().energy_j
    }

    /// Runs `f` on the physics world (for ground-truth queries beyond [`Sim::truth`]). Do not
    /// advance the world from here: the board owns its time.
    pub fn with_world<R>(&self, f: impl FnOnce(&World) -> R) -> R {
        f(&lock(&self.world))
    }

    /// The firmware's counters (the same ones `GetCounters` reports), read through the sim API.
    pub fn firmware_counters(&self) -> Counters {
        self.core.counters()
    }

    /// The firmware's own bounds on `channel`'s wire and mesh temperatures now (°C at its rated
    /// ambient; see `meshworm_firmware::thermal`), read through the sim API, for comparing the
    /// board's estimate with the ground truth.
    pub fn firmware_thermal_bounds_c(&self, channel: u8) -> Option<(f64, f64)> {
        self.core
            .thermal_bounds_c(channel, Millis(firmware_millis(self.now.tick_floor())))
    }

    /// The emulated MOSFET gate duties now, one per wired channel, each in [0, 1].
    pub fn gate_duties(&self) -> Vec<f64> {
        self.duties.clone()
    }

    /// The gate duties now, without allocating.
    pub fn gate_duties_slice(&self) -> &[f64] {
        &self.duties
    }

    /// Statistics of every gate edge since power-on (longest on-time per channel, most channels
    /// on at once, pulses, full-duty-equivalent on-time); a channel still on counts up to now.
    pub fn gate_stats(&self) -> GateStats {
        let mut stats = self.stats.clone();
        for (ch, since) in self.on_since.iter().enumerate() {
            if let Some(start) = since {
                let on = Duration::from_nanos(self.now.ns().saturating_sub(*start));
                if on > stats.max_on[ch] {
                    stats.max_on[ch] = on;
                }
            }
        }
        stats
    }

    /// Starts keeping every gate edge from now on (see [`Sim::gate_history`]).
    pub fn record_gate_history(&mut self) {
        if self.history.is_none() {
            self.history = Some(Vec::new());
        }
    }

    /// The gate edges recorded since [`Sim::record_gate_history`] (empty if not enabled).
    pub fn gate_history(&self) -> &[GateEdge] {
        self.history.as_deref().unwrap_or(&[])
    }

    /// Starts sampling the truth every `interval` of virtual time (the first sample now),
    /// replacing any earlier recording. A zero interval stops recording.
    pub fn start_recording(&mut self, interval: Duration) {
        if interval.is_zero() {
            self.recording = None;
            self.next_sample = None;
            return;
        }
        self.recording = Some(Recording {
            interval,
            samples: Vec::new(),
            peak_coil_temperature_c: f64::NEG_INFINITY,
            peak_mesh_temperature_c: f64::NEG_INFINITY,
        });
        self.next_sample = Some(self.now);
        self.take_sample();
    }

    /// The recording so far, if recording.
    pub fn recording(&self) -> Option<&Recording> {
        self.recording.as_ref()
    }

    /// Stops recording and hands the recording over.
    pub fn take_recording(&mut self) -> Option<Recording> {
        self.next_sample = None;
        self.recording.take()
    }

    fn take_sample(&mut self) {
        let truth = self.truth();
        let duties = self.duties.clone();
        if let Some(rec) = self.recording.as_mut() {
            for seg in &truth.segments {
                rec.peak_coil_temperature_c = rec.peak_coil_temperature_c.max(seg.temperature_c);
            }
            rec.peak_mesh_temperature_c = rec
                .peak_mesh_temperature_c
                .max(truth.mesh_temperature_max_c);
            rec.samples.push(Sample { truth, duties });
            self.next_sample = Some(self.now.saturating_add(rec.interval));
        }
    }

    /// Films the body with an emulated camera from now on (see [`crate::camera`]): a frame at
    /// every frame instant of virtual time, queued for [`Sim::take_camera_frames`]. Replaces
    /// any camera attached before. The camera's noise has its own stream of the board's seed.
    pub fn attach_camera(&mut self, spec: CameraSpec) {
        self.camera = Some(Camera::new(spec, self.seed, self.now()));
        self.take_camera_frame();
    }

    /// The camera attached, if any.
    pub fn camera(&self) -> Option<&CameraSpec> {
        self.camera.as_ref().map(Camera::spec)
    }

    /// Takes the camera frames queued so far, oldest first.
    pub fn take_camera_frames(&mut self) -> Vec<CameraFrame> {
        self.camera_frames.drain(..).collect()
    }

    /// Camera frames dropped because more than [`MAX_QUEUED_FRAMES`] waited to be taken.
    pub fn camera_frames_dropped(&self) -> u64 {
        self.camera_dropped
    }

    fn take_camera_frame(&mut self) {
        let due = self
            .camera
            .as_ref()
            .is_some_and(|c| c.next_time() <= self.now());
        if !due {
            return;
        }
        let truth = self.truth();
        if let Some(camera) = self.camera.as_mut() {
            while camera.next_time() <= self.now.as_duration() {
                if self.camera_frames.len() >= MAX_QUEUED_FRAMES {
                    self.camera_frames.pop_front();
                    self.camera_dropped += 1;
                }
                self.camera_frames.push_back(camera.capture(&truth));
            }
        }
    }

    /// Emulated reset (brown-out, watchdog, reset pin): the firmware restarts from scratch — all
    /// gates off at this instant, `Booted{cause}` queued — while the physics keeps going.
    pub fn reset(&mut self, cause: ResetCause) {
        let adc = Adc {
            world: Arc::clone(&self.world),
            channels: self.scene.board.adc_channels,
        };
        let tick = self.now.tick_floor();
        // The scene was validated when the board was built, so this cannot fail; keep the old
        // firmware if it somehow does.
        if let Ok(core) = Core::new(
            &self.scene,
            self.config,
            adc,
            Millis(firmware_millis(tick)),
            cause,
        ) {
            self.core = core;
            self.resets += 1;
            self.read_gates(self.now.ns());
            // The restarted firmware first runs at the next whole tick (or this one, if it is
            // a whole tick), where its Booted event goes out.
            self.last_tick = if self.now.is_tick() {
                tick.saturating_sub(1)
            } else {
                tick
            };
            self.tx_backlog = true;
        }
    }

    /// How many times the board was reset through [`Sim::reset`].
    pub fn resets(&self) -> u32 {
        self.resets
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_is_send() {
        fn assert_send<T: Send>() {}
        assert_send::<Sim>();
    }
}
