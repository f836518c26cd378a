//! Integration of one coil's thermal and phase state in virtual time: the error-controlled
//! default (exprb43 with its embedded estimate) and the fixed-step comparison methods, over
//! the ODE the wire model supplies ([`super::thermal::AlgebraicOde`],
//! [`super::thermal::RateOde`]).
//!
//! # Steps, switches and the board's calls
//!
//! Each coil keeps its own step sequence. A step ends only where it must:
//!
//! * at the coil's **switching instants** — a gate change (the board calls
//!   [`crate::physics::World::advance`] with new duties) or, with switched PWM, each PWM edge;
//! * at **events** located inside the step ([`crate::numerics::stepper`]): a hysteresis
//!   reversal (the branch is changed there, exactly) or a band edge of the cosine hysteron (a
//!   kink of ξ(T));
//! * where the controller's proposal or the step cap (`numerics.max_step_s`) ends it.
//!
//! The board's other calls (every 10 ms of an idle wait, every frame) are *not* step ends: the
//! default method's accepted step may run ahead of the world's time (its drive is known to
//! hold until the next switch), and the state at the world's time is read from it by taking
//! the same step, shortened, from the committed state ([`WireModel::view`]) — the method's own
//! solution, not an interpolation. If the drive then changes before the step's end, the step
//! is taken again up to the switch ([`WireModel::switch`]). The controller's proposal carries
//! across calls and switches.
//!
//! The fixed-step methods step `max_step_s` at a time (exponential Euler optionally limited
//! to `max_temperature_step_k` kelvin per sub-step), ending exactly on every call, with the
//! branch decided after each step.

use super::thermal::{CoilState, Direction, Path, WireModel};
use crate::numerics::exprb::{Step, dense, dense_lag, exp_euler, exprb43_with, rk4};
use crate::numerics::ode::{SmallOde, Tolerance};
use crate::numerics::stepper::{StepFailure, adaptive_step};
use crate::numerics::{Counters, Method};

/// How every coil of a world is integrated (the scene's `[numerics]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoilSettings {
    /// Method.
    pub method: Method,
    /// Relative tolerance (adaptive method).
    pub rtol: f64,
    /// Absolute tolerance of the wire temperature (K).
    pub atol_k: f64,
    /// Absolute tolerance of the martensite fraction.
    pub atol_fraction: f64,
    /// Step cap (s); the fixed step of the fixed-step methods.
    pub max_step_s: f64,
    /// Exponential Euler's sub-step limit (K per sub-step), if any.
    pub max_temperature_step_k: Option<f64>,
    /// Switched PWM at this frequency (Hz) for duties strictly between 0 and 1.
    pub pwm_hz: Option<f64>,
}

/// Why a coil could not be advanced.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CoilError {
    /// The state became NaN or infinite.
    #[error("non-finite coil state at t = {time_s} s")]
    NonFinite {
        /// When.
        time_s: f64,
    },
    /// The error-controlled step could not meet the tolerance.
    #[error("step control failed at t = {time_s} s: {failure}")]
    StepControl {
        /// When.
        time_s: f64,
        /// What failed.
        failure: StepFailure,
    },
    /// A fixed step too small to advance the clock at this time.
    #[error("step {step_s:e} s does not advance the clock at t = {time_s} s")]
    StepTooSmall {
        /// When.
        time_s: f64,
        /// The step.
        step_s: f64,
    },
}

/// The fraction of one coil at a step end, with its rate (a knot of the cubic interpolant the
/// mechanics reads ξ from between step ends).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Knot {
    /// Time (s).
    pub t: f64,
    /// Martensite fraction.
    pub xi: f64,
    /// dξ/dt (1/s).
    pub rate: f64,
    /// Wire temperature (°C).
    pub temperature_c: f64,
    /// dT/dt (K/s).
    pub temperature_rate: f64,
    /// Mesh temperature at the coil (°C).
    pub mesh_c: f64,
    /// Its rate (K/s).
    pub mesh_rate: f64,
    /// Electrical energy drawn so far (J).
    pub energy_j: f64,
    /// The error-controlled step that ends here, for its continuous extension.
    pub dense: Option<DenseStep>,
}

/// What the continuous extension of one exprb43 step needs ([`crate::numerics::exprb::dense`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DenseStep {
    /// Start (s).
    pub t0: f64,
    /// Length (s).
    pub h: f64,
    /// States in use (1 or 2).
    pub n: usize,
    /// State at the start.
    pub y0: [f64; 2],
    /// Its derivative.
    pub f0: [f64; 2],
    /// The Jacobian there.
    pub jac: [[f64; 2]; 2],
    /// The remainders D₂, D₃.
    pub remainders: [[f64; 2]; 2],
    /// The mesh lag at the start.
    pub mesh0: f64,
}

impl DenseStep {
    /// The state at `t` (within the step).
    pub fn at(&self, t: f64) -> [f64; 2] {
        let theta = if self.h > 0.0 {
            (t - self.t0) / self.h
        } else {
            1.0
        };
        if self.n == 2 {
            dense(
                &self.y0,
                &self.f0,
                &self.jac,
                self.h,
                &self.remainders,
                theta,
            )
        } else {
            let y = dense(
                &[self.y0[0]],
                &[self.f0[0]],
                &[[self.jac[0][0]]],
                self.h,
                &[[self.remainders[0][0]], [self.remainders[1][0]]],
                theta,
            );
            [y[0], self.y0[1]]
        }
    }
}

/// A step accepted but not yet committed (it runs ahead of the world's time).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    end: f64,
    h: f64,
    /// dT/dt at the step's start.
    f0_t: f64,
    dense: Option<DenseStep>,
    /// The mesh lag at the end, integrated with the step (exprb43).
    lag: Option<f64>,
    y: [f64; 2],
    dq: [f64; 2],
    f1: [f64; 2],
    j1: [[f64; 2]; 2],
    event: Option<usize>,
}

/// The integrator's memory of one coil.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Track {
    /// Time of the committed state (s).
    pub time: f64,
    /// Step proposal (s); 0 = none yet.
    h: f64,
    /// `f` and `J` at the committed state for the current drive and branch.
    fj: Option<([f64; 2], [[f64; 2]; 2])>,
    pending: Option<Pending>,
    /// The event the last committed step landed on.
    landed: Option<usize>,
}

fn to_n<const N: usize>(y: &[f64; 2]) -> [f64; N] {
    let mut out = [0.0; N];
    out.copy_from_slice(&y[..N]);
    out
}

fn from_n<const N: usize>(y: &[f64; N]) -> [f64; 2] {
    let mut out = [0.0; 2];
    out[..N].copy_from_slice(y);
    out
}

fn jac_to_n<const N: usize>(j: &[[f64; 2]; 2]) -> [[f64; N]; N] {
    let mut out = [[0.0; N]; N];
    for (o, row) in out.iter_mut().zip(j) {
        o.copy_from_slice(&row[..N]);
    }
    out
}

fn jac_from_n<const N: usize>(j: &[[f64; N]; N]) -> [[f64; 2]; 2] {
    let mut out = [[0.0; 2]; 2];
    for (o, row) in out.iter_mut().zip(j) {
        o[..N].copy_from_slice(row);
    }
    out
}

/// What one step produced, before it is committed.
struct Taken {
    pending: Pending,
    h_next: f64,
    rejections: u32,
    evaluations: u32,
}

/// One adaptive step of an `N`-state ODE from the committed state of `s`.
fn adaptive<const N: usize, O: SmallOde<N, 2>>(
    ode: &O,
    s: &CoilState,
    y: &[f64; 2],
    set: &CoilSettings,
    h_max: f64,
) -> Result<Taken, CoilError> {
    let yn = to_n::<N>(y);
    let (f0, j0, extra) = match s.track.fj {
        Some((f, j)) => (to_n::<N>(&f), jac_to_n::<N>(&j), 0),
        None => {
            let (f, j) = ode.rhs_jacobian(&yn);
            (f, j, 1)
        }
    };
    let atol = [set.atol_k, set.atol_fraction];
    let tol = Tolerance {
        rtol: set.rtol,
        atol: to_n::<N>(&atol),
        lag_atol: set.atol_k,
    };
    let h_try = if s.track.h > 0.0 {
        s.track.h
    } else {
        // first step: a small fraction of the cap; the controller grows it ×5 per step
        (1e-4_f64).min(h_max)
    };
    let lag0 = Some(s.mesh_temperature_c);
    let a = adaptive_step(ode, &yn, &f0, &j0, h_try, h_max, &tol, s.track.landed, lag0).map_err(
        |failure| CoilError::StepControl {
            time_s: s.track.time,
            failure,
        },
    )?;
    // a step cut short by the cap or a switch keeps the larger proposal
    let h_next = if a.h >= h_max * (1.0 - 1e-12) && a.event.is_none() {
        a.h_next.max(h_try)
    } else {
        a.h_next
    };
    Ok(Taken {
        pending: Pending {
            end: s.track.time + a.h,
            h: a.h,
            f0_t: f0[0],
            lag: a.step.lag.map(|l| l.0),
            dense: Some(DenseStep {
                t0: s.track.time,
                h: a.h,
                n: N,
                y0: *y,
                f0: from_n(&f0),
                jac: jac_from_n(&j0),
                remainders: [from_n(&a.step.remainders[0]), from_n(&a.step.remainders[1])],
                mesh0: s.mesh_temperature_c,
            }),
            y: from_n(&a.step.y),
            dq: a.step.dq,
            f1: from_n(&a.f1),
            j1: jac_from_n(&a.j1),
            event: a.event,
        },
        h_next,
        rejections: a.rejections,
        evaluations: a.evaluations + extra,
    })
}

/// The same exprb43 step as [`adaptive`] took, shortened to `h` (no error check: a shorter
/// step of an accepted one).
fn shortened<const N: usize, O: SmallOde<N, 2>>(
    ode: &O,
    s: &CoilState,
    y: &[f64; 2],
    h: f64,
) -> Step<N, 2> {
    let yn = to_n::<N>(y);
    let (f0, j0) = match s.track.fj {
        Some((f, j)) => (to_n::<N>(&f), jac_to_n::<N>(&j)),
        None => ode.rhs_jacobian(&yn),
    };
    exprb43_with(ode, &yn, &f0, &j0, h, Some(s.mesh_temperature_c))
}

/// One fixed step of the comparison methods.
fn fixed<const N: usize, O: SmallOde<N, 2>>(
    ode: &O,
    y: &[f64; 2],
    h: f64,
    m: Method,
) -> Step<N, 2> {
    let yn = to_n::<N>(y);
    match m {
        Method::Rk4 => rk4(ode, &yn, h),
        _ => exp_euler(ode, &yn, h),
    }
}

impl WireModel {
    /// dTₘ/dt of a coil now.
    fn mesh_rate(&self, s: &CoilState) -> f64 {
        self.mesh_lag::<2>().map_or(0.0, |l| {
            l.rate(&[s.temperature_c, s.xi], s.mesh_temperature_c)
        })
    }

    /// The mesh lag at `tau` into a dense step.
    fn dense_mesh(&self, d: &DenseStep, lag: &crate::numerics::ode::Lag<2>, tau: f64) -> f64 {
        let theta = if d.h > 0.0 { tau / d.h } else { 1.0 };
        if d.n == 2 {
            dense_lag(
                lag,
                d.mesh0,
                &d.y0,
                &d.f0,
                &d.jac,
                d.h,
                &d.remainders,
                theta,
            )
        } else {
            let l1 = crate::numerics::ode::Lag {
                beta: lag.beta,
                c: [lag.c[0]],
                e: lag.e,
            };
            dense_lag(
                &l1,
                d.mesh0,
                &[d.y0[0]],
                &[d.f0[0]],
                &[[d.jac[0][0]]],
                d.h,
                &[[d.remainders[0][0]], [d.remainders[1][0]]],
                theta,
            )
        }
    }

    /// The instantaneous duty at `t` for an averaged duty `duty`, and the next PWM edge after
    /// `t` (∞ without switched PWM).
    fn pwm_piece(&self, t: f64, duty: f64, pwm_hz: Option<f64>) -> (f64, f64) {
        match pwm_hz {
            Some(hz) if duty > 0.0 && duty < 1.0 && hz > 0.0 => {
                let period = 1.0 / hz;
                let k = (t / period + 1e-9).floor();
                let start = k * period;
                let off = start + duty * period;
                if t < off - 1e-12 * period {
                    (1.0, off)
                } else {
                    (0.0, start + period)
                }
            }
            _ => (duty, f64::INFINITY),
        }
    }

    /// Starts integrating `s` at time `t` (its initial state) with duty `duty`.
    pub fn start(&self, s: &mut CoilState, t: f64, duty: f64) {
        s.track = Track {
            time: t,
            ..Track::default()
        };
        s.duty = duty;
    }

    /// Time of the end of the step that runs ahead of the committed state, if any.
    pub fn pending_end(&self, s: &CoilState) -> Option<f64> {
        s.track.pending.map(|p| p.end)
    }

    /// The fraction and its rate at the end of the pending step (the mechanics' last knot).
    pub fn pending_knot(&self, s: &CoilState) -> Option<Knot> {
        let p = s.track.pending?;
        let (xi, rate) = self.fraction_and_rate(&s.branch, &p.y, &p.f1);
        Some(Knot {
            t: p.end,
            xi,
            rate,
            temperature_c: p.y[0],
            temperature_rate: p.f1[0],
            mesh_c: s.mesh_temperature_c,
            mesh_rate: 0.0,
            energy_j: s.energy_in_j + p.dq[0],
            dense: p.dense,
        })
    }

    /// The committed state as a knot.
    pub fn committed_knot(&self, s: &CoilState) -> Knot {
        let y = [s.temperature_c, s.xi];
        let f = match s.track.fj {
            Some((f, _)) => f,
            None => {
                let (inst, _) = self.pwm_piece(s.track.time, s.duty, None);
                self.fj_at(s, &y, inst).0
            }
        };
        let rate = self.fraction_and_rate(&s.branch, &y, &f).1;
        Knot {
            t: s.track.time,
            xi: s.xi,
            rate,
            temperature_c: s.temperature_c,
            temperature_rate: f[0],
            mesh_c: s.mesh_temperature_c,
            mesh_rate: self.mesh_rate(s),
            energy_j: s.energy_in_j,
            dense: None,
        }
    }

    /// Commits a pending step and records its end in `knots` (twice where the derivative
    /// jumps: before and after a hysteresis reversal).
    fn commit(
        &self,
        s: &mut CoilState,
        p: &Pending,
        inst: f64,
        counters: &mut Counters,
        knots: &mut Vec<Knot>,
    ) {
        let reversed = self.commit_state(s, p, inst, counters);
        let (xi, rate) = self.fraction_and_rate(&s.branch, &p.y, &p.f1);
        knots.push(Knot {
            t: s.track.time,
            xi: if reversed { xi } else { s.xi },
            rate,
            temperature_c: s.temperature_c,
            temperature_rate: p.f1[0],
            mesh_c: s.mesh_temperature_c,
            mesh_rate: self.mesh_rate(s),
            energy_j: s.energy_in_j,
            dense: p.dense,
        });
        if reversed {
            knots.push(self.committed_knot(s));
        }
    }

    /// Commits a pending step: state, energies, peaks, mesh lag, events; returns whether the
    /// hysteresis branch reversed at its end.
    fn commit_state(
        &self,
        s: &mut CoilState,
        p: &Pending,
        inst: f64,
        counters: &mut Counters,
    ) -> bool {
        let start = s.track.time;
        let before = s.temperature_c;
        let xi_before = s.xi;
        self.set_state(s, &p.y);
        if !s.xi.is_finite() {
            s.xi = xi_before;
        }
        s.energy_in_j += p.dq[0];
        s.energy_convected_j += p.dq[1];
        if let Some(d) = p.dense {
            let along = |tau: f64| d.at(d.t0 + tau)[0];
            let lag = self.mesh_lag::<2>();
            let mesh0 = s.mesh_temperature_c;
            let mesh_along = |tau: f64| match lag {
                Some(l) => self.dense_mesh(&d, &l, tau),
                None => mesh0,
            };
            let mesh1 = p.lag.unwrap_or(mesh0);
            self.finish_dense(
                s,
                start,
                p.h,
                (before, p.f0_t, p.f1[0]),
                (mesh0, mesh1),
                &along,
                &mesh_along,
            );
        } else {
            let path = if s.xi == xi_before {
                self.linear_path(s.xi, inst)
            } else {
                Path::Linear
            };
            self.finish_step(s, start, p.h, before, path);
        }
        s.track.time = p.end;
        s.track.fj = Some((p.f1, p.j1));
        s.track.landed = p.event;
        s.track.pending = None;
        counters.steps += 1;
        if p.event == Some(Self::REVERSAL_EVENT) {
            self.reverse_branch(s);
            s.track.fj = None;
            s.track.landed = None;
            counters.events += 1;
            return true;
        } else if p.event.is_some() {
            counters.events += 1;
        }
        false
    }

    /// The hysteresis reversal at a located event: the branch turns at the current state.
    fn reverse_branch(&self, s: &mut CoilState) {
        // force the decision the event found (the state sits on the dead band's edge)
        let dir = match s.branch.direction {
            Direction::Heating => Direction::Cooling,
            Direction::Cooling => Direction::Heating,
        };
        self.rebranch(s, dir);
    }

    /// Takes one new step from the committed state towards at most `limit` (s).
    fn take(
        &self,
        s: &CoilState,
        inst: f64,
        set: &CoilSettings,
        limit: f64,
    ) -> Result<Taken, CoilError> {
        let y = [s.temperature_c, s.xi];
        let h_max = limit - s.track.time;
        if self.dimension() == 2 {
            adaptive::<2, _>(&self.rate_ode(&s.branch, inst), s, &y, set, h_max)
        } else {
            adaptive::<1, _>(&self.algebraic_ode(&s.branch, inst), s, &y, set, h_max)
        }
    }

    /// Brings the committed state exactly to `t` (shortening a pending step that passes it).
    ///
    /// # Errors
    /// [`CoilError`] if a step fails.
    pub fn land(
        &self,
        s: &mut CoilState,
        t: f64,
        set: &CoilSettings,
        counters: &mut Counters,
        knots: &mut Vec<Knot>,
    ) -> Result<(), CoilError> {
        if let Some(p) = s.track.pending
            && p.end > t
        {
            let (inst, _) = self.pwm_piece(s.track.time, s.duty, set.pwm_hz);
            let h = t - s.track.time;
            s.track.pending = None;
            if h > 0.0 {
                let y = [s.temperature_c, s.xi];
                let (yy, dq, rem, lag) = if self.dimension() == 2 {
                    let o = self.rate_ode(&s.branch, inst);
                    let st = shortened::<2, _>(&o, s, &y, h);
                    (from_n(&st.y), st.dq, st.remainders, st.lag)
                } else {
                    let o = self.algebraic_ode(&s.branch, inst);
                    let st = shortened::<1, _>(&o, s, &y, h);
                    (
                        from_n(&st.y),
                        st.dq,
                        [from_n(&st.remainders[0]), from_n(&st.remainders[1])],
                        st.lag,
                    )
                };
                counters.derivative_evaluations += 3;
                let (f1, j1) = self.fj_at(s, &yy, inst);
                let f0_t = match s.track.fj {
                    Some((f, _)) => f[0],
                    None => self.fj_at(s, &y, inst).0[0],
                };
                let (f0, j0) = match s.track.fj {
                    Some(fj) => fj,
                    None => self.fj_at(s, &y, inst),
                };
                let short = Pending {
                    end: t,
                    h,
                    f0_t,
                    lag: lag.map(|l| l.0),
                    dense: Some(DenseStep {
                        t0: s.track.time,
                        h,
                        n: self.dimension(),
                        y0: y,
                        f0,
                        jac: j0,
                        remainders: rem,
                        mesh0: s.mesh_temperature_c,
                    }),
                    y: yy,
                    dq,
                    f1,
                    j1,
                    event: None,
                };
                self.commit(s, &short, inst, counters, knots);
            }
        }
        self.cover(s, t, true, set, counters, knots)
    }

    /// `f` and `J` at `y` for the coil's branch at instantaneous duty `inst`.
    fn fj_at(&self, s: &CoilState, y: &[f64; 2], inst: f64) -> ([f64; 2], [[f64; 2]; 2]) {
        if self.dimension() == 2 {
            let (f, j) = self.rate_ode(&s.branch, inst).rhs_jacobian(&to_n::<2>(y));
            (f, j)
        } else {
            let (f, j) = self
                .algebraic_ode(&s.branch, inst)
                .rhs_jacobian(&to_n::<1>(y));
            (from_n(&f), jac_from_n(&j))
        }
    }

    /// Changes the coil's duty at `t` (a switching instant): lands the state on `t`, then
    /// takes the branch decision there.
    ///
    /// # Errors
    /// [`CoilError`] if a step fails.
    pub fn switch(
        &self,
        s: &mut CoilState,
        t: f64,
        duty: f64,
        set: &CoilSettings,
        counters: &mut Counters,
        knots: &mut Vec<Knot>,
    ) -> Result<(), CoilError> {
        self.land(s, t, set, counters, knots)?;
        s.duty = duty;
        let (inst, _) = self.pwm_piece(t, duty, set.pwm_hz);
        self.update_branch(s, inst);
        s.track.fj = None;
        s.track.landed = None;
        knots.push(self.committed_knot(s));
        Ok(())
    }

    /// Advances the coil so that its state at `until` is known: the default method's last
    /// step may end beyond `until` (unless `exact`); the fixed-step methods end on it.
    /// Each committed step's fraction is pushed to `knots`.
    ///
    /// # Errors
    /// [`CoilError`] if the state turns non-finite or the step control fails.
    pub fn cover(
        &self,
        s: &mut CoilState,
        until: f64,
        exact: bool,
        set: &CoilSettings,
        counters: &mut Counters,
        knots: &mut Vec<Knot>,
    ) -> Result<(), CoilError> {
        if set.method != Method::Exprb43 {
            return self.cover_fixed(s, until, set, counters, knots);
        }
        loop {
            let (inst, edge) = self.pwm_piece(s.track.time, s.duty, set.pwm_hz);
            if let Some(p) = s.track.pending {
                if p.end <= until {
                    self.commit(s, &p, inst, counters, knots);
                    if s.track.time >= edge - 1e-12 * edge.abs().max(1.0) {
                        // a PWM edge: the drive switches here
                        let (next, _) = self.pwm_piece(s.track.time, s.duty, set.pwm_hz);
                        self.update_branch(s, next);
                        s.track.fj = None;
                        s.track.landed = None;
                        knots.push(self.committed_knot(s));
                    }
                    continue;
                }
                return Ok(());
            }
            if s.track.time >= until {
                return Ok(());
            }
            let mut limit = (s.track.time + set.max_step_s).min(edge);
            if exact {
                limit = limit.min(until);
            }
            let taken = self.take(s, inst, set, limit)?;
            counters.rejected_steps += u64::from(taken.rejections);
            counters.derivative_evaluations += u64::from(taken.evaluations);
            counters.jacobian_evaluations += 1 + u64::from(taken.rejections);
            let mut p = taken.pending;
            // land exactly on the limit when the step was cut there
            if (p.end - limit).abs() <= 1e-12 * limit.abs().max(1.0) {
                p.end = limit;
            }
            if !(p.y.iter().all(|v| v.is_finite()) && p.dq.iter().all(|v| v.is_finite())) {
                return Err(CoilError::NonFinite { time_s: p.end });
            }
            if p.end <= s.track.time {
                return Err(CoilError::StepTooSmall {
                    time_s: s.track.time,
                    step_s: p.h,
                });
            }
            s.track.h = taken.h_next.min(set.max_step_s);
            s.track.pending = Some(p);
        }
    }

    /// The fixed-step methods: steps of `max_step_s` (exp-Euler sub-steps limited to
    /// `max_temperature_step_k`), the last one shortened onto `until`.
    fn cover_fixed(
        &self,
        s: &mut CoilState,
        until: f64,
        set: &CoilSettings,
        counters: &mut Counters,
        knots: &mut Vec<Knot>,
    ) -> Result<(), CoilError> {
        while s.track.time < until {
            let (inst, edge) = self.pwm_piece(s.track.time, s.duty, set.pwm_hz);
            let t = s.track.time;
            let stop = until.min(edge);
            let mut h = set.max_step_s.min(stop - t);
            if let (Method::ExpEuler, Some(k)) = (set.method, set.max_temperature_step_k) {
                let y = [s.temperature_c, s.xi];
                let (f, _) = self.fj_at(s, &y, inst);
                if f[0] != 0.0 {
                    h = h.min(k / f[0].abs());
                }
            }
            let mut end = t + h;
            if stop - end <= 1e-9 * h.max(1e-12) {
                end = stop;
                h = stop - t;
            }
            if end <= t {
                return Err(CoilError::StepTooSmall {
                    time_s: t,
                    step_s: h,
                });
            }
            let y = [s.temperature_c, s.xi];
            let (yy, dq, ev) = if self.dimension() == 2 {
                let st = fixed::<2, _>(&self.rate_ode(&s.branch, inst), &y, h, set.method);
                (from_n(&st.y), st.dq, st.evaluations)
            } else {
                let st = fixed::<1, _>(&self.algebraic_ode(&s.branch, inst), &y, h, set.method);
                (from_n(&st.y), st.dq, st.evaluations)
            };
            counters.derivative_evaluations += u64::from(ev);
            if set.method == Method::ExpEuler {
                counters.jacobian_evaluations += 1;
            }
            if !(yy.iter().all(|v| v.is_finite()) && dq.iter().all(|v| v.is_finite())) {
                return Err(CoilError::NonFinite { time_s: end });
            }
            let p = Pending {
                end,
                h,
                f0_t: f64::NAN,
                dense: None,
                lag: None,
                y: yy,
                dq,
                f1: [0.0; 2],
                j1: [[0.0; 2]; 2],
                event: None,
            };
            self.commit_state(s, &p, inst, counters);
            s.track.fj = None;
            // the branch is decided at every step end (no event location)
            let (next, _) = self.pwm_piece(s.track.time, s.duty, set.pwm_hz);
            self.update_branch(s, next);
            knots.push(self.committed_knot(s));
        }
        Ok(())
    }

    /// The coil's state at `t` (between its committed time and its pending step's end),
    /// without changing it: the pending step taken again, shortened to `t`, with the same
    /// bookkeeping (energies, peaks, mesh lag) as a commit.
    pub fn view(&self, s: &CoilState, t: f64, set: &CoilSettings) -> CoilState {
        let mut v = s.clone();
        let Some(p) = s.track.pending else {
            return v;
        };
        if t <= s.track.time {
            return v;
        }
        let (inst, _) = self.pwm_piece(s.track.time, s.duty, set.pwm_hz);
        let p = if t >= p.end {
            p
        } else {
            let h = t - s.track.time;
            let y = [s.temperature_c, s.xi];
            let (yy, dq, rem, lag) = if self.dimension() == 2 {
                let st = shortened::<2, _>(&self.rate_ode(&s.branch, inst), s, &y, h);
                (from_n(&st.y), st.dq, st.remainders, st.lag)
            } else {
                let st = shortened::<1, _>(&self.algebraic_ode(&s.branch, inst), s, &y, h);
                (
                    from_n(&st.y),
                    st.dq,
                    [from_n(&st.remainders[0]), from_n(&st.remainders[1])],
                    st.lag,
                )
            };
            let (f1, j1) = self.fj_at(s, &yy, inst);
            let (f0, j0) = match s.track.fj {
                Some(fj) => fj,
                None => self.fj_at(s, &y, inst),
            };
            Pending {
                end: t,
                h,
                f0_t: f0[0],
                lag: lag.map(|l| l.0),
                dense: Some(DenseStep {
                    t0: s.track.time,
                    h,
                    n: self.dimension(),
                    y0: y,
                    f0,
                    jac: j0,
                    remainders: rem,
                    mesh0: s.mesh_temperature_c,
                }),
                y: yy,
                dq,
                f1,
                j1,
                event: None,
            }
        };
        let mut scratch = Counters::default();
        self.commit_state(&mut v, &p, inst, &mut scratch);
        v
    }
}
