//! Pose refinement on both images of the current stereo pair (plain Rust, nalgebra).
//!
//! PnP fits the reference frame's triangulated points to the current left image only, so the
//! depth error of those points (growing with Z²) leaks into the translation. Where the current
//! feature is itself stereo-matched, its right-image column constrains depth directly: the
//! refinement minimises the left and right reprojection errors together (the four-image
//! formulation of libviso2), Gauss–Newton with a Huber loss.

use nalgebra::{
    Matrix3, Matrix4, Point2, Point3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
    Vector4,
};
use vo_geometry::{Pose, StereoRig};

/// The default Huber threshold (px), the odometry's `refinement.huber_threshold_px`: residuals
/// beyond it are down-weighted linearly; inlier feature noise on KITTI is about a pixel.
pub const HUBER_THRESHOLD_PX: f64 = vo_config::DEFAULT_HUBER_THRESHOLD_PX;
/// The default Gauss–Newton iterations (the odometry's `refinement.max_iterations`); the PnP
/// start is close, so a few suffice.
pub const MAX_ITERATIONS: usize = vo_config::DEFAULT_REFINEMENT_MAX_ITERATIONS;
/// The default convergence bound of a Gauss–Newton step (radians / metres / px), the
/// odometry's `refinement.converged_step`. The Huber reweighting converges linearly, so a
/// tighter bound ran all iterations every time for nothing (docs/performance.md).
pub const CONVERGED_STEP: f64 = vo_config::DEFAULT_REFINEMENT_CONVERGED_STEP;

/// One correspondence: a reference-frame 3D point and where it is seen now.
#[derive(Debug, Clone, Copy)]
pub struct StereoObservation {
    /// The point in the reference left camera's frame (m).
    pub point: Point3<f64>,
    /// Where the point is seen in the current left image (px).
    pub left: Point2<f64>,
    /// The right-image column of the same feature, when it is stereo-matched in this frame.
    pub right_x: Option<f64>,
}

/// Left and right reprojection residuals of one observation under `pose` (`None` when the
/// point falls behind the camera).
pub fn residuals(
    pose: &Pose,
    obs: &StereoObservation,
    rig: &StereoRig,
) -> Option<(Vector3<f64>, bool)> {
    let y = pose * obs.point;
    if y.z <= 1e-6 {
        return None;
    }
    let c = &rig.camera;
    let u = c.fx * y.x / y.z + c.cx;
    let v = c.fy * y.y / y.z + c.cy;
    let ur = c.fx * (y.x - rig.baseline) / y.z + c.cx;
    let rr = obs.right_x.map(|x| ur - x).unwrap_or(0.0);
    Some((
        Vector3::new(u - obs.left.x, v - obs.left.y, rr),
        obs.right_x.is_some(),
    ))
}

/// The Huber weight of residual `r` (px) at `threshold` (px).
#[inline]
fn huber_weight_at(r: f64, threshold: f64) -> f64 {
    let a = r.abs();
    if a <= threshold {
        1.0
    } else {
        threshold / a
    }
}

/// The Huber weight at the default threshold, [`HUBER_THRESHOLD_PX`].
#[cfg(test)]
fn huber_weight(r: f64) -> f64 {
    huber_weight_at(r, HUBER_THRESHOLD_PX)
}

/// One feature seen in both frames: in the reference pair (always stereo) and now.
#[derive(Debug, Clone, Copy)]
pub struct TwoFrameObservation {
    /// Triangulated in the reference left camera frame: the starting value.
    pub point: Point3<f64>,
    /// Where the feature is seen in the reference left image (px).
    pub ref_left: Point2<f64>,
    /// The feature's column in the reference right image (px).
    pub ref_right_x: f64,
    /// Where the feature is seen in the current left image (px).
    pub cur_left: Point2<f64>,
    /// The feature's column in the current right image (px), when it is stereo-matched now.
    pub cur_right_x: Option<f64>,
}

/// Damping added to each point's 3×3 block so far points (weakly constrained in depth) stay
/// well conditioned.
const POINT_DAMPING: f64 = 1e-6;

/// A Gaussian prior on the disparity offset estimated with the motion: its mean (px) and its
/// standard deviation (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisparityOffsetPrior {
    /// The prior's mean (px).
    pub mean_px: f64,
    /// The prior's standard deviation (px).
    pub sigma_px: f64,
}

/// The result of [`refine_two_frame_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoFrameSolution {
    /// The refined motion `T_cur_ref`.
    pub pose: Pose,
    /// The disparity offset this frame pair supports (px; equals the prior's mean when not
    /// estimated) and its information (1/px², from the frame's data alone: 0 when not estimated).
    pub disparity_offset_px: f64,
    /// The information of `disparity_offset_px` (1/px²).
    pub disparity_offset_information: f64,
}

/// Two-frame bundle adjustment: refines the motion `T_cur_ref` and every point together, on
/// the reprojection errors in all four images (reference left/right, current left/right).
/// Treating the reference triangulation as exact (plain PnP) carries its depth noise, which is
/// biased (E[1/d] > 1/E[d]), into the translation; estimating the points removes it. Points
/// are eliminated per iteration by the Schur complement, so the cost is linear in their count.
///
/// With `offset_prior`, a disparity offset δ shared by every right-image observation
/// (x_right,observed = x_right,true + δ) is estimated too. It is observable because the left
/// image's flow measures t/Z and the disparity f·B/Z: points at different depths agree on the
/// motion only with the right δ. A rectification that leaves a constant disparity error
/// otherwise shows up as a scale error growing with depth.
#[cfg(test)]
fn refine_two_frame(
    initial: &Pose,
    observations: &[TwoFrameObservation],
    rig: &StereoRig,
    offset_prior: Option<DisparityOffsetPrior>,
) -> TwoFrameSolution {
    refine_two_frame_with(
        initial,
        observations,
        rig,
        &TwoFrameOptions {
            offset_prior,
            max_iterations: MAX_ITERATIONS,
            learn_offset: None,
            scale_by_residuals: false,
            huber_threshold_px: HUBER_THRESHOLD_PX,
            converged_step: CONVERGED_STEP,
        },
    )
}

/// How [`refine_two_frame_with`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoFrameOptions {
    /// The prior δ is held to while the motion is refined (`None`: δ = 0, not estimated).
    pub offset_prior: Option<DisparityOffsetPrior>,
    /// Gauss–Newton iterations at most (the adjustment also stops on convergence).
    pub max_iterations: usize,
    /// After convergence, one more Gauss–Newton step with δ free under this prior gives the
    /// offset the frame pair supports and its information, instead of a second adjustment
    /// from the start: at the converged motion and points the step is δ's marginal estimate
    /// (first order; δ enters the residuals linearly). The returned pose stays the refined one;
    /// the information is 0 when that step cannot be taken.
    pub learn_offset: Option<DisparityOffsetPrior>,
    /// Weigh the offset priors against the data at the noise level the frame's residuals show
    /// (σ² = Σ w·r² over the residuals' degrees of freedom) instead of at 1 px, so a prior in
    /// px means what it says and the returned information is in 1/px² of the actual noise.
    /// Matches are often far better than a pixel (a third of one on synthetic sequences): at
    /// 1 px the frame's offset evidence was undercounted about tenfold against the prior.
    pub scale_by_residuals: bool,
    /// Residuals beyond this (px) are down-weighted linearly (Huber); the odometry's
    /// `refinement.huber_threshold_px`, by default [`HUBER_THRESHOLD_PX`].
    pub huber_threshold_px: f64,
    /// The adjustment stops when a step is shorter than this; the odometry's
    /// `refinement.converged_step`, by default [`CONVERGED_STEP`].
    pub converged_step: f64,
}

/// The residual variance used with [`TwoFrameOptions::scale_by_residuals`] is at least this
/// (px²: σ = 0.1 px), so a nearly noise-free frame does not claim unbounded information.
const MIN_RESIDUAL_VARIANCE_PX2: f64 = 0.01;

/// The reduced normal equations of one linearisation: the 7×7 system in (motion, δ) with the
/// points eliminated (what each point's update needs goes to a separate buffer).
struct Linearization {
    s: nalgebra::SMatrix<f64, 7, 7>,
    rhs: nalgebra::SVector<f64, 7>,
    usable: usize,
    /// Σ w·r² over every residual, and the residuals counted.
    weighted_squares: f64,
    residuals: usize,
}

impl Linearization {
    /// The residuals' variance per degree of freedom (px²; each usable point takes 3, the
    /// motion and δ 7), at least [`MIN_RESIDUAL_VARIANCE_PX2`].
    fn residual_variance(&self) -> f64 {
        let unknowns = 3 * self.usable + 7;
        let dof = self.residuals.saturating_sub(unknowns).max(1);
        (self.weighted_squares / dof as f64).max(MIN_RESIDUAL_VARIANCE_PX2)
    }
}

/// What a point's update needs, in the current camera frame of the linearisation: its inverse
/// information `q` (3×3), its coupling `g` (4×3) to the camera-frame motion of the point and
/// δ, its gradient `gradient`, and the point `y` itself (for dY/dξ).
struct PointBlock {
    q: Matrix3<f64>,
    g: SMatrix<f64, 4, 3>,
    gradient: Vector3<f64>,
    y: Vector3<f64>,
}

/// Linearises the two-frame problem at (`pose`, `points`, `offset`); with `estimate_offset`
/// the right-image residuals depend on δ (the 7th unknown), else δ's row and column stay 0.
/// `blocks` receives per point what its update needs (`None`: the point is unusable); it is
/// cleared first and reused across iterations, sparing an allocation per iteration.
///
/// The Schur complement is formed in the current camera frame. Every current-image residual
/// depends on the motion ξ and the point X only through Y = R·X + t (and on δ): with a the
/// projection's Jacobian in Y and ã = (a, ∂r/∂δ), its motion Jacobian is B·ã with
/// B = diag(Mᵀ, 1), M = dY/dξ = [−[Y]× | I], and its point Jacobian aᵀ·R. So the point's
/// share of the 7×7 system, B·(D − G·Q·Gᵀ)·Bᵀ with D = Σ w·ã·ãᵀ, G = Σ w·ã·aᵀ (plus the
/// reference right image's δ coupling) and Q the point's inverse information in camera
/// coordinates, takes 4×4 algebra and one expansion by B, instead of the 7×3 coupling and
/// rank-one 7×7 updates per residual. Same normal equations; the sums are ordered
/// differently (agreement with the former implementation is tested to 1e-9). Residuals are
/// weighted by Huber at `huber_threshold_px`.
#[allow(clippy::too_many_arguments)]
fn linearize(
    pose: &Pose,
    observations: &[TwoFrameObservation],
    points: &[Point3<f64>],
    offset: f64,
    estimate_offset: bool,
    rig: &StereoRig,
    huber_threshold_px: f64,
    blocks: &mut Vec<Option<PointBlock>>,
) -> Linearization {
    let huber_weight = |r: f64| huber_weight_at(r, huber_threshold_px);
    let c = rig.camera;
    let b = rig.baseline;
    // d(u, v)/d(P) of a pinhole projection at P (camera frame), and d(u_right)/d(P).
    let proj = |p: &Point3<f64>, shift: f64| -> (f64, f64, Vector3<f64>, Vector3<f64>) {
        let iz = 1.0 / p.z;
        let x = p.x - shift;
        let u = c.fx * x * iz + c.cx;
        let v = c.fy * p.y * iz + c.cy;
        (
            u,
            v,
            Vector3::new(c.fx * iz, 0.0, -c.fx * x * iz * iz),
            Vector3::new(0.0, c.fy * iz, -c.fy * p.y * iz * iz),
        )
    };
    // The Jacobian of a right-image residual with respect to δ (0 when δ is fixed).
    let d_offset = if estimate_offset { 1.0 } else { 0.0 };
    let mut s = SMatrix::<f64, 7, 7>::zeros();
    let mut rhs = SVector::<f64, 7>::zeros();
    blocks.clear();
    let mut usable = 0;
    let (mut weighted_squares, mut residuals) = (0.0, 0);
    let mut count = |w: f64, r: f64| {
        weighted_squares += w * r * r;
        residuals += 1;
    };
    let rot = pose.rotation.to_rotation_matrix().into_inner();
    for (o, x) in observations.iter().zip(points) {
        let y = pose * x;
        if x.z <= 1e-6 || y.z <= 1e-6 {
            blocks.push(None);
            continue;
        }
        // Reference images (reference frame): the point's information and gradient, and
        // the right image's coupling of the point with δ. Lower triangles only, here and in
        // D: the projection Jacobians are (a0, 0, a2) or (0, a1, a2), so each residual
        // touches three entries.
        let mut h_ref = Matrix3::<f64>::zeros();
        let mut g_ref = Vector3::<f64>::zeros();
        let mut delta_ref = Vector3::<f64>::zeros();
        // Current images (camera frame): D = Σ w·ã·ãᵀ and Σ w·r·ã.
        let mut d = Matrix4::<f64>::zeros();
        let mut g_hat = Vector4::<f64>::zeros();
        let (u, v, du, dv) = proj(x, 0.0);
        let w = huber_weight(u - o.ref_left.x);
        count(w, u - o.ref_left.x);
        add_projection(&mut h_ref, &mut g_ref, w, u - o.ref_left.x, &du, HORIZONTAL);
        let w = huber_weight(v - o.ref_left.y);
        count(w, v - o.ref_left.y);
        add_projection(&mut h_ref, &mut g_ref, w, v - o.ref_left.y, &dv, VERTICAL);
        let (ur, _, dur, _) = proj(x, b);
        let r = ur + offset * d_offset - o.ref_right_x;
        let w = huber_weight(r);
        count(w, r);
        add_projection(&mut h_ref, &mut g_ref, w, r, &dur, HORIZONTAL);
        if estimate_offset {
            delta_ref[0] += w * dur[0];
            delta_ref[2] += w * dur[2];
            d[(3, 3)] += w;
            g_hat[3] += w * r;
        }
        let yp = Point3::from(y.coords);
        let (u, v, du, dv) = proj(&yp, 0.0);
        let w = huber_weight(u - o.cur_left.x);
        count(w, u - o.cur_left.x);
        add_projection(&mut d, &mut g_hat, w, u - o.cur_left.x, &du, HORIZONTAL);
        let w = huber_weight(v - o.cur_left.y);
        count(w, v - o.cur_left.y);
        add_projection(&mut d, &mut g_hat, w, v - o.cur_left.y, &dv, VERTICAL);
        if let Some(xr) = o.cur_right_x {
            let (ur, _, dur, _) = proj(&yp, b);
            let r = ur + offset * d_offset - xr;
            let w = huber_weight(r);
            count(w, r);
            add_projection(&mut d, &mut g_hat, w, r, &dur, HORIZONTAL);
            if estimate_offset {
                d[(3, 0)] += w * dur[0];
                d[(3, 2)] += w * dur[2];
                d[(3, 3)] += w;
                g_hat[3] += w * r;
            }
        }
        mirror_lower(&mut h_ref);
        mirror_lower(&mut d);
        let h_cur = d.fixed_view::<3, 3>(0, 0).into_owned();
        // The point's information in camera coordinates: R·H_ref·Rᵀ + H_cur + damping.
        let rh = rot * h_ref;
        let mut h_cam = Matrix3::<f64>::zeros();
        for j in 0..3 {
            for i in j..3 {
                let rotated =
                    rh[(i, 0)] * rot[(j, 0)] + rh[(i, 1)] * rot[(j, 1)] + rh[(i, 2)] * rot[(j, 2)];
                h_cam[(i, j)] = rotated + h_cur[(i, j)];
            }
            h_cam[(j, j)] += POINT_DAMPING;
        }
        let gradient = rot * g_ref + g_hat.xyz();
        let mut g = SMatrix::<f64, 4, 3>::zeros();
        g.fixed_view_mut::<3, 3>(0, 0).copy_from(&h_cur);
        let delta_cam = rot * delta_ref;
        for j in 0..3 {
            g[(3, j)] = d[(3, j)] + delta_cam[j];
        }
        let (e, e_rhs, block) = match symmetric_inverse(&h_cam) {
            Some(q) => {
                let gq = g * q;
                // E = D − G·Q·Gᵀ, lower triangle.
                let mut e = d;
                for j in 0..4 {
                    for i in j..4 {
                        e[(i, j)] -= gq[(i, 0)] * g[(j, 0)]
                            + gq[(i, 1)] * g[(j, 1)]
                            + gq[(i, 2)] * g[(j, 2)];
                    }
                }
                mirror_lower(&mut e);
                let e_rhs = g_hat - gq * gradient;
                (
                    e,
                    e_rhs,
                    Some(PointBlock {
                        q,
                        g,
                        gradient,
                        y: y.coords,
                    }),
                )
            }
            // The point cannot be eliminated: its data still counts for the motion.
            None => (d, g_hat, None),
        };
        add_expanded(&mut s, &mut rhs, &e, &e_rhs, &y.coords);
        usable += usize::from(block.is_some());
        blocks.push(block);
    }
    s.fill_upper_triangle_with_lower_triangle();
    Linearization {
        s,
        rhs,
        usable,
        weighted_squares,
        residuals,
    }
}

/// Which entry of a projection Jacobian is the image coordinate's own: (a0, 0, a2) for a
/// column, (0, a1, a2) for a row.
const HORIZONTAL: usize = 0;
const VERTICAL: usize = 1;

/// Adds w·a·aᵀ (lower triangle) and w·r·a to the leading 3×3 block of `h` and to `g`, for a
/// projection Jacobian a whose only entries are `own` and 2.
#[inline(always)]
fn add_projection<const R: usize>(
    h: &mut SMatrix<f64, R, R>,
    g: &mut SVector<f64, R>,
    w: f64,
    r: f64,
    a: &Vector3<f64>,
    own: usize,
) {
    let (wa, wz) = (w * a[own], w * a[2]);
    h[(own, own)] += wa * a[own];
    h[(2, own)] += wz * a[own];
    h[(2, 2)] += wz * a[2];
    g[own] += wa * r;
    g[2] += wz * r;
}

/// Copies the lower triangle onto the upper.
fn mirror_lower<const R: usize>(m: &mut SMatrix<f64, R, R>) {
    m.fill_upper_triangle_with_lower_triangle();
}

/// The inverse of a symmetric 3×3 matrix given by its lower triangle (by cofactors: one
/// division), `None` when singular.
fn symmetric_inverse(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let (a, b, c) = (m[(0, 0)], m[(1, 0)], m[(2, 0)]);
    let (d, e, f) = (m[(1, 1)], m[(2, 1)], m[(2, 2)]);
    let c00 = d * f - e * e;
    let c10 = c * e - b * f;
    let c20 = b * e - c * d;
    let det = a * c00 + b * c10 + c * c20;
    if det == 0.0 {
        return None;
    }
    let inv_det = 1.0 / det;
    let c11 = (a * f - c * c) * inv_det;
    let c21 = (b * c - a * e) * inv_det;
    let c22 = (a * d - b * b) * inv_det;
    let (c00, c10, c20) = (c00 * inv_det, c10 * inv_det, c20 * inv_det);
    #[rustfmt::skip]
    let inverse = Matrix3::new(
        c00, c10, c20,
        c10, c11, c21,
        c20, c21, c22,
    );
    Some(inverse)
}

/// Adds B·E·Bᵀ (lower triangle of s) and B·e to the (motion, δ) system, B = diag(Mᵀ, 1)
/// with Mᵀ = [[Y]×; I]: [[Y]×; I]·E₃·[−[Y]×, I] = [[K·E₃·Kᵀ, K·E₃], [E₃·Kᵀ, E₃]], K = [Y]×,
/// where K·v = Y × v.
fn add_expanded(
    s: &mut SMatrix<f64, 7, 7>,
    rhs: &mut SVector<f64, 7>,
    e: &Matrix4<f64>,
    e_rhs: &Vector4<f64>,
    y: &Vector3<f64>,
) {
    let e3 = e.fixed_view::<3, 3>(0, 0).into_owned();
    // P = K·E₃, column by column.
    let p = Matrix3::from_columns(&[
        y.cross(&e3.column(0).into_owned()),
        y.cross(&e3.column(1).into_owned()),
        y.cross(&e3.column(2).into_owned()),
    ]);
    // K·E₃·Kᵀ = K·Pᵀ: column j is Y × (row j of P).
    for j in 0..3 {
        let kp = y.cross(&p.row(j).transpose());
        for i in j..3 {
            s[(i, j)] += kp[i];
            s[(i + 3, j + 3)] += e3[(i, j)];
        }
        for i in 0..3 {
            s[(i + 3, j)] += p[(j, i)];
        }
    }
    let e4 = Vector3::new(e[(0, 3)], e[(1, 3)], e[(2, 3)]);
    let ke4 = y.cross(&e4);
    for j in 0..3 {
        s[(6, j)] += ke4[j];
        s[(6, j + 3)] += e4[j];
    }
    s[(6, 6)] += e[(3, 3)];
    let r3 = e_rhs.xyz();
    let kr = y.cross(&r3);
    for i in 0..3 {
        rhs[i] += kr[i];
        rhs[i + 3] += r3[i];
    }
    rhs[6] += e_rhs[3];
}

/// δ's information from the frame's data alone, the motion eliminated too (1/px²).
fn marginal_offset_information(s: &nalgebra::SMatrix<f64, 7, 7>) -> f64 {
    let s_tt = s.fixed_view::<6, 6>(0, 0).into_owned();
    let s_td = s.fixed_view::<6, 1>(0, 6).into_owned();
    s_tt.try_inverse()
        .map(|inv| (s[(6, 6)] - (s_td.transpose() * inv * s_td)[(0, 0)]).max(0.0))
        .unwrap_or(0.0)
}

/// Adds a Gaussian prior on δ to reduced normal equations linearised at `offset`, whose data
/// are weighted at unit noise; `data_variance` (px²) is the noise the data actually carry
/// (1 for the unit weighting itself).
fn add_offset_prior(
    lin: &mut Linearization,
    prior: &DisparityOffsetPrior,
    offset: f64,
    data_variance: f64,
) {
    let w = data_variance / (prior.sigma_px * prior.sigma_px);
    lin.s[(6, 6)] += w;
    lin.rhs[6] += w * (offset - prior.mean_px);
}

/// The Gauss–Newton step of reduced normal equations (`None`: singular or not finite).
fn solve_step(lin: &Linearization) -> Option<nalgebra::SVector<f64, 7>> {
    let step = lin.s.cholesky().map(|ch| -ch.solve(&lin.rhs))?;
    step.iter().all(|v| v.is_finite()).then_some(step)
}

/// Two-frame bundle adjustment of the motion `T_cur_ref` and the points, run as `options` says
/// (iteration bound, offset prior and learning): the method is described at the test-only
/// `refine_two_frame`, which runs it at the defaults.
pub fn refine_two_frame_with(
    initial: &Pose,
    observations: &[TwoFrameObservation],
    rig: &StereoRig,
    options: &TwoFrameOptions,
) -> TwoFrameSolution {
    let offset_prior = options.offset_prior;
    let estimate_offset = offset_prior.is_some();
    let mut pose = *initial;
    let mut offset = offset_prior.map(|p| p.mean_px).unwrap_or(0.0);
    let mut information = 0.0;
    let mut points: Vec<Point3<f64>> = observations.iter().map(|o| o.point).collect();
    let mut blocks = Vec::with_capacity(observations.len());
    for _ in 0..options.max_iterations {
        let mut lin = linearize(
            &pose,
            observations,
            &points,
            offset,
            estimate_offset,
            rig,
            options.huber_threshold_px,
            &mut blocks,
        );
        if lin.usable < 3 {
            return TwoFrameSolution {
                pose: *initial,
                disparity_offset_px: offset_prior.map(|p| p.mean_px).unwrap_or(0.0),
                disparity_offset_information: 0.0,
            };
        }
        let data_offset_information = match offset_prior {
            Some(prior) => {
                let variance = data_variance(&lin, options.scale_by_residuals);
                let info = marginal_offset_information(&lin.s) / variance;
                add_offset_prior(&mut lin, &prior, offset, variance);
                info
            }
            // δ fixed: keep the system regular.
            None => {
                lin.s[(6, 6)] = 1.0;
                0.0
            }
        };
        let Some(step) = solve_step(&lin) else {
            break;
        };
        apply_step(
            &mut pose,
            &mut points,
            &mut offset,
            &blocks,
            &step,
            estimate_offset,
        );
        information = data_offset_information;
        if step.norm() < options.converged_step {
            break;
        }
    }
    let mut solution = TwoFrameSolution {
        pose,
        disparity_offset_px: offset,
        disparity_offset_information: information,
    };
    if let Some(learn) = options.learn_offset {
        // Without a learning step the frame teaches nothing (information 0), whatever the
        // held prior's adjustment reported.
        solution.disparity_offset_information = 0.0;
        let mut lin = linearize(
            &pose,
            observations,
            &points,
            offset,
            true,
            rig,
            options.huber_threshold_px,
            &mut blocks,
        );
        if lin.usable >= 3 {
            let variance = data_variance(&lin, options.scale_by_residuals);
            let data_information = marginal_offset_information(&lin.s) / variance;
            add_offset_prior(&mut lin, &learn, offset, variance);
            if let Some(step) = solve_step(&lin) {
                solution.disparity_offset_px = offset + step[6];
                solution.disparity_offset_information = data_information;
            }
        }
    }
    solution
}

/// The noise variance the linearised data are taken to carry (px²): 1 (unit weighting), or
/// what the residuals show.
fn data_variance(lin: &Linearization, scale_by_residuals: bool) -> f64 {
    if scale_by_residuals {
        lin.residual_variance()
    } else {
        1.0
    }
}

/// Moves the motion, the points and (when estimated) δ by a Gauss–Newton step.
///
/// A point moves by −hxx⁻¹·(gx + hgxᵀ·step), which in the camera frame of the linearisation
/// (hxx⁻¹ = Rᵀ·Q·R, gx = Rᵀ·gradient, hgx = B·G·R) is −Rᵀ·Q·(gradient + Gᵀ·(M·ξ, δ)), with
/// M·ξ = ω × Y + v.
fn apply_step(
    pose: &mut Pose,
    points: &mut [Point3<f64>],
    offset: &mut f64,
    blocks: &[Option<PointBlock>],
    step: &SVector<f64, 7>,
    estimate_offset: bool,
) {
    let rot = pose.rotation.to_rotation_matrix().into_inner();
    let omega = Vector3::new(step[0], step[1], step[2]);
    let v = Vector3::new(step[3], step[4], step[5]);
    for (x, block) in points.iter_mut().zip(blocks) {
        if let Some(b) = block {
            let motion = omega.cross(&b.y) + v;
            let coupled = Vector4::new(motion.x, motion.y, motion.z, step[6]);
            let dx = -(rot.transpose() * (b.q * (b.gradient + b.g.transpose() * coupled)));
            *x += dx;
        }
    }
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(step[0], step[1], step[2]));
    *pose = Pose::from_parts(Translation3::new(step[3], step[4], step[5]), rotation) * *pose;
    if estimate_offset {
        *offset += step[6];
    }
}

/// The implementation before the hand-unrolled `linearize` (nalgebra rank-one updates on the
/// full Jacobians, a new block buffer per iteration): the current one must agree to the bit.
#[cfg(test)]
mod reference {
    use super::{
        huber_weight, marginal_offset_information, DisparityOffsetPrior, TwoFrameObservation,
        TwoFrameOptions, TwoFrameSolution, POINT_DAMPING,
    };
    use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
    use vo_geometry::{Pose, StereoRig};

    type PointBlock = (
        nalgebra::Matrix3<f64>,
        nalgebra::SMatrix<f64, 7, 3>,
        nalgebra::Vector3<f64>,
    );

    fn apply_step(
        pose: &mut Pose,
        points: &mut [Point3<f64>],
        offset: &mut f64,
        blocks: &[Option<PointBlock>],
        step: &nalgebra::SVector<f64, 7>,
        estimate_offset: bool,
    ) {
        for (x, block) in points.iter_mut().zip(blocks) {
            if let Some((hxx_inv, hgx, gx)) = block {
                let dx = -(hxx_inv * (gx + hgx.transpose() * step));
                *x += dx;
            }
        }
        let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(step[0], step[1], step[2]));
        *pose = Pose::from_parts(Translation3::new(step[3], step[4], step[5]), rotation) * *pose;
        if estimate_offset {
            *offset += step[6];
        }
    }

    struct Linearization {
        s: nalgebra::SMatrix<f64, 7, 7>,
        rhs: nalgebra::SVector<f64, 7>,
        blocks: Vec<Option<PointBlock>>,
        usable: usize,
    }

    fn add_offset_prior(lin: &mut Linearization, prior: &DisparityOffsetPrior, offset: f64) {
        let w = 1.0 / (prior.sigma_px * prior.sigma_px);
        lin.s[(6, 6)] += w;
        lin.rhs[6] += w * (offset - prior.mean_px);
    }

    fn solve_step(lin: &Linearization) -> Option<nalgebra::SVector<f64, 7>> {
        let step = lin.s.cholesky().map(|ch| -ch.solve(&lin.rhs))?;
        step.iter().all(|v| v.is_finite()).then_some(step)
    }

    fn linearize(
        pose: &Pose,
        observations: &[TwoFrameObservation],
        points: &[Point3<f64>],
        offset: f64,
        estimate_offset: bool,
        rig: &StereoRig,
    ) -> Linearization {
        use nalgebra::{Matrix3, Matrix3x6, SMatrix, SVector};
        type Global = SVector<f64, 7>;
        let c = rig.camera;
        let b = rig.baseline;
        // d(u, v)/d(P) of a pinhole projection at P (camera frame), and d(u_right)/d(P).
        let proj = |p: &Point3<f64>, shift: f64| -> (f64, f64, [f64; 3], [f64; 3]) {
            let iz = 1.0 / p.z;
            let x = p.x - shift;
            let u = c.fx * x * iz + c.cx;
            let v = c.fy * p.y * iz + c.cy;
            (
                u,
                v,
                [c.fx * iz, 0.0, -c.fx * x * iz * iz],
                [0.0, c.fy * iz, -c.fy * p.y * iz * iz],
            )
        };
        // The Jacobian of a right-image residual with respect to δ (0 when δ is fixed).
        let d_offset = if estimate_offset { 1.0 } else { 0.0 };
        let global = |jt: Option<SVector<f64, 6>>, right: bool| -> Global {
            let mut g = Global::zeros();
            if let Some(jt) = jt {
                g.fixed_rows_mut::<6>(0).copy_from(&jt);
            }
            if right {
                g[6] = d_offset;
            }
            g
        };
        let mut s = SMatrix::<f64, 7, 7>::zeros();
        let mut rhs = Global::zeros();
        let mut blocks = Vec::with_capacity(points.len());
        let mut usable = 0;
        let rot = pose.rotation.to_rotation_matrix().into_inner();
        for (o, x) in observations.iter().zip(points) {
            let y = pose * x;
            if x.z <= 1e-6 || y.z <= 1e-6 {
                blocks.push(None);
                continue;
            }
            let mut hxx = Matrix3::<f64>::identity() * POINT_DAMPING;
            let mut hgx = SMatrix::<f64, 7, 3>::zeros();
            let mut gx = Vector3::<f64>::zeros();
            // Rank-one updates in place (`ger`): the normal equations of one residual r with
            // Jacobians jx (point) and jg (motion, δ), weighted by Huber.
            let mut add = |r: f64,
                           jx: Vector3<f64>,
                           jg: Option<&Global>,
                           s: &mut SMatrix<f64, 7, 7>,
                           rhs: &mut Global| {
                let w = huber_weight(r);
                hxx.ger(w, &jx, &jx, 1.0);
                gx.axpy(w * r, &jx, 1.0);
                if let Some(jg) = jg {
                    hgx.ger(w, jg, &jx, 1.0);
                    // Lower triangle only: `s` is symmetric, the upper half is filled once at the end.
                    s.syger(w, jg, jg, 1.0);
                    rhs.axpy(w * r, jg, 1.0);
                }
            };
            let offset_only = global(None, true);
            // Reference images: the point, and δ for the right image.
            let (u, v, du, dv) = proj(x, 0.0);
            add(u - o.ref_left.x, Vector3::from(du), None, &mut s, &mut rhs);
            add(v - o.ref_left.y, Vector3::from(dv), None, &mut s, &mut rhs);
            let (ur, _, dur, _) = proj(x, b);
            add(
                ur + offset * d_offset - o.ref_right_x,
                Vector3::from(dur),
                estimate_offset.then_some(&offset_only),
                &mut s,
                &mut rhs,
            );
            // Current images: Y = R·X + t; dY/dX = R, dY/dξ = [−[Y]× | I].
            #[rustfmt::skip]
            let dy_dt = Matrix3x6::new(
                0.0, y.z, -y.y, 1.0, 0.0, 0.0,
                -y.z, 0.0, y.x, 0.0, 1.0, 0.0,
                y.y, -y.x, 0.0, 0.0, 0.0, 1.0,
            );
            let (u, v, du, dv) = proj(&y, 0.0);
            let (du, dv) = (Vector3::from(du).transpose(), Vector3::from(dv).transpose());
            add(
                u - o.cur_left.x,
                (du * rot).transpose(),
                Some(&global(Some((du * dy_dt).transpose()), false)),
                &mut s,
                &mut rhs,
            );
            add(
                v - o.cur_left.y,
                (dv * rot).transpose(),
                Some(&global(Some((dv * dy_dt).transpose()), false)),
                &mut s,
                &mut rhs,
            );
            if let Some(xr) = o.cur_right_x {
                let (ur, _, dur, _) = proj(&y, b);
                let dur = Vector3::from(dur).transpose();
                add(
                    ur + offset * d_offset - xr,
                    (dur * rot).transpose(),
                    Some(&global(Some((dur * dy_dt).transpose()), true)),
                    &mut s,
                    &mut rhs,
                );
            }
            let Some(hxx_inv) = hxx.try_inverse() else {
                blocks.push(None);
                continue;
            };
            let k = hgx * hxx_inv;
            // s −= k·hgxᵀ (symmetric, as hxx⁻¹ is), on the lower triangle.
            for j in 0..7 {
                for i in j..7 {
                    s[(i, j)] -=
                        k[(i, 0)] * hgx[(j, 0)] + k[(i, 1)] * hgx[(j, 1)] + k[(i, 2)] * hgx[(j, 2)];
                }
            }
            rhs -= k * gx;
            blocks.push(Some((hxx_inv, hgx, gx)));
            usable += 1;
        }
        s.fill_upper_triangle_with_lower_triangle();
        Linearization {
            s,
            rhs,
            blocks,
            usable,
        }
    }

    pub(super) fn refine_two_frame_with(
        initial: &Pose,
        observations: &[TwoFrameObservation],
        rig: &StereoRig,
        options: &TwoFrameOptions,
    ) -> TwoFrameSolution {
        let offset_prior = options.offset_prior;
        let estimate_offset = offset_prior.is_some();
        let mut pose = *initial;
        let mut offset = offset_prior.map(|p| p.mean_px).unwrap_or(0.0);
        let mut information = 0.0;
        let mut points: Vec<Point3<f64>> = observations.iter().map(|o| o.point).collect();
        for _ in 0..options.max_iterations {
            let mut lin = linearize(&pose, observations, &points, offset, estimate_offset, rig);
            if lin.usable < 3 {
                return TwoFrameSolution {
                    pose: *initial,
                    disparity_offset_px: offset_prior.map(|p| p.mean_px).unwrap_or(0.0),
                    disparity_offset_information: 0.0,
                };
            }
            let data_offset_information = match offset_prior {
                Some(prior) => {
                    let info = marginal_offset_information(&lin.s);
                    add_offset_prior(&mut lin, &prior, offset);
                    info
                }
                // δ fixed: keep the system regular.
                None => {
                    lin.s[(6, 6)] = 1.0;
                    0.0
                }
            };
            let Some(step) = solve_step(&lin) else {
                break;
            };
            apply_step(
                &mut pose,
                &mut points,
                &mut offset,
                &lin.blocks,
                &step,
                estimate_offset,
            );
            information = data_offset_information;
            if step.norm() < options.converged_step {
                break;
            }
        }
        let mut solution = TwoFrameSolution {
            pose,
            disparity_offset_px: offset,
            disparity_offset_information: information,
        };
        if let Some(learn) = options.learn_offset {
            // Without a learning step the frame teaches nothing (information 0), whatever the
            // held prior's adjustment reported.
            solution.disparity_offset_information = 0.0;
            let mut lin = linearize(&pose, observations, &points, offset, true, rig);
            if lin.usable >= 3 {
                let data_information = marginal_offset_information(&lin.s);
                add_offset_prior(&mut lin, &learn, offset);
                if let Some(step) = solve_step(&lin) {
                    solution.disparity_offset_px = offset + step[6];
                    solution.disparity_offset_information = data_information;
                }
            }
        }
        solution
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vo_geometry::PinholeCamera;

    fn rig() -> StereoRig {
        StereoRig {
            camera: PinholeCamera {
                fx: 707.0,
                fy: 707.0,
                cx: 600.0,
                cy: 185.0,
            },
            baseline: 0.54,
            width: 1226,
            height: 370,
            left_offset_in_cam0: [0.0; 3],
            left_rotation_in_cam0: vo_geometry::IDENTITY_ROWS,
        }
    }

    #[test]
    fn two_frame_adjustment_removes_reference_depth_errors() {
        let rig = rig();
        let truth = Pose::new(
            Vector3::new(0.03, -0.01, -1.2),
            Vector3::new(0.001, 0.008, 0.0),
        );
        let mut obs = Vec::new();
        for i in 0..80 {
            let f = f64::from(i);
            let p = Point3::new(
                (f * 0.37).sin() * 8.0,
                (f * 0.53).cos() * 2.0,
                6.0 + (f * 0.71).sin().abs() * 40.0,
            );
            let y = truth * p;
            let ref_left = rig.camera.project(&p).unwrap();
            let ref_right_x = rig.camera.fx * (p.x - rig.baseline) / p.z + rig.camera.cx;
            let cur_left = rig.camera.project(&y).unwrap();
            let cur_right_x = rig.camera.fx * (y.x - rig.baseline) / y.z + rig.camera.cx;
            // The starting points are 5 % too deep, as if every disparity were underestimated:
            // plain PnP on them would overestimate the motion.
            let start_point = Point3::from(p.coords * 1.05);
            obs.push(TwoFrameObservation {
                point: start_point,
                ref_left,
                ref_right_x,
                cur_left,
                cur_right_x: Some(cur_right_x),
            });
        }
        let refined = refine_two_frame(&Pose::identity(), &obs, &rig, None).pose;
        let err = refined.inverse() * truth;
        assert!(
            err.translation.vector.norm() < 1e-6,
            "{}",
            err.translation.vector.norm()
        );
        assert!(err.rotation.angle() < 1e-8);
    }

    /// Observations of 80 points seen with a disparity offset `true_offset` in every
    /// right-image column, the motion `truth`, exact otherwise.
    fn offset_scene(truth: &Pose, true_offset: f64) -> Vec<TwoFrameObservation> {
        let rig = rig();
        (0..80)
            .map(|i| {
                let f = f64::from(i);
                let p = Point3::new(
                    (f * 0.37).sin() * 8.0,
                    (f * 0.53).cos() * 2.0,
                    4.0 + (f * 0.71).sin().abs() * 40.0,
                );
                let y = truth * p;
                let right = |q: &Point3<f64>| {
                    rig.camera.fx * (q.x - rig.baseline) / q.z + rig.camera.cx + true_offset
                };
                TwoFrameObservation {
                    point: p,
                    ref_left: rig.camera.project(&p).unwrap(),
                    ref_right_x: right(&p),
                    cur_left: rig.camera.project(&y).unwrap(),
                    cur_right_x: Some(right(&y)),
                }
            })
            .collect()
    }

    #[test]
    fn one_step_offset_learning_agrees_with_a_full_adjustment() {
        let rig = rig();
        let truth = Pose::new(
            Vector3::new(0.03, -0.01, -1.2),
            Vector3::new(0.001, 0.008, 0.0),
        );
        let obs = offset_scene(&truth, 0.3);
        let held = DisparityOffsetPrior {
            mean_px: 0.0,
            sigma_px: 1e-4,
        };
        let learn = DisparityOffsetPrior {
            mean_px: 0.0,
            sigma_px: 0.5,
        };
        let full = refine_two_frame(&Pose::identity(), &obs, &rig, Some(learn));
        let one_step = refine_two_frame_with(
            &Pose::identity(),
            &obs,
            &rig,
            &TwoFrameOptions {
                offset_prior: Some(held),
                max_iterations: MAX_ITERATIONS,
                learn_offset: Some(learn),
                scale_by_residuals: false,
                huber_threshold_px: HUBER_THRESHOLD_PX,
                converged_step: CONVERGED_STEP,
            },
        );
        // Both see the 0.3 px (the prior pulls towards 0: 80 points are little evidence) and
        // agree.
        assert!(
            full.disparity_offset_px > 0.1,
            "{}",
            full.disparity_offset_px
        );
        assert!(
            (one_step.disparity_offset_px - full.disparity_offset_px).abs() < 0.01,
            "one step {} vs full {}",
            one_step.disparity_offset_px,
            full.disparity_offset_px
        );
        let info_ratio = one_step.disparity_offset_information / full.disparity_offset_information;
        assert!((info_ratio - 1.0).abs() < 0.05, "{info_ratio}");
        // The returned pose is the one refined with δ held at 0, not the learning step's.
        let held_only = refine_two_frame(&Pose::identity(), &obs, &rig, Some(held));
        assert_eq!(one_step.pose, held_only.pose);
    }

    #[test]
    fn residual_scaling_weighs_the_offset_prior_at_the_actual_noise() {
        let rig = rig();
        let truth = Pose::new(
            Vector3::new(0.03, -0.01, -1.2),
            Vector3::new(0.001, 0.008, 0.0),
        );
        // The 80 points seen five times over, every image coordinate off by uniform noise of
        // ±0.35 px (σ = 0.2 px).
        let sigma = 0.35 / 3f64.sqrt();
        let mut rng = Rng(0x0FF5E7);
        let mut obs: Vec<TwoFrameObservation> =
            (0..5).flat_map(|_| offset_scene(&truth, 0.3)).collect();
        for o in &mut obs {
            o.ref_left.x += 0.35 * rng.signed();
            o.ref_left.y += 0.35 * rng.signed();
            o.ref_right_x += 0.35 * rng.signed();
            o.cur_left.x += 0.35 * rng.signed();
            o.cur_left.y += 0.35 * rng.signed();
            o.cur_right_x = o.cur_right_x.map(|x| x + 0.35 * rng.signed());
        }
        let held = DisparityOffsetPrior {
            mean_px: 0.0,
            sigma_px: 1e-4,
        };
        let learn = DisparityOffsetPrior {
            mean_px: 0.0,
            sigma_px: 0.2,
        };
        let solve = |scale_by_residuals| {
            refine_two_frame_with(
                &Pose::identity(),
                &obs,
                &rig,
                &TwoFrameOptions {
                    offset_prior: Some(held),
                    max_iterations: MAX_ITERATIONS,
                    learn_offset: Some(learn),
                    scale_by_residuals,
                    huber_threshold_px: HUBER_THRESHOLD_PX,
                    converged_step: CONVERGED_STEP,
                },
            )
        };
        let (unit, scaled) = (solve(false), solve(true));
        // The information at the actual noise is 1/σ² of the unit-noise one (σ² estimated
        // from the residuals, within a quarter).
        let ratio = scaled.disparity_offset_information / unit.disparity_offset_information;
        let expected = 1.0 / (sigma * sigma);
        assert!(
            (ratio / expected - 1.0).abs() < 0.25,
            "information ratio {ratio} vs 1/σ² = {expected}"
        );
        // At unit noise the σ = 0.2 px prior weighs about as much as the data and holds δ
        // near half the injected 0.3 px; at the actual noise the data decide (the prior's share
        // is 25 of about 900 /px², the estimate's σ about 0.035 px).
        eprintln!(
            "unit noise: δ {:.3} px (information {:.1}); scaled: δ {:.3} px (information {:.1})",
            unit.disparity_offset_px,
            unit.disparity_offset_information,
            scaled.disparity_offset_px,
            scaled.disparity_offset_information
        );
        assert!(
            unit.disparity_offset_px < 0.2,
            "{}",
            unit.disparity_offset_px
        );
        assert!(
            (scaled.disparity_offset_px - 0.3).abs() < 0.05,
            "{}",
            scaled.disparity_offset_px
        );
        // The pose is the held-offset one either way (the 1e-4 px hold is as firm at either
        // noise level, to a few micrometres).
        let moved = (unit.pose.inverse() * scaled.pose)
            .translation
            .vector
            .norm();
        assert!(moved < 1e-5, "{moved}");
    }

    #[test]
    fn the_iteration_bound_is_respected() {
        let rig = rig();
        let truth = Pose::new(
            Vector3::new(0.03, -0.01, -1.2),
            Vector3::new(0.001, 0.008, 0.0),
        );
        let obs = offset_scene(&truth, 0.0);
        let with = |max_iterations| {
            refine_two_frame_with(
                &Pose::identity(),
                &obs,
                &rig,
                &TwoFrameOptions {
                    offset_prior: None,
                    max_iterations,
                    learn_offset: None,
                    scale_by_residuals: false,
                    huber_threshold_px: HUBER_THRESHOLD_PX,
                    converged_step: CONVERGED_STEP,
                },
            )
            .pose
        };
        let error = |p: Pose| (p.inverse() * truth).translation.vector.norm();
        assert_eq!(with(0), Pose::identity());
        // From 1.2 m away one Gauss–Newton step is not yet the answer; ten are.
        assert!(error(with(1)) > 1e-6, "{}", error(with(1)));
        assert!(
            error(with(MAX_ITERATIONS)) < 1e-6,
            "{}",
            error(with(MAX_ITERATIONS))
        );
    }

    /// xorshift64*: reproducible noise without a dependency.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        /// Uniform in [−1, 1).
        fn signed(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    /// A KITTI-like frame pair: `n` points 4–60 m ahead, pixel noise, a tenth of them
    /// outliers (several px off, in the Huber tail), a sixth without a current right match,
    /// a disparity offset, and starting points triangulated from the noisy reference pair.
    fn noisy_scene(rng: &mut Rng, n: usize, truth: &Pose) -> Vec<TwoFrameObservation> {
        let rig = rig();
        let c = rig.camera;
        (0..n)
            .map(|i| {
                let z = 4.0 + 56.0 * (0.5 + 0.5 * rng.signed()).powi(2);
                let p = Point3::new(rng.signed() * 0.8 * z, rng.signed() * 0.25 * z, z);
                let y = truth * p;
                let noise = if i % 10 == 0 { 6.0 } else { 0.4 };
                let mut px = |q: &Point3<f64>, shift: f64| {
                    c.fx * (q.x - shift) / q.z + c.cx + 0.3 + noise * rng.signed()
                };
                let ref_left = Point2::new(px(&p, 0.0), c.fy * p.y / p.z + c.cy);
                let ref_right_x = px(&p, rig.baseline);
                let cur_left = Point2::new(px(&y, 0.0), c.fy * y.y / y.z + c.cy + 0.2);
                let cur_right_x = (i % 6 != 0).then(|| px(&y, rig.baseline));
                let disparity = ref_left.x - ref_right_x;
                let depth = if disparity > 0.5 {
                    c.fx * rig.baseline / disparity
                } else {
                    z
                };
                TwoFrameObservation {
                    point: Point3::new(
                        (ref_left.x - c.cx) * depth / c.fx,
                        (ref_left.y - c.cy) * depth / c.fy,
                        depth,
                    ),
                    ref_left,
                    ref_right_x,
                    cur_left,
                    cur_right_x,
                }
            })
            .collect()
    }

    /// Every residual of the two-frame problem, written from the model rather than from
    /// `linearize`: the reference left (u, v) and right column + δ of each point X, then the
    /// current left (u, v) and, when matched, right column + δ of Y = T·X.
    fn model_residuals(
        pose: &Pose,
        points: &[Point3<f64>],
        offset: f64,
        observations: &[TwoFrameObservation],
        rig: &StereoRig,
    ) -> Vec<f64> {
        let c = rig.camera;
        let column = |p: &Point3<f64>, shift: f64| c.fx * (p.x - shift) / p.z + c.cx;
        let row = |p: &Point3<f64>| c.fy * p.y / p.z + c.cy;
        let mut r = Vec::new();
        for (o, x) in observations.iter().zip(points) {
            r.extend([
                column(x, 0.0) - o.ref_left.x,
                row(x) - o.ref_left.y,
                column(x, rig.baseline) + offset - o.ref_right_x,
            ]);
            let y = pose * x;
            r.extend([column(&y, 0.0) - o.cur_left.x, row(&y) - o.cur_left.y]);
            if let Some(xr) = o.cur_right_x {
                r.push(column(&y, rig.baseline) + offset - xr);
            }
        }
        r
    }

    /// The residuals at parameters θ = (ξ, δ, X₁ … X_N) added to (`pose`, `offset`, `points`),
    /// the motion moved as `apply_step` moves it: T ← exp(ξ)·T with ξ = (ω, v).
    fn residuals_moved(
        theta: &nalgebra::DVector<f64>,
        pose: &Pose,
        points: &[Point3<f64>],
        offset: f64,
        observations: &[TwoFrameObservation],
        rig: &StereoRig,
    ) -> Vec<f64> {
        let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(theta[0], theta[1], theta[2]));
        let moved =
            Pose::from_parts(Translation3::new(theta[3], theta[4], theta[5]), rotation) * pose;
        let points: Vec<Point3<f64>> = points
            .iter()
            .enumerate()
            .map(|(i, x)| x + Vector3::new(theta[7 + 3 * i], theta[8 + 3 * i], theta[9 + 3 * i]))
            .collect();
        model_residuals(&moved, &points, offset + theta[6], observations, rig)
    }

    /// The reduced normal equations in (ξ, δ) built from a central-difference Jacobian of the
    /// model's residuals, with `linearize`'s Huber weights and point damping.
    struct NumericalSystem {
        s: nalgebra::DMatrix<f64>,
        rhs: nalgebra::DMatrix<f64>,
        weights: nalgebra::DVector<f64>,
        weighted_squares: f64,
    }

    fn numerical_reduced_system(
        pose: &Pose,
        points: &[Point3<f64>],
        offset: f64,
        observations: &[TwoFrameObservation],
        rig: &StereoRig,
    ) -> NumericalSystem {
        use nalgebra::{DMatrix, DVector};
        // Central differences: O(h²) truncation, round-off about 1e-16·|r|/h.
        const STEP: f64 = 1e-6;
        let n = 7 + 3 * points.len();
        let at = |theta: &DVector<f64>| {
            DVector::from_vec(residuals_moved(
                theta,
                pose,
                points,
                offset,
                observations,
                rig,
            ))
        };
        let r0 = at(&DVector::zeros(n));
        let mut jacobian = DMatrix::<f64>::zeros(r0.len(), n);
        for k in 0..n {
            let mut plus = DVector::zeros(n);
            plus[k] = STEP;
            let minus = -plus.clone();
            jacobian.set_column(k, &((at(&plus) - at(&minus)) / (2.0 * STEP)));
        }
        let weights = DVector::from_iterator(r0.len(), r0.iter().map(|&r| huber_weight(r)));
        let weighted = DMatrix::from_diagonal(&weights);
        let mut h = jacobian.transpose() * &weighted * &jacobian;
        for k in 7..n {
            h[(k, k)] += POINT_DAMPING;
        }
        let g = jacobian.transpose() * &weighted * &r0;
        let (h_aa, h_ab) = (h.view((0, 0), (7, 7)), h.view((0, 7), (7, n - 7)));
        let h_bb_inverse = h
            .view((7, 7), (n - 7, n - 7))
            .clone_owned()
            .try_inverse()
            .expect("the damped point blocks are regular");
        let s = h_aa - h_ab * &h_bb_inverse * h_ab.transpose();
        let rhs = g.rows(0, 7) - h_ab * &h_bb_inverse * g.rows(7, n - 7);
        let weighted_squares = r0.iter().zip(weights.iter()).map(|(r, w)| w * r * r).sum();
        NumericalSystem {
            s,
            rhs: DMatrix::from_column_slice(7, 1, rhs.as_slice()),
            weights,
            weighted_squares,
        }
    }

    /// As Basalt's `test_jacobian`: every hand-derived Jacobian of `linearize` (projection,
    /// motion [−[Y]× | I], point R, offset 1) and its Schur elimination of the points, against
    /// central differences of the model's residuals. The reduced system built from the
    /// numerical Jacobian J (IRLS weights W from the same Huber function, the points damped as
    /// `linearize` damps them) is S = H_aa − H_ab·H_bb⁻¹·H_ba and rhs = g_a − H_ab·H_bb⁻¹·g_b,
    /// with H = JᵀWJ and g = JᵀWr; `linearize` must give the same at a perturbed pose with
    /// outliers in the Huber tail, points without a current right match and a non-zero δ.
    #[test]
    fn the_two_frame_jacobians_agree_with_central_differences() {
        use nalgebra::DMatrix;
        let rig = rig();
        let mut rng = Rng(0x5eed_fd01);
        let truth = Pose::new(
            Vector3::new(0.04, -0.01, -1.1),
            Vector3::new(0.003, 0.012, -0.002),
        );
        let observations = noisy_scene(&mut rng, 24, &truth);
        let points: Vec<Point3<f64>> = observations.iter().map(|o| o.point).collect();
        let pose = Pose::new(
            Vector3::new(0.01, 0.02, -0.05),
            Vector3::new(0.0, 0.004, 0.001),
        ) * truth;
        let offset = 0.2;
        let mut blocks = Vec::new();
        let lin = linearize(
            &pose,
            &observations,
            &points,
            offset,
            true,
            &rig,
            HUBER_THRESHOLD_PX,
            &mut blocks,
        );
        assert_eq!(lin.usable, observations.len(), "every point is usable");

        let relative = |ours: &DMatrix<f64>, numerical: &DMatrix<f64>| {
            (ours - numerical).norm() / numerical.norm()
        };
        let numerical = numerical_reduced_system(&pose, &points, offset, &observations, &rig);
        assert!(
            numerical.weights.iter().any(|&w| w < 1.0)
                && numerical.weights.iter().any(|&w| w == 1.0),
            "the scene exercises both sides of the Huber threshold"
        );
        let ours_s = DMatrix::from_column_slice(7, 7, lin.s.as_slice());
        let ours_rhs = DMatrix::from_column_slice(7, 1, lin.rhs.as_slice());
        assert!(
            relative(&ours_s, &numerical.s) < 1e-6,
            "S: {ours_s} vs {}",
            numerical.s
        );
        assert!(
            relative(&ours_rhs, &numerical.rhs) < 1e-6,
            "rhs: {ours_rhs} vs {}",
            numerical.rhs
        );
        assert!(
            (lin.weighted_squares - numerical.weighted_squares).abs()
                < 1e-9 * numerical.weighted_squares
        );
        assert_eq!(lin.residuals, numerical.weights.len());

        // δ not estimated: the right-image residuals are taken at δ = 0, and δ's row and
        // column stay 0.
        let fixed = linearize(
            &pose,
            &observations,
            &points,
            offset,
            false,
            &rig,
            HUBER_THRESHOLD_PX,
            &mut blocks,
        );
        let at_zero = numerical_reduced_system(&pose, &points, 0.0, &observations, &rig);
        let motion = |m: &DMatrix<f64>, cols: usize| m.view((0, 0), (6, cols)).clone_owned();
        let ours_fixed = DMatrix::from_column_slice(7, 7, fixed.s.as_slice());
        let ours_fixed_rhs = DMatrix::from_column_slice(7, 1, fixed.rhs.as_slice());
        assert!(relative(&motion(&ours_fixed, 6), &motion(&at_zero.s, 6)) < 1e-6);
        assert!(relative(&motion(&ours_fixed_rhs, 1), &motion(&at_zero.rhs, 1)) < 1e-6);
        assert!((0..7).all(|k| fixed.s[(6, k)] == 0.0 && fixed.s[(k, 6)] == 0.0));
        assert_eq!(fixed.rhs[6], 0.0);
    }

    /// How far apart two solutions are: translation (m), rotation (rad), offset (px) and
    /// information (relative).
    fn solution_difference(a: &TwoFrameSolution, b: &TwoFrameSolution) -> [f64; 4] {
        let d = a.pose.inverse() * b.pose;
        let info_scale = a.disparity_offset_information.abs().max(1e-300);
        [
            d.translation.vector.norm(),
            d.rotation.angle(),
            (a.disparity_offset_px - b.disparity_offset_px).abs(),
            (a.disparity_offset_information - b.disparity_offset_information).abs() / info_scale,
        ]
    }

    /// The option sets the odometry uses (offset held or not estimated, learnt or not, the
    /// re-selection's 2 iterations and the final adjustment's bound).
    fn pipeline_options() -> Vec<TwoFrameOptions> {
        let held = DisparityOffsetPrior {
            mean_px: 0.25,
            sigma_px: 1e-3,
        };
        let learn = DisparityOffsetPrior {
            mean_px: 0.25,
            sigma_px: 0.5,
        };
        let mut all = Vec::new();
        for offset_prior in [None, Some(held), Some(learn)] {
            for learn_offset in [None, Some(learn)] {
                for max_iterations in [2, MAX_ITERATIONS] {
                    all.push(TwoFrameOptions {
                        offset_prior,
                        max_iterations,
                        learn_offset,
                        scale_by_residuals: false,
                        huber_threshold_px: HUBER_THRESHOLD_PX,
                        converged_step: CONVERGED_STEP,
                    });
                }
            }
        }
        all
    }

    #[test]
    fn the_two_frame_adjustment_agrees_with_the_reference() {
        let rig = rig();
        let mut rng = Rng(0x5EED);
        for scene in 0..24 {
            let truth = Pose::new(
                Vector3::new(
                    0.05 * rng.signed(),
                    0.02 * rng.signed(),
                    -0.9 - 0.3 * rng.signed(),
                ),
                Vector3::new(
                    0.004 * rng.signed(),
                    0.01 * rng.signed(),
                    0.002 * rng.signed(),
                ),
            );
            let n = [3, 5, 40, 300][scene % 4];
            let mut obs = noisy_scene(&mut rng, n, &truth);
            if scene % 5 == 4 {
                // A point behind the reference camera and one behind the current one.
                obs[0].point.z = -3.0;
                obs[1].point = Point3::new(0.0, 0.0, 0.5);
            }
            // The start: PnP-like, a few centimetres off; the identity for a few scenes.
            let start = if scene % 3 == 0 {
                Pose::identity()
            } else {
                Pose::new(
                    truth.translation.vector + Vector3::new(0.02, -0.01, 0.03),
                    truth.rotation.scaled_axis() + Vector3::new(0.001, 0.0, -0.001),
                )
            };
            for options in pipeline_options() {
                let new = refine_two_frame_with(&start, &obs, &rig, &options);
                let old = reference::refine_two_frame_with(&start, &obs, &rig, &options);
                // Rounding only: the sums are ordered differently. A wrong term in the
                // normal equations moves the solution by far more (the scenes' noise is
                // 0.4 px, their motion a metre).
                let [t, r, offset, information] = solution_difference(&new, &old);
                assert!(
                    t < 1e-9 && r < 1e-10 && offset < 1e-9 && information < 1e-6,
                    "scene {scene} ({n} points), {options:?}: {t:e} m {r:e} rad {offset:e} px \
                     {information:e}: {new:?} vs {old:?}"
                );
            }
        }
    }
}
