//! One per-image job's memory measured alone, in a process of its own (Table 7's memory row).
//!
//! In the sweep's process the peak resident size is process-wide: the jobs on the other workers
//! add to it (a 3840×2160 KAZE job holds gigabytes), and memory an earlier job freed but the
//! allocator kept can serve this job without the resident size growing. A fresh process that
//! runs only this job has neither, whatever runs beside it. So a sweep re-runs the timed section
//! of the jobs it isolates in a child process ([`MemoryProbe`]: the benchmark binary invoking
//! itself, which calls [`measure_here`]). The child loads the frame and prepares the image
//! pair, then takes its resident size as the baseline, builds the extractor, runs the section
//! once and reads the peak: the job's own memory is peak − baseline.
//!
//! The extractor is built after the baseline because building it is part of what a detector
//! needs: BRISK precomputes its sampling pattern for every scale and rotation at construction
//! (OpenCV's `BRISK_Impl::generateKernel`: 60 points × 64 scales × 1024 rotations × 12 bytes
//! = 45 MiB) before it sees an image. The images are before it: every detector needs them
//! alike, and at the paper's size they are under 1 MB.

use std::path::PathBuf;
use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};
use vo_config::{BenchConfig, DetectorParams};
use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
use vo_vision::{FeatureExtractor, VisionError};

use crate::job::ImageJob;
use crate::measure::{prepare_pair, stereo_section};
pub use crate::record::IsolatedMemory;
use crate::sysstat::{peak_memory_mb, reset_peak_memory, resident_memory_mb};

/// Why a job's memory could not be measured alone.
#[derive(Debug, thiserror::Error)]
pub enum IsolatedError {
    /// The request names data that is not there.
    #[error("{0}")]
    Input(String),
    /// The system cannot measure it (no `/proc/self/status`, or a kernel without the peak
    /// reset).
    #[error("{0}")]
    Unsupported(String),
    /// The measured section failed.
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// The child process could not be run, failed, or answered something else.
    #[error("{0}")]
    Child(String),
}

/// What the child measures: one per-image job of a sweep, its frame found through the dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemoryRequest {
    /// The sweep's configuration.
    pub config: BenchConfig,
    /// The job to measure.
    pub job: ImageJob,
    /// The detector parameters it runs with.
    pub params: DetectorParams,
    /// The dataset's KITTI root (absolute) and sequence.
    pub kitti_root: PathBuf,
    /// The sequence's name.
    pub sequence: String,
    /// Index of the frame in the whole sequence.
    pub frame_index: usize,
}

/// The child's answer: the memory, and the keypoint counts so the sweep can check that the
/// child measured the job it measured itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MemoryReport {
    /// The memory measured.
    pub memory: IsolatedMemory,
    /// Keypoints detected in the left image.
    pub keypoints_left: usize,
    /// Keypoints detected in the right image.
    pub keypoints_right: usize,
}

/// Measures the request's timed section in this process. Meant for a fresh process that does
/// nothing else (the hidden subcommand [`MemoryProbe`] runs): in a busy one the figures include
/// whatever other threads allocate meanwhile.
pub fn measure_here(request: &MemoryRequest) -> Result<MemoryReport, IsolatedError> {
    // As in the sweep: OpenCV at one thread (its pool's stacks and buffers would count).
    vo_vision::set_threads(1)?;
    let seq = KittiSequence::open(
        &request.kitti_root,
        &request.sequence,
        CameraPair::Gray,
        FrameSelection::default(),
    )
    .map_err(|e| IsolatedError::Input(e.to_string()))?;
    if request.frame_index >= seq.len()
        || seq.frame_number(request.frame_index) != request.job.frame
    {
        return Err(IsolatedError::Input(format!(
            "{}: frame {} is not at index {} of the sequence",
            seq.name(),
            request.job.frame,
            request.frame_index
        )));
    }
    let frame = seq
        .load(request.frame_index)
        .map_err(|e| IsolatedError::Input(e.to_string()))?;
    let (left, right) = prepare_pair(&request.config, &request.job, &frame)?;

    // The reset makes the peak start at the baseline, not at the setup's own peak (decoding
    // and resizing have temporaries of their own).
    if !reset_peak_memory() {
        return Err(IsolatedError::Unsupported(
            "cannot reset the peak resident size (/proc/self/clear_refs is not writable; \
             Linux ≥ 4.0 needed)"
                .into(),
        ));
    }
    let unreadable = || IsolatedError::Unsupported("cannot read /proc/self/status".into());
    let baseline_mb = resident_memory_mb().ok_or_else(unreadable)?;
    let mut fx = FeatureExtractor::new(
        request.job.detector,
        request.job.descriptor,
        &request.params,
    )?;
    let section = stereo_section(&request.config, &mut fx, &left, &right)?;
    let peak_mb = peak_memory_mb().ok_or_else(unreadable)?;
    Ok(MemoryReport {
        memory: IsolatedMemory {
            baseline_mb,
            peak_mb,
            increment_mb: (peak_mb - baseline_mb).max(0.0),
        },
        keypoints_left: section.kl.len(),
        keypoints_right: section.kr.len(),
    })
}

/// How a sweep measures a job's memory alone: `program args…` reads a [`MemoryRequest`] (JSON)
/// on stdin, runs [`measure_here`] and writes the [`MemoryReport`] (JSON) on stdout; it exits
/// non-zero with a message on stderr when it cannot.
#[derive(Debug, Clone)]
pub struct MemoryProbe {
    /// The program to run.
    pub program: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
    /// The jobs to measure so.
    pub select: fn(&ImageJob) -> bool,
}

impl MemoryProbe {
    /// Runs the request in a child process and returns its report.
    pub fn measure(&self, request: &MemoryRequest) -> Result<MemoryReport, IsolatedError> {
        let child_error =
            |what: String| IsolatedError::Child(format!("{}: {what}", self.program.display()));
        let input =
            serde_json::to_vec(request).map_err(|e| child_error(format!("request: {e}")))?;
        // The request reaches the child's stdin from a file, not a pipe: vobench dies by
        // SIGPIPE on a write to a closed pipe (so that `| head` ends it quietly), and a child
        // that exits before reading would otherwise take the whole sweep with it. Its exit
        // status and stderr say why it failed.
        let request = request_file(&input)
            .map_err(|e| child_error(format!("writing the request to a file: {e}")))?;
        let child = Command::new(&self.program)
            .args(&self.args)
            .stdin(request)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| child_error(format!("cannot start it: {e}")))?;
        let output = child
            .wait_with_output()
            .map_err(|e| child_error(format!("waiting for it: {e}")))?;
        if !output.status.success() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            return Err(child_error(format!(
                "{} ({})",
                output.status,
                stderr.trim().lines().last().unwrap_or("no message")
            )));
        }
        serde_json::from_slice(&output.stdout).map_err(|e| {
            child_error(format!(
                "not a memory report ({e}): {:?}",
                String::from_utf8_lossy(&output.stdout)
                    .chars()
                    .take(200)
                    .collect::<String>()
            ))
        })
    }
}

/// `bytes` in an unnamed file open for reading from its start: created in the temporary folder,
/// written, reopened and unlinked at once, so nothing is left behind.
fn request_file(bytes: &[u8]) -> std::io::Result<std::fs::File> {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = std::env::temp_dir().join(format!(
        "vobench-memory-request-{}-{n}.json",
        std::process::id()
    ));
    std::fs::write(&path, bytes)?;
    let file = std::fs::File::open(&path);
    let _ = std::fs::remove_file(&path);
    file
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::ImageMeasurement;

    #[test]
    fn records_without_the_figures_still_read_and_the_figures_are_resource_fields() {
        let mut m: serde_json::Value = serde_json::json!({
            "width": 10, "height": 5, "keypoints_left": 1, "keypoints_right": 1,
            "detect_ms": 1.0, "describe_ms": 1.0, "match_ms": 1.0, "described_left": 1,
            "described_right": 1, "stereo_matches": 1, "matched_ratio_detected_left": 1.0,
            "matched_ratio_detected_right": 1.0, "matched_ratio_min": 1.0, "stereo_inliers": 1,
            "stereo_outliers": 0, "precision": 1.0, "repeatability": null, "correspondences": 0,
            "matching_score": null, "correct_matches": 0, "cpu_percent": 50.0,
            "peak_memory_mb": 400.0
        });
        // A record written before the field existed.
        let old: ImageMeasurement = serde_json::from_value(m.clone()).unwrap();
        assert_eq!(old.isolated_memory, None);
        assert!(!serde_json::to_string(&old)
            .unwrap()
            .contains("isolated_memory"));
        m["isolated_memory"] =
            serde_json::json!({ "baseline_mb": 56.0, "peak_mb": 60.0, "increment_mb": 4.0 });
        let new: ImageMeasurement = serde_json::from_value(m).unwrap();
        let memory = new.isolated_memory.unwrap();
        assert_eq!((memory.baseline_mb, memory.increment_mb), (56.0, 4.0));
        // They differ between runs: a resumed run's aggregates leave them out.
        for field in [
            "isolated_memory.baseline_mb",
            "isolated_memory.peak_mb",
            "isolated_memory.increment_mb",
        ] {
            assert!(crate::summary::is_timing_field(field), "{field}");
        }
        assert!(!crate::summary::is_timing_field(
            "accuracy.gt_path_length_m"
        ));
    }

    #[test]
    fn a_missing_program_or_frame_is_a_clear_error() {
        let probe = MemoryProbe {
            program: PathBuf::from("/nonexistent/vobench"),
            args: Vec::new(),
            select: |_| true,
        };
        let request = MemoryRequest {
            config: BenchConfig::default(),
            job: ImageJob {
                dataset: "kitti".into(),
                scene: "s".into(),
                frame: 99,
                detector: vo_config::DetectorKind::Fast,
                descriptor: vo_config::DescriptorKind::Orb,
                resolution: vo_config::Resolution::Native,
                degradation_index: 0,
                degradation: "original".into(),
                repeat: 0,
            },
            params: DetectorParams::default(),
            kitti_root: vo_dataset::testdata::carried_kitti_root(),
            sequence: vo_dataset::testdata::CARRIED_KITTI_SEQUENCE.into(),
            frame_index: 0,
        };
        let e = probe.measure(&request).unwrap_err().to_string();
        assert!(
            e.contains("/nonexistent/vobench") && e.contains("cannot start"),
            "{e}"
        );
        // Frame 99 is not the sequence's first frame: refused before anything is measured.
        match measure_here(&request) {
            Err(IsolatedError::Input(m)) => assert!(m.contains("frame 99"), "{m}"),
            other => panic!("{other:?}"),
        }
    }
}
