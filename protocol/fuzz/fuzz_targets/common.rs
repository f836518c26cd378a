// Shared by both fuzz targets (included with `#[path]`).
use meshworm_protocol::{
    Decoder, Envelope, FrameError, REQUEST_FRAME_MAX, Request, UPLINK_FRAME_MAX, Uplink,
    encode_frame,
};

/// Feeds `bytes` to a Request decoder and an Uplink decoder. Every accepted frame must
/// re-encode within its budget and decode to itself. Returns every result.
pub fn feed_both(
    bytes: &[u8],
) -> (
    Vec<Result<Envelope<Request>, FrameError>>,
    Vec<Result<Envelope<Uplink>, FrameError>>,
) {
    let mut requests: Decoder<REQUEST_FRAME_MAX> = Decoder::new();
    let mut uplinks: Decoder<UPLINK_FRAME_MAX> = Decoder::new();
    let (mut got_requests, mut got_uplinks) = (Vec::new(), Vec::new());
    for &byte in bytes {
        if let Some(result) = requests.push::<Request>(byte) {
            if let Ok(envelope) = &result {
                check_reencodes::<Request, REQUEST_FRAME_MAX>(envelope);
            }
            got_requests.push(result);
        }
        if let Some(result) = uplinks.push::<Uplink>(byte) {
            if let Ok(envelope) = &result {
                check_reencodes::<Uplink, UPLINK_FRAME_MAX>(envelope);
            }
            got_uplinks.push(result);
        }
    }
    (got_requests, got_uplinks)
}

fn check_reencodes<T, const CAP: usize>(envelope: &Envelope<T>)
where
    T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + core::fmt::Debug,
{
    let mut wire = [0u8; CAP];
    let n = encode_frame(envelope.seq, &envelope.body, &mut wire)
        .expect("a decoded message re-encodes within the frame budget");
    let mut decoder: Decoder<CAP> = Decoder::new();
    let again: Vec<_> = wire[..n]
        .iter()
        .filter_map(|&b| decoder.push::<T>(b))
        .collect();
    assert_eq!(again.len(), 1);
    assert_eq!(
        again[0].as_ref().ok(),
        Some(envelope),
        "re-encoded frame decodes to itself"
    );
}
