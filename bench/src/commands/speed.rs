//! `speed`: eq. 6's theoretical speed δ·N_w·l_w·f, with δ measured in the same run, against the
//! measured speed of the gait over N cycles (the experiment is [`crate::experiments::speed`],
//! its rendering [`crate::output::speed`]).

use anyhow::Result;

use super::Context;
use super::gait::GaitSpec;
use crate::cli::SpeedArgs;
use crate::experiments::speed::measure_speed;
use crate::output::speed::{speed_json, speed_table};
use crate::target::Target;

/// Runs `speed`.
pub fn run(ctx: &Context, args: &SpeedArgs) -> Result<()> {
    let target = Target::open(&ctx.global, "paper")?;
    let spec = GaitSpec::from_params(&args.gait, &target)?;
    ctx.out
        .note(format!("{}: {}", target.description, spec.describe()));
    let result = measure_speed(&target, &spec, &ctx.out)?;
    target.safe_off();
    let figs = if spec.gait.wave_length >= 2 {
        ("fig16", "fig17")
    } else {
        ("fig14", "fig15")
    };
    result
        .run
        .write(&ctx.out, &format!("speed_{}", spec.label), figs)?;
    if ctx.out.is_json() {
        return ctx.out.json(&speed_json(&result));
    }
    ctx.out
        .say(format!("speed of {} on {}", spec.label, result.run.target));
    ctx.out.say(speed_table(&result));
    ctx.out.say_written();
    Ok(())
}
