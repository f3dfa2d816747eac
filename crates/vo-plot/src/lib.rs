//! Reusable plot helpers: a titled chart of named line or scatter series with axes labelled
//! with their units and a legend, rendered with plotters and written as PNG and SVG atomically.
//!
//! Text needs fontconfig and a system font (`scripts/setup.sh` installs DejaVu).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

/// Pixel size of a chart unless set otherwise.
pub const DEFAULT_SIZE: (u32, u32) = (1000, 750);
/// Empty space added around the data on each side, as a fraction of its range.
const RANGE_PADDING: f64 = 0.05;
/// Half-width of the axis range used when all values along an axis are equal.
const FLAT_RANGE_HALF_WIDTH: f64 = 1.0;
/// Pixels reserved for the axis labels and the caption (for equal-aspect ranges).
const X_LABEL_AREA: u32 = 50;
const Y_LABEL_AREA: u32 = 80;
const CAPTION_AREA: u32 = 40;
const MARGIN: u32 = 15;

/// Distinguishable colours, cycled through by series index.
const PALETTE: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plot {title:?}: {message}")]
    Draw { title: String, message: String },
    #[error("plot {title:?}: no finite point to draw")]
    NoData { title: String },
    #[error(transparent)]
    Write(#[from] vo_dataset::DatasetError),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Points,
}

/// One named series of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
}

/// A chart: title, axis labels (with units, e.g. "x (m)"), series, and whether one unit has the
/// same length on both axes (maps).
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub equal_aspect: bool,
    pub size: (u32, u32),
}

impl Chart {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            equal_aspect: false,
            size: DEFAULT_SIZE,
        }
    }

    pub fn line(mut self, name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        self.series.push(Series {
            name: name.into(),
            points,
            style: Style::Line,
        });
        self
    }

    pub fn points(mut self, name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        self.series.push(Series {
            name: name.into(),
            points,
            style: Style::Points,
        });
        self
    }

    pub fn equal_aspect(mut self) -> Self {
        self.equal_aspect = true;
        self
    }

    /// The axis ranges: the finite data, padded, widened where flat, and for equal aspect
    /// widened along one axis so that a metre is as long on both.
    fn ranges(&self) -> Option<((f64, f64), (f64, f64))> {
        let mut finite = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .peekable();
        finite.peek()?;
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in finite {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        let pad = |lo: f64, hi: f64| {
            if hi - lo <= 0.0 {
                (lo - FLAT_RANGE_HALF_WIDTH, hi + FLAT_RANGE_HALF_WIDTH)
            } else {
                let p = (hi - lo) * RANGE_PADDING;
                (lo - p, hi + p)
            }
        };
        let (mut x, mut y) = (pad(x0, x1), pad(y0, y1));
        if self.equal_aspect {
            let w = f64::from(self.size.0.saturating_sub(Y_LABEL_AREA + 2 * MARGIN).max(1));
            let h = f64::from(
                self.size
                    .1
                    .saturating_sub(X_LABEL_AREA + CAPTION_AREA + 2 * MARGIN)
                    .max(1),
            );
            let per_px = ((x.1 - x.0) / w).max((y.1 - y.0) / h);
            let widen = |(lo, hi): (f64, f64), px: f64| {
                let mid = 0.5 * (lo + hi);
                (mid - 0.5 * per_px * px, mid + 0.5 * per_px * px)
            };
            (x, y) = (widen(x, w), widen(y, h));
        }
        Some((x, y))
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), PlotError>
    where
        DB::ErrorType: 'static,
    {
        let draw_err = |e: &dyn std::fmt::Display| PlotError::Draw {
            title: self.title.clone(),
            message: e.to_string(),
        };
        let ((x0, x1), (y0, y1)) = self.ranges().ok_or_else(|| PlotError::NoData {
            title: self.title.clone(),
        })?;
        root.fill(&WHITE).map_err(|e| draw_err(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 24))
            .margin(MARGIN)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| draw_err(&e))?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 18))
            .draw()
            .map_err(|e| draw_err(&e))?;
        for (k, series) in self.series.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            let points = series
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite());
            let legend = move |(x, y): (i32, i32)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
            };
            match series.style {
                Style::Line => chart
                    .draw_series(LineSeries::new(points, colour.stroke_width(2)))
                    .map_err(|e| draw_err(&e))?
                    .label(&series.name)
                    .legend(legend),
                Style::Points => chart
                    .draw_series(points.map(|p| Circle::new(p, 2, colour.filled())))
                    .map_err(|e| draw_err(&e))?
                    .label(&series.name)
                    .legend(legend),
            };
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .draw()
            .map_err(|e| draw_err(&e))?;
        root.present().map_err(|e| draw_err(&e))
    }

    /// The chart as SVG text.
    pub fn render_svg(&self) -> Result<String, PlotError> {
        let mut svg = String::new();
        self.draw(SVGBackend::with_string(&mut svg, self.size).into_drawing_area())?;
        Ok(svg)
    }

    /// The chart as PNG bytes (8-bit RGB).
    pub fn render_png(&self) -> Result<Vec<u8>, PlotError> {
        let (w, h) = self.size;
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        self.draw(BitMapBackend::with_buffer(&mut rgb, self.size).into_drawing_area())?;
        let mut out = Vec::new();
        let encode = |out: &mut Vec<u8>| -> Result<(), png::EncodingError> {
            let mut encoder = png::Encoder::new(out, w, h);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header()?;
            writer.write_image_data(&rgb)
        };
        encode(&mut out).map_err(|e| PlotError::Draw {
            title: self.title.clone(),
            message: format!("PNG encoding: {e}"),
        })?;
        Ok(out)
    }

    /// Writes `<stem>.png` and `<stem>.svg`, each atomically; returns both paths.
    pub fn write_png_svg(&self, stem: &Path) -> Result<[PathBuf; 2], PlotError> {
        let png_path = stem.with_extension("png");
        let svg_path = stem.with_extension("svg");
        vo_dataset::write_atomic(&png_path, &self.render_png()?)?;
        vo_dataset::write_atomic(&svg_path, self.render_svg()?.as_bytes())?;
        Ok([png_path, svg_path])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Chart {
        let circle: Vec<(f64, f64)> = (0..=100)
            .map(|i| {
                let t = f64::from(i) * 0.0628;
                (10.0 * t.cos(), 10.0 * t.sin())
            })
            .collect();
        Chart::new("Trajectory", "x (m)", "z (m)")
            .line("ground truth", circle.clone())
            .points(
                "estimate",
                circle.iter().map(|(x, y)| (x * 1.1, *y)).collect(),
            )
            .equal_aspect()
    }

    #[test]
    fn writes_decodable_png_and_labelled_svg() {
        let dir = tempfile::tempdir().unwrap();
        let [png_path, svg_path] = sample().write_png_svg(&dir.path().join("traj")).unwrap();
        let decoder = png::Decoder::new(std::fs::File::open(&png_path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), DEFAULT_SIZE);
        let mut buf = vec![0; reader.output_buffer_size()];
        reader.next_frame(&mut buf).unwrap();
        // Not a blank canvas: a good share of pixels are not white.
        let inked = buf.chunks(3).filter(|p| p.iter().any(|&c| c < 200)).count();
        assert!(inked > 2000, "{inked} inked pixels");
        let svg = std::fs::read_to_string(&svg_path).unwrap();
        for text in ["Trajectory", "x (m)", "z (m)", "ground truth", "estimate"] {
            assert!(svg.contains(text), "{text} missing from the SVG");
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn equal_aspect_gives_equal_scales_and_flat_data_a_range() {
        let c = sample();
        let ((x0, x1), (y0, y1)) = c.ranges().unwrap();
        let w = f64::from(c.size.0 - Y_LABEL_AREA - 2 * MARGIN);
        let h = f64::from(c.size.1 - X_LABEL_AREA - CAPTION_AREA - 2 * MARGIN);
        assert!(((x1 - x0) / w - (y1 - y0) / h).abs() < 1e-12);
        let flat = Chart::new("t", "a", "b").line("c", vec![(0.0, 5.0), (1.0, 5.0)]);
        let (_, (y0, y1)) = flat.ranges().unwrap();
        assert!(y0 < 5.0 && y1 > 5.0);
        let empty = Chart::new("t", "a", "b").line("c", vec![(f64::NAN, 1.0)]);
        assert!(matches!(empty.render_svg(), Err(PlotError::NoData { .. })));
    }
}
