//! Figures as SVG and PNG.
//!
//! plotters draws text with the bundled DejaVu Sans (registered from bytes once per process), so
//! the figures need no system font library.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::LabError;

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // The bytes are a valid TTF shipped with the crate; failure would be a packaging bug.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/fonts/DejaVuSans.ttf"),
        );
    });
}

/// One named series of `(x, y)` points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Colour index into the palette.
    pub colour: usize,
    /// Draw as dots instead of a line.
    pub dots: bool,
    /// Optional band `(x, lo, hi)` drawn behind the line (e.g. an interquartile range).
    pub band: Option<Vec<(f64, f64, f64)>>,
}

impl Series {
    /// A line.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, colour: usize) -> Self {
        Self { label: label.into(), points, colour, dots: false, band: None }
    }
    /// A scatter.
    pub fn dots(label: impl Into<String>, points: Vec<(f64, f64)>, colour: usize) -> Self {
        Self { label: label.into(), points, colour, dots: true, band: None }
    }
}

/// A palette that reads in colour and in print: blue, red, green, orange, purple, grey, black.
pub fn colour(i: usize) -> RGBColor {
    const P: [RGBColor; 7] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(127, 127, 127),
        RGBColor(0, 0, 0),
    ];
    P[i % P.len()]
}

/// Axis options of a chart.
#[derive(Debug, Clone)]
pub struct Axes {
    /// Title.
    pub title: String,
    /// x label.
    pub x_label: String,
    /// y label.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// Fixed ranges; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range.
    pub y_range: Option<(f64, f64)>,
}

impl Axes {
    /// Linear axes with these labels.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_x: false,
            log_y: false,
            x_range: None,
            y_range: None,
        }
    }
}

fn fit(series: &[Series], pick: impl Fn(&(f64, f64)) -> f64, log: bool) -> (f64, f64) {
    let vals = series.iter().flat_map(|s| s.points.iter().map(&pick)).filter(|v| v.is_finite() && (!log || *v > 0.0));
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return if log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        return (lo / 1.5, hi * 1.5);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    axes: &Axes,
    series: &[Series],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let x = axes.x_range.unwrap_or_else(|| fit(series, |p| p.0, axes.log_x));
    let y = axes.y_range.unwrap_or_else(|| fit(series, |p| p.1, axes.log_y));
    let mut builder = ChartBuilder::on(&root);
    builder.caption(&axes.title, ("sans-serif", 22)).margin(12).x_label_area_size(40).y_label_area_size(60);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(&axes.x_label)
                .y_desc(&axes.y_label)
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(|e| e.to_string())?;
            for s in series {
                let c = colour(s.colour);
                if let Some(band) = &s.band {
                    let mut poly: Vec<(f64, f64)> = band.iter().map(|&(x, lo, _)| (x, lo)).collect();
                    poly.extend(band.iter().rev().map(|&(x, _, hi)| (x, hi)));
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.2).filled())))
                        .map_err(|e| e.to_string())?;
                }
                let pts = s.points.iter().copied().filter(|p| {
                    p.0.is_finite() && p.1.is_finite() && (!axes.log_y || p.1 > 0.0) && (!axes.log_x || p.0 > 0.0)
                });
                let drawn = if s.dots {
                    chart.draw_series(pts.map(|p| Circle::new(p, 2, c.mix(0.6).filled()))).map_err(|e| e.to_string())?
                } else {
                    chart.draw_series(LineSeries::new(pts, c.stroke_width(2))).map_err(|e| e.to_string())?
                };
                if !s.label.is_empty() {
                    drawn
                        .label(s.label.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3)));
                }
            }
            chart
                .configure_series_labels()
                .border_style(BLACK)
                .background_style(WHITE.mix(0.85))
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(|e| e.to_string())?;
        }};
    }
    match (axes.log_x, axes.log_y) {
        (false, false) => body!(builder.build_cartesian_2d(x.0..x.1, y.0..y.1).map_err(|e| e.to_string())?),
        (false, true) => {
            body!(builder.build_cartesian_2d(x.0..x.1, (y.0..y.1).log_scale()).map_err(|e| e.to_string())?)
        }
        (true, false) => {
            body!(builder.build_cartesian_2d((x.0..x.1).log_scale(), y.0..y.1).map_err(|e| e.to_string())?)
        }
        (true, true) => body!(
            builder.build_cartesian_2d((x.0..x.1).log_scale(), (y.0..y.1).log_scale()).map_err(|e| e.to_string())?
        ),
    }
    root.present().map_err(|e| e.to_string())
}

fn plot_error(path: &Path, message: String) -> LabError {
    LabError::Plot { path: path.display().to_string(), message }
}

/// Draws `series` on one chart and writes `stem.svg` and `stem.png` (900×560).
///
/// ```
/// use emtd3_lab::plot::{line_chart, Axes, Series};
/// let dir = std::env::temp_dir().join("emtd3-lab-doc-plot");
/// let s = Series::line("y = x²", (0..20).map(|i| (i as f64, (i * i) as f64)).collect(), 0);
/// line_chart(&dir.join("square"), &Axes::new("square", "x", "y"), &[s])?;
/// assert!(dir.join("square.svg").exists() && dir.join("square.png").exists());
/// # Ok::<(), emtd3_lab::LabError>(())
/// ```
pub fn line_chart(stem: &Path, axes: &Axes, series: &[Series]) -> Result<(), LabError> {
    register_font();
    if let Some(parent) = stem.parent() {
        crate::ensure_dir(parent)?;
    }
    let svg = stem.with_extension("svg");
    let png = stem.with_extension("png");
    draw(SVGBackend::new(&svg, (900, 560)).into_drawing_area(), axes, series).map_err(|m| plot_error(&svg, m))?;
    draw(BitMapBackend::new(&png, (900, 560)).into_drawing_area(), axes, series).map_err(|m| plot_error(&png, m))
}

/// Several charts in a row (e.g. the three 2-D projections of explored gains), as one SVG/PNG.
pub fn panel(stem: &Path, charts: &[(Axes, Vec<Series>)]) -> Result<(), LabError> {
    register_font();
    if let Some(parent) = stem.parent() {
        crate::ensure_dir(parent)?;
    }
    let size = (480 * charts.len().max(1) as u32, 460);
    let svg = stem.with_extension("svg");
    let png = stem.with_extension("png");
    fn go<DB: DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        charts: &[(Axes, Vec<Series>)],
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        for (area, (axes, series)) in root.split_evenly((1, charts.len().max(1))).into_iter().zip(charts) {
            draw(area, axes, series)?;
        }
        root.present().map_err(|e| e.to_string())
    }
    go(SVGBackend::new(&svg, size).into_drawing_area(), charts).map_err(|m| plot_error(&svg, m))?;
    go(BitMapBackend::new(&png, size).into_drawing_area(), charts).map_err(|m| plot_error(&png, m))
}
