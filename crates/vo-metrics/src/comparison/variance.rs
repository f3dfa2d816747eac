//! Trials within units: their means (what the statistics over units take), and how much of
//! the spread is the seed's and how much the data's.

use serde::Serialize;

use super::error::{check_finite, ComparisonError};
use super::sample::mean;

/// Checks that there is at least one unit, each with at least one finite trial.
fn check_trials(trials: &[Vec<f64>]) -> Result<(), ComparisonError> {
    if trials.is_empty() {
        return Err(ComparisonError::NoUnits);
    }
    for (unit, values) in trials.iter().enumerate() {
        if values.is_empty() {
            return Err(ComparisonError::EmptyUnit { unit });
        }
        check_finite(values, || format!("unit {unit}"))?;
    }
    Ok(())
}

/// The mean of each unit's trials, in unit order: the trials of a unit (RANSAC seeds on the
/// same data) are not independent replicates of the benchmark, so they are averaged before any
/// statistic over units.
pub fn unit_means(trials: &[Vec<f64>]) -> Result<Vec<f64>, ComparisonError> {
    check_trials(trials)?;
    Ok(trials.iter().map(|t| mean(t)).collect())
}

/// The variance of one method's values split into the part between trials of a unit (the
/// seed) and the part between units (the data), by the method of moments of the one-way
/// random-effects ANOVA with units as groups (Searle, Casella & McCulloch 1992, §3.5).
///
/// With n_i trials in unit i, N = Σ n_i and k units: MSW = ΣΣ (y_ij − ȳ_i)² / (N − k),
/// MSB = Σ n_i (ȳ_i − ȳ)² / (k − 1), and the between-unit variance (MSB − MSW) / n0 with
/// n0 = (N − Σ n_i² / N) / (k − 1), the mean trial count adjusted for an unbalanced design
/// (n0 = n when every unit has n trials), clamped at 0 (the estimate can come out negative
/// when the units differ less than the seed noise predicts).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VarianceComponents {
    /// Units.
    pub units: usize,
    /// Trials over all units.
    pub trials_total: usize,
    /// Variance between the trials of a unit (seed), MSW; `None` when every unit has one
    /// trial: the seed's share is then not measurable, and it is inside the between-unit part.
    pub within_unit_variance: Option<f64>,
    /// Variance between units (data); `None` with one unit. With one trial per unit it is the
    /// sample variance of the unit values, the seed's share included.
    pub between_unit_variance: Option<f64>,
    /// √ of the within-unit variance.
    pub within_unit_sd: Option<f64>,
    /// √ of the between-unit variance.
    pub between_unit_sd: Option<f64>,
}

impl VarianceComponents {
    /// The components of per-unit trial values (possibly unequal trial counts).
    pub fn of(trials: &[Vec<f64>]) -> Result<Self, ComparisonError> {
        check_trials(trials)?;
        let k = trials.len();
        let total: usize = trials.iter().map(Vec::len).sum();
        let n = total as f64;
        let grand = trials.iter().flatten().sum::<f64>() / n;
        let means: Vec<f64> = trials.iter().map(|t| mean(t)).collect();
        let ss_within: f64 = trials
            .iter()
            .zip(&means)
            .map(|(t, m)| t.iter().map(|y| (y - m) * (y - m)).sum::<f64>())
            .sum();
        let within = (total > k).then(|| ss_within / (total - k) as f64);
        let between = (k > 1).then(|| {
            let ss_between: f64 = trials
                .iter()
                .zip(&means)
                .map(|(t, m)| t.len() as f64 * (m - grand) * (m - grand))
                .sum();
            let ms_between = ss_between / (k - 1) as f64;
            let sum_sq_counts: f64 = trials.iter().map(|t| (t.len() * t.len()) as f64).sum();
            let n0 = (n - sum_sq_counts / n) / (k - 1) as f64;
            ((ms_between - within.unwrap_or(0.0)) / n0).max(0.0)
        });
        Ok(Self {
            units: k,
            trials_total: total,
            within_unit_variance: within,
            between_unit_variance: between,
            within_unit_sd: within.map(f64::sqrt),
            between_unit_sd: between.map(f64::sqrt),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn means_per_unit_and_bad_input() {
        assert_eq!(
            unit_means(&[vec![1.0, 3.0], vec![5.0], vec![0.0, 1.0, 2.0]]),
            Ok(vec![2.0, 5.0, 1.0])
        );
        assert_eq!(unit_means(&[]), Err(ComparisonError::NoUnits));
        assert_eq!(
            unit_means(&[vec![1.0], vec![]]),
            Err(ComparisonError::EmptyUnit { unit: 1 })
        );
        assert_eq!(
            VarianceComponents::of(&[vec![1.0], vec![2.0, f64::INFINITY]]),
            Err(ComparisonError::NonFinite {
                what: "unit 1".into(),
                index: 1
            })
        );
    }

    #[test]
    fn balanced_design_by_hand() {
        // Unit means 2, 4, 9; grand mean 5. SSW = 2 + 2 + 2 = 6 over N − k = 3: MSW = 2.
        // SSB = 2·(9 + 1 + 16) = 52 over k − 1 = 2: MSB = 26; n0 = 2: (26 − 2) / 2 = 12.
        let v = VarianceComponents::of(&[vec![1.0, 3.0], vec![3.0, 5.0], vec![8.0, 10.0]]).unwrap();
        assert_eq!((v.units, v.trials_total), (3, 6));
        assert_eq!(v.within_unit_variance, Some(2.0));
        assert_eq!(v.between_unit_variance, Some(12.0));
        assert_eq!(v.within_unit_sd, Some(2.0f64.sqrt()));
    }

    #[test]
    fn unbalanced_design_uses_n0() {
        // Counts 1, 2, 3: N = 6, n0 = (6 − 14/6) / 2 = 11/6.
        let t = [vec![0.0], vec![1.0, 3.0], vec![4.0, 5.0, 6.0]];
        let v = VarianceComponents::of(&t).unwrap();
        // SSW = 0 + 2 + 2 = 4 over 3; grand mean 19/6; SSB = (19/6)² + 2(2 − 19/6)² + 3(5 − 19/6)².
        let g: f64 = 19.0 / 6.0;
        let msb = (g * g + 2.0 * (2.0 - g).powi(2) + 3.0 * (5.0 - g).powi(2)) / 2.0;
        let msw = 4.0 / 3.0;
        assert!((v.within_unit_variance.unwrap() - msw).abs() < 1e-15);
        let expected = (msb - msw) / (11.0 / 6.0);
        assert!((v.between_unit_variance.unwrap() - expected).abs() < 1e-14);
    }

    #[test]
    fn one_trial_per_unit_and_one_unit() {
        let v = VarianceComponents::of(&[vec![1.0], vec![3.0], vec![5.0]]).unwrap();
        assert_eq!(v.within_unit_variance, None);
        assert_eq!(v.within_unit_sd, None);
        // The sample variance of 1, 3, 5.
        assert_eq!(v.between_unit_variance, Some(4.0));
        let v = VarianceComponents::of(&[vec![1.0, 2.0, 3.0]]).unwrap();
        assert_eq!(v.within_unit_variance, Some(1.0));
        assert_eq!(v.between_unit_variance, None);
    }

    #[test]
    fn seed_noise_larger_than_the_units_spread_clamps_at_zero() {
        let v = VarianceComponents::of(&[vec![0.0, 10.0], vec![1.0, 9.0]]).unwrap();
        assert_eq!(v.between_unit_variance, Some(0.0));
        assert_eq!(v.between_unit_sd, Some(0.0));
        assert!(v.within_unit_variance.unwrap() > 0.0);
    }
}
