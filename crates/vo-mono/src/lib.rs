//! The monocular visual odometry of the course-project report "Locally Consistent Visual
//! Odometry Pipeline" (VAMR, Scaramuzza's class; `shared/seeds/000_9b2bbdbf1b1c0374.txt`):
//!
//! - **Bootstrap** (§2.1): SIFT on two frames, brute-force matching with the ratio test, the
//!   5-point essential matrix in RANSAC, `recoverPose`, triangulation.
//! - **Continuous operation** (§2.2–2.4): KLT tracks landmarks and candidates; P3P RANSAC
//!   and a pose-only refinement; candidates are triangulated once their bearing has turned by
//!   α; new candidates are SIFT features not matched to the last detection's.
//! - **Recovery** (§3.1): too few landmarks and the pipeline bootstraps again.
//!
//! Scale is unobservable: poses are up to one scale (the first baseline is 1) unless
//! [`ScaleSource::GroundTruth`] is chosen.

#![warn(missing_docs)]

pub mod cv;
pub mod dataset;
pub mod geometry;
pub mod odometry;
pub mod runner;

pub use dataset::{MonoLayout, MonoSequence};
pub use odometry::{MonoFrameRecord, MonoOdometry, MonoStatus, MonoTimings, ScaleSource};
pub use runner::{run_mono, run_mono_viewed, MonoRunOutput, MonoSummary, MonoViewer};
