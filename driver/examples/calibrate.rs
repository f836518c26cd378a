//! The paper's closed-loop calibration (§IV-B, Figs. 18–19): steepest descent over the pulse
//! interval τ on f_obj = (1 − τ/t_max)·δ. On the emulator the drive level is the one the scene
//! states in its `[calibration]` section; on a board pass `--duty`.
//!
//! ```text
//! cargo run -p meshworm-driver --example calibrate
//! cargo run -p meshworm-driver --example calibrate -- --port /dev/ttyUSB0 --duty 0.25 --channel 0
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

#[path = "common/mod.rs"]
mod common;

use std::time::Duration;

use clap::Parser;
use meshworm_driver::calibrate::{CalibrationSpec, TrialDrive, steepest_descent};
use meshworm_driver::emulator::scene::Scene;
use meshworm_driver::protocol::Duty;

/// The paper's reported optimum, for comparison only.
const PAPER_TAU_MS: f64 = 680.0;

#[derive(Debug, Parser)]
#[command(about = "Closed-loop pulse-interval calibration")]
struct Cli {
    #[command(flatten)]
    target: common::Target,
    /// Channel (and hall sensor) to calibrate.
    #[arg(long, default_value_t = 0)]
    channel: u8,
    /// Drive level as a duty fraction in (0, 1] (default: the scene's [calibration] duty,
    /// else 0.25), as `meshworm-bench --duty`.
    #[arg(long)]
    duty: Option<f64>,
    /// Use ClosedLoopPulse trials instead of open-loop pulses.
    #[arg(long)]
    closed_loop: bool,
    /// Iteration cap.
    #[arg(long, default_value_t = 20)]
    iterations: u32,
}

fn main() -> common::anyhow_like::Result<()> {
    let cli = Cli::parse();
    let scene_section = match cli.target.port {
        None => Scene::builtin(&cli.target.scene)?.calibration,
        Some(_) => None,
    };
    let session = common::connect(&cli.target)?;
    let duty = match (cli.duty, &scene_section) {
        (Some(fraction), _) if fraction > 0.0 && fraction <= 1.0 => {
            Duty::from_fraction(fraction as f32).ok_or("--duty must be a fraction in (0, 1]")?
        }
        (Some(_), _) => return Err("--duty must be a fraction in (0, 1]".into()),
        (None, Some(section)) => {
            Duty::from_fraction(section.duty as f32).ok_or("scene duty out of range")?
        }
        (None, None) => Duty::from_fraction(0.25).ok_or("duty")?,
    };
    let mut spec = CalibrationSpec::paper(cli.channel, duty);
    if let Some(section) = &scene_section {
        spec.t_max = Duration::from_secs_f64(section.t_max_s);
    }
    spec.max_iterations = cli.iterations;
    if cli.closed_loop {
        spec.drive = TrialDrive::ClosedLoop;
    }
    println!(
        "calibrating channel {} at duty {}, t_max {:?}, drive {:?}",
        spec.channel,
        f64::from(duty.permille()) / 1000.0,
        spec.t_max,
        spec.drive
    );
    let result = steepest_descent(&session.board, &spec)?;
    println!(
        "{:>4} {:>9} {:>10} {:>10} {:>12} {:>9}",
        "iter", "tau_ms", "delta", "f_obj", "df/dtau", "step_ms"
    );
    for (i, it) in result.path.iter().enumerate() {
        println!(
            "{i:>4} {:>9.1} {:>10.5} {:>10.5} {:>12.3e} {:>9.1}",
            it.tau_ms, it.delta, it.f_obj, it.gradient, it.step_ms
        );
    }
    println!(
        "optimum tau = {:.0} ms (converged: {}, at the admissible bound: {}, ceiling {:.0} ms, {} trials, {} refused); \
         the paper reports ~{PAPER_TAU_MS:.0} ms",
        result.optimum_ms,
        result.converged,
        result.at_bound,
        result.ceiling_ms,
        result.trials,
        result.refused
    );
    Ok(())
}
