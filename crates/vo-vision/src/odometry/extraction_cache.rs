//! A frame's extraction shared between runs that differ only after it (issue 32: trials of one
//! unit, which change the RANSAC seed and so everything from PnP on, but not what the detector
//! and the stereo matcher see).
//!
//! What is shared is [`MeasuredStereo`]: the keypoints and descriptors of both images and the
//! stereo matches with their measured disparities, before the disparity offset learnt from the
//! sequence enters (that offset depends on the run's own motion estimates, so triangulation and
//! bucketing are redone per run from the shared measurement, which is cheap). A run reading a
//! shared extraction gives the record it would have computed itself, bit for bit, and reports
//! the stage times measured when the extraction was computed.
//!
//! Runs that share extractions also read the same images: the cache keeps the frames as read
//! too, so that a later run does not decode them again.
//!
//! Memory is bounded: entries are counted by their size, and the oldest are dropped once the
//! total passes the budget (runs of one unit follow each other in a sweep's plan, so the oldest
//! are the ones no run will ask for again).

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use vo_config::OdometryConfig;
use vo_dataset::{DatasetError, StereoDataset, StereoFrame};

use crate::keypoint::{Descriptors, Keypoint};

/// A run's access to a cache: the cache and what its frames are (the dataset, the images'
/// size and degradation, a repeat index when repeats re-time identical runs), which with the
/// frame number and the extraction's own settings makes an entry's key.
#[derive(Clone)]
pub struct SharedExtraction {
    /// The cache, shared between the runs.
    pub cache: Arc<ExtractionCache>,
    /// Names the frames' images: two runs with the same source and frame number read the same
    /// images.
    pub source: String,
}

impl SharedExtraction {
    /// Frame `i` of `dataset` (whose images `source` names), read once for every run.
    pub(crate) fn load(
        &self,
        dataset: &dyn StereoDataset,
        i: usize,
    ) -> Result<Arc<StereoFrame>, DatasetError> {
        let key = format!("{}\nframe {}", self.source, dataset.frame_number(i));
        self.cache.frame(&key, || dataset.load(i))
    }
}

/// The settings a frame's extraction depends on, as text: the configuration with every part
/// that acts only after extraction (temporal matching, PnP, bucketing, the refinement, KLT)
/// and the thread layout (which gives the same result) put back to their defaults. Reset
/// rather than picked, so that a setting added later counts unless it is known not to.
pub fn extraction_fingerprint(config: &OdometryConfig) -> String {
    let defaults = OdometryConfig::default();
    let extraction_only = OdometryConfig {
        temporal: defaults.temporal,
        pnp: defaults.pnp,
        bucketing: defaults.bucketing,
        refinement: defaults.refinement,
        klt: defaults.klt,
        parallel_extraction: defaults.parallel_extraction,
        // The back-end works on what extraction gave; it changes none of it.
        backend: defaults.backend,
        ..config.clone()
    };
    // Serialising a configuration of plain values does not fail; the debug form would do too.
    serde_json::to_string(&extraction_only).unwrap_or_else(|_| format!("{extraction_only:?}"))
}

/// What a frame's extraction yields before the learnt disparity offset enters.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MeasuredStereo {
    pub(crate) left: Vec<Keypoint>,
    pub(crate) left_desc: Descriptors,
    pub(crate) keypoints_right: usize,
    /// The stereo matches whose disparity could be measured, in match order.
    pub(crate) disparities: Vec<MeasuredDisparity>,
    pub(crate) detect_ms: f64,
    pub(crate) describe_ms: f64,
    /// An external detector's own time, both images.
    pub(crate) external_detector_ms: Option<f64>,
    /// Stereo matching and the disparity measurement.
    pub(crate) match_ms: f64,
}

/// One stereo match with its measured disparity (before any offset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MeasuredDisparity {
    pub(crate) left: usize,
    pub(crate) disparity_px: f32,
}

impl MeasuredStereo {
    /// Bytes held, for the cache's budget.
    fn bytes(&self) -> usize {
        let descriptors = match &self.left_desc {
            Descriptors::Binary { data, .. } => data.len(),
            Descriptors::Float { data, .. } => data.len() * std::mem::size_of::<f32>(),
        };
        std::mem::size_of::<Self>()
            + self.left.len() * std::mem::size_of::<Keypoint>()
            + descriptors
            + self.disparities.len() * std::mem::size_of::<MeasuredDisparity>()
    }
}

/// What an entry holds: a frame's images as read, or their extraction.
#[derive(Clone)]
enum Entry {
    Frame(Arc<StereoFrame>),
    Measured(Arc<MeasuredStereo>),
}

impl Entry {
    fn bytes(&self) -> usize {
        match self {
            Entry::Frame(f) => {
                std::mem::size_of::<StereoFrame>() + f.left.data.len() + f.right.data.len()
            }
            Entry::Measured(m) => m.bytes(),
        }
    }
}

/// One entry: filled by the first run to ask, while later askers wait on its lock.
type Slot = Arc<Mutex<Option<Entry>>>;

#[derive(Default)]
struct Entries {
    slots: HashMap<String, Slot>,
    /// Filled entries in the order they were filled, with their sizes.
    filled: VecDeque<(String, usize)>,
    bytes: usize,
}

/// Extractions shared between the runs of one process, within a memory budget.
pub struct ExtractionCache {
    budget_bytes: usize,
    entries: Mutex<Entries>,
    hits: AtomicU64,
    misses: AtomicU64,
}

/// How a cache was used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExtractionCacheStats {
    /// Frames whose extraction was read from the cache.
    pub hits: u64,
    /// Frames whose extraction was computed.
    pub misses: u64,
    /// Bytes held now (extractions and the frames' images).
    pub bytes: usize,
}

impl ExtractionCache {
    /// A cache holding at most about `budget_bytes` of extractions (0 holds none: every frame
    /// is computed).
    pub fn new(budget_bytes: usize) -> Self {
        Self {
            budget_bytes,
            entries: Mutex::new(Entries::default()),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
        }
    }

    /// Its budget in bytes.
    pub fn budget_bytes(&self) -> usize {
        self.budget_bytes
    }

    /// Hits, misses and the bytes held.
    pub fn stats(&self) -> ExtractionCacheStats {
        ExtractionCacheStats {
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            bytes: self.lock().bytes,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Entries> {
        self.entries.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The extraction under `key`, computed by `compute` when no run has stored it; the flag
    /// says whether it was read from the cache. Runs asking for one key at once compute it
    /// once: the others wait for the first. A failed computation stores nothing.
    pub(crate) fn get_or_compute<E>(
        &self,
        key: &str,
        compute: impl FnOnce() -> Result<MeasuredStereo, E>,
    ) -> Result<(Arc<MeasuredStereo>, bool), E> {
        let key = format!("extraction\n{key}");
        let (entry, hit) = self.entry(&key, || compute().map(|m| Entry::Measured(Arc::new(m))))?;
        match entry {
            Entry::Measured(m) => Ok((m, hit)),
            // Keys of frames and of extractions differ in their first line.
            Entry::Frame(_) => unreachable!("an extraction key holds a frame"),
        }
    }

    /// The frame under `key` (its images as a dataset reads them), read by `load` when no
    /// run has stored it. A frame that cannot be read is not stored.
    pub(crate) fn frame<E>(
        &self,
        key: &str,
        load: impl FnOnce() -> Result<StereoFrame, E>,
    ) -> Result<Arc<StereoFrame>, E> {
        let key = format!("frame\n{key}");
        let (entry, _) = self.entry(&key, || load().map(|f| Entry::Frame(Arc::new(f))))?;
        match entry {
            Entry::Frame(f) => Ok(f),
            Entry::Measured(_) => unreachable!("a frame key holds an extraction"),
        }
    }

    fn entry<E>(
        &self,
        key: &str,
        compute: impl FnOnce() -> Result<Entry, E>,
    ) -> Result<(Entry, bool), E> {
        let counted = key.starts_with("extraction\n");
        let count = |counter: &AtomicU64| {
            if counted {
                counter.fetch_add(1, Ordering::Relaxed);
            }
        };
        if self.budget_bytes == 0 {
            count(&self.misses);
            return compute().map(|e| (e, false));
        }
        let slot = self
            .lock()
            .slots
            .entry(key.to_string())
            .or_default()
            .clone();
        let mut value = slot.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(found) = value.as_ref() {
            count(&self.hits);
            return Ok((found.clone(), true));
        }
        count(&self.misses);
        let computed = match compute() {
            Ok(e) => e,
            Err(e) => {
                drop(value);
                self.forget_unfilled(key, &slot);
                return Err(e);
            }
        };
        *value = Some(computed.clone());
        drop(value);
        self.account(key, computed.bytes());
        Ok((computed, false))
    }

    /// Drops an entry no run filled (its computation failed), unless another run filled it
    /// since.
    fn forget_unfilled(&self, key: &str, slot: &Slot) {
        let mut entries = self.lock();
        let unfilled = slot.lock().map(|v| v.is_none()).unwrap_or(true);
        if unfilled && entries.slots.get(key).is_some_and(|s| Arc::ptr_eq(s, slot)) {
            entries.slots.remove(key);
        }
    }

    /// Counts a filled entry and drops the oldest while the total is over the budget.
    fn account(&self, key: &str, bytes: usize) {
        let mut entries = self.lock();
        entries.filled.push_back((key.to_string(), bytes));
        entries.bytes += bytes;
        while entries.bytes > self.budget_bytes {
            let Some((oldest, size)) = entries.filled.pop_front() else {
                break;
            };
            entries.slots.remove(&oldest);
            entries.bytes -= size;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fingerprint_ignores_what_acts_after_extraction_only() {
        let base = OdometryConfig::default();
        let mut later = base.clone();
        later.pnp.seed = 12345;
        later.temporal.ratio = 0.5;
        later.bucketing.max_per_cell = 3;
        later.parallel_extraction = true;
        assert_eq!(
            extraction_fingerprint(&base),
            extraction_fingerprint(&later)
        );
        let mut detector = base.clone();
        detector.detector = vo_config::DetectorKind::Fast;
        assert_ne!(
            extraction_fingerprint(&base),
            extraction_fingerprint(&detector)
        );
        let mut stereo = base.clone();
        stereo.stereo.ratio = 0.5;
        assert_ne!(
            extraction_fingerprint(&base),
            extraction_fingerprint(&stereo)
        );
    }

    fn measured(n: usize) -> MeasuredStereo {
        MeasuredStereo {
            left: vec![
                Keypoint {
                    x: 1.0,
                    y: 2.0,
                    size: 7.0,
                    angle: -1.0,
                    response: 1.0,
                    octave: 0,
                    class_id: -1,
                };
                n
            ],
            left_desc: Descriptors::Binary {
                data: vec![7; n * 32],
                bytes_per_row: 32,
            },
            keypoints_right: n,
            disparities: (0..n)
                .map(|left| MeasuredDisparity {
                    left,
                    disparity_px: left as f32,
                })
                .collect(),
            detect_ms: 1.0,
            describe_ms: 0.0,
            external_detector_ms: None,
            match_ms: 2.0,
        }
    }

    #[test]
    fn a_second_run_reads_what_the_first_computed() {
        let cache = ExtractionCache::new(1 << 20);
        let (first, hit) = cache
            .get_or_compute::<()>("frame 0", || Ok(measured(10)))
            .unwrap();
        assert!(!hit);
        let (second, hit) = cache
            .get_or_compute::<()>("frame 0", || panic!("computed twice"))
            .unwrap();
        assert!(hit);
        assert!(Arc::ptr_eq(&first, &second));
        let stats = cache.stats();
        assert_eq!((stats.hits, stats.misses), (1, 1));
        assert_eq!(stats.bytes, measured(10).bytes());
    }

    #[test]
    fn the_oldest_entries_go_when_the_budget_is_passed() {
        let one = measured(100).bytes();
        let cache = ExtractionCache::new(2 * one + one / 2);
        for frame in 0..3 {
            cache
                .get_or_compute::<()>(&format!("frame {frame}"), || Ok(measured(100)))
                .unwrap();
        }
        assert_eq!(cache.stats().bytes, 2 * one);
        let (_, hit) = cache
            .get_or_compute::<()>("frame 2", || Ok(measured(100)))
            .unwrap();
        assert!(hit, "the newest entry stays");
        let (_, hit) = cache
            .get_or_compute::<()>("frame 0", || Ok(measured(100)))
            .unwrap();
        assert!(!hit, "the oldest entry was dropped");
        assert!(cache.stats().bytes <= cache.budget_bytes());
    }

    #[test]
    fn a_failed_extraction_stores_nothing_and_a_zero_budget_holds_nothing() {
        let cache = ExtractionCache::new(1 << 20);
        assert_eq!(
            cache.get_or_compute("frame 0", || Err("no detector")),
            Err("no detector")
        );
        let (_, hit) = cache
            .get_or_compute::<()>("frame 0", || Ok(measured(1)))
            .unwrap();
        assert!(!hit);
        let none = ExtractionCache::new(0);
        for _ in 0..2 {
            let (_, hit) = none
                .get_or_compute::<()>("frame 0", || Ok(measured(1)))
                .unwrap();
            assert!(!hit);
        }
        assert_eq!(none.stats().bytes, 0);
    }

    #[test]
    fn runs_asking_at_once_compute_once() {
        let cache = ExtractionCache::new(1 << 20);
        let computed = AtomicU64::new(0);
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| {
                    cache
                        .get_or_compute::<()>("frame 0", || {
                            computed.fetch_add(1, Ordering::Relaxed);
                            std::thread::sleep(std::time::Duration::from_millis(20));
                            Ok(measured(5))
                        })
                        .unwrap();
                });
            }
        });
        assert_eq!(computed.load(Ordering::Relaxed), 1);
        assert_eq!(cache.stats().hits, 3);
    }
}
