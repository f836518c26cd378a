//! # meshworm-driver
//!
//! The host driver for the Meshworm board (an ATmega88PA-class board pulsing NiTi coil
//! actuators through MOSFETs, reading hall-effect radius sensors) and for its emulator
//! (`meshworm-sim`), which speak the same wire protocol (`meshworm-protocol`).
//!
//! * [`Transport`] — the byte link: [`SerialTransport`] (a board's USB-UART or the emulator's
//!   PTY), `SimTransport` (feature `sim`: the emulator in-process, in virtual time), and
//!   [`FaultyLink`] (seeded fault injection around either).
//! * [`Meshworm`] — the client, opened with [`Meshworm::builder`]: Hello handshake with version
//!   and schema check, a typed method per request, sequence-matched replies, timeouts and
//!   bounded retries, heartbeats, telemetry and events, typed errors, reconnect.
//! * [`RemoteChannel`] / [`RemoteHall`] — the board's channels behind the embedded-hal
//!   `OutputPin` trait and the firmware's `HallAdc` trait.
//! * [`tap`] — every frame on the link, timed and decoded, for session recorders.
//! * [`calibrate`] — the paper's closed-loop pulse-interval calibration (§IV-B).
//!
//! Every wait is written in the transport's time ([`Meshworm::sleep`]): the same application
//! code runs against a board in wall time and against the emulator in virtual time.
//!
//! By default the driver does not compile the emulator: hardware-only applications get the
//! serial link alone, and tests or apps that run the emulator enable feature `sim`.
//! An application needs this one dependency (the protocol types are re-exported as
//! [`protocol`], the emulator as `emulator` with feature `sim`):
//!
//! ```toml
//! [dependencies]
//! # hardware only (the default: no emulator, no nalgebra, clap or toml):
//! meshworm-driver = { path = "../meshworm/driver" }
//! # or with the in-process emulator (feature `sim`):
//! # meshworm-driver = { path = "../meshworm/driver", features = ["sim"] }
//! ```
//!
//! Drive levels are [`protocol::Duty`] values, built from a fraction of full drive
//! (`Duty::from_fraction(0.25)`), the unit `meshworm-bench --duty` takes.
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use std::time::Duration;
//! use meshworm_driver::{Meshworm, SimTransport};
//!
//! let (transport, _sim) = SimTransport::builtin("pins-only", 7)?;
//! let board = Meshworm::builder().transport(transport).open()?;
//! let counters = board.counters()?;
//! assert!(counters.executed >= 1); // the Hello
//! # }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod calibrate;
mod client;
mod error;
pub mod faulty;
pub mod gait;
mod hal;
pub mod hall;
mod serial;
#[cfg(feature = "sim")]
mod sim;
pub mod tap;
mod transport;

pub use client::reconnect;
pub use client::{
    Builder, DEFAULT_EVENT_CAPACITY, DEFAULT_RETRIES, DEFAULT_TELEMETRY_CAPACITY, DEFAULT_TIMEOUT,
    Event, Gap, GapCause, LinkStats, MAX_RETRIES, Meshworm, RawExchange, ReconnectPolicy,
    SessionState, TelemetryItem,
};
pub use error::{ConnectError, Error, ErrorKind, ProtocolError};
pub use faulty::{CutMode, FaultConfig, FaultDirections, FaultHandle, FaultStats, FaultyLink};
pub use hal::{RemoteChannel, RemoteError, RemoteHall};
pub use serial::{DEFAULT_BAUD, SerialTransport};
#[cfg(feature = "sim")]
pub use sim::{SimSessions, SimSetupError, SimTransport};
pub use transport::{Clock, Transport, TransportError};

/// The protocol crate (message types such as [`protocol::Duty`], [`protocol::Gait`]),
/// re-exported so applications need one dependency.
pub use meshworm_protocol as protocol;

/// The emulator crate (feature `sim`): scenes and the emulated board's ground truth
/// (`emulator::link::lock_sim(&sim).truth()`), for applications and tests that run against
/// [`SimTransport`].
#[cfg(feature = "sim")]
pub use meshworm_sim as emulator;

/// The embedded-hal version whose traits [`RemoteChannel`] implements.
pub use embedded_hal;

/// The firmware's hall-sensor trait, implemented by [`RemoteHall`].
pub use meshworm_firmware::HallAdc;

/// The board's thermal model (the firmware's own code): predicts what a board with a given
/// [`protocol::Provisioning`] admits ([`Meshworm::provisioning`]).
pub use meshworm_firmware::thermal;
