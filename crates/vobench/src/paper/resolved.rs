//! Which of the reproduction's differences are real: its windowed VO runs (the units every
//! detector ran on, trials nested inside) compared per metric, ranked with letter groups and
//! paired verdicts (`vobench compare`'s tables), and the report's words on which of the paper's
//! claims those verdicts resolve. The paper's own conclusions rest on one run per detector.

use vo_harness::sweep::Record;
use vo_harness::units::{unit_table, UnitMetric};
use vo_metrics::comparison::{Verdict, DEFAULT_ALPHA, DEFAULT_RESAMPLES, DEFAULT_SEED};

use super::published as paper;
use crate::comparison::{self as compare, num, Report};

/// The metrics the reproduction compares: accuracy and time, the paper's two axes.
pub const METRICS: [UnitMetric; 2] = [UnitMetric::Ape, UnitMetric::FrameMs];

/// Where the comparisons' records are, relative to the reproduction's folder.
const RECORDS: &str = "sweep/records.jsonl";

/// The comparisons of a reproduction, one per metric, and why any metric is missing.
#[derive(Debug, Default)]
pub struct Resolved {
    pub comparisons: Vec<Report>,
    /// (metric, why it was not compared).
    pub skipped: Vec<(UnitMetric, String)>,
    /// The units, per dataset: (dataset, windows, frames per window).
    pub units: Vec<(String, usize, usize)>,
    /// Trials per unit (the most any method ran).
    pub trials: u32,
}

impl Resolved {
    /// The comparison of `metric`, when there is one.
    pub fn of(&self, metric: UnitMetric) -> Option<&Report> {
        self.comparisons.iter().find(|r| r.metric == metric.name())
    }
}

/// The clean windowed VO runs of `records`, compared on each of [`METRICS`]. Whole runs are
/// left out: they overlap the windows, and one run per detector is one unit.
pub fn build(records: &[Record]) -> Resolved {
    let windowed: Vec<Record> = records
        .iter()
        .filter(|r| {
            matches!(r, Record::Vo { job, .. } if job.window.is_some() && job.degradation.is_none())
        })
        .cloned()
        .collect();
    let mut out = Resolved::default();
    let mut seen = std::collections::BTreeSet::new();
    for r in &windowed {
        if let Record::Vo { job, .. } = r {
            let w = job.window.expect("filtered to windowed runs");
            out.trials = out.trials.max(job.trial + 1);
            if seen.insert((job.dataset.clone(), w.index)) {
                match out.units.iter_mut().find(|u| u.0 == job.dataset) {
                    Some(u) => u.1 += 1,
                    None => out.units.push((job.dataset.clone(), 1, w.frames)),
                }
            }
        }
    }
    if windowed.is_empty() {
        return out;
    }
    let options = compare::options(DEFAULT_ALPHA, DEFAULT_RESAMPLES, DEFAULT_SEED);
    for metric in METRICS {
        let report = unit_table(&windowed, metric)
            .map_err(anyhow::Error::new)
            .and_then(|table| compare::compare(RECORDS, &table, &options));
        match report {
            Ok(r) => out.comparisons.push(r),
            Err(e) => out.skipped.push((metric, format!("{e:#}"))),
        }
    }
    out
}

/// The verdict on the pair (a, b) of `r`, in either order, as "a lower than b" (`Some(true)`),
/// "b lower than a" (`Some(false)`) or unresolved (`None`); `Err` when the pair is not there.
fn lower(r: &Report, a: &str, b: &str) -> Result<Option<bool>, ()> {
    let p = r
        .comparison
        .pairs
        .iter()
        .find(|p| (p.a == a && p.b == b) || (p.a == b && p.b == a))
        .ok_or(())?;
    let a_lower = match p.verdict {
        Verdict::ALower => true,
        Verdict::BLower => false,
        _ => return Ok(None),
    };
    Ok(Some(a_lower == (p.a == a)))
}

/// A mean with its interval: "12.3 [10.1, 14.8]".
fn mean_ci(r: &Report, method: &str) -> Option<String> {
    let s = &r.cells.iter().find(|c| c.method == method)?.summary;
    let ci =
        s.ci.as_ref()
            .map(|ci| format!(" [{}, {}]", num(ci.low), num(ci.high)))
            .unwrap_or_default();
    Some(format!("{}{ci}", num(s.mean)))
}

/// "resolved: X lower" / "not resolved" for the pair, in words.
fn pair_words(r: &Report, a: &str, b: &str) -> String {
    match lower(r, a, b) {
        Ok(Some(true)) => format!("{a} lower than {b}: resolved"),
        Ok(Some(false)) => format!("{b} lower than {a}: resolved, the other way"),
        Ok(None) => format!("{a} vs {b}: not resolved"),
        Err(()) => format!("{a} vs {b}: not both measured"),
    }
}

fn units_words(resolved: &Resolved) -> String {
    let parts: Vec<String> = resolved
        .units
        .iter()
        .map(|(d, n, f)| {
            let windows = if *n == 1 { "window" } else { "windows" };
            format!("{n} {windows} of {f} frames of `{d}`")
        })
        .collect();
    format!("{}, {} trials each", parts.join(" and "), resolved.trials)
}

/// The Reading's item on what the units resolve of the paper's claims, from the numbers.
pub fn reading(resolved: &Resolved) -> String {
    let mut text = String::from("- **Which differences are resolved.** ");
    let (Some(ape), Some(time)) = (
        resolved.of(UnitMetric::Ape),
        resolved.of(UnitMetric::FrameMs),
    ) else {
        let why: Vec<String> = resolved
            .skipped
            .iter()
            .map(|(m, why)| format!("{}: {why}", m.name()))
            .collect();
        text.push_str(&format!(
            "Nothing is compared: the run has no windowed VO runs of two or more detectors{}. \
             The tables above are single runs, which rank nothing.",
            if why.is_empty() {
                String::new()
            } else {
                format!(" ({})", why.join("; "))
            }
        ));
        return text;
    };
    text.push_str(&format!(
        "The routes were run again in non-overlapping windows ({}); trials are averaged \
         within a window first, so seeds never pass for data. APE: {} Frame time: {}",
        units_words(resolved),
        compare::resolved_summary(ape),
        compare::resolved_summary(time),
    ));
    // The paper's drift order, neighbour by neighbour.
    let mut order: Vec<(usize, f64)> = paper::DRIFT_FINAL_M.iter().copied().enumerate().collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1));
    let printed: Vec<String> = order
        .iter()
        .map(|&(k, d)| format!("{} {d:.2} m", paper::DETECTORS[k]))
        .collect();
    let neighbours: Vec<String> = order
        .windows(2)
        .map(|w| pair_words(ape, paper::DETECTORS[w[0].0], paper::DETECTORS[w[1].0]))
        .collect();
    text.push_str(&format!(
        " The paper orders the detectors by one run's final drift ({}) and concludes that GFTT \
         suits trajectory estimation best. On APE over these windows, each neighbour of its \
         order: {}.",
        printed.join(" < "),
        neighbours.join("; ")
    ));
    let gftt_vs: Vec<String> = paper::DETECTORS
        .iter()
        .filter(|d| **d != "GFTT")
        .map(|d| pair_words(ape, "GFTT", d))
        .collect();
    text.push_str(&format!(" GFTT against each: {}.", gftt_vs.join("; ")));
    if let Some(kaze) = mean_ci(time, "KAZE") {
        let s = time
            .cells
            .iter()
            .find(|c| c.method == "KAZE")
            .map(|c| &c.summary);
        let budget = paper::REAL_TIME_BUDGET_MS;
        let side = match s.and_then(|s| s.ci.as_ref()) {
            Some(ci) if ci.low > budget => "above the budget: the paper's ruling-out holds here",
            Some(ci) if ci.high < budget => {
                "below the budget: on this machine and these images KAZE is within it"
            }
            Some(_) => "across the budget: not resolved",
            None => "without an interval",
        };
        text.push_str(&format!(
            " The paper rules KAZE out for its {budget:.0} ms per-pair budget (2.5 Hz): its median \
             frame here is {kaze} ms, {side}."
        ));
    }
    let fastest: Vec<String> = ["FAST", "GFTT"]
        .iter()
        .flat_map(|a| {
            ["ORB", "BRISK", "KAZE"]
                .iter()
                .map(move |b| pair_words(time, a, b))
        })
        .collect();
    text.push_str(&format!(
        " It finds FAST and GFTT the fastest; on median frame time: {}.",
        fastest.join("; ")
    ));
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use vo_config::DetectorKind as Dk;
    use vo_harness::job::FrameWindow;

    /// A windowed record of `detector` on unit `unit`, trial `trial`.
    fn windowed(detector: Dk, unit: usize, trial: u32, ape_mm: f64, frame_ms: f64) -> Record {
        let mut r = crate::paper::tables::tests::vo("synthetic", detector, 1.0, 10.0);
        if let Record::Vo {
            job_id,
            job,
            measurement,
            ..
        } = &mut r
        {
            *job_id = format!("{detector}-{unit}-{trial}");
            job.trial = trial;
            job.window = Some(FrameWindow {
                index: unit,
                first_frame: unit * 10,
                last_frame: unit * 10 + 9,
                start: unit * 10,
                frames: 10,
            });
            measurement.accuracy.as_mut().unwrap().ape_se3_rmse_m = ape_mm / 1e3;
            measurement.median_frame_ms = frame_ms;
        }
        r
    }

    /// Ten units, two trials: GFTT's APE 10 mm below the others', BRISK and KAZE alike but
    /// for an alternating half millimetre; KAZE's frames far above 400 ms, FAST's and GFTT's
    /// far below ORB's.
    fn records() -> Vec<Record> {
        let mut out = Vec::new();
        for d in [Dk::Fast, Dk::Gftt, Dk::Orb, Dk::Brisk, Dk::Kaze] {
            // A whole run of each detector, which overlaps the windows: left out.
            out.push(crate::paper::tables::tests::vo("synthetic", d, 1.0, 10.0));
        }
        for unit in 0..10 {
            let u = unit as f64;
            let wobble = if unit % 2 == 0 { 0.5 } else { -0.5 };
            for trial in 0..2 {
                let t = 0.01 * f64::from(trial);
                out.push(windowed(Dk::Fast, unit, trial, 21.0 + u + t, 5.0 + u));
                out.push(windowed(Dk::Gftt, unit, trial, 10.0 + u + t, 6.0 + u));
                out.push(windowed(Dk::Orb, unit, trial, 20.0 + 1.1 * u + t, 20.0 + u));
                out.push(windowed(Dk::Brisk, unit, trial, 20.5 + u + t, 50.0 + u));
                out.push(windowed(
                    Dk::Kaze,
                    unit,
                    trial,
                    20.5 + u + wobble + t,
                    1000.0 + 1.1 * u,
                ));
            }
        }
        out
    }

    #[test]
    fn the_windows_are_compared_and_the_papers_claims_put_in_words() {
        let resolved = build(&records());
        assert!(resolved.skipped.is_empty(), "{:?}", resolved.skipped);
        assert_eq!(resolved.units, [("synthetic".to_string(), 10, 10)]);
        assert_eq!(resolved.trials, 2);
        let ape = resolved.of(UnitMetric::Ape).unwrap();
        assert_eq!(ape.units.len(), 10, "the whole runs are not units");
        assert_eq!(ape.comparison.methods[0].name, "GFTT");
        assert_eq!(lower(ape, "GFTT", "FAST"), Ok(Some(true)));
        assert_eq!(lower(ape, "FAST", "GFTT"), Ok(Some(false)));
        assert_eq!(lower(ape, "BRISK", "KAZE"), Ok(None));

        let text = reading(&resolved);
        for words in [
            "10 windows of 10 frames of `synthetic`, 2 trials each",
            // The paper's order starts ORB < GFTT: here GFTT is resolved lower.
            "GFTT lower than ORB: resolved, the other way",
            "KAZE vs BRISK: not resolved",
            "GFTT against each: GFTT lower than FAST: resolved",
            "above the budget: the paper's ruling-out holds here",
            "FAST lower than ORB: resolved",
            "GFTT lower than KAZE: resolved",
        ] {
            assert!(text.contains(words), "{words:?} not in {text}");
        }
        // KAZE's mean frame time, 1004.95 ms, is printed with its interval.
        assert!(text.contains("its median frame here is 1005 ["), "{text}");
    }

    #[test]
    fn without_windows_the_reading_says_nothing_is_compared() {
        let whole: Vec<Record> = records().into_iter().take(5).collect();
        let resolved = build(&whole);
        assert!(resolved.comparisons.is_empty());
        let text = reading(&resolved);
        assert!(text.contains("Nothing is compared"), "{text}");
    }
}
