//! The firmware core: [`Firmware`].

use embedded_hal::pwm::SetDutyCycle;
use meshworm_protocol::{
    AdcCounts, BoardInfo, Boot, BootInfo, ChannelSelect, ClosedLoopDone, ClosedLoopPulse, Counters,
    Decoder, Duty, Envelope, ErrorCode, FrameError, Gait, GaitDone, GaitPhase, Hello, LimitKind,
    Limits, MAX_CHANNELS_PER_TELEMETRY, MAX_SENSORS_PER_FRAME, PROTOCOL_VERSION, Pulse,
    REQUEST_FRAME_MAX, Refusal as LimitRefusal, Request, ResetCause, SCHEMA_HASH, SafetyTrip,
    SensorWindow, Sensors, Seq, Subscription, Telemetry, TripReason, UPLINK_FRAME_MAX, Uplink,
    WatchdogTrip, encode_frame,
};

use crate::config::{Config, clamp};
use crate::duplicates::{DuplicateFilter, Outcome};
use crate::gait;
use crate::hal::{HallAdc, gate_duty};
use crate::heat::{HEAT_ONE_MS, HeatLaw, heat_after, ms_until_budget};
use crate::thermal::{ThermalLimit, ThermalModel, ThermalState};
use crate::time::Millis;
use crate::tx::TxQueue;

/// `SafetyTrip::channel` value meaning "every channel".
pub const ALL_CHANNELS: u8 = u8::MAX;

/// Off-time after which a channel's heat account is exactly zero and its cool-down long over
/// (the account is then reset so the wrapping clock can never alias it).
const SETTLED_MS: u32 = 1 << 30;

/// The heat account's parameters (from [`Config`]).
#[derive(Debug, Clone, Copy)]
struct HeatModel {
    tau_ms: u16,
    law: HeatLaw,
}

impl HeatModel {
    const fn of(config: &Config) -> HeatModel {
        HeatModel {
            tau_ms: config.heat_time_constant_ms,
            law: config.heat_law,
        }
    }

    /// The account `k` ms after `h0` with the gate applying `duty_permille` throughout.
    const fn after(self, h0: u32, duty_permille: u16, k: u32) -> u32 {
        heat_after(h0, self.law.rate_permille(duty_permille), k, self.tau_ms)
    }

    /// The heating rate ∈ [0, 1] of a drive level (the thermal model's `r`).
    fn rate(self, duty_permille: u16) -> f64 {
        f64::from(self.law.rate_permille(duty_permille)) / 1000.0
    }

    /// How long the gate may apply `duty_permille` from `h0` (up to `k_max`) before the
    /// account would pass `budget` (see [`ms_until_budget`]).
    const fn ms_until(self, h0: u32, duty_permille: u16, budget: u32, k_max: u32) -> Option<u32> {
        ms_until_budget(
            h0,
            self.law.rate_permille(duty_permille),
            budget,
            k_max,
            self.tau_ms,
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Owner {
    Off,
    Pulse,
    Gait,
    ClosedLoop,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EndReason {
    /// The requested duration.
    Normal,
    /// The heat account would pass its budget.
    Heat,
    /// The wire's thermal bound would pass its limit.
    Wire,
    /// The mesh's thermal bound would pass its limit.
    Mesh,
}

impl EndReason {
    const fn trip(self) -> Option<TripReason> {
        match self {
            EndReason::Normal => None,
            EndReason::Heat => Some(TripReason::HeatBudget),
            EndReason::Wire => Some(TripReason::WireTemperature),
            EndReason::Mesh => Some(TripReason::MeshTemperature),
        }
    }

    const fn of(limit: ThermalLimit) -> EndReason {
        match limit {
            ThermalLimit::Wire => EndReason::Wire,
            ThermalLimit::Mesh => EndReason::Mesh,
        }
    }
}

/// One MOSFET channel's state: 20 bytes.
#[derive(Debug, Clone, Copy)]
struct Channel {
    /// Thermal bounds at `edge` (see [`thermal`](crate::thermal)).
    thermal: ThermalState,
    /// Heat account (Q16 full-duty ms) at `edge`.
    heat: u32,
    /// Time of the last switching edge (on-time start when on, off-time start when off).
    edge: Millis,
    /// While on: scheduled on-time from `edge`.
    on_ms: u16,
    /// Bits 0‥9: drive level in permille now applied (0 = off); bits 10‥11: owner;
    /// bits 12‥13: why the scheduled end cuts the pulse ([`EndReason`]).
    bits: u16,
}

const DUTY_MASK: u16 = 0x03FF;
const OWNER_SHIFT: u16 = 10;
const END_SHIFT: u16 = 12;
const END_MASK: u16 = 0b11 << END_SHIFT;
/// Bit 14: an off channel with no cool-down pending (never on since boot, or settled).
const RESTED_BIT: u16 = 1 << 14;

impl Channel {
    /// An off channel whose cool-down is long over, with thermal bounds `thermal` now.
    const fn off(now: Millis, thermal: ThermalState) -> Channel {
        Channel {
            thermal,
            heat: 0,
            edge: now,
            on_ms: 0,
            bits: RESTED_BIT,
        }
    }

    /// An off channel that may still be hot: its account at `heat`, its thermal bounds at
    /// `thermal`, its off-time starting now.
    const fn warm(now: Millis, heat: u32, thermal: ThermalState) -> Channel {
        Channel {
            thermal,
            heat,
            edge: now,
            on_ms: 0,
            bits: 0,
        }
    }

    const fn duty(&self) -> u16 {
        self.bits & DUTY_MASK
    }

    const fn is_on(&self) -> bool {
        self.duty() != 0
    }

    /// Off with no cool-down pending.
    const fn rested(&self) -> bool {
        self.bits & RESTED_BIT != 0
    }

    const fn owner(&self) -> Owner {
        match (self.bits >> OWNER_SHIFT) & 0b11 {
            1 => Owner::Pulse,
            2 => Owner::Gait,
            3 => Owner::ClosedLoop,
            _ => Owner::Off,
        }
    }

    const fn end_reason(&self) -> EndReason {
        match (self.bits & END_MASK) >> END_SHIFT {
            1 => EndReason::Heat,
            2 => EndReason::Wire,
            3 => EndReason::Mesh,
            _ => EndReason::Normal,
        }
    }

    /// Scheduled switch-off while on.
    const fn end(&self) -> Millis {
        self.edge.wrapping_add(self.on_ms as u32)
    }

    /// The heat account at `now` (closed form from the last edge).
    const fn heat_at(&self, now: Millis, model: HeatModel) -> u32 {
        model.after(self.heat, self.duty(), now.since(self.edge))
    }

    /// The thermal bounds at `now` (closed form from the last edge); a board without a valid
    /// thermal model keeps them where they are (it never switches on).
    fn thermal_at(
        &self,
        now: Millis,
        model: HeatModel,
        thermal: Option<&ThermalModel>,
    ) -> ThermalState {
        match thermal {
            Some(t) => t.evolve(self.thermal, model.rate(self.duty()), now.since(self.edge)),
            None => self.thermal,
        }
    }

    /// Switching edge to off at `now`.
    fn set_off(&mut self, now: Millis, model: HeatModel, thermal: Option<&ThermalModel>) {
        self.thermal = self.thermal_at(now, model, thermal);
        self.heat = self.heat_at(now, model);
        self.edge = now;
        self.on_ms = 0;
        self.bits = 0;
    }

    /// Switching edge to on at `now`.
    #[allow(clippy::too_many_arguments)]
    fn set_on(
        &mut self,
        now: Millis,
        model: HeatModel,
        thermal: Option<&ThermalModel>,
        permille: u16,
        on_ms: u32,
        end: EndReason,
        owner: Owner,
    ) {
        self.thermal = self.thermal_at(now, model, thermal);
        self.heat = self.heat_at(now, model);
        self.edge = now;
        self.set_end(on_ms, end);
        let owner = match owner {
            Owner::Off => 0,
            Owner::Pulse => 1,
            Owner::Gait => 2,
            Owner::ClosedLoop => 3,
        };
        self.bits =
            (self.bits & END_MASK) | (owner << OWNER_SHIFT) | (permille.min(1000) & DUTY_MASK);
    }

    /// Reschedules the end of the running pulse, `on_ms` after its start.
    fn set_end(&mut self, on_ms: u32, end: EndReason) {
        self.on_ms = u16::try_from(on_ms).unwrap_or(u16::MAX);
        let code = match end {
            EndReason::Normal => 0,
            EndReason::Heat => 1,
            EndReason::Wire => 2,
            EndReason::Mesh => 3,
        };
        self.bits = (self.bits & !END_MASK) | (code << END_SHIFT);
    }
}

#[derive(Debug, Clone, Copy)]
struct GaitRun {
    gait: Gait,
    cycle_start: Millis,
    /// Slot to start next; `segments` = the end of the cycle.
    next_slot: u8,
    /// Slot most recently started (for telemetry).
    slot: u8,
    cycles_done: u16,
}

impl GaitRun {
    fn next_time(&self) -> Millis {
        let offset = if self.next_slot >= self.gait.segments {
            u32::from(self.gait.period_ms)
        } else {
            gait::slot_offset_ms(&self.gait, self.next_slot)
        };
        self.cycle_start.wrapping_add(offset)
    }
}

#[derive(Debug, Clone, Copy)]
struct ClosedLoopRun {
    channel: u8,
    target_counts: u16,
    start_counts: u16,
}

#[derive(Debug, Clone, Copy)]
struct TelemetryRun {
    subscription: Subscription,
    next: Millis,
    dropped: u16,
}

/// A refusal as it goes on the wire: a plain `Nack(code)`, or `Refused` naming the limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Refuse {
    code: ErrorCode,
    /// `(limit, its value, what the request could have had)`.
    limit: Option<(LimitKind, i32, u32)>,
}

impl From<ErrorCode> for Refuse {
    fn from(code: ErrorCode) -> Refuse {
        Refuse { code, limit: None }
    }
}

impl Refuse {
    const fn limit(code: ErrorCode, limit: LimitKind, value: i32, allowed: u32) -> Refuse {
        Refuse {
            code,
            limit: Some((limit, value, allowed)),
        }
    }

    const fn uplink(self) -> Uplink {
        match self.limit {
            Some((limit, limit_value, allowed)) => Uplink::Refused(LimitRefusal {
                code: self.code,
                limit,
                limit_value,
                allowed,
            }),
            None => Uplink::Nack(self.code),
        }
    }
}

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
    rx_crc: u16,
    event_seq: u16,
    session: bool,
    estop: bool,
    /// Why the board last reset, and when (for `GetBootInfo`).
    boot_cause: ResetCause,
    boot_at: Millis,
}

/// Running CRC-16/CCITT (poly 0x1021) of a frame's raw bytes, the duplicate filter's
/// fingerprint of "same frame content".
const fn crc_update(crc: u16, byte: u8) -> u16 {
    let mut crc = crc ^ ((byte as u16) << 8);
    let mut bit = 0;
    while bit < 8 {
        crc = if crc & 0x8000 != 0 {
            (crc << 1) ^ 0x1021
        } else {
            crc << 1
        };
        bit += 1;
    }
    crc
}

const CRC_INIT: u16 = 0xFFFF;

/// Why a channel may not start now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Refusal {
    Busy,
    /// In its cool-down for this many more ms.
    Cooldown(u32),
    ChannelBudget,
    /// The heat account would pass the budget; this many ms would fit.
    Heat(u32),
    /// A thermal bound would pass its limit; this many ms would fit.
    Overheat(ThermalLimit, u32),
    UnknownChannel,
}

impl Refusal {
    const fn trip(self) -> TripReason {
        match self {
            Refusal::Busy | Refusal::Cooldown(_) => TripReason::Cooldown,
            Refusal::ChannelBudget => TripReason::ChannelBudget,
            Refusal::Heat(_) => TripReason::HeatBudget,
            Refusal::Overheat(ThermalLimit::Wire, _) => TripReason::WireTemperature,
            Refusal::Overheat(ThermalLimit::Mesh, _) => TripReason::MeshTemperature,
            Refusal::UnknownChannel => TripReason::HardwareFault,
        }
    }

    /// The wire form, naming the limit and its value.
    fn refuse(self, limits: &Limits, config: &Config, channels_on: usize) -> Refuse {
        match self {
            Refusal::Busy => ErrorCode::Busy.into(),
            Refusal::UnknownChannel => ErrorCode::UnknownChannel.into(),
            Refusal::Cooldown(left) => Refuse::limit(
                ErrorCode::CoolingDown,
                LimitKind::MinCooldown,
                i32::from(limits.min_cooldown_ms),
                left,
            ),
            Refusal::ChannelBudget => Refuse::limit(
                ErrorCode::ChannelBudget,
                LimitKind::MaxChannelsOn,
                i32::from(limits.max_channels_on),
                u32::try_from(usize::from(limits.max_channels_on).saturating_sub(channels_on))
                    .unwrap_or(0),
            ),
            Refusal::Heat(allowed) => Refuse::limit(
                ErrorCode::LimitExceeded,
                LimitKind::HeatBudget,
                i32::from(limits.heat_budget_ms),
                allowed,
            ),
            Refusal::Overheat(ThermalLimit::Wire, allowed) => Refuse::limit(
                ErrorCode::Overheat,
                LimitKind::WireTemperature,
                i32::from(config.provisioning.wire_limit_dc),
                allowed,
            ),
            Refusal::Overheat(ThermalLimit::Mesh, allowed) => Refuse::limit(
                ErrorCode::Overheat,
                LimitKind::MeshTemperature,
                i32::from(config.provisioning.mesh_limit_dc),
                allowed,
            ),
        }
    }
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
    /// Compile-time check of the channel count (channels are `u8` on the wire).
    const CHANNEL_COUNT_OK: () = assert!(N >= 1 && N <= 256, "channel count N must be 1..=256");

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
    /// here queues a [`TripReason::HardwareFault`] trip after the `Booted` event.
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
                rx_crc: CRC_INIT,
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

    // ───────────────────────────── public API ─────────────────────────────

    /// UART receive: feeds `bytes` (any split of the stream) to the frame decoder; every
    /// complete frame is dispatched at once and its reply queued for [`transmit`](Self::transmit).
    /// Also runs everything [`poll`](Self::poll) runs at `now`, before and after the frames.
    pub fn receive(&mut self, now: Millis, bytes: &[u8]) {
        self.service(now);
        for &byte in bytes {
            let crc = self.state.rx_crc;
            self.state.rx_crc = if byte == 0 {
                CRC_INIT
            } else {
                crc_update(crc, byte)
            };
            match self.state.rx.push::<Request>(byte) {
                None => {}
                Some(Ok(envelope)) => self.handle_frame(now, envelope, crc),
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

    // ───────────────────────────── queueing ─────────────────────────────

    fn reply(&mut self, seq: Seq, body: &Uplink) {
        let mut frame = [0u8; UPLINK_FRAME_MAX];
        if let Ok(n) = encode_frame(seq, body, &mut frame) {
            let _queued = self.state.tx.push(frame.get(..n).unwrap_or(&[]));
        }
    }

    /// Queues an event with the next event number (numbers advance even if the queue is full,
    /// so a host can count lost events).
    fn event(&mut self, body: &Uplink) {
        let seq = self.state.event_seq;
        self.state.event_seq = seq.wrapping_add(1);
        self.reply(seq, body);
    }

    fn trip(&mut self, channel: u8, reason: TripReason, now: Millis) {
        self.state.counters.trips = self.state.counters.trips.wrapping_add(1);
        self.event(&Uplink::SafetyTrip(SafetyTrip {
            channel,
            reason,
            timestamp_ms: now.0,
        }));
    }

    // ───────────────────────────── switching ─────────────────────────────

    fn write_gate(&mut self, index: usize, permille: u16) -> Result<(), Fault> {
        let gate = self.gates.get_mut(index).ok_or(Fault)?;
        let duty = gate_duty(permille, gate.max_duty_cycle());
        gate.set_duty_cycle(duty).map_err(|_| Fault)
    }

    /// The drive level a gate really applies for a requested level: the gate duty is rounded
    /// up to its resolution, so an [`OnOff`](crate::OnOff) gate drives any non-zero level at
    /// 1000 ‰. The heat account uses this level, never the (possibly lower) requested one.
    fn effective_permille(&self, index: usize, permille: u16) -> u16 {
        let Some(gate) = self.gates.get(index) else {
            return permille;
        };
        let max = gate.max_duty_cycle();
        if max == 0 {
            return permille;
        }
        let applied = u32::from(gate_duty(permille, max));
        let effective = (applied * 1000).div_ceil(u32::from(max));
        u16::try_from(effective.min(1000)).unwrap_or(1000)
    }

    /// Switches a channel off (accounting its heat); on a gate error every channel goes off.
    fn switch_off(&mut self, index: usize, now: Millis) -> Result<(), Fault> {
        let model = HeatModel::of(&self.state.config);
        let thermal = self.thermal_model();
        let Some(channel) = self.state.channels.get_mut(index) else {
            return Ok(());
        };
        if !channel.is_on() {
            return Ok(());
        }
        channel.set_off(now, model, thermal.as_ref());
        if self.write_gate(index, 0).is_err() {
            self.hardware_fault(now);
            return Err(Fault);
        }
        Ok(())
    }

    /// Whether `index` may start a pulse of up to `duration` ms at `permille` now; returns how
    /// long it may stay on (≤ `duration`) before its thermal bounds
    /// ([`thermal`](crate::thermal)) or its heat account would pass their limits, and which
    /// limit ends it if that is shorter than `duration`.
    fn admit(
        &self,
        index: usize,
        permille: u16,
        duration: u32,
        now: Millis,
    ) -> Result<(u32, EndReason), Refusal> {
        let s = &self.state;
        let channel = s.channels.get(index).ok_or(Refusal::UnknownChannel)?;
        if channel.is_on() {
            return Err(Refusal::Busy);
        }
        let off_for = now.since(channel.edge);
        let cooldown = u32::from(s.limits.min_cooldown_ms);
        if !channel.rested() && off_for < cooldown {
            return Err(Refusal::Cooldown(cooldown - off_for));
        }
        if self.channels_on() >= usize::from(s.limits.max_channels_on) {
            return Err(Refusal::ChannelBudget);
        }
        let model = HeatModel::of(&s.config);
        let effective = self.effective_permille(index, permille);
        let Some(thermal) = self.thermal_model() else {
            return Err(Refusal::Overheat(ThermalLimit::Wire, 0));
        };
        let (thermal_ms, binding) = thermal.allowed_on_ms(
            channel.thermal_at(now, model, Some(&thermal)),
            model.rate(effective),
            f64::from(effective) / 1000.0,
            duration,
        );
        let budget = u32::from(s.limits.heat_budget_ms).saturating_mul(HEAT_ONE_MS);
        let heat_ms = model
            .ms_until(channel.heat_at(now, model), effective, budget, duration)
            .unwrap_or(0);
        if heat_ms < thermal_ms {
            return match heat_ms {
                0 => Err(Refusal::Heat(0)),
                ms => Ok((ms, EndReason::Heat)),
            };
        }
        match (thermal_ms, binding) {
            (0, limit) => Err(Refusal::Overheat(limit.unwrap_or(ThermalLimit::Wire), 0)),
            (ms, Some(limit)) => Ok((ms, EndReason::of(limit))),
            (ms, None) => Ok((ms, EndReason::Normal)),
        }
    }

    /// Switches a channel on for `on_ms` (already admitted).
    fn switch_on(
        &mut self,
        index: usize,
        permille: u16,
        on_ms: u32,
        end_reason: EndReason,
        owner: Owner,
        now: Millis,
    ) -> Result<(), Fault> {
        let model = HeatModel::of(&self.state.config);
        let thermal = self.thermal_model();
        let effective = self.effective_permille(index, permille);
        let Some(channel) = self.state.channels.get_mut(index) else {
            return Err(Fault);
        };
        channel.set_on(
            now,
            model,
            thermal.as_ref(),
            effective,
            on_ms,
            end_reason,
            owner,
        );
        self.state.counters.pulses = self.state.counters.pulses.wrapping_add(1);
        if self.write_gate(index, permille).is_err() {
            self.hardware_fault(now);
            return Err(Fault);
        }
        Ok(())
    }

    /// Every gate off (errors ignored: every gate is tried), gait stopped, closed loop ended.
    /// Returns whether any gate reported an error.
    /// With `every_gate`, gates believed off are written too (after a hardware fault).
    fn force_all_off(&mut self, now: Millis, every_gate: bool) -> bool {
        let model = HeatModel::of(&self.state.config);
        let thermal = self.thermal_model();
        let mut error = false;
        for (channel, gate) in self.state.channels.iter_mut().zip(self.gates.iter_mut()) {
            let was_on = channel.is_on();
            if was_on {
                channel.set_off(now, model, thermal.as_ref());
            }
            if was_on || every_gate {
                error |= gate.set_duty_cycle(0).is_err();
            }
        }
        self.state.gait = None;
        if let Some(run) = self.state.closed_loop.take() {
            // the sensor is not read again here (it may be what failed)
            self.event(&Uplink::ClosedLoopDone(ClosedLoopDone {
                channel: run.channel,
                reached: false,
                on_ms: 0,
                start_counts: run.start_counts,
                end_counts: run.start_counts,
            }));
        }
        error
    }

    /// Stops everything (every channel off, gait stopped, closed loop ended); returns whether
    /// anything was running.
    fn stop_all(&mut self, now: Millis) -> Result<bool, Fault> {
        let active =
            self.channels_on() > 0 || self.state.gait.is_some() || self.state.closed_loop.is_some();
        if self.end_closed_loop(now, false, None).is_err() {
            return Err(Fault);
        }
        if self.force_all_off(now, false) {
            self.hardware_fault(now);
            return Err(Fault);
        }
        Ok(active)
    }

    /// A pin or ADC error: every channel off, gait stopped, closed loop aborted, trip reported.
    fn hardware_fault(&mut self, now: Millis) {
        let _ = self.force_all_off(now, true);
        self.trip(ALL_CHANNELS, TripReason::HardwareFault, now);
    }

    fn read_adc(&mut self, channel: u8, now: Millis) -> Result<u16, Fault> {
        match self.adc.read(channel) {
            Ok(value) => Ok(value),
            Err(_) => {
                self.hardware_fault(now);
                Err(Fault)
            }
        }
    }

    /// Ends the running closed loop (if any): channel off, `ClosedLoopDone` queued.
    fn end_closed_loop(
        &mut self,
        now: Millis,
        reached: bool,
        end_counts: Option<u16>,
    ) -> Result<(), Fault> {
        let Some(run) = self.state.closed_loop.take() else {
            return Ok(());
        };
        let index = usize::from(run.channel);
        let on_ms = self
            .state
            .channels
            .get(index)
            .filter(|c| c.is_on())
            .map_or(0, |c| u16::try_from(now.since(c.edge)).unwrap_or(u16::MAX));
        self.switch_off(index, now)?;
        self.event(&Uplink::ClosedLoopDone(ClosedLoopDone {
            channel: run.channel,
            reached,
            on_ms,
            start_counts: run.start_counts,
            end_counts: end_counts.unwrap_or(run.start_counts),
        }));
        Ok(())
    }

    // ───────────────────────────── the clock ─────────────────────────────

    fn service(&mut self, now: Millis) {
        self.state.now = now;
        // every step stops at a hardware fault: the fault has switched everything off
        let _ = self.service_steps(now);
        self.settle_idle(now);
    }

    fn service_steps(&mut self, now: Millis) -> Result<(), Fault> {
        self.watchdog(now);
        self.closed_loop_step(now)?;
        self.pulse_ends(now)?;
        self.gait_step(now)?;
        self.telemetry_step(now)?;
        Ok(())
    }

    fn watchdog(&mut self, now: Millis) {
        let s = &self.state;
        if !s.session || s.watchdog_fired {
            return;
        }
        if now.since(s.last_valid) >= u32::from(s.limits.watchdog_ms) {
            self.state.watchdog_fired = true;
            self.state.watchdog_at = now;
            self.state.counters.trips = self.state.counters.trips.wrapping_add(1);
            if self.stop_all(now).is_err() {
                // the fault has been reported; the watchdog event still follows
            }
        }
    }

    fn closed_loop_step(&mut self, now: Millis) -> Result<(), Fault> {
        let Some(run) = self.state.closed_loop else {
            return Ok(());
        };
        let index = usize::from(run.channel);
        let Some(channel) = self.state.channels.get(index).copied() else {
            self.state.closed_loop = None;
            return Ok(());
        };
        if !channel.is_on() {
            self.state.closed_loop = None;
            return Ok(());
        }
        if now == channel.edge {
            // just started: the start reading was taken this tick
            return Ok(());
        }
        let reading = self.read_adc(run.channel, now)?;
        if reading.abs_diff(run.start_counts) >= run.target_counts {
            return self.end_closed_loop(now, true, Some(reading));
        }
        let max_on = u32::from(self.state.limits.max_on_ms);
        if now.is_at_or_after(channel.end()) || now.since(channel.edge) >= max_on {
            let reason = if now.is_at_or_after(channel.end()) {
                channel.end_reason().trip()
            } else {
                Some(TripReason::MaxOnTime)
            };
            self.end_closed_loop(now, false, Some(reading))?;
            if let Some(reason) = reason {
                self.trip(run.channel, reason, now);
            }
        }
        Ok(())
    }

    fn pulse_ends(&mut self, now: Millis) -> Result<(), Fault> {
        let max_on = u32::from(self.state.limits.max_on_ms);
        for index in 0..N {
            let Some(channel) = self.state.channels.get(index).copied() else {
                continue;
            };
            if !channel.is_on() {
                continue;
            }
            let reason = if now.is_at_or_after(channel.end()) {
                channel.end_reason().trip()
            } else if now.since(channel.edge) >= max_on {
                Some(TripReason::MaxOnTime)
            } else {
                continue;
            };
            self.switch_off(index, now)?;
            if let Some(reason) = reason {
                self.trip(u8::try_from(index).unwrap_or(ALL_CHANNELS), reason, now);
            }
        }
        Ok(())
    }

    fn gait_step(&mut self, now: Millis) -> Result<(), Fault> {
        // a poll more than a cycle late skips the missed whole cycles arithmetically
        if let Some(mut run) = self.state.gait {
            let period = u32::from(run.gait.period_ms).max(1);
            let behind = now.offset_from(run.cycle_start);
            if behind > 0 && behind.unsigned_abs() / period >= 2 {
                let skip = behind.unsigned_abs() / period - 1;
                let skip16 = u16::try_from(skip).unwrap_or(u16::MAX);
                run.cycles_done = run.cycles_done.saturating_add(skip16.saturating_sub(1));
                if let Some(cycles) = run.gait.cycles {
                    run.cycles_done = run.cycles_done.min(cycles.saturating_sub(1));
                }
                run.cycle_start = run
                    .cycle_start
                    .wrapping_add(skip.saturating_sub(1).saturating_mul(period));
                // the last skipped cycle ends through the normal path below
                run.next_slot = run.gait.segments;
                self.state.gait = Some(run);
            }
        }
        // bounded: with the skip above at most two cycles of slots are walked here
        let mut guard = 0u16;
        while let Some(mut run) = self.state.gait {
            let due = run.next_time();
            if !now.is_at_or_after(due) {
                break;
            }
            guard = guard.saturating_add(1);
            if run.next_slot >= run.gait.segments {
                // end of a cycle
                run.cycles_done = run.cycles_done.wrapping_add(1);
                if run.gait.cycles.is_some_and(|c| run.cycles_done >= c) {
                    self.state.gait = None;
                    self.event(&Uplink::GaitDone(GaitDone {
                        cycles: run.cycles_done,
                    }));
                    break;
                }
                run.cycle_start = run.cycle_start.wrapping_add(u32::from(run.gait.period_ms));
                run.next_slot = 0;
                self.state.gait = Some(run);
                continue;
            }
            let slot = run.next_slot;
            run.next_slot = slot.saturating_add(1);
            run.slot = slot;
            self.state.gait = Some(run);
            // a late poll skips slots whose successor is also due (their pulses would be late)
            if now.is_at_or_after(run.next_time()) && guard < 600 {
                continue;
            }
            self.start_slot(&run, slot, now)?;
            if guard >= 600 {
                break;
            }
        }
        Ok(())
    }

    /// Pulses every segment contracted in `slot`; a segment that may not start is skipped and
    /// reported as a trip, the rest of the gait goes on. A pulse that would take its thermal
    /// bounds or heat account past a limit is clipped to end at the last admissible tick (the
    /// cut is reported as `SafetyTrip{WireTemperature | MeshTemperature | HeatBudget}` at that
    /// tick); it is skipped, with the same trip at once, if less than
    /// [`gait::MIN_CLIPPED_PULSE_MS`] of headroom is left.
    fn start_slot(&mut self, run: &GaitRun, slot: u8, now: Millis) -> Result<(), Fault> {
        let gait = run.gait;
        let permille = gait
            .duty
            .permille()
            .min(self.state.limits.max_duty.permille());
        let on_ms = gait::slot_pulse_ms(&gait).min(u32::from(self.state.limits.max_on_ms));
        if permille == 0 || on_ms == 0 {
            return Ok(());
        }
        for segment in 0..gait.segments {
            if !gait::contracts(&gait, slot, segment) {
                continue;
            }
            let index = usize::from(segment);
            match self.admit(index, permille, on_ms, now) {
                Ok((ms, _)) if ms >= on_ms => {
                    self.switch_on(index, permille, on_ms, EndReason::Normal, Owner::Gait, now)?
                }
                Ok((ms, reason)) if ms >= gait::MIN_CLIPPED_PULSE_MS => {
                    // clipped: `pulse_ends` cuts it at `ms` with the limit's trip
                    self.switch_on(index, permille, ms, reason, Owner::Gait, now)?
                }
                Ok((_, reason)) => {
                    let trip = reason.trip().unwrap_or(TripReason::HeatBudget);
                    self.trip(segment, trip, now)
                }
                Err(refusal) => self.trip(segment, refusal.trip(), now),
            }
        }
        Ok(())
    }

    fn telemetry_step(&mut self, now: Millis) -> Result<(), Fault> {
        let Some(mut run) = self.state.telemetry else {
            return Ok(());
        };
        if !now.is_at_or_after(run.next) {
            return Ok(());
        }
        let period = u32::from(run.subscription.period_ms.max(1));
        // next period strictly after now (a late poll sends one frame, not a burst)
        let late = now.since(run.next);
        run.next = run
            .next
            .wrapping_add(period.saturating_mul(late / period + 1));
        if self.state.tx.telemetry_busy() {
            // the dropped frame still takes an event number, so the host sees the gap
            self.state.event_seq = self.state.event_seq.wrapping_add(1);
            run.dropped = run.dropped.saturating_add(1);
            self.state.counters.telemetry_dropped =
                self.state.counters.telemetry_dropped.wrapping_add(1);
            self.state.telemetry = Some(run);
            return Ok(());
        }
        self.state.telemetry = Some(run);
        let sub = run.subscription;
        let counts = self.read_window(sub.sensors, now)?;
        let mut channels_on = 0u32;
        for bit in 0..MAX_CHANNELS_PER_TELEMETRY {
            let index = usize::from(sub.channels_first).saturating_add(bit);
            if self.state.channels.get(index).is_some_and(Channel::is_on) {
                channels_on |= 1 << bit;
            }
        }
        let telemetry = Uplink::Telemetry(Telemetry {
            timestamp_ms: now.0,
            channels_first: sub.channels_first,
            channels_on,
            sensors_first: sub.sensors.first,
            counts,
            gait: self.gait_phase(),
            dropped: run.dropped,
        });
        let seq = self.state.event_seq;
        self.state.event_seq = seq.wrapping_add(1);
        let mut frame = [0u8; UPLINK_FRAME_MAX];
        let queued = encode_frame(seq, &telemetry, &mut frame)
            .is_ok_and(|n| self.state.tx.push_telemetry(frame.get(..n).unwrap_or(&[])));
        if let Some(run) = self.state.telemetry.as_mut() {
            if queued {
                run.dropped = 0;
            } else {
                run.dropped = run.dropped.saturating_add(1);
                self.state.counters.telemetry_dropped =
                    self.state.counters.telemetry_dropped.wrapping_add(1);
            }
        }
        Ok(())
    }

    /// Resets long-settled channels so the wrapping clock can never alias their history.
    fn settle_idle(&mut self, now: Millis) {
        let settled = self.thermal_model().map(|t| t.settled());
        for channel in self.state.channels.iter_mut().filter(|c| !c.is_on()) {
            if now.since(channel.edge) >= SETTLED_MS {
                *channel = Channel::off(now, settled.unwrap_or(channel.thermal));
            }
        }
    }

    fn read_window(&mut self, window: SensorWindow, now: Millis) -> Result<AdcCounts, Fault> {
        let mut counts = AdcCounts::default();
        for offset in 0..window.count {
            let reading = self.read_adc(window.first.wrapping_add(offset), now)?;
            let _ = counts.0.push(reading);
        }
        Ok(counts)
    }

    fn window_ok(&self, window: SensorWindow) -> Result<(), ErrorCode> {
        if usize::from(window.count) > MAX_SENSORS_PER_FRAME {
            return Err(ErrorCode::InvalidArgument);
        }
        if u16::from(window.first) + u16::from(window.count)
            > u16::from(self.state.config.adc_channels)
        {
            return Err(ErrorCode::UnknownChannel);
        }
        Ok(())
    }

    // ───────────────────────────── frames ─────────────────────────────

    fn bad_frame(&mut self, error: FrameError) {
        let c = &mut self.state.counters;
        c.frames_bad = c.frames_bad.wrapping_add(1);
        if let FrameError::Message { seq } = error {
            c.nacks = c.nacks.wrapping_add(1);
            self.reply(seq, &Uplink::Nack(ErrorCode::BadFrame));
        }
    }

    fn handle_frame(&mut self, now: Millis, envelope: Envelope<Request>, crc: u16) {
        let Envelope { seq, body: request } = envelope;
        let s = &mut self.state;
        s.counters.frames_ok = s.counters.frames_ok.wrapping_add(1);
        s.last_valid = now;
        let watchdog_fired = core::mem::take(&mut s.watchdog_fired).then_some(s.watchdog_at);

        let reply = if let Some(outcome) = s.filter.find(seq, crc).filter(|_| s.session) {
            s.counters.duplicates = s.counters.duplicates.wrapping_add(1);
            match outcome.reply() {
                Some(reply) => reply,
                None => self
                    .fresh_reply(&request, now)
                    .unwrap_or(Uplink::Nack(ErrorCode::HardwareFault)),
            }
        } else {
            let reply = match self.execute(&request, now) {
                Ok(Some(reply)) => reply,
                Ok(None) => Uplink::Ack,
                Err(refuse) => refuse.uplink(),
            };
            let outcome = Outcome::of(&reply);
            let c = &mut self.state.counters;
            if outcome.is_refusal() {
                c.nacks = c.nacks.wrapping_add(1);
            } else {
                c.executed = c.executed.wrapping_add(1);
            }
            let no_session = outcome == Outcome::Nack(ErrorCode::NoSession);
            if self.state.session && !no_session {
                self.state.filter.record(seq, crc, outcome);
            }
            reply
        };
        self.reply(seq, &reply);
        if let Some(at) = watchdog_fired {
            self.event(&Uplink::WatchdogTripped(WatchdogTrip {
                timestamp_ms: at.0,
            }));
        }
    }

    /// The reply of a read-only request, from the current state (used for duplicates).
    fn fresh_reply(&mut self, request: &Request, now: Millis) -> Result<Uplink, Fault> {
        Ok(match request {
            Request::Hello(_) => Uplink::HelloReply(self.board_info()),
            Request::GetCounters => Uplink::Counters(self.state.counters),
            Request::ReadSensors(window) => Uplink::Sensors(Sensors {
                timestamp_ms: now.0,
                first: window.first,
                counts: self.read_window(*window, now)?,
            }),
            Request::GetProvisioning => Uplink::Provisioning(self.state.config.provisioning),
            Request::GetBootInfo => Uplink::BootInfo(self.boot_info(now)),
            _ => Uplink::Limits(self.state.limits),
        })
    }

    /// Carries out a request: `Ok(None)` = Ack, `Ok(Some(reply))`, or `Err(refusal)` = Nack
    /// or Refused.
    fn execute(&mut self, request: &Request, now: Millis) -> Result<Option<Uplink>, Refuse> {
        match request {
            Request::Hello(hello) => return self.hello(hello, now).map(Some).map_err(Refuse::from),
            // reading what the board is built for, or why it reset, changes nothing
            Request::GetProvisioning => {
                return Ok(Some(Uplink::Provisioning(self.state.config.provisioning)));
            }
            Request::GetBootInfo => return Ok(Some(Uplink::BootInfo(self.boot_info(now)))),
            Request::EmergencyStop => {
                // honoured with or without a session: stopping is always safe
                self.state.estop = true;
                let active = self
                    .stop_all(now)
                    .map_err(|Fault| ErrorCode::HardwareFault)?;
                if active {
                    self.trip(ALL_CHANNELS, TripReason::EmergencyStop, now);
                }
                return Ok(None);
            }
            _ => {}
        }
        if !self.state.session {
            return Err(ErrorCode::NoSession.into());
        }
        let fault = |Fault| Refuse::from(ErrorCode::HardwareFault);
        match request {
            Request::Hello(_)
            | Request::EmergencyStop
            | Request::Heartbeat
            | Request::GetProvisioning
            | Request::GetBootInfo => Ok(None),
            Request::Pulse(pulse) => self.pulse(pulse, now).map(|()| None),
            Request::ChannelOff(ChannelSelect::All) => {
                self.stop_all(now).map_err(fault)?;
                Ok(None)
            }
            Request::ChannelOff(ChannelSelect::One(channel)) => {
                let index = usize::from(*channel);
                if index >= self.channel_count() {
                    return Err(ErrorCode::UnknownChannel.into());
                }
                if self
                    .state
                    .closed_loop
                    .is_some_and(|run| run.channel == *channel)
                {
                    self.end_closed_loop(now, false, None).map_err(fault)?;
                }
                self.switch_off(index, now).map_err(fault)?;
                Ok(None)
            }
            Request::StartGait(gait) => self.start_gait(gait, now).map(|()| None),
            Request::StopGait => {
                self.state.gait = None;
                for index in 0..N {
                    if self
                        .state
                        .channels
                        .get(index)
                        .is_some_and(|c| c.owner() == Owner::Gait)
                    {
                        self.switch_off(index, now).map_err(fault)?;
                    }
                }
                Ok(None)
            }
            Request::ReadSensors(window) => {
                self.window_ok(*window)?;
                let counts = self.read_window(*window, now).map_err(fault)?;
                Ok(Some(Uplink::Sensors(Sensors {
                    timestamp_ms: now.0,
                    first: window.first,
                    counts,
                })))
            }
            Request::Subscribe(subscription) => {
                if subscription.period_ms == 0 {
                    return Err(ErrorCode::InvalidArgument.into());
                }
                self.window_ok(subscription.sensors)?;
                if usize::from(subscription.channels_first) >= self.channel_count() {
                    return Err(ErrorCode::UnknownChannel.into());
                }
                self.state.telemetry = Some(TelemetryRun {
                    subscription: *subscription,
                    next: now.wrapping_add(u32::from(subscription.period_ms)),
                    dropped: 0,
                });
                Ok(None)
            }
            Request::Unsubscribe => {
                self.state.telemetry = None;
                Ok(None)
            }
            Request::ClosedLoopPulse(request) => self.closed_loop(request, now).map(|()| None),
            Request::GetLimits => Ok(Some(Uplink::Limits(self.state.limits))),
            Request::SetLimits(limits) => self.set_limits(limits, now).map(Some),
            Request::GetCounters => Ok(Some(Uplink::Counters(self.state.counters))),
        }
    }

    fn hello(&mut self, hello: &Hello, now: Millis) -> Result<Uplink, ErrorCode> {
        // a Hello always starts from a clean, safe state
        let stopped = self.stop_all(now);
        self.state.telemetry = None;
        if hello.protocol_version != PROTOCOL_VERSION || hello.schema_hash != SCHEMA_HASH {
            self.state.session = false;
            return Err(ErrorCode::VersionMismatch);
        }
        stopped.map_err(|Fault| ErrorCode::HardwareFault)?;
        let s = &mut self.state;
        s.session = true;
        s.estop = false;
        s.filter = DuplicateFilter::new();
        s.limits = clamp(&s.config.limits, &s.config.caps);
        s.last_valid = now;
        Ok(Uplink::HelloReply(self.board_info()))
    }

    /// Checks common to every request that switches a channel on.
    fn actuation_allowed(&self) -> Result<(), ErrorCode> {
        if self.state.estop {
            Err(ErrorCode::EmergencyStopped)
        } else {
            Ok(())
        }
    }

    fn duty_ok(&self, duty: Duty) -> Result<u16, Refuse> {
        let max = self.state.limits.max_duty.permille();
        if !duty.is_valid() || duty.permille() > max {
            return Err(Refuse::limit(
                ErrorCode::LimitExceeded,
                LimitKind::MaxDuty,
                i32::from(max),
                u32::from(max),
            ));
        }
        if duty.permille() == 0 {
            return Err(ErrorCode::InvalidArgument.into());
        }
        Ok(duty.permille())
    }

    /// The refusal of an on-time above `max_on_ms`.
    fn max_on_refusal(&self) -> Refuse {
        let max_on = self.state.limits.max_on_ms;
        Refuse::limit(
            ErrorCode::LimitExceeded,
            LimitKind::MaxOnTime,
            i32::from(max_on),
            u32::from(max_on),
        )
    }

    /// The wire form of a start refusal.
    fn refuse(&self, refusal: Refusal) -> Refuse {
        refusal.refuse(&self.state.limits, &self.state.config, self.channels_on())
    }

    fn gait_owns(&self, channel: u8) -> bool {
        self.state
            .gait
            .is_some_and(|run| channel < run.gait.segments)
    }

    fn pulse(&mut self, pulse: &Pulse, now: Millis) -> Result<(), Refuse> {
        self.actuation_allowed()?;
        let index = usize::from(pulse.channel);
        if index >= self.channel_count() {
            return Err(ErrorCode::UnknownChannel.into());
        }
        let permille = self.duty_ok(pulse.duty)?;
        if pulse.duration_ms == 0 {
            return Err(ErrorCode::InvalidArgument.into());
        }
        if pulse.duration_ms > self.state.limits.max_on_ms {
            return Err(self.max_on_refusal());
        }
        if self.gait_owns(pulse.channel) {
            return Err(ErrorCode::Busy.into());
        }
        let duration = u32::from(pulse.duration_ms);
        let (allowed, reason) = self
            .admit(index, permille, duration, now)
            .map_err(|r| self.refuse(r))?;
        if allowed < duration {
            // a pulse is refused, never shortened: say which limit and what would fit
            let refusal = match reason {
                EndReason::Wire => Refusal::Overheat(ThermalLimit::Wire, allowed),
                EndReason::Mesh => Refusal::Overheat(ThermalLimit::Mesh, allowed),
                EndReason::Heat | EndReason::Normal => Refusal::Heat(allowed),
            };
            return Err(self.refuse(refusal));
        }
        self.switch_on(
            index,
            permille,
            duration,
            EndReason::Normal,
            Owner::Pulse,
            now,
        )
        .map_err(|Fault| ErrorCode::HardwareFault.into())
    }

    fn closed_loop(&mut self, request: &ClosedLoopPulse, now: Millis) -> Result<(), Refuse> {
        self.actuation_allowed()?;
        let index = usize::from(request.channel);
        if index >= self.channel_count() || request.channel >= self.state.config.adc_channels {
            return Err(ErrorCode::UnknownChannel.into());
        }
        let permille = self.duty_ok(request.duty)?;
        if request.max_on_ms == 0 || request.target_counts == 0 {
            return Err(ErrorCode::InvalidArgument.into());
        }
        if request.max_on_ms > self.state.limits.max_on_ms {
            return Err(self.max_on_refusal());
        }
        if self.state.closed_loop.is_some() || self.gait_owns(request.channel) {
            return Err(ErrorCode::Busy.into());
        }
        let max_on = u32::from(request.max_on_ms);
        // a closed loop starts with any headroom and is cut at the last admissible tick
        let (allowed, end_reason) = self
            .admit(index, permille, max_on, now)
            .map_err(|r| self.refuse(r))?;
        let start_counts = self
            .read_adc(request.channel, now)
            .map_err(|Fault| Refuse::from(ErrorCode::HardwareFault))?;
        self.switch_on(index, permille, allowed, end_reason, Owner::ClosedLoop, now)
            .map_err(|Fault| Refuse::from(ErrorCode::HardwareFault))?;
        self.state.closed_loop = Some(ClosedLoopRun {
            channel: request.channel,
            target_counts: request.target_counts,
            start_counts,
        });
        Ok(())
    }

    fn start_gait(&mut self, gait: &Gait, now: Millis) -> Result<(), Refuse> {
        self.actuation_allowed()?;
        gait::check_shape(gait).map_err(|_| Refuse::from(ErrorCode::InvalidArgument))?;
        if usize::from(gait.segments) > self.channel_count() {
            return Err(ErrorCode::UnknownChannel.into());
        }
        self.duty_ok(gait.duty)?;
        gait_within(gait, &self.state.limits)?;
        if self.state.gait.is_some() {
            return Err(ErrorCode::Busy.into());
        }
        self.state.gait = Some(GaitRun {
            gait: *gait,
            cycle_start: now,
            next_slot: 0,
            slot: 0,
            cycles_done: 0,
        });
        Ok(())
    }

    fn set_limits(&mut self, limits: &Limits, now: Millis) -> Result<Uplink, Refuse> {
        if let Some((kind, cap)) = above_cap(limits, &self.state.config.caps) {
            return Err(Refuse::limit(
                ErrorCode::LimitExceeded,
                kind,
                i32::try_from(cap).unwrap_or(i32::MAX),
                cap,
            ));
        }
        // a limit that admits nothing is not a limit (stopping is EmergencyStop's job)
        if limits.max_on_ms == 0
            || limits.heat_budget_ms == 0
            || limits.max_channels_on == 0
            || limits.watchdog_ms == 0
            || limits.max_duty.permille() == 0
        {
            return Err(ErrorCode::InvalidArgument.into());
        }
        // never switch running channels off behind the host's back for these two: refuse
        let running_duty = self
            .state
            .channels
            .iter()
            .map(Channel::duty)
            .max()
            .unwrap_or(0);
        if self.channels_on() > usize::from(limits.max_channels_on)
            || running_duty > limits.max_duty.permille()
        {
            return Err(ErrorCode::Busy.into());
        }
        // nor change the schedule of the running gait: it must still pass what StartGait checks
        if let Some(run) = self.state.gait
            && gait_within(&run.gait, limits).is_err()
        {
            return Err(ErrorCode::Busy.into());
        }
        self.state.limits = *limits;
        // a lower heat budget shortens running pulses (they are then cut with a HeatBudget
        // trip); a lower max_on cuts them at the new max_on (MaxOnTime trip, in `pulse_ends`)
        let model = HeatModel::of(&self.state.config);
        let budget = u32::from(limits.heat_budget_ms).saturating_mul(HEAT_ONE_MS);
        for channel in self.state.channels.iter_mut().filter(|c| c.is_on()) {
            let planned = u32::from(channel.on_ms);
            let allowed = model
                .ms_until(channel.heat, channel.duty(), budget, planned)
                .unwrap_or(0);
            if allowed < planned {
                channel.set_end(allowed, EndReason::Heat);
            }
        }
        let _ = now;
        Ok(Uplink::Limits(self.state.limits))
    }
}

/// Whether `gait` (shape already checked) fits `limits`: duty, pulse width, contracted
/// segments per slot, and its own schedule against the cool-down. The refusal names the limit.
fn gait_within(gait: &Gait, limits: &Limits) -> Result<(), Refuse> {
    let max_duty = limits.max_duty.permille();
    if gait.duty.permille() > max_duty {
        return Err(Refuse::limit(
            ErrorCode::LimitExceeded,
            LimitKind::MaxDuty,
            i32::from(max_duty),
            u32::from(max_duty),
        ));
    }
    if gait.pulse_ms > limits.max_on_ms {
        return Err(Refuse::limit(
            ErrorCode::LimitExceeded,
            LimitKind::MaxOnTime,
            i32::from(limits.max_on_ms),
            u32::from(limits.max_on_ms),
        ));
    }
    let per_slot = u16::from(gait.waves) * u16::from(gait.wave_length);
    if per_slot > u16::from(limits.max_channels_on) {
        return Err(Refuse::limit(
            ErrorCode::ChannelBudget,
            LimitKind::MaxChannelsOn,
            i32::from(limits.max_channels_on),
            u32::from(limits.max_channels_on),
        ));
    }
    let gap = min_pulse_gap_ms(gait);
    if gap < u32::from(gait.pulse_ms) + u32::from(limits.min_cooldown_ms) {
        // `allowed`: the off-time the gait's own schedule leaves a segment
        return Err(Refuse::limit(
            ErrorCode::CoolingDown,
            LimitKind::MinCooldown,
            i32::from(limits.min_cooldown_ms),
            gap.saturating_sub(u32::from(gait.pulse_ms)),
        ));
    }
    Ok(())
}

/// The first field of `limits` above its cap in `caps` (an invalid duty counts as above),
/// with the cap.
fn above_cap(limits: &Limits, caps: &Limits) -> Option<(LimitKind, u32)> {
    let checks = [
        (
            LimitKind::MaxOnTime,
            u32::from(limits.max_on_ms),
            u32::from(caps.max_on_ms),
        ),
        (
            LimitKind::HeatBudget,
            u32::from(limits.heat_budget_ms),
            u32::from(caps.heat_budget_ms),
        ),
        (
            LimitKind::MinCooldown,
            u32::from(limits.min_cooldown_ms),
            u32::from(caps.min_cooldown_ms),
        ),
        (
            LimitKind::MaxChannelsOn,
            u32::from(limits.max_channels_on),
            u32::from(caps.max_channels_on),
        ),
        (
            LimitKind::Watchdog,
            u32::from(limits.watchdog_ms),
            u32::from(caps.watchdog_ms),
        ),
        (
            LimitKind::MaxDuty,
            if limits.max_duty.is_valid() {
                u32::from(limits.max_duty.permille())
            } else {
                u32::MAX
            },
            u32::from(caps.max_duty.permille().min(1000)),
        ),
    ];
    checks
        .into_iter()
        .find(|(_, value, cap)| value > cap)
        .map(|(kind, _, cap)| (kind, cap))
}

/// Shortest time between the starts of two consecutive pulses of one segment in `gait`
/// (over a cycle and into the next); `u32::MAX` if no segment is pulsed twice per cycle.
fn min_pulse_gap_ms(gait: &Gait) -> u32 {
    let period = u32::from(gait.period_ms);
    let mut best = u32::MAX;
    for segment in 0..gait.segments {
        let mut first: Option<u32> = None;
        let mut previous: Option<u32> = None;
        for slot in 0..gait.segments {
            if !gait::contracts(gait, slot, segment) {
                continue;
            }
            let t = gait::slot_offset_ms(gait, slot);
            if let Some(p) = previous {
                best = best.min(t - p);
            }
            first = first.or(Some(t));
            previous = Some(t);
        }
        if let (Some(f), Some(p)) = (first, previous) {
            // into the next cycle
            best = best.min(period + f - p);
        }
    }
    best
}
