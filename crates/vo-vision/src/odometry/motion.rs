//! The frame's motion: estimated from its temporal matches (RANSAC PnP, the pose refinement on
//! both images of both frames, a plausibility check), and the constant-velocity prior that
//! predicts it.

use nalgebra::{Point2, Point3};
use vo_config::OdometryConfig;
use vo_geometry::{Pose, StereoRig};

use super::disparity_offset::{OffsetEstimate, OffsetObservation};
use super::record::{Loss, LossCause};
use super::reference::Reference;
use super::stereo_frame::StereoFeatures;
use crate::matching::RadiusMatch;
use crate::pnp::{refine_lm, solve_pnp_ransac, PnpSolution};
use crate::refine::{
    refine_two_frame_with, residuals, StereoObservation, TwoFrameObservation, TwoFrameOptions,
};

/// PnP's support of a motion: the counts a frame's record reports (also for a motion rejected
/// after PnP).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Support {
    pub(super) inliers: usize,
    pub(super) outliers: usize,
}

impl Support {
    fn of(inliers: usize, matches: usize) -> Self {
        Self {
            inliers,
            outliers: matches - inliers,
        }
    }
}

/// A motion estimated from the temporal matches.
pub(super) struct MotionEstimate {
    pub(super) t_cur_ref: Pose,
    pub(super) support: Support,
    /// Indices (into the matches) of the inliers the pose was last refined on.
    pub(super) inliers: Vec<usize>,
    /// What the frame teaches the running disparity offset, when it is learnt.
    pub(super) offset_update: Option<OffsetObservation>,
}

/// Why no motion was estimated, with the support PnP found before it was rejected.
pub(super) struct MotionFailure {
    pub(super) loss: Loss,
    pub(super) support: Support,
}

impl MotionFailure {
    /// A failure before PnP found any support.
    fn unsupported(loss: Loss) -> Self {
        Self {
            loss,
            support: Support::default(),
        }
    }
}

/// What motion estimation reads of the odometry.
pub(super) struct MotionEstimator<'a> {
    pub(super) config: &'a OdometryConfig,
    pub(super) rig: &'a StereoRig,
    /// The disparity offset learnt so far, which the refinement holds δ to and teaches.
    pub(super) disparity_offset: &'a OffsetEstimate,
}

impl MotionEstimator<'_> {
    /// `T_cur_ref` from temporal matches and their current pixels: RANSAC PnP, then the stereo
    /// (or left-image) refinement, then a plausibility check.
    pub(super) fn estimate_motion(
        &self,
        reference: &Reference,
        current: &StereoFeatures,
        matches: &[RadiusMatch],
        pixels: &[Point2<f64>],
    ) -> Result<MotionEstimate, MotionFailure> {
        let min_inliers = self.config.pnp.min_inliers;
        if matches.len() < min_inliers {
            return Err(MotionFailure::unsupported((
                LossCause::TooFewMatches,
                format!(
                    "{} temporal matches, fewer than {min_inliers}",
                    matches.len()
                ),
            )));
        }
        let points: Vec<Point3<f64>> = matches.iter().map(|m| reference.points[m.query]).collect();
        let solution = solve_pnp_ransac(&points, pixels, &self.rig.camera, &self.config.pnp, None)
            .map_err(|e| {
                MotionFailure::unsupported((LossCause::OpenCvError, format!("PnP failed: {e}")))
            })?
            .ok_or_else(|| {
                MotionFailure::unsupported((
                    LossCause::TooFewInliers,
                    "PnP RANSAC found no solution".to_string(),
                ))
            })?;
        let support = Support::of(solution.inliers.len(), matches.len());
        if solution.inliers.len() < min_inliers {
            return Err(MotionFailure {
                loss: (
                    LossCause::TooFewInliers,
                    format!(
                        "{} PnP inliers, fewer than {min_inliers}",
                        solution.inliers.len()
                    ),
                ),
                support,
            });
        }
        let estimate = if self.config.pnp.stereo_refinement {
            self.refine_with_stereo(reference, current, matches, pixels, solution)
        } else {
            let pts: Vec<Point3<f64>> = solution.inliers.iter().map(|&i| points[i]).collect();
            let pxs: Vec<Point2<f64>> = solution.inliers.iter().map(|&i| pixels[i]).collect();
            let t_cur_ref = refine_lm(&pts, &pxs, &self.rig.camera, &solution.pose)
                .map_err(|e| MotionFailure {
                    loss: (LossCause::OpenCvError, format!("LM refinement failed: {e}")),
                    support,
                })?
                .unwrap_or(solution.pose);
            MotionEstimate {
                t_cur_ref,
                support,
                inliers: solution.inliers,
                offset_update: None,
            }
        };
        let t = estimate.t_cur_ref.translation.vector.norm();
        if !t.is_finite() || t > self.config.pnp.max_translation_per_frame_m {
            return Err(MotionFailure {
                loss: (
                    LossCause::ImplausibleMotion,
                    format!("implausible motion of {t:.1} m in one frame"),
                ),
                support: estimate.support,
            });
        }
        Ok(estimate)
    }

    /// Refines RANSAC's pose on both images of both frames: a few Gauss–Newton steps on its
    /// inliers, inliers re-selected under that pose (RANSAC chose them on the left image only,
    /// against unrefined points), then the adjustment to convergence on them, which also gives
    /// the frame's estimate of the disparity offset.
    fn refine_with_stereo(
        &self,
        reference: &Reference,
        current: &StereoFeatures,
        matches: &[RadiusMatch],
        pixels: &[Point2<f64>],
        solution: PnpSolution,
    ) -> MotionEstimate {
        let observations: Vec<TwoFrameObservation> = matches
            .iter()
            .zip(pixels)
            .map(|(m, px)| {
                let (ref_left, ref_right_x) = reference.observations[m.query];
                TwoFrameObservation {
                    point: reference.points[m.query],
                    ref_left,
                    ref_right_x,
                    cur_left: *px,
                    // The right column moves with the KLT correction of the left one.
                    cur_right_x: current.right_x[m.target]
                        .map(|xr| xr + (px.x - f64::from(current.left[m.target].x))),
                }
            })
            .collect();
        let inlier_obs: Vec<TwoFrameObservation> =
            solution.inliers.iter().map(|&i| observations[i]).collect();
        // The pose uses the sequence's offset as it stands (a frame's own estimate is noisier
        // than the running one; during the warm-up δ is adjusted with it under the running
        // estimate); one more Gauss–Newton step with δ free, at the converged pose and points,
        // only teaches the running estimate.
        let held = self
            .disparity_offset
            .held(&self.config.stereo.offset_learning);
        let refinement = &self.config.refinement;
        let first = refine_two_frame_with(
            &solution.pose,
            &inlier_obs,
            self.rig,
            &TwoFrameOptions {
                offset_prior: held,
                max_iterations: refinement.reselection_iterations,
                learn_offset: None,
                scale_by_residuals: true,
                huber_threshold_px: refinement.huber_threshold_px,
                converged_step: refinement.converged_step,
            },
        );
        let offset = if held.is_some() {
            first.disparity_offset_px
        } else {
            0.0
        };
        let first = first.pose;
        let reselected: Vec<usize> = (0..observations.len())
            .filter(|&i| {
                let o = &observations[i];
                let s = StereoObservation {
                    point: o.point,
                    left: o.cur_left,
                    right_x: o.cur_right_x.map(|x| x - offset),
                };
                residuals(&first, &s, self.rig).is_some_and(|(r, _)| {
                    r.x.hypot(r.y) < refinement.reselection_threshold_px
                        && r.z.abs() < refinement.reselection_threshold_px
                })
            })
            .collect();
        if reselected.len() < self.config.pnp.min_inliers {
            return MotionEstimate {
                t_cur_ref: first,
                support: Support::of(solution.inliers.len(), matches.len()),
                inliers: solution.inliers,
                offset_update: None,
            };
        }
        let reselected_obs: Vec<TwoFrameObservation> =
            reselected.iter().map(|&i| observations[i]).collect();
        let refined = refine_two_frame_with(
            &first,
            &reselected_obs,
            self.rig,
            &TwoFrameOptions {
                offset_prior: held,
                max_iterations: refinement.max_iterations,
                learn_offset: self
                    .disparity_offset
                    .prior(&self.config.stereo.offset_learning),
                scale_by_residuals: true,
                huber_threshold_px: refinement.huber_threshold_px,
                converged_step: refinement.converged_step,
            },
        );
        MotionEstimate {
            t_cur_ref: refined.pose,
            support: Support::of(reselected.len(), matches.len()),
            inliers: reselected,
            offset_update: self
                .disparity_offset
                .is_enabled()
                .then_some(OffsetObservation {
                    offset_px: refined.disparity_offset_px,
                    information: refined.disparity_offset_information,
                }),
        }
    }
}

/// The constant-velocity motion prior: the last tracked motion, per frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct MotionPrior {
    /// `T_cur_prev` of the last tracked frame pair.
    pub(super) velocity: Option<Pose>,
    /// Whether the last frame was tracked: after a loss the prior is stale (it did not see the
    /// motion that lost the track), so the next frame searches the wide window.
    pub(super) last_tracked: bool,
}

impl MotionPrior {
    /// Takes a tracked motion `T_cur_ref` over `frames` frames as the velocity.
    pub(super) fn learn(&mut self, t_cur_ref: &Pose, frames: usize) {
        self.velocity = Some(if frames == 1 {
            *t_cur_ref
        } else {
            scale_motion(t_cur_ref, 1.0 / frames as f64)
        });
    }

    /// `T_cur_prev` predicted for a frame `gap` frames after the last one.
    pub(super) fn predicted_motion(&self, gap: usize) -> Pose {
        match self.velocity {
            Some(v) => scale_motion(&v, gap as f64),
            None => Pose::identity(),
        }
    }

    /// The name of the motion a lost frame is carried on with, for its record.
    pub(super) fn fallback_name(&self) -> &'static str {
        if self.velocity.is_some() {
            "constant_velocity"
        } else {
            "identity"
        }
    }
}

/// The motion `s` times as far along the same screw (s = 2: twice; 0.5: half).
pub(super) fn scale_motion(motion: &Pose, s: f64) -> Pose {
    let rotation = nalgebra::UnitQuaternion::from_scaled_axis(motion.rotation.scaled_axis() * s);
    Pose::from_parts(
        nalgebra::Translation3::from(motion.translation.vector * s),
        rotation,
    )
}
