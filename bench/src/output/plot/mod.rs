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

mod layout;

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use serde_json::{Value, json};

use self::layout::{Axis, LABEL_FONT};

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

fn palette(i: usize) -> (u8, u8, u8) {
    const COLORS: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    COLORS[i % COLORS.len()]
}

/// The colours the series of `chart` are drawn in: as given (or the palette), made distinct
/// within the panel by a one-step nudge, so each curve's pixels can be counted.
fn series_colors(chart: &Chart) -> Vec<RGBColor> {
    let mut used: Vec<(u8, u8, u8)> = Vec::new();
    chart
        .series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut c = s.color.unwrap_or_else(|| palette(i));
            while used.contains(&c) || c == (255, 255, 255) || c == (0, 0, 0) {
                c = (c.0, c.1, if c.2 > 127 { c.2 - 1 } else { c.2 + 1 });
            }
            used.push(c);
            RGBColor(c.0, c.1, c.2)
        })
        .collect()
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

/// A legend entry: name, colour, drawn as a line, drawn with markers.
type LegendEntry = (String, RGBColor, bool, bool);

/// The legend entries of a chart: named series with at least one drawable point.
fn legend_entries(chart: &Chart) -> Vec<LegendEntry> {
    chart
        .series
        .iter()
        .zip(series_colors(chart))
        .filter(|(s, _)| !s.name.is_empty() && !chart.finite(s).is_empty())
        .map(|(s, c)| (s.name.clone(), c, s.line, s.markers))
        .collect()
}

/// Entries laid out in rows across `width` px: each row's (x offset, entry).
fn legend_rows(entries: &[LegendEntry], width: f64) -> Vec<Vec<(f64, LegendEntry)>> {
    let mut rows: Vec<Vec<(f64, LegendEntry)>> = vec![Vec::new()];
    let mut x = 10.0;
    for entry in entries {
        let w = layout::text_size(&entry.0).0 + 60.0;
        if x + w > width && x > 10.0 {
            rows.push(Vec::new());
            x = 10.0;
        }
        if let Some(row) = rows.last_mut() {
            row.push((x, entry.clone()));
        }
        x += w;
    }
    rows
}

/// Draws one legend entry with its top-left corner at (x, y) of `area`.
fn draw_entry<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x, y): (i32, i32),
    entry: &LegendEntry,
    text_width: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (name, c, line, markers) = entry;
    if *line || !*markers {
        area.draw(&PathElement::new(
            vec![(x, y + 7), (x + 24, y + 7)],
            c.stroke_width(3),
        ))
        .map_err(|e| anyhow!("{e}"))?;
    }
    if *markers {
        area.draw(&Circle::new((x + 12, y + 7), 3, c.filled()))
            .map_err(|e| anyhow!("{e}"))?;
    }
    area.draw(&Text::new(
        layout::fit_text(name, text_width),
        (x + 30, y),
        ("sans-serif", LABEL_FONT).into_font().color(&BLACK),
    ))
    .map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Draws `chart` on `area`; `legend` false leaves the legend column out (shared legend, or
/// measuring).
fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &Chart,
    segmented: bool,
    legend: bool,
) -> Result<PanelFacts>
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (f64::from(w), f64::from(h));
    let colors = series_colors(chart);
    let entries = legend_entries(chart);
    let names: Vec<&str> = entries.iter().map(|e| e.0.as_str()).collect();
    let legend_w = if entries.is_empty() || !legend {
        0.0
    } else {
        layout::legend_width(&names, 0.34 * w)
    };
    let plot_w = (w - legend_w).max(100.0);
    let (plot_area, legend_area) = area.split_horizontally(plot_w as u32);
    let (xa, ya) = chart.ranges();
    let title = layout::fit_text(&chart.title, plot_w - 20.0);
    macro_rules! build {
        ($xr:expr, $yr:expr) => {{
            let mut ctx = ChartBuilder::on(&plot_area)
                .caption(title.as_str(), ("sans-serif", 17))
                .margin(10)
                .margin_right(18)
                .x_label_area_size(42)
                .y_label_area_size(72)
                .build_cartesian_2d($xr, $yr)
                .map_err(|e| anyhow!("{e}"))?;
            let (pw, ph) = ctx.plotting_area().dim_in_pixel();
            let (pw, ph) = (f64::from(pw), f64::from(ph));
            let (nx, xs) = layout::fit_ticks(&xa, pw, true);
            let (ny, ys) = layout::fit_ticks(&ya, ph, false);
            let xs_kept = layout::thin_labels(&xa, &xs, pw, true);
            let ys_kept = layout::thin_labels(&ya, &ys, ph, false);
            let keep = |kept: &[f64], v: f64| {
                kept.iter()
                    .any(|k| (k - v).abs() <= 1e-9 * (k.abs() + v.abs()).max(1e-300))
            };
            let x_fmt = |v: &f64| {
                if keep(&xs_kept, *v) {
                    axis_label(*v)
                } else {
                    String::new()
                }
            };
            let y_fmt = |v: &f64| {
                if keep(&ys_kept, *v) {
                    axis_label(*v)
                } else {
                    String::new()
                }
            };
            ctx.configure_mesh()
                .x_desc(chart.x_label.as_str())
                .y_desc(chart.y_label.as_str())
                .label_style(("sans-serif", LABEL_FONT))
                .axis_desc_style(("sans-serif", 15))
                .light_line_style(RGBColor(238, 238, 238))
                .bold_line_style(RGBColor(210, 210, 210))
                .x_labels(nx)
                .y_labels(ny)
                .x_label_formatter(&x_fmt)
                .y_label_formatter(&y_fmt)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
            let mut facts = PanelFacts {
                ticks: (
                    xs_kept.iter().map(|&v| axis_label(v)).collect(),
                    ys_kept.iter().map(|&v| axis_label(v)).collect(),
                ),
                ticks_fit: layout::labels_fit(&xa, &xs_kept, pw, true)
                    && layout::labels_fit(&ya, &ys_kept, ph, false),
                legend: entries.iter().map(|e| e.0.clone()).collect(),
                ..PanelFacts::default()
            };
            let mut labelled: Vec<((f64, f64), String)> = Vec::new();
            for (series, &c) in chart.series.iter().zip(&colors) {
                let pts = chart.finite(series);
                let style = c.stroke_width(series.width);
                if series.line && pts.len() > 1 {
                    if segmented {
                        ctx.draw_series(
                            pts.windows(2)
                                .map(|p| PathElement::new(vec![p[0], p[1]], style)),
                        )
                        .map_err(|e| anyhow!("{e}"))?;
                    } else {
                        ctx.draw_series(LineSeries::new(pts.clone(), style))
                            .map_err(|e| anyhow!("{e}"))?;
                    }
                }
                if series.markers {
                    ctx.draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                        .map_err(|e| anyhow!("{e}"))?;
                }
                for (p, label) in series.points.iter().zip(&series.labels) {
                    if !label.is_empty() && chart.drawable(*p) {
                        let (bx, by) = ctx.backend_coord(p);
                        labelled.push(((f64::from(bx), f64::from(by)), label.clone()));
                    }
                }
            }
            if !labelled.is_empty() {
                let ((l, t), (r, b)) = {
                    let (xr, yr) = ctx.plotting_area().get_pixel_range();
                    ((xr.start, yr.start), (xr.end, yr.end))
                };
                let bounds = (f64::from(l), f64::from(t), f64::from(r), f64::from(b));
                let placed = layout::place_labels(&labelled, bounds, 3.0);
                let (ox, oy) = plot_area.get_base_pixel();
                for (spot, (_, text)) in placed.iter().zip(&labelled) {
                    match spot {
                        Some((left, top)) => {
                            let at = ((left.round() as i32) - ox, (top.round() as i32) - oy);
                            plot_area
                                .draw(&Text::new(
                                    text.clone(),
                                    at,
                                    ("sans-serif", LABEL_FONT).into_font().color(&BLACK),
                                ))
                                .map_err(|e| anyhow!("{e}"))?;
                        }
                        None => facts.unplaced_labels += 1,
                    }
                }
            }
            facts
        }};
    }
    let facts = if chart.log_log {
        build!((xa.lo..xa.hi).log_scale(), (ya.lo..ya.hi).log_scale())
    } else {
        build!(xa.lo..xa.hi, ya.lo..ya.hi)
    };
    if legend && !entries.is_empty() {
        let line_h = 19.0;
        let top = 44.0;
        let room = ((h - top - 10.0) / line_h).floor().max(1.0) as usize;
        let shown = if entries.len() > room {
            room.saturating_sub(1)
        } else {
            entries.len()
        };
        let text_w = legend_w - 40.0;
        for (i, entry) in entries.iter().take(shown).enumerate() {
            let y = (top + line_h * i as f64) as i32;
            draw_entry(&legend_area, (6, y), entry, text_w)?;
        }
        if shown < entries.len() {
            let y = (top + line_h * shown as f64) as i32;
            legend_area
                .draw(&Text::new(
                    format!("… {} more (see the CSV)", entries.len() - shown),
                    (6, y),
                    ("sans-serif", LABEL_FONT).into_font().color(&BLACK),
                ))
                .map_err(|e| anyhow!("{e}"))?;
        }
    }
    Ok(facts)
}

/// Renders `chart` alone at `size` into memory, legend left out, and counts the pixels of
/// each series' colour.
fn measure(chart: &Chart, size: (u32, u32)) -> Result<PanelFacts> {
    let (w, h) = size;
    let mut buffer = vec![0u8; (w as usize) * (h as usize) * 3];
    let colors = series_colors(chart);
    let facts = {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let facts = draw_chart(&root, chart, true, false)?;
        root.present().map_err(|e| anyhow!("{e}"))?;
        facts
    };
    let mut counts = vec![0usize; colors.len()];
    for px in buffer.chunks_exact(3) {
        if let Some(i) = colors
            .iter()
            .position(|c| (c.0, c.1, c.2) == (px[0], px[1], px[2]))
        {
            counts[i] += 1;
        }
    }
    Ok(PanelFacts {
        visible_px: counts,
        ..facts
    })
}

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &Figure,
    segmented: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let strip = figure.legend_strip();
    let (legend_area, panels_area) = root.split_vertically(strip);
    if strip > 0 {
        let (w, _) = legend_area.dim_in_pixel();
        for (r, row) in legend_rows(&figure.shared_entries(), f64::from(w))
            .iter()
            .enumerate()
        {
            for (x, entry) in row {
                let y = 8 + 20 * i32::try_from(r).unwrap_or(0);
                draw_entry(&legend_area, (*x as i32, y), entry, f64::from(w))?;
            }
        }
    }
    let columns = figure.columns.max(1);
    let rows = figure.panels.len().max(1).div_ceil(columns);
    let areas = panels_area.split_evenly((rows, columns));
    for (area, chart) in areas.iter().zip(&figure.panels) {
        draw_chart(area, chart, segmented, !figure.shared_legend)?;
    }
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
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
