//! # meshworm-sim
//!
//! The emulated Meshworm board: the real `meshworm-firmware` core running on emulated MOSFET
//! gates, ADC and UART, driving a physics model of the NiTi coils, the braided mesh segments,
//! the tendons and the ground, in deterministic virtual time.
//!
//! * [`Sim`] ([`board`]): the board — firmware + emulated peripherals + physics — advanced in
//!   virtual time; ground truth through [`Sim::truth`], never through the protocol.
//! * [`SimPort`] ([`link`]): the in-process byte link; reads wait in virtual time.
//! * [`serve`]: the PTY server behind `meshworm-bench serve`.
//! * [`host`]: the paper's gaits for a scene (the request/reply loop is the driver's).
//! * [`uart`], [`clock`]: the UART pacing model and virtual time.
//! * [`camera`]: the emulated camera (marker track at 15 fps, from the ground truth).
//! * [`scene`], [`physics`], [`numerics`]: what is simulated and how.
//!
//! ```
//! use std::time::Duration;
//! use meshworm_sim::{scene::Scene, Sim};
//! let mut sim = Sim::new(&Scene::builtin("pins-only")?, 1)?;
//! sim.advance(Duration::from_millis(10))?;
//! assert_eq!(sim.now(), Duration::from_millis(10));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod board;
pub mod camera;
pub mod clock;
pub mod fitting;
pub mod host;
pub mod link;
pub mod numerics;
pub mod physics;
pub mod provision;
pub mod scene;
pub mod sensitivity;
pub mod serve;
pub mod uart;

pub use board::{Sim, SimError};
pub use link::{SharedSim, SimPort, shared};
