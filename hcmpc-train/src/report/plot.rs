//! The trainer's plots: one palette, the embedded font, and the two kinds of panel that the
//! run report, stage 3 and the experiments draw (curves, [`lines`]; mean curves over trials
//! with ±1 std bands, [`bands`]), each figure written to its PNG atomically.
//!
//! Text is DejaVu Sans Mono (embedded from Debian's fonts-dejavu-core, Bitstream Vera licence,
//! `assets/DejaVu-LICENSE.txt`), so a figure has the same pixels on every machine.

use anyhow::{Context, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSansMono.ttf");

fn font() -> anyhow::Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok =
        *ONCE.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(anyhow!("the embedded plot font is invalid")) }
}

// ---------------------------------------------------------------------------------------------
// The palette.

/// The first curve of a figure (and the return).
pub const BLUE: RGBColor = RGBColor(30, 90, 210);
/// Actual violations, a model's p95 error.
pub const RED: RGBColor = RGBColor(200, 40, 40);
/// Success, the task-only return.
pub const GREEN: RGBColor = RGBColor(40, 150, 60);
/// Boundary violations, validation losses.
pub const ORANGE: RGBColor = RGBColor(235, 120, 20);
/// A reference curve (the random policy).
pub const GREY: RGBColor = RGBColor(130, 130, 130);
/// Curves of an experiment's variants, in order: variant k is drawn in
/// `CYCLE[k % CYCLE.len()]`.
pub const CYCLE: [RGBColor; 9] = [
    BLUE,
    RED,
    GREEN,
    ORANGE,
    RGBColor(130, 60, 170),
    RGBColor(20, 160, 170),
    RGBColor(120, 120, 120),
    RGBColor(180, 140, 20),
    RGBColor(220, 80, 160),
];
const GRID: RGBColor = RGBColor(235, 235, 235);
const LEGEND_BORDER: RGBColor = RGBColor(200, 200, 200);

// ---------------------------------------------------------------------------------------------
// One figure, a grid of panels.

/// Draws a figure of `size` pixels into `path` through a temporary file, so that a reader never
/// sees half a PNG.
fn png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
) -> anyhow::Result<()> {
    font()?;
    let name = path.file_name().and_then(|n| n.to_str()).context("plot path")?;
    let tmp = path.with_file_name(format!(".{name}.{}.tmp.png", std::process::id()));
    let res = (|| -> Result<(), String> {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root)?;
        root.present().map_err(|e| e.to_string())
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(anyhow!("cannot draw {}: {e}", path.display()));
    }
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

/// `n` panels in rows of `cols`.
fn grid<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    n: usize,
    cols: usize,
) -> Vec<DrawingArea<DB, Shift>> {
    root.split_evenly((n.div_ceil(cols).max(1), cols))
}

// ---------------------------------------------------------------------------------------------
// Curves.

/// One curve.
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Colour of the line.
    pub color: RGBColor,
    /// (x, y) per point.
    pub points: Vec<(f64, f64)>,
    /// Drawn dashed.
    pub dashed: bool,
    /// A marker at every point.
    pub markers: bool,
}

impl Series {
    /// A solid line without markers.
    pub fn line(name: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Self { name: name.into(), color, points, dashed: false, markers: false }
    }
    /// The same, dashed.
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
    /// The same, with a marker at every point.
    pub fn markers(mut self) -> Self {
        self.markers = true;
        self
    }
}

/// A panel of curves: title, x label, y label, curves.
pub type Panel<'a> = (String, &'a str, &'a str, Vec<Series>);

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let pts = series.iter().flat_map(|s| s.points.iter()).filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let pad = |a: f64, b: f64| if b - a < 1e-12 { (a - 0.5, b + 0.5) } else { (a, b + 1e-9 * (b - a)) };
    let (x0, x1) = pad(x0, x1);
    let (y0, y1) = pad(y0, y1);
    let m = 0.05 * (y1 - y0);
    ((x0, x1), (y0 - m, y1 + m))
}

fn line_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let ((x0, x1), (y0, y1)) = bounds(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(GRID)
        .draw()
        .map_err(|e| e.to_string())?;
    for s in series {
        let pts: Vec<(f64, f64)> =
            s.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
        let style = s.color.stroke_width(2);
        let anno = if s.dashed {
            chart.draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style)).map_err(|e| e.to_string())?
        } else {
            chart.draw_series(LineSeries::new(pts.clone(), style)).map_err(|e| e.to_string())?
        };
        let c = s.color;
        anno.label(s.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        if s.markers {
            chart
                .draw_series(pts.iter().map(|&(x, y)| Circle::new((x, y), 3, s.color.filled())))
                .map_err(|e| e.to_string())?;
        }
    }
    // The legend goes where the curves are not: the emptier band of the plot (top, middle or
    // bottom), on the side the curves leave free (left when they rise).
    let ends: Vec<(f64, f64)> =
        series.iter().filter_map(|s| Some((s.points.first()?.1, s.points.last()?.1))).collect();
    let rising = ends.iter().map(|(a, b)| b - a).filter(|d| d.is_finite()).sum::<f64>() > 0.0;
    let band = |lo: f64, hi: f64| {
        series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|(_, y)| *y >= y0 + lo * (y1 - y0) && *y <= y0 + hi * (y1 - y0))
            .count()
    };
    let (top, mid, bottom) = (band(0.6, 1.0), band(0.3, 0.7), band(0.0, 0.4));
    let position = if top <= mid.min(bottom) {
        if rising { SeriesLabelPosition::UpperLeft } else { SeriesLabelPosition::UpperRight }
    } else if bottom <= mid {
        if rising { SeriesLabelPosition::LowerRight } else { SeriesLabelPosition::LowerLeft }
    } else if rising {
        SeriesLabelPosition::MiddleLeft
    } else {
        SeriesLabelPosition::MiddleRight
    };
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(LEGEND_BORDER)
        .label_font(("sans-serif", 13))
        .position(position)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws panels of curves in a grid of `cols` columns into a PNG of `size` pixels.
pub fn lines(path: &Path, size: (u32, u32), cols: usize, panels: &[Panel<'_>]) -> anyhow::Result<()> {
    png(path, size, |root| {
        for (area, (title, xl, yl, series)) in grid(root, panels.len(), cols).iter().zip(panels) {
            line_panel(area, title, xl, yl, series)?;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------------
// Mean curves with ±1 std bands.

/// One mean curve over trials with its ±1 std band.
pub struct Band {
    /// Legend text.
    pub label: String,
    /// Colour of the mean curve and its band.
    pub color: RGBColor,
    /// (x, mean, std) per point.
    pub points: Vec<(f64, f64, f64)>,
}

/// A panel of bands.
pub struct BandPanel<'a> {
    /// Title above the panel.
    pub title: &'a str,
    /// Label of the x axis.
    pub xlabel: &'a str,
    /// Label of the y axis.
    pub ylabel: &'a str,
    /// The bands drawn.
    pub bands: Vec<Band>,
    /// Where the lower edge of a band stops (counts and rates are never negative: 0); `None`
    /// lets it go below.
    pub floor: Option<f64>,
    /// Starts every curve at (0, 0) (a cumulative count from the first sample), outside the
    /// axis bounds.
    pub origin: bool,
}

fn band_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &BandPanel<'_>) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let with_origin = |v: Vec<(f64, f64)>| {
        if p.origin { std::iter::once((0.0, 0.0)).chain(v).collect() } else { v }
    };
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for b in &p.bands {
        for &(x, m, d) in &b.points {
            if x.is_finite() && m.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(p.floor.map_or(m - d, |f| (m - d).max(f)));
                y1 = y1.max(m + d);
            }
        }
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-12 {
        (y0, y1) = (y0 - 0.5, y1 + 0.5);
    }
    let pad = 0.05 * (y1 - y0);
    let mut chart = ChartBuilder::on(area)
        .caption(p.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(p.xlabel)
        .y_desc(p.ylabel)
        .label_style(("sans-serif", 12))
        .light_line_style(GRID)
        .draw()
        .map_err(|e| e.to_string())?;
    let floor = p.floor.unwrap_or(f64::NEG_INFINITY);
    for b in &p.bands {
        let c = b.color;
        let up: Vec<(f64, f64)> = with_origin(b.points.iter().map(|&(x, m, d)| (x, m + d)).collect());
        let down: Vec<(f64, f64)> =
            with_origin(b.points.iter().map(|&(x, m, d)| (x, (m - d).max(floor))).collect());
        let mut poly = up;
        poly.extend(down.into_iter().rev());
        chart
            .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))
            .map_err(|e| e.to_string())?;
        let line: Vec<(f64, f64)> = with_origin(b.points.iter().map(|&(x, m, _)| (x, m)).collect());
        chart
            .draw_series(LineSeries::new(line, c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(b.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(LEGEND_BORDER)
        .label_font(("sans-serif", 12))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws panels of bands in a grid of `cols` columns into a PNG of `size` pixels.
pub fn bands(path: &Path, size: (u32, u32), cols: usize, panels: &[BandPanel<'_>]) -> anyhow::Result<()> {
    png(path, size, |root| {
        for (area, p) in grid(root, panels.len(), cols).iter().zip(panels) {
            band_panel(area, p)?;
        }
        Ok(())
    })
}
