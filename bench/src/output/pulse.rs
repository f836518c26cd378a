//! Rendering a pulse run: its CSV files and JSON record.

use anyhow::Result;
use serde_json::{Value, json};

use crate::experiments::gait::duty_text;
use crate::experiments::pulse::PulseRun;
use crate::output::gait::finite;
use crate::output::table::num;
use crate::output::{Csv, Output, Table};
use crate::target::summarize_events;

impl PulseRun {
    /// Writes `stem.csv` (sensor and truth series).
    pub fn write_csv(&self, out: &Output, stem: &str) -> Result<()> {
        let mut csv = Csv::new(&["t_s", "hall_counts", "hall_delta"]);
        for (t, &c) in self.t_s.iter().zip(&self.counts) {
            csv.push(&[*t, f64::from(c), self.hall.deflection(f64::from(c))]);
        }
        out.csv(&format!("{stem}_sensor"), &csv)?;
        if let Some(truth) = &self.truth {
            let mut csv = Csv::new(&[
                "t_s",
                "radius_mm",
                "temperature_c",
                "martensite",
                "energy_j",
                "mesh_temperature_c",
            ]);
            for k in 0..truth.t_s.len() {
                csv.push(&[
                    truth.t_s[k],
                    truth.radius_m[k] * 1000.0,
                    truth.temperature_c[k],
                    truth.martensite[k],
                    truth.energy_j[k],
                    truth.mesh_temperature_c[k],
                ]);
            }
            out.csv(&format!("{stem}_truth"), &csv)?;
        }
        Ok(())
    }
}

/// The record as JSON.
pub fn pulse_json(run: &PulseRun) -> Value {
    let (peak, at) = run.peak();
    let hall_peak = run.hall_peak();
    json!({
        "channel": run.spec.channel,
        "pulse_ms": run.spec.ms,
        "duty": run.spec.duty.fraction(),
        "samples": run.t_s.len(),
        "rest_counts": run.counts.first(),
        "hall_delta_peak": finite(hall_peak),
        "contraction_peak_mm": finite(peak),
        "contraction_peak_at_s": finite(at),
        "energy_j": finite(run.energy_total()),
        "peak_coil_c": finite(run.peak_temperature()),
        "peak_mesh_c": finite(run.peak_mesh_temperature()),
        "other_channels_seen_on": run.other_channels_seen_on(),
        "events": summarize_events(&run.events),
    })
}

/// The record as a table (on `target`).
pub fn pulse_table(run: &PulseRun, target: &str) -> Table {
    let (peak, at) = run.peak();
    let hall_peak = run.hall_peak();
    let mut t = Table::new(&["quantity", "value"]);
    t.row(&["target".to_string(), target.to_string()]);
    t.row(&[
        "pulse".to_string(),
        format!(
            "{} ms at duty {} on channel {}",
            run.spec.ms,
            duty_text(run.spec.duty),
            run.spec.channel
        ),
    ]);
    t.row(&["samples".to_string(), run.t_s.len().to_string()]);
    t.row(&["peak hall δ (V^-1/3 units)".to_string(), num(hall_peak, 4)]);
    t.row(&["peak contraction (mm)".to_string(), num(peak, 2)]);
    t.row(&["at (s)".to_string(), num(at, 3)]);
    t.row(&["energy (J)".to_string(), num(run.energy_total(), 3)]);
    t.row(&[
        "hottest coil (°C)".to_string(),
        num(run.peak_temperature(), 1),
    ]);
    t
}
