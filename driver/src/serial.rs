//! [`SerialTransport`]: a real board, or the emulator's PTY, through `serialport`.

use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

use crate::transport::{Clock, Transport, TransportError};

/// Default baud rate of the Meshworm board's UART.
pub const DEFAULT_BAUD: u32 = 115_200;

/// Longest a write may block on a full output buffer before it is reported as an error.
const SEND_TIMEOUT: Duration = Duration::from_millis(500);

/// A serial port (a USB-UART adapter to the board, or a PTY served by the emulator), 8N1, no
/// flow control, on the wall clock.
///
/// The port is opened without touching DTR/RTS (forcing DTR fails on a PTY with "Not a
/// typewriter" and resets some boards). OS errors that mean the device went away — `EIO`,
/// `ENXIO`, `ENODEV`, `EBADF`, a broken pipe / hang-up, "device not configured" — map to
/// [`TransportError::Disconnected`]; [`Transport::reopen`] opens the same path again, and
/// [`SerialTransport::set_path`] points it at a new one (a PTY server that restarted gets a new
/// `/dev/pts/N`).
///
/// ```no_run
/// use meshworm_driver::{Meshworm, SerialTransport};
/// let port = SerialTransport::open("/dev/ttyUSB0", 115_200)?;
/// let board = Meshworm::builder().transport(port).open()?;
/// println!("{:?}", board.info());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct SerialTransport {
    path: String,
    baud: u32,
    port: Option<Box<dyn serialport::SerialPort>>,
    epoch: Instant,
}

impl std::fmt::Debug for SerialTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialTransport")
            .field("path", &self.path)
            .field("baud", &self.baud)
            .field("open", &self.port.is_some())
            .finish()
    }
}

impl SerialTransport {
    /// Opens `path` at `baud`, 8N1, no flow control.
    ///
    /// # Errors
    /// [`TransportError::Open`] if the port cannot be opened or configured.
    pub fn open(path: &str, baud: u32) -> Result<SerialTransport, TransportError> {
        let mut transport = SerialTransport {
            path: path.to_owned(),
            baud,
            port: None,
            epoch: Instant::now(),
        };
        transport.reopen()?;
        Ok(transport)
    }

    /// The port path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The baud rate.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Points the transport at another path (used by the next [`Transport::reopen`]); the
    /// current port, if any, is closed.
    pub fn set_path(&mut self, path: &str) {
        self.path = path.to_owned();
        self.port = None;
    }

    fn port(&mut self) -> Result<&mut Box<dyn serialport::SerialPort>, TransportError> {
        match self.port.as_mut() {
            Some(port) => Ok(port),
            None => Err(TransportError::Disconnected(format!(
                "{} is not open",
                self.path
            ))),
        }
    }

    /// Maps an I/O error; a disconnect also closes the port so the next call fails fast.
    fn map_io(&mut self, error: std::io::Error) -> TransportError {
        if is_disconnect(&error) {
            self.port = None;
            TransportError::Disconnected(format!("{}: {error}", self.path))
        } else {
            TransportError::Io(error)
        }
    }
}

/// Whether an I/O error means the device is gone.
fn is_disconnect(error: &std::io::Error) -> bool {
    const EBADF: i32 = 9;
    const EIO: i32 = 5;
    const ENXIO: i32 = 6;
    const ENODEV: i32 = 19;
    const EPIPE: i32 = 32;
    if let Some(EIO | ENXIO | ENODEV | EBADF | EPIPE) = error.raw_os_error() {
        return true;
    }
    if matches!(
        error.kind(),
        ErrorKind::BrokenPipe
            | ErrorKind::NotConnected
            | ErrorKind::UnexpectedEof
            | ErrorKind::ConnectionReset
            | ErrorKind::ConnectionAborted
            | ErrorKind::NotFound
    ) {
        return true;
    }
    let text = error.to_string().to_ascii_lowercase();
    [
        "input/output error",
        "device not configured",
        "no such device",
        "broken pipe",
    ]
    .iter()
    .any(|needle| text.contains(needle))
}

fn map_open(path: &str, error: serialport::Error) -> TransportError {
    TransportError::Open {
        path: path.to_owned(),
        source: error,
    }
}

impl Transport for SerialTransport {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        // No flush: `tcdrain` on a PTY can block until the other side reads; the kernel
        // buffer sends the bytes on its own.
        let port = self.port()?;
        if let Err(e) = port.set_timeout(SEND_TIMEOUT) {
            return Err(self.map_io(std::io::Error::other(e)));
        }
        let result = port.write_all(bytes);
        result.map_err(|e| self.map_io(e))
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        if buf.is_empty() {
            return Ok(0);
        }
        // `serialport`'s timeout applies per read call; loop on our own deadline so spurious
        // wake-ups (EINTR, zero-length reads) never extend or shorten the wait.
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let port = self.port()?;
            if let Err(e) = port.set_timeout(left.max(Duration::from_millis(1))) {
                return Err(self.map_io(std::io::Error::other(e)));
            }
            match port.read(buf) {
                Ok(0) => {}
                Ok(n) => return Ok(n),
                Err(e) if e.kind() == ErrorKind::TimedOut => return Ok(0),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(self.map_io(e)),
            }
            if Instant::now() >= deadline {
                return Ok(0);
            }
        }
    }

    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    fn reopen(&mut self) -> Result<(), TransportError> {
        self.port = None;
        let port = serialport::new(&self.path, self.baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(10))
            .open()
            .map_err(|e| map_open(&self.path, e))?;
        // Drop bytes left over from an earlier session (best effort; a PTY may refuse).
        let _ = port.clear(serialport::ClearBuffer::Input);
        self.port = Some(port);
        Ok(())
    }

    fn clock(&self) -> Clock {
        Clock::Wall
    }
}
