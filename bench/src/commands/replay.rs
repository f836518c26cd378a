//! `replay FILE [--sim SCENE]`: re-issue a recording's requests to the emulator at the
//! recorded device times and compare (hall readings, telemetry, replies, safety trips);
//! `--summary` prints the file's channels and message counts instead. `--after FILE…` replays
//! those recordings' sessions first, as the history of the same board (a gait recorded after
//! a pulse sweep on one board starts from the board the sweep left), and reports `FILE`'s only.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, Result};
use clap::Args;

use super::Context;
use crate::experiments::replay::ReplayOptions;
use crate::experiments::shard::{InfrastructureFailed, ModelRunFailed};
use crate::output::replay as render;
use crate::record::reader;
use crate::target::load_scene;

/// `replay` options.
#[derive(Debug, Args, Clone)]
pub struct ReplayArgs {
    /// The recording (MCAP, from `--record`).
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Print the file's sessions, channels and message counts, and replay nothing.
    #[arg(long)]
    pub summary: bool,
    /// Replay only this session.
    #[arg(long, value_name = "N")]
    pub session: Option<u32>,
    /// Board time kept running after the last recorded frame (ms).
    #[arg(long, value_name = "MS", default_value_t = 500)]
    pub tail_ms: u64,
    /// Also stop the emulator every this many ms of board time (as a served emulator is).
    #[arg(long, value_name = "MS")]
    pub stop_every_ms: Option<f64>,
    /// Recordings made before FILE on the same board: their sessions are replayed first (the
    /// board's history), and only FILE's are compared.
    #[arg(long, value_name = "EARLIER", num_args = 1..)]
    pub after: Vec<PathBuf>,
}

/// Runs `replay`.
pub fn run(ctx: &Context, args: &ReplayArgs) -> Result<()> {
    let mut recording =
        reader::read(&args.file).map_err(|e| InfrastructureFailed(e.to_string()))?;
    if args.summary {
        return render::summary(&ctx.out, &recording);
    }
    if let Some(n) = args.session {
        recording.sessions.retain(|s| s.id == n);
        if recording.sessions.is_empty() {
            crate::bail_usage!("--session {n}: {} has no such session", args.file.display());
        }
    }
    // `--sim SCENE`: replay on that scene; otherwise each session's recorded scene.
    let scene = match ctx.global.sim.as_deref() {
        Some(name) if !name.is_empty() => Some(load_scene(Some(name), "paper")?.scene),
        _ => None,
    };
    if let Some(m) = args.stop_every_ms
        && !(m.is_finite() && m > 0.0)
    {
        crate::bail_usage!("--stop-every-ms must be > 0, got {m}");
    }
    let options = ReplayOptions {
        seed: None,
        tail: Duration::from_millis(args.tail_ms),
        expectations_only: false,
        stop_every: args
            .stop_every_ms
            .filter(|m| m.is_finite() && *m > 0.0)
            .map(|m| Duration::from_secs_f64(m / 1000.0)),
        shift: None,
    };
    ctx.out.note(format!(
        "replaying {} session(s) of {}",
        recording.sessions.len(),
        args.file.display()
    ));
    let replays = if args.after.is_empty() {
        crate::experiments::replay_recording(&recording, scene.as_ref(), &options)
    } else {
        let earlier: Vec<reader::Recording> = args
            .after
            .iter()
            .map(|f| reader::read(f).map_err(|e| InfrastructureFailed(e.to_string())))
            .collect::<Result<_, _>>()?;
        let history: Vec<&reader::Session> =
            earlier.iter().flat_map(|r| r.sessions.iter()).collect();
        let first = recording.sessions.first();
        match first.map(|s| crate::experiments::scene_for(s, scene.as_ref())) {
            Some(Ok(on)) => crate::experiments::replay_after(&history, &recording, &on, &options),
            Some(Err(e)) => Err(e),
            None => Ok(Vec::new()),
        }
    }
    .map_err(|e| ModelRunFailed(e.to_string()))
    .with_context(|| format!("replaying {}", args.file.display()))?;
    let scene_for_law = match &scene {
        Some(s) => Some(s.clone()),
        None => recording
            .sessions
            .first()
            .and_then(|s| crate::experiments::scene_for(s, None).ok()),
    };
    render::report(&ctx.out, &recording, &replays, scene_for_law.as_ref())
}
