//! Benchmark sweep configuration (`bench-configs/*.json`), plain serde + [`Validate`].
//!
//! Relative paths (`datasets[].kitti_root`, `output`) are resolved against the folder of the
//! config file by the sweep, so a config runs from any working directory.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::{
    grid_settings, register, Backend, Degradation, DescriptorKind, DetectorKind, DetectorParams,
    ExternalDescriptor, ExternalDetector, GridError, ParamGrid, SeverityGrid, StereoMatchParams,
    Validate, Validator, DEFAULT_EXTERNAL_STARTUP_TIMEOUT_MS, DEFAULT_EXTERNAL_TIMEOUT_MS,
};

/// The paper's Table 4 resolutions (width, height).
pub const PAPER_RESOLUTIONS: [(u32, u32); 6] = [
    (3840, 2160),
    (2560, 1440),
    (1920, 1080),
    (1280, 720),
    (800, 600),
    (640, 480),
];
/// The paper's six scene names (Section 3.1.1, Tables 2–3).
pub const PAPER_SCENES: [&str; 6] = [
    "crossroad",
    "traffic",
    "straight road",
    "buildings",
    "empty road",
    "houses",
];

/// A named scene: labelled frame numbers of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneSpec {
    /// The scene's name in records and tables.
    pub label: String,
    /// Its frame numbers.
    pub frames: Vec<usize>,
}

impl Default for SceneSpec {
    fn default() -> Self {
        Self {
            label: "scene".into(),
            frames: vec![0],
        }
    }
}

/// A KITTI sequence and the frames to measure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetSpec {
    /// Name in records; default `kitti<sequence>`.
    pub name: Option<String>,
    /// KITTI root (relative: to the config file's folder).
    pub kitti_root: String,
    /// KITTI sequence name, e.g. `06`.
    pub sequence: String,
    /// Frame range for the VO runs and, without scenes, for the per-image measurements.
    pub first: usize,
    /// Last frame of the range; `None`: the sequence's last.
    pub last: Option<usize>,
    /// Use every `step`-th frame of the range (≥ 1).
    pub step: usize,
    /// Per-image measurements run on the scenes' frames; without scenes on every frame of the
    /// range (scene label "all").
    pub scenes: Vec<SceneSpec>,
    /// A generated sequence instead of a recorded one: the sweep renders it (vo-synth) into
    /// `kitti_root` unless an identical rendering is there already.
    pub synthetic: Option<SyntheticSpec>,
    /// A raw EuRoC/ASL sequence instead of KITTI: the `mav0/` folder or the folder holding it
    /// (relative: to the config file's folder), rectified once; `kitti_root` and `sequence`
    /// are then not read. `first`/`last`/`step` select stereo pairs by their index.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub euroc: Option<String>,
}

/// The routes of the synthetic street world (vo-synth).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SynthRoute {
    /// A closed loop through the street world.
    Loop,
    /// A straight, a left turn and a straight.
    Turn,
    /// One straight road.
    Straight,
    /// A 1 km motorway driven at 27 m/s (vo-synth's `highway`).
    Highway,
}

/// A synthetic sequence with exact ground truth, rendered with vo-synth's defaults otherwise
/// (KITTI rig, noise, exposure drift).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyntheticSpec {
    /// Which route is driven.
    pub route: SynthRoute,
    /// Frames to render; `None`: the route once.
    pub frames: Option<usize>,
    /// Seed of vo-synth's random generator for the rendering.
    pub seed: u64,
    /// Cars that move (town: ahead, oncoming, crossing; highway: overtaking, oncoming); their
    /// motion is not in the ground truth (`vobench synth --moving-objects`). Default false,
    /// not written.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub moving_objects: bool,
}

impl Default for SyntheticSpec {
    fn default() -> Self {
        Self {
            route: SynthRoute::Turn,
            frames: None,
            seed: 0,
            moving_objects: false,
        }
    }
}

impl Default for DatasetSpec {
    fn default() -> Self {
        Self {
            name: None,
            kitti_root: "../crates/vo-dataset/testdata/kitti".into(),
            sequence: "06".into(),
            first: 0,
            last: None,
            step: 1,
            scenes: Vec::new(),
            synthetic: None,
            euroc: None,
        }
    }
}

impl DatasetSpec {
    /// `name`, else `kitti<sequence>`, or for EuRoC `euroc-<folder>` (the folder holding
    /// `mav0/`).
    pub fn display_name(&self) -> String {
        if let Some(name) = &self.name {
            return name.clone();
        }
        match &self.euroc {
            Some(dir) => {
                let path = std::path::Path::new(dir);
                let folder = if path.file_name().is_some_and(|n| n == "mav0") {
                    path.parent().unwrap_or(path)
                } else {
                    path
                };
                let base = folder
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "sequence".into());
                format!("euroc-{base}")
            }
            None => format!("kitti{}", self.sequence),
        }
    }
}

/// A detector, its parameter overrides and the descriptors to pair it with. An external
/// detector's entry names it with `"detector": "external"` and its keys beside the others
/// (`name`, `command`, `descriptor`, `timeout_ms`, `startup_timeout_ms`:
/// [`crate::ExternalDetector`]), and is written back the same way.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawDetectorSpec", into = "RawDetectorSpec")]
pub struct DetectorSpec {
    /// The detector.
    pub detector: DetectorKind,
    /// Empty: the detector's default descriptor (ORB for FAST and GFTT, native otherwise).
    pub descriptors: Vec<DescriptorKind>,
    /// Overrides of the paper's Table 1 parameters (only the keys named).
    pub params: DetectorParams,
    /// Values of the detector's own parameters to sweep its VO runs over, every combination a
    /// setting (`{"threshold": [10, 20, 40]}`); empty: `params` alone.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub grid: ParamGrid,
}

/// [`DetectorSpec`] as JSON has it: the built-in detectors' keys, and an external detector's.
#[derive(Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct RawDetectorSpec {
    detector: String,
    descriptors: Vec<DescriptorKind>,
    params: DetectorParams,
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    grid: ParamGrid,
    #[serde(skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    command: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    descriptor: Option<ExternalDescriptor>,
    #[serde(skip_serializing_if = "Option::is_none")]
    timeout_ms: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    startup_timeout_ms: Option<u64>,
}

impl Default for RawDetectorSpec {
    fn default() -> Self {
        DetectorSpec::default().into()
    }
}

impl TryFrom<RawDetectorSpec> for DetectorSpec {
    type Error = String;
    fn try_from(raw: RawDetectorSpec) -> Result<Self, String> {
        let external_keys = raw.name.is_some()
            || !raw.command.is_empty()
            || raw.descriptor.is_some()
            || raw.timeout_ms.is_some()
            || raw.startup_timeout_ms.is_some();
        let detector = if raw.detector == "external" {
            let name = raw
                .name
                .ok_or("an external detector (\"detector\": \"external\") needs \"name\"")?;
            let mut spec = ExternalDetector::with_command(&name, raw.command);
            spec.descriptor = raw.descriptor;
            spec.timeout_ms = raw.timeout_ms.unwrap_or(DEFAULT_EXTERNAL_TIMEOUT_MS);
            spec.startup_timeout_ms = raw
                .startup_timeout_ms
                .unwrap_or(DEFAULT_EXTERNAL_STARTUP_TIMEOUT_MS);
            DetectorKind::External(register(spec)?)
        } else if external_keys {
            return Err(format!(
                "name, command, descriptor, timeout_ms and startup_timeout_ms are for \"detector\": \"external\", not {:?}",
                raw.detector
            ));
        } else {
            raw.detector.parse()?
        };
        Ok(Self {
            detector,
            descriptors: raw.descriptors,
            params: raw.params,
            grid: raw.grid,
        })
    }
}

impl From<DetectorSpec> for RawDetectorSpec {
    fn from(d: DetectorSpec) -> Self {
        let external = d.detector.external().map(|id| id.spec());
        let mut raw = Self {
            detector: d.detector.name().to_string(),
            descriptors: d.descriptors,
            params: d.params,
            grid: d.grid,
            name: None,
            command: Vec::new(),
            descriptor: None,
            timeout_ms: None,
            startup_timeout_ms: None,
        };
        if let Some(spec) = external {
            raw.detector = "external".into();
            raw.name = Some(spec.name.clone());
            raw.command = spec.command.clone();
            raw.descriptor = spec.descriptor;
            raw.timeout_ms = Some(spec.timeout_ms);
            raw.startup_timeout_ms = Some(spec.startup_timeout_ms);
        }
        raw
    }
}

impl Default for DetectorSpec {
    fn default() -> Self {
        Self {
            detector: DetectorKind::Orb,
            descriptors: Vec::new(),
            params: DetectorParams::default(),
            grid: ParamGrid::new(),
        }
    }
}

impl DetectorSpec {
    /// The settings its VO runs are made with under `grid`: each of the grid's, labelled, or
    /// `params` unlabelled with an empty grid.
    pub fn vo_settings(
        &self,
        grid: &ParamGrid,
    ) -> Result<Vec<(Option<String>, DetectorParams)>, GridError> {
        if grid.is_empty() {
            return Ok(vec![(None, self.params.clone())]);
        }
        Ok(grid_settings(self.detector, &self.params, grid)?
            .into_iter()
            .map(|s| (Some(s.label), s.params))
            .collect())
    }

    /// The descriptors it is paired with: those listed, or its default one.
    pub fn descriptor_list(&self) -> Vec<DescriptorKind> {
        if self.descriptors.is_empty() {
            vec![self.detector.default_descriptor()]
        } else {
            self.descriptors.clone()
        }
    }
}

/// An image size: `"native"` or `"WIDTHxHEIGHT"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Resolution {
    /// The dataset's own image size.
    Native,
    /// A fixed size.
    Size {
        /// Width (pixels).
        width: u32,
        /// Height (pixels).
        height: u32,
    },
}

impl Resolution {
    /// The text form: `native` or `WIDTHxHEIGHT`.
    pub fn label(&self) -> String {
        match self {
            Self::Native => "native".into(),
            Self::Size { width, height } => format!("{width}x{height}"),
        }
    }

    /// The size for an image of `native` size.
    pub fn size_for(&self, native: (u32, u32)) -> (u32, u32) {
        match *self {
            Self::Native => native,
            Self::Size { width, height } => (width, height),
        }
    }
}

impl std::str::FromStr for Resolution {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "native" {
            return Ok(Self::Native);
        }
        let parse = || -> Option<Self> {
            let (w, h) = s.split_once('x')?;
            Some(Self::Size {
                width: w.trim().parse().ok()?,
                height: h.trim().parse().ok()?,
            })
        };
        parse().ok_or_else(|| format!("resolution {s:?}: expected \"native\" or \"WxH\""))
    }
}

impl Serialize for Resolution {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.label())
    }
}

impl<'de> Deserialize<'de> for Resolution {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Resampling filter of the resize (OpenCV `INTER_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Nearest neighbour.
    Nearest,
    /// Bilinear.
    Linear,
    /// Bicubic.
    Cubic,
    /// Pixel-area averaging (suited to shrinking).
    #[default]
    Area,
    /// Lanczos over 8×8 pixels.
    Lanczos4,
}

/// Stereo-match quality model of the per-image measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StereoEvalParams {
    /// The stereo matcher (candidates in the epipolar band, ratio test, left–right check).
    pub matching: StereoMatchParams,
    /// Inlier: |y_l − y_r| ≤ this (px) …
    pub inlier_row_tolerance_px: f64,
    /// … and the SAD block-matching disparity within this of the keypoint disparity (px).
    pub inlier_disparity_tolerance_px: f64,
}

impl Default for StereoEvalParams {
    fn default() -> Self {
        Self {
            matching: StereoMatchParams::default(),
            inlier_row_tolerance_px: 1.0,
            inlier_disparity_tolerance_px: 1.0,
        }
    }
}

/// Full odometry runs per detector × descriptor × resolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VoRunSpec {
    /// Whether full odometry runs are part of the sweep.
    pub enabled: bool,
    /// The resolutions the runs are made at.
    pub resolutions: Vec<Resolution>,
    /// Cut each dataset's range into non-overlapping windows, each run on its own: the units a
    /// comparison of detectors replicates over (`vobench compare`). `None`: one run per range.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub windows: Option<VoWindows>,
    /// Degradations at increasing severities, each level applied to whole runs beside the
    /// clean ones (severity 0): the dose-response of every detector.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub dose_response: Vec<SeverityGrid>,
    /// The back-ends every run is made with (`"none"`, `{"window": {…}}`): an axis of the
    /// study, so one sweep compares detectors with and without the sliding window. Default:
    /// the paper's pipeline alone (not written).
    #[serde(skip_serializing_if = "is_front_end_only")]
    pub backends: Vec<Backend>,
}

fn is_front_end_only(backends: &Vec<Backend>) -> bool {
    *backends == [Backend::None]
}

impl Default for VoRunSpec {
    fn default() -> Self {
        Self {
            enabled: true,
            resolutions: vec![Resolution::Native],
            windows: None,
            dose_response: Vec::new(),
            backends: vec![Backend::None],
        }
    }
}

/// Consecutive, non-overlapping windows of a range: frames `[0, L)`, `[L, 2L)`, …; frames left
/// over after the last whole window are not run (the plan says how many). Windows share no
/// frame, so their errors are as independent as stretches of one sequence can be; overlapping
/// windows, which would share frames and look like more evidence than they are, cannot be
/// asked for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoWindows {
    /// Frames per window (at least [`MIN_WINDOW_FRAMES`]).
    pub length_frames: usize,
}

/// The shortest window: an SE(3) alignment for the APE needs three poses, and a two-pose
/// window would measure one motion.
pub const MIN_WINDOW_FRAMES: usize = 3;

/// One experiment of a sweep: a slice of the datasets × scenes × detectors × descriptors ×
/// resolutions × degradations product (an empty list means every configured value). With
/// experiments, a sweep runs their union (a job shared by two runs once); without, the whole
/// product.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentSpec {
    /// What it reproduces (e.g. "Table 4"); for people and progress messages.
    pub name: String,
    /// Dataset names (`datasets[].name`, default `kitti<sequence>`).
    pub datasets: Vec<String>,
    /// Scene labels of those datasets.
    pub scenes: Vec<String>,
    /// Detectors (empty: every configured one).
    pub detectors: Vec<DetectorKind>,
    /// Descriptors for every detector; empty: each detector's configured list.
    pub descriptors: Vec<DescriptorKind>,
    /// Resolutions (empty: every configured one).
    pub resolutions: Vec<Resolution>,
    /// Degradation labels (Table 5's: original, noisy, blurred, distorted, brightened,
    /// darkened) of the configured degradations.
    pub degradations: Vec<String>,
    /// Per-image measurements of the slice.
    pub per_image: bool,
    /// Full VO runs of the slice's datasets × detectors × descriptors at `vo.resolutions`.
    pub vo: bool,
    /// This experiment's VO runs cut into windows, in place of `vo.windows`: one config can hold
    /// whole runs (for tables of whole routes) and windowed ones (the units a comparison
    /// replicates over). Windows of a range share their frames' extraction with its whole run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub windows: Option<VoWindows>,
    /// Trials of this experiment's VO jobs, in place of `trials`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trials: Option<u32>,
    /// Severity grids of this experiment's VO runs, in place of `vo.dose_response` (`[]`: clean
    /// runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dose_response: Option<Vec<SeverityGrid>>,
    /// Parameter grids of this experiment's VO runs per detector, in place of each
    /// `detectors[].grid` (a detector not named: its `params` alone).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grids: Option<BTreeMap<DetectorKind, ParamGrid>>,
}

impl ExperimentSpec {
    /// The windows this experiment's VO runs are cut into: its own, else the config's.
    pub fn vo_windows<'a>(&'a self, config: &'a BenchConfig) -> Option<&'a VoWindows> {
        self.windows.as_ref().or(config.vo.windows.as_ref())
    }

    /// Trials of each of this experiment's VO jobs: its own, else the config's.
    pub fn vo_trials(&self, config: &BenchConfig) -> u32 {
        self.trials.unwrap_or(config.trials)
    }

    /// The severity grids of this experiment's VO runs: its own, else the config's.
    pub fn vo_dose_response<'a>(&'a self, config: &'a BenchConfig) -> &'a [SeverityGrid] {
        self.dose_response
            .as_deref()
            .unwrap_or(&config.vo.dose_response)
    }

    /// The parameter grid `detector`'s VO runs take in this experiment: its own entry, else
    /// the detector's.
    pub fn vo_grid<'a>(&'a self, detector: &'a DetectorSpec) -> &'a ParamGrid {
        static NONE: ParamGrid = ParamGrid::new();
        match &self.grids {
            Some(grids) => grids.get(&detector.detector).unwrap_or(&NONE),
            None => &detector.grid,
        }
    }
}

impl Default for ExperimentSpec {
    fn default() -> Self {
        Self {
            name: "experiment".into(),
            datasets: Vec::new(),
            scenes: Vec::new(),
            detectors: Vec::new(),
            descriptors: Vec::new(),
            resolutions: Vec::new(),
            degradations: Vec::new(),
            per_image: true,
            vo: false,
            windows: None,
            trials: None,
            dose_response: None,
            grids: None,
        }
    }
}

fn is_one(v: &u32) -> bool {
    *v == 1
}

/// A benchmark sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BenchConfig {
    /// Run name: the results go to `<output>` (default `../results/<name>`, relative to the
    /// config file's folder).
    pub name: String,
    /// Results folder (relative: to the config file's folder); `None`: `../results/<name>`.
    pub output: Option<String>,
    /// Seed of the random degradations (salt-and-pepper noise).
    pub seed: u64,
    /// Times each job is run: identical runs, re-timed (the timings' spread).
    pub repeats: u32,
    /// Trials of each VO job: trial `t` runs with RANSAC seed
    /// [`trial_seed`](crate::trial_seed)`(DEFAULT_PNP_SEED, t)`, so trials measure the spread a
    /// seed causes, nested inside a unit of data (a window, a sequence). Written only when not 1.
    #[serde(skip_serializing_if = "is_one")]
    pub trials: u32,
    /// The datasets measured.
    pub datasets: Vec<DatasetSpec>,
    /// The detectors, with their parameters and descriptors.
    pub detectors: Vec<DetectorSpec>,
    /// Resolutions of the per-image measurements.
    pub resolutions: Vec<Resolution>,
    /// Resampling filter of the resize.
    pub interpolation: Interpolation,
    /// Degradations of the per-image measurements.
    pub degradations: Vec<Degradation>,
    /// Stereo-match quality model of the per-image measurements.
    pub stereo: StereoEvalParams,
    /// Full odometry runs.
    pub vo: VoRunSpec,
    /// Slices of the product to run (see [`ExperimentSpec`]); empty: the whole product.
    pub experiments: Vec<ExperimentSpec>,
}

impl Default for BenchConfig {
    /// Runs on the KITTI 06 excerpt the project carries: the paper's five detectors, native and
    /// 640×480, all degradations, two scenes, and VO runs.
    fn default() -> Self {
        Self {
            name: "default".into(),
            output: None,
            seed: 1,
            repeats: 1,
            trials: 1,
            datasets: vec![DatasetSpec {
                // The carried excerpt's frames 0–10.
                last: Some(10),
                scenes: vec![
                    SceneSpec {
                        label: "straight road".into(),
                        frames: vec![0],
                    },
                    SceneSpec {
                        label: "houses".into(),
                        frames: vec![8],
                    },
                ],
                ..DatasetSpec::default()
            }],
            detectors: DetectorKind::PAPER
                .iter()
                .map(|&d| DetectorSpec {
                    detector: d,
                    ..DetectorSpec::default()
                })
                .collect(),
            resolutions: vec![
                Resolution::Native,
                Resolution::Size {
                    width: 640,
                    height: 480,
                },
            ],
            interpolation: Interpolation::Area,
            degradations: Degradation::paper_set(),
            stereo: StereoEvalParams::default(),
            vo: VoRunSpec::default(),
            experiments: Vec::new(),
        }
    }
}

fn validate_resolution(v: &mut Validator, key: &str, r: &Resolution) {
    if let Resolution::Size { width, height } = *r {
        if !(16..=16384).contains(&width) || !(16..=16384).contains(&height) {
            v.error(
                key,
                format!("{width}x{height}: sides must lie in [16, 16384]"),
            );
        }
    }
}

impl Validate for BenchConfig {
    fn validate(&self, v: &mut Validator) {
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            v.error(
                "name",
                "must be non-empty, of letters, digits, '-', '_', '.'",
            );
        }
        v.range("repeats", self.repeats, 1, 1000);
        v.range("trials", self.trials, 1, 1000);
        let windows = |v: &mut Validator, key: &str, w: &Option<VoWindows>| {
            if let Some(w) = w {
                if w.length_frames < MIN_WINDOW_FRAMES {
                    v.error(
                        key,
                        format!(
                            "{}: a window needs at least {MIN_WINDOW_FRAMES} frames",
                            w.length_frames
                        ),
                    );
                }
            }
        };
        windows(v, "vo.windows.length_frames", &self.vo.windows);
        if self.vo.backends.is_empty() {
            v.error(
                "vo.backends",
                "names no back-end (\"none\" is the paper's pipeline)",
            );
        }
        for (i, b) in self.vo.backends.iter().enumerate() {
            v.nested(&format!("vo.backends[{i}]"), b);
            if self.vo.backends[..i].contains(b) {
                v.error(&format!("vo.backends[{i}]"), "is listed twice");
            }
        }
        for (i, e) in self.experiments.iter().enumerate() {
            windows(
                v,
                &format!("experiments[{i}].windows.length_frames"),
                &e.windows,
            );
            if let Some(trials) = e.trials {
                v.range(&format!("experiments[{i}].trials"), trials, 1, 1000);
            }
            for (j, grid) in e.dose_response.iter().flatten().enumerate() {
                v.nested(&format!("experiments[{i}].dose_response[{j}]"), grid);
            }
            for (detector, grid) in e.grids.iter().flatten() {
                let key = format!("experiments[{i}].grids.{detector}");
                match self.detectors.iter().find(|d| d.detector == *detector) {
                    None => v.error(&key, format!("{detector} is not one of `detectors`")),
                    Some(d) => {
                        if let Err(err) = d.vo_settings(grid) {
                            let key = if err.key.is_empty() {
                                key
                            } else {
                                format!("{key}.{}", err.key)
                            };
                            v.error(&key, err.message);
                        }
                    }
                }
            }
        }
        for (i, grid) in self.vo.dose_response.iter().enumerate() {
            v.nested(&format!("vo.dose_response[{i}]"), grid);
        }
        if self.datasets.is_empty() {
            v.error("datasets", "at least one dataset");
        }
        for (i, d) in self.datasets.iter().enumerate() {
            v.nested(&format!("datasets[{i}]"), d);
        }
        if self.detectors.is_empty() {
            v.error("detectors", "at least one detector");
        }
        for (i, d) in self.detectors.iter().enumerate() {
            v.nested(&format!("detectors[{i}]"), d);
        }
        if self.resolutions.is_empty() {
            v.error("resolutions", "at least one resolution");
        }
        for (i, r) in self.resolutions.iter().enumerate() {
            validate_resolution(v, &format!("resolutions[{i}]"), r);
        }
        if self.degradations.is_empty() {
            v.error(
                "degradations",
                "at least one degradation (\"none\" for the original)",
            );
        }
        for (i, d) in self.degradations.iter().enumerate() {
            v.nested(&format!("degradations[{i}]"), d);
        }
        v.nested("stereo", &self.stereo);
        for (i, r) in self.vo.resolutions.iter().enumerate() {
            validate_resolution(v, &format!("vo.resolutions[{i}]"), r);
        }
        let mut names = std::collections::HashSet::new();
        for (i, d) in self.datasets.iter().enumerate() {
            if !names.insert(d.display_name()) {
                v.error(
                    &format!("datasets[{i}].name"),
                    format!("{:?} names two datasets", d.display_name()),
                );
            }
        }
        for (i, e) in self.experiments.iter().enumerate() {
            self.validate_experiment(v, &format!("experiments[{i}]"), e);
        }
    }
}

impl BenchConfig {
    /// An experiment may only name datasets, scenes, detectors and degradations the config has.
    fn validate_experiment(&self, v: &mut Validator, key: &str, e: &ExperimentSpec) {
        if !e.per_image && !e.vo {
            v.error(
                &format!("{key}.per_image"),
                "per_image and vo are both false",
            );
        }
        let datasets: Vec<&DatasetSpec> = if e.datasets.is_empty() {
            self.datasets.iter().collect()
        } else {
            self.datasets
                .iter()
                .filter(|d| e.datasets.contains(&d.display_name()))
                .collect()
        };
        for (j, name) in e.datasets.iter().enumerate() {
            if !self.datasets.iter().any(|d| &d.display_name() == name) {
                v.error(
                    &format!("{key}.datasets[{j}]"),
                    format!("no dataset is named {name:?}"),
                );
            }
        }
        for (j, label) in e.scenes.iter().enumerate() {
            if !datasets
                .iter()
                .any(|d| d.scenes.iter().any(|s| &s.label == label))
            {
                v.error(
                    &format!("{key}.scenes[{j}]"),
                    format!("no scene {label:?} in the experiment's datasets"),
                );
            }
        }
        for (j, d) in e.detectors.iter().enumerate() {
            if !self.detectors.iter().any(|s| s.detector == *d) {
                v.error(
                    &format!("{key}.detectors[{j}]"),
                    format!("{d} is not among the configured detectors"),
                );
            }
        }
        for (j, r) in e.resolutions.iter().enumerate() {
            validate_resolution(v, &format!("{key}.resolutions[{j}]"), r);
        }
        for (j, label) in e.degradations.iter().enumerate() {
            if !self.degradations.iter().any(|g| g.label() == label) {
                v.error(
                    &format!("{key}.degradations[{j}]"),
                    format!("no configured degradation is labelled {label:?}"),
                );
            }
        }
    }
}

impl Validate for DatasetSpec {
    fn validate(&self, v: &mut Validator) {
        if self.kitti_root.is_empty() {
            v.error("kitti_root", "must not be empty");
        }
        v.range("step", self.step, 1, 100_000);
        if let Some(last) = self.last {
            if last < self.first {
                v.error("last", format!("{last} is before first ({})", self.first));
            }
        }
        if let Some(dir) = &self.euroc {
            if dir.is_empty() {
                v.error("euroc", "must not be empty");
            }
            if self.synthetic.is_some() {
                v.error("euroc", "a dataset is EuRoC or synthetic, not both");
            }
        }
        if let Some(synth) = &self.synthetic {
            if let Some(frames) = synth.frames {
                v.range("synthetic.frames", frames, 2, 1_000_000);
            }
        }
        for (i, s) in self.scenes.iter().enumerate() {
            if s.frames.is_empty() {
                v.error(&format!("scenes[{i}].frames"), "at least one frame");
            }
            if s.label.is_empty() {
                v.error(&format!("scenes[{i}].label"), "must not be empty");
            }
        }
    }
}

impl Validate for DetectorSpec {
    fn validate(&self, v: &mut Validator) {
        v.nested("params", &self.params);
        if let Err(e) = self.vo_settings(&self.grid) {
            let key = if e.key.is_empty() {
                "grid".to_string()
            } else {
                format!("grid.{}", e.key)
            };
            v.error(&key, e.message);
        }
    }
}

impl Validate for StereoEvalParams {
    fn validate(&self, v: &mut Validator) {
        v.nested("matching", &self.matching);
        v.range(
            "inlier_row_tolerance_px",
            self.inlier_row_tolerance_px,
            0.0,
            100.0,
        );
        v.range(
            "inlier_disparity_tolerance_px",
            self.inlier_disparity_tolerance_px,
            0.0,
            100.0,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::from_json_str;
    use crate::{BarrelParams, SaltPepperParams};

    #[test]
    fn default_validates_and_round_trips() {
        let c = BenchConfig::default();
        let json = serde_json::to_string_pretty(&c).unwrap();
        let back: BenchConfig = from_json_str(&json, "d.json").unwrap();
        assert_eq!(back, c);
        assert_eq!(c.detectors.len(), 5);
        assert_eq!(c.degradations.len(), 6);
        let empty: BenchConfig = from_json_str("{}", "e.json").unwrap();
        assert_eq!(empty, c);
    }

    #[test]
    fn parses_degradations_resolutions_and_overrides() {
        let c: BenchConfig = from_json_str(
            r#"{"name": "t", "resolutions": ["native", "1280x720"], "interpolation": "lanczos4",
                "degradations": [{"kind": "none"}, {"kind": "salt_pepper"}, {"kind": "blur", "sigma": 1.5},
                                 {"kind": "barrel", "k1": 0.1}, {"kind": "contrast_down", "gain": 0.7}],
                "detectors": [{"detector": "fast", "params": {"fast": {"threshold": 30}}, "descriptors": ["orb", "brisk"]}]}"#,
            "t.json",
        )
        .unwrap();
        assert_eq!(
            c.resolutions[1],
            Resolution::Size {
                width: 1280,
                height: 720
            }
        );
        assert_eq!(c.interpolation, Interpolation::Lanczos4);
        assert_eq!(
            c.degradations[1],
            Degradation::SaltPepper(SaltPepperParams { fraction: 0.30 })
        );
        assert_eq!(
            c.degradations[3],
            Degradation::Barrel(BarrelParams { k1: 0.1, k2: 0.05 })
        );
        assert_eq!(c.degradations[4].contrast_gain(), Some(0.7));
        assert_eq!(c.detectors[0].params.fast.threshold, 30);
        assert_eq!(c.detectors[0].descriptor_list().len(), 2);
    }

    #[test]
    fn errors_name_the_key_path() {
        let e = from_json_str::<BenchConfig>(r#"{"repeats": 0}"#, "b.json").unwrap_err();
        assert_eq!(e.path, "b.json: repeats", "{e}");
        let e = from_json_str::<BenchConfig>(r#"{"trials": 0}"#, "b.json").unwrap_err();
        assert_eq!(e.path, "b.json: trials", "{e}");
        let e =
            from_json_str::<BenchConfig>(r#"{"vo": {"windows": {"length_frames": 2}}}"#, "b.json")
                .unwrap_err();
        assert_eq!(e.path, "b.json: vo.windows.length_frames", "{e}");
        let e = from_json_str::<BenchConfig>(
            r#"{"experiments": [{"vo": true}, {"vo": true, "trials": 0}]}"#,
            "b.json",
        )
        .unwrap_err();
        assert_eq!(e.path, "b.json: experiments[1].trials", "{e}");
        let e = from_json_str::<BenchConfig>(
            r#"{"experiments": [{"vo": true, "windows": {"length_frames": 1}}]}"#,
            "b.json",
        )
        .unwrap_err();
        assert_eq!(
            e.path, "b.json: experiments[0].windows.length_frames",
            "{e}"
        );
        let e = from_json_str::<BenchConfig>(
            r#"{"vo": {"windows": {"length_frames": 10, "overlap": 5}}}"#,
            "b.json",
        )
        .unwrap_err();
        assert!(e.to_string().contains("overlap"), "{e}");
        let e = from_json_str::<BenchConfig>(r#"{"seeed": 1}"#, "b.json").unwrap_err();
        assert!(e.to_string().contains("seeed"), "{e}");
        let e = from_json_str::<BenchConfig>(
            r#"{"degradations": [{"kind": "salt_pepper", "fraction": 1.5}]}"#,
            "b.json",
        )
        .unwrap_err();
        assert_eq!(e.path, "b.json: degradations[0].fraction", "{e}");
        let e = from_json_str::<BenchConfig>(
            r#"{"degradations": [{"kind": "blur", "sigmaa": 1.5}]}"#,
            "b.json",
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("degradations[0]") && e.to_string().contains("sigmaa"),
            "{e}"
        );
        let e = from_json_str::<BenchConfig>(
            r#"{"detectors": [{"detector": "fast", "params": {"fast": {"threshold": "x"}}}]}"#,
            "b.json",
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("detectors[0].params.fast.threshold"),
            "{e}"
        );
        let e = from_json_str::<BenchConfig>(
            r#"{"detectors": [{"detector": "fast", "params": {"fast": {"threshold": 0}}}]}"#,
            "b.json",
        )
        .unwrap_err();
        assert_eq!(e.path, "b.json: detectors[0].params.fast.threshold", "{e}");
        let e = from_json_str::<BenchConfig>(r#"{"resolutions": ["12x"]}"#, "b.json").unwrap_err();
        assert!(e.to_string().contains("resolutions[0]"), "{e}");
        let e = from_json_str::<BenchConfig>(r#"{"resolutions": ["8x8"]}"#, "b.json").unwrap_err();
        assert_eq!(e.path, "b.json: resolutions[0]", "{e}");
        let e =
            from_json_str::<BenchConfig>(r#"{"interpolation": "bilinear"}"#, "b.json").unwrap_err();
        assert!(e.to_string().contains("interpolation"), "{e}");
        let e = from_json_str::<BenchConfig>(
            r#"{"datasets": [{"scenes": [{"label": "x", "frames": []}]}]}"#,
            "b.json",
        )
        .unwrap_err();
        assert_eq!(e.path, "b.json: datasets[0].scenes[0].frames", "{e}");
    }

    #[test]
    fn experiments_and_synthetic_datasets_parse_and_name_bad_keys() {
        let c: BenchConfig = from_json_str(
            r#"{"datasets": [{"scenes": [{"label": "houses", "frames": [8]}]},
                             {"name": "synth", "kitti_root": "cache", "sequence": "00",
                              "synthetic": {"route": "turn", "frames": 40}}],
                "experiments": [{"name": "Table 5", "datasets": ["kitti06"], "scenes": ["houses"],
                                 "degradations": ["original", "noisy"]},
                                {"name": "drift", "datasets": ["synth"], "per_image": false, "vo": true}]}"#,
            "p.json",
        )
        .unwrap();
        assert_eq!(c.experiments.len(), 2);
        assert!(c.experiments[0].per_image && !c.experiments[0].vo);
        assert_eq!(
            c.datasets[1].synthetic,
            Some(SyntheticSpec {
                route: SynthRoute::Turn,
                frames: Some(40),
                seed: 0,
                moving_objects: false,
            })
        );
        let bad = |json: &str| from_json_str::<BenchConfig>(json, "p.json").unwrap_err();
        let e = bad(r#"{"experiments": [{"scenes": ["crossroad"]}]}"#);
        assert_eq!(e.path, "p.json: experiments[0].scenes[0]", "{e}");
        let e = bad(r#"{"experiments": [{}, {"degradations": ["fuzzy"]}]}"#);
        assert_eq!(e.path, "p.json: experiments[1].degradations[0]", "{e}");
        let e = bad(r#"{"experiments": [{"datasets": ["kitti00"]}]}"#);
        assert_eq!(e.path, "p.json: experiments[0].datasets[0]", "{e}");
        let e = bad(
            r#"{"detectors": [{"detector": "fast"}], "experiments": [{"detectors": ["kaze"]}]}"#,
        );
        assert_eq!(e.path, "p.json: experiments[0].detectors[0]", "{e}");
        let e = bad(r#"{"experiments": [{"per_image": false}]}"#);
        assert_eq!(e.path, "p.json: experiments[0].per_image", "{e}");
        let e = bad(r#"{"experiments": [{"per_imag": false}]}"#);
        assert!(e.to_string().contains("per_imag"), "{e}");
        let e = bad(r#"{"datasets": [{"synthetic": {"route": "spiral"}}]}"#);
        assert!(e.to_string().contains("datasets[0].synthetic.route"), "{e}");
        let e = bad(r#"{"datasets": [{"synthetic": {"frames": 1}}]}"#);
        assert_eq!(e.path, "p.json: datasets[0].synthetic.frames", "{e}");
        let e = bad(r#"{"datasets": [{}, {}]}"#);
        assert_eq!(e.path, "p.json: datasets[1].name", "{e}");
    }
}
