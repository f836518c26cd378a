//! The byte link between the driver and a board: the [`Transport`] trait and its error.
//!
//! A transport moves raw bytes (whole COBS frames or pieces of them) and keeps a clock. The
//! client ([`crate::Meshworm`]) does all framing, sequencing, retrying and timing on top of it,
//! always in the transport's own time ([`Transport::now`]): wall time for a serial port,
//! virtual time for the emulator. That is what lets one test be written in device time and
//! run against both.
//!
//! Implementations in this crate:
//! * [`crate::SerialTransport`] — a real board, or the emulator's PTY, through `serialport`;
//! * `SimTransport` (feature `sim`) — the emulator in-process, in virtual time;
//! * [`crate::FaultyLink`] — wraps any transport and injects seeded faults.

use std::time::Duration;

use crate::error::ErrorKind;

/// How a transport's clock relates to the wall clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// Real time: the board runs on its own while the host is busy, so the client feeds the
    /// watchdog from a background thread.
    Wall,
    /// Virtual time: the target only advances inside [`Transport::recv`], so the client feeds
    /// the watchdog from its calls and [`crate::Meshworm::sleep`] (no thread).
    Virtual,
}

/// Why a transport operation failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TransportError {
    /// The link is gone (port unplugged, PTY closed, emulator dropped, link cut). Call
    /// [`Transport::reopen`] (or [`crate::Meshworm::reconnect`]) once it is back.
    #[error("link disconnected: {0}")]
    Disconnected(String),
    /// Any other I/O failure.
    #[error("transport I/O error")]
    Io(#[from] std::io::Error),
    /// The port could not be opened or configured.
    #[error("cannot open {path}")]
    Open {
        /// The port path.
        path: String,
        /// What `serialport` (the operating system) said.
        #[source]
        source: serialport::Error,
    },
    /// A tap on the link ([`crate::tap`], e.g. a session recorder) could not take a frame:
    /// the call fails loudly instead of losing the data.
    #[error("the link tap could not take a frame")]
    Tap(#[from] crate::tap::TapError),
    /// The emulated board failed (its physics reported a model violation); feature `sim`.
    #[cfg(feature = "sim")]
    #[error("the emulated board failed")]
    Emulator(#[from] meshworm_sim::SimError),
}

impl TransportError {
    /// Whether this error means the link is gone (as opposed to a transient failure).
    ///
    /// ```
    /// use meshworm_driver::TransportError;
    /// assert!(TransportError::Disconnected("unplugged".into()).is_disconnected());
    /// ```
    pub fn is_disconnected(&self) -> bool {
        matches!(self, TransportError::Disconnected(_))
    }

    /// What kind of failure this is: [`ErrorKind::Disconnected`] or [`ErrorKind::Transport`].
    pub fn kind(&self) -> ErrorKind {
        match self {
            TransportError::Disconnected(_) => ErrorKind::Disconnected,
            _ => ErrorKind::Transport,
        }
    }
}

/// A byte link to a board with its own clock.
///
/// The contract (docs/architecture.md, "driver"): `send` writes all of `bytes`; `recv` waits at
/// most `timeout` **in the transport's time** for at least one byte and returns how many it
/// copied, `Ok(0)` meaning the timeout elapsed with nothing received; `now` is the transport's
/// clock; `reopen` re-establishes a link after [`TransportError::Disconnected`].
///
/// ```
/// use std::collections::VecDeque;
/// use std::time::Duration;
/// use meshworm_driver::{Transport, TransportError};
///
/// /// A link that echoes what it is sent, on a virtual clock advanced by timeouts.
/// struct Echo { queue: VecDeque<u8>, clock: Duration }
/// impl Transport for Echo {
///     fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
///         self.queue.extend(bytes);
///         Ok(())
///     }
///     fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
///         let mut n = 0;
///         while n < buf.len() {
///             match self.queue.pop_front() { Some(b) => { buf[n] = b; n += 1 } None => break }
///         }
///         if n == 0 { self.clock += timeout; }
///         Ok(n)
///     }
///     fn now(&self) -> Duration { self.clock }
///     fn reopen(&mut self) -> Result<(), TransportError> { Ok(()) }
/// }
///
/// let mut echo = Echo { queue: VecDeque::new(), clock: Duration::ZERO };
/// echo.send(b"hi").unwrap();
/// let mut buf = [0u8; 8];
/// assert_eq!(echo.recv(&mut buf, Duration::from_millis(5)).unwrap(), 2);
/// assert_eq!(echo.recv(&mut buf, Duration::from_millis(5)).unwrap(), 0);
/// assert_eq!(echo.now(), Duration::from_millis(5));
/// ```
pub trait Transport: Send {
    /// Writes every byte of `bytes`.
    ///
    /// # Errors
    /// [`TransportError::Disconnected`] when the link is gone, [`TransportError::Io`] otherwise.
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError>;

    /// Waits up to `timeout` (transport time) for bytes; returns how many were copied into
    /// `buf`, `Ok(0)` on timeout.
    ///
    /// # Errors
    /// [`TransportError::Disconnected`] when the link is gone, [`TransportError::Io`] otherwise.
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError>;

    /// The transport's clock (monotonic).
    fn now(&self) -> Duration;

    /// Re-establishes the link after it was lost.
    ///
    /// # Errors
    /// Any [`TransportError`] if the link is still not there.
    fn reopen(&mut self) -> Result<(), TransportError>;

    /// Whether [`Transport::now`] is wall time or virtual time (default: wall).
    ///
    /// An additive extension of the architecture's trait: the client uses it to decide whether
    /// a background heartbeat thread makes sense.
    fn clock(&self) -> Clock {
        Clock::Wall
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        (**self).send(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        (**self).recv(buf, timeout)
    }
    fn now(&self) -> Duration {
        (**self).now()
    }
    fn reopen(&mut self) -> Result<(), TransportError> {
        (**self).reopen()
    }
    fn clock(&self) -> Clock {
        (**self).clock()
    }
}
