//! Rendering a speed measurement: JSON and the table.

use serde_json::{Value, json};

use crate::experiments::gait::duty_text;
use crate::experiments::speed::SpeedResult;
use crate::output::Table;
use crate::output::gait::finite;
use crate::output::table::{num, rel_diff};

/// The measurement as JSON.
pub fn speed_json(r: &SpeedResult) -> Value {
    let (spec, s) = (&r.run.spec, &r.summary);
    json!({
        "gait": spec.label,
        "delta_mm": finite(s.delta_truth_mean_mm),
        "frequency_hz": spec.frequency_hz(),
        "waves": spec.gait.waves,
        "wave_length": spec.gait.wave_length,
        "speed_theory_mm_s": finite(s.speed_theory_mm_s),
        "speed_measured_mm_s": finite(s.speed_measured_mm_s),
        "measured_below_theory": r.measured_below_theory(),
        "cycles_measured": spec.cycles() - spec.settle_cycles,
    })
}

/// The measurement as a table, each figure with its source.
pub fn speed_table(r: &SpeedResult) -> Table {
    let (spec, s) = (&r.run.spec, &r.summary);
    let source = if r.run.truth.is_some() {
        "ground truth (emulator)"
    } else {
        "needs external tracking on a board"
    };
    let mut t = Table::new(&["quantity", "value", "source"]);
    t.row(&[
        "gait".to_string(),
        format!(
            "N_w {}, l_w {}, {} segments",
            spec.gait.waves, spec.gait.wave_length, spec.gait.segments
        ),
        "arguments".to_string(),
    ]);
    t.row(&[
        "pulses".to_string(),
        format!(
            "{} ms at duty {} every {} ms",
            spec.gait.pulse_ms,
            duty_text(spec.gait.duty),
            spec.gait.period_ms
        ),
        "arguments".to_string(),
    ]);
    t.row(&[
        "δ (mm)".to_string(),
        num(s.delta_truth_mean_mm, 2),
        source.to_string(),
    ]);
    t.row(&[
        "f (Hz)".to_string(),
        num(spec.frequency_hz(), 3),
        "gait period".to_string(),
    ]);
    t.row(&[
        "eq. 6 speed δ·N_w·l_w·f (mm/s)".to_string(),
        num(s.speed_theory_mm_s, 2),
        "from the run's δ".to_string(),
    ]);
    t.row(&[
        format!(
            "measured speed over {} cycles (mm/s)",
            spec.cycles() - spec.settle_cycles
        ),
        num(s.speed_measured_mm_s, 2),
        source.to_string(),
    ]);
    t.row(&[
        "measured vs theory".to_string(),
        rel_diff(s.speed_measured_mm_s, s.speed_theory_mm_s),
        String::new(),
    ]);
    t
}
