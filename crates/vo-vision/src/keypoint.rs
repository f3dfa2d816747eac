//! Keypoints and descriptors as plain Rust values: what the matchers, the odometry and the
//! harness work on. The OpenCV side ([`crate::features`], [`crate::convert`]) converts into
//! them at the edge.

/// A keypoint in plain Rust: position (px), scale and orientation as the detector gave them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    /// Column (px).
    pub x: f32,
    /// Row (px).
    pub y: f32,
    /// Diameter of the keypoint's neighbourhood (px), as OpenCV's `KeyPoint::size`.
    pub size: f32,
    /// Orientation (degrees, clockwise in image coordinates; -1 when the detector gives none),
    /// as OpenCV's `KeyPoint::angle`.
    pub angle: f32,
    /// The detector's strength of the keypoint (XFeat's score): larger is stronger.
    pub response: f32,
    /// The pyramid octave, as OpenCV's `KeyPoint::octave` (SIFT packs its layer in too; 0 for
    /// XFeat).
    pub octave: i32,
    /// OpenCV's `KeyPoint::class_id` (-1 unless the detector sets it).
    pub class_id: i32,
}

/// Descriptors, one row per keypoint: bytes compared by Hamming distance, or floats by L2.
#[derive(Debug, Clone, PartialEq)]
pub enum Descriptors {
    /// Binary descriptors (ORB, BRISK, AKAZE), compared by Hamming distance.
    Binary {
        /// The rows, one after the other.
        data: Vec<u8>,
        /// Bytes in one row.
        bytes_per_row: usize,
    },
    /// Float descriptors (KAZE, SIFT, XFeat), compared by L2 distance.
    Float {
        /// The rows, one after the other.
        data: Vec<f32>,
        /// Values in one row.
        dims: usize,
    },
}

impl Descriptors {
    /// The number of rows (descriptors).
    pub fn len(&self) -> usize {
        match self {
            Self::Binary {
                data,
                bytes_per_row,
            } => data.len() / (*bytes_per_row).max(1),
            Self::Float { data, dims } => data.len() / (*dims).max(1),
        }
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// An empty set of the same kind and width.
    pub fn empty_like(&self) -> Self {
        match self {
            Self::Binary { bytes_per_row, .. } => Self::Binary {
                data: Vec::new(),
                bytes_per_row: *bytes_per_row,
            },
            Self::Float { dims, .. } => Self::Float {
                data: Vec::new(),
                dims: *dims,
            },
        }
    }

    /// The rows at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Self {
        match self {
            Self::Binary {
                data,
                bytes_per_row,
            } => {
                let w = *bytes_per_row;
                let mut out = Vec::with_capacity(indices.len() * w);
                for &i in indices {
                    out.extend_from_slice(&data[i * w..(i + 1) * w]);
                }
                Self::Binary {
                    data: out,
                    bytes_per_row: w,
                }
            }
            Self::Float { data, dims } => {
                let w = *dims;
                let mut out = Vec::with_capacity(indices.len() * w);
                for &i in indices {
                    out.extend_from_slice(&data[i * w..(i + 1) * w]);
                }
                Self::Float { data: out, dims: w }
            }
        }
    }
}
