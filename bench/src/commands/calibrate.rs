//! `calibrate`: the Fig. 19 experiment — steepest descent on f_obj = (1 − t/t_max)·δ(t) over
//! the pulse interval τ (the experiment is [`crate::experiments::calibrate`], its rendering
//! [`crate::output::calibrate`]).

use anyhow::Result;

use super::Context;
use crate::cli::CalibrateArgs;
use crate::output::table::num;
use crate::target::Target;

pub use crate::experiments::calibrate::{CalibrationOutcome, CalibrationPlan, run_calibration};
pub use crate::output::calibrate::{calibration_json, iteration_table, write};

/// Runs `calibrate`.
pub fn run(ctx: &Context, args: &CalibrateArgs) -> Result<()> {
    let target = Target::open(&ctx.global, "segment-bench")?;
    let plan = CalibrationPlan {
        channel: args.channel,
        start_ms: args.start_ms,
        iterations: args.iterations,
        duty: args.duty,
        t_max_ms: args.t_max_ms,
    };
    let outcome = run_calibration(&target, &plan, &ctx.out)?;
    target.safe_off();
    write(&outcome, &ctx.out)?;
    if ctx.out.is_json() {
        return ctx.out.json(&calibration_json(&outcome));
    }
    ctx.out
        .say(format!("Fig. 19 calibration on {}", outcome.target));
    ctx.out.say(iteration_table(&outcome));
    ctx.out.say(format!(
        "optimum τ = {} ms; {}",
        num(outcome.tau_opt_ms, 0),
        outcome.drive_note()
    ));
    ctx.out.say_written();
    Ok(())
}
