//! `calibrate`: the Fig. 19 experiment — steepest descent on f_obj = (1 − t/t_max)·δ(t) over
//! the pulse interval τ, through the driver's closed-loop calibration; the iteration table,
//! the optimum τ and a plot of f_obj over the iterations.
//!
//! The drive level is the scene's calibration drive on the emulator (the paper's 400 mA cannot
//! be held for ≈ 700 ms in free air: the wire would pass 200 °C and the board's I²t interlock
//! refuses it), or `--duty` on a board.

use std::time::Duration;

use anyhow::{Context as _, Result, bail};
use meshworm_driver::calibrate::{CalibrationSpec, steepest_descent};
use serde_json::json;

use super::Context;
use super::gait::{duty_from_fraction, finite};
use super::pulse::{full_scale_a, heat_limited_ms, heat_tau_ms};
use crate::cli::CalibrateArgs;
use crate::output::table::num;
use crate::output::{Csv, Output, Table};
use crate::target::Target;
use meshworm_protocol::Limits;

/// What to calibrate.
#[derive(Debug, Clone)]
pub struct CalibrationPlan {
    /// Channel (and its hall sensor).
    pub channel: u8,
    /// Starting τ (ms) (default: the driver's).
    pub start_ms: Option<f64>,
    /// Most iterations.
    pub iterations: u32,
    /// Drive duty (default: the scene's calibration drive).
    pub duty: Option<f64>,
    /// t_max (ms) (default: the scene's, else 2000).
    pub t_max_ms: Option<f64>,
}

/// One iteration of the descent.
#[derive(Debug, Clone, Copy)]
pub struct IterationRow {
    /// Iteration number.
    pub k: usize,
    /// Pulse interval tried (ms).
    pub tau_ms: f64,
    /// Deflection reached (hall units).
    pub delta: f64,
    /// Objective.
    pub f_obj: f64,
}

/// The outcome.
#[derive(Debug, Clone)]
pub struct CalibrationOutcome {
    /// Iterations in order.
    pub iterations: Vec<IterationRow>,
    /// The optimum τ (ms).
    pub tau_opt_ms: f64,
    /// Drive duty used.
    pub duty: f64,
    /// Constant current with the same Joule power (mA), when the supply is known.
    pub current_equivalent_ma: Option<f64>,
    /// t_max (ms).
    pub t_max_ms: f64,
    /// Whether the descent converged.
    pub converged: bool,
    /// Where the drive came from ("the scene's calibration drive", "--duty").
    pub drive_source: &'static str,
    /// The board's I²t heat budget (full-duty ms).
    pub heat_budget_ms: u16,
    /// What ran.
    pub target: String,
}

impl CalibrationOutcome {
    /// "drive duty 0.25 ≙ 200 mA".
    pub fn drive_text(&self) -> String {
        match self.current_equivalent_ma {
            Some(ma) => format!("drive duty {:.2} ≙ {ma:.0} mA", self.duty),
            None => format!("drive duty {:.2}", self.duty),
        }
    }

    /// A sentence on the drive.
    pub fn drive_note(&self) -> String {
        let why = if self.heat_budget_ms < u16::MAX {
            format!(
                ": at full duty a {:.0} ms pulse is past the board's I²t budget of {} ms \
                 and would overheat the wire in free air",
                self.tau_opt_ms, self.heat_budget_ms
            )
        } else {
            String::new()
        };
        format!(
            "{} ({}{why}), t_max = {:.0} ms, {} iterations{}.",
            self.drive_text(),
            self.drive_source,
            self.t_max_ms,
            self.iterations.len(),
            if self.converged {
                ", converged"
            } else {
                ", not converged"
            }
        )
    }
}

/// Runs the calibration on `target` through the driver's `calibrate::steepest_descent`.
pub fn run_calibration(
    target: &Target,
    plan: &CalibrationPlan,
    out: &Output,
) -> Result<CalibrationOutcome> {
    let scene_cal = target.scene().and_then(|s| s.calibration.clone());
    let duty = match (plan.duty, &scene_cal) {
        (Some(d), _) => d,
        (None, Some(c)) => c.duty,
        (None, None) if target.is_sim() => {
            crate::bail_usage!("the scene has no [calibration] drive: give --duty")
        }
        (None, None) => {
            crate::bail_usage!(
                "calibrate on a board needs --duty (the drive level of the trial pulses)"
            )
        }
    };
    let t_max_ms = plan
        .t_max_ms
        .or(scene_cal.as_ref().map(|c| c.t_max_s * 1000.0))
        .unwrap_or(2000.0);
    if !(t_max_ms.is_finite() && t_max_ms > 0.0) {
        bail!("--t-max-ms must be > 0, got {t_max_ms}");
    }
    let mut spec = CalibrationSpec::paper(plan.channel, duty_from_fraction(duty)?);
    spec.t_max = Duration::from_secs_f64(t_max_ms / 1000.0);
    if let Some(start) = plan.start_ms {
        if !(start.is_finite() && start > 0.0) {
            bail!("--start-ms must be > 0, got {start}");
        }
        spec.start = Duration::from_secs_f64(start / 1000.0);
    }
    spec.max_iterations = plan.iterations.max(1);
    if let Some(hall) = target.scene().and_then(|s| s.hall.as_ref()) {
        spec.adc_reference_v = hall.adc_reference_v;
    }
    let info = target.info();
    super::pulse::check_channel(plan.channel, info.channels, info.adc_channels)?;
    // Keep the descent inside the pulses the board accepts at this duty: lower its max on-time
    // to what the I²t budget allows (limits can always be lowered), and start well inside.
    let limits = target
        .board
        .get_limits()
        .context("cannot read the board's limits")?;
    let heat_max = heat_limited_ms(
        duty,
        f64::from(limits.heat_budget_ms),
        heat_tau_ms(target),
        0.1,
    );
    let lowered = heat_max < f64::from(limits.max_on_ms);
    if lowered {
        let max_on_ms = heat_max.floor().clamp(1.0, f64::from(u16::MAX)) as u16;
        target
            .board
            .set_limits(&Limits {
                max_on_ms,
                ..limits
            })
            .context("cannot lower the board's max on-time to its heat budget")?;
    }
    let usable_ms = heat_max.min(f64::from(limits.max_on_ms)).min(t_max_ms);
    if plan.start_ms.is_none() {
        spec.start = spec
            .start
            .min(Duration::from_secs_f64(0.6 * usable_ms / 1000.0));
    }
    let bar = out.progress(u64::from(spec.max_iterations), "calibrate (Fig. 19)");
    let result = target.interruptible(|board| steepest_descent(board, &spec));
    bar.finish_and_clear();
    if lowered {
        let _ = target.board.set_limits(&limits);
    }
    let result = result?;
    let calibration = result.context("the calibration failed")?;
    let current_equivalent_ma = full_scale_a(target, None).map(|full| full * duty.sqrt() * 1000.0);
    Ok(CalibrationOutcome {
        iterations: calibration
            .path
            .iter()
            .enumerate()
            .map(|(k, it)| IterationRow {
                k: k + 1,
                tau_ms: it.tau_ms,
                delta: it.delta,
                f_obj: it.f_obj,
            })
            .collect(),
        tau_opt_ms: calibration.optimum_ms,
        duty,
        current_equivalent_ma,
        t_max_ms,
        converged: calibration.converged,
        heat_budget_ms: target.board.limits().heat_budget_ms,
        drive_source: if plan.duty.is_some() {
            "the given drive"
        } else {
            "the scene's calibration drive"
        },
        target: target.description.clone(),
    })
}

/// Writes the iteration CSV and the Fig. 19 plot.
pub fn write(outcome: &CalibrationOutcome, out: &Output) -> Result<()> {
    let mut csv = Csv::new(&["iteration", "tau_ms", "delta", "f_obj"]);
    for r in &outcome.iterations {
        csv.push(&[r.k as f64, r.tau_ms, r.delta, r.f_obj]);
    }
    out.csv("fig19_calibration", &csv)?;
    out.figure("fig19_f_obj", &crate::output::figures::fig19(outcome))
}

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
        return ctx.out.json(&json!({
            "tau_opt_ms": finite(outcome.tau_opt_ms),
            "duty": outcome.duty,
            "current_equivalent_ma": outcome.current_equivalent_ma.map(finite),
            "t_max_ms": outcome.t_max_ms,
            "converged": outcome.converged,
            "target": outcome.target,
            "iterations": outcome.iterations.iter().map(|r| json!({
                "k": r.k, "tau_ms": finite(r.tau_ms), "delta": finite(r.delta), "f_obj": finite(r.f_obj),
            })).collect::<Vec<_>>(),
        }));
    }
    let mut t = Table::new(&["iteration", "τ (ms)", "δ (hall units)", "f_obj"]);
    for r in &outcome.iterations {
        t.row(&[
            r.k.to_string(),
            num(r.tau_ms, 1),
            num(r.delta, 4),
            num(r.f_obj, 4),
        ]);
    }
    ctx.out
        .say(format!("Fig. 19 calibration on {}", outcome.target));
    ctx.out.say(t);
    ctx.out.say(format!(
        "optimum τ = {} ms; {}",
        num(outcome.tau_opt_ms, 0),
        outcome.drive_note()
    ));
    ctx.out.say_written();
    Ok(())
}
