//! A ledger of every request frame, on both sides of a damaged link, to prove the two
//! reliability promises: **no request is executed twice** and **no acknowledged request is
//! lost**.
//!
//! ```text
//! Meshworm ─► HostTap ─► FaultyLink ─► BoardTap ─► SimTransport (the firmware)
//!              │ what the driver sent        │ what reached the board
//!              │ and which reply it took     │ and what the board answered
//!              └────────────── Ledger ───────┘
//! ```
//!
//! * [`BoardTap`] sees the frames after the faults, as the firmware receives them, keyed as the
//!   firmware's duplicate filter keys them (`seq`, CRC-16 of the raw frame bytes), and the
//!   firmware's replies before the faults. It keeps its own, much longer, window of the keys
//!   of the current session (opened by a `Hello`, emptied by a `Hello` and by a board reset):
//!   a frame whose key is in it is a *repeat* (a retry, a duplicated frame) that the board must
//!   answer from its filter. Per board life (between resets, which the test announces with
//!   [`Ledger::board_reset`] at a moment when the host→board line is idle), the firmware's
//!   `Counters.duplicates` must equal the repeats and `frames_ok` the frames: every repeat the
//!   firmware did not count as a duplicate was executed a second time.
//! * [`HostTap`] sees what the driver sent (one request in flight) and the replies it received
//!   after the faults, and takes the first reply with the awaited `seq`, as the driver does. A
//!   request the driver saw carried out (`Ack` or a data reply) must have reached the board
//!   and been answered so by the board itself; otherwise it is a lost acknowledged request.
//!
//! The taps change no byte and no timing.

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use meshworm_driver::{Clock, Transport, TransportError};
use meshworm_protocol::{
    Counters, Decoder, FrameError, REQUEST_FRAME_MAX, Request, Seq, UPLINK_FRAME_MAX, Uplink,
};

/// A request frame's identity: its `seq` and the CRC-16 of its raw (COBS-encoded) bytes, as the
/// board's duplicate filter keys it.
pub type Key = (Seq, u16);

/// How many keys of a session the ledger remembers (far more than the board's 8: a repeat the
/// board forgot is exactly what the ledger must catch; far fewer than 65 536, so a `seq` that
/// wrapped round is a new request).
const WINDOW: usize = 1024;

/// Totals of a run.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LedgerReport {
    /// Request frames that reached the board (decoded as requests).
    pub frames_at_board: u64,
    /// Of them, repeats of a request the board had already answered in the session.
    pub repeats: u64,
    /// Board lives checked (resets + 1).
    pub lives: u64,
    /// Repeats the firmware executed again instead of answering from its filter.
    pub double_executions: u64,
    /// Frames the firmware counted as duplicates that were not repeats (must be 0).
    pub false_duplicates: u64,
    /// Board lives whose `frames_ok` did not match the frames seen (a tap out of step).
    pub frame_count_mismatches: u64,
    /// Requests the driver saw carried out (`Ack` or a data reply).
    pub acknowledged: u64,
    /// Of them, ones the board never answered so: lost acknowledged requests.
    pub lost_acknowledged: u64,
    /// Details of the first few problems.
    pub problems: Vec<String>,
}

impl LedgerReport {
    fn problem(&mut self, text: String) {
        if self.problems.len() < 20 {
            self.problems.push(text);
        }
    }
}

#[derive(Debug, Default)]
struct State {
    // board side, this life
    frames: u64,
    repeats: u64,
    session: bool,
    window: VecDeque<Key>,
    in_window: HashSet<Key>,
    /// Frames waiting for their reply: (seq, key; `None` for a frame answered `BadFrame`).
    pending: VecDeque<(Seq, Option<Key>)>,
    /// Reply variants (bit per `Uplink` index) the board sent for each key, ever.
    answered: HashMap<Key, u32>,
    /// Board lives closed so far (a board tap restarts its decoder when this moves: the reset
    /// firmware starts with an empty one).
    life: u64,
    // host side
    awaiting: Option<(Key, bool)>,
    report: LedgerReport,
}

fn variant_bit(body: &Uplink) -> u32 {
    let index = match body {
        Uplink::HelloReply(_) => 0,
        Uplink::Ack => 1,
        Uplink::Nack(_) => 2,
        Uplink::Sensors(_) => 3,
        Uplink::Limits(_) => 4,
        Uplink::Counters(_) => 5,
        Uplink::Telemetry(_) => 6,
        Uplink::SafetyTrip(_) => 7,
        Uplink::WatchdogTripped(_) => 8,
        Uplink::ClosedLoopDone(_) => 9,
        Uplink::GaitDone(_) => 10,
        Uplink::Booted(_) => 11,
        Uplink::Provisioning(_) => 12,
        Uplink::Refused(_) => 13,
        Uplink::BootInfo(_) => 14,
    };
    1 << index
}

impl State {
    fn remember(&mut self, key: Key) {
        // a new request under a known seq replaces it (as the board's filter does)
        if let Some(at) = self.window.iter().position(|k| k.0 == key.0)
            && let Some(old) = self.window.remove(at)
        {
            self.in_window.remove(&old);
        }
        if self.window.len() >= WINDOW
            && let Some(old) = self.window.pop_front()
        {
            self.in_window.remove(&old);
        }
        self.window.push_back(key);
        self.in_window.insert(key);
    }

    fn forget_session(&mut self) {
        self.window.clear();
        self.in_window.clear();
    }

    /// A request frame reached the board.
    fn at_board(&mut self, key: Key, request: &Request) {
        self.frames += 1;
        self.report.frames_at_board += 1;
        let hello = matches!(request, Request::Hello(_));
        if !self.session {
            // only a Hello opens a session; nothing is remembered before it
            if hello {
                self.session = true;
                self.forget_session();
                self.remember(key);
            }
        } else if self.in_window.contains(&key) {
            self.repeats += 1;
            self.report.repeats += 1;
        } else {
            if hello {
                self.forget_session();
            }
            self.remember(key);
        }
        self.pending.push_back((key.0, Some(key)));
    }

    /// The board answered `seq`.
    fn board_reply(&mut self, seq: Seq, body: &Uplink) {
        if let Some(at) = self.pending.iter().position(|p| p.0 == seq) {
            // frames before it whose reply never left the board: dropped with it
            let (_, key) = self.pending.drain(..=at).next_back().unwrap_or((seq, None));
            if let Some(key) = key {
                *self.answered.entry(key).or_default() |= variant_bit(body);
            }
        }
    }

    /// The driver took `body` as the reply to the request in flight.
    fn host_took(&mut self, key: Key, body: &Uplink) {
        let carried_out = !matches!(body, Uplink::Nack(_) | Uplink::Refused(_));
        if !carried_out {
            return;
        }
        self.report.acknowledged += 1;
        let answered = self.answered.get(&key).copied().unwrap_or(0);
        if answered & variant_bit(body) == 0 {
            self.report.lost_acknowledged += 1;
            self.report.problem(format!(
                "lost acknowledged request: seq {} (CRC {:#06x}) taken as {}, but the board \
                 {}",
                key.0,
                key.1,
                body.name(),
                if answered == 0 {
                    "never answered it".to_owned()
                } else {
                    format!("answered it otherwise (variants {answered:#b})")
                }
            ));
        }
    }

    fn close_life(&mut self, counters: &Counters) {
        self.report.lives += 1;
        let duplicates = u64::from(counters.duplicates);
        if duplicates < self.repeats {
            self.report.double_executions += self.repeats - duplicates;
            self.report.problem(format!(
                "life {}: {} repeats reached the board, it answered only {duplicates} from its \
                 filter: {} executed twice",
                self.report.lives,
                self.repeats,
                self.repeats - duplicates
            ));
        } else if duplicates > self.repeats {
            self.report.false_duplicates += duplicates - self.repeats;
            self.report.problem(format!(
                "life {}: the board counted {duplicates} duplicates for {} repeats",
                self.report.lives, self.repeats
            ));
        }
        if u64::from(counters.frames_ok) != self.frames {
            self.report.frame_count_mismatches += 1;
            self.report.problem(format!(
                "life {}: the board decoded {} request frames, the tap saw {}",
                self.report.lives, counters.frames_ok, self.frames
            ));
        }
        self.frames = 0;
        self.repeats = 0;
        self.life += 1;
        self.session = false;
        self.forget_session();
        self.pending.clear();
    }
}

/// The shared ledger (see the [module docs](self)).
#[derive(Debug, Clone, Default)]
pub struct Ledger(Arc<Mutex<State>>);

impl Ledger {
    /// An empty ledger.
    pub fn new() -> Ledger {
        Ledger::default()
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The board is about to reset: closes its life with the firmware's `counters` (read just
    /// before the reset). Call it only between driver calls (the host→board line is idle).
    pub fn board_reset(&self, counters: &Counters) {
        self.lock().close_life(counters);
    }

    /// Closes the last life with the firmware's `counters` and returns the totals.
    pub fn finish(&self, counters: &Counters) -> LedgerReport {
        let mut state = self.lock();
        state.close_life(counters);
        state.report.clone()
    }

    /// The totals so far (the current life not yet checked).
    pub fn report(&self) -> LedgerReport {
        self.lock().report.clone()
    }
}

/// The CRC the board's duplicate filter computes over a frame's raw bytes.
struct RawCrc(u16);

impl RawCrc {
    const fn new() -> RawCrc {
        RawCrc(0xFFFF)
    }

    /// Feeds one byte; at a delimiter returns the frame's CRC and starts again.
    fn push(&mut self, byte: u8) -> Option<u16> {
        if byte == 0 {
            return Some(std::mem::replace(&mut self.0, 0xFFFF));
        }
        // CRC-16/IBM-3740, bit by bit (docs/wire-format.md §6)
        let mut crc = self.0 ^ (u16::from(byte) << 8);
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
        self.0 = crc;
        None
    }
}

/// The tap on the board side of the faults (see the [module docs](self)).
pub struct BoardTap<T: Transport> {
    inner: T,
    ledger: Ledger,
    life: u64,
    requests: Decoder<REQUEST_FRAME_MAX>,
    crc: RawCrc,
    uplinks: Decoder<UPLINK_FRAME_MAX>,
}

impl<T: Transport> BoardTap<T> {
    /// Taps `inner` into `ledger`.
    pub fn new(inner: T, ledger: &Ledger) -> BoardTap<T> {
        BoardTap {
            inner,
            ledger: ledger.clone(),
            life: 0,
            requests: Decoder::new(),
            crc: RawCrc::new(),
            uplinks: Decoder::new(),
        }
    }
}

impl<T: Transport> Transport for BoardTap<T> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let mut state = self.ledger.lock();
        if state.life != self.life {
            self.life = state.life;
            self.requests.reset();
            self.crc = RawCrc::new();
        }
        for &byte in bytes {
            let crc = self.crc.push(byte);
            match self.requests.push::<Request>(byte) {
                Some(Ok(envelope)) => {
                    let key = (envelope.seq, crc.unwrap_or(0));
                    state.at_board(key, &envelope.body);
                }
                Some(Err(FrameError::Message { seq })) => state.pending.push_back((seq, None)),
                _ => {}
            }
        }
        drop(state);
        self.inner.send(bytes)
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let n = self.inner.recv(buf, timeout)?;
        let mut state = self.ledger.lock();
        for &byte in buf.iter().take(n) {
            if let Some(Ok(envelope)) = self.uplinks.push::<Uplink>(byte)
                && envelope.body.is_reply()
            {
                state.board_reply(envelope.seq, &envelope.body);
            }
        }
        Ok(n)
    }

    fn now(&self) -> Duration {
        self.inner.now()
    }

    fn reopen(&mut self) -> Result<(), TransportError> {
        self.inner.reopen()
    }

    fn clock(&self) -> Clock {
        self.inner.clock()
    }
}

/// The tap on the driver's side of the faults (see the [module docs](self)).
pub struct HostTap<T: Transport> {
    inner: T,
    ledger: Ledger,
    requests: Decoder<REQUEST_FRAME_MAX>,
    crc: RawCrc,
    uplinks: Decoder<UPLINK_FRAME_MAX>,
}

impl<T: Transport> HostTap<T> {
    /// Taps `inner` into `ledger`.
    pub fn new(inner: T, ledger: &Ledger) -> HostTap<T> {
        HostTap {
            inner,
            ledger: ledger.clone(),
            requests: Decoder::new(),
            crc: RawCrc::new(),
            uplinks: Decoder::new(),
        }
    }

    /// The wrapped transport.
    pub fn inner(&self) -> &T {
        &self.inner
    }
}

impl<T: Transport> Transport for HostTap<T> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        {
            let mut state = self.ledger.lock();
            for &byte in bytes {
                let crc = self.crc.push(byte);
                if let Some(Ok(envelope)) = self.requests.push::<Request>(byte) {
                    let key = (envelope.seq, crc.unwrap_or(0));
                    // a resend of the request in flight keeps its state
                    if state.awaiting.is_none_or(|(k, _)| k != key) {
                        state.awaiting = Some((key, false));
                    }
                }
            }
        }
        self.inner.send(bytes)
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let n = self.inner.recv(buf, timeout)?;
        let mut state = self.ledger.lock();
        for &byte in buf.iter().take(n) {
            if let Some(Ok(envelope)) = self.uplinks.push::<Uplink>(byte)
                && envelope.body.is_reply()
                && let Some((key, false)) = state.awaiting
                && key.0 == envelope.seq
            {
                state.awaiting = Some((key, true));
                state.host_took(key, &envelope.body);
            }
        }
        Ok(n)
    }

    fn now(&self) -> Duration {
        self.inner.now()
    }

    fn reopen(&mut self) -> Result<(), TransportError> {
        // a reopened port starts a new byte stream: half frames are gone
        self.requests.reset();
        self.uplinks.reset();
        self.crc = RawCrc::new();
        self.inner.reopen()
    }

    fn clock(&self) -> Clock {
        self.inner.clock()
    }
}
