//! Rendering a gait run: CSV files, plots, the JSON summary and the per-segment table.

use anyhow::Result;
use serde_json::{Value, json};

use crate::experiments::gait::{GaitRun, GaitSummary};
use crate::output::table::{num, rel_diff};
use crate::output::{Chart, Csv, Output, Series, Table};
use crate::stats;
use crate::target::summarize_events;

impl GaitRun {
    /// The telemetry as a table: time, channels on, and each hall sensor's counts and δ.
    pub fn sensors_csv(&self) -> Csv {
        let n = self.hall.len();
        let mut header = vec![
            "t_s".to_string(),
            "channels_on_count".to_string(),
            "channels_on_mask".to_string(),
        ];
        header.extend((0..n).map(|i| format!("hall{i}_counts")));
        header.extend((0..n).map(|i| format!("hall{i}_delta")));
        let mut csv = Csv::new(&header);
        for (k, t) in self.sensors.t_s.iter().enumerate() {
            let counts = &self.sensors.counts[k];
            let mask = self.sensors.on.get(k).copied().unwrap_or(0);
            let mut row = vec![*t, f64::from(mask.count_ones()), f64::from(mask)];
            row.extend((0..n).map(|i| counts.get(i).map(|&c| f64::from(c)).unwrap_or(f64::NAN)));
            row.extend((0..n).map(|i| {
                counts
                    .get(i)
                    .map(|&c| self.hall[i].deflection(f64::from(c)))
                    .unwrap_or(f64::NAN)
            }));
            csv.push(&row);
        }
        csv
    }

    /// Writes the CSV files and plots under names starting with `stem`; `figs` names the
    /// paper's figures for the lengths and motion plots, e.g. ("fig14", "fig15").
    pub fn write(&self, out: &Output, stem: &str, figs: (&str, &str)) -> Result<()> {
        let n = self.hall.len();
        out.csv(&format!("{stem}_sensors"), &self.sensors_csv())?;

        let segs = usize::from(self.spec.gait.segments);
        let lengths_title = format!("Segment lengths, {} ({})", self.spec.label, figs.0);
        let motion_title = format!("Displacement, {} ({})", self.spec.label, figs.1);
        if let Some(truth) = &self.truth {
            let mut header = vec![
                "t_s".to_string(),
                "body_mm".to_string(),
                "energy_j".to_string(),
            ];
            for i in 0..segs {
                header.extend([
                    format!("length{i}_mm"),
                    format!("radius{i}_mm"),
                    format!("temperature{i}_c"),
                    format!("martensite{i}"),
                ]);
            }
            let mut csv = Csv::new(&header);
            for k in 0..truth.t_s.len() {
                let mut row = vec![truth.t_s[k], truth.body_m[k] * 1000.0, truth.energy_j[k]];
                for i in 0..segs {
                    let get = |rows: &[Vec<f64>]| rows[k].get(i).copied().unwrap_or(f64::NAN);
                    row.extend([
                        get(&truth.lengths_m) * 1000.0,
                        get(&truth.radii_m) * 1000.0,
                        get(&truth.temperatures_c),
                        get(&truth.martensite),
                    ]);
                }
                csv.push(&row);
            }
            out.csv(&format!("{stem}_truth"), &csv)?;

            let mut lengths = Chart::new(lengths_title, "time (s)", "segment length (mm)");
            for i in 0..segs {
                let pts = truth
                    .t_s
                    .iter()
                    .zip(&truth.lengths_m)
                    .map(|(&t, l)| (t, l.get(i).copied().unwrap_or(f64::NAN) * 1000.0));
                lengths = lengths.with(Series::line(format!("segment {}", i + 1), pts.collect()));
            }
            out.plot(&format!("{}_{stem}_segment_lengths", figs.0), &[lengths])?;

            let body: Vec<(f64, f64)> = truth
                .t_s
                .iter()
                .zip(&truth.body_m)
                .map(|(&t, &x)| (t, x * 1000.0))
                .collect();
            let velocity = stats::low_pass(&stats::derivative(&body), 5.0);
            let displacement = Chart::new(motion_title, "time (s)", "displacement (mm)")
                .with(Series::line("body (truth)", body));
            let speed = Chart::new("Velocity (5 Hz low-pass)", "time (s)", "velocity (mm/s)")
                .with(Series::line("body (truth)", velocity));
            out.plot(
                &format!("{}_{stem}_displacement_velocity", figs.1),
                &[displacement, speed],
            )?;
        } else {
            // On a board, the hall deflections stand in for the lengths (no camera here).
            let mut chart = Chart::new(
                format!("Hall deflection, {}", self.spec.label),
                "time (s)",
                "hall δ (V^−1/3)",
            );
            for i in 0..n {
                let pts = self
                    .sensors
                    .t_s
                    .iter()
                    .zip(&self.sensors.counts)
                    .map(|(&t, c)| {
                        (
                            t,
                            c.get(i)
                                .map(|&v| self.hall[i].deflection(f64::from(v)))
                                .unwrap_or(f64::NAN),
                        )
                    });
                chart = chart.with(Series::line(format!("segment {}", i + 1), pts.collect()));
            }
            out.plot(&format!("{}_{stem}_hall_deflection", figs.0), &[chart])?;
        }
        Ok(())
    }
}

/// The summary as JSON.
pub fn summary_json(run: &GaitRun, s: &GaitSummary) -> Value {
    json!({
        "gait": run.spec.label,
        "waves": run.spec.gait.waves,
        "wave_length": run.spec.gait.wave_length,
        "segments": run.spec.gait.segments,
        "period_ms": run.spec.gait.period_ms,
        "pulse_ms": run.spec.gait.pulse_ms,
        "duty": run.spec.gait.duty.fraction(),
        "cycles": run.spec.cycles(),
        "settle_cycles": run.spec.settle_cycles,
        "target": run.target,
        "delta_mm": finite(s.delta_truth_mean_mm),
        "delta_per_segment_mm": s.delta_truth_mm.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        "radius_swing_truth_mm": s.radius_swing_truth_mm.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        "hall_delta_per_segment": s.delta_hall.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        "radius_swing_hall_mm": s.radius_swing_hall_mm.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        "distance_mm": finite(s.distance_mm),
        "distance_total_mm": finite(s.distance_total_mm),
        "speed_measured_mm_s": finite(s.speed_measured_mm_s),
        "speed_theory_mm_s": finite(s.speed_theory_mm_s),
        "energy_j": finite(s.energy_j),
        "energy_per_pulse_j": finite(s.energy_per_pulse_j),
        "pulses": s.pulses,
        "peak_coil_c": finite(s.peak_coil_c),
        "peak_mesh_c": finite(s.peak_mesh_c),
        "rest_counts": run.sensors.rest,
        "measured_window_s": [s.window_s.0, s.window_s.1],
        "events": summarize_events(&run.events),
    })
}

/// A finite number as JSON, NaN/∞ as null.
pub fn finite(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

/// The per-segment table: truth beside sensors.
pub fn segment_table(run: &GaitRun, s: &GaitSummary) -> Table {
    let mut table = Table::new(&[
        "segment",
        "δ truth (mm)",
        "Δr truth (mm)",
        "Δr hall (mm)",
        "hall δ (V^-1/3)",
    ]);
    for i in 0..usize::from(run.spec.gait.segments) {
        table.row(&[
            format!("{}", i + 1),
            num(s.delta_truth_mm.get(i).copied().unwrap_or(f64::NAN), 2),
            num(
                s.radius_swing_truth_mm.get(i).copied().unwrap_or(f64::NAN),
                2,
            ),
            num(
                s.radius_swing_hall_mm.get(i).copied().unwrap_or(f64::NAN),
                2,
            ),
            num(s.delta_hall.get(i).copied().unwrap_or(f64::NAN), 4),
        ]);
    }
    table
}

/// The run's figures as a table, each with its source.
pub fn gait_table(run: &GaitRun, s: &GaitSummary) -> Table {
    let mut t = Table::new(&["quantity", "value", "source"]);
    let truth_src = if run.truth.is_some() {
        "ground truth (emulator)"
    } else {
        "n/a on a board (external tracking)"
    };
    t.row(&[
        "δ mean (mm)".to_string(),
        num(s.delta_truth_mean_mm, 2),
        truth_src.to_string(),
    ]);
    t.row(&[
        format!(
            "distance over t = {:.1}–{:.1} s (mm)",
            s.window_s.0, s.window_s.1
        ),
        num(s.distance_mm, 1),
        truth_src.to_string(),
    ]);
    t.row(&[
        "measured speed (mm/s)".to_string(),
        num(s.speed_measured_mm_s, 2),
        truth_src.to_string(),
    ]);
    t.row(&[
        "eq. 6 speed δ·N_w·l_w·f (mm/s)".to_string(),
        num(s.speed_theory_mm_s, 2),
        "from the run's δ".to_string(),
    ]);
    t.row(&[
        "measured vs eq. 6".to_string(),
        rel_diff(s.speed_measured_mm_s, s.speed_theory_mm_s),
        String::new(),
    ]);
    t.row(&[
        "energy (J)".to_string(),
        num(s.energy_j, 2),
        truth_src.to_string(),
    ]);
    t.row(&[
        "pulses".to_string(),
        s.pulses.to_string(),
        "board counters".to_string(),
    ]);
    t.row(&[
        "energy per pulse (J)".to_string(),
        num(s.energy_per_pulse_j, 2),
        truth_src.to_string(),
    ]);
    t.row(&[
        "hottest coil / mesh (°C)".to_string(),
        format!("{} / {}", num(s.peak_coil_c, 0), num(s.peak_mesh_c, 0)),
        truth_src.to_string(),
    ]);
    t
}
