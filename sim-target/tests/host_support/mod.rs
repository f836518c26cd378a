//! The board's own tests talk to it through the driver: the one request/reply loop
//! (`meshworm_driver::Meshworm`, on a `SimTransport`, in virtual time). This is only a thin
//! adapter that keeps the tests' vocabulary (`hello`, `request`, `sleep`, `events` as raw
//! uplink messages); every frame, sequence number, retry and heartbeat is the driver's.
#![allow(dead_code, missing_docs)]

use std::time::Duration;

use meshworm_driver::{ConnectError, Error, Event, Meshworm, SimTransport};
use meshworm_protocol::{BoardInfo, Request, Uplink};
use meshworm_sim::SharedSim;

/// Why an exchange failed: the handshake, or a call on the open session.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// Opening the session failed.
    #[error("cannot open a session")]
    Connect(#[from] ConnectError),
    /// A call failed.
    #[error("request failed")]
    Call(#[from] Error),
}

/// A driver session on the emulated board, opened by [`SimHost::hello`].
pub struct SimHost {
    sim: SharedSim,
    board: Option<Meshworm<SimTransport>>,
    events: Vec<Uplink>,
}

impl SimHost {
    /// A host onto `sim`; no session until [`SimHost::hello`].
    pub fn new(sim: SharedSim) -> Self {
        Self {
            sim,
            board: None,
            events: Vec::new(),
        }
    }

    /// Opens the session (or a new one: a fresh `Hello`).
    pub fn hello(&mut self) -> Result<BoardInfo, HostError> {
        if let Some(board) = &self.board {
            return Ok(board.reconnect()?);
        }
        let board = Meshworm::builder()
            .transport(SimTransport::from_sim(self.sim.clone()))
            .open()?;
        let info = board.info();
        self.board = Some(board);
        Ok(info)
    }

    fn board(&mut self) -> Result<&Meshworm<SimTransport>, HostError> {
        if self.board.is_none() {
            self.hello()?;
        }
        match &self.board {
            Some(board) => Ok(board),
            None => Err(HostError::Call(Error::Disconnected("no session".into()))),
        }
    }

    /// Sends `request`, returns the board's reply as it came.
    pub fn request(&mut self, request: &Request) -> Result<Uplink, HostError> {
        Ok(self.board()?.request(request)?)
    }

    /// Waits `duration` of virtual time, the driver feeding the watchdog.
    pub fn sleep(&mut self, duration: Duration) -> Result<(), HostError> {
        Ok(self.board()?.sleep(duration)?)
    }

    /// Every event and telemetry frame received so far, as uplink messages.
    pub fn events(&mut self) -> &[Uplink] {
        if let Some(board) = &self.board {
            for event in board.take_events() {
                let uplink = match event {
                    Event::SafetyTrip(t) => Uplink::SafetyTrip(t),
                    Event::WatchdogTripped(w) => Uplink::WatchdogTripped(w),
                    Event::ClosedLoopDone(c) => Uplink::ClosedLoopDone(c),
                    Event::GaitDone(g) => Uplink::GaitDone(g),
                    Event::Booted(b) => Uplink::Booted(b),
                    _ => continue,
                };
                self.events.push(uplink);
            }
            self.events
                .extend(board.take_telemetry().into_iter().map(Uplink::Telemetry));
        }
        &self.events
    }

    /// The board.
    pub fn sim(&self) -> &SharedSim {
        &self.sim
    }
}

/// What [`run_gait`] saw.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The firmware's reply to `StartGait`.
    pub gait_reply: Option<Uplink>,
    /// Ground truth at the start of the gait (after the handshake).
    pub start: meshworm_sim::physics::Truth,
    /// Ground truth at the end.
    pub end: meshworm_sim::physics::Truth,
    /// Firmware counters at the end.
    pub counters: meshworm_protocol::Counters,
    /// Gate statistics at the end.
    pub gates: meshworm_sim::board::GateStats,
}

/// Builds the board for `scene`, opens a session, starts `kind`'s gait
/// ([`meshworm_sim::host::gait_for`]; none for `None`) and runs it for `duration` of virtual
/// time through the driver.
pub fn run_gait(
    scene: &meshworm_sim::scene::Scene,
    seed: u64,
    kind: Option<meshworm_sim::host::GaitKind>,
    duration: Duration,
) -> Result<RunReport, Box<dyn std::error::Error>> {
    let sim = meshworm_sim::shared(meshworm_sim::Sim::new(scene, seed)?);
    let mut host = SimHost::new(sim.clone());
    host.hello()?;
    let start = meshworm_sim::link::lock_sim(&sim).truth();
    let gait_reply = match kind {
        Some(k) => Some(
            host.request(&Request::StartGait(meshworm_sim::host::gait_for(
                scene, k, None,
            )))?,
        ),
        None => None,
    };
    host.sleep(duration)?;
    let guard = meshworm_sim::link::lock_sim(&sim);
    Ok(RunReport {
        gait_reply,
        start,
        end: guard.truth(),
        counters: guard.firmware_counters(),
        gates: guard.gate_stats(),
    })
}
