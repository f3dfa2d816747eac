//! The minimal absolute-pose solver: Lambda Twist P3P (M. Persson, K. Nordberg, "Lambda Twist:
//! An Accurate Fast Robust Perspective Three Point (P3P) Solver", ECCV 2018, Algorithm 1).
//!
//! Given three world points `x_i` and the unit bearings `y_i` under which a camera sees them,
//! the depths `λ_i` with `λ_i·y_i = R·x_i + t` satisfy three quadrics
//! `λ_i² + λ_j² − 2·b_ij·λ_i·λ_j = a_ij` (`b_ij = y_i·y_j`, `a_ij = |x_i − x_j|²`). Two
//! homogeneous combinations of them, `Λᵀ·D1·Λ = 0` and `Λᵀ·D2·Λ = 0`, span a pencil
//! `D1 + γ·D2`; a real root γ of its determinant (a cubic) gives a degenerate conic, which
//! factors into two planes through the origin of Λ-space. On each plane the remaining quadric
//! is a quadratic in `τ = λ3/λ2`, so there are at most four solutions, found without an
//! iterative polynomial solver. A few Gauss–Newton steps then polish the depths (§3.5).

// `!(x > 0.0)` on purpose: it is also true for NaN, which must be rejected too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::Pose;

/// P3P has at most four real solutions.
pub const MAX_P3P_SOLUTIONS: usize = 4;

/// Gauss–Newton steps on the depths: the paper notes that more than two rarely help, its
/// reference code runs five; we stop early once the constraints hold to rounding.
const DEPTH_REFINEMENT_STEPS: usize = 5;

/// Relative size below which the triangle of world points counts as collinear: the squared
/// area `|x12 × x13|²` against `|x12|²·|x13|²` (the squared sine of the angle at `x_1`).
const COLLINEAR_SINE_SQUARED: f64 = 1e-12;

/// The camera poses `T_cam_world` that see `world[i]` along the bearing `bearings[i]` (unit
/// or not; they are normalised) in front of the camera. Empty for degenerate input: collinear
/// world points, non-finite values, zero bearings, or a configuration with no real solution.
pub fn p3p(world: &[Point3<f64>; 3], bearings: &[Vector3<f64>; 3]) -> Vec<Pose> {
    let finite = world.iter().all(|p| p.coords.iter().all(|v| v.is_finite()))
        && bearings.iter().all(|b| b.iter().all(|v| v.is_finite()));
    if !finite {
        return Vec::new();
    }
    let mut y = [Vector3::zeros(); 3];
    for (unit, b) in y.iter_mut().zip(bearings) {
        let norm = b.norm();
        if !(norm > 0.0) {
            return Vec::new();
        }
        *unit = b / norm;
    }
    let x12 = world[0] - world[1];
    let x13 = world[0] - world[2];
    let x23 = world[1] - world[2];
    let normal = x12.cross(&x13);
    let (a12, a13, a23) = (x12.norm_squared(), x13.norm_squared(), x23.norm_squared());
    if !(normal.norm_squared() > COLLINEAR_SINE_SQUARED * a12 * a13) {
        return Vec::new();
    }
    // Columns x1 − x2, x1 − x3 and their cross product; a rotation maps them to the same
    // construction on the camera-frame points, so R = Y·X⁻¹ (step 14 of Algorithm 1).
    let Some(world_frame_inv) = Matrix3::from_columns(&[x12, x13, normal]).try_inverse() else {
        return Vec::new();
    };
    let (b12, b13, b23) = (y[0].dot(&y[1]), y[0].dot(&y[2]), y[1].dot(&y[2]));

    // a23·(eq 12) − a12·(eq 23) and a23·(eq 13) − a13·(eq 23): homogeneous in Λ.
    let d1 = Matrix3::new(
        a23,
        -a23 * b12,
        0.0,
        -a23 * b12,
        a23 - a12,
        a12 * b23,
        0.0,
        a12 * b23,
        -a12,
    );
    let d2 = Matrix3::new(
        a23,
        0.0,
        -a23 * b13,
        0.0,
        -a13,
        a13 * b23,
        -a23 * b13,
        a13 * b23,
        a23 - a13,
    );

    let mut solutions = Vec::with_capacity(MAX_P3P_SOLUTIONS);
    // Any real root of det(D1 + γ·D2) makes the pencil degenerate; the two planes it factors
    // into are real when its non-zero eigenvalues have opposite signs. The cubic always has a
    // real root; the others are tried only if that one gives no real planes.
    for gamma in pencil_roots(&d1, &d2) {
        let d0 = d1 + d2 * gamma;
        let Some((sigma1, e1, sigma2, e2)) = eigen_with_known_zero(&d0) else {
            continue;
        };
        if !(sigma1 * sigma2 < 0.0) {
            continue;
        }
        // Λᵀ·D0·Λ = σ1·(e1·Λ)² + σ2·(e2·Λ)² = 0  ⇔  (e1 ∓ s·e2)·Λ = 0, s = √(−σ2/σ1).
        let s = (-sigma2 / sigma1).sqrt();
        for sign in [1.0, -1.0] {
            let plane = e1 - e2 * (sign * s);
            if plane.x.abs() < f64::EPSILON * plane.norm() {
                continue;
            }
            // λ1 = w0·λ2 + w1·λ3 on this plane.
            let (w0, w1) = (-plane.y / plane.x, -plane.z / plane.x);
            // a13·(eq 12) − a12·(eq 13) with λ1 substituted, divided by λ2²: a quadratic in τ.
            let qa = (a13 - a12) * w1 * w1 + 2.0 * a12 * b13 * w1 - a12;
            let qb = 2.0 * ((a13 - a12) * w0 * w1 + a12 * b13 * w0 - a13 * b12 * w1);
            let qc = (a13 - a12) * w0 * w0 - 2.0 * a13 * b12 * w0 + a13;
            for tau in positive_quadratic_roots(qa, qb, qc) {
                // eq 23 divided by λ2²: λ2²·(τ² − 2·b23·τ + 1) = a23.
                let denominator = tau * (tau - 2.0 * b23) + 1.0;
                if !(denominator > 0.0) {
                    continue;
                }
                let l2 = (a23 / denominator).sqrt();
                let l3 = tau * l2;
                let l1 = w0 * l2 + w1 * l3;
                if !(l1 > 0.0) {
                    continue;
                }
                let depths =
                    refine_depths(Vector3::new(l1, l2, l3), [b12, b13, b23], [a12, a13, a23]);
                if let Some(pose) = pose_from_depths(&depths, &y, world, &world_frame_inv) {
                    solutions.push(pose);
                }
            }
        }
        if !solutions.is_empty() {
            break;
        }
    }
    solutions
}

/// Real roots of det(D1 + γ·D2), the root the closed form finds first.
fn pencil_roots(d1: &Matrix3<f64>, d2: &Matrix3<f64>) -> Vec<f64> {
    // det(A + γB) = det A + γ·tr(adj(A)·B) + γ²·tr(adj(B)·A) + γ³·det B, where adj(M)ᵀ has the
    // cross products of M's columns as its columns.
    let cofactors = |m: &Matrix3<f64>| {
        Matrix3::from_columns(&[
            m.column(1).cross(&m.column(2)),
            m.column(2).cross(&m.column(0)),
            m.column(0).cross(&m.column(1)),
        ])
    };
    let (cof1, cof2) = (cofactors(d1), cofactors(d2));
    let c3 = d2.column(0).dot(&cof2.column(0));
    let c2 = d1.component_mul(&cof2).sum();
    let c1 = d2.component_mul(&cof1).sum();
    let c0 = d1.column(0).dot(&cof1.column(0));
    if !(c3.abs() > 0.0) || !c3.is_finite() {
        return Vec::new();
    }
    real_cubic_roots(c2 / c3, c1 / c3, c0 / c3)
}

/// Real roots of γ³ + a·γ² + b·γ + c, each polished by one Newton step (Cardano's closed form
/// loses digits when roots are close).
fn real_cubic_roots(a: f64, b: f64, c: f64) -> Vec<f64> {
    // Depressed cubic t³ + p·t + q with γ = t − a/3.
    let p = b - a * a / 3.0;
    let q = (2.0 * a * a * a - 9.0 * a * b) / 27.0 + c;
    let discriminant = q * q / 4.0 + p * p * p / 27.0;
    let shift = a / 3.0;
    let mut roots = Vec::with_capacity(3);
    if discriminant > 0.0 || p >= 0.0 {
        let root = discriminant.max(0.0).sqrt();
        roots.push((-q / 2.0 + root).cbrt() + (-q / 2.0 - root).cbrt() - shift);
    } else {
        // Three real roots (trigonometric form), the largest first.
        let radius = 2.0 * (-p / 3.0).sqrt();
        let angle = ((3.0 * q / (2.0 * p)) * (-3.0 / p).sqrt())
            .clamp(-1.0, 1.0)
            .acos()
            / 3.0;
        for k in 0..3 {
            roots
                .push(radius * (angle - 2.0 * std::f64::consts::PI * k as f64 / 3.0).cos() - shift);
        }
    }
    roots
        .into_iter()
        .map(|g| {
            let f = ((g + a) * g + b) * g + c;
            let df = (3.0 * g + 2.0 * a) * g + b;
            if df != 0.0 {
                g - f / df
            } else {
                g
            }
        })
        .filter(|g| g.is_finite())
        .collect()
}

/// The two non-zero eigenvalues (larger magnitude first) and their unit eigenvectors of a
/// symmetric 3×3 matrix known to be singular (§3.3: its characteristic polynomial is
/// σ·(σ² − tr·σ + sum of principal 2×2 minors)).
fn eigen_with_known_zero(m: &Matrix3<f64>) -> Option<(f64, Vector3<f64>, f64, Vector3<f64>)> {
    let trace = m.trace();
    let minors = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(0, 1)] + m[(0, 0)] * m[(2, 2)]
        - m[(0, 2)] * m[(0, 2)]
        + m[(1, 1)] * m[(2, 2)]
        - m[(1, 2)] * m[(1, 2)];
    let discriminant = trace * trace / 4.0 - minors;
    if !(discriminant >= 0.0) {
        return None;
    }
    let root = discriminant.sqrt();
    let (mut sigma1, mut sigma2) = (trace / 2.0 + root, trace / 2.0 - root);
    if sigma1.abs() < sigma2.abs() {
        std::mem::swap(&mut sigma1, &mut sigma2);
    }
    let e1 = null_vector(&(m - Matrix3::identity() * sigma1))?;
    let e2 = null_vector(&(m - Matrix3::identity() * sigma2))?;
    Some((sigma1, e1, sigma2, e2))
}

/// The unit null vector of a rank-2 symmetric matrix: the longest cross product of two rows.
fn null_vector(m: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let (r0, r1, r2) = (
        m.row(0).transpose(),
        m.row(1).transpose(),
        m.row(2).transpose(),
    );
    let candidates = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let best = candidates
        .into_iter()
        .max_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))?;
    let norm = best.norm();
    (norm > 0.0 && norm.is_finite()).then(|| best / norm)
}

/// The positive real roots of qa·τ² + qb·τ + qc (a numerically stable form of the formula).
fn positive_quadratic_roots(qa: f64, qb: f64, qc: f64) -> impl Iterator<Item = f64> {
    let discriminant = qb * qb - 4.0 * qa * qc;
    let mut roots = [f64::NAN; 2];
    if discriminant > 0.0 && qa != 0.0 {
        let q = -0.5 * (qb + qb.signum() * discriminant.sqrt());
        roots = [q / qa, qc / q];
    }
    roots.into_iter().filter(|t| t.is_finite() && *t > 0.0)
}

/// Gauss–Newton on the three distance constraints in the depths (§3.5); keeps the input if a
/// step does not reduce the residual.
fn refine_depths(mut depths: Vector3<f64>, b: [f64; 3], a: [f64; 3]) -> Vector3<f64> {
    let [b12, b13, b23] = b;
    let [a12, a13, a23] = a;
    let residual = |l: &Vector3<f64>| {
        Vector3::new(
            l.x * l.x + l.y * l.y - 2.0 * b12 * l.x * l.y - a12,
            l.x * l.x + l.z * l.z - 2.0 * b13 * l.x * l.z - a13,
            l.y * l.y + l.z * l.z - 2.0 * b23 * l.y * l.z - a23,
        )
    };
    let mut r = residual(&depths);
    for _ in 0..DEPTH_REFINEMENT_STEPS {
        let cost = r.norm_squared();
        if cost <= (f64::EPSILON * (a12 + a13 + a23)).powi(2) {
            break;
        }
        let (l1, l2, l3) = (depths.x, depths.y, depths.z);
        let jacobian = Matrix3::new(
            2.0 * (l1 - b12 * l2),
            2.0 * (l2 - b12 * l1),
            0.0,
            2.0 * (l1 - b13 * l3),
            0.0,
            2.0 * (l3 - b13 * l1),
            0.0,
            2.0 * (l2 - b23 * l3),
            2.0 * (l3 - b23 * l2),
        );
        let Some(step) = jacobian.lu().solve(&r) else {
            break;
        };
        let candidate = depths - step;
        let r_candidate = residual(&candidate);
        if !(r_candidate.norm_squared() < cost) {
            break;
        }
        depths = candidate;
        r = r_candidate;
    }
    depths
}

fn pose_from_depths(
    depths: &Vector3<f64>,
    y: &[Vector3<f64>; 3],
    world: &[Point3<f64>; 3],
    world_frame_inv: &Matrix3<f64>,
) -> Option<Pose> {
    if !(depths.x > 0.0 && depths.y > 0.0 && depths.z > 0.0) {
        return None;
    }
    let p1 = y[0] * depths.x;
    let v12 = p1 - y[1] * depths.y;
    let v13 = p1 - y[2] * depths.z;
    let rotation = Matrix3::from_columns(&[v12, v13, v12.cross(&v13)]) * world_frame_inv;
    if !rotation.iter().all(|v| v.is_finite()) {
        return None;
    }
    // Exact depths give an exact rotation; rounding leaves it orthonormal to ~1e-12, which the
    // quaternion conversion absorbs.
    let rotation =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rotation));
    let translation = p1 - rotation * world[0].coords;
    translation
        .iter()
        .all(|v| v.is_finite())
        .then(|| Pose::from_parts(Translation3::from(translation), rotation))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn project(pose: &Pose, world: &[Point3<f64>; 3]) -> [Vector3<f64>; 3] {
        world.map(|p| (pose * p).coords)
    }

    fn pose(axis_angle: [f64; 3], t: [f64; 3]) -> Pose {
        Pose::new(Vector3::from(t), Vector3::from(axis_angle))
    }

    fn closest_error(solutions: &[Pose], truth: &Pose) -> (f64, f64) {
        solutions
            .iter()
            .map(|s| {
                let e = s.inverse() * truth;
                (e.rotation.angle(), e.translation.vector.norm())
            })
            .min_by(|a, b| (a.0 + a.1).total_cmp(&(b.0 + b.1)))
            .expect("at least one solution")
    }

    /// splitmix64, for reproducible random configurations without a dependency.
    fn next(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn recovers_the_true_pose_among_solutions_that_all_fit() {
        let mut state = 7u64;
        let mut max_err: (f64, f64) = (0.0, 0.0);
        for _ in 0..2000 {
            let mut u = || 2.0 * next(&mut state) - 1.0;
            let truth = pose([0.5 * u(), 0.5 * u(), 0.5 * u()], [u(), u(), u()]);
            // Points 2–20 m in front of the true camera, expressed in the world frame.
            let cam_points: [Point3<f64>; 3] = std::array::from_fn(|_| {
                let z = 11.0 + 9.0 * u();
                Point3::new(u() * z * 0.6, u() * z * 0.3, z)
            });
            let world = cam_points.map(|p| truth.inverse() * p);
            let bearings = project(&truth, &world);
            let solutions = p3p(&world, &bearings);
            assert!(!solutions.is_empty() && solutions.len() <= MAX_P3P_SOLUTIONS);
            // Every solution sees every point along its bearing, in front of the camera.
            for s in &solutions {
                for (p, b) in world.iter().zip(&bearings) {
                    let c = s * p;
                    assert!(c.z > 0.0);
                    let angle = c
                        .coords
                        .normalize()
                        .dot(&b.normalize())
                        .clamp(-1.0, 1.0)
                        .acos();
                    assert!(angle < 1e-6, "solution off its bearing by {angle} rad");
                }
            }
            let err = closest_error(&solutions, &truth);
            max_err = (max_err.0.max(err.0), max_err.1.max(err.1));
        }
        assert!(max_err.0 < 1e-6 && max_err.1 < 1e-5, "worst {max_err:?}");
    }

    /// The depths of point 1 at which the three distance constraints hold with positive
    /// depths, found independently of the solver: for λ1 = λmax·sin θ on a fine grid, eq 12 and
    /// eq 13 give λ2 and λ3 (two branches each), and sign changes of eq 23's residual along
    /// each branch bracket the roots, which bisection polishes.
    fn depth_one_roots_by_scanning(
        world: &[Point3<f64>; 3],
        bearings: &[Vector3<f64>; 3],
    ) -> Vec<f64> {
        let y = bearings.map(|b| b.normalize());
        let (b12, b13, b23) = (y[0].dot(&y[1]), y[0].dot(&y[2]), y[1].dot(&y[2]));
        let a12 = (world[0] - world[1]).norm_squared();
        let a13 = (world[0] - world[2]).norm_squared();
        let a23 = (world[1] - world[2]).norm_squared();
        let l1_max = (a12 / (1.0 - b12 * b12))
            .min(a13 / (1.0 - b13 * b13))
            .sqrt();
        let other = |l1: f64, b: f64, a: f64, sign: f64| {
            let d = (b * b - 1.0) * l1 * l1 + a;
            (d >= 0.0)
                .then(|| b * l1 + sign * d.sqrt())
                .filter(|l| *l > 0.0)
        };
        let residual = |theta: f64, s2: f64, s3: f64| {
            let l1 = l1_max * theta.sin();
            let l2 = other(l1, b12, a12, s2)?;
            let l3 = other(l1, b13, a13, s3)?;
            Some(l2 * l2 + l3 * l3 - 2.0 * b23 * l2 * l3 - a23)
        };
        let mut roots = Vec::new();
        let steps = 200_000;
        let half_pi = std::f64::consts::FRAC_PI_2;
        for (s2, s3) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let mut previous: Option<(f64, f64)> = None;
            for k in 1..=steps {
                let theta = half_pi * k as f64 / steps as f64;
                let current = residual(theta, s2, s3).map(|r| (theta, r));
                if let (Some((t0, r0)), Some((t1, r1))) = (previous, current) {
                    if r0 == 0.0 || r0.signum() != r1.signum() {
                        let (mut lo, mut hi, mut r_lo) = (t0, t1, r0);
                        for _ in 0..100 {
                            let mid = 0.5 * (lo + hi);
                            let Some(r_mid) = residual(mid, s2, s3) else {
                                break;
                            };
                            if r_mid.signum() == r_lo.signum() {
                                (lo, r_lo) = (mid, r_mid);
                            } else {
                                hi = mid;
                            }
                        }
                        roots.push(l1_max * (0.5 * (lo + hi)).sin());
                    }
                }
                previous = current;
            }
        }
        roots
    }

    #[test]
    fn finds_every_real_solution() {
        let mut state = 11u64;
        let mut multiple = 0;
        for _ in 0..100 {
            let mut u = || 2.0 * next(&mut state) - 1.0;
            let truth = pose([0.5 * u(), 0.5 * u(), 0.5 * u()], [u(), u(), u()]);
            // A wide field of view and nearby points make several solutions common.
            let cam_points: [Point3<f64>; 3] = std::array::from_fn(|_| {
                let z = 3.0 + 2.0 * u();
                Point3::new(u() * z, u() * z, z)
            });
            let world = cam_points.map(|p| truth.inverse() * p);
            let bearings = project(&truth, &world);
            let mut scanned = depth_one_roots_by_scanning(&world, &bearings);
            let mut solved: Vec<f64> = p3p(&world, &bearings)
                .iter()
                .map(|s| (s * world[0]).coords.norm())
                .collect();
            scanned.sort_by(f64::total_cmp);
            solved.sort_by(f64::total_cmp);
            assert_eq!(
                scanned.len(),
                solved.len(),
                "scanned {scanned:?}, solved {solved:?}"
            );
            for (a, b) in scanned.iter().zip(&solved) {
                assert!(
                    (a - b).abs() < 1e-6 * a.max(1.0),
                    "scanned {scanned:?}, solved {solved:?}"
                );
            }
            multiple += usize::from(solved.len() > 1);
        }
        // The comparison means something only if configurations with several solutions occur.
        assert!(
            multiple >= 10,
            "{multiple} of 100 configurations had several solutions"
        );
    }

    #[test]
    fn degenerate_input_gives_no_solution() {
        let truth = pose([0.1, -0.2, 0.05], [0.3, -0.1, 0.5]);
        let collinear = [
            Point3::new(0.0, 0.0, 5.0),
            Point3::new(1.0, 1.0, 6.0),
            Point3::new(2.0, 2.0, 7.0),
        ];
        assert!(p3p(&collinear, &project(&truth, &collinear)).is_empty());
        let coincident = [Point3::new(1.0, 2.0, 5.0); 3];
        assert!(p3p(&coincident, &project(&truth, &coincident)).is_empty());

        let world = [
            Point3::new(-1.0, 0.5, 6.0),
            Point3::new(2.0, -0.3, 8.0),
            Point3::new(0.4, 1.1, 4.0),
        ];
        let good = project(&truth, &world);
        let mut nan_point = world;
        nan_point[1].y = f64::NAN;
        assert!(p3p(&nan_point, &good).is_empty());
        let mut nan_bearing = good;
        nan_bearing[2].z = f64::NAN;
        assert!(p3p(&world, &nan_bearing).is_empty());
        let mut infinite = world;
        infinite[0].x = f64::INFINITY;
        assert!(p3p(&infinite, &good).is_empty());
        let mut zero_bearing = good;
        zero_bearing[0] = Vector3::zeros();
        assert!(p3p(&world, &zero_bearing).is_empty());
    }

    #[test]
    fn points_behind_the_camera_are_never_returned_in_front_of_their_true_pose() {
        // Bearings taken from points behind the true camera (negative depth): the true pose
        // is not a P3P solution (depths must be positive), and every solution returned puts the
        // points in front of its camera.
        let truth = pose([0.05, 0.1, -0.02], [0.2, 0.1, -0.3]);
        let world_in_cam = [
            Point3::new(-1.0, 0.5, -6.0),
            Point3::new(2.0, -0.3, -8.0),
            Point3::new(0.4, 1.1, -4.0),
        ];
        let world = world_in_cam.map(|p| truth.inverse() * p);
        // The pixel a pinhole would record: the ray through the point's mirror image.
        let bearings = world_in_cam.map(|p| -p.coords);
        for s in p3p(&world, &bearings) {
            let e = s.inverse() * truth;
            assert!(e.rotation.angle() > 1e-3 || e.translation.vector.norm() > 1e-3);
            for p in &world {
                assert!((s * p).z > 0.0);
            }
        }
    }
}
