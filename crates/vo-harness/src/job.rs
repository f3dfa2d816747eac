//! What a sweep is made of, at the bottom of the crate: the jobs of a plan (a per-image
//! measurement or a VO run), a planned job with its id and what it needs, the stable hash the
//! ids are made with, and a planned job the merge finds without a record. Planning
//! ([`crate::plan`]), running ([`crate::sweep`]), merging ([`crate::run_folder`]) and
//! summarising ([`crate::summary`]) build on these.

use serde::{Deserialize, Serialize};
use vo_config::{Backend, Degradation, DescriptorKind, DetectorKind, DetectorParams, Resolution};

/// What one per-image job identifies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageJob {
    /// The dataset's name.
    pub dataset: String,
    /// The scene's label.
    pub scene: String,
    /// The frame number.
    pub frame: usize,
    /// The detector.
    pub detector: DetectorKind,
    /// The descriptor.
    pub descriptor: DescriptorKind,
    /// The image size measured at.
    pub resolution: Resolution,
    /// Index into the config's degradations, and its label.
    pub degradation_index: usize,
    /// The degradation's label.
    pub degradation: String,
    /// Which repeat of the job (from 0).
    pub repeat: u32,
}

/// What one VO job identifies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoJob {
    /// The dataset's name.
    pub dataset: String,
    /// The detector.
    pub detector: DetectorKind,
    /// The descriptor.
    pub descriptor: DescriptorKind,
    /// The image size run at.
    pub resolution: Resolution,
    /// Which repeat of the job (from 0).
    pub repeat: u32,
    /// Which trial (from 0): the seeds it runs with derive from it (`vo_config::trial_seed`).
    /// Written only when not 0, so the ids of single-trial jobs are those made before trials.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub trial: u32,
    /// The window of the range the job runs on (`vo.windows`); `None`: the whole range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<FrameWindow>,
    /// The degradation of every image of the run (a level of `vo.dose_response`); `None`: the
    /// clean images. Written only when set, so the ids of clean runs are those made before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub degradation: Option<Degradation>,
    /// The detector's setting of a parameter grid (`detectors[].grid`), as its label
    /// (`threshold=20`); `None`: the configured parameters. Written only when set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setting: Option<String>,
    /// The back-end behind the front-end (`vo.backends`). Written only when not `none`, so
    /// the ids of the paper's pipeline are those made before.
    #[serde(default, skip_serializing_if = "Backend::is_none")]
    pub backend: Backend,
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}

/// A window of a dataset's configured range, as a VO job runs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameWindow {
    /// Which window of the range (from 0).
    pub index: usize,
    /// Its first frame's number in the sequence.
    pub first_frame: usize,
    /// Its last frame's number in the sequence (inclusive).
    pub last_frame: usize,
    /// Position of its first frame in the range.
    pub start: usize,
    /// Frames in the window.
    pub frames: usize,
}

impl VoJob {
    /// The unit of data the job measured, for comparisons that replicate over units: the
    /// dataset, and its window when it has one (`kitti06 frames 0–16`).
    pub fn unit(&self) -> String {
        match &self.window {
            Some(w) => format!("{} frames {}–{}", self.dataset, w.first_frame, w.last_frame),
            None => self.dataset.clone(),
        }
    }
}

/// One job of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum JobSpec {
    /// A per-image measurement.
    Image(ImageJob),
    /// A full odometry run.
    Vo(VoJob),
}

/// A job with its id and what it needs.
#[derive(Debug, Clone)]
pub struct PlannedJob {
    /// Stable id from the job and everything its result depends on.
    pub id: String,
    /// What the job measures.
    pub spec: JobSpec,
    /// The detector parameters it runs with.
    pub params: DetectorParams,
    /// Position of its dataset in the config's `datasets`.
    pub dataset_index: usize,
    /// Index of the frame in the dataset's full sequence (image jobs).
    pub frame_index: usize,
    /// Stereo pairs the job processes: 1 for an image job, the run's frames for VO.
    pub frames: usize,
    /// Megapixels of each image at the job's resolution (for its predicted cost).
    pub megapixels: f64,
}

/// FNV-1a 64 of `bytes`: stable job ids (the same in every process and release).
pub(crate) fn fnv1a64(bytes: &[&[u8]]) -> u64 {
    use std::hash::Hasher;
    let mut h = fnv::FnvHasher::default();
    for b in bytes {
        h.write(b);
    }
    h.finish()
}

/// A planned job without a record, as the merge reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissingJob {
    /// The job's id.
    pub id: String,
    /// The shard it is assigned to, when the plan is split.
    pub shard: Option<usize>,
    /// `image` or `vo`.
    pub kind: String,
    /// The dataset's name.
    pub dataset: String,
    /// The detector.
    pub detector: vo_config::DetectorKind,
    /// The error of its last attempt, when it failed rather than never ran.
    pub failure: Option<String>,
}

impl std::fmt::Display for MissingJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let shard = self
            .shard
            .map(|s| format!("shard {s}"))
            .unwrap_or_else(|| "no shard".into());
        write!(
            f,
            "{} ({shard}, {} {} on {})",
            self.id, self.kind, self.detector, self.dataset
        )?;
        match &self.failure {
            Some(e) => write!(f, ": failed: {e}"),
            None => write!(f, ": no record"),
        }
    }
}

/// A degradation as a method label shows it: a severity grid's kind and level (`blur 2`,
/// `salt_pepper 0.05`), or the degradation's Table 5 name.
pub fn degradation_label(d: &Degradation) -> String {
    match vo_config::SeverityKind::of(d) {
        Some((kind, level)) => format!("{} {level}", kind.name()),
        None => d.label().to_string(),
    }
}

/// What a job's cost and memory depend on: its kind and detector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct CostKey {
    /// Whether the job is a VO run (else a per-image job).
    pub vo: bool,
    /// The job's detector.
    pub detector: DetectorKind,
}

/// A kind and detector's name in cost and memory models: `vo/kaze`, `image/fast`.
pub fn cost_key_name(key: CostKey) -> String {
    format!("{}/{}", if key.vo { "vo" } else { "image" }, key.detector)
}

/// What the cost of a job's spec depends on.
pub fn cost_key(spec: &JobSpec) -> CostKey {
    match spec {
        JobSpec::Image(j) => CostKey {
            vo: false,
            detector: j.detector,
        },
        JobSpec::Vo(j) => CostKey {
            vo: true,
            detector: j.detector,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn job_ids_hash_with_fnv1a_64() {
        // The published FNV-1a 64 test vectors: job ids in committed run folders depend on it.
        assert_eq!(fnv1a64(&[]), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(&[b"a"]), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(&[b"foo"]), 0xdcb2_7518_fed9_d577);
        assert_eq!(
            fnv1a64(&[b"fo", b"o"]),
            fnv1a64(&[b"foo"]),
            "parts hash as one string"
        );
    }
}
