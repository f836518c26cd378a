//! Corruption: single-bit flips, garbage between frames, and arbitrary bytes.
//!
//! * every single-bit flip of a valid frame is rejected, and the frames around it survive;
//! * a valid frame preceded by `0x00` (or the start of the stream) is recovered whatever
//!   garbage came before;
//! * no byte sequence makes either decoder panic (≥ 10,000 cases each).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod common;

use std::collections::BTreeMap;

use common::{decode_requests, decode_uplinks, frame, samples, variant_index, variant_names};
use meshworm_protocol::frame::CRC_LEN;
use meshworm_protocol::*;
use proptest::prelude::*;

fn kind(error: &FrameError) -> &'static str {
    match error {
        FrameError::Oversize { .. } => "Oversize",
        FrameError::Cobs => "Cobs",
        FrameError::TooShort { .. } => "TooShort",
        FrameError::Crc { .. } => "Crc",
        FrameError::Header => "Header",
        FrameError::Message { .. } => "Message",
    }
}

/// Flips every bit of `victim` (one at a time) inside the stream `before ‖ victim ‖ after`
/// and checks: `before` and (unless the victim's delimiter was hit) `after` are recovered,
/// and everything the corrupted bytes produce is an error. Returns the count of each error
/// kind seen for the corrupted frame.
fn flip_every_bit<T>(
    before: &(Seq, T),
    victim: &(Seq, T),
    after: &(Seq, T),
    decode: impl Fn(&[u8]) -> Vec<Result<Envelope<T>, FrameError>>,
    kinds: &mut BTreeMap<&'static str, usize>,
) where
    T: serde::Serialize + Clone + PartialEq + core::fmt::Debug,
{
    let head = frame(before.0, &before.1);
    let body = frame(victim.0, &victim.1);
    let tail = frame(after.0, &after.1);
    let ok = |(seq, body): &(Seq, T)| {
        Ok(Envelope {
            seq: *seq,
            body: body.clone(),
        })
    };
    for byte in 0..body.len() {
        for bit in 0..8 {
            let mut corrupted = body.clone();
            corrupted[byte] ^= 1 << bit;
            let stream = [head.as_slice(), &corrupted, &tail].concat();
            let results = decode(&stream);
            let delimiter_hit = byte == body.len() - 1;
            let context = || {
                format!(
                    "flip byte {byte} bit {bit} of {:02x?} ({:?}): {results:?}",
                    body, victim.1
                )
            };
            assert_eq!(results.first(), Some(&ok(before)), "{}", context());
            let middle = if delimiter_hit {
                // the corrupted frame runs into the next one: both are lost, as an error
                &results[1..]
            } else {
                assert_eq!(results.last(), Some(&ok(after)), "{}", context());
                &results[1..results.len() - 1]
            };
            assert!(
                !middle.is_empty(),
                "a corrupted frame must be reported: {}",
                context()
            );
            for result in middle {
                match result {
                    Ok(_) => panic!("corrupted frame accepted: {}", context()),
                    Err(error) => *kinds.entry(kind(error)).or_default() += 1,
                }
            }
        }
    }
}

#[test]
fn every_single_bit_flip_of_every_request_variant_is_rejected() {
    let frames = samples((any::<u16>(), common::request()), 1500);
    let covered: std::collections::BTreeSet<_> =
        frames.iter().map(|f| variant_index(&f.1)).collect();
    assert_eq!(
        covered.len(),
        variant_names::<Request>().len(),
        "every variant is flipped"
    );
    let before = (0xBEEF, Request::Heartbeat);
    let after = (0x0102, Request::GetCounters);
    let mut kinds = BTreeMap::new();
    for victim in &frames {
        flip_every_bit(&before, victim, &after, decode_requests, &mut kinds);
    }
    println!(
        "request frames: {}, rejections by kind: {kinds:?}",
        frames.len()
    );
    assert!(kinds.values().sum::<usize>() >= frames.len() * 8 * 5);
}

#[test]
fn every_single_bit_flip_of_every_uplink_variant_is_rejected() {
    let frames = samples((any::<u16>(), common::uplink()), 1500);
    let covered: std::collections::BTreeSet<_> =
        frames.iter().map(|f| variant_index(&f.1)).collect();
    assert_eq!(
        covered.len(),
        variant_names::<Uplink>().len(),
        "every variant is flipped"
    );
    let before = (0xBEEF, Uplink::Ack);
    let after = (0x0102, Uplink::Nack(ErrorCode::Busy));
    let mut kinds = BTreeMap::new();
    for victim in &frames {
        flip_every_bit(&before, victim, &after, decode_uplinks, &mut kinds);
    }
    println!(
        "uplink frames: {}, rejections by kind: {kinds:?}",
        frames.len()
    );
    assert!(kinds.values().sum::<usize>() >= frames.len() * 8 * 5);
}

/// The structural corruptions are rejected by construction, not by CRC luck: postcard is
/// self-delimiting and the decoder demands that the message end exactly at the CRC, so a
/// frame cut short (any prefix) or run into following bytes (lost delimiter) cannot decode.
#[test]
fn truncated_and_merged_frames_are_always_rejected() {
    let frames = samples((any::<u16>(), common::uplink()), 1000);
    let next = frame(0x0102, &Uplink::Ack);
    let mut checked = 0;
    for (seq, body) in &frames {
        let wire = frame(*seq, body);
        let encoded = &wire[..wire.len() - 1];
        for cut in 1..encoded.len() {
            let stream = [&encoded[..cut], &[0x00]].concat();
            let results = decode_uplinks(&stream);
            assert!(
                results.iter().all(Result::is_err),
                "prefix {cut} of {wire:02x?}: {results:?}"
            );
            checked += 1;
        }
        for joiner in 1..=255u8 {
            let stream = [encoded, &[joiner], &next].concat();
            let results = decode_uplinks(&stream);
            assert!(
                results.iter().all(Result::is_err),
                "merge via {joiner:#04x}: {results:?}"
            );
            checked += 1;
        }
    }
    println!("{checked} truncated or merged frames, all rejected");
}

/// One piece of a noisy stream: garbage, optionally a delimiter, then a valid frame.
#[derive(Debug, Clone)]
struct Piece {
    garbage: Vec<u8>,
    delimiter: bool,
    seq: Seq,
    body: Uplink,
}

fn garbage() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        // short noise, zeros likely
        3 => prop::collection::vec(prop_oneof![any::<u8>(), Just(0u8)], 0..12),
        // long noise without any delimiter: overflows the decoder
        1 => prop::collection::vec(1u8..=255, UPLINK_FRAME_MAX..3 * UPLINK_FRAME_MAX),
        // a broken-off piece of a real frame
        1 => (any::<u16>(), common::uplink(), any::<prop::sample::Index>()).prop_map(
            |(seq, body, cut)| {
                let wire = frame(seq, &body);
                wire[..cut.index(wire.len())].to_vec()
            }
        ),
    ]
}

fn piece() -> impl Strategy<Value = Piece> {
    (garbage(), any::<bool>(), any::<u16>(), common::uplink()).prop_map(
        |(garbage, delimiter, seq, body)| Piece {
            garbage,
            delimiter,
            seq,
            body,
        },
    )
}

proptest! {
    #![proptest_config(common::config(2048))]

    /// Every frame preceded by a `0x00` (the previous frame's delimiter, a `0x00` in the
    /// garbage, a deliberate flush byte, or the start of the stream) is recovered, in order.
    #[test]
    fn frames_after_a_delimiter_are_recovered_from_garbage(
        pieces in prop::collection::vec(piece(), 1..12),
    ) {
        let mut stream = Vec::new();
        let mut expected = Vec::new();
        for piece in &pieces {
            stream.extend(&piece.garbage);
            if piece.delimiter {
                stream.push(0x00);
            }
            if stream.last().is_none_or(|&b| b == 0x00) {
                expected.push(Envelope { seq: piece.seq, body: piece.body.clone() });
            }
            stream.extend(frame(piece.seq, &piece.body));
        }
        let recovered: Vec<_> = decode_uplinks(&stream).into_iter().filter_map(Result::ok).collect();
        // the expected frames appear in order (garbage could, with probability ~2⁻¹⁶ per
        // garbage segment, itself pass as a frame, so extra frames are tolerated)
        let mut rest = recovered.iter();
        for frame in &expected {
            prop_assert!(rest.any(|got| got == frame), "lost {frame:?} from {stream:02x?}");
        }
    }

    /// `push_slice` over any chunking of a stream gives what `push` gives byte by byte.
    #[test]
    fn push_slice_in_any_chunks_equals_push_byte_by_byte(
        pieces in prop::collection::vec(piece(), 1..8),
        cuts in prop::collection::vec(1usize..40, 1..16),
    ) {
        let mut stream = Vec::new();
        for piece in &pieces {
            stream.extend(&piece.garbage);
            if piece.delimiter {
                stream.push(0x00);
            }
            stream.extend(frame(piece.seq, &piece.body));
        }
        let bytewise = decode_uplinks(&stream);
        let mut decoder: Decoder<UPLINK_FRAME_MAX> = Decoder::new();
        let mut sliced = Vec::new();
        let mut at = 0;
        for cut in cuts.iter().cycle() {
            if at >= stream.len() {
                break;
            }
            let end = (at + cut).min(stream.len());
            let mut rest = &stream[at..end];
            while !rest.is_empty() {
                let (frame, more) = decoder.push_slice::<Uplink>(rest);
                prop_assert!(more.len() < rest.len(), "push_slice consumed nothing");
                rest = more;
                sliced.extend(frame);
            }
            at = end;
        }
        prop_assert_eq!(sliced, bytewise);
    }

    #[test]
    fn arbitrary_bytes_never_panic_the_request_decoder(
        bytes in prop::collection::vec(prop_oneof![any::<u8>(), 0u8..4], 0..256),
    ) {
        let _ = decode_requests(&bytes);
    }

    #[test]
    fn arbitrary_bytes_never_panic_the_uplink_decoder(
        bytes in prop::collection::vec(prop_oneof![any::<u8>(), 0u8..4], 0..256),
    ) {
        let _ = decode_uplinks(&bytes);
    }

    /// Arbitrary content with a correct CRC, COBS-framed, so the bytes reach the postcard
    /// parser: never a panic, never a framing error, and whatever decodes re-encodes.
    #[test]
    fn arbitrary_content_with_a_valid_crc_reaches_the_parser_safely(
        content in prop::collection::vec(any::<u8>(), 0..(UPLINK_FRAME_MAX - 4)),
    ) {
        let mut with_crc = content.clone();
        with_crc.extend(CRC16.checksum(&content).to_le_bytes());
        let mut wire = vec![0u8; cobs::max_encoding_length(with_crc.len()) + 1];
        let n = cobs::encode(&with_crc, &mut wire);
        wire.truncate(n);
        wire.push(0x00);
        for result in decode_uplinks(&wire) {
            match result {
                Ok(envelope) => prop_assert_eq!(
                    decode_uplinks(&frame(envelope.seq, &envelope.body)),
                    vec![Ok(envelope.clone())]
                ),
                Err(FrameError::TooShort { len }) => prop_assert!(len < 1 + CRC_LEN),
                Err(FrameError::Header | FrameError::Message { .. }) => {}
                Err(other) => prop_assert!(false, "framing error {other:?} for a valid frame"),
            }
        }
        for envelope in decode_requests(&wire).into_iter().flatten() {
            prop_assert_eq!(
                decode_requests(&frame(envelope.seq, &envelope.body)),
                vec![Ok(envelope.clone())]
            );
        }
    }
}

/// The bounded test above, run with at least 10,000 cases in CI (the fuzz targets in
/// `protocol/fuzz` go further).
#[test]
fn ten_thousand_arbitrary_inputs_into_both_decoders() {
    let mut runner = proptest::test_runner::TestRunner::new(common::config(10_000));
    let strategy = prop::collection::vec(prop_oneof![any::<u8>(), 0u8..4, Just(0u8)], 0..200);
    let results = std::cell::Cell::new(0usize);
    runner
        .run(&strategy, |bytes| {
            results
                .set(results.get() + decode_requests(&bytes).len() + decode_uplinks(&bytes).len());
            Ok(())
        })
        .unwrap();
    let results = results.get();
    println!("10,000 inputs, {results} frame results, no panic");
    assert!(results > 10_000);
}

#[test]
fn oversize_frames_are_reported_and_the_next_frame_recovered() {
    let mut stream = vec![0x55; REQUEST_FRAME_MAX + 10];
    stream.push(0x00);
    stream.extend(frame(3, &Request::Heartbeat));
    let results = decode_requests(&stream);
    assert_eq!(
        results,
        vec![
            Err(FrameError::Oversize {
                max: REQUEST_FRAME_MAX
            }),
            Ok(Envelope {
                seq: 3,
                body: Request::Heartbeat
            })
        ]
    );
}

#[test]
fn the_largest_frames_fit_their_decoders_exactly() {
    // a decoder of exactly the frame's size (delimiter excluded) accepts it
    let wire = frame(u16::MAX, &Request::Heartbeat);
    let results = common::decode_all::<Request, 7>(&wire);
    assert_eq!(wire.len(), 8);
    assert_eq!(
        results,
        vec![Ok(Envelope {
            seq: u16::MAX,
            body: Request::Heartbeat
        })]
    );
    let results = common::decode_all::<Request, 6>(&wire);
    assert_eq!(results, vec![Err(FrameError::Oversize { max: 6 })]);
}

#[test]
fn short_empty_and_malformed_frames_have_typed_errors() {
    // empty frames are skipped: a lone 0x00 flushes
    assert_eq!(decode_requests(&[0x00, 0x00, 0x00]), vec![]);
    // one or two content bytes: too short to hold seq + CRC
    assert_eq!(
        decode_requests(&[0x02, 0x07, 0x00]),
        vec![Err(FrameError::TooShort { len: 1 })]
    );
    assert_eq!(
        decode_requests(&[0x03, 0x07, 0x01, 0x00]),
        vec![Err(FrameError::TooShort { len: 2 })]
    );
    // a COBS code byte pointing past the end of the frame
    assert_eq!(
        decode_requests(&[0x09, 0x07, 0x01, 0x00]),
        vec![Err(FrameError::Cobs)]
    );
    // a bad CRC
    let mut wire = frame(7, &Request::Heartbeat);
    wire[3] ^= 0xFF;
    assert!(matches!(
        decode_requests(&wire)[..],
        [Err(FrameError::Crc { .. })]
    ));
    // valid CRC, unknown variant index 200
    let content = [0x07, 0xC8, 0x01];
    assert_eq!(
        decode_requests(&crc_framed(&content)),
        vec![Err(FrameError::Message { seq: 7 })]
    );
    // valid CRC, trailing byte after a complete message
    let content = [0x07, 0x01, 0x00];
    assert_eq!(
        decode_requests(&crc_framed(&content)),
        vec![Err(FrameError::Message { seq: 7 })]
    );
    // valid CRC, sequence number varint longer than a u16 allows
    let content = [0xFF, 0xFF, 0xFF, 0x01, 0x01];
    assert_eq!(
        decode_requests(&crc_framed(&content)),
        vec![Err(FrameError::Header)]
    );
}

#[test]
fn decoder_reset_discards_a_partial_frame() {
    let wire = frame(5, &Request::Heartbeat);
    let mut decoder: Decoder<REQUEST_FRAME_MAX> = Decoder::new();
    assert_eq!(decoder.push::<Request>(0x42), None);
    assert_eq!(decoder.pending(), 1);
    decoder.reset();
    assert_eq!(decoder.pending(), 0);
    let results: Vec<_> = wire
        .iter()
        .filter_map(|&b| decoder.push::<Request>(b))
        .collect();
    assert_eq!(
        results,
        vec![Ok(Envelope {
            seq: 5,
            body: Request::Heartbeat
        })]
    );
}

#[test]
fn encoding_into_a_small_buffer_is_an_error_not_a_panic() {
    let request = Request::Pulse(Pulse {
        channel: 1,
        duration_ms: 200,
        duty: Duty::FULL,
    });
    let wire = frame(1, &request);
    for len in 0..wire.len() {
        let mut out = vec![0u8; len];
        assert_eq!(
            encode_frame(1, &request, &mut out),
            Err(EncodeError::BufferTooSmall)
        );
    }
    let mut out = vec![0u8; wire.len()];
    assert_eq!(encode_frame(1, &request, &mut out), Ok(wire.len()));
}

#[test]
fn a_message_larger_than_any_protocol_message_is_refused_by_the_encoder() {
    let mut out = [0u8; 256];
    assert_eq!(
        encode_frame(1, &[[0x55u8; 25]; 4], &mut out),
        Err(EncodeError::MessageTooLarge)
    );
}

/// `content ‖ CRC`, COBS-framed and delimited.
fn crc_framed(content: &[u8]) -> Vec<u8> {
    let mut with_crc = content.to_vec();
    with_crc.extend(CRC16.checksum(content).to_le_bytes());
    let mut wire = vec![0u8; cobs::max_encoding_length(with_crc.len()) + 1];
    let n = cobs::encode(&with_crc, &mut wire);
    wire.truncate(n);
    wire.push(0x00);
    wire
}
