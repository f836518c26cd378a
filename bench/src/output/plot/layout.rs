//! Layout rules of the plots, measured in pixels with the bundled font: how many tick labels
//! fit an axis without overlapping, how wide the legend column is, where a point's label goes
//! so that it covers no other label or marker.

use plotters::coord::combinators::{IntoLogRange, LogCoord};
use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::axis_label;

/// Font size of tick labels, legend entries and point labels (px).
pub const LABEL_FONT: f64 = 13.0;
/// Smallest free gap between two tick labels (px).
const GAP_PX: f64 = 8.0;

/// The pixel size of `text` in the label font (a conservative estimate if the font fails).
pub fn text_size(text: &str) -> (f64, f64) {
    super::register_font();
    let font = FontDesc::new(FontFamily::SansSerif, LABEL_FONT, FontStyle::Normal);
    match font.box_size(text) {
        Ok((w, h)) => (f64::from(w), f64::from(h.max(1))),
        Err(_) => (0.6 * LABEL_FONT * text.chars().count() as f64, LABEL_FONT),
    }
}

/// An axis: its value range and scale.
#[derive(Debug, Clone, Copy)]
pub struct Axis {
    /// Lowest value.
    pub lo: f64,
    /// Highest value.
    pub hi: f64,
    /// Logarithmic.
    pub log: bool,
}

impl Axis {
    /// plotters' key points for a hint of `n` labels (what its mesh labels).
    pub fn key_points(&self, n: usize) -> Vec<f64> {
        if self.log {
            let coord: LogCoord<f64> = (self.lo..self.hi).log_scale().into();
            coord.key_points(n)
        } else {
            let coord: RangedCoordf64 = (self.lo..self.hi).into();
            coord.key_points(n)
        }
    }

    /// Position of `v` along an axis `len` pixels long, from the low end.
    pub fn position(&self, v: f64, len: f64) -> f64 {
        let (a, b, x) = if self.log {
            (self.lo.ln(), self.hi.ln(), v.ln())
        } else {
            (self.lo, self.hi, v)
        };
        if b > a { (x - a) / (b - a) * len } else { 0.0 }
    }
}

/// Whether tick labels at `values` fit along `len` px: horizontally (x axis: widths) or
/// vertically (y axis: heights), each with at least [`GAP_PX`] between neighbours.
pub fn labels_fit(axis: &Axis, values: &[f64], len: f64, horizontal: bool) -> bool {
    let mut placed: Vec<(f64, f64)> = values
        .iter()
        .map(|&v| {
            let (w, h) = text_size(&axis_label(v));
            (axis.position(v, len), if horizontal { w } else { h })
        })
        .collect();
    placed.sort_by(|a, b| a.0.total_cmp(&b.0));
    placed
        .windows(2)
        .all(|p| p[1].0 - p[0].0 >= (p[0].1 + p[1].1) / 2.0 + GAP_PX)
}

/// The largest label hint (3‥10) whose labels fit the axis, and those labels' values.
pub fn fit_ticks(axis: &Axis, len: f64, horizontal: bool) -> (usize, Vec<f64>) {
    for n in (3..=10).rev() {
        let values = axis.key_points(n);
        if labels_fit(axis, &values, len, horizontal) {
            return (n, values);
        }
    }
    // Not even three fit: plotters labels nothing below a hint of 3, so fall back to the
    // fewest it draws and let the caller drop labels (see `thin_labels`).
    (3, axis.key_points(3))
}

/// The subset of `values` to label so that none overlap (every other one, every third …).
pub fn thin_labels(axis: &Axis, values: &[f64], len: f64, horizontal: bool) -> Vec<f64> {
    for step in 1..=values.len().max(1) {
        let kept: Vec<f64> = values.iter().copied().step_by(step).collect();
        if labels_fit(axis, &kept, len, horizontal) {
            return kept;
        }
    }
    values.first().copied().into_iter().collect()
}

/// A rectangle in pixels: left, top, right, bottom.
pub type Rect = (f64, f64, f64, f64);

/// Free space kept around a point label (px).
const LABEL_PAD: f64 = 3.0;

fn overlaps(a: &Rect, b: &Rect) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

fn padded(r: &Rect) -> Rect {
    (
        r.0 - LABEL_PAD,
        r.1 - LABEL_PAD,
        r.2 + LABEL_PAD,
        r.3 + LABEL_PAD,
    )
}

/// Places point labels: for each point (pixel position, text), the first of eight positions
/// around it that stays inside `bounds` and covers no label placed before and no marker.
/// Returns the top-left corner of each label, or `None` where no position is free.
pub fn place_labels(
    points: &[((f64, f64), String)],
    bounds: Rect,
    marker_radius: f64,
) -> Vec<Option<(f64, f64)>> {
    let markers: Vec<Rect> = points
        .iter()
        .map(|((x, y), _)| {
            (
                x - marker_radius,
                y - marker_radius,
                x + marker_radius,
                y + marker_radius,
            )
        })
        .collect();
    let mut taken: Vec<Rect> = Vec::new();
    points
        .iter()
        .map(|((x, y), text)| {
            let (w, h) = text_size(text);
            let d = marker_radius + 2.0;
            let candidates = [
                (x + d, y - d - h),
                (x + d, y + d),
                (x - d - w, y - d - h),
                (x - d - w, y + d),
                (x + d, y - h / 2.0),
                (x - d - w, y - h / 2.0),
                (x - w / 2.0, y - d - h),
                (x - w / 2.0, y + d),
            ];
            let free = candidates.into_iter().find(|&(left, top)| {
                let rect = (left, top, left + w, top + h);
                rect.0 >= bounds.0
                    && rect.1 >= bounds.1
                    && rect.2 <= bounds.2
                    && rect.3 <= bounds.3
                    && !taken.iter().any(|t| overlaps(&padded(t), &rect))
                    && !markers.iter().any(|m| overlaps(m, &rect))
            });
            if let Some((left, top)) = free {
                taken.push((left, top, left + w, top + h));
            }
            free
        })
        .collect()
}

/// The legend column's width for these entry names (px): swatch, gap and the longest name,
/// at most `max`.
pub fn legend_width(names: &[&str], max: f64) -> f64 {
    let longest = names.iter().map(|n| text_size(n).0).fold(0.0_f64, f64::max);
    (longest + 44.0).min(max)
}

/// `text` shortened with "…" to fit `width` px.
pub fn fit_text(text: &str, width: f64) -> String {
    if text_size(text).0 <= width {
        return text.to_string();
    }
    let chars: Vec<char> = text.chars().collect();
    for keep in (1..chars.len()).rev() {
        let candidate: String = chars[..keep].iter().collect::<String>() + "…";
        if text_size(&candidate).0 <= width {
            return candidate;
        }
    }
    "…".to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fitted_ticks_never_overlap() {
        for (lo, hi, log) in [
            (0.0, 1.0, false),
            (-0.3, 20.7, false),
            (0.000_123, 0.000_456, false),
            (1e-12, 1e-2, true),
            (3e-5, 2.0, true),
            (9.0, 11.2, false),
            (496.0, 696.0, false),
        ] {
            let axis = Axis { lo, hi, log };
            for len in [150.0, 300.0, 500.0, 800.0] {
                for horizontal in [true, false] {
                    let (_, values) = fit_ticks(&axis, len, horizontal);
                    let kept = thin_labels(&axis, &values, len, horizontal);
                    assert!(
                        labels_fit(&axis, &kept, len, horizontal),
                        "{lo}..{hi} log {log} over {len} px: {kept:?}"
                    );
                    assert!(!kept.is_empty(), "{lo}..{hi} over {len} px");
                }
            }
        }
    }

    #[test]
    fn point_labels_do_not_overlap() {
        // a tight cluster of points: every placed label is clear of the others
        let points: Vec<((f64, f64), String)> = (0..12)
            .map(|i| {
                (
                    (100.0 + 4.0 * f64::from(i), 100.0 + 3.0 * f64::from(i)),
                    format!("{i} ms"),
                )
            })
            .collect();
        let placed = place_labels(&points, (0.0, 0.0, 400.0, 300.0), 3.0);
        let rects: Vec<Rect> = placed
            .iter()
            .zip(&points)
            .filter_map(|(p, (_, text))| {
                p.map(|(l, t)| {
                    let (w, h) = text_size(text);
                    (l, t, l + w, t + h)
                })
            })
            .collect();
        assert!(rects.len() >= 4, "{placed:?}");
        for (i, a) in rects.iter().enumerate() {
            for b in &rects[i + 1..] {
                assert!(!overlaps(a, b), "{a:?} {b:?}");
            }
        }
    }

    #[test]
    fn long_text_is_shortened() {
        let short = fit_text("a very long legend entry that cannot fit", 80.0);
        assert!(
            short.ends_with('…') && text_size(&short).0 <= 80.0,
            "{short}"
        );
        assert_eq!(fit_text("ok", 80.0), "ok");
    }
}
