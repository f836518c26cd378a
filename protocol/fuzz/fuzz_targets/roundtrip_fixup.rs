//! Arbitrary bytes treated as the content of a frame (`seq ‖ message`): the target appends the
//! correct CRC-16 and COBS-frames them, so every mutation gets past the CRC into the postcard
//! parser. Checks: no panic, no framing error (the frame is valid), accepted messages
//! round-trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use meshworm_protocol::{CRC16, FrameError, UPLINK_FRAME_MAX};

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    // keep the frame inside the larger decoder: content + CRC + COBS byte + delimiter
    let content = &data[..data.len().min(UPLINK_FRAME_MAX - 4)];
    let mut with_crc = content.to_vec();
    with_crc.extend_from_slice(&CRC16.checksum(content).to_le_bytes());
    let mut wire = vec![0u8; cobs::max_encoding_length(with_crc.len()) + 1];
    let n = cobs::encode(&with_crc, &mut wire);
    wire.truncate(n);
    wire.push(0x00);
    let (requests, uplinks) = common::feed_both(&wire);
    assert_eq!(uplinks.len(), 1);
    match &uplinks[0] {
        Err(FrameError::Oversize { .. } | FrameError::Cobs | FrameError::Crc { .. }) => {
            panic!(
                "a correctly framed content was rejected by the framing: {:?}",
                uplinks[0]
            )
        }
        Err(FrameError::TooShort { len }) => assert!(*len < 3),
        _ => {}
    }
    // the smaller Request decoder may see it as oversize, never as a COBS or CRC error
    for result in &requests {
        assert!(!matches!(
            result,
            Err(FrameError::Cobs | FrameError::Crc { .. })
        ));
    }
});
