//! A run's VO records as a comparison reads them: one metric's values per method (detector,
//! descriptor, resolution), per unit of data (a dataset, or one window of it), per trial.
//! Repeats of one trial re-time an identical run, so they are averaged into the trial; trials
//! stay apart for the statistics to average within the unit (`vo_metrics::comparison`).
//! Above [`crate::record`] only.

use std::collections::BTreeMap;

use vo_config::Resolution;

use crate::job::VoJob;
use crate::record::{Record, VoMeasurement};

/// What is compared (serialised by its [`UnitMetric::name`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UnitMetric {
    /// APE translation RMSE after SE(3) Umeyama alignment (mm).
    Ape,
    /// The KITTI devkit's translation error (percent; units need 100 m segments).
    TRel,
    /// Mean frame-to-frame relative translation error (mm).
    Rpe,
    /// Median time per frame (ms).
    FrameMs,
    /// Frames lost (percent of the unit's frames).
    Lost,
}

impl UnitMetric {
    /// Every metric, in the order the help lists them.
    pub const ALL: [UnitMetric; 5] = [
        UnitMetric::Ape,
        UnitMetric::TRel,
        UnitMetric::Rpe,
        UnitMetric::FrameMs,
        UnitMetric::Lost,
    ];

    /// The name on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            UnitMetric::Ape => "ape",
            UnitMetric::TRel => "t_rel",
            UnitMetric::Rpe => "rpe",
            UnitMetric::FrameMs => "frame_ms",
            UnitMetric::Lost => "lost",
        }
    }

    /// The metric named `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// What it is, with its unit, for table captions.
    pub fn caption(self) -> &'static str {
        match self {
            UnitMetric::Ape => "APE after SE(3) alignment, RMSE (mm)",
            UnitMetric::TRel => "KITTI t_rel (%)",
            UnitMetric::Rpe => "RPE, mean frame-to-frame translation error (mm)",
            UnitMetric::FrameMs => "median frame time (ms)",
            UnitMetric::Lost => "frames lost (%)",
        }
    }

    /// The record's value of the metric, or why it has none.
    fn value(self, m: &VoMeasurement) -> Result<f64, &'static str> {
        let accuracy = || m.accuracy.as_ref().ok_or("the run has no ground truth");
        match self {
            UnitMetric::Ape => Ok(accuracy()?.ape_se3_rmse_m * 1e3),
            UnitMetric::TRel => accuracy()?
                .kitti_t_rel_percent
                .ok_or("the unit has no complete 100 m segment for the KITTI t_rel"),
            UnitMetric::Rpe => Ok(accuracy()?.rpe_translation_mean_m * 1e3),
            UnitMetric::FrameMs => Ok(m.median_frame_ms),
            UnitMetric::Lost if m.frames == 0 => Err("the run has no frames"),
            UnitMetric::Lost => Ok(100.0 * m.lost_frames as f64 / m.frames as f64),
        }
    }
}

/// One method's values: per unit (in [`UnitTable::units`] order), the trial values.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodTrials {
    /// The method's label: the detector, then the descriptor and the resolution where they are
    /// not the detector's own and native.
    pub method: String,
    /// Per unit, one value per trial (repeats of a trial averaged), in trial order.
    pub trials: Vec<Vec<f64>>,
}

/// A metric over methods × units: a paired design, every method on the same units.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitTable {
    /// What the values are.
    pub metric: UnitMetric,
    /// The units every method ran on, in record order.
    pub units: Vec<String>,
    /// The methods, in record order.
    pub methods: Vec<MethodTrials>,
    /// Units some method has no record on, left out so the design stays paired.
    pub incomplete_units: Vec<String>,
}

/// Why records cannot be compared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitTableError {
    /// No VO record.
    #[error("the records hold no VO run")]
    NoVoRecords,
    /// A record has no value of the metric.
    #[error("{metric} of {method} on {unit} (job {job_id}): {why}")]
    NoValue {
        /// The metric's name.
        metric: &'static str,
        /// The method's label.
        method: String,
        /// The unit.
        unit: String,
        /// The record's job id.
        job_id: String,
        /// Why there is none.
        why: &'static str,
    },
    /// No unit has a record of every method.
    #[error("no unit has a run of every method ({methods}): nothing is paired")]
    NothingPaired {
        /// The methods, joined.
        methods: String,
    },
}

/// The method label of a VO job: the detector as the paper names it (FAST, ORB; XFeat), its
/// descriptor after a slash when not its own, its resolution when not native, its degradation
/// when degraded.
pub fn method_label(job: &VoJob) -> String {
    let upper = |name: &str| match name {
        "xfeat" => "XFeat".to_string(),
        n => n.to_ascii_uppercase(),
    };
    let mut label = job.detector.label().to_string();
    if job.descriptor != job.detector.default_descriptor() {
        label = format!("{label}/{}", upper(job.descriptor.name()));
    }
    if job.resolution != Resolution::Native {
        label = format!("{label} @{}", job.resolution.label());
    }
    if let Some(d) = &job.degradation {
        label = format!("{label} {}", crate::job::degradation_label(d));
    }
    if let Some(s) = &job.setting {
        label = format!("{label} {s}");
    }
    if !job.backend.is_none() {
        label = format!("{label} + {}", job.backend.name());
    }
    label
}

/// `metric` of the VO records, as methods × units × trials.
pub fn unit_table(records: &[Record], metric: UnitMetric) -> Result<UnitTable, UnitTableError> {
    // method → unit → trial → (sum, count) over repeats; orders kept as first seen.
    let mut method_order: Vec<String> = Vec::new();
    let mut unit_order: Vec<String> = Vec::new();
    let mut cells: BTreeMap<(String, String), BTreeMap<u32, (f64, usize)>> = BTreeMap::new();
    for r in records {
        let Record::Vo {
            job_id,
            job,
            measurement,
            ..
        } = r
        else {
            continue;
        };
        let method = method_label(job);
        let unit = job.unit();
        let value = metric
            .value(measurement)
            .map_err(|why| UnitTableError::NoValue {
                metric: metric.name(),
                method: method.clone(),
                unit: unit.clone(),
                job_id: job_id.clone(),
                why,
            })?;
        if !method_order.contains(&method) {
            method_order.push(method.clone());
        }
        if !unit_order.contains(&unit) {
            unit_order.push(unit.clone());
        }
        let e = cells
            .entry((method, unit))
            .or_default()
            .entry(job.trial)
            .or_insert((0.0, 0));
        e.0 += value;
        e.1 += 1;
    }
    if method_order.is_empty() {
        return Err(UnitTableError::NoVoRecords);
    }
    let (units, incomplete_units): (Vec<String>, Vec<String>) =
        unit_order.into_iter().partition(|u| {
            method_order
                .iter()
                .all(|m| cells.contains_key(&(m.clone(), u.clone())))
        });
    if units.is_empty() {
        return Err(UnitTableError::NothingPaired {
            methods: method_order.join(", "),
        });
    }
    let methods = method_order
        .into_iter()
        .map(|method| MethodTrials {
            trials: units
                .iter()
                .map(|u| {
                    cells[&(method.clone(), u.clone())]
                        .values()
                        .map(|&(sum, n)| sum / n as f64)
                        .collect()
                })
                .collect(),
            method,
        })
        .collect();
    Ok(UnitTable {
        metric,
        units,
        methods,
        incomplete_units,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::job::FrameWindow;
    use crate::record::{Timing, VoAccuracy};
    use vo_config::DetectorKind;

    fn record(
        detector: DetectorKind,
        window: usize,
        trial: u32,
        repeat: u32,
        ape_m: f64,
    ) -> Record {
        vo_record(detector, window, trial, repeat, ape_m, None, 1)
    }

    /// A VO record of a 10-frame window with the given APE (m), degradation and lost frames
    /// (also for the modules above this one).
    pub(crate) fn vo_record(
        detector: DetectorKind,
        window: usize,
        trial: u32,
        repeat: u32,
        ape_m: f64,
        degradation: Option<vo_config::Degradation>,
        lost_frames: usize,
    ) -> Record {
        Record::Vo {
            job_id: format!("{detector}-{window}-{trial}-{repeat}-{degradation:?}"),
            timing: Timing::Concurrent,
            wall_ms: None,
            own_memory_mb: None,
            job: VoJob {
                dataset: "kitti06".into(),
                detector,
                descriptor: detector.default_descriptor(),
                resolution: Resolution::Native,
                repeat,
                trial,
                degradation,
                setting: None,
                backend: Default::default(),
                window: Some(FrameWindow {
                    index: window,
                    first_frame: 10 * window,
                    last_frame: 10 * window + 9,
                    start: 10 * window,
                    frames: 10,
                }),
            },
            measurement: VoMeasurement {
                width: 100,
                height: 50,
                frames: 10,
                lost_frames,
                mean_keypoints_left: 0.0,
                mean_stereo_matches: 0.0,
                mean_pnp_inliers: 0.0,
                accuracy: Some(VoAccuracy {
                    rpe_translation_mean_m: 0.0,
                    rpe_rotation_mean_deg: 0.0,
                    end_point_error_percent: 0.0,
                    ape_se3_rmse_m: ape_m,
                    kitti_t_rel_percent: None,
                    kitti_r_rel_deg_per_100m: None,
                    final_drift_m: 0.0,
                    gt_path_length_m: 10.0,
                }),
                median_frame_ms: 20.0 + f64::from(repeat),
                cpu_percent: 100.0,
                peak_memory_mb: None,
                frame_timings: Vec::new(),
                series: None,
                seeds: None,
            },
        }
    }

    #[test]
    fn a_metric_serialises_as_its_name() {
        for m in UnitMetric::ALL {
            assert_eq!(
                serde_json::to_string(&m).unwrap(),
                format!("\"{}\"", m.name())
            );
        }
    }

    #[test]
    fn repeats_average_into_their_trial_and_trials_stay_apart() {
        use DetectorKind::{Fast, Orb};
        let records = [
            record(Fast, 0, 0, 0, 0.010),
            record(Fast, 0, 0, 1, 0.012),
            record(Fast, 0, 1, 0, 0.020),
            record(Orb, 0, 0, 0, 0.030),
            record(Fast, 1, 0, 0, 0.040),
            record(Orb, 1, 0, 0, 0.050),
            // Only FAST ran on window 2: left out, so the design stays paired.
            record(Fast, 2, 0, 0, 0.060),
        ];
        let t = unit_table(&records, UnitMetric::Ape).unwrap();
        assert_eq!(t.units, ["kitti06 frames 0–9", "kitti06 frames 10–19"]);
        assert_eq!(t.incomplete_units, ["kitti06 frames 20–29"]);
        assert_eq!(t.methods[0].method, "FAST");
        let fast = &t.methods[0].trials;
        assert_eq!(fast.len(), 2);
        assert!(
            (fast[0][0] - 11.0).abs() < 1e-9,
            "repeats averaged: {fast:?}"
        );
        assert!((fast[0][1] - 20.0).abs() < 1e-9, "trial 1 apart: {fast:?}");
        assert_eq!(t.methods[1].trials, [vec![30.0], vec![50.0]]);
        let lost = unit_table(&records, UnitMetric::Lost).unwrap();
        assert!(
            (lost.methods[1].trials[0][0] - 10.0).abs() < 1e-12,
            "1 of 10 frames"
        );
    }

    #[test]
    fn trials_of_one_run_never_pass_for_units() {
        use vo_metrics::comparison::{compare_methods, unit_means, MethodUnits, Verdict};
        // Five RANSAC trials each on one window, FAST far below ORB every time: still one unit.
        let records: Vec<Record> = (0..5)
            .flat_map(|t| {
                [
                    record(DetectorKind::Fast, 0, t, 0, 0.010 + 1e-4 * f64::from(t)),
                    record(DetectorKind::Orb, 0, t, 0, 0.030 + 1e-4 * f64::from(t)),
                ]
            })
            .collect();
        let t = unit_table(&records, UnitMetric::Ape).unwrap();
        assert_eq!(t.units.len(), 1);
        let means: Vec<Vec<f64>> = t
            .methods
            .iter()
            .map(|m| unit_means(&m.trials).unwrap())
            .collect();
        let methods: Vec<MethodUnits> = t
            .methods
            .iter()
            .zip(&means)
            .map(|(m, v)| MethodUnits {
                name: &m.method,
                unit_values: v,
            })
            .collect();
        let c = compare_methods(&methods, &Default::default()).unwrap();
        assert!(
            matches!(c.pairs[0].verdict, Verdict::CannotResolve { units: 1, .. }),
            "{:?}",
            c.pairs[0]
        );
    }

    #[test]
    fn a_record_without_the_metric_is_named() {
        let records = [record(DetectorKind::Fast, 0, 0, 0, 0.01)];
        let e = unit_table(&records, UnitMetric::TRel).unwrap_err();
        let message = e.to_string();
        assert!(
            message.contains("t_rel of FAST on kitti06 frames 0–9"),
            "{message}"
        );
        assert!(message.contains("100 m"), "{message}");
        assert_eq!(
            unit_table(&[], UnitMetric::Ape).unwrap_err(),
            UnitTableError::NoVoRecords
        );
    }

    #[test]
    fn methods_name_their_descriptor_and_resolution_when_not_the_defaults() {
        let Record::Vo { mut job, .. } = record(DetectorKind::Fast, 0, 0, 0, 0.0) else {
            unreachable!()
        };
        assert_eq!(method_label(&job), "FAST");
        job.descriptor = vo_config::DescriptorKind::ALL
            .into_iter()
            .find(|&d| d != job.descriptor)
            .unwrap();
        job.resolution = Resolution::Size {
            width: 640,
            height: 480,
        };
        assert_eq!(
            method_label(&job),
            format!(
                "FAST/{} @640x480",
                job.descriptor.name().to_ascii_uppercase()
            )
        );
        for m in UnitMetric::ALL {
            assert_eq!(UnitMetric::from_name(m.name()), Some(m));
        }
    }
}
