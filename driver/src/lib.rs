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
//! * [`calibrate`] — the paper's closed-loop pulse-interval calibration (§IV-B).
//!
//! Every wait is written in the transport's time ([`Meshworm::sleep`]): the same application
//! code runs against a board in wall time and against the emulator in virtual time.
//!
//! Hardware-only applications build with `default-features = false` and do not compile the
//! emulator.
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
mod serial;
#[cfg(feature = "sim")]
mod sim;
mod transport;

pub use client::{
    Builder, DEFAULT_EVENT_CAPACITY, DEFAULT_RETRIES, DEFAULT_TELEMETRY_CAPACITY, DEFAULT_TIMEOUT,
    Event, Gap, GapCause, LinkStats, MAX_RETRIES, Meshworm, ReconnectPolicy, SessionState,
    TelemetryItem,
};
pub use error::{ConnectError, Error, ProtocolError};
pub use faulty::{CutMode, FaultConfig, FaultDirections, FaultHandle, FaultStats, FaultyLink};
pub use hal::{RemoteChannel, RemoteError, RemoteHall};
pub use serial::{DEFAULT_BAUD, SerialTransport};
#[cfg(feature = "sim")]
pub use sim::{SimSetupError, SimTransport};
pub use transport::{Clock, Transport, TransportError};

/// The protocol crate, re-exported so applications need one dependency.
pub use meshworm_protocol as protocol;

/// The board's thermal model (the firmware's own code): predicts what a board with a given
/// [`protocol::Provisioning`] admits ([`Meshworm::provisioning`]).
pub use meshworm_firmware::thermal;
