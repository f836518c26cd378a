//! Rendering of `replay`: the residual tables, the agreement of replies and trips, the plot
//! and the JSON; and `replay --summary`.

use anyhow::Result;
use meshworm_sim::scene::Scene;
use serde_json::{Value, json};

use super::table::num;
use super::{Chart, Output, Series, Table};
use crate::experiments::replay::SessionReplay;
use crate::experiments::residuals::{
    Against, ChannelResidual, HallToRadius, agreement, hall_residuals, marker_residuals,
};
use crate::record::reader::{Recording, SessionTarget};

/// `replay --summary`: sessions, channels and message counts.
pub fn summary(out: &Output, recording: &Recording) -> Result<()> {
    let sessions: Vec<Value> = recording
        .sessions
        .iter()
        .map(|s| {
            let target = match &s.target {
                SessionTarget::Emulator {
                    scene, hash, seed, ..
                } => json!({"emulator": {"scene": scene, "hash": hash, "seed": seed}}),
                SessionTarget::Board { port, baud } => {
                    json!({"board": {"port": port, "baud": baud}})
                }
            };
            json!({
                "session": s.id, "target": target,
                "clock": if s.virtual_clock { "virtual" } else { "wall" },
                "frames_to_board": s.sent.len(), "frames_to_host": s.received.len(),
                "camera_frames": s.track.len(),
                "command": s.meta["command"],
            })
        })
        .collect();
    if out.is_json() {
        return out.json(&json!({
            "file": recording.path, "bytes": recording.bytes, "hash": recording.hash,
            "metadata": recording.metadata, "sessions": sessions, "channels": recording.counts,
        }));
    }
    out.say(format!(
        "{}: {} bytes, {} session(s)",
        recording.path.display(),
        recording.bytes,
        recording.sessions.len()
    ));
    for s in &sessions {
        out.say(format!("session {}", s));
    }
    let mut t = Table::new(&["channel (topic)", "messages"]);
    for (topic, n) in &recording.counts {
        t.row(&[topic.clone(), n.to_string()]);
    }
    out.say(t);
    Ok(())
}

fn rows(t: &mut Table, what: &str, unit: &str, r: &[ChannelResidual]) {
    for c in r {
        let channel = c.channel.map_or("all".to_string(), |c| c.to_string());
        t.row(&[
            what.to_string(),
            channel,
            c.samples.to_string(),
            format!("{} {unit}", num(c.rms, 3)),
            format!("{} {unit}", num(c.max, 3)),
            num(c.rms_mm, 4),
            num(c.max_mm, 4),
            c.unmatched.to_string(),
        ]);
    }
}

/// The replay report.
pub fn report(
    out: &Output,
    recording: &Recording,
    replays: &[SessionReplay],
    scene: Option<&Scene>,
) -> Result<()> {
    let law = scene.and_then(HallToRadius::of);
    let hall: Vec<_> = replays.iter().flat_map(|r| r.hall.iter()).collect();
    let marks: Vec<_> = replays.iter().flat_map(|r| r.markers.iter()).collect();
    let vs_replayed = hall_residuals(&hall, Against::Replayed, law.as_ref());
    let vs_expected = hall_residuals(&hall, Against::Expected, law.as_ref());
    let markers = marker_residuals(&marks);
    let agree = agreement(replays);
    let mut panels = Vec::new();
    if let Some(first) = replays.first() {
        let mut channels: Vec<u8> = first.hall.iter().map(|h| h.channel).collect();
        channels.sort_unstable();
        channels.dedup();
        for ch in channels.into_iter().take(5) {
            let of = |f: &dyn Fn(&crate::experiments::replay::HallSample) -> Option<f64>| {
                first
                    .hall
                    .iter()
                    .filter(|h| h.channel == ch)
                    .filter_map(|h| f(h).map(|v| (f64::from(h.board_ms) / 1000.0, v)))
                    .collect::<Vec<_>>()
            };
            panels.push(
                Chart::new(
                    format!("session {} hall channel {ch}", first.session),
                    "board time (s)",
                    "hall reading (counts)",
                )
                .with(Series::line(
                    "recorded",
                    of(&|h| Some(f64::from(h.recorded))),
                ))
                .with(Series::line("replayed", of(&|h| h.replayed.map(f64::from))))
                .with(Series::line("model (expected)", of(&|h| Some(h.expected)))),
            );
        }
    }
    if !panels.is_empty() {
        out.plot("replay", &panels)?;
    }
    if out.is_json() {
        return out.json(&json!({
            "file": recording.path,
            "sessions": replays.iter().map(|r| json!({
                "session": r.session, "clock": {"offset_s": r.clock.offset_s, "rate": r.clock.rate,
                "identity": r.clock.identity}, "frames_sent": r.frames_sent, "end_s": r.end_s,
            })).collect::<Vec<_>>(),
            "hall_vs_replayed": vs_replayed,
            "hall_vs_expected": vs_expected,
            "markers_mm": markers,
            "agreement": agree,
            "note": "residuals are recorded − replay (predictions of the model, not fitted)",
        }));
    }
    let mut t = Table::new(&[
        "hall residual (recorded −)",
        "channel",
        "samples",
        "RMS",
        "max",
        "RMS mm",
        "max mm",
        "unmatched",
    ]);
    rows(&mut t, "replayed reading", "counts", &vs_replayed);
    rows(&mut t, "model expectation", "counts", &vs_expected);
    if !marks.is_empty() {
        rows(&mut t, "camera marker", "mm", &markers);
    }
    out.say(t);
    out.say(format!(
        "replies: {} of {} agree (acks {} recorded / {} replayed, refusals {} / {}); safety trips {} recorded / {} replayed, {} agree; telemetry channel states {} of {} agree",
        agree.replies_agree,
        agree.replies,
        agree.acks.0,
        agree.acks.1,
        agree.refusals.0,
        agree.refusals.1,
        agree.trips.0,
        agree.trips.1,
        agree.trips_agree,
        agree.channel_states.1,
        agree.channel_states.0
    ));
    for d in &agree.replies_differ {
        out.say(format!("  differs: {d}"));
    }
    out.say_written();
    Ok(())
}
