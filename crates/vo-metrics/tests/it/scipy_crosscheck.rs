//! Cross-check of `vo_metrics::comparison` against scipy.stats (PyPI `scipy`, pinned in
//! scripts/setup.sh and installed with evo into `<workspace>/.venv`): the Wilcoxon signed-rank
//! test, Holm's correction, the bootstrap intervals and the variance components, on cases
//! generated here with a fixed seed, all answered by one python process.
//!
//! Without python3 the test skips loudly; with python3 but without the venv's scipy (or with
//! another scipy than the pinned one, whose Wilcoxon defaults may differ) it fails, since the
//! comparison would otherwise silently never run.

use std::path::PathBuf;
use std::process::Command;

use serde_json::{json, Value};
use vo_metrics::comparison::{
    bootstrap_mean_ci, holm, unit_means, wilcoxon, BootstrapOptions, CellSummary, CiMethod,
    VarianceComponents, WilcoxonMethod,
};

use crate::common::{venv_python, workspace, SplitMix64};

/// Agreement required of the deterministic statistics (Wilcoxon, variance components).
const RELATIVE_TOLERANCE: f64 = 1e-9;
/// Holm's adjustment is a few multiplications: it must agree to rounding.
const HOLM_TOLERANCE: f64 = 1e-12;
/// Values smaller than this are compared absolutely (a relative difference of zeros is noise).
const ABSOLUTE_FLOOR: f64 = 1e-12;
/// Resamples of each bootstrap case, ours and scipy's.
const BOOTSTRAP_RESAMPLES: usize = 20_000;
/// The bootstrap bounds may differ by this share of the interval's width. The two sides draw
/// from different generators (ChaCha8 here, numpy's there), so their bounds agree only within
/// Monte-Carlo error: a 2.5 % quantile of 20 000 resampled means has a standard error of
/// √(0.025 · 0.975 / 20 000) / φ(1.96) ≈ 0.019 bootstrap sd, about 0.5 % of a 95 % interval's
/// width (≈ 3.92 sd), so 0.7 % for the difference of two independent runs; BCa adds the noise
/// of its bias correction z0 (a proportion of 20 000, ≈ 0.009 in z), of the same order. 5 % is
/// about seven standard errors, and less than BCa and percentile differ by on these skewed
/// samples (the test checks that it tells them apart), so a wrong method fails, chance does
/// not. Both sides are seeded, so a run gives the same bounds every time; the margin is for a
/// change of the cases.
const BOOTSTRAP_WIDTH_SHARE: f64 = 0.05;
const SEED: u64 = 0x5c1_9e57;

const SCIPY_SCRIPT: &str = r#"
import json, sys
import numpy as np
import scipy
from scipy import stats

cases = json.load(open(sys.argv[1]))

def holm(p):
    # Holm (1979) written out: sorted ascending, the i-th (from 0) of m times (m - i), running
    # maximum, capped at 1.
    p = np.asarray(p, dtype=float)
    m = len(p)
    order = np.argsort(p, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for i, j in enumerate(order):
        running = max(running, min(1.0, (m - i) * p[j]))
        adjusted[j] = running
    return adjusted.tolist()

def variance(trials):
    # One-way random-effects ANOVA mean squares, units as groups.
    groups = [np.asarray(t, dtype=float) for t in trials]
    k = len(groups)
    counts = np.array([len(g) for g in groups], dtype=float)
    n = counts.sum()
    means = np.array([g.mean() for g in groups])
    grand = np.concatenate(groups).mean()
    ssw = sum(((g - g.mean()) ** 2).sum() for g in groups)
    msw = ssw / (n - k) if n > k else None
    between = None
    if k > 1:
        msb = (counts * (means - grand) ** 2).sum() / (k - 1)
        n0 = (n - (counts ** 2).sum() / n) / (k - 1)
        between = max(0.0, (msb - (msw or 0.0)) / n0)
    return {
        "within": msw, "between": between,
        "mean": float(means.mean()), "median": float(np.median(means)),
        "sd": float(np.std(means, ddof=1)) if k > 1 else None,
    }

out = {"scipy": scipy.__version__, "wilcoxon": [], "holm": [], "bootstrap": [], "variance": []}
for d in cases["wilcoxon"]:
    r = stats.wilcoxon(np.asarray(d, dtype=float))
    out["wilcoxon"].append({"statistic": float(r.statistic), "p": float(r.pvalue)})
for p in cases["holm"]:
    out["holm"].append(holm(p))
for c in cases["bootstrap"]:
    r = stats.bootstrap((np.asarray(c["x"], dtype=float),), np.mean, method=c["method"],
                        n_resamples=c["resamples"], confidence_level=c["level"],
                        random_state=c["seed"])
    out["bootstrap"].append({"low": float(r.confidence_interval.low),
                             "high": float(r.confidence_interval.high)})
for trials in cases["variance"]:
    out["variance"].append(variance(trials))
print(json.dumps(out))
"#;

impl SplitMix64 {
    fn below(&mut self, n: usize) -> usize {
        (self.uniform() * n as f64) as usize
    }
}

/// The scipy version scripts/setup.sh pins (`SCIPY_VERSION=`), the one these cases were
/// checked with.
fn pinned_scipy() -> String {
    let setup = std::fs::read_to_string(workspace().join("scripts/setup.sh")).unwrap();
    setup
        .lines()
        .find_map(|l| l.strip_prefix("SCIPY_VERSION="))
        .expect("scripts/setup.sh pins SCIPY_VERSION")
        .trim()
        .to_string()
}

/// The venv's python with scipy, or None where python3 is absent.
fn scipy_python() -> Option<PathBuf> {
    venv_python("scipy", "the comparison statistics are")
}

/// Differences for the exact test: continuous (no ties, no zeros), shifted so that the
/// p-values spread over (0, 1].
fn continuous(rng: &mut SplitMix64, n: usize, shift: f64) -> Vec<f64> {
    (0..n).map(|_| shift + rng.normal()).collect()
}

/// Differences rounded to a coarse step, so that ties and zeros occur.
fn coarse(rng: &mut SplitMix64, n: usize, step: f64) -> Vec<f64> {
    (0..n)
        .map(|_| ((0.3 + rng.normal()) / step).round() * step)
        .collect()
}

struct Cases {
    wilcoxon: Vec<Vec<f64>>,
    holm: Vec<Vec<f64>>,
    bootstrap: Vec<(Vec<f64>, CiMethod, u64)>,
    variance: Vec<Vec<Vec<f64>>>,
}

fn cases() -> Cases {
    let mut rng = SplitMix64(SEED);
    let mut wilcoxon = Vec::new();
    // Exact: n = 1..20, two shifts each.
    for n in 1..=20 {
        for shift in [0.2, 0.9] {
            wilcoxon.push(continuous(&mut rng, n, shift));
        }
    }
    // Ties and zeros: exact given the ties up to 13 differences, normal above. One case at
    // the limit: scipy enumerates the 2¹³ sign assignments in about 2 s.
    for n in [4, 7, 10, 14, 20, 30, 45, 50, 80] {
        for step in [0.5, 1.0] {
            wilcoxon.push(coarse(&mut rng, n, step));
        }
    }
    wilcoxon.push(coarse(&mut rng, 13, 0.5));
    // Many zeros, and ties only (no zero).
    wilcoxon.push(vec![
        0.0, 0.0, 1.0, -2.0, 3.0, 0.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0,
    ]);
    wilcoxon.push(vec![
        1.0, 1.0, 1.0, -1.0, 2.0, 2.0, 3.0, -3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0,
    ]);
    // Continuous past the exact limit: the normal approximation.
    for shift in [0.0, 0.3, 1.0] {
        wilcoxon.push(continuous(&mut rng, 60, shift));
    }
    wilcoxon.push(continuous(&mut rng, 51, 0.4));

    let holm = (1..=15)
        .map(|m| {
            (0..m)
                .map(|_| {
                    let u = rng.uniform();
                    // Small p-values as often as large ones, some capped by the factor.
                    if rng.uniform() < 0.5 {
                        u * 0.05
                    } else {
                        u
                    }
                })
                .collect()
        })
        .collect();

    let mut bootstrap = Vec::new();
    for (i, n) in [8usize, 15, 30, 60].into_iter().enumerate() {
        // Right-skewed (exponentiated normal), as errors and frame times are.
        let x: Vec<f64> = (0..n).map(|_| (1.2 * rng.normal()).exp()).collect();
        for method in [CiMethod::Bca, CiMethod::Percentile] {
            bootstrap.push((x.clone(), method, 1000 + i as u64));
        }
    }

    let mut variance = Vec::new();
    for (units, max_trials) in [(5, 1), (6, 3), (10, 5), (4, 8), (12, 2), (1, 4)] {
        let trials = (0..units)
            .map(|_| {
                let unit_effect = 2.0 * rng.normal();
                let count = 1 + rng.below(max_trials);
                (0..count)
                    .map(|_| 10.0 + unit_effect + 0.7 * rng.normal())
                    .collect()
            })
            .collect();
        variance.push(trials);
    }
    // Seed noise larger than the units' spread: the between part clamps at 0.
    variance.push(vec![vec![0.0, 10.0], vec![1.0, 9.0], vec![2.0, 8.5]]);
    Cases {
        wilcoxon,
        holm,
        bootstrap,
        variance,
    }
}

fn method_name(m: CiMethod) -> &'static str {
    match m {
        CiMethod::Bca => "BCa",
        CiMethod::Percentile => "percentile",
    }
}

fn run_scipy(python: &std::path::Path, cases: &Cases) -> Value {
    let spec = json!({
        "wilcoxon": cases.wilcoxon,
        "holm": cases.holm,
        "bootstrap": cases.bootstrap.iter().map(|(x, method, seed)| json!({
            "x": x, "method": method_name(*method), "seed": seed,
            "resamples": BOOTSTRAP_RESAMPLES, "level": 0.95,
        })).collect::<Vec<_>>(),
        "variance": cases.variance,
    });
    let dir = tempfile::tempdir().unwrap();
    let cases_path = dir.path().join("cases.json");
    let script_path = dir.path().join("scipy_stats.py");
    std::fs::write(&cases_path, serde_json::to_string(&spec).unwrap()).unwrap();
    std::fs::write(&script_path, SCIPY_SCRIPT).unwrap();
    let out = Command::new(python)
        .arg(&script_path)
        .arg(&cases_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "scipy failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The largest relative difference seen per kind, and every one over its tolerance.
#[derive(Default)]
struct Agreement {
    max_relative: std::collections::BTreeMap<&'static str, f64>,
    compared: usize,
    failures: Vec<String>,
}

impl Agreement {
    fn check(&mut self, kind: &'static str, what: &str, ours: f64, scipy: f64, tolerance: f64) {
        let diff = (ours - scipy).abs();
        let scale = ours.abs().max(scipy.abs());
        let relative = if scale > ABSOLUTE_FLOOR {
            diff / scale
        } else {
            0.0
        };
        self.compared += 1;
        let max = self.max_relative.entry(kind).or_default();
        *max = max.max(relative);
        if relative > tolerance && diff > ABSOLUTE_FLOOR {
            self.failures.push(format!(
                "{what}: ours {ours:e}, scipy {scipy:e} (relative {relative:e})"
            ));
        }
    }

    fn optional(&mut self, kind: &'static str, what: &str, ours: Option<f64>, scipy: &Value) {
        match (ours, scipy.as_f64()) {
            (Some(o), Some(s)) => self.check(kind, what, o, s, RELATIVE_TOLERANCE),
            (None, None) => {}
            (o, _) => self
                .failures
                .push(format!("{what}: ours {o:?}, scipy {scipy}")),
        }
    }
}

#[test]
fn comparison_statistics_agree_with_scipy() {
    let Some(python) = scipy_python() else { return };
    let started = std::time::Instant::now();
    let cases = cases();
    let scipy = run_scipy(&python, &cases);
    assert_eq!(
        scipy["scipy"].as_str().unwrap(),
        pinned_scipy(),
        "the venv's scipy is not the pinned one: run scripts/setup.sh"
    );
    let mut a = Agreement::default();
    let mut methods_seen = std::collections::BTreeSet::new();

    for (i, (d, s)) in cases
        .wilcoxon
        .iter()
        .zip(scipy["wilcoxon"].as_array().unwrap())
        .enumerate()
    {
        let r = wilcoxon(d).unwrap();
        methods_seen.insert(format!("{:?}", r.method));
        let label = format!("wilcoxon case {i} (n = {}, {:?})", d.len(), r.method);
        a.check(
            "wilcoxon p",
            &label,
            r.p_value,
            s["p"].as_f64().unwrap(),
            RELATIVE_TOLERANCE,
        );
        a.check(
            "wilcoxon statistic",
            &label,
            r.statistic,
            s["statistic"].as_f64().unwrap(),
            RELATIVE_TOLERANCE,
        );
        if i < 40 {
            assert_eq!(r.method, WilcoxonMethod::Exact, "{label}");
        }
    }
    assert_eq!(
        methods_seen.len(),
        3,
        "the cases must reach every method: {methods_seen:?}"
    );

    for (i, (p, s)) in cases
        .holm
        .iter()
        .zip(scipy["holm"].as_array().unwrap())
        .enumerate()
    {
        for (j, (ours, theirs)) in holm(p)
            .unwrap()
            .iter()
            .zip(s.as_array().unwrap())
            .enumerate()
        {
            a.check(
                "holm",
                &format!("holm set {i} value {j}"),
                *ours,
                theirs.as_f64().unwrap(),
                HOLM_TOLERANCE,
            );
        }
    }

    let mut max_width_share = 0.0f64;
    for ((x, method, seed), s) in cases
        .bootstrap
        .iter()
        .zip(scipy["bootstrap"].as_array().unwrap())
    {
        let options = BootstrapOptions {
            level: 0.95,
            resamples: BOOTSTRAP_RESAMPLES,
            seed: *seed,
            method: *method,
        };
        let ci = bootstrap_mean_ci(x, &options).unwrap().unwrap();
        assert_eq!(ci.method, *method);
        let (low, high) = (s["low"].as_f64().unwrap(), s["high"].as_f64().unwrap());
        let width = high - low;
        for (what, ours, theirs) in [("low", ci.low, low), ("high", ci.high, high)] {
            let share = (ours - theirs).abs() / width;
            max_width_share = max_width_share.max(share);
            if share > BOOTSTRAP_WIDTH_SHARE {
                a.failures.push(format!(
                    "bootstrap {} n = {} {what}: ours {ours}, scipy {theirs} ({:.1} % of the width {width})",
                    method_name(*method),
                    x.len(),
                    100.0 * share
                ));
            }
        }
    }

    // The tolerance tells the methods apart: on each sample (BCa and percentile cases
    // alternate) scipy's two intervals differ by more than it at one bound at least.
    for (pair, case) in scipy["bootstrap"]
        .as_array()
        .unwrap()
        .chunks(2)
        .zip(cases.bootstrap.chunks(2))
    {
        let bound = |i: usize, b: &str| pair[i][b].as_f64().unwrap();
        let width = bound(0, "high") - bound(0, "low");
        let apart = ["low", "high"]
            .iter()
            .map(|b| (bound(0, b) - bound(1, b)).abs() / width)
            .fold(0.0, f64::max);
        assert!(
            apart > BOOTSTRAP_WIDTH_SHARE,
            "scipy's BCa and percentile intervals of n = {} differ by only {:.1} % of the width",
            case[0].0.len(),
            100.0 * apart
        );
    }

    for (i, (trials, s)) in cases
        .variance
        .iter()
        .zip(scipy["variance"].as_array().unwrap())
        .enumerate()
    {
        let v = VarianceComponents::of(trials).unwrap();
        let label = format!(
            "variance case {i} ({} units, {} trials)",
            v.units, v.trials_total
        );
        a.optional(
            "variance",
            &format!("{label} within"),
            v.within_unit_variance,
            &s["within"],
        );
        a.optional(
            "variance",
            &format!("{label} between"),
            v.between_unit_variance,
            &s["between"],
        );
        let cell = CellSummary::of(trials, None).unwrap();
        assert_eq!(cell.units, unit_means(trials).unwrap().len());
        a.optional(
            "cell summary",
            &format!("{label} mean"),
            Some(cell.mean),
            &s["mean"],
        );
        a.optional(
            "cell summary",
            &format!("{label} median"),
            Some(cell.median),
            &s["median"],
        );
        a.optional("cell summary", &format!("{label} sd"), cell.sd, &s["sd"]);
    }

    let mut summary = format!(
        "scipy cross-check: {} values compared, {} bootstrap bounds, in {:.2} s; max relative difference:",
        a.compared,
        2 * cases.bootstrap.len(),
        started.elapsed().as_secs_f64()
    );
    for (kind, max) in &a.max_relative {
        summary.push_str(&format!(" {kind} {max:.1e};"));
    }
    summary.push_str(&format!(
        " bootstrap bounds {:.2} % of the width",
        100.0 * max_width_share
    ));
    println!("{summary}");
    assert!(
        a.failures.is_empty(),
        "{} disagreements with scipy:\n{}",
        a.failures.len(),
        a.failures.join("\n")
    );
}
