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
//!   count picks the smallest of N = 8, 32, 128, 255 that fits (255 at most: the wire
//!   reserves channel 255 for "all"). Gates beyond the scene's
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

use meshworm_firmware::{Config, Firmware, Millis};
use meshworm_protocol::{Counters, ResetCause};

use crate::camera::{Camera, CameraFrame};
use crate::clock::{NS_PER_TICK, VirtualTime};
use crate::physics::{PhysicsError, World};
use crate::scene::Scene;
use crate::uart::UartLine;

mod event_loop;
mod peripherals;

pub use peripherals::{Adc, AdcError, Gate, GateEdge, GateStats, Recording, Sample};

/// Top count of the emulated PWM timers: a duty of `PWM_TOP` is fully on.
pub const PWM_TOP: u16 = 1000;

/// The largest channel count the board can be built with: the protocol's
/// ([`meshworm_protocol::MAX_CHANNELS`], 255: channel 255 means "all").
pub const MAX_CHANNELS: usize = meshworm_protocol::MAX_CHANNELS;

/// Longest stretch the board integrates the physics in one `World::advance` call when nothing
/// happens (keeps a long idle advance responsive for [`Sim::advance_until`] conditions).
const IDLE_CHUNK_NS: u64 = 10 * NS_PER_TICK;

/// Most bytes taken from the firmware's transmit queue in one go.
const TX_CHUNK: usize = 256;

/// Why the emulated board could not be built or run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// The physics model reported an error (a model violation, not a rounding overshoot).
    #[error("the physics model failed")]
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
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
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
    N255(Box<Firmware<Gate, Adc, 255>>),
}

macro_rules! with_core {
    ($core:expr, $fw:ident => $body:expr) => {
        match $core {
            Core::N8($fw) => $body,
            Core::N32($fw) => $body,
            Core::N128($fw) => $body,
            Core::N255($fw) => $body,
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
            Core::N255(Box::new(Firmware::new(
                [Gate::default(); 255],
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

    /// The firmware build's channel count (the const generic N: 8, 32, 128 or 255).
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
