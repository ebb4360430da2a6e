//! Line-plot figures, each written as PNG and SVG from one description.
//!
//! A [`Figure`] is a grid of [`Panel`]s; a panel holds [`Series`] (solid or dashed lines, or markers) and
//! optional horizontal reference lines. Text is drawn with the DejaVu Sans font embedded in this
//! crate (plotters' `ab_glyph` backend), so no system font library is needed.

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
pub(crate) const FAMILY: &str = "sans-serif";

/// Colours for series in order (Tableau 10), readable on white and for most colour-blind readers.
pub const PALETTE: [RGBColor; 10] = [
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

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    Solid,
    Dashed,
    /// Markers only (cones, events).
    Points,
}

/// One line; an empty label keeps it out of the legend.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub style: Style,
}

impl Series {
    pub fn solid(label: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Series { label: label.into(), points, color, style: Style::Solid }
    }

    pub fn dashed(label: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Series { label: label.into(), points, color, style: Style::Dashed }
    }

    pub fn points(label: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Series { label: label.into(), points, color, style: Style::Points }
    }
}

/// One chart of a figure.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Horizontal reference lines (value, label).
    pub hlines: Vec<(f64, String)>,
    /// Fixed y range; the data's range (padded) when `None`.
    pub y_range: Option<(f64, f64)>,
    /// Corner of the legend.
    pub legend: Legend,
}

/// Where a panel's legend sits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Legend {
    #[default]
    UpperRight,
    LowerRight,
    UpperLeft,
    LowerLeft,
}

impl Legend {
    fn position(self) -> SeriesLabelPosition {
        match self {
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
            Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
        }
    }
}

/// Tick-label formatter with as many decimals as the axis span needs.
fn tick_format(span: f64) -> impl Fn(&f64) -> String {
    // Enough decimals to tell ticks about a tenth of the span apart.
    let decimals =
        if span > 0.0 && span.is_finite() { (1.0 - span.log10()).ceil().clamp(0.0, 8.0) as usize } else { 2 };
    move |v: &f64| format!("{v:.decimals$}")
}

/// A grid of panels with a title.
#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    pub columns: usize,
    pub panels: Vec<Panel>,
    /// Pixel size of one panel.
    pub panel_size: (u32, u32),
}

pub(crate) fn register_font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded plot font could not be loaded"))
    }
}

/// `<base>.<ext>`: the extension is appended, so a base such as `fmvss126-mu0.9` keeps its `.9`.
pub fn with_ext(base: &Path, ext: &str) -> PathBuf {
    let mut name = base.as_os_str().to_owned();
    name.push(".");
    name.push(ext);
    PathBuf::from(name)
}

/// Draws one picture into a PNG at `path`, atomically.
pub(crate) fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<PathBuf> {
    register_font()?;
    crate::atomic::replace_with(path, |tmp| {
        // The temporary keeps the `.png` ending: the encoder picks the format from it.
        let root = BitMapBackend::new(tmp, size).into_drawing_area();
        draw(&root).map_err(|e| anyhow!("cannot draw {}: {e}", path.display()))
    })
}

/// Draws one picture as SVG text.
pub(crate) fn svg_string(
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<String> {
    register_font()?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw(&root).map_err(|e| anyhow!("cannot draw an SVG: {e}"))?;
    }
    Ok(text)
}

/// Writes `<base>.png` and `<base>.svg` of one picture, each atomically; returns both paths.
pub(crate) fn save_png_svg(
    base: &Path,
    size: (u32, u32),
    png: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
    svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<Vec<PathBuf>> {
    let png = write_png(&with_ext(base, "png"), size, png)?;
    let svg_path = with_ext(base, "svg");
    let text = svg_string(size, svg).map_err(|e| anyhow!("cannot draw {}: {e}", svg_path.display()))?;
    let svg = crate::atomic::write(&svg_path, text.as_bytes())?;
    Ok(vec![png, svg])
}

impl Figure {
    fn size(&self) -> (u32, u32) {
        let cols = self.columns.max(1);
        let rows = self.panels.len().div_ceil(cols).max(1);
        (self.panel_size.0 * cols as u32, self.panel_size.1 * rows as u32 + 40)
    }

    /// Writes `<base>.png` and `<base>.svg` (each atomically); returns both paths.
    pub fn save(&self, base: &Path) -> Result<Vec<PathBuf>> {
        save_png_svg(base, self.size(), |root| self.draw(root), |root| self.draw(root))
    }

    /// The figure as SVG text, as [`save`](Figure::save) writes it.
    pub fn to_svg(&self) -> Result<String> {
        svg_string(self.size(), |root| self.draw(root))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let body = root.titled(&self.title, (FAMILY, 22)).map_err(e)?;
        let cols = self.columns.max(1);
        let rows = self.panels.len().div_ceil(cols).max(1);
        let areas = body.split_evenly((rows, cols));
        for (area, panel) in areas.iter().zip(&self.panels) {
            draw_panel(area, panel)?;
        }
        root.present().map_err(e)?;
        Ok(())
    }
}

fn data_range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let pts =
        panel.series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    for (v, _) in &panel.hlines {
        y0 = y0.min(*v);
        y1 = y1.max(*v);
    }
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = if y1 > y0 { 0.05 * (y1 - y0) } else { 0.5 * y0.abs().max(1.0) };
    let y = panel.y_range.unwrap_or((y0 - pad, y1 + pad));
    ((x0, x1), y)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let ((x0, x1), (y0, y1)) = data_range(panel);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FAMILY, 17))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FAMILY, 13))
        .x_label_formatter(&tick_format(x1 - x0))
        .y_label_formatter(&tick_format(y1 - y0))
        .axis_desc_style((FAMILY, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    for (v, label) in &panel.hlines {
        let style = ShapeStyle::from(&BLACK.mix(0.6)).stroke_width(1);
        let s = chart.draw_series(DashedLineSeries::new([(x0, *v), (x1, *v)], 6, 4, style)).map_err(e)?;
        if !label.is_empty() {
            // Drawn dashed, as the line is.
            s.label(label.as_str()).legend(move |(x, y)| {
                plotters::element::DashedPathElement::new(vec![(x, y), (x + 22, y)], 8, 5, style)
            });
        }
    }
    for s in &panel.series {
        let style = ShapeStyle::from(&s.color).stroke_width(2);
        let pts = s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite());
        let kind = s.style;
        let drawn = match kind {
            Style::Dashed => chart.draw_series(DashedLineSeries::new(pts, 9, 5, style)).map_err(e)?,
            Style::Solid => chart.draw_series(LineSeries::new(pts, style)).map_err(e)?,
            Style::Points => {
                chart.draw_series(pts.map(|p| TriangleMarker::new(p, 4, style.filled()))).map_err(e)?
            }
        };
        if s.label.is_empty() {
            continue;
        }
        drawn.label(s.label.as_str()).legend(move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
            match kind {
                Style::Points => TriangleMarker::new((x + 10, y), 4, style.filled()).into_dyn(),
                Style::Dashed => {
                    plotters::element::DashedPathElement::new(vec![(x, y), (x + 22, y)], 8, 5, style)
                        .into_dyn()
                }
                Style::Solid => PathElement::new(vec![(x, y), (x + 22, y)], style).into_dyn(),
            }
        });
    }
    chart
        .configure_series_labels()
        .label_font((FAMILY, 12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .position(panel.legend.position())
        .draw()
        .map_err(e)?;
    Ok(())
}
