//! Predicted peak memory of a job, as [`crate::shard::CostModel`] predicts its time: per job
//! kind and detector, `fixed_mb + per_megapixel_mb × megapixels`. What a job holds grows with
//! its images (KAZE keeps its nonlinear scale space as float images, XFeat its feature maps);
//! the fixed part is what a detector needs whatever the size (BRISK's sampling pattern).
//!
//! The figures come from records that measured a job's memory on its own: `own_memory_mb`
//! (a one-worker sweep: the job's peak resident size above the process's at its start) or,
//! for per-image jobs a sweep isolated, `isolated_memory.increment_mb`. A record's
//! `peak_memory_mb` is the whole process's, with the other workers' jobs in it, and is not
//! used. The fit is an upper envelope, not a mean: the budget must hold for the job that needs
//! most, so the line is shifted up until no measured job lies above it.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use vo_config::DetectorKind;

use crate::job::{cost_key_name, CostKey};
use crate::record::Record;

/// Predicted peak memory (MB) per job kind and detector (`vo/kaze`, `image/fast`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemoryModel {
    /// MB a job needs whatever its image size.
    pub fixed_mb: BTreeMap<String, f64>,
    /// MB per megapixel of the job's images.
    pub per_megapixel_mb: BTreeMap<String, f64>,
    /// Where the figures come from.
    pub source: String,
}

/// Built-in figures: (VO job?, detector, fixed MB, MB per megapixel), the envelope of the
/// one-worker calibration run `results/memory/records.jsonl` (`vobench sweep
/// bench-configs/memory.json --jobs 1`: every detector's per-image jobs at Table 4's sizes and
/// VO runs of 11 frames at three; a test checks they still follow from those records).
const BUILT_IN_MEMORY: [(bool, DetectorKind, f64, f64); 12] = [
    (false, DetectorKind::Fast, 69.5, 2.3),
    (false, DetectorKind::Gftt, 48.4, 36.7),
    (false, DetectorKind::Orb, 66.6, 4.4),
    (false, DetectorKind::Brisk, 58.4, 10.2),
    (false, DetectorKind::Kaze, 49.2, 504.0),
    (false, DetectorKind::Xfeat, 46.4, 54.8),
    (true, DetectorKind::Fast, 2.1, 5.8),
    (true, DetectorKind::Gftt, 0.0, 55.6),
    (true, DetectorKind::Orb, 3.7, 7.9),
    (true, DetectorKind::Brisk, 44.0, 17.2),
    (true, DetectorKind::Kaze, 90.7, 490.2),
    (true, DetectorKind::Xfeat, 0.0, 103.8),
];

impl MemoryModel {
    /// The model with the built-in figures.
    pub fn built_in() -> Self {
        let name = |vo, detector| cost_key_name(CostKey { vo, detector });
        Self {
            fixed_mb: BUILT_IN_MEMORY
                .iter()
                .map(|&(vo, d, fixed, _)| (name(vo, d), fixed))
                .collect(),
            per_megapixel_mb: BUILT_IN_MEMORY
                .iter()
                .map(|&(vo, d, _, slope)| (name(vo, d), slope))
                .collect(),
            source: "built-in defaults".into(),
        }
    }

    /// The built-in model with the figures of every kind and detector the records measured
    /// alone replaced by their envelope; how many records were used is in `source`.
    pub fn fitted(records: &[Record], source: &str) -> Self {
        let mut samples: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
        for r in records {
            if let Some((key, megapixels, mb)) = own_memory(r) {
                samples
                    .entry(cost_key_name(key))
                    .or_default()
                    .push((megapixels, mb));
            }
        }
        let used: usize = samples.values().map(Vec::len).sum();
        let mut model = Self::built_in();
        for (key, points) in samples {
            let (fixed, slope) = envelope(&points);
            model.fixed_mb.insert(key.clone(), fixed);
            model.per_megapixel_mb.insert(key, slope);
        }
        model.source = format!("fitted to {source} ({used} records measured alone)");
        model
    }

    /// Predicted peak MB of a job of `key` on images of `megapixels`. A kind and detector
    /// without figures is predicted as the most demanding known one at that size: better a
    /// budget too careful than one a job breaks.
    pub fn predict(&self, key: CostKey, megapixels: f64) -> f64 {
        let at = |name: &str| -> Option<f64> {
            Some(self.fixed_mb.get(name)? + self.per_megapixel_mb.get(name)? * megapixels)
        };
        at(&cost_key_name(key)).unwrap_or_else(|| {
            self.fixed_mb
                .keys()
                .filter_map(|k| at(k))
                .fold(0.0, f64::max)
        })
    }
}

/// A record's kind and detector, megapixels per image and the memory it measured alone.
fn own_memory(r: &Record) -> Option<(CostKey, f64, f64)> {
    let (vo, detector, own, (width, height), isolated) = match r {
        Record::Image {
            job,
            measurement: m,
            own_memory_mb,
            ..
        } => (
            false,
            job.detector,
            *own_memory_mb,
            (m.width, m.height),
            m.isolated_memory.map(|i| i.increment_mb),
        ),
        Record::Vo {
            job,
            measurement: m,
            own_memory_mb,
            ..
        } => (
            true,
            job.detector,
            *own_memory_mb,
            (m.width, m.height),
            None,
        ),
    };
    let mb = own.or(isolated)?;
    let megapixels = f64::from(width) * f64::from(height) / 1e6;
    (mb.is_finite() && mb >= 0.0 && megapixels > 0.0).then_some((
        CostKey { vo, detector },
        megapixels,
        mb,
    ))
}

/// `(fixed, slope)` of the line under which every point `(megapixels, mb)` lies: the slope of
/// the least-squares line through each size's largest figure (clamped at 0), then the fixed
/// part raised to the highest residual. One size only: a line through the origin and that
/// size's largest figure (a larger image then needs proportionally more).
fn envelope(points: &[(f64, f64)]) -> (f64, f64) {
    let mut largest: BTreeMap<u64, (f64, f64)> = BTreeMap::new();
    for &(mp, mb) in points {
        let e = largest.entry(mp.to_bits()).or_insert((mp, mb));
        e.1 = e.1.max(mb);
    }
    let pts: Vec<(f64, f64)> = largest.into_values().collect();
    if pts.len() < 2 {
        return pts.first().map_or((0.0, 0.0), |&(mp, mb)| (0.0, mb / mp));
    }
    let n = pts.len() as f64;
    let mean_x = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_y = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    let slope = if sxx > 0.0 { (sxy / sxx).max(0.0) } else { 0.0 };
    let fixed = pts.iter().map(|&(x, y)| y - slope * x).fold(0.0, f64::max);
    (fixed, slope)
}

#[cfg(test)]
mod tests {
    use super::*;

    use std::path::Path;

    #[test]
    fn the_envelope_lies_above_every_point_and_grows_with_the_pixels() {
        let points = [
            (0.3, 40.0),
            (0.3, 55.0),
            (2.0, 300.0),
            (8.3, 1200.0),
            (8.3, 1100.0),
        ];
        let (fixed, slope) = envelope(&points);
        assert!(slope > 100.0 && slope < 200.0, "{slope}");
        for &(x, y) in &points {
            assert!(
                fixed + slope * x >= y - 1e-9,
                "({x}, {y}) above the envelope"
            );
        }
        // Touches the highest residual: not looser than it needs to be.
        let tightest = points
            .iter()
            .map(|&(x, y)| fixed + slope * x - y)
            .fold(f64::INFINITY, f64::min);
        assert!(tightest.abs() < 1e-9, "{tightest}");
        // One size: proportional to the pixels.
        assert_eq!(envelope(&[(0.5, 10.0), (0.5, 20.0)]), (0.0, 40.0));
        // A figure that falls with size gives a flat envelope, never a negative slope.
        let (fixed, slope) = envelope(&[(0.5, 100.0), (2.0, 50.0)]);
        assert_eq!((fixed, slope), (100.0, 0.0));
    }

    #[test]
    fn an_unknown_detector_is_predicted_as_the_most_demanding() {
        let mut m = MemoryModel::built_in();
        let kaze = CostKey {
            vo: false,
            detector: DetectorKind::Kaze,
        };
        let dearest = m.predict(kaze, 8.3);
        m.fixed_mb.remove("image/kaze");
        let most = m
            .fixed_mb
            .keys()
            .map(|k| m.fixed_mb[k] + m.per_megapixel_mb[k] * 8.3)
            .fold(0.0, f64::max);
        assert_eq!(m.predict(kaze, 8.3), most);
        assert!(most <= dearest);
    }

    /// The built-in figures are the committed calibration run's envelope (within 1.5×:
    /// rounding, and records re-measured since), not guesses; and they predict every job of
    /// that run at or above what it measured, less 10 %.
    #[test]
    fn built_in_memory_follows_the_committed_records() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/memory/records.jsonl");
        let text = std::fs::read_to_string(&path).unwrap();
        let records: Vec<Record> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let fitted = MemoryModel::fitted(&records, "the calibration run");
        let built_in = MemoryModel::built_in();
        assert_eq!(built_in.fixed_mb.len(), BUILT_IN_MEMORY.len());
        for key in built_in.fixed_mb.keys() {
            assert!(
                fitted.fixed_mb.contains_key(key),
                "{key}: the calibration run did not measure it"
            );
        }
        let mut checked = 0;
        for r in &records {
            let Some((key, mp, mb)) = own_memory(r) else {
                continue;
            };
            let (b, f) = (built_in.predict(key, mp), fitted.predict(key, mp));
            eprintln!(
                "{}: {mp:.2} MP, measured {mb:.0} MB, built-in {b:.0}, fitted {f:.0}",
                cost_key_name(key)
            );
            assert!(
                b / f > 1.0 / 1.5 && b / f < 1.5,
                "{}: built-in {b}, fitted {f}",
                cost_key_name(key)
            );
            assert!(b >= 0.9 * mb, "{}: built-in {b} < {mb}", cost_key_name(key));
            checked += 1;
        }
        assert!(checked >= 60, "only {checked} records measured alone");
    }
}
