//! The Wilcoxon signed-rank test of paired differences, two-sided, as
//! `scipy.stats.wilcoxon(d)` computes it with its defaults (scipy 1.17: `zero_method='wilcox'`,
//! `correction=False`, `method='auto'`).

use std::fmt;

use serde::Serialize;

use super::error::{check_finite, ComparisonError};
use super::format::significant;
use super::normal;

/// Up to this many differences without ties or zeros the p-value is exact; scipy's
/// `method='auto'` switches to the normal approximation above it.
pub const EXACT_MAX_N: usize = 50;
/// Up to this many differences (zeros counted) with ties or zeros, scipy's `method='auto'`
/// enumerates all sign assignments (a permutation test that its default 9999 resamples
/// cover exactly, 2¹³ = 8192); above it, the normal approximation.
pub const TIED_EXACT_MAX_N: usize = 13;

/// How the p-value was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WilcoxonMethod {
    /// The exact null distribution of the rank sum (no ties, no zeros).
    Exact,
    /// Exact over the 2ⁿ sign assignments of the observed mid-ranks: the null distribution
    /// given the ties (scipy's permutation test when it enumerates every assignment).
    ExactGivenTies,
    /// The normal approximation with the tie correction of the variance, no continuity
    /// correction.
    Normal,
}

impl fmt::Display for WilcoxonMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            WilcoxonMethod::Exact => "exact",
            WilcoxonMethod::ExactGivenTies => "exact given the ties",
            WilcoxonMethod::Normal => "normal approximation",
        })
    }
}

/// The result of [`wilcoxon`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WilcoxonResult {
    /// Differences that are not zero (the zeros are dropped, `zero_method='wilcox'`).
    pub n_used: usize,
    /// scipy's statistic: min(W+, W−), the smaller of the rank sums.
    pub statistic: f64,
    /// Sum of the ranks of the positive differences, W+.
    pub positive_rank_sum: f64,
    /// Sum of the ranks of the negative differences, W−.
    pub negative_rank_sum: f64,
    /// Two-sided p-value; 1 when no difference is non-zero.
    pub p_value: f64,
    /// How the p-value was computed.
    pub method: WilcoxonMethod,
    /// The p-value of the most extreme outcome (every difference of one sign) by the same
    /// method and ties: 2/2ⁿ for the exact ones. No data of `n_used` units can go below it.
    pub min_attainable_p: f64,
}

impl fmt::Display for WilcoxonResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "W = {}, p = {} ({}, {} non-zero differences)",
            self.statistic,
            significant(self.p_value, 3),
            self.method,
            self.n_used
        )
    }
}

/// The smallest two-sided p-value of the exact signed-rank test on `n` differences: 2/2ⁿ (all
/// of one sign), at most 1.
pub fn exact_min_p(n: usize) -> f64 {
    (2.0 * 0.5f64.powi(n.min(i32::MAX as usize) as i32)).min(1.0)
}

/// The two-sided Wilcoxon signed-rank test of `differences` (A − B per unit), scipy's
/// defaults: zeros dropped; the exact distribution for at most [`EXACT_MAX_N`] differences
/// without ties or zeros; with ties or zeros the exact distribution given the ties for at
/// most [`TIED_EXACT_MAX_N`] differences (zeros counted, as scipy counts them); otherwise the
/// normal approximation with the tie-corrected variance and no continuity correction. No
/// non-zero difference (or none at all) gives p = 1.
pub fn wilcoxon(differences: &[f64]) -> Result<WilcoxonResult, ComparisonError> {
    check_finite(differences, || "the differences".to_string())?;
    let nonzero: Vec<f64> = differences.iter().copied().filter(|&d| d != 0.0).collect();
    let n = nonzero.len();
    let has_zeros = n < differences.len();
    let ranks = doubled_midranks(&nonzero);
    let (mut plus, mut minus) = (0u64, 0u64);
    for (d, r) in nonzero.iter().zip(&ranks.doubled) {
        if *d > 0.0 {
            plus += r;
        } else {
            minus += r;
        }
    }
    let method = if !ranks.has_ties && !has_zeros && differences.len() <= EXACT_MAX_N {
        WilcoxonMethod::Exact
    } else if (ranks.has_ties || has_zeros) && differences.len() <= TIED_EXACT_MAX_N {
        WilcoxonMethod::ExactGivenTies
    } else {
        WilcoxonMethod::Normal
    };
    let (p_value, min_attainable_p) = if n == 0 {
        (1.0, 1.0)
    } else {
        match method {
            WilcoxonMethod::Exact | WilcoxonMethod::ExactGivenTies => {
                (exact_p(&ranks.doubled, plus), exact_min_p(n))
            }
            WilcoxonMethod::Normal => {
                let most_extreme = ranks.doubled.iter().sum();
                (
                    normal_p(n, ranks.tie_term, plus),
                    normal_p(n, ranks.tie_term, most_extreme),
                )
            }
        }
    };
    let (w_plus, w_minus) = (plus as f64 / 2.0, minus as f64 / 2.0);
    Ok(WilcoxonResult {
        n_used: n,
        statistic: w_plus.min(w_minus),
        positive_rank_sum: w_plus,
        negative_rank_sum: w_minus,
        p_value,
        method,
        min_attainable_p,
    })
}

/// Mid-ranks of |d|, doubled so that they are integers (a tie over positions i..=j, 1-based,
/// has mid-rank (i + j)/2).
struct Ranks {
    /// 2 × mid-rank of each value, in input order.
    doubled: Vec<u64>,
    /// Some values share a rank.
    has_ties: bool,
    /// Σ (t³ − t) over the tie groups, t the group's size.
    tie_term: f64,
}

fn doubled_midranks(values: &[f64]) -> Ranks {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| values[i].abs().total_cmp(&values[j].abs()));
    let mut doubled = vec![0u64; values.len()];
    let (mut has_ties, mut tie_term) = (false, 0.0);
    let mut start = 0;
    while start < order.len() {
        let magnitude = values[order[start]].abs();
        let end = start
            + order[start..]
                .iter()
                .take_while(|&&i| values[i].abs() == magnitude)
                .count();
        let rank2 = (start + 1 + end) as u64;
        for &i in &order[start..end] {
            doubled[i] = rank2;
        }
        let t = (end - start) as f64;
        if end - start > 1 {
            has_ties = true;
            tie_term += t * t * t - t;
        }
        start = end;
    }
    Ranks {
        doubled,
        has_ties,
        tie_term,
    }
}

/// Two-sided exact p-value: 2 · min(P(W+ ≤ w), P(W+ ≥ w)) under the 2ⁿ equally likely sign
/// assignments, at most 1. The counts of each (doubled) rank sum come from the subset-sum
/// recursion over the ranks, exact in u64 up to n = 63 (used up to [`EXACT_MAX_N`]).
fn exact_p(doubled: &[u64], observed: u64) -> f64 {
    let total: u64 = doubled.iter().sum();
    let mut counts = vec![0u64; total as usize + 1];
    counts[0] = 1;
    let mut reached = 0usize;
    for &r in doubled {
        let r = r as usize;
        for s in (0..=reached).rev() {
            counts[s + r] += counts[s];
        }
        reached += r;
    }
    let observed = observed as usize;
    let at_most: u64 = counts[..=observed].iter().sum();
    let at_least: u64 = counts[observed..].iter().sum();
    let assignments = 2f64.powi(doubled.len() as i32);
    (2.0 * at_most.min(at_least) as f64 / assignments).min(1.0)
}

/// Two-sided normal-approximation p-value of the doubled rank sum `plus2`:
/// z = (W+ − n(n+1)/4) / σ, σ² = (n(n+1)(2n+1) − Σ(t³ − t)/2) / 24.
fn normal_p(n: usize, tie_term: f64, plus2: u64) -> f64 {
    let n = n as f64;
    let mean = n * (n + 1.0) / 4.0;
    let sd = ((n * (n + 1.0) * (2.0 * n + 1.0) - tie_term / 2.0) / 24.0).sqrt();
    let z = (plus2 as f64 / 2.0 - mean) / sd;
    (2.0 * normal::sf(z.abs())).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_small_samples_by_hand() {
        // n = 5, all positive: W− = 0, p = 2/32.
        let r = wilcoxon(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!(
            (r.n_used, r.statistic, r.method),
            (5, 0.0, WilcoxonMethod::Exact)
        );
        assert_eq!((r.p_value, r.min_attainable_p), (0.0625, 0.0625));
        assert_eq!((r.positive_rank_sum, r.negative_rank_sum), (15.0, 0.0));
        // n = 4, ranks 1..4, W− = 1 (the −1): P(W+ ≥ 9) = #{sums 9, 10}/16 = 2/16.
        let r = wilcoxon(&[-1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(r.statistic, 1.0);
        assert_eq!(r.p_value, 0.25);
        // Symmetric: the sign of every difference flipped gives the same p.
        assert_eq!(wilcoxon(&[1.0, -2.0, -3.0, -4.0]).unwrap().p_value, 0.25);
        // One difference: p = 1 either way (2 · 1/2).
        let r = wilcoxon(&[3.0]).unwrap();
        assert_eq!((r.p_value, r.min_attainable_p), (1.0, 1.0));
        // The median outcome of n = 3 (W+ = 3 of 6): p capped at 1.
        assert_eq!(wilcoxon(&[-3.0, 1.0, 2.0]).unwrap().p_value, 1.0);
    }

    #[test]
    fn zeros_are_dropped_and_switch_to_the_tied_distribution() {
        // scipy.stats.wilcoxon([0, 0, 0]): statistic 0, p 1.
        let r = wilcoxon(&[0.0, 0.0, 0.0]).unwrap();
        assert_eq!((r.n_used, r.statistic, r.p_value), (0, 0.0, 1.0));
        assert_eq!(wilcoxon(&[]).unwrap().p_value, 1.0);
        // scipy.stats.wilcoxon([1, 1, 2, -3, 0, 4, 5, -1, 2]): 8.0, 0.171875.
        let r = wilcoxon(&[1.0, 1.0, 2.0, -3.0, 0.0, 4.0, 5.0, -1.0, 2.0]).unwrap();
        assert_eq!(r.method, WilcoxonMethod::ExactGivenTies);
        assert_eq!((r.n_used, r.statistic, r.p_value), (8, 8.0, 0.171875));
        assert_eq!(r.min_attainable_p, 2.0 / 256.0);
        // A zero among 5: 4 used, exact given the zero.
        let r = wilcoxon(&[0.0, 1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(
            (r.n_used, r.method, r.p_value),
            (4, WilcoxonMethod::ExactGivenTies, 0.125)
        );
    }

    #[test]
    fn normal_approximation_past_the_exact_limits() {
        // scipy.stats.wilcoxon([0] * 20 + [1]): 0.0, 0.31731050786291415 (z = −1).
        let mut d = vec![0.0; 20];
        d.push(1.0);
        let r = wilcoxon(&d).unwrap();
        assert_eq!((r.method, r.n_used), (WilcoxonMethod::Normal, 1));
        assert!((r.p_value - 0.317_310_507_862_914_15).abs() < 1e-15);
        // 51 differences without ties: normal; all positive reaches the smallest p.
        let d: Vec<f64> = (1..=51).map(f64::from).collect();
        let r = wilcoxon(&d).unwrap();
        assert_eq!(r.method, WilcoxonMethod::Normal);
        assert_eq!(r.p_value, r.min_attainable_p);
        assert!(r.p_value < 1e-9);
        // 50 without ties: still exact.
        assert_eq!(wilcoxon(&d[..50]).unwrap().method, WilcoxonMethod::Exact);
    }

    #[test]
    fn ties_use_mid_ranks_and_the_tie_correction() {
        let r = doubled_midranks(&[2.0, -1.0, 2.0, 3.0, -2.0]);
        // |d| sorted 1, 2, 2, 2, 3: ranks 1, 3, 3, 3, 5.
        assert_eq!(r.doubled, vec![6, 2, 6, 10, 6]);
        assert!(r.has_ties);
        assert_eq!(r.tie_term, 24.0);
        assert!(!doubled_midranks(&[1.0, -2.0]).has_ties);
    }

    #[test]
    fn exact_min_p_halves_per_unit() {
        assert_eq!(exact_min_p(0), 1.0);
        assert_eq!(exact_min_p(1), 1.0);
        assert_eq!(exact_min_p(3), 0.25);
        assert_eq!(exact_min_p(5), 0.0625);
        assert_eq!(exact_min_p(6), 0.031_25);
        assert_eq!(exact_min_p(5000), 0.0);
    }

    #[test]
    fn exact_counts_fill_the_whole_distribution() {
        // n = 50: the two tails plus the middle sum to 2⁵⁰ without overflow.
        let d: Vec<f64> = (1..=50)
            .map(|i| {
                if i % 3 == 0 {
                    -f64::from(i)
                } else {
                    f64::from(i)
                }
            })
            .collect();
        let r = wilcoxon(&d).unwrap();
        assert!(r.p_value > 0.0 && r.p_value < 1.0, "{r}");
        assert!(matches!(
            wilcoxon(&[1.0, f64::NAN]),
            Err(ComparisonError::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn reads_as_words() {
        let r = wilcoxon(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!(
            r.to_string(),
            "W = 0, p = 0.0625 (exact, 5 non-zero differences)"
        );
    }
}
