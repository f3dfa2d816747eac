//! Plot helpers on plotters, in one style for every figure: line and scatter charts, grouped
//! bar charts and panels of charts, titled, with axes labelled with their units, a legend
//! below the plot, each detector in its own colour and marker (`style`), written as PNG (at
//! twice the SVG's pixel size) and SVG (with real text) atomically.
//!
//! Text needs fontconfig and a system font (`scripts/setup.sh` installs DejaVu).

#![warn(missing_docs)]

use std::path::{Path, PathBuf};

use plotters::prelude::*;

pub mod axis;
mod chart;
mod draw;
mod error;
pub mod frame;
pub mod style;
pub mod trajectory;

pub use axis::{format_number, Axis, Scale};
pub use chart::{BarChart, Chart, Figure, Panels, Reference, Series, DEFAULT_SIZE, PNG_SCALE};
pub use draw::clip_polyline;
pub use error::PlotError;
pub use frame::{FramePicture, ImageMarks};
pub use style::{detector_style, Dash, DetectorStyle, Marker, Rgb, SeriesStyle};

impl Figure {
    /// The figure as SVG text (logical size, text as `<text>`).
    pub fn render_svg(&self) -> Result<String, PlotError> {
        let mut svg = String::new();
        self.draw(
            SVGBackend::with_string(&mut svg, self.size()).into_drawing_area(),
            1.0,
        )?;
        Ok(svg)
    }

    /// The figure as PNG bytes (8-bit RGB) at [`PNG_SCALE`] times the logical size.
    pub fn render_png(&self) -> Result<Vec<u8>, PlotError> {
        let (w, h) = self.size();
        let (w, h) = (w * PNG_SCALE, h * PNG_SCALE);
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        self.draw(
            BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area(),
            f64::from(PNG_SCALE),
        )?;
        let mut out = Vec::new();
        let encode = |out: &mut Vec<u8>| -> Result<(), png::EncodingError> {
            let mut encoder = png::Encoder::new(out, w, h);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            // Committed figures: the smallest files (about half of the default's) for a few
            // tens of milliseconds more per figure.
            encoder.set_compression(png::Compression::Best);
            encoder.set_filter(png::FilterType::Paeth);
            let mut writer = encoder.write_header()?;
            writer.write_image_data(&rgb)
        };
        encode(&mut out).map_err(|e| PlotError::Draw {
            title: self.title().to_string(),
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

impl Chart {
    /// The chart alone as SVG text (see [`Figure::render_svg`]).
    pub fn render_svg(&self) -> Result<String, PlotError> {
        Figure::Chart(self.clone()).render_svg()
    }

    /// Writes the chart alone as `<stem>.png` and `<stem>.svg` (see [`Figure::write_png_svg`]).
    pub fn write_png_svg(&self, stem: &Path) -> Result<[PathBuf; 2], PlotError> {
        Figure::Chart(self.clone()).write_png_svg(stem)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(c: Rgb) -> String {
        format!("#{:02X}{:02X}{:02X}", c[0], c[1], c[2])
    }

    /// The SVG elements (one per line in plotters' output) that use `colour`.
    fn elements_in(svg: &str, colour: Rgb, tag: &str) -> usize {
        let h = hex(colour);
        svg.split('<')
            .filter(|e| e.starts_with(tag) && e.contains(&h))
            .count()
    }

    /// The text of every `<text>` element.
    fn texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| {
                let body = &t[t.find('>')? + 1..t.find("</text>")?];
                Some(body.trim().to_string())
            })
            .collect()
    }

    fn has_text(svg: &str, t: &str) -> bool {
        texts(svg).iter().any(|x| x == t)
    }

    fn circle(scale: f64) -> Vec<(f64, f64)> {
        (0..=100)
            .map(|i| {
                let t = f64::from(i) * 0.0628;
                (10.0 * scale * t.cos(), 10.0 * t.sin())
            })
            .collect()
    }

    fn sample() -> Chart {
        Chart::new("Trajectory\nKITTI 06, frames 0–10", "x (m)", "z (m)")
            .ground_truth(circle(1.0))
            .detector("fast", "FAST", circle(1.1))
            .equal_aspect()
    }

    #[test]
    fn writes_a_png_at_twice_the_svgs_size_and_an_svg_with_text() {
        let dir = tempfile::tempdir().unwrap();
        let [png_path, svg_path] = sample().write_png_svg(&dir.path().join("traj")).unwrap();
        let decoder = png::Decoder::new(std::fs::File::open(&png_path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        assert_eq!(
            (reader.info().width, reader.info().height),
            (DEFAULT_SIZE.0 * 2, DEFAULT_SIZE.1 * 2)
        );
        let mut buf = vec![0; reader.output_buffer_size()];
        reader.next_frame(&mut buf).unwrap();
        let inked = buf.chunks(3).filter(|p| p.iter().any(|&c| c < 200)).count();
        assert!(inked > 8000, "{inked} inked pixels");
        // FAST's vermillion is in the PNG too.
        let fast = style::detector_style("fast").colour;
        assert!(buf.chunks(3).filter(|p| *p == fast).count() > 500);
        let svg = std::fs::read_to_string(&svg_path).unwrap();
        assert!(svg.contains(&format!(
            "viewBox=\"0 0 {} {}\"",
            DEFAULT_SIZE.0, DEFAULT_SIZE.1
        )));
        for text in [
            "Trajectory",
            "KITTI 06, frames 0–10",
            "x (m)",
            "z (m)",
            "ground truth",
            "FAST",
        ] {
            assert!(has_text(&svg, text), "{text} missing from the SVG");
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn a_detector_has_its_colour_whatever_the_series_order_and_ground_truth_is_black_dashes() {
        let line = |n: f64| (0..50).map(|i| (f64::from(i), n * f64::from(i))).collect();
        let a = Chart::new("a", "frame", "m")
            .detector("fast", "FAST", line(1.0))
            .detector("orb", "ORB", line(2.0))
            .render_svg()
            .unwrap();
        let b = Chart::new("b", "frame", "m")
            .ground_truth(line(0.5))
            .detector("orb", "ORB", line(2.0))
            .detector("gftt", "GFTT", line(3.0))
            .detector("fast", "FAST", line(1.0))
            .render_svg()
            .unwrap();
        for name in ["fast", "orb"] {
            let c = style::detector_style(name).colour;
            assert_eq!(elements_in(&a, c, "polyline"), 2, "{name}: line and legend");
            assert_eq!(elements_in(&b, c, "polyline"), 2, "{name}: line and legend");
        }
        // No colour is taken by the series order: the first series is not black in `a`.
        assert_eq!(elements_in(&a, style::BLACK, "polyline"), 0);
        // The ground truth's 50 points are drawn as many black dashes.
        assert!(elements_in(&b, style::BLACK, "polyline") > 20);
    }

    #[test]
    fn frame_axes_tick_on_integers_and_counts_get_separators() {
        let svg = Chart::new("t", "frame", "keypoints")
            .x_integer()
            .detector("fast", "FAST", vec![(0.0, 1000.0), (4.0, 25000.0)])
            .render_svg()
            .unwrap();
        for tick in ["0", "1", "2", "3", "4", "20,000"] {
            assert!(has_text(&svg, tick), "{tick}: {:?}", texts(&svg));
        }
        assert!(
            !texts(&svg).iter().any(|t| t.ends_with(".5")),
            "half-frame ticks"
        );
    }

    #[test]
    fn a_tenfold_span_gets_a_log_axis() {
        let wide = Chart::new("t", "resolution", "keypoints")
            .y_scale(Scale::Auto)
            .categories(vec!["640x480".into(), "3840x2160".into()])
            .detector("kaze", "KAZE", vec![(0.0, 200.0), (1.0, 30000.0)]);
        assert!(wide.y_is_log());
        let svg = wide.render_svg().unwrap();
        for tick in ["1,000", "10,000", "640x480", "3840x2160"] {
            assert!(has_text(&svg, tick), "{tick}: {:?}", texts(&svg));
        }
        let narrow = Chart::new("t", "r", "k").y_scale(Scale::Auto).detector(
            "kaze",
            "KAZE",
            vec![(0.0, 200.0), (1.0, 1900.0)],
        );
        assert!(!narrow.y_is_log());
    }

    #[test]
    fn grouped_bars_draw_one_bar_per_detector_and_group() {
        let groups: Vec<String> = ["straight road", "buildings", "houses"]
            .map(String::from)
            .to_vec();
        let bars = BarChart::new("Fig. 9", "scene", "stereo matches", groups)
            .detector("fast", "FAST", vec![Some(900.0), Some(800.0), Some(700.0)])
            .detector("kaze", "KAZE", vec![Some(300.0), None, Some(200.0)]);
        let svg = Figure::from(bars).render_svg().unwrap();
        let rects = |c: Rgb| elements_in(&svg, c, "rect");
        // Three bars and the legend's swatch; two and a swatch.
        assert_eq!(rects(style::detector_style("fast").colour), 4);
        assert_eq!(rects(style::detector_style("kaze").colour), 3);
        for label in ["straight road", "buildings", "houses", "scene"] {
            assert!(has_text(&svg, label), "{label}");
        }
    }

    #[test]
    fn panels_and_equal_aspect_and_empty_data() {
        let p = Panels::new(
            "Fig. 11 per detector",
            2,
            (500, 450),
            vec![sample(), sample().window((0.0, 5.0), (0.0, 5.0))],
        );
        assert_eq!(p.size, (1000, 520));
        let svg = Figure::from(p).render_svg().unwrap();
        assert!(has_text(&svg, "Fig. 11 per detector"));
        assert_eq!(texts(&svg).iter().filter(|t| *t == "Trajectory").count(), 2);
        let c = sample();
        let ((x0, x1), (y0, y1)) = c.ranges(900.0, 600.0).unwrap();
        assert!(((x1 - x0) / 900.0 - (y1 - y0) / 600.0).abs() < 1e-12);
        let flat = Chart::new("t", "a", "b").detector("x", "c", vec![(0.0, 5.0), (1.0, 5.0)]);
        let (_, (y0, y1)) = flat.ranges(100.0, 100.0).unwrap();
        assert!(y0 < 5.0 && y1 > 5.0);
        let empty = Chart::new("t", "a", "b").detector("x", "c", vec![(f64::NAN, 1.0)]);
        assert!(matches!(empty.render_svg(), Err(PlotError::NoData { .. })));
    }
}
