//! OpenCV-backed vision.
pub use opencv;
