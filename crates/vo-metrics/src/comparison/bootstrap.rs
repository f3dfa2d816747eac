//! Bootstrap confidence intervals of the mean over units: BCa (scipy.stats.bootstrap's
//! default) and percentile, on a seeded resampling stream.

use std::fmt;

use serde::Serialize;

use super::error::{check_finite, check_open_unit, ComparisonError};
use super::format::significant;
use super::normal;
use super::resample::Resampler;
use super::sample::{all_equal, mean};

/// scipy.stats.bootstrap's default number of resamples.
pub const DEFAULT_RESAMPLES: usize = 9999;
/// The default resampling seed (any fixed value: the interval records the one used).
pub const DEFAULT_SEED: u64 = 0x5eed_0001;
/// The default confidence level.
pub const DEFAULT_LEVEL: f64 = 0.95;

/// How a bootstrap interval is read off the resampled means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CiMethod {
    /// Bias-corrected and accelerated (Efron 1987; Efron & Tibshirani 1993, §14.3): the
    /// percentiles shifted for the bootstrap distribution's median bias and skew. Second-order
    /// accurate, so closer to its level on the few units of a benchmark.
    Bca,
    /// The plain percentiles (1 − level)/2 and (1 + level)/2 of the resampled means.
    Percentile,
}

impl fmt::Display for CiMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CiMethod::Bca => "BCa",
            CiMethod::Percentile => "percentile",
        })
    }
}

/// How to bootstrap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BootstrapOptions {
    /// Confidence level, in (0, 1).
    pub level: f64,
    /// Number of resamples (at least 1).
    pub resamples: usize,
    /// Seed of the resampling stream.
    pub seed: u64,
    /// How the interval is read off the resamples.
    pub method: CiMethod,
}

impl Default for BootstrapOptions {
    fn default() -> Self {
        Self {
            level: DEFAULT_LEVEL,
            resamples: DEFAULT_RESAMPLES,
            seed: DEFAULT_SEED,
            method: CiMethod::Bca,
        }
    }
}

impl BootstrapOptions {
    /// `Ok` when the level is in (0, 1) and there is at least one resample.
    pub fn validate(&self) -> Result<(), ComparisonError> {
        check_open_unit("the confidence level", self.level)?;
        if self.resamples == 0 {
            return Err(ComparisonError::Parameter {
                name: "the number of resamples",
                value: 0.0,
                range: "1 and more",
            });
        }
        Ok(())
    }
}

/// A two-sided confidence interval, with what it takes to compute it again.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfidenceInterval {
    /// Confidence level.
    pub level: f64,
    /// Lower bound.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
    /// How it was read off the resamples: BCa falls back to the percentiles when all the
    /// resampled means lie on one side of the observed one (no bias correction exists then).
    pub method: CiMethod,
    /// Number of resamples.
    pub resamples: usize,
    /// Seed of the resampling stream.
    pub seed: u64,
}

impl fmt::Display for ConfidenceInterval {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} % CI [{}, {}] ({}, {} resamples, seed {})",
            significant(100.0 * self.level, 4),
            significant(self.low, 4),
            significant(self.high, 4),
            self.method,
            self.resamples,
            self.seed
        )
    }
}

/// The bootstrap confidence interval of the mean of `values` (one per unit). `None` with fewer
/// than two values (one unit says nothing of the spread); all values equal gives the interval
/// [value, value], as every resample does.
pub fn bootstrap_mean_ci(
    values: &[f64],
    options: &BootstrapOptions,
) -> Result<Option<ConfidenceInterval>, ComparisonError> {
    options.validate()?;
    check_finite(values, || "the bootstrapped values".to_string())?;
    if values.len() < 2 {
        return Ok(None);
    }
    let theta = mean(values);
    let interval = |low, high, method| {
        Some(ConfidenceInterval {
            level: options.level,
            low,
            high,
            method,
            resamples: options.resamples,
            seed: options.seed,
        })
    };
    if all_equal(values) {
        return Ok(interval(theta, theta, options.method));
    }
    let means = resampled_means(values, options.resamples, options.seed);
    let alpha = (1.0 - options.level) / 2.0;
    let (q_low, q_high, method) = match options.method {
        CiMethod::Percentile => (alpha, 1.0 - alpha, CiMethod::Percentile),
        CiMethod::Bca => match bca_levels(values, theta, &means, alpha) {
            Some((low, high)) => (low, high, CiMethod::Bca),
            None => (alpha, 1.0 - alpha, CiMethod::Percentile),
        },
    };
    Ok(interval(
        quantile_linear(&means, q_low),
        quantile_linear(&means, q_high),
        method,
    ))
}

/// The means of `resamples` resamples of `values` with replacement, sorted.
fn resampled_means(values: &[f64], resamples: usize, seed: u64) -> Vec<f64> {
    let n = values.len();
    let mut stream = Resampler::new(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| values[stream.index(n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    means
}

/// BCa's adjusted quantile levels (scipy's `_bca_interval`, Efron & Tibshirani 1993, eq.
/// 14.10–14.15); `None` when the bias correction is infinite (every resampled mean on one
/// side of `theta`).
fn bca_levels(values: &[f64], theta: f64, sorted_means: &[f64], alpha: f64) -> Option<(f64, f64)> {
    let b = sorted_means.len() as f64;
    // The share of resampled means below the observed one, ties counted half (scipy's
    // `_percentile_of_score`), then its normal quantile: the median-bias correction z0.
    let below = sorted_means.partition_point(|&m| m < theta) as f64;
    let at_or_below = sorted_means.partition_point(|&m| m <= theta) as f64;
    let z0 = normal::quantile((below + at_or_below) / (2.0 * b));
    if !z0.is_finite() {
        return None;
    }
    // The acceleration from the jackknife. For the mean, the jackknife influence values
    // (n − 1)(θ̄₍.₎ − θ₍ᵢ₎) are exactly xᵢ − x̄, so they are computed so, without the
    // cancellation of differencing n leave-one-out means.
    let (cubes, squares) = values.iter().fold((0.0, 0.0), |(c, s), v| {
        let u = v - theta;
        (c + u * u * u, s + u * u)
    });
    let a = cubes / (6.0 * squares.powf(1.5));
    let z_alpha = normal::quantile(alpha);
    let adjusted = |z: f64| {
        let shifted = z0 + z;
        normal::cdf(z0 + shifted / (1.0 - a * shifted))
    };
    let (low, high) = (adjusted(z_alpha), adjusted(-z_alpha));
    (low.is_finite() && high.is_finite()).then_some((low, high))
}

/// The `q` quantile of sorted values by linear interpolation between order statistics
/// (Hyndman & Fan's type 7: numpy's and `scipy.stats.quantile`'s default).
fn quantile_linear(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(method: CiMethod) -> BootstrapOptions {
        BootstrapOptions {
            method,
            ..BootstrapOptions::default()
        }
    }

    #[test]
    fn degenerate_samples_give_a_stated_result() {
        let o = options(CiMethod::Bca);
        assert_eq!(bootstrap_mean_ci(&[], &o), Ok(None));
        assert_eq!(bootstrap_mean_ci(&[3.0], &o), Ok(None));
        let ci = bootstrap_mean_ci(&[2.5; 6], &o).unwrap().unwrap();
        assert_eq!((ci.low, ci.high, ci.method), (2.5, 2.5, CiMethod::Bca));
        assert!(matches!(
            bootstrap_mean_ci(&[1.0, f64::NAN], &o),
            Err(ComparisonError::NonFinite { index: 1, .. })
        ));
        for bad in [0.0, 1.0, f64::NAN] {
            let o = BootstrapOptions { level: bad, ..o };
            assert!(matches!(
                bootstrap_mean_ci(&[1.0, 2.0], &o),
                Err(ComparisonError::Parameter { .. })
            ));
        }
        let o = BootstrapOptions { resamples: 0, ..o };
        assert!(bootstrap_mean_ci(&[1.0, 2.0], &o).is_err());
    }

    #[test]
    fn intervals_contain_the_mean_and_are_reproducible() {
        let x = [1.2, 0.4, 3.3, 2.2, 0.9, 1.7, 5.1, 0.2];
        for method in [CiMethod::Bca, CiMethod::Percentile] {
            let o = options(method);
            let ci = bootstrap_mean_ci(&x, &o).unwrap().unwrap();
            let m = mean(&x);
            assert!(ci.low < m && m < ci.high, "{ci}");
            assert_eq!(ci.method, method);
            assert_eq!((ci.resamples, ci.seed), (o.resamples, o.seed));
            // The same seed gives the same interval to the bit; another seed another one.
            assert_eq!(bootstrap_mean_ci(&x, &o).unwrap().unwrap(), ci);
            let other = BootstrapOptions { seed: 99, ..o };
            assert_ne!(bootstrap_mean_ci(&x, &other).unwrap().unwrap(), ci);
        }
        // A right-skewed sample: BCa moves the interval right of the percentile one.
        let bca = bootstrap_mean_ci(&x, &options(CiMethod::Bca))
            .unwrap()
            .unwrap();
        let pct = bootstrap_mean_ci(&x, &options(CiMethod::Percentile))
            .unwrap()
            .unwrap();
        assert!(bca.high > pct.high && bca.low > pct.low, "{bca} / {pct}");
    }

    #[test]
    fn two_units_and_one_resample_stay_finite() {
        // Two values: a third of the resampled means on each side and at the mean.
        for resamples in [1, 2, 1000] {
            let o = BootstrapOptions {
                resamples,
                ..options(CiMethod::Bca)
            };
            let ci = bootstrap_mean_ci(&[1.0, 2.0], &o).unwrap().unwrap();
            assert!(
                ci.low.is_finite() && ci.high.is_finite() && ci.low <= ci.high,
                "{ci}"
            );
            assert!(ci.low >= 1.0 && ci.high <= 2.0, "{ci}");
        }
    }

    #[test]
    fn type_7_quantiles() {
        let s = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile_linear(&s, 0.0), 1.0);
        assert_eq!(quantile_linear(&s, 1.0), 5.0);
        assert_eq!(quantile_linear(&s, 0.5), 3.0);
        // numpy.quantile([1, 2, 3, 4, 5], 0.1) = 1.4.
        assert!((quantile_linear(&s, 0.1) - 1.4).abs() < 1e-15);
        assert_eq!(quantile_linear(&[7.0], 0.3), 7.0);
    }

    #[test]
    fn the_interval_reads_as_words() {
        let ci = ConfidenceInterval {
            level: 0.95,
            low: 0.123_456,
            high: 2.5,
            method: CiMethod::Bca,
            resamples: 9999,
            seed: 7,
        };
        assert_eq!(
            ci.to_string(),
            "95 % CI [0.1235, 2.5] (BCa, 9999 resamples, seed 7)"
        );
    }
}
