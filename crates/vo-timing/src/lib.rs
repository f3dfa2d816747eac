//! Timing figures normalised by a reference workload, stored as a baseline, and the verdict that
//! compares a new run with it.
//!
//! A figure is a stage's median time divided by the median time of a fixed reference workload
//! measured in the same process, so a machine twice as fast halves both and the figure stays.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Default allowed slowdown: a figure more than 30 % above its baseline is a regression.
pub const DEFAULT_TOLERANCE: f64 = 0.30;
/// Default bound on a figure's spread (interquartile range / median of its repeats): above it
/// the measurement is too noisy to tell a regression of the tolerance's size.
pub const DEFAULT_MAX_SPREAD: f64 = 0.25;

/// Summary of repeated measurements of one quantity (milliseconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Samples {
    pub median_ms: f64,
    /// Interquartile range over the median (0 for a single sample).
    pub spread: f64,
    pub repeats: usize,
}

impl Samples {
    /// `None` when there is no finite sample.
    pub fn from_ms(values: &[f64]) -> Option<Self> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let median = quantile(&v, 0.5);
        let iqr = quantile(&v, 0.75) - quantile(&v, 0.25);
        Some(Self {
            median_ms: median,
            spread: if median > 0.0 { iqr / median } else { 0.0 },
            repeats: v.len(),
        })
    }
}

/// Linear-interpolated quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// One stage's timing: raw samples and the figure normalised by the reference workload.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    /// Median of the raw times (ms); `spread` is that of the normalised figure.
    pub samples: Samples,
    /// Median over repeats of each repeat's stage time divided by the reference workload timed
    /// next to it.
    pub normalized: f64,
}

/// A whole measurement: the machine, the reference workload and every figure, keyed
/// `detector/stage` (for example `fast/detect`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingReport {
    pub machine: String,
    pub reference: Samples,
    pub frames: usize,
    pub figures: BTreeMap<String, Figure>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RowVerdict {
    Ok,
    Faster,
    Regression,
    /// Out of tolerance, but the new measurement's spread is over the bound.
    Noisy,
    /// Not in the baseline (nothing to compare).
    New,
    /// In the baseline but not measured now.
    Missing,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub key: String,
    pub baseline: Option<f64>,
    pub now: Option<f64>,
    pub ratio: Option<f64>,
    pub spread: Option<f64>,
    pub verdict: RowVerdict,
}

/// The run's outcome, in order of precedence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Some figure is slower than tolerance allows, measured with a spread under the bound.
    Regression,
    /// No clear regression, but some out-of-tolerance figure was too noisy to judge.
    TooNoisy,
    Pass,
}

/// Compares `now` with `baseline`: a figure regresses when `now / baseline > 1 + tolerance`
/// and its spread is at most `max_spread`. Figures within tolerance pass however noisy (the
/// noise did not hide anything), and improvements are reported but never fail.
pub fn judge(
    baseline: &TimingReport,
    now: &TimingReport,
    tolerance: f64,
    max_spread: f64,
) -> (Vec<Row>, Outcome) {
    let mut rows = Vec::new();
    for (key, fig) in &now.figures {
        let row = match baseline.figures.get(key) {
            None => Row {
                key: key.clone(),
                baseline: None,
                now: Some(fig.normalized),
                ratio: None,
                spread: Some(fig.samples.spread),
                verdict: RowVerdict::New,
            },
            Some(base) => {
                let ratio = if base.normalized > 0.0 {
                    fig.normalized / base.normalized
                } else {
                    f64::INFINITY
                };
                let verdict = if ratio > 1.0 + tolerance {
                    if fig.samples.spread > max_spread {
                        RowVerdict::Noisy
                    } else {
                        RowVerdict::Regression
                    }
                } else if ratio < 1.0 / (1.0 + tolerance) {
                    RowVerdict::Faster
                } else {
                    RowVerdict::Ok
                };
                Row {
                    key: key.clone(),
                    baseline: Some(base.normalized),
                    now: Some(fig.normalized),
                    ratio: Some(ratio),
                    spread: Some(fig.samples.spread),
                    verdict,
                }
            }
        };
        rows.push(row);
    }
    for key in baseline
        .figures
        .keys()
        .filter(|k| !now.figures.contains_key(*k))
    {
        rows.push(Row {
            key: key.clone(),
            baseline: baseline.figures.get(key).map(|f| f.normalized),
            now: None,
            ratio: None,
            spread: None,
            verdict: RowVerdict::Missing,
        });
    }
    let outcome = if rows.iter().any(|r| r.verdict == RowVerdict::Regression) {
        Outcome::Regression
    } else if rows.iter().any(|r| r.verdict == RowVerdict::Noisy) {
        Outcome::TooNoisy
    } else {
        Outcome::Pass
    };
    (rows, outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(figs: &[(&str, f64, f64)]) -> TimingReport {
        TimingReport {
            machine: "test".into(),
            reference: Samples {
                median_ms: 10.0,
                spread: 0.01,
                repeats: 5,
            },
            frames: 5,
            figures: figs
                .iter()
                .map(|(k, normalized, spread)| {
                    (
                        k.to_string(),
                        Figure {
                            samples: Samples {
                                median_ms: normalized * 10.0,
                                spread: *spread,
                                repeats: 5,
                            },
                            normalized: *normalized,
                        },
                    )
                })
                .collect(),
        }
    }

    #[test]
    fn samples_median_and_spread() {
        let s = Samples::from_ms(&[10.0, 11.0, 9.0, 10.0, 30.0]).unwrap();
        assert_eq!(s.median_ms, 10.0);
        // Quartiles 10 and 11 → IQR 1 over median 10.
        assert!((s.spread - 0.1).abs() < 1e-12);
        assert!(Samples::from_ms(&[f64::NAN]).is_none());
    }

    #[test]
    fn a_2x_slowdown_is_a_regression() {
        let base = report(&[("fast/detect", 1.0, 0.05), ("fast/vo_frame", 5.0, 0.05)]);
        let now = report(&[("fast/detect", 2.0, 0.05), ("fast/vo_frame", 5.1, 0.05)]);
        let (rows, outcome) = judge(&base, &now, DEFAULT_TOLERANCE, DEFAULT_MAX_SPREAD);
        assert_eq!(outcome, Outcome::Regression);
        assert_eq!(rows[0].verdict, RowVerdict::Regression);
        assert_eq!(rows[1].verdict, RowVerdict::Ok);
    }

    #[test]
    fn improvements_and_small_changes_pass() {
        let base = report(&[("orb/detect", 1.0, 0.05), ("orb/stereo_match", 1.0, 0.05)]);
        let now = report(&[("orb/detect", 0.5, 0.05), ("orb/stereo_match", 1.25, 0.05)]);
        let (rows, outcome) = judge(&base, &now, DEFAULT_TOLERANCE, DEFAULT_MAX_SPREAD);
        assert_eq!(outcome, Outcome::Pass);
        assert_eq!(rows[0].verdict, RowVerdict::Faster);
        assert_eq!(rows[1].verdict, RowVerdict::Ok);
    }

    #[test]
    fn noisy_out_of_tolerance_figure_is_not_judged() {
        let base = report(&[("gftt/detect", 1.0, 0.05), ("gftt/vo_frame", 1.0, 0.05)]);
        // Slower, but the repeats disagree by 60 %: too noisy to call.
        let now = report(&[("gftt/detect", 1.6, 0.6), ("gftt/vo_frame", 1.0, 0.9)]);
        let (rows, outcome) = judge(&base, &now, DEFAULT_TOLERANCE, DEFAULT_MAX_SPREAD);
        assert_eq!(outcome, Outcome::TooNoisy);
        assert_eq!(rows[0].verdict, RowVerdict::Noisy);
        // Within tolerance passes even when noisy.
        assert_eq!(rows[1].verdict, RowVerdict::Ok);
        // A clear regression elsewhere outranks the noise.
        let now = report(&[("gftt/detect", 1.6, 0.6), ("gftt/vo_frame", 2.0, 0.05)]);
        assert_eq!(
            judge(&base, &now, DEFAULT_TOLERANCE, DEFAULT_MAX_SPREAD).1,
            Outcome::Regression
        );
    }

    #[test]
    fn new_and_missing_figures_are_listed_but_do_not_fail() {
        let base = report(&[("kaze/detect", 1.0, 0.05)]);
        let now = report(&[("akaze/detect", 1.0, 0.05)]);
        let (rows, outcome) = judge(&base, &now, DEFAULT_TOLERANCE, DEFAULT_MAX_SPREAD);
        assert_eq!(outcome, Outcome::Pass);
        let verdicts: Vec<RowVerdict> = rows.iter().map(|r| r.verdict).collect();
        assert_eq!(verdicts, vec![RowVerdict::New, RowVerdict::Missing]);
    }
}
