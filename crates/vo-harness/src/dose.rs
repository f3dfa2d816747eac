//! Dose-response: each detector's metric against the severity of a degradation applied to
//! whole VO runs (`vo.dose_response`), with its confidence interval over units, the severity at
//! which the runs break down, and a robustness score. Above [`crate::units`] only.
//!
//! - A level's value is the mean over units of the unit means (trials averaged within a unit
//!   first), with a bootstrap interval over units, as `vobench compare`'s cells.
//! - **Breakdown** is the first level at which the runs lose more than
//!   [`DoseOptions::lost_share`] of their frames or the metric exceeds
//!   [`DoseOptions::error_multiple`] times the clean runs' (severity 0). It is found on the
//!   means over units and, for its spread, on each trial's mean over units on its own.
//! - **Robustness** is the area under the normalised accuracy curve over severity, divided by
//!   the grid's largest severity: at each level min(1, clean / value), 0 from the breakdown
//!   on, 1 at severity 0, joined by straight lines. 1 is a detector the grid does not hurt.

use std::collections::BTreeMap;

use serde::Serialize;
use vo_config::SeverityKind;
use vo_metrics::comparison::{BootstrapOptions, CellSummary, ComparisonError};

use crate::record::Record;
use crate::units::{method_label, unit_table, UnitMetric, UnitTable, UnitTableError};

/// Default of [`DoseOptions::lost_share`]: a run that loses a fifth of its frames is broken.
pub const DEFAULT_BREAKDOWN_LOST_SHARE: f64 = 0.2;
/// Default of [`DoseOptions::error_multiple`]: an error three times the clean run's.
pub const DEFAULT_BREAKDOWN_ERROR_MULTIPLE: f64 = 3.0;

/// How curves are summarised.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DoseOptions {
    /// The metric (lower is better).
    pub metric: UnitMetric,
    /// A level breaks the runs when they lose more than this share of their frames.
    pub lost_share: f64,
    /// … or when the metric exceeds this multiple of the clean runs'.
    pub error_multiple: f64,
    /// The intervals' bootstrap.
    pub bootstrap: BootstrapOptions,
}

impl Default for DoseOptions {
    fn default() -> Self {
        Self {
            metric: UnitMetric::Ape,
            lost_share: DEFAULT_BREAKDOWN_LOST_SHARE,
            error_multiple: DEFAULT_BREAKDOWN_ERROR_MULTIPLE,
            bootstrap: BootstrapOptions::default(),
        }
    }
}

/// One severity of a curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DoseLevel {
    /// The severity (0: the clean runs).
    pub level: f64,
    /// The metric over units.
    pub value: CellSummary,
    /// Frames lost, percent, mean over units.
    pub lost_percent: f64,
    /// Whether the level breaks the runs (on the means over units).
    pub broken: bool,
}

/// A detector's response to one degradation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DoseCurve {
    /// The method without its degradation (`FAST`, `ORB/BRISK @640x480`).
    pub method: String,
    /// The degradation.
    pub kind: SeverityKind,
    /// Severity 0, then the grid's levels in increasing order.
    pub levels: Vec<DoseLevel>,
    /// The first broken level; `None` when the grid breaks nothing.
    pub breakdown: Option<f64>,
    /// The breakdown of each trial's runs on their own, in trial order.
    pub breakdown_by_trial: Vec<Option<f64>>,
    /// The area under the normalised accuracy curve over the largest severity (0 to 1).
    pub robustness: f64,
}

/// Why no curve can be drawn.
#[derive(Debug, thiserror::Error)]
pub enum DoseError {
    /// The records' table could not be built.
    #[error(transparent)]
    Units(#[from] UnitTableError),
    /// A summary could not be computed.
    #[error(transparent)]
    Statistics(#[from] ComparisonError),
    /// No VO record was made under a severity grid's degradation.
    #[error("no VO run was degraded by a severity grid (vo.dose_response)")]
    NoGrid,
    /// A degraded method has no clean runs to compare with.
    #[error("{method} has no clean runs (severity 0) beside its {kind} runs")]
    NoCleanRuns {
        /// The method.
        method: String,
        /// The grid's degradation.
        kind: &'static str,
    },
}

/// A method's runs under one severity grid.
struct GridRuns {
    method: String,
    kind: SeverityKind,
    /// Level (by its bits: one entry per distinct level) → (level, those runs' method label).
    levels: BTreeMap<u64, (f64, String)>,
}

/// The dose-response curves of `records`, one per method and grid kind, in record order.
pub fn dose_response(
    records: &[Record],
    options: &DoseOptions,
) -> Result<Vec<DoseCurve>, DoseError> {
    let mut grids: Vec<GridRuns> = Vec::new();
    let mut clean: BTreeMap<String, String> = BTreeMap::new();
    for r in records {
        let Record::Vo { job, .. } = r else {
            continue;
        };
        let base = method_label(&as_clean(job));
        match job.degradation.as_ref().and_then(SeverityKind::of) {
            None if job.degradation.is_none() => {
                clean.insert(base.clone(), base);
            }
            None => {}
            Some((kind, level)) => {
                let at = match grids
                    .iter()
                    .position(|g| g.method == base && g.kind == kind)
                {
                    Some(i) => i,
                    None => {
                        grids.push(GridRuns {
                            method: base.clone(),
                            kind,
                            levels: BTreeMap::new(),
                        });
                        grids.len() - 1
                    }
                };
                grids[at]
                    .levels
                    .insert(level.to_bits(), (level, method_label(job)));
            }
        }
    }
    if grids.is_empty() {
        return Err(DoseError::NoGrid);
    }
    let metric = unit_table(records, options.metric)?;
    let lost = unit_table(records, UnitMetric::Lost)?;
    grids
        .into_iter()
        .map(
            |GridRuns {
                 method,
                 kind,
                 levels,
             }| {
                let clean_label = clean.get(&method).ok_or_else(|| DoseError::NoCleanRuns {
                    method: method.clone(),
                    kind: kind.name(),
                })?;
                let mut labels = vec![(0.0, clean_label.clone())];
                let mut graded: Vec<(f64, String)> = levels.into_values().collect();
                graded.sort_by(|a, b| a.0.total_cmp(&b.0));
                labels.extend(graded);
                curve(&metric, &lost, method, kind, &labels, options)
            },
        )
        .collect()
}

/// The job as its clean run: the method label without the degradation.
fn as_clean(job: &crate::job::VoJob) -> crate::job::VoJob {
    crate::job::VoJob {
        degradation: None,
        ..job.clone()
    }
}

/// The trials of `label` in `table` (its units in the table's order).
fn trials_of<'t>(table: &'t UnitTable, label: &str) -> Option<&'t [Vec<f64>]> {
    table
        .methods
        .iter()
        .find(|m| m.method == label)
        .map(|m| m.trials.as_slice())
}

fn curve(
    metric: &UnitTable,
    lost: &UnitTable,
    method: String,
    kind: SeverityKind,
    labels: &[(f64, String)],
    options: &DoseOptions,
) -> Result<DoseCurve, DoseError> {
    let mut levels = Vec::with_capacity(labels.len());
    // Per level, per trial: the mean over units of the metric and of the lost share.
    let mut by_trial: Vec<Vec<(f64, f64)>> = Vec::with_capacity(labels.len());
    for (level, label) in labels {
        let (Some(values), Some(lost_values)) = (trials_of(metric, label), trials_of(lost, label))
        else {
            // unit_table keeps every method it saw: a label it lacks had no record.
            return Err(DoseError::NoCleanRuns {
                method: method.clone(),
                kind: kind.name(),
            });
        };
        let value = CellSummary::of(values, Some(&options.bootstrap))?;
        let lost_cell = CellSummary::of(lost_values, None)?;
        levels.push(DoseLevel {
            level: *level,
            value,
            lost_percent: lost_cell.mean,
            broken: false,
        });
        by_trial.push(trial_means(values, lost_values));
    }
    let clean_value = levels[0].value.mean;
    let breaks = |value: f64, lost_percent: f64| {
        lost_percent > 100.0 * options.lost_share || value > options.error_multiple * clean_value
    };
    for l in levels.iter_mut().skip(1) {
        l.broken = breaks(l.value.mean, l.lost_percent);
    }
    let breakdown = levels.iter().find(|l| l.broken).map(|l| l.level);
    let trials = by_trial.iter().map(Vec::len).min().unwrap_or(0);
    let breakdown_by_trial = (0..trials)
        .map(|t| {
            let clean = by_trial[0][t].0;
            (1..levels.len())
                .find(|&i| {
                    let (v, lost_percent) = by_trial[i][t];
                    lost_percent > 100.0 * options.lost_share || v > options.error_multiple * clean
                })
                .map(|i| levels[i].level)
        })
        .collect();
    let robustness = robustness(&levels);
    Ok(DoseCurve {
        method,
        kind,
        levels,
        breakdown,
        breakdown_by_trial,
        robustness,
    })
}

/// Per trial (those every unit has), the means over units of the metric and the lost share.
fn trial_means(values: &[Vec<f64>], lost: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let trials = values.iter().chain(lost).map(Vec::len).min().unwrap_or(0);
    let mean_of = |table: &[Vec<f64>], t: usize| {
        table.iter().map(|unit| unit[t]).sum::<f64>() / table.len().max(1) as f64
    };
    (0..trials)
        .map(|t| (mean_of(values, t), mean_of(lost, t)))
        .collect()
}

/// The area under min(1, clean / value) over severity (0 from the breakdown on), trapezoids
/// between the levels, over the largest severity.
fn robustness(levels: &[DoseLevel]) -> f64 {
    let clean = levels[0].value.mean;
    let normalised = |l: &DoseLevel| {
        if l.broken {
            0.0
        } else if l.value.mean <= clean || l.value.mean <= 0.0 {
            1.0
        } else {
            clean / l.value.mean
        }
    };
    let last = levels.last().map_or(0.0, |l| l.level);
    if last <= 0.0 {
        return 1.0;
    }
    let mut broken = false;
    let points: Vec<(f64, f64)> = levels
        .iter()
        .map(|l| {
            broken |= l.broken;
            (l.level, if broken { 0.0 } else { normalised(l) })
        })
        .collect();
    points
        .windows(2)
        .map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0))
        .sum::<f64>()
        / last
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::tests::vo_record;
    use vo_config::{Degradation, DetectorKind};

    fn record(
        window: usize,
        trial: u32,
        degradation: Option<Degradation>,
        ape_mm: f64,
        lost: usize,
    ) -> Record {
        let ape_m = ape_mm / 1e3;
        vo_record(
            DetectorKind::Fast,
            window,
            trial,
            0,
            ape_m,
            degradation,
            lost,
        )
    }

    fn blur(sigma: f64) -> Option<Degradation> {
        Some(SeverityKind::Blur.at(sigma))
    }

    #[test]
    fn a_curve_finds_its_breakdown_and_scores_the_area_before_it() {
        let mut records = Vec::new();
        for window in 0..4 {
            for trial in 0..2 {
                let w = window as f64;
                records.push(record(window, trial, None, 10.0 + w, 0));
                records.push(record(window, trial, blur(1.0), 12.5 + w, 0));
                // Trial 1 breaks at σ 2 (4 of 10 frames lost), trial 0 only at σ 4.
                records.push(record(
                    window,
                    trial,
                    blur(2.0),
                    20.0 + w,
                    4 * trial as usize,
                ));
                records.push(record(window, trial, blur(4.0), 50.0 + w, 5));
            }
        }
        let curves = dose_response(&records, &DoseOptions::default()).unwrap();
        assert_eq!(curves.len(), 1);
        let c = &curves[0];
        assert_eq!((c.method.as_str(), c.kind), ("FAST", SeverityKind::Blur));
        let levels: Vec<f64> = c.levels.iter().map(|l| l.level).collect();
        assert_eq!(levels, [0.0, 1.0, 2.0, 4.0]);
        assert!((c.levels[0].value.mean - 11.5).abs() < 1e-12);
        assert!(
            c.levels[0].value.ci.is_some(),
            "four units give an interval"
        );
        // σ 2: 20 % lost on the mean (0 and 40 %) is not more than the share; σ 4 is.
        assert!((c.levels[2].lost_percent - 20.0).abs() < 1e-12);
        assert_eq!(c.breakdown, Some(4.0));
        assert_eq!(c.breakdown_by_trial, [Some(4.0), Some(2.0)]);
        // min(1, 11.5/14) at 1 and 11.5/21.5 at 2, then 0 at 4: trapezoids over [0, 4].
        let a1 = 11.5 / 14.0;
        let a2 = 11.5 / 21.5;
        let area = 0.5 * (1.0 + a1) * 1.0 + 0.5 * (a1 + a2) * 1.0 + 0.5 * (a2 + 0.0) * 2.0;
        assert!(
            (c.robustness - area / 4.0).abs() < 1e-12,
            "{}",
            c.robustness
        );
    }

    #[test]
    fn records_without_a_grid_or_clean_runs_are_refused() {
        let clean_only = vec![record(0, 0, None, 10.0, 0), record(1, 0, None, 11.0, 0)];
        assert!(matches!(
            dose_response(&clean_only, &DoseOptions::default()),
            Err(DoseError::NoGrid)
        ));
        let graded_only = vec![record(0, 0, blur(1.0), 10.0, 0)];
        let e = dose_response(&graded_only, &DoseOptions::default()).unwrap_err();
        assert!(e.to_string().contains("no clean runs"), "{e}");
    }
}
