//! Requests: host → board.

use postcard::experimental::max_size::MaxSize;
use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use super::*;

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
