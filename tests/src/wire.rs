//! Raw frames, built byte by byte, for tests that must send what the driver never would
//! (undecodable bodies, wrong versions, floods) and for the fuzz-style property tests.

use meshworm_protocol::{
    CRC16, Decoder, Envelope, FrameError, REQUEST_FRAME_MAX, Request, Seq, UPLINK_FRAME_MAX,
    Uplink, encode_frame,
};

/// Frames `content` (the unencoded `seq ‖ message` part): appends the correct CRC-16, COBS
/// encodes and terminates with `0x00`, so any bytes get past the receiver's CRC check.
///
/// ```
/// use meshworm_tests::wire::{fix_up, decode_uplinks};
/// // seq 3 (one varint byte) and Uplink variant 1 (Ack)
/// let frame = fix_up(&[3, 1]);
/// let got = decode_uplinks(&frame);
/// assert_eq!(got.len(), 1);
/// assert_eq!(got[0].as_ref().unwrap().seq, 3);
/// ```
pub fn fix_up(content: &[u8]) -> Vec<u8> {
    let mut with_crc = content.to_vec();
    with_crc.extend_from_slice(&CRC16.checksum(content).to_le_bytes());
    let mut wire = vec![0u8; cobs::max_encoding_length(with_crc.len()) + 1];
    let n = cobs::encode(&with_crc, &mut wire);
    wire.truncate(n);
    wire.push(0x00);
    wire
}

/// A frame whose CRC is valid but whose body does not decode as a [`Request`]: the sequence
/// number `seq` (a postcard varint) followed by `body`.
///
/// ```
/// use meshworm_tests::wire::frame_with_body;
/// let frame = frame_with_body(0x7001, &[0x7f]);
/// assert_eq!(frame.last(), Some(&0x00));
/// ```
pub fn frame_with_body(seq: Seq, body: &[u8]) -> Vec<u8> {
    let mut content = varint(seq);
    content.extend_from_slice(body);
    fix_up(&content)
}

/// A request variant index that no [`Request`] has (an enum tag past the last variant).
pub const UNDECODABLE_BODY: &[u8] = &[0x7f, 0x00, 0x00];

/// Encodes one request as a frame.
///
/// ```
/// use meshworm_tests::wire::request_frame;
/// let frame = request_frame(9, &meshworm_protocol::Request::Heartbeat);
/// assert_eq!(frame.last(), Some(&0x00));
/// ```
pub fn request_frame(seq: Seq, request: &Request) -> Vec<u8> {
    let mut buf = [0u8; REQUEST_FRAME_MAX];
    match encode_frame(seq, request, &mut buf) {
        Ok(n) => buf.get(..n).map(<[u8]>::to_vec).unwrap_or_default(),
        Err(_) => Vec::new(),
    }
}

/// Encodes one uplink message as a frame.
///
/// ```
/// use meshworm_tests::wire::{decode_uplinks, uplink_frame};
/// let frame = uplink_frame(4, &meshworm_protocol::Uplink::Ack);
/// assert_eq!(decode_uplinks(&frame)[0].as_ref().unwrap().seq, 4);
/// ```
pub fn uplink_frame(seq: Seq, body: &Uplink) -> Vec<u8> {
    let mut buf = [0u8; UPLINK_FRAME_MAX];
    match encode_frame(seq, body, &mut buf) {
        Ok(n) => buf.get(..n).map(<[u8]>::to_vec).unwrap_or_default(),
        Err(_) => Vec::new(),
    }
}

/// Decodes every request frame in `bytes` (a fresh decoder).
///
/// ```
/// use meshworm_protocol::Request;
/// use meshworm_tests::wire::{decode_requests, request_frame};
/// let got = decode_requests(&request_frame(9, &Request::Heartbeat));
/// assert_eq!(got[0].as_ref().unwrap().body, Request::Heartbeat);
/// ```
pub fn decode_requests(bytes: &[u8]) -> Vec<Result<Envelope<Request>, FrameError>> {
    let mut decoder: Decoder<REQUEST_FRAME_MAX> = Decoder::new();
    bytes
        .iter()
        .filter_map(|&b| decoder.push::<Request>(b))
        .collect()
}

/// Decodes every uplink frame in `bytes` (a fresh decoder).
pub fn decode_uplinks(bytes: &[u8]) -> Vec<Result<Envelope<Uplink>, FrameError>> {
    let mut decoder: Decoder<UPLINK_FRAME_MAX> = Decoder::new();
    bytes
        .iter()
        .filter_map(|&b| decoder.push::<Uplink>(b))
        .collect()
}

/// The postcard varint of a sequence number.
fn varint(mut value: Seq) -> Vec<u8> {
    let mut out = Vec::with_capacity(3);
    loop {
        let byte = (value & 0x7f) as u8;
        value >>= 7;
        if value == 0 {
            out.push(byte);
            return out;
        }
        out.push(byte | 0x80);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varint_matches_postcard() {
        for seq in [0u16, 1, 127, 128, 300, 0x7001, u16::MAX] {
            let mut buf = [0u8; 3];
            let expected = postcard_len(seq, &mut buf);
            assert_eq!(varint(seq), expected, "seq {seq}");
        }
    }

    fn postcard_len(seq: u16, buf: &mut [u8; 3]) -> Vec<u8> {
        // a Heartbeat frame's content starts with the seq varint; decode it back out
        let frame = request_frame(seq, &Request::Heartbeat);
        let mut content = frame[..frame.len() - 1].to_vec();
        let n = cobs::decode_in_place(&mut content).unwrap_or(0);
        let head = n - 2 - 1; // minus CRC and the one-byte Heartbeat tag
        buf[..head].copy_from_slice(&content[..head]);
        buf[..head].to_vec()
    }

    #[test]
    fn undecodable_body_is_a_message_error() {
        let frame = frame_with_body(0x7001, UNDECODABLE_BODY);
        let mut decoder: Decoder<REQUEST_FRAME_MAX> = Decoder::new();
        let got: Vec<_> = frame
            .iter()
            .filter_map(|&b| decoder.push::<Request>(b))
            .collect();
        assert_eq!(got.len(), 1);
        assert!(
            matches!(got[0], Err(FrameError::Message { seq: 0x7001 })),
            "{:?}",
            got[0]
        );
    }
}
