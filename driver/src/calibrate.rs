//! Closed-loop calibration of the pulse interval (paper §IV-B, Figs. 18–19).
//!
//! The paper trades deflection against energy with the objective
//! `f_obj(τ) = (1 − τ/t_max)·δ(τ)`, `t_max = 2 s`, where `τ` is the on-time of a pulse and `δ`
//! the segment's deflection read from its hall sensor through `δ = V^(−1/3) − δ0` (the sensor
//! voltage falls off with roughly the cube of the magnet distance; `δ0` is the value at rest).
//! [`steepest_descent`] finds the best `τ` on a live target — a board or the emulator, the same
//! code — by trials:
//!
//! 1. wait until the coil has cooled and the reading is back at rest (bounded), and take the
//!    rest reading (`δ0`);
//! 2. subscribe to the channel's hall reading, apply one pulse of `τ` at the spec's duty (an
//!    open-loop `Pulse`, or a `ClosedLoopPulse` with an unreachable target capped at `τ`), and
//!    record the peak deflection `|V^(−1/3) − δ0|` during the pulse and a window after it
//!    (the sign depends on which way the magnet is mounted, so the magnitude is used);
//! 3. `f_obj = (1 − τ/t_max)·δ`.
//!
//! Each iteration estimates the gradient `df/dτ` by central finite differences (two trials at
//! `τ ± h`) and takes a steepest-ascent step on `f_obj` — the paper calls it steepest descent
//! on the cost `−f_obj`. The step length follows a sign rule that converges on a noisy
//! objective: it grows by 20 % while the gradient keeps its sign and halves when the sign flips
//! (the optimum was stepped over); the run has converged when the step falls below the
//! tolerance.
//!
//! The board's interlocks bound the admissible `τ`: the firmware refuses a pulse its thermal
//! protection (or its max on-time, or a lowered heat budget) would not admit, naming the limit
//! (`Refused{Overheat | LimitExceeded}`). The run treats such a refusal as a constraint — it
//! lowers its ceiling below the refused `τ` and redoes the iteration — so it needs no knowledge
//! of the board's thermal model; an optimum pressed against the ceiling is reported with
//! [`Calibration::at_bound`].
//!
//! ```
//! use meshworm_driver::calibrate::deflection;
//! // at rest the deflection is zero; a larger hall voltage (magnet closer) gives δ > 0
//! assert_eq!(deflection(600.0, 600.0, 5.0, 1023), 0.0);
//! assert!(deflection(700.0, 600.0, 5.0, 1023) > 0.0);
//! ```

use std::time::Duration;

use meshworm_protocol::{ClosedLoopPulse, Duty, ErrorCode, LimitKind, SensorWindow, Subscription};

use crate::client::Meshworm;
use crate::error::Error;
use crate::transport::Transport;

/// How a trial drives the coil.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TrialDrive {
    /// An open-loop `Pulse` of `τ`.
    #[default]
    Pulse,
    /// A `ClosedLoopPulse` with an unreachable target and `max_on = τ` (the board's closed-loop
    /// machinery times the pulse). A pulse an interlock ends before `τ` counts as inadmissible.
    ClosedLoop,
}

/// What to calibrate and how.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSpec {
    /// MOSFET channel (its hall sensor is the ADC channel of the same number).
    pub channel: u8,
    /// Drive level of the trial pulses.
    pub duty: Duty,
    /// How the pulse is applied.
    pub drive: TrialDrive,
    /// `t_max` of the objective (the paper: 2 s).
    pub t_max: Duration,
    /// First pulse interval.
    pub start: Duration,
    /// First step length.
    pub step: Duration,
    /// Finite-difference half-width `h`.
    pub gradient_step: Duration,
    /// Convergence: stop when the step length falls below this.
    pub tolerance: Duration,
    /// Most iterations.
    pub max_iterations: u32,
    /// How long after the pulse ends the peak is still searched for.
    pub observe_after: Duration,
    /// Telemetry period while a trial is observed.
    pub sample_period: Duration,
    /// Least time between the end of one trial and the next pulse (cooling).
    pub cool_min: Duration,
    /// Longest extra wait for the reading to return to rest.
    pub cool_timeout: Duration,
    /// A reading within this many counts of the rest reading counts as back at rest.
    pub rest_tolerance_counts: f64,
    /// ADC reference voltage (V = counts / full scale · V_ref).
    pub adc_reference_v: f64,
}

impl CalibrationSpec {
    /// The paper's setting (t_max = 2 s) on `channel` at `duty`, with step sizes that suit the
    /// NiTi coil's time scales: start 1 s, first step 200 ms, h = 40 ms, tolerance 10 ms,
    /// 20 iterations, 3 s cooling between trials, V_ref = 5 V.
    pub fn paper(channel: u8, duty: Duty) -> CalibrationSpec {
        CalibrationSpec {
            channel,
            duty,
            drive: TrialDrive::Pulse,
            t_max: Duration::from_secs(2),
            start: Duration::from_millis(1000),
            step: Duration::from_millis(200),
            gradient_step: Duration::from_millis(40),
            tolerance: Duration::from_millis(10),
            max_iterations: 20,
            observe_after: Duration::from_millis(600),
            sample_period: Duration::from_millis(10),
            cool_min: Duration::from_secs(3),
            cool_timeout: Duration::from_secs(10),
            rest_tolerance_counts: 3.0,
            adc_reference_v: 5.0,
        }
    }
}

/// One iteration of the descent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iteration {
    /// Pulse interval τ of this iteration, milliseconds.
    pub tau_ms: f64,
    /// Deflection δ at τ (arbitrary units of the hall law).
    pub delta: f64,
    /// `f_obj(τ) = (1 − τ/t_max)·δ`.
    pub f_obj: f64,
    /// Finite-difference gradient `df_obj/dτ`, per millisecond.
    pub gradient: f64,
    /// Step taken to the next τ, milliseconds (signed).
    pub step_ms: f64,
}

/// The result of [`steepest_descent`].
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The best pulse interval the run measured, milliseconds: the trial τ (an iterate or
    /// one of its `τ ± h` gradient probes) with the largest measured `f_obj` — not the step
    /// the descent would have taken next.
    pub optimum_ms: f64,
    /// `f_obj` measured at [`optimum_ms`](Self::optimum_ms).
    pub f_obj: f64,
    /// Whether the step fell below the tolerance, or the optimum sits at a bound (else the
    /// iteration cap ended it).
    pub converged: bool,
    /// Whether the optimum is at the edge of the admissible range (the objective still rose
    /// towards it).
    pub at_bound: bool,
    /// Longest pulse the run found admissible (t_max, the board's max on-time, or the
    /// ceiling learnt from the board's on-time refusals), milliseconds.
    pub ceiling_ms: f64,
    /// Every iteration, in order.
    pub path: Vec<Iteration>,
    /// Pulses applied in total.
    pub trials: u32,
    /// Trial pulses the board refused for their length, each lowering the ceiling.
    pub refused: u32,
}

/// Most on-time refusals a run tolerates while it learns the admissible ceiling.
const MAX_REFUSALS: u32 = 40;

/// Why a calibration failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// A board call failed.
    #[error("a board call failed")]
    Board(#[from] Error),
    /// A duration of the spec that must be positive is zero.
    #[error("bad calibration spec: {field} must be > 0")]
    ZeroDuration {
        /// The spec's field (`t_max`, `step`, `gradient_step`).
        field: &'static str,
    },
    /// No τ with its gradient trials τ ± h fits below the ceiling: the smallest of `t_max`,
    /// the board's `max_on_ms` and its heat budget.
    #[error(
        "bad calibration spec: no room for τ ± {gradient_step_ms} ms below the ceiling of {ceiling_ms} ms \
         (the smallest of t_max, the board's max on-time and its heat budget)"
    )]
    NoRoom {
        /// The ceiling (ms).
        ceiling_ms: f64,
        /// The gradient step h (ms).
        gradient_step_ms: f64,
    },
    /// A trial τ longer than the wire's 65 535 ms.
    #[error("bad calibration spec: τ of {tau:?} exceeds 65535 ms")]
    TauTooLong {
        /// The τ asked for.
        tau: Duration,
    },
    /// The board refused every trial length it was offered: its thermal protection or
    /// max on-time leaves no room for τ ± h at this drive.
    #[error(
        "the board refuses pulses of {tau_ms:.0} ms at {duty} (its thermal protection or max \
         on-time {max_on_ms} ms): no room for τ ± h"
    )]
    Refused {
        /// The last refused trial (ms).
        tau_ms: f64,
        /// The drive level.
        duty: meshworm_protocol::Duty,
        /// The board's max on-time (ms).
        max_on_ms: u16,
    },
    /// A board call failed during the trial at `tau_ms`.
    #[error("trial at {tau_ms} ms failed")]
    Trial {
        /// The trial's τ.
        tau_ms: f64,
        /// What failed.
        #[source]
        source: Error,
    },
    /// A trial saw no hall reading at all (telemetry lost or sensor dead).
    #[error("no hall reading during the trial at {tau_ms} ms")]
    NoReading {
        /// The trial's τ.
        tau_ms: f64,
    },
}

/// The hall law of the paper, the driver's one conversion ([`crate::hall::HallLaw`], sensor
/// supplied from the ADC reference, ADC of `full_scale + 1` steps): the size of the deflection
/// `|δ(counts)|` from the reading at rest.
pub fn deflection(counts: f64, rest_counts: f64, adc_reference_v: f64, full_scale: u16) -> f64 {
    let bits = u8::try_from((u32::from(full_scale) + 1).ilog2()).unwrap_or(u8::MAX);
    crate::hall::HallLaw::new(bits, adc_reference_v, adc_reference_v, rest_counts)
        .deflection(counts)
        .abs()
}

/// The objective `(1 − τ/t_max)·δ`.
pub fn objective(tau: Duration, t_max: Duration, delta: f64) -> f64 {
    (1.0 - tau.as_secs_f64() / t_max.as_secs_f64()) * delta
}

struct Runner<'a, T: Transport> {
    board: &'a Meshworm<T>,
    spec: &'a CalibrationSpec,
    full_scale: u16,
    trials: u32,
    refusals: u32,
}

impl<T: Transport> Runner<'_, T> {
    fn rest_reading(&self) -> Result<f64, Error> {
        let mut sum = 0.0;
        for _ in 0..4 {
            sum += f64::from(self.board.read_sensor(self.spec.channel)?);
        }
        Ok(sum / 4.0)
    }

    /// Cools for `cool_min`, then waits (bounded) until two readings 100 ms apart agree within
    /// the tolerance; returns the rest reading.
    fn wait_for_rest(&self) -> Result<f64, Error> {
        self.board.sleep(self.spec.cool_min)?;
        let deadline = self.board.now() + self.spec.cool_timeout;
        let mut last = self.rest_reading()?;
        while self.board.now() < deadline {
            self.board.sleep(Duration::from_millis(100))?;
            let now = self.rest_reading()?;
            if (now - last).abs() <= self.spec.rest_tolerance_counts {
                return Ok(now);
            }
            last = now;
        }
        Ok(last)
    }

    /// One trial: the peak deflection after a pulse of `tau`.
    fn trial(&mut self, tau: Duration) -> Result<f64, CalibrationError> {
        let spec = self.spec;
        let rest = self.wait_for_rest()?;
        let period_ms = u16::try_from(spec.sample_period.as_millis())
            .unwrap_or(u16::MAX)
            .max(1);
        self.board.subscribe(&Subscription {
            period_ms,
            sensors: SensorWindow {
                first: spec.channel,
                count: 1,
            },
            channels_first: spec.channel,
        })?;
        let _stale = self.board.take_telemetry();
        let tau_ms =
            u16::try_from(tau.as_millis()).map_err(|_| CalibrationError::TauTooLong { tau })?;
        self.trials += 1;
        match spec.drive {
            TrialDrive::Pulse => {
                self.board.pulse(spec.channel, tau, spec.duty)?;
                self.board.sleep(tau + spec.observe_after)?;
            }
            TrialDrive::ClosedLoop => {
                let done = self.board.closed_loop_pulse(&ClosedLoopPulse {
                    channel: spec.channel,
                    target_counts: u16::MAX,
                    max_on_ms: tau_ms,
                    duty: spec.duty,
                })?;
                self.board.sleep(spec.observe_after)?;
                // The board runs a closed loop until an interlock (its thermal limits) cuts it
                // rather than refusing it up front: a pulse cut short was not a pulse of τ, so
                // it counts like a refusal (the ceiling of admissible τ lies below).
                if done.on_ms.saturating_add(2) < tau_ms {
                    self.board.unsubscribe()?;
                    return Err(CalibrationError::Board(Error::Refused(
                        ErrorCode::LimitExceeded,
                    )));
                }
            }
        }
        self.board.unsubscribe()?;
        let counts: Vec<f64> = self
            .board
            .take_telemetry()
            .iter()
            .filter_map(|t| t.counts.as_slice().first().map(|&c| f64::from(c)))
            .collect();
        if counts.is_empty() {
            return Err(CalibrationError::NoReading {
                tau_ms: f64::from(tau_ms),
            });
        }
        // 3-sample moving average against sensor noise, then the peak.
        let smoothed: Vec<f64> = if counts.len() < 3 {
            counts
        } else {
            counts
                .windows(3)
                .map(|w| w.iter().sum::<f64>() / 3.0)
                .collect()
        };
        let peak = smoothed
            .iter()
            .map(|&c| deflection(c, rest, spec.adc_reference_v, self.full_scale))
            .fold(0.0_f64, f64::max);
        Ok(peak)
    }

    /// `(δ, f_obj)` at `tau`, or `None` if the board refused the pulse for its length (its
    /// thermal protection, max on-time or heat budget does not admit it).
    fn f(&mut self, tau: Duration) -> Result<Option<(f64, f64)>, CalibrationError> {
        let tau_ms = tau.as_secs_f64() * 1e3;
        let too_long = |e: &Error| match e {
            Error::Refused(code) => *code == ErrorCode::LimitExceeded,
            Error::Limit(r) => matches!(
                r.limit,
                LimitKind::MaxOnTime
                    | LimitKind::HeatBudget
                    | LimitKind::WireTemperature
                    | LimitKind::MeshTemperature
            ),
            _ => false,
        };
        match self.trial(tau) {
            Ok(delta) => Ok(Some((delta, objective(tau, self.spec.t_max, delta)))),
            Err(CalibrationError::Board(e)) if too_long(&e) => {
                self.trials = self.trials.saturating_sub(1);
                self.refusals += 1;
                Ok(None)
            }
            Err(CalibrationError::Board(source)) => Err(CalibrationError::Trial { tau_ms, source }),
            Err(other) => Err(other),
        }
    }
}

/// Runs the steepest-descent calibration (see the [module docs](self)) on a live target.
///
/// The channel is left off and telemetry unsubscribed afterwards, also on error (best effort).
///
/// # Errors
/// [`CalibrationError::ZeroDuration`], [`CalibrationError::NoRoom`] (no τ ± h fits below
/// `t_max`, the board's `max_on_ms` and its heat budget) and [`CalibrationError::TauTooLong`]
/// for an unusable spec, [`CalibrationError::Refused`] when the board refuses every trial
/// length, [`CalibrationError::Board`] / [`CalibrationError::Trial`] for a failed call,
/// [`CalibrationError::NoReading`].
///
/// ```no_run
/// use meshworm_driver::calibrate::{steepest_descent, CalibrationSpec};
/// use meshworm_driver::Meshworm;
/// use meshworm_driver::protocol::Duty;
/// let board = Meshworm::builder().port("/dev/ttyUSB0").open()?;
/// let result = steepest_descent(&board, &CalibrationSpec::paper(0, Duty::from_permille(250).unwrap()))?;
/// println!("optimum τ = {:.0} ms after {} iterations", result.optimum_ms, result.path.len());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn steepest_descent<T: Transport>(
    board: &Meshworm<T>,
    spec: &CalibrationSpec,
) -> Result<Calibration, CalibrationError> {
    let result = run(board, spec);
    let _ = board.channel_off(spec.channel);
    let _ = board.unsubscribe();
    result
}

fn run<T: Transport>(
    board: &Meshworm<T>,
    spec: &CalibrationSpec,
) -> Result<Calibration, CalibrationError> {
    let info = board.info();
    let limits = board.limits();
    for (field, value) in [
        ("t_max", spec.t_max),
        ("step", spec.step),
        ("gradient_step", spec.gradient_step),
    ] {
        if value.is_zero() {
            return Err(CalibrationError::ZeroDuration { field });
        }
    }
    let h = spec.gradient_step.as_secs_f64() * 1e3;
    let lowest = h + 1.0;
    // The board's heat budget (full-duty-equivalent ms, docs/wire-format.md §8.5) admits at
    // most `budget / duty` of on-time from cold: no trial longer than that is offered, so a
    // lowered budget bounds τ instead of costing refused trials.
    let heat_ceiling = f64::from(limits.heat_budget_ms) / f64::from(spec.duty.fraction()).max(1e-3);
    let ceiling = (spec.t_max.as_secs_f64() * 1e3)
        .min(f64::from(limits.max_on_ms))
        .min(heat_ceiling);
    let mut highest = ceiling - h - 1.0;
    if highest <= lowest {
        return Err(CalibrationError::NoRoom {
            ceiling_ms: ceiling,
            gradient_step_ms: h,
        });
    }
    let full_scale =
        u16::try_from((1u32 << u32::from(info.adc_bits.clamp(1, 16))) - 1).unwrap_or(u16::MAX);
    let mut runner = Runner {
        board,
        spec,
        full_scale,
        trials: 0,
        refusals: 0,
    };
    let ms = |x: f64| Duration::from_secs_f64(x.round().max(1.0) / 1e3);

    let mut tau = (spec.start.as_secs_f64() * 1e3).clamp(lowest, highest);
    let mut step = spec.step.as_secs_f64() * 1e3;
    let tolerance = spec.tolerance.as_secs_f64() * 1e3;
    let mut path = Vec::new();
    let margin = (h / 4.0).max(5.0);
    let mut last_sign = 0.0;
    let mut converged = false;
    let mut at_bound = false;
    let mut iterations = 0;
    // The best (τ, f_obj) any trial measured.
    let mut best: Option<(f64, f64)> = None;
    while iterations < spec.max_iterations.max(1) {
        // Three trials; a refused one lowers the ceiling of admissible τ and the iteration is
        // redone (longer pulses need more heat budget, so admissibility is monotone in τ).
        let trials = [tau, tau + h, tau - h];
        let mut values = [(0.0, 0.0); 3];
        let mut refused = None;
        for (slot, &t) in values.iter_mut().zip(&trials) {
            match runner.f(ms(t))? {
                Some(value) => *slot = value,
                None => {
                    refused = Some(t);
                    break;
                }
            }
        }
        if let Some(t) = refused {
            highest = highest.min(t - h - margin);
            if highest <= lowest || runner.refusals > MAX_REFUSALS {
                return Err(CalibrationError::Refused {
                    tau_ms: t,
                    duty: spec.duty,
                    max_on_ms: limits.max_on_ms,
                });
            }
            tau = tau.min(highest);
            continue;
        }
        iterations += 1;
        for (&t, &(_, f)) in trials.iter().zip(&values) {
            let t = ms(t).as_secs_f64() * 1e3;
            if best.is_none_or(|(_, b)| f > b) {
                best = Some((t, f));
            }
        }
        let [(delta, f_obj), (_, f_plus), (_, f_minus)] = values;
        let gradient = (f_plus - f_minus) / (2.0 * h);
        let sign = if gradient > 0.0 {
            1.0
        } else if gradient < 0.0 {
            -1.0
        } else {
            0.0
        };
        if last_sign != 0.0 && sign != last_sign {
            step *= 0.5;
        } else if last_sign != 0.0 {
            step *= 1.2;
        }
        last_sign = sign;
        let next = (tau + sign * step).clamp(lowest, highest);
        let step_ms = next - tau;
        path.push(Iteration {
            tau_ms: tau,
            delta,
            f_obj,
            gradient,
            step_ms,
        });
        // at a bound with the gradient pointing out of the admissible range: constrained optimum
        at_bound = sign != 0.0 && step_ms.abs() < 0.5;
        if step < tolerance || sign == 0.0 || at_bound {
            converged = true;
            break;
        }
        tau = next;
    }
    let (optimum_ms, f_obj) = best.unwrap_or((tau, 0.0));
    Ok(Calibration {
        optimum_ms,
        f_obj,
        converged,
        at_bound,
        ceiling_ms: highest + h,
        path,
        trials: runner.trials,
        refused: runner.refusals,
    })
}
