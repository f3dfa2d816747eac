//! Statistics for comparing methods (keypoint detectors) benchmarked on the same units.
//!
//! A benchmark runs every method on the same **units**: independent stretches of data
//! (non-overlapping windows of a sequence, whole sequences, synthetic renderings), a paired
//! design. A unit may hold several **trials** (RANSAC seeds); they are not independent
//! replicates, so they are averaged within the unit first ([`unit_means`]) and every statistic
//! is over units. [`VarianceComponents`] says how much of the spread is the seed's and how much
//! the data's.
//!
//! - [`CellSummary`]: a method's mean, median and sd over units, with a bootstrap interval of
//!   the mean ([`bootstrap_mean_ci`]: BCa, scipy.stats.bootstrap's default, or percentile,
//!   on a ChaCha8 stream fixed by its seed).
//! - [`wilcoxon`]: the two-sided signed-rank test of paired differences, as
//!   `scipy.stats.wilcoxon(d)` with its defaults; [`holm`]: Holm's step-down correction.
//! - [`compare_methods`]: every pair of methods, with a [`Verdict`] that says which is lower,
//!   that the units did not resolve it (and about how many would: [`units_needed`]), or that no
//!   outcome of so few units could; and each method's [`compact_letters`].
//!
//! Every statistic is cross-checked against scipy in `tests/it/scipy_crosscheck.rs`.

mod bootstrap;
mod error;
mod format;
mod holm;
mod letters;
mod normal;
mod pairwise;
mod power;
mod resample;
mod sample;
mod summary;
mod variance;
mod wilcoxon;

pub use bootstrap::{
    bootstrap_mean_ci, BootstrapOptions, CiMethod, ConfidenceInterval, DEFAULT_LEVEL,
    DEFAULT_RESAMPLES, DEFAULT_SEED,
};
pub use error::ComparisonError;
pub use holm::holm;
pub use letters::{compact_letters, LETTERS};
pub use pairwise::{
    compare_methods, Comparison, ComparisonOptions, MethodUnits, PairComparison, RankedMethod,
    Verdict, DEFAULT_ALPHA,
};
pub use power::{units_needed, DEFAULT_POWER, WILCOXON_ARE};
pub use summary::CellSummary;
pub use variance::{unit_means, VarianceComponents};
pub use wilcoxon::{
    exact_min_p, wilcoxon, WilcoxonMethod, WilcoxonResult, EXACT_MAX_N, TIED_EXACT_MAX_N,
};
