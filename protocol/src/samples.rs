//! One realistic message of every kind, for benchmarks, examples and tests of other crates
//! (the protocol's criterion bench and `meshworm-bench perf` measure the same set).
//!
//! ```
//! use meshworm_protocol::samples;
//! assert_eq!(samples::requests().len(), 14);
//! assert_eq!(samples::uplinks().len(), 12);
//! ```

use crate::{
    AdcCounts, BoardInfo, Boot, ChannelSelect, ClosedLoopDone, ClosedLoopPulse, Counters,
    Direction, Duty, ErrorCode, FirmwareVersion, Gait, GaitDone, GaitPhase, Hello, Limits,
    PROTOCOL_VERSION, Pulse, Request, ResetCause, SCHEMA_HASH, SafetyTrip, SensorWindow, Sensors,
    Subscription, Telemetry, TripReason, Uplink, WatchdogTrip,
};

/// The limits the samples carry.
pub fn limits() -> Limits {
    Limits {
        max_on_ms: 2000,
        heat_budget_ms: 350,
        min_cooldown_ms: 100,
        max_channels_on: 3,
        watchdog_ms: 1000,
        max_duty: Duty::FULL,
    }
}

/// Eight ADC readings spanning the 10-bit range.
pub fn counts() -> AdcCounts {
    AdcCounts::from_slice(&[512, 530, 611, 700, 845, 901, 1000, 1023]).unwrap_or_default()
}

/// One realistic message of every request kind.
pub fn requests() -> [(&'static str, Request); 14] {
    let duty = Duty::from_raw_permille(750);
    [
        (
            "Hello",
            Request::Hello(Hello {
                protocol_version: PROTOCOL_VERSION,
                schema_hash: SCHEMA_HASH,
            }),
        ),
        ("Heartbeat", Request::Heartbeat),
        (
            "Pulse",
            Request::Pulse(Pulse {
                channel: 3,
                duration_ms: 200,
                duty,
            }),
        ),
        ("ChannelOff", Request::ChannelOff(ChannelSelect::One(3))),
        (
            "StartGait",
            Request::StartGait(Gait {
                waves: 1,
                wave_length: 1,
                segments: 5,
                period_ms: 2500,
                pulse_ms: 200,
                duty: Duty::FULL,
                direction: Direction::Forward,
                cycles: Some(8),
            }),
        ),
        ("StopGait", Request::StopGait),
        (
            "ReadSensors",
            Request::ReadSensors(SensorWindow { first: 0, count: 8 }),
        ),
        (
            "Subscribe",
            Request::Subscribe(Subscription {
                period_ms: 20,
                sensors: SensorWindow { first: 0, count: 8 },
                channels_first: 0,
            }),
        ),
        ("Unsubscribe", Request::Unsubscribe),
        (
            "ClosedLoopPulse",
            Request::ClosedLoopPulse(ClosedLoopPulse {
                channel: 2,
                target_counts: 180,
                max_on_ms: 2000,
                duty,
            }),
        ),
        ("GetLimits", Request::GetLimits),
        ("SetLimits", Request::SetLimits(limits())),
        ("EmergencyStop", Request::EmergencyStop),
        ("GetCounters", Request::GetCounters),
    ]
}

/// One realistic message of every uplink kind.
pub fn uplinks() -> [(&'static str, Uplink); 12] {
    [
        (
            "HelloReply",
            Uplink::HelloReply(BoardInfo {
                firmware_version: FirmwareVersion {
                    major: 0,
                    minor: 1,
                    patch: 0,
                },
                protocol_version: PROTOCOL_VERSION,
                schema_hash: SCHEMA_HASH,
                channels: 8,
                adc_channels: 8,
                adc_bits: 10,
                limits: limits(),
                caps: limits(),
            }),
        ),
        ("Ack", Uplink::Ack),
        ("Nack", Uplink::Nack(ErrorCode::CoolingDown)),
        (
            "Sensors",
            Uplink::Sensors(Sensors {
                timestamp_ms: 1_234_567,
                first: 0,
                counts: counts(),
            }),
        ),
        ("Limits", Uplink::Limits(limits())),
        (
            "Counters",
            Uplink::Counters(Counters {
                frames_ok: 123_456,
                frames_bad: 3,
                executed: 123_400,
                duplicates: 12,
                nacks: 40,
                pulses: 9_000,
                trips: 1,
                telemetry_dropped: 0,
            }),
        ),
        (
            "Telemetry",
            Uplink::Telemetry(Telemetry {
                timestamp_ms: 1_234_567,
                channels_first: 0,
                channels_on: 0b0001_0010,
                sensors_first: 0,
                counts: counts(),
                gait: Some(GaitPhase { cycle: 17, slot: 3 }),
                dropped: 0,
            }),
        ),
        (
            "SafetyTrip",
            Uplink::SafetyTrip(SafetyTrip {
                channel: 4,
                reason: TripReason::HeatBudget,
                timestamp_ms: 1_234_567,
            }),
        ),
        (
            "WatchdogTripped",
            Uplink::WatchdogTripped(WatchdogTrip {
                timestamp_ms: 1_234_567,
            }),
        ),
        (
            "ClosedLoopDone",
            Uplink::ClosedLoopDone(ClosedLoopDone {
                channel: 2,
                reached: true,
                on_ms: 680,
                start_counts: 512,
                end_counts: 700,
            }),
        ),
        ("GaitDone", Uplink::GaitDone(GaitDone { cycles: 8 })),
        (
            "Booted",
            Uplink::Booted(Boot {
                cause: ResetCause::PowerOn,
            }),
        ),
    ]
}
