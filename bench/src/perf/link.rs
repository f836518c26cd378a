//! Link cost: request/reply round trips per second between the driver and the emulator over
//! the in-process link and over a PTY, against a raw PTY echo of the same frame sizes in the
//! same run; and the round-trip latency on a paced 115200-baud line against the wire time of
//! the two frames.

use std::io::{ErrorKind, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, anyhow, bail};
use meshworm_driver::{Meshworm, SerialTransport, SimTransport, Transport, TransportError};
use meshworm_protocol::{Request, SensorWindow};
use meshworm_sim::scene::Scene;
use meshworm_sim::serve::{PtyServer, ServeOptions};
use meshworm_sim::{Sim, shared};
use serde::{Deserialize, Serialize};
use serialport::{SerialPort, TTYPort};

/// UART bits per byte (8N1).
const BITS_PER_BYTE: f64 = 10.0;

/// The emulated line rate of the paced measurements.
pub const PACED_BAUD: u32 = 115_200;

/// Byte counters shared between a [`Counting`] transport and the measurement.
#[derive(Debug, Default)]
struct ByteCount {
    sent: AtomicU64,
    received: AtomicU64,
}

/// A transport wrapper that counts the bytes each way (frame sizes of the exchange).
struct Counting<T> {
    inner: T,
    count: Arc<ByteCount>,
}

impl<T: Transport> Transport for Counting<T> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.count
            .sent
            .fetch_add(bytes.len() as u64, Ordering::Relaxed);
        self.inner.send(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let n = self.inner.recv(buf, timeout)?;
        self.count.received.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
    fn reopen(&mut self) -> Result<(), TransportError> {
        self.inner.reopen()
    }
    fn clock(&self) -> meshworm_driver::Clock {
        self.inner.clock()
    }
}

/// Round trips of one request kind over one link.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RoundTrips {
    /// Which link (`in-process`, `pty`, `pty-echo`).
    pub link: String,
    /// The request (reply) exchanged.
    pub exchange: String,
    /// Round trips timed.
    pub count: u64,
    /// Request frame bytes (delimiter included).
    pub request_bytes: f64,
    /// Reply frame bytes (delimiter included).
    pub reply_bytes: f64,
    /// Wall-clock round trips per second.
    pub per_second: f64,
    /// Mean wall-clock time of one round trip (µs).
    pub mean_us: f64,
    /// Virtual time one round trip takes on the emulator (in-process only; ms).
    pub virtual_ms: Option<f64>,
}

/// Round-trip latency on a paced line against the wire time of its two frames.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PacedLatency {
    /// Which link (`in-process (virtual time)` or `pty (wall time)`).
    pub link: String,
    /// The request (reply) exchanged.
    pub exchange: String,
    /// Request frame bytes.
    pub request_bytes: f64,
    /// Reply frame bytes.
    pub reply_bytes: f64,
    /// Wire time of both frames at [`PACED_BAUD`] (ms).
    pub wire_ms: f64,
    /// Mean measured round-trip latency (ms).
    pub latency_ms: f64,
    /// `latency_ms / wire_ms` (goal ≤ 1.1).
    pub ratio: f64,
}

/// The exchanges measured: a small request with an empty reply, and one with a long reply.
fn exchanges() -> Vec<(&'static str, Request)> {
    vec![
        ("Heartbeat (Ack)", Request::Heartbeat),
        (
            "ReadSensors 5 (Sensors)",
            Request::ReadSensors(SensorWindow { first: 0, count: 5 }),
        ),
        ("GetCounters (Counters)", Request::GetCounters),
    ]
}

/// Opens a driver session over `transport` without the background heartbeat thread (every
/// exchange here feeds the watchdog anyway).
fn open<T: Transport + 'static>(transport: T) -> Result<Meshworm<Counting<T>>> {
    let count = Arc::new(ByteCount::default());
    Meshworm::builder()
        .transport(Counting {
            inner: transport,
            count,
        })
        .background_heartbeat(false)
        .open()
        .context("no driver session")
}

/// Times `count` round trips of `request`; returns (wall, virtual, request bytes, reply bytes)
/// per round trip.
fn time_exchange<T: Transport + 'static>(
    board: &Meshworm<Counting<T>>,
    request: &Request,
    count: u64,
) -> Result<(Duration, Duration, f64, f64)> {
    // warm up, then zero the counters
    for _ in 0..count.min(20) {
        board.request(request).context("warm-up request")?;
    }
    let (sent0, received0) = board.with_transport(|t| {
        (
            t.count.sent.load(Ordering::Relaxed),
            t.count.received.load(Ordering::Relaxed),
        )
    });
    let virtual0 = board.now();
    let wall = Instant::now();
    for _ in 0..count {
        board.request(request).context("request")?;
    }
    let wall = wall.elapsed();
    let virtual_elapsed = board.now().saturating_sub(virtual0);
    let (sent, received) = board.with_transport(|t| {
        (
            t.count.sent.load(Ordering::Relaxed) - sent0,
            t.count.received.load(Ordering::Relaxed) - received0,
        )
    });
    let n = count.max(1) as f64;
    Ok((wall, virtual_elapsed, sent as f64 / n, received as f64 / n))
}

fn round_trips(
    link: &str,
    exchange: &str,
    count: u64,
    wall: Duration,
    request_bytes: f64,
    reply_bytes: f64,
) -> RoundTrips {
    let secs = wall.as_secs_f64().max(1e-9);
    RoundTrips {
        link: link.to_string(),
        exchange: exchange.to_string(),
        count,
        request_bytes,
        reply_bytes,
        per_second: count as f64 / secs,
        mean_us: secs * 1e6 / count.max(1) as f64,
        virtual_ms: None,
    }
}

/// Driver ↔ emulator over the in-process link (unpaced scene), wall-clock rate.
///
/// # Errors
/// The emulator could not be built or did not answer.
pub fn in_process(scene: &Scene, seed: u64, count: u64) -> Result<Vec<RoundTrips>> {
    let mut scene = scene.clone();
    scene.board.baud = None;
    let sim = shared(Sim::new(&scene, seed).context("cannot build the emulator")?);
    let board = open(SimTransport::from_sim(sim))?;
    let mut out = Vec::new();
    for (name, request) in exchanges() {
        let (wall, virt, req, rep) = time_exchange(&board, &request, count)?;
        let mut r = round_trips("in-process", name, count, wall, req, rep);
        r.virtual_ms = Some(virt.as_secs_f64() * 1e3 / count.max(1) as f64);
        out.push(r);
    }
    Ok(out)
}

/// Runs `f` with the sim's PTY server serving `scene` on a helper thread (`baud` `None` =
/// unpaced), and stops it afterwards.
fn with_pty_server<R>(
    scene: &Scene,
    seed: u64,
    baud: Option<u32>,
    speed: f64,
    f: impl FnOnce(&str) -> Result<R>,
) -> Result<R> {
    let mut scene = scene.clone();
    scene.board.baud = baud;
    let options = ServeOptions {
        seed,
        speed,
        baud,
        duration: None,
    };
    let mut server = PtyServer::open(&scene, &options).context("cannot start the PTY server")?;
    let path = server.path().to_string();
    let stop = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let worker = scope.spawn(|| server.run(&stop));
        let result = f(&path);
        stop.store(true, Ordering::Relaxed);
        let served = worker
            .join()
            .map_err(|_| anyhow!("the PTY server thread panicked"))?;
        served.context("the PTY server failed")?;
        result
    })
}

/// Driver (`SerialTransport`) ↔ the sim's PTY server (unpaced: no baud) against the raw PTY
/// echo of the same frame sizes, measured *interleaved* in `blocks` alternating blocks of
/// `count / blocks` round trips so that both see the same machine load; each side's rate is
/// that of its fastest block (the least disturbed by other processes). The server's virtual time runs `speed` × the wall clock
/// (1 = `meshworm-bench serve`'s default; a higher speed shortens the wait for the firmware's
/// next 1 ms tick). Returns the driver rows and the echo rows.
///
/// # Errors
/// No PTY, the emulator did not answer, or the echo stalled.
pub fn pty_against_echo(
    scene: &Scene,
    seed: u64,
    count: u64,
    speed: f64,
    blocks: u64,
) -> Result<(Vec<RoundTrips>, Vec<RoundTrips>)> {
    let link = if speed == 1.0 {
        "pty".to_string()
    } else {
        format!("pty (server {speed}x)")
    };
    let echo_link = if speed == 1.0 {
        "pty-echo".to_string()
    } else {
        format!("pty-echo (paired with {speed}x)")
    };
    with_pty_server(scene, seed, None, speed, |path| {
        let transport = SerialTransport::open(path, PACED_BAUD)
            .map_err(|e| anyhow!("cannot open {path}: {e}"))?;
        let board = open(transport)?;
        let mut driver_rows = Vec::new();
        let mut echo_rows = Vec::new();
        let blocks = blocks.max(1);
        let per_block = (count / blocks).max(1);
        for (name, request) in exchanges() {
            // the frame sizes of this exchange, from a short untimed run
            let (_, _, req, rep) = time_exchange(&board, &request, 20)?;
            let mut echo = Echo::open(req.round() as usize, rep.round() as usize)?;
            echo.time(per_block.min(20))?;
            // the least-disturbed block of each side (minimum wall time) is what is compared
            let (mut driver_wall, mut echo_wall) = (Duration::MAX, Duration::MAX);
            let (mut req_sum, mut rep_sum) = (0.0, 0.0);
            for _ in 0..blocks {
                let (wall, _, req, rep) = time_exchange(&board, &request, per_block)?;
                driver_wall = driver_wall.min(wall);
                req_sum += req;
                rep_sum += rep;
                echo_wall = echo_wall.min(echo.time(per_block)?);
            }
            let n = per_block;
            let (req, rep) = (req_sum / blocks as f64, rep_sum / blocks as f64);
            driver_rows.push(round_trips(&link, name, n, driver_wall, req, rep));
            echo_rows.push(round_trips(
                &echo_link,
                name,
                n,
                echo_wall,
                echo.request.len() as f64,
                echo.reply_len as f64,
            ));
        }
        Ok((driver_rows, echo_rows))
    })
}

/// The raw PTY echo: `TTYPort::pair()`, a thread on the master answering every request-sized
/// frame with a reply-sized frame; round trips are timed on the slave, opened by path with
/// `serialport` as the driver opens it.
struct Echo {
    host: Box<dyn SerialPort>,
    request: Vec<u8>,
    reply_len: usize,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    // kept open so the master never sees EIO
    _slave: TTYPort,
}

impl Echo {
    fn open(request_bytes: usize, reply_bytes: usize) -> Result<Echo> {
        let (mut master, slave) = TTYPort::pair().context("cannot create a pseudo-terminal")?;
        let path = slave.name().context("the pseudo-terminal has no path")?;
        let host = serialport::new(&path, PACED_BAUD)
            .timeout(Duration::from_millis(500))
            .open()
            .with_context(|| format!("cannot open {path}"))?;
        master
            .set_timeout(Duration::from_millis(20))
            .context("pty timeout")?;
        let reply = frame_of(reply_bytes);
        let stop = Arc::new(AtomicBool::new(false));
        let thread_stop = Arc::clone(&stop);
        let thread = std::thread::spawn(move || echo_loop(&mut master, &reply, &thread_stop));
        Ok(Echo {
            host,
            request: frame_of(request_bytes),
            reply_len: reply_bytes.max(1),
            stop,
            thread: Some(thread),
            _slave: slave,
        })
    }

    /// Times `count` round trips.
    fn time(&mut self, count: u64) -> Result<Duration> {
        let mut buf = [0u8; 256];
        let start = Instant::now();
        for _ in 0..count {
            self.host.write_all(&self.request).context("echo write")?;
            loop {
                let n = match self.host.read(&mut buf) {
                    Ok(n) => n,
                    Err(e) if e.kind() == ErrorKind::Interrupted => 0,
                    Err(e) => bail!("echo read: {e}"),
                };
                if buf[..n].contains(&0) {
                    break;
                }
            }
        }
        Ok(start.elapsed())
    }
}

impl Drop for Echo {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// `len` bytes of non-zero filler ending in the `0x00` delimiter.
fn frame_of(len: usize) -> Vec<u8> {
    let mut frame = vec![0x55u8; len.max(1)];
    if let Some(last) = frame.last_mut() {
        *last = 0;
    }
    frame
}

/// Answers every delimited frame read from `master` with `reply` until `stop`.
fn echo_loop(master: &mut TTYPort, reply: &[u8], stop: &AtomicBool) {
    let mut buf = [0u8; 256];
    while !stop.load(Ordering::Relaxed) {
        match master.read(&mut buf) {
            Ok(n) if n > 0 => {
                let frames = buf[..n].iter().filter(|&&b| b == 0).count();
                for _ in 0..frames {
                    if master.write_all(reply).is_err() {
                        return;
                    }
                }
            }
            Ok(_) => {}
            Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::Interrupted => {}
            Err(_) => return,
        }
    }
}

/// Round-trip latency on the emulator's paced 115200-baud line, in virtual time over the
/// in-process link (deterministic), against the wire time of the two frames.
///
/// # Errors
/// The emulator could not be built or did not answer.
pub fn paced_in_process(scene: &Scene, seed: u64, count: u64) -> Result<Vec<PacedLatency>> {
    let mut scene = scene.clone();
    scene.board.baud = Some(PACED_BAUD);
    let sim = shared(Sim::new(&scene, seed).context("cannot build the emulator")?);
    let board = open(SimTransport::from_sim(sim))?;
    let mut out = Vec::new();
    for (name, request) in exchanges() {
        let (_, virt, req, rep) = time_exchange(&board, &request, count)?;
        let latency = virt.as_secs_f64() / count.max(1) as f64;
        out.push(paced("in-process (virtual time)", name, req, rep, latency));
    }
    Ok(out)
}

/// Round-trip latency through the sim's PTY server pacing 115200 baud at real-time speed, in
/// wall time, against the wire time of the two frames.
///
/// # Errors
/// No PTY, or the emulator did not answer.
pub fn paced_pty(scene: &Scene, seed: u64, count: u64) -> Result<Vec<PacedLatency>> {
    with_pty_server(scene, seed, Some(PACED_BAUD), 1.0, |path| {
        let transport = SerialTransport::open(path, PACED_BAUD)
            .map_err(|e| anyhow!("cannot open {path}: {e}"))?;
        let board = open(transport)?;
        let mut out = Vec::new();
        for (name, request) in exchanges() {
            let (wall, _, req, rep) = time_exchange(&board, &request, count)?;
            let latency = wall.as_secs_f64() / count.max(1) as f64;
            out.push(paced("pty (wall time)", name, req, rep, latency));
        }
        Ok(out)
    })
}

fn paced(link: &str, exchange: &str, req: f64, rep: f64, latency_s: f64) -> PacedLatency {
    let wire_s = (req + rep) * BITS_PER_BYTE / f64::from(PACED_BAUD);
    PacedLatency {
        link: link.to_string(),
        exchange: exchange.to_string(),
        request_bytes: req,
        reply_bytes: rep,
        wire_ms: wire_s * 1e3,
        latency_ms: latency_s * 1e3,
        ratio: latency_s / wire_s.max(1e-12),
    }
}
