//! Numerics: work-precision of the default integrator against fixed-step RK4 on the stiff
//! scene, and the default method's run time to reach a relative time-series error of 1e-6
//! against RK4's run time for the same error (interpolated on the log-log curve).
//!
//! The sim's own error-against-run-time report (`meshworm_sim::numerics::accuracy`) is not
//! written yet, so this module drives the physics [`World`] directly through its public API:
//! the short-wave gait's switching schedule on the stiff scene, sampled on a 1 kHz output grid,
//! each method swept over its step settings, every run timed (minimum of the repeats, set-up
//! excluded) and compared with a reference run of the default method at a very small step,
//! checked against an RK4 run at the same small step (two references agreeing).

use std::time::Instant;

use anyhow::{Context as _, Result, bail};
use meshworm_sim::numerics::Method;
use meshworm_sim::physics::World;
use meshworm_sim::scene::Scene;
use serde::{Deserialize, Serialize};

/// The error at which run times are compared.
pub const TARGET_ERROR: f64 = 1e-6;

/// Output grid step (s): 1 kHz.
const GRID_S: f64 = 1e-3;

/// One point of a work-precision curve.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorkPoint {
    /// Method name.
    pub method: String,
    /// Largest step (s).
    pub max_step_s: f64,
    /// Largest temperature change per thermal sub-step (K), if sub-stepping.
    pub max_temperature_step_k: Option<f64>,
    /// Relative time-series error (RMS over the grid, normalised per variable, worst variable).
    pub error: f64,
    /// Wall time of the run (s, minimum of the repeats).
    pub time_s: f64,
    /// Thermal sub-steps.
    pub steps: u64,
    /// Derivative evaluations.
    pub derivative_evaluations: u64,
    /// Mechanics solves.
    pub mechanics_solves: u64,
    /// Whether the run failed (non-finite state, domain, no convergence): error is then ∞.
    pub failed: bool,
}

/// The numerics summary.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Numerics {
    /// Scene.
    pub scene: String,
    /// Simulated span (s).
    pub span_s: f64,
    /// Relative difference of the two references (default method vs RK4 at the smallest step).
    pub reference_agreement: f64,
    /// Every run.
    pub points: Vec<WorkPoint>,
    /// Default method's interpolated run time to reach [`TARGET_ERROR`] (s).
    pub default_time_s: Option<f64>,
    /// RK4's interpolated run time to reach [`TARGET_ERROR`] (s).
    pub rk4_time_s: Option<f64>,
    /// `default_time_s / rk4_time_s` (goal ≤ 0.1).
    pub default_over_rk4_time: Option<f64>,
    /// Whether either time was extrapolated beyond the measured errors.
    pub extrapolated: bool,
}

/// The gate switching instants of the short-wave gait on `segments` segments (2.5 s period,
/// 200 ms pulses at full duty): `(time, channel, duty)` sorted by time, within `span`.
fn schedule(segments: usize, span_s: f64) -> Vec<(f64, usize, f64)> {
    let period = 2.5;
    let slot = period / segments.max(1) as f64;
    let mut edges = Vec::new();
    let mut cycle = 0.0;
    while cycle < span_s {
        for ch in 0..segments {
            let on = cycle + ch as f64 * slot;
            if on < span_s {
                edges.push((on, ch, 1.0));
                edges.push(((on + 0.2).min(span_s), ch, 0.0));
            }
        }
        cycle += period;
    }
    edges.sort_by(|a, b| a.0.total_cmp(&b.0));
    edges
}

/// The sampled trajectory: per grid instant, per segment `[T, ξ, l]`.
type Series = Vec<Vec<[f64; 3]>>;

/// Runs one configuration; returns the trajectory, the wall time (stepping only) and the world.
fn run_once(
    scene: &Scene,
    method: Method,
    max_step_s: f64,
    dt_k: Option<f64>,
    span_s: f64,
) -> Result<(Series, f64, World)> {
    let mut world = World::new(scene, 0).context("cannot build the stiff world")?;
    world.set_method(method);
    world.set_step(max_step_s, dt_k);
    let segments = world.channels();
    let edges = schedule(segments, span_s);
    let mut gates = vec![0.0; segments];
    let steps = (span_s / GRID_S).round() as usize;
    let mut series = Vec::with_capacity(steps);
    let mut next_edge = 0;
    let start = Instant::now();
    for k in 1..=steps {
        let t = k as f64 * GRID_S;
        // switching instants are on the grid (ms multiples): apply those at or before t − grid
        while let Some(&(te, ch, duty)) = edges.get(next_edge) {
            if te <= t - GRID_S + 1e-12 {
                if let Some(g) = gates.get_mut(ch) {
                    *g = duty;
                }
                next_edge += 1;
            } else {
                break;
            }
        }
        world.advance(t, &gates)?;
        let truth = world.truth();
        series.push(
            truth
                .segments
                .iter()
                .map(|s| [s.temperature_c, s.martensite_fraction, s.length_m])
                .collect(),
        );
    }
    Ok((series, start.elapsed().as_secs_f64(), world))
}

/// Relative time-series error of `run` against `reference`: per variable (T, ξ, l of each
/// segment) the RMS difference over the grid divided by the variable's scale (its range over
/// the reference run, at least 1 K / 1e-3 / 1 µm), the worst variable.
fn error(run: &Series, reference: &Series) -> f64 {
    let Some(first) = reference.first() else {
        return f64::INFINITY;
    };
    if run.len() != reference.len() {
        return f64::INFINITY;
    }
    let floors = [1.0, 1e-3, 1e-6];
    let mut worst: f64 = 0.0;
    for seg in 0..first.len() {
        for (var, floor) in floors.iter().enumerate() {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            let mut sum = 0.0;
            for (a, b) in run.iter().zip(reference) {
                let (Some(a), Some(b)) = (a.get(seg), b.get(seg)) else {
                    return f64::INFINITY;
                };
                lo = lo.min(b[var]);
                hi = hi.max(b[var]);
                let d = a[var] - b[var];
                sum += d * d;
            }
            let rms = (sum / reference.len() as f64).sqrt();
            let scale = (hi - lo).max(*floor);
            let e = rms / scale;
            worst = if e.is_finite() {
                worst.max(e)
            } else {
                f64::INFINITY
            };
        }
    }
    worst
}

/// Run time at `target` error on the log-log curve of `points` (interpolated between the two
/// runs that bracket it, else extrapolated from the two nearest); `(time, extrapolated)`.
fn time_at(points: &[&WorkPoint], target: f64) -> Option<(f64, bool)> {
    let mut pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| !p.failed && p.error.is_finite() && p.error > 0.0 && p.time_s > 0.0)
        .map(|p| (p.error.ln(), p.time_s.ln()))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    if pts.len() < 2 {
        return None;
    }
    let x = target.ln();
    let interp = |(x0, y0): (f64, f64), (x1, y1): (f64, f64)| {
        if (x1 - x0).abs() < 1e-12 {
            y0.min(y1)
        } else {
            y0 + (y1 - y0) * (x - x0) / (x1 - x0)
        }
    };
    for w in pts.windows(2) {
        if let [a, b] = w
            && a.0 <= x
            && x <= b.0
        {
            return Some((interp(*a, *b).exp(), false));
        }
    }
    let (a, b) = if x < pts[0].0 {
        (pts[0], pts[1])
    } else {
        (pts[pts.len() - 2], pts[pts.len() - 1])
    };
    Some((interp(a, b).exp(), true))
}

/// Runs the sweep (`quick`: a shorter span, fewer settings, one repeat).
///
/// # Errors
/// The stiff scene is missing or the reference runs fail.
pub fn measure(quick: bool) -> Result<Numerics> {
    let scene = Scene::builtin("stiff").context("no built-in `stiff` scene")?;
    let span_s = if quick { 0.5 } else { 2.5 };
    let repeats = if quick { 1 } else { 2 };
    let reference_step = if quick { 5e-6 } else { 2e-6 };
    let (reference, _, _) = run_once(
        &scene,
        Method::Exponential,
        reference_step,
        Some(1e-3),
        span_s,
    )
    .context("the reference run (default method, smallest step) failed")?;
    let (reference_rk4, _, _) = run_once(&scene, Method::Rk4, reference_step, None, span_s)
        .context("the reference run (RK4, smallest step) failed")?;
    let reference_agreement = error(&reference_rk4, &reference);

    let default_settings: Vec<(f64, Option<f64>)> = if quick {
        vec![(1e-3, Some(1.0)), (2e-4, Some(0.2)), (5e-5, Some(0.05))]
    } else {
        [1.0, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01]
            .iter()
            .map(|s| (1e-3 * s, Some(1.0 * s)))
            .collect()
    };
    let rk4_settings: Vec<f64> = if quick {
        vec![2e-5, 1e-5]
    } else {
        vec![1e-3, 1e-4, 5e-5, 3e-5, 2e-5, 1.5e-5, 1e-5, 5e-6]
    };
    let mut configs: Vec<(Method, f64, Option<f64>)> = default_settings
        .into_iter()
        .map(|(h, k)| (Method::Exponential, h, k))
        .collect();
    configs.extend(rk4_settings.into_iter().map(|h| (Method::Rk4, h, None)));

    let mut points = Vec::new();
    for (method, h, k) in configs {
        let mut best: Option<(f64, f64, meshworm_sim::numerics::Counters)> = None;
        let mut failed = false;
        for _ in 0..repeats {
            match run_once(&scene, method, h, k, span_s) {
                Ok((series, time, world)) => {
                    let e = error(&series, &reference);
                    if best.as_ref().is_none_or(|b| time < b.1) {
                        best = Some((e, time, world.counters()));
                    }
                }
                Err(_) => {
                    failed = true;
                    break;
                }
            }
        }
        let (e, time, counters) = best.unwrap_or((f64::INFINITY, 0.0, Default::default()));
        points.push(WorkPoint {
            method: method.name().to_string(),
            max_step_s: h,
            max_temperature_step_k: k,
            error: if failed { f64::INFINITY } else { e },
            time_s: time,
            steps: counters.steps,
            derivative_evaluations: counters.derivative_evaluations,
            mechanics_solves: counters.mechanics_solves,
            failed,
        });
    }
    let of =
        |m: Method| -> Vec<&WorkPoint> { points.iter().filter(|p| p.method == m.name()).collect() };
    let default = time_at(&of(Method::Exponential), TARGET_ERROR);
    let rk4 = time_at(&of(Method::Rk4), TARGET_ERROR);
    if points.iter().all(|p| p.failed) {
        bail!("every work-precision run failed");
    }
    let ratio = match (default, rk4) {
        (Some((d, _)), Some((r, _))) if r > 0.0 => Some(d / r),
        _ => None,
    };
    Ok(Numerics {
        scene: scene.name.clone(),
        span_s,
        reference_agreement,
        default_time_s: default.map(|d| d.0),
        rk4_time_s: rk4.map(|r| r.0),
        default_over_rk4_time: ratio,
        extrapolated: default.is_some_and(|d| d.1) || rk4.is_some_and(|r| r.1),
        points,
    })
}
