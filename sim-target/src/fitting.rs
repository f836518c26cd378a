//! What the emulator was fitted to, and the firmware-driven measurements that fit and check it.
//!
//! Every figure here is measured the way a bench would measure it: the scene's board (the
//! real firmware core) is driven through its protocol — a `StartGait`, a `Pulse` — over a
//! [`BoardSession`] the caller opens with its [`Connect`] (the one request/reply loop is the
//! driver's: `meshworm_driver::sim::SimSessions`), and the answer is read from the ground truth
//! (lengths, radii, body position: what the paper's camera saw). Nothing here steps the
//! physics directly.
//!
//! # FITTED PARAMETERS
//!
//! Fit little, predict much: only what a single-segment bench measures is fitted; every
//! locomotion figure (speed, its gap to eq. 6, the long wave, τ_opt, recovery, energy) comes
//! out of the model. [`FITTED`] lists the fitted parameters — the key, the figure it was
//! fitted to, how — and [`fit_braid_turns`] reruns the fit (a test checks it lands on the
//! scene's value). Every other parameter of `scenes/paper.toml` is an input with its source
//! beside its key.
//!
//! 1. `mesh.braid_turns` (N, fibre turns per segment in eq. 2): how much length a radius
//!    change buys. The paper gives no braid angle; its δ = 9.98 mm (§V, from Fig. 14, the mean
//!    length change of a segment) is the one figure that fixes it. Fitted by bisection on N
//!    (δ rises monotonically with N) until the short wave's δ, measured as the paper did
//!    (max − min of each segment's length per cycle, averaged over segments and steady
//!    cycles), is within [`DELTA_TOLERANCE_M`] of 9.98 mm.
//!
//! Eq. 6's speed, δ·N_w·l_w·f, is arithmetic on the fitted δ and so is a fitted figure too;
//! these are the only two fitted figures of `paper`.

use std::time::Duration;

use meshworm_protocol::{Duty, Gait, Pulse, Request, TripReason, Uplink};

use crate::link::lock_sim;
use crate::scene::Scene;
use crate::{SharedSim, Sim, shared};

/// Why a session's exchange failed: the session's own error (the driver's), boxed.
pub type SessionError = Box<dyn std::error::Error + Send + Sync>;

/// An open session on an emulated board, through the caller's request/reply loop.
pub trait BoardSession {
    /// Sends `request` and returns the board's reply as it came.
    ///
    /// # Errors
    /// The exchange failed.
    fn request(&mut self, request: &Request) -> Result<Uplink, SessionError>;

    /// Waits `duration` of virtual time (the session keeps the watchdog fed).
    ///
    /// # Errors
    /// The link failed while waiting.
    fn sleep(&mut self, duration: Duration) -> Result<(), SessionError>;

    /// The safety trips the board reported since the last call.
    fn take_trips(&mut self) -> Vec<TripReason>;
}

/// Opens [`BoardSession`]s on emulated boards: how the measurements reach the firmware.
pub trait Connect {
    /// A session (after its handshake) on `sim`.
    ///
    /// # Errors
    /// The handshake failed.
    fn connect(&self, sim: SharedSim) -> Result<Box<dyn BoardSession>, SessionError>;
}

/// The paper's δ (m), §V from Fig. 14: the figure `mesh.braid_turns` is fitted to.
pub const PAPER_DELTA_M: f64 = 9.98e-3;

/// Ground-truth sampling of a gait (the bench's telemetry period, so the fit measures δ as
/// `paper` reports it).
pub const SAMPLE: Duration = Duration::from_millis(20);

/// How close the refitted δ must come to [`PAPER_DELTA_M`] (m).
pub const DELTA_TOLERANCE_M: f64 = 0.02e-3;

/// A fitted parameter: the scene key, the figure it was fitted to and how.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fitted {
    /// Dotted scene key.
    pub key: &'static str,
    /// The paper figure (the `paper` table's key) it was fitted to.
    pub figure: &'static str,
    /// What was measured and how the parameter was found.
    pub how: &'static str,
}

/// Every fitted parameter of the paper scene.
pub const FITTED: &[Fitted] = &[Fitted {
    key: "mesh.braid_turns",
    figure: "delta_mm",
    how: "bisection on N until the short wave's δ (max − min of each segment's length per cycle, \
          through the firmware) is 9.98 mm ± 0.02 mm",
}];

/// The `paper` figures that restate a fit rather than predict: the fitted δ and eq. 6's speed,
/// which is arithmetic on it.
pub const FITTED_FIGURES: &[&str] = &["delta_mm", "speed_theory_mm_s"];

/// Why a measurement failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeasureError {
    /// The scene could not be built into a board.
    #[error("cannot build the board")]
    Board(#[from] crate::SimError),
    /// The exchange with the board failed.
    #[error("the exchange with the board failed")]
    Session(#[source] SessionError),
    /// The board refused a request the measurement needs.
    #[error("the board refused {what}: {reply:?}")]
    Refused {
        /// What was asked.
        what: &'static str,
        /// The reply.
        reply: Uplink,
    },
    /// No ground truth was recorded.
    #[error("no ground truth recorded")]
    NoTruth,
    /// The fit could not bracket its target.
    #[error("cannot fit {key}: {why}")]
    Fit {
        /// The parameter.
        key: &'static str,
        /// Why.
        why: String,
    },
}

/// The figures of one gait run, measured from the ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitMeasurement {
    /// Mean over segments and steady cycles of (max − min) segment length per cycle (m).
    pub delta_m: f64,
    /// Body displacement over the steady cycles / their duration (m/s).
    pub speed_m_s: f64,
    /// Eq. 6 for the measured δ: δ·N_w·l_w·f (m/s).
    pub eq6_m_s: f64,
    /// Electrical energy drawn over the steady cycles / pulses started in them (J).
    pub energy_per_pulse_j: f64,
    /// Pulses the board started over the steady cycles.
    pub pulses: usize,
    /// Safety trips the firmware reported over the run.
    pub trips: Vec<TripReason>,
    /// Hottest wire and mesh node over the run (°C).
    pub peak_wire_c: f64,
    /// Hottest mesh node over the run (°C).
    pub peak_mesh_c: f64,
    /// Backward body motion per steady cycle (m): the sum of the backward steps.
    pub back_slip_per_cycle_m: f64,
    /// Mean number of segments carrying at least a tenth of the weight.
    pub mean_anchors: f64,
    /// Mean, over the samples, of the load the anchors ahead of the contracted segments carry
    /// as a fraction of the weight.
    pub mean_max_load_fraction: f64,
}

/// A gait of the paper's family on `scene` (5 segments, 400 mA full duty unless `gait` says
/// otherwise), `cycles` long with the first `settle` cycles left out.
///
/// # Errors
/// A board that cannot be built, a failed exchange or a refused gait.
pub fn measure_gait(
    connect: &dyn Connect,
    scene: &Scene,
    gait: Gait,
    settle: u16,
    seed: u64,
) -> Result<GaitMeasurement, MeasureError> {
    let cycles = gait.cycles.unwrap_or(1).max(settle + 1);
    let gait = Gait {
        cycles: Some(cycles),
        ..gait
    };
    let sim = shared(Sim::new(scene, seed)?);
    let mut host = connect
        .connect(sim.clone())
        .map_err(MeasureError::Session)?;
    {
        let mut s = lock_sim(&sim);
        s.record_gate_history();
        s.start_recording(SAMPLE);
    }
    let reply = host
        .request(&Request::StartGait(gait))
        .map_err(MeasureError::Session)?;
    if reply != Uplink::Ack {
        return Err(MeasureError::Refused {
            what: "StartGait",
            reply,
        });
    }
    let start = lock_sim(&sim).now().as_secs_f64();
    let period = f64::from(gait.period_ms) / 1000.0;
    host.sleep(Duration::from_secs_f64(period * f64::from(cycles) + 0.5))
        .map_err(MeasureError::Session)?;
    let trips = host.take_trips();
    let mut s = lock_sim(&sim);
    let rec = s.take_recording().ok_or(MeasureError::NoTruth)?;
    let samples = &rec.samples;
    let first = samples.first().ok_or(MeasureError::NoTruth)?;
    let n = first.truth.segments.len();
    let (from, to) = (
        start + f64::from(settle) * period,
        start + f64::from(cycles) * period,
    );
    let mut swings = Vec::new();
    for c in settle..cycles {
        let c0 = start + f64::from(c) * period;
        let c1 = c0 + period;
        for seg in 0..n {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for x in samples
                .iter()
                .filter(|x| x.truth.time_s >= c0 && x.truth.time_s < c1)
            {
                let l = x.truth.segments[seg].length_m;
                lo = lo.min(l);
                hi = hi.max(l);
            }
            if hi >= lo {
                swings.push(hi - lo);
            }
        }
    }
    let delta_m = swings.iter().sum::<f64>() / swings.len().max(1) as f64;
    let window: Vec<_> = samples
        .iter()
        .filter(|x| x.truth.time_s >= from - 1e-9 && x.truth.time_s <= to + 1e-9)
        .collect();
    let (a, b) = match (window.first(), window.last()) {
        (Some(a), Some(b)) => (&a.truth, &b.truth),
        _ => return Err(MeasureError::NoTruth),
    };
    let span = (b.time_s - a.time_s).max(1e-9);
    let speed_m_s = (b.body_position_m - a.body_position_m) / span;
    let pulses = s
        .gate_history()
        .iter()
        .filter(|e| e.duty > 0.0)
        .filter(|e| {
            let t = e.time.as_secs_f64();
            t >= a.time_s && t < b.time_s
        })
        .count();
    let energy_per_pulse_j = (b.energy_j - a.energy_j) / pulses.max(1) as f64;
    let eq6_m_s = delta_m * f64::from(gait.waves) * f64::from(gait.wave_length) / period;
    let mut back = 0.0;
    let (mut anchors, mut max_share) = (0.0, 0.0);
    for w in window.windows(2) {
        back += (w[0].truth.body_position_m - w[1].truth.body_position_m).max(0.0);
    }
    for x in &window {
        let loads: Vec<f64> = x.truth.segments.iter().map(|s| s.normal_load_n).collect();
        let total: f64 = loads.iter().sum();
        if total > 0.0 {
            anchors += loads.iter().filter(|&&l| l >= 0.1 * total).count() as f64;
            max_share += loads.iter().copied().fold(0.0, f64::max) / total;
        }
    }
    let truth = s.truth();
    Ok(GaitMeasurement {
        delta_m,
        speed_m_s,
        eq6_m_s,
        energy_per_pulse_j,
        pulses,
        trips,
        peak_wire_c: truth.wire_temperature_max_c,
        peak_mesh_c: truth.mesh_temperature_max_c,
        back_slip_per_cycle_m: back / f64::from(cycles - settle),
        mean_anchors: anchors / window.len().max(1) as f64,
        mean_max_load_fraction: max_share / window.len().max(1) as f64,
    })
}

/// The paper's gait (§IV-A): 5 segments, 2.5 s period, 400 mA × 200 ms pulses, `wave_length`
/// segments contracted at a time.
pub fn paper_gait(wave_length: u8, cycles: u16) -> Gait {
    Gait {
        wave_length,
        cycles: Some(cycles),
        ..meshworm_protocol::gait::PAPER_SHORT_WAVE
    }
}

/// What one pulse does to a single segment (the segment-bench scene, channel 0).
#[derive(Debug, Clone, PartialEq)]
pub struct PulseResponse {
    /// Deepest radius contraction (m).
    pub contraction_m: f64,
    /// When it was reached, from the pulse start (s).
    pub contraction_at_s: f64,
    /// From the end of the pulse until the radius is back within 10 % of the contraction of
    /// its rest radius (s); `None` if it is not within the record.
    pub recovery_s: Option<f64>,
    /// Hottest wire (°C).
    pub peak_wire_c: f64,
    /// Energy drawn (J).
    pub energy_j: f64,
    /// The radius against time from the pulse start (s, m).
    pub radius: Vec<(f64, f64)>,
}

/// One pulse of `ms` at `duty` on channel 0 of `scene`, recorded for `record` after its start.
///
/// # Errors
/// A board that cannot be built, a failed exchange or a refused pulse.
pub fn measure_pulse(
    connect: &dyn Connect,
    scene: &Scene,
    ms: u16,
    duty: Duty,
    record: Duration,
    seed: u64,
) -> Result<PulseResponse, MeasureError> {
    let sim = shared(Sim::new(scene, seed)?);
    let mut host = connect
        .connect(sim.clone())
        .map_err(MeasureError::Session)?;
    lock_sim(&sim).start_recording(Duration::from_millis(2));
    let reply = host
        .request(&Request::Pulse(Pulse {
            channel: 0,
            duration_ms: ms,
            duty,
        }))
        .map_err(MeasureError::Session)?;
    if reply != Uplink::Ack {
        return Err(MeasureError::Refused {
            what: "Pulse",
            reply,
        });
    }
    host.sleep(record).map_err(MeasureError::Session)?;
    let mut s = lock_sim(&sim);
    let rec = s.take_recording().ok_or(MeasureError::NoTruth)?;
    let first = rec.samples.first().ok_or(MeasureError::NoTruth)?;
    let (t0, e0) = (first.truth.time_s, first.truth.energy_j);
    let r0 = first.truth.segments.first().map_or(0.0, |s| s.radius_m);
    let radius: Vec<(f64, f64)> = rec
        .samples
        .iter()
        .map(|x| {
            (
                x.truth.time_s - t0,
                x.truth.segments.first().map_or(0.0, |s| s.radius_m),
            )
        })
        .collect();
    let (mut deepest, mut at) = (0.0_f64, 0.0);
    for &(t, r) in &radius {
        if r0 - r > deepest {
            deepest = r0 - r;
            at = t;
        }
    }
    let pulse_end = f64::from(ms) / 1000.0;
    let recovery_s = radius
        .iter()
        .find(|&&(t, r)| t >= pulse_end.max(at) && r0 - r <= 0.1 * deepest)
        .map(|&(t, _)| t - pulse_end)
        .filter(|_| deepest > 0.0);
    let truth = s.truth();
    Ok(PulseResponse {
        contraction_m: deepest,
        contraction_at_s: at,
        recovery_s,
        peak_wire_c: truth.wire_temperature_max_c,
        energy_j: truth.energy_j - e0,
        radius,
    })
}

/// The pulse whose recovery `paper` reports beside the paper's "about 2 s" (§IV-A): the
/// gait's 400 mA × 200 ms pulse on one segment.
pub const RECOVERY_PULSE_MS: u16 = 200;

/// Cycles of the short wave the δ fit measures, and the settling cycles left out.
pub const FIT_CYCLES: (u16, u16) = (8, 2);

/// The scene with `mesh.braid_turns` set to `n`.
fn with_braid_turns(scene: &Scene, n: f64) -> Scene {
    let mut s = scene.clone();
    if let Some(m) = s.mesh.as_mut() {
        m.braid_turns = n;
    }
    s
}

/// The short wave's δ (m) on `scene` with `mesh.braid_turns = n`, through the firmware.
///
/// # Errors
/// As [`measure_gait`].
pub fn short_wave_delta(
    connect: &dyn Connect,
    scene: &Scene,
    n: f64,
    seed: u64,
) -> Result<f64, MeasureError> {
    let (cycles, settle) = FIT_CYCLES;
    Ok(measure_gait(
        connect,
        &with_braid_turns(scene, n),
        paper_gait(1, cycles),
        settle,
        seed,
    )?
    .delta_m)
}

/// Refits `mesh.braid_turns` (see the [module docs](self)): bisection on N in `[0.55, 0.85]`
/// until the short wave's δ is within [`DELTA_TOLERANCE_M`] of [`PAPER_DELTA_M`]. Returns N
/// and the δ it gives.
///
/// # Errors
/// [`MeasureError::Fit`] if δ does not bracket the target over the range; a failed run.
pub fn fit_braid_turns(
    connect: &dyn Connect,
    scene: &Scene,
    seed: u64,
) -> Result<(f64, f64), MeasureError> {
    let target = PAPER_DELTA_M;
    let (mut lo, mut hi) = (0.55_f64, 0.85_f64);
    let (d_lo, d_hi) = (
        short_wave_delta(connect, scene, lo, seed)?,
        short_wave_delta(connect, scene, hi, seed)?,
    );
    if !(d_lo < target && d_hi > target) {
        return Err(MeasureError::Fit {
            key: "mesh.braid_turns",
            why: format!(
                "δ is {:.2}–{:.2} mm over N = {lo}–{hi}: 9.98 mm is not inside",
                d_lo * 1e3,
                d_hi * 1e3
            ),
        });
    }
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        let d = short_wave_delta(connect, scene, mid, seed)?;
        if (d - target).abs() <= DELTA_TOLERANCE_M {
            return Ok((mid, d));
        }
        if d < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Err(MeasureError::Fit {
        key: "mesh.braid_turns",
        why: "bisection did not reach the tolerance".to_string(),
    })
}
