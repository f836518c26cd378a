//! Error against run time (work-precision) for the physics integrators.
//!
//! [`run_sweep`] runs one method over a list of fixed step sizes on a scene, driven by a
//! deterministic schedule (the test-only short-wave gait: 200 ms full-duty pulses, one slot per
//! segment, 2.5 s period; switching instants on whole milliseconds), and returns one
//! [`AccuracyRow`] per step:
//!
//! * final-time error and time-series L2 and L∞ errors on a fixed 1 kHz output grid, per
//!   variable kind (wire temperature / 100 K, martensite fraction / 1, segment length / 10 mm,
//!   body position / 10 mm), each normalised by that scale; the row's headline errors are the
//!   largest over kinds;
//! * against a reference: the exact piecewise-exponential solution where the scene is
//!   thermal-only (no phase model), otherwise an independent high-accuracy run (the
//!   exponential method at 10 µs with 0.01 K sub-steps), itself checked against RK4 at 10 µs
//!   (their disagreement is reported in every row as `reference_disagreement`);
//! * wall time (minimum over repeats, world construction excluded; one thread), thermal steps,
//!   derivative evaluations, Jacobian evaluations and mechanics factorisations.
//!
//! Steps longer than the 1 ms grid are sampled by linear interpolation between step ends, so a
//! coarse step's error includes what its users would see between steps.
//!
//! ```
//! use meshworm_sim::numerics::{Method, accuracy::run_sweep};
//! use meshworm_sim::scene::Scene;
//! let scene = Scene::builtin("thermal-only").unwrap();
//! let rows = run_sweep(&scene, Method::Exponential, &[1e-3, 1e-2], 0.5).unwrap();
//! assert!(rows[0].linf_error < 1e-9);
//! ```

use std::time::Instant;

use serde::Serialize;

use super::Method;
use crate::physics::{PhysicsError, World, schedule::GaitSchedule};
use crate::scene::Scene;

/// Why a sweep could not be run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AccuracyError {
    /// The scene has no thermal model to measure.
    #[error("scene `{0}` has no physics to measure")]
    NoPhysics(String),
    /// A step size or duration is not positive and finite.
    #[error("step sizes and duration must be positive and finite (got {0})")]
    BadArgument(f64),
    /// The reference run failed.
    #[error("reference run failed: {0}")]
    Reference(PhysicsError),
}

/// Errors of one variable kind.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariableError {
    /// `temperature`, `fraction`, `length` or `position`.
    pub variable: &'static str,
    /// Normalising scale.
    pub scale: f64,
    /// |error| at the final time / scale (max over segments).
    pub final_error: f64,
    /// RMS over the grid and segments / scale.
    pub l2_error: f64,
    /// Max over the grid and segments / scale.
    pub linf_error: f64,
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccuracyRow {
    /// Scene name.
    pub scene: String,
    /// Method name.
    pub method: &'static str,
    /// Fixed step (s).
    pub step_s: f64,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Segments.
    pub segments: usize,
    /// False if the run blew up (non-finite state) or failed; errors are then infinite.
    pub stable: bool,
    /// The failure, if any.
    pub failure: Option<String>,
    /// Largest final-time error over variable kinds.
    pub final_error: f64,
    /// Largest L2 error over variable kinds.
    pub l2_error: f64,
    /// Largest L∞ error over variable kinds.
    pub linf_error: f64,
    /// Per variable kind.
    pub variables: Vec<VariableError>,
    /// `exact` or `exp@10us` (the reference used).
    pub reference: &'static str,
    /// Largest normalised L∞ disagreement between the two references (0 for `exact`).
    pub reference_disagreement: f64,
    /// Wall time of the run (s), minimum over repeats.
    pub wall_time_s: f64,
    /// Thermal steps (summed over segments).
    pub steps: u64,
    /// Derivative evaluations.
    pub derivative_evaluations: u64,
    /// Jacobian evaluations.
    pub jacobian_evaluations: u64,
    /// Factorisations of the mechanics' bordered system.
    pub factorisations: u64,
}

/// A full sweep description (for callers that want to set repeats or the drive).
#[derive(Debug, Clone)]
pub struct SweepSpec {
    /// Method under test.
    pub method: Method,
    /// Fixed steps (s).
    pub steps_s: Vec<f64>,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Timing repeats (minimum taken).
    pub repeats: usize,
    /// Drive schedule.
    pub schedule: GaitSchedule,
}

impl SweepSpec {
    /// The default drive (short wave, 2.5 s period, 200 ms pulses) and 3 repeats.
    pub fn new(scene: &Scene, method: Method, steps_s: &[f64], duration_s: f64) -> SweepSpec {
        SweepSpec {
            method,
            steps_s: steps_s.to_vec(),
            duration_s,
            repeats: 3,
            schedule: GaitSchedule::short_wave(scene.segments(), 2.5, 0.2),
        }
    }
}

/// Sampled trajectory: per grid point, per variable kind, per segment.
struct Trace {
    /// [kind][grid][segment]
    data: [Vec<f64>; 4],
    n_seg: usize,
    kinds: [bool; 4],
}

const KINDS: [(&str, f64); 4] = [
    ("temperature", 100.0),
    ("fraction", 1.0),
    ("length", 0.01),
    ("position", 0.01),
];

fn snapshot(world: &World, out: &mut [Vec<f64>; 4]) {
    let t = world.truth();
    for k in out.iter_mut() {
        k.clear();
    }
    for s in &t.segments {
        out[0].push(s.temperature_c);
        out[1].push(s.martensite_fraction);
        out[2].push(s.length_m);
    }
    out[3].push(t.body_position_m);
}

/// Runs `world` with fixed step `h` under `sched` for `duration`, sampled on a 1 kHz grid.
fn run_traced(
    mut world: World,
    sched: &GaitSchedule,
    h: f64,
    max_dt_k: Option<f64>,
    duration: f64,
    record: bool,
) -> Result<(Trace, World), PhysicsError> {
    let n_seg = world.channels();
    let grid_n = (duration * 1000.0).round() as usize + 1;
    let mut data: [Vec<f64>; 4] = Default::default();
    if record {
        for (k, d) in data.iter_mut().enumerate() {
            let per = if k == 3 { 1 } else { n_seg };
            *d = Vec::with_capacity(grid_n * per);
        }
    }
    let mut prev: [Vec<f64>; 4] = Default::default();
    let mut cur: [Vec<f64>; 4] = Default::default();
    snapshot(&world, &mut prev);
    let mut prev_t = 0.0;
    let mut next_grid = 0usize;
    let push_interp =
        |data: &mut [Vec<f64>; 4], prev: &[Vec<f64>; 4], cur: &[Vec<f64>; 4], w: f64| {
            for k in 0..4 {
                for (a, b) in prev[k].iter().zip(&cur[k]) {
                    data[k].push(a + w * (b - a));
                }
            }
        };
    if record {
        push_interp(&mut data, &prev, &prev, 0.0);
    }
    next_grid += 1;
    let mut gates = vec![0.0; n_seg];
    world.set_step(h, max_dt_k);
    world.set_fraction_step(None);
    while world.time() < duration - 1e-12 {
        let t = world.time();
        sched.gates_at(t, &mut gates);
        let next_switch = sched.next_switch(t).min(duration);
        let stop = (t + h).min(next_switch);
        world.advance(stop, &gates)?;
        if record {
            snapshot(&world, &mut cur);
            let t1 = world.time();
            while next_grid < grid_n && (next_grid as f64) * 1e-3 <= t1 + 1e-12 {
                let tg = next_grid as f64 * 1e-3;
                let w = if t1 > prev_t {
                    ((tg - prev_t) / (t1 - prev_t)).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                push_interp(&mut data, &prev, &cur, w);
                next_grid += 1;
            }
            std::mem::swap(&mut prev, &mut cur);
            prev_t = t1;
        }
    }
    let kinds = [
        true,
        world.wire().is_some_and(|w| w.has_phase()),
        world.mechanics().is_some(),
        world.ground().is_some(),
    ];
    Ok((Trace { data, n_seg, kinds }, world))
}

/// The exact thermal-only trajectory on the grid.
fn exact_trace(world: &World, sched: &GaitSchedule, duration: f64) -> Option<Trace> {
    let wire = world.wire()?;
    if wire.has_phase() {
        return None;
    }
    let n_seg = world.channels();
    let grid_n = (duration * 1000.0).round() as usize + 1;
    let mut temps: Vec<f64> = (0..n_seg)
        .map(|i| world.coil(i).map(|c| c.temperature_c).unwrap_or(0.0))
        .collect();
    let mut data: [Vec<f64>; 4] = Default::default();
    let mut gates = vec![0.0; n_seg];
    let mut t = 0.0;
    for g in 0..grid_n {
        let tg = g as f64 * 1e-3;
        // Advance exactly from t to tg across switches.
        while t < tg - 1e-15 {
            sched.gates_at(t, &mut gates);
            let stop = sched.next_switch(t).min(tg);
            for (i, temp) in temps.iter_mut().enumerate() {
                *temp = wire.exact_thermal_only(*temp, gates[i], stop - t);
            }
            t = stop;
        }
        data[0].extend_from_slice(&temps);
        data[1].extend(std::iter::repeat_n(1.0, n_seg));
        data[2].extend(std::iter::repeat_n(0.0, n_seg));
        data[3].push(0.0);
    }
    Some(Trace {
        data,
        n_seg,
        kinds: [true, false, false, false],
    })
}

fn compare(a: &Trace, b: &Trace) -> Vec<VariableError> {
    let mut out = Vec::new();
    for (k, &(name, scale)) in KINDS.iter().enumerate() {
        if !(a.kinds[k] && b.kinds[k]) {
            continue;
        }
        let per = if k == 3 { 1 } else { a.n_seg.max(1) };
        let (x, y) = (&a.data[k], &b.data[k]);
        let n = x.len().min(y.len());
        if n == 0 {
            continue;
        }
        let mut sum2 = 0.0;
        let mut linf = 0.0_f64;
        for i in 0..n {
            let e = ((x[i] - y[i]) / scale).abs();
            let e = if e.is_finite() { e } else { f64::INFINITY };
            sum2 += e * e;
            linf = linf.max(e);
        }
        let mut fin = 0.0_f64;
        for i in n.saturating_sub(per)..n {
            fin = fin.max(((x[i] - y[i]) / scale).abs());
        }
        out.push(VariableError {
            variable: name,
            scale,
            final_error: fin,
            l2_error: (sum2 / n as f64).sqrt(),
            linf_error: linf,
        });
    }
    out
}

/// Runs `method` at each fixed step in `steps` for `duration_s` on `scene` (see the module
/// docs for the drive, the reference and the error measures).
///
/// # Errors
/// [`AccuracyError`] if the scene has no physics, an argument is bad, or the reference fails.
/// A failing run under test is a row with `stable = false`, not an error.
pub fn run_sweep(
    scene: &Scene,
    method: Method,
    steps: &[f64],
    duration_s: f64,
) -> Result<Vec<AccuracyRow>, AccuracyError> {
    run_sweep_spec(scene, &SweepSpec::new(scene, method, steps, duration_s))
}

/// [`run_sweep`] with a full [`SweepSpec`].
///
/// # Errors
/// As [`run_sweep`].
pub fn run_sweep_spec(scene: &Scene, spec: &SweepSpec) -> Result<Vec<AccuracyRow>, AccuracyError> {
    let duration = spec.duration_s;
    if !(duration.is_finite() && duration > 0.0) {
        return Err(AccuracyError::BadArgument(duration));
    }
    if let Some(&bad) = spec.steps_s.iter().find(|h| !(h.is_finite() && **h > 0.0)) {
        return Err(AccuracyError::BadArgument(bad));
    }
    let fresh = || World::new(scene, 1).map_err(AccuracyError::Reference);
    let probe = fresh()?;
    if probe.wire().is_none() {
        return Err(AccuracyError::NoPhysics(scene.name.clone()));
    }
    let sched = &spec.schedule;
    let (reference, reference_name, disagreement) = match exact_trace(&probe, sched, duration) {
        Some(exact) => (exact, "exact", 0.0),
        None => {
            let mut w = fresh()?;
            w.set_method(Method::Exponential);
            let (r1, _) = run_traced(w, sched, 1e-5, Some(0.01), duration, true)
                .map_err(AccuracyError::Reference)?;
            let mut w2 = fresh()?;
            w2.set_method(Method::Rk4);
            let (r2, _) = run_traced(w2, sched, 1e-5, None, duration, true)
                .map_err(AccuracyError::Reference)?;
            let dis = compare(&r1, &r2)
                .iter()
                .map(|v| v.linf_error)
                .fold(0.0, f64::max);
            (r1, "exp@10us", dis)
        }
    };
    let mut rows = Vec::with_capacity(spec.steps_s.len());
    for &h in &spec.steps_s {
        let mut best = f64::INFINITY;
        let mut result = None;
        for rep in 0..spec.repeats.max(1) {
            let mut w = fresh()?;
            w.set_method(spec.method);
            let start = Instant::now();
            let run = run_traced(w, sched, h, None, duration, rep == 0);
            let wall = start.elapsed().as_secs_f64();
            match run {
                Ok((trace, world)) => {
                    best = best.min(wall);
                    if rep == 0 {
                        result = Some(Ok((trace, world.counters())));
                    }
                }
                Err(e) => {
                    result = Some(Err(e));
                    break;
                }
            }
        }
        let row = match result {
            Some(Ok((trace, counters))) => {
                let vars = compare(&trace, &reference);
                let stable = vars.iter().all(|v| v.linf_error.is_finite());
                AccuracyRow {
                    scene: scene.name.clone(),
                    method: spec.method.name(),
                    step_s: h,
                    duration_s: duration,
                    segments: scene.segments(),
                    stable,
                    failure: None,
                    final_error: vars.iter().map(|v| v.final_error).fold(0.0, f64::max),
                    l2_error: vars.iter().map(|v| v.l2_error).fold(0.0, f64::max),
                    linf_error: vars.iter().map(|v| v.linf_error).fold(0.0, f64::max),
                    variables: vars,
                    reference: reference_name,
                    reference_disagreement: disagreement,
                    wall_time_s: best,
                    steps: counters.steps,
                    derivative_evaluations: counters.derivative_evaluations,
                    jacobian_evaluations: counters.jacobian_evaluations,
                    factorisations: counters.factorisations,
                }
            }
            Some(Err(e)) => failed_row(scene, spec, h, duration, reference_name, disagreement, e),
            None => failed_row(
                scene,
                spec,
                h,
                duration,
                reference_name,
                disagreement,
                PhysicsError::NonFinite {
                    time_s: 0.0,
                    segment: 0,
                },
            ),
        };
        rows.push(row);
    }
    Ok(rows)
}

fn failed_row(
    scene: &Scene,
    spec: &SweepSpec,
    h: f64,
    duration: f64,
    reference: &'static str,
    dis: f64,
    e: PhysicsError,
) -> AccuracyRow {
    AccuracyRow {
        scene: scene.name.clone(),
        method: spec.method.name(),
        step_s: h,
        duration_s: duration,
        segments: scene.segments(),
        stable: false,
        failure: Some(e.to_string()),
        final_error: f64::INFINITY,
        l2_error: f64::INFINITY,
        linf_error: f64::INFINITY,
        variables: Vec::new(),
        reference,
        reference_disagreement: dis,
        wall_time_s: f64::NAN,
        steps: 0,
        derivative_evaluations: 0,
        jacobian_evaluations: 0,
        factorisations: 0,
    }
}
