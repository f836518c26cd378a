//! Protocol cost: encode+frame and decode of every message kind against a bare CRC-16 + COBS
//! pass over the same bytes, as a quick in-process timing loop (the criterion bench
//! `cargo bench -p meshworm-protocol --bench frame` is the precise version).

use std::hint::black_box;
use std::time::Instant;

use anyhow::{Context as _, Result, bail};
use meshworm_protocol::frame::CRC_LEN;
use meshworm_protocol::{
    CRC16, Decoder, REQUEST_FRAME_MAX, Request, UPLINK_FRAME_MAX, Uplink, encode_frame,
};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// A typical sequence number (two varint bytes, as most of a session's are).
const SEQ: u16 = 1234;

/// Scratch size: larger than any frame.
const BUF: usize = 128;

/// The timings of one message kind, in nanoseconds per frame (minimum over repeats).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct KindCost {
    /// `Request` or `Uplink`.
    pub direction: String,
    /// The variant name.
    pub kind: String,
    /// Frame length on the wire (delimiter included).
    pub frame_bytes: usize,
    /// `encode_frame` (postcard + CRC + COBS + delimiter).
    pub encode_ns: f64,
    /// CRC-16 + COBS encode of the same content.
    pub encode_baseline_ns: f64,
    /// `encode_ns / encode_baseline_ns`.
    pub encode_ratio: f64,
    /// Every byte through `Decoder::push` (COBS, CRC, postcard).
    pub decode_ns: f64,
    /// COBS decode in place + CRC check of the same frame.
    pub decode_baseline_ns: f64,
    /// `decode_ns / decode_baseline_ns`.
    pub decode_ratio: f64,
}

pub use meshworm_protocol::samples::{requests, uplinks};

/// The minimum over `repeats` batches of `iterations` calls of `f`, in ns per call.
fn time_ns(repeats: u32, iterations: u32, mut f: impl FnMut() -> usize) -> f64 {
    let mut best = f64::INFINITY;
    let mut sink = 0usize;
    for _ in 0..repeats {
        let start = Instant::now();
        for _ in 0..iterations {
            sink = sink.wrapping_add(f());
        }
        let ns = start.elapsed().as_nanos() as f64 / f64::from(iterations.max(1));
        best = best.min(ns);
    }
    black_box(sink);
    best
}

/// Measures one kind.
fn measure_kind<T, const CAP: usize>(
    direction: &str,
    kind: &str,
    body: &T,
    repeats: u32,
    iterations: u32,
) -> Result<KindCost>
where
    T: Serialize + DeserializeOwned,
{
    let mut frame = [0u8; BUF];
    let len =
        encode_frame(SEQ, body, &mut frame).with_context(|| format!("cannot encode {kind}"))?;
    let frame = frame.get(..len).context("frame length")?.to_vec();
    // the unencoded content (seq ‖ message), recovered from the frame itself
    let mut content = frame.clone();
    let decoded = cobs::decode_in_place(&mut content[..len - 1])
        .map_err(|e| anyhow::anyhow!("own frame is not COBS: {e:?}"))?;
    if decoded < CRC_LEN + 1 {
        bail!("own frame of {kind} too short");
    }
    content.truncate(decoded - CRC_LEN);

    // sanity: the frame decodes
    let mut decoder: Decoder<CAP> = Decoder::new();
    let ok = frame
        .iter()
        .filter_map(|&b| decoder.push::<T>(b))
        .any(|r| r.is_ok());
    if !ok {
        bail!("own frame of {kind} does not decode");
    }

    let mut out = [0u8; BUF];
    let mut scratch = [0u8; BUF];
    let encode_ns = time_ns(repeats, iterations, || {
        encode_frame(black_box(SEQ), black_box(body), &mut out).unwrap_or(0)
    });
    let encode_baseline_ns = time_ns(repeats, iterations, || {
        baseline_encode(black_box(&content), &mut scratch, &mut out)
    });
    let decode_ns = time_ns(repeats, iterations, || {
        let mut n = 0;
        for &byte in black_box(frame.as_slice()) {
            if let Some(Ok(envelope)) = decoder.push::<T>(byte) {
                n = usize::from(envelope.seq);
                black_box(&envelope.body);
            }
        }
        n
    });
    let decode_baseline_ns = time_ns(repeats, iterations, || {
        baseline_decode(black_box(&frame), &mut scratch)
    });
    Ok(KindCost {
        direction: direction.to_string(),
        kind: kind.to_string(),
        frame_bytes: len,
        encode_ns,
        encode_baseline_ns,
        encode_ratio: encode_ns / encode_baseline_ns.max(1e-3),
        decode_ns,
        decode_baseline_ns,
        decode_ratio: decode_ns / decode_baseline_ns.max(1e-3),
    })
}

/// The baseline encode: CRC-16 over `content`, then COBS over `content ‖ crc` into `out` with
/// the delimiter. Returns the frame length (0 if it does not fit).
fn baseline_encode(content: &[u8], scratch: &mut [u8; BUF], out: &mut [u8; BUF]) -> usize {
    let n = content.len();
    if n + CRC_LEN > BUF {
        return 0;
    }
    scratch[..n].copy_from_slice(content);
    let crc = CRC16.checksum(content);
    scratch[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    match cobs::try_encode(&scratch[..n + CRC_LEN], &mut out[..BUF - 1]) {
        Ok(encoded) => {
            out[encoded] = 0;
            encoded + 1
        }
        Err(_) => 0,
    }
}

/// The baseline decode: COBS decode in place of a copy of the frame (delimiter excluded) and a
/// CRC check. Returns the content length, 0 on any mismatch.
fn baseline_decode(frame: &[u8], buf: &mut [u8; BUF]) -> usize {
    let Some(encoded) = frame.len().checked_sub(1).filter(|&n| n <= BUF) else {
        return 0;
    };
    buf[..encoded].copy_from_slice(&frame[..encoded]);
    let Ok(len) = cobs::decode_in_place(&mut buf[..encoded]) else {
        return 0;
    };
    let Some(data_len) = len.checked_sub(CRC_LEN) else {
        return 0;
    };
    let (data, crc) = buf[..len].split_at(data_len);
    if CRC16.checksum(data) == u16::from_le_bytes([crc[0], crc[1]]) {
        data_len
    } else {
        0
    }
}

/// Measures every kind (`quick`: fewer iterations).
///
/// # Errors
/// A sample message does not encode or decode (a protocol bug).
pub fn measure(quick: bool) -> Result<Vec<KindCost>> {
    let (repeats, iterations) = if quick { (3, 2_000) } else { (7, 50_000) };
    let mut costs = Vec::new();
    for (kind, request) in requests() {
        costs.push(measure_kind::<Request, REQUEST_FRAME_MAX>(
            "Request", kind, &request, repeats, iterations,
        )?);
    }
    for (kind, uplink) in uplinks() {
        costs.push(measure_kind::<Uplink, UPLINK_FRAME_MAX>(
            "Uplink", kind, &uplink, repeats, iterations,
        )?);
    }
    Ok(costs)
}

/// Geometric mean of `values` (1 for none).
pub fn geometric_mean(values: impl IntoIterator<Item = f64>) -> f64 {
    let (sum, n) = values
        .into_iter()
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((0.0, 0u32), |(s, n), v| (s + v.ln(), n + 1));
    if n == 0 {
        1.0
    } else {
        (sum / f64::from(n)).exp()
    }
}
