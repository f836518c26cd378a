//! Shared helpers for the protocol's integration tests: hex, frame encode/decode, and proptest
//! strategies covering every `Request` and `Uplink` variant and the edges of every field range.
#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    missing_docs
)]

use meshworm_protocol::{
    AdcCounts, BoardInfo, Boot, BootInfo, ChannelSelect, ClosedLoopDone, ClosedLoopPulse, Counters,
    Decoder, Direction, Duty, Envelope, ErrorCode, FirmwareVersion, FrameError, Gait, GaitDone,
    GaitPhase, Hello, LimitKind, Limits, MAX_SENSORS_PER_FRAME, Provisioning, Pulse,
    REQUEST_FRAME_MAX, Refusal, Request, ResetCause, SafetyTrip, SensorWindow, Sensors, Seq,
    Subscription, Telemetry, TripReason, UPLINK_FRAME_MAX, Uplink, WatchdogTrip, encode_frame,
};
use postcard_schema::Schema;
use postcard_schema::schema::DataModelType;
use proptest::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Lower-case hex with a space between bytes: `"0d 07 02"`.
pub fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Parses hex bytes separated by whitespace.
pub fn unhex(text: &str) -> Vec<u8> {
    text.split_whitespace()
        .map(|pair| u8::from_str_radix(pair, 16).unwrap_or_else(|_| panic!("bad hex {pair:?}")))
        .collect()
}

/// One frame on the wire (delimiter included).
pub fn frame<T: Serialize>(seq: Seq, body: &T) -> Vec<u8> {
    let mut out = [0u8; 128];
    let n = encode_frame(seq, body, &mut out).unwrap();
    out[..n].to_vec()
}

/// Every result a fresh decoder yields for `bytes`.
pub fn decode_all<T: DeserializeOwned, const CAP: usize>(
    bytes: &[u8],
) -> Vec<Result<Envelope<T>, FrameError>> {
    let mut decoder: Decoder<CAP> = Decoder::new();
    bytes.iter().filter_map(|&b| decoder.push::<T>(b)).collect()
}

pub fn decode_requests(bytes: &[u8]) -> Vec<Result<Envelope<Request>, FrameError>> {
    decode_all::<Request, REQUEST_FRAME_MAX>(bytes)
}

pub fn decode_uplinks(bytes: &[u8]) -> Vec<Result<Envelope<Uplink>, FrameError>> {
    decode_all::<Uplink, UPLINK_FRAME_MAX>(bytes)
}

/// The variant names of an enum type, in index order (from its postcard-schema description).
pub fn variant_names<T: Schema>() -> Vec<&'static str> {
    match T::SCHEMA.ty {
        DataModelType::Enum(variants) => variants.iter().map(|v| v.name).collect(),
        other => panic!("{} is not an enum: {other:?}", T::SCHEMA.name),
    }
}

/// The variant index of a message: the first byte of its postcard encoding (every enum here
/// has fewer than 128 variants, so the index varint is one byte).
pub fn variant_index<T: Serialize>(body: &T) -> usize {
    let mut buf = [0u8; 64];
    usize::from(postcard::to_slice(body, &mut buf).unwrap()[0])
}

/// A proptest configuration with `cases` cases. Failures are not persisted to files (the
/// tests live in `tests/`, where proptest finds no source root); a failure prints its
/// minimal input instead.
pub fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

// ───────────────────────────── strategies ─────────────────────────────

/// u16 values biased to varint length boundaries (1, 2 and 3 bytes).
pub fn u16_edge() -> impl Strategy<Value = u16> {
    prop_oneof![
        4 => any::<u16>(),
        2 => 0u16..128,
        2 => 128u16..16384,
        1 => prop::sample::select(vec![0u16, 1, 127, 128, 16383, 16384, u16::MAX - 1, u16::MAX]),
    ]
}

/// u32 values biased to varint length boundaries (1 to 5 bytes).
pub fn u32_edge() -> impl Strategy<Value = u32> {
    prop_oneof![
        4 => any::<u32>(),
        2 => 0u32..128,
        2 => 128u32..(1 << 21),
        1 => prop::sample::select(vec![
            0u32, 127, 128, (1 << 14) - 1, 1 << 14, (1 << 21) - 1, 1 << 21, (1 << 28) - 1,
            1 << 28, u32::MAX,
        ]),
    ]
}

/// u64 values biased to varint length boundaries (1 to 10 bytes).
pub fn u64_edge() -> impl Strategy<Value = u64> {
    prop_oneof![
        4 => any::<u64>(),
        2 => 0u64..128,
        1 => prop::sample::select(vec![0u64, 127, 128, (1 << 63) - 1, 1 << 63, u64::MAX]),
    ]
}

/// i16 values biased to the zigzag varint length boundaries (1, 2 and 3 bytes: |n| < 2⁶, < 2¹³,
/// the rest).
pub fn i16_edge() -> impl Strategy<Value = i16> {
    prop_oneof![
        4 => any::<i16>(),
        2 => -64i16..64,
        2 => -8192i16..8192,
        1 => prop::sample::select(vec![
            0i16, -1, 1, 63, 64, -64, -65, 8191, 8192, -8192, -8193, i16::MIN, i16::MIN + 1,
            i16::MAX - 1, i16::MAX,
        ]),
    ]
}

/// i32 values biased to the zigzag varint length boundaries (1 to 5 bytes: |n| < 2⁶, 2¹³, 2²⁰,
/// 2²⁷, the rest).
pub fn i32_edge() -> impl Strategy<Value = i32> {
    prop_oneof![
        4 => any::<i32>(),
        2 => -64i32..64,
        2 => -(1i32 << 20)..(1 << 20),
        1 => prop::sample::select(vec![
            0i32, -1, 1, 63, 64, -64, -65, (1 << 13) - 1, 1 << 13, -(1 << 13), -(1 << 13) - 1,
            (1 << 20) - 1, 1 << 20, -(1 << 20), -(1 << 20) - 1, (1 << 27) - 1, 1 << 27,
            -(1 << 27), -(1 << 27) - 1, i32::MIN, i32::MIN + 1, i32::MAX - 1, i32::MAX,
        ]),
    ]
}

/// Any duty: mostly valid (0‥1000 ‰), but also every out-of-range `u16` a peer may send.
pub fn duty() -> impl Strategy<Value = Duty> {
    prop_oneof![
        3 => (0u16..=1000).prop_map(|p| Duty::from_permille(p).unwrap()),
        1 => Just(Duty::FULL),
        1 => Just(Duty::OFF),
        2 => u16_edge().prop_map(Duty::from_raw_permille),
    ]
}

pub fn adc_counts() -> impl Strategy<Value = AdcCounts> {
    prop::collection::vec(u16_edge(), 0..=MAX_SENSORS_PER_FRAME)
        .prop_map(|v| AdcCounts::from_slice(&v).unwrap())
}

pub fn hello() -> impl Strategy<Value = Hello> {
    (u16_edge(), u64_edge()).prop_map(|(protocol_version, schema_hash)| Hello {
        protocol_version,
        schema_hash,
    })
}

pub fn pulse() -> impl Strategy<Value = Pulse> {
    (any::<u8>(), u16_edge(), duty()).prop_map(|(channel, duration_ms, duty)| Pulse {
        channel,
        duration_ms,
        duty,
    })
}

pub fn channel_select() -> impl Strategy<Value = ChannelSelect> {
    prop_oneof![
        any::<u8>().prop_map(ChannelSelect::One),
        Just(ChannelSelect::All)
    ]
}

pub fn direction() -> impl Strategy<Value = Direction> {
    prop_oneof![Just(Direction::Forward), Just(Direction::Backward)]
}

pub fn gait() -> impl Strategy<Value = Gait> {
    (
        any::<u8>(),
        any::<u8>(),
        any::<u8>(),
        u16_edge(),
        u16_edge(),
        duty(),
        direction(),
        proptest::option::of(u16_edge()),
    )
        .prop_map(
            |(waves, wave_length, segments, period_ms, pulse_ms, duty, direction, cycles)| Gait {
                waves,
                wave_length,
                segments,
                period_ms,
                pulse_ms,
                duty,
                direction,
                cycles,
            },
        )
}

pub fn sensor_window() -> impl Strategy<Value = SensorWindow> {
    (any::<u8>(), any::<u8>()).prop_map(|(first, count)| SensorWindow { first, count })
}

pub fn subscription() -> impl Strategy<Value = Subscription> {
    (u16_edge(), sensor_window(), any::<u8>()).prop_map(|(period_ms, sensors, channels_first)| {
        Subscription {
            period_ms,
            sensors,
            channels_first,
        }
    })
}

pub fn closed_loop_pulse() -> impl Strategy<Value = ClosedLoopPulse> {
    (any::<u8>(), u16_edge(), u16_edge(), duty()).prop_map(
        |(channel, target_counts, max_on_ms, duty)| ClosedLoopPulse {
            channel,
            target_counts,
            max_on_ms,
            duty,
        },
    )
}

pub fn limits() -> impl Strategy<Value = Limits> {
    (
        u16_edge(),
        u16_edge(),
        u16_edge(),
        any::<u8>(),
        u16_edge(),
        duty(),
    )
        .prop_map(
            |(
                max_on_ms,
                heat_budget_ms,
                min_cooldown_ms,
                max_channels_on,
                watchdog_ms,
                max_duty,
            )| {
                Limits {
                    max_on_ms,
                    heat_budget_ms,
                    min_cooldown_ms,
                    max_channels_on,
                    watchdog_ms,
                    max_duty,
                }
            },
        )
}

/// Every variant of a field-less enum, by decoding each variant index: covers variants
/// appended to `message.rs` without touching this file.
pub fn unit_enum<T: Schema + DeserializeOwned + core::fmt::Debug + Clone + 'static>()
-> impl Strategy<Value = T> {
    let count = u8::try_from(variant_names::<T>().len()).unwrap();
    (0..count).prop_map(|index| postcard::from_bytes::<T>(&[index]).unwrap())
}

/// Every `Request` variant, each field over its whole range.
pub fn request() -> impl Strategy<Value = Request> {
    prop_oneof![
        hello().prop_map(Request::Hello),
        Just(Request::Heartbeat),
        pulse().prop_map(Request::Pulse),
        channel_select().prop_map(Request::ChannelOff),
        gait().prop_map(Request::StartGait),
        Just(Request::StopGait),
        sensor_window().prop_map(Request::ReadSensors),
        subscription().prop_map(Request::Subscribe),
        Just(Request::Unsubscribe),
        closed_loop_pulse().prop_map(Request::ClosedLoopPulse),
        Just(Request::GetLimits),
        limits().prop_map(Request::SetLimits),
        Just(Request::EmergencyStop),
        Just(Request::GetCounters),
        Just(Request::GetProvisioning),
        Just(Request::GetBootInfo),
    ]
}

pub fn firmware_version() -> impl Strategy<Value = FirmwareVersion> {
    (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(major, minor, patch)| FirmwareVersion {
        major,
        minor,
        patch,
    })
}

pub fn board_info() -> impl Strategy<Value = BoardInfo> {
    (
        firmware_version(),
        u16_edge(),
        u64_edge(),
        any::<u8>(),
        any::<u8>(),
        any::<u8>(),
        limits(),
        limits(),
    )
        .prop_map(
            |(
                firmware_version,
                protocol_version,
                schema_hash,
                channels,
                adc_channels,
                adc_bits,
                limits,
                caps,
            )| BoardInfo {
                firmware_version,
                protocol_version,
                schema_hash,
                channels,
                adc_channels,
                adc_bits,
                limits,
                caps,
            },
        )
}

pub fn error_code() -> impl Strategy<Value = ErrorCode> {
    unit_enum::<ErrorCode>()
}

pub fn sensors() -> impl Strategy<Value = Sensors> {
    (u32_edge(), any::<u8>(), adc_counts()).prop_map(|(timestamp_ms, first, counts)| Sensors {
        timestamp_ms,
        first,
        counts,
    })
}

pub fn counters() -> impl Strategy<Value = Counters> {
    (
        u32_edge(),
        u32_edge(),
        u32_edge(),
        u32_edge(),
        u32_edge(),
        u32_edge(),
        u32_edge(),
        u32_edge(),
    )
        .prop_map(
            |(
                frames_ok,
                frames_bad,
                executed,
                duplicates,
                nacks,
                pulses,
                trips,
                telemetry_dropped,
            )| Counters {
                frames_ok,
                frames_bad,
                executed,
                duplicates,
                nacks,
                pulses,
                trips,
                telemetry_dropped,
            },
        )
}

pub fn telemetry() -> impl Strategy<Value = Telemetry> {
    (
        u32_edge(),
        any::<u8>(),
        u32_edge(),
        any::<u8>(),
        adc_counts(),
        proptest::option::of(
            (u16_edge(), any::<u8>()).prop_map(|(cycle, slot)| GaitPhase { cycle, slot }),
        ),
        u16_edge(),
    )
        .prop_map(
            |(timestamp_ms, channels_first, channels_on, sensors_first, counts, gait, dropped)| {
                Telemetry {
                    timestamp_ms,
                    channels_first,
                    channels_on,
                    sensors_first,
                    counts,
                    gait,
                    dropped,
                }
            },
        )
}

pub fn trip_reason() -> impl Strategy<Value = TripReason> {
    unit_enum::<TripReason>()
}

pub fn reset_cause() -> impl Strategy<Value = ResetCause> {
    unit_enum::<ResetCause>()
}

pub fn limit_kind() -> impl Strategy<Value = LimitKind> {
    unit_enum::<LimitKind>()
}

/// Every field over its whole range (signed temperatures included: a peer may send any value).
pub fn provisioning() -> impl Strategy<Value = Provisioning> {
    (
        (
            u16_edge(),
            u32_edge(),
            u32_edge(),
            u32_edge(),
            u32_edge(),
            u32_edge(),
        ),
        (
            i16_edge(),
            i16_edge(),
            i16_edge(),
            u16_edge(),
            u32_edge(),
            i16_edge(),
            u16_edge(),
            u32_edge(),
        ),
    )
        .prop_map(
            |(
                (
                    drive_current_ma,
                    resistance_martensite_mohm,
                    resistance_austenite_mohm,
                    heat_capacity_uj_per_k,
                    conductance_uw_per_k,
                    latent_heat_uj,
                ),
                (
                    austenite_finish_dc,
                    wire_limit_dc,
                    rated_ambient_dc,
                    mesh_coupling_permille,
                    mesh_time_constant_ms,
                    mesh_limit_dc,
                    pwm_hz,
                    mesh_contact_uw_per_k,
                ),
            )| Provisioning {
                drive_current_ma,
                resistance_martensite_mohm,
                resistance_austenite_mohm,
                heat_capacity_uj_per_k,
                conductance_uw_per_k,
                latent_heat_uj,
                austenite_finish_dc,
                wire_limit_dc,
                rated_ambient_dc,
                mesh_coupling_permille,
                mesh_time_constant_ms,
                mesh_limit_dc,
                pwm_hz,
                mesh_contact_uw_per_k,
            },
        )
}

pub fn refusal() -> impl Strategy<Value = Refusal> {
    (error_code(), limit_kind(), i32_edge(), u32_edge()).prop_map(
        |(code, limit, limit_value, allowed)| Refusal {
            code,
            limit,
            limit_value,
            allowed,
        },
    )
}

pub fn boot_info() -> impl Strategy<Value = BootInfo> {
    (reset_cause(), u32_edge()).prop_map(|(cause, uptime_ms)| BootInfo { cause, uptime_ms })
}

/// Every `Uplink` variant, each field over its whole range.
pub fn uplink() -> impl Strategy<Value = Uplink> {
    prop_oneof![
        board_info().prop_map(Uplink::HelloReply),
        Just(Uplink::Ack),
        error_code().prop_map(Uplink::Nack),
        sensors().prop_map(Uplink::Sensors),
        limits().prop_map(Uplink::Limits),
        counters().prop_map(Uplink::Counters),
        telemetry().prop_map(Uplink::Telemetry),
        (any::<u8>(), trip_reason(), u32_edge()).prop_map(|(channel, reason, timestamp_ms)| {
            Uplink::SafetyTrip(SafetyTrip {
                channel,
                reason,
                timestamp_ms,
            })
        }),
        u32_edge().prop_map(|timestamp_ms| Uplink::WatchdogTripped(WatchdogTrip { timestamp_ms })),
        (
            any::<u8>(),
            any::<bool>(),
            u16_edge(),
            u16_edge(),
            u16_edge()
        )
            .prop_map(|(channel, reached, on_ms, start_counts, end_counts)| {
                Uplink::ClosedLoopDone(ClosedLoopDone {
                    channel,
                    reached,
                    on_ms,
                    start_counts,
                    end_counts,
                })
            }),
        u16_edge().prop_map(|cycles| Uplink::GaitDone(GaitDone { cycles })),
        reset_cause().prop_map(|cause| Uplink::Booted(Boot { cause })),
        provisioning().prop_map(Uplink::Provisioning),
        refusal().prop_map(Uplink::Refused),
        boot_info().prop_map(Uplink::BootInfo),
    ]
}

/// `n` deterministic samples of a strategy (same values on every run).
pub fn samples<S: Strategy>(strategy: S, n: usize) -> Vec<S::Value> {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    (0..n)
        .map(|_| strategy.new_tree(&mut runner).unwrap().current())
        .collect()
}
