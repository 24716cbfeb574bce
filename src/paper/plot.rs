//! Figures of the studies: a small description (panels of series) rendered by `plotters` to
//! PNG and SVG with an embedded font (DejaVu Sans, `assets/DejaVuSans.ttf`), so that no
//! system font library is needed.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::chart::SeriesLabelPosition;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use super::PaperError;

/// The font every text of a figure uses, registered once as `sans-serif`.
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// Blue (timing-optimal / full sequence).
pub const BLUE: RGBColor = RGBColor(31, 119, 180);
/// Orange (regulator / one-phase).
pub const ORANGE: RGBColor = RGBColor(230, 120, 20);
/// Green.
pub const GREEN: RGBColor = RGBColor(44, 160, 44);
/// Red.
pub const RED: RGBColor = RGBColor(214, 39, 40);
/// Grey.
pub const GREY: RGBColor = RGBColor(110, 110, 110);

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A solid polyline.
    Line,
    /// A dashed polyline.
    Dashed,
    /// A filled dot at every point.
    Dots,
    /// A filled triangle at every point.
    Triangles,
}

/// One data series of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry (`None`: not in the legend).
    pub label: Option<String>,
    /// Colour.
    pub color: RGBColor,
    /// How it is drawn.
    pub mark: Mark,
    /// The points `(x, y)` in data units.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A series with a legend entry.
    #[must_use]
    pub fn new(label: impl Into<String>, color: RGBColor, mark: Mark, points: Vec<(f64, f64)>) -> Self {
        Self { label: Some(label.into()), color, mark, points }
    }

    /// A series without a legend entry.
    #[must_use]
    pub fn unlabelled(color: RGBColor, mark: Mark, points: Vec<(f64, f64)>) -> Self {
        Self { label: None, color, mark, points }
    }
}

/// One chart: axes, labels and series.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Title above the chart.
    pub title: String,
    /// X axis description.
    pub x_label: String,
    /// Y axis description.
    pub y_label: String,
    /// X range; `None`: the data's range with a margin.
    pub x_range: Option<Range<f64>>,
    /// Y range; `None`: the data's range with a margin.
    pub y_range: Option<Range<f64>>,
    /// Where the legend goes.
    pub legend: SeriesLabelPosition,
    /// The series, drawn in order.
    pub series: Vec<Series>,
}

impl Panel {
    /// A panel with automatic ranges and the legend at the upper right.
    #[must_use]
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_range: None,
            y_range: None,
            legend: SeriesLabelPosition::UpperRight,
            series: Vec::new(),
        }
    }

    /// The axis ranges: the given ones, else the finite data's extent plus 5 %.
    fn ranges(&self) -> (Range<f64>, Range<f64>) {
        let finite = || self.series.iter().flat_map(|s| &s.points).filter(|(x, y)| x.is_finite() && y.is_finite());
        let auto = |values: &mut dyn Iterator<Item = f64>| {
            let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
            if !(lo <= hi) {
                return 0.0..1.0;
            }
            let pad = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
            lo - pad..hi + pad
        };
        let x = self.x_range.clone().unwrap_or_else(|| auto(&mut finite().map(|p| p.0)));
        let y = self.y_range.clone().unwrap_or_else(|| auto(&mut finite().map(|p| p.1)));
        (x, y)
    }
}

/// A figure: panels side by side, and a caption (one or more lines) below them.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Width [px].
    pub width: u32,
    /// Height [px], caption included.
    pub height: u32,
    /// The panels, left to right.
    pub panels: Vec<Panel>,
    /// Lines of text under the panels (the parameters of the study).
    pub caption: Vec<String>,
}

/// Caption line height [px].
const CAPTION_LINE: u32 = 19;

impl Figure {
    /// Renders the figure to `DIR/STEM.png` and `DIR/STEM.svg` and returns both paths.
    ///
    /// # Errors
    /// The embedded font cannot be loaded, or a file cannot be written.
    pub fn save(&self, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PaperError> {
        register()?;
        let size = (self.width, self.height);
        let (png, svg) = (dir.join(format!("{stem}.png")), dir.join(format!("{stem}.svg")));
        self.render(BitMapBackend::new(&png, size).into_drawing_area(), &png)?;
        self.render(SVGBackend::new(&svg, size).into_drawing_area(), &svg)?;
        Ok(vec![png, svg])
    }

    /// Draws into `root` and writes it out to `path`.
    fn render<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>, path: &Path) -> Result<(), PaperError> {
        let fail = |message: String| PaperError::Plot { path: path.to_path_buf(), message };
        self.draw(&root).map_err(|e| fail(e.to_string()))?;
        root.present().map_err(|e| fail(e.to_string()))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let caption_height = CAPTION_LINE * self.caption.len() as u32 + 8;
        let (plots, caption) = root.split_vertically(self.height.saturating_sub(caption_height));
        for (panel, area) in self.panels.iter().zip(plots.split_evenly((1, self.panels.len().max(1)))) {
            draw_panel(panel, &area)?;
        }
        let style = TextStyle::from((FAMILY, 14).into_font()).color(&BLACK);
        for (i, line) in self.caption.iter().enumerate() {
            caption.draw_text(line, &style, (12, (i as u32 * CAPTION_LINE) as i32))?;
        }
        Ok(())
    }
}

/// A tick label: at most three decimals, without trailing zeros (`2`, `0.5`, `-1.25`).
fn tick(v: &f64) -> String {
    let text = format!("{:.3}", (v * 1000.0).round() / 1000.0);
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" { "0".into() } else { text.into() }
}

/// Registers the embedded font once.
fn register() -> Result<(), PaperError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    if *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT).is_ok()) {
        Ok(())
    } else {
        Err(PaperError::Font)
    }
}

fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (x, y) = panel.ranges();
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FAMILY, 17))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(58)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 14))
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()?;
    for s in &panel.series {
        let style = ShapeStyle { color: s.color.to_rgba(), filled: true, stroke_width: 2 };
        let points = s.points.iter().copied();
        let anno = match s.mark {
            Mark::Line => chart.draw_series(LineSeries::new(points, style))?,
            Mark::Dashed => chart.draw_series(DashedLineSeries::new(points, 7, 5, style))?,
            Mark::Dots => chart.draw_series(points.map(|p| Circle::new(p, 3, style)))?,
            Mark::Triangles => chart.draw_series(points.map(|p| TriangleMarker::new(p, 6, style)))?,
        };
        if let Some(label) = &s.label {
            anno.label(label.as_str());
            match s.mark {
                Mark::Line | Mark::Dashed => anno.legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style)),
                Mark::Dots => anno.legend(move |(x, y)| Circle::new((x + 10, y), 3, style)),
                Mark::Triangles => anno.legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, style)),
            };
        }
    }
    if panel.series.iter().any(|s| s.label.is_some()) {
        chart
            .configure_series_labels()
            .position(panel.legend.clone())
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FAMILY, 13))
            .draw()?;
    }
    Ok(())
}
