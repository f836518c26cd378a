//! Framing: one message per frame, `COBS( seq ‖ message ‖ crc ) 0x00`.
//!
//! * `seq` — the [`Seq`] as a postcard varint (1–3 bytes);
//! * `message` — the postcard encoding of a [`Request`] or
//!   [`Uplink`];
//! * `crc` — [`CRC16`] (CRC-16/IBM-3740, a.k.a. CCITT-FALSE: poly 0x1021, init 0xFFFF, not
//!   reflected, xorout 0, check 0x29B1) over `seq ‖ message`, little-endian;
//! * the whole is COBS-encoded (no `0x00` inside) and terminated by one `0x00`.
//!
//! A [`Decoder`] takes bytes one at a time in fixed memory and yields a result at every `0x00`;
//! after any error it has already resynchronised, because the next byte starts a new frame.
//! Empty frames (`0x00 0x00`) are skipped silently, so a sender may emit a lone `0x00` to flush
//! a receiver's half-received garbage. A sender prefixes nothing to a frame.
//!
//! Guarantees (tested in `protocol/tests/corruption.rs`, specified in `docs/wire-format.md`):
//! * **recovery** — every frame preceded by a `0x00` (or the start of the stream) and not
//!   itself corrupted is decoded, whatever garbage came before;
//! * **truncation and merging** — a frame cut short or run into the following bytes is always
//!   rejected: the message must end exactly at the CRC, and postcard is self-delimiting;
//! * **bit errors** — a single flipped bit inside the content is always caught by the CRC; a
//!   flipped COBS code byte reshapes the content and is caught by COBS, the CRC (all but 2⁻¹⁶)
//!   and the exact-length parse together.

use postcard::experimental::max_size::MaxSize;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::message::{Request, Seq, Uplink};

/// The frame check: CRC-16/IBM-3740 (CCITT-FALSE). `CRC16.checksum(b"123456789") == 0x29B1`.
///
/// ```
/// assert_eq!(meshworm_protocol::CRC16.checksum(b"123456789"), 0x29B1);
/// ```
pub const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// Bytes of CRC at the end of the unencoded frame.
pub const CRC_LEN: usize = 2;

/// Largest unencoded content (seq ‖ message ‖ crc) of a frame carrying `T`.
pub const fn content_max<T: MaxSize>() -> usize {
    Seq::POSTCARD_MAX_SIZE + T::POSTCARD_MAX_SIZE + CRC_LEN
}

/// Largest frame on the wire carrying `T`: COBS overhead and the `0x00` delimiter included.
pub const fn frame_max<T: MaxSize>() -> usize {
    cobs::max_encoding_length(content_max::<T>()) + 1
}

/// Largest frame on the wire for a message whose postcard encoding is at most `message_max`
/// bytes: sequence number (≤ 3), CRC (2), COBS overhead and the `0x00` delimiter included.
///
/// ```
/// use meshworm_protocol::{frame::{frame_max, frame_max_for_len}, MaxSize, Request};
/// assert_eq!(frame_max_for_len(Request::POSTCARD_MAX_SIZE), frame_max::<Request>());
/// ```
pub const fn frame_max_for_len(message_max: usize) -> usize {
    cobs::max_encoding_length(Seq::POSTCARD_MAX_SIZE + message_max + CRC_LEN) + 1
}

/// Largest request frame on the wire, delimiter included. Size receive buffers with it.
pub const REQUEST_FRAME_MAX: usize = frame_max::<Request>();

/// Largest uplink frame on the wire, delimiter included. Size receive buffers with it.
pub const UPLINK_FRAME_MAX: usize = frame_max::<Uplink>();

/// Largest unencoded content over both directions (scratch size for encoding).
const SCRATCH_MAX: usize = if content_max::<Request>() > content_max::<Uplink>() {
    content_max::<Request>()
} else {
    content_max::<Uplink>()
};

/// A decoded frame: the sequence number and the message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Envelope<T> {
    /// Sequence number (a reply echoes its request's).
    pub seq: Seq,
    /// The message.
    pub body: T,
}

/// Why [`encode_frame`] failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The output buffer is smaller than the frame.
    #[error("output buffer too small for the frame")]
    BufferTooSmall,
    /// The message does not fit the frame budget (cannot happen for protocol types).
    #[error("message larger than the frame budget")]
    MessageTooLarge,
}

/// Why a frame was rejected by the [`Decoder`]. After any of these the decoder is already
/// waiting for the next frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// More bytes than the buffer holds arrived before a delimiter; they were discarded.
    #[error("frame longer than {max} bytes")]
    Oversize {
        /// The decoder's capacity.
        max: usize,
    },
    /// The bytes between two delimiters are not valid COBS.
    #[error("invalid COBS encoding")]
    Cobs,
    /// Too short to hold a sequence number and a CRC.
    #[error("frame too short ({len} bytes)")]
    TooShort {
        /// Decoded length.
        len: usize,
    },
    /// The CRC does not match.
    #[error("CRC mismatch (got {got:#06x}, computed {computed:#06x})")]
    Crc {
        /// CRC carried by the frame.
        got: u16,
        /// CRC computed over its content.
        computed: u16,
    },
    /// The CRC matched but the sequence number could not be decoded.
    #[error("undecodable header")]
    Header,
    /// The CRC matched but the message could not be decoded (or bytes were left over); the
    /// sequence number was readable, so the board can refuse it by name.
    #[error("undecodable message (seq {seq})")]
    Message {
        /// The frame's sequence number.
        seq: Seq,
    },
}

/// Encodes `body` with sequence number `seq` into `out` as one delimited frame and returns its
/// length on the wire.
///
/// # Errors
/// [`EncodeError::BufferTooSmall`] if `out` cannot hold the frame
/// ([`REQUEST_FRAME_MAX`] / [`UPLINK_FRAME_MAX`] always suffice).
///
/// ```
/// use meshworm_protocol::{encode_frame, Request};
/// let mut out = [0u8; 16];
/// let n = encode_frame(1, &Request::Heartbeat, &mut out).unwrap();
/// assert_eq!(out[n - 1], 0x00);
/// ```
pub fn encode_frame<T: Serialize>(
    seq: Seq,
    body: &T,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut scratch = [0u8; SCRATCH_MAX];
    let head = postcard::to_slice(&seq, &mut scratch)
        .map_err(|_| EncodeError::MessageTooLarge)?
        .len();
    let tail = scratch
        .get_mut(head..SCRATCH_MAX - CRC_LEN)
        .ok_or(EncodeError::MessageTooLarge)?;
    let body_len = postcard::to_slice(body, tail)
        .map_err(|_| EncodeError::MessageTooLarge)?
        .len();
    let content = head + body_len;
    let crc = CRC16.checksum(&scratch[..content]);
    scratch[content..content + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let content = content + CRC_LEN;
    let encoded =
        cobs::try_encode(&scratch[..content], out).map_err(|_| EncodeError::BufferTooSmall)?;
    let delimiter = out.get_mut(encoded).ok_or(EncodeError::BufferTooSmall)?;
    *delimiter = 0x00;
    Ok(encoded + 1)
}

/// A streaming frame decoder with a fixed buffer of `CAP` bytes.
///
/// Use [`REQUEST_FRAME_MAX`] on the board and [`UPLINK_FRAME_MAX`] on the host.
///
/// ```
/// use meshworm_protocol::{encode_frame, Decoder, FrameError, Request, REQUEST_FRAME_MAX};
/// let mut decoder: Decoder<REQUEST_FRAME_MAX> = Decoder::new();
/// // garbage, then a valid frame: the garbage is reported, the frame is recovered.
/// let mut wire = vec![0x13, 0x37, 0x00];
/// let mut frame = [0u8; REQUEST_FRAME_MAX];
/// let n = encode_frame(9, &Request::Heartbeat, &mut frame).unwrap();
/// wire.extend_from_slice(&frame[..n]);
/// let results: Vec<_> = wire.iter().filter_map(|&b| decoder.push::<Request>(b)).collect();
/// assert!(results[0].is_err());
/// assert_eq!(results[1].as_ref().unwrap().seq, 9);
/// ```
#[derive(Debug, Clone)]
pub struct Decoder<const CAP: usize> {
    buf: [u8; CAP],
    len: usize,
    overflow: bool,
}

impl<const CAP: usize> Default for Decoder<CAP> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const CAP: usize> Decoder<CAP> {
    /// An empty decoder.
    pub const fn new() -> Self {
        Decoder {
            buf: [0; CAP],
            len: 0,
            overflow: false,
        }
    }

    /// Discards any partial frame.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflow = false;
    }

    /// Bytes of the current partial frame held so far.
    pub const fn pending(&self) -> usize {
        self.len
    }

    /// Feeds one byte. Returns `Some` at the end of every non-empty frame: the message, or why
    /// the frame was rejected. Never panics, whatever the input.
    pub fn push<T: DeserializeOwned>(
        &mut self,
        byte: u8,
    ) -> Option<Result<Envelope<T>, FrameError>> {
        if byte != 0x00 {
            if self.len < CAP {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflow = true;
            }
            return None;
        }
        let (len, overflow) = (self.len, self.overflow);
        self.reset();
        if overflow {
            return Some(Err(FrameError::Oversize { max: CAP }));
        }
        if len == 0 {
            return None;
        }
        Some(decode_content(&mut self.buf[..len]))
    }

    /// Feeds bytes from `bytes` until a frame ends (or `bytes` runs out). Returns what
    /// [`push`](Self::push) returned for the frame's delimiter (`None` if no frame ended) and
    /// the bytes not yet fed, to feed next: a UART's or a USB packet's whole buffer at once,
    /// byte for byte the same as calling `push` on each. Never panics, whatever the input.
    ///
    /// ```
    /// use meshworm_protocol::{encode_frame, Decoder, Request, REQUEST_FRAME_MAX};
    /// let mut wire = [0u8; 2 * REQUEST_FRAME_MAX];
    /// let n = encode_frame(1, &Request::Heartbeat, &mut wire).unwrap();
    /// let m = encode_frame(2, &Request::GetCounters, &mut wire[n..]).unwrap();
    /// let mut decoder: Decoder<REQUEST_FRAME_MAX> = Decoder::new();
    /// let mut rest = &wire[..n + m];
    /// let mut seqs = Vec::new();
    /// while !rest.is_empty() {
    ///     let (frame, more) = decoder.push_slice::<Request>(rest);
    ///     rest = more;
    ///     if let Some(Ok(envelope)) = frame {
    ///         seqs.push(envelope.seq);
    ///     }
    /// }
    /// assert_eq!(seqs, [1, 2]);
    /// ```
    pub fn push_slice<'a, T: DeserializeOwned>(
        &mut self,
        bytes: &'a [u8],
    ) -> (Option<Result<Envelope<T>, FrameError>>, &'a [u8]) {
        let mut rest = bytes;
        while let Some((&byte, more)) = rest.split_first() {
            rest = more;
            if let Some(frame) = self.push(byte) {
                return (Some(frame), rest);
            }
        }
        (None, rest)
    }
}

/// Decodes the COBS-encoded bytes of one frame (without its delimiter) in place.
fn decode_content<T: DeserializeOwned>(encoded: &mut [u8]) -> Result<Envelope<T>, FrameError> {
    let len = cobs::decode_in_place(encoded).map_err(|_| FrameError::Cobs)?;
    let content = encoded.get(..len).ok_or(FrameError::Cobs)?;
    if len < CRC_LEN + 1 {
        return Err(FrameError::TooShort { len });
    }
    let (data, crc_bytes) = content.split_at(len - CRC_LEN);
    let got = u16::from_le_bytes([crc_bytes[0], crc_bytes[1]]);
    let computed = CRC16.checksum(data);
    if got != computed {
        return Err(FrameError::Crc { got, computed });
    }
    let (seq, rest) = postcard::take_from_bytes::<Seq>(data).map_err(|_| FrameError::Header)?;
    match postcard::take_from_bytes::<T>(rest) {
        Ok((body, [])) => Ok(Envelope { seq, body }),
        _ => Err(FrameError::Message { seq }),
    }
}
