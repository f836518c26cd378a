//! Bounded property-test version of the cargo-fuzz target `driver/fuzz` `frame_reader`, run in
//! CI: arbitrary byte streams (garbage, partial and oversize frames, well-framed uplinks with
//! fuzzed bodies and sequence numbers, events mid-session, time passing, disconnects) into the
//! driver's frame reader while the client makes calls, with and without the reconnect policy.
//! No panic, no hang, every error typed, counters consistent. `PROPTEST_CASES` overrides the
//! case count (default 3000).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

#[path = "../fuzz/harness.rs"]
mod harness;

use proptest::prelude::*;

fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(3000);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Scripts that lean towards well-framed uplinks so sessions get far.
fn script() -> impl Strategy<Value = Vec<u8>> {
    let op = prop_oneof![
        3 => (0x80u8..0xa0, prop::collection::vec(any::<u8>(), 1..20)).prop_map(|(op, body)| {
            let mut v = vec![op, u8::try_from(body.len()).unwrap()];
            v.extend(body);
            v
        }),
        2 => (0xa0u8..0xc0, any::<u16>(), prop::collection::vec(any::<u8>(), 1..20)).prop_map(
            |(op, seq, body)| {
                let mut v = vec![op];
                v.extend(seq.to_le_bytes());
                v.push(u8::try_from(body.len()).unwrap());
                v.extend(body);
                v
            }
        ),
        2 => (0u8..0x80, prop::collection::vec(any::<u8>(), 0..64)).prop_map(|(op, bytes)| {
            let mut v = vec![op];
            v.extend(bytes);
            v
        }),
        2 => (0xc0u8..0xf0).prop_map(|op| vec![op]),
        1 => (0xf0u8..=0xff).prop_map(|op| vec![op]),
    ];
    prop::collection::vec(op, 0..60).prop_map(|ops| ops.concat())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn arbitrary_streams_into_the_frame_reader(flags in any::<u8>(), script in script()) {
        let mut data = vec![flags];
        data.extend(script);
        if let Err(violation) = harness::run(&data) {
            prop_assert!(false, "{violation}");
        }
    }

    #[test]
    fn raw_bytes_into_the_frame_reader(data in prop::collection::vec(any::<u8>(), 0..600)) {
        if let Err(violation) = harness::run(&data) {
            prop_assert!(false, "{violation}");
        }
    }
}

/// The harness really reaches a session and makes successful calls (so the property above is
/// not vacuous): a script of well-framed `Ack`s answers the heartbeat.
#[test]
fn the_harness_reaches_the_session() {
    // flags 0: no policy, no retries; then one Ack reply (op 0x80, body: Uplink::Ack = 01)
    let mut data = vec![0u8];
    for _ in 0..20 {
        data.extend([0x80, 0x01, 0x01]);
    }
    let summary = harness::run(&data).unwrap();
    assert!(summary.opened);
    assert!(summary.ok >= 1, "{summary:?}");
}
