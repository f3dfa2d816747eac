//! The fast path of the keypoint conversions: `std::vector<cv::KeyPoint>`'s elements read and
//! written in place. The opencv crate exposes a vector's elements one boxed copy at a time and
//! no pointer to its data; this module reads the vector's first two words as its `begin` and
//! `end` pointers, which it trusts only after a probe vector read both ways agreed, once per
//! process. Off with `--no-default-features` (the feature `raw-keypoint-layout`): every
//! conversion then goes through the accessors.

use std::sync::OnceLock;

use opencv::core::{KeyPoint, Vector};
use opencv::prelude::*;

use super::accessors::keypoint_via_accessors;
use crate::Keypoint;

/// `cv::KeyPoint`'s data members in declaration order (`Point2f pt; float size, angle,
/// response; int octave, class_id;`), a standard-layout class.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RawKeyPoint {
    x: f32,
    y: f32,
    size: f32,
    angle: f32,
    response: f32,
    octave: i32,
    class_id: i32,
}

impl From<RawKeyPoint> for Keypoint {
    fn from(k: RawKeyPoint) -> Self {
        Self {
            x: k.x,
            y: k.y,
            size: k.size,
            angle: k.angle,
            response: k.response,
            octave: k.octave,
            class_id: k.class_id,
        }
    }
}

impl From<&Keypoint> for RawKeyPoint {
    fn from(k: &Keypoint) -> Self {
        Self {
            x: k.x,
            y: k.y,
            size: k.size,
            angle: k.angle,
            response: k.response,
            octave: k.octave,
            class_id: k.class_id,
        }
    }
}

/// The elements of a `std::vector<cv::KeyPoint>` as a slice, when its storage can be seen
/// directly: the bindings expose `KeyPoint`s one boxed copy at a time (a heap allocation and
/// eight FFI calls per keypoint; its cost: docs/performance.md), and no pointer to the data. `std::vector` stores `[begin, end, capacity end)` pointers first in
/// libstdc++, libc++ and MSVC alike; the layout is trusted only if [`raw_layout_verified`]
/// found it on a probe vector, and each vector's `end − begin` must agree with its length.
pub(super) fn raw_elements(keypoints: &Vector<KeyPoint>) -> Option<*mut RawKeyPoint> {
    let n = keypoints.len();
    if n == 0 || !cfg!(feature = "raw-keypoint-layout") || !raw_layout_verified() {
        return None;
    }
    storage(keypoints, n)
}

/// The `begin` pointer a `std::vector<cv::KeyPoint>` starts with, if it and the `end` pointer
/// after it span `n` aligned elements.
fn storage(keypoints: &Vector<KeyPoint>, n: usize) -> Option<*mut RawKeyPoint> {
    // SAFETY: `as_raw` points at a live `std::vector<cv::KeyPoint>` (the bindings' boxed
    // object) borrowed for this call; every `std::vector` implementation starts with at
    // least two pointers (begin, end), so reading two pointer-sized words stays inside it.
    let (begin, end) = unsafe {
        let words = keypoints.as_raw() as *const *mut RawKeyPoint;
        (words.read(), words.add(1).read())
    };
    let bytes = (end as usize).checked_sub(begin as usize)?;
    (!begin.is_null() && begin.is_aligned() && bytes == n * std::mem::size_of::<RawKeyPoint>())
        .then_some(begin)
}

/// Whether `std::vector<cv::KeyPoint>` has the layout [`raw_elements`] assumes: checked once
/// per process on a vector of distinct keypoints, read both ways.
fn raw_layout_verified() -> bool {
    static VERIFIED: OnceLock<bool> = OnceLock::new();
    *VERIFIED.get_or_init(|| {
        let expected: Vec<Keypoint> = (0..3)
            .map(|i| {
                let f = i as f32;
                Keypoint {
                    x: 1.5 + f,
                    y: 2.25 + f,
                    size: 3.0 + f,
                    angle: 45.0 + f,
                    response: 0.125 + f,
                    octave: 7 + i,
                    class_id: -3 - i,
                }
            })
            .collect();
        let mut probe = Vector::<KeyPoint>::new();
        for k in &expected {
            match KeyPoint::new_coords(k.x, k.y, k.size, k.angle, k.response, k.octave, k.class_id)
            {
                Ok(cv) => probe.push(cv),
                Err(_) => return false,
            }
        }
        // The probe's pointers are read, not yet trusted: checked against what was pushed.
        let Some(begin) = storage(&probe, expected.len()) else {
            return false;
        };
        // SAFETY: begin..end spans `expected.len()` aligned elements of the probe's storage
        // (checked by `storage`), alive while `probe` is.
        let raw = unsafe { std::slice::from_raw_parts(begin.cast_const(), expected.len()) };
        raw.iter()
            .zip(&expected)
            .all(|(r, e)| Keypoint::from(*r) == *e)
            && probe
                .iter()
                .zip(&expected)
                .all(|(k, e)| keypoint_via_accessors(&k) == *e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_raw_keypoint_layout_is_verified_on_this_platform() {
        // The probe must hold here (Linux, libstdc++), feature or not: the fallback is only a
        // safety net.
        assert!(raw_layout_verified());
        let cv = Vector::<KeyPoint>::new();
        assert!(raw_elements(&cv).is_none(), "empty vectors use no pointers");
    }

    #[test]
    fn the_fast_path_is_taken_exactly_when_the_feature_is_on() {
        let mut cv = Vector::<KeyPoint>::new();
        cv.push(KeyPoint::new_coords(1.0, 2.0, 3.0, 4.0, 5.0, 6, 7).unwrap());
        assert_eq!(
            raw_elements(&cv).is_some(),
            cfg!(feature = "raw-keypoint-layout")
        );
    }
}
