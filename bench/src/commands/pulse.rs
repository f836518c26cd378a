//! `pulse`: one pulse on one channel and the hall deflection response over time (the
//! experiment is [`crate::experiments::pulse`], its rendering [`crate::output::pulse`]).

use anyhow::Result;
use meshworm_protocol::Duty;

use super::Context;
use super::gait::{duty_from_fraction, duty_text};
use crate::cli::{DriveArgs, PulseArgs};
use crate::target::{Target, summarize_events};
use crate::{bail_usage, usage::usage};

pub use crate::experiments::pulse::{PulseSpec, duty_for_current, full_scale_a, run_pulse};
pub use crate::output::pulse::{pulse_json, pulse_table};

/// The drive of a pulse from `--duty` / `--current-ma`.
pub fn drive_duty(target: &Target, drive: &DriveArgs, full_scale_ma: Option<f64>) -> Result<Duty> {
    match (drive.duty, drive.current_ma) {
        (Some(d), None) => duty_from_fraction(d),
        (None, Some(ma)) => {
            let full = full_scale_a(target, full_scale_ma).ok_or_else(|| {
                usage(
                    "--current-ma needs --full-scale-ma: this board does not report its coil current at full duty",
                )
            })?;
            duty_for_current(ma / 1000.0, full).map_err(|e| usage(e.to_string()))
        }
        (None, None) => bail_usage!("give a drive level: --duty D (0–1] or --current-ma I"),
        (Some(_), Some(_)) => bail_usage!("give --duty or --current-ma, not both"),
    }
}

/// Runs `pulse`.
pub fn run(ctx: &Context, args: &PulseArgs) -> Result<()> {
    let target = Target::open(&ctx.global, "paper")?;
    let duty = drive_duty(&target, &args.drive, args.full_scale_ma)?;
    let spec = PulseSpec {
        channel: args.channel,
        ms: args.ms,
        duty,
        record_ms: args.record_ms.unwrap_or(u32::from(args.ms) + 3000),
        sample_ms: args.sample_ms,
    };
    ctx.out.note(format!(
        "{}: {} ms pulse at duty {} on channel {}",
        target.description,
        spec.ms,
        duty_text(duty),
        spec.channel
    ));
    let run = run_pulse(&target, &spec)?;
    target.safe_off();
    run.write_csv(&ctx.out, "pulse")?;
    ctx.out.figure(
        "pulse_response",
        &crate::output::figures::pulse_response(&run),
    )?;
    if ctx.out.is_json() {
        return ctx.out.json(&pulse_json(&run));
    }
    ctx.out.say(pulse_table(&run, &target.description));
    for e in summarize_events(&run.events) {
        ctx.out.say(format!("event: {e}"));
    }
    ctx.out.say_written();
    Ok(())
}
