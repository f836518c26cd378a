//! [`FaultyLink`]: seeded fault injection around any [`Transport`].
//!
//! Like smoltcp's `FaultInjector`, the link sits between the client and a real transport and
//! damages the byte stream on purpose: bit flips per byte, dropped / duplicated / delayed
//! frames (a *frame* is the bytes up to and including a `0x00` delimiter), dropped / duplicated
//! bytes, and a link cut that can be repaired. One seed (ChaCha8) drives every random choice,
//! so a failing run is replayed exactly from the seed it printed.
//!
//! A [`FaultHandle`] (cloned out before the link is moved into a client) changes the fault
//! rates, cuts and repairs the link and reads the [`FaultStats`] while the client runs.
//!
//! ```
//! use std::time::Duration;
//! use meshworm_driver::{FaultConfig, FaultyLink, Transport};
//! # use meshworm_driver::{TransportError};
//! # #[derive(Default)] struct Sink(Vec<u8>, Duration);
//! # impl Transport for Sink {
//! #     fn send(&mut self, b: &[u8]) -> Result<(), TransportError> { self.0.extend(b); Ok(()) }
//! #     fn recv(&mut self, _: &mut [u8], t: Duration) -> Result<usize, TransportError> { self.1 += t; Ok(0) }
//! #     fn now(&self) -> Duration { self.1 }
//! #     fn reopen(&mut self) -> Result<(), TransportError> { Ok(()) }
//! # }
//! let config = FaultConfig { drop_frame: 1.0, ..FaultConfig::default() };
//! let mut link = FaultyLink::new(Sink::default(), config, 42);
//! let handle = link.handle();
//! link.send(&[1, 2, 3, 0]).unwrap(); // one frame, always dropped
//! assert_eq!(handle.stats().frames_dropped, 1);
//! handle.cut();
//! assert!(link.send(&[1, 0]).is_err());
//! handle.repair();
//! assert!(link.send(&[1, 0]).is_ok());
//! ```

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::transport::{Clock, Transport, TransportError};

/// Which way faults are injected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FaultDirections {
    /// Host → board and board → host.
    #[default]
    Both,
    /// Host → board only.
    ToBoard,
    /// Board → host only.
    ToHost,
}

/// Fault rates (probabilities in `[0, 1]`; out-of-range values are clamped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultConfig {
    /// Probability per byte that one random bit of it is flipped.
    pub bit_flip_per_byte: f64,
    /// Probability per frame that it is dropped whole.
    pub drop_frame: f64,
    /// Probability per frame that it is delivered twice.
    pub duplicate_frame: f64,
    /// Probability per frame that it is held back for [`FaultConfig::delay`].
    pub delay_frame: f64,
    /// How long a delayed frame is held (transport time).
    pub delay: Duration,
    /// Probability per byte that it is dropped.
    pub drop_byte: f64,
    /// Probability per byte that it is delivered twice.
    pub duplicate_byte: f64,
    /// Which directions are damaged.
    pub directions: FaultDirections,
}

impl Default for FaultConfig {
    /// No faults at all.
    fn default() -> Self {
        FaultConfig {
            bit_flip_per_byte: 0.0,
            drop_frame: 0.0,
            duplicate_frame: 0.0,
            delay_frame: 0.0,
            delay: Duration::from_millis(50),
            drop_byte: 0.0,
            duplicate_byte: 0.0,
            directions: FaultDirections::Both,
        }
    }
}

/// How a cut link behaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CutMode {
    /// Like an unplugged USB adapter: `send`, `recv` and `reopen` fail with
    /// [`TransportError::Disconnected`] until [`FaultHandle::repair`] (or the time given to
    /// [`FaultHandle::cut_until`]); `recv` first waits out its timeout, so the target's time
    /// runs on (on a virtual clock it would otherwise stand still), and its bytes are lost.
    #[default]
    Unplugged,
    /// Like a broken wire: sends vanish, `recv` waits out its timeout (so a virtual-time target
    /// keeps running, and its watchdog fires) and returns `Ok(0)`.
    Silent,
}

/// Counters of the faults injected so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// Complete frames seen host → board.
    pub frames_to_board: u64,
    /// Complete frames seen board → host.
    pub frames_to_host: u64,
    /// Bits flipped.
    pub bits_flipped: u64,
    /// Frames dropped.
    pub frames_dropped: u64,
    /// Frames duplicated.
    pub frames_duplicated: u64,
    /// Frames delayed.
    pub frames_delayed: u64,
    /// Bytes dropped.
    pub bytes_dropped: u64,
    /// Bytes duplicated.
    pub bytes_duplicated: u64,
    /// Times the link was cut.
    pub cuts: u64,
    /// Bytes lost because the link was cut (both directions).
    pub bytes_lost_to_cut: u64,
}

impl FaultStats {
    /// Total faults injected (every counter except the frame counts).
    pub fn total(&self) -> u64 {
        self.bits_flipped
            + self.frames_dropped
            + self.frames_duplicated
            + self.frames_delayed
            + self.bytes_dropped
            + self.bytes_duplicated
            + self.cuts
    }
}

impl std::fmt::Display for FaultStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "frames to board {}, to host {}; bits flipped {}, frames dropped {}, duplicated {}, delayed {}; \
             bytes dropped {}, duplicated {}; cuts {} ({} bytes lost)",
            self.frames_to_board,
            self.frames_to_host,
            self.bits_flipped,
            self.frames_dropped,
            self.frames_duplicated,
            self.frames_delayed,
            self.bytes_dropped,
            self.bytes_duplicated,
            self.cuts,
            self.bytes_lost_to_cut
        )
    }
}

#[derive(Debug)]
struct Control {
    config: FaultConfig,
    cut: Option<CutMode>,
    /// Transport time at which a cut repairs itself ([`FaultHandle::cut_until`]).
    repair_at: Option<Duration>,
    stats: FaultStats,
}

/// Shared control of a [`FaultyLink`]: rates, cut/repair, statistics.
#[derive(Debug, Clone)]
pub struct FaultHandle {
    control: Arc<Mutex<Control>>,
    seed: u64,
}

impl FaultHandle {
    fn lock(&self) -> MutexGuard<'_, Control> {
        self.control
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The seed the link's random generator was started from.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Counters of faults injected so far.
    pub fn stats(&self) -> FaultStats {
        self.lock().stats
    }

    /// The fault rates in force.
    pub fn config(&self) -> FaultConfig {
        self.lock().config
    }

    /// Replaces the fault rates.
    pub fn set_config(&self, config: FaultConfig) {
        self.lock().config = config;
    }

    /// Cuts the link like an unplugged adapter ([`CutMode::Unplugged`]).
    pub fn cut(&self) {
        self.cut_with(CutMode::Unplugged);
    }

    /// Cuts the link in the given mode.
    pub fn cut_with(&self, mode: CutMode) {
        let mut control = self.lock();
        if control.cut.is_none() {
            control.stats.cuts += 1;
        }
        control.cut = Some(mode);
        control.repair_at = None;
    }

    /// Cuts the link in the given mode until the transport's clock reaches `at`, when it
    /// repairs itself (e.g. a USB adapter that re-enumerates after a while, in virtual time
    /// where no other thread could repair it).
    ///
    /// ```
    /// use std::time::Duration;
    /// use meshworm_driver::{CutMode, FaultConfig, FaultyLink, Transport};
    /// # use meshworm_driver::TransportError;
    /// # #[derive(Default)] struct Idle(Duration);
    /// # impl Transport for Idle {
    /// #     fn send(&mut self, _: &[u8]) -> Result<(), TransportError> { Ok(()) }
    /// #     fn recv(&mut self, _: &mut [u8], t: Duration) -> Result<usize, TransportError> { self.0 += t; Ok(0) }
    /// #     fn now(&self) -> Duration { self.0 }
    /// #     fn reopen(&mut self) -> Result<(), TransportError> { Ok(()) }
    /// # }
    /// let mut link = FaultyLink::new(Idle::default(), FaultConfig::default(), 1);
    /// link.handle().cut_until(CutMode::Unplugged, Duration::from_millis(100));
    /// assert!(link.send(&[1, 0]).is_err());
    /// // an unplugged link still lets the board's time run (and loses what it says)
    /// let mut buf = [0u8; 8];
    /// assert!(link.recv(&mut buf, Duration::from_millis(150)).is_err());
    /// assert!(link.reopen().is_ok(), "repaired at 100 ms");
    /// assert!(link.send(&[1, 0]).is_ok());
    /// ```
    pub fn cut_until(&self, mode: CutMode, at: Duration) {
        self.cut_with(mode);
        self.lock().repair_at = Some(at);
    }

    /// Repairs a cut link.
    pub fn repair(&self) {
        let mut control = self.lock();
        control.cut = None;
        control.repair_at = None;
    }

    /// Whether the link is cut now.
    pub fn is_cut(&self) -> bool {
        self.lock().cut.is_some()
    }
}

/// A frame held back until a transport time.
#[derive(Debug)]
struct Delayed {
    release: Duration,
    bytes: Vec<u8>,
}

/// A transport wrapper that injects seeded faults (see the [module docs](self)).
pub struct FaultyLink<T: Transport> {
    inner: T,
    rng: ChaCha8Rng,
    handle: FaultHandle,
    tx_partial: Vec<u8>,
    tx_delayed: VecDeque<Delayed>,
    rx_partial: Vec<u8>,
    rx_delayed: VecDeque<Delayed>,
    rx_ready: VecDeque<u8>,
}

impl<T: Transport> std::fmt::Debug for FaultyLink<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaultyLink")
            .field("handle", &self.handle)
            .finish_non_exhaustive()
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Way {
    ToBoard,
    ToHost,
}

impl<T: Transport> FaultyLink<T> {
    /// Wraps `inner`, damaging it at `config`'s rates, every random choice drawn from a ChaCha8
    /// generator seeded with `seed`.
    pub fn new(inner: T, config: FaultConfig, seed: u64) -> FaultyLink<T> {
        FaultyLink {
            inner,
            rng: ChaCha8Rng::seed_from_u64(seed),
            handle: FaultHandle {
                control: Arc::new(Mutex::new(Control {
                    config,
                    cut: None,
                    repair_at: None,
                    stats: FaultStats::default(),
                })),
                seed,
            },
            tx_partial: Vec::new(),
            tx_delayed: VecDeque::new(),
            rx_partial: Vec::new(),
            rx_delayed: VecDeque::new(),
            rx_ready: VecDeque::new(),
        }
    }

    /// A handle to change rates, cut/repair and read statistics from elsewhere.
    pub fn handle(&self) -> FaultHandle {
        self.handle.clone()
    }

    /// The wrapped transport.
    pub fn inner(&self) -> &T {
        &self.inner
    }

    /// The wrapped transport, mutably.
    pub fn inner_mut(&mut self) -> &mut T {
        &mut self.inner
    }

    /// Unwraps the link (frames still held back are lost).
    pub fn into_inner(self) -> T {
        self.inner
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.gen_bool(p.clamp(0.0, 1.0))
    }

    /// Applies the faults to one complete frame; returns the copies to deliver now and the
    /// copies to hold back (with their release time).
    fn damage(&mut self, way: Way, frame: Vec<u8>) -> (Vec<Vec<u8>>, Option<Vec<u8>>) {
        let (config, stats_way) = {
            let mut control = self.handle.lock();
            match way {
                Way::ToBoard => control.stats.frames_to_board += 1,
                Way::ToHost => control.stats.frames_to_host += 1,
            }
            (control.config, control.config.directions)
        };
        let applies = matches!(
            (stats_way, way),
            (FaultDirections::Both, _)
                | (FaultDirections::ToBoard, Way::ToBoard)
                | (FaultDirections::ToHost, Way::ToHost)
        );
        if !applies {
            return (vec![frame], None);
        }
        let mut stats = FaultStats::default();
        let result = if self.chance(config.drop_frame) {
            stats.frames_dropped += 1;
            (Vec::new(), None)
        } else {
            let mut bytes = Vec::with_capacity(frame.len() + 2);
            for &byte in &frame {
                if self.chance(config.drop_byte) {
                    stats.bytes_dropped += 1;
                    continue;
                }
                let mut byte = byte;
                if self.chance(config.bit_flip_per_byte) {
                    byte ^= 1 << self.rng.gen_range(0..8u32);
                    stats.bits_flipped += 1;
                }
                bytes.push(byte);
                if self.chance(config.duplicate_byte) {
                    stats.bytes_duplicated += 1;
                    bytes.push(byte);
                }
            }
            let copies = if self.chance(config.duplicate_frame) {
                stats.frames_duplicated += 1;
                vec![bytes.clone(), bytes]
            } else {
                vec![bytes]
            };
            if self.chance(config.delay_frame) {
                stats.frames_delayed += 1;
                (Vec::new(), Some(copies.concat()))
            } else {
                (copies, None)
            }
        };
        let mut control = self.handle.lock();
        let total = &mut control.stats;
        total.frames_dropped += stats.frames_dropped;
        total.bytes_dropped += stats.bytes_dropped;
        total.bits_flipped += stats.bits_flipped;
        total.bytes_duplicated += stats.bytes_duplicated;
        total.frames_duplicated += stats.frames_duplicated;
        total.frames_delayed += stats.frames_delayed;
        result
    }

    /// The cut in force now (a cut whose repair time has come is repaired here).
    fn cut_mode(&self) -> Option<CutMode> {
        let now = self.inner.now();
        let mut control = self.handle.lock();
        if control.repair_at.is_some_and(|at| now >= at) {
            control.cut = None;
            control.repair_at = None;
        }
        control.cut
    }

    fn lost_to_cut(&self, bytes: usize) {
        self.handle.lock().stats.bytes_lost_to_cut += bytes as u64;
    }

    /// Sends delayed host → board frames whose time has come.
    fn release_tx(&mut self) -> Result<(), TransportError> {
        let now = self.inner.now();
        while self.tx_delayed.front().is_some_and(|d| d.release <= now) {
            if let Some(frame) = self.tx_delayed.pop_front() {
                self.inner.send(&frame.bytes)?;
            }
        }
        Ok(())
    }

    /// Moves delayed board → host frames whose time has come to the ready queue.
    fn release_rx(&mut self) {
        let now = self.inner.now();
        while self.rx_delayed.front().is_some_and(|d| d.release <= now) {
            if let Some(frame) = self.rx_delayed.pop_front() {
                self.rx_ready.extend(frame.bytes);
            }
        }
    }

    fn take_ready(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.rx_ready.len());
        for (slot, byte) in buf.iter_mut().zip(self.rx_ready.drain(..n)) {
            *slot = byte;
        }
        n
    }
}

impl<T: Transport> Transport for FaultyLink<T> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        match self.cut_mode() {
            Some(CutMode::Unplugged) => {
                self.lost_to_cut(bytes.len());
                return Err(TransportError::Disconnected(
                    "link cut (fault injector)".into(),
                ));
            }
            Some(CutMode::Silent) => {
                self.lost_to_cut(bytes.len());
                return Ok(());
            }
            None => {}
        }
        self.release_tx()?;
        let mut out = Vec::new();
        for &byte in bytes {
            self.tx_partial.push(byte);
            if byte == 0x00 {
                let frame = std::mem::take(&mut self.tx_partial);
                let (now, later) = self.damage(Way::ToBoard, frame);
                for copy in now {
                    out.extend(copy);
                }
                if let Some(bytes) = later {
                    let release = self.inner.now() + self.handle.lock().config.delay;
                    self.tx_delayed.push_back(Delayed { release, bytes });
                }
            }
        }
        if out.is_empty() {
            Ok(())
        } else {
            self.inner.send(&out)
        }
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let start = self.inner.now();
        let deadline = start + timeout;
        let mut scratch = [0u8; 256];
        loop {
            match self.cut_mode() {
                Some(CutMode::Unplugged) => {
                    // the board runs on while unplugged (on a virtual clock its time passes
                    // only here); whatever it says is lost
                    while self.inner.now() < deadline {
                        let left = deadline.saturating_sub(self.inner.now());
                        let n = self.inner.recv(&mut scratch, left)?;
                        self.lost_to_cut(n);
                    }
                    return Err(TransportError::Disconnected(
                        "link cut (fault injector)".into(),
                    ));
                }
                Some(CutMode::Silent) => {
                    // Let the target's time run; whatever it says is lost.
                    let left = deadline.saturating_sub(self.inner.now());
                    let n = self.inner.recv(&mut scratch, left)?;
                    self.lost_to_cut(n);
                    if n == 0 || self.inner.now() >= deadline {
                        return Ok(0);
                    }
                    continue;
                }
                None => {}
            }
            self.release_tx()?;
            self.release_rx();
            if !self.rx_ready.is_empty() {
                return Ok(self.take_ready(buf));
            }
            let now = self.inner.now();
            if now >= deadline && now > start {
                return Ok(0);
            }
            // Wake up for the next held-back frame in either direction.
            let mut wait = deadline.saturating_sub(now);
            for delayed in self
                .rx_delayed
                .front()
                .into_iter()
                .chain(self.tx_delayed.front())
            {
                wait = wait.min(delayed.release.saturating_sub(now));
            }
            let n = self
                .inner
                .recv(&mut scratch, wait.max(Duration::from_micros(1)))?;
            for &byte in scratch.iter().take(n) {
                self.rx_partial.push(byte);
                if byte == 0x00 {
                    let frame = std::mem::take(&mut self.rx_partial);
                    let (ready, later) = self.damage(Way::ToHost, frame);
                    for copy in ready {
                        self.rx_ready.extend(copy);
                    }
                    if let Some(bytes) = later {
                        let release = self.inner.now() + self.handle.lock().config.delay;
                        self.rx_delayed.push_back(Delayed { release, bytes });
                    }
                }
            }
            if n == 0 && self.inner.now() >= deadline && self.rx_delayed.is_empty() {
                return Ok(0);
            }
        }
    }

    fn now(&self) -> Duration {
        self.inner.now()
    }

    fn reopen(&mut self) -> Result<(), TransportError> {
        if self.cut_mode() == Some(CutMode::Unplugged) {
            return Err(TransportError::Disconnected(
                "link cut (fault injector)".into(),
            ));
        }
        self.tx_partial.clear();
        self.rx_partial.clear();
        self.tx_delayed.clear();
        self.rx_delayed.clear();
        self.rx_ready.clear();
        self.inner.reopen()
    }

    fn clock(&self) -> Clock {
        self.inner.clock()
    }
}
