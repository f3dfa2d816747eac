//! The standard normal distribution, from statrs's special functions.
//!
//! The tail is Q(½, x²/2), statrs's regularized upper incomplete gamma function: within about
//! 1e-14 relative of scipy's `ndtr` over the whole range (measured on a grid to x = 40), where
//! statrs's own `erfc` is within only about 1e-10 (its rational approximations), too coarse
//! for a p-value checked against scipy's to 1e-9. The quantile is statrs's `erfc_inv`, within
//! about 1e-15 of scipy's `ndtri`.

use statrs::function::erf::erfc_inv;
use statrs::function::gamma::checked_gamma_ur;
use std::f64::consts::SQRT_2;

/// 1 − Φ(x), computed directly so that a far tail keeps its digits.
pub(crate) fn sf(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    // erfc(t) = Q(½, t²) for t ≥ 0; Q's domain excludes 0 (where it is 1) and t² = ∞ (where
    // the tail is 0).
    let upper_tail = |x: f64| {
        if x == 0.0 {
            0.5
        } else {
            0.5 * checked_gamma_ur(0.5, x * x / 2.0).unwrap_or(0.0)
        }
    };
    if x >= 0.0 {
        upper_tail(x)
    } else {
        1.0 - upper_tail(-x)
    }
}

/// Φ(x), the probability below `x`.
pub(crate) fn cdf(x: f64) -> f64 {
    sf(-x)
}

/// Φ⁻¹(p): −∞ at 0 and +∞ at 1, NaN outside [0, 1] (callers check first).
pub(crate) fn quantile(p: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    -SQRT_2 * erfc_inv(2.0 * p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(ours: f64, scipy: f64, relative: f64) -> bool {
        (ours - scipy).abs() <= relative * scipy.abs()
    }

    #[test]
    fn against_scipy_values() {
        // scipy.special.ndtr and ndtri (scipy 1.17.1).
        assert_eq!(cdf(0.0), 0.5);
        assert!(close(cdf(1.959_963_984_540_054), 0.975, 1e-15));
        assert!(close(2.0 * sf(1.0), 0.317_310_507_862_914_15, 1e-14));
        assert!(close(cdf(-2.5), 0.006_209_665_325_776_132, 1e-14));
        // The exact 1 − Φ(10) = 7.6198530241605260659…e-24.
        assert!(close(sf(10.0), 7.619_853_024_160_526e-24, 1e-13));
        assert!(close(cdf(0.3), 0.617_911_422_188_952_6, 1e-15));
        assert!(close(quantile(0.975), 1.959_963_984_540_054, 1e-15));
        assert!(close(quantile(0.8), 0.841_621_233_572_914_2, 1e-15));
        assert!(close(quantile(0.025), -1.959_963_984_540_054, 1e-15));
        assert_eq!(quantile(0.0), f64::NEG_INFINITY);
        assert_eq!(quantile(1.0), f64::INFINITY);
        assert!(quantile(1.5).is_nan());
        assert_eq!(sf(1e200), 0.0);
        assert_eq!(cdf(1e200), 1.0);
        assert!(sf(f64::NAN).is_nan());
    }
}
