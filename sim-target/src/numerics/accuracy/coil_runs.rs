//! Coil runs: every coil of a scene integrated on its own under a [`Drive`].

use std::time::Instant;

use serde::Serialize;

use super::Drive;
use crate::numerics::Counters;
use crate::physics::coil::{CoilSettings, Knot};
use crate::physics::{PhysicsError, World};
use crate::scene::Scene;

/// Every coil's output points: its committed step ends (with the states after each switch and
/// event), the last one at the end of the drive.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Trajectory {
    /// Per coil, sorted by time.
    pub coils: Vec<Vec<Knot>>,
}

/// One coil run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoilRun {
    /// The settings it ran with.
    #[serde(skip)]
    pub settings: CoilSettings,
    /// Its output points.
    #[serde(skip)]
    pub trajectory: Trajectory,
    /// Work.
    pub counters: Counters,
    /// Wall time of the integration (s; set-up excluded).
    pub wall_s: f64,
}

/// Integrates every coil of `scene` under `drive` with `settings`, checking `cancel` between
/// switches (a Ctrl-C handler returns promptly).
///
/// # Errors
/// The scene has no thermal model ([`PhysicsError::Scene`]), the run failed (non-finite
/// state, failed step control), or it was cancelled ([`PhysicsError::Scene`] naming it).
pub fn run_coils(
    scene: &Scene,
    drive: &Drive,
    settings: &CoilSettings,
    cancel: &dyn Fn() -> bool,
) -> Result<CoilRun, PhysicsError> {
    let world = World::new(scene, 0)?;
    let Some(wire) = world.wire() else {
        return Err(PhysicsError::Scene {
            scene: scene.name.clone(),
            message: "no thermal model to integrate".into(),
        });
    };
    let mut counters = Counters::default();
    let mut trajectory = Trajectory::default();
    let mut coils: Vec<_> = (0..drive.coils)
        .map(|i| world.coil(i).unwrap_or_else(|| wire.initial_state(25.0)))
        .collect();
    let start = Instant::now();
    for (i, coil) in coils.iter_mut().enumerate() {
        let mut knots = Vec::with_capacity(1024);
        wire.start(coil, 0.0, drive.initial.get(i).copied().unwrap_or(0.0));
        knots.push(wire.committed_knot(coil));
        let fail = |e| PhysicsError::from_coil_error(e, i);
        for s in drive.switches.iter().filter(|s| s.coil == i) {
            if cancel() {
                return Err(cancelled(scene));
            }
            wire.cover(coil, s.t, false, settings, &mut counters, &mut knots)
                .map_err(fail)?;
            wire.switch(coil, s.t, s.duty, settings, &mut counters, &mut knots)
                .map_err(fail)?;
        }
        wire.cover(
            coil,
            drive.duration_s,
            false,
            settings,
            &mut counters,
            &mut knots,
        )
        .map_err(fail)?;
        wire.land(coil, drive.duration_s, settings, &mut counters, &mut knots)
            .map_err(fail)?;
        trajectory.coils.push(knots);
    }
    let wall_s = start.elapsed().as_secs_f64();
    Ok(CoilRun {
        settings: *settings,
        trajectory,
        counters,
        wall_s,
    })
}

fn cancelled(scene: &Scene) -> PhysicsError {
    PhysicsError::Scene {
        scene: scene.name.clone(),
        message: "interrupted".into(),
    }
}
