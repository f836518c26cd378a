//! `speed`: eq. 6's theoretical speed δ·N_w·l_w·f, with δ measured in the same run, against the
//! measured speed of the gait over N cycles.

use anyhow::Result;
use serde_json::json;

use super::Context;
use super::gait::{GaitSpec, finite, run_gait};
use crate::cli::SpeedArgs;
use crate::output::Table;
use crate::output::table::{num, rel_diff};
use crate::target::Target;

/// Runs `speed`.
pub fn run(ctx: &Context, args: &SpeedArgs) -> Result<()> {
    let target = Target::open(&ctx.global, "paper")?;
    let spec = GaitSpec::from_params(&args.gait, &target)?;
    ctx.out
        .note(format!("{}: {}", target.description, spec.describe()));
    let run = run_gait(&target, &spec, &ctx.out, &spec.label)?;
    target.safe_off();
    let s = run.summary();
    let figs = if spec.gait.wave_length >= 2 {
        ("fig16", "fig17")
    } else {
        ("fig14", "fig15")
    };
    run.write(&ctx.out, &format!("speed_{}", spec.label), figs)?;
    let below = s.speed_measured_mm_s < s.speed_theory_mm_s;
    if ctx.out.is_json() {
        return ctx.out.json(&json!({
            "gait": spec.label,
            "delta_mm": finite(s.delta_truth_mean_mm),
            "frequency_hz": spec.frequency_hz(),
            "waves": spec.gait.waves,
            "wave_length": spec.gait.wave_length,
            "speed_theory_mm_s": finite(s.speed_theory_mm_s),
            "speed_measured_mm_s": finite(s.speed_measured_mm_s),
            "measured_below_theory": s.speed_measured_mm_s.is_finite().then_some(below),
            "cycles_measured": spec.cycles() - spec.settle_cycles,
        }));
    }
    let source = if run.truth.is_some() {
        "ground truth (emulator)"
    } else {
        "needs external tracking on a board"
    };
    ctx.out
        .say(format!("speed of {} on {}", spec.label, run.target));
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
            super::gait::duty_text(spec.gait.duty),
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
    ctx.out.say(t);
    ctx.out.say_written();
    Ok(())
}
