//! The firmware core: [`Firmware`].

mod channel;
mod closed_loop;
mod dispatch;
mod gait;
mod interlocks;
mod pulses;
mod telemetry;

use embedded_hal::pwm::SetDutyCycle;
use meshworm_protocol::{
    BoardInfo, Boot, BootInfo, Counters, Decoder, Duty, GaitPhase, Limits, PROTOCOL_VERSION,
    REQUEST_FRAME_MAX, Request, ResetCause, RunningCrc, SCHEMA_HASH, Uplink,
};

use crate::config::{Config, clamp};
use crate::duplicates::DuplicateFilter;
use crate::hal::HallAdc;
use crate::heat::HEAT_ONE_MS;
use crate::thermal::{ThermalModel, ThermalState};
use crate::time::Millis;
use crate::tx::TxQueue;

use channel::{Channel, HeatModel};
use closed_loop::ClosedLoopRun;
use gait::GaitRun;
pub(crate) use interlocks::above_cap;
use telemetry::TelemetryRun;

/// `SafetyTrip::channel` value meaning "every channel" (the protocol's, reserved: no board has
/// a channel 255).
pub const ALL_CHANNELS: u8 = meshworm_protocol::ALL_CHANNELS;

/// Off-time after which a channel's heat account is exactly zero and its cool-down long over
/// (the account is then reset so the wrapping clock can never alias it).
const SETTLED_MS: u32 = 1 << 30;

/// Everything the firmware keeps, apart from the HAL objects.
#[derive(Debug, Clone)]
struct State<const N: usize> {
    channels: [Channel; N],
    limits: Limits,
    config: Config,
    counters: Counters,
    rx: Decoder<REQUEST_FRAME_MAX>,
    tx: TxQueue,
    filter: DuplicateFilter,
    gait: Option<GaitRun>,
    closed_loop: Option<ClosedLoopRun>,
    telemetry: Option<TelemetryRun>,
    last_valid: Millis,
    /// The watchdog fired (at `watchdog_at`) and the host has not been told yet.
    watchdog_fired: bool,
    watchdog_at: Millis,
    now: Millis,
    /// Fingerprint of the raw bytes of the frame being received (for the duplicate filter).
    rx_crc: RunningCrc,
    event_seq: u16,
    session: bool,
    estop: bool,
    /// Why the board last reset, and when (for `GetBootInfo`).
    boot_cause: ResetCause,
    boot_at: Millis,
}

/// A hardware (pin or ADC) error happened; every channel has already been switched off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Fault;

/// The board's firmware core, generic over its MOSFET gates `G`, its hall-sensor ADC `A` and
/// its channel count `N` (8 on the ATmega88PA board, at most 256 because channels are `u8` on
/// the wire).
///
/// See the [crate docs](crate) for how to integrate it on a board or in an emulator.
///
/// # Example: open a session
///
/// ```
/// use meshworm_firmware::{Config, Firmware, HallAdc, Millis};
/// use meshworm_protocol::{
///     encode_frame, Decoder, Hello, Request, ResetCause, Uplink, PROTOCOL_VERSION, SCHEMA_HASH,
///     UPLINK_FRAME_MAX,
/// };
///
/// /// A PWM gate that just remembers its duty.
/// #[derive(Default)]
/// struct Gate(u16);
/// impl embedded_hal::pwm::ErrorType for Gate { type Error = core::convert::Infallible; }
/// impl embedded_hal::pwm::SetDutyCycle for Gate {
///     fn max_duty_cycle(&self) -> u16 { 255 }
///     fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> { self.0 = duty; Ok(()) }
/// }
/// /// Every hall sensor reads mid-scale.
/// struct Adc;
/// impl HallAdc for Adc {
///     type Error = core::convert::Infallible;
///     fn read(&mut self, _channel: u8) -> Result<u16, Self::Error> { Ok(512) }
/// }
///
/// let gates: [Gate; 8] = Default::default();
/// let mut board = Firmware::new(gates, Adc, Config::ATMEGA88PA, Millis(0), ResetCause::PowerOn);
///
/// // host → board: Hello, seq 1
/// let hello = Request::Hello(Hello { protocol_version: PROTOCOL_VERSION, schema_hash: SCHEMA_HASH });
/// let mut wire = [0u8; 32];
/// let n = encode_frame(1, &hello, &mut wire).unwrap();
/// board.receive(Millis(5), &wire[..n]);
///
/// // board → host: the Booted event (queued at power-on), then the HelloReply
/// let mut out = [0u8; 256];
/// let n = board.transmit(&mut out);
/// let mut decoder: Decoder<UPLINK_FRAME_MAX> = Decoder::new();
/// let frames: Vec<_> = out[..n].iter().filter_map(|&b| decoder.push::<Uplink>(b)).collect();
/// assert!(matches!(frames[0].as_ref().unwrap().body, Uplink::Booted(_)));
/// let reply = frames[1].as_ref().unwrap();
/// assert_eq!(reply.seq, 1);
/// let Uplink::HelloReply(info) = &reply.body else { panic!("expected HelloReply") };
/// assert_eq!(info.channels, 8);
/// assert_eq!(info.limits.max_on_ms, 2000);
/// ```
pub struct Firmware<G: SetDutyCycle, A: HallAdc, const N: usize> {
    gates: [G; N],
    adc: A,
    state: State<N>,
}

impl<G: SetDutyCycle, A: HallAdc, const N: usize> core::fmt::Debug for Firmware<G, A, N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Firmware")
            .field("channels", &N)
            .field("now", &self.state.now)
            .field("session", &self.state.session)
            .field("emergency_stopped", &self.state.estop)
            .field("limits", &self.state.limits)
            .field("counters", &self.state.counters)
            .finish_non_exhaustive()
    }
}

impl<G: SetDutyCycle, A: HallAdc, const N: usize> Firmware<G, A, N> {
    /// Compile-time check of the channel count (channels are `u8` on the wire and 255 means
    /// "all": [`meshworm_protocol::MAX_CHANNELS`]).
    const CHANNEL_COUNT_OK: () = assert!(
        N >= 1 && N <= meshworm_protocol::MAX_CHANNELS,
        "channel count N must be 1..=255 (channel 255 is reserved for \"all\")"
    );

    /// Bytes of the firmware's own state for this `N` (everything except the gate and ADC
    /// objects): channel table, limits, counters, rx decoder, tx queue, duplicate filter, gait,
    /// closed loop, telemetry. Measured on the build target (`usize` is 2 bytes on AVR, so an
    /// AVR build is smaller than a 64-bit host build).
    ///
    /// ```
    /// use meshworm_firmware::{Firmware, NoAdc, OnOff};
    /// # struct Pin;
    /// # impl embedded_hal::digital::ErrorType for Pin { type Error = core::convert::Infallible; }
    /// # impl embedded_hal::digital::OutputPin for Pin {
    /// #     fn set_low(&mut self) -> Result<(), Self::Error> { Ok(()) }
    /// #     fn set_high(&mut self) -> Result<(), Self::Error> { Ok(()) }
    /// # }
    /// // 704 bytes on a 64-bit host (less on AVR): fits the ATmega88PA's 1 KiB SRAM with room
    /// // for the stack
    /// assert!(Firmware::<OnOff<Pin>, NoAdc, 8>::state_size() <= 704);
    /// ```
    #[must_use]
    pub const fn state_size() -> usize {
        core::mem::size_of::<State<N>>()
    }

    /// Starts the firmware: every gate off, the limits of `config` (each clamped to its cap)
    /// in force, no session, and a [`Uplink::Booted`] event with `cause` queued. A gate error
    /// here queues a
    /// [`TripReason::HardwareFault`](meshworm_protocol::TripReason::HardwareFault) trip after
    /// the `Booted` event.
    ///
    /// After any reset but a power-on ([`ResetCause::BrownOut`], [`ResetCause::Watchdog`],
    /// [`ResetCause::External`]) the coils may still be hot from before the reset, and the
    /// firmware has lost their thermal bounds and heat accounts: it then assumes the worst and
    /// starts every channel *at* its thermal limits ([`thermal`](crate::thermal)) and its heat
    /// account at the budget (and its cool-down at `now`), so drive comes back only as the
    /// bounds relax (a 200 ms full-drive pulse of the paper's coil is admitted again after
    /// ≈ 1.8 s). After a power-on the coils are taken to be cold (the board was unpowered).
    ///
    /// A config whose [`Config::provisioning`] cannot protect its hardware
    /// ([`Config::validate`]) gives a board that never switches a channel on (every request
    /// to do so is refused with `Overheat`).
    pub fn new(gates: [G; N], adc: A, config: Config, now: Millis, cause: ResetCause) -> Self {
        let () = Self::CHANNEL_COUNT_OK;
        let limits = clamp(&config.limits, &config.caps);
        let thermal = ThermalModel::new(&config.provisioning).ok();
        let cold = thermal.map_or(
            ThermalState {
                wire_k: 0.0,
                mesh_k: 0.0,
            },
            |t| t.cold(),
        );
        let channel = match cause {
            ResetCause::PowerOn => Channel::off(now, cold),
            // the account never exceeds its steady state at full drive (τ): start at the
            // budget or there, whichever is lower
            ResetCause::BrownOut | ResetCause::Watchdog | ResetCause::External => Channel::warm(
                now,
                u32::from(
                    limits
                        .heat_budget_ms
                        .min(config.heat_time_constant_ms.max(1)),
                )
                .saturating_mul(HEAT_ONE_MS),
                thermal.map_or(cold, |t| t.at_limits()),
            ),
        };
        let mut firmware = Firmware {
            gates,
            adc,
            state: State {
                channels: [channel; N],
                limits,
                config,
                counters: Counters::default(),
                rx: Decoder::new(),
                tx: TxQueue::new(),
                filter: DuplicateFilter::new(),
                gait: None,
                closed_loop: None,
                telemetry: None,
                last_valid: now,
                watchdog_fired: false,
                watchdog_at: now,
                now,
                rx_crc: RunningCrc::new(),
                event_seq: 0,
                session: false,
                estop: false,
                boot_cause: cause,
                boot_at: now,
            },
        };
        firmware.event(&Uplink::Booted(Boot { cause }));
        let mut fault = false;
        for gate in &mut firmware.gates {
            fault |= gate.set_duty_cycle(0).is_err();
        }
        if fault {
            firmware.hardware_fault(now);
        }
        firmware
    }

    /// UART receive: feeds `bytes` (any split of the stream) to the frame decoder; every
    /// complete frame is dispatched at once and its reply queued for [`transmit`](Self::transmit).
    /// Also runs everything [`poll`](Self::poll) runs at `now`, before and after the frames.
    pub fn receive(&mut self, now: Millis, bytes: &[u8]) {
        self.service(now);
        for &byte in bytes {
            let crc = self.state.rx_crc;
            self.state.rx_crc = if byte == 0 {
                RunningCrc::new()
            } else {
                crc.update(&[byte])
            };
            match self.state.rx.push::<Request>(byte) {
                None => {}
                Some(Ok(envelope)) => self.handle_frame(now, envelope, crc.value()),
                Some(Err(error)) => self.bad_frame(error),
            }
        }
        self.service(now);
    }

    /// Runs the clock-driven behaviour at `now`: pulse ends, gait slots, closed-loop sampling,
    /// telemetry, interlocks and the link watchdog. Call it at (or after)
    /// [`next_deadline`](Self::next_deadline), or simply every millisecond.
    pub fn poll(&mut self, now: Millis) {
        self.service(now);
    }

    /// UART transmit: moves queued frame bytes into `out` and returns how many. Replies and
    /// events come before telemetry that has not started yet.
    pub fn transmit(&mut self, out: &mut [u8]) -> usize {
        self.state.tx.pop(out)
    }

    /// Bytes queued for [`transmit`](Self::transmit).
    #[must_use]
    pub fn tx_pending(&self) -> usize {
        self.state.tx.pending()
    }

    /// The earliest time [`poll`](Self::poll) must run again if no byte arrives: the next
    /// pulse end, gait slot, telemetry frame or watchdog expiry, or the next millisecond while
    /// a closed-loop pulse samples its sensor. `None` when nothing is scheduled. The heat
    /// accounts need no ticks (they are evaluated in closed form).
    #[must_use]
    pub fn next_deadline(&self) -> Option<Millis> {
        let s = &self.state;
        let now = s.now;
        let mut best: Option<Millis> = None;
        let mut consider = |t: Millis| {
            best = Some(match best {
                Some(b) if b.offset_from(now) <= t.offset_from(now) => b,
                _ => t,
            });
        };
        if s.closed_loop.is_some() {
            consider(now.wrapping_add(1));
        }
        for channel in s.channels.iter().filter(|c| c.is_on()) {
            consider(channel.end());
            consider(channel.edge.wrapping_add(u32::from(s.limits.max_on_ms)));
        }
        if let Some(run) = &s.gait {
            consider(run.next_time());
        }
        if let Some(run) = &s.telemetry {
            consider(run.next);
        }
        if s.session && !s.watchdog_fired {
            consider(s.last_valid.wrapping_add(u32::from(s.limits.watchdog_ms)));
        }
        best
    }

    /// The board's counters (the same the `GetCounters` request reports).
    #[must_use]
    pub fn counters(&self) -> Counters {
        self.state.counters
    }

    /// The gate objects, for inspection.
    #[must_use]
    pub fn gates(&self) -> &[G; N] {
        &self.gates
    }

    /// The ADC object, for inspection.
    #[must_use]
    pub fn adc(&self) -> &A {
        &self.adc
    }

    /// The ADC object, e.g. for an emulator to update its readings (reading inputs never
    /// switches anything).
    pub fn adc_mut(&mut self) -> &mut A {
        &mut self.adc
    }

    /// The limits in force.
    #[must_use]
    pub fn limits(&self) -> Limits {
        self.state.limits
    }

    /// The configuration the firmware was started with.
    #[must_use]
    pub fn config(&self) -> &Config {
        &self.state.config
    }

    /// Whether a session is open (a valid `Hello` was received).
    #[must_use]
    pub fn session_open(&self) -> bool {
        self.state.session
    }

    /// Whether an emergency stop is latched.
    #[must_use]
    pub fn emergency_stopped(&self) -> bool {
        self.state.estop
    }

    /// The drive level `channel`'s gate applies now, after rounding up to the gate's resolution
    /// (so 1000 ‰ for any drive on an [`OnOff`](crate::OnOff) gate); `None` for no such channel.
    #[must_use]
    pub fn duty(&self, channel: u8) -> Option<Duty> {
        self.state
            .channels
            .get(usize::from(channel))
            .and_then(|c| Duty::from_permille(c.duty()))
    }

    /// Channels in use: [`Config::channels`] if set (at most `N`), else `N`. Channels at or
    /// above it are unknown to every request and never switched on.
    #[must_use]
    pub fn channel_count(&self) -> usize {
        self.state
            .config
            .channels
            .map_or(N, |c| usize::from(c).min(N))
    }

    /// Number of channels on now.
    #[must_use]
    pub fn channels_on(&self) -> usize {
        self.state.channels.iter().filter(|c| c.is_on()).count()
    }

    /// The I²t heat account of `channel` at `now`, in full-duty-equivalent milliseconds
    /// (see [`heat`](crate::heat)); `None` for no such channel.
    #[must_use]
    pub fn heat_account_ms(&self, channel: u8, now: Millis) -> Option<f32> {
        let model = HeatModel::of(&self.state.config);
        self.state
            .channels
            .get(usize::from(channel))
            .map(|c| c.heat_at(now, model) as f32 / HEAT_ONE_MS as f32)
    }

    /// The board's thermal model, built from [`Config::provisioning`]; `None` if that cannot
    /// protect its hardware (the board then never switches on).
    #[must_use]
    pub fn thermal_model(&self) -> Option<ThermalModel> {
        ThermalModel::new(&self.state.config.provisioning).ok()
    }

    /// The board's bounds on `channel`'s wire and mesh temperatures at `now`, °C at the rated
    /// ambient ([`thermal`](crate::thermal)); `None` for no such channel or no valid model.
    #[must_use]
    pub fn thermal_bounds_c(&self, channel: u8, now: Millis) -> Option<(f64, f64)> {
        let thermal = self.thermal_model()?;
        let model = HeatModel::of(&self.state.config);
        let c = self.state.channels.get(usize::from(channel))?;
        let s = c.thermal_at(now, model, Some(&thermal));
        Some((thermal.wire_bound_c(s), thermal.mesh_bound_c(s)))
    }

    /// What `GetBootInfo` reports at `now`.
    #[must_use]
    pub fn boot_info(&self, now: Millis) -> BootInfo {
        BootInfo {
            cause: self.state.boot_cause,
            uptime_ms: now.since(self.state.boot_at),
        }
    }

    /// The running gait's phase, if a gait is running.
    #[must_use]
    pub fn gait_phase(&self) -> Option<GaitPhase> {
        self.state.gait.map(|run| GaitPhase {
            cycle: run.cycles_done,
            slot: run.slot,
        })
    }

    /// What `HelloReply` reports.
    #[must_use]
    pub fn board_info(&self) -> BoardInfo {
        let s = &self.state;
        BoardInfo {
            firmware_version: s.config.firmware_version,
            protocol_version: PROTOCOL_VERSION,
            schema_hash: SCHEMA_HASH,
            channels: u8::try_from(self.channel_count()).unwrap_or(u8::MAX),
            adc_channels: s.config.adc_channels,
            adc_bits: s.config.adc_bits,
            limits: s.limits,
            caps: s.config.caps,
        }
    }
}
