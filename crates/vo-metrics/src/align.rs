//! Umeyama's closed-form alignment of an estimate to the ground truth (SE(3), Sim(3), scale).

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};
use serde::{Serialize, Serializer};
use vo_geometry::Pose;

use crate::MetricsError;

/// The centred point set counts as degenerate (collinear, or all points equal) when its second
/// singular value is below this fraction of the first: below it the rotation about the line is
/// rounding noise, not information. evo raises an error there; we fall back instead.
const DEGENERATE_SINGULAR_RATIO: f64 = 1e-12;
/// Points spread less than this (mean squared distance from the centroid, m²) are one point:
/// neither a rotation nor a scale can be estimated from them.
const CONSTANT_SPREAD_M2: f64 = 1e-24;
/// Sim(3) and scale alignment need this many poses (two points only give a line).
pub const SIM3_MIN_POSES: usize = 3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AlignMode {
    /// The estimate as given.
    None,
    /// Rotation and translation (evo `-a`).
    Se3,
    /// Rotation, translation and scale (evo `-a -s`).
    Sim3,
    /// Only the Sim(3) scale, applied to the translations (evo `-s` without `-a`).
    Scale,
}

impl AlignMode {
    fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Se3 => "SE(3)",
            Self::Sim3 => "Sim(3)",
            Self::Scale => "scale",
        }
    }
}

impl std::str::FromStr for AlignMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Self::None),
            "se3" => Ok(Self::Se3),
            "sim3" => Ok(Self::Sim3),
            "scale" => Ok(Self::Scale),
            _ => Err(format!(
                "unknown alignment {s:?} (none, se3, sim3 or scale)"
            )),
        }
    }
}

/// The similarity `x ↦ scale·rotation·x + translation` that maps estimate positions onto the
/// ground truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Alignment {
    pub mode: AlignMode,
    #[serde(serialize_with = "rows")]
    pub rotation: Matrix3<f64>,
    #[serde(serialize_with = "vector")]
    pub translation: Vector3<f64>,
    pub scale: f64,
    /// How many poses (from the first) the alignment was computed on.
    pub poses_used: usize,
    /// Fallbacks taken on degenerate input.
    pub warnings: Vec<String>,
}

fn rows<S: Serializer>(m: &Matrix3<f64>, s: S) -> Result<S::Ok, S::Error> {
    let r: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]));
    r.serialize(s)
}

fn vector<S: Serializer>(v: &Vector3<f64>, s: S) -> Result<S::Ok, S::Error> {
    [v.x, v.y, v.z].serialize(s)
}

impl Alignment {
    pub fn identity(mode: AlignMode, poses_used: usize) -> Self {
        Self {
            mode,
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
            scale: 1.0,
            poses_used,
            warnings: Vec::new(),
        }
    }

    /// Applies the alignment to poses as evo does: translations are scaled, then the rigid part
    /// is applied from the left (`[R·R_p | s·R·t_p + t]`). The pose's own rotation stays a
    /// rotation.
    pub fn apply(&self, poses: &[Pose]) -> Vec<Pose> {
        let q =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation));
        poses
            .iter()
            .map(|p| {
                let t = self.rotation * (self.scale * p.translation.vector) + self.translation;
                Pose::from_parts(t.into(), q * p.rotation)
            })
            .collect()
    }
}

/// Checks that every pose is finite (poses from a pipeline may carry NaN).
pub fn check_finite(poses: &[Pose], what: &'static str) -> Result<(), MetricsError> {
    match poses.iter().position(|p| {
        !(p.translation.vector.iter().all(|v| v.is_finite())
            && p.rotation.coords.iter().all(|v| v.is_finite()))
    }) {
        Some(index) => Err(MetricsError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Umeyama's alignment of `est` onto `gt` (paired, same length) on all poses or on the first
/// `first_n`, with evo's definitions: the cross-covariance and the variance normalised by 1/n,
/// the reflection correction `S = diag(1, 1, −1)` when `det(U)·det(V) < 0`, the scale
/// `c = tr(D·S)/σ²ₓ`. `AlignMode::Scale` keeps only that scale.
///
/// Degenerate input does not fail: for collinear positions the rotation about the line is
/// undetermined, so the smallest rotation turning the estimate's line onto the ground truth's is
/// used; for constant positions the rotation is the identity and the scale 1 (the translation
/// moves the point onto the ground truth's centroid). Both add a warning.
pub fn align(
    est: &[Pose],
    gt: &[Pose],
    mode: AlignMode,
    first_n: Option<usize>,
) -> Result<Alignment, MetricsError> {
    if est.len() != gt.len() {
        return Err(MetricsError::CountMismatch {
            gt: gt.len(),
            est: est.len(),
        });
    }
    check_finite(est, "the estimate")?;
    check_finite(gt, "the ground truth")?;
    let n = first_n.map_or(est.len(), |n| n.min(est.len()));
    if first_n == Some(0) {
        return Err(MetricsError::Parameter(
            "alignment on the first 0 poses".into(),
        ));
    }
    if mode == AlignMode::None {
        return Ok(Alignment::identity(mode, 0));
    }
    let needed = if mode == AlignMode::Se3 {
        1
    } else {
        SIM3_MIN_POSES
    };
    if n < needed {
        return Err(MetricsError::TooFewForAlignment {
            mode: mode.name(),
            needed,
            found: n,
        });
    }
    let x: Vec<Vector3<f64>> = est[..n].iter().map(|p| p.translation.vector).collect();
    let y: Vec<Vector3<f64>> = gt[..n].iter().map(|p| p.translation.vector).collect();
    let inv_n = 1.0 / n as f64;
    let mean_x = x.iter().sum::<Vector3<f64>>() * inv_n;
    let mean_y = y.iter().sum::<Vector3<f64>>() * inv_n;
    let sigma_x = x.iter().map(|v| (v - mean_x).norm_squared()).sum::<f64>() * inv_n;
    let mut cov = Matrix3::zeros();
    for (xi, yi) in x.iter().zip(&y) {
        cov += (yi - mean_y) * (xi - mean_x).transpose();
    }
    cov *= inv_n;

    let with_scale = mode != AlignMode::Se3;
    let mut warnings = Vec::new();
    let (u, d, v) = svd3(&cov);
    let v_t = v.transpose();
    // svd3 sorts the singular values in decreasing order.
    let order = [0usize, 1, 2];
    let (rotation, scale) = if sigma_x <= CONSTANT_SPREAD_M2 || d[order[0]] <= 0.0 {
        warnings.push(format!(
            "{} alignment: the estimate's aligned positions are all the same point; rotation set to identity{}",
            mode.name(),
            if with_scale { " and scale to 1" } else { "" }
        ));
        (Matrix3::identity(), 1.0)
    } else if d[order[1]] <= DEGENERATE_SINGULAR_RATIO * d[order[0]] {
        // Rank 1: only the line directions are known. u₁ = C·v₁/d₁, so v₁ ↦ u₁ is the direction
        // pairing that gives a positive correlation.
        let v1 = v_t.row(order[0]).transpose();
        let u1 = u.column(order[0]).into_owned();
        let rotation = line_rotation(&v1, &u1);
        warnings.push(format!(
            "{} alignment: the positions are collinear, so the rotation about the line is undetermined; used the smallest rotation turning the estimate's line onto the ground truth's",
            mode.name()
        ));
        (rotation, d[order[0]] / sigma_x)
    } else {
        let mut s = Matrix3::identity();
        if u.determinant() * v_t.determinant() < 0.0 {
            // Ensure a proper rotation (Kabsch): flip the direction of the smallest singular value.
            s[(order[2], order[2])] = -1.0;
        }
        let rotation = u * s * v_t;
        let trace_ds: f64 = (0..3).map(|i| d[i] * s[(i, i)]).sum();
        (rotation, trace_ds / sigma_x)
    };
    let scale = if with_scale { scale } else { 1.0 };
    let alignment = match mode {
        AlignMode::Scale => Alignment {
            mode,
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
            scale,
            poses_used: n,
            warnings,
        },
        _ => Alignment {
            mode,
            rotation,
            translation: mean_y - scale * (rotation * mean_x),
            scale,
            poses_used: n,
            warnings,
        },
    };
    if !(alignment.scale.is_finite()
        && alignment.rotation.iter().all(|v| v.is_finite())
        && alignment.translation.iter().all(|v| v.is_finite()))
    {
        return Err(MetricsError::Parameter(
            "the alignment is not finite (positions too large?)".into(),
        ));
    }
    Ok(alignment)
}

/// Sweeps of the Jacobi SVD before giving up on convergence (3×3 converges in a handful).
const JACOBI_MAX_SWEEPS: usize = 60;

/// The SVD `m = U·diag(d)·Vᵀ` of a 3×3 matrix by one-sided (Hestenes) Jacobi rotations, with `d`
/// in decreasing order. Jacobi is accurate to rounding in each singular vector's direction,
/// which matters here: when the points are nearly collinear the rotation about the line hangs
/// on the small singular values, where nalgebra's bidiagonal SVD is far less accurate
/// (docs/metrics.md).
fn svd3(m: &Matrix3<f64>) -> (Matrix3<f64>, [f64; 3], Matrix3<f64>) {
    let mut a = *m;
    let mut v = Matrix3::identity();
    for _ in 0..JACOBI_MAX_SWEEPS {
        let mut rotated = false;
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let alpha = a.column(p).norm_squared();
            let beta = a.column(q).norm_squared();
            let gamma = a.column(p).dot(&a.column(q));
            if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                continue;
            }
            rotated = true;
            let zeta = (beta - alpha) / (2.0 * gamma);
            let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
            let c = 1.0 / (1.0 + t * t).sqrt();
            let s = c * t;
            for mat in [&mut a, &mut v] {
                let (cp, cq) = (mat.column(p).into_owned(), mat.column(q).into_owned());
                mat.set_column(p, &(cp * c - cq * s));
                mat.set_column(q, &(cp * s + cq * c));
            }
        }
        if !rotated {
            break;
        }
    }
    let mut order = [0usize, 1, 2];
    let norms: [f64; 3] = std::array::from_fn(|i| a.column(i).norm());
    order.sort_by(|&i, &j| norms[j].total_cmp(&norms[i]));
    let d = order.map(|i| norms[i]);
    let mut u = Matrix3::zeros();
    let mut v_sorted = Matrix3::zeros();
    for (k, &i) in order.iter().enumerate() {
        v_sorted.set_column(k, &v.column(i));
        if norms[i] > 0.0 {
            u.set_column(k, &(a.column(i) / norms[i]));
        }
    }
    // Columns of U for zero singular values: complete an orthonormal basis.
    if d[1] <= 0.0 {
        let u0 = if d[0] > 0.0 {
            u.column(0).into_owned()
        } else {
            Vector3::x()
        };
        let helper = if u0.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u1 = u0.cross(&helper).normalize();
        u.set_column(0, &u0);
        u.set_column(1, &u1);
    }
    // The third column is fixed by the first two up to sign; computing it from a·v₂/d₂ instead
    // fails when d₂ is rounding noise (planar positions: all heights equal), where that
    // direction is garbage and U stops being orthonormal. Keep the sign a·v₂ suggests.
    let u0 = u.column(0).into_owned();
    let u1 = {
        let raw = u.column(1).into_owned();
        let ortho = raw - u0 * u0.dot(&raw);
        if ortho.norm() > 0.0 {
            ortho.normalize()
        } else {
            raw
        }
    };
    let mut u2 = u0.cross(&u1);
    if d[2] > 0.0 && a.column(order[2]).dot(&u2) < 0.0 {
        u2 = -u2;
    }
    u.set_column(1, &u1);
    u.set_column(2, &u2);
    (u, d, v_sorted)
}

/// The smallest rotation taking unit vector `from` to unit vector `to` (a half turn about a
/// perpendicular axis when they are opposite).
fn line_rotation(from: &Vector3<f64>, to: &Vector3<f64>) -> Matrix3<f64> {
    if let Some(q) = UnitQuaternion::rotation_between(from, to) {
        return q.to_rotation_matrix().into_inner();
    }
    let helper = if from.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let axis = Unit::new_normalize(from.cross(&helper));
    Rotation3::from_axis_angle(&axis, std::f64::consts::PI).into_inner()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_gt() -> Vec<Pose> {
        (0..40)
            .map(|i| {
                let f = f64::from(i);
                Pose::new(
                    Vector3::new(3.0 * (0.2 * f).sin(), 0.1 * f, 0.8 * f + 0.02 * f * f),
                    Vector3::new(0.01 * f, 0.05 * f, -0.02 * f),
                )
            })
            .collect()
    }

    /// est = S⁻¹·gt for a known similarity S, so aligning est must recover S.
    fn transformed(gt: &[Pose], rot: &UnitQuaternion<f64>, t: &Vector3<f64>, s: f64) -> Vec<Pose> {
        gt.iter()
            .map(|p| {
                let tp = rot.inverse() * ((p.translation.vector - t) / s);
                Pose::from_parts(tp.into(), rot.inverse() * p.rotation)
            })
            .collect()
    }

    fn max_position_gap(a: &[Pose], b: &[Pose]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(p, q)| (p.translation.vector - q.translation.vector).norm())
            .fold(0.0, f64::max)
    }

    #[test]
    fn recovers_a_known_sim3_exactly() {
        let gt = sample_gt();
        let rot = UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0);
        let t = Vector3::new(5.0, -2.0, 7.5);
        let est = transformed(&gt, &rot, &t, 2.5);
        let a = align(&est, &gt, AlignMode::Sim3, None).unwrap();
        assert!((a.scale - 2.5).abs() < 1e-12, "{}", a.scale);
        assert!((a.rotation - rot.to_rotation_matrix().into_inner()).norm() < 1e-12);
        assert!((a.translation - t).norm() < 1e-11);
        assert!(a.warnings.is_empty());
        let aligned = a.apply(&est);
        assert!(max_position_gap(&aligned, &gt) < 1e-11);
        // The orientations are brought back as well.
        for (p, q) in aligned.iter().zip(&gt) {
            assert!(p.rotation.angle_to(&q.rotation) < 1e-12);
        }
        // SE(3) on a scaled copy leaves the scale at 1; scale-only keeps the rotation identity.
        let se3 = align(&est, &gt, AlignMode::Se3, None).unwrap();
        assert_eq!(se3.scale, 1.0);
        assert!((se3.rotation - rot.to_rotation_matrix().into_inner()).norm() < 1e-12);
        let sc = align(&est, &gt, AlignMode::Scale, None).unwrap();
        assert!((sc.scale - 2.5).abs() < 1e-12);
        assert_eq!(sc.rotation, Matrix3::identity());
    }

    #[test]
    fn jacobi_svd_reconstructs_to_rounding() {
        let m = Matrix3::new(1149.0, 3.0, -0.2, 2.5, 0.06, 1e-4, -0.3, 1e-3, 1.5e-7);
        let (u, d, v) = svd3(&m);
        let back = u * Matrix3::from_diagonal(&Vector3::from(d)) * v.transpose();
        assert!((back - m).norm() < 1e-12, "{}", (back - m).norm());
        assert!((u.transpose() * u - Matrix3::identity()).norm() < 1e-14);
        assert!((v.transpose() * v - Matrix3::identity()).norm() < 1e-14);
        assert!(d[0] >= d[1] && d[1] >= d[2]);
        // Rank 1 and zero: U is still orthonormal.
        let (u, d, _) =
            svd3(&(Vector3::new(1.0, 2.0, 2.0) * Vector3::new(0.0, 3.0, 4.0).transpose()));
        assert!((d[0] - 15.0).abs() < 1e-12 && d[1] < 1e-12);
        assert!((u.transpose() * u - Matrix3::identity()).norm() < 1e-12);
        let (u, d, _) = svd3(&Matrix3::zeros());
        assert_eq!(d, [0.0; 3]);
        assert!((u.determinant().abs() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn planar_positions_give_an_orthonormal_rotation() {
        // Ground truth exactly in the y = 0 plane (a synthetic road), the estimate with tiny
        // height noise: the third singular value is rounding noise.
        let gt: Vec<Pose> = (0..200)
            .map(|i| {
                let t = f64::from(i) * 0.05;
                let yaw = if t > 5.0 { (t - 5.0) * 0.3 } else { 0.0 };
                Pose::new(
                    Vector3::new(t.sin() * 3.0 + t * 2.0, 0.0, t * 10.0),
                    Vector3::new(0.0, yaw, 0.0),
                )
            })
            .collect();
        let est: Vec<Pose> = gt
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mut q = *p;
                q.translation.vector.y += 1e-9 * ((i * 7919) % 13) as f64;
                q
            })
            .collect();
        let a = align(&est, &gt, AlignMode::Se3, None).unwrap();
        let r = a.rotation;
        assert!(
            (r.transpose() * r - Matrix3::identity()).norm() < 1e-9,
            "{r}"
        );
        assert!((r.determinant() - 1.0).abs() < 1e-9);
        let aligned = a.apply(&est);
        let rot = crate::ape(&gt, &aligned).unwrap().rotation_deg.max;
        assert!(rot < 1e-6, "{rot}");
    }

    #[test]
    fn reflection_gives_a_proper_rotation() {
        // The estimate is the ground truth mirrored (x → −x): the best orthogonal map is the
        // mirror, which the correction must refuse in favour of a rotation.
        let gt = sample_gt();
        let est: Vec<Pose> = gt
            .iter()
            .map(|p| {
                let v = p.translation.vector;
                Pose::translation(-v.x, v.y, v.z)
            })
            .collect();
        let a = align(&est, &gt, AlignMode::Se3, None).unwrap();
        assert!((a.rotation.determinant() - 1.0).abs() < 1e-12);
        assert!((a.rotation.transpose() * a.rotation - Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn first_n_alignment_uses_only_the_first_poses() {
        let gt = sample_gt();
        let rot = UnitQuaternion::from_euler_angles(0.0, 0.4, 0.0);
        let t = Vector3::new(1.0, 0.0, -3.0);
        let mut est = transformed(&gt, &rot, &t, 1.0);
        // Corrupt everything after the first 10 poses: alignment on them must not care.
        for p in est.iter_mut().skip(10) {
            p.translation.vector += Vector3::new(50.0, -20.0, 9.0);
        }
        let a = align(&est, &gt, AlignMode::Se3, Some(10)).unwrap();
        assert_eq!(a.poses_used, 10);
        assert!((a.translation - t).norm() < 1e-11);
        let all = align(&est, &gt, AlignMode::Se3, None).unwrap();
        assert!((all.translation - t).norm() > 1.0);
    }

    #[test]
    fn degenerate_inputs_fall_back_with_a_warning() {
        let line: Vec<Pose> = (0..10)
            .map(|i| Pose::translation(0.0, 0.0, f64::from(i)))
            .collect();
        let est: Vec<Pose> = (0..10)
            .map(|i| Pose::translation(2.0 * f64::from(i), 0.0, 0.0))
            .collect();
        let a = align(&est, &line, AlignMode::Sim3, None).unwrap();
        assert_eq!(a.warnings.len(), 1, "{:?}", a.warnings);
        assert!((a.scale - 0.5).abs() < 1e-12);
        assert!(max_position_gap(&a.apply(&est), &line) < 1e-12);

        // Opposite directions need a half turn.
        let back: Vec<Pose> = (0..10)
            .map(|i| Pose::translation(0.0, 0.0, -f64::from(i)))
            .collect();
        let a = align(&back, &line, AlignMode::Se3, None).unwrap();
        assert!(max_position_gap(&a.apply(&back), &line) < 1e-12);

        let constant = vec![Pose::translation(1.0, 2.0, 3.0); 5];
        let a = align(&constant, &line[..5], AlignMode::Sim3, None).unwrap();
        assert_eq!((a.scale, a.rotation), (1.0, Matrix3::identity()));
        assert!((a.translation - Vector3::new(-1.0, -2.0, -1.0)).norm() < 1e-12);
        assert_eq!(a.warnings.len(), 1);

        assert!(matches!(
            align(&est[..2], &line[..2], AlignMode::Sim3, None),
            Err(MetricsError::TooFewForAlignment { needed: 3, .. })
        ));
        let mut nan = est.clone();
        nan[4].translation.vector.y = f64::NAN;
        assert_eq!(
            align(&nan, &line, AlignMode::Se3, None).unwrap_err(),
            MetricsError::NonFinite {
                what: "the estimate",
                index: 4
            }
        );
    }
}
