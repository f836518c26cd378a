//! One pulse on one channel, with the hall reading of that channel sampled by telemetry while
//! the coil heats and cools (and, on the emulator, the coil's temperature from ground truth).
//!
//! ```text
//! cargo run -p meshworm-driver --example pulse -- --channel 0 --ms 200 --duty 1
//! cargo run -p meshworm-driver --example pulse -- --port /dev/ttyUSB0 --channel 2 --duty 0.5
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

#[path = "common/mod.rs"]
mod common;

use std::time::Duration;

use clap::Parser;
use meshworm_driver::protocol::{Duty, SensorWindow, Subscription};

#[derive(Debug, Parser)]
#[command(about = "Pulse one channel and watch its hall sensor")]
struct Cli {
    #[command(flatten)]
    target: common::Target,
    /// MOSFET channel.
    #[arg(long, default_value_t = 0)]
    channel: u8,
    /// On-time in milliseconds.
    #[arg(long, default_value_t = 200)]
    ms: u64,
    /// Drive level as a duty fraction in (0, 1] (1 = full), as `meshworm-bench --duty`.
    #[arg(long)]
    duty: f64,
    /// How long to watch after the pulse starts, milliseconds.
    #[arg(long, default_value_t = 2500)]
    watch_ms: u64,
}

fn main() -> common::anyhow_like::Result<()> {
    let cli = Cli::parse();
    let session = common::connect(&cli.target)?;
    let board = &session.board;
    if !(cli.duty > 0.0 && cli.duty <= 1.0) {
        return Err("--duty must be a fraction in (0, 1]".into());
    }
    let duty = Duty::from_fraction(cli.duty as f32).ok_or("--duty must be a fraction in (0, 1]")?;
    board.subscribe(&Subscription {
        period_ms: 50,
        sensors: SensorWindow {
            first: cli.channel,
            count: 1,
        },
        channels_first: cli.channel,
    })?;
    board.pulse(cli.channel, Duration::from_millis(cli.ms), duty)?;
    println!(
        "pulse: channel {}, {} ms at duty {}",
        cli.channel, cli.ms, cli.duty
    );
    let mut peak_temperature = f64::MIN;
    let steps = cli.watch_ms / 50;
    for _ in 0..steps {
        board.sleep(Duration::from_millis(50))?;
        let truth = session.truth();
        if let Some(segment) = truth
            .as_ref()
            .and_then(|t| t.segments.get(usize::from(cli.channel)))
        {
            peak_temperature = peak_temperature.max(segment.temperature_c);
        }
    }
    board.unsubscribe()?;
    for t in board.take_telemetry() {
        let on = t.channels_on & 1 == 1;
        println!(
            "t = {:>6} ms  hall {:>4}  {}",
            t.timestamp_ms,
            t.counts.as_slice().first().unwrap_or(&0),
            if on { "ON" } else { "" }
        );
    }
    for event in board.take_events() {
        println!("event: {event:?}");
    }
    if peak_temperature > f64::MIN {
        println!("emulator ground truth: peak coil temperature {peak_temperature:.1} °C");
    }
    Ok(())
}
