//! `sweep`: the Fig. 12 experiment ([`crate::experiments::sweep`]) — parses, runs, renders
//! ([`crate::output::sweep`]).

use anyhow::Result;

use super::Context;
use crate::cli::SweepArgs;
pub use crate::experiments::sweep::{SweepResult, run_sweep};
use crate::output::Table;
pub use crate::output::sweep::{sweep_json, table, write};
use crate::output::table::num;

/// Runs `sweep`.
pub fn run(ctx: &Context, args: &SweepArgs) -> Result<()> {
    let result = run_sweep(&ctx.global, args, &ctx.out)?;
    write(&result, &ctx.out)?;

    if ctx.out.is_json() {
        return ctx.out.json(&sweep_json(&result));
    }
    ctx.out.say(format!(
        "Fig. 12 sweep on {} (drive levels as duty = (I/{:.0} mA)², equal Joule power)",
        result.target_description,
        result.full_scale_a * 1000.0
    ));
    ctx.out.say(table(&result));
    ctx.out.say(format!(
        "target contraction: {} {}",
        num(result.target, 3),
        result.unit
    ));
    let mut t = Table::new(&[
        "drive",
        "fastest to target (s)",
        "with pulse (ms)",
        "least energy to target (J)",
        "with pulse (ms)",
    ]);
    for l in &result.levels {
        t.row(&[
            format!("{:.0} mA", l.current_ma),
            num(l.time_to_target_s, 3),
            l.fastest_pulse_ms.to_string(),
            num(l.energy_to_target_j, 3),
            l.cheapest_pulse_ms.to_string(),
        ]);
    }
    ctx.out.say(t);
    let yes_no = |b: Option<bool>| match b {
        Some(true) => "yes",
        Some(false) => "no",
        None => "n/a",
    };
    ctx.out.say(format!(
        "highest drive faster: {}; spends less energy: {}",
        yes_no(result.high_faster()),
        yes_no(result.high_less_energy())
    ));
    ctx.out.say_written();
    Ok(())
}
