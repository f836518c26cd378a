//! A minimal protocol host on a [`SimPort`], for the `meshworm-sim` CLI, benchmarks and the
//! board's own tests (applications use `meshworm-driver`, which has retries, typed methods and
//! a real session; this is only what the emulator needs to drive itself).
//!
//! It frames requests, matches replies by sequence number, keeps the link watchdog fed while it
//! waits and collects events.
//!
//! ```
//! use std::time::Duration;
//! use meshworm_protocol::{Request, Uplink};
//! use meshworm_sim::{host::SimHost, scene::Scene, shared, Sim};
//!
//! let sim = shared(Sim::new(&Scene::builtin("pins-only")?, 0)?);
//! let mut host = SimHost::new(sim);
//! let info = host.hello()?;
//! assert_eq!(info.protocol_version, meshworm_protocol::PROTOCOL_VERSION);
//! assert_eq!(host.request(&Request::Heartbeat)?, Uplink::Ack);
//! host.sleep(Duration::from_secs(3))?; // heartbeats keep the watchdog quiet
//! assert!(host.events().iter().all(|e| !matches!(e, Uplink::WatchdogTripped(_))));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::time::Duration;

use meshworm_protocol::{
    BoardInfo, Counters, Decoder, Direction, Duty, Gait, Hello, PROTOCOL_VERSION,
    REQUEST_FRAME_MAX, Request, SCHEMA_HASH, UPLINK_FRAME_MAX, Uplink, encode_frame,
};

use crate::board::{GateStats, SimError};
use crate::link::{SharedSim, SimPort};
use crate::physics::Truth;

/// How long [`SimHost::request`] waits (virtual time) for a reply on an unpaced line; a paced
/// line adds the time of a few maximum-size frames at its baud.
pub const REPLY_TIMEOUT: Duration = Duration::from_millis(200);

/// Heartbeat interval of [`SimHost::sleep`] (well inside the default 1 s watchdog).
pub const HEARTBEAT_EVERY: Duration = Duration::from_millis(250);

/// Why a host exchange failed.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// The board did not answer within the reply timeout (virtual time).
    #[error("no reply to seq {seq} within {timeout:?}")]
    NoReply {
        /// The request's sequence number.
        seq: u16,
        /// How long the host waited.
        timeout: Duration,
    },
    /// The board answered Hello with something other than `HelloReply`.
    #[error("hello refused: {0:?}")]
    HelloRefused(Uplink),
    /// The board refused a request the caller needed (e.g. `StartGait`).
    #[error("request refused: {0:?}")]
    Refused(Uplink),
    /// The request could not be framed.
    #[error("cannot encode request: {0:?}")]
    Encode(meshworm_protocol::EncodeError),
    /// The board failed while advancing.
    #[error("board: {0}")]
    Sim(#[from] SimError),
}

/// A minimal host on the emulated board's UART.
#[derive(Debug)]
pub struct SimHost {
    port: SimPort,
    seq: u16,
    decoder: Decoder<UPLINK_FRAME_MAX>,
    events: Vec<Uplink>,
    bad_frames: u32,
    reply_timeout: Duration,
}

impl SimHost {
    /// A host on a port onto `sim`.
    pub fn new(sim: SharedSim) -> Self {
        Self::on_port(SimPort::new(sim))
    }

    /// A host on an existing port.
    pub fn on_port(port: SimPort) -> Self {
        let baud = crate::link::lock_sim(port.sim()).scene().board.baud;
        let line = baud.filter(|&b| b > 0).map_or(Duration::ZERO, |b| {
            // the request, a telemetry frame already on the wire, the reply, and slack
            let bytes = (REQUEST_FRAME_MAX + 3 * UPLINK_FRAME_MAX) as u64;
            Duration::from_nanos(bytes * 10 * 1_000_000_000 / u64::from(b))
        });
        Self {
            port,
            seq: 0,
            decoder: Decoder::new(),
            events: Vec::new(),
            bad_frames: 0,
            reply_timeout: REPLY_TIMEOUT + line,
        }
    }

    /// How long [`SimHost::request`] waits for a reply (virtual time).
    pub fn reply_timeout(&self) -> Duration {
        self.reply_timeout
    }

    /// The port.
    pub fn port(&mut self) -> &mut SimPort {
        &mut self.port
    }

    /// The shared board.
    pub fn sim(&self) -> &SharedSim {
        self.port.sim()
    }

    /// Events received so far (replies are not kept here).
    pub fn events(&self) -> &[Uplink] {
        &self.events
    }

    /// Frames that failed to decode so far.
    pub fn bad_frames(&self) -> u32 {
        self.bad_frames
    }

    /// Opens the session with this crate's protocol version and schema hash.
    ///
    /// # Errors
    /// No reply, or the board refused.
    pub fn hello(&mut self) -> Result<BoardInfo, HostError> {
        let hello = Request::Hello(Hello {
            protocol_version: PROTOCOL_VERSION,
            schema_hash: SCHEMA_HASH,
        });
        match self.request(&hello)? {
            Uplink::HelloReply(info) => Ok(info),
            other => Err(HostError::HelloRefused(other)),
        }
    }

    /// Sends `request` and waits for the reply echoing its sequence number.
    ///
    /// # Errors
    /// No reply within [`SimHost::reply_timeout`] (virtual), or the board failed.
    pub fn request(&mut self, request: &Request) -> Result<Uplink, HostError> {
        self.seq = self.seq.wrapping_add(1);
        let seq = self.seq;
        let mut frame = [0u8; REQUEST_FRAME_MAX];
        let n = encode_frame(seq, request, &mut frame).map_err(HostError::Encode)?;
        self.port.write(&frame[..n]);
        let timeout = self.reply_timeout;
        let deadline = self.port.now().saturating_add(timeout);
        loop {
            let now = self.port.now();
            if now >= deadline {
                return Err(HostError::NoReply { seq, timeout });
            }
            if let Some(reply) = self.pump(deadline - now, Some(seq))? {
                return Ok(reply);
            }
        }
    }

    /// Waits `duration` of virtual time, sending a heartbeat every [`HEARTBEAT_EVERY`] and
    /// collecting events.
    ///
    /// # Errors
    /// A heartbeat went unanswered, or the board failed.
    pub fn sleep(&mut self, duration: Duration) -> Result<(), HostError> {
        let end = self.port.now().saturating_add(duration);
        loop {
            let now = self.port.now();
            if now >= end {
                return Ok(());
            }
            let slice = (end - now).min(HEARTBEAT_EVERY);
            let slice_end = now + slice;
            while self.port.now() < slice_end {
                let left = slice_end - self.port.now();
                self.pump(left, None)?;
            }
            if self.port.now() < end {
                self.request(&Request::Heartbeat)?;
            }
        }
    }

    /// Reads for up to `timeout`; returns the reply to `want` if it came.
    fn pump(&mut self, timeout: Duration, want: Option<u16>) -> Result<Option<Uplink>, HostError> {
        let mut buf = [0u8; 256];
        let n = self.port.read(&mut buf, timeout)?;
        let mut found = None;
        for &byte in &buf[..n] {
            match self.decoder.push::<Uplink>(byte) {
                Some(Ok(envelope)) => {
                    if envelope.body.is_reply() {
                        if Some(envelope.seq) == want {
                            found = Some(envelope.body);
                        }
                    } else {
                        self.events.push(envelope.body);
                    }
                }
                Some(Err(_)) => self.bad_frames += 1,
                None => {}
            }
        }
        Ok(found)
    }
}

/// A gait of the paper's Fig. 9 run by [`run_gait`] and [`measure_rtf`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GaitKind {
    /// Short wave: N_w = 1, l_w = 1.
    Short,
    /// Long wave: N_w = 1, l_w = 2.
    Long,
}

/// The gait [`run_gait`] sends for `kind` on `scene`: one wave over all segments (at most 255),
/// full duty, 200 ms pulses, a 2.5 s period (the paper's drive) for up to 8 segments. On a
/// longer body the period is lengthened so that no more channels are on at once than the
/// scene's supply budget allows (one slot per pulse, times the wave length).
///
/// ```
/// use meshworm_sim::host::{gait_for, GaitKind};
/// let scene = meshworm_sim::scene::Scene::builtin("paper")?;
/// let gait = gait_for(&scene, GaitKind::Long, Some(3));
/// assert_eq!((gait.waves, gait.wave_length, gait.period_ms, gait.pulse_ms), (1, 2, 2500, 200));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn gait_for(scene: &crate::scene::Scene, kind: GaitKind, cycles: Option<u16>) -> Gait {
    let segments = u8::try_from(scene.segments().clamp(1, 255)).unwrap_or(u8::MAX);
    let wave_length: u8 = match kind {
        GaitKind::Short => 1,
        GaitKind::Long => 2,
    };
    let pulse_ms: u16 = 200;
    let mut period_ms: u32 = 2500;
    if segments > 8 {
        // channels on at once ≈ ceil(pulse / slot) · wave_length ≤ budget
        let budget = u32::from(scene.board.max_channels_on.unwrap_or(3).max(1));
        let slots_per_pulse = (budget / u32::from(wave_length)).max(1);
        let slot_ms = u32::from(pulse_ms).div_ceil(slots_per_pulse) + 1;
        period_ms = period_ms.max(slot_ms * u32::from(segments));
    }
    Gait {
        waves: 1,
        wave_length: wave_length.min(segments),
        segments,
        period_ms: u16::try_from(period_ms).unwrap_or(u16::MAX),
        pulse_ms,
        duty: Duty::FULL,
        direction: Direction::Forward,
        cycles,
    }
}

/// What [`run_gait`] saw.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Scene name.
    pub scene: String,
    /// The gait sent, if any.
    pub gait: Option<Gait>,
    /// The firmware's reply to `StartGait`.
    pub gait_reply: Option<Uplink>,
    /// Ground truth at the start of the gait (after the Hello).
    pub start: Truth,
    /// Ground truth at the end.
    pub end: Truth,
    /// Firmware counters at the end.
    pub counters: Counters,
    /// Gate statistics at the end.
    pub gates: GateStats,
    /// Events the host received.
    pub events: usize,
}

impl std::fmt::Display for RunReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let e = &self.end;
        writeln!(f, "scene {}  t = {:.3} s", self.scene, e.time_s)?;
        if let Some(g) = &self.gait {
            writeln!(
                f,
                "gait  N_w {} l_w {} segments {} period {} ms pulse {} ms duty {} → {:?}",
                g.waves,
                g.wave_length,
                g.segments,
                g.period_ms,
                g.pulse_ms,
                f64::from(g.duty.permille()) / 1000.0,
                self.gait_reply
            )?;
        }
        let dt = e.time_s - self.start.time_s;
        let dx = e.body_position_m - self.start.body_position_m;
        let speed = if dt > 0.0 { dx / dt } else { 0.0 };
        writeln!(
            f,
            "body  moved {:.3} mm ({:.3} mm/s)  energy {:.3} J  tendon {:.3} mm  mesh max {:.1} °C",
            dx * 1e3,
            speed * 1e3,
            e.energy_j - self.start.energy_j,
            e.tendon_length_m * 1e3,
            e.mesh_temperature_max_c
        )?;
        writeln!(f, "seg   T/°C    ξ_M     r/mm    l/mm    x/mm   max_on/ms")?;
        for (i, s) in e.segments.iter().enumerate() {
            let max_on = self.gates.max_on.get(i).map_or(0, |d| d.as_millis());
            writeln!(
                f,
                "{i:>3} {:>7.2} {:>7.4} {:>7.3} {:>7.3} {:>7.2} {:>8}",
                s.temperature_c,
                s.martensite_fraction,
                s.radius_m * 1e3,
                s.length_m * 1e3,
                s.position_m * 1e3,
                max_on
            )?;
        }
        let c = &self.counters;
        writeln!(
            f,
            "firmware frames ok {} bad {} executed {} nacks {} pulses {} trips {}  events {}  max on at once {}",
            c.frames_ok,
            c.frames_bad,
            c.executed,
            c.nacks,
            c.pulses,
            c.trips,
            self.events,
            self.gates.max_channels_on
        )
    }
}

/// Builds the board for `scene`, opens a session, starts `kind`'s gait (see [`gait_for`]; no
/// gait for `None`) through the firmware and runs for `duration` of virtual time with
/// heartbeats.
///
/// # Errors
/// The board could not be built, or did not answer.
pub fn run_gait(
    scene: &crate::scene::Scene,
    seed: u64,
    kind: Option<GaitKind>,
    duration: Duration,
) -> Result<RunReport, RunError> {
    let sim = crate::link::shared(crate::board::Sim::new(scene, seed)?);
    let mut host = SimHost::new(sim.clone());
    host.hello()?;
    let gait = kind.map(|k| gait_for(scene, k, None));
    let start = crate::link::lock_sim(&sim).truth();
    let gait_reply = match gait {
        Some(g) => match host.request(&Request::StartGait(g))? {
            Uplink::Ack => Some(Uplink::Ack),
            other => return Err(HostError::Refused(other).into()),
        },
        None => None,
    };
    host.sleep(duration)?;
    let guard = crate::link::lock_sim(&sim);
    Ok(RunReport {
        scene: scene.name.clone(),
        gait,
        gait_reply,
        start,
        end: guard.truth(),
        counters: guard.firmware_counters(),
        gates: guard.gate_stats(),
        events: host.events().len(),
    })
}

/// Why [`run_gait`] or [`measure_rtf`] failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The board could not be built.
    #[error("{0}")]
    Sim(#[from] SimError),
    /// The protocol exchange failed.
    #[error("{0}")]
    Host(#[from] HostError),
}

/// A real-time-factor measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rtf {
    /// Virtual time simulated.
    pub simulated: Duration,
    /// Wall time it took.
    pub wall: Duration,
}

impl Rtf {
    /// Simulated seconds per wall second.
    pub fn factor(&self) -> f64 {
        self.simulated.as_secs_f64() / self.wall.as_secs_f64().max(1e-9)
    }
}

/// Measures the real-time factor on `scene` running the short-wave gait for `duration`
/// (firmware, link and heartbeats included; building the board is not timed). The wall clock
/// is read only to measure, never as device time.
///
/// # Errors
/// As [`run_gait`].
pub fn measure_rtf(
    scene: &crate::scene::Scene,
    seed: u64,
    duration: Duration,
) -> Result<Rtf, RunError> {
    let sim = crate::link::shared(crate::board::Sim::new(scene, seed)?);
    let mut host = SimHost::new(sim);
    host.hello()?;
    let gait = gait_for(scene, GaitKind::Short, None);
    match host.request(&Request::StartGait(gait))? {
        Uplink::Ack => {}
        other => return Err(HostError::Refused(other).into()),
    }
    let t0 = host.port.now();
    let wall = std::time::Instant::now();
    host.sleep(duration)?;
    let wall = wall.elapsed();
    Ok(Rtf {
        simulated: host.port.now().saturating_sub(t0),
        wall,
    })
}
