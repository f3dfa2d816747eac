//! `vobench pareto RUN_DIR`: accuracy against time over a sweep's detector settings
//! (`detectors[].grid`): each setting's median frame time and accuracy with intervals over
//! units, each detector's Pareto front and the front over all of them (`vo_harness::pareto`),
//! and a figure with the paper's 400 ms budget and a 30 Hz line.

use std::path::PathBuf;

use serde::Serialize;
use vo_harness::pareto::{pareto, Pareto, SettingPoint};
use vo_harness::units::UnitMetric;
use vo_plot::{Chart, Marker, Scale, SeriesStyle};

use super::compare::{parse_metric, records_path};
use crate::comparison::num;
use crate::exit::bad_input;
use crate::html::write_chart;
use crate::paper::published::REAL_TIME_BUDGET_MS;
use crate::text_table::TextTable;

/// A camera at 30 Hz leaves this long per stereo pair (ms).
const THIRTY_HZ_MS: f64 = 1000.0 / 30.0;

/// The Table 1 settings' mark: dark grey crosses (black is the ground truth's).
const TABLE1_MARK: vo_plot::Rgb = [85, 85, 85];

#[derive(clap::Args)]
pub struct Args {
    /// A sweep's run folder (its records.jsonl), or a records.jsonl file.
    pub run: PathBuf,
    /// The accuracy: ape, t_rel, rpe, lost (lower is better).
    #[arg(long, default_value = "ape", value_parser = parse_metric)]
    pub metric: UnitMetric,
    #[command(flatten)]
    pub bootstrap: super::compare::BootstrapArgs,
    /// Draw the fronts to STEM.png and STEM.svg.
    #[arg(long, value_name = "STEM")]
    pub figure: Option<PathBuf>,
    /// Also write every setting as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Print the settings and fronts as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Report<'a> {
    records: String,
    metric: &'static str,
    caption: &'static str,
    #[serde(flatten)]
    pareto: &'a Pareto,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.metric == UnitMetric::FrameMs {
        return Err(bad_input(anyhow::anyhow!(
            "--metric frame_ms: time is the other axis; give an accuracy (ape, t_rel, rpe, lost)"
        )));
    }
    let path = records_path(&args.run);
    let records = super::reproduce::read_records(&path).map_err(bad_input)?;
    let bootstrap = crate::comparison::bootstrap(args.bootstrap.resamples, args.bootstrap.seed);
    bootstrap
        .validate()
        .map_err(|e| bad_input(anyhow::Error::new(e)))?;
    let p = pareto(&records, args.metric, &bootstrap)
        .map_err(|e| bad_input(anyhow::Error::new(e).context(path.display().to_string())))?;
    if let Some(csv) = &args.csv {
        vo_dataset::write_atomic(csv, to_csv(&p).as_bytes())
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", csv.display()))?;
    }
    if let Some(stem) = &args.figure {
        write_chart(&chart(&p), stem)?;
    }
    let report = Report {
        records: path.display().to_string(),
        metric: args.metric.name(),
        caption: args.metric.caption(),
        pareto: &p,
    };
    crate::comparison::print(args.json, &report, to_markdown)
}

fn with_ci(s: &vo_metrics::comparison::CellSummary) -> String {
    match &s.ci {
        Some(ci) => format!("{} [{}, {}]", num(s.mean), num(ci.low), num(ci.high)),
        None => num(s.mean),
    }
}

fn setting_text(p: &SettingPoint) -> String {
    p.setting.clone().unwrap_or_else(|| "configured".into())
}

/// Every setting: its frame time and accuracy with intervals, and which fronts it is on.
pub(crate) fn settings_table(p: &Pareto, caption: &str) -> TextTable {
    let mut t = TextTable::new(&[
        "detector",
        "setting",
        "median frame (ms) [95 % CI]",
        &format!("{caption} [95 % CI]"),
        "front",
        "front, all detectors",
        "Table 1",
    ]);
    let yes = |b: bool| if b { "yes" } else { "–" }.to_string();
    for x in &p.points {
        t.push(vec![
            x.detector.label().to_string(),
            setting_text(x),
            with_ci(&x.frame_ms),
            with_ci(&x.accuracy),
            yes(x.on_front),
            yes(x.on_overall_front),
            yes(x.table1),
        ]);
    }
    t
}

/// How the fronts are found, and the settings no other beats.
pub(crate) fn front_note(p: &Pareto) -> String {
    let overall: Vec<String> = p
        .points
        .iter()
        .filter(|x| x.on_overall_front)
        .map(|x| x.method.clone())
        .collect();
    format!(
        "A setting is on the front when no other setting has a lower or equal mean on both axes \
         and a lower one on either; intervals: bootstrap over units. Table 1: the grid's values \
         are the paper's (the other parameters are the config's). Non-dominated over all \
         detectors: {}.",
        overall.join("; ")
    )
}

fn to_markdown(r: &Report) -> String {
    format!(
        "# Accuracy against time: {}, lower is better\n\n{} settings on {} units ({}); \
         records: {}\n\n{}\n{}\n",
        r.caption,
        r.pareto.points.len(),
        r.pareto.units.len(),
        r.pareto.units.join("; "),
        r.records,
        settings_table(r.pareto, r.caption).to_markdown(),
        front_note(r.pareto)
    )
}

pub(crate) fn to_csv(p: &Pareto) -> String {
    let mut out = String::from(
        "method,detector,setting,frame_ms_mean,frame_ms_ci_low,frame_ms_ci_high,accuracy_mean,\
         accuracy_ci_low,accuracy_ci_high,on_front,on_overall_front,table1\n",
    );
    let ci = |s: &vo_metrics::comparison::CellSummary| match &s.ci {
        Some(c) => (c.low.to_string(), c.high.to_string()),
        None => (String::new(), String::new()),
    };
    for x in &p.points {
        let (tl, th) = ci(&x.frame_ms);
        let (al, ah) = ci(&x.accuracy);
        out.push_str(&format!(
            "\"{}\",{},\"{}\",{},{tl},{th},{},{al},{ah},{},{},{}\n",
            x.method,
            x.detector.name(),
            x.setting.clone().unwrap_or_default(),
            x.frame_ms.mean,
            x.accuracy.mean,
            x.on_front,
            x.on_overall_front,
            x.table1
        ));
    }
    out
}

/// Accuracy across, frame time up (log): each detector's settings as points, its front as a
/// line, the Table 1 settings crossed, the 400 ms budget and 30 Hz as reference lines.
pub(crate) fn chart(p: &Pareto) -> Chart {
    let mut chart = Chart::new(
        format!(
            "Accuracy against time per detector setting\n{} units",
            p.units.len()
        ),
        p.metric.caption(),
        "median time per stereo pair (ms, log scale)",
    )
    .y_scale(Scale::Log10);
    let mut detectors: Vec<vo_config::DetectorKind> = Vec::new();
    for x in &p.points {
        if !detectors.contains(&x.detector) {
            detectors.push(x.detector);
        }
    }
    for d in detectors {
        let name = d.name();
        let of: Vec<&SettingPoint> = p.points.iter().filter(|x| x.detector == d).collect();
        let mut front: Vec<(f64, f64)> = of
            .iter()
            .filter(|x| x.on_front)
            .map(|x| (x.accuracy.mean, x.frame_ms.mean))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        let label = d.label();
        chart = chart.detector(name, format!("{label} front"), front);
        let others: Vec<(f64, f64)> = of
            .iter()
            .filter(|x| !x.on_front)
            .map(|x| (x.accuracy.mean, x.frame_ms.mean))
            .collect();
        if !others.is_empty() {
            chart = chart.series(
                format!("{label} dominated"),
                others,
                SeriesStyle::detector_points(name),
            );
        }
    }
    let table1: Vec<(f64, f64)> = p
        .points
        .iter()
        .filter(|x| x.table1)
        .map(|x| (x.accuracy.mean, x.frame_ms.mean))
        .collect();
    if !table1.is_empty() {
        chart = chart.series(
            "the paper's Table 1 setting",
            table1,
            SeriesStyle {
                colour: TABLE1_MARK,
                dash: None,
                marker: Some(Marker::Cross),
                width: 2.0,
            },
        );
    }
    chart
        .reference(
            format!("real-time budget {REAL_TIME_BUDGET_MS} ms (2.5 Hz)"),
            REAL_TIME_BUDGET_MS,
        )
        .reference("30 Hz (33.3 ms)", THIRTY_HZ_MS)
}
