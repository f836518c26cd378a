//! Runs the paper's short-wave (or long-wave) gait for a few cycles and reports the events;
//! on the emulator also the distance travelled and the speed from ground truth.
//!
//! ```text
//! cargo run -p meshworm-driver --example gait -- --cycles 4
//! cargo run -p meshworm-driver --example gait -- --long --port /dev/ttyUSB0
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

#[path = "common/mod.rs"]
mod common;

use std::time::Duration;

use clap::Parser;
use meshworm_driver::protocol::{Direction, Duty};
use meshworm_driver::{Event, gait};

#[derive(Debug, Parser)]
#[command(about = "Run a peristaltic gait")]
struct Cli {
    #[command(flatten)]
    target: common::Target,
    /// Long wave (l_w = 2) instead of the short wave.
    #[arg(long)]
    long: bool,
    /// Cycles to run.
    #[arg(long, default_value_t = 4)]
    cycles: u16,
    /// Cycle period in milliseconds (the paper: 2500, f = 0.4 Hz).
    #[arg(long, default_value_t = 2500)]
    period_ms: u16,
    /// Pulse per contraction in milliseconds (the paper: 200).
    #[arg(long, default_value_t = 200)]
    pulse_ms: u16,
}

fn main() -> common::anyhow_like::Result<()> {
    let cli = Cli::parse();
    let session = common::connect(&cli.target)?;
    let board = &session.board;
    let segments = board.info().channels.min(5);
    let g = if cli.long {
        gait::long_wave(
            segments,
            cli.period_ms,
            cli.pulse_ms,
            Duty::FULL,
            Direction::Forward,
            Some(cli.cycles),
        )
    } else {
        gait::short_wave(
            segments,
            cli.period_ms,
            cli.pulse_ms,
            Duty::FULL,
            Direction::Forward,
            Some(cli.cycles),
        )
    };
    println!("gait: {g:?}");
    let start_truth = session.truth();
    let t0 = board.now();
    board.start_gait(&g)?;
    let budget = Duration::from_millis(u64::from(cli.period_ms) * u64::from(cli.cycles) + 2000);
    match board.wait_event(budget, |e| matches!(e, Event::GaitDone(_)))? {
        Some(done) => println!("{done:?} after {:?}", board.now() - t0),
        None => println!("no GaitDone within {budget:?}"),
    }
    for event in board.take_events() {
        println!("event: {event:?}");
    }
    if let (Some(a), Some(b)) = (start_truth, session.truth()) {
        let distance = b.body_position_m - a.body_position_m;
        let seconds = b.time_s - a.time_s;
        println!(
            "emulator ground truth: travelled {:.2} mm in {seconds:.1} s = {:.2} mm/s, {:.2} J drawn",
            distance * 1e3,
            distance * 1e3 / seconds,
            b.energy_j - a.energy_j
        );
    }
    Ok(())
}
