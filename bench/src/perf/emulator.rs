//! Emulator speed: real-time factor (simulated seconds per wall second, one core) with the
//! firmware, the in-process link and the driver included, and its cost against the segment
//! count.

use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};
use meshworm_driver::{Meshworm, SimTransport};
use meshworm_sim::host::{GaitKind, gait_for};
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use meshworm_sim::{Sim, shared};
use serde::{Deserialize, Serialize};

/// Segment counts of the scaling table.
pub const SEGMENT_COUNTS: [usize; 6] = [5, 10, 20, 50, 100, 200];

/// One real-time-factor run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RtfRun {
    /// Scene name.
    pub scene: String,
    /// Segments (= MOSFET channels).
    pub segments: usize,
    /// Gait period (ms).
    pub period_ms: u16,
    /// Virtual time simulated (s).
    pub simulated_s: f64,
    /// Wall time it took (s).
    pub wall_s: f64,
    /// Simulated seconds per wall second.
    pub rtf: f64,
    /// Wall microseconds per simulated second and segment (the scaling figure).
    pub us_per_segment_second: f64,
    /// Thermal sub-steps per simulated second (summed over segments).
    pub steps_per_second: f64,
    /// Mechanics solves per simulated second.
    pub mechanics_solves_per_second: f64,
    /// Pulses the firmware started.
    pub pulses: u32,
}

/// The fastest of `repeats` runs of [`rtf_once`] (each on a fresh board): the least disturbed
/// by other processes on a shared machine.
///
/// # Errors
/// As [`rtf_once`].
pub fn rtf(scene: &Scene, seed: u64, duration: Duration, repeats: u32) -> Result<RtfRun> {
    let mut best = rtf_once(scene, seed, duration)?;
    for _ in 1..repeats {
        let run = rtf_once(scene, seed, duration)?;
        if run.wall_s < best.wall_s {
            best = run;
        }
    }
    Ok(best)
}

/// Runs the short-wave gait of [`gait_for`] on `scene` through the driver over the in-process
/// link for `duration` of virtual time (the session set-up is not timed) and measures it.
///
/// # Errors
/// The emulator could not be built, did not answer or refused the gait, or the physics failed.
pub fn rtf_once(scene: &Scene, seed: u64, duration: Duration) -> Result<RtfRun> {
    let sim =
        shared(Sim::new(scene, seed).with_context(|| format!("cannot build `{}`", scene.name))?);
    let board = Meshworm::builder()
        .transport(SimTransport::from_sim(sim.clone()))
        .open()
        .context("no session with the emulator")?;
    let gait = gait_for(scene, GaitKind::Short, None);
    board
        .start_gait(&gait)
        .with_context(|| format!("gait refused on `{}`", scene.name))?;
    let work0 = lock_sim(&sim).with_world(|w| w.counters());
    let t0 = board.now();
    let wall = Instant::now();
    board
        .sleep(duration)
        .with_context(|| format!("run on `{}` failed", scene.name))?;
    let wall = wall.elapsed().as_secs_f64();
    let simulated = board.now().saturating_sub(t0).as_secs_f64();
    let guard = lock_sim(&sim);
    let work = guard.with_world(|w| w.counters());
    let pulses = guard.firmware_counters().pulses;
    drop(guard);
    let _ = board.stop_gait();
    if simulated <= 0.0 {
        bail!("no virtual time passed on `{}`", scene.name);
    }
    let segments = scene.segments();
    Ok(RtfRun {
        scene: scene.name.clone(),
        segments,
        period_ms: gait.period_ms,
        simulated_s: simulated,
        wall_s: wall,
        rtf: simulated / wall.max(1e-9),
        us_per_segment_second: wall * 1e6 / simulated / segments.max(1) as f64,
        steps_per_second: work.steps.saturating_sub(work0.steps) as f64 / simulated,
        mechanics_solves_per_second: work.mechanics_solves.saturating_sub(work0.mechanics_solves)
            as f64
            / simulated,
        pulses,
    })
}

/// The worm scene resized to `segments` (channels, hall channels up to the board's 8, ground
/// load per unit length kept), named `worm-<segments>`.
///
/// # Errors
/// `base` has no ground section to scale, or the count is out of the board's range.
pub fn worm_with_segments(base: &Scene, segments: usize) -> Result<Scene> {
    if segments == 0 || segments > meshworm_sim::board::MAX_CHANNELS {
        bail!("segment count {segments} out of range");
    }
    let base_segments = base.segments().max(1) as f64;
    let mut scene = base.clone();
    scene.name = format!("worm-{segments}");
    scene.board.channels = segments;
    scene.board.adc_channels = segments.min(8);
    if let Some(ground) = scene.ground.as_mut() {
        ground.body_weight_n *= segments as f64 / base_segments;
    }
    Ok(scene)
}
