//! Encode+frame and decode of every message kind, in ns per frame, against a bare CRC-16 +
//! COBS pass over the same bytes (the floor any CRC-checked COBS framing pays).
//!
//! `cargo bench -p meshworm-protocol --bench frame` (add `-- --quick` for a short run).
//!
//! Groups:
//! * `encode/<kind>`: `frame` = [`encode_frame`] (postcard + CRC + COBS + delimiter);
//!   `baseline` = CRC-16 over the frame's unencoded `seq ‖ message` bytes and a COBS encode of
//!   `seq ‖ message ‖ crc` (the postcard step left out).
//! * `decode/<kind>`: `frame` = the bytes pushed one at a time through a [`Decoder`] (COBS,
//!   CRC, postcard); `baseline` = COBS decode in place of a copy of the same bytes and a CRC
//!   check of the content.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use meshworm_protocol::frame::CRC_LEN;
use meshworm_protocol::{
    Decoder, REQUEST_FRAME_MAX, Request, UPLINK_FRAME_MAX, Uplink, encode_frame,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// A typical sequence number (two varint bytes, as most of a session's are).
const SEQ: u16 = 1234;

use meshworm_protocol::samples::{requests, uplinks};

/// The unencoded `seq ‖ message` bytes of a frame (what the CRC covers).
fn content<T: Serialize>(body: &T) -> Vec<u8> {
    let mut buf = [0u8; 128];
    let head = postcard::to_slice(&SEQ, &mut buf).unwrap().len();
    let body_len = postcard::to_slice(body, &mut buf[head..]).unwrap().len();
    buf[..head + body_len].to_vec()
}

/// The baseline encode: CRC-16 over `content`, then COBS over `content ‖ crc` into `out`
/// with the delimiter.
fn baseline_encode(content: &[u8], scratch: &mut [u8], out: &mut [u8]) -> usize {
    let n = content.len();
    scratch[..n].copy_from_slice(content);
    let crc = meshworm_protocol::CRC16.checksum(content);
    scratch[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let encoded = cobs::try_encode(&scratch[..n + CRC_LEN], out).unwrap();
    out[encoded] = 0;
    encoded + 1
}

/// The baseline decode: COBS decode in place of a copy of the frame (delimiter excluded) and a
/// CRC check of the content. Returns the content length (or 0 on a mismatch).
fn baseline_decode(frame: &[u8], buf: &mut [u8]) -> usize {
    let encoded = &frame[..frame.len() - 1];
    buf[..encoded.len()].copy_from_slice(encoded);
    let len = cobs::decode_in_place(&mut buf[..encoded.len()]).unwrap();
    let (data, crc) = buf[..len].split_at(len - CRC_LEN);
    let ok = meshworm_protocol::CRC16.checksum(data) == u16::from_le_bytes([crc[0], crc[1]]);
    if ok { data.len() } else { 0 }
}

fn bench_kind<T, const CAP: usize>(c: &mut Criterion, kind: &str, body: &T)
where
    T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug,
{
    let mut frame = [0u8; 128];
    let len = encode_frame(SEQ, body, &mut frame).unwrap();
    let frame = frame[..len].to_vec();
    let content = content(body);

    let mut group = c.benchmark_group(format!("encode/{kind}"));
    group.throughput(Throughput::Elements(1));
    let mut out = [0u8; 128];
    let mut scratch = [0u8; 128];
    group.bench_function("frame", |b| {
        b.iter(|| encode_frame(black_box(SEQ), black_box(body), &mut out).unwrap())
    });
    group.bench_function("baseline", |b| {
        b.iter(|| baseline_encode(black_box(&content), &mut scratch, &mut out))
    });
    group.finish();

    let mut group = c.benchmark_group(format!("decode/{kind}"));
    group.throughput(Throughput::Elements(1));
    let mut decoder: Decoder<CAP> = Decoder::new();
    group.bench_function("frame", |b| {
        b.iter(|| {
            let mut result = None;
            for &byte in black_box(frame.as_slice()) {
                if let Some(r) = decoder.push::<T>(byte) {
                    result = Some(r);
                }
            }
            result.unwrap().unwrap()
        })
    });
    let mut buf = [0u8; 128];
    group.bench_function("baseline", |b| {
        b.iter(|| baseline_decode(black_box(&frame), &mut buf))
    });
    group.finish();
}

fn frames(c: &mut Criterion) {
    for (kind, request) in requests() {
        bench_kind::<Request, REQUEST_FRAME_MAX>(c, kind, &request);
    }
    for (kind, uplink) in uplinks() {
        bench_kind::<Uplink, UPLINK_FRAME_MAX>(c, kind, &uplink);
    }
}

criterion_group!(benches, frames);
criterion_main!(benches);
