//! Synthetic stereo street sequences with exact ground truth, written in the KITTI odometry
//! layout so every reader of real data reads them unchanged.
//!
//! - The world ([`World`]): streets laid along a [`Route`] (straights, 90° turns at
//!   intersections with cross streets, a gentle curve), a textured ground (asphalt, markings,
//!   manholes, curbs, paved sidewalks, verges), façades with windows, shops and doors, trees,
//!   street lights and parked cars; everything an upright box on a flat ground.
//! - The camera: a level stereo rig driven along the route at a realistic speed profile
//!   (KITTI's rig by default), so the pose at every frame is known exactly.
//! - Realism knobs: supersampling, sensor noise, exposure changes and moving cars (whose
//!   motion is not in the ground truth), all deterministic under the seed.
//!
//! Entry points: [`write_sequence`] (a whole sequence on disk), [`Scene`] with
//! [`render_frame`] / [`render_view`] (images in memory, for tests).

#![warn(missing_docs)]

mod camera;
pub mod highway;
mod noise;
mod render;
pub mod route;
pub mod world;

use std::path::{Path, PathBuf};
use std::time::Instant;

use vo_dataset::{
    encode_gray_png, encode_rgb_png, write_atomic, CameraPair, DatasetError, GrayImage,
};
use vo_geometry::{pose_to_row_major_3x4, Pose, StereoRig};

pub use camera::{
    CameraConfig, KITTI_BASELINE_M, KITTI_CAMERA_HEIGHT_M, KITTI_COLOUR_BASELINE_M,
    KITTI_COLOUR_LEFT_OFFSET_M, KITTI_CX_PX, KITTI_CY_PX, KITTI_FOCAL_PX, KITTI_FRAME_RATE_HZ,
    KITTI_HEIGHT, KITTI_WIDTH,
};
pub use route::{Drive, DrivingLimits, GroundPose, Route};
pub use world::{Material, RoadProfile, SceneBox, World, VIEW_RANGE_M};

use noise::{hash3, unit};
use render::{render_camera, Finish, Surroundings};
use world::{car_box, LANE_OFFSET_M};

/// Top speed on the town routes' straights: below the 15 m/s of KITTI's fastest urban drives.
pub const DEFAULT_MAX_SPEED: f64 = route::TOWN_MAX_SPEED;
pub use route::HIGHWAY_MAX_SPEED;
/// Lateral acceleration a driver accepts in a turn (m/s²): 4.5 m/s through a 10 m corner.
const MAX_LATERAL_ACCEL: f64 = 2.0;
/// Comfortable acceleration and braking (m/s²).
const MAX_ACCEL: f64 = 1.5;
const MAX_DECEL: f64 = 2.0;
/// Gray-level noise of a good machine-vision sensor in daylight, 8-bit.
pub const DEFAULT_NOISE_SIGMA: f64 = 2.0;
/// Slow exposure drift: ±8 % gain (auto-exposure breathing under changing light).
pub const DEFAULT_EXPOSURE_VARIATION: f64 = 0.08;

/// A rectification error of the rendered rig that the calibration written does not know of
/// (`calib.txt` stays the nominal rig, as a real calibration file would). `Default`: none.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RigError {
    /// The right camera's principal point is `cx + disparity_offset_px`: every right-image
    /// column reads this much larger, so measured disparities are this much smaller than the
    /// nominal rig's (px). The odometry's learnt offset should converge to this value.
    pub disparity_offset_px: f64,
    /// The right camera's principal point is `cy + vertical_misalignment_px` (px).
    pub vertical_misalignment_px: f64,
    /// The right camera sits at `baseline · (1 + baseline_scale_error)` (fraction).
    pub baseline_scale_error: f64,
}

impl RigError {
    /// Whether the rendered rig is the nominal one.
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// The right camera as rendered, from the nominal rig.
    pub fn right_camera(&self, nominal: &CameraConfig) -> CameraConfig {
        CameraConfig {
            cx: nominal.cx + self.disparity_offset_px,
            cy: nominal.cy + self.vertical_misalignment_px,
            baseline: nominal.baseline * (1.0 + self.baseline_scale_error),
            ..*nominal
        }
    }
}

/// Everything that determines a synthetic sequence. `Default` is KITTI-like: the KITTI rig,
/// the ~2 km loop driven at up to 14 m/s, one sample per pixel, noise σ = 2, ±8 % exposure
/// drift, no sudden exposure steps, no moving objects.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    /// Number of frames. `None`: the route once (a loop: one lap). Fewer truncates; more is
    /// allowed for the loop only (it is driven again).
    pub frames: Option<usize>,
    /// Seed of every hashed value (textures, placement, noise, traffic).
    pub seed: u64,
    /// The route driven.
    pub route: Route,
    /// The stereo rig.
    pub camera: CameraConfig,
    /// Top speed (m/s); turns are slower (lateral acceleration ≤ 2 m/s²). `None`: the route's
    /// own ([`Route::default_max_speed`]: 14 m/s in town, 27 m/s on the highway).
    pub max_speed: Option<f64>,
    /// Samples per pixel along each axis (1: one sample; 2: 2×2 …), 1 … 8.
    pub supersampling: u32,
    /// Gaussian sensor noise, σ in gray levels (0: none).
    pub noise_sigma: f64,
    /// Amplitude of the slow exposure drift, as a fraction of the gain (0: constant).
    pub exposure_variation: f64,
    /// Sudden exposure changes (±15–30 %, as when driving into shade), recovering in ~1.5 s.
    pub exposure_steps: bool,
    /// Cars driving ahead, oncoming and crossing at intersections.
    pub moving_objects: bool,
    /// A rectification error of the rendered right camera (not in `calib.txt`).
    pub rig_error: RigError,
    /// The pair rendered. `Gray`: cameras 0 and 1 (`image_0`/`image_1`, P0/P1), gray sensors.
    /// `Colour`: cameras 2 and 3 (`image_2`/`image_3` as RGB PNGs, P0–P3), KITTI's colour rig
    /// ([`KITTI_COLOUR_LEFT_OFFSET_M`], [`KITTI_COLOUR_BASELINE_M`]) with the same intrinsics,
    /// through a colour sensor: the scene in colour, an RGGB Bayer mosaic with the noise per
    /// photosite, bilinear demosaicing; the reader's BT.601 luma makes it gray. The poses stay
    /// camera 0's.
    pub pair: CameraPair,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            frames: None,
            seed: 0,
            route: Route::Loop,
            camera: CameraConfig::default(),
            max_speed: None,
            supersampling: 1,
            noise_sigma: DEFAULT_NOISE_SIGMA,
            exposure_variation: DEFAULT_EXPOSURE_VARIATION,
            exposure_steps: false,
            moving_objects: false,
            rig_error: RigError::default(),
            pair: CameraPair::Gray,
        }
    }
}

/// Why a sequence could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The configuration is not usable (a user input error).
    #[error("{0}")]
    Config(String),
    /// Writing the sequence failed.
    #[error(transparent)]
    Write(#[from] DatasetError),
}

impl SynthConfig {
    /// Checks every field; the message names the field and the allowed range.
    pub fn validate(&self) -> Result<(), SynthError> {
        let bad = |m: String| Err(SynthError::Config(m));
        let c = &self.camera;
        if c.width < 16 || c.height < 16 || c.width > 16384 || c.height > 16384 {
            return bad(format!(
                "image size {}x{} is outside 16 … 16384 pixels",
                c.width, c.height
            ));
        }
        for (name, v) in [
            ("fx", c.fx),
            ("fy", c.fy),
            ("baseline", c.baseline),
            ("camera height", c.height_above_road),
            ("frame rate", c.frame_rate_hz),
            ("max speed", self.top_speed()),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} must be a positive number, got {v}"));
            }
        }
        if !(c.cx.is_finite() && c.cy.is_finite()) {
            return bad("principal point must be finite".into());
        }
        if self.top_speed() > 40.0 {
            return bad(format!(
                "max speed {} m/s is beyond a street (≤ 40)",
                self.top_speed()
            ));
        }
        if c.height_above_road > 10.0 {
            return bad(format!(
                "camera height {} m is above the façades' ground floor (≤ 10 m)",
                c.height_above_road
            ));
        }
        if !(1..=8).contains(&self.supersampling) {
            return bad(format!(
                "supersampling must be 1 … 8, got {}",
                self.supersampling
            ));
        }
        if !(self.noise_sigma.is_finite() && (0.0..=64.0).contains(&self.noise_sigma)) {
            return bad(format!(
                "noise sigma must be 0 … 64 gray levels, got {}",
                self.noise_sigma
            ));
        }
        if !(self.exposure_variation.is_finite() && (0.0..=0.9).contains(&self.exposure_variation))
        {
            return bad(format!(
                "exposure variation must be 0 … 0.9, got {}",
                self.exposure_variation
            ));
        }
        if self.frames == Some(0) {
            return bad("frames must be at least 1".into());
        }
        let e = &self.rig_error;
        for (name, v, limit) in [
            ("disparity offset (px)", e.disparity_offset_px, 5.0),
            (
                "vertical misalignment (px)",
                e.vertical_misalignment_px,
                5.0,
            ),
            ("baseline scale error", e.baseline_scale_error, 0.2),
        ] {
            if !(v.is_finite() && v.abs() <= limit) {
                return bad(format!("{name} must be within ±{limit}, got {v}"));
            }
        }
        Ok(())
    }

    /// The rendered pair's nominal camera: the configured one, at the colour rig's baseline
    /// for the colour pair.
    fn nominal_pair_camera(&self) -> CameraConfig {
        match self.pair {
            CameraPair::Gray => self.camera,
            CameraPair::Colour => CameraConfig {
                baseline: KITTI_COLOUR_BASELINE_M,
                ..self.camera
            },
        }
    }

    /// Where the rendered pair's left camera sits along camera 0's x axis (metres).
    fn pair_left_offset_m(&self) -> f64 {
        match self.pair {
            CameraPair::Gray => 0.0,
            CameraPair::Colour => KITTI_COLOUR_LEFT_OFFSET_M,
        }
    }

    /// The top speed driven: the configured one, or the route's own.
    pub fn top_speed(&self) -> f64 {
        self.max_speed
            .unwrap_or_else(|| self.route.default_max_speed())
    }

    fn limits(&self) -> DrivingLimits {
        DrivingLimits {
            max_speed: self.top_speed(),
            max_lateral_accel: MAX_LATERAL_ACCEL,
            max_accel: MAX_ACCEL,
            max_decel: MAX_DECEL,
        }
    }
}

/// A route, its world and its timing: what renders a frame.
#[derive(Debug, Clone)]
pub struct Scene {
    config: SynthConfig,
    drive: Drive,
    world: World,
    frames: usize,
}

impl Scene {
    /// The street world of the configured route.
    pub fn new(config: &SynthConfig) -> Result<Self, SynthError> {
        config.validate()?;
        let drive = Drive::new(config.route, &config.limits());
        let world = World::along_route(&drive, config.seed);
        Self::build(config, drive, world)
    }

    /// The configured route's drive, in a world of your own (e.g. [`World::empty`] plus test
    /// markers).
    pub fn with_world(config: &SynthConfig, world: World) -> Result<Self, SynthError> {
        config.validate()?;
        let drive = Drive::new(config.route, &config.limits());
        Self::build(config, drive, world)
    }

    fn build(config: &SynthConfig, drive: Drive, world: World) -> Result<Self, SynthError> {
        let natural = drive.natural_frames(config.camera.frame_rate_hz).max(1);
        let frames = match config.frames {
            None => natural,
            Some(n) if n <= natural || config.route.is_closed() => n,
            Some(n) => {
                return Err(SynthError::Config(format!(
                    "route {} has {natural} frames at {} Hz; {n} requested (only the loop \
                     can be driven again)",
                    config.route, config.camera.frame_rate_hz
                )))
            }
        };
        Ok(Self {
            config: config.clone(),
            drive,
            world,
            frames,
        })
    }

    /// The configuration the scene was built from.
    pub fn config(&self) -> &SynthConfig {
        &self.config
    }

    /// The route and the speed profile along it.
    pub fn drive(&self) -> &Drive {
        &self.drive
    }

    /// The static world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The static world, for tests that place objects of their own.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Number of frames of the sequence.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Time of a frame (seconds from the first).
    pub fn time(&self, frame: usize) -> f64 {
        frame as f64 / self.config.camera.frame_rate_hz
    }

    /// The camera's ground pose at a frame.
    pub fn ground_pose(&self, frame: usize) -> GroundPose {
        self.drive.ground_at(self.time(frame))
    }

    /// The exact camera-0 (left camera) pose `T_w_c` of a frame; frame 0 is the identity.
    pub fn pose(&self, frame: usize) -> Pose {
        self.ground_pose(frame).camera_pose()
    }

    /// All ground-truth poses.
    pub fn poses(&self) -> Vec<Pose> {
        (0..self.frames).map(|k| self.pose(k)).collect()
    }

    /// The nominal rig of the rendered pair, as the reader gets it from `calib.txt`.
    pub fn rig(&self) -> StereoRig {
        let nominal = self.config.nominal_pair_camera();
        StereoRig {
            left_offset_in_cam0: [self.config.pair_left_offset_m(), 0.0, 0.0],
            ..nominal.rig()
        }
    }

    /// Distance driven by a frame (metres).
    pub fn distance(&self, frame: usize) -> f64 {
        self.drive.distance_at(self.time(frame))
    }

    /// The exposure gain at time `t`: a slow drift of two incommensurate periods, and (when
    /// enabled) sudden steps that decay as auto-exposure catches up.
    pub fn exposure_gain(&self, t: f64) -> f64 {
        /// Periods of the drift (s): incommensurate, so the pattern does not repeat visibly.
        const DRIFT_PERIODS_S: [f64; 2] = [23.0, 7.7];
        /// At most one step per window of this length (s), in half of the windows.
        const STEP_WINDOW_S: f64 = 25.0;
        /// Auto-exposure recovers with this time constant (s).
        const STEP_RECOVERY_S: f64 = 1.5;
        let seed = self.config.seed ^ 0xe7905;
        let phase = |k: i64| 2.0 * std::f64::consts::PI * unit(hash3(seed, k, 0, 0));
        let tau = 2.0 * std::f64::consts::PI;
        let drift = 0.6 * (tau * t / DRIFT_PERIODS_S[0] + phase(1)).sin()
            + 0.4 * (tau * t / DRIFT_PERIODS_S[1] + phase(2)).sin();
        let mut log_gain = self.config.exposure_variation * drift;
        if self.config.exposure_steps {
            let window = (t / STEP_WINDOW_S).floor() as i64;
            for w in [window - 1, window] {
                let h = hash3(seed, w, 1, 0);
                if unit(h) >= 0.5 {
                    continue;
                }
                let at = (w as f64 + unit(noise::mix64(h))) * STEP_WINDOW_S;
                if t >= at {
                    let r = unit(noise::mix64(h ^ 0x51));
                    let magnitude = (0.15 + 0.15 * r) * if h & 1 == 0 { 1.0 } else { -1.0 };
                    log_gain += magnitude * (-(t - at) / STEP_RECOVERY_S).exp();
                }
            }
        }
        log_gain.exp()
    }

    /// The moving cars at time `t` (empty when moving objects are off): in town one driving
    /// ahead in the camera's lane, oncoming traffic, and cars crossing at intersections; on the
    /// highway overtaking and oncoming traffic ([`highway::traffic`]).
    pub fn moving_boxes(&self, t: f64) -> Vec<SceneBox> {
        if !self.config.moving_objects {
            return Vec::new();
        }
        if self.config.route.is_highway() {
            return highway::traffic(&self.drive, self.config.seed, self.time(self.frames), t);
        }
        /// Oncoming cars: this far apart along the route, at this speed.
        const ONCOMING_SPACING_M: f64 = 70.0;
        const ONCOMING_SPEED: f64 = 10.0;
        /// Crossing cars' speed and how long before the camera reaches the crossing they
        /// pass it (far enough ahead that they never meet the camera).
        const CROSSING_SPEED: f64 = 9.0;
        const CROSSING_LEAD_S: f64 = 3.5;
        const CROSSING_HALF_RUN_M: f64 = 60.0;
        let seed = self.config.seed ^ 0xca75;
        let path_len = self.drive.path.length();
        let closed = self.config.route.is_closed();
        let cam_s = self.drive.distance_at(t);
        let mut out = Vec::new();
        let place = |s: f64| -> Option<GroundPose> {
            if !closed && !(0.0..=path_len).contains(&s) {
                return None;
            }
            Some(self.drive.ground_at_distance(s))
        };
        // The car ahead keeps a gap of 12 … 28 m.
        let gap = 20.0 + 8.0 * (t * 2.0 * std::f64::consts::PI / 40.0 + 1.0).sin();
        if let Some(g) = place(cam_s + gap) {
            out.push(car_box(
                g.x,
                g.z,
                g.heading,
                4.4,
                hash3(seed, 1, 0, 0),
                true,
            ));
        }
        // Oncoming cars in the other lane.
        let span = path_len + ONCOMING_SPEED * self.time(self.frames);
        let count = (span / ONCOMING_SPACING_M).ceil() as i64 + 1;
        for j in 0..count {
            let s = j as f64 * ONCOMING_SPACING_M + 30.0 - ONCOMING_SPEED * t;
            let s = if closed { s.rem_euclid(path_len) } else { s };
            let ahead = if closed {
                (s - cam_s.rem_euclid(path_len)).rem_euclid(path_len)
            } else {
                s - cam_s
            };
            if !((2.0..VIEW_RANGE_M).contains(&ahead) || closed && ahead > path_len - 20.0) {
                continue;
            }
            if let Some(g) = place(s) {
                let (x, z) = g.offset(-2.0 * LANE_OFFSET_M);
                let length = 3.9 + unit(hash3(seed, 2, j, 0));
                let heading = g.heading + std::f64::consts::PI;
                out.push(car_box(x, z, heading, length, hash3(seed, 2, j, 1), true));
            }
        }
        // Crossing cars.
        let lap = self.drive.profile.duration();
        for (k, c) in self.world.crossings.iter().enumerate() {
            let t_pass = self.drive.profile.time_at_distance(c.route_distance) - CROSSING_LEAD_S;
            let laps: &[f64] = if closed { &[0.0, 1.0] } else { &[0.0] };
            let lap_index = if closed && lap > 0.0 {
                (t / lap).floor()
            } else {
                0.0
            };
            for extra in laps {
                let t_lap = t_pass + (lap_index + extra) * lap;
                let along = CROSSING_SPEED * (t - t_lap);
                if along.abs() > CROSSING_HALF_RUN_M {
                    continue;
                }
                // Every other crossing car comes from the other side.
                let reverse = hash3(seed, 3, k as i64, 0) & 1 == 1;
                let heading = c.heading + if reverse { 0.0 } else { std::f64::consts::PI };
                let g = GroundPose {
                    x: c.x,
                    z: c.z,
                    heading,
                };
                let (fx, fz) = g.forward();
                let (rx, rz) = g.right();
                let (x, z) = (
                    c.x + along * fx + LANE_OFFSET_M * rx,
                    c.z + along * fz + LANE_OFFSET_M * rz,
                );
                out.push(car_box(
                    x,
                    z,
                    heading,
                    4.5,
                    hash3(seed, 3, k as i64, 1),
                    true,
                ));
            }
        }
        out
    }
}

/// One rendered stereo pair and the masks of the pixels that saw a moving object.
#[derive(Debug, Clone)]
pub struct RenderedPair {
    /// Gray; from the colour pair, the demosaiced images as the reader makes them gray.
    pub left: GrayImage,
    /// The right image, as `left`.
    pub right: GrayImage,
    /// The colour pair's demosaiced 8-bit RGB (interleaved); `None` for the gray pair.
    pub left_rgb: Option<Vec<u8>>,
    /// The right camera's, as `left_rgb`.
    pub right_rgb: Option<Vec<u8>>,
    /// Per pixel of the left image (row-major): whether it saw a moving object.
    pub left_moving: Vec<bool>,
    /// Per pixel of the right image: whether it saw a moving object.
    pub right_moving: Vec<bool>,
}

/// Renders a frame of the scene's sequence: the camera at its exact pose, the moving objects
/// at the frame's time, the frame's exposure and noise.
pub fn render_frame(scene: &Scene, frame: usize) -> RenderedPair {
    render_view(scene, &scene.ground_pose(frame), scene.time(frame), frame)
}

/// Renders the left camera at `eye` (level, at the configured height) and the right camera
/// `baseline` metres to its right, at time `time` (moving objects, exposure); `frame` seeds
/// the sensor noise.
pub fn render_view(scene: &Scene, eye: &GroundPose, time: f64, frame: usize) -> RenderedPair {
    let config = &scene.config;
    let moving = scene.moving_boxes(time);
    let surroundings = Surroundings::near(
        eye.x,
        eye.z,
        scene.world.boxes.iter().chain(moving.iter()),
        scene.world.roads(),
        scene.world.road_grid(),
        config.seed,
    )
    .in_world(scene.world.profile, scene.world.hills);
    let gain = scene.exposure_gain(time);
    let colour = config.pair == CameraPair::Colour;
    let (left_index, _) = config.pair.camera_indices();
    let finish = |camera: i64| Finish {
        supersampling: config.supersampling,
        gain,
        noise_sigma: config.noise_sigma,
        noise_seed: hash3(config.seed ^ 0x5e05, frame as i64, camera, 0),
        colour,
    };
    let beside = |lateral: f64| {
        let (x, z) = eye.offset(lateral);
        GroundPose {
            x,
            z,
            heading: eye.heading,
        }
    };
    let left_offset = config.pair_left_offset_m();
    let left_eye = beside(left_offset);
    // The right camera as built, which the nominal calibration does not describe exactly.
    let nominal = config.nominal_pair_camera();
    let right_camera = config.rig_error.right_camera(&nominal);
    let right_eye = beside(left_offset + right_camera.baseline);
    let (left, right) = rayon::join(
        || {
            render_camera(
                &left_eye,
                &nominal,
                &surroundings,
                &finish(left_index as i64),
            )
        },
        || {
            render_camera(
                &right_eye,
                &right_camera,
                &surroundings,
                &finish(left_index as i64 + 1),
            )
        },
    );
    RenderedPair {
        left: left.image,
        right: right.image,
        left_rgb: left.rgb,
        right_rgb: right.rgb,
        left_moving: left.moving,
        right_moving: right.moving,
    }
}

/// What [`write_sequence`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthSummary {
    /// Frames written.
    pub frames: usize,
    /// Distance the camera drove from the first to the last frame (metres).
    pub route_length_m: f64,
    /// Duration of the sequence (seconds of recorded time).
    pub duration_s: f64,
    /// Wall-clock time to render and write (seconds).
    pub seconds: f64,
    /// Stereo pairs rendered and written per wall-clock second.
    pub pairs_per_second: f64,
    /// `DIR/sequences/NN`.
    pub sequence_dir: PathBuf,
    /// `DIR/poses/NN.txt`.
    pub poses_path: PathBuf,
}

/// Writes a sequence in the KITTI layout under `out_dir`:
/// `sequences/NN/{image_0,image_1}/NNNNNN.png`, `sequences/NN/calib.txt`, `times.txt`, and
/// `poses/NN.txt` (camera-0 poses, the first the identity). Every file is written atomically;
/// frames are rendered a few at a time, so memory stays bounded however long the sequence.
pub fn write_sequence(
    config: &SynthConfig,
    out_dir: &Path,
    sequence: &str,
) -> Result<SynthSummary, SynthError> {
    write_sequence_with_progress(config, out_dir, sequence, &mut |_, _| {})
}

/// [`write_sequence`], calling `progress(frames_done, frames_total)` as frames are written.
pub fn write_sequence_with_progress(
    config: &SynthConfig,
    out_dir: &Path,
    sequence: &str,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<SynthSummary, SynthError> {
    if sequence.is_empty()
        || !sequence
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(SynthError::Config(format!(
            "sequence name {sequence:?} must be letters, digits, '-' or '_' (e.g. 00)"
        )));
    }
    let started = Instant::now();
    let scene = Scene::new(config)?;
    let seq_dir = out_dir.join("sequences").join(sequence);
    let (left_index, right_index) = config.pair.camera_indices();
    let dirs = [
        seq_dir.join(format!("image_{left_index}")),
        seq_dir.join(format!("image_{right_index}")),
        out_dir.join("poses"),
    ];
    for dir in &dirs {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::Io {
            path: dir.clone(),
            error: e,
        })?;
    }
    write_atomic(
        &seq_dir.join("calib.txt"),
        calib_text(&config.camera, config.pair).as_bytes(),
    )?;
    let total = scene.frames();
    write_frames(&scene, [&dirs[0], &dirs[1]], progress)?;
    let times: String = (0..total)
        .map(|k| format!("{:.6e}\n", scene.time(k)))
        .collect();
    write_atomic(&seq_dir.join("times.txt"), times.as_bytes())?;
    let poses_path = out_dir.join("poses").join(format!("{sequence}.txt"));
    write_atomic(&poses_path, poses_text(&scene.poses()).as_bytes())?;
    let seconds = started.elapsed().as_secs_f64();
    Ok(SynthSummary {
        frames: total,
        route_length_m: scene.distance(total - 1),
        duration_s: scene.time(total - 1),
        seconds,
        pairs_per_second: total as f64 / seconds.max(1e-9),
        sequence_dir: seq_dir,
        poses_path,
    })
}

/// One encoded stereo pair on its way to the disk.
struct EncodedPair {
    frame: usize,
    left: Vec<u8>,
    right: Vec<u8>,
}

/// Renders and PNG-encodes one frame; the encoded left and right images.
fn encode_frame(scene: &Scene, k: usize, dirs: [&Path; 2]) -> Result<EncodedPair, DatasetError> {
    let pair = render_frame(scene, k);
    let encode = |dir: &Path, gray: &GrayImage, rgb: &Option<Vec<u8>>| {
        let path = dir.join(frame_file_name(k));
        match rgb {
            Some(rgb) => encode_rgb_png(&path, gray.width, gray.height, rgb),
            None => encode_gray_png(&path, gray),
        }
    };
    let (left, right) = rayon::join(
        || encode(dirs[0], &pair.left, &pair.left_rgb),
        || encode(dirs[1], &pair.right, &pair.right_rgb),
    );
    Ok(EncodedPair {
        frame: k,
        left: left?,
        right: right?,
    })
}

fn frame_file_name(k: usize) -> String {
    format!("{k:06}.png")
}

fn write_pair(pair: &EncodedPair, dirs: [&Path; 2]) -> Result<(), DatasetError> {
    let name = frame_file_name(pair.frame);
    write_atomic(&dirs[0].join(&name), &pair.left)?;
    write_atomic(&dirs[1].join(&name), &pair.right)
}

/// Renders and PNG-encodes every frame on the rayon pool while the calling thread writes the
/// files and reports progress. Each file write waits for an fsync (milliseconds): on the
/// render threads that idled a core; here it overlaps the rendering. Workers take frames in
/// order, one at a time, so memory stays bounded and the files appear roughly in order;
/// a bounded queue holds the few encoded pairs waiting for the disk.
fn write_frames(
    scene: &Scene,
    dirs: [&Path; 2],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(), SynthError> {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::sync::{mpsc, Mutex};

    let total = scene.frames();
    progress(0, total);
    if rayon::current_thread_index().is_some() {
        // Called on a pool's worker (e.g. inside `ThreadPool::install`): blocked on the disk
        // queue it could starve the renderers, so one frame at a time (each in parallel).
        for k in 0..total {
            write_pair(&encode_frame(scene, k, dirs)?, dirs)?;
            progress(k + 1, total);
        }
        return Ok(());
    }
    let workers = rayon::current_num_threads().max(1);
    let next_frame = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let render_error: Mutex<Option<DatasetError>> = Mutex::new(None);
    let (sender, receiver) = mpsc::sync_channel::<EncodedPair>(2 * workers);
    let render_worker = |sender: mpsc::SyncSender<EncodedPair>| loop {
        let k = next_frame.fetch_add(1, Ordering::Relaxed);
        if k >= total || stop.load(Ordering::Relaxed) {
            return;
        }
        let encoded = match encode_frame(scene, k, dirs) {
            Ok(encoded) => encoded,
            Err(e) => {
                stop.store(true, Ordering::Relaxed);
                render_error
                    .lock()
                    .unwrap_or_else(|poisoned| poisoned.into_inner())
                    .get_or_insert(e);
                return;
            }
        };
        // The receiver is gone only when writing failed; that error is reported.
        if sender.send(encoded).is_err() {
            return;
        }
    };
    let write_result = std::thread::scope(|threads| {
        threads.spawn(|| {
            rayon::scope(|workers_scope| {
                for _ in 0..workers {
                    let sender = sender.clone();
                    workers_scope.spawn(|_| render_worker(sender));
                }
            });
            // The last sender goes here, so the writer's loop ends once every pair is in.
            drop(sender);
        });
        // Owned here, so that returning early drops it and unblocks waiting workers.
        let receiver = receiver;
        let mut done = 0;
        for pair in receiver.iter() {
            if let Err(e) = write_pair(&pair, dirs) {
                stop.store(true, Ordering::Relaxed);
                return Err(e);
            }
            done += 1;
            progress(done, total);
        }
        Ok(())
    });
    write_result?;
    match render_error
        .into_inner()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
    {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// `calib.txt` as KITTI writes it: P0 = K [I | 0], P1 = K [I | (−b, 0, 0)], so that
/// P1[0][3] = −fx·b; with the colour pair also P2 and P3 (Pᵢ[0][3] = −fx·xᵢ for camera i's
/// centre xᵢ along camera 0's x axis).
fn calib_text(c: &CameraConfig, pair: CameraPair) -> String {
    let row = |tx: f64| {
        [
            c.fx, 0.0, c.cx, tx, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ]
        .iter()
        .map(|v| format!("{v:.12e}"))
        .collect::<Vec<_>>()
        .join(" ")
    };
    let mut text = format!("P0: {}\nP1: {}\n", row(0.0), row(-c.fx * c.baseline));
    if pair == CameraPair::Colour {
        let right = KITTI_COLOUR_LEFT_OFFSET_M + KITTI_COLOUR_BASELINE_M;
        text += &format!(
            "P2: {}\nP3: {}\n",
            row(-c.fx * KITTI_COLOUR_LEFT_OFFSET_M),
            row(-c.fx * right)
        );
    }
    text
}

/// The KITTI pose format, 12 numbers a line, each printed with the shortest representation
/// that reads back to the same `f64`: the file is the exact camera path.
fn poses_text(poses: &[Pose]) -> String {
    let mut out = String::with_capacity(poses.len() * 200);
    for pose in poses {
        let m = pose_to_row_major_3x4(pose);
        let line: Vec<String> = m.iter().map(|v| format!("{:e}", v + 0.0)).collect();
        out.push_str(&line.join(" "));
        out.push('\n');
    }
    out
}
