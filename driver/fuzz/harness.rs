//! The driver's frame reader under an arbitrary byte stream: shared by the cargo-fuzz target
//! `frame_reader` (`driver/fuzz`) and its bounded property-test version
//! (`driver/tests/fuzz_frame_reader.rs`, in CI).
//!
//! A scripted board behind a virtual clock answers `Hello` and `GetProvisioning` properly (so
//! sessions open, and re-open under the reconnect policy) and otherwise plays the fuzzer's
//! script: raw byte chunks (garbage, partial frames, oversize runs), well-framed uplinks whose
//! body the fuzzer chose (replies with the awaited `seq` or a stale one, events with any event
//! counter: `Booted` mid-session, telemetry, trips …), time passing, disconnects and I/O
//! errors. The client meanwhile cycles through its calls. Checks: no panic, no hang (every call
//! returns: the script is finite and time passes), every error typed, and the client's
//! counters consistent.
#![allow(dead_code)]

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use meshworm_driver::{
    Clock, Error, FaultConfig, FaultyLink, Meshworm, ReconnectPolicy, TelemetryItem, Transport,
    TransportError,
};
use meshworm_protocol::{
    BoardInfo, Decoder, Duty, Provisioning, REQUEST_FRAME_MAX, Request, Seq, UPLINK_FRAME_MAX,
    Uplink, encode_frame,
};

/// The board the script plays: the protocol's sample `HelloReply` (this protocol version and
/// schema, 8 channels) and provisioning.
fn board_info() -> BoardInfo {
    match meshworm_protocol::samples::uplinks()[0].1 {
        Uplink::HelloReply(info) => info,
        _ => unreachable!("the first sample uplink is a HelloReply"),
    }
}

fn provisioning() -> Provisioning {
    meshworm_protocol::samples::provisioning()
}

/// The script and what the board side has seen.
#[derive(Debug, Default)]
struct Board {
    script: VecDeque<u8>,
    pending: VecDeque<u8>,
    clock: Duration,
    decoder: Option<Decoder<REQUEST_FRAME_MAX>>,
    last_seq: Seq,
    requests: u64,
}

impl Board {
    fn take(&mut self, n: usize) -> Vec<u8> {
        let n = n.min(self.script.len());
        self.script.drain(..n).collect()
    }

    fn frame(&mut self, seq: Seq, body: &Uplink) {
        let mut buf = [0u8; UPLINK_FRAME_MAX];
        if let Ok(n) = encode_frame(seq, body, &mut buf) {
            self.pending.extend(&buf[..n]);
        }
    }

    /// A body from the script (postcard), or `fallback` if it does not decode.
    fn body(&mut self, fallback: Uplink) -> Uplink {
        let bytes = self.take(usize::from(self.script.front().copied().unwrap_or(0) % 48) + 1);
        postcard::take_from_bytes::<Uplink>(bytes.get(1..).unwrap_or(&[]))
            .map(|(body, _)| body)
            .unwrap_or(fallback)
    }

    /// One step of the script; `false` when it is used up.
    fn step(&mut self, timeout: Duration) -> Result<bool, TransportError> {
        let Some(op) = self.script.pop_front() else {
            return Ok(false);
        };
        match op {
            0x00..=0x7f => {
                let chunk = self.take(usize::from(op & 0x3f) + 1);
                self.pending.extend(chunk);
            }
            0x80..=0x9f => {
                let seq = self.last_seq.wrapping_add(u16::from(op & 0x03) / 3 * 7);
                let body = self.body(Uplink::Ack);
                self.frame(seq, &body);
            }
            0xa0..=0xbf => {
                let seq = self.take(2);
                let seq = u16::from_le_bytes([
                    seq.first().copied().unwrap_or(0),
                    seq.get(1).copied().unwrap_or(0),
                ]);
                let body = self.body(Uplink::Booted(meshworm_protocol::Boot {
                    cause: meshworm_protocol::ResetCause::BrownOut,
                }));
                self.frame(seq, &body);
            }
            0xc0..=0xef => self.clock += timeout.max(Duration::from_micros(1)),
            0xf0..=0xf7 => return Err(TransportError::Disconnected("fuzz: unplugged".into())),
            _ => {
                return Err(TransportError::Io(std::io::Error::other("fuzz: i/o error")));
            }
        }
        Ok(true)
    }

    /// The host sent bytes: note its requests; answer `Hello` and `GetProvisioning` at once.
    fn host_bytes(&mut self, bytes: &[u8]) {
        let decoder = self.decoder.get_or_insert_with(Decoder::new);
        let mut requests = Vec::new();
        for &byte in bytes {
            if let Some(Ok(envelope)) = decoder.push::<Request>(byte) {
                requests.push(envelope);
            }
        }
        for envelope in requests {
            self.requests += 1;
            self.last_seq = envelope.seq;
            match envelope.body {
                Request::Hello(_) => self.frame(envelope.seq, &Uplink::HelloReply(board_info())),
                Request::GetProvisioning => {
                    self.frame(envelope.seq, &Uplink::Provisioning(provisioning()));
                }
                _ => {}
            }
        }
    }
}

/// The transport onto the scripted board.
#[derive(Debug, Clone)]
struct Scripted(Arc<Mutex<Board>>);

impl Scripted {
    fn board(&self) -> std::sync::MutexGuard<'_, Board> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

impl Transport for Scripted {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let mut board = self.board();
        if board.script.is_empty() && board.pending.is_empty() {
            return Err(TransportError::Disconnected("fuzz: script used up".into()));
        }
        board.host_bytes(bytes);
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let mut board = self.board();
        loop {
            if !board.pending.is_empty() {
                let n = buf.len().min(board.pending.len()).min(61);
                for (slot, byte) in buf.iter_mut().zip(board.pending.drain(..n)) {
                    *slot = byte;
                }
                return Ok(n);
            }
            let before = board.clock;
            if !board.step(timeout)? {
                return Err(TransportError::Disconnected("fuzz: script used up".into()));
            }
            if board.clock != before {
                return Ok(0);
            }
        }
    }

    fn now(&self) -> Duration {
        self.board().clock
    }

    fn reopen(&mut self) -> Result<(), TransportError> {
        let board = self.board();
        if board.script.is_empty() {
            Err(TransportError::Disconnected("fuzz: script used up".into()))
        } else {
            Ok(())
        }
    }

    fn clock(&self) -> Clock {
        Clock::Virtual
    }
}

/// What one run did (for the property test's statistics).
#[derive(Debug, Default, Clone, Copy)]
pub struct Summary {
    /// Calls made.
    pub calls: u32,
    /// Calls that returned `Ok`.
    pub ok: u32,
    /// Whether the session opened at all.
    pub opened: bool,
}

/// Runs the client against the script in `data` (its first byte chooses the options).
///
/// # Errors
/// A violated invariant (the fuzz target panics on it).
pub fn run(data: &[u8]) -> Result<Summary, String> {
    let Some((&flags, script)) = data.split_first() else {
        return Ok(Summary::default());
    };
    let board = Scripted(Arc::new(Mutex::new(Board {
        script: script.iter().copied().collect(),
        ..Board::default()
    })));
    // bit 0: reconnect policy; bit 1: through a (fault-free) FaultyLink; bits 2‥4: retries
    let retries = u32::from(flags >> 2 & 0x07);
    let transport: Box<dyn Transport> = if flags & 0x02 != 0 {
        Box::new(FaultyLink::new(board.clone(), FaultConfig::default(), 1))
    } else {
        Box::new(board.clone())
    };
    let mut builder = Meshworm::builder()
        .transport(transport)
        .timeout(Duration::from_millis(20))
        .retries(retries)
        .telemetry_capacity(16)
        .event_capacity(16);
    if flags & 0x01 != 0 {
        builder = builder.reconnect(ReconnectPolicy {
            give_up_after: Duration::from_millis(200),
            retry_every: Duration::from_millis(50),
            ..ReconnectPolicy::default()
        });
    }
    let mut summary = Summary::default();
    let client = match builder.open() {
        Ok(client) => client,
        // any typed error is fine; a panic or hang is not
        Err(error) => {
            let _ = error.to_string();
            return Ok(summary);
        }
    };
    summary.opened = true;
    let mut taken = 0u64;
    for i in 0..400u32 {
        if board.board().script.is_empty() && board.board().pending.is_empty() {
            break;
        }
        summary.calls += 1;
        let result: Result<(), Error> = match i % 12 {
            0 => client.heartbeat(),
            1 => client.read_sensors(0, 3).map(|_| ()),
            2 => client.counters().map(|_| ()),
            3 => client.sleep(Duration::from_millis(30)),
            4 => client.poll(),
            5 => client
                .wait_event(Duration::from_millis(25), |_| true)
                .map(|_| ()),
            6 => client.get_limits().map(|_| ()),
            7 => client.pulse(1, Duration::from_millis(10), Duty::FULL),
            8 => client.boot_info().map(|_| ()),
            9 => client.set_limits(&board_info().limits).map(|_| ()),
            10 => client
                .request(&Request::Subscribe(meshworm_protocol::Subscription {
                    period_ms: 10,
                    sensors: meshworm_protocol::SensorWindow { first: 0, count: 2 },
                    channels_first: 0,
                }))
                .map(|_| ()),
            _ => {
                if flags & 0x01 == 0 && client.session() != meshworm_driver::SessionState::Open {
                    client.reconnect().map(|_| ()).map_err(Error::from)
                } else {
                    Ok(())
                }
            }
        };
        match result {
            Ok(()) => summary.ok += 1,
            Err(error) => {
                let text = error.to_string();
                if text.is_empty() {
                    return Err(format!("an error without a message: {error:?}"));
                }
            }
        }
        let _ = client.take_events();
        for item in client.take_telemetry_marked() {
            if let TelemetryItem::Frame(_) = item {
                taken += 1;
            }
        }
    }
    let stats = client.stats();
    if stats.replies > stats.requests {
        return Err(format!("more replies than requests: {stats:?}"));
    }
    if stats.retries > stats.frames_sent {
        return Err(format!("more resends than frames sent: {stats:?}"));
    }
    if taken > client.telemetry_received() {
        return Err(format!(
            "{taken} telemetry frames taken, {} received",
            client.telemetry_received()
        ));
    }
    drop(client);
    Ok(summary)
}
