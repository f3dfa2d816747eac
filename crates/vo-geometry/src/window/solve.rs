//! The damped Gauss–Newton (Levenberg–Marquardt) loop: normal equations per landmark, the
//! landmarks eliminated by the Schur complement, the reduced camera system solved densely.

use nalgebra::{DMatrix, DVector, Matrix3, Point3, SMatrix, SVector, Vector3};

use super::jacobian::{apply_pose_step, linearize, residuals};
use super::problem::{
    check, WindowError, WindowObservation, WindowOptions, WindowProblem, WindowSolution,
};
use crate::{Pose, StereoRig};

/// The damping the first step is tried with (Marquardt's, relative to the diagonal): the
/// front-end's poses are close, so nearly Gauss–Newton.
const INITIAL_DAMPING: f64 = 1e-4;
/// The damping is divided by this after an accepted step and multiplied by
/// [`DAMPING_INCREASE`] after a rejected one.
const DAMPING_DECREASE: f64 = 3.0;
/// See [`DAMPING_DECREASE`].
const DAMPING_INCREASE: f64 = 8.0;
/// Added to each landmark's 3×3 block so landmarks weakly constrained in depth (far, or seen
/// from one place) stay well conditioned.
const LANDMARK_DAMPING: f64 = 1e-9;

/// The Huber weight and robust cost of residual `r` at `k`.
#[inline]
fn huber(r: f64, k: f64) -> (f64, f64) {
    let a = r.abs();
    if a <= k {
        (1.0, 0.5 * r * r)
    } else {
        (k / a, k * a - 0.5 * k * k)
    }
}

/// The robust cost of every observation and how many were in front of their camera.
fn cost(
    poses: &[Pose],
    landmarks: &[Point3<f64>],
    problem: &WindowProblem,
    rig: &StereoRig,
    k: f64,
) -> (f64, usize) {
    let mut total = 0.0;
    let mut used = 0;
    for o in &problem.observations {
        let Some((r, stereo)) = residuals(
            &poses[o.pose],
            &landmarks[o.landmark],
            o,
            rig,
            problem.disparity_offset_px,
        ) else {
            continue;
        };
        used += 1;
        total += huber(r.x, k).1 + huber(r.y, k).1;
        if stereo {
            total += huber(r.z, k).1;
        }
    }
    (total, used)
}

/// One landmark's share of the normal equations: its 3×3 block and gradient, and its
/// coupling to each free keyframe that observes it.
struct LandmarkBlock {
    landmark: usize,
    v: Matrix3<f64>,
    gradient: Vector3<f64>,
    couplings: Vec<(usize, SMatrix<f64, 6, 3>)>,
}

/// The normal equations at one linearisation: the free keyframes' blocks (dense, 6 per
/// keyframe) and gradient, and the landmarks' blocks.
struct NormalEquations {
    /// Each free keyframe's 6×6 block (the keyframes are coupled only through landmarks).
    u: Vec<SMatrix<f64, 6, 6>>,
    gradient: Vec<SVector<f64, 6>>,
    landmarks: Vec<LandmarkBlock>,
}

/// Linearises every observation (`order`: the observations sorted by landmark) and sums the
/// normal equations.
fn normal_equations(
    poses: &[Pose],
    landmarks: &[Point3<f64>],
    problem: &WindowProblem,
    order: &[usize],
    rig: &StereoRig,
    k: f64,
) -> NormalEquations {
    let fixed = problem.fixed_poses.min(poses.len());
    let free = poses.len() - fixed;
    let mut u = vec![SMatrix::<f64, 6, 6>::zeros(); free];
    let mut gradient = vec![SVector::<f64, 6>::zeros(); free];
    let mut blocks: Vec<LandmarkBlock> = Vec::new();
    for &i in order {
        let o: &WindowObservation = &problem.observations[i];
        let Some(lin) = linearize(
            &poses[o.pose],
            &landmarks[o.landmark],
            o,
            rig,
            problem.disparity_offset_px,
        ) else {
            continue;
        };
        let rows = if lin.stereo { 3 } else { 2 };
        let mut jp = SMatrix::<f64, 6, 3>::zeros(); // (w·J_pose)ᵀ, a column per residual
        let mut jx = Matrix3::<f64>::zeros(); // (w·J_point)ᵀ
        let mut wr = Vector3::zeros();
        for row in 0..rows {
            let (w, _) = huber(lin.residual[row], k);
            jp.set_column(row, &(lin.d_pose.row(row).transpose() * w));
            jx.set_column(row, &(lin.d_point.row(row).transpose() * w));
            wr[row] = w * lin.residual[row];
        }
        if o.pose >= fixed {
            let c = o.pose - fixed;
            u[c] += jp * lin.d_pose;
            gradient[c] += lin.d_pose.transpose() * wr;
        }
        if problem.hold_landmarks {
            continue;
        }
        if blocks.last().is_none_or(|b| b.landmark != o.landmark) {
            blocks.push(LandmarkBlock {
                landmark: o.landmark,
                v: Matrix3::zeros(),
                gradient: Vector3::zeros(),
                couplings: Vec::new(),
            });
        }
        let block = blocks.last_mut().expect("pushed above");
        block.v += jx * lin.d_point;
        block.gradient += lin.d_point.transpose() * wr;
        if o.pose >= fixed {
            let c = o.pose - fixed;
            let w_cl = jp * lin.d_point; // 6×3
            match block.couplings.iter_mut().find(|(p, _)| *p == c) {
                Some((_, w)) => *w += w_cl,
                None => block.couplings.push((c, w_cl)),
            }
        }
    }
    NormalEquations {
        u,
        gradient,
        landmarks: blocks,
    }
}

/// The damped block of a landmark: Marquardt's scaling of the diagonal plus a small constant.
fn damped(v: &Matrix3<f64>, lambda: f64) -> Matrix3<f64> {
    let mut d = *v;
    for i in 0..3 {
        d[(i, i)] += lambda * v[(i, i)] + LANDMARK_DAMPING;
    }
    d
}

/// A step: the free keyframes' (6 each, in order) and each landmark's (by index).
type Step = (DVector<f64>, Vec<(usize, Vector3<f64>)>);

/// The step at damping `lambda`: the free keyframes' (6 each) and each landmark's; `None` when
/// the reduced system is not positive definite. The reduced system is summed in 6×6 blocks,
/// its upper half only (a landmark's couplings are in keyframe order), then mirrored.
fn step(eq: &NormalEquations, lambda: f64) -> Option<Step> {
    let f = eq.u.len();
    let mut blocks = vec![SMatrix::<f64, 6, 6>::zeros(); f * f];
    let mut rhs: Vec<SVector<f64, 6>> = eq.gradient.iter().map(|g| -g).collect();
    for (c, u) in eq.u.iter().enumerate() {
        let mut d = *u;
        for i in 0..6 {
            d[(i, i)] += lambda * u[(i, i)] + LANDMARK_DAMPING;
        }
        blocks[c * f + c] = d;
    }
    let mut inverses = Vec::with_capacity(eq.landmarks.len());
    let mut scaled: Vec<(usize, SMatrix<f64, 6, 3>)> = Vec::new();
    for block in &eq.landmarks {
        let inv = damped(&block.v, lambda).try_inverse();
        if let Some(inv) = inv {
            scaled.clear();
            scaled.extend(block.couplings.iter().map(|(a, w)| (*a, w * inv)));
            for (i, (a, w_inv)) in scaled.iter().enumerate() {
                rhs[*a] += w_inv * block.gradient;
                for (b, w_b) in &block.couplings[i..] {
                    blocks[a * f + b] -= w_inv * w_b.transpose();
                }
            }
        }
        inverses.push(inv);
    }
    let pose_step = if f == 0 {
        DVector::zeros(0)
    } else {
        let mut s = DMatrix::zeros(6 * f, 6 * f);
        for a in 0..f {
            for b in a..f {
                let m = &blocks[a * f + b];
                s.fixed_view_mut::<6, 6>(6 * a, 6 * b).copy_from(m);
                if b != a {
                    s.fixed_view_mut::<6, 6>(6 * b, 6 * a)
                        .copy_from(&m.transpose());
                }
            }
        }
        let mut r = DVector::zeros(6 * f);
        for (c, g) in rhs.iter().enumerate() {
            r.fixed_rows_mut::<6>(6 * c).copy_from(g);
        }
        s.cholesky()?.solve(&r)
    };
    let mut landmark_steps = Vec::with_capacity(eq.landmarks.len());
    for (block, inv) in eq.landmarks.iter().zip(inverses) {
        let Some(inv) = inv else { continue };
        let mut r = -block.gradient;
        for (c, w) in &block.couplings {
            r -= w.transpose() * pose_step.fixed_rows::<6>(6 * c);
        }
        landmark_steps.push((block.landmark, inv * r));
    }
    Some((pose_step, landmark_steps))
}

/// Refines `problem`'s free keyframes and its landmarks together on `rig`'s reprojection
/// errors. Observations of landmarks behind their camera are left out; a step that would put
/// more of them there is rejected. Fails only on a problem that cannot be linearised at all
/// (an index out of range, a value not finite); the solution's poses and landmarks are finite.
pub fn solve_window(
    problem: &WindowProblem,
    rig: &StereoRig,
    options: &WindowOptions,
) -> Result<WindowSolution, WindowError> {
    check(problem)?;
    let k = options.huber_threshold_px;
    let fixed = problem.fixed_poses.min(problem.poses.len());
    let mut poses = problem.poses.clone();
    let mut landmarks = problem.landmarks.clone();
    let mut order: Vec<usize> = (0..problem.observations.len()).collect();
    order.sort_by_key(|&i| problem.observations[i].landmark);
    let (initial_cost, mut used) = cost(&poses, &landmarks, problem, rig, k);
    let mut current = initial_cost;
    let mut lambda = INITIAL_DAMPING;
    let mut iterations = 0;
    'outer: while iterations < options.max_iterations {
        let eq = normal_equations(&poses, &landmarks, problem, &order, rig, k);
        loop {
            iterations += 1;
            let Some((pose_step, landmark_steps)) = step(&eq, lambda) else {
                lambda *= DAMPING_INCREASE;
                if iterations >= options.max_iterations {
                    break 'outer;
                }
                continue;
            };
            let mut candidate_poses = poses.clone();
            let mut largest: f64 = 0.0;
            for (i, pose) in candidate_poses.iter_mut().enumerate().skip(fixed) {
                let d: SMatrix<f64, 6, 1> = pose_step.fixed_rows::<6>(6 * (i - fixed)).into();
                largest = largest.max(d.amax());
                *pose = apply_pose_step(pose, &d);
            }
            let mut candidate_landmarks = landmarks.clone();
            for (l, d) in &landmark_steps {
                largest = largest.max(d.amax());
                candidate_landmarks[*l] += d;
            }
            let finite = largest.is_finite();
            let (c, u) = if finite {
                cost(&candidate_poses, &candidate_landmarks, problem, rig, k)
            } else {
                (f64::INFINITY, 0)
            };
            if finite && c < current && u >= used {
                poses = candidate_poses;
                landmarks = candidate_landmarks;
                current = c;
                used = u;
                lambda = (lambda / DAMPING_DECREASE).max(1e-12);
                if largest < options.converged_step {
                    break 'outer;
                }
                continue 'outer;
            }
            lambda *= DAMPING_INCREASE;
            if iterations >= options.max_iterations || lambda > 1e12 {
                break 'outer;
            }
        }
    }
    Ok(WindowSolution {
        poses,
        landmarks,
        initial_cost,
        final_cost: current,
        iterations,
        used_observations: used,
    })
}

/// Each of `problem`'s observations' largest residual under `solution` (px: left u, v or the
/// right column; `None` behind its camera), in the problem's order. Computed on demand: only
/// a caller looking for outliers needs it.
pub fn observation_errors(
    problem: &WindowProblem,
    solution: &WindowSolution,
    rig: &StereoRig,
) -> Vec<Option<f64>> {
    problem
        .observations
        .iter()
        .map(|o| {
            residuals(
                &solution.poses[o.pose],
                &solution.landmarks[o.landmark],
                o,
                rig,
                problem.disparity_offset_px,
            )
            .map(|(r, _)| r.amax())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{PinholeCamera, IDENTITY_ROWS};
    use nalgebra::{Point2, Translation3, UnitQuaternion};

    fn rig() -> StereoRig {
        StereoRig {
            camera: PinholeCamera {
                fx: 700.0,
                fy: 700.0,
                cx: 620.0,
                cy: 188.0,
            },
            baseline: 0.54,
            width: 1241,
            height: 376,
            left_offset_in_cam0: [0.0; 3],
            left_rotation_in_cam0: IDENTITY_ROWS,
        }
    }

    /// A small deterministic generator (the tests must not depend on a crate's stream).
    struct Lcg(u64);
    impl Lcg {
        fn uniform(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn symmetric(&mut self, half: f64) -> f64 {
            (2.0 * self.uniform() - 1.0) * half
        }
    }

    /// A forward-driving window of `n` keyframes (1 m apart, turning slowly) and landmarks in
    /// front of them, with exact observations (stereo where `stereo`).
    fn scene(n: usize, stereo: bool, rng: &mut Lcg) -> WindowProblem {
        let poses: Vec<Pose> = (0..n)
            .map(|i| {
                let t_world_cam = Pose::from_parts(
                    Translation3::new(0.05 * i as f64, 0.0, i as f64),
                    UnitQuaternion::from_euler_angles(0.0, 0.02 * i as f64, 0.0),
                );
                t_world_cam.inverse()
            })
            .collect();
        let landmarks: Vec<Point3<f64>> = (0..300)
            .map(|_| {
                Point3::new(
                    rng.symmetric(15.0),
                    rng.symmetric(3.0),
                    n as f64 + 5.0 + rng.uniform() * 40.0,
                )
            })
            .collect();
        let rig = rig();
        let mut observations = Vec::new();
        for (p, pose) in poses.iter().enumerate() {
            for (l, x) in landmarks.iter().enumerate() {
                let y = pose * x;
                let left = rig.camera.project(&y).unwrap();
                let right_x =
                    stereo.then(|| rig.camera.fx * (y.x - rig.baseline) / y.z + rig.camera.cx);
                observations.push(WindowObservation {
                    pose: p,
                    landmark: l,
                    left: Point2::new(left.x, left.y),
                    right_x,
                });
            }
        }
        WindowProblem {
            poses,
            landmarks,
            observations,
            fixed_poses: 1,
            disparity_offset_px: 0.0,
            hold_landmarks: false,
        }
    }

    fn options() -> WindowOptions {
        WindowOptions {
            max_iterations: 30,
            huber_threshold_px: 1.0,
            converged_step: 1e-10,
        }
    }

    fn perturb(problem: &WindowProblem, rng: &mut Lcg, pose_m: f64, point_m: f64) -> WindowProblem {
        let mut p = problem.clone();
        for pose in p.poses.iter_mut().skip(problem.fixed_poses) {
            let d = SMatrix::<f64, 6, 1>::from_fn(|i, _| {
                rng.symmetric(if i < 3 { 0.01 } else { pose_m })
            });
            *pose = apply_pose_step(pose, &d);
        }
        for x in &mut p.landmarks {
            *x += Vector3::new(
                rng.symmetric(point_m),
                rng.symmetric(point_m),
                rng.symmetric(point_m),
            );
        }
        p
    }

    #[test]
    fn exact_observations_are_recovered_from_perturbed_poses_and_landmarks() {
        let mut rng = Lcg(7);
        let truth = scene(6, true, &mut rng);
        let start = perturb(&truth, &mut rng, 0.2, 0.3);
        let solution = solve_window(&start, &rig(), &options()).unwrap();
        assert!(
            solution.final_cost < 1e-10 * solution.initial_cost,
            "{solution:?}"
        );
        assert_eq!(
            solution.poses[0], truth.poses[0],
            "the oldest keyframe is held"
        );
        for (a, b) in solution.poses.iter().zip(&truth.poses) {
            let d = a * b.inverse();
            assert!(
                d.translation.vector.norm() < 1e-6 && d.rotation.angle() < 1e-8,
                "{d}"
            );
        }
        for (a, b) in solution.landmarks.iter().zip(&truth.landmarks) {
            assert!((a - b).norm() < 1e-5, "{a} {b}");
        }
        assert_eq!(solution.used_observations, truth.observations.len());
    }

    #[test]
    fn outliers_are_held_off_by_the_huber_loss() {
        let mut rng = Lcg(11);
        let truth = scene(5, true, &mut rng);
        let mut start = perturb(&truth, &mut rng, 0.1, 0.1);
        // One observation in ten off by 20–40 px.
        for (i, o) in start.observations.iter_mut().enumerate() {
            if i % 10 == 3 {
                o.left.x += 20.0 + rng.uniform() * 20.0;
            }
        }
        let solution = solve_window(&start, &rig(), &options()).unwrap();
        // Least squares without the robust loss is pulled much further.
        let plain = solve_window(
            &start,
            &rig(),
            &WindowOptions {
                huber_threshold_px: 1e6,
                ..options()
            },
        )
        .unwrap();
        let err = |poses: &[Pose]| {
            poses
                .iter()
                .zip(&truth.poses)
                .map(|(a, b)| (a * b.inverse()).translation.vector.norm())
                .fold(0.0, f64::max)
        };
        // Measured: 0.063 m robust, 0.60 m plain (one-sided outliers bias Huber a little).
        assert!(err(&solution.poses) < 0.1, "{}", err(&solution.poses));
        assert!(
            err(&plain.poses) > 5.0 * err(&solution.poses),
            "{} {}",
            err(&plain.poses),
            err(&solution.poses)
        );
    }

    #[test]
    fn a_monocular_window_with_two_keyframes_held_recovers_the_rest() {
        let mut rng = Lcg(3);
        let mut truth = scene(6, false, &mut rng);
        truth.fixed_poses = 2;
        let start = perturb(&truth, &mut rng, 0.05, 0.2);
        let solution = solve_window(&start, &rig(), &options()).unwrap();
        assert_eq!(&solution.poses[..2], &truth.poses[..2]);
        for (a, b) in solution.poses.iter().zip(&truth.poses) {
            let d = a * b.inverse();
            assert!(d.translation.vector.norm() < 1e-5, "{d}");
        }
    }

    #[test]
    fn with_the_landmarks_held_only_the_free_pose_moves() {
        let mut rng = Lcg(13);
        let truth = scene(3, true, &mut rng);
        let mut start = perturb(&truth, &mut rng, 0.2, 0.0);
        start.fixed_poses = 2;
        start.hold_landmarks = true;
        let solution = solve_window(&start, &rig(), &options()).unwrap();
        assert_eq!(solution.landmarks, truth.landmarks);
        let d = solution.poses[2] * truth.poses[2].inverse();
        assert!(d.translation.vector.norm() < 1e-7, "{d}");
    }

    #[test]
    fn bad_indices_and_values_are_refused_with_what_was_wrong() {
        let mut rng = Lcg(5);
        let mut p = scene(2, true, &mut rng);
        p.observations[4].landmark = 999;
        let e = solve_window(&p, &rig(), &options()).unwrap_err();
        assert!(
            e.to_string().contains("observation 4 names keyframe"),
            "{e}"
        );
        let mut p = scene(2, true, &mut rng);
        p.landmarks[3].y = f64::NAN;
        let e = solve_window(&p, &rig(), &options()).unwrap_err();
        assert_eq!(
            e,
            WindowError::NotFinite {
                what: "landmark",
                index: 3
            }
        );
    }

    /// At the truth every observation's error is zero but the one moved, whose error is its
    /// move; a landmark put behind a camera has none there.
    #[test]
    fn observation_errors_name_the_observation_that_is_off() {
        let mut rng = Lcg(11);
        let mut problem = scene(3, true, &mut rng);
        problem.observations[5].left.y += 2.5;
        let at_truth = WindowSolution {
            poses: problem.poses.clone(),
            landmarks: problem.landmarks.clone(),
            initial_cost: 0.0,
            final_cost: 0.0,
            iterations: 0,
            used_observations: problem.observations.len(),
        };
        let errors = observation_errors(&problem, &at_truth, &rig());
        assert_eq!(errors.len(), problem.observations.len());
        for (i, e) in errors.iter().enumerate() {
            let expected = if i == 5 { 2.5 } else { 0.0 };
            assert!(
                e.is_some_and(|e| (e - expected).abs() < 1e-6),
                "observation {i}: {e:?}"
            );
        }
        let mut behind = at_truth;
        let first = problem.observations[0];
        let camera = behind.poses[first.pose];
        behind.landmarks[first.landmark] = camera.inverse() * Point3::new(0.0, 0.0, -5.0);
        let errors = observation_errors(&problem, &behind, &rig());
        assert_eq!(errors[0], None);
    }

    #[test]
    fn landmarks_behind_a_camera_are_left_out_and_the_rest_solved() {
        let mut rng = Lcg(9);
        let truth = scene(4, true, &mut rng);
        let mut start = perturb(&truth, &mut rng, 0.05, 0.05);
        start.landmarks[0] = Point3::new(0.0, 0.0, -50.0);
        let solution = solve_window(&start, &rig(), &options()).unwrap();
        assert!(solution.used_observations < truth.observations.len());
        assert!(solution
            .poses
            .iter()
            .all(|p| p.translation.vector.iter().all(|v| v.is_finite())));
        let d = solution.poses[3] * truth.poses[3].inverse();
        assert!(d.translation.vector.norm() < 1e-5, "{d}");
    }
}
