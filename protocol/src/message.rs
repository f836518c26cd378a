//! The messages of the Meshworm protocol, declared once for both ends.
//!
//! * [`Request`] travels host → board. Every request frame carries a sequence number
//!   ([`Seq`]); the board answers every request with exactly one reply that echoes it.
//! * [`Uplink`] travels board → host. Its *reply* variants ([`Uplink::is_reply`]) echo the
//!   request's sequence number; its *event* variants carry the board's own event counter in the
//!   sequence field instead, so a host can count lost events.
//!
//! Rules that keep the wire small and portable:
//! * no `usize`/`isize` anywhere (3 bytes on AVR, 10 on a 64-bit host);
//! * times are milliseconds in `u16` (durations, ≤ 65.5 s) or `u32` (board timestamps);
//! * channels and ADC inputs are numbered from 0 in a `u8`;
//! * bounded collections are `heapless` vectors behind newtypes with a stated capacity.
//!
//! Enum variants are encoded by their index (postcard varint): **append new variants at the
//! end, never reorder**. Any change to a type changes [`crate::SCHEMA_HASH`].

use core::fmt;

use postcard::experimental::max_size::MaxSize;
use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

/// A frame's sequence number. Wraps around at `u16::MAX`.
pub type Seq = u16;

/// Requests every board remembers in its duplicate filter: a frame whose `(seq, CRC)` is among
/// the last `DUPLICATE_WINDOW` distinct requests the board executed in this session is answered
/// again and never executed twice (docs/wire-format.md §8.2).
///
/// A host that keeps at most `F` requests in flight, sends a new one only when its oldest is
/// settled, and resends each at most `R` times over an order-preserving link can never make the
/// board execute a request twice if `F · (R + 1) ≤ DUPLICATE_WINDOW`. The Meshworm driver keeps
/// one request in flight, so it allows up to `DUPLICATE_WINDOW − 1` resends.
///
/// ```
/// use meshworm_protocol::DUPLICATE_WINDOW;
/// let (in_flight, retries) = (1, 3); // the driver's defaults
/// assert!(in_flight * (retries + 1) <= DUPLICATE_WINDOW);
/// ```
pub const DUPLICATE_WINDOW: usize = 8;

/// Most ADC readings one frame carries ([`AdcCounts`]).
pub const MAX_SENSORS_PER_FRAME: usize = 8;

/// Most channel states one telemetry frame carries (one bit each in a `u32`).
pub const MAX_CHANNELS_PER_TELEMETRY: usize = 32;

/// A drive level: PWM duty cycle in permille, `0..=1000` (1000 = gate fully on).
///
/// A board whose MOSFET gates are plain digital outputs treats any non-zero duty as fully on.
///
/// ```
/// use meshworm_protocol::Duty;
/// assert_eq!(Duty::FULL.permille(), 1000);
/// assert_eq!(Duty::from_permille(1500), None);
/// assert_eq!(Duty::from_fraction(0.25), Some(Duty::from_permille(250).unwrap()));
/// ```
#[derive(
    Serialize,
    Deserialize,
    MaxSize,
    Schema,
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
)]
pub struct Duty(u16);

impl Duty {
    /// Gate off.
    pub const OFF: Duty = Duty(0);
    /// Gate fully on (100 %).
    pub const FULL: Duty = Duty(1000);

    /// A duty from permille; `None` above 1000.
    pub const fn from_permille(permille: u16) -> Option<Duty> {
        if permille <= 1000 {
            Some(Duty(permille))
        } else {
            None
        }
    }

    /// A duty holding any raw permille value, as it may arrive from the wire (a peer can send
    /// any `u16`). For testing a receiver's range checks; senders use [`Duty::from_permille`].
    ///
    /// ```
    /// use meshworm_protocol::Duty;
    /// assert!(!Duty::from_raw_permille(1500).is_valid());
    /// ```
    pub const fn from_raw_permille(permille: u16) -> Duty {
        Duty(permille)
    }

    /// A duty from a fraction in `[0, 1]`, rounded to the nearest permille; `None` outside.
    pub fn from_fraction(fraction: f32) -> Option<Duty> {
        if (0.0..=1.0).contains(&fraction) {
            // fraction ∈ [0, 1] so the rounded product is in 0..=1000.
            Duty::from_permille((fraction * 1000.0 + 0.5) as u16)
        } else {
            None
        }
    }

    /// The duty in permille, `0..=1000`. A value decoded from the wire may exceed 1000; use
    /// [`Duty::is_valid`] before acting on it.
    pub const fn permille(self) -> u16 {
        self.0
    }

    /// The duty as a fraction in `[0, 1]` (values above 1000 ‰ saturate at 1).
    pub fn fraction(self) -> f32 {
        f32::from(self.0.min(1000)) / 1000.0
    }

    /// Whether the value is within `0..=1000` (a decoded value may not be).
    pub const fn is_valid(self) -> bool {
        self.0 <= 1000
    }
}

impl fmt::Display for Duty {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}%", self.0 / 10, self.0 % 10)
    }
}

/// Up to [`MAX_SENSORS_PER_FRAME`] raw 10-bit ADC readings (0‥1023), in channel order.
///
/// ```
/// use meshworm_protocol::AdcCounts;
/// let counts = AdcCounts::from_slice(&[512, 600]).unwrap();
/// assert_eq!(counts.as_slice(), &[512, 600]);
/// assert!(AdcCounts::from_slice(&[0; 9]).is_none());
/// ```
#[derive(Serialize, Deserialize, Schema, Debug, Clone, Default, PartialEq, Eq, Hash)]
#[serde(transparent)]
pub struct AdcCounts(pub heapless::Vec<u16, MAX_SENSORS_PER_FRAME>);

impl AdcCounts {
    /// Copies `counts`; `None` if there are more than [`MAX_SENSORS_PER_FRAME`].
    pub fn from_slice(counts: &[u16]) -> Option<AdcCounts> {
        heapless::Vec::from_slice(counts).ok().map(AdcCounts)
    }

    /// The readings.
    pub fn as_slice(&self) -> &[u16] {
        &self.0
    }
}

impl MaxSize for AdcCounts {
    // a varint length (one byte for ≤ 127) followed by up to 8 varint u16s.
    const POSTCARD_MAX_SIZE: usize = 1 + MAX_SENSORS_PER_FRAME * u16::POSTCARD_MAX_SIZE;
}

// ───────────────────────────── requests ─────────────────────────────

/// A request from the host to the board. The board answers each with one [`Uplink`] reply
/// echoing the request's [`Seq`].
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, PartialEq, Eq)]
pub enum Request {
    /// Open a session: the board checks the version and schema hash, clears its duplicate
    /// filter and answers [`Uplink::HelloReply`] or [`Uplink::Nack`]`(`[`ErrorCode::VersionMismatch`]`)`.
    Hello(Hello),
    /// Feed the link watchdog; answered with [`Uplink::Ack`].
    Heartbeat,
    /// Switch one channel on for a duration at a drive level.
    Pulse(Pulse),
    /// Switch one channel or all channels off now (also cancels a pending pulse or closed loop).
    ChannelOff(ChannelSelect),
    /// Start the general gait of the paper's Fig. 9.
    StartGait(Gait),
    /// Stop the running gait and switch its channels off.
    StopGait,
    /// Read a window of hall-sensor ADC channels; answered with [`Uplink::Sensors`].
    ReadSensors(SensorWindow),
    /// Ask for periodic [`Uplink::Telemetry`] events (replaces any earlier subscription).
    Subscribe(Subscription),
    /// Stop telemetry.
    Unsubscribe,
    /// Keep a channel on until its hall reading has moved by a target or a time cap elapses;
    /// the board reports the outcome as [`Uplink::ClosedLoopDone`].
    ClosedLoopPulse(ClosedLoopPulse),
    /// Read the safety limits in force; answered with [`Uplink::Limits`].
    GetLimits,
    /// Lower the safety limits (each field is clamped to the firmware's hard caps; a request to
    /// raise a limit past its cap is refused with [`ErrorCode::LimitExceeded`]).
    SetLimits(Limits),
    /// Every channel off, gait stopped, closed loops aborted; latched until the next `Hello`.
    EmergencyStop,
    /// Read the board's counters; answered with [`Uplink::Counters`].
    GetCounters,
    /// Read the hardware the board's thermal protection is provisioned for; answered with
    /// [`Uplink::Provisioning`]. Allowed without a session (it changes nothing).
    GetProvisioning,
    /// Read why the board last reset and how long it has run since; answered with
    /// [`Uplink::BootInfo`]. Allowed without a session, so a host that opened the port after
    /// the `Booted` event was sent can still learn the cause.
    GetBootInfo,
}

impl Request {
    /// The variant's name, as in the wire specification (`"Pulse"`, `"GetProvisioning"`, …).
    ///
    /// ```
    /// use meshworm_protocol::Request;
    /// assert_eq!(Request::Heartbeat.name(), "Heartbeat");
    /// ```
    pub const fn name(&self) -> &'static str {
        match self {
            Request::Hello(_) => "Hello",
            Request::Heartbeat => "Heartbeat",
            Request::Pulse(_) => "Pulse",
            Request::ChannelOff(_) => "ChannelOff",
            Request::StartGait(_) => "StartGait",
            Request::StopGait => "StopGait",
            Request::ReadSensors(_) => "ReadSensors",
            Request::Subscribe(_) => "Subscribe",
            Request::Unsubscribe => "Unsubscribe",
            Request::ClosedLoopPulse(_) => "ClosedLoopPulse",
            Request::GetLimits => "GetLimits",
            Request::SetLimits(_) => "SetLimits",
            Request::EmergencyStop => "EmergencyStop",
            Request::GetCounters => "GetCounters",
            Request::GetProvisioning => "GetProvisioning",
            Request::GetBootInfo => "GetBootInfo",
        }
    }
}

/// The opening request of a session.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hello {
    /// The host's [`crate::PROTOCOL_VERSION`].
    pub protocol_version: u16,
    /// The host's [`crate::SCHEMA_HASH`].
    pub schema_hash: u64,
}

/// One pulse on one channel.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pulse {
    /// MOSFET channel, from 0.
    pub channel: u8,
    /// On-time in milliseconds (must not exceed [`Limits::max_on_ms`]).
    pub duration_ms: u16,
    /// Drive level while on.
    pub duty: Duty,
}

/// Which channels a [`Request::ChannelOff`] switches off.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelSelect {
    /// One channel.
    One(u8),
    /// Every channel.
    All,
}

/// Direction a gait's wave travels along the body.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Wave from segment 0 towards the last segment.
    Forward,
    /// Wave from the last segment towards segment 0.
    Backward,
}

/// The general gait of the paper's Fig. 9 over the first `segments` channels.
///
/// One *cycle* lasts `period_ms` and is divided into `segments` equal *slots*. In slot `k` the
/// contracted set of wave `w` (`0 ≤ w < waves`) is the `wave_length` consecutive segments
/// starting at `k + w·segments/waves` (mod `segments`, in the travel direction); every segment
/// in a contracted set is pulsed for `pulse_ms` at `duty` at the start of the slot.
/// `f = 1000 / period_ms` Hz is the wave frequency of the paper's eq. 6.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gait {
    /// Number of waves N_w (≥ 1).
    pub waves: u8,
    /// Contracted segments per wave l_w (≥ 1).
    pub wave_length: u8,
    /// Number of segments (channels 0‥segments−1) the gait runs over.
    pub segments: u8,
    /// Period of one cycle in milliseconds (1/f).
    pub period_ms: u16,
    /// Pulse width per contraction in milliseconds.
    pub pulse_ms: u16,
    /// Drive level of each pulse.
    pub duty: Duty,
    /// Travel direction of the wave.
    pub direction: Direction,
    /// Number of cycles to run, or `None` to run until [`Request::StopGait`].
    pub cycles: Option<u16>,
}

/// A window of consecutive ADC channels.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorWindow {
    /// First ADC channel.
    pub first: u8,
    /// Number of channels, `0..=MAX_SENSORS_PER_FRAME`.
    pub count: u8,
}

/// A telemetry subscription.
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct Subscription {
    /// Period between telemetry frames in milliseconds (≥ 1).
    pub period_ms: u16,
    /// ADC channels to include.
    pub sensors: SensorWindow,
    /// First MOSFET channel whose state is included (up to [`MAX_CHANNELS_PER_TELEMETRY`]).
    pub channels_first: u8,
}

/// A closed-loop pulse (paper §IV-B).
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClosedLoopPulse {
    /// MOSFET channel; its hall sensor is the ADC channel of the same number.
    pub channel: u8,
    /// Target deflection: the channel switches off once `|reading − reading at start|` reaches
    /// this many ADC counts.
    pub target_counts: u16,
    /// Time cap in milliseconds (must not exceed [`Limits::max_on_ms`]).
    pub max_on_ms: u16,
    /// Drive level while on.
    pub duty: Duty,
}

/// The board's safety limits. The firmware has compile-time hard caps for each; a host may set
/// each between 1 (0 for `min_cooldown_ms`) and its cap ([`Request::SetLimits`]), never past
/// the cap, and never so that what runs now would break (docs/wire-format.md §8.5).
#[derive(Serialize, Deserialize, MaxSize, Schema, Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Longest on-time of one pulse, milliseconds (any duty).
    pub max_on_ms: u16,
    /// An optional extra heat budget per channel, in full-duty-equivalent milliseconds: the
    /// firmware integrates the applied `duty · dt` per channel, leaking with the board's heat
    /// time constant (an I²t-style interlock); a channel whose account would pass it is refused
    /// or cut. The coils are protected by the board's provisioned thermal model
    /// ([`Provisioning`]) whatever this says; at 65535 (the usual cap and boot value) it never
    /// binds, and a host lowers it to drive more gently.
    pub heat_budget_ms: u16,
    /// Shortest off-time between two pulses on one channel, milliseconds (the one limit that
    /// is stricter when larger; 0 allowed: the coils' protection is the provisioned thermal
    /// model, not this).
    pub min_cooldown_ms: u16,
    /// Most channels on at the same time (supply budget).
    pub max_channels_on: u8,
    /// Link watchdog: with no valid frame for this long, every channel goes off.
    pub watchdog_ms: u16,
    /// Highest drive level.
    pub max_duty: Duty,
}

// ───────────────────────────── uplink ─────────────────────────────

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
