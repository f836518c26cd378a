//! Renders a Fig. 12 sweep ([`crate::experiments::sweep`]): CSV files, the plot, JSON and the
//! table.

use anyhow::Result;
use serde_json::{Value, json};

use crate::experiments::sweep::SweepResult;
use crate::output::gait::finite;
use crate::output::table::num;
use crate::output::{Csv, Output, Table};
use crate::stats;

/// Writes the sweep's CSV files and the Fig. 12 plot.
pub fn write(result: &SweepResult, out: &Output) -> Result<()> {
    let mut summary = Csv::new(&[
        "current_ma",
        "duty",
        "pulse_ms",
        "peak_contraction",
        "time_to_target_s",
        "energy_to_target_j",
        "energy_total_j",
        "peak_coil_c",
        "refused",
    ]);
    let mut series = Csv::new(&[
        "current_ma",
        "pulse_ms",
        "t_s",
        "radius_mm",
        "contraction_mm",
        "temperature_c",
        "energy_j",
    ]);
    let mut hall = Csv::new(&["current_ma", "pulse_ms", "t_s", "hall_counts", "hall_delta"]);
    for p in &result.points {
        match &p.run {
            Ok(run) => {
                let t = stats::first_crossing(&p.response(), result.target).unwrap_or(f64::NAN);
                summary.push_text(&[
                    format!("{}", p.current_ma),
                    format!("{}", p.duty.fraction()),
                    format!("{}", p.pulse_ms),
                    format!("{}", p.peak()),
                    format!("{t}"),
                    format!("{}", run.energy_by(t)),
                    format!("{}", run.energy_total()),
                    format!("{}", run.peak_temperature()),
                    String::new(),
                ]);
                if let Some(truth) = &run.truth {
                    let r0 = truth.radius_m.first().copied().unwrap_or(f64::NAN);
                    for k in 0..truth.t_s.len() {
                        series.push(&[
                            p.current_ma,
                            f64::from(p.pulse_ms),
                            truth.t_s[k],
                            truth.radius_m[k] * 1000.0,
                            (r0 - truth.radius_m[k]) * 1000.0,
                            truth.temperature_c[k],
                            truth.energy_j[k],
                        ]);
                    }
                }
                for (&t, &c) in run.t_s.iter().zip(&run.counts) {
                    hall.push(&[
                        p.current_ma,
                        f64::from(p.pulse_ms),
                        t,
                        f64::from(c),
                        run.hall.deflection(f64::from(c)),
                    ]);
                }
            }
            Err(why) => summary.push_text(&[
                format!("{}", p.current_ma),
                format!("{}", p.duty.fraction()),
                format!("{}", p.pulse_ms),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                why.clone(),
            ]),
        }
    }
    out.csv("sweep_summary", &summary)?;
    if !series.is_empty() {
        out.csv("sweep_truth", &series)?;
    }
    out.csv("sweep_hall", &hall)?;
    out.figure(
        "fig12_radius_vs_time",
        &crate::output::figures::fig12(result),
    )?;
    Ok(())
}

/// The sweep as JSON.
pub fn sweep_json(result: &SweepResult) -> Value {
    json!({
        "target": result.target_description,
        "full_scale_ma": result.full_scale_a * 1000.0,
        "target_contraction": finite(result.target),
        "unit": result.unit,
        "points": result.points.iter().map(|p| {
            let (t, e, et, pk, pm) = match &p.run {
                Ok(run) => {
                    let t = stats::first_crossing(&p.response(), result.target).unwrap_or(f64::NAN);
                    (t, run.energy_by(t), run.energy_total(), run.peak_temperature(), run.peak_mesh_temperature())
                }
                Err(_) => (f64::NAN, f64::NAN, f64::NAN, f64::NAN, f64::NAN),
            };
            json!({
                "current_ma": p.current_ma, "duty": p.duty.fraction(), "pulse_ms": p.pulse_ms,
                "peak": finite(p.peak()), "time_to_target_s": finite(t), "energy_to_target_j": finite(e),
                "energy_total_j": finite(et), "peak_coil_c": finite(pk), "peak_mesh_c": finite(pm),
                "refused": p.run.as_ref().err(),
            })
        }).collect::<Vec<_>>(),
        "levels": result.levels.iter().map(|l| json!({
            "current_ma": l.current_ma, "time_to_target_s": finite(l.time_to_target_s),
            "fastest_pulse_ms": l.fastest_pulse_ms, "energy_to_target_j": finite(l.energy_to_target_j),
            "cheapest_pulse_ms": l.cheapest_pulse_ms,
        })).collect::<Vec<_>>(),
        "high_current_faster": result.high_faster(),
        "high_current_less_energy": result.high_less_energy(),
    })
}

/// The per-point table.
pub fn table(result: &SweepResult) -> Table {
    let mut t = Table::new(&[
        "drive",
        "duty",
        "pulse (ms)",
        &format!("peak ({})", result.unit),
        "t to target (s)",
        "E to target (J)",
        "E total (J)",
        "hottest coil (°C)",
    ]);
    for p in &result.points {
        match &p.run {
            Ok(run) => {
                let tt = stats::first_crossing(&p.response(), result.target).unwrap_or(f64::NAN);
                t.row(&[
                    format!("{:.0} mA", p.current_ma),
                    format!("{:.3}", p.duty.fraction()),
                    p.pulse_ms.to_string(),
                    num(p.peak(), 2),
                    num(tt, 3),
                    num(run.energy_by(tt), 3),
                    num(run.energy_total(), 3),
                    num(run.peak_temperature(), 0),
                ]);
            }
            Err(why) => t.row(&[
                format!("{:.0} mA", p.current_ma),
                format!("{:.3}", p.duty.fraction()),
                p.pulse_ms.to_string(),
                format!("refused: {why}"),
            ]),
        }
    }
    t
}
