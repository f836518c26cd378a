//! World runs: the whole robot — coils, mechanics, ground — in a scene's own configuration,
//! driven as the board drives it, sampled at the switching instants.

use std::time::Instant;

use serde::Serialize;

use super::Drive;
use crate::numerics::Counters;
use crate::physics::{PhysicsError, World};

/// The robot at one instant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldSample {
    /// Time (s).
    pub t: f64,
    /// Per segment: wire temperature (°C).
    pub temperature_c: Vec<f64>,
    /// Per segment: martensite fraction.
    pub fraction: Vec<f64>,
    /// Per segment: length (m).
    pub length_m: Vec<f64>,
    /// Head position (m).
    pub position_m: f64,
}

/// One world run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldRun {
    /// At every switching instant of the drive and at its end.
    #[serde(skip)]
    pub samples: Vec<WorldSample>,
    /// Work.
    pub counters: Counters,
    /// Wall time (s; set-up and sampling excluded).
    pub wall_s: f64,
}

fn sample(world: &World) -> WorldSample {
    let truth = world.truth();
    WorldSample {
        t: truth.time_s,
        temperature_c: truth.segments.iter().map(|s| s.temperature_c).collect(),
        fraction: truth
            .segments
            .iter()
            .map(|s| s.martensite_fraction)
            .collect(),
        length_m: truth.segments.iter().map(|s| s.length_m).collect(),
        position_m: truth.body_position_m,
    }
}

/// Runs `world` (built from a scene, maybe with overridden settings) under `drive`, calling
/// `advance` at every switching instant and, in between, every `call_every_s` (the board's
/// idle calls; `None`: switches only). Samples at every switch and at the end (landed).
///
/// # Errors
/// The world failed, or `cancel` returned true.
pub fn run_world(
    mut world: World,
    drive: &Drive,
    call_every_s: Option<f64>,
    cancel: &dyn Fn() -> bool,
) -> Result<WorldRun, PhysicsError> {
    let mut samples = Vec::new();
    let mut gates = drive.initial.clone();
    let instants = drive.instants();
    let mut wall = 0.0;
    let mut t = world.time();
    for &ts in instants.iter().chain(std::iter::once(&drive.duration_s)) {
        if cancel() {
            return Err(PhysicsError::Scene {
                scene: "accuracy".into(),
                message: "interrupted".into(),
            });
        }
        let start = Instant::now();
        if let Some(dt) = call_every_s {
            let mut k = 1u64;
            loop {
                let tc = t + k as f64 * dt;
                if tc >= ts - 1e-12 {
                    break;
                }
                world.advance(tc, &gates)?;
                k += 1;
            }
        }
        world.advance(ts, &gates)?;
        if ts >= drive.duration_s {
            world.settle();
        }
        wall += start.elapsed().as_secs_f64();
        samples.push(sample(&world));
        gates = drive.duties_at(ts);
        t = ts;
    }
    Ok(WorldRun {
        samples,
        counters: world.counters(),
        wall_s: wall,
    })
}

/// Errors of a world run against a reference world run at the same instants: per kind
/// (temperature, fraction, length, position), the largest difference over instants and
/// segments divided by the reference's largest excursion from its first sample (floors
/// 1 mK, 1e-9, 1 µm, 1 µm), and the same at the final instant.
pub fn compare_worlds(run: &WorldRun, reference: &WorldRun) -> ([f64; 4], [f64; 4]) {
    let mut scale: [f64; 4] = [1e-3, 1e-9, 1e-6, 1e-6];
    if let Some(first) = reference.samples.first() {
        for s in &reference.samples {
            for i in 0..s.temperature_c.len() {
                scale[0] = scale[0].max((s.temperature_c[i] - first.temperature_c[i]).abs());
                scale[1] = scale[1].max((s.fraction[i] - first.fraction[i]).abs());
                scale[2] = scale[2].max((s.length_m[i] - first.length_m[i]).abs());
            }
            scale[3] = scale[3].max((s.position_m - first.position_m).abs());
        }
    }
    let mut max = [0.0_f64; 4];
    let mut fin = [0.0_f64; 4];
    let n = run.samples.len().min(reference.samples.len());
    if run.samples.len() != reference.samples.len() {
        return ([f64::INFINITY; 4], [f64::INFINITY; 4]);
    }
    for (j, (a, b)) in run.samples.iter().zip(&reference.samples).enumerate() {
        let mut e = [0.0_f64; 4];
        for i in 0..a.temperature_c.len().min(b.temperature_c.len()) {
            e[0] = e[0].max((a.temperature_c[i] - b.temperature_c[i]).abs() / scale[0]);
            e[1] = e[1].max((a.fraction[i] - b.fraction[i]).abs() / scale[1]);
            e[2] = e[2].max((a.length_m[i] - b.length_m[i]).abs() / scale[2]);
        }
        e[3] = (a.position_m - b.position_m).abs() / scale[3];
        for i in 0..4 {
            let v = if e[i].is_nan() { f64::INFINITY } else { e[i] };
            max[i] = max[i].max(v);
            if j + 1 == n {
                fin[i] = v;
            }
        }
    }
    (max, fin)
}
