//! Figures to PNG and SVG with plotters (text rendered with the bundled DejaVu Sans, so no
//! system font libraries are needed), laid out for a paper:
//!
//! * every axis label names its unit (`save` refuses a label without one);
//! * the legend stands in its own column right of the plot, never over the data, and lists
//!   only series that are drawn;
//! * tick labels are as many as fit without overlapping (measured with the font);
//! * point labels (step sizes, iteration numbers) are placed where they cover no other label
//!   or marker;
//! * lines are drawn segment by segment in the bitmap, so a steep or folding line has no gaps.
//!
//! Each saved figure is also measured: for every series the pixels of its colour left visible
//! in the rendered panel (so a curve hidden under others shows as 0), the tick labels and
//! whether they fit. [`Output`](super::Output) collects these in `figures.json`.

mod draw;
mod layout;

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Context, Result, bail};
use plotters::prelude::*;
use plotters::style::FontStyle;
use serde_json::{Value, json};

use self::draw::{LegendEntry, draw_figure, legend_entries, legend_rows, measure};
use self::layout::Axis;

/// DejaVu Sans (see bench/assets/DejaVu-LICENSE.txt).
static FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The bundled font is valid; if registration failed, text would be missing, not wrong.
        for style in [FontStyle::Normal, FontStyle::Bold] {
            let _ = plotters::style::register_font("sans-serif", style, FONT);
        }
    });
}

/// One named series of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label ("" = not in the legend).
    pub name: String,
    /// (x, y) points in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Draw a line through the points.
    pub line: bool,
    /// Draw markers at the points.
    pub markers: bool,
    /// Colour (RGB); `None` takes the next one of the palette.
    pub color: Option<(u8, u8, u8)>,
    /// Line width (px).
    pub width: u32,
    /// A label per point (empty: none), placed beside its marker.
    pub labels: Vec<String>,
}

impl Series {
    /// A line.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            line: true,
            markers: false,
            color: None,
            width: 2,
            labels: Vec::new(),
        }
    }

    /// A line with markers at its points.
    pub fn marked(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            markers: true,
            ..Series::line(name, points)
        }
    }

    /// Markers only.
    pub fn points(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            line: false,
            markers: true,
            ..Series::line(name, points)
        }
    }

    /// The same series in colour `rgb`.
    pub fn colored(mut self, rgb: (u8, u8, u8)) -> Series {
        self.color = Some(rgb);
        self
    }

    /// The same series with line width `px`.
    pub fn width(mut self, px: u32) -> Series {
        self.width = px.max(1);
        self
    }

    /// The same series with a label at each point.
    pub fn labelled(mut self, labels: Vec<String>) -> Series {
        self.labels = labels;
        self
    }
}

/// One panel: axes, labels and its series.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Caption above the panel.
    pub title: String,
    /// x axis label, with its unit in parentheses: "time (s)".
    pub x_label: String,
    /// y axis label, with its unit in parentheses.
    pub y_label: String,
    /// The series, drawn in order (later ones on top).
    pub series: Vec<Series>,
    /// Log-scale axes (both x and y), for work-precision diagrams.
    pub log_log: bool,
    /// Fixed x range (shared by the panels of a figure), else the data's.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range, else the data's.
    pub y_range: Option<(f64, f64)>,
}

impl Chart {
    /// A linear chart.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Chart {
        Chart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            log_log: false,
            x_range: None,
            y_range: None,
        }
    }

    /// Adds a series.
    pub fn with(mut self, series: Series) -> Chart {
        self.series.push(series);
        self
    }

    fn drawable(&self, p: (f64, f64)) -> bool {
        p.0.is_finite() && p.1.is_finite() && (!self.log_log || (p.0 > 0.0 && p.1 > 0.0))
    }

    /// The series' drawable points.
    fn finite(&self, series: &Series) -> Vec<(f64, f64)> {
        series
            .points
            .iter()
            .copied()
            .filter(|&p| self.drawable(p))
            .collect()
    }

    /// The data's extent (x, y), if any point is drawable.
    pub fn extent(&self) -> Option<((f64, f64), (f64, f64))> {
        let mut ext: Option<((f64, f64), (f64, f64))> = None;
        for s in &self.series {
            for (x, y) in self.finite(s) {
                ext = Some(match ext {
                    None => ((x, x), (y, y)),
                    Some(((x0, x1), (y0, y1))) => ((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y))),
                });
            }
        }
        ext
    }

    /// The axis ranges: the fixed ones, else the data padded a little.
    fn ranges(&self) -> (Axis, Axis) {
        let log = self.log_log;
        let pad = |lo: f64, hi: f64| -> (f64, f64) {
            if log {
                let (lo, hi) = if hi / lo < 1.5 {
                    (lo / 1.5, hi * 1.5)
                } else {
                    (lo, hi)
                };
                (lo / 1.2, hi * 1.2)
            } else {
                let span = if hi - lo > 1e-12 * (hi.abs() + lo.abs()).max(1e-300) {
                    hi - lo
                } else {
                    hi.abs().max(1.0)
                };
                (lo - 0.05 * span, hi + 0.05 * span)
            }
        };
        let empty = if log { (1.0, 10.0) } else { (0.0, 1.0) };
        let ext = self.extent();
        let x = self
            .x_range
            .or_else(|| ext.map(|e| pad(e.0.0, e.0.1)))
            .unwrap_or(empty);
        let y = self
            .y_range
            .or_else(|| ext.map(|e| pad(e.1.0, e.1.1)))
            .unwrap_or(empty);
        (
            Axis {
                lo: x.0,
                hi: x.1,
                log,
            },
            Axis {
                lo: y.0,
                hi: y.1,
                log,
            },
        )
    }
}

/// A figure: panels in a grid of `columns`.
#[derive(Debug, Clone)]
pub struct Figure {
    /// The panels, row by row.
    pub panels: Vec<Chart>,
    /// Panels per row.
    pub columns: usize,
    /// Size of one panel (px).
    pub panel_size: (u32, u32),
    /// One legend for all panels, in a strip above them (for panels with the same kinds of
    /// series), instead of a legend column beside each.
    pub shared_legend: bool,
}

impl Figure {
    /// Panels stacked in one column, 900 × 420 px each.
    pub fn column(panels: Vec<Chart>) -> Figure {
        Figure {
            panels,
            columns: 1,
            panel_size: (900, 420),
            shared_legend: false,
        }
    }

    /// Panels in a grid of `columns`, `panel_size` px each.
    pub fn grid(panels: Vec<Chart>, columns: usize, panel_size: (u32, u32)) -> Figure {
        Figure {
            panels,
            columns: columns.max(1),
            panel_size,
            shared_legend: false,
        }
    }

    /// The same figure with one legend above all panels.
    pub fn with_shared_legend(mut self) -> Figure {
        self.shared_legend = true;
        self
    }

    /// The shared legend's entries (name, colour, line, markers), each name once.
    fn shared_entries(&self) -> Vec<LegendEntry> {
        let mut entries: Vec<LegendEntry> = Vec::new();
        for chart in &self.panels {
            for entry in legend_entries(chart) {
                if !entries.iter().any(|e| e.0 == entry.0) {
                    entries.push(entry);
                }
            }
        }
        entries
    }

    /// Height of the shared legend strip (px).
    fn legend_strip(&self) -> u32 {
        if !self.shared_legend || self.shared_entries().is_empty() {
            return 0;
        }
        let (w, _) = self.size_without_legend();
        let rows = legend_rows(&self.shared_entries(), f64::from(w)).len();
        12 + 20 * u32::try_from(rows).unwrap_or(1)
    }

    fn size_without_legend(&self) -> (u32, u32) {
        let columns = self.columns.max(1);
        let rows = self.panels.len().max(1).div_ceil(columns);
        (
            self.panel_size.0 * u32::try_from(columns).unwrap_or(1),
            self.panel_size.1 * u32::try_from(rows).unwrap_or(1),
        )
    }

    fn size(&self) -> (u32, u32) {
        let (w, h) = self.size_without_legend();
        (w, h + self.legend_strip())
    }
}

/// A tick label: plain decimals in a readable range ("0.25", "40", "1"), powers of ten in
/// scientific form outside it ("1e-10"), rounding noise trimmed.
pub fn axis_label(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 {
            "0".to_string()
        } else {
            String::new()
        };
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let text = format!("{v:.4}");
        let text = text.trim_end_matches('0').trim_end_matches('.');
        if text == "-0" {
            "0".to_string()
        } else {
            text.to_string()
        }
    } else {
        let text = format!("{v:.1e}");
        text.replace(".0e", "e")
    }
}

/// Whether an axis label names a unit: "time (s)", "δ (mm)", "error (normalised)".
pub fn has_unit(label: &str) -> bool {
    match (label.rfind('('), label.rfind(')')) {
        (Some(open), Some(close)) => close > open + 1,
        _ => false,
    }
}

/// What was measured of one drawn panel.
#[derive(Debug, Clone, Default)]
pub struct PanelFacts {
    /// Pixels of each series' colour visible in the plot area, in series order.
    pub visible_px: Vec<usize>,
    /// Tick labels drawn on x and y.
    pub ticks: (Vec<String>, Vec<String>),
    /// Whether the tick labels of both axes fit without overlapping.
    pub ticks_fit: bool,
    /// Point labels that found no free place (not drawn).
    pub unplaced_labels: usize,
    /// Legend entries.
    pub legend: Vec<String>,
}

/// Writes `figure` to `dir/stem.png` and `dir/stem.svg`; returns both paths and what was
/// measured of it (see [`PanelFacts`]) as JSON.
///
/// # Errors
/// An axis label without a unit, or a file that cannot be written.
pub fn save_figure(dir: &Path, stem: &str, figure: &Figure) -> Result<(Vec<PathBuf>, Value)> {
    register_font();
    for chart in &figure.panels {
        for label in [&chart.x_label, &chart.y_label] {
            if !has_unit(label) {
                bail!(
                    "figure {stem}, panel `{}`: the axis label `{label}` names no unit",
                    chart.title
                );
            }
        }
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let size = figure.size();
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_figure(&root, figure, true)
            .with_context(|| format!("cannot draw {}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_figure(&root, figure, false)
            .with_context(|| format!("cannot draw {}", svg.display()))?;
    }
    let mut panels = Vec::new();
    for chart in &figure.panels {
        let facts = measure(chart, figure.panel_size)?;
        let legend = if figure.shared_legend {
            Vec::new()
        } else {
            facts.legend.clone()
        };
        panels.push(json!({
            "title": chart.title,
            "x_label": chart.x_label,
            "y_label": chart.y_label,
            "log_log": chart.log_log,
            "x_ticks": facts.ticks.0,
            "y_ticks": facts.ticks.1,
            "ticks_fit": facts.ticks_fit,
            "legend": legend,
            "legend_outside_plot": true,
            "unplaced_point_labels": facts.unplaced_labels,
            "series": chart.series.iter().zip(&facts.visible_px).map(|(s, px)| json!({
                "name": s.name,
                "points": chart.finite(s).len(),
                "labels": s.labels.iter().filter(|l| !l.is_empty()).count(),
                "visible_px": px,
            })).collect::<Vec<_>>(),
        }));
    }
    let facts = json!({
        "stem": stem,
        "files": [format!("{stem}.png"), format!("{stem}.svg")],
        "size_px": [size.0, size.1],
        "shared_legend": figure.shared_legend.then(|| {
            figure.shared_entries().into_iter().map(|e| e.0).collect::<Vec<_>>()
        }),
        "panels": panels,
    });
    Ok((vec![png, svg], facts))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("meshworm-bench-{name}-{}", std::process::id()))
    }

    #[test]
    fn writes_png_and_svg_linear_and_log() {
        let dir = temp("plot");
        let linear = Chart::new("lin", "t (s)", "y (mm)")
            .with(Series::line("a", vec![(0.0, 1.0), (1.0, 2.0)]));
        let log = Chart {
            log_log: true,
            ..Chart::new("log", "error (normalised)", "time (s)")
        }
        .with(Series::marked(
            "m",
            vec![(1e-6, 1e-3), (1e-3, 1e-4), (0.0, 5.0)],
        ));
        let (files, _) = save_figure(&dir, "test", &Figure::column(vec![linear, log])).unwrap();
        for f in &files {
            assert!(
                std::fs::metadata(f).unwrap().len() > 1000,
                "{} too small",
                f.display()
            );
        }
        let svg = std::fs::read_to_string(&files[1]).unwrap();
        assert!(svg.contains("<svg"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_axis_without_a_unit_is_refused() {
        let dir = temp("plot-unit");
        let chart = Chart::new("no unit", "iteration", "f_obj (mm)");
        let e = save_figure(&dir, "x", &Figure::column(vec![chart]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("iteration"), "{e}");
        assert!(has_unit("hall δ (mm)") && !has_unit("δ ()") && !has_unit("f_obj"));
    }

    #[test]
    fn axis_labels_are_short() {
        assert_eq!(axis_label(9.999999999999998e-11), "1e-10");
        assert_eq!(axis_label(0.25), "0.25");
        assert_eq!(axis_label(40.0), "40");
        assert_eq!(axis_label(1.0), "1");
        assert_eq!(axis_label(0.0), "0");
        assert_eq!(axis_label(2.5e6), "2.5e6");
        assert_eq!(axis_label(-0.00001), "-1e-5");
    }

    #[test]
    fn empty_and_degenerate_charts_do_not_fail() {
        let dir = temp("plot-e");
        let empty = Chart::new("empty", "x (1)", "y (1)");
        let flat = Chart::new("flat", "x (1)", "y (1)")
            .with(Series::line("c", vec![(1.0, 3.0), (1.0, 3.0)]));
        let nan =
            Chart::new("nan", "x (1)", "y (1)").with(Series::line("n", vec![(f64::NAN, 1.0)]));
        save_figure(&dir, "degenerate", &Figure::column(vec![empty, flat, nan])).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_curve_under_another_counts_as_hidden_and_an_empty_series_has_no_legend_entry() {
        let under = Series::line("under", vec![(0.0, 0.0), (1.0, 1.0)]).width(2);
        let over = Series::line("over", vec![(0.0, 0.0), (1.0, 1.0)]).width(6);
        let beside = Series::line("beside", vec![(0.0, 1.0), (1.0, 0.0)]);
        let empty = Series::line("empty", vec![(f64::NAN, 1.0)]);
        let chart = Chart::new("overlap", "x (1)", "y (1)")
            .with(under)
            .with(over)
            .with(beside)
            .with(empty);
        let facts = measure(&chart, (600, 400)).unwrap();
        assert_eq!(facts.visible_px[0], 0, "{:?}", facts.visible_px);
        assert!(facts.visible_px[1] > 100 && facts.visible_px[2] > 100);
        assert_eq!(facts.legend, ["under", "over", "beside"]);
        assert!(facts.ticks_fit);
    }

    #[test]
    fn a_steep_folding_line_has_no_gaps_in_the_bitmap() {
        // a zig-zag: every segment must leave pixels (the polygon fill of a whole path leaves
        // holes where the path folds back on itself)
        let zig: Vec<(f64, f64)> = (0..200)
            .map(|i| (f64::from(i) * 0.01, if i % 2 == 0 { 0.0 } else { 1.0 }))
            .collect();
        let chart = Chart::new("zig", "x (1)", "y (1)").with(Series::line("z", zig));
        let facts = measure(&chart, (900, 420)).unwrap();
        assert!(facts.visible_px[0] > 200 * 200, "{:?}", facts.visible_px);
    }
}
