//! The slow path of the keypoint conversions, through the bindings' public accessors: the
//! fallback where the raw layout is off or not found, and what that layout is checked against.

use opencv::core::KeyPoint;
use opencv::prelude::*;

use crate::Keypoint;

/// One keypoint read through the bindings' accessors (one FFI call per field).
pub(super) fn keypoint_via_accessors(k: &KeyPoint) -> Keypoint {
    let pt = k.pt();
    Keypoint {
        x: pt.x,
        y: pt.y,
        size: k.size(),
        angle: k.angle(),
        response: k.response(),
        octave: k.octave(),
        class_id: k.class_id(),
    }
}
