//! `SimTransport` (feature `sim`): the emulator in-process, in virtual time.

use std::time::Duration;

use meshworm_sim::scene::{Scene, SceneError};
use meshworm_sim::{SharedSim, Sim, SimError, SimPort};

use crate::transport::{Clock, Transport, TransportError};

/// Why an emulated board could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimSetupError {
    /// The scene could not be loaded.
    #[error("cannot load the scene")]
    Scene(#[from] SceneError),
    /// The board could not be built.
    #[error("cannot build the emulated board")]
    Sim(#[from] SimError),
}

/// The emulator as a [`Transport`]: a [`SimPort`] onto a [`SharedSim`], in **virtual time**.
///
/// `recv` advances the emulated board (firmware, peripherals, physics) until bytes arrive or
/// its timeout elapses on the virtual clock; it never sleeps on the wall clock, so a test of a
/// 10 s gait runs as fast as the physics computes. Keep a clone of the [`SharedSim`] for
/// ground truth (gate states, temperatures, firmware counters) — never through the protocol.
/// Do not call the client while holding that sim's lock (e.g. inside one expression with
/// `lock_sim(&sim)`): the transport needs the same lock, and would wait forever.
///
/// ```
/// use std::time::Duration;
/// use meshworm_driver::{Meshworm, SimTransport, Transport};
///
/// let (transport, sim) = SimTransport::builtin("pins-only", 5)?;
/// let board = Meshworm::builder().transport(transport).open()?;
/// board.sleep(Duration::from_secs(2))?; // two virtual seconds, watchdog fed
/// assert!(board.now() >= Duration::from_secs(2));
/// let board_time = board.now(); // (don't call the client while holding the sim's lock)
/// assert_eq!(meshworm_driver::emulator::link::lock_sim(&sim).now(), board_time);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct SimTransport {
    port: SimPort,
}

impl SimTransport {
    /// A transport on an existing port.
    pub fn new(port: SimPort) -> SimTransport {
        SimTransport { port }
    }

    /// A transport onto a shared board.
    pub fn from_sim(sim: SharedSim) -> SimTransport {
        SimTransport {
            port: SimPort::new(sim),
        }
    }

    /// Builds a board for `scene` with noise seed `seed`; returns the transport and a handle
    /// on the board for ground truth.
    ///
    /// # Errors
    /// [`SimSetupError::Sim`] if the board cannot be built for the scene.
    pub fn for_scene(scene: &Scene, seed: u64) -> Result<(SimTransport, SharedSim), SimSetupError> {
        let sim = meshworm_sim::shared(Sim::new(scene, seed)?);
        Ok((SimTransport::from_sim(sim.clone()), sim))
    }

    /// As [`SimTransport::for_scene`] with a built-in scene (`"paper"`, `"pins-only"`, …).
    ///
    /// # Errors
    /// [`SimSetupError::Scene`] for an unknown name, [`SimSetupError::Sim`].
    pub fn builtin(scene: &str, seed: u64) -> Result<(SimTransport, SharedSim), SimSetupError> {
        SimTransport::for_scene(&Scene::builtin(scene)?, seed)
    }

    /// The board behind the transport.
    pub fn sim(&self) -> &SharedSim {
        self.port.sim()
    }
}

impl Transport for SimTransport {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.port.write(bytes);
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        self.port
            .read(buf, timeout)
            .map_err(TransportError::Emulator)
    }

    fn now(&self) -> Duration {
        self.port.now()
    }

    fn reopen(&mut self) -> Result<(), TransportError> {
        Ok(())
    }

    fn clock(&self) -> Clock {
        Clock::Virtual
    }
}

/// Opens driver sessions for the emulator's own firmware-driven measurements
/// ([`meshworm_sim::fitting`], [`meshworm_sim::sensitivity`]): their requests go through the
/// driver's request/reply loop, the one the apps use.
///
/// ```
/// use meshworm_driver::SimSessions;
/// use meshworm_driver::emulator::fitting::{measure_gait, paper_gait};
/// use meshworm_driver::emulator::scene::Scene;
///
/// let run = measure_gait(&SimSessions, &Scene::builtin("paper")?, paper_gait(1, 2), 1, 1)?;
/// assert!(run.delta_m > 0.0 && run.pulses > 0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, Default)]
pub struct SimSessions;

impl meshworm_sim::fitting::Connect for SimSessions {
    fn connect(
        &self,
        sim: SharedSim,
    ) -> Result<Box<dyn meshworm_sim::fitting::BoardSession>, meshworm_sim::fitting::SessionError>
    {
        let board = crate::Meshworm::builder()
            .transport(SimTransport::from_sim(sim))
            .open()?;
        Ok(Box::new(MeasuredBoard { board }))
    }
}

/// A driver session as a [`meshworm_sim::fitting::BoardSession`].
struct MeasuredBoard {
    board: crate::Meshworm<SimTransport>,
}

impl meshworm_sim::fitting::BoardSession for MeasuredBoard {
    fn request(
        &mut self,
        request: &meshworm_protocol::Request,
    ) -> Result<meshworm_protocol::Uplink, meshworm_sim::fitting::SessionError> {
        Ok(self.board.request(request)?)
    }

    fn sleep(&mut self, duration: Duration) -> Result<(), meshworm_sim::fitting::SessionError> {
        Ok(self.board.sleep(duration)?)
    }

    fn take_trips(&mut self) -> Vec<meshworm_protocol::TripReason> {
        self.board
            .take_events()
            .into_iter()
            .filter_map(|e| match e {
                crate::Event::SafetyTrip(t) => Some(t.reason),
                _ => None,
            })
            .collect()
    }
}
