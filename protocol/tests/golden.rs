//! Golden bytes: the exact wire encoding of every `Request` and `Uplink` variant is pinned here,
//! and so are the worked examples of `docs/wire-format.md` (read from the document itself).
//!
//! A failure here means the wire format changed. That is only ever deliberate: bump
//! `PROTOCOL_VERSION`, update the document, then update these bytes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod common;

use common::{decode_requests, decode_uplinks, frame, hex, unhex, variant_index, variant_names};
use meshworm_protocol::*;

const WIRE_FORMAT_DOC: &str = include_str!("../../docs/wire-format.md");

fn limits_default() -> Limits {
    Limits {
        max_on_ms: 2000,
        heat_budget_ms: 350,
        min_cooldown_ms: 100,
        max_channels_on: 3,
        watchdog_ms: 1000,
        max_duty: Duty::FULL,
    }
}

fn limits_caps() -> Limits {
    Limits {
        heat_budget_ms: 400,
        watchdog_ms: 5000,
        ..limits_default()
    }
}

/// The paper's coil (400 mA, 0.65 m of 100 µm NiTi wire) in room air at 25 °C, on a polyester
/// mesh node; written out here (not taken from `samples`) so that these bytes pin the encoding
/// alone.
fn provisioning_paper_coil() -> Provisioning {
    Provisioning {
        drive_current_ma: 400,
        resistance_martensite_mohm: 65_520,
        resistance_austenite_mohm: 81_900,
        heat_capacity_uj_per_k: 27_560,
        conductance_uw_per_k: 16_319,
        latent_heat_uj: 796_853,
        austenite_finish_dc: 905,
        wire_limit_dc: 1500,
        rated_ambient_dc: 250,
        mesh_coupling_permille: 533,
        mesh_time_constant_ms: 806,
        mesh_limit_dc: 700,
        pwm_hz: 1000,
        mesh_contact_uw_per_k: 6_600,
    }
}

/// `(name, seq, request, wire bytes)`: at least one case per variant.
fn request_cases() -> Vec<(&'static str, Seq, Request, &'static str)> {
    vec![
        (
            "hello",
            0,
            Request::Hello(Hello {
                protocol_version: 1,
                schema_hash: 0x0123_4567_89ab_cdef,
            }),
            "01 01 0d 01 ef 9b af cd f8 ac d1 91 01 10 6c 00",
        ),
        (
            "hello_current",
            1,
            Request::Hello(Hello {
                protocol_version: 3,
                schema_hash: 0x27b0_e2c8_87f3_45b4,
            }),
            "02 01 0d 03 b4 8b cd bf 88 d9 b8 d8 27 5e 8c 00",
        ),
        ("heartbeat", 1, Request::Heartbeat, "05 01 01 1f 3e 00"),
        (
            "pulse",
            7,
            Request::Pulse(Pulse {
                channel: 2,
                duration_ms: 200,
                duty: Duty::FULL,
            }),
            "0a 07 02 02 c8 01 e8 07 e2 cf 00",
        ),
        (
            "pulse_max",
            u16::MAX,
            Request::Pulse(Pulse {
                channel: u8::MAX,
                duration_ms: u16::MAX,
                duty: Duty::from_raw_permille(u16::MAX),
            }),
            "0e ff ff 03 02 ff ff ff 03 ff ff 03 a0 6e 00",
        ),
        (
            "channel_off_one",
            300,
            Request::ChannelOff(ChannelSelect::One(4)),
            "04 ac 02 03 04 04 ff 44 00",
        ),
        (
            "channel_off_all",
            301,
            Request::ChannelOff(ChannelSelect::All),
            "07 ad 02 03 01 22 7c 00",
        ),
        (
            "start_gait_short_wave",
            20,
            Request::StartGait(Gait {
                waves: 1,
                wave_length: 1,
                segments: 5,
                period_ms: 2500,
                pulse_ms: 200,
                duty: Duty::FULL,
                direction: Direction::Forward,
                cycles: Some(10),
            }),
            "0c 14 04 01 01 05 c4 13 c8 01 e8 07 05 01 0a f3 5d 00",
        ),
        (
            "start_gait_long_wave_until_stopped",
            21,
            Request::StartGait(Gait {
                waves: 1,
                wave_length: 2,
                segments: 5,
                period_ms: 2500,
                pulse_ms: 200,
                duty: Duty::from_permille(500).unwrap(),
                direction: Direction::Backward,
                cycles: None,
            }),
            "0d 15 04 01 02 05 c4 13 c8 01 f4 03 01 03 96 cf 00",
        ),
        ("stop_gait", 22, Request::StopGait, "05 16 05 7f e4 00"),
        (
            "read_sensors",
            8,
            Request::ReadSensors(SensorWindow { first: 0, count: 5 }),
            "03 08 06 04 05 06 e3 00",
        ),
        (
            "subscribe",
            9,
            Request::Subscribe(Subscription {
                period_ms: 50,
                sensors: SensorWindow { first: 0, count: 5 },
                channels_first: 0,
            }),
            "04 09 07 32 02 05 03 52 1f 00",
        ),
        ("unsubscribe", 10, Request::Unsubscribe, "05 0a 08 cc 73 00"),
        (
            "closed_loop_pulse",
            11,
            Request::ClosedLoopPulse(ClosedLoopPulse {
                channel: 3,
                target_counts: 40,
                max_on_ms: 2000,
                duty: Duty::FULL,
            }),
            "0b 0b 09 03 28 d0 0f e8 07 ea 65 00",
        ),
        ("get_limits", 12, Request::GetLimits, "05 0c 0a 28 f9 00"),
        (
            "set_limits",
            13,
            Request::SetLimits(limits_default()),
            "0f 0d 0b d0 0f de 02 64 03 e8 07 e8 07 51 c3 00",
        ),
        (
            "emergency_stop",
            14,
            Request::EmergencyStop,
            "05 0e 0c 8c ff 00",
        ),
        (
            "get_counters",
            15,
            Request::GetCounters,
            "05 0f 0d 9c dc 00",
        ),
        (
            "get_provisioning",
            16,
            Request::GetProvisioning,
            "05 10 0e b2 ff 00",
        ),
        (
            "get_boot_info",
            17,
            Request::GetBootInfo,
            "05 11 0f a2 dc 00",
        ),
    ]
}

/// `(name, seq, uplink, wire bytes)`: at least one case per variant.
fn uplink_cases() -> Vec<(&'static str, Seq, Uplink, &'static str)> {
    vec![
        (
            "hello_reply",
            0,
            Uplink::HelloReply(BoardInfo {
                firmware_version: FirmwareVersion {
                    major: 0,
                    minor: 1,
                    patch: 0,
                },
                protocol_version: 1,
                schema_hash: 0x0123_4567_89ab_cdef,
                channels: 8,
                adc_channels: 8,
                adc_bits: 10,
                limits: limits_default(),
                caps: limits_caps(),
            }),
            "01 01 01 02 01 24 01 ef 9b af cd f8 ac d1 91 01 08 08 0a d0 0f de 02 64 03 e8 07 e8 07 d0 0f 90 03 64 03 88 27 e8 07 89 ea 00",
        ),
        ("ack", 7, Uplink::Ack, "05 07 01 b9 94 00"),
        (
            "nack",
            7,
            Uplink::Nack(ErrorCode::LimitExceeded),
            "06 07 02 01 4f 3f 00",
        ),
        (
            "nack_hardware_fault",
            128,
            Uplink::Nack(ErrorCode::HardwareFault),
            "07 80 01 02 0a e0 a9 00",
        ),
        (
            "nack_last",
            129,
            Uplink::Nack(ErrorCode::Overheat),
            "07 81 01 02 0b 75 cf 00",
        ),
        (
            "sensors",
            8,
            Uplink::Sensors(Sensors {
                timestamp_ms: 123_456,
                first: 0,
                counts: AdcCounts::from_slice(&[512, 600, 0]).unwrap(),
            }),
            "06 08 03 c0 c4 07 06 03 80 04 d8 04 03 29 ec 00",
        ),
        (
            "sensors_empty",
            8,
            Uplink::Sensors(Sensors {
                timestamp_ms: 0,
                first: 7,
                counts: AdcCounts::default(),
            }),
            "03 08 03 02 07 03 6a 11 00",
        ),
        (
            "limits",
            12,
            Uplink::Limits(limits_default()),
            "0f 0c 04 d0 0f de 02 64 03 e8 07 e8 07 17 4b 00",
        ),
        (
            "counters",
            15,
            Uplink::Counters(Counters {
                frames_ok: 1000,
                frames_bad: 2,
                executed: 990,
                duplicates: 3,
                nacks: 5,
                pulses: 400,
                trips: 1,
                telemetry_dropped: 0,
            }),
            "0d 0f 05 e8 07 02 de 07 03 05 90 03 01 03 10 08 00",
        ),
        (
            "telemetry",
            42,
            Uplink::Telemetry(Telemetry {
                timestamp_ms: 60_000,
                channels_first: 0,
                channels_on: 0b0_0101,
                sensors_first: 0,
                counts: AdcCounts::from_slice(&[500, 510, 520, 530, 540]).unwrap(),
                gait: Some(GaitPhase { cycle: 3, slot: 2 }),
                dropped: 0,
            }),
            "06 2a 06 e0 d4 03 02 05 0f 05 f4 03 fe 03 88 04 92 04 9c 04 01 03 02 03 ec bc 00",
        ),
        (
            "telemetry_no_gait",
            43,
            Uplink::Telemetry(Telemetry {
                timestamp_ms: 60_050,
                channels_first: 0,
                channels_on: 0,
                sensors_first: 0,
                counts: AdcCounts::default(),
                gait: None,
                dropped: 1,
            }),
            "06 2b 06 92 d5 03 01 01 01 01 04 01 6d 4b 00",
        ),
        (
            "safety_trip",
            44,
            Uplink::SafetyTrip(SafetyTrip {
                channel: 2,
                reason: TripReason::HeatBudget,
                timestamp_ms: 61_000,
            }),
            "0a 2c 07 02 01 c8 dc 03 5a d8 00",
        ),
        (
            "watchdog_tripped",
            45,
            Uplink::WatchdogTripped(WatchdogTrip {
                timestamp_ms: 70_000,
            }),
            "08 2d 08 f0 a2 04 cb 65 00",
        ),
        (
            "closed_loop_done",
            46,
            Uplink::ClosedLoopDone(ClosedLoopDone {
                channel: 3,
                reached: true,
                on_ms: 680,
                start_counts: 512,
                end_counts: 552,
            }),
            "0d 2e 09 03 01 a8 05 80 04 a8 04 9e 49 00",
        ),
        (
            "gait_done",
            47,
            Uplink::GaitDone(GaitDone { cycles: 10 }),
            "06 2f 0a 0a ea 28 00",
        ),
        (
            "booted",
            0,
            Uplink::Booted(Boot {
                cause: ResetCause::PowerOn,
            }),
            "01 02 0b 03 66 10 00",
        ),
        (
            "safety_trip_wire_temperature",
            48,
            Uplink::SafetyTrip(SafetyTrip {
                channel: 1,
                reason: TripReason::WireTemperature,
                timestamp_ms: 62_000,
            }),
            "0a 30 07 01 07 b0 e4 03 94 89 00",
        ),
        (
            "safety_trip_mesh_temperature",
            49,
            Uplink::SafetyTrip(SafetyTrip {
                channel: u8::MAX,
                reason: TripReason::MeshTemperature,
                timestamp_ms: 62_500,
            }),
            "0a 31 07 ff 08 a4 e8 03 2b cf 00",
        ),
        (
            "provisioning",
            16,
            Uplink::Provisioning(provisioning_paper_coil()),
            "25 10 0c 90 03 f0 ff 03 ec ff 04 a8 d7 01 bf 7f b5 d1 30 92 0e b8 17 f4 03 95 04 a6 06 f8 0a e8 07 c8 33 fa 40 00",
        ),
        (
            "provisioning_cold_room_on_off_gates",
            17,
            Uplink::Provisioning(Provisioning {
                rated_ambient_dc: -200,
                mesh_coupling_permille: 0,
                pwm_hz: 0,
                ..provisioning_paper_coil()
            }),
            "19 11 0c 90 03 f0 ff 03 ec ff 04 a8 d7 01 bf 7f b5 d1 30 92 0e b8 17 8f 03 05 a6 06 f8 0a 05 c8 33 d7 5a 00",
        ),
        (
            "refused",
            18,
            Uplink::Refused(Refusal {
                code: ErrorCode::Overheat,
                limit: LimitKind::WireTemperature,
                limit_value: 1500,
                allowed: 18,
            }),
            "0a 12 0d 0b 06 b8 17 12 ba dc 00",
        ),
        (
            "refused_cooldown",
            19,
            Uplink::Refused(Refusal {
                code: ErrorCode::CoolingDown,
                limit: LimitKind::MinCooldown,
                limit_value: 100,
                allowed: 37,
            }),
            "0a 13 0d 05 02 c8 01 25 eb 56 00",
        ),
        (
            "refused_last_and_extremes",
            20,
            Uplink::Refused(Refusal {
                code: ErrorCode::Overheat,
                limit: LimitKind::MeshTemperature,
                limit_value: i32::MIN,
                allowed: u32::MAX,
            }),
            "11 14 0d 0b 07 ff ff ff ff 0f ff ff ff ff 0f 5d d7 00",
        ),
        (
            "refused_negative",
            21,
            Uplink::Refused(Refusal {
                code: ErrorCode::Overheat,
                limit: LimitKind::MeshTemperature,
                limit_value: -65,
                allowed: 0,
            }),
            "07 15 0d 0b 07 81 01 03 d8 73 00",
        ),
        (
            "boot_info",
            22,
            Uplink::BootInfo(BootInfo {
                cause: ResetCause::BrownOut,
                uptime_ms: 1_234_567,
            }),
            "09 16 0e 01 87 ad 4b 2e 0c 00",
        ),
        (
            "boot_info_just_reset",
            23,
            Uplink::BootInfo(BootInfo {
                cause: ResetCause::External,
                uptime_ms: 0,
            }),
            "04 17 0e 03 03 18 80 00",
        ),
    ]
}

fn check_cases<T: serde::Serialize + PartialEq + Clone + core::fmt::Debug>(
    cases: &[(&'static str, Seq, T, &'static str)],
    decode: impl Fn(&[u8]) -> Vec<Result<Envelope<T>, FrameError>>,
) {
    let mut mismatches = Vec::new();
    for (name, seq, body, expected) in cases {
        let wire = frame(*seq, body);
        if hex(&wire) != *expected {
            mismatches.push(format!(
                "{name}: expected [{expected}] got [{}]",
                hex(&wire)
            ));
        }
    }
    assert!(
        mismatches.is_empty(),
        "wire bytes changed:\n{}",
        mismatches.join("\n")
    );
    for (name, seq, body, expected) in cases {
        // the pinned bytes decode back to the message
        let decoded = decode(&unhex(expected));
        assert_eq!(
            decoded,
            vec![Ok(Envelope {
                seq: *seq,
                body: body.clone()
            })],
            "{name}: pinned bytes do not decode to the message"
        );
    }
}

#[test]
fn every_request_variant_has_pinned_wire_bytes() {
    let cases = request_cases();
    check_cases(&cases, decode_requests);
    let names = variant_names::<Request>();
    let mut covered = vec![false; names.len()];
    for (_, _, body, _) in &cases {
        covered[variant_index(body)] = true;
    }
    for (index, name) in names.iter().enumerate() {
        assert!(
            covered[index],
            "Request::{name} (index {index}) has no golden case"
        );
    }
}

#[test]
fn every_uplink_variant_has_pinned_wire_bytes() {
    let cases = uplink_cases();
    check_cases(&cases, decode_uplinks);
    let names = variant_names::<Uplink>();
    let mut covered = vec![false; names.len()];
    for (_, _, body, _) in &cases {
        covered[variant_index(body)] = true;
    }
    for (index, name) in names.iter().enumerate() {
        assert!(
            covered[index],
            "Uplink::{name} (index {index}) has no golden case"
        );
    }
}

/// The hex after `wire:` in the code block that follows `<!-- example: NAME -->` in the doc.
fn doc_example_wire(name: &str) -> Vec<u8> {
    let marker = format!("<!-- example: {name} -->");
    let start = WIRE_FORMAT_DOC
        .find(&marker)
        .unwrap_or_else(|| panic!("docs/wire-format.md has no {marker}"));
    let line = WIRE_FORMAT_DOC[start..]
        .lines()
        .find_map(|line| line.trim().strip_prefix("wire:"))
        .unwrap_or_else(|| panic!("example {name}: no `wire:` line"));
    unhex(line)
}

#[test]
fn worked_examples_of_the_document_match_the_encoder() {
    let requests = request_cases();
    let uplinks = uplink_cases();
    let examples = [
        "pulse",
        "start_gait_short_wave",
        "ack",
        "sensors",
        "hello",
        "hello_current",
        "refused",
    ];
    for name in examples {
        let documented = doc_example_wire(name);
        let wire = if let Some((_, seq, body, _)) = requests.iter().find(|c| c.0 == name) {
            frame(*seq, body)
        } else {
            let (_, seq, body, _) = uplinks.iter().find(|c| c.0 == name).unwrap();
            frame(*seq, body)
        };
        assert_eq!(
            hex(&documented),
            hex(&wire),
            "worked example {name} in docs/wire-format.md"
        );
    }
}

/// The text of the document from `<!-- table: NAME -->` to the next heading.
fn doc_section(name: &str) -> &'static str {
    let marker = format!("<!-- table: {name} -->");
    let start = WIRE_FORMAT_DOC
        .find(&marker)
        .unwrap_or_else(|| panic!("docs/wire-format.md has no {marker}"));
    let rest = &WIRE_FORMAT_DOC[start + marker.len()..];
    &rest[..rest.find("\n#").unwrap_or(rest.len())]
}

#[test]
fn document_tables_list_every_variant_with_its_index() {
    let tables = [
        ("Request", variant_names::<Request>()),
        ("Uplink", variant_names::<Uplink>()),
        ("ChannelSelect", variant_names::<ChannelSelect>()),
        ("Direction", variant_names::<Direction>()),
        ("ErrorCode", variant_names::<ErrorCode>()),
        ("TripReason", variant_names::<TripReason>()),
        ("ResetCause", variant_names::<ResetCause>()),
        ("LimitKind", variant_names::<LimitKind>()),
    ];
    for (table, names) in tables {
        let section = doc_section(table);
        for (index, name) in names.iter().enumerate() {
            let row = format!("| {index} | `{name}`");
            assert!(
                section.contains(&row),
                "docs/wire-format.md: the {table} table lacks a row starting `{row}`"
            );
        }
        let rows = section
            .lines()
            .filter(|l| l.starts_with("| ") && l.contains(" | `"))
            .count();
        assert_eq!(
            rows,
            names.len(),
            "the {table} table has one row per variant"
        );
    }
}

/// The field names of a struct type, in wire order (from its postcard-schema description).
fn field_names<T: postcard_schema::Schema>() -> Vec<&'static str> {
    match T::SCHEMA.ty {
        postcard_schema::schema::DataModelType::Struct(fields) => {
            fields.iter().map(|f| f.name).collect()
        }
        other => panic!("{} is not a struct: {other:?}", T::SCHEMA.name),
    }
}

/// Every payload struct is described under its bold name (`**`Name`**`) in the document, which
/// names each of its fields in backticks in wire order before the next description.
#[test]
fn document_describes_every_field_of_every_payload_in_wire_order() {
    let payloads = [
        ("Hello", field_names::<Hello>()),
        ("Pulse", field_names::<Pulse>()),
        ("Gait", field_names::<Gait>()),
        ("SensorWindow", field_names::<SensorWindow>()),
        ("Subscription", field_names::<Subscription>()),
        ("ClosedLoopPulse", field_names::<ClosedLoopPulse>()),
        ("Limits", field_names::<Limits>()),
        ("BoardInfo", field_names::<BoardInfo>()),
        ("Sensors", field_names::<Sensors>()),
        ("Counters", field_names::<Counters>()),
        ("Telemetry", field_names::<Telemetry>()),
        ("SafetyTrip", field_names::<SafetyTrip>()),
        ("WatchdogTrip", field_names::<WatchdogTrip>()),
        ("ClosedLoopDone", field_names::<ClosedLoopDone>()),
        ("GaitDone", field_names::<GaitDone>()),
        ("Boot", field_names::<Boot>()),
        ("Provisioning", field_names::<Provisioning>()),
        ("Refusal", field_names::<Refusal>()),
        ("BootInfo", field_names::<BootInfo>()),
    ];
    for (payload, fields) in payloads {
        let marker = format!("**`{payload}`**");
        let start = WIRE_FORMAT_DOC
            .find(&marker)
            .unwrap_or_else(|| panic!("docs/wire-format.md does not describe {marker}"));
        let rest = &WIRE_FORMAT_DOC[start + marker.len()..];
        let end = [rest.find("**`"), rest.find("\n#")]
            .into_iter()
            .flatten()
            .min()
            .unwrap_or(rest.len());
        let mut description = &rest[..end];
        for field in fields {
            let name = format!("`{field}`");
            let at = description.find(&name).unwrap_or_else(|| {
                panic!("docs/wire-format.md: {payload} lacks its field {name} (in wire order)")
            });
            description = &description[at + name.len()..];
        }
    }
}

/// The value after `` `NAME` = `` on the document's "Current values" line (backticks and a
/// trailing "bytes"/"requests" stripped).
fn doc_current_value(name: &str) -> String {
    let marker = format!("`{name}` = ");
    let start = WIRE_FORMAT_DOC
        .find(&marker)
        .unwrap_or_else(|| panic!("docs/wire-format.md does not state {marker}"))
        + marker.len();
    WIRE_FORMAT_DOC[start..]
        .split([',', '\n', ' '])
        .next()
        .unwrap()
        .trim_matches('`')
        .to_owned()
}

/// Issue 17: a client must be able to open a session from the document alone, so the document
/// states the schema hash, and this test *extracts* it from the document and compares it with
/// the code — and every other 64-bit hex value in the document that is not one of the two
/// documented constants (the illustrative hash of Example 5, FNV-1a's offset) is it too, so no
/// stale copy survives a schema change.
#[test]
fn document_states_the_schema_hash_of_the_code() {
    let stated = doc_current_value("SCHEMA_HASH");
    let digits = stated
        .strip_prefix("0x")
        .unwrap_or_else(|| panic!("SCHEMA_HASH in the document is not hex: {stated}"));
    let value = u64::from_str_radix(digits, 16)
        .unwrap_or_else(|e| panic!("SCHEMA_HASH in the document ({stated}): {e}"));
    assert_eq!(
        value, SCHEMA_HASH,
        "docs/wire-format.md states SCHEMA_HASH = {stated}, the code has {SCHEMA_HASH:#018x}"
    );
    let known = [0x0123_4567_89ab_cdef_u64, 0xcbf2_9ce4_8422_2325];
    let bytes = WIRE_FORMAT_DOC.as_bytes();
    let mut others = 0;
    for (at, _) in WIRE_FORMAT_DOC.match_indices("0x") {
        let hex: String = WIRE_FORMAT_DOC[at + 2..]
            .chars()
            .take_while(char::is_ascii_hexdigit)
            .collect();
        let boundary = at == 0 || !bytes[at - 1].is_ascii_alphanumeric();
        if hex.len() != 16 || !boundary {
            continue;
        }
        let v = u64::from_str_radix(&hex, 16).unwrap();
        if !known.contains(&v) {
            others += 1;
            assert_eq!(
                v, SCHEMA_HASH,
                "a stale schema hash 0x{hex} in docs/wire-format.md"
            );
        }
    }
    assert!(
        others >= 3,
        "the hash appears at the top, in §8 and in Example 5b"
    );
    // and the same for the other constants on that line
    assert_eq!(
        doc_current_value("DUPLICATE_WINDOW"),
        meshworm_protocol::DUPLICATE_WINDOW.to_string()
    );
    assert_eq!(
        doc_current_value("PROTOCOL_VERSION"),
        PROTOCOL_VERSION.to_string()
    );
}

#[test]
fn document_states_the_current_sizes_and_version() {
    for fact in [
        format!("`REQUEST_FRAME_MAX` = {REQUEST_FRAME_MAX}"),
        format!("`UPLINK_FRAME_MAX` = {UPLINK_FRAME_MAX}"),
        format!("`PROTOCOL_VERSION` = {PROTOCOL_VERSION}"),
    ] {
        assert!(
            WIRE_FORMAT_DOC.contains(&fact),
            "docs/wire-format.md should say {fact}"
        );
    }
}

/// The `| a | b |` rows of a marked table whose cells are hex in backticks (or a number).
fn doc_rows(name: &str) -> Vec<(String, String)> {
    doc_section(name)
        .lines()
        .filter(|line| {
            line.starts_with("| ") && !line.starts_with("| value") && !line.starts_with("| content")
        })
        .map(|line| {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            (cells[0].to_string(), cells[1].trim_matches('`').to_string())
        })
        .collect()
}

#[test]
fn document_varint_table_matches_postcard() {
    let rows = doc_rows("varints");
    assert!(rows.len() >= 8);
    for (value, bytes) in rows {
        let value: u64 = value.split_whitespace().next().unwrap().parse().unwrap();
        let mut buf = [0u8; 10];
        let encoded = postcard::to_slice(&value, &mut buf).unwrap();
        assert_eq!(hex(encoded), bytes, "varint of {value}");
        if let Ok(small) = u16::try_from(value) {
            let mut buf = [0u8; 3];
            assert_eq!(hex(postcard::to_slice(&small, &mut buf).unwrap()), bytes);
        }
    }
}

#[test]
fn document_zigzag_table_matches_postcard() {
    let rows = doc_rows("zigzag");
    assert!(rows.len() >= 8);
    let (mut negative, mut i16_extremes) = (0, 0);
    for (value, bytes) in rows {
        let value: i64 = value.split_whitespace().next().unwrap().parse().unwrap();
        let wide = i32::try_from(value).unwrap();
        let mut buf = [0u8; 5];
        assert_eq!(
            hex(postcard::to_slice(&wide, &mut buf).unwrap()),
            bytes,
            "zigzag of {value} as i32"
        );
        if let Ok(narrow) = i16::try_from(value) {
            let mut buf = [0u8; 3];
            assert_eq!(
                hex(postcard::to_slice(&narrow, &mut buf).unwrap()),
                bytes,
                "zigzag of {value} as i16"
            );
            i16_extremes += usize::from(narrow == i16::MIN || narrow == i16::MAX);
        }
        negative += usize::from(value < 0);
    }
    assert!(negative >= 3, "the table shows negative values");
    assert_eq!(i16_extremes, 2, "the table shows both i16 extremes");
}

#[test]
fn document_cobs_table_matches_the_encoder() {
    let rows = doc_rows("cobs");
    assert!(rows.len() >= 4);
    for (content, encoded) in rows {
        let content = unhex(content.trim_matches('`'));
        let mut out = [0u8; 16];
        let n = cobs::encode(&content, &mut out);
        assert_eq!(hex(&out[..n]), encoded, "COBS of {content:02x?}");
    }
}

/// The document's claims about edge cases of the postcard subset (§3).
#[test]
fn document_postcard_edge_cases_hold() {
    // over-long varints within the maximum length are accepted by the reference decoder
    assert_eq!(postcard::from_bytes::<u16>(&[0x80, 0x00]), Ok(0));
    // a u16 varint whose value does not fit, or that is longer than 3 bytes, is invalid
    assert!(postcard::from_bytes::<u16>(&[0xff, 0xff, 0x7f]).is_err());
    assert!(postcard::from_bytes::<u16>(&[0x80, 0x80, 0x80, 0x00]).is_err());
    // i16/i32: zigzag varints, with the same rules on length and fit (§3.1.1)
    assert_eq!(
        postcard::from_bytes::<i16>(&[0xff, 0xff, 0x03]),
        Ok(i16::MIN)
    );
    assert!(postcard::from_bytes::<i16>(&[0x80, 0x80, 0x04]).is_err());
    assert!(postcard::from_bytes::<i16>(&[0x80, 0x80, 0x80, 0x00]).is_err());
    assert_eq!(
        postcard::from_bytes::<i32>(&[0xff, 0xff, 0xff, 0xff, 0x0f]),
        Ok(i32::MIN)
    );
    assert!(postcard::from_bytes::<i32>(&[0xff, 0xff, 0xff, 0xff, 0x1f]).is_err());
    // bool: only 00 and 01
    assert_eq!(postcard::from_bytes::<bool>(&[0x01]), Ok(true));
    assert!(postcard::from_bytes::<bool>(&[0x02]).is_err());
    // Option: 00 none, 01 some
    assert_eq!(postcard::from_bytes::<Option<u16>>(&[0x00]), Ok(None));
    assert_eq!(
        postcard::from_bytes::<Option<u16>>(&[0x01, 0x0a]),
        Ok(Some(10))
    );
    assert!(postcard::from_bytes::<Option<u16>>(&[0x02, 0x0a]).is_err());
    // the check value of the CRC
    assert_eq!(CRC16.checksum(b"123456789"), 0x29B1);
    // the CRC example of §6
    assert_eq!(CRC16.checksum(&unhex("07 02 02 c8 01 e8 07")), 0xCFE2);
}

/// The *kind* column of the Uplink table agrees with `Uplink::is_reply`.
#[test]
fn document_reply_or_event_kind_matches_is_reply() {
    let section = doc_section("Uplink");
    let mut seen = vec![false; variant_names::<Uplink>().len()];
    for uplink in common::samples(common::uplink(), 2000) {
        let index = variant_index(&uplink);
        let row = format!("| {index} | `");
        let line = section.lines().find(|l| l.starts_with(&row)).unwrap();
        let kind = line.trim_matches('|').split('|').nth(3).unwrap().trim();
        assert_eq!(uplink.is_reply(), kind.starts_with("reply"), "row {line}");
        assert!(uplink.is_reply() || kind.starts_with("event"), "row {line}");
        seen[index] = true;
    }
    assert!(seen.iter().all(|&s| s));
}
