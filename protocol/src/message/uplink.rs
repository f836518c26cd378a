//! Uplink: board → host, replies and events.

use core::fmt;

use postcard::experimental::max_size::MaxSize;
use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use super::*;

/// A frame from the board to the host: a reply to a request or an event.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, PartialEq, Eq)]
pub enum Uplink {
    /// Reply to [`Request::Hello`].
    HelloReply(BoardInfo),
    /// The request was carried out.
    Ack,
    /// The request was refused; nothing was done.
    Nack(ErrorCode),
    /// Reply to [`Request::ReadSensors`].
    Sensors(Sensors),
    /// Reply to [`Request::GetLimits`] and [`Request::SetLimits`]: the limits now in force.
    Limits(Limits),
    /// Reply to [`Request::GetCounters`].
    Counters(Counters),
    /// Event: periodic telemetry.
    Telemetry(Telemetry),
    /// Event: an interlock switched a channel off.
    SafetyTrip(SafetyTrip),
    /// Event: the link watchdog fired while the host was silent (sent when the link returns).
    WatchdogTripped(WatchdogTrip),
    /// Event: a closed-loop pulse ended.
    ClosedLoopDone(ClosedLoopDone),
    /// Event: a gait with a cycle count finished.
    GaitDone(GaitDone),
    /// Event: the board (re)started; sent once after every reset.
    Booted(Boot),
    /// Reply to [`Request::GetProvisioning`].
    Provisioning(Provisioning),
    /// The request was refused because of a limit; nothing was done. Says which limit, its
    /// value and what the request could have had instead (every refusal that comes from a
    /// limit uses this; other refusals are [`Uplink::Nack`]).
    Refused(Refusal),
    /// Reply to [`Request::GetBootInfo`].
    BootInfo(BootInfo),
}

impl Uplink {
    /// The variant's name, as in the wire specification (`"Ack"`, `"Telemetry"`, …).
    ///
    /// ```
    /// use meshworm_protocol::Uplink;
    /// assert_eq!(Uplink::Ack.name(), "Ack");
    /// ```
    pub const fn name(&self) -> &'static str {
        match self {
            Uplink::HelloReply(_) => "HelloReply",
            Uplink::Ack => "Ack",
            Uplink::Nack(_) => "Nack",
            Uplink::Sensors(_) => "Sensors",
            Uplink::Limits(_) => "Limits",
            Uplink::Counters(_) => "Counters",
            Uplink::Telemetry(_) => "Telemetry",
            Uplink::SafetyTrip(_) => "SafetyTrip",
            Uplink::WatchdogTripped(_) => "WatchdogTripped",
            Uplink::ClosedLoopDone(_) => "ClosedLoopDone",
            Uplink::GaitDone(_) => "GaitDone",
            Uplink::Booted(_) => "Booted",
            Uplink::Provisioning(_) => "Provisioning",
            Uplink::Refused(_) => "Refused",
            Uplink::BootInfo(_) => "BootInfo",
        }
    }

    /// Whether this frame is a reply (its sequence number echoes a request) rather than an
    /// event (its sequence number is the board's event counter).
    ///
    /// ```
    /// use meshworm_protocol::Uplink;
    /// assert!(Uplink::Ack.is_reply());
    /// ```
    pub const fn is_reply(&self) -> bool {
        matches!(
            self,
            Uplink::HelloReply(_)
                | Uplink::Ack
                | Uplink::Nack(_)
                | Uplink::Sensors(_)
                | Uplink::Limits(_)
                | Uplink::Counters(_)
                | Uplink::Provisioning(_)
                | Uplink::Refused(_)
                | Uplink::BootInfo(_)
        )
    }
}

/// A firmware version, semantic-versioning style.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct FirmwareVersion {
    /// Major version.
    pub major: u8,
    /// Minor version.
    pub minor: u8,
    /// Patch version.
    pub patch: u8,
}

/// What the board says about itself in [`Uplink::HelloReply`].
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardInfo {
    /// Firmware version.
    pub firmware_version: FirmwareVersion,
    /// The board's [`crate::PROTOCOL_VERSION`].
    pub protocol_version: u16,
    /// The board's [`crate::SCHEMA_HASH`].
    pub schema_hash: u64,
    /// Number of MOSFET channels.
    pub channels: u8,
    /// Number of ADC (hall sensor) channels.
    pub adc_channels: u8,
    /// ADC resolution in bits (10 on the ATmega88PA).
    pub adc_bits: u8,
    /// Limits in force.
    pub limits: Limits,
    /// The firmware's hard caps (limits can be lowered, never raised past these).
    pub caps: Limits,
}

/// Why the board refused a request.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorCode {
    /// No such MOSFET or ADC channel.
    UnknownChannel,
    /// A duration, duty or limit is above what the limits allow.
    LimitExceeded,
    /// The board cannot take this now (e.g. a gait is running on that channel).
    Busy,
    /// The frame passed its CRC but could not be decoded as a request.
    BadFrame,
    /// `Hello` with another protocol version or schema hash.
    VersionMismatch,
    /// The channel is still in its cool-down after the last pulse.
    CoolingDown,
    /// Switching this channel on would exceed the simultaneous-channel cap.
    ChannelBudget,
    /// An argument is out of its range (e.g. zero period, empty gait).
    InvalidArgument,
    /// No session: send `Hello` first.
    NoSession,
    /// An emergency stop is latched; send `Hello` to clear it.
    EmergencyStopped,
    /// A pin or ADC reported an error while carrying out the request; every channel was
    /// switched off (see [`TripReason::HardwareFault`]).
    HardwareFault,
    /// Switching on for as long as asked would take a coil's wire or its mesh past the
    /// temperature limit the board is provisioned for ([`Provisioning`]); the
    /// [`Uplink::Refused`] reply says which and how long the channel could run now.
    Overheat,
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ErrorCode::UnknownChannel => "unknown channel",
            ErrorCode::LimitExceeded => "limit exceeded",
            ErrorCode::Busy => "busy",
            ErrorCode::BadFrame => "bad frame",
            ErrorCode::VersionMismatch => "protocol version or schema mismatch",
            ErrorCode::CoolingDown => "channel cooling down",
            ErrorCode::ChannelBudget => "too many channels on at once",
            ErrorCode::InvalidArgument => "invalid argument",
            ErrorCode::NoSession => "no session (send Hello first)",
            ErrorCode::EmergencyStopped => "emergency stop latched",
            ErrorCode::HardwareFault => "hardware fault (every channel switched off)",
            ErrorCode::Overheat => "a coil would pass its provisioned temperature limit",
        })
    }
}

impl core::error::Error for ErrorCode {}

/// Reply to [`Request::ReadSensors`].
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, PartialEq, Eq)]
pub struct Sensors {
    /// Board time of the reading, milliseconds since boot.
    pub timestamp_ms: u32,
    /// First ADC channel of `counts`.
    pub first: u8,
    /// Raw readings.
    pub counts: AdcCounts,
}

/// The board's counters (all wrap at `u32::MAX`).
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames received that passed COBS, CRC and decoding.
    pub frames_ok: u32,
    /// Frames rejected (COBS, CRC, size or decoding).
    pub frames_bad: u32,
    /// Requests executed (a retried sequence number is not counted again).
    pub executed: u32,
    /// Retried requests answered from the duplicate filter without executing them.
    pub duplicates: u32,
    /// Requests refused with a `Nack`.
    pub nacks: u32,
    /// Pulses started (by requests, gaits and closed loops).
    pub pulses: u32,
    /// Interlock trips.
    pub trips: u32,
    /// Telemetry frames dropped because the link was busy.
    pub telemetry_dropped: u32,
}

/// A gait's position in its schedule.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct GaitPhase {
    /// Completed cycles.
    pub cycle: u16,
    /// Slot within the cycle, `0..segments`.
    pub slot: u8,
}

/// A periodic telemetry event.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, PartialEq, Eq)]
pub struct Telemetry {
    /// Board time, milliseconds since boot.
    pub timestamp_ms: u32,
    /// First channel of `channels_on`.
    pub channels_first: u8,
    /// Bit `i` set: channel `channels_first + i` is on.
    pub channels_on: u32,
    /// First ADC channel of `counts`.
    pub sensors_first: u8,
    /// Raw readings.
    pub counts: AdcCounts,
    /// The running gait's phase, if any.
    pub gait: Option<GaitPhase>,
    /// Telemetry frames dropped since the previous one sent (saturating).
    pub dropped: u16,
}

/// Why an interlock switched channels off.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum TripReason {
    /// A channel reached the maximum on-time.
    MaxOnTime,
    /// A channel's I²t heat account reached [`Limits::heat_budget_ms`].
    HeatBudget,
    /// A start would have broken the cool-down.
    Cooldown,
    /// A start would have exceeded the simultaneous-channel cap.
    ChannelBudget,
    /// The link watchdog fired.
    Watchdog,
    /// An emergency stop.
    EmergencyStop,
    /// A hardware error (pin or ADC) — every channel was switched off.
    HardwareFault,
    /// The board's estimate of a coil's wire temperature reached its provisioned limit
    /// ([`Provisioning::wire_limit_dc`]): the pulse was cut or skipped.
    WireTemperature,
    /// The board's estimate of the mesh temperature at a coil would pass its provisioned limit
    /// ([`Provisioning::mesh_limit_dc`]): the pulse was cut or skipped.
    MeshTemperature,
}

/// An interlock trip.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct SafetyTrip {
    /// The channel concerned (`u8::MAX` for all channels).
    pub channel: u8,
    /// Why.
    pub reason: TripReason,
    /// Board time, milliseconds since boot.
    pub timestamp_ms: u32,
}

/// The link watchdog fired.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct WatchdogTrip {
    /// Board time when it fired, milliseconds since boot.
    pub timestamp_ms: u32,
}

/// A closed-loop pulse ended.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClosedLoopDone {
    /// The channel.
    pub channel: u8,
    /// `true` if the target deflection was reached, `false` if the time cap ended it.
    pub reached: bool,
    /// How long the channel was on, milliseconds.
    pub on_ms: u16,
    /// ADC reading when the pulse started.
    pub start_counts: u16,
    /// ADC reading when it ended.
    pub end_counts: u16,
}

/// A gait finished its cycles.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct GaitDone {
    /// Cycles completed.
    pub cycles: u16,
}

/// Why the board reset.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ResetCause {
    /// Power on.
    PowerOn,
    /// Supply brown-out.
    BrownOut,
    /// The MCU's own watchdog.
    Watchdog,
    /// Reset pin or software reset.
    External,
}

/// The board (re)started.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct Boot {
    /// Why.
    pub cause: ResetCause,
}

/// The hardware a board's thermal protection is built for: constants of the board build,
/// reported by [`Request::GetProvisioning`] and never changed by any request.
///
/// The firmware bounds every coil's wire temperature and the temperature of the mesh at the
/// coil with a model built from these figures (`meshworm-firmware`'s `thermal` module derives
/// why it is a bound): a pulse that would take either past its limit is refused
/// ([`ErrorCode::Overheat`]), cut or clipped ([`TripReason::WireTemperature`],
/// [`TripReason::MeshTemperature`]). Temperatures are in tenths of a degree Celsius.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct Provisioning {
    /// Coil current with the gate fully on, milliamperes (the supply's regulated current).
    pub drive_current_ma: u16,
    /// Coil resistance when fully martensitic (cold), milliohms.
    pub resistance_martensite_mohm: u32,
    /// Coil resistance when fully austenitic (hot), milliohms.
    pub resistance_austenite_mohm: u32,
    /// Heat capacity of one coil's wire, microjoules per kelvin.
    pub heat_capacity_uj_per_k: u32,
    /// Lowest heat conductance from one coil's wire straight to the air the board counts on
    /// (not counting the path through the mesh node), microwatts per kelvin.
    pub conductance_uw_per_k: u32,
    /// Latent heat of one coil's full martensite → austenite transformation, microjoules.
    pub latent_heat_uj: u32,
    /// Austenite finish temperature: above it the wire is fully austenitic (0.1 °C).
    pub austenite_finish_dc: i16,
    /// Highest wire temperature allowed (0.1 °C).
    pub wire_limit_dc: i16,
    /// Highest ambient temperature the board is rated for (0.1 °C).
    pub rated_ambient_dc: i16,
    /// Fraction of the wire's excess temperature the mesh at the coil reaches in steady state,
    /// permille (0 = no mesh model: only the wire is protected).
    pub mesh_coupling_permille: u16,
    /// Time constant of the mesh temperature at the coil, milliseconds.
    pub mesh_time_constant_ms: u32,
    /// Highest mesh temperature allowed (its glass transition), 0.1 °C.
    pub mesh_limit_dc: i16,
    /// PWM frequency of the gates, hertz (0 = gates that are only on or off).
    pub pwm_hz: u16,
    /// Heat conductance from the wire into the mesh node under the coil, microwatts per kelvin
    /// (0 = the mesh does not warm the wire back: the mesh is a lag of the wire only). With
    /// the coupling `k` and time constant `τₘ` above it fixes the node: its conductance to the
    /// air `G_c·(1/k − 1)` and heat capacity `τₘ·G_c/k`.
    pub mesh_contact_uw_per_k: u32,
}

/// Which limit a refusal or cut came from.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum LimitKind {
    /// [`Limits::max_on_ms`] (ms).
    MaxOnTime,
    /// [`Limits::heat_budget_ms`] (full-duty-equivalent ms).
    HeatBudget,
    /// [`Limits::min_cooldown_ms`] (ms).
    MinCooldown,
    /// [`Limits::max_channels_on`] (channels).
    MaxChannelsOn,
    /// [`Limits::watchdog_ms`] (ms).
    Watchdog,
    /// [`Limits::max_duty`] (permille).
    MaxDuty,
    /// [`Provisioning::wire_limit_dc`] (0.1 °C).
    WireTemperature,
    /// [`Provisioning::mesh_limit_dc`] (0.1 °C).
    MeshTemperature,
}

impl LimitKind {
    /// The unit of [`Refusal::limit_value`] for this limit.
    ///
    /// ```
    /// use meshworm_protocol::LimitKind;
    /// assert_eq!(LimitKind::WireTemperature.unit(), "0.1 °C");
    /// ```
    pub const fn unit(self) -> &'static str {
        match self {
            LimitKind::MaxOnTime
            | LimitKind::MinCooldown
            | LimitKind::Watchdog
            | LimitKind::HeatBudget => "ms",
            LimitKind::MaxChannelsOn => "channels",
            LimitKind::MaxDuty => "permille",
            LimitKind::WireTemperature | LimitKind::MeshTemperature => "0.1 °C",
        }
    }
}

impl fmt::Display for LimitKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LimitKind::MaxOnTime => "max on-time",
            LimitKind::HeatBudget => "heat budget",
            LimitKind::MinCooldown => "cool-down",
            LimitKind::MaxChannelsOn => "channels on at once",
            LimitKind::Watchdog => "watchdog",
            LimitKind::MaxDuty => "max duty",
            LimitKind::WireTemperature => "wire temperature limit",
            LimitKind::MeshTemperature => "mesh temperature limit",
        })
    }
}

/// A refusal that names its limit ([`Uplink::Refused`]).
///
/// ```
/// use meshworm_protocol::{ErrorCode, LimitKind, Refusal};
/// let r = Refusal { code: ErrorCode::Overheat, limit: LimitKind::WireTemperature, limit_value: 1500, allowed: 18 };
/// assert_eq!(r.to_string(), "a coil would pass its provisioned temperature limit: wire temperature limit 150.0 °C; at most 18 ms now");
/// ```
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Refusal {
    /// The refusal's code (the one a [`Uplink::Nack`] would carry).
    pub code: ErrorCode,
    /// The limit that refused.
    pub limit: LimitKind,
    /// The limit's value now, in [`LimitKind::unit`] (for a `SetLimits` above a cap: the cap).
    pub limit_value: i32,
    /// What the request could have had instead, now: for an on-time or heat limit the longest
    /// on-time (ms) that would have been admitted (0 = none); for a cool-down the ms left
    /// until it ends; for channels the channels still free; for duty the highest duty
    /// (permille); for a limit above its cap, the cap.
    pub allowed: u32,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {} ", self.code, self.limit)?;
        match self.limit {
            LimitKind::WireTemperature | LimitKind::MeshTemperature => {
                let v = self.limit_value;
                let sign = if v < 0 { "-" } else { "" };
                write!(
                    f,
                    "{sign}{}.{} °C",
                    v.unsigned_abs() / 10,
                    v.unsigned_abs() % 10
                )?;
            }
            kind => write!(f, "{} {}", self.limit_value, kind.unit())?,
        }
        match (self.code, self.limit) {
            (
                _,
                LimitKind::MaxOnTime
                | LimitKind::HeatBudget
                | LimitKind::WireTemperature
                | LimitKind::MeshTemperature,
            ) => write!(f, "; at most {} ms now", self.allowed),
            (ErrorCode::CoolingDown, LimitKind::MinCooldown) => {
                write!(f, "; {} ms left", self.allowed)
            }
            (ErrorCode::ChannelBudget, LimitKind::MaxChannelsOn) => {
                write!(f, "; {} free", self.allowed)
            }
            (_, LimitKind::MaxDuty) => write!(f, "; at most {} permille", self.allowed),
            // a SetLimits above a cap
            (_, kind) => write!(f, "; its cap is {} {}", self.allowed, kind.unit()),
        }
    }
}

/// Reply to [`Request::GetBootInfo`].
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct BootInfo {
    /// Why the board last reset.
    pub cause: ResetCause,
    /// Board time now, milliseconds since that reset (wraps after ≈ 49.7 days).
    pub uptime_ms: u32,
}
