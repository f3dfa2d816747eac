//! Camera pose from 3D–2D correspondences with outliers: RANSAC over Lambda Twist P3P samples
//! (Fischler & Bolles 1981; the solver in [`crate::p3p`]), hypotheses scored with MSAC's
//! truncated squared reprojection error (Torr & Zisserman 2000) on every correspondence, the
//! iteration count adapted to the best inlier ratio so far, and the winner refined by
//! Gauss–Newton on its inliers' reprojection errors before the inliers are selected again.
//!
//! Samples come from a seeded generator, so a given input always gives the same result.

// `!(x > 0.0)` on purpose: it is also true for NaN, which must be rejected too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::fmt;

use nalgebra::{Matrix3, Matrix6, Point2, Point3, UnitQuaternion, Vector3, Vector6};

use crate::p3p::p3p;
use crate::{PinholeCamera, Pose};

/// The minimal sample: P3P's three correspondences.
pub const SAMPLE_SIZE: usize = 3;

/// Fewer usable correspondences than this and there is nothing to verify a P3P pose against.
pub const MIN_RANSAC_CORRESPONDENCES: usize = SAMPLE_SIZE + 1;

/// Gauss–Newton steps on the winner's inliers: from the locally optimised pose three steps
/// converge (the reprojection error is nearly quadratic within the 2 px inlier band).
const REFINEMENT_STEPS: usize = 3;

/// Gauss–Newton steps of the local optimisation of each new best hypothesis: two take a
/// minimal-sample pose most of the way, the final refinement does the rest.
const LOCAL_OPTIMISATION_STEPS: usize = 2;

/// At most this many of a new best hypothesis' inliers, spread over the list, enter its local
/// optimisation: enough to constrain six parameters well (LO+ likewise caps the inner sample,
/// Lebeda, Matas & Chum 2012), at a fraction of the cost of all ~500.
const LOCAL_OPTIMISATION_POINTS: usize = 128;

/// Rounds of "refine on the inliers, select the inliers again" after RANSAC: a second round
/// only runs if the first changed the inlier set.
const REFINEMENT_ROUNDS: usize = 2;

/// A Gauss–Newton step shorter than this (radians and scene units) ends the refinement: 1e-6
/// rad moves a KITTI pixel (f = 718 px) by 0.0007 px, far below the noise and the threshold.
const CONVERGED_STEP: f64 = 1e-6;

/// Depths at or below this (scene units) count as behind the camera.
const MIN_DEPTH: f64 = 1e-9;

/// The seed used by [`PnpRansacOptions::default`].
pub const DEFAULT_RANSAC_SEED: u64 = 0x5EED_0F9A_45AC;

#[derive(Debug, Clone, Copy, PartialEq)]
/// Settings of [`pnp_ransac`]'s sampling and inlier test.
pub struct PnpRansacOptions {
    /// Upper bound on the number of samples drawn.
    pub max_iterations: usize,
    /// A correspondence whose reprojection error is at most this (pixels) is an inlier.
    pub threshold_px: f64,
    /// Stop once an all-inlier sample has been drawn with this probability, given the best
    /// inlier ratio so far.
    pub confidence: f64,
    /// Seed of the sample generator.
    pub seed: u64,
}

impl Default for PnpRansacOptions {
    fn default() -> Self {
        Self {
            max_iterations: 300,
            threshold_px: 2.0,
            confidence: 0.999,
            seed: DEFAULT_RANSAC_SEED,
        }
    }
}

/// The pose `T_cam_world` that maps the given points into the camera, and the indices of the
/// correspondences within the threshold under it (ascending).
#[derive(Debug, Clone, PartialEq)]
pub struct PnpRansacSolution {
    /// `T_cam_world`, Gauss–Newton-refined on the inliers unless that refinement failed.
    pub pose: Pose,
    /// Indices of the inlier correspondences, ascending.
    pub inliers: Vec<usize>,
    /// Samples drawn.
    pub iterations: usize,
}

#[derive(Debug, Clone, PartialEq)]
/// Why [`pnp_ransac`] could not run.
pub enum PnpRansacError {
    /// `points` and `pixels` differ in length.
    LengthMismatch {
        /// Number of world points given.
        points: usize,
        /// Number of pixels given.
        pixels: usize,
    },
    /// An option is out of range; the text names it and its value.
    InvalidOption(String),
}

impl fmt::Display for PnpRansacError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LengthMismatch { points, pixels } => {
                write!(f, "PnP RANSAC: {points} points for {pixels} pixels")
            }
            Self::InvalidOption(what) => write!(f, "PnP RANSAC: {what}"),
        }
    }
}

impl std::error::Error for PnpRansacError {}

/// RANSAC PnP from `points` (world frame) to `pixels` (the camera's image). Correspondences
/// with a non-finite coordinate are never sampled nor inliers. `guess`, if given, is scored as
/// the first hypothesis. `Ok(None)` when fewer than [`MIN_RANSAC_CORRESPONDENCES`] usable
/// correspondences are given or no hypothesis keeps that many inliers.
pub fn pnp_ransac(
    points: &[Point3<f64>],
    pixels: &[Point2<f64>],
    camera: &PinholeCamera,
    options: &PnpRansacOptions,
    guess: Option<&Pose>,
) -> Result<Option<PnpRansacSolution>, PnpRansacError> {
    if points.len() != pixels.len() {
        return Err(PnpRansacError::LengthMismatch {
            points: points.len(),
            pixels: pixels.len(),
        });
    }
    if !(options.threshold_px > 0.0 && options.threshold_px.is_finite()) {
        return Err(PnpRansacError::InvalidOption(format!(
            "threshold_px must be positive and finite, not {}",
            options.threshold_px
        )));
    }
    if !(options.confidence > 0.0 && options.confidence <= 1.0) {
        return Err(PnpRansacError::InvalidOption(format!(
            "confidence must be in (0, 1], not {}",
            options.confidence
        )));
    }
    let camera_finite = [camera.fx, camera.fy, camera.cx, camera.cy]
        .iter()
        .all(|v| v.is_finite())
        && camera.fx != 0.0
        && camera.fy != 0.0;
    if !camera_finite {
        return Err(PnpRansacError::InvalidOption(format!(
            "the camera's intrinsics must be finite with non-zero focal lengths: {camera:?}"
        )));
    }
    let usable: Vec<usize> = (0..points.len())
        .filter(|&i| {
            points[i].coords.iter().all(|v| v.is_finite())
                && pixels[i].coords.iter().all(|v| v.is_finite())
        })
        .collect();
    if usable.len() < MIN_RANSAC_CORRESPONDENCES {
        return Ok(None);
    }
    let scorer = Scorer::new(points, pixels, &usable, camera, options.threshold_px);

    let mut best: Option<(Pose, Score)> = None;
    // A hypothesis better than the best so far is locally optimised (LO-RANSAC, Chum, Matas &
    // Kittler 2003): a pose from three noisy points explains only part of the inliers, which
    // would both lose the better model and, through the low inlier ratio, keep the adaptive
    // count high.
    let consider = |pose: Pose, best: &mut Option<(Pose, Score)>| {
        let bound = best.as_ref().map_or(f64::INFINITY, |(_, s)| s.cost);
        let Some(score) = scorer.score(&pose, bound) else {
            return;
        };
        let mut winner = (pose, score);
        let inliers = spread_subset(scorer.inliers(&pose), LOCAL_OPTIMISATION_POINTS);
        if let Some(optimised) = refine_on(&pose, &scorer, &inliers, LOCAL_OPTIMISATION_STEPS) {
            if let Some(s) = scorer.score(&optimised, score.cost) {
                winner = (optimised, s);
            }
        }
        *best = Some(winner);
    };
    if let Some(guess) = guess {
        consider(*guess, &mut best);
    }

    let mut rng = SplitMix64(options.seed);
    let mut needed = options.max_iterations;
    let mut iterations = 0;
    while iterations < needed.min(options.max_iterations) {
        iterations += 1;
        let sample = draw_distinct(&mut rng, usable.len());
        let world = sample.map(|k| points[usable[k]]);
        let bearings = sample.map(|k| camera.unproject(&pixels[usable[k]]));
        for pose in p3p(&world, &bearings) {
            consider(pose, &mut best);
        }
        if let Some((_, score)) = &best {
            let ratio = score.inliers as f64 / usable.len() as f64;
            needed = iterations_for(ratio, options.confidence, options.max_iterations);
        }
    }

    let Some((mut pose, _)) = best else {
        return Ok(None);
    };
    let mut inliers = scorer.inliers(&pose);
    for _ in 0..REFINEMENT_ROUNDS {
        let Some(refined) = refine_on(&pose, &scorer, &inliers, REFINEMENT_STEPS) else {
            break;
        };
        let reselected = scorer.inliers(&refined);
        let unchanged = reselected == inliers;
        pose = refined;
        inliers = reselected;
        if unchanged {
            break;
        }
    }
    // Indices into the caller's slices, not into the usable subset.
    let inliers: Vec<usize> = inliers.into_iter().map(|k| usable[k]).collect();
    if inliers.len() < MIN_RANSAC_CORRESPONDENCES {
        return Ok(None);
    }
    Ok(Some(PnpRansacSolution {
        pose,
        inliers,
        iterations,
    }))
}

/// At most `cap` elements of `items`, evenly strided (all of them if there are no more).
fn spread_subset(items: Vec<usize>, cap: usize) -> Vec<usize> {
    if items.len() <= cap {
        return items;
    }
    (0..cap).map(|k| items[k * items.len() / cap]).collect()
}

/// Samples needed to draw one all-inlier sample of [`SAMPLE_SIZE`] with probability
/// `confidence` when a fraction `inlier_ratio` of the correspondences are inliers, at most
/// `cap`: log(1 − p) / log(1 − w^s).
pub fn iterations_for(inlier_ratio: f64, confidence: f64, cap: usize) -> usize {
    let all_inlier = inlier_ratio.clamp(0.0, 1.0).powi(SAMPLE_SIZE as i32);
    if all_inlier >= 1.0 {
        return 1.min(cap);
    }
    let failure = (1.0 - confidence).max(0.0);
    let denominator = (1.0 - all_inlier).ln();
    if failure <= 0.0 || denominator >= 0.0 {
        return cap;
    }
    let n = (failure.ln() / denominator).ceil();
    if n.is_finite() && n < cap as f64 {
        (n as usize).max(1)
    } else {
        cap
    }
}

#[derive(Debug, Clone, Copy)]
struct Score {
    /// MSAC cost: Σ min(e², threshold²) over the usable correspondences.
    cost: f64,
    inliers: usize,
}

/// The usable correspondences in struct-of-arrays form, so scoring runs branch-free over
/// contiguous columns (the compiler vectorises it).
struct Scorer {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    camera: PinholeCamera,
    threshold_sq: f64,
}

/// Correspondences scored between two checks of the early exit.
const SCORE_CHUNK: usize = 64;

impl Scorer {
    fn new(
        points: &[Point3<f64>],
        pixels: &[Point2<f64>],
        usable: &[usize],
        camera: &PinholeCamera,
        threshold_px: f64,
    ) -> Self {
        let column = |f: &dyn Fn(usize) -> f64| usable.iter().map(|&i| f(i)).collect::<Vec<f64>>();
        Self {
            x: column(&|i| points[i].x),
            y: column(&|i| points[i].y),
            z: column(&|i| points[i].z),
            u: column(&|i| pixels[i].x),
            v: column(&|i| pixels[i].y),
            camera: *camera,
            threshold_sq: threshold_px * threshold_px,
        }
    }

    fn len(&self) -> usize {
        self.x.len()
    }

    fn point(&self, k: usize) -> Vector3<f64> {
        Vector3::new(self.x[k], self.y[k], self.z[k])
    }

    /// Squared reprojection errors of `range` under (`r`, `t`), infinite behind the camera.
    /// Written to `out` by a loop without reductions, so it vectorises.
    #[inline(always)]
    fn errors_sq(
        &self,
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        range: std::ops::Range<usize>,
        out: &mut [f64],
    ) {
        let (fx, fy, cx, cy) = (
            self.camera.fx,
            self.camera.fy,
            self.camera.cx,
            self.camera.cy,
        );
        let (x, y, z) = (
            &self.x[range.clone()],
            &self.y[range.clone()],
            &self.z[range.clone()],
        );
        let (u, v) = (&self.u[range.clone()], &self.v[range.clone()]);
        let out = &mut out[..x.len()];
        for k in 0..out.len() {
            let px = r[(0, 0)] * x[k] + r[(0, 1)] * y[k] + r[(0, 2)] * z[k] + t.x;
            let py = r[(1, 0)] * x[k] + r[(1, 1)] * y[k] + r[(1, 2)] * z[k] + t.y;
            let pz = r[(2, 0)] * x[k] + r[(2, 1)] * y[k] + r[(2, 2)] * z[k] + t.z;
            let inv_z = 1.0 / pz;
            let du = fx * px * inv_z + cx - u[k];
            let dv = fy * py * inv_z + cy - v[k];
            let e = du * du + dv * dv;
            // NaN (a point at the centre) and negative depths both end up infinite.
            out[k] = if pz > MIN_DEPTH { e } else { f64::INFINITY };
        }
    }

    /// The MSAC score of `pose`, or `None` once its cost reaches `bound` (the best cost so far:
    /// the sum only grows, so the rest cannot bring it back under).
    fn score(&self, pose: &Pose, bound: f64) -> Option<Score> {
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let t = pose.translation.vector;
        let threshold_sq = self.threshold_sq;
        let mut errors = [0.0; SCORE_CHUNK];
        let mut cost = 0.0;
        let mut inliers = 0;
        let mut start = 0;
        while start < self.len() {
            let end = (start + SCORE_CHUNK).min(self.len());
            self.errors_sq(&r, &t, start..end, &mut errors);
            let mut lanes = [0.0; 4];
            for (k, e) in errors[..end - start].iter().enumerate() {
                lanes[k % 4] += e.min(threshold_sq);
                inliers += usize::from(*e <= threshold_sq);
            }
            cost += (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
            if cost >= bound {
                return None;
            }
            start = end;
        }
        Some(Score { cost, inliers })
    }

    /// Positions (in the usable subset) of the correspondences within the threshold.
    fn inliers(&self, pose: &Pose) -> Vec<usize> {
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let t = pose.translation.vector;
        let mut inliers = Vec::with_capacity(self.len());
        let mut errors = [0.0; SCORE_CHUNK];
        let mut start = 0;
        while start < self.len() {
            let end = (start + SCORE_CHUNK).min(self.len());
            self.errors_sq(&r, &t, start..end, &mut errors);
            for (k, e) in errors[..end - start].iter().enumerate() {
                if *e <= self.threshold_sq {
                    inliers.push(start + k);
                }
            }
            start = end;
        }
        inliers
    }
}

/// The reprojection cost Σ‖e‖² of `inliers` at a pose and its Gauss–Newton normal equations
/// for the left perturbation `p ← exp(ω)·p + δ` (camera frame), unknowns (ω, δ).
fn normal_equations(
    pose: &Pose,
    scorer: &Scorer,
    inliers: &[usize],
) -> (f64, Matrix6<f64>, Vector6<f64>) {
    let camera = &scorer.camera;
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    // Upper triangle of JᵀJ, row by row: 21 sums instead of 36.
    let mut upper = [0.0; 21];
    let mut gradient = Vector6::<f64>::zeros();
    let mut cost = 0.0;
    for &k in inliers {
        let p = r * scorer.point(k) + t;
        if !(p.z > MIN_DEPTH) {
            cost = f64::INFINITY;
            continue;
        }
        let inv_z = 1.0 / p.z;
        let (xn, yn) = (p.x * inv_z, p.y * inv_z);
        let residuals = [
            camera.fx * xn + camera.cx - scorer.u[k],
            camera.fy * yn + camera.cy - scorer.v[k],
        ];
        // ∂(u, v)/∂(ω, δ) of the pinhole projection under p ← exp(ω)·p + δ, in closed form.
        let (fx, fy) = (camera.fx, camera.fy);
        let ju = [
            -fx * xn * yn,
            fx * (1.0 + xn * xn),
            -fx * yn,
            fx * inv_z,
            0.0,
            -fx * xn * inv_z,
        ];
        let jv = [
            -fy * (1.0 + yn * yn),
            fy * xn * yn,
            fy * xn,
            0.0,
            fy * inv_z,
            -fy * yn * inv_z,
        ];
        let mut n = 0;
        for a in 0..6 {
            for b in a..6 {
                upper[n] += ju[a] * ju[b] + jv[a] * jv[b];
                n += 1;
            }
            gradient[a] += ju[a] * residuals[0] + jv[a] * residuals[1];
        }
        cost += residuals[0] * residuals[0] + residuals[1] * residuals[1];
    }
    let mut hessian = Matrix6::<f64>::zeros();
    let mut n = 0;
    for a in 0..6 {
        for b in a..6 {
            hessian[(a, b)] = upper[n];
            hessian[(b, a)] = upper[n];
            n += 1;
        }
    }
    (cost, hessian, gradient)
}

/// Gauss–Newton on the reprojection errors of `inliers` (positions in the scorer's usable
/// subset), at most `steps` steps, each kept only if the cost does not grow. `None` if the
/// normal equations are singular at the start (fewer than three well-spread points) or a point
/// is behind the camera.
fn refine_on(start: &Pose, scorer: &Scorer, inliers: &[usize], steps: usize) -> Option<Pose> {
    let (mut cost, mut hessian, mut gradient) = normal_equations(start, scorer, inliers);
    if !cost.is_finite() {
        return None;
    }
    let mut pose = *start;
    for taken in 0..steps {
        let Some(cholesky) = hessian.cholesky() else {
            return (taken > 0).then_some(pose);
        };
        let step = cholesky.solve(&(-gradient));
        let rotation_step =
            UnitQuaternion::from_scaled_axis(Vector3::new(step[0], step[1], step[2]));
        let mut candidate = pose;
        candidate.rotation = rotation_step * pose.rotation;
        candidate.translation.vector =
            rotation_step * pose.translation.vector + Vector3::new(step[3], step[4], step[5]);
        if step.norm() < CONVERGED_STEP {
            return Some(candidate);
        }
        let (candidate_cost, h, g) = normal_equations(&candidate, scorer, inliers);
        if !(candidate_cost <= cost) {
            break;
        }
        (pose, cost, hessian, gradient) = (candidate, candidate_cost, h, g);
    }
    Some(pose)
}

/// splitmix64 (Steele, Lea & Flood 2014): a tiny generator with good statistics, so sampling
/// is reproducible without a dependency.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (Lemire's multiply-shift; the bias is below 2⁻⁵⁰ for our n).
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

/// Three distinct indices in `0..n` (`n ≥ 3`).
fn draw_distinct(rng: &mut SplitMix64, n: usize) -> [usize; SAMPLE_SIZE] {
    let first = rng.below(n);
    let mut second = rng.below(n);
    while second == first {
        second = rng.below(n);
    }
    let mut third = rng.below(n);
    while third == first || third == second {
        third = rng.below(n);
    }
    [first, second, third]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    const CAMERA: PinholeCamera = PinholeCamera {
        fx: 718.856,
        fy: 718.856,
        cx: 607.1928,
        cy: 185.2157,
    };
    const WIDTH: f64 = 1226.0;
    const HEIGHT: f64 = 370.0;

    /// A KITTI-like frame: `n` points 3–60 m ahead seen by a camera moved by `truth`, a fraction
    /// `outlier_ratio` of the pixels replaced by uniformly random ones (at least 10 px from
    /// where they belong), the inliers with Gaussian-ish noise of `noise_px`.
    struct Frame {
        points: Vec<Point3<f64>>,
        pixels: Vec<Point2<f64>>,
        truth: Pose,
        outliers: Vec<bool>,
    }

    fn frame(n: usize, outlier_ratio: f64, noise_px: f64, seed: u64) -> Frame {
        let mut rng = SplitMix64(seed);
        let mut uniform = move || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        let truth = Pose::from_parts(
            Translation3::new(0.02, -0.01, -0.9),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.004, 0.02, -0.003)),
        );
        let mut points = Vec::with_capacity(n);
        let mut pixels = Vec::with_capacity(n);
        let mut outliers = Vec::with_capacity(n);
        while points.len() < n {
            let depth = 3.0 + 57.0 * uniform() * uniform();
            let (u, v) = (uniform() * WIDTH, uniform() * HEIGHT);
            let point = Point3::from(CAMERA.unproject(&Point2::new(u, v)) * depth);
            let Some(seen) = CAMERA.project(&(truth * point)) else {
                continue;
            };
            let outlier = uniform() < outlier_ratio;
            let pixel = if outlier {
                let mut p;
                loop {
                    p = Point2::new(uniform() * WIDTH, uniform() * HEIGHT);
                    if (p - seen).norm() > 10.0 {
                        break;
                    }
                }
                p
            } else {
                // The sum of three uniforms: bell-shaped, standard deviation noise_px.
                let mut bell = || (uniform() + uniform() + uniform() - 1.5) * 2.0 * noise_px;
                seen + nalgebra::Vector2::new(bell(), bell())
            };
            points.push(point);
            pixels.push(pixel);
            outliers.push(outlier);
        }
        Frame {
            points,
            pixels,
            truth,
            outliers,
        }
    }

    fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
        let e = a.inverse() * b;
        (e.rotation.angle().to_degrees(), e.translation.vector.norm())
    }

    #[test]
    fn recovers_pose_and_inliers_with_40_percent_outliers() {
        let f = frame(830, 0.4, 0.5, 1);
        let s = pnp_ransac(
            &f.points,
            &f.pixels,
            &CAMERA,
            &PnpRansacOptions::default(),
            None,
        )
        .unwrap()
        .expect("a solution");
        let (r, t) = pose_error(&s.pose, &f.truth);
        assert!(r < 0.01 && t < 0.005, "{r} deg {t} m");
        let true_inliers: Vec<usize> = (0..f.points.len()).filter(|&i| !f.outliers[i]).collect();
        let missed = true_inliers
            .iter()
            .filter(|i| !s.inliers.contains(i))
            .count();
        let wrong = s.inliers.iter().filter(|&&i| f.outliers[i]).count();
        // Noise of 0.5 px per axis leaves almost every inlier within 2 px; an outlier lands
        // within 2 px of its true projection with probability ~π·2²/(1226·370) each.
        assert!(
            missed <= 2,
            "{missed} of {} inliers missed",
            true_inliers.len()
        );
        assert!(wrong <= 1, "{wrong} outliers kept");
        // The adaptive count stops long before the cap at 60 % inliers (29 samples once the
        // best hypothesis explains all inliers).
        assert!(s.iterations <= 40, "{} iterations", s.iterations);
    }

    #[test]
    fn exact_data_gives_the_exact_pose_and_every_point() {
        let f = frame(200, 0.0, 0.0, 2);
        let s = pnp_ransac(
            &f.points,
            &f.pixels,
            &CAMERA,
            &PnpRansacOptions::default(),
            None,
        )
        .unwrap()
        .unwrap();
        let (r, t) = pose_error(&s.pose, &f.truth);
        assert!(r < 1e-7 && t < 1e-8, "{r} deg {t} m");
        assert_eq!(s.inliers, (0..200).collect::<Vec<_>>());
        assert_eq!(s.iterations, 1);
    }

    #[test]
    fn the_returned_pose_is_the_least_squares_fit_to_its_inliers() {
        // A minimal-sample pose is off by ~0.005° at 0.5 px noise; after the refinement the
        // pose must be the reprojection-error minimum on its inliers, which Gauss–Newton
        // started from the true pose reaches too. (At this noise the inlier set is stable
        // after one round, so the returned inliers are the ones the pose was fitted to.)
        let f = frame(830, 0.35, 0.5, 3);
        let s = pnp_ransac(
            &f.points,
            &f.pixels,
            &CAMERA,
            &PnpRansacOptions::default(),
            None,
        )
        .unwrap()
        .unwrap();
        let all: Vec<usize> = (0..f.points.len()).collect();
        let scorer = Scorer::new(&f.points, &f.pixels, &all, &CAMERA, 2.0);
        let optimum = refine_on(&f.truth, &scorer, &s.inliers, 20).unwrap();
        let (r, t) = pose_error(&s.pose, &optimum);
        assert!(r < 1e-4 && t < 1e-5, "{r} deg {t} m from the optimum");
        let (r, t) = pose_error(&s.pose, &f.truth);
        assert!(r < 0.02 && t < 0.01, "{r} deg {t} m");
    }

    #[test]
    fn deterministic_for_a_seed() {
        let f = frame(830, 0.35, 0.7, 4);
        let options = PnpRansacOptions::default();
        let a = pnp_ransac(&f.points, &f.pixels, &CAMERA, &options, None).unwrap();
        let b = pnp_ransac(&f.points, &f.pixels, &CAMERA, &options, None).unwrap();
        assert_eq!(a, b);
        assert!(a.is_some());
        // Another seed draws other samples (the result may coincide, the sample count rarely).
        let other = PnpRansacOptions {
            seed: 99,
            ..options
        };
        let c = pnp_ransac(&f.points, &f.pixels, &CAMERA, &other, None)
            .unwrap()
            .unwrap();
        let (r, t) = pose_error(&c.pose, &f.truth);
        assert!(r < 0.02 && t < 0.01, "{r} deg {t} m");
    }

    #[test]
    fn non_finite_correspondences_are_skipped_not_fatal() {
        let mut f = frame(100, 0.2, 0.3, 5);
        f.points[3].x = f64::NAN;
        f.pixels[7].y = f64::INFINITY;
        f.points[11].z = f64::NEG_INFINITY;
        let s = pnp_ransac(
            &f.points,
            &f.pixels,
            &CAMERA,
            &PnpRansacOptions::default(),
            None,
        )
        .unwrap()
        .unwrap();
        assert!(!s.inliers.iter().any(|i| [3, 7, 11].contains(i)));
        // Inliers are indices into the caller's slices (not into the finite subset): each is
        // within the threshold under the returned pose.
        for &i in &s.inliers {
            let seen = CAMERA.project(&(s.pose * f.points[i])).unwrap();
            assert!((seen - f.pixels[i]).norm() <= 2.0, "inlier {i}");
        }
        assert!(s.inliers.len() > 70, "{} inliers", s.inliers.len());
        let (r, t) = pose_error(&s.pose, &f.truth);
        assert!(r < 0.02 && t < 0.01, "{r} deg {t} m");

        let all_nan = vec![Point3::new(f64::NAN, 0.0, 1.0); 50];
        let pixels = vec![Point2::new(600.0, 180.0); 50];
        assert_eq!(
            pnp_ransac(
                &all_nan,
                &pixels,
                &CAMERA,
                &PnpRansacOptions::default(),
                None
            ),
            Ok(None)
        );
    }

    #[test]
    fn degenerate_input_gives_no_solution() {
        let options = PnpRansacOptions::default();
        // Collinear points: every sample is degenerate.
        let truth = Pose::identity();
        let line: Vec<Point3<f64>> = (0..40)
            .map(|k| Point3::new(0.1 * k as f64, 0.05 * k as f64, 5.0 + 0.5 * k as f64))
            .collect();
        let pixels: Vec<Point2<f64>> = line
            .iter()
            .map(|p| CAMERA.project(&(truth * p)).unwrap())
            .collect();
        assert_eq!(
            pnp_ransac(&line, &pixels, &CAMERA, &options, None),
            Ok(None)
        );

        // Every point behind the camera that recorded the pixels: no pose with the points in
        // front explains them (the mirror image would need a reflection), so at most a chance
        // handful of the 200 fit whatever pose wins.
        let f = frame(200, 0.0, 0.0, 6);
        let behind: Vec<Point3<f64>> = f
            .points
            .iter()
            .map(|p| f.truth.inverse() * Point3::from(-(f.truth * p).coords))
            .collect();
        let s = pnp_ransac(&behind, &f.pixels, &CAMERA, &options, None).unwrap();
        assert!(
            s.as_ref().is_none_or(|s| s.inliers.len() < 10),
            "{:?} inliers",
            s.map(|s| s.inliers.len())
        );

        // Too few correspondences, and mismatched lengths.
        assert_eq!(
            pnp_ransac(&f.points[..3], &f.pixels[..3], &CAMERA, &options, None),
            Ok(None)
        );
        assert_eq!(
            pnp_ransac(&f.points, &f.pixels[..10], &CAMERA, &options, None),
            Err(PnpRansacError::LengthMismatch {
                points: 200,
                pixels: 10
            })
        );
        let bad = PnpRansacOptions {
            threshold_px: f64::NAN,
            ..options
        };
        assert!(matches!(
            pnp_ransac(&f.points, &f.pixels, &CAMERA, &bad, None),
            Err(PnpRansacError::InvalidOption(_))
        ));
    }

    #[test]
    fn iteration_count_follows_the_confidence_formula() {
        // log(0.001) / log(1 − 0.65³) = 21.5 → 22; all inliers → 1; none → the cap.
        assert_eq!(iterations_for(0.65, 0.999, 300), 22);
        assert_eq!(iterations_for(1.0, 0.999, 300), 1);
        assert_eq!(iterations_for(0.0, 0.999, 300), 300);
        assert_eq!(iterations_for(0.1, 0.999, 300), 300);
        assert_eq!(iterations_for(0.5, 1.0, 300), 300);
    }

    #[test]
    fn a_good_guess_is_kept_when_samples_are_worse() {
        let f = frame(100, 0.3, 0.0, 7);
        let options = PnpRansacOptions {
            max_iterations: 1,
            ..PnpRansacOptions::default()
        };
        let s = pnp_ransac(&f.points, &f.pixels, &CAMERA, &options, Some(&f.truth))
            .unwrap()
            .unwrap();
        let (r, t) = pose_error(&s.pose, &f.truth);
        assert!(r < 1e-7 && t < 1e-8, "{r} deg {t} m");
        let true_inliers: Vec<usize> = (0..100).filter(|&i| !f.outliers[i]).collect();
        assert_eq!(s.inliers, true_inliers);
    }
}
