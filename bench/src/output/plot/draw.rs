//! Drawing: the palette, legends, panels and figures onto a plotters backend, and measuring a
//! rendered panel.

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::layout::{self, LABEL_FONT};
use super::{Chart, Figure, PanelFacts, axis_label};

pub(super) fn palette(i: usize) -> (u8, u8, u8) {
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
pub(super) fn series_colors(chart: &Chart) -> Vec<RGBColor> {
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

/// A legend entry: name, colour, drawn as a line, drawn with markers.
pub(super) type LegendEntry = (String, RGBColor, bool, bool);

/// The legend entries of a chart: named series with at least one drawable point.
pub(super) fn legend_entries(chart: &Chart) -> Vec<LegendEntry> {
    chart
        .series
        .iter()
        .zip(series_colors(chart))
        .filter(|(s, _)| !s.name.is_empty() && !chart.finite(s).is_empty())
        .map(|(s, c)| (s.name.clone(), c, s.line, s.markers))
        .collect()
}

/// Entries laid out in rows across `width` px: each row's (x offset, entry).
pub(super) fn legend_rows(entries: &[LegendEntry], width: f64) -> Vec<Vec<(f64, LegendEntry)>> {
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
pub(super) fn draw_entry<DB: DrawingBackend>(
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
pub(super) fn draw_chart<DB: DrawingBackend>(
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
pub(super) fn measure(chart: &Chart, size: (u32, u32)) -> Result<PanelFacts> {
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

pub(super) fn draw_figure<DB: DrawingBackend>(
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
