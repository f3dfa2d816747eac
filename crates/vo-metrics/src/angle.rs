//! The angle of a rotation, as the error metrics measure it.

use nalgebra::UnitQuaternion;

/// The rotation angle in [0, π] radians, computed as 2·atan2(‖v‖, |w|): unlike 2·acos(|w|) it
/// keeps full relative precision for the small angles that errors are made of.
pub fn angle_rad(q: &UnitQuaternion<f64>) -> f64 {
    let c = q.coords; // (i, j, k, w)
    2.0 * c.xyz().norm().atan2(c.w.abs())
}

/// [`angle_rad`] in degrees.
pub fn angle_deg(q: &UnitQuaternion<f64>) -> f64 {
    angle_rad(q).to_degrees()
}
