//! `--viz DIR`: one picture per frame in the layout of the VAMR report's Fig. 6 (the image
//! with its keypoints by state; the triangulated points and the recent trajectory from above;
//! the whole trajectory against the ground truth), and with `--viz-video` an MP4 of them made
//! by ffmpeg. Drawing only reads what the odometry hands out, so no measured figure changes.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use nalgebra::{Point2, Point3};
use vo_dataset::GrayImage;
use vo_geometry::{Pose, StereoRig};
use vo_plot::style::{BLUISH_GREEN, FALLBACK_GREY, ORANGE, SKY_BLUE, VERMILLION};
use vo_plot::{Chart, FramePicture, ImageMarks, SeriesStyle};
use vo_vision::{FrameRecord, FrameView, KeypointState, VisionError};

use crate::exit::bad_input;

/// Frames of trajectory in the local top view.
const RECENT_FRAMES: usize = 20;
/// Points farther ahead than this (m) are left out of the local top view: far stereo points
/// are few and uncertain, and would shrink the near ones to a line.
const LOCAL_DEPTH_M: f64 = 40.0;
/// Frame rate of the video (KITTI's 10 Hz).
const VIDEO_FPS: u32 = 10;
/// The video's name in the pictures' folder.
pub const VIDEO_NAME: &str = "viz.mp4";

/// Writes the pictures of one run into a folder.
pub struct VizWriter {
    dir: PathBuf,
    /// "KITTI 06, ORB detector": the first title line of every picture.
    label: String,
    detector: String,
    ground_truth_xz: Option<Vec<(f64, f64)>>,
    /// Camera positions (x, z) of the frames drawn so far.
    trajectory: Vec<(f64, f64)>,
    written: usize,
}

impl VizWriter {
    /// A writer into `dir` (created if missing); an error names the folder when it cannot be
    /// created or written to. `video`: ffmpeg must be found now, not after the run.
    pub fn create(
        dir: &Path,
        label: String,
        detector: &str,
        ground_truth: Option<&[Pose]>,
        video: bool,
    ) -> anyhow::Result<Self> {
        if video {
            ffmpeg_version().map_err(bad_input)?;
        }
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--viz {}: cannot create the folder", dir.display()))
            .map_err(bad_input)?;
        vo_dataset::check_writable(dir)
            .with_context(|| format!("--viz {}: cannot write into the folder", dir.display()))
            .map_err(bad_input)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            label,
            detector: detector.to_string(),
            ground_truth_xz: ground_truth.map(|gt| gt.iter().map(position_xz).collect()),
            trajectory: Vec::new(),
            written: 0,
        })
    }

    /// Pictures written so far.
    pub fn written(&self) -> usize {
        self.written
    }

    /// The picture of a stereo frame: keypoints by state on the left image, the frame's
    /// points and the recent trajectory from above, the whole trajectory. Poses are drawn as
    /// camera-0 positions, as the trajectory file and the ground truth are.
    pub fn stereo_frame(
        &mut self,
        rig: &StereoRig,
        image: &GrayImage,
        record: &FrameRecord,
        view: &FrameView,
    ) -> Result<(), VisionError> {
        let left_to_cam0 = rig.left_to_cam0();
        let pose_cam0 = left_to_cam0 * view.pose * left_to_cam0.inverse();
        self.trajectory.push(position_xz(&pose_cam0));
        let mut by_state: [Vec<(f64, f64)>; 3] = Default::default();
        for (px, state) in &view.keypoints {
            let slot = match state {
                KeypointState::Unmatched => continue,
                KeypointState::StereoMatched => 0,
                KeypointState::TemporalInlier => 1,
                KeypointState::TemporalOutlier => 2,
            };
            by_state[slot].push((px.x, px.y));
        }
        let [stereo, inliers, outliers] = by_state;
        let unmatched = view.keypoints.len() - stereo.len() - inliers.len() - outliers.len();
        let marker = vo_plot::detector_style(&self.detector).marker;
        let marks = vec![
            marks("stereo-matched, new", SKY_BLUE, marker, 2.0, stereo),
            marks("temporal inliers", BLUISH_GREEN, marker, 3.0, inliers),
            marks("temporal outliers", VERMILLION, marker, 3.0, outliers),
        ];
        let world_points: Vec<Point3<f64>> = view
            .points_camera
            .iter()
            .filter(|p| p.z > 0.0 && p.z <= LOCAL_DEPTH_M)
            .map(|p| left_to_cam0 * (view.pose * p))
            .collect();
        let status = match &record.status {
            vo_vision::FrameStatus::Lost { cause, .. } => format!("lost ({})", cause.name()),
            vo_vision::FrameStatus::Initial => "initial".into(),
            vo_vision::FrameStatus::Ok => "tracked".into(),
        };
        let title = format!(
            "{}\nframe {}: {status}, {} keypoints ({unmatched} unmatched, not drawn), {} stereo \
             matches, {} temporal matches, {} PnP inliers",
            self.label,
            record.frame,
            record.keypoints_left,
            record.stereo_matches,
            record.temporal_matches,
            record.pnp_inliers
        );
        self.write(record.frame, &title, image, marks, &world_points, true)
    }

    /// The picture of a monocular frame: tracked landmarks, the frame's new landmarks and the
    /// candidates on the image; the landmarks and recent trajectory from above; the whole
    /// trajectory (against the ground truth when the run has its scale).
    pub fn mono_frame(
        &mut self,
        image: &GrayImage,
        record: &vo_mono::MonoFrameRecord,
        vo: &vo_mono::MonoOdometry,
        metric: bool,
    ) -> Result<(), VisionError> {
        let pose = vo.poses().last().copied().unwrap_or_else(Pose::identity);
        self.trajectory.push(position_xz(&pose));
        let landmarks: Vec<(Point2<f64>, Point3<f64>)> = vo.landmarks().collect();
        let new_from = landmarks.len().saturating_sub(record.new_landmarks);
        let pixels = |r: &[(Point2<f64>, Point3<f64>)]| r.iter().map(|(p, _)| (p.x, p.y)).collect();
        let marker = vo_plot::detector_style("sift").marker;
        let marks = vec![
            marks(
                "tracked landmarks",
                BLUISH_GREEN,
                marker,
                3.0,
                pixels(&landmarks[..new_from]),
            ),
            marks(
                "new landmarks",
                ORANGE,
                marker,
                3.0,
                pixels(&landmarks[new_from..]),
            ),
            marks(
                "candidates",
                SKY_BLUE,
                marker,
                2.0,
                vo.candidates().map(|p| (p.x, p.y)).collect(),
            ),
        ];
        let camera_from_world = pose.inverse();
        let world_points: Vec<Point3<f64>> = landmarks
            .iter()
            .map(|(_, w)| *w)
            .filter(|w| (camera_from_world * w).z > 0.0)
            .collect();
        let title = format!(
            "{}\nframe {}: {}, {} landmarks ({} new), {} candidates, {} PnP inliers",
            self.label,
            record.frame,
            mono_status(&record.status),
            record.landmarks,
            record.new_landmarks,
            record.candidates,
            record.pnp_inliers
        );
        self.write(record.frame, &title, image, marks, &world_points, metric)
    }

    fn write(
        &mut self,
        frame: usize,
        title: &str,
        image: &GrayImage,
        marks: Vec<ImageMarks>,
        world_points: &[Point3<f64>],
        metric: bool,
    ) -> Result<(), VisionError> {
        let unit = if metric { "m" } else { "first baseline = 1" };
        let detector = self.detector.to_uppercase();
        let recent = &self.trajectory[self.trajectory.len().saturating_sub(RECENT_FRAMES)..];
        let local = Chart::new(
            format!("Local: points and the last {RECENT_FRAMES} frames (from above)"),
            format!("x ({unit})"),
            format!("z ({unit})"),
        )
        .equal_aspect()
        .marker_radius(1.5)
        .series(
            "points",
            world_points.iter().map(|p| (p.x, p.z)).collect(),
            SeriesStyle {
                colour: FALLBACK_GREY,
                dash: None,
                marker: Some(vo_plot::Marker::Circle),
                width: 1.0,
            },
        )
        .detector(
            &self.detector,
            format!("{detector} trajectory"),
            recent.to_vec(),
        );
        let mut global = Chart::new(
            "Whole trajectory (from above)",
            format!("x ({unit})"),
            format!("z ({unit})"),
        )
        .equal_aspect();
        if let Some(gt) = &self.ground_truth_xz {
            global = global.ground_truth(gt.clone());
        }
        let global = global.detector(&self.detector, detector, self.trajectory.clone());
        let picture = FramePicture {
            title: title.to_string(),
            image,
            marks,
            charts: vec![local, global],
        };
        let png = picture.render_png().map_err(|e| VisionError::Viewer {
            frame,
            source: e.into(),
        })?;
        let path = self.dir.join(format!("frame_{frame:06}.png"));
        vo_dataset::write_atomic(&path, &png).map_err(|e| VisionError::Viewer {
            frame,
            source: e.into(),
        })?;
        self.written += 1;
        Ok(())
    }

    /// Encodes the pictures as H.264 in `DIR/viz.mp4` (atomically); returns its path.
    pub fn write_video(&self) -> anyhow::Result<PathBuf> {
        let out = self.dir.join(VIDEO_NAME);
        let partial = self
            .dir
            .join(format!(".{VIDEO_NAME}.partial-{}", std::process::id()));
        let pattern = self.dir.join("frame_*.png");
        let result = Command::new("ffmpeg")
            .args(["-y", "-loglevel", "error", "-framerate"])
            .arg(VIDEO_FPS.to_string())
            .args(["-pattern_type", "glob", "-i"])
            .arg(&pattern)
            // H.264 in yuv420p needs even sides; the pictures may have odd ones.
            .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white"])
            .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-f", "mp4"])
            .arg(&partial)
            .output();
        let output = match result {
            Ok(o) => o,
            Err(e) => return Err(no_ffmpeg(e)),
        };
        if !output.status.success() {
            let _ = std::fs::remove_file(&partial);
            anyhow::bail!(
                "ffmpeg failed to encode {} ({}): {}",
                pattern.display(),
                output.status,
                String::from_utf8_lossy(&output.stderr).trim()
            );
        }
        std::fs::rename(&partial, &out)
            .with_context(|| format!("moving the video to {}", out.display()))?;
        Ok(out)
    }
}

fn marks(
    name: &str,
    colour: vo_plot::Rgb,
    marker: vo_plot::Marker,
    radius: f64,
    points: Vec<(f64, f64)>,
) -> ImageMarks {
    ImageMarks {
        name: name.to_string(),
        colour,
        marker,
        radius,
        points,
    }
}

fn position_xz(p: &Pose) -> (f64, f64) {
    (p.translation.vector.x, p.translation.vector.z)
}

fn mono_status(s: &vo_mono::MonoStatus) -> String {
    match s {
        vo_mono::MonoStatus::Bootstrap { stage, .. } => format!("bootstrap ({stage})"),
        vo_mono::MonoStatus::Ok => "tracked".into(),
        vo_mono::MonoStatus::Lost { .. } => "lost".into(),
    }
}

fn no_ffmpeg(e: std::io::Error) -> anyhow::Error {
    anyhow::anyhow!(
        "--viz-video needs ffmpeg on PATH (Debian/Ubuntu: `apt-get install ffmpeg`, the \
         package `ffmpeg`): {e}"
    )
}

/// ffmpeg's first version line, or why it cannot be run.
fn ffmpeg_version() -> anyhow::Result<String> {
    let output = Command::new("ffmpeg")
        .arg("-version")
        .output()
        .map_err(no_ffmpeg)?;
    if !output.status.success() {
        anyhow::bail!(
            "--viz-video: `ffmpeg -version` failed ({}); install Debian's package `ffmpeg`",
            output.status
        );
    }
    Ok(String::from_utf8_lossy(&output.stdout)
        .lines()
        .next()
        .unwrap_or("")
        .to_string())
}
