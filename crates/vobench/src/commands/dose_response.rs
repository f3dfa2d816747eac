//! `vobench dose-response RUN_DIR`: each detector's metric against the severity of the
//! degradations a sweep applied to whole VO runs (`vo.dose_response`), with intervals over
//! units, the breakdown severity and a robustness score (`vo_harness::dose`).

use std::path::{Path, PathBuf};

use serde::Serialize;
use vo_config::SeverityKind;
use vo_harness::dose::{
    dose_response, DoseCurve, DoseOptions, DEFAULT_BREAKDOWN_ERROR_MULTIPLE,
    DEFAULT_BREAKDOWN_LOST_SHARE,
};
use vo_harness::units::UnitMetric;

use super::compare::{parse_metric, records_path};
use crate::comparison::num;
use crate::exit::bad_input;
use crate::html::write_chart;
use crate::text_table::TextTable;

#[derive(clap::Args)]
pub struct Args {
    /// A sweep's run folder (its records.jsonl), or a records.jsonl file.
    pub run: PathBuf,
    /// The metric against severity: ape, t_rel, rpe, frame_ms, lost (lower is better).
    #[arg(long, default_value = "ape", value_parser = parse_metric)]
    pub metric: UnitMetric,
    /// A level breaks the runs when they lose more than this share of their frames.
    #[arg(long, default_value_t = DEFAULT_BREAKDOWN_LOST_SHARE)]
    pub lost_share: f64,
    /// … or when the metric exceeds this multiple of the clean runs'.
    #[arg(long, default_value_t = DEFAULT_BREAKDOWN_ERROR_MULTIPLE)]
    pub error_multiple: f64,
    #[command(flatten)]
    pub bootstrap: super::compare::BootstrapArgs,
    /// Also write the curves as CSV (one row per method, degradation and level).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Draw each degradation's curves, with their intervals and breakdowns, to
    /// STEM_<degradation>.png and .svg.
    #[arg(long, value_name = "STEM")]
    pub figure: Option<PathBuf>,
    /// Print the curves as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Report<'a> {
    records: String,
    metric: &'static str,
    caption: &'static str,
    options: &'a DoseOptions,
    curves: &'a [DoseCurve],
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.lost_share > 0.0 && args.lost_share <= 1.0) {
        return Err(bad_input(anyhow::anyhow!(
            "--lost-share {}: a share in (0, 1]",
            args.lost_share
        )));
    }
    if !(args.error_multiple > 1.0 && args.error_multiple.is_finite()) {
        return Err(bad_input(anyhow::anyhow!(
            "--error-multiple {}: a multiple above 1",
            args.error_multiple
        )));
    }
    let path = records_path(&args.run);
    let records = super::reproduce::read_records(&path).map_err(bad_input)?;
    let options = DoseOptions {
        metric: args.metric,
        lost_share: args.lost_share,
        error_multiple: args.error_multiple,
        bootstrap: crate::comparison::bootstrap(args.bootstrap.resamples, args.bootstrap.seed),
    };
    options
        .bootstrap
        .validate()
        .map_err(|e| bad_input(anyhow::Error::new(e)))?;
    let curves = dose_response(&records, &options)
        .map_err(|e| bad_input(anyhow::Error::new(e).context(path.display().to_string())))?;
    if let Some(csv) = &args.csv {
        vo_dataset::write_atomic(csv, to_csv(&curves).as_bytes())
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", csv.display()))?;
    }
    if let Some(stem) = &args.figure {
        write_charts(&curves, args.metric, stem)?;
    }
    let report = Report {
        records: path.display().to_string(),
        metric: args.metric.name(),
        caption: args.metric.caption(),
        options: &options,
        curves: &curves,
    };
    crate::comparison::print(args.json, &report, to_markdown)
}

pub(crate) fn breakdown_text(c: &DoseCurve) -> String {
    let by_trial: Vec<String> = c
        .breakdown_by_trial
        .iter()
        .map(|b| b.map_or_else(|| "none".into(), |l| l.to_string()))
        .collect();
    let overall = c
        .breakdown
        .map_or_else(|| "none within the grid".into(), |l| l.to_string());
    if by_trial.len() > 1 {
        format!("{overall} (trials: {})", by_trial.join(", "))
    } else {
        overall
    }
}

/// How levels break and robustness is scored, in words.
pub(crate) fn method_note(o: &DoseOptions) -> String {
    format!(
        "A level breaks the runs when they lose more than {} % of their frames or the metric \
         exceeds {}× the clean runs'; robustness is the area under min(1, clean / value) over \
         severity (0 from the breakdown on), over the largest severity.",
        100.0 * o.lost_share,
        o.error_multiple
    )
}

/// One curve: each level's mean with its interval, lost frames and whether it broke.
pub(crate) fn curve_table(c: &DoseCurve) -> TextTable {
    let mut t = TextTable::new(&[
        c.kind.level_name(),
        "mean [95 % CI]",
        "trials × units",
        "lost (%)",
        "",
    ]);
    for l in &c.levels {
        let s = &l.value;
        let ci =
            s.ci.as_ref()
                .map(|ci| format!(" [{}, {}]", num(ci.low), num(ci.high)))
                .unwrap_or_default();
        // Levels as configured (`9`, `0.05`), not rounded to significant digits.
        let level = if l.level == 0.0 {
            "0 (clean)".to_string()
        } else {
            l.level.to_string()
        };
        t.push(vec![
            level,
            format!("{}{ci}", num(s.mean)),
            format!("{} × {}", s.trials / s.units.max(1), s.units),
            num(l.lost_percent),
            if l.broken { "broken" } else { "" }.to_string(),
        ]);
    }
    t
}

/// The curve's breakdown and robustness, one line.
pub(crate) fn curve_summary(c: &DoseCurve) -> String {
    format!(
        "breakdown: {}; robustness {:.3}",
        breakdown_text(c),
        c.robustness
    )
}

/// Every method's breakdown level per degradation, and its robustness: the curves at a glance.
pub(crate) fn breakdown_table(curves: &[DoseCurve]) -> TextTable {
    let mut t = TextTable::new(&["method", "degradation", "breakdown", "robustness"]);
    for c in curves {
        t.push(vec![
            c.method.clone(),
            c.kind.name().to_string(),
            breakdown_text(c),
            format!("{:.3}", c.robustness),
        ]);
    }
    t
}

fn to_markdown(r: &Report) -> String {
    let mut out = format!(
        "# Dose-response: {}, lower is better\n\nrecords: {}. {}\n",
        r.caption,
        r.records,
        method_note(r.options)
    );
    for c in r.curves {
        out.push_str(&format!(
            "\n## {} under {}\n\n{}\n{}\n",
            c.method,
            c.kind.name(),
            curve_table(c).to_markdown(),
            curve_summary(c)
        ));
    }
    out
}

pub(crate) fn to_csv(curves: &[DoseCurve]) -> String {
    let mut out = String::from(
        "method,degradation,level,mean,ci_low,ci_high,units,trials,lost_percent,broken,breakdown,robustness\n",
    );
    let quote = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    for c in curves {
        for l in &c.levels {
            let (lo, hi) = l
                .value
                .ci
                .as_ref()
                .map_or((String::new(), String::new()), |ci| {
                    (ci.low.to_string(), ci.high.to_string())
                });
            out.push_str(&format!(
                "{},{},{},{},{lo},{hi},{},{},{},{},{},{}\n",
                quote(&c.method),
                c.kind.name(),
                l.level,
                l.value.mean,
                l.value.units,
                l.value.trials,
                l.lost_percent,
                l.broken,
                c.breakdown.map(|b| b.to_string()).unwrap_or_default(),
                c.robustness
            ));
        }
    }
    out
}

/// Each degradation's chart as `STEM_<degradation>.png` and `.svg`; returns the kinds drawn.
pub(crate) fn write_charts(
    curves: &[DoseCurve],
    metric: UnitMetric,
    stem: &Path,
) -> anyhow::Result<Vec<SeverityKind>> {
    let mut kinds = Vec::new();
    for (kind, chart) in charts(curves, metric) {
        write_chart(
            &chart,
            &PathBuf::from(format!("{}_{}", stem.display(), kind.name())),
        )?;
        kinds.push(kind);
    }
    Ok(kinds)
}

/// One chart per degradation: each method's mean against severity in its detector's colour,
/// its 95 % interval as dotted lines beside, its breakdown level marked.
fn charts(curves: &[DoseCurve], metric: UnitMetric) -> Vec<(SeverityKind, vo_plot::Chart)> {
    let mut kinds: Vec<SeverityKind> = Vec::new();
    for c in curves {
        if !kinds.contains(&c.kind) {
            kinds.push(c.kind);
        }
    }
    kinds
        .into_iter()
        .map(|kind| {
            let mut chart = vo_plot::Chart::new(
                format!("Dose-response: {}", kind.name().replace('_', " ")),
                kind.level_name(),
                metric.caption(),
            );
            for c in curves.iter().filter(|c| c.kind == kind) {
                // The detector's colour: the method's first word (`FAST`, `ORB/BRISK` → grey).
                let detector = c
                    .method
                    .split(' ')
                    .next()
                    .unwrap_or("")
                    .to_ascii_lowercase();
                let mean: Vec<(f64, f64)> =
                    c.levels.iter().map(|l| (l.level, l.value.mean)).collect();
                chart = chart.detector(&detector, c.method.clone(), mean);
                let band = vo_plot::SeriesStyle {
                    dash: Some(vo_plot::Dash::Dotted),
                    marker: None,
                    width: 1.0,
                    ..vo_plot::SeriesStyle::detector(&detector)
                };
                for (name, bound) in [(format!("{} 95 % CI", c.method), 0), (String::new(), 1)] {
                    let points: Vec<(f64, f64)> = c
                        .levels
                        .iter()
                        .filter_map(|l| {
                            let ci = l.value.ci.as_ref()?;
                            Some((l.level, if bound == 0 { ci.low } else { ci.high }))
                        })
                        .collect();
                    if !points.is_empty() {
                        chart = chart.series(name, points, band);
                    }
                }
                if let Some(b) = c.breakdown {
                    if let Some(l) = c.levels.iter().find(|l| l.level == b) {
                        chart = chart.series(
                            format!("{} breaks down", c.method),
                            vec![(l.level, l.value.mean)],
                            vo_plot::SeriesStyle {
                                marker: Some(vo_plot::Marker::Cross),
                                ..vo_plot::SeriesStyle::detector_points(&detector)
                            },
                        );
                    }
                }
            }
            (kind, chart)
        })
        .collect()
}
