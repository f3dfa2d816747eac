//! The odometry's state between frames as a checkpoint, serialised exactly so that a restored
//! odometry continues bit for bit.

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};
use vo_dataset::GrayImage;
use vo_geometry::Pose;

use super::disparity_offset::OffsetEstimate;
use super::reference::Reference;
use super::window::{SlidingWindow, TrackPoint};
use crate::keypoint::Descriptors;
use crate::VisionError;

/// Everything [`StereoOdometry`](crate::StereoOdometry) carries from one frame to the next except the reference image,
/// which is re-read from the dataset (its frame number is here). Serialised exactly (shortest
/// round-trip floats; float descriptors as bits), a restored odometry continues bit for bit as
/// the original would have.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OdometryCheckpoint {
    pub(super) reference: Option<ReferenceCheckpoint>,
    pub(super) velocity: Option<Pose>,
    pub(super) last_tracked: bool,
    pub(super) disparity_offset: OffsetEstimate,
    pub(super) last_frame: Option<usize>,
    pub(super) last_image_hash: Option<u64>,
    pub(super) pose: Pose,
    /// The sliding window, with `odometry.backend: window`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) window: Option<SlidingWindow>,
}

/// The tracking reference without its image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct ReferenceCheckpoint {
    frame: usize,
    pose: Pose,
    points: Vec<Point3<f64>>,
    /// Left pixel and right column (`None` for NaN, which JSON cannot hold).
    observations: Vec<(Point2<f64>, Option<f64>)>,
    descriptors: DescriptorsCheckpoint,
    /// Each point's track in the sliding window (empty without one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    tracks: Vec<TrackPoint>,
}

/// The reference's descriptors, exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum DescriptorsCheckpoint {
    Binary {
        data: Vec<u8>,
        bytes_per_row: usize,
    },
    /// `f32::to_bits` of each value: exact without relying on decimal round trips of f32.
    Float {
        bits: Vec<u32>,
        dims: usize,
    },
}

impl OdometryCheckpoint {
    /// The frame number whose left image the restored odometry needs (its tracking reference).
    pub fn reference_frame(&self) -> Option<usize> {
        self.reference.as_ref().map(|r| r.frame)
    }
}

impl ReferenceCheckpoint {
    /// The reference as a checkpoint holds it (without its image).
    pub(super) fn of(r: &Reference) -> Self {
        Self {
            frame: r.frame,
            pose: r.pose,
            points: r.points.clone(),
            tracks: r.tracks.clone(),
            observations: r
                .observations
                .iter()
                .map(|&(px, x)| (px, (!x.is_nan()).then_some(x)))
                .collect(),
            descriptors: match &r.descriptors {
                Descriptors::Binary {
                    data,
                    bytes_per_row,
                } => DescriptorsCheckpoint::Binary {
                    data: data.clone(),
                    bytes_per_row: *bytes_per_row,
                },
                Descriptors::Float { data, dims } => DescriptorsCheckpoint::Float {
                    bits: data.iter().map(|v| v.to_bits()).collect(),
                    dims: *dims,
                },
            },
        }
    }

    /// The reference again, with its left image re-read from the dataset (required).
    pub(super) fn restore(self, image: Option<GrayImage>) -> Result<Reference, VisionError> {
        let r = self;
        let image = image.ok_or(VisionError::CheckpointImageMissing { frame: r.frame })?;
        let tracks_fit = r.tracks.is_empty() || r.tracks.len() == r.points.len();
        if r.points.len() != r.observations.len() || !tracks_fit {
            return Err(VisionError::CheckpointShape);
        }
        Ok(Reference {
            frame: r.frame,
            pose: r.pose,
            points: r.points,
            observations: r
                .observations
                .into_iter()
                .map(|(px, x)| (px, x.unwrap_or(f64::NAN)))
                .collect(),
            descriptors: match r.descriptors {
                DescriptorsCheckpoint::Binary {
                    data,
                    bytes_per_row,
                } => Descriptors::Binary {
                    data,
                    bytes_per_row,
                },
                DescriptorsCheckpoint::Float { bits, dims } => Descriptors::Float {
                    data: bits.into_iter().map(f32::from_bits).collect(),
                    dims,
                },
            },
            image,
            tracks: r.tracks,
        })
    }
}
