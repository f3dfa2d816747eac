//! The drift of Budzan et al. (Sensors 2025, Section 3.2.1) and a cumulative position error.
//!
//! The paper defines the drift as D(N) = Σ_{i≤N} E_i, "the sum of one-step errors on the 2D
//! map"; its printed formula for E_i is garbled. The reading implemented here is the one that
//! fits its numbers (a drift of 75–88 m on a 2299 m route, a few percent of the path): E_i is the
//! length of the difference between the estimated and the true one-step displacement in the
//! ground plane,
//!
//!   E_i = ‖(p_i − p_{i−1}) − (g_i − g_{i−1})‖,  p, g = (x, z) of the estimate and ground truth,
//!
//! (x–z is the ground plane of the KITTI camera frame: y points down). Summing absolute
//! positions instead would give thousands of metres on such a route, which is why that reading
//! is offered separately as [`cumulative_position_error`] and not called drift.

use vo_geometry::Pose;

use crate::MetricsError;

fn ground(p: &Pose) -> (f64, f64) {
    (p.translation.vector.x, p.translation.vector.z)
}

fn check_lengths(gt: &[Pose], est: &[Pose]) -> Result<(), MetricsError> {
    if gt.len() != est.len() {
        return Err(MetricsError::CountMismatch {
            gt: gt.len(),
            est: est.len(),
        });
    }
    Ok(())
}

/// D(N) for every frame N (D(0) = 0), in metres.
pub fn paper_drift(gt: &[Pose], est: &[Pose]) -> Result<Vec<f64>, MetricsError> {
    check_lengths(gt, est)?;
    let mut out = Vec::with_capacity(gt.len());
    let mut total = 0.0;
    for i in 0..gt.len() {
        if i > 0 {
            let (px, pz) = ground(&est[i]);
            let (qx, qz) = ground(&est[i - 1]);
            let (gx, gz) = ground(&gt[i]);
            let (hx, hz) = ground(&gt[i - 1]);
            total += ((px - qx) - (gx - hx)).hypot((pz - qz) - (gz - hz));
        }
        out.push(total);
    }
    Ok(out)
}

/// C(N) = Σ_{i≤N} ‖p_i − g_i‖ in the ground plane (x–z), for every frame N, in metres.
pub fn cumulative_position_error(gt: &[Pose], est: &[Pose]) -> Result<Vec<f64>, MetricsError> {
    check_lengths(gt, est)?;
    let mut total = 0.0;
    Ok(gt
        .iter()
        .zip(est)
        .map(|(g, p)| {
            let ((px, pz), (gx, gz)) = (ground(p), ground(g));
            total += (px - gx).hypot(pz - gz);
            total
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(n: usize, f: impl Fn(f64) -> (f64, f64, f64)) -> Vec<Pose> {
        (0..n)
            .map(|i| {
                let (x, y, z) = f(i as f64);
                Pose::translation(x, y, z)
            })
            .collect()
    }

    #[test]
    fn exact_trajectory_has_no_drift() {
        let gt = path(50, |t| ((0.1 * t).sin() * 20.0, 0.3 * t, t));
        assert!(paper_drift(&gt, &gt).unwrap().iter().all(|&d| d == 0.0));
        assert!(cumulative_position_error(&gt, &gt)
            .unwrap()
            .iter()
            .all(|&d| d == 0.0));
    }

    #[test]
    fn constant_step_offset_accumulates_linearly() {
        // Each step is off by (0.03, 0.04) in x–z (0.05 m) and by 7 m in height, which the
        // ground-plane drift ignores: D(N) = 0.05·N.
        let gt = path(21, |t| (0.0, 0.0, t));
        let est = path(21, |t| (0.03 * t, 7.0 * t, 1.04 * t));
        let d = paper_drift(&gt, &est).unwrap();
        for (n, v) in d.iter().enumerate() {
            assert!((v - 0.05 * n as f64).abs() < 1e-12, "D({n}) = {v}");
        }
        // The position error at frame i is 0.05·i, so C(N) = 0.05·N(N+1)/2.
        let c = cumulative_position_error(&gt, &est).unwrap();
        assert!((c[20] - 0.05 * 210.0).abs() < 1e-10);
        // A constant offset of the whole estimate is no drift, but a position error.
        let shifted = path(21, |t| (2.0, 0.0, t));
        assert_eq!(*paper_drift(&gt, &shifted).unwrap().last().unwrap(), 0.0);
        assert!((cumulative_position_error(&gt, &shifted).unwrap()[20] - 42.0).abs() < 1e-12);
        assert!(paper_drift(&gt, &est[..3]).is_err());
    }
}
