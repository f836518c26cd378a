//! Small statistics on series: means, least-squares slopes, finite differences, filters.

/// Mean of the finite values, or NaN if there are none.
pub fn mean(values: &[f64]) -> f64 {
    let (sum, n) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// Central-difference derivative of a sampled series (one-sided at the ends).
pub fn derivative(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let n = points.len();
    (0..n)
        .filter_map(|i| {
            let a = points[i.saturating_sub(1)];
            let b = points[(i + 1).min(n - 1)];
            let dt = b.0 - a.0;
            (dt > 0.0).then(|| (points[i].0, (b.1 - a.1) / dt))
        })
        .collect()
}

/// First-order low-pass filter with cut-off `hz` (the paper filters its plots at 5 Hz).
pub fn low_pass(points: &[(f64, f64)], hz: f64) -> Vec<(f64, f64)> {
    let tau = 1.0 / (2.0 * std::f64::consts::PI * hz);
    let mut out = Vec::with_capacity(points.len());
    let mut state: Option<(f64, f64)> = None;
    for &(t, y) in points {
        let filtered = match state {
            None => y,
            Some((t0, y0)) => {
                let dt = (t - t0).max(0.0);
                let a = dt / (tau + dt);
                y0 + a * (y - y0)
            }
        };
        state = Some((t, filtered));
        out.push((t, filtered));
    }
    out
}

/// Smallest and largest finite value.
pub fn min_max(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// The first time at which `points` reaches `level` (rising), linearly interpolated.
pub fn first_crossing(points: &[(f64, f64)], level: f64) -> Option<f64> {
    let mut prev: Option<(f64, f64)> = None;
    for &(t, y) in points {
        if y >= level {
            return Some(match prev {
                Some((t0, y0)) if y > y0 => t0 + (level - y0) / (y - y0) * (t - t0),
                _ => t,
            });
        }
        prev = Some((t, y));
    }
    None
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn mean_skips_nan() {
        assert_eq!(mean(&[1.0, f64::NAN, 3.0]), 2.0);
        assert!(mean(&[]).is_nan());
    }

    #[test]
    fn crossing_interpolates() {
        let pts = [(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)];
        assert!((first_crossing(&pts, 1.5).unwrap() - 1.5).abs() < 1e-12);
        assert_eq!(first_crossing(&pts, 3.0), None);
    }

    #[test]
    fn derivative_of_line() {
        let pts: Vec<(f64, f64)> = (0..5).map(|i| (i as f64 * 0.5, 2.0 * i as f64)).collect();
        for (_, v) in derivative(&pts) {
            assert!((v - 4.0).abs() < 1e-12);
        }
        assert!(derivative(&[]).is_empty());
    }

    #[test]
    fn low_pass_settles() {
        let pts: Vec<(f64, f64)> = (0..1000).map(|i| (i as f64 * 0.01, 1.0)).collect();
        assert!((low_pass(&pts, 5.0).last().unwrap().1 - 1.0).abs() < 1e-9);
    }
}
