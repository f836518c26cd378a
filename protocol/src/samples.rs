//! One realistic message of every kind, for benchmarks, examples and tests of other crates
//! (the protocol's criterion bench and `meshworm-bench perf` measure the same set).
//!
//! ```
//! use meshworm_protocol::samples;
//! assert_eq!(samples::requests().len(), 16);
//! assert_eq!(samples::uplinks().len(), 15);
//! ```

use crate::{
    AdcCounts, BoardInfo, Boot, BootInfo, ChannelSelect, ClosedLoopDone, ClosedLoopPulse, Counters,
    Direction, Duty, ErrorCode, FirmwareVersion, Gait, GaitDone, GaitPhase, Hello, LimitKind,
    Limits, PROTOCOL_VERSION, Provisioning, Pulse, Refusal, Request, ResetCause, SCHEMA_HASH,
    SafetyTrip, SensorWindow, Sensors, Subscription, Telemetry, TripReason, Uplink, WatchdogTrip,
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

/// The provisioning the samples carry: the paper's coil (400 mA, 0.65 m of 100 µm NiTi wire)
/// in still air at 25 °C, on a polyester mesh.
pub fn provisioning() -> Provisioning {
    Provisioning {
        drive_current_ma: 400,
        resistance_martensite_mohm: 81_900,
        resistance_austenite_mohm: 102_376,
        heat_capacity_uj_per_k: 27_560,
        conductance_uw_per_k: 27_567,
        latent_heat_uj: 796_853,
        austenite_finish_dc: 780,
        wire_limit_dc: 1500,
        rated_ambient_dc: 250,
        mesh_coupling_permille: 500,
        mesh_time_constant_ms: 3000,
        mesh_limit_dc: 700,
        pwm_hz: 1000,
        mesh_contact_uw_per_k: 6_600,
    }
}

/// Eight ADC readings spanning the 10-bit range.
pub fn counts() -> AdcCounts {
    AdcCounts::from_slice(&[512, 530, 611, 700, 845, 901, 1000, 1023]).unwrap_or_default()
}

/// One realistic message of every request kind.
pub fn requests() -> [(&'static str, Request); 16] {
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
        ("GetProvisioning", Request::GetProvisioning),
        ("GetBootInfo", Request::GetBootInfo),
    ]
}

/// One realistic message of every uplink kind.
pub fn uplinks() -> [(&'static str, Uplink); 15] {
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
        ("Provisioning", Uplink::Provisioning(provisioning())),
        (
            "Refused",
            Uplink::Refused(Refusal {
                code: ErrorCode::Overheat,
                limit: LimitKind::WireTemperature,
                limit_value: 1500,
                allowed: 18,
            }),
        ),
        (
            "BootInfo",
            Uplink::BootInfo(BootInfo {
                cause: ResetCause::BrownOut,
                uptime_ms: 1_234_567,
            }),
        ),
    ]
}
