//! Detectors and descriptors, configured from [`vo_config::DetectorParams`]: OpenCV's, and
//! XFeat's (the learned detector, in plain Rust: [`vo_xfeat`]).

use opencv::core::{KeyPoint, Mat, Ptr, Vector, CV_32F, CV_8U};
use opencv::features2d::{
    AKAZE_DescriptorType, FastFeatureDetector, FastFeatureDetector_DetectorType, Feature2D,
    GFTTDetector, KAZE_DiffusivityType, ORB_ScoreType, AKAZE, BRISK, KAZE, ORB, SIFT,
};
use opencv::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use vo_config::{DescriptorKind, DetectorKind, DetectorParams, Diffusivity, FastType, OrbScore};
use vo_dataset::GrayImage;

use crate::convert::{gray_as_mat, keypoints_from_cv, keypoints_to_cv};
use crate::external::{self, ExternalDetectorProcess, ExternalReply};
pub use crate::keypoint::{Descriptors, Keypoint};
use crate::VisionError;

impl Descriptors {
    /// The rows of an OpenCV descriptor matrix (8-bit: binary, 32-bit float: float).
    pub(crate) fn from_mat(mat: &Mat, descriptor: DescriptorKind) -> Result<Self, VisionError> {
        let rows = mat.rows().max(0) as usize;
        if rows == 0 {
            return Ok(if descriptor.is_binary() {
                Self::Binary {
                    data: Vec::new(),
                    bytes_per_row: 32,
                }
            } else {
                Self::Float {
                    data: Vec::new(),
                    dims: 64,
                }
            });
        }
        let cols = mat.cols() as usize;
        let mat = if mat.is_continuous() {
            mat.clone()
        } else {
            mat.try_clone()?
        };
        match mat.depth() {
            CV_8U => Ok(Self::Binary {
                data: mat.data_bytes()?.to_vec(),
                bytes_per_row: cols,
            }),
            CV_32F => Ok(Self::Float {
                data: mat.data_typed::<f32>()?.to_vec(),
                dims: cols,
            }),
            depth => Err(VisionError::DescriptorDepth { depth }),
        }
    }
}

/// One image's keypoints and descriptors, and what each step took (milliseconds).
#[derive(Debug, Clone)]
pub struct Extraction {
    /// The keypoints the descriptor kept (it may drop some near the border).
    pub keypoints: Vec<Keypoint>,
    /// One descriptor row per keypoint, in the same order.
    pub descriptors: Descriptors,
    /// Detection; with a native descriptor (one detect-and-compute call), both steps.
    pub detect_ms: f64,
    /// Description (and copying the result out); 0 with a native descriptor.
    pub describe_ms: f64,
    /// An external detector's own time for the image, as it reported it (ms); the rest of
    /// `detect_ms` is the protocol's transport. `None` for the built-in detectors.
    pub external_detector_ms: Option<f64>,
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Threads XFeat's inference runs on (0: one per core), set with OpenCV's by
/// [`crate::set_threads`].
static XFEAT_THREADS: AtomicUsize = AtomicUsize::new(1);

pub(crate) fn set_xfeat_threads(n: usize) {
    XFEAT_THREADS.store(n, Ordering::Relaxed);
}

fn xfeat_threads() -> usize {
    match XFEAT_THREADS.load(Ordering::Relaxed) {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
}

/// What runs a detector or descriptor: an OpenCV algorithm, the XFeat network, or an external
/// detector's process (`None` only while it is being handed back).
enum Engine {
    OpenCv(Ptr<Feature2D>),
    Xfeat {
        net: Box<vo_xfeat::XFeat>,
        params: vo_xfeat::DetectParams,
    },
    External(ExternalEngine),
}

/// An external detector's process, and its last replies: the protocol answers keypoints and
/// descriptors at once, so describing the keypoints it just detected in an image (the
/// harness's detect-then-describe sections) reads them from there.
struct ExternalEngine {
    /// `None` after a fault, until the next image starts a new process.
    process: Option<ExternalDetectorProcess>,
    recent: Vec<(GrayImage, ExternalReply)>,
    /// The detector's own reported time since [`FeatureExtractor::take_external_detector_ms`]
    /// last read it (ms).
    reported_ms: f64,
}

/// Replies kept for describing: the left and the right image of a stereo pair.
const EXTERNAL_REPLIES_KEPT: usize = 2;

impl Drop for ExternalEngine {
    /// A healthy external detector goes back to its thread for the next job.
    fn drop(&mut self) {
        if let Some(p) = self.process.take() {
            external::checkin(p);
        }
    }
}

impl Engine {
    fn new(kind: DetectorKind, params: &DetectorParams) -> Result<Self, VisionError> {
        if let DetectorKind::External(id) = kind {
            // Started here, in the thread that creates the extractor (see external::checkin).
            return Ok(Self::External(ExternalEngine {
                process: Some(external::checkout(id)?),
                recent: Vec::new(),
                reported_ms: 0.0,
            }));
        }
        if kind != DetectorKind::Xfeat {
            return Ok(Self::OpenCv(create(kind, params)?));
        }
        let p = &params.xfeat;
        let detect = vo_xfeat::DetectParams {
            top_k: p.top_k,
            detection_threshold: p.detection_threshold,
            nms_kernel: p.nms_kernel,
        };
        detect.check()?;
        let weights = vo_xfeat::weights_path(p.weights.as_deref());
        Ok(Self::Xfeat {
            net: Box::new(vo_xfeat::XFeat::load(&weights, xfeat_threads())?),
            params: detect,
        })
    }
}

/// XFeat's keypoints in the crate's type: the score as the response, the 8-px cell as the size.
fn xfeat_keypoints(features: &[vo_xfeat::Feature]) -> Vec<Keypoint> {
    features
        .iter()
        .map(|f| Keypoint {
            x: f.x,
            y: f.y,
            size: XFEAT_KEYPOINT_SIZE,
            angle: -1.0,
            response: f.score,
            octave: 0,
            class_id: -1,
        })
        .collect()
}

/// The keypoint size given to XFeat's keypoints (its detection cell is 8×8 px), which an
/// OpenCV descriptor computed at them reads.
const XFEAT_KEYPOINT_SIZE: f32 = 8.0;

fn xfeat_descriptors(data: Vec<f32>) -> Descriptors {
    Descriptors::Float {
        data,
        dims: vo_xfeat::DESCRIPTOR_DIMS,
    }
}

/// Detects keypoints with one detector and describes them with one descriptor.
pub struct FeatureExtractor {
    detector_kind: DetectorKind,
    descriptor_kind: DescriptorKind,
    detector: Engine,
    /// `None` when the descriptor is the detector's own algorithm (same object).
    descriptor: Option<Engine>,
    repeat_detection: u32,
}

impl FeatureExtractor {
    /// An extractor of `detector` keypoints described by `descriptor`, with the detectors'
    /// parameters from `params`; fails when OpenCV (or XFeat) cannot create either.
    pub fn new(
        detector: DetectorKind,
        descriptor: DescriptorKind,
        params: &DetectorParams,
    ) -> Result<Self, VisionError> {
        let same_algorithm = detector.name() == descriptor.name();
        if matches!(descriptor, DescriptorKind::External(_)) && !same_algorithm {
            return Err(VisionError::ExternalDescriptorAlone {
                descriptor,
                detector,
            });
        }
        let detector_engine = Engine::new(detector, params)?;
        let descriptor_engine = if same_algorithm {
            None
        } else {
            Some(Engine::new(descriptor_as_detector(descriptor), params)?)
        };
        Ok(Self {
            detector_kind: detector,
            descriptor_kind: descriptor,
            detector: detector_engine,
            descriptor: descriptor_engine,
            repeat_detection: params.repeat_detection.max(1),
        })
    }

    /// The detector.
    pub fn detector_kind(&self) -> DetectorKind {
        self.detector_kind
    }

    /// The descriptor.
    pub fn descriptor_kind(&self) -> DescriptorKind {
        self.descriptor_kind
    }

    /// An external detector's process id while one runs for this extractor (a process that
    /// faulted is gone, and a new one starts at the next image).
    pub fn external_process_id(&self) -> Option<u32> {
        match &self.detector {
            Engine::External(ExternalEngine {
                process: Some(p), ..
            }) => Some(p.pid()),
            _ => None,
        }
    }

    /// The external detector's own reported time since this was last called (ms); `None` for
    /// the built-in detectors.
    pub fn take_external_detector_ms(&mut self) -> Option<f64> {
        match &mut self.detector {
            Engine::External(e) => Some(std::mem::take(&mut e.reported_ms)),
            _ => None,
        }
    }

    /// Detects keypoints in a grayscale image.
    pub fn detect(&mut self, image: &GrayImage) -> Result<Vec<Keypoint>, VisionError> {
        match &mut self.detector {
            Engine::OpenCv(detector) => {
                let mat = gray_as_mat(image)?;
                let mut kps = Vector::<KeyPoint>::new();
                for _ in 0..self.repeat_detection {
                    kps.clear();
                    detector.detect(&mat, &mut kps, &opencv::core::no_array())?;
                }
                Ok(keypoints_from_cv(&kps))
            }
            Engine::Xfeat { net, params } => {
                let mut features = Vec::new();
                for _ in 0..self.repeat_detection {
                    features = net.detect_and_compute(image, params)?.keypoints;
                }
                Ok(xfeat_keypoints(&features))
            }
            Engine::External(_) => Ok(self.external_detect(image, true)?.keypoints),
        }
    }

    /// One image through the external detector; a process that faulted is dropped (killed),
    /// so the next job starts a new one.
    /// With `keep_for_describe`, the reply is kept for [`Self::describe`] (a copy of the image
    /// beside it: the detect-then-describe path only, not [`Self::extract`]'s).
    fn external_detect(
        &mut self,
        image: &GrayImage,
        keep_for_describe: bool,
    ) -> Result<ExternalReply, VisionError> {
        let Engine::External(engine) = &mut self.detector else {
            return Err(VisionError::NotOpenCv {
                detector: self.detector_kind,
            });
        };
        let slot = &mut engine.process;
        let process = match slot {
            Some(p) => p,
            None => slot.insert(external::checkout(match self.detector_kind {
                DetectorKind::External(id) => id,
                other => return Err(VisionError::NotOpenCv { detector: other }),
            })?),
        };
        let mut reply = process.detect(image);
        for _ in 1..self.repeat_detection {
            if reply.is_err() {
                break;
            }
            reply = process.detect(image);
        }
        match &reply {
            Err(_) => *slot = None,
            Ok(r) if !keep_for_describe => engine.reported_ms += r.detector_ms,
            Ok(r) => {
                engine.reported_ms += r.detector_ms;
                if engine.recent.len() >= EXTERNAL_REPLIES_KEPT {
                    engine.recent.remove(0);
                }
                engine.recent.push((image.clone(), r.clone()));
            }
        }
        reply
    }

    /// Whether the descriptor is the detector's own algorithm (ORB, BRISK, KAZE, AKAZE, SIFT,
    /// XFeat with their native descriptors).
    pub fn is_native(&self) -> bool {
        self.descriptor.is_none()
    }

    /// Detects and describes in one OpenCV call when the descriptor is the detector's own:
    /// KAZE and AKAZE build their nonlinear scale space once instead of twice. Otherwise
    /// detection, then description of OpenCV's keypoints as they are (no copy in between).
    pub fn detect_and_describe(
        &mut self,
        image: &GrayImage,
    ) -> Result<(Vec<Keypoint>, Descriptors), VisionError> {
        let e = self.extract(image)?;
        Ok((e.keypoints, e.descriptors))
    }

    /// [`Self::detect_and_describe`] with the time of each step. The times include copying the
    /// result out and releasing OpenCV's buffers (for KAZE a large part; docs/performance.md):
    /// the steps as a caller pays for them.
    pub fn extract(&mut self, image: &GrayImage) -> Result<Extraction, VisionError> {
        let start = Instant::now();
        if matches!(self.detector, Engine::External(_)) && self.descriptor.is_none() {
            let reply = self.external_detect(image, false)?;
            return Ok(Extraction {
                keypoints: reply.keypoints,
                descriptors: reply.descriptors,
                detect_ms: ms_since(start),
                describe_ms: 0.0,
                external_detector_ms: Some(reply.detector_ms),
            });
        }
        let (keypoints, descriptors, detect_ms) = self.extract_untimed(image)?;
        let total_ms = ms_since(start);
        let (detect_ms, describe_ms) = match detect_ms {
            Some(detect_ms) => (detect_ms, total_ms - detect_ms),
            None => (total_ms, 0.0),
        };
        Ok(Extraction {
            keypoints,
            descriptors,
            detect_ms,
            describe_ms,
            external_detector_ms: None,
        })
    }

    /// Keypoints, descriptors and, when detection and description are separate calls, the
    /// detection's time; OpenCV's objects are released before it returns.
    fn extract_untimed(
        &mut self,
        image: &GrayImage,
    ) -> Result<(Vec<Keypoint>, Descriptors, Option<f64>), VisionError> {
        let start = Instant::now();
        let separate = self.descriptor.is_some() || self.repeat_detection > 1;
        let (keypoints, descriptors, detect_ms) = match (&mut self.detector, separate) {
            (Engine::Xfeat { net, params }, false) => {
                let f = net.detect_and_compute(image, params)?;
                (
                    xfeat_keypoints(&f.keypoints),
                    xfeat_descriptors(f.descriptors),
                    None,
                )
            }
            (Engine::OpenCv(detector), false) => {
                let mat = gray_as_mat(image)?;
                let mut kps = Vector::<KeyPoint>::new();
                let mut desc = Mat::default();
                detector.detect_and_compute(
                    &mat,
                    &opencv::core::no_array(),
                    &mut kps,
                    &mut desc,
                    false,
                )?;
                let keypoints = keypoints_from_cv(&kps);
                (
                    keypoints,
                    Descriptors::from_mat(&desc, self.descriptor_kind)?,
                    None,
                )
            }
            (Engine::OpenCv(detector), true)
                if !matches!(self.descriptor, Some(Engine::Xfeat { .. })) =>
            {
                // OpenCV's keypoints go from detect into compute as they are (no copy).
                let mat = gray_as_mat(image)?;
                let mut kps = Vector::<KeyPoint>::new();
                let mut desc = Mat::default();
                for _ in 0..self.repeat_detection {
                    kps.clear();
                    detector.detect(&mat, &mut kps, &opencv::core::no_array())?;
                }
                let detect_ms = ms_since(start);
                let extractor = match &mut self.descriptor {
                    Some(Engine::OpenCv(d)) => d,
                    _ => detector,
                };
                if !kps.is_empty() {
                    extractor.compute(&mat, &mut kps, &mut desc)?;
                }
                let keypoints = keypoints_from_cv(&kps);
                let descriptors = Descriptors::from_mat(&desc, self.descriptor_kind)?;
                (keypoints, descriptors, Some(detect_ms))
            }
            (Engine::External(_), false) => {
                let reply = self.external_detect(image, false)?;
                (reply.keypoints, reply.descriptors, None)
            }
            (_, true) => {
                let detected = self.detect(image)?;
                let detect_ms = ms_since(start);
                let (kept, descriptors) = self.describe(image, &detected)?;
                (kept, descriptors, Some(detect_ms))
            }
        };
        if descriptors.len() != keypoints.len() {
            return Err(VisionError::DescriptorRows {
                descriptor: self.descriptor_kind,
                rows: descriptors.len(),
                keypoints: keypoints.len(),
            });
        }
        Ok((keypoints, descriptors, detect_ms))
    }

    /// Describes keypoints. The descriptor may drop keypoints it cannot describe (near the
    /// border); the keypoints returned are the ones the descriptor rows belong to.
    pub fn describe(
        &mut self,
        image: &GrayImage,
        keypoints: &[Keypoint],
    ) -> Result<(Vec<Keypoint>, Descriptors), VisionError> {
        let engine = self.descriptor.as_mut().unwrap_or(&mut self.detector);
        match engine {
            Engine::External(e) => e
                .recent
                .iter()
                .rev()
                .find(|(seen, reply)| seen == image && reply.keypoints == keypoints)
                .map(|(_, reply)| (reply.keypoints.clone(), reply.descriptors.clone()))
                .ok_or(VisionError::ExternalDescriptorAlone {
                    descriptor: self.descriptor_kind,
                    detector: self.detector_kind,
                }),
            Engine::Xfeat { net, .. } => {
                let points: Vec<(f32, f32)> = keypoints.iter().map(|k| (k.x, k.y)).collect();
                let data = if points.is_empty() {
                    Vec::new()
                } else {
                    net.describe(image, &points)?
                };
                Ok((keypoints.to_vec(), xfeat_descriptors(data)))
            }
            Engine::OpenCv(extractor) => {
                let mat = gray_as_mat(image)?;
                let mut kps = keypoints_to_cv(keypoints)?;
                let mut desc = Mat::default();
                if !kps.is_empty() {
                    extractor.compute(&mat, &mut kps, &mut desc)?;
                }
                let kept = keypoints_from_cv(&kps);
                let descriptors = Descriptors::from_mat(&desc, self.descriptor_kind)?;
                if descriptors.len() != kept.len() {
                    return Err(VisionError::DescriptorRows {
                        descriptor: self.descriptor_kind,
                        rows: descriptors.len(),
                        keypoints: kept.len(),
                    });
                }
                Ok((kept, descriptors))
            }
        }
    }
}

fn descriptor_as_detector(d: DescriptorKind) -> DetectorKind {
    match d {
        DescriptorKind::Orb => DetectorKind::Orb,
        DescriptorKind::Brisk => DetectorKind::Brisk,
        DescriptorKind::Kaze => DetectorKind::Kaze,
        DescriptorKind::Akaze => DetectorKind::Akaze,
        DescriptorKind::Sift => DetectorKind::Sift,
        DescriptorKind::Xfeat => DetectorKind::Xfeat,
        DescriptorKind::External(id) => DetectorKind::External(id),
    }
}

fn diffusivity(d: Diffusivity) -> KAZE_DiffusivityType {
    match d {
        Diffusivity::PmG1 => KAZE_DiffusivityType::DIFF_PM_G1,
        Diffusivity::PmG2 => KAZE_DiffusivityType::DIFF_PM_G2,
        Diffusivity::Weickert => KAZE_DiffusivityType::DIFF_WEICKERT,
        Diffusivity::Charbonnier => KAZE_DiffusivityType::DIFF_CHARBONNIER,
    }
}

fn create(kind: DetectorKind, p: &DetectorParams) -> Result<Ptr<Feature2D>, VisionError> {
    Ok(match kind {
        DetectorKind::Fast => {
            let typ = match p.fast.kind {
                FastType::Type5_8 => FastFeatureDetector_DetectorType::TYPE_5_8,
                FastType::Type7_12 => FastFeatureDetector_DetectorType::TYPE_7_12,
                FastType::Type9_16 => FastFeatureDetector_DetectorType::TYPE_9_16,
            };
            FastFeatureDetector::create(p.fast.threshold, p.fast.nonmax_suppression, typ)?.into()
        }
        DetectorKind::Gftt => GFTTDetector::create(
            p.gftt.max_corners,
            p.gftt.quality_level,
            p.gftt.min_distance,
            p.gftt.block_size,
            p.gftt.use_harris_detector,
            p.gftt.k,
        )?
        .into(),
        DetectorKind::Orb => {
            let score = match p.orb.score_type {
                OrbScore::Harris => ORB_ScoreType::HARRIS_SCORE,
                OrbScore::Fast => ORB_ScoreType::FAST_SCORE,
            };
            ORB::create(
                p.orb.nfeatures,
                p.orb.scale_factor,
                p.orb.nlevels,
                p.orb.edge_threshold,
                p.orb.first_level,
                p.orb.wta_k,
                score,
                p.orb.patch_size,
                p.orb.fast_threshold,
            )?
            .into()
        }
        DetectorKind::Brisk => {
            BRISK::create(p.brisk.thresh, p.brisk.octaves, p.brisk.pattern_scale)?.into()
        }
        DetectorKind::Kaze => KAZE::create(
            p.kaze.extended,
            p.kaze.upright,
            p.kaze.threshold,
            p.kaze.n_octaves,
            p.kaze.n_octave_layers,
            diffusivity(p.kaze.diffusivity),
        )?
        .into(),
        DetectorKind::Akaze => AKAZE::create(
            AKAZE_DescriptorType::DESCRIPTOR_MLDB,
            p.akaze.descriptor_size,
            p.akaze.descriptor_channels,
            p.akaze.threshold,
            p.akaze.n_octaves,
            p.akaze.n_octave_layers,
            diffusivity(p.akaze.diffusivity),
        )?
        .into(),
        DetectorKind::Sift => SIFT::create(
            p.sift.nfeatures,
            p.sift.n_octave_layers,
            p.sift.contrast_threshold,
            p.sift.edge_threshold,
            p.sift.sigma,
        )?
        .into(),
        DetectorKind::Xfeat | DetectorKind::External(_) => {
            return Err(VisionError::NotOpenCv { detector: kind })
        }
    })
}
