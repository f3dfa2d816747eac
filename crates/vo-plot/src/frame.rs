//! One frame of a run as a picture (the layout of the VAMR report's Fig. 6): the image with
//! its keypoints marked by state, and charts side by side below it (the local top view, the
//! whole trajectory). Drawn at the image's own pixel size, in the figures' style.

use plotters::prelude::*;
use vo_dataset::GrayImage;

use crate::chart::{draw_chart, draw_legend, Chart, Sample, PANEL_TITLE_FONT, TITLE_FONT};
use crate::draw::{draw_marker, err, titled};
use crate::error::PlotError;
use crate::style::{Marker, Rgb, SeriesStyle};

/// Narrowest picture (px): below it the charts under a small image get too cramped.
const MIN_WIDTH: u32 = 1200;
/// Height of the charts' row (px).
const CHARTS_HEIGHT: u32 = 480;
/// Height of the title band above the image (px).
const TITLE_HEIGHT: u32 = 60;

/// Keypoints of one kind drawn on the image: one legend entry.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMarks {
    /// The legend's name (its count is appended).
    pub name: String,
    /// The marks' colour.
    pub colour: Rgb,
    /// The marks' shape (outlined).
    pub marker: Marker,
    /// Radius in image pixels.
    pub radius: f64,
    /// Pixel positions in the image.
    pub points: Vec<(f64, f64)>,
}

/// A frame's picture: a title, the image with marks, and charts in one row below it.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePicture<'a> {
    /// The title band's text.
    pub title: String,
    /// The camera image, drawn at its own size.
    pub image: &'a GrayImage,
    /// Keypoints drawn on the image, in order (later kinds on top).
    pub marks: Vec<ImageMarks>,
    /// Charts in one row below the image, left to right.
    pub charts: Vec<Chart>,
}

impl FramePicture<'_> {
    /// The picture's size in pixels (the image at its own size, centred).
    pub fn size(&self) -> (u32, u32) {
        let width = self.image.width.max(MIN_WIDTH);
        (
            width,
            TITLE_HEIGHT + self.image.height + self.legend_band() + CHARTS_HEIGHT,
        )
    }

    /// Room for the marks' legend: one row per about four entries.
    fn legend_band(&self) -> u32 {
        if self.marks.is_empty() {
            0
        } else {
            36 * self.marks.len().div_ceil(4) as u32
        }
    }

    /// The picture as 8-bit RGB pixels, row-major, at [`FramePicture::size`].
    pub fn render_rgb(&self) -> Result<Vec<u8>, PlotError> {
        let (w, h) = self.size();
        let mut rgb = vec![255u8; w as usize * h as usize * 3];
        let x0 = (w - self.image.width) / 2;
        let row = self.image.width as usize;
        for (y, line) in self.image.data.chunks_exact(row).enumerate() {
            let start = 3 * ((TITLE_HEIGHT as usize + y) * w as usize + x0 as usize);
            for (out, &v) in rgb[start..start + 3 * row].chunks_exact_mut(3).zip(line) {
                out.copy_from_slice(&[v, v, v]);
            }
        }
        let draw_err = |message: String| PlotError::Draw {
            title: self.title.clone(),
            message,
        };
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            let (title_area, rest) = root.split_vertically(TITLE_HEIGHT);
            titled(&title_area, &self.title, TITLE_FONT, 1.0).map_err(draw_err)?;
            let (image_area, rest) = rest.split_vertically(self.image.height);
            for m in &self.marks {
                for &(x, y) in &m.points {
                    let at = (x0 as i32 + x.round() as i32, y.round() as i32);
                    draw_marker(&image_area, at, m.marker, m.radius, m.colour, 1.0)
                        .map_err(draw_err)?;
                }
            }
            let (legend_area, chart_area) = rest.split_vertically(self.legend_band());
            let entries: Vec<(String, Sample)> = self
                .marks
                .iter()
                .map(|m| {
                    let style = SeriesStyle {
                        colour: m.colour,
                        dash: None,
                        marker: Some(m.marker),
                        width: 2.0,
                    };
                    (
                        format!("{} ({})", m.name, m.points.len()),
                        Sample::Line(style),
                    )
                })
                .collect();
            if !entries.is_empty() {
                draw_legend(&legend_area, &entries, 1.0).map_err(draw_err)?;
            }
            if !self.charts.is_empty() {
                let cells = chart_area.split_evenly((1, self.charts.len()));
                for (chart, cell) in self.charts.iter().zip(cells) {
                    // A chart without a finite point stays blank rather than failing the frame.
                    draw_chart(chart, &cell, PANEL_TITLE_FONT, 1.0).map_err(draw_err)?;
                }
            }
            root.present().map_err(|e| draw_err(err(e)))?;
        }
        Ok(rgb)
    }

    /// The picture as PNG bytes, encoded for speed (one file per frame, for watching).
    pub fn render_png(&self) -> Result<Vec<u8>, PlotError> {
        let (w, h) = self.size();
        let rgb = self.render_rgb()?;
        let mut out = Vec::new();
        let encode = |out: &mut Vec<u8>| -> Result<(), png::EncodingError> {
            let mut encoder = png::Encoder::new(out, w, h);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            encoder.set_compression(png::Compression::Fast);
            let mut writer = encoder.write_header()?;
            writer.write_image_data(&rgb)
        };
        encode(&mut out).map_err(|e| PlotError::Draw {
            title: self.title.clone(),
            message: format!("PNG encoding: {e}"),
        })?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::style::{BLUISH_GREEN, VERMILLION};

    fn image(w: u32, h: u32) -> GrayImage {
        GrayImage {
            width: w,
            height: h,
            data: (0..w * h).map(|i| (i % 200) as u8).collect(),
        }
    }

    fn pixel(rgb: &[u8], w: u32, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * w as usize + x as usize);
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    }

    #[test]
    fn the_image_sits_below_the_title_with_its_marks_in_their_colours() {
        let img = image(1300, 200);
        let picture = FramePicture {
            title: "KITTI 06, frame 3".into(),
            image: &img,
            marks: vec![
                ImageMarks {
                    name: "inliers".into(),
                    colour: BLUISH_GREEN,
                    marker: Marker::Square,
                    radius: 4.0,
                    points: vec![(100.0, 50.0)],
                },
                ImageMarks {
                    name: "outliers".into(),
                    colour: VERMILLION,
                    marker: Marker::Circle,
                    radius: 4.0,
                    points: vec![(600.0, 120.0)],
                },
            ],
            charts: vec![Chart::new("top view", "x (m)", "z (m)")
                .equal_aspect()
                .ground_truth(vec![(0.0, 0.0), (1.0, 5.0)])],
        };
        let (w, h) = picture.size();
        assert_eq!(w, 1300);
        assert_eq!(h, TITLE_HEIGHT + 200 + 36 + CHARTS_HEIGHT);
        let rgb = picture.render_rgb().unwrap();
        assert_eq!(rgb.len(), (w * h * 3) as usize);
        // An unmarked image pixel is the gray value, in the image band.
        let (x, y) = (900u32, 10u32);
        let v = ((y * 1300 + x) % 200) as u8;
        assert_eq!(pixel(&rgb, w, x, TITLE_HEIGHT + y), [v, v, v]);
        assert_eq!(pixel(&rgb, w, 100, TITLE_HEIGHT + 50), BLUISH_GREEN);
        assert_eq!(pixel(&rgb, w, 600, TITLE_HEIGHT + 120), VERMILLION);
        // The chart row draws something that is not white (axes, the ground truth).
        let charts = &rgb[3 * (w * (h - CHARTS_HEIGHT)) as usize..];
        assert!(charts.chunks_exact(3).any(|p| p == [0, 0, 0]));
        let png = picture.render_png().unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }

    #[test]
    fn a_narrow_image_is_centred_in_the_minimum_width() {
        let img = image(600, 100);
        let picture = FramePicture {
            title: "t".into(),
            image: &img,
            marks: Vec::new(),
            charts: Vec::new(),
        };
        assert_eq!(
            picture.size(),
            (MIN_WIDTH, TITLE_HEIGHT + 100 + CHARTS_HEIGHT)
        );
        let rgb = picture.render_rgb().unwrap();
        let x0 = (MIN_WIDTH - 600) / 2;
        assert_eq!(pixel(&rgb, MIN_WIDTH, x0 - 1, TITLE_HEIGHT + 5), [255; 3]);
        let v = ((5 * 600) % 200) as u8;
        assert_eq!(pixel(&rgb, MIN_WIDTH, x0, TITLE_HEIGHT + 5), [v, v, v]);
    }
}
