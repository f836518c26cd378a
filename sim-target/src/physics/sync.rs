//! When the mechanics is re-solved, and how the coils' fractions are read between their step
//! ends.
//!
//! The coils step on their own sequences ([`super::coil`]); the mechanics (coil force,
//! tendons, ground) depends on all the fractions at one instant. Between a coil's step ends its
//! fraction is the cubic Hermite interpolant of the step ends' `(ξ, dξ/dt)` ([`Knot`]s). The
//! mechanics is re-solved — and the ground moved along the radii since the last solve — at the
//! first instant some fraction has moved by `fraction_tolerance` since the last solve, located
//! on those interpolants. The instants therefore do not depend on the coils' step sizes, on
//! the step cap or on how often the board calls: only on the trajectory and the tolerance.

use super::coil::Knot;

/// The fraction of one coil at `t`, from its knots (sorted by time) and the end of the step
/// that runs ahead of them (`tail`); constant beyond the last.
pub fn fraction_at(knots: &[Knot], tail: Option<&Knot>, t: f64) -> f64 {
    let mut prev: Option<&Knot> = None;
    for k in knots.iter().chain(tail) {
        if k.t >= t {
            return match prev {
                Some(a) if k.t > a.t => hermite(a, k, t),
                _ => k.xi,
            };
        }
        prev = Some(k);
    }
    prev.map_or(f64::NAN, |k| k.xi)
}

/// Cubic Hermite interpolant of ξ between two knots, kept within [0, 1] and monotone between
/// them (the knot rates limited as Fritsch and Carlson do, see [`monotone_rates`]).
fn hermite(a: &Knot, b: &Knot, t: f64) -> f64 {
    let h = b.t - a.t;
    let s = ((t - a.t) / h).clamp(0.0, 1.0);
    let s2 = s * s;
    let s3 = s2 * s;
    let (ra, rb) = monotone_rates(a, b);
    let v = (2.0 * s3 - 3.0 * s2 + 1.0) * a.xi
        + (s3 - 2.0 * s2 + s) * h * ra
        + (-2.0 * s3 + 3.0 * s2) * b.xi
        + (s3 - s2) * h * rb;
    v.clamp(0.0, 1.0)
}

/// The knot rates the interpolant uses between `a` and `b`: the knots' own rates where they
/// agree with the secant (same sign, at most three times as steep, Fritsch–Carlson), cut back
/// otherwise, so that ξ between two step ends never leaves the range of its ends.
///
/// Why: with stiff rate kinetics (k up to 1e7 1/s) a step end's rate `k·(ξ_eq − ξ)` carries
/// the end's error in ξ multiplied by k; unlimited, it bent the interpolant beyond the step's
/// ends, the mechanics saw fractions the coil never had (ten times the re-solves) and the body
/// moved 34 % less at k = 1e7 than at k = 5e4.
fn monotone_rates(a: &Knot, b: &Knot) -> (f64, f64) {
    let h = b.t - a.t;
    let secant = (b.xi - a.xi) / h;
    if secant == 0.0 || !secant.is_finite() {
        return (0.0, 0.0);
    }
    let alpha = (a.rate / secant).max(0.0);
    let beta = (b.rate / secant).max(0.0);
    let norm2 = alpha * alpha + beta * beta;
    if norm2 > 9.0 {
        let tau = 3.0 / norm2.sqrt();
        (tau * alpha * secant, tau * beta * secant)
    } else {
        (alpha * secant, beta * secant)
    }
}

/// The fraction on one interval between consecutive knot times: what [`fraction_at`] gives
/// for every `t` strictly inside it, evaluated without scanning the knots.
#[derive(Clone, Copy)]
enum Piece<'a> {
    /// The Hermite interpolant between two knots.
    Cubic(&'a Knot, &'a Knot),
    /// A constant (before the first knot, beyond the last, or between knots at one instant).
    Constant(f64),
}

impl Piece<'_> {
    /// The piece of the interval `(left, right)` (no knot time strictly inside): the last knot
    /// at or before `left` and the first at or after `right`, as [`fraction_at`] picks them.
    fn of<'a>(knots: &'a [Knot], tail: Option<&'a Knot>, left: f64, right: f64) -> Piece<'a> {
        let mut prev: Option<&Knot> = None;
        for k in knots.iter().chain(tail) {
            if k.t >= right && k.t > left {
                return match prev {
                    Some(a) if k.t > a.t => Piece::Cubic(a, k),
                    _ => Piece::Constant(k.xi),
                };
            }
            prev = Some(k);
        }
        Piece::Constant(prev.map_or(f64::NAN, |k| k.xi))
    }

    fn at(self, t: f64) -> f64 {
        match self {
            Piece::Cubic(a, b) => hermite(a, b, t),
            Piece::Constant(v) => v,
        }
    }
}

/// The first instant in `(from, until]` at which the fraction is `tol` or more away from
/// `reference`, if any (located to 1e-10 s by bisection on the interpolant).
pub fn first_departure(
    knots: &[Knot],
    tail: Option<&Knot>,
    from: f64,
    until: f64,
    reference: f64,
    tol: f64,
) -> Option<f64> {
    let away = |v: f64| (v - reference).abs() >= tol;
    let mut prev_t = from;
    // the right ends of the knot intervals inside (from, until], then until itself
    let ends = knots
        .iter()
        .chain(tail)
        .map(|k| k.t)
        .filter(|&t| t > from && t < until)
        .chain(std::iter::once(until));
    for end in ends {
        if away(fraction_at(knots, tail, end)) {
            // no knot time lies strictly inside (prev_t, end): one piece serves every probe
            let piece = Piece::of(knots, tail, prev_t, end);
            let (mut a, mut b) = (prev_t, end);
            for _ in 0..60 {
                if b - a <= 1e-10 {
                    break;
                }
                let m = 0.5 * (a + b);
                if away(piece.at(m)) {
                    b = m;
                } else {
                    a = m;
                }
            }
            return Some(b);
        }
        prev_t = end;
    }
    None
}

/// Drops the knots wholly before `t` (keeping the one at or before it).
pub fn prune(knots: &mut Vec<Knot>, t: f64) {
    let keep_from = knots.iter().rposition(|k| k.t <= t).unwrap_or(0);
    if keep_from > 0 {
        knots.drain(..keep_from);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn departures_are_located_between_knots() {
        // ξ = 1 − t on [0, 1] (exact for the cubic)
        let k = |t: f64, xi: f64| Knot {
            t,
            xi,
            rate: -1.0,
            temperature_c: 0.0,
            temperature_rate: 0.0,
            mesh_c: 0.0,
            mesh_rate: 0.0,
            energy_j: 0.0,
            dense: None,
        };
        let knots = [k(0.0, 1.0), k(1.0, 0.0)];
        let t = first_departure(&knots, None, 0.0, 1.0, 1.0, 0.25).unwrap();
        assert!((t - 0.25).abs() < 1e-9, "{t}");
        assert!(first_departure(&knots, None, 0.0, 0.2, 1.0, 0.25).is_none());
        assert!((fraction_at(&knots, None, 0.5) - 0.5).abs() < 1e-15);
        let mut v = knots.to_vec();
        prune(&mut v, 1.0);
        assert_eq!(v.len(), 1);
    }
}
