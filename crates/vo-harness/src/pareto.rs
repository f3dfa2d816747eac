//! Accuracy against time: each detector setting's (a parameter grid's, `detectors[].grid`)
//! median frame time and accuracy over the units, and the settings no other setting beats on
//! both (the Pareto front), per detector and over all of them. Above [`crate::units`] only.
//!
//! A setting's two values are its means over units (trials averaged within a unit first), with
//! bootstrap intervals over units, as `vobench compare`'s cells. One setting dominates another
//! when its means are no higher on both and lower on one. Only clean runs count.

use std::collections::BTreeMap;

use serde::Serialize;
use vo_config::{DetectorKind, DetectorParams};
use vo_metrics::comparison::{BootstrapOptions, CellSummary, ComparisonError};

use crate::record::Record;
use crate::units::{method_label, unit_table, UnitMetric, UnitTableError};

/// One setting of one detector.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingPoint {
    /// The method label (detector, descriptor and resolution where not its own, setting).
    pub method: String,
    /// The detector.
    pub detector: DetectorKind,
    /// The grid's values (`threshold=20`); `None`: the configured parameters.
    pub setting: Option<String>,
    /// Median frame time (ms) over units.
    pub frame_ms: CellSummary,
    /// The accuracy metric over units.
    pub accuracy: CellSummary,
    /// Not dominated by another setting of the same detector.
    pub on_front: bool,
    /// Not dominated by any setting of any detector.
    pub on_overall_front: bool,
    /// The grid's values are the paper's Table 1 ones (the other parameters are the config's).
    pub table1: bool,
}

/// Every setting, per detector in record order, each detector's sorted by frame time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pareto {
    /// The accuracy metric.
    pub metric: UnitMetric,
    /// The units every setting ran on.
    pub units: Vec<String>,
    /// Every setting.
    pub points: Vec<SettingPoint>,
}

/// Why there is no front.
#[derive(Debug, thiserror::Error)]
pub enum ParetoError {
    /// The records do not make a paired table.
    #[error(transparent)]
    Units(#[from] UnitTableError),
    /// A setting's values give no summary.
    #[error("{method}: {source}")]
    Statistics {
        /// The setting's method label.
        method: String,
        /// Why.
        #[source]
        source: ComparisonError,
    },
}

/// Whether `a` dominates `b`: no worse on both means, better on one.
fn dominates(a: &SettingPoint, b: &SettingPoint) -> bool {
    let (at, aa, bt, ba) = (
        a.frame_ms.mean,
        a.accuracy.mean,
        b.frame_ms.mean,
        b.accuracy.mean,
    );
    at <= bt && aa <= ba && (at < bt || aa < ba)
}

/// Whether every `key=value` of `setting` is the detector's Table 1 value.
fn is_table1(detector: DetectorKind, setting: &str) -> bool {
    let Ok(defaults) = serde_json::to_value(DetectorParams::default()) else {
        return false;
    };
    let Some(own) = defaults.get(detector.name()) else {
        return false;
    };
    setting.split(", ").all(|kv| {
        let Some((key, value)) = kv.split_once('=') else {
            return false;
        };
        match own.get(key) {
            Some(serde_json::Value::String(s)) => s == value,
            // f32 parameters (KAZE's threshold) come back widened: 0.001 as 0.0010000000474….
            Some(serde_json::Value::Number(n)) => value
                .parse::<f64>()
                .ok()
                .zip(n.as_f64())
                .is_some_and(|(a, b)| a == b || a as f32 == b as f32),
            Some(serde_json::Value::Bool(b)) => value.parse::<bool>().ok() == Some(*b),
            _ => false,
        }
    })
}

/// The settings of `records`' clean VO runs with their fronts on `metric`.
pub fn pareto(
    records: &[Record],
    metric: UnitMetric,
    bootstrap: &BootstrapOptions,
) -> Result<Pareto, ParetoError> {
    let clean: Vec<Record> = records
        .iter()
        .filter(|r| matches!(r, Record::Vo { job, .. } if job.degradation.is_none()))
        .cloned()
        .collect();
    let mut settings: BTreeMap<String, (DetectorKind, Option<String>)> = BTreeMap::new();
    for r in &clean {
        if let Record::Vo { job, .. } = r {
            settings.insert(method_label(job), (job.detector, job.setting.clone()));
        }
    }
    let accuracy = unit_table(&clean, metric)?;
    let time = unit_table(&clean, UnitMetric::FrameMs)?;
    let summary = |table: &crate::units::UnitTable, method: &str| {
        let m = table
            .methods
            .iter()
            .find(|m| m.method == method)
            .expect("both tables hold the same runs' methods");
        CellSummary::of(&m.trials, Some(bootstrap)).map_err(|source| ParetoError::Statistics {
            method: method.to_string(),
            source,
        })
    };
    let mut points = Vec::new();
    for m in &accuracy.methods {
        let (detector, setting) = settings[&m.method].clone();
        points.push(SettingPoint {
            method: m.method.clone(),
            detector,
            table1: setting.as_deref().is_some_and(|s| is_table1(detector, s)),
            setting,
            frame_ms: summary(&time, &m.method)?,
            accuracy: summary(&accuracy, &m.method)?,
            on_front: false,
            on_overall_front: false,
        });
    }
    let fronts: Vec<(bool, bool)> = points
        .iter()
        .map(|p| {
            let beaten_by = |same: bool| {
                points
                    .iter()
                    .any(|q| (!same || q.detector == p.detector) && dominates(q, p))
            };
            (!beaten_by(true), !beaten_by(false))
        })
        .collect();
    for (p, (own, all)) in points.iter_mut().zip(fronts) {
        p.on_front = own;
        p.on_overall_front = all;
    }
    // Each detector's settings together, fastest first; detectors in record order.
    let order: Vec<DetectorKind> = points.iter().fold(Vec::new(), |mut o, p| {
        if !o.contains(&p.detector) {
            o.push(p.detector);
        }
        o
    });
    points.sort_by(|a, b| {
        let rank = |d: DetectorKind| order.iter().position(|x| *x == d);
        rank(a.detector)
            .cmp(&rank(b.detector))
            .then(a.frame_ms.mean.total_cmp(&b.frame_ms.mean))
    });
    Ok(Pareto {
        metric,
        units: accuracy.units,
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::tests::vo_record;

    #[test]
    fn dominated_settings_leave_the_front_and_table1_values_are_marked() {
        let threshold = vo_config::PAPER_FAST_THRESHOLD;
        let mut records = Vec::new();
        // (setting, APE per unit, frame ms per unit): 40 is fastest, `threshold` most
        // accurate, 30 is slower and less accurate than 40 (dominated).
        let fast = [
            (format!("threshold={threshold}"), [10.0, 12.0], [30.0, 32.0]),
            ("threshold=40".to_string(), [15.0, 17.0], [10.0, 12.0]),
            ("threshold=30".to_string(), [16.0, 18.0], [20.0, 22.0]),
        ];
        for (setting, ape, ms) in &fast {
            for unit in 0..2 {
                let mut r = vo_record(DetectorKind::Fast, unit, 0, 0, ape[unit] / 1e3, None, 0);
                if let Record::Vo {
                    job_id,
                    job,
                    measurement,
                    ..
                } = &mut r
                {
                    job_id.push_str(setting);
                    job.setting = Some(setting.clone());
                    measurement.median_frame_ms = ms[unit];
                }
                records.push(r);
            }
        }
        // ORB, one setting, slower than every FAST and less accurate than FAST's Table 1.
        for unit in 0..2 {
            let mut r = vo_record(DetectorKind::Orb, unit, 0, 0, 0.020, None, 0);
            if let Record::Vo { measurement, .. } = &mut r {
                measurement.median_frame_ms = 50.0;
            }
            records.push(r);
        }
        let p = pareto(&records, UnitMetric::Ape, &BootstrapOptions::default()).unwrap();
        let by = |s: &str| p.points.iter().find(|x| x.method == s).unwrap();
        let t1 = format!("FAST threshold={threshold}");
        assert!(by(&t1).on_front && by(&t1).table1);
        assert!(by("FAST threshold=40").on_front && !by("FAST threshold=40").table1);
        assert!(
            !by("FAST threshold=30").on_front,
            "slower and worse than 40"
        );
        assert!(by("ORB").on_front, "alone among ORB's");
        assert!(
            !by("ORB").on_overall_front,
            "FAST's Table 1 beats it on both"
        );
        assert!(by(&t1).on_overall_front);
        // FAST's settings fastest first, then ORB.
        let order: Vec<&str> = p.points.iter().map(|x| x.method.as_str()).collect();
        assert_eq!(
            order,
            ["FAST threshold=40", "FAST threshold=30", t1.as_str(), "ORB"]
        );
        assert!((by("FAST threshold=30").frame_ms.mean - 21.0).abs() < 1e-12);
    }

    #[test]
    fn table1_values_are_recognised_whatever_their_type() {
        assert!(is_table1(DetectorKind::Kaze, "threshold=0.001"), "an f32");
        assert!(!is_table1(DetectorKind::Kaze, "threshold=0.004"));
        assert!(is_table1(
            DetectorKind::Fast,
            "nonmax_suppression=true, threshold=10"
        ));
        assert!(!is_table1(
            DetectorKind::Fast,
            "nonmax_suppression=false, threshold=10"
        ));
        assert!(is_table1(DetectorKind::Fast, "type=TYPE_9_16"), "a string");
        assert!(!is_table1(DetectorKind::Fast, "nfeatures=10"), "not FAST's");
    }
}
