//! Rendering a calibration: the iteration CSV, the Fig. 19 plot, JSON and the table.

use anyhow::Result;
use serde_json::{Value, json};

use crate::experiments::calibrate::CalibrationOutcome;
use crate::output::gait::finite;
use crate::output::table::num;
use crate::output::{Csv, Output, Table};

/// Writes the iteration CSV and the Fig. 19 plot.
pub fn write(outcome: &CalibrationOutcome, out: &Output) -> Result<()> {
    let mut csv = Csv::new(&["iteration", "tau_ms", "delta", "f_obj"]);
    for r in &outcome.iterations {
        csv.push(&[r.k as f64, r.tau_ms, r.delta, r.f_obj]);
    }
    out.csv("fig19_calibration", &csv)?;
    out.figure("fig19_f_obj", &crate::output::figures::fig19(outcome))
}

/// The outcome as JSON.
pub fn calibration_json(outcome: &CalibrationOutcome) -> Value {
    json!({
        "tau_opt_ms": finite(outcome.tau_opt_ms),
        "duty": outcome.duty,
        "current_equivalent_ma": outcome.current_equivalent_ma.map(finite),
        "t_max_ms": outcome.t_max_ms,
        "converged": outcome.converged,
        "target": outcome.target,
        "iterations": outcome.iterations.iter().map(|r| json!({
            "k": r.k, "tau_ms": finite(r.tau_ms), "delta": finite(r.delta), "f_obj": finite(r.f_obj),
        })).collect::<Vec<_>>(),
    })
}

/// The iteration table.
pub fn iteration_table(outcome: &CalibrationOutcome) -> Table {
    let mut t = Table::new(&["iteration", "τ (ms)", "δ (hall units)", "f_obj"]);
    for r in &outcome.iterations {
        t.row(&[
            r.k.to_string(),
            num(r.tau_ms, 1),
            num(r.delta, 4),
            num(r.f_obj, 4),
        ]);
    }
    t
}
