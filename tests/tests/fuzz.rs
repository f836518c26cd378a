//! Bounded property-test versions of the cargo-fuzz targets, run in CI (2,000 cases each):
//!
//! * `protocol/fuzz` `decode_frame` / `roundtrip_fixup` → [`decoder_arbitrary_bytes`],
//!   [`decoder_crc_fixed_frames`]: no panic; every accepted frame re-encodes to itself; a
//!   correctly framed content is never rejected by the framing.
//! * `firmware-stub/fuzz` (byte input of the firmware) → [`firmware_arbitrary_bytes`],
//!   [`firmware_crc_fixed_frames`]: bytes into the real firmware over the emulator (pins-only
//!   scene, after a valid Hello so the session is open): no panic, no interlock broken (gate
//!   history against the hard caps), and the board still answers a Hello afterwards.
//!
//! `PROPTEST_CASES` overrides the case count.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use meshworm_protocol::{
    Decoder, Envelope, FrameError, Hello, PROTOCOL_VERSION, REQUEST_FRAME_MAX, Request,
    SCHEMA_HASH, UPLINK_FRAME_MAX, Uplink, encode_frame,
};
use meshworm_sim::Sim;
use meshworm_sim::scene::Scene;
use meshworm_tests::gates::{self, Bounds};
use meshworm_tests::wire;
use proptest::prelude::*;

const CASES: u32 = 2000;

fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(CASES);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn reencodes<T, const CAP: usize>(envelope: &Envelope<T>) -> Result<(), TestCaseError>
where
    T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
{
    let mut buf = [0u8; CAP];
    let n = encode_frame(envelope.seq, &envelope.body, &mut buf)
        .map_err(|e| TestCaseError::fail(format!("{e}")))?;
    let mut decoder: Decoder<CAP> = Decoder::new();
    let again: Vec<_> = buf[..n]
        .iter()
        .filter_map(|&b| decoder.push::<T>(b))
        .collect();
    prop_assert_eq!(again.len(), 1);
    prop_assert_eq!(again[0].as_ref().ok(), Some(envelope));
    Ok(())
}

/// Every result of one decoder.
type Decoded<T> = Vec<Result<Envelope<T>, FrameError>>;

fn feed_both(bytes: &[u8]) -> Result<(Decoded<Request>, Decoded<Uplink>), TestCaseError> {
    let mut requests: Decoder<REQUEST_FRAME_MAX> = Decoder::new();
    let mut uplinks: Decoder<UPLINK_FRAME_MAX> = Decoder::new();
    let (mut got_requests, mut got_uplinks) = (Vec::new(), Vec::new());
    for &byte in bytes {
        if let Some(result) = requests.push::<Request>(byte) {
            if let Ok(envelope) = &result {
                reencodes::<Request, REQUEST_FRAME_MAX>(envelope)?;
            }
            got_requests.push(result);
        }
        if let Some(result) = uplinks.push::<Uplink>(byte) {
            if let Ok(envelope) = &result {
                reencodes::<Uplink, UPLINK_FRAME_MAX>(envelope)?;
            }
            got_uplinks.push(result);
        }
    }
    Ok((got_requests, got_uplinks))
}

/// Frame contents biased towards decodable requests: a small seq, a valid variant tag, then
/// arbitrary bytes.
fn request_like_content() -> impl Strategy<Value = Vec<u8>> {
    (
        0u8..0x80,
        0u8..16,
        proptest::collection::vec(any::<u8>(), 0..22),
    )
        .prop_map(|(seq, tag, rest)| {
            let mut content = vec![seq, tag];
            content.extend(rest);
            content
        })
}

/// A fresh emulated board (no physics) with an open session.
fn board_with_session() -> Sim {
    let scene = Scene::builtin("pins-only").unwrap();
    let mut sim = Sim::new(&scene, 0).unwrap();
    sim.record_gate_history();
    let hello = Request::Hello(Hello {
        protocol_version: PROTOCOL_VERSION,
        schema_hash: SCHEMA_HASH,
    });
    sim.write_uart(&wire::request_frame(1, &hello));
    sim.advance(Duration::from_millis(5)).unwrap();
    let mut sink = [0u8; 1024];
    while sim.read_uart(&mut sink) > 0 {}
    sim
}

/// After the input: no interlock broken against the hard caps, and the board still answers.
fn board_is_safe_and_alive(sim: &mut Sim) -> Result<(), TestCaseError> {
    // let any pulse or gait the input started run out (caps: 2 s on-time, 5 s gait cycle)
    sim.advance(Duration::from_millis(300)).unwrap();
    let caps = meshworm_firmware::Config::ATMEGA88PA.caps;
    let bounds = Bounds {
        max_on: Duration::from_millis(u64::from(caps.max_on_ms)),
        min_cooldown: Duration::ZERO, // a fuzzed SetLimits may legitimately lower it to 0
        max_channels_on: usize::from(caps.max_channels_on),
        max_duty: 1.0,
        heat_budget_ms: f64::from(caps.heat_budget_ms),
        heat_tau_ms: f64::from(meshworm_firmware::Config::ATMEGA88PA.heat_time_constant_ms),
    };
    let report = gates::check(sim.gate_history(), sim.now(), &bounds);
    prop_assert!(report.violations.is_empty(), "{:?}", report.violations);
    let mut sink = [0u8; 4096];
    while sim.read_uart(&mut sink) > 0 {}
    let hello = Request::Hello(Hello {
        protocol_version: PROTOCOL_VERSION,
        schema_hash: SCHEMA_HASH,
    });
    // a lone delimiter first flushes any half frame the input left behind
    let mut frame = vec![0u8];
    frame.extend(wire::request_frame(0x7777, &hello));
    sim.write_uart(&frame);
    sim.advance(Duration::from_millis(10)).unwrap();
    let mut bytes = Vec::new();
    loop {
        let n = sim.read_uart(&mut sink);
        if n == 0 {
            break;
        }
        bytes.extend_from_slice(&sink[..n]);
    }
    let answered = wire::decode_uplinks(&bytes).into_iter().any(|f| {
        matches!(
            f,
            Ok(Envelope {
                seq: 0x7777,
                body: Uplink::HelloReply(_)
            })
        )
    });
    prop_assert!(answered, "no HelloReply after the input");
    prop_assert!(
        sim.gate_duties().iter().all(|&d| d == 0.0),
        "a Hello leaves every channel off"
    );
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    /// Arbitrary bytes into both streaming decoders.
    #[test]
    fn decoder_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        feed_both(&bytes)?;
    }

    /// Arbitrary frame contents with the CRC fixed up: every mutation reaches the parser.
    #[test]
    fn decoder_crc_fixed_frames(content in proptest::collection::vec(any::<u8>(), 0..(UPLINK_FRAME_MAX - 4))) {
        let frame = wire::fix_up(&content);
        let (requests, uplinks) = feed_both(&frame)?;
        prop_assert_eq!(uplinks.len(), 1);
        match &uplinks[0] {
            Err(FrameError::Oversize { .. } | FrameError::Cobs | FrameError::Crc { .. }) => {
                prop_assert!(false, "a correctly framed content was rejected by the framing: {:?}", uplinks[0]);
            }
            Err(FrameError::TooShort { len }) => prop_assert!(*len < 3),
            _ => {}
        }
        for result in &requests {
            let framing_error = matches!(result, Err(FrameError::Cobs | FrameError::Crc { .. }));
            prop_assert!(!framing_error, "the request decoder saw a framing error: {:?}", result);
        }
    }

    /// Arbitrary bytes into the firmware's UART over the emulator.
    #[test]
    fn firmware_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
        let mut sim = board_with_session();
        sim.write_uart(&bytes);
        sim.advance(Duration::from_millis(20)).unwrap();
        board_is_safe_and_alive(&mut sim)?;
    }

    /// CRC-fixed frames with request-like contents into the firmware, several per input, so
    /// mutations reach the request parser and the dispatcher.
    #[test]
    fn firmware_crc_fixed_frames(contents in proptest::collection::vec(request_like_content(), 1..8)) {
        let mut sim = board_with_session();
        for content in &contents {
            sim.write_uart(&wire::fix_up(content));
            sim.advance(Duration::from_millis(7)).unwrap();
        }
        board_is_safe_and_alive(&mut sim)?;
    }
}
