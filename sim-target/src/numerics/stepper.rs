//! Error-controlled steps on a [`SmallOde`]: the step-size controller, event location inside a
//! step and the cubic Hermite interpolant between step ends.
//!
//! * **Error norm**: the weighted max norm `maxᵢ |eᵢ| / (atolᵢ + rtol·max(|y₀ᵢ|, |y₁ᵢ|))` of
//!   the embedded estimate ([`Tolerance::norm`]), per-unit absolute tolerances. A non-finite
//!   state or estimate rejects the step.
//! * **Controller**: `h_new = h·min(5, max(0.2, 0.9·err^{−1/4}))` (the estimate is of order 4
//!   in `h`); a rejected step retries with that `h`, a non-finite one with `h/4`. The accepted
//!   proposal is carried to the next step — across the board's calls, which are not step ends
//!   for a coil whose drive did not change.
//! * **Events**: after an accepted step the model's event functions are compared at both
//!   ends; the first sign change is located on the Hermite interpolant (Illinois regula falsi,
//!   to 1e-12 of the step) and the step is taken again, exactly, up to that instant. The model
//!   then changes its discrete state there (a hysteresis reversal) or merely restarts (a kink
//!   of the branch at a band edge).

use super::exprb::{Step, exprb43_with};
use super::ode::{EventValues, SmallOde, Tolerance};

/// Smallest step the controller may take before it reports failure (s).
pub const MIN_STEP_S: f64 = 1e-13;

/// Most rejections in a row before a step is reported as failed.
const MAX_REJECTIONS: u32 = 60;

/// Why a step could not be taken.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepFailure {
    /// The controller shrank the step below [`MIN_STEP_S`] (or rejected
    /// too often) without meeting the tolerance.
    #[error("step size underflow: {rejections} rejections down to h = {step_s:e} s")]
    Underflow {
        /// The last step tried (s).
        step_s: f64,
        /// Rejections in a row.
        rejections: u32,
    },
    /// The state or its derivative is not finite at the step start.
    #[error("non-finite state or derivative at the step start")]
    NonFinite,
}

/// An accepted step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accepted<const N: usize, const Q: usize> {
    /// Its length (s): the length tried, or shorter when it ends on an event.
    pub h: f64,
    /// The step.
    pub step: Step<N, Q>,
    /// `f` and `J` at its end (the next step's start).
    pub f1: [f64; N],
    /// Jacobian at its end.
    pub j1: [[f64; N]; N],
    /// The event it ends on (index into the model's event functions), if any.
    pub event: Option<usize>,
    /// The proposal for the next step (s).
    pub h_next: f64,
    /// Rejected attempts before it.
    pub rejections: u32,
    /// Derivative evaluations it took (rejected attempts, event location and the end included).
    pub evaluations: u32,
}

/// Cubic Hermite interpolant between `(y₀, f₀)` and `(y₁, f₁)` over a step `h`, at `θ ∈ [0, 1]`.
///
/// ```
/// use meshworm_sim::numerics::stepper::hermite;
/// // exact for cubics: y = t³ on [0, 1]
/// let y = hermite(&[0.0], &[0.0], &[1.0], &[3.0], 1.0, 0.5);
/// assert!((y[0] - 0.125).abs() < 1e-15);
/// ```
pub fn hermite<const N: usize>(
    y0: &[f64; N],
    f0: &[f64; N],
    y1: &[f64; N],
    f1: &[f64; N],
    h: f64,
    theta: f64,
) -> [f64; N] {
    let t = theta;
    let t2 = t * t;
    let t3 = t2 * t;
    let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
    let h10 = t3 - 2.0 * t2 + t;
    let h01 = -2.0 * t3 + 3.0 * t2;
    let h11 = t3 - t2;
    let mut out = [0.0; N];
    for i in 0..N {
        out[i] = h00 * y0[i] + h10 * h * f0[i] + h01 * y1[i] + h11 * h * f1[i];
    }
    out
}

/// Root of `g(θ)` on `[0, 1]` with `g(0)·g(1) < 0` (Illinois regula falsi).
fn locate(mut g: impl FnMut(f64) -> f64, g0: f64, g1: f64) -> f64 {
    let (mut a, mut b) = (0.0_f64, 1.0_f64);
    let (mut ga, mut gb) = (g0, g1);
    let mut side = 0;
    for _ in 0..60 {
        let c = if (gb - ga).abs() > 0.0 {
            (a * gb - b * ga) / (gb - ga)
        } else {
            0.5 * (a + b)
        };
        let c = if c.is_finite() && c > a && c < b {
            c
        } else {
            0.5 * (a + b)
        };
        let gc = g(c);
        if gc == 0.0 || (b - a) < 1e-12 {
            return c;
        }
        if (gc > 0.0) == (ga > 0.0) {
            a = c;
            ga = gc;
            if side == -1 {
                gb *= 0.5;
            }
            side = -1;
        } else {
            b = c;
            gb = gc;
            if side == 1 {
                ga *= 0.5;
            }
            side = 1;
        }
    }
    b
}

fn changed(g0: f64, g1: f64) -> bool {
    (g0 < 0.0 && g1 >= 0.0) || (g0 > 0.0 && g1 <= 0.0)
}

/// The error norm of a step: its states and, if the model has one, its lag.
fn norm<const N: usize, const Q: usize>(
    tol: &Tolerance<N>,
    s: &Step<N, Q>,
    y0: &[f64; N],
    lag0: Option<f64>,
) -> f64 {
    let e = tol.norm(&s.error, y0, &s.y);
    match (s.lag, lag0) {
        (Some((l1, el)), Some(l0)) => e.max(tol.lag_norm(el, l0, l1)),
        _ => e,
    }
}

/// Locates event `k` (values `g0` at the start, `g1` at the end of a trial step of length `h`)
/// on the method's own steps — exact on the linear part, where the steps are long and a cubic
/// interpolant is poor — starting from the estimate `theta` (Illinois regula falsi); returns
/// the step up to it.
#[allow(clippy::too_many_arguments)]
fn land_on_event<O, const N: usize, const Q: usize>(
    ode: &O,
    y0: &[f64; N],
    f0: &[f64; N],
    j0: &[[f64; N]; N],
    h: f64,
    k: usize,
    (g0, g1): (f64, f64),
    theta: f64,
    evaluations: &mut u32,
    lag0: Option<f64>,
) -> (f64, Step<N, Q>)
where
    O: SmallOde<N, Q> + ?Sized,
{
    let mut real = |th: f64| -> (f64, Step<N, Q>) {
        let s: Step<N, Q> = exprb43_with(ode, y0, f0, j0, th * h, lag0);
        *evaluations += s.evaluations;
        let g = ode.events(&s.y).as_slice().get(k).copied().unwrap_or(0.0);
        (if g.is_finite() { g } else { g1 }, s)
    };
    let scale = g0.abs() + g1.abs();
    let (mut a, mut ga) = (0.0_f64, g0);
    let (mut b, mut gb) = (1.0_f64, g1);
    let mut theta = theta.clamp(1e-9, 1.0 - 1e-9);
    let mut side = 0;
    let mut best = real(theta);
    for _ in 0..40 {
        let gc = best.0;
        if gc.abs() <= 1e-12 * scale || (b - a) * h <= 1e-13 {
            break;
        }
        if (gc > 0.0) == (ga > 0.0) {
            a = theta;
            ga = gc;
            if side == -1 {
                gb *= 0.5;
            }
            side = -1;
        } else {
            b = theta;
            gb = gc;
            if side == 1 {
                ga *= 0.5;
            }
            side = 1;
        }
        let c = (a * gb - b * ga) / (gb - ga);
        theta = if c.is_finite() && c > a && c < b {
            c
        } else {
            0.5 * (a + b)
        };
        best = real(theta);
    }
    (theta, best.1)
}

/// The first sign change of an event function (not `skip`) between two states of a trial
/// step, located on the cubic interpolant: `(event, θ, g₀, g₁)`.
#[allow(clippy::too_many_arguments)]
fn crossing<O, const N: usize, const Q: usize>(
    ode: &O,
    y0: &[f64; N],
    f0: &[f64; N],
    y1: &[f64; N],
    f1: &[f64; N],
    h: f64,
    skip: Option<usize>,
    (e0, e1): (&EventValues, &EventValues),
) -> Option<(usize, f64, f64, f64)>
where
    O: SmallOde<N, Q> + ?Sized,
{
    let mut first: Option<(usize, f64, f64, f64)> = None;
    for (k, (&g0, &g1)) in e0.as_slice().iter().zip(e1.as_slice()).enumerate() {
        if !changed(g0, g1) || skip == Some(k) {
            continue;
        }
        let theta = locate(
            |th| {
                let y = hermite(y0, f0, y1, f1, h, th);
                ode.events(&y).as_slice().get(k).copied().unwrap_or(0.0)
            },
            g0,
            g1,
        );
        if theta * h <= 1e-12 {
            continue;
        }
        if first.is_none_or(|(_, t, _, _)| theta < t) {
            first = Some((k, theta, g0, g1));
        }
    }
    first
}

/// Takes one error-controlled exprb43 step from `y₀` (with `f₀`, `J₀` there), trying `h_try`
/// (at most `h_max`, which the step never passes), ending early on the first event. `skip`
/// is the event the previous step landed on: it is not located again in this step (the state
/// sits on it, within the interpolant's accuracy). A trial step that fails the tolerance but
/// crosses an event is first retried up to the event (a kink of the right-hand side there is
/// what made it fail).
///
/// # Errors
/// [`StepFailure`] if the state is not finite or the tolerance cannot be met.
#[allow(clippy::too_many_arguments)]
pub fn adaptive_step<O, const N: usize, const Q: usize>(
    ode: &O,
    y0: &[f64; N],
    f0: &[f64; N],
    j0: &[[f64; N]; N],
    h_try: f64,
    h_max: f64,
    tol: &Tolerance<N>,
    skip: Option<usize>,
    lag0: Option<f64>,
) -> Result<Accepted<N, Q>, StepFailure>
where
    O: SmallOde<N, Q> + ?Sized,
{
    if !(y0.iter().chain(f0).all(|v| v.is_finite()) && j0.iter().flatten().all(|v| v.is_finite())) {
        return Err(StepFailure::NonFinite);
    }
    let mut h = h_try.min(h_max);
    let mut rejections = 0u32;
    let mut evaluations = 0u32;
    let e0 = ode.events(y0);
    let grow = |err: f64| {
        if err > 0.0 {
            (0.9 * err.powf(-0.25)).clamp(0.2, 5.0)
        } else {
            5.0
        }
    };
    loop {
        if h.is_nan() || h < MIN_STEP_S.min(h_max) || rejections > MAX_REJECTIONS {
            return Err(StepFailure::Underflow {
                step_s: h,
                rejections,
            });
        }
        let s: Step<N, Q> = exprb43_with(ode, y0, f0, j0, h, lag0);
        evaluations += s.evaluations;
        let finite = s.y.iter().all(|v| v.is_finite()) && s.dq.iter().all(|v| v.is_finite());
        let err = if finite {
            norm(tol, &s, y0, lag0)
        } else {
            f64::INFINITY
        };
        // the end's event values first: a step that fails the tolerance and crosses no event
        // is retried without the end's derivative and Jacobian
        let e1 = if finite { Some(ode.events(&s.y)) } else { None };
        let crosses = e1.as_ref().is_some_and(|e1| {
            e0.as_slice()
                .iter()
                .zip(e1.as_slice())
                .enumerate()
                .any(|(k, (&g0, &g1))| changed(g0, g1) && skip != Some(k))
        });
        if let (Some(e1), true) = (e1.as_ref(), err <= 1.0 || crosses) {
            let (f1, j1) = ode.rhs_jacobian(&s.y);
            evaluations += 1;
            if let Some((k, theta, g0, g1)) = crossing(ode, y0, f0, &s.y, &f1, h, skip, (&e0, e1)) {
                let (theta, se) = land_on_event(
                    ode,
                    y0,
                    f0,
                    j0,
                    h,
                    k,
                    (g0, g1),
                    theta,
                    &mut evaluations,
                    lag0,
                );
                let he = theta * h;
                let ee = norm(tol, &se, y0, lag0);
                if !(he > 1e-12 && ee <= 1.0 && se.y.iter().all(|v| v.is_finite())) {
                    // the step up to the event is not accurate enough yet: retry shorter,
                    // never past the event
                    rejections += 1;
                    let shrink = if ee.is_finite() && ee > 0.0 {
                        (0.9 * ee.powf(-0.25)).clamp(0.2, 0.9)
                    } else {
                        0.25
                    };
                    h = (he * shrink).max(h * 1e-3);
                    continue;
                }
                {
                    let (fe, je) = ode.rhs_jacobian(&se.y);
                    evaluations += 1;
                    let h_next = if err <= 1.0 {
                        h * grow(err)
                    } else {
                        he * grow(ee)
                    };
                    return Ok(Accepted {
                        h: he,
                        step: se,
                        f1: fe,
                        j1: je,
                        event: Some(k),
                        h_next: h_next.max(he),
                        rejections,
                        evaluations,
                    });
                }
            }
            if err <= 1.0 {
                // no growth straight after a rejection (the estimate just failed at a larger h)
                let g = if rejections > 0 {
                    grow(err).min(1.0)
                } else {
                    grow(err)
                };
                return Ok(Accepted {
                    h,
                    step: s,
                    f1,
                    j1,
                    event: None,
                    h_next: h * g,
                    rejections,
                    evaluations,
                });
            }
        }
        rejections += 1;
        h *= if err.is_finite() {
            (0.9 * err.powf(-0.25)).clamp(0.2, 0.9)
        } else {
            0.25
        };
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::numerics::ode::EventValues;

    /// y′ = 1 − y·(1 + 1e5·s(y)) with a kink at y = 0.5 (s = 0 below, 1 above), event there.
    struct Kink;
    impl SmallOde<1, 0> for Kink {
        fn rhs(&self, y: &[f64; 1]) -> [f64; 1] {
            [1.0 - y[0]]
        }
        fn rhs_jacobian(&self, y: &[f64; 1]) -> ([f64; 1], [[f64; 1]; 1]) {
            (self.rhs(y), [[-1.0]])
        }
        fn quadrature(&self, _y: &[f64; 1]) -> ([f64; 0], [[f64; 1]; 0]) {
            ([], [])
        }
        fn events(&self, y: &[f64; 1]) -> EventValues {
            let mut e = EventValues::NONE;
            e.push(y[0] - 0.5);
            e
        }
    }

    #[test]
    fn an_event_is_landed_on() {
        let tol = Tolerance {
            rtol: 1e-6,
            atol: [1e-9],
            lag_atol: 1e-9,
        };
        let y0 = [0.0];
        let (f0, j0) = Kink.rhs_jacobian(&y0);
        let a: Accepted<1, 0> =
            adaptive_step(&Kink, &y0, &f0, &j0, 10.0, 10.0, &tol, None, None).unwrap();
        // linear problem: the step is exact, the error zero, the event at t = ln 2
        assert_eq!(a.event, Some(0));
        assert!((a.h - 2f64.ln()).abs() < 1e-9, "{}", a.h);
        assert!((a.step.y[0] - 0.5).abs() < 1e-9);
        // the next step from the event does not stop on it again
        let b: Accepted<1, 0> = adaptive_step(
            &Kink, &a.step.y, &a.f1, &a.j1, 1.0, 1.0, &tol, a.event, None,
        )
        .unwrap();
        assert_eq!(b.event, None);
        assert_eq!(b.h, 1.0);
    }
}
