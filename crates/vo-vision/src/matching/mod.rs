//! Descriptor matching restricted by geometry (plain Rust, no OpenCV): stereo candidates in the
//! epipolar band at a positive disparity, temporal candidates near a predicted position. Both
//! are k = 2 nearest neighbours with Lowe's ratio test; brute force over the whole image is
//! never needed.
//!
//! Both matchers copy the target keypoints' positions and descriptor rows, once per call, into
//! the order their searches visit them, so each search reads contiguous runs; the two nearest
//! candidates are kept branch-free as packed `(distance key, position)` words (see
//! `Nearest`). The result is the same as offering the candidates one by one in visiting
//! order: ties for the best go to the first visited, the second distance is the second
//! smallest of all, and a right (target) keypoint's best query is the smallest index among
//! equals. Binary descriptors take eight candidates a step where the CPU has AVX-512 with
//! VPOPCNTQ or AVX2 (the process's kernel level, [`crate::simd`]); the plain loops are the
//! fallback and the reference the kernels are tested against. There, stereo matching of binary
//! rows of at most 64 bytes is organised by row tiles instead of per left keypoint
//! (`StereoTiles`): it compares the same pairs with the same packed keys, so it returns the
//! same matches.

// Imports go one way, up: `nearest`, `avx2_limits`, `lanes` and `grid` import no other module
// of the matcher; `row_bins` takes `nearest`'s bounds; the kernels (`avx2`, `avx512`) take the
// types of `lanes`, `nearest` and `row_bins`; `metric` dispatches to the kernels; `radius` and
// `stereo` match through `metric`; this module only re-exports.

mod avx2_limits;
mod grid;
mod lanes;
mod metric;
mod nearest;
mod radius;
mod row_bins;
mod stereo;

pub use grid::KeypointGrid;
pub use metric::{compatible, descriptor_distance, hamming};
pub use radius::{radius_match, radius_match_at, RadiusMatch};
pub use stereo::{stereo_match, stereo_match_at, StereoMatch};

/// AVX2: eight 32-bit packed lanes a step, popcounts by nibble table.
#[cfg(target_arch = "x86_64")]
mod avx2;
/// AVX-512 (VPOPCNTQ): eight 64-bit lanes a step.
#[cfg(target_arch = "x86_64")]
mod avx512;

#[cfg(test)]
mod tests;
