//! Connects (Hello handshake), prints what the board says about itself, its limits, its
//! counters and one reading of every hall sensor.
//!
//! ```text
//! cargo run -p meshworm-driver --example hello                 # in-process emulator
//! cargo run -p meshworm-driver --example hello -- --port /dev/ttyUSB0 --baud 115200
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

#[path = "common/mod.rs"]
mod common;

use clap::Parser;

#[derive(Debug, Parser)]
#[command(about = "Hello handshake and board information")]
struct Cli {
    #[command(flatten)]
    target: common::Target,
}

fn main() -> common::anyhow_like::Result<()> {
    let cli = Cli::parse();
    let session = common::connect(&cli.target)?;
    let board = &session.board;
    let info = board.info();
    let v = info.firmware_version;
    println!(
        "firmware {}.{}.{}, protocol {}, schema {:#018x}",
        v.major, v.minor, v.patch, info.protocol_version, info.schema_hash
    );
    println!(
        "{} MOSFET channels, {} hall channels ({}-bit ADC)",
        info.channels, info.adc_channels, info.adc_bits
    );
    println!("limits in force: {:?}", info.limits);
    println!("hard caps:       {:?}", info.caps);
    let sensors = board.read_sensors(0, info.adc_channels.min(8))?;
    println!(
        "hall readings at t = {} ms: {:?}",
        sensors.timestamp_ms,
        sensors.counts.as_slice()
    );
    println!("board counters: {:?}", board.counters()?);
    println!("link: {:?}", board.stats());
    Ok(())
}
