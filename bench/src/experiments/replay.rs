//! Replay: re-issue a recorded session's request frames to a fresh emulator at the recorded
//! device times, and set what comes back beside the recording.
//!
//! # Time
//!
//! Everything happens in the **board's clock** (ms since the board powered on, the clock of
//! every telemetry timestamp), so a replayed session lines up with its recording:
//!
//! * an emulator session (virtual clock) *is* in the board's clock: each frame is written to
//!   the fresh board's UART at the virtual instant it was sent;
//! * a board session (wall clock since the port opened) is mapped onto the board's clock by a
//!   [`ClockMap`] fitted to the recorded telemetry (board timestamp against arrival time:
//!   rate by least squares, offset from the earliest-arriving frame, i.e. the least latency).
//!   A request reached the board when its reply left it, so a request with a recorded reply is
//!   re-issued at its reply's arrival mapped to the board clock; others at their send time plus
//!   the median round trip.
//!
//! On a paced replay scene a frame is written one frame's line time before it is due, so its
//! delimiter arrives at the recorded instant.
//!
//! # What is compared
//!
//! * **hall readings**: every recorded telemetry frame and `Sensors` reply against the
//!   replayed board's reading at the same board time, and against the model's noise-free
//!   expectation there (the ADC's mean reading `ideal − ½`, from the emulator's ground-truth
//!   API) — the second is what a fit minimises;
//! * **camera markers**: the recorded track against the model's marker positions;
//! * **replies**: for each request, the recorded reply kind (ack, refusal and its code, data)
//!   against the replayed one;
//! * **safety trips**: recorded against replayed (channel and reason).

use std::collections::BTreeMap;
use std::time::Duration;

use meshworm_protocol::{Decoder, UPLINK_FRAME_MAX, Uplink};
use meshworm_sim::Sim;
use meshworm_sim::camera::markers;
use meshworm_sim::scene::Scene;

use crate::record::reader::{Session, SessionTarget};

pub use super::clock_map::ClockMap;
use super::clock_map::send_instants;

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The emulator could not be built for the scene.
    #[error("cannot build the emulator for scene `{scene}`: {source}")]
    Build {
        /// Scene name.
        scene: String,
        /// Why.
        source: meshworm_sim::SimError,
    },
    /// The emulator failed while replaying (a physics model error).
    #[error("the emulator failed replaying session {session} at {at_s:.3} s: {source}")]
    Run {
        /// Session number.
        session: u32,
        /// Board time (s).
        at_s: f64,
        /// Why.
        source: meshworm_sim::SimError,
    },
    /// The recorded scene of an emulator session does not load.
    #[error("session {session}: its recorded scene does not load: {message}")]
    Scene {
        /// Session number.
        session: u32,
        /// Why.
        message: String,
    },
}

/// One hall reading: recorded, replayed and expected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HallSample {
    /// Board time (ms).
    pub board_ms: u32,
    /// ADC channel.
    pub channel: u8,
    /// The recorded reading (counts).
    pub recorded: u16,
    /// The replayed board's reading at the same board time, if it sent one.
    pub replayed: Option<u16>,
    /// The model's expected reading (counts, noise-free mean).
    pub expected: f64,
}

/// One camera marker coordinate: recorded and expected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerSample {
    /// Board time (s).
    pub board_s: f64,
    /// Marker index (0 = head end).
    pub marker: usize,
    /// Recorded position (m).
    pub recorded_m: f64,
    /// The model's position (m).
    pub expected_m: f64,
    /// Standard deviation of the recorded coordinate (m), if the track says.
    pub sigma_m: Option<f64>,
}

/// A request's reply, recorded and replayed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplyCheck {
    /// Sequence number.
    pub seq: u16,
    /// The request's kind.
    pub request: String,
    /// The recorded reply ("Ack", "Nack(CoolingDown)", "Sensors" …).
    pub recorded: String,
    /// The replayed reply, if one came.
    pub replayed: Option<String>,
}

/// A safety trip: board time (ms), channel, reason.
pub type Trip = (u32, u8, String);

/// The replay of one session.
#[derive(Debug, Clone)]
pub struct SessionReplay {
    /// Session number in the recording.
    pub session: u32,
    /// The clock map used.
    pub clock: ClockMap,
    /// Hall readings.
    pub hall: Vec<HallSample>,
    /// Camera markers.
    pub markers: Vec<MarkerSample>,
    /// Replies.
    pub replies: Vec<ReplyCheck>,
    /// Trips in the recording.
    pub trips_recorded: Vec<Trip>,
    /// Trips in the replay.
    pub trips_replayed: Vec<Trip>,
    /// Telemetry frames whose channel states (which MOSFETs were on) were compared, and how
    /// many agree.
    pub channel_states: (usize, usize),
    /// Request frames re-issued.
    pub frames_sent: usize,
    /// Board time replayed up to (s).
    pub end_s: f64,
}

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Noise seed of the fresh board (`None`: the recorded seed for an emulator session, 1
    /// otherwise).
    pub seed: Option<u64>,
    /// Board time kept running after the last frame, to collect trailing replies and events.
    pub tail: Duration,
    /// Compute only the model's expectations (hall and camera), not the replayed board's
    /// replies (a fit's model runs): the same re-issued frames, less bookkeeping.
    pub expectations_only: bool,
    /// Also stop the emulator at every multiple of this board time (`None`: only where
    /// something happens). The emulator's numerical result depends a little on where it is
    /// stopped; a served emulator is advanced about every millisecond.
    pub stop_every: Option<Duration>,
    /// Moves one re-issued frame: (position of the session in the chain, index of the sent
    /// frame, ns later; negative: earlier) — for the sensitivity of a fit to request times.
    pub shift: Option<(usize, usize, i64)>,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            seed: None,
            tail: Duration::from_millis(500),
            expectations_only: false,
            stop_every: None,
            shift: None,
        }
    }
}

/// The scene an emulator session was recorded on.
///
/// # Errors
/// [`ReplayError::Scene`] if the recorded TOML does not load.
pub fn recorded_scene(session: &Session) -> Result<Option<Scene>, ReplayError> {
    match &session.target {
        SessionTarget::Emulator { toml, scene, .. } => {
            Scene::from_toml(toml, &format!("recorded scene `{scene}`"))
                .map(Some)
                .map_err(|e| ReplayError::Scene {
                    session: session.id,
                    message: e.to_string(),
                })
        }
        SessionTarget::Board { .. } => Ok(None),
    }
}

fn reply_name(message: &Uplink) -> String {
    match message {
        Uplink::Nack(code) => format!("Nack({code:?})"),
        // the limit that refused, not its value now (that follows the coil's heat)
        Uplink::Refused(r) => format!("Refused({:?}, {:?})", r.code, r.limit),
        other => {
            let (kind, _) = crate::record::kind_and_body(
                serde_json::to_value(other).unwrap_or(serde_json::Value::Null),
            );
            kind
        }
    }
}

/// What happens at one board instant of the replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Step {
    /// Write sent frame `i` (its delimiter arrives at the instant).
    Send(usize),
    /// Expected hall readings for recorded reading `i` (telemetry or sensors reply).
    Hall(usize),
    /// Expected markers for camera frame `i`.
    Camera(usize),
    /// Nothing: only a stop.
    Stop,
}

/// A recorded hall reading: board time, first channel, counts.
struct Reading {
    board_ms: u32,
    at_ns: u64,
    first: u8,
    counts: Vec<u16>,
}

fn recorded_readings(session: &Session, clock: &ClockMap) -> Vec<Reading> {
    let mut out = Vec::new();
    // the board time of each request's reply (Sensors replies are read when the request
    // arrived, i.e. when the reply left)
    for f in &session.received {
        match &f.message {
            Some((_, Uplink::Telemetry(t))) => out.push(Reading {
                board_ms: t.timestamp_ms,
                at_ns: u64::from(t.timestamp_ms) * 1_000_000,
                first: t.sensors_first,
                counts: t.counts.as_slice().to_vec(),
            }),
            Some((_, Uplink::Sensors(s))) => {
                let at_s = if clock.identity {
                    f.at.as_secs_f64()
                } else {
                    clock.board_s(f.at)
                };
                out.push(Reading {
                    board_ms: s.timestamp_ms,
                    at_ns: (at_s.max(0.0) * 1e9) as u64,
                    first: s.first,
                    counts: s.counts.as_slice().to_vec(),
                });
            }
            _ => {}
        }
    }
    out
}

/// Replays `sessions` — sessions on one board, in board-time order (see
/// [`super::board_chains`]) — one after the other on one fresh emulator built from `scene`,
/// so each finds the board as the one before left it (coil heat, body position), as the
/// recorded board did.
///
/// # Errors
/// [`ReplayError::Build`] if the emulator cannot be built, [`ReplayError::Run`] if its
/// physics fails.
pub fn replay_chain(
    sessions: &[&Session],
    scene: &Scene,
    options: &ReplayOptions,
) -> Result<Vec<SessionReplay>, ReplayError> {
    let Some(first) = sessions.first() else {
        return Ok(Vec::new());
    };
    let seed = options.seed.unwrap_or(match &first.target {
        SessionTarget::Emulator { seed, .. } => *seed,
        SessionTarget::Board { .. } => 1,
    });
    let mut sim = Sim::new(scene, seed).map_err(|source| ReplayError::Build {
        scene: scene.name.clone(),
        source,
    })?;
    let starts: Vec<Option<u64>> = sessions
        .iter()
        .map(|s| send_instants(s, &ClockMap::of(s)).first().copied())
        .collect();
    let mut out = Vec::with_capacity(sessions.len());
    for (k, session) in sessions.iter().enumerate() {
        let next = starts.get(k + 1).copied().flatten();
        let shift = options
            .shift
            .filter(|(pos, _, _)| *pos == k)
            .map(|(_, frame, ns)| (frame, ns));
        out.push(replay_on(&mut sim, session, scene, options, next, shift)?);
    }
    Ok(out)
}

/// Replays one session on `sim` (which may have run sessions before); the tail stops at
/// `next` (the next session's first frame).
fn replay_on(
    sim: &mut Sim,
    session: &Session,
    scene: &Scene,
    options: &ReplayOptions,
    next: Option<u64>,
    shift: Option<(usize, i64)>,
) -> Result<SessionReplay, ReplayError> {
    let clock = ClockMap::of(session);
    let readings = recorded_readings(session, &clock);
    let mut sends = send_instants(session, &clock);
    if let Some((frame, ns)) = shift
        && let Some(t) = sends.get_mut(frame)
    {
        *t = t.saturating_add_signed(ns);
    }
    let byte_ns = scene
        .board
        .baud
        .filter(|&b| b > 0)
        .map(|b| 10_000_000_000 / u64::from(b));
    let mut steps: Vec<(u64, Step)> = Vec::new();
    for (i, &t) in sends.iter().enumerate() {
        let line = byte_ns.map_or(0, |b| b * session.sent[i].bytes.len() as u64);
        steps.push((t.saturating_sub(line), Step::Send(i)));
    }
    for (i, r) in readings.iter().enumerate() {
        steps.push((r.at_ns, Step::Hall(i)));
    }
    for (i, f) in session.track.iter().enumerate() {
        let s = f.board_time_s.unwrap_or_else(|| clock.board_s(f.at));
        steps.push(((s.max(0.0) * 1e9) as u64, Step::Camera(i)));
    }
    if let (Some(every), Some(a), Some(b)) = (
        options.stop_every.filter(|d| !d.is_zero()),
        steps.iter().map(|s| s.0).min(),
        steps.iter().map(|s| s.0).max(),
    ) {
        let every = u64::try_from(every.as_nanos()).unwrap_or(u64::MAX);
        let mut t = a.div_ceil(every) * every;
        while t < b {
            steps.push((t, Step::Stop));
            t += every;
        }
    }
    steps.sort();
    let hall_spec = scene.hall.clone();
    let expected = |sim: &Sim, ch: u8| -> f64 {
        let Some(h) = &hall_spec else { return f64::NAN };
        if let Some(c) = h.constant_counts {
            return f64::from(c);
        }
        match sim.with_world(|w| w.hall_field_voltage(usize::from(ch))) {
            Some(v) => {
                ((0.5 * h.supply_v + v) * 1024.0 / h.adc_reference_v - 0.5).clamp(0.0, 1023.0)
            }
            None => f64::NAN,
        }
    };
    let mut hall = Vec::new();
    let mut marker_samples = Vec::new();
    let mut uplinks: Vec<(u64, u16, Uplink)> = Vec::new();
    let mut decoder: Decoder<UPLINK_FRAME_MAX> = Decoder::new();
    let mut buf = [0u8; 1024];
    let session_id = session.id;
    let run_error = |sim: &Sim, source| ReplayError::Run {
        session: session_id,
        at_s: sim.now().as_secs_f64(),
        source,
    };
    let drain = |sim: &mut Sim,
                 decoder: &mut Decoder<UPLINK_FRAME_MAX>,
                 buf: &mut [u8],
                 uplinks: &mut Vec<(u64, u16, Uplink)>| {
        loop {
            let n = sim.read_uart(buf);
            if n == 0 {
                break;
            }
            let at = u64::try_from(sim.now().as_nanos()).unwrap_or(u64::MAX);
            for &b in &buf[..n] {
                if let Some(Ok(e)) = decoder.push::<Uplink>(b) {
                    uplinks.push((at, e.seq, e.body));
                }
            }
        }
    };
    for (t, step) in steps {
        let now = u64::try_from(sim.now().as_nanos()).unwrap_or(u64::MAX);
        if t > now {
            sim.advance(Duration::from_nanos(t - now))
                .map_err(|e| run_error(sim, e))?;
        }
        drain(sim, &mut decoder, &mut buf, &mut uplinks);
        match step {
            Step::Send(i) => sim.write_uart(&session.sent[i].bytes),
            Step::Hall(i) => {
                let r = &readings[i];
                for (k, &c) in r.counts.iter().enumerate() {
                    let ch = r.first.saturating_add(u8::try_from(k).unwrap_or(u8::MAX));
                    hall.push(HallSample {
                        board_ms: r.board_ms,
                        channel: ch,
                        recorded: c,
                        replayed: None,
                        expected: expected(sim, ch),
                    });
                }
            }
            Step::Stop => {}
            Step::Camera(i) => {
                let f = &session.track[i];
                let model = markers(&sim.truth());
                let board_s = sim.now().as_secs_f64();
                for (m, (&rec, exp)) in f.markers_m.iter().zip(model).enumerate() {
                    marker_samples.push(MarkerSample {
                        board_s,
                        marker: m,
                        recorded_m: rec,
                        expected_m: exp,
                        sigma_m: f.sigma_m,
                    });
                }
            }
        }
    }
    let now = u64::try_from(sim.now().as_nanos()).unwrap_or(u64::MAX);
    let tail = u64::try_from(options.tail.as_nanos()).unwrap_or(u64::MAX);
    let end = next.map_or(now.saturating_add(tail), |n| {
        n.min(now.saturating_add(tail))
    });
    if end > now {
        sim.advance(Duration::from_nanos(end - now))
            .map_err(|e| run_error(sim, e))?;
    }
    drain(sim, &mut decoder, &mut buf, &mut uplinks);
    let end_s = sim.now().as_secs_f64();
    let mut result = SessionReplay {
        session: session.id,
        clock,
        hall,
        markers: marker_samples,
        replies: Vec::new(),
        trips_recorded: Vec::new(),
        trips_replayed: Vec::new(),
        channel_states: (0, 0),
        frames_sent: session.sent.len(),
        end_s,
    };
    if !options.expectations_only {
        compare_uplinks(session, &uplinks, &mut result);
    }
    Ok(result)
}

/// Fills in the replayed readings, replies and trips.
fn compare_uplinks(session: &Session, uplinks: &[(u64, u16, Uplink)], out: &mut SessionReplay) {
    // replayed readings by board ms and channel
    let mut replayed: BTreeMap<(u32, u8), u16> = BTreeMap::new();
    for (_, _, m) in uplinks {
        let (ts, first, counts) = match m {
            Uplink::Telemetry(t) => (t.timestamp_ms, t.sensors_first, t.counts.as_slice()),
            Uplink::Sensors(s) => (s.timestamp_ms, s.first, s.counts.as_slice()),
            _ => continue,
        };
        for (k, &c) in counts.iter().enumerate() {
            let ch = first.saturating_add(u8::try_from(k).unwrap_or(u8::MAX));
            replayed.insert((ts, ch), c);
        }
    }
    for sample in &mut out.hall {
        // the same board ms, else the nearest within 3 ms (a subscription that started a
        // tick apart)
        let ch = sample.channel;
        let ts = sample.board_ms;
        sample.replayed = replayed.get(&(ts, ch)).copied().or_else(|| {
            (1..=3u32).find_map(|d| {
                replayed
                    .get(&(ts.wrapping_sub(d), ch))
                    .or_else(|| replayed.get(&(ts.wrapping_add(d), ch)))
                    .copied()
            })
        });
    }
    // channel states of the telemetry frames at the same board ms (±3 ms)
    let mut states: BTreeMap<u32, (u8, u32)> = BTreeMap::new();
    for (_, _, m) in uplinks {
        if let Uplink::Telemetry(t) = m {
            states.insert(t.timestamp_ms, (t.channels_first, t.channels_on));
        }
    }
    for f in &session.received {
        if let Some((_, Uplink::Telemetry(t))) = &f.message {
            let ts = t.timestamp_ms;
            let found = (0..=3u32).find_map(|d| {
                states
                    .get(&ts.wrapping_sub(d))
                    .or_else(|| states.get(&ts.wrapping_add(d)))
            });
            if let Some(&(first, on)) = found {
                out.channel_states.0 += 1;
                if first == t.channels_first && on == t.channels_on {
                    out.channel_states.1 += 1;
                }
            }
        }
    }
    // replies by sequence number: the first after the request in both
    let mut replayed_replies: BTreeMap<u16, String> = BTreeMap::new();
    for (_, seq, m) in uplinks {
        if m.is_reply() {
            replayed_replies
                .entry(*seq)
                .or_insert_with(|| reply_name(m));
        }
    }
    let mut recorded_replies: BTreeMap<u16, String> = BTreeMap::new();
    for f in &session.received {
        if let Some((seq, m)) = &f.message
            && m.is_reply()
        {
            recorded_replies
                .entry(*seq)
                .or_insert_with(|| reply_name(m));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    for f in &session.sent {
        let Some(seq) = f.seq else { continue };
        if !seen.insert(seq) {
            continue;
        }
        if let Some(recorded) = recorded_replies.get(&seq) {
            out.replies.push(ReplyCheck {
                seq,
                request: f.kind.clone(),
                recorded: recorded.clone(),
                replayed: replayed_replies.get(&seq).cloned(),
            });
        }
    }
    let trip = |m: &Uplink| match m {
        Uplink::SafetyTrip(t) => Some((t.timestamp_ms, t.channel, format!("{:?}", t.reason))),
        _ => None,
    };
    out.trips_recorded = session
        .received
        .iter()
        .filter_map(|f| f.message.as_ref().and_then(|(_, m)| trip(m)))
        .collect();
    out.trips_replayed = uplinks.iter().filter_map(|(_, _, m)| trip(m)).collect();
}
