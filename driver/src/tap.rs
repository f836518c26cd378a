//! A tap on the link: every frame in both directions, with its time in the transport's clock,
//! its raw bytes, the decoded message and why a request was sent — for session recorders.
//!
//! [`Tapped`] wraps any [`Transport`] and hands each complete frame (up to and including its
//! `0x00` delimiter) to a [`Tap`]. It decodes the frames itself with the protocol's own
//! [`Decoder`], so the client is unchanged and a recorder sees exactly the bytes on the wire,
//! including frames the client later drops (stale replies, corrupt frames, duplicates).
//!
//! Times are the transport's [`Transport::now`]: wall time for a serial port, virtual time for
//! the emulator. A request frame is stamped just before it is written; an uplink frame when the
//! `recv` that completed it returned.
//!
//! *Why* a request was sent is an application's business: it says so through a [`Purpose`]
//! handle (a shared, cheap-to-clone label that stays in force until changed), and the tap
//! receives the label in force when each request frame left. A frame identical to the previous
//! one is a resend after a timeout ([`TappedFrame::resend`]).
//!
//! The driver stays lean: no file format lives here. The bench implements [`Tap`] with an MCAP
//! writer (see `docs/recording.md`).
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use std::sync::{Arc, Mutex};
//! use meshworm_driver::{Meshworm, SimTransport};
//! use meshworm_driver::tap::{Decoded, Direction, Purpose, Tap, TapError, Tapped, TappedFrame};
//!
//! /// Counts the frames in each direction.
//! #[derive(Default)]
//! struct Count(Arc<Mutex<(usize, usize)>>);
//! impl Tap for Count {
//!     fn frame(&mut self, frame: &TappedFrame<'_>) -> Result<(), TapError> {
//!         let mut n = self.0.lock().unwrap();
//!         match frame.direction {
//!             Direction::ToBoard => n.0 += 1,
//!             Direction::ToHost => n.1 += 1,
//!         }
//!         if let (Direction::ToBoard, Decoded::Request(_)) = (frame.direction, &frame.decoded) {
//!             assert_eq!(frame.purpose, Some("say hello"));
//!         }
//!         Ok(())
//!     }
//! }
//!
//! let (transport, _sim) = SimTransport::builtin("pins-only", 1)?;
//! let counts = Arc::new(Mutex::new((0, 0)));
//! let purpose = Purpose::new("say hello");
//! let tapped = Tapped::new(transport, Count(Arc::clone(&counts)), purpose.clone());
//! let board = Meshworm::builder().transport(tapped).open()?;
//! drop(board); // the client's ChannelOff(All) on close is tapped too
//! let (to_board, to_host) = *counts.lock().unwrap();
//! assert!(to_board >= 2 && to_host >= 2); // flush + Hello + ChannelOff; Booted + replies
//! # }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use meshworm_protocol::{
    Decoder, Envelope, FrameError, REQUEST_FRAME_MAX, Request, UPLINK_FRAME_MAX, Uplink,
};

use crate::transport::{Clock, Transport, TransportError};

/// Most raw bytes kept for one frame; longer garbage between delimiters is cut to this many
/// bytes (the frame is still reported, with [`TappedFrame::truncated`] set).
pub const MAX_TAPPED_FRAME: usize = 4096;

/// Which way a frame travelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Host → board (requests).
    ToBoard,
    /// Board → host (replies and events).
    ToHost,
}

/// What a tapped frame decoded to.
#[derive(Debug, Clone, Copy)]
pub enum Decoded<'a> {
    /// A request (host → board).
    Request(&'a Envelope<Request>),
    /// A reply or event (board → host).
    Uplink(&'a Envelope<Uplink>),
    /// The frame was rejected (COBS, CRC, size or decoding).
    Bad(&'a FrameError),
    /// A lone delimiter (the client sends one to flush a half frame before `Hello`).
    Empty,
}

/// One frame seen on the link.
#[derive(Debug, Clone, Copy)]
pub struct TappedFrame<'a> {
    /// Which way it went.
    pub direction: Direction,
    /// When, in the transport's clock (see [`TappedFrame::clock`]).
    pub at: Duration,
    /// Whether `at` is wall or virtual time.
    pub clock: Clock,
    /// The bytes on the wire, delimiter included (at most [`MAX_TAPPED_FRAME`]).
    pub bytes: &'a [u8],
    /// Whether bytes beyond [`MAX_TAPPED_FRAME`] were cut.
    pub truncated: bool,
    /// The decoded message.
    pub decoded: Decoded<'a>,
    /// Host → board: the application's [`Purpose`] in force when the frame left.
    pub purpose: Option<&'a str>,
    /// Host → board: the frame repeats the previous one byte for byte (a resend after a
    /// timeout, which the board answers from its duplicate filter).
    pub resend: bool,
}

/// Why a tap could not take a frame (e.g. the recording's disk is full). The tapped transport
/// turns it into [`TransportError::Io`], so the session fails loudly instead of losing data.
#[derive(Debug, thiserror::Error)]
#[error("link tap: {0}")]
pub struct TapError(pub String);

/// Receives every frame of a [`Tapped`] transport.
pub trait Tap: Send {
    /// Takes one frame.
    ///
    /// # Errors
    /// Any [`TapError`]; the transport call that saw the frame then fails.
    fn frame(&mut self, frame: &TappedFrame<'_>) -> Result<(), TapError>;

    /// The link failed (disconnect, I/O error) at `at`; default: ignored.
    fn link_error(&mut self, at: Duration, direction: Direction, error: &TransportError) {
        let _ = (at, direction, error);
    }
}

/// Why requests are being sent: a label shared between the application (which sets it) and a
/// [`Tapped`] transport (which reads it for every request frame).
///
/// ```
/// let purpose = meshworm_driver::tap::Purpose::new("setup");
/// let other = purpose.clone();
/// other.set("sweep point 2/6: 400 mA for 200 ms");
/// assert_eq!(purpose.get(), "sweep point 2/6: 400 mA for 200 ms");
/// ```
#[derive(Debug, Clone, Default)]
pub struct Purpose(Arc<Mutex<String>>);

impl Purpose {
    /// A handle with an initial label.
    pub fn new(label: impl Into<String>) -> Purpose {
        Purpose(Arc::new(Mutex::new(label.into())))
    }

    /// Replaces the label (in force for every request sent from now on).
    pub fn set(&self, label: impl Into<String>) {
        *self.0.lock().unwrap_or_else(PoisonError::into_inner) = label.into();
    }

    /// The label now.
    pub fn get(&self) -> String {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

/// Frame assembly for one direction: the decoder and the raw bytes of the frame so far.
struct Assembler<const CAP: usize> {
    decoder: Decoder<CAP>,
    raw: Vec<u8>,
    truncated: bool,
}

impl<const CAP: usize> Assembler<CAP> {
    fn new() -> Self {
        Assembler {
            decoder: Decoder::new(),
            raw: Vec::with_capacity(CAP),
            truncated: false,
        }
    }

    fn keep(&mut self, byte: u8) {
        if self.raw.len() < MAX_TAPPED_FRAME {
            self.raw.push(byte);
        } else {
            self.truncated = true;
        }
    }

    fn clear(&mut self) {
        self.raw.clear();
        self.truncated = false;
    }
}

/// A [`Transport`] that shows every frame to a [`Tap`]. See the [module docs](self).
pub struct Tapped<T: Transport, P: Tap> {
    inner: T,
    tap: P,
    purpose: Purpose,
    to_board: Assembler<REQUEST_FRAME_MAX>,
    to_host: Assembler<UPLINK_FRAME_MAX>,
    last_request: Vec<u8>,
}

impl<T: Transport, P: Tap> std::fmt::Debug for Tapped<T, P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tapped")
            .field("purpose", &self.purpose.get())
            .finish_non_exhaustive()
    }
}

impl<T: Transport, P: Tap> Tapped<T, P> {
    /// Wraps `inner`; `purpose` labels the requests.
    pub fn new(inner: T, tap: P, purpose: Purpose) -> Tapped<T, P> {
        Tapped {
            inner,
            tap,
            purpose,
            to_board: Assembler::new(),
            to_host: Assembler::new(),
            last_request: Vec::new(),
        }
    }

    /// The wrapped transport.
    pub fn inner(&self) -> &T {
        &self.inner
    }

    /// The tap.
    pub fn tap(&self) -> &P {
        &self.tap
    }

    /// The tap, mutably.
    pub fn tap_mut(&mut self) -> &mut P {
        &mut self.tap
    }

    /// The purpose handle.
    pub fn purpose(&self) -> &Purpose {
        &self.purpose
    }

    fn tapped(&mut self, bytes: &[u8], at: Duration, direction: Direction) -> Result<(), TapError> {
        let clock = self.inner.clock();
        for &byte in bytes {
            match direction {
                Direction::ToBoard => {
                    self.to_board.keep(byte);
                    let result = self.to_board.decoder.push::<Request>(byte);
                    if byte != 0 {
                        continue;
                    }
                    let resend = self.to_board.raw == self.last_request;
                    let purpose = self.purpose.get();
                    let frame = |decoded| TappedFrame {
                        direction,
                        at,
                        clock,
                        bytes: &self.to_board.raw,
                        truncated: self.to_board.truncated,
                        decoded,
                        purpose: Some(&purpose),
                        resend,
                    };
                    let outcome = match &result {
                        None => self.tap.frame(&frame(Decoded::Empty)),
                        Some(Ok(envelope)) => self.tap.frame(&frame(Decoded::Request(envelope))),
                        Some(Err(error)) => self.tap.frame(&frame(Decoded::Bad(error))),
                    };
                    if result.is_some() {
                        self.last_request.clone_from(&self.to_board.raw);
                    }
                    self.to_board.clear();
                    outcome?;
                }
                Direction::ToHost => {
                    self.to_host.keep(byte);
                    let result = self.to_host.decoder.push::<Uplink>(byte);
                    if byte != 0 {
                        continue;
                    }
                    let frame = |decoded| TappedFrame {
                        direction,
                        at,
                        clock,
                        bytes: &self.to_host.raw,
                        truncated: self.to_host.truncated,
                        decoded,
                        purpose: None,
                        resend: false,
                    };
                    let outcome = match &result {
                        None => self.tap.frame(&frame(Decoded::Empty)),
                        Some(Ok(envelope)) => self.tap.frame(&frame(Decoded::Uplink(envelope))),
                        Some(Err(error)) => self.tap.frame(&frame(Decoded::Bad(error))),
                    };
                    self.to_host.clear();
                    outcome?;
                }
            }
        }
        Ok(())
    }
}

fn tap_failed(error: TapError) -> TransportError {
    TransportError::Io(std::io::Error::other(error.to_string()))
}

impl<T: Transport, P: Tap> Transport for Tapped<T, P> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let at = self.inner.now();
        // Send first: a frame switching channels off must go out even if recording fails.
        if let Err(e) = self.inner.send(bytes) {
            self.tap.link_error(at, Direction::ToBoard, &e);
            return Err(e);
        }
        self.tapped(bytes, at, Direction::ToBoard)
            .map_err(tap_failed)
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        match self.inner.recv(buf, timeout) {
            Ok(n) => {
                let at = self.inner.now();
                self.tapped(&buf[..n.min(buf.len())], at, Direction::ToHost)
                    .map_err(tap_failed)?;
                Ok(n)
            }
            Err(e) => {
                let at = self.inner.now();
                self.tap.link_error(at, Direction::ToHost, &e);
                Err(e)
            }
        }
    }

    fn now(&self) -> Duration {
        self.inner.now()
    }

    fn reopen(&mut self) -> Result<(), TransportError> {
        self.to_host.decoder.reset();
        self.to_host.clear();
        self.inner.reopen()
    }

    fn clock(&self) -> Clock {
        self.inner.clock()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use std::collections::VecDeque;

    use meshworm_protocol::encode_frame;

    use super::*;

    /// Echoes host bytes back as uplink `Ack` frames, one per request frame.
    #[derive(Default)]
    struct Loop {
        queue: VecDeque<u8>,
        clock: Duration,
    }

    impl Transport for Loop {
        fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
            self.clock += Duration::from_millis(1);
            if bytes.last() == Some(&0) && bytes.len() > 1 {
                let mut frame = [0u8; UPLINK_FRAME_MAX];
                let n = encode_frame(1, &Uplink::Ack, &mut frame).unwrap();
                self.queue.extend(&frame[..n]);
            }
            Ok(())
        }
        fn recv(&mut self, buf: &mut [u8], _: Duration) -> Result<usize, TransportError> {
            let mut n = 0;
            // hand out one byte at a time: frames are split across reads
            if let Some(b) = self.queue.pop_front() {
                buf[0] = b;
                n = 1;
            }
            self.clock += Duration::from_millis(1);
            Ok(n)
        }
        fn now(&self) -> Duration {
            self.clock
        }
        fn reopen(&mut self) -> Result<(), TransportError> {
            Ok(())
        }
    }

    #[derive(Default)]
    struct Seen(Vec<(Direction, Duration, Vec<u8>, String, bool)>);

    impl Tap for Seen {
        fn frame(&mut self, f: &TappedFrame<'_>) -> Result<(), TapError> {
            let what = match f.decoded {
                Decoded::Request(e) => format!("{:?}", e.body),
                Decoded::Uplink(e) => format!("{:?}", e.body),
                Decoded::Bad(e) => format!("bad: {e}"),
                Decoded::Empty => "empty".into(),
            };
            self.0
                .push((f.direction, f.at, f.bytes.to_vec(), what, f.resend));
            Ok(())
        }
    }

    #[test]
    fn frames_are_reassembled_timed_and_resends_marked() {
        let mut t = Tapped::new(Loop::default(), Seen::default(), Purpose::new("test"));
        let mut frame = [0u8; REQUEST_FRAME_MAX];
        let n = encode_frame(1, &Request::Heartbeat, &mut frame).unwrap();
        t.send(&[0]).unwrap();
        t.send(&frame[..n]).unwrap();
        t.send(&frame[..n]).unwrap();
        t.send(&[0x13, 0x37, 0x00]).unwrap();
        let mut buf = [0u8; 8];
        while t.recv(&mut buf, Duration::from_millis(1)).unwrap() > 0 {}
        let seen = &t.tap().0;
        let kinds: Vec<&str> = seen.iter().map(|s| s.3.as_str()).collect();
        assert_eq!(kinds.len(), 7, "{kinds:?}");
        assert_eq!(kinds[..3], ["empty", "Heartbeat", "Heartbeat"]);
        assert!(kinds[3].starts_with("bad"), "{kinds:?}");
        assert_eq!(kinds[4..], ["Ack", "Ack", "Ack"]);
        assert!(
            !seen[1].4 && seen[2].4,
            "the second identical frame is a resend"
        );
        assert_eq!(seen[1].2, frame[..n].to_vec());
        // uplink frames are stamped when the read that completed them returned
        assert!(seen[4].1 > seen[3].1);
    }

    struct Failing;
    impl Tap for Failing {
        fn frame(&mut self, _: &TappedFrame<'_>) -> Result<(), TapError> {
            Err(TapError("disk full".into()))
        }
    }

    #[test]
    fn a_failing_tap_fails_the_call_after_sending() {
        let mut t = Tapped::new(Loop::default(), Failing, Purpose::default());
        let mut frame = [0u8; REQUEST_FRAME_MAX];
        let n = encode_frame(1, &Request::Heartbeat, &mut frame).unwrap();
        let e = t.send(&frame[..n]).unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
        // the frame still went out: its Ack is there
        assert!(!t.inner().queue.is_empty());
    }
}
