//! Size budgets: each message's largest frame on the wire, computed from `MaxSize` and checked
//! against real maximum-valued messages.
//!
//! Budgets (issue 2): the largest frame ≤ 64 bytes; a `Pulse` request ≤ 16 bytes on the wire
//! at its maximum, framing and CRC included.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod common;

use common::{frame, variant_index, variant_names};
use meshworm_protocol::frame::{frame_max, frame_max_for_len};
use meshworm_protocol::*;

/// Bytes of an enum's variant index: one, as long as the enum has fewer than 128 variants.
const TAG: usize = 1;

fn limits_max() -> Limits {
    Limits {
        max_on_ms: u16::MAX,
        heat_budget_ms: u16::MAX,
        min_cooldown_ms: u16::MAX,
        max_channels_on: u8::MAX,
        watchdog_ms: u16::MAX,
        max_duty: Duty::from_raw_permille(u16::MAX),
    }
}

/// `(variant, payload MaxSize, a maximum-valued message of that variant)` for every Request.
fn requests() -> Vec<(&'static str, usize, Request)> {
    let duty = Duty::from_raw_permille(u16::MAX);
    vec![
        (
            "Hello",
            Hello::POSTCARD_MAX_SIZE,
            Request::Hello(Hello {
                protocol_version: u16::MAX,
                schema_hash: u64::MAX,
            }),
        ),
        ("Heartbeat", 0, Request::Heartbeat),
        (
            "Pulse",
            Pulse::POSTCARD_MAX_SIZE,
            Request::Pulse(Pulse {
                channel: u8::MAX,
                duration_ms: u16::MAX,
                duty,
            }),
        ),
        (
            "ChannelOff",
            ChannelSelect::POSTCARD_MAX_SIZE,
            Request::ChannelOff(ChannelSelect::One(u8::MAX)),
        ),
        (
            "StartGait",
            Gait::POSTCARD_MAX_SIZE,
            Request::StartGait(Gait {
                waves: u8::MAX,
                wave_length: u8::MAX,
                segments: u8::MAX,
                period_ms: u16::MAX,
                pulse_ms: u16::MAX,
                duty,
                direction: Direction::Backward,
                cycles: Some(u16::MAX),
            }),
        ),
        ("StopGait", 0, Request::StopGait),
        (
            "ReadSensors",
            SensorWindow::POSTCARD_MAX_SIZE,
            Request::ReadSensors(SensorWindow {
                first: u8::MAX,
                count: u8::MAX,
            }),
        ),
        (
            "Subscribe",
            Subscription::POSTCARD_MAX_SIZE,
            Request::Subscribe(Subscription {
                period_ms: u16::MAX,
                sensors: SensorWindow {
                    first: u8::MAX,
                    count: u8::MAX,
                },
                channels_first: u8::MAX,
            }),
        ),
        ("Unsubscribe", 0, Request::Unsubscribe),
        (
            "ClosedLoopPulse",
            ClosedLoopPulse::POSTCARD_MAX_SIZE,
            Request::ClosedLoopPulse(ClosedLoopPulse {
                channel: u8::MAX,
                target_counts: u16::MAX,
                max_on_ms: u16::MAX,
                duty,
            }),
        ),
        ("GetLimits", 0, Request::GetLimits),
        (
            "SetLimits",
            Limits::POSTCARD_MAX_SIZE,
            Request::SetLimits(limits_max()),
        ),
        ("EmergencyStop", 0, Request::EmergencyStop),
        ("GetCounters", 0, Request::GetCounters),
        ("GetProvisioning", 0, Request::GetProvisioning),
        ("GetBootInfo", 0, Request::GetBootInfo),
    ]
}

/// `(variant, payload MaxSize, a maximum-valued message of that variant)` for every Uplink.
fn uplinks() -> Vec<(&'static str, usize, Uplink)> {
    let counts = AdcCounts::from_slice(&[u16::MAX; MAX_SENSORS_PER_FRAME]).unwrap();
    vec![
        (
            "HelloReply",
            BoardInfo::POSTCARD_MAX_SIZE,
            Uplink::HelloReply(BoardInfo {
                firmware_version: FirmwareVersion {
                    major: u8::MAX,
                    minor: u8::MAX,
                    patch: u8::MAX,
                },
                protocol_version: u16::MAX,
                schema_hash: u64::MAX,
                channels: u8::MAX,
                adc_channels: u8::MAX,
                adc_bits: u8::MAX,
                limits: limits_max(),
                caps: limits_max(),
            }),
        ),
        ("Ack", 0, Uplink::Ack),
        (
            "Nack",
            ErrorCode::POSTCARD_MAX_SIZE,
            Uplink::Nack(ErrorCode::Overheat),
        ),
        (
            "Sensors",
            Sensors::POSTCARD_MAX_SIZE,
            Uplink::Sensors(Sensors {
                timestamp_ms: u32::MAX,
                first: u8::MAX,
                counts: counts.clone(),
            }),
        ),
        (
            "Limits",
            Limits::POSTCARD_MAX_SIZE,
            Uplink::Limits(limits_max()),
        ),
        (
            "Counters",
            Counters::POSTCARD_MAX_SIZE,
            Uplink::Counters(Counters {
                frames_ok: u32::MAX,
                frames_bad: u32::MAX,
                executed: u32::MAX,
                duplicates: u32::MAX,
                nacks: u32::MAX,
                pulses: u32::MAX,
                trips: u32::MAX,
                telemetry_dropped: u32::MAX,
            }),
        ),
        (
            "Telemetry",
            Telemetry::POSTCARD_MAX_SIZE,
            Uplink::Telemetry(Telemetry {
                timestamp_ms: u32::MAX,
                channels_first: u8::MAX,
                channels_on: u32::MAX,
                sensors_first: u8::MAX,
                counts,
                gait: Some(GaitPhase {
                    cycle: u16::MAX,
                    slot: u8::MAX,
                }),
                dropped: u16::MAX,
            }),
        ),
        (
            "SafetyTrip",
            SafetyTrip::POSTCARD_MAX_SIZE,
            Uplink::SafetyTrip(SafetyTrip {
                channel: u8::MAX,
                reason: TripReason::MeshTemperature,
                timestamp_ms: u32::MAX,
            }),
        ),
        (
            "WatchdogTripped",
            WatchdogTrip::POSTCARD_MAX_SIZE,
            Uplink::WatchdogTripped(WatchdogTrip {
                timestamp_ms: u32::MAX,
            }),
        ),
        (
            "ClosedLoopDone",
            ClosedLoopDone::POSTCARD_MAX_SIZE,
            Uplink::ClosedLoopDone(ClosedLoopDone {
                channel: u8::MAX,
                reached: true,
                on_ms: u16::MAX,
                start_counts: u16::MAX,
                end_counts: u16::MAX,
            }),
        ),
        (
            "GaitDone",
            GaitDone::POSTCARD_MAX_SIZE,
            Uplink::GaitDone(GaitDone { cycles: u16::MAX }),
        ),
        (
            "Booted",
            Boot::POSTCARD_MAX_SIZE,
            Uplink::Booted(Boot {
                cause: ResetCause::External,
            }),
        ),
        (
            "Provisioning",
            Provisioning::POSTCARD_MAX_SIZE,
            // a signed field's widest encoding is its MIN (zigzag 0xffff, 3 bytes)
            Uplink::Provisioning(Provisioning {
                drive_current_ma: u16::MAX,
                resistance_martensite_mohm: u32::MAX,
                resistance_austenite_mohm: u32::MAX,
                heat_capacity_uj_per_k: u32::MAX,
                conductance_uw_per_k: u32::MAX,
                latent_heat_uj: u32::MAX,
                austenite_finish_dc: i16::MIN,
                wire_limit_dc: i16::MIN,
                rated_ambient_dc: i16::MIN,
                mesh_coupling_permille: u16::MAX,
                mesh_time_constant_ms: u32::MAX,
                mesh_limit_dc: i16::MIN,
                pwm_hz: u16::MAX,
                mesh_contact_uw_per_k: u32::MAX,
            }),
        ),
        (
            "Refused",
            Refusal::POSTCARD_MAX_SIZE,
            Uplink::Refused(Refusal {
                code: ErrorCode::Overheat,
                limit: LimitKind::MeshTemperature,
                limit_value: i32::MIN,
                allowed: u32::MAX,
            }),
        ),
        (
            "BootInfo",
            BootInfo::POSTCARD_MAX_SIZE,
            Uplink::BootInfo(BootInfo {
                cause: ResetCause::External,
                uptime_ms: u32::MAX,
            }),
        ),
    ]
}

/// Prints the table and checks that every maximum-valued message encodes to exactly its bound.
/// Returns the largest bound.
fn check<T: serde::Serialize>(
    direction: &str,
    rows: &[(&'static str, usize, T)],
    names: &[&'static str],
) -> usize {
    let listed: Vec<_> = rows.iter().map(|r| r.0).collect();
    assert_eq!(
        listed, names,
        "the {direction} table lists every variant in index order"
    );
    println!(
        "{direction:<8} {:<18} {:>7} {:>9} {:>9}",
        "variant", "payload", "wire max", "max-val"
    );
    let mut largest = 0;
    for (index, (name, payload_max, message)) in rows.iter().enumerate() {
        assert_eq!(variant_index(message), index, "{name}");
        let bound = frame_max_for_len(TAG + payload_max);
        let actual = frame(u16::MAX, message).len();
        println!("{direction:<8} {name:<18} {payload_max:>7} {bound:>9} {actual:>9}");
        // every field at its widest encoding and no 254-byte COBS block: exactly the bound
        assert_eq!(
            actual, bound,
            "{direction}::{name}: max-valued frame vs computed bound"
        );
        largest = largest.max(bound);
    }
    largest
}

#[test]
fn maximum_wire_size_of_every_message_is_within_budget() {
    let request_max = check("Request", &requests(), &variant_names::<Request>());
    let uplink_max = check("Uplink", &uplinks(), &variant_names::<Uplink>());
    println!("REQUEST_FRAME_MAX = {REQUEST_FRAME_MAX}, UPLINK_FRAME_MAX = {UPLINK_FRAME_MAX}");

    // the crate's buffer constants are exactly the largest variant's frame
    assert_eq!(REQUEST_FRAME_MAX, request_max);
    assert_eq!(UPLINK_FRAME_MAX, uplink_max);
    assert_eq!(REQUEST_FRAME_MAX, frame_max::<Request>());
    assert_eq!(UPLINK_FRAME_MAX, frame_max::<Uplink>());

    // the budgets of issue 2
    assert!(
        REQUEST_FRAME_MAX.max(UPLINK_FRAME_MAX) <= 64,
        "largest frame ≤ 64 bytes"
    );
    let pulse = frame_max_for_len(TAG + Pulse::POSTCARD_MAX_SIZE);
    println!("Pulse request at its maximum: {pulse} bytes on the wire (budget 16)");
    assert!(pulse <= 16, "Pulse request ≤ 16 bytes on the wire");
}

const WIRE_FORMAT_DOC: &str = include_str!("../../docs/wire-format.md");

/// `(variant, payload max, wire max)` from one side of the size table of docs/wire-format.md
/// (§9, after `<!-- table: sizes -->`): `left` for requests, else uplinks.
fn documented_sizes(left: bool) -> Vec<(String, usize, usize)> {
    let marker = "<!-- table: sizes -->";
    let start = WIRE_FORMAT_DOC
        .find(marker)
        .unwrap_or_else(|| panic!("docs/wire-format.md has no {marker}"));
    let section = &WIRE_FORMAT_DOC[start + marker.len()..];
    let section = &section[..section.find("\n\n").unwrap_or(section.len())];
    section
        .lines()
        .filter(|line| line.starts_with("| ") && !line.starts_with("| request"))
        .filter_map(|line| {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            assert_eq!(cells.len(), 7, "size table row {line:?}");
            let side = if left { &cells[0..3] } else { &cells[4..7] };
            (!side[0].is_empty()).then(|| {
                (
                    side[0].to_string(),
                    side[1].parse().unwrap(),
                    side[2].parse().unwrap(),
                )
            })
        })
        .collect()
}

/// The size table of the document lists every variant, in index order, with its computed
/// payload maximum and frame bound.
#[test]
fn document_size_table_matches_the_computed_bounds() {
    fn expected<T>(rows: &[(&'static str, usize, T)]) -> Vec<(String, usize, usize)> {
        rows.iter()
            .map(|(name, payload, _)| {
                (
                    (*name).to_string(),
                    *payload,
                    frame_max_for_len(TAG + payload),
                )
            })
            .collect()
    }
    assert_eq!(documented_sizes(true), expected(&requests()), "requests");
    assert_eq!(documented_sizes(false), expected(&uplinks()), "uplinks");
}

#[test]
fn typical_pulse_is_smaller_than_its_maximum() {
    // the paper's drive pulse: 200 ms at full duty on channel 2, a 1-byte seq
    let wire = frame(
        7,
        &Request::Pulse(Pulse {
            channel: 2,
            duration_ms: 200,
            duty: Duty::FULL,
        }),
    );
    assert_eq!(wire.len(), 11);
}
