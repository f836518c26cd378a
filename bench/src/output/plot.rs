//! Line plots to PNG and SVG with plotters (text rendered with the bundled DejaVu Sans, so no
//! system font libraries are needed).

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// DejaVu Sans (see bench/assets/DejaVu-LICENSE.txt).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The bundled font is valid; if registration failed, text would be missing, not wrong.
        for style in [FontStyle::Normal, FontStyle::Bold] {
            let _ = plotters::style::register_font("sans-serif", style, FONT);
        }
    });
}

/// One named line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// (x, y) points in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Draw markers at the points as well as the line.
    pub markers: bool,
    /// Colour (RGB); `None` takes the next one of the palette.
    pub color: Option<(u8, u8, u8)>,
}

impl Series {
    /// A line.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            markers: false,
            color: None,
        }
    }

    /// The same series in colour `rgb`.
    pub fn colored(mut self, rgb: (u8, u8, u8)) -> Series {
        self.color = Some(rgb);
        self
    }

    /// A line with markers at its points.
    pub fn marked(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            markers: true,
            color: None,
        }
    }
}

/// One panel: axes, labels and its lines.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Caption above the panel.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Log-scale axes (both x and y), for work-precision diagrams.
    pub log_log: bool,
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
        }
    }

    /// Adds a line.
    pub fn with(mut self, series: Series) -> Chart {
        self.series.push(series);
        self
    }

    fn finite_points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let log = self.log_log;
        self.series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(move |&(x, y)| x.is_finite() && y.is_finite() && (!log || (x > 0.0 && y > 0.0)))
    }

    /// The axis ranges covering every finite point, padded a little.
    fn ranges(&self) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
        let mut xmin = f64::INFINITY;
        let mut xmax = f64::NEG_INFINITY;
        let mut ymin = f64::INFINITY;
        let mut ymax = f64::NEG_INFINITY;
        for (x, y) in self.finite_points() {
            xmin = xmin.min(x);
            xmax = xmax.max(x);
            ymin = ymin.min(y);
            ymax = ymax.max(y);
        }
        if !xmin.is_finite() {
            return if self.log_log {
                (1.0..10.0, 1.0..10.0)
            } else {
                (0.0..1.0, 0.0..1.0)
            };
        }
        if self.log_log {
            let pad = |lo: f64, hi: f64| {
                let (lo, hi) = if hi / lo < 1.5 {
                    (lo / 1.5, hi * 1.5)
                } else {
                    (lo, hi)
                };
                (lo / 1.2)..(hi * 1.2)
            };
            (pad(xmin, xmax), pad(ymin, ymax))
        } else {
            let pad = |lo: f64, hi: f64| {
                let span = if hi - lo > 1e-12 * (hi.abs() + lo.abs()).max(1e-300) {
                    hi - lo
                } else {
                    (hi.abs()).max(1.0)
                };
                (lo - 0.05 * span)..(hi + 0.05 * span)
            };
            (pad(xmin, xmax), pad(ymin, ymax))
        }
    }
}

fn color(i: usize) -> RGBColor {
    const COLORS: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    COLORS[i % COLORS.len()]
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

macro_rules! draw_panel {
    ($area:expr, $chart:expr, $xr:expr, $yr:expr) => {{
        let chart_spec: &Chart = $chart;
        let mut ctx = ChartBuilder::on($area)
            .caption(&chart_spec.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d($xr, $yr)
            .map_err(|e| anyhow!("{e}"))?;
        ctx.configure_mesh()
            .x_desc(chart_spec.x_label.as_str())
            .y_desc(chart_spec.y_label.as_str())
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 15))
            .light_line_style(RGBColor(235, 235, 235))
            .x_label_formatter(&|v: &f64| axis_label(*v))
            .y_label_formatter(&|v: &f64| axis_label(*v))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        let log = chart_spec.log_log;
        for (i, series) in chart_spec.series.iter().enumerate() {
            let c = series
                .color
                .map(|(r, g, b)| RGBColor(r, g, b))
                .unwrap_or_else(|| color(i));
            let points: Vec<(f64, f64)> = series
                .points
                .iter()
                .copied()
                .filter(|&(x, y)| x.is_finite() && y.is_finite() && (!log || (x > 0.0 && y > 0.0)))
                .collect();
            ctx.draw_series(LineSeries::new(points.clone(), c.stroke_width(2)))
                .map_err(|e| anyhow!("{e}"))?
                .label(series.name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            if series.markers {
                ctx.draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(|e| anyhow!("{e}"))?;
            }
        }
        if chart_spec.series.len() > 1 || chart_spec.series.iter().any(|s| !s.name.is_empty()) {
            ctx.configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.3))
                .label_font(("sans-serif", 13))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
        }
    }};
}

fn draw_panels<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, panels: &[Chart]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (area, chart) in areas.iter().zip(panels) {
        let (xr, yr) = chart.ranges();
        if chart.log_log {
            draw_panel!(area, chart, xr.log_scale(), yr.log_scale());
        } else {
            draw_panel!(area, chart, xr, yr);
        }
    }
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Writes `panels` stacked vertically to `dir/stem.png` and `dir/stem.svg`; returns both paths.
pub fn save(dir: &Path, stem: &str, panels: &[Chart]) -> Result<Vec<PathBuf>> {
    register_font();
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let height = 420 * u32::try_from(panels.len().max(1)).unwrap_or(1);
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = BitMapBackend::new(&png, (900, height)).into_drawing_area();
        draw_panels(&root, panels).with_context(|| format!("cannot draw {}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, (900, height)).into_drawing_area();
        draw_panels(&root, panels).with_context(|| format!("cannot draw {}", svg.display()))?;
    }
    Ok(vec![png, svg])
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn writes_png_and_svg_linear_and_log() {
        let dir = std::env::temp_dir().join(format!("meshworm-bench-plot-{}", std::process::id()));
        let linear =
            Chart::new("lin", "t (s)", "y").with(Series::line("a", vec![(0.0, 1.0), (1.0, 2.0)]));
        let log = Chart {
            log_log: true,
            ..Chart::new("log", "error", "time (s)")
        }
        .with(Series::marked(
            "m",
            vec![(1e-6, 1e-3), (1e-3, 1e-4), (0.0, 5.0)],
        ));
        let files = save(&dir, "test", &[linear, log]).unwrap();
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
        let dir =
            std::env::temp_dir().join(format!("meshworm-bench-plot-e-{}", std::process::id()));
        let empty = Chart::new("empty", "x", "y");
        let flat =
            Chart::new("flat", "x", "y").with(Series::line("c", vec![(1.0, 3.0), (1.0, 3.0)]));
        let nan = Chart::new("nan", "x", "y").with(Series::line("n", vec![(f64::NAN, 1.0)]));
        save(&dir, "degenerate", &[empty, flat, nan]).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
