//! Shared target selection for the examples: the in-process emulator by default, a board (or
//! the emulator's PTY) with `--port PATH [--baud N]`.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, missing_docs)]

use meshworm_driver::emulator::SharedSim;
use meshworm_driver::emulator::physics::Truth;
use meshworm_driver::{Meshworm, SerialTransport, SimTransport, Transport};

/// Where to connect.
#[derive(Debug, clap::Args)]
pub struct Target {
    /// Serial port of a real board (or of `meshworm-sim serve`); without it the built-in
    /// emulator runs in-process.
    #[arg(long)]
    pub port: Option<String>,
    /// Baud rate for --port.
    #[arg(long, default_value_t = meshworm_driver::DEFAULT_BAUD)]
    pub baud: u32,
    /// Emulator scene (without --port), as `meshworm-bench --sim`.
    #[arg(long = "sim", visible_alias = "scene", default_value = "paper")]
    pub scene: String,
    /// Emulator noise seed (without --port).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// An open session, with the emulator's ground truth when there is one.
pub struct Session {
    pub board: Meshworm<Box<dyn Transport>>,
    pub sim: Option<SharedSim>,
}

impl Session {
    pub fn truth(&self) -> Option<Truth> {
        self.sim
            .as_ref()
            .map(|sim| meshworm_driver::emulator::link::lock_sim(sim).truth())
    }
}

pub fn connect(target: &Target) -> anyhow_like::Result<Session> {
    let (transport, sim): (Box<dyn Transport>, _) = match &target.port {
        Some(port) => {
            println!("connecting to {port} at {} baud", target.baud);
            (Box::new(SerialTransport::open(port, target.baud)?), None)
        }
        None => {
            println!(
                "in-process emulator, scene `{}`, seed {}",
                target.scene, target.seed
            );
            let (transport, sim) = SimTransport::builtin(&target.scene, target.seed)?;
            (Box::new(transport), Some(sim))
        }
    };
    let board = Meshworm::builder().transport(transport).open()?;
    Ok(Session { board, sim })
}

/// Examples keep to std: a boxed error is enough for a `main`.
pub mod anyhow_like {
    pub type Result<T> = std::result::Result<T, Box<dyn std::error::Error + Send + Sync>>;
}
