//! Every pair of methods on the same units: which differences are real.

use std::collections::HashSet;
use std::fmt;

use serde::Serialize;

use super::bootstrap::{bootstrap_mean_ci, BootstrapOptions, ConfidenceInterval};
use super::error::{check_finite, check_open_unit, ComparisonError};
use super::format::significant;
use super::holm::holm;
use super::letters::compact_letters;
use super::power::{units_needed, DEFAULT_POWER};
use super::sample::{mean, median};
use super::wilcoxon::{wilcoxon, WilcoxonResult};

/// The default significance level of a comparison.
pub const DEFAULT_ALPHA: f64 = 0.05;

/// One method's value on each unit (its trials averaged first: [`super::unit_means`]), lower
/// better (an APE, a frame time). Every method of a comparison has the same units, in the same
/// order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodUnits<'a> {
    /// The method's name, as the verdicts print it.
    pub name: &'a str,
    /// One value per unit.
    pub unit_values: &'a [f64],
}

/// How a comparison tests and estimates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ComparisonOptions {
    /// Significance level over all pairs (Holm), in (0, 1).
    pub alpha: f64,
    /// The bootstrap interval of each pair's mean difference. Every pair uses the same seed:
    /// with the same units, the same resamples, and a pair's interval does not depend on which
    /// other methods are compared.
    pub bootstrap: BootstrapOptions,
    /// The power at which an unresolved pair's units needed are estimated, in (0, 1).
    pub power: f64,
}

impl Default for ComparisonOptions {
    fn default() -> Self {
        Self {
            alpha: DEFAULT_ALPHA,
            bootstrap: BootstrapOptions::default(),
            power: DEFAULT_POWER,
        }
    }
}

/// What the units say of a pair (A, B).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "verdict", rename_all = "snake_case")]
pub enum Verdict {
    /// A is lower than B: resolved at α after Holm's correction.
    ALower,
    /// B is lower than A.
    BLower,
    /// Not resolved at α after Holm, though these units could have resolved it (or no unit
    /// differs at all).
    NotResolved {
        /// About how many units would resolve it at the observed effect
        /// ([`super::units_needed`]); `None` when the mean difference is zero.
        units_needed: Option<usize>,
    },
    /// No outcome of these units could resolve it: even every difference of one sign gives a
    /// p-value that fails Holm's first step (min_attainable_p × pairs compared > α).
    CannotResolve {
        /// The units with a non-zero difference (those the test uses).
        units: usize,
        /// The p-value of the most extreme outcome ([`WilcoxonResult::min_attainable_p`]).
        min_attainable_p: f64,
    },
}

/// The comparison of one pair of methods.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairComparison {
    /// The first method.
    pub a: String,
    /// The second method.
    pub b: String,
    /// Units.
    pub units: usize,
    /// Mean over units of A − B.
    pub mean_difference: f64,
    /// Median over units of A − B.
    pub median_difference: f64,
    /// Bootstrap interval of the mean difference; `None` with one unit.
    pub ci: Option<ConfidenceInterval>,
    /// The signed-rank test of the differences.
    pub wilcoxon: WilcoxonResult,
    /// The Wilcoxon p-value adjusted by Holm over all pairs compared.
    pub p_holm: f64,
    /// The significance level.
    pub alpha: f64,
    /// The number of pairs compared (Holm's m).
    pub pairs_compared: usize,
    /// What the units say.
    pub verdict: Verdict,
}

impl fmt::Display for PairComparison {
    /// "FAST lower than ORB"; "FAST vs ORB: not resolved at α = 0.05 (about 23 units needed at
    /// the observed effect)"; "FAST vs ORB: cannot be resolved with 3 units (smallest
    /// attainable p = 0.25)".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (a, b) = (&self.a, &self.b);
        let alpha = significant(self.alpha, 3);
        match &self.verdict {
            Verdict::ALower => write!(f, "{a} lower than {b}"),
            Verdict::BLower => write!(f, "{b} lower than {a}"),
            Verdict::NotResolved {
                units_needed: Some(n),
            } => write!(
                f,
                "{a} vs {b}: not resolved at α = {alpha} (about {n} units needed at the observed effect)"
            ),
            Verdict::NotResolved { units_needed: None } => write!(
                f,
                "{a} vs {b}: not resolved at α = {alpha} (no mean difference observed)"
            ),
            Verdict::CannotResolve {
                units,
                min_attainable_p,
            } => {
                write!(f, "{a} vs {b}: cannot be resolved with {units} units")?;
                if *units != self.units {
                    write!(f, " that differ (of {})", self.units)?;
                }
                let p = significant(*min_attainable_p, 3);
                write!(f, " (smallest attainable p = {p}")?;
                if self.pairs_compared > 1 {
                    let m = self.pairs_compared;
                    let holm_first = significant((min_attainable_p * m as f64).min(1.0), 3);
                    write!(f, ", {holm_first} over {m} pairs")?;
                }
                write!(f, ")")
            }
        }
    }
}

/// A method's place in a comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RankedMethod {
    /// The method's name.
    pub name: String,
    /// Mean over units.
    pub mean: f64,
    /// Its letters: two methods sharing a letter are not resolved apart ([`compact_letters`]).
    pub letters: String,
}

/// All pairs of methods compared on the same units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// Significance level.
    pub alpha: f64,
    /// Units.
    pub units: usize,
    /// Pairs compared: k(k − 1)/2 of k methods.
    pub pairs_compared: usize,
    /// The methods, best (lowest mean) first.
    pub methods: Vec<RankedMethod>,
    /// Each pair (A, B) with A before B in the input order.
    pub pairs: Vec<PairComparison>,
}

/// Compares every pair of `methods` on their shared units: the paired differences A − B, their
/// mean and bootstrap interval, the signed-rank test, Holm's correction over all pairs, a
/// verdict for each pair and the letters of each method.
///
/// A resolved pair's direction is the side of the larger rank sum (W− > W+: A lower), the
/// direction the test measured; the mean or median difference can disagree with it on odd
/// samples, and the table shows them beside it.
pub fn compare_methods(
    methods: &[MethodUnits<'_>],
    options: &ComparisonOptions,
) -> Result<Comparison, ComparisonError> {
    check_open_unit("alpha", options.alpha)?;
    check_open_unit("the power", options.power)?;
    options.bootstrap.validate()?;
    if methods.len() < 2 {
        return Err(ComparisonError::TooFewMethods {
            found: methods.len(),
        });
    }
    let first = &methods[0];
    let units = first.unit_values.len();
    if units == 0 {
        return Err(ComparisonError::NoUnits);
    }
    let mut names = HashSet::new();
    for m in methods {
        if !names.insert(m.name) {
            return Err(ComparisonError::DuplicateName {
                name: m.name.to_string(),
            });
        }
        if m.unit_values.len() != units {
            return Err(ComparisonError::UnitCountMismatch {
                method: m.name.to_string(),
                found: m.unit_values.len(),
                first: first.name.to_string(),
                expected: units,
            });
        }
        check_finite(m.unit_values, || m.name.to_string())?;
    }
    let k = methods.len();
    let pairs_compared = k * (k - 1) / 2;
    let mut tested = Vec::with_capacity(pairs_compared);
    for i in 0..k {
        for j in i + 1..k {
            let (a, b) = (&methods[i], &methods[j]);
            let differences: Vec<f64> = a
                .unit_values
                .iter()
                .zip(b.unit_values)
                .map(|(x, y)| x - y)
                .collect();
            check_finite(&differences, || {
                format!("the differences {} − {}", a.name, b.name)
            })?;
            let test = wilcoxon(&differences)?;
            tested.push((i, j, differences, test));
        }
    }
    let p_values: Vec<f64> = tested.iter().map(|(.., t)| t.p_value).collect();
    let adjusted = holm(&p_values)?;
    let mut pairs = Vec::with_capacity(pairs_compared);
    let mut resolved = Vec::new();
    for ((i, j, differences, test), p_holm) in tested.into_iter().zip(adjusted) {
        // Holm's first step multiplies by every pair compared: past α there, no outcome of
        // these units passes.
        let hopeless =
            test.n_used > 0 && test.min_attainable_p * pairs_compared as f64 > options.alpha;
        let verdict = if p_holm <= options.alpha {
            resolved.push((i, j));
            if test.negative_rank_sum > test.positive_rank_sum {
                Verdict::ALower
            } else {
                Verdict::BLower
            }
        } else if hopeless {
            Verdict::CannotResolve {
                units: test.n_used,
                min_attainable_p: test.min_attainable_p,
            }
        } else {
            Verdict::NotResolved {
                units_needed: units_needed(
                    &differences,
                    options.alpha,
                    pairs_compared,
                    options.power,
                )?,
            }
        };
        pairs.push(PairComparison {
            a: methods[i].name.to_string(),
            b: methods[j].name.to_string(),
            units,
            mean_difference: mean(&differences),
            median_difference: median(&differences),
            ci: bootstrap_mean_ci(&differences, &options.bootstrap)?,
            wilcoxon: test,
            p_holm,
            alpha: options.alpha,
            pairs_compared,
            verdict,
        });
    }
    let means: Vec<f64> = methods.iter().map(|m| mean(m.unit_values)).collect();
    let letters = compact_letters(&means, &resolved)?;
    let mut ranked: Vec<RankedMethod> = methods
        .iter()
        .zip(&means)
        .zip(letters)
        .map(|((m, &mean), letters)| RankedMethod {
            name: m.name.to_string(),
            mean,
            letters,
        })
        .collect();
    ranked.sort_by(|x, y| x.mean.total_cmp(&y.mean));
    Ok(Comparison {
        alpha: options.alpha,
        units,
        pairs_compared,
        methods: ranked,
        pairs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn compare(methods: &[(&str, &[f64])]) -> Result<Comparison, ComparisonError> {
        let m: Vec<MethodUnits> = methods
            .iter()
            .map(|&(name, unit_values)| MethodUnits { name, unit_values })
            .collect();
        let options = ComparisonOptions {
            bootstrap: BootstrapOptions {
                resamples: 2000,
                ..BootstrapOptions::default()
            },
            ..ComparisonOptions::default()
        };
        compare_methods(&m, &options)
    }

    /// Twelve units on which FAST is clearly lower than ORB and ORB clearly lower than SIFT.
    fn twelve() -> [Vec<f64>; 3] {
        let base: Vec<f64> = (0..12)
            .map(|i| 1.0 + 0.37 * f64::from(i % 5) + 0.11 * f64::from(i))
            .collect();
        let fast = base
            .iter()
            .enumerate()
            .map(|(i, b)| b + 0.01 * i as f64)
            .collect();
        let orb = base
            .iter()
            .enumerate()
            .map(|(i, b)| b + 0.5 + 0.013 * i as f64)
            .collect();
        let sift = base
            .iter()
            .enumerate()
            .map(|(i, b)| b + 1.0 + 0.017 * i as f64)
            .collect();
        [fast, orb, sift]
    }

    #[test]
    fn resolved_pairs_name_the_lower_method() {
        let [fast, orb, sift] = twelve();
        let c = compare(&[("ORB", &orb), ("FAST", &fast), ("SIFT", &sift)]).unwrap();
        assert_eq!((c.units, c.pairs_compared), (12, 3));
        let words: Vec<String> = c.pairs.iter().map(ToString::to_string).collect();
        assert_eq!(
            words,
            [
                "FAST lower than ORB",
                "ORB lower than SIFT",
                "FAST lower than SIFT"
            ]
        );
        assert_eq!(c.pairs[0].verdict, Verdict::BLower);
        assert_eq!(c.pairs[1].verdict, Verdict::ALower);
        // Exact test, all of one sign: 2/4096, times 3 pairs at most.
        assert_eq!(c.pairs[0].wilcoxon.p_value, 2.0 / 4096.0);
        assert!((c.pairs[0].p_holm - 3.0 * 2.0 / 4096.0).abs() < 1e-15);
        let order: Vec<(&str, &str)> = c
            .methods
            .iter()
            .map(|m| (m.name.as_str(), m.letters.as_str()))
            .collect();
        assert_eq!(order, [("FAST", "a"), ("ORB", "b"), ("SIFT", "c")]);
        let ci = c.pairs[0].ci.as_ref().unwrap();
        assert!(ci.low <= c.pairs[0].mean_difference && c.pairs[0].mean_difference <= ci.high);
        assert!(ci.high < 0.0 || ci.low > 0.0, "{ci}");
        let json = serde_json::to_value(&c).unwrap();
        assert_eq!(json["pairs"][0]["verdict"]["verdict"], "b_lower");
    }

    #[test]
    fn too_few_units_cannot_resolve() {
        // 3 units: the smallest two-sided p is 2/8 = 0.25 > 0.05.
        let c = compare(&[("FAST", &[1.0, 2.0, 3.0]), ("ORB", &[2.0, 3.0, 4.5])]).unwrap();
        assert_eq!(
            c.pairs[0].verdict,
            Verdict::CannotResolve {
                units: 3,
                min_attainable_p: 0.25
            }
        );
        assert_eq!(
            c.pairs[0].to_string(),
            "FAST vs ORB: cannot be resolved with 3 units (smallest attainable p = 0.25)"
        );
        // 5 units: 2/32 = 0.0625, still above 0.05 even for a single pair.
        let five = [1.0, 2.0, 3.0, 4.0, 5.0];
        let worse: Vec<f64> = five.iter().map(|v| v + 1.0).collect();
        let c = compare(&[("FAST", &five), ("ORB", &worse)]).unwrap();
        assert_eq!(
            c.pairs[0].verdict,
            Verdict::CannotResolve {
                units: 5,
                min_attainable_p: 0.0625
            }
        );
        // 6 units resolve one pair (0.03125) but not one of three (0.09375 at Holm's first step).
        let six = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let worse: Vec<f64> = six.iter().map(|v| v + 1.0).collect();
        let worst: Vec<f64> = six.iter().map(|v| v + 2.0).collect();
        let c = compare(&[("FAST", &six), ("ORB", &worse)]).unwrap();
        assert_eq!(c.pairs[0].verdict, Verdict::ALower);
        let c = compare(&[("FAST", &six), ("ORB", &worse), ("SIFT", &worst)]).unwrap();
        assert!(c
            .pairs
            .iter()
            .all(|p| matches!(p.verdict, Verdict::CannotResolve { units: 6, .. })));
        assert_eq!(
            c.pairs[0].to_string(),
            "FAST vs ORB: cannot be resolved with 6 units (smallest attainable p = 0.0313, 0.0938 over 3 pairs)"
        );
        assert!(c.methods.iter().all(|m| m.letters == "a"));
    }

    #[test]
    fn zero_differences_reduce_the_units_that_count() {
        // 7 units, 3 equal: 4 differ, 2/16 = 0.125.
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let b = [1.0, 2.0, 3.0, 5.0, 6.0, 7.0, 8.0];
        let c = compare(&[("FAST", &a), ("ORB", &b)]).unwrap();
        assert_eq!(
            c.pairs[0].to_string(),
            "FAST vs ORB: cannot be resolved with 4 units that differ (of 7) (smallest attainable p = 0.125)"
        );
    }

    #[test]
    fn unresolved_pairs_say_how_many_units_would_do() {
        // Noisy differences around a small shift: resolvable in principle, not with these.
        let a: Vec<f64> = (0..10).map(f64::from).collect();
        let shifts = [0.3, -0.5, 0.8, -0.2, 0.6, -0.7, 0.4, 0.1, -0.3, 0.5];
        let b: Vec<f64> = a.iter().zip(shifts).map(|(x, s)| x + s).collect();
        let c = compare(&[("FAST", &a), ("ORB", &b)]).unwrap();
        let Verdict::NotResolved {
            units_needed: Some(n),
        } = c.pairs[0].verdict
        else {
            panic!("{:?}", c.pairs[0].verdict);
        };
        assert!(n > 10, "{n}");
        assert_eq!(
            c.pairs[0].to_string(),
            format!("FAST vs ORB: not resolved at α = 0.05 (about {n} units needed at the observed effect)")
        );
        // Identical methods: no difference, nothing to extrapolate.
        let c = compare(&[("FAST", &a), ("FAST copy", &a)]).unwrap();
        assert_eq!(
            c.pairs[0].verdict,
            Verdict::NotResolved { units_needed: None }
        );
        assert_eq!(c.pairs[0].wilcoxon.p_value, 1.0);
        assert_eq!(
            c.pairs[0].to_string(),
            "FAST vs FAST copy: not resolved at α = 0.05 (no mean difference observed)"
        );
    }

    #[test]
    fn a_partial_resolution_gives_overlapping_letters() {
        // FAST < SIFT resolved; ORB halfway, ±1.5 around it, resolved from neither.
        let [fast, _, sift] = twelve();
        let shifts = [
            1.5, -1.5, 1.4, -1.6, 1.55, -1.45, 1.6, -1.4, 1.45, -1.55, 1.5, -1.5,
        ];
        let orb: Vec<f64> = fast
            .iter()
            .zip(&sift)
            .zip(shifts)
            .map(|((f, s), d)| 0.5 * (f + s) + d)
            .collect();
        let c = compare(&[("FAST", &fast), ("ORB", &orb), ("SIFT", &sift)]).unwrap();
        let letters: Vec<&str> = c.methods.iter().map(|m| m.letters.as_str()).collect();
        assert_eq!(letters, ["a", "ab", "b"], "{:#?}", c.pairs);
    }

    #[test]
    fn malformed_input_is_a_typed_error() {
        let x = [1.0, 2.0];
        assert_eq!(
            compare(&[("A", &x)]).unwrap_err(),
            ComparisonError::TooFewMethods { found: 1 }
        );
        assert_eq!(
            compare(&[]).unwrap_err(),
            ComparisonError::TooFewMethods { found: 0 }
        );
        assert_eq!(
            compare(&[("A", &x), ("B", &[1.0])]).unwrap_err(),
            ComparisonError::UnitCountMismatch {
                method: "B".into(),
                found: 1,
                first: "A".into(),
                expected: 2
            }
        );
        assert_eq!(
            compare(&[("A", &x), ("B", &[1.0, f64::NAN])]).unwrap_err(),
            ComparisonError::NonFinite {
                what: "B".into(),
                index: 1
            }
        );
        assert_eq!(
            compare(&[("A", &x), ("A", &x)]).unwrap_err(),
            ComparisonError::DuplicateName { name: "A".into() }
        );
        assert_eq!(
            compare(&[("A", &[]), ("B", &[])]).unwrap_err(),
            ComparisonError::NoUnits
        );
        // Finite values whose difference overflows.
        assert!(matches!(
            compare(&[("A", &[f64::MAX]), ("B", &[-f64::MAX])]).unwrap_err(),
            ComparisonError::NonFinite { .. }
        ));
        let m = [
            MethodUnits {
                name: "A",
                unit_values: &x,
            },
            MethodUnits {
                name: "B",
                unit_values: &x,
            },
        ];
        for alpha in [0.0, 1.0, -0.5, f64::NAN] {
            let options = ComparisonOptions {
                alpha,
                ..ComparisonOptions::default()
            };
            assert!(matches!(
                compare_methods(&m, &options),
                Err(ComparisonError::Parameter { name: "alpha", .. })
            ));
        }
    }
}
