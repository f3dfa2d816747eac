//! Timing figures normalised by a reference workload, stored as a baseline, and the verdict that
//! compares a new run with it.
//!
//! A figure is a stage's median time divided by the median time of a fixed reference workload
//! measured in the same process, so a machine twice as fast halves both and the figure stays.
//!
//! Normalising does not make kernels comparable: an AVX-512 stage is not an AVX2 stage on a
//! faster machine. So every figure names the vector kernels it ran ([`Figure::kernels`]), a
//! baseline file holds one measurement per kernel level ([`TimingBaselines`]), and a figure
//! is judged only against a baseline figure that ran the same kernels; one without such a
//! baseline gets its own verdict ([`RowVerdict::NoKernelBaseline`]), which does not fail.

#![warn(missing_docs)]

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
    /// Median of the finite samples (milliseconds).
    pub median_ms: f64,
    /// Interquartile range over the median (0 for a single sample).
    pub spread: f64,
    /// Number of finite samples.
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
    /// The vector kernels the stage ran, e.g. `match=avx2+subpixel=sse2` (`opencv` for a stage
    /// that runs only OpenCV): figures compare only when these are equal.
    pub kernels: String,
}

/// The CPU a measurement ran on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CpuInfo {
    /// The CPU's model name (`/proc/cpuinfo`'s `model name`).
    pub model: String,
    /// Its vector-related feature flags (for example `avx2`, `avx512vpopcntdq`).
    pub features: Vec<String>,
}

/// A whole measurement: the machine, the kernel level, the reference workload and every
/// figure, keyed `detector/stage` (for example `fast/detect`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingReport {
    /// The machine's description: CPU, core count and operating system.
    pub machine: String,
    /// The CPU the measurement ran on.
    pub cpu: CpuInfo,
    /// The kernel level the run used (`avx512`, `avx2`, `scalar`): the set's name.
    pub kernel_level: String,
    /// Where the set came from, when it was not written by `--update` as it is (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Median time of the reference workload over the measurement.
    pub reference: Samples,
    /// Frames of the sequence each stage was timed on.
    pub frames: usize,
    /// Each stage's figure, keyed `detector/stage`.
    pub figures: BTreeMap<String, Figure>,
}

/// Format number of [`TimingBaselines`] files.
pub const BASELINE_FORMAT: u32 = 2;

/// A baseline file: one measurement per kernel level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingBaselines {
    /// The file's format number ([`BASELINE_FORMAT`] for this program).
    pub format: u32,
    /// One measurement per kernel level, in level-name order.
    pub sets: Vec<TimingReport>,
}

/// A baseline file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    /// A file of the first format, which recorded no kernels.
    #[error("a timing baseline of the first format (no kernels recorded): its figures cannot be matched to kernels; write a new one with `vobench check-timings --update`")]
    WithoutKernels,
    /// A file of another format number.
    #[error("timing baseline format {found}, this program reads format {BASELINE_FORMAT}")]
    Format {
        /// The file's format number.
        found: u32,
    },
    /// Not JSON of a baseline file.
    #[error("not a timing baseline: {0}")]
    Json(#[from] serde_json::Error),
}

impl TimingBaselines {
    /// Parses a baseline file's text.
    pub fn parse(text: &str) -> Result<Self, BaselineError> {
        match serde_json::from_str::<Self>(text) {
            Ok(b) if b.format == BASELINE_FORMAT => Ok(b),
            Ok(b) => Err(BaselineError::Format { found: b.format }),
            Err(e) => {
                // The first format was one report with figures but no kernels.
                let value: serde_json::Value = serde_json::from_str(text)?;
                if value.get("figures").is_some() && value.get("sets").is_none() {
                    Err(BaselineError::WithoutKernels)
                } else {
                    Err(BaselineError::Json(e))
                }
            }
        }
    }

    /// The set measured at `level`, if any.
    pub fn set(&self, level: &str) -> Option<&TimingReport> {
        self.sets.iter().find(|s| s.kernel_level == level)
    }

    /// Adds `report` as its level's set, replacing the one measured at that level before;
    /// the sets stay in level-name order.
    pub fn update(&mut self, report: TimingReport) {
        self.sets.retain(|s| s.kernel_level != report.kernel_level);
        self.sets.push(report);
        self.sets
            .sort_by(|a, b| a.kernel_level.cmp(&b.kernel_level));
    }

    /// The baseline figure `key` with `kernels`: from the set of `level` when it has one,
    /// otherwise from the first set that does. With the set's level.
    fn figure(&self, key: &str, kernels: &str, level: &str) -> Option<(&Figure, &str)> {
        let same = |s: &&TimingReport| s.figures.get(key).is_some_and(|f| f.kernels == kernels);
        self.set(level)
            .filter(same)
            .or_else(|| self.sets.iter().find(same))
            .map(|s| (&s.figures[key], s.kernel_level.as_str()))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
/// One figure's verdict against its baseline.
pub enum RowVerdict {
    /// Within tolerance of the baseline.
    Ok,
    /// Faster than the baseline by more than the tolerance (ratio below 1 / (1 + tolerance)).
    Faster,
    /// Slower than the tolerance allows (ratio above 1 + tolerance), with a spread within the bound.
    Regression,
    /// Out of tolerance, but the new measurement's spread is over the bound.
    Noisy,
    /// Not in the baseline (nothing to compare).
    New,
    /// In the baseline, but only measured with other kernels (not comparable).
    NoKernelBaseline,
    /// In the baseline but not measured now.
    Missing,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
/// One figure's line of the comparison.
pub struct Row {
    /// The figure's key, `detector/stage`.
    pub key: String,
    /// The kernels of the figure measured now (of the baseline's for a missing one).
    pub kernels: String,
    /// The level of the baseline set compared with.
    pub baseline_set: Option<String>,
    /// The baseline's normalised figure.
    pub baseline: Option<f64>,
    /// The normalised figure measured now.
    pub now: Option<f64>,
    /// `now / baseline`.
    pub ratio: Option<f64>,
    /// The spread of the figure measured now.
    pub spread: Option<f64>,
    /// The figure's verdict.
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
    /// No figure regressed and none out of tolerance was too noisy to judge.
    Pass,
}

/// Compares `now` with the baselines: a figure is compared with the baseline figure of the same
/// key and kernels (from the set of `now`'s level when it has one); it regresses when
/// `now / baseline > 1 + tolerance` and its spread is at most `max_spread`. Figures within
/// tolerance pass however noisy (the noise did not hide anything), and improvements, new
/// figures and figures without a baseline for their kernels are reported but never fail.
pub fn judge(
    baselines: &TimingBaselines,
    now: &TimingReport,
    tolerance: f64,
    max_spread: f64,
) -> (Vec<Row>, Outcome) {
    let mut rows = Vec::new();
    for (key, fig) in &now.figures {
        let row = |baseline_set: Option<&str>, baseline, ratio, verdict| Row {
            key: key.clone(),
            kernels: fig.kernels.clone(),
            baseline_set: baseline_set.map(str::to_string),
            baseline,
            now: Some(fig.normalized),
            ratio,
            spread: Some(fig.samples.spread),
            verdict,
        };
        match baselines.figure(key, &fig.kernels, &now.kernel_level) {
            None if baselines.sets.iter().any(|s| s.figures.contains_key(key)) => {
                rows.push(row(None, None, None, RowVerdict::NoKernelBaseline))
            }
            None => rows.push(row(None, None, None, RowVerdict::New)),
            Some((base, set)) => {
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
                rows.push(row(Some(set), Some(base.normalized), Some(ratio), verdict));
            }
        }
    }
    // Figures the baseline has that were not measured: from the run's own level's set, or from
    // every set when there is none for it.
    let sets: Vec<&TimingReport> = match baselines.set(&now.kernel_level) {
        Some(s) => vec![s],
        None => baselines.sets.iter().collect(),
    };
    let mut missing = BTreeMap::new();
    for set in sets {
        for (key, fig) in &set.figures {
            if !now.figures.contains_key(key) {
                missing
                    .entry(key.clone())
                    .or_insert((fig, set.kernel_level.clone()));
            }
        }
    }
    for (key, (fig, set)) in missing {
        rows.push(Row {
            key,
            kernels: fig.kernels.clone(),
            baseline_set: Some(set),
            baseline: Some(fig.normalized),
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

    /// A report at `level` whose figures all ran the kernels `kernels`.
    fn report_at(level: &str, kernels: &str, figs: &[(&str, f64, f64)]) -> TimingReport {
        TimingReport {
            machine: "test".into(),
            cpu: CpuInfo {
                model: "test CPU".into(),
                features: vec!["avx2".into()],
            },
            kernel_level: level.into(),
            note: None,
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
                            kernels: kernels.into(),
                        },
                    )
                })
                .collect(),
        }
    }

    fn report(figs: &[(&str, f64, f64)]) -> TimingReport {
        report_at("avx2", "match=avx2", figs)
    }

    fn baselines(sets: Vec<TimingReport>) -> TimingBaselines {
        let mut b = TimingBaselines {
            format: BASELINE_FORMAT,
            sets: Vec::new(),
        };
        for s in sets {
            b.update(s);
        }
        b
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
        let (rows, outcome) = judge(
            &baselines(vec![base.clone()]),
            &now,
            DEFAULT_TOLERANCE,
            DEFAULT_MAX_SPREAD,
        );
        assert_eq!(outcome, Outcome::Regression);
        assert_eq!(rows[0].verdict, RowVerdict::Regression);
        assert_eq!(rows[1].verdict, RowVerdict::Ok);
    }

    #[test]
    fn improvements_and_small_changes_pass() {
        let base = report(&[("orb/detect", 1.0, 0.05), ("orb/stereo_match", 1.0, 0.05)]);
        let now = report(&[("orb/detect", 0.5, 0.05), ("orb/stereo_match", 1.25, 0.05)]);
        let (rows, outcome) = judge(
            &baselines(vec![base.clone()]),
            &now,
            DEFAULT_TOLERANCE,
            DEFAULT_MAX_SPREAD,
        );
        assert_eq!(outcome, Outcome::Pass);
        assert_eq!(rows[0].verdict, RowVerdict::Faster);
        assert_eq!(rows[1].verdict, RowVerdict::Ok);
    }

    #[test]
    fn noisy_out_of_tolerance_figure_is_not_judged() {
        let base = report(&[("gftt/detect", 1.0, 0.05), ("gftt/vo_frame", 1.0, 0.05)]);
        // Slower, but the repeats disagree by 60 %: too noisy to call.
        let now = report(&[("gftt/detect", 1.6, 0.6), ("gftt/vo_frame", 1.0, 0.9)]);
        let (rows, outcome) = judge(
            &baselines(vec![base.clone()]),
            &now,
            DEFAULT_TOLERANCE,
            DEFAULT_MAX_SPREAD,
        );
        assert_eq!(outcome, Outcome::TooNoisy);
        assert_eq!(rows[0].verdict, RowVerdict::Noisy);
        // Within tolerance passes even when noisy.
        assert_eq!(rows[1].verdict, RowVerdict::Ok);
        // A clear regression elsewhere outranks the noise.
        let now = report(&[("gftt/detect", 1.6, 0.6), ("gftt/vo_frame", 2.0, 0.05)]);
        assert_eq!(
            judge(
                &baselines(vec![base.clone()]),
                &now,
                DEFAULT_TOLERANCE,
                DEFAULT_MAX_SPREAD
            )
            .1,
            Outcome::Regression
        );
    }

    #[test]
    fn new_and_missing_figures_are_listed_but_do_not_fail() {
        let base = report(&[("kaze/detect", 1.0, 0.05)]);
        let now = report(&[("akaze/detect", 1.0, 0.05)]);
        let (rows, outcome) = judge(
            &baselines(vec![base.clone()]),
            &now,
            DEFAULT_TOLERANCE,
            DEFAULT_MAX_SPREAD,
        );
        assert_eq!(outcome, Outcome::Pass);
        let verdicts: Vec<RowVerdict> = rows.iter().map(|r| r.verdict).collect();
        assert_eq!(verdicts, vec![RowVerdict::New, RowVerdict::Missing]);
    }

    #[test]
    fn figures_compare_only_with_the_same_kernels() {
        // The AVX-512 baseline's stereo figure is half what the AVX2 kernel takes: on an AVX2
        // run it has no baseline (not a regression), while its OpenCV-only figure compares.
        let avx512 = report_at(
            "avx512",
            "match=avx512",
            &[("fast/stereo_match", 0.3, 0.05)],
        );
        let mut opencv = report_at("avx512", "opencv", &[("fast/detect", 1.0, 0.05)]);
        let mut base = avx512.clone();
        base.figures.append(&mut opencv.figures);
        let now = {
            let mut r = report_at("avx2", "match=avx2", &[("fast/stereo_match", 0.6, 0.05)]);
            r.figures
                .extend(report_at("avx2", "opencv", &[("fast/detect", 2.0, 0.05)]).figures);
            r
        };
        let (rows, outcome) = judge(&baselines(vec![base.clone()]), &now, 0.3, 0.25);
        let verdict = |rows: &[Row], key: &str| rows.iter().find(|r| r.key == key).unwrap().verdict;
        assert_eq!(
            verdict(&rows, "fast/stereo_match"),
            RowVerdict::NoKernelBaseline
        );
        // The OpenCV stage is twice as slow: that is a regression whatever our kernels are.
        assert_eq!(verdict(&rows, "fast/detect"), RowVerdict::Regression);
        assert_eq!(outcome, Outcome::Regression);
        // With an AVX2 set beside it, the stereo figure compares with that one, and its
        // OpenCV figure with the AVX2 set's, not the first set's.
        let avx2 = {
            let mut r = report_at("avx2", "match=avx2", &[("fast/stereo_match", 0.55, 0.05)]);
            r.figures
                .extend(report_at("avx2", "opencv", &[("fast/detect", 1.9, 0.05)]).figures);
            r
        };
        let (rows, outcome) = judge(&baselines(vec![base, avx2]), &now, 0.3, 0.25);
        assert_eq!(outcome, Outcome::Pass);
        for r in &rows {
            assert_eq!(r.verdict, RowVerdict::Ok, "{}", r.key);
            assert_eq!(r.baseline_set.as_deref(), Some("avx2"), "{}", r.key);
        }
    }

    #[test]
    fn update_replaces_only_its_level() {
        let mut b = baselines(vec![
            report_at(
                "avx512",
                "match=avx512",
                &[("fast/stereo_match", 0.3, 0.05)],
            ),
            report_at(
                "scalar",
                "match=scalar",
                &[("fast/stereo_match", 0.9, 0.05)],
            ),
        ]);
        b.update(report_at(
            "avx2",
            "match=avx2",
            &[("fast/stereo_match", 0.5, 0.05)],
        ));
        b.update(report_at(
            "scalar",
            "match=scalar",
            &[("fast/stereo_match", 0.8, 0.05)],
        ));
        let levels: Vec<&str> = b.sets.iter().map(|s| s.kernel_level.as_str()).collect();
        assert_eq!(levels, ["avx2", "avx512", "scalar"]);
        assert_eq!(
            b.set("scalar").unwrap().figures["fast/stereo_match"].normalized,
            0.8
        );
        // It reads back as written.
        let text = serde_json::to_string(&b).unwrap();
        assert_eq!(TimingBaselines::parse(&text).unwrap(), b);
    }

    #[test]
    fn a_baseline_without_kernels_is_refused_by_name() {
        let v1 = r#"{"machine": "m", "reference": {"median_ms": 1.0, "spread": 0.0, "repeats": 3},
            "frames": 5, "figures": {}}"#;
        assert!(matches!(
            TimingBaselines::parse(v1),
            Err(BaselineError::WithoutKernels)
        ));
        assert!(matches!(
            TimingBaselines::parse(r#"{"format": 9, "sets": []}"#),
            Err(BaselineError::Format { found: 9 })
        ));
        assert!(matches!(
            TimingBaselines::parse("[1, 2"),
            Err(BaselineError::Json(_))
        ));
    }
}
