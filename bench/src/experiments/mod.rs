//! Experiments as library functions: each takes a target or a recording and a spec and returns
//! typed results; commands (`crate::commands`) parse arguments and call them, and
//! `crate::output` renders what they return.
//!
//! * [`replay`]: re-issue a recorded session to the emulator and compare ([`clock_map`]:
//!   the board's clock of a recorded session);
//! * [`residuals`]: residual statistics of a replay;
//! * [`scene_keys`]: scene parameters by dotted key;
//! * [`fit`]: fit scene parameters to recordings (Levenberg–Marquardt);
//! * [`timing`]: the part of a fit's uncertainty owed to estimated request times;
//! * [`shard`]: split many model runs over a batch engine and merge the results;
//! * [`track`]: marker-track CSV import;
//! * [`pulse`], [`gait`], [`speed`], [`calibrate`], [`sweep`]: the bench experiments (one
//!   pulse, a gait, a speed measurement, the optimal-pulse calibration, the Fig. 12 sweep);
//! * [`accuracy`]: the integrators' work-precision report ([`peer`]: diffsol on the same ODE).

pub mod accuracy;
pub mod calibrate;
pub mod clock_map;
pub mod covariance;
pub mod fit;
pub mod gait;
pub mod num;
pub mod peer;
pub mod pulse;
pub mod replay;
pub mod residuals;
pub mod scene_keys;
pub mod shard;
pub mod speed;
pub mod sweep;
pub mod timing;
pub mod track;

use meshworm_sim::scene::Scene;
use rayon::prelude::*;

use crate::record::reader::{Recording, Session, SessionTarget};
use replay::{ClockMap, ReplayError, ReplayOptions, SessionReplay, recorded_scene, replay_chain};

/// Sessions grouped by the board they ran on, each group in board-time order: every emulator
/// session is its own fresh board; board sessions on the same port continue one board's
/// history (a sweep, then a gait on the same board find it as the sweep left it) until its
/// clock goes back (a reboot). Groups are in the order their first session appears.
pub fn board_chains<'a>(sessions: impl IntoIterator<Item = &'a Session>) -> Vec<Vec<&'a Session>> {
    let span = |s: &Session| {
        let clock = ClockMap::of(s);
        let times = s
            .sent
            .iter()
            .map(|f| f.at)
            .chain(s.received.iter().map(|f| f.at));
        let (a, b) = times.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
            let x = clock.board_s(t);
            (a.min(x), b.max(x))
        });
        (a, b)
    };
    let mut chains: Vec<(Option<String>, Vec<&'a Session>)> = Vec::new();
    for s in sessions {
        match &s.target {
            SessionTarget::Emulator { .. } => chains.push((None, vec![s])),
            SessionTarget::Board { port, .. } => {
                let (start, _) = span(s);
                let found = chains.iter_mut().find(|(p, chain)| {
                    p.as_deref() == Some(port.as_str())
                        && chain.iter().all(|c| {
                            let (a, b) = span(c);
                            start >= b || start < a && span(s).1 <= a
                        })
                });
                match found {
                    Some((_, chain)) => {
                        chain.push(s);
                        chain.sort_by(|x, y| span(x).0.total_cmp(&span(y).0));
                    }
                    None => chains.push((Some(port.clone()), vec![s])),
                }
            }
        }
    }
    chains.into_iter().map(|(_, c)| c).collect()
}

/// The scene a session replays on: `scene` if given, else the session's recorded scene (an
/// emulator session), else `paper` (a board session with no scene named).
///
/// # Errors
/// A recorded scene that does not load.
pub fn scene_for(session: &Session, scene: Option<&Scene>) -> Result<Scene, ReplayError> {
    if let Some(s) = scene {
        return Ok(s.clone());
    }
    match recorded_scene(session)? {
        Some(s) => Ok(s),
        None => Scene::builtin("paper").map_err(|e| ReplayError::Scene {
            session: session.id,
            message: e.to_string(),
        }),
    }
}

/// Replays every session of `recording` (in parallel), each on [`scene_for`] it.
///
/// # Errors
/// The first session that fails, in session order.
pub fn replay_recording(
    recording: &Recording,
    scene: Option<&Scene>,
    options: &ReplayOptions,
) -> Result<Vec<SessionReplay>, ReplayError> {
    let chains = board_chains(&recording.sessions);
    let runs: Vec<Vec<SessionReplay>> = chains
        .par_iter()
        .map(|chain| {
            let first = chain.first().copied().ok_or(ReplayError::Scene {
                session: 0,
                message: "an empty chain".into(),
            })?;
            let scene = scene_for(first, scene)?;
            replay_chain(chain, &scene, options)
        })
        .collect::<Result<_, _>>()?;
    let mut all: Vec<SessionReplay> = runs.into_iter().flatten().collect();
    all.sort_by_key(|r| r.session);
    Ok(all)
}

/// Replays the sessions of `held_out` on `scene`, each after the `history` sessions that ran
/// on the same board before it ([`board_chains`]): a gait recorded on a board that a pulse
/// sweep had just warmed is predicted from that warm board, not from a cold one. Only the
/// held-out sessions' replays are returned (in session order); the history is replayed to
/// bring the emulator to the state the recorded board was in.
///
/// # Errors
/// The first chain that fails.
pub fn replay_after(
    history: &[&Session],
    held_out: &Recording,
    scene: &Scene,
    options: &ReplayOptions,
) -> Result<Vec<SessionReplay>, ReplayError> {
    let is_held_out = |s: &Session| held_out.sessions.iter().any(|h| std::ptr::eq(h, s));
    let all = history
        .iter()
        .copied()
        .filter(|s| !is_held_out(s))
        .chain(held_out.sessions.iter());
    let chains: Vec<Vec<&Session>> = board_chains(all)
        .into_iter()
        .filter(|c| c.iter().any(|s| is_held_out(s)))
        .collect();
    let runs: Vec<Vec<(bool, SessionReplay)>> = chains
        .par_iter()
        .map(|chain| {
            let replays = replay_chain(chain, scene, options)?;
            Ok(chain.iter().map(|s| is_held_out(s)).zip(replays).collect())
        })
        .collect::<Result<_, ReplayError>>()?;
    let mut out: Vec<SessionReplay> = runs
        .into_iter()
        .flatten()
        .filter_map(|(held, r)| held.then_some(r))
        .collect();
    out.sort_by_key(|r| r.session);
    Ok(out)
}
