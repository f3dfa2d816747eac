//! How many units a comparison that was not resolved would need, at the effect observed.

use std::f64::consts::PI;

use super::error::{check_finite, check_open_unit, ComparisonError};
use super::normal;
use super::sample::{mean, sample_sd};
use super::wilcoxon::exact_min_p;

/// The asymptotic relative efficiency of the signed-rank test to the t-test on normal data,
/// 3/π ≈ 0.955 (Hodges & Lehmann 1956, Ann. Math. Statist. 27(2)): it needs about π/3 times
/// the units for the same power.
pub const WILCOXON_ARE: f64 = 3.0 / PI;
/// The default power of [`units_needed`].
pub const DEFAULT_POWER: f64 = 0.8;

/// The number of units at which the two-sided signed-rank test of `differences`' observed
/// standardized effect (mean / sample sd) reaches `power` at `alpha / pairs_compared`, the
/// level of Holm's most demanding step: n = ((z₁₋α′/₂ + z_power) / effect)² by the normal
/// approximation, divided by the test's efficiency [`WILCOXON_ARE`], rounded up, and never
/// below the smallest n at which the exact test can reach α′ at all (2/2ⁿ ≤ α′).
///
/// `None` when the mean difference is zero (no effect to extrapolate from) or there are fewer
/// than two differences (no spread). All differences equal and non-zero is an unbounded
/// effect, and gives the exact test's floor. An estimate, not a promise: the observed effect of
/// a few units is itself uncertain.
pub fn units_needed(
    differences: &[f64],
    alpha: f64,
    pairs_compared: usize,
    power: f64,
) -> Result<Option<usize>, ComparisonError> {
    check_open_unit("alpha", alpha)?;
    check_open_unit("the power", power)?;
    if pairs_compared == 0 {
        return Err(ComparisonError::Parameter {
            name: "the number of pairs compared",
            value: 0.0,
            range: "1 and more",
        });
    }
    check_finite(differences, || "the differences".to_string())?;
    let Some(sd) = sample_sd(differences) else {
        return Ok(None);
    };
    let m = mean(differences);
    if m == 0.0 {
        return Ok(None);
    }
    let level = alpha / pairs_compared as f64;
    let floor = exact_floor(level);
    if sd == 0.0 {
        return Ok(Some(floor));
    }
    let effect = m.abs() / sd;
    let z = normal::quantile(1.0 - level / 2.0) + normal::quantile(power);
    // `as` saturates: an effect too small for a usize of units says so by usize::MAX.
    let normal_units = ((z / effect).powi(2) / WILCOXON_ARE).ceil() as usize;
    Ok(Some(normal_units.max(floor)))
}

/// The smallest n whose exact two-sided minimum p-value 2/2ⁿ is at most `level`.
fn exact_floor(level: f64) -> usize {
    // 2/2ⁿ ≤ level ⇔ n ≥ 1 − log₂ level; the loops step over a rounding of the logarithm.
    // 2/2ⁿ is 0 in f64 from n = 1076 on, so the start is held below that and both loops end.
    let mut n = (1.0 - level.log2()).ceil().clamp(1.0, 1100.0) as usize;
    while n > 1 && exact_min_p(n - 1) <= level {
        n -= 1;
    }
    while exact_min_p(n) > level {
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exact_floor() {
        // 2/2⁶ = 0.03125 ≤ 0.05 < 2/2⁵.
        assert_eq!(exact_floor(0.05), 6);
        // 0.05 / 10 pairs = 0.005: 2/2⁹ = 0.0039.
        assert_eq!(exact_floor(0.005), 9);
        // Exactly attainable: 2/2⁵ = 0.0625.
        assert_eq!(exact_floor(0.0625), 5);
        assert_eq!(exact_floor(0.9), 2);
        assert_eq!(exact_floor(0.0), 1075);
        assert_eq!(exact_floor(f64::MIN_POSITIVE), 1023);
    }

    #[test]
    fn normal_approximation_with_the_efficiency() {
        // Effect 0.5 (mean 1, sd 2) at α = 0.05, power 0.8: (1.95996 + 0.84162)² / 0.25
        // = 31.40 t-test units; / (3/π) = 32.88 → 33.
        let d = [-1.0, 3.0, -1.0, 3.0];
        let sd = sample_sd(&d).unwrap();
        assert!((sd - 2.309_401_076_758_503).abs() < 1e-12);
        let scaled: Vec<f64> = d.iter().map(|x| 1.0 + (x - 1.0) * 2.0 / sd).collect();
        assert_eq!(units_needed(&scaled, 0.05, 1, 0.8), Ok(Some(33)));
        // Over 6 pairs the level is 0.05/6: z = 2.638 + 0.842 → (3.480 / 0.5)² π/3 = 50.7 → 51.
        assert_eq!(units_needed(&scaled, 0.05, 6, 0.8), Ok(Some(51)));
        // A large effect is held at the exact test's floor.
        assert_eq!(units_needed(&[10.0, 11.0, 12.0], 0.05, 1, 0.8), Ok(Some(6)));
        assert_eq!(units_needed(&[2.0, 2.0, 2.0], 0.05, 10, 0.8), Ok(Some(9)));
    }

    #[test]
    fn no_effect_or_no_spread_gives_none_and_bad_options_errors() {
        assert_eq!(units_needed(&[-1.0, 1.0], 0.05, 1, 0.8), Ok(None));
        assert_eq!(units_needed(&[0.0, 0.0, 0.0], 0.05, 1, 0.8), Ok(None));
        assert_eq!(units_needed(&[1.0], 0.05, 1, 0.8), Ok(None));
        assert_eq!(units_needed(&[], 0.05, 1, 0.8), Ok(None));
        assert!(units_needed(&[1.0, 2.0], 0.0, 1, 0.8).is_err());
        assert!(units_needed(&[1.0, 2.0], 0.05, 0, 0.8).is_err());
        assert!(units_needed(&[1.0, 2.0], 0.05, 1, 1.0).is_err());
        assert!(units_needed(&[1.0, f64::NAN], 0.05, 1, 0.8).is_err());
    }
}
