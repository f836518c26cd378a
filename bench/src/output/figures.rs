//! The paper's figures as [`Figure`]s, built from the experiments' results: Fig. 12 (one panel
//! per drive level × pulse width, so no curve hides another), the pulse response, Fig. 19
//! (f_obj against the pulse time, iterations marked) and the work-precision diagram (points
//! labelled with their step size).

use crate::experiments::calibrate::CalibrationOutcome;
use crate::experiments::pulse::PulseRun;
use crate::experiments::sweep::SweepResult;

use super::plot::{Chart, Figure, Series, axis_label};

/// Colour of each drive level (blue, red, green, purple …).
fn level_color(level: usize) -> (u8, u8, u8) {
    const BASES: [(u8, u8, u8); 4] = [(31, 90, 180), (214, 39, 40), (44, 140, 44), (148, 103, 189)];
    BASES[level % BASES.len()]
}

/// Colour of the `i`-th method of a work-precision panel (seven distinct ones: the report's
/// six methods and the production row).
fn method_color(i: usize) -> (u8, u8, u8) {
    const METHODS: [(u8, u8, u8); 7] = [
        (31, 90, 180),
        (214, 39, 40),
        (44, 140, 44),
        (148, 103, 189),
        (255, 127, 14),
        (23, 190, 207),
        (90, 90, 90),
    ];
    METHODS[i % METHODS.len()]
}

/// Colour of the hall-sensor estimate beside the ground truth.
const SENSOR: (u8, u8, u8) = (255, 150, 30);
/// Colour of reference lines (targets, optimum).
const REFERENCE: (u8, u8, u8) = (120, 120, 120);

/// Radius from the hall sensor (mm): the rest radius minus the hall deflection scaled by the
/// scene's mm per hall unit (emulator only).
pub fn hall_radius_mm(run: &PulseRun) -> Option<Vec<(f64, f64)>> {
    let k = run.hall_mm_per_unit?;
    let r0 = run.truth.as_ref()?.radius_m.first().copied()? * 1000.0;
    Some(
        run.hall_deflection()
            .into_iter()
            .map(|(t, d)| (t, r0 - d * k))
            .collect(),
    )
}

/// Both ends of a set of values, padded 5 %.
fn padded(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = crate::stats::min_max(values.filter(|v| v.is_finite()))?;
    let span = if hi > lo { hi - lo } else { hi.abs().max(1.0) };
    Some((lo - 0.05 * span, hi + 0.05 * span))
}

/// Fig. 12: one panel per run of the sweep (refused runs have no panel; they are in the
/// table), all on the same axes: radius (ground truth) and radius from the hall sensor
/// against time, with the target radius; on a board the hall deflection.
pub fn fig12(result: &SweepResult) -> Figure {
    let levels: Vec<f64> = result.levels.iter().map(|l| l.current_ma).collect();
    let mut panels = Vec::new();
    for p in &result.points {
        let Ok(run) = &p.run else { continue };
        let level = levels
            .iter()
            .position(|&m| (m - p.current_ma).abs() < 1e-9)
            .unwrap_or(0);
        let title = format!(
            "{:.0} mA (duty {}), {} ms pulse",
            p.current_ma,
            axis_label(f64::from(p.duty.fraction())),
            p.pulse_ms
        );
        let reached = crate::stats::first_crossing(&p.response(), result.target);
        let title = match reached {
            Some(t) => format!("{title}: target at {t:.2} s"),
            None => format!("{title}: target not reached"),
        };
        let t_end = run.t_s.last().copied().unwrap_or(0.0);
        let chart = if run.truth.is_some() {
            let r0 = run.radius_mm().first().map_or(f64::NAN, |p| p.1);
            let mut chart = Chart::new(title, "time since pulse start (s)", "radius (mm)").with(
                Series::line("radius, ground truth", run.radius_mm())
                    .colored(level_color(level))
                    .width(4),
            );
            if let Some(hall) = hall_radius_mm(run) {
                chart = chart.with(
                    Series::line("radius from the hall sensor", hall)
                        .colored(SENSOR)
                        .width(1),
                );
            }
            chart.with(
                Series::line(
                    format!("target: r0 − {:.2} mm", result.target),
                    vec![(0.0, r0 - result.target), (t_end, r0 - result.target)],
                )
                .colored(REFERENCE)
                .width(1),
            )
        } else {
            Chart::new(title, "time since pulse start (s)", "hall δ (V^−1/3)")
                .with(
                    Series::line("hall δ = δ0 − V^(−1/3)", run.hall_deflection())
                        .colored(level_color(level))
                        .width(2),
                )
                .with(
                    Series::line(
                        format!("target {:.3}", result.target),
                        vec![(0.0, result.target), (t_end, result.target)],
                    )
                    .colored(REFERENCE)
                    .width(1),
                )
        };
        panels.push(chart);
    }
    // shared axes, so the panels compare at a glance
    let x = padded(
        panels
            .iter()
            .filter_map(Chart::extent)
            .flat_map(|e| [e.0.0, e.0.1]),
    );
    let y = padded(
        panels
            .iter()
            .filter_map(Chart::extent)
            .flat_map(|e| [e.1.0, e.1.1]),
    );
    for chart in &mut panels {
        chart.x_range = x;
        chart.y_range = y;
    }
    Figure::grid(panels, 2, (620, 320)).with_shared_legend()
}

/// The pulse response: radius (ground truth and from the hall sensor) and coil temperature;
/// on a board the hall deflection.
pub fn pulse_response(run: &PulseRun) -> Figure {
    let channel = run.spec.channel;
    let mut panels = Vec::new();
    if let Some(truth) = &run.truth {
        let mut radius = Chart::new(
            format!("Radius of segment {channel}"),
            "time since pulse start (s)",
            "radius (mm)",
        )
        .with(
            Series::line("ground truth", run.radius_mm())
                .colored(level_color(0))
                .width(4),
        );
        if let Some(hall) = hall_radius_mm(run) {
            radius = radius.with(
                Series::line("from the hall sensor", hall)
                    .colored(SENSOR)
                    .width(1),
            );
        }
        panels.push(radius);
        let temperature: Vec<(f64, f64)> = truth
            .t_s
            .iter()
            .zip(&truth.temperature_c)
            .map(|(&t, &c)| (t, c))
            .collect();
        let mesh: Vec<(f64, f64)> = truth
            .t_s
            .iter()
            .zip(&truth.mesh_temperature_c)
            .map(|(&t, &c)| (t, c))
            .collect();
        panels.push(
            Chart::new(
                "Temperatures (ground truth)",
                "time since pulse start (s)",
                "temperature (°C)",
            )
            .with(Series::line("coil wire", temperature).colored(level_color(1)))
            .with(Series::line("mesh at the coil", mesh).colored(level_color(2))),
        );
    } else {
        panels.push(
            Chart::new(
                format!("Hall deflection of channel {channel}"),
                "time since pulse start (s)",
                "hall δ (V^−1/3)",
            )
            .with(Series::line("δ = δ0 − V^(−1/3)", run.hall_deflection())),
        );
    }
    Figure::column(panels)
}

/// Fig. 19: f_obj and δ against the pulse time τ, each trial marked with its iteration
/// number, the optimum marked; the points joined in order of τ (the measured objective).
pub fn fig19(outcome: &CalibrationOutcome) -> Figure {
    let mut by_tau: Vec<_> = outcome.iterations.clone();
    by_tau.sort_by(|a, b| a.tau_ms.total_cmp(&b.tau_ms));
    let labels: Vec<String> = outcome.iterations.iter().map(|r| r.k.to_string()).collect();
    let panel = |title: &str,
                 y_label: &str,
                 value: fn(&crate::experiments::calibrate::IterationRow) -> f64| {
        let trials: Vec<(f64, f64)> = outcome
            .iterations
            .iter()
            .map(|r| (r.tau_ms, value(r)))
            .collect();
        let curve: Vec<(f64, f64)> = by_tau.iter().map(|r| (r.tau_ms, value(r))).collect();
        let values = outcome.iterations.iter().map(value);
        let best = crate::stats::min_max(values.filter(|v| v.is_finite()))
            .map(|(lo, hi)| vec![(outcome.tau_opt_ms, lo), (outcome.tau_opt_ms, hi)])
            .unwrap_or_default();
        let mut chart = Chart::new(title, "pulse time τ (ms)", y_label)
            .with(
                Series::line("measured, in order of τ", curve)
                    .colored(REFERENCE)
                    .width(1),
            )
            .with(
                Series::points("trial (label: iteration)", trials)
                    .colored(level_color(0))
                    .labelled(labels.clone()),
            );
        if !best.is_empty() {
            chart = chart.with(
                Series::line(format!("optimum τ = {:.0} ms", outcome.tau_opt_ms), best)
                    .colored(level_color(1))
                    .width(1),
            );
        }
        chart
    };
    Figure::column(vec![
        panel(
            &format!(
                "f_obj = (1 − τ/t_max)·δ, t_max = {:.0} ms (Fig. 19)",
                outcome.t_max_ms
            ),
            "f_obj (V^−1/3)",
            |r| r.f_obj,
        ),
        panel("Deflection reached", "hall δ (V^−1/3)", |r| r.delta),
    ])
}

/// One work-precision point: error, wall time, its label ("rtol 1e-6", "h 10 µs").
pub type WorkPoint = (f64, f64, String);

/// A scene's work-precision points: its name and, per method, the method's name and points.
pub type SceneWork = (String, Vec<(String, Vec<WorkPoint>)>);

/// The work-precision diagram: one log-log panel per scene, error (x) against wall time (y),
/// one series per method, each point labelled with its tolerance or step, joined in order of
/// error (so the curve never folds back); methods without a successful run are named in the
/// title.
pub fn work_precision(scenes: &[SceneWork], cpu: &str) -> Figure {
    let mut panels = Vec::new();
    for (scene, methods) in scenes {
        let missing: Vec<&str> = methods
            .iter()
            .filter(|(_, pts)| pts.is_empty())
            .map(|(m, _)| m.as_str())
            .collect();
        let mut title = format!("Work-precision, scene `{scene}` ({cpu})");
        if !missing.is_empty() {
            title.push_str(&format!(" — no successful run: {}", missing.join(", ")));
        }
        let mut chart = Chart {
            log_log: true,
            ..Chart::new(title, "L∞ error (normalised)", "wall time (s)")
        };
        for (i, (method, points)) in methods.iter().enumerate() {
            let mut pts = points.clone();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let labels = pts.iter().map(|p| p.2.clone()).collect();
            chart = chart.with(
                Series::marked(method.clone(), pts.iter().map(|p| (p.0, p.1)).collect())
                    .colored(method_color(i))
                    .labelled(labels),
            );
        }
        panels.push(chart);
    }
    Figure::column(panels)
}
