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
pub fn fraction_at(knots: &[Knot], tail: Option<Knot>, t: f64) -> f64 {
    let mut prev: Option<&Knot> = None;
    for k in knots.iter().chain(tail.as_ref()) {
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

/// Cubic Hermite interpolant of ξ between two knots, kept within [0, 1].
fn hermite(a: &Knot, b: &Knot, t: f64) -> f64 {
    let h = b.t - a.t;
    let s = ((t - a.t) / h).clamp(0.0, 1.0);
    let s2 = s * s;
    let s3 = s2 * s;
    let v = (2.0 * s3 - 3.0 * s2 + 1.0) * a.xi
        + (s3 - 2.0 * s2 + s) * h * a.rate
        + (-2.0 * s3 + 3.0 * s2) * b.xi
        + (s3 - s2) * h * b.rate;
    v.clamp(0.0, 1.0)
}

/// The first instant in `(from, until]` at which the fraction is `tol` or more away from
/// `reference`, if any (located to 1e-10 s by bisection on the interpolant).
pub fn first_departure(
    knots: &[Knot],
    tail: Option<Knot>,
    from: f64,
    until: f64,
    reference: f64,
    tol: f64,
) -> Option<f64> {
    let away = |t: f64| (fraction_at(knots, tail, t) - reference).abs() >= tol;
    let mut prev_t = from;
    // the right ends of the knot intervals inside (from, until], then until itself
    let ends = knots
        .iter()
        .chain(tail.as_ref())
        .map(|k| k.t)
        .filter(|&t| t > from && t < until)
        .chain(std::iter::once(until));
    for end in ends {
        if away(end) {
            let (mut a, mut b) = (prev_t, end);
            for _ in 0..60 {
                if b - a <= 1e-10 {
                    break;
                }
                let m = 0.5 * (a + b);
                if away(m) {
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
