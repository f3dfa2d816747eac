//! One table cell: a method's values over units, summarised.

use serde::Serialize;

use super::bootstrap::{bootstrap_mean_ci, BootstrapOptions, ConfidenceInterval};
use super::error::{check_finite, ComparisonError};
use super::sample::{mean, median, sample_sd};
use super::variance::unit_means;

/// A method's values over units: the trials of each unit averaged first, then the statistics
/// over the unit means.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellSummary {
    /// Units.
    pub units: usize,
    /// Trials over all units (equal to `units` with one trial each).
    pub trials: usize,
    /// Mean of the unit means.
    pub mean: f64,
    /// Median of the unit means.
    pub median: f64,
    /// Sample standard deviation of the unit means (ddof = 1); `None` with one unit.
    pub sd: Option<f64>,
    /// Bootstrap interval of the mean, when asked for and there are two units or more.
    pub ci: Option<ConfidenceInterval>,
}

impl CellSummary {
    /// The summary of per-unit trial values; `bootstrap` gives the interval's options.
    pub fn of(
        trials: &[Vec<f64>],
        bootstrap: Option<&BootstrapOptions>,
    ) -> Result<Self, ComparisonError> {
        let means = unit_means(trials)?;
        Ok(Self {
            trials: trials.iter().map(Vec::len).sum(),
            ..Self::of_unit_values(&means, bootstrap)?
        })
    }

    /// The summary of one value per unit.
    pub fn of_unit_values(
        values: &[f64],
        bootstrap: Option<&BootstrapOptions>,
    ) -> Result<Self, ComparisonError> {
        if values.is_empty() {
            return Err(ComparisonError::NoUnits);
        }
        check_finite(values, || "the unit values".to_string())?;
        let ci = match bootstrap {
            Some(options) => bootstrap_mean_ci(values, options)?,
            None => None,
        };
        Ok(Self {
            units: values.len(),
            trials: values.len(),
            mean: mean(values),
            median: median(values),
            sd: sample_sd(values),
            ci,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trials_are_averaged_before_the_statistics() {
        // Unit means 2, 4, 9: the 4 trials of the last unit weigh as one unit.
        let t = [vec![1.0, 3.0], vec![4.0], vec![9.0, 8.0, 10.0, 9.0]];
        let s = CellSummary::of(&t, Some(&BootstrapOptions::default())).unwrap();
        assert_eq!((s.units, s.trials), (3, 7));
        assert_eq!((s.mean, s.median), (5.0, 4.0));
        assert!((s.sd.unwrap() - 13.0f64.sqrt()).abs() < 1e-15);
        let ci = s.ci.unwrap();
        assert!(ci.low <= 5.0 && 5.0 <= ci.high);
        assert!(CellSummary::of(&t, None).unwrap().ci.is_none());
    }

    #[test]
    fn one_unit_and_none() {
        let s = CellSummary::of(&[vec![2.0, 4.0]], Some(&BootstrapOptions::default())).unwrap();
        assert_eq!((s.units, s.trials, s.mean, s.median), (1, 2, 3.0, 3.0));
        assert_eq!((s.sd, &s.ci), (None, &None));
        assert_eq!(CellSummary::of(&[], None), Err(ComparisonError::NoUnits));
        assert_eq!(
            CellSummary::of_unit_values(&[], None),
            Err(ComparisonError::NoUnits)
        );
        let json = serde_json::to_value(&s).unwrap();
        assert!(json["sd"].is_null() && json["ci"].is_null());
    }
}
