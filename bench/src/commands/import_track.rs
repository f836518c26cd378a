//! `import-track RECORDING TRACK.csv`: put a camera's marker track (CSV, format in
//! docs/recording.md) into a recording, aligned in time with the session's board clock.

use std::path::PathBuf;

use anyhow::{Context as _, Result};
use clap::Args;
use serde_json::json;

use super::Context;
use crate::experiments::shard::InfrastructureFailed;
use crate::experiments::track;
use crate::record::reader;

/// `import-track` options.
#[derive(Debug, Args, Clone)]
pub struct ImportTrackArgs {
    /// The recording (MCAP).
    #[arg(value_name = "RECORDING")]
    pub recording: PathBuf,
    /// The marker track (CSV: `t_s,m0_mm,m1_mm,…`).
    #[arg(value_name = "TRACK")]
    pub track: PathBuf,
    /// Session the track belongs to (default: the only one, or the last one).
    #[arg(long, value_name = "N")]
    pub session: Option<u32>,
    /// Seconds added to every track time (a camera that started late, a known sync offset).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub offset_s: f64,
    /// σ of one marker coordinate in mm (default: the track's `# sigma_mm`).
    #[arg(long, value_name = "MM")]
    pub sigma_mm: Option<f64>,
    /// Write the result here instead of replacing RECORDING.
    #[arg(long, value_name = "FILE")]
    pub to: Option<PathBuf>,
}

/// Runs `import-track`.
pub fn run(ctx: &Context, args: &ImportTrackArgs) -> Result<()> {
    if !args.offset_s.is_finite() {
        crate::bail_usage!("--offset-s must be a finite number of seconds");
    }
    if let Some(s) = args.sigma_mm
        && !(s.is_finite() && s > 0.0)
    {
        crate::bail_usage!("--sigma-mm must be > 0, got {s}");
    }
    let recording =
        reader::read(&args.recording).map_err(|e| InfrastructureFailed(e.to_string()))?;
    let track = track::read(&args.track)?;
    let session = match args.session {
        Some(n) => recording.sessions.iter().find(|s| s.id == n),
        None => recording.sessions.last(),
    }
    .with_context(|| format!("{} has no such session", args.recording.display()))?;
    let target = args.to.clone().unwrap_or_else(|| args.recording.clone());
    let tmp = target.with_extension("import.tmp");
    let origin = args.track.display().to_string();
    let n = track::import(
        &args.recording,
        session,
        &track,
        args.offset_s,
        args.sigma_mm.map(|s| s / 1000.0),
        &tmp,
        &origin,
    )
    .map_err(|e| InfrastructureFailed(format!("{e:#}")))?;
    std::fs::rename(&tmp, &target)
        .map_err(|e| InfrastructureFailed(format!("cannot write {}: {e}", target.display())))?;
    let clock = crate::experiments::replay::ClockMap::of(session);
    if ctx.out.is_json() {
        return ctx.out.json(&json!({
            "recording": target, "session": session.id, "frames": n,
            "clock": {"offset_s": clock.offset_s, "rate": clock.rate, "identity": clock.identity},
        }));
    }
    ctx.out.say(format!(
        "imported {n} camera frames of {} into session {} of {} (board time = {:.6} s + {:.9} × recording time)",
        args.track.display(),
        session.id,
        target.display(),
        clock.offset_s,
        clock.rate
    ));
    Ok(())
}
