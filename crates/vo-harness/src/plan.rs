//! Planning a sweep: the jobs of a [`BenchConfig`] over its datasets' shapes, in a fixed order,
//! each with a content-hash id, and the bound that refuses configs planning far too many.

use std::collections::HashSet;

use vo_config::{BenchConfig, DescriptorKind, DetectorParams, ExperimentSpec, VoWindows};

use crate::error::HarnessError;
use crate::job::{fnv1a64, FrameWindow, ImageJob, JobSpec, PlannedJob, VoJob};

/// What planning needs to know of a dataset: its name, image size and frame numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetShape {
    /// The dataset's name.
    pub name: String,
    /// Width and height of its images.
    pub native_size: (u32, u32),
    /// Frame numbers of the whole sequence (per-image scenes pick from these).
    pub all_frames: Vec<usize>,
    /// Frame numbers of the configured range (VO runs, and per-image jobs without scenes).
    pub range_frames: Vec<usize>,
}

/// The slices of the product a sweep runs: the experiments, or the whole product.
fn experiments_of(config: &BenchConfig) -> Vec<ExperimentSpec> {
    if config.experiments.is_empty() {
        vec![ExperimentSpec {
            name: "all".into(),
            vo: config.vo.enabled,
            ..ExperimentSpec::default()
        }]
    } else {
        config.experiments.clone()
    }
}

/// A sweep plans at most this many jobs. The paper's full sweep (6 scenes × 5 detectors × 6
/// resolutions × 6 degradations) is about a thousand per repeat; a config whose lists multiply
/// to far more is a mistake, and planning it would allocate without bound from a few lines.
pub const MAX_PLANNED_JOBS: u64 = 1_000_000;

/// An upper bound on the jobs `plan_jobs` would plan (before duplicates are dropped),
/// saturating: the whole product once per experiment (an experiment is a slice of it).
fn planned_job_count(config: &BenchConfig, shapes: &[DatasetShape]) -> u64 {
    let n = |len: usize| len as u64;
    // An experiment may pair every detector with its own descriptor list.
    let widest_experiment = config
        .experiments
        .iter()
        .map(|e| e.descriptors.len())
        .max()
        .unwrap_or(0);
    let pairings: u64 = config
        .detectors
        .iter()
        .map(|d| n(d.descriptor_list().len().max(widest_experiment)))
        .fold(0, u64::saturating_add);
    let vo = if config.vo.enabled {
        let mut vo: u64 = 0;
        for e in experiments_of(config).iter().filter(|e| e.vo) {
            let units = shapes
                .iter()
                .map(|s| n(vo_units(e.vo_windows(config), s).len().max(1)))
                .fold(0, u64::saturating_add);
            // A grid makes each of its settings a pairing of its own (VO runs only).
            let pairings: u64 = config
                .detectors
                .iter()
                .map(|d| {
                    let settings = e
                        .vo_grid(d)
                        .values()
                        .fold(1u64, |p, v| p.saturating_mul(n(v.len().max(1))));
                    n(d.descriptor_list().len().max(widest_experiment)).saturating_mul(settings)
                })
                .fold(0, u64::saturating_add);
            vo = vo.saturating_add(
                units
                    .saturating_mul(u64::from(e.vo_trials(config)))
                    .saturating_mul(pairings)
                    .saturating_mul(n(config.vo.resolutions.len()))
                    .saturating_mul(n(vo_degradations(e.vo_dose_response(config)).len()))
                    .saturating_mul(n(config.vo.backends.len().max(1))),
            );
        }
        vo
    } else {
        0
    };
    let frames: u64 = config
        .datasets
        .iter()
        .enumerate()
        .map(|(di, spec)| {
            if spec.scenes.is_empty() {
                n(shapes[di].range_frames.len())
            } else {
                spec.scenes.iter().map(|s| n(s.frames.len())).sum()
            }
        })
        .fold(0, u64::saturating_add);
    let image = frames
        .saturating_mul(pairings)
        .saturating_mul(n(config.resolutions.len()))
        .saturating_mul(n(config.degradations.len()));
    vo.saturating_add(image.saturating_mul(n(config.experiments.len().max(1))))
        .saturating_mul(u64::from(config.repeats))
}

/// The windows a dataset's VO runs cover: consecutive windows of its range, or `[None]` (the
/// whole range) without them.
fn vo_units(windows: Option<&VoWindows>, shape: &DatasetShape) -> Vec<Option<FrameWindow>> {
    let Some(w) = windows else {
        return vec![None];
    };
    let length = w.length_frames.max(1);
    (0..shape.range_frames.len() / length)
        .map(|index| {
            let start = index * length;
            Some(FrameWindow {
                index,
                first_frame: shape.range_frames[start],
                last_frame: shape.range_frames[start + length - 1],
                start,
                frames: length,
            })
        })
        .collect()
}

/// The image degradations VO runs are made with: the clean images, then every level of every
/// severity grid (an experiment's `dose_response`, else `vo.dose_response`).
fn vo_degradations(grids: &[vo_config::SeverityGrid]) -> Vec<Option<vo_config::Degradation>> {
    std::iter::once(None)
        .chain(grids.iter().flat_map(|grid| grid.degradations().map(Some)))
        .collect()
}

/// The jobs of a configuration, in a fixed order: VO runs first (the longest), then the
/// per-image jobs, experiment by experiment; a job two experiments share is planned once.
pub fn plan_jobs(
    config: &BenchConfig,
    shapes: &[DatasetShape],
    synthetic_stamps: &[String],
) -> Result<Vec<PlannedJob>, HarnessError> {
    if shapes.len() != config.datasets.len() {
        return Err(HarnessError::ShapeCount {
            shapes: shapes.len(),
            datasets: config.datasets.len(),
        });
    }
    let count = planned_job_count(config, shapes);
    if count > MAX_PLANNED_JOBS {
        return Err(HarnessError::TooManyJobs {
            count,
            max: MAX_PLANNED_JOBS,
        });
    }
    for (ei, e) in experiments_of(config).iter().enumerate() {
        let Some(w) = e.vo_windows(config).filter(|_| config.vo.enabled && e.vo) else {
            continue;
        };
        let key = if e.windows.is_some() {
            format!("experiments[{ei}].windows.length_frames")
        } else {
            "vo.windows.length_frames".to_string()
        };
        for (index, shape) in shapes.iter().enumerate() {
            let runs_vo = e.datasets.is_empty() || e.datasets.contains(&shape.name);
            if runs_vo && shape.range_frames.len() < w.length_frames {
                return Err(HarnessError::WindowTooLong {
                    key,
                    index,
                    dataset: shape.name.clone(),
                    length: w.length_frames,
                    frames: shape.range_frames.len(),
                });
            }
        }
    }
    let mut jobs = Vec::new();
    let id_of = |spec: &JobSpec, params: &DetectorParams| -> Result<String, HarnessError> {
        let key = serde_json::to_string(&(
            spec,
            params,
            config.seed,
            &config.degradations,
            config.interpolation,
            &config.stereo,
            &config.datasets,
            synthetic_stamps,
        ))?;
        Ok(format!("{:016x}", fnv1a64(&[key.as_bytes()])))
    };
    let experiments = experiments_of(config);
    let in_list = |list: &[String], name: &str| list.is_empty() || list.iter().any(|n| n == name);
    let detectors_of =
        |e: &ExperimentSpec| -> Vec<(&vo_config::DetectorSpec, Vec<DescriptorKind>)> {
            config
                .detectors
                .iter()
                .filter(|d| e.detectors.is_empty() || e.detectors.contains(&d.detector))
                .map(|d| {
                    let descriptors = if e.descriptors.is_empty() {
                        d.descriptor_list()
                    } else {
                        e.descriptors.clone()
                    };
                    (d, descriptors)
                })
                .collect()
        };
    for repeat in 0..config.repeats {
        for e in experiments.iter().filter(|e| e.vo) {
            for (di, shape) in shapes.iter().enumerate() {
                if !in_list(&e.datasets, &shape.name) {
                    continue;
                }
                let units = vo_units(e.vo_windows(config), shape);
                let vo_degradations = vo_degradations(e.vo_dose_response(config));
                for (det, descriptors) in detectors_of(e) {
                    let settings =
                        det.vo_settings(e.vo_grid(det))
                            .map_err(|e| HarnessError::Grid {
                                detector: det.detector,
                                key: e.key,
                                message: e.message,
                            })?;
                    for (descriptor, (setting, params)) in descriptors
                        .iter()
                        .flat_map(|d| settings.iter().map(move |s| (*d, s)))
                    {
                        for &resolution in &config.vo.resolutions {
                            for degradation in &vo_degradations {
                                for (window, backend) in units
                                    .iter()
                                    .flat_map(|w| config.vo.backends.iter().map(move |b| (w, b)))
                                {
                                    for trial in 0..e.vo_trials(config) {
                                        let s = JobSpec::Vo(VoJob {
                                            dataset: shape.name.clone(),
                                            detector: det.detector,
                                            descriptor,
                                            resolution,
                                            repeat,
                                            trial,
                                            window: *window,
                                            degradation: degradation.clone(),
                                            setting: setting.clone(),
                                            backend: backend.clone(),
                                        });
                                        jobs.push(PlannedJob {
                                            id: id_of(&s, params)?,
                                            spec: s,
                                            params: params.clone(),
                                            dataset_index: di,
                                            frame_index: window.map_or(0, |w| w.start),
                                            frames: window
                                                .map_or(shape.range_frames.len(), |w| w.frames),
                                            megapixels: megapixels(resolution, shape.native_size),
                                        });
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    for repeat in 0..config.repeats {
        for e in experiments.iter().filter(|e| e.per_image) {
            let resolutions = if e.resolutions.is_empty() {
                &config.resolutions
            } else {
                &e.resolutions
            };
            for (di, spec) in config.datasets.iter().enumerate() {
                let shape = &shapes[di];
                if !in_list(&e.datasets, &shape.name) {
                    continue;
                }
                let frames: Vec<(String, usize)> = if spec.scenes.is_empty() {
                    shape
                        .range_frames
                        .iter()
                        .map(|&f| ("all".to_string(), f))
                        .collect()
                } else {
                    spec.scenes
                        .iter()
                        .filter(|s| in_list(&e.scenes, &s.label))
                        .flat_map(|s| s.frames.iter().map(|&f| (s.label.clone(), f)))
                        .collect()
                };
                for (scene, frame) in frames {
                    let frame_index = shape
                        .all_frames
                        .iter()
                        .position(|&f| f == frame)
                        .ok_or_else(|| HarnessError::SceneFrame {
                            index: di,
                            scene: scene.clone(),
                            frame,
                            sequence: shape.name.clone(),
                        })?;
                    for (det, descriptors) in detectors_of(e) {
                        for descriptor in descriptors {
                            for &resolution in resolutions {
                                for (gi, g) in config.degradations.iter().enumerate() {
                                    if !in_list(&e.degradations, g.label()) {
                                        continue;
                                    }
                                    let s = JobSpec::Image(ImageJob {
                                        dataset: shape.name.clone(),
                                        scene: scene.clone(),
                                        frame,
                                        detector: det.detector,
                                        descriptor,
                                        resolution,
                                        degradation_index: gi,
                                        degradation: g.label().to_string(),
                                        repeat,
                                    });
                                    jobs.push(PlannedJob {
                                        id: id_of(&s, &det.params)?,
                                        spec: s,
                                        params: det.params.clone(),
                                        dataset_index: di,
                                        frame_index,
                                        frames: 1,
                                        megapixels: megapixels(resolution, shape.native_size),
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    let mut seen = HashSet::new();
    jobs.retain(|j| seen.insert(j.id.clone()));
    Ok(jobs)
}

fn megapixels(resolution: vo_config::Resolution, native: (u32, u32)) -> f64 {
    let (w, h) = resolution.size_for(native);
    f64::from(w) * f64::from(h) / 1e6
}
