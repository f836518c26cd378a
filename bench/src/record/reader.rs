//! Reading a recording back: the sessions with their raw request frames (to re-issue them
//! byte for byte), the uplink frames decoded again with the protocol's own decoder (exact
//! typed messages, not their JSON), the camera track, and the message counts per topic.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use meshworm_protocol::{Decoder, UPLINK_FRAME_MAX, Uplink};
use serde_json::Value;

use super::{CAMERA, FRAME_TO_BOARD, FRAME_TO_HOST, SESSION};

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a valid MCAP file (or is truncated).
    #[error("{path} is not a readable MCAP recording: {source}")]
    Mcap {
        /// The path.
        path: String,
        /// The MCAP reader's error.
        source: mcap::McapError,
    },
    /// A message of a meshworm topic is not what the topic says.
    #[error("{path}: message {index} on {topic}: {what}")]
    Message {
        /// The path.
        path: String,
        /// The topic.
        topic: String,
        /// Index of the message in the file.
        index: usize,
        /// What is wrong.
        what: String,
    },
}

/// What a session ran against.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionTarget {
    /// The emulator.
    Emulator {
        /// Scene name.
        scene: String,
        /// Hash of the effective scene TOML.
        hash: String,
        /// The effective scene TOML.
        toml: String,
        /// Noise seed.
        seed: u64,
    },
    /// A board on a serial port.
    Board {
        /// The port.
        port: String,
        /// Its baud rate.
        baud: Option<u32>,
    },
}

/// One host → board frame as it went out.
#[derive(Debug, Clone, PartialEq)]
pub struct SentFrame {
    /// When (recording clock).
    pub at: Duration,
    /// The bytes, delimiter included.
    pub bytes: Vec<u8>,
    /// Sequence number, if it decoded.
    pub seq: Option<u16>,
    /// Message kind (`Pulse`, `Heartbeat`, `bad`, `empty` …).
    pub kind: String,
    /// Why it was sent.
    pub purpose: String,
    /// Whether it repeats the previous frame (a resend).
    pub resend: bool,
}

/// One board → host frame, decoded again from its bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedFrame {
    /// When it arrived (recording clock).
    pub at: Duration,
    /// Its length on the wire.
    pub len: usize,
    /// Sequence number and message; `None` for a frame that did not decode.
    pub message: Option<(u16, Uplink)>,
}

/// One camera frame of the track.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackFrame {
    /// When (recording clock).
    pub at: Duration,
    /// The board clock at the frame (s), when known.
    pub board_time_s: Option<f64>,
    /// Marker positions (m).
    pub markers_m: Vec<f64>,
    /// Standard deviation of one coordinate (m), when known.
    pub sigma_m: Option<f64>,
}

/// One recorded session.
#[derive(Debug, Clone)]
pub struct Session {
    /// Session number in the file.
    pub id: u32,
    /// What it ran against.
    pub target: SessionTarget,
    /// Whether its clock is virtual (the emulator) rather than wall time (a board).
    pub virtual_clock: bool,
    /// The session's metadata message as recorded.
    pub meta: Value,
    /// Host → board frames in order.
    pub sent: Vec<SentFrame>,
    /// Board → host frames in order.
    pub received: Vec<ReceivedFrame>,
    /// Camera track.
    pub track: Vec<TrackFrame>,
}

/// A recording read back.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Where it was read from.
    pub path: PathBuf,
    /// Its sessions, by number.
    pub sessions: Vec<Session>,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// File metadata (`meshworm` record).
    pub metadata: BTreeMap<String, String>,
    /// Size in bytes.
    pub bytes: u64,
    /// Hash of the whole file (FNV-1a, hex): names it in fit provenance and shard checks.
    pub hash: String,
}

fn bytes_from_hex(text: &str) -> Option<Vec<u8>> {
    if !text.len().is_multiple_of(2) {
        return None;
    }
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(text.get(i..i + 2)?, 16).ok())
        .collect()
}

fn decode_uplink(bytes: &[u8]) -> Option<(u16, Uplink)> {
    let mut decoder: Decoder<UPLINK_FRAME_MAX> = Decoder::new();
    let mut out = None;
    for &b in bytes {
        if let Some(result) = decoder.push::<Uplink>(b) {
            out = result.ok().map(|e| (e.seq, e.body));
        }
    }
    out
}

fn duration(ns: u64) -> Duration {
    Duration::from_nanos(ns)
}

/// Reads the recording at `path` (the whole file is read into memory).
///
/// # Errors
/// [`ReadError`] naming the file and, for a bad message, its topic and index.
pub fn read(path: &Path) -> Result<Recording, ReadError> {
    let data = std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let p = path.display().to_string();
    let mcap_error = |source| ReadError::Mcap {
        path: p.clone(),
        source,
    };
    let mut sessions: BTreeMap<u32, Session> = BTreeMap::new();
    let mut counts = BTreeMap::new();
    let stream = mcap::MessageStream::new(&data).map_err(mcap_error)?;
    for (index, message) in stream.enumerate() {
        let message = message.map_err(mcap_error)?;
        let topic = message.channel.topic.clone();
        *counts.entry(topic.clone()).or_insert(0) += 1;
        if !topic.starts_with("/meshworm/") {
            continue;
        }
        let bad = |what: String| ReadError::Message {
            path: p.clone(),
            topic: topic.clone(),
            index,
            what,
        };
        let value: Value =
            serde_json::from_slice(&message.data).map_err(|e| bad(format!("not JSON: {e}")))?;
        let session_id = value["session"]
            .as_u64()
            .and_then(|s| u32::try_from(s).ok())
            .ok_or_else(|| bad("no `session` number".into()))?;
        let at = duration(message.log_time);
        if topic == SESSION {
            let target = if value["target"] == "emulator" {
                let scene = &value["scene"];
                SessionTarget::Emulator {
                    scene: scene["name"].as_str().unwrap_or("").to_string(),
                    hash: scene["hash"].as_str().unwrap_or("").to_string(),
                    toml: scene["toml"]
                        .as_str()
                        .ok_or_else(|| bad("an emulator session without its scene TOML".into()))?
                        .to_string(),
                    seed: value["seed"].as_u64().unwrap_or(0),
                }
            } else {
                SessionTarget::Board {
                    port: value["port"].as_str().unwrap_or("").to_string(),
                    baud: value["baud"].as_u64().and_then(|b| u32::try_from(b).ok()),
                }
            };
            sessions.insert(
                session_id,
                Session {
                    id: session_id,
                    virtual_clock: value["clock"] == "virtual",
                    target,
                    meta: value,
                    sent: Vec::new(),
                    received: Vec::new(),
                    track: Vec::new(),
                },
            );
            continue;
        }
        let Some(session) = sessions.get_mut(&session_id) else {
            continue;
        };
        match topic.as_str() {
            FRAME_TO_BOARD => {
                let bytes = value["bytes"]
                    .as_str()
                    .and_then(bytes_from_hex)
                    .ok_or_else(|| bad("`bytes` is not hex".into()))?;
                session.sent.push(SentFrame {
                    at,
                    bytes,
                    seq: value["seq"].as_u64().and_then(|s| u16::try_from(s).ok()),
                    kind: value["kind"].as_str().unwrap_or("").to_string(),
                    purpose: value["purpose"].as_str().unwrap_or("").to_string(),
                    resend: value["resend"].as_bool().unwrap_or(false),
                });
            }
            FRAME_TO_HOST => {
                let bytes = value["bytes"]
                    .as_str()
                    .and_then(bytes_from_hex)
                    .ok_or_else(|| bad("`bytes` is not hex".into()))?;
                session.received.push(ReceivedFrame {
                    at,
                    len: bytes.len(),
                    message: decode_uplink(&bytes),
                });
            }
            CAMERA => {
                let markers_m = value["markers_mm"]
                    .as_array()
                    .ok_or_else(|| bad("no `markers_mm`".into()))?
                    .iter()
                    .map(|v| v.as_f64().map(|x| x / 1000.0).unwrap_or(f64::NAN))
                    .collect();
                session.track.push(TrackFrame {
                    at,
                    board_time_s: value["board_time_s"].as_f64(),
                    markers_m,
                    sigma_m: value["sigma_mm"].as_f64().map(|s| s / 1000.0),
                });
            }
            _ => {}
        }
    }
    let mut metadata = BTreeMap::new();
    if let Ok(Some(summary)) = mcap::Summary::read(&data) {
        for index in &summary.metadata_indexes {
            if let Ok(m) = mcap::read::metadata(&data, index) {
                metadata.extend(m.metadata);
            }
        }
    }
    for session in sessions.values_mut() {
        session.track.sort_by_key(|f| f.at);
    }
    Ok(Recording {
        path: path.to_path_buf(),
        sessions: sessions.into_values().collect(),
        counts,
        metadata,
        bytes: data.len() as u64,
        hash: super::fnv1a_hex(&data),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trips_and_rejects_garbage() {
        assert_eq!(bytes_from_hex("00ff10"), Some(vec![0, 255, 16]));
        assert_eq!(bytes_from_hex("0"), None);
        assert_eq!(bytes_from_hex("zz"), None);
    }

    #[test]
    fn a_missing_file_is_a_clear_error() {
        let e = read(Path::new("/no/such/file.mcap")).unwrap_err();
        assert!(e.to_string().contains("/no/such/file.mcap"), "{e}");
    }
}
