//! Session recordings: `--record FILE` on any command writes every frame of every session in
//! both directions, decoded, with the reason each request was sent, the target's identity and,
//! on the emulator, the ground truth and the camera — as one MCAP file of JSON messages (one
//! channel per message kind, a JSON Schema per channel). Topics and fields: docs/recording.md.
//!
//! A [`Recorder`] owns the file; each [`crate::target::Target`] opened while recording is one
//! *session* (a sweep on the emulator opens one per point, each on a fresh board with its own
//! virtual clock), numbered from 0 in the order they open, and taps its link with a
//! [`SessionTap`] (the driver's [`meshworm_driver::tap`]). Every message carries its
//! `session` and `t_s`, the time in that session's target clock (virtual for the emulator,
//! wall time since the port opened for a board), which is also the MCAP log time.

pub mod mcap_file;
pub mod reader;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Context as _, Result};
use meshworm_driver::tap::{Decoded, Direction, Tap, TapError, TappedFrame};
use meshworm_driver::{LinkStats, TransportError};
use meshworm_protocol::{Counters, Telemetry, Uplink};
use meshworm_sim::SharedSim;
use meshworm_sim::camera::CameraFrame;
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use serde_json::{Value, json};

use self::mcap_file::McapFile;

/// One per session, first: what the target is (scene or port), its clock, the command.
pub const SESSION: &str = "/meshworm/session";
/// Raw host → board frames.
pub const FRAME_TO_BOARD: &str = "/meshworm/frame/to_board";
/// Raw board → host frames.
pub const FRAME_TO_HOST: &str = "/meshworm/frame/to_host";
/// Prefix of the decoded requests' topics (`/meshworm/request/Pulse` …).
pub const REQUEST: &str = "/meshworm/request/";
/// Prefix of the decoded uplink topics (`/meshworm/uplink/Telemetry` …).
pub const UPLINK: &str = "/meshworm/uplink/";
/// Emulator ground truth, one sample per telemetry frame.
pub const TRUTH: &str = "/meshworm/truth";
/// Camera marker track (emulated, or imported with `import-track`).
pub const CAMERA: &str = "/meshworm/camera";
/// Link failures (disconnects, I/O errors).
pub const LINK_ERROR: &str = "/meshworm/link_error";
/// The client's link statistics and the board's counters at the end of a session.
pub const SUMMARY: &str = "/meshworm/session_summary";
/// The last message of a session: what the recorder wrote for it, per topic.
pub const SESSION_END: &str = "/meshworm/session_end";

/// 64-bit FNV-1a of `bytes`, as 16 hex digits (names recording files and fits).
pub fn fnv1a_hex(bytes: &[u8]) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{hash:016x}")
}

/// The effective TOML of a scene (every key, inheritance resolved) and its SHA-256, the same
/// hash `run.json` gives the scene.
///
/// # Errors
/// The scene cannot be written as TOML (cannot happen for a loaded scene).
pub fn scene_toml(scene: &Scene) -> Result<(String, String)> {
    let text = toml::to_string(scene).context("cannot write the scene as TOML")?;
    Ok((text, crate::output::provenance::scene_hash(scene)))
}

/// The variant name and body of a protocol message as serde writes it (`"Heartbeat"` or
/// `{"Pulse": {…}}`): new variants are recorded without any change here.
pub fn kind_and_body(value: Value) -> (String, Value) {
    match value {
        Value::String(kind) => (kind, Value::Null),
        Value::Object(map) if map.len() == 1 => {
            let mut it = map.into_iter();
            match it.next() {
                Some((kind, body)) => (kind, body),
                None => ("Unknown".into(), Value::Null),
            }
        }
        other => ("Unknown".into(), other),
    }
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        let _ = write!(s, "{b:02x}");
    }
    s
}

struct State {
    file: McapFile,
    next_session: u32,
    session_counts: BTreeMap<(u32, String), u64>,
}

/// The recording file, shared by every session of the command (cheap to clone).
#[derive(Clone)]
pub struct Recorder {
    state: Arc<Mutex<State>>,
    path: String,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

static ACTIVE: OnceLock<Recorder> = OnceLock::new();

/// Starts recording the command's sessions into `path` (`--record`).
///
/// # Errors
/// The file cannot be created, or recording was already started.
pub fn start(path: &Path, command: &[String]) -> Result<()> {
    let recorder = Recorder::create(path, command)?;
    ACTIVE
        .set(recorder)
        .map_err(|_| anyhow::anyhow!("recording was already started"))
}

/// The recorder of this process, if `--record` was given.
pub fn active() -> Option<&'static Recorder> {
    ACTIVE.get()
}

impl Recorder {
    /// Creates the file and writes the command line as metadata.
    ///
    /// # Errors
    /// The file cannot be created or written.
    pub fn create(path: &Path, command: &[String]) -> Result<Recorder> {
        let mut file = McapFile::create(path)?;
        let mut meta = BTreeMap::new();
        meta.insert("command".into(), command.join(" "));
        meta.insert(
            "bench_version".into(),
            env!("CARGO_PKG_VERSION").to_string(),
        );
        meta.insert("format".into(), "meshworm recording v1".into());
        meta.insert("started_unix_s".into(), unix_now().to_string());
        file.metadata("meshworm", meta)?;
        Ok(Recorder {
            state: Arc::new(Mutex::new(State {
                file,
                next_session: 0,
                session_counts: BTreeMap::new(),
            })),
            path: path.display().to_string(),
        })
    }

    /// The file's path.
    pub fn path(&self) -> &str {
        &self.path
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Writes `value` (an object) on `topic` for `session` at `at`, adding `session` and `t_s`.
    ///
    /// # Errors
    /// The file's error.
    pub fn write(&self, topic: &str, session: u32, at: Duration, value: Value) -> Result<()> {
        let mut object = serde_json::Map::new();
        object.insert("session".into(), json!(session));
        object.insert("t_s".into(), json!(at.as_secs_f64()));
        match value {
            Value::Object(fields) => object.extend(fields),
            other => {
                object.insert("value".into(), other);
            }
        }
        let mut state = self.state();
        state
            .file
            .write(topic, at, &Value::Object(object))
            .with_context(|| format!("recording to {}", self.path))?;
        *state
            .session_counts
            .entry((session, topic.to_string()))
            .or_insert(0) += 1;
        Ok(())
    }

    /// Messages written so far for `session`, per topic.
    pub fn session_counts(&self, session: u32) -> BTreeMap<String, u64> {
        self.state()
            .session_counts
            .iter()
            .filter(|((s, _), _)| *s == session)
            .map(|((_, topic), n)| (topic.clone(), *n))
            .collect()
    }

    /// Opens a session described by `meta` (see [`SESSION`]) and returns its number.
    ///
    /// # Errors
    /// The file's error.
    pub fn open_session(&self, meta: Value, at: Duration) -> Result<u32> {
        let session = {
            let mut state = self.state();
            let n = state.next_session;
            state.next_session += 1;
            n
        };
        let mut meta = meta;
        if let Value::Object(m) = &mut meta {
            m.insert("started_unix_s".into(), json!(unix_now()));
            m.insert("bench_version".into(), json!(env!("CARGO_PKG_VERSION")));
        }
        self.write(SESSION, session, at, meta)?;
        Ok(session)
    }

    /// Sessions opened so far.
    pub fn sessions(&self) -> u32 {
        self.state().next_session
    }

    /// Closes the file (summary and indexes); returns the messages written per topic.
    ///
    /// # Errors
    /// The file's error.
    pub fn finish(&self) -> Result<BTreeMap<String, u64>> {
        let mut state = self.state();
        state
            .file
            .finish()
            .with_context(|| format!("closing the recording {}", self.path))?;
        Ok(state.file.counts().clone())
    }
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// The session metadata of the emulator on `scene` with `seed`.
///
/// # Errors
/// The scene cannot be written as TOML.
pub fn emulator_session(scene: &Scene, seed: u64, camera: Option<&Value>) -> Result<Value> {
    let (text, hash) = scene_toml(scene)?;
    Ok(json!({
        "target": "emulator",
        "clock": "virtual",
        "scene": {"name": scene.name, "hash": hash, "toml": text},
        "seed": seed,
        "baud": scene.board.baud,
        "camera": camera,
        "command": std::env::args().collect::<Vec<_>>().join(" "),
    }))
}

/// The session metadata of a board on `port` at `baud`.
pub fn board_session(port: &str, baud: u32) -> Value {
    json!({
        "target": "board",
        "clock": "wall",
        "port": port,
        "baud": baud,
        "command": std::env::args().collect::<Vec<_>>().join(" "),
    })
}

/// The client's link statistics as JSON.
pub fn link_stats_json(s: &LinkStats) -> Value {
    json!({
        "requests": s.requests, "frames_sent": s.frames_sent, "retries": s.retries,
        "replies": s.replies, "timeouts": s.timeouts, "refused": s.refused,
        "stale_replies": s.stale_replies, "bad_frames": s.bad_frames, "events": s.events,
        "duplicate_events": s.duplicate_events, "events_lost": s.events_lost,
        "events_overflowed": s.events_overflowed, "heartbeats": s.heartbeats,
        "heartbeat_failures": s.heartbeat_failures,
    })
}

/// Writes the end-of-session summary: the client's statistics and the board's counters.
///
/// # Errors
/// The file's error.
pub fn write_summary(
    recorder: &Recorder,
    session: u32,
    at: Duration,
    stats: &LinkStats,
    counters: Option<&Counters>,
) -> Result<()> {
    recorder.write(
        SUMMARY,
        session,
        at,
        json!({"link": link_stats_json(stats), "board_counters": counters}),
    )
}

/// The tap of one session: writes its frames, decoded messages, ground truth and camera.
pub struct SessionTap {
    recorder: Recorder,
    session: u32,
    sim: Option<SharedSim>,
    last_at: Duration,
}

impl std::fmt::Debug for SessionTap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionTap")
            .field("session", &self.session)
            .finish_non_exhaustive()
    }
}

impl SessionTap {
    /// The tap of `session`; `sim` is the emulated board (ground truth and camera), if any.
    pub fn new(recorder: Recorder, session: u32, sim: Option<SharedSim>) -> SessionTap {
        SessionTap {
            recorder,
            session,
            sim,
            last_at: Duration::ZERO,
        }
    }

    fn put(&mut self, topic: &str, at: Duration, value: Value) -> Result<(), TapError> {
        self.recorder
            .write(topic, self.session, at, value)
            .map_err(|e| TapError(format!("{e:#}")))
    }

    fn camera(&mut self) -> Result<(), TapError> {
        let frames: Vec<CameraFrame> = match &self.sim {
            Some(sim) => lock_sim(sim).take_camera_frames(),
            None => return Ok(()),
        };
        let sigma = self
            .sim
            .as_ref()
            .and_then(|s| lock_sim(s).camera().map(|c| c.sigma_m()));
        for frame in frames {
            self.put(
                CAMERA,
                frame.time,
                json!({
                    "board_time_s": frame.time.as_secs_f64(),
                    "index": frame.index,
                    "markers_mm": frame.markers_m.iter().map(|x| x * 1000.0).collect::<Vec<_>>(),
                    "sigma_mm": sigma.map(|s| s * 1000.0),
                    "source": "emulator",
                }),
            )?;
        }
        Ok(())
    }

    fn truth(&mut self, telemetry: &Telemetry) -> Result<(), TapError> {
        let Some(sim) = &self.sim else { return Ok(()) };
        let (truth, now) = {
            let sim = lock_sim(sim);
            (sim.truth(), sim.now())
        };
        let truth = serde_json::to_value(&truth).map_err(|e| TapError(e.to_string()))?;
        self.put(
            TRUTH,
            now,
            json!({"board_time_ms": telemetry.timestamp_ms, "truth": truth}),
        )
    }
}

impl Tap for SessionTap {
    fn frame(&mut self, frame: &TappedFrame<'_>) -> Result<(), TapError> {
        self.last_at = self.last_at.max(frame.at);
        let (kind, seq, error, decoded) = match frame.decoded {
            Decoded::Request(e) => {
                let (kind, body) =
                    kind_and_body(serde_json::to_value(&e.body).unwrap_or(Value::Null));
                (kind, Some(e.seq), None, Some(body))
            }
            Decoded::Uplink(e) => {
                let (kind, body) =
                    kind_and_body(serde_json::to_value(&e.body).unwrap_or(Value::Null));
                (kind, Some(e.seq), None, Some(body))
            }
            Decoded::Bad(e) => ("bad".to_string(), None, Some(e.to_string()), None),
            Decoded::Empty => ("empty".to_string(), None, None, None),
        };
        let raw = json!({
            "bytes": hex(frame.bytes),
            "len": frame.bytes.len(),
            "truncated": frame.truncated,
            "kind": kind,
            "seq": seq,
            "error": error,
            "purpose": frame.purpose,
            "resend": frame.resend,
        });
        let (raw_topic, prefix) = match frame.direction {
            Direction::ToBoard => (FRAME_TO_BOARD, REQUEST),
            Direction::ToHost => (FRAME_TO_HOST, UPLINK),
        };
        self.put(raw_topic, frame.at, raw)?;
        if let Some(body) = decoded {
            let topic = format!("{prefix}{kind}");
            let value = match frame.decoded {
                Decoded::Uplink(e) => json!({
                    "seq": seq, "reply": e.body.is_reply(), "message": body,
                }),
                _ => json!({
                    "seq": seq, "purpose": frame.purpose, "resend": frame.resend, "message": body,
                }),
            };
            self.put(&topic, frame.at, value)?;
        }
        if let Decoded::Uplink(e) = frame.decoded
            && let Uplink::Telemetry(t) = &e.body
        {
            self.truth(t)?;
        }
        self.camera()
    }

    fn link_error(&mut self, at: Duration, direction: Direction, error: &TransportError) {
        let _ = self.put(
            LINK_ERROR,
            at,
            json!({"direction": format!("{direction:?}"), "error": error.to_string()}),
        );
    }
}

impl Drop for SessionTap {
    fn drop(&mut self) {
        let _ = self.camera();
        let dropped = self
            .sim
            .as_ref()
            .map(|s| lock_sim(s).camera_frames_dropped());
        let at = match &self.sim {
            Some(sim) => lock_sim(sim).now(),
            None => self.last_at,
        };
        let mut counts = self.recorder.session_counts(self.session);
        // this message itself
        *counts.entry(SESSION_END.to_string()).or_insert(0) += 1;
        let _ = self.recorder.write(
            SESSION_END,
            self.session,
            at,
            json!({"counts": counts, "camera_frames_dropped": dropped}),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protocol_messages_split_into_kind_and_body() {
        let (k, b) = kind_and_body(json!("Heartbeat"));
        assert_eq!((k.as_str(), b), ("Heartbeat", Value::Null));
        let (k, b) = kind_and_body(json!({"Pulse": {"channel": 1}}));
        assert_eq!((k.as_str(), b), ("Pulse", json!({"channel": 1})));
    }

    #[test]
    fn fnv_matches_its_reference_values() {
        assert_eq!(fnv1a_hex(b""), "cbf29ce484222325");
        assert_eq!(fnv1a_hex(b"a"), "af63dc4c8601ec8c");
    }
}
