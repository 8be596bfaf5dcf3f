//! PNG line charts for SIL reports and ground plots (std).
//!
//! One small, generic builder: series of `(x, y)` points against a shared x axis, optional
//! shaded or dashed bounds (for example a filter's ±3σ envelope, as in the dissertation's
//! Figs 70-73), axis labels, a title and a legend, written as a PNG. Text is drawn with
//! DejaVu Sans embedded from the `dejavu` crate through plotters' `ab_glyph` backend, so
//! no system font or fontconfig is needed (CI machines and flight-test laptops alike).
//!
//! ```no_run
//! plot::LineChart::new("Position error")
//!     .x_label("time [s]")
//!     .y_label("error [m]")
//!     .series("x", &[(0.0, 0.01), (1.0, 0.02)])
//!     .band("±3σ", &[(0.0, -0.03, 0.03), (1.0, -0.03, 0.03)])
//!     .write_png("out/pos.png")
//!     .unwrap();
//! ```
//!
//! Non-finite points are skipped (a NaN is a gap in telemetry, not a reason to fail a
//! whole report); an empty chart still renders with a unit range.

use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// The font family name registered with plotters.
const FONT: &str = "sans-serif";

/// Default image size in pixels.
const DEFAULT_SIZE_PX: (u32, u32) = (1024, 640);

/// Line colours, cycled by series index (colour-blind friendly "Tableau 10" subset).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// How a series or a band is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stroke {
    /// Solid line.
    Solid,
    /// Dashed line.
    Dashed,
}

/// Errors from rendering or writing a chart.
#[derive(Debug)]
pub enum PlotError {
    /// The output directory could not be created.
    Io(std::io::Error),
    /// The drawing backend failed (encoding, font, file write).
    Backend(String),
    /// The image size is zero or absurdly large.
    BadSize {
        /// Requested width in pixels.
        width_px: u32,
        /// Requested height in pixels.
        height_px: u32,
    },
}

impl std::fmt::Display for PlotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlotError::Io(e) => write!(f, "plot: {e}"),
            PlotError::Backend(e) => write!(f, "plot backend: {e}"),
            PlotError::BadSize {
                width_px,
                height_px,
            } => write!(f, "plot: bad image size {width_px}x{height_px} px"),
        }
    }
}

impl std::error::Error for PlotError {}

#[derive(Clone, Debug)]
struct Series {
    name: String,
    points: Vec<(f64, f64)>,
    stroke: Stroke,
}

#[derive(Clone, Debug)]
struct Band {
    name: String,
    /// `(x, lower, upper)`.
    points: Vec<(f64, f64, f64)>,
    stroke: Option<Stroke>,
}

/// A line chart: series vs x, optional bounds, labels, legend.
#[derive(Clone, Debug)]
pub struct LineChart {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    bands: Vec<Band>,
    size_px: (u32, u32),
    y_range: Option<(f64, f64)>,
}

impl LineChart {
    /// A new empty chart with a title.
    pub fn new(title: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            x_label: String::new(),
            y_label: String::new(),
            series: Vec::new(),
            bands: Vec::new(),
            size_px: DEFAULT_SIZE_PX,
            y_range: None,
        }
    }

    /// The x-axis label (say the unit: "time [s]").
    pub fn x_label(mut self, label: impl Into<String>) -> Self {
        self.x_label = label.into();
        self
    }

    /// The y-axis label.
    pub fn y_label(mut self, label: impl Into<String>) -> Self {
        self.y_label = label.into();
        self
    }

    /// Adds a solid line series.
    pub fn series(self, name: impl Into<String>, points: &[(f64, f64)]) -> Self {
        self.series_styled(name, points, Stroke::Solid)
    }

    /// Adds a line series with a chosen stroke.
    pub fn series_styled(
        mut self,
        name: impl Into<String>,
        points: &[(f64, f64)],
        stroke: Stroke,
    ) -> Self {
        self.series.push(Series {
            name: name.into(),
            points: finite_pairs(points),
            stroke,
        });
        self
    }

    /// Adds a shaded band between `lower` and `upper`, points `(x, lower, upper)`.
    pub fn band(mut self, name: impl Into<String>, points: &[(f64, f64, f64)]) -> Self {
        self.bands.push(Band {
            name: name.into(),
            points: finite_triples(points),
            stroke: None,
        });
        self
    }

    /// Adds a band drawn as two lines (`Stroke::Dashed` for the classic ±3σ look).
    pub fn band_lines(
        mut self,
        name: impl Into<String>,
        points: &[(f64, f64, f64)],
        stroke: Stroke,
    ) -> Self {
        self.bands.push(Band {
            name: name.into(),
            points: finite_triples(points),
            stroke: Some(stroke),
        });
        self
    }

    /// Fixes the y range instead of fitting it to the data.
    pub fn y_range(mut self, min: f64, max: f64) -> Self {
        if min.is_finite() && max.is_finite() && max > min {
            self.y_range = Some((min, max));
        }
        self
    }

    /// Image size in pixels (default 1024 x 640).
    pub fn size(mut self, width_px: u32, height_px: u32) -> Self {
        self.size_px = (width_px, height_px);
        self
    }

    /// Data extents `(x_min, x_max, y_min, y_max)` over all series and bands, padded so a
    /// flat or empty chart still has a non-zero range.
    pub fn extents(&self) -> (f64, f64, f64, f64) {
        let mut xs = Extent::default();
        let mut ys = Extent::default();
        for s in &self.series {
            for &(x, y) in &s.points {
                xs.add(x);
                ys.add(y);
            }
        }
        for b in &self.bands {
            for &(x, lo, hi) in &b.points {
                xs.add(x);
                ys.add(lo);
                ys.add(hi);
            }
        }
        let (x0, x1) = xs.padded(0.0);
        let (y0, y1) = match self.y_range {
            Some(r) => r,
            None => ys.padded(0.05),
        };
        (x0, x1, y0, y1)
    }

    /// Renders the chart and writes it as a PNG, creating the parent directory.
    pub fn write_png(&self, path: impl AsRef<Path>) -> Result<(), PlotError> {
        let path = path.as_ref();
        let (w, h) = self.size_px;
        if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
            return Err(PlotError::BadSize {
                width_px: w,
                height_px: h,
            });
        }
        if let Some(dir) = path.parent() {
            if !dir.as_os_str().is_empty() {
                std::fs::create_dir_all(dir).map_err(PlotError::Io)?;
            }
        }
        register_font();
        let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
        self.draw(&root)
            .map_err(|e| PlotError::Backend(e.to_string()))?;
        root.present()
            .map_err(|e| PlotError::Backend(e.to_string()))?;
        Ok(())
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let (x0, x1, y0, y1) = self.extents();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (FONT, 24))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;

        for (k, b) in self.bands.iter().enumerate() {
            let color = PALETTE[(PALETTE.len() - 1 - k) % PALETTE.len()];
            match b.stroke {
                None => {
                    let mut poly: Vec<(f64, f64)> = b.points.iter().map(|p| (p.0, p.2)).collect();
                    poly.extend(b.points.iter().rev().map(|p| (p.0, p.1)));
                    chart
                        .draw_series(std::iter::once(Polygon::new(
                            poly,
                            color.mix(0.18).filled(),
                        )))?
                        .label(b.name.as_str())
                        .legend(move |(x, y)| {
                            Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.mix(0.3).filled())
                        });
                }
                Some(stroke) => {
                    let upper: Vec<(f64, f64)> = b.points.iter().map(|p| (p.0, p.2)).collect();
                    let lower: Vec<(f64, f64)> = b.points.iter().map(|p| (p.0, p.1)).collect();
                    let style = color.stroke_width(1);
                    draw_line(&mut chart, upper, style, stroke)?
                        .label(b.name.as_str())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(1))
                        });
                    draw_line(&mut chart, lower, style, stroke)?;
                }
            }
        }

        for (k, s) in self.series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let style = color.stroke_width(2);
            draw_line(&mut chart, s.points.clone(), style, s.stroke)?
                .label(s.name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }

        if !self.series.is_empty() || !self.bands.is_empty() {
            chart
                .configure_series_labels()
                .label_font((FONT, 15))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }
        Ok(())
    }
}

type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_line<'a, 'b, DB: DrawingBackend + 'a>(
    chart: &'b mut Chart<'a, DB>,
    points: Vec<(f64, f64)>,
    style: ShapeStyle,
    stroke: Stroke,
) -> Result<&'b mut plotters::chart::SeriesAnno<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    match stroke {
        Stroke::Solid => chart.draw_series(LineSeries::new(points, style)),
        Stroke::Dashed => chart.draw_series(DashedLineSeries::new(points, 8, 5, style)),
    }
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded DejaVu Sans is a valid TrueType file; failure would leave text
        // undrawn, which plotters reports as a backend error at draw time.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

fn finite_pairs(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect()
}

fn finite_triples(points: &[(f64, f64, f64)]) -> Vec<(f64, f64, f64)> {
    points
        .iter()
        .copied()
        .filter(|(x, a, b)| x.is_finite() && a.is_finite() && b.is_finite())
        .collect()
}

#[derive(Default)]
struct Extent {
    min: f64,
    max: f64,
    any: bool,
}

impl Extent {
    fn add(&mut self, v: f64) {
        if !self.any {
            self.min = v;
            self.max = v;
            self.any = true;
        } else {
            self.min = self.min.min(v);
            self.max = self.max.max(v);
        }
    }

    /// `(min, max)` padded by `frac` of the span; a unit range around a flat value.
    fn padded(&self, frac: f64) -> (f64, f64) {
        if !self.any {
            return (0.0, 1.0);
        }
        let span = self.max - self.min;
        if span <= f64::EPSILON * self.max.abs().max(1.0) {
            let half = 0.5 * self.max.abs().max(1.0);
            return (self.min - half, self.max + half);
        }
        (self.min - frac * span, self.max + frac * span)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir()
            .join(format!("plot-test-{}", std::process::id()))
            .join(name)
    }

    /// Width and height from the IHDR chunk (bytes 16..24, big endian).
    fn png_size(bytes: &[u8]) -> (u32, u32) {
        let w = u32::from_be_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
        let h = u32::from_be_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
        (w, h)
    }

    #[test]
    fn writes_a_valid_png_of_the_requested_size() {
        let path = tmp("err.png");
        let pts: Vec<(f64, f64)> = (0..200)
            .map(|i| (i as f64, (i as f64 * 0.1).sin()))
            .collect();
        let band: Vec<(f64, f64, f64)> = (0..200).map(|i| (i as f64, -1.2, 1.2)).collect();
        LineChart::new("Position error")
            .x_label("time [s]")
            .y_label("error [m]")
            .series("x", &pts)
            .series_styled("y", &pts, Stroke::Dashed)
            .band("±3σ", &band)
            .band_lines("±3σ dashed", &band, Stroke::Dashed)
            .size(800, 500)
            .write_png(&path)
            .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes[..8], PNG_SIGNATURE);
        assert_eq!(&bytes[12..16], b"IHDR");
        assert_eq!(png_size(&bytes), (800, 500));
        // A chart with text and lines is far from a blank image (a few KiB compressed).
        assert!(bytes.len() > 5_000, "{}", bytes.len());
    }

    #[test]
    fn labels_change_the_image() {
        // Text is really drawn: the same data with different labels gives different pixels.
        let pts = [(0.0, 0.0), (1.0, 1.0)];
        let a = tmp("a.png");
        let b = tmp("b.png");
        LineChart::new("A")
            .series("s", &pts)
            .size(300, 200)
            .write_png(&a)
            .unwrap();
        LineChart::new("B")
            .x_label("time [s]")
            .series("s", &pts)
            .size(300, 200)
            .write_png(&b)
            .unwrap();
        assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }

    #[test]
    fn empty_and_non_finite_data_still_render() {
        let path = tmp("empty.png");
        LineChart::new("empty")
            .series("nan", &[(f64::NAN, 1.0), (0.0, f64::INFINITY)])
            .write_png(&path)
            .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes[..8], PNG_SIGNATURE);
        assert_eq!(png_size(&bytes), DEFAULT_SIZE_PX);
    }

    #[test]
    fn extents_cover_series_and_bands_and_pad_flat_data() {
        let c = LineChart::new("t")
            .series("s", &[(0.0, 1.0), (10.0, 2.0)])
            .band("b", &[(5.0, -3.0, 4.0)]);
        let (x0, x1, y0, y1) = c.extents();
        assert_eq!((x0, x1), (0.0, 10.0));
        assert!(y0 < -3.0 && y1 > 4.0);
        let flat = LineChart::new("f").series("s", &[(0.0, 2.0), (1.0, 2.0)]);
        let (_, _, y0, y1) = flat.extents();
        assert!(y0 < 2.0 && y1 > 2.0);
    }

    #[test]
    fn rejects_bad_sizes() {
        let r = LineChart::new("t").size(0, 10).write_png(tmp("bad.png"));
        assert!(matches!(r, Err(PlotError::BadSize { .. })));
    }
}
