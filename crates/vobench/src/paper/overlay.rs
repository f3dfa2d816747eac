//! Keypoint overlays (the paper's Figs. 2–4 and 7): each keypoint drawn as its detector's
//! marker outline (vo-plot's style: the same colour and shape as in the figures) on an RGB
//! copy of the grayscale image, in plain Rust, saved as PNG.

use std::io::BufWriter;
use std::path::Path;

use vo_config::Degradation;
use vo_dataset::GrayImage;

/// An 8-bit RGB image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbImage {
    pub fn from_gray(g: &GrayImage) -> Self {
        Self {
            width: g.width,
            height: g.height,
            data: g.data.iter().flat_map(|&v| [v, v, v]).collect(),
        }
    }

    #[cfg(test)]
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    fn put(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        self.data[i..i + 3].copy_from_slice(&colour);
    }

    /// A straight line (Bresenham), clipped to the image.
    pub fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), colour: [u8; 3]) {
        let (mut x, mut y) = (x0.round() as i64, y0.round() as i64);
        let (x1, y1) = (x1.round() as i64, y1.round() as i64);
        let (dx, dy) = ((x1 - x).abs(), -(y1 - y).abs());
        let (sx, sy) = (if x < x1 { 1 } else { -1 }, if y < y1 { 1 } else { -1 });
        let mut err = dx + dy;
        loop {
            self.put(x, y, colour);
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// A marker's outline at (cx, cy): circles as circles, the other shapes as their edges.
    pub fn marker(
        &mut self,
        cx: f64,
        cy: f64,
        radius: f64,
        marker: vo_plot::Marker,
        colour: [u8; 3],
    ) {
        if marker == vo_plot::Marker::Circle {
            return self.circle(cx, cy, radius, colour);
        }
        for part in marker.outline(radius) {
            let closed = marker.is_area();
            let n = part.len();
            let edges = if closed { n } else { n - 1 };
            for k in 0..edges {
                let (a, b) = (part[k], part[(k + 1) % n]);
                self.line((cx + a.0, cy + a.1), (cx + b.0, cy + b.1), colour);
            }
        }
    }

    /// A circle outline (midpoint algorithm), clipped to the image.
    pub fn circle(&mut self, cx: f64, cy: f64, radius: f64, colour: [u8; 3]) {
        let (cx, cy) = (cx.round() as i64, cy.round() as i64);
        let r = radius.round().max(1.0) as i64;
        let (mut x, mut y, mut err) = (r, 0i64, 1 - r);
        while x >= y {
            for (dx, dy) in [
                (x, y),
                (y, x),
                (-y, x),
                (-x, y),
                (-x, -y),
                (-y, -x),
                (y, -x),
                (x, -y),
            ] {
                self.put(cx + dx, cy + dy, colour);
            }
            y += 1;
            if err < 0 {
                err += 2 * y + 1;
            } else {
                x -= 1;
                err += 2 * (y - x) + 1;
            }
        }
    }

    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        let mut bytes = Vec::new();
        {
            let mut encoder =
                png::Encoder::new(BufWriter::new(&mut bytes), self.width, self.height);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            // The overlays are committed: smallest files over encoding speed.
            encoder.set_compression(png::Compression::Best);
            encoder.set_filter(png::FilterType::Paeth);
            encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
            let mut writer = encoder.write_header()?;
            writer.write_image_data(&self.data)?;
        }
        vo_dataset::write_atomic(path, &bytes)
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))
    }
}

/// Smallest and largest drawn radius (px): FAST's 7 px keypoints stay visible, KAZE's large
/// scales do not cover the image.
const MIN_RADIUS_PX: f64 = 2.0;
const MAX_RADIUS_PX: f64 = 12.0;

/// Draws keypoints `(x, y, size)` on `image` in a detector's style, scaled by `scale`
/// (display / detection size).
pub fn draw_keypoints(
    image: &GrayImage,
    keypoints: &[(f32, f32, f32)],
    scale: f64,
    style: vo_plot::DetectorStyle,
) -> RgbImage {
    let mut out = RgbImage::from_gray(image);
    for &(x, y, size) in keypoints {
        let r = (f64::from(size) / 2.0 * scale).clamp(MIN_RADIUS_PX, MAX_RADIUS_PX);
        out.marker(
            f64::from(x) * scale,
            f64::from(y) * scale,
            r,
            style.marker,
            style.colour,
        );
    }
    out
}

/// Widest overlay written (px): larger resolutions are shown scaled down to it, their
/// keypoints scaled alike, so the committed PNGs stay small.
pub const MAX_DISPLAY_WIDTH: u32 = 1241;

/// A written overlay: its file name in the overlays folder and what it shows.
#[derive(Debug, Clone, PartialEq)]
pub struct OverlayFile {
    pub file: String,
    pub caption: String,
}

struct OverlayJob {
    file: String,
    detector: vo_config::DetectorKind,
    resolution: vo_config::Resolution,
    degradation: usize,
}

/// Writes the overlays of the paper's Figs. 2, 3, 4 and 7 into `dir`, for the first scene of
/// the first recorded dataset: every detector at native size (Fig. 2), ORB and KAZE at every
/// resolution the experiments use (Figs. 3–4), GFTT under every degradation (Fig. 7). The
/// images are resized and degraded exactly as in the sweep.
pub fn write_all(
    config: &vo_config::BenchConfig,
    config_dir: &Path,
    dir: &Path,
    threads: usize,
    budget: Option<&vo_harness::budget::MemoryBudget>,
) -> anyhow::Result<Vec<OverlayFile>> {
    use vo_config::{DetectorKind, Resolution};
    use vo_dataset::StereoDataset;

    let Some(spec) = config.datasets.iter().find(|d| d.synthetic.is_none()) else {
        return Ok(Vec::new());
    };
    let Some(scene) = spec.scenes.first() else {
        return Ok(Vec::new());
    };
    let frame_number = scene.frames[0];
    let root = {
        let p = std::path::PathBuf::from(&spec.kitti_root);
        if p.is_absolute() {
            p
        } else {
            config_dir.join(p)
        }
    };
    let seq = vo_dataset::KittiSequence::open(
        &root,
        &spec.sequence,
        vo_dataset::CameraPair::Gray,
        vo_dataset::FrameSelection::default(),
    )?;
    let index = (0..seq.len())
        .find(|&i| seq.frame_number(i) == frame_number)
        .ok_or_else(|| anyhow::anyhow!("frame {frame_number} is not in {}", seq.name()))?;
    let frame = seq.load(index)?;
    std::fs::create_dir_all(dir)?;

    let configured = |d: DetectorKind| config.detectors.iter().find(|s| s.detector == d);
    let original = config
        .degradations
        .iter()
        .position(|g| matches!(g, Degradation::None));
    let mut jobs = Vec::new();
    for spec in &config.detectors {
        if let Some(o) = original {
            jobs.push(OverlayJob {
                file: format!("fig02_{}.png", spec.detector),
                detector: spec.detector,
                resolution: Resolution::Native,
                degradation: o,
            });
        }
    }
    let mut resolutions: Vec<Resolution> = config
        .experiments
        .iter()
        .flat_map(|e| e.resolutions.iter().copied())
        .chain(config.resolutions.iter().copied())
        .filter(|r| *r != Resolution::Native)
        .collect();
    resolutions.dedup();
    let mut seen = std::collections::HashSet::new();
    resolutions.retain(|r| seen.insert(*r));
    for (fig, det) in [(3, DetectorKind::Orb), (4, DetectorKind::Kaze)] {
        if configured(det).is_none() {
            continue;
        }
        for r in &resolutions {
            if let Some(o) = original {
                jobs.push(OverlayJob {
                    file: format!("fig{fig:02}_{det}_{}.png", r.label()),
                    detector: det,
                    resolution: *r,
                    degradation: o,
                });
            }
        }
    }
    if configured(DetectorKind::Gftt).is_some() {
        for (i, g) in config.degradations.iter().enumerate() {
            jobs.push(OverlayJob {
                file: format!("fig07_gftt_{}.png", g.label()),
                detector: DetectorKind::Gftt,
                resolution: Resolution::Native,
                degradation: i,
            });
        }
    }
    // KAZE at 3840×2160 holds 4.2 GB: the overlays run under the sweep's memory budget, each
    // predicted as a per-image job of its detector and size.
    let memory = vo_harness::memory::MemoryModel::built_in();
    let needs: Vec<vo_harness::dispatch::Needs> = jobs
        .iter()
        .map(|job| {
            let (w, h) = job.resolution.size_for(frame.left.size());
            let key = vo_harness::shard::CostKey {
                vo: false,
                detector: job.detector,
            };
            let memory_mb = memory.predict(key, f64::from(w) * f64::from(h) / 1e6);
            // The largest first: their time grows with their memory.
            vo_harness::dispatch::Needs {
                seconds: memory_mb,
                memory_mb,
            }
        })
        .collect();
    let budget_mb = budget
        .map(|b| (b.total_mb - vo_harness::sysstat::resident_memory_mb().unwrap_or(0.0)).max(0.0));
    let dispatch = vo_harness::dispatch::Dispatch::scheduled(
        vo_harness::dispatch::Schedule::new::<()>(&vec![None; jobs.len()], &[], &needs, budget_mb),
    );
    let results: std::sync::Mutex<Vec<Option<anyhow::Result<OverlayFile>>>> =
        std::sync::Mutex::new((0..jobs.len()).map(|_| None).collect());
    let draw = |job: &OverlayJob| -> anyhow::Result<OverlayFile> {
        let params = configured(job.detector)
            .map(|s| s.params.clone())
            .unwrap_or_default();
        let (w, h) = job.resolution.size_for(frame.left.size());
        let resized = vo_harness::measure::resize(&frame.left, w, h, config.interpolation)?;
        let degradation = &config.degradations[job.degradation];
        let image = vo_harness::degrade::apply(
            &resized,
            degradation,
            vo_harness::degrade::noise_key(
                config.seed,
                frame_number,
                0,
                vo_harness::degrade::Side::Left,
            ),
        )?;
        let mut fx = vo_vision::FeatureExtractor::new(
            job.detector,
            job.detector.default_descriptor(),
            &params,
        )?;
        let kps = fx.detect(&image)?;
        let scale = (f64::from(MAX_DISPLAY_WIDTH) / f64::from(w)).min(1.0);
        let shown = if scale < 1.0 {
            let dw = (f64::from(w) * scale).round() as u32;
            let dh = (f64::from(h) * scale).round() as u32;
            vo_harness::measure::resize(&image, dw, dh, vo_config::Interpolation::Area)?
        } else {
            image.clone()
        };
        let points: Vec<(f32, f32, f32)> = kps.iter().map(|k| (k.x, k.y, k.size)).collect();
        draw_keypoints(
            &shown,
            &points,
            scale,
            vo_plot::detector_style(job.detector.name()),
        )
        .save_png(&dir.join(&job.file))?;
        Ok(OverlayFile {
            file: job.file.clone(),
            caption: format!(
                "{det} on frame {frame_number} ({label}), {w}x{h}, {deg}: {n} keypoints{shown}",
                det = super::tables::detector_label(job.detector),
                label = scene.label,
                deg = degradation.label(),
                n = kps.len(),
                shown = if scale < 1.0 {
                    format!(" (shown at {}x{})", shown.width, shown.height)
                } else {
                    String::new()
                },
            ),
        })
    };
    dispatch.run_on(threads, |i| {
        let result = draw(&jobs[i]);
        vo_harness::sysstat::release_free_memory();
        results.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(result);
    })?;
    results
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(anyhow::anyhow!("an overlay was not drawn"))))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_is_drawn_at_its_radius_and_clipped() {
        let g = GrayImage::filled(40, 30, 100);
        let red = vo_plot::DetectorStyle {
            colour: [255, 0, 0],
            marker: vo_plot::Marker::Circle,
        };
        let img = draw_keypoints(&g, &[(20.0, 15.0, 10.0), (0.0, 0.0, 10.0)], 1.0, red);
        // Radius 5: the points at distance 5 along the axes are red, the centre is not.
        for (x, y) in [(25, 15), (15, 15), (20, 20), (20, 10)] {
            assert_eq!(img.pixel(x, y), [255, 0, 0], "({x}, {y})");
        }
        assert_eq!(img.pixel(20, 15), [100, 100, 100]);
        assert_eq!(img.pixel(23, 15), [100, 100, 100]);
        // The clipped circle at the corner drew inside the image only.
        assert_eq!(img.pixel(5, 0), [255, 0, 0]);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("o.png");
        img.save_png(&p).unwrap();
        let decoder = png::Decoder::new(std::fs::File::open(&p).unwrap());
        let reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), (40, 30));
        assert_eq!(reader.info().color_type, png::ColorType::Rgb);
    }

    #[test]
    fn keypoints_scale_with_the_display() {
        let g = GrayImage::filled(100, 50, 0);
        let green = vo_plot::DetectorStyle {
            colour: [0, 255, 0],
            marker: vo_plot::Marker::Circle,
        };
        let img = draw_keypoints(&g, &[(100.0, 40.0, 8.0)], 0.5, green);
        // Centre (50, 20), radius max(2, 8/2·0.5) = 2.
        assert_eq!(img.pixel(52, 20), [0, 255, 0]);
        assert_eq!(img.pixel(50, 20), [0, 0, 0]);
    }

    #[test]
    fn overlays_use_the_figures_colour_and_marker_of_the_detector() {
        let g = GrayImage::filled(60, 60, 100);
        // GFTT is a square: its corner (r·1.15 at 45°, i.e. ±r·0.81 on each axis) is inked,
        // the circle's point on the axis at the same radius is not.
        let gftt = vo_plot::detector_style("gftt");
        assert_eq!(gftt.marker, vo_plot::Marker::Square);
        let img = draw_keypoints(&g, &[(30.0, 30.0, 20.0)], 1.0, gftt);
        let d = (10.0f64 * 1.15 * std::f64::consts::FRAC_1_SQRT_2).round() as u32;
        assert_eq!(img.pixel(30 + d, 30 + d), gftt.colour);
        assert_eq!(img.pixel(30 + d, 30), gftt.colour, "an edge of the square");
        assert_eq!(img.pixel(40, 30), [100, 100, 100], "no circle at radius 10");
        let fast = vo_plot::detector_style(vo_config::DetectorKind::Fast.name());
        let img = draw_keypoints(&g, &[(30.0, 30.0, 20.0)], 1.0, fast);
        assert_eq!(img.pixel(40, 30), fast.colour);
    }
}
