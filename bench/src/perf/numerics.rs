//! Numerics: work-precision of the default integrator against fixed-step RK4 on the stiff
//! scene, from the sim's error-against-run-time machinery
//! ([`meshworm_sim::numerics::accuracy`]), and the default method's run time to reach a
//! relative time-series error of 1e-6 against RK4's run time for the same error (interpolated
//! on the log-log curve).
//!
//! The drive, the reference (the exponential method at 10 µs, checked against RK4 at 10 µs)
//! and the error measures are the sim's: the time-series error used here is its L2 error (RMS
//! over a 1 kHz grid of temperature / 100 K, martensite fraction, segment length / 10 mm and
//! body position / 10 mm; the largest over the kinds); wall time is the minimum over repeats,
//! world construction excluded.

use anyhow::{Context as _, Result, bail};
use meshworm_sim::numerics::Method;
use meshworm_sim::numerics::accuracy::{AccuracyRow, SweepSpec, run_sweep_spec};
use meshworm_sim::scene::Scene;
use serde::{Deserialize, Serialize};

/// The error at which run times are compared.
pub const TARGET_ERROR: f64 = 1e-6;

/// One point of a work-precision curve.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorkPoint {
    /// Method name.
    pub method: String,
    /// Fixed step (s).
    pub step_s: f64,
    /// Relative time-series (L2) error, the largest over variable kinds.
    pub error: f64,
    /// Largest L∞ error over variable kinds.
    pub linf_error: f64,
    /// Wall time of the run (s, minimum of the repeats).
    pub time_s: f64,
    /// Thermal steps (summed over segments).
    pub steps: u64,
    /// Derivative evaluations.
    pub derivative_evaluations: u64,
    /// Factorisations of the mechanics' bordered system.
    pub factorisations: u64,
    /// Whether the run failed (non-finite state, domain, no convergence): error is then ∞.
    pub failed: bool,
}

impl WorkPoint {
    fn from_row(row: &AccuracyRow) -> WorkPoint {
        WorkPoint {
            method: row.method.to_string(),
            step_s: row.step_s,
            error: row.l2_error,
            linf_error: row.linf_error,
            time_s: row.wall_time_s,
            steps: row.steps,
            derivative_evaluations: row.derivative_evaluations,
            factorisations: row.factorisations,
            failed: !row.stable,
        }
    }
}

/// The numerics summary.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Numerics {
    /// Scene.
    pub scene: String,
    /// Simulated span (s).
    pub span_s: f64,
    /// The reference the sim used (`exp@10us` or `exact`).
    pub reference: String,
    /// Largest normalised L∞ disagreement of the sim's two references.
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
    /// Smallest L2 error the default method reached in the sim's sweep.
    pub default_min_error: Option<f64>,
    /// The default method with its thermal sub-steps, through `physics::World` directly.
    pub substepped: Option<SubsteppedSweep>,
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
    // extrapolate at most one decade beyond the measured errors, and only along a curve on
    // which a smaller error costs more time; otherwise the target is not reached
    let (a, b) = if x < pts[0].0 {
        (pts[0], pts[1])
    } else {
        (pts[pts.len() - 2], pts[pts.len() - 1])
    };
    let near = (x - a.0).abs().min((x - b.0).abs()) <= std::f64::consts::LN_10;
    let sloped = (b.0 - a.0).abs() > 1e-9 && (b.1 - a.1) / (b.0 - a.0) < 0.0;
    (near && sloped).then(|| (interp(a, b).exp(), true))
}

/// Runs the two sweeps (`quick`: a shorter span, fewer steps, one repeat).
///
/// # Errors
/// The stiff scene is missing or the sim's reference runs fail.
pub fn measure(quick: bool) -> Result<Numerics> {
    let scene = Scene::builtin("stiff").context("no built-in `stiff` scene")?;
    let span_s = if quick { 0.5 } else { 2.5 };
    let repeats = if quick { 1 } else { 2 };
    let default_steps: &[f64] = if quick {
        &[1e-3, 2e-4, 5e-5]
    } else {
        &[1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5]
    };
    let rk4_steps: &[f64] = if quick {
        &[2e-5, 1e-5]
    } else {
        &[1e-4, 5e-5, 3e-5, 2e-5, 1.5e-5, 1e-5]
    };
    let mut rows = Vec::new();
    for (method, steps) in [
        (Method::Exponential, default_steps),
        (Method::Rk4, rk4_steps),
    ] {
        let mut spec = SweepSpec::new(&scene, method, steps, span_s);
        spec.repeats = repeats;
        let sweep = run_sweep_spec(&scene, &spec)
            .map_err(|e| anyhow::anyhow!("{} sweep on `stiff`: {e}", method.name()))?;
        rows.extend(sweep);
    }
    let Some(first) = rows.first() else {
        bail!("the sweeps returned no rows");
    };
    let reference = first.reference.to_string();
    let reference_agreement = first.reference_disagreement;
    let points: Vec<WorkPoint> = rows.iter().map(WorkPoint::from_row).collect();
    let of =
        |m: Method| -> Vec<&WorkPoint> { points.iter().filter(|p| p.method == m.name()).collect() };
    let default = time_at(&of(Method::Exponential), TARGET_ERROR);
    let rk4 = time_at(&of(Method::Rk4), TARGET_ERROR);
    let ratio = match (default, rk4) {
        (Some((d, _)), Some((r, _))) if r > 0.0 => Some(d / r),
        _ => None,
    };
    Ok(Numerics {
        scene: scene.name.clone(),
        span_s,
        reference,
        reference_agreement,
        default_time_s: default.map(|d| d.0),
        rk4_time_s: rk4.map(|r| r.0),
        default_over_rk4_time: ratio,
        extrapolated: default.is_some_and(|d| d.1) || rk4.is_some_and(|r| r.1),
        default_min_error: of(Method::Exponential)
            .iter()
            .filter(|p| !p.failed)
            .map(|p| p.error)
            .reduce(f64::min),
        substepped: None,
        points,
    })
}

/// The default method *as the scenes configure it* (step `h` with the thermal sub-step
/// ΔT ≤ 1 K·h/1 ms, the scene default at 1 ms) against RK4, driven through `physics::World`
/// directly, because the sim's sweep runs every method without temperature sub-steps.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SubsteppedSweep {
    /// Every run (the method name of the default carries `+ΔT`).
    pub points: Vec<WorkPoint>,
    /// Reference: the default method at this step with ΔT ≤ 1 mK (s).
    pub reference_step_s: f64,
    /// L2 difference of RK4 at the reference step from the reference.
    pub reference_agreement: f64,
    /// Default (sub-stepped) run time to [`TARGET_ERROR`] (s).
    pub default_time_s: Option<f64>,
    /// RK4 run time to [`TARGET_ERROR`] (s).
    pub rk4_time_s: Option<f64>,
    /// Their ratio.
    pub default_over_rk4_time: Option<f64>,
    /// Whether either time was extrapolated.
    pub extrapolated: bool,
}

/// Output grid step (s): 1 kHz.
const GRID_S: f64 = 1e-3;

/// The sampled trajectory: per grid instant, per segment `[T, ξ, l]`.
type Series = Vec<Vec<[f64; 3]>>;

/// The short-wave gait's switching instants (2.5 s period, 200 ms full-duty pulses):
/// `(time, channel, duty)` sorted by time, within `span_s`.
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

/// One run sampled on the grid; returns the trajectory, the stepping wall time and the work.
fn run_once(
    scene: &Scene,
    method: Method,
    step_s: f64,
    dt_k: Option<f64>,
    span_s: f64,
) -> Result<(Series, f64, meshworm_sim::numerics::Counters)> {
    let mut world =
        meshworm_sim::physics::World::new(scene, 0).context("cannot build the world")?;
    world.set_method(method);
    world.set_step(step_s, dt_k);
    // fixed outer steps, as the sim's sweeps use (no ξ-rate limit of the outer step)
    world.set_fraction_step(None);
    let segments = world.channels();
    let edges = schedule(segments, span_s);
    let mut gates = vec![0.0; segments];
    let steps = (span_s / GRID_S).round() as usize;
    let mut series = Vec::with_capacity(steps);
    let mut next_edge = 0;
    let start = std::time::Instant::now();
    for k in 1..=steps {
        let t = k as f64 * GRID_S;
        while let Some(&(te, ch, duty)) = edges.get(next_edge) {
            if te > t - GRID_S + 1e-12 {
                break;
            }
            if let Some(g) = gates.get_mut(ch) {
                *g = duty;
            }
            next_edge += 1;
        }
        world.advance(t, &gates)?;
        series.push(
            world
                .truth()
                .segments
                .iter()
                .map(|s| [s.temperature_c, s.martensite_fraction, s.length_m])
                .collect(),
        );
    }
    Ok((series, start.elapsed().as_secs_f64(), world.counters()))
}

/// RMS over the grid of each segment's T, ξ and length, each divided by its range over the
/// reference (at least 1 K / 1e-3 / 1 µm); the worst variable.
fn series_error(run: &Series, reference: &Series) -> f64 {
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
            let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
            for (a, b) in run.iter().zip(reference) {
                let (Some(a), Some(b)) = (a.get(seg), b.get(seg)) else {
                    return f64::INFINITY;
                };
                lo = lo.min(b[var]);
                hi = hi.max(b[var]);
                sum += (a[var] - b[var]).powi(2);
            }
            let e = (sum / reference.len() as f64).sqrt() / (hi - lo).max(*floor);
            worst = if e.is_finite() {
                worst.max(e)
            } else {
                f64::INFINITY
            };
        }
    }
    worst
}

/// Runs the sub-stepped sweep (`quick`: shorter, fewer settings, one repeat).
///
/// # Errors
/// The stiff scene is missing or the reference runs fail.
pub fn measure_substepped(quick: bool) -> Result<SubsteppedSweep> {
    let scene = Scene::builtin("stiff").context("no built-in `stiff` scene")?;
    let span_s = if quick { 0.5 } else { 2.5 };
    let repeats = if quick { 1 } else { 2 };
    let reference_step_s = if quick { 5e-6 } else { 2e-6 };
    let (reference, _, _) = run_once(
        &scene,
        Method::Exponential,
        reference_step_s,
        Some(1e-3),
        span_s,
    )
    .context("the reference run failed")?;
    let (rk4_reference, _, _) = run_once(&scene, Method::Rk4, reference_step_s, None, span_s)
        .context("the RK4 reference run failed")?;
    let reference_agreement = series_error(&rk4_reference, &reference);
    let default_steps: &[f64] = if quick {
        &[1e-3, 2e-4, 5e-5]
    } else {
        &[1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5]
    };
    let rk4_steps: &[f64] = if quick {
        &[2e-5, 1e-5]
    } else {
        &[1e-4, 5e-5, 3e-5, 2e-5, 1.5e-5, 1e-5]
    };
    let mut configs: Vec<(Method, f64, Option<f64>)> = default_steps
        .iter()
        .map(|&h| (Method::Exponential, h, Some(h / 1e-3)))
        .collect();
    configs.extend(rk4_steps.iter().map(|&h| (Method::Rk4, h, None)));
    let mut points = Vec::new();
    for (method, h, dt_k) in configs {
        let mut best: Option<(f64, f64, meshworm_sim::numerics::Counters)> = None;
        let mut failed = false;
        for _ in 0..repeats {
            match run_once(&scene, method, h, dt_k, span_s) {
                Ok((series, time, counters)) => {
                    if best.as_ref().is_none_or(|b| time < b.1) {
                        best = Some((series_error(&series, &reference), time, counters));
                    }
                }
                Err(_) => {
                    failed = true;
                    break;
                }
            }
        }
        let (error, time_s, counters) = best.unwrap_or((f64::INFINITY, 0.0, Default::default()));
        let name = match method {
            Method::Exponential => format!("{}+ΔT", method.name()),
            Method::Rk4 => method.name().to_string(),
        };
        points.push(WorkPoint {
            method: name,
            step_s: h,
            error: if failed { f64::INFINITY } else { error },
            linf_error: f64::NAN,
            time_s,
            steps: counters.steps,
            derivative_evaluations: counters.derivative_evaluations,
            factorisations: counters.factorisations,
            failed,
        });
    }
    let of = |rk4: bool| -> Vec<&WorkPoint> {
        points
            .iter()
            .filter(|p| (p.method == Method::Rk4.name()) == rk4)
            .collect()
    };
    let default = time_at(&of(false), TARGET_ERROR);
    let rk4 = time_at(&of(true), TARGET_ERROR);
    Ok(SubsteppedSweep {
        reference_step_s,
        reference_agreement,
        default_time_s: default.map(|d| d.0),
        rk4_time_s: rk4.map(|r| r.0),
        default_over_rk4_time: default.zip(rk4).map(|(d, r)| d.0 / r.0.max(1e-12)),
        extrapolated: default.is_some_and(|d| d.1) || rk4.is_some_and(|r| r.1),
        points,
    })
}
