//! `vobench compare RUN_DIR`: which detectors a sweep's VO runs tell apart, on one metric.
//! The units are what the runs replicate over (datasets, windows of them: `vo.windows`); trials
//! (`trials`) are averaged within a unit first, so RANSAC seeds never pass for data.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;
use vo_harness::units::{unit_table, UnitMetric, UnitTable};
use vo_metrics::comparison::{
    compare_methods, BootstrapOptions, CellSummary, CiMethod, Comparison, ComparisonOptions,
    MethodUnits, VarianceComponents, Verdict, DEFAULT_ALPHA, DEFAULT_RESAMPLES, DEFAULT_SEED,
};

use crate::exit::bad_input;

#[derive(clap::Args)]
pub struct Args {
    /// A sweep's run folder (its records.jsonl), or a records.jsonl file.
    pub run: PathBuf,
    /// What to compare: ape (APE after SE(3) alignment, mm), t_rel (KITTI %, units of 100 m
    /// and more), rpe (mean frame-to-frame translation error, mm), frame_ms (median frame
    /// time), lost (frames lost, %). Lower is better for each.
    #[arg(long, default_value = "ape", value_parser = parse_metric)]
    pub metric: UnitMetric,
    /// Significance level over all pairs (Holm's correction).
    #[arg(long, default_value_t = DEFAULT_ALPHA)]
    pub alpha: f64,
    /// Bootstrap resamples of each interval.
    #[arg(long, default_value_t = DEFAULT_RESAMPLES)]
    pub resamples: usize,
    /// Seed of the bootstrap's resampling (the same seed, the same intervals).
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Print the comparison as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn parse_metric(s: &str) -> Result<UnitMetric, String> {
    UnitMetric::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = UnitMetric::ALL.iter().map(|m| m.name()).collect();
        format!("not a metric: {s:?} (one of {})", names.join(", "))
    })
}

/// One method's cell: its summary over units and its variance components.
#[derive(Debug, Serialize)]
struct Cell {
    method: String,
    /// The method's value on each unit (its trials averaged), in `units` order.
    unit_values: Vec<f64>,
    summary: CellSummary,
    variance: VarianceComponents,
}

/// Everything `compare` found, as `--json` prints it.
#[derive(Debug, Serialize)]
struct Report {
    records: String,
    metric: &'static str,
    caption: &'static str,
    units: Vec<String>,
    incomplete_units: Vec<String>,
    cells: Vec<Cell>,
    comparison: Comparison,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let path = records_path(&args.run);
    let records = super::reproduce::read_records(&path).map_err(bad_input)?;
    let table = unit_table(&records, args.metric)
        .map_err(|e| bad_input(anyhow::Error::new(e).context(path.display().to_string())))?;
    let bootstrap = BootstrapOptions {
        resamples: args.resamples,
        seed: args.seed,
        method: CiMethod::Bca,
        ..BootstrapOptions::default()
    };
    let options = ComparisonOptions {
        alpha: args.alpha,
        bootstrap,
        ..ComparisonOptions::default()
    };
    let report = compare(&path, &table, &options).map_err(bad_input)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", to_markdown(&report));
    }
    Ok(())
}

pub(crate) fn records_path(run: &Path) -> PathBuf {
    if run.is_dir() {
        run.join("records.jsonl")
    } else {
        run.to_path_buf()
    }
}

fn compare(path: &Path, table: &UnitTable, options: &ComparisonOptions) -> anyhow::Result<Report> {
    if let [only] = table.methods.as_slice() {
        anyhow::bail!(
            "{}: one method ({}) has VO runs: nothing to compare it with",
            path.display(),
            only.method
        );
    }
    let mut cells = Vec::new();
    for m in &table.methods {
        cells.push(Cell {
            method: m.method.clone(),
            unit_values: vo_metrics::comparison::unit_means(&m.trials)
                .with_context(|| m.method.clone())?,
            summary: CellSummary::of(&m.trials, Some(&options.bootstrap))
                .with_context(|| m.method.clone())?,
            variance: VarianceComponents::of(&m.trials).with_context(|| m.method.clone())?,
        });
    }
    let methods: Vec<MethodUnits> = cells
        .iter()
        .map(|c| MethodUnits {
            name: &c.method,
            unit_values: &c.unit_values,
        })
        .collect();
    let comparison = compare_methods(&methods, options)?;
    Ok(Report {
        records: path.display().to_string(),
        metric: table.metric.name(),
        caption: table.metric.caption(),
        units: table.units.clone(),
        incomplete_units: table.incomplete_units.clone(),
        cells,
        comparison,
    })
}

/// A number for a table: three significant digits, no exponent for everyday magnitudes.
pub(crate) fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (2 - x.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{x:.digits$}")
}

fn p_value(p: f64) -> String {
    if p < 1e-4 {
        format!("{p:.1e}")
    } else {
        format!("{p:.4}")
    }
}

fn trials_label(s: &CellSummary) -> String {
    if s.trials.is_multiple_of(s.units) {
        format!("{} × {}", s.trials / s.units, s.units)
    } else {
        format!("{} trials / {} units", s.trials, s.units)
    }
}

fn to_markdown(r: &Report) -> String {
    let c = &r.comparison;
    let mut out = format!(
        "# {}: lower is better\n\n{} methods on {} units ({}); records: {}\n",
        r.caption,
        r.cells.len(),
        r.units.len(),
        r.units.join("; "),
        r.records
    );
    if !r.incomplete_units.is_empty() {
        out.push_str(&format!(
            "\nLeft out, since some method has no run on them (the comparison is paired): {}\n",
            r.incomplete_units.join("; ")
        ));
    }
    out.push_str(
        "\n| rank | method | mean [95 % CI] | median | sd over units | trials × units | \
         sd within units (seed) | group |\n|---|---|---|---|---|---|---|---|\n",
    );
    for (rank, m) in c.methods.iter().enumerate() {
        let Some(cell) = r.cells.iter().find(|x| x.method == m.name) else {
            continue;
        };
        let s = &cell.summary;
        let ci =
            s.ci.as_ref()
                .map(|ci| format!(" [{}, {}]", num(ci.low), num(ci.high)))
                .unwrap_or_default();
        let opt = |v: Option<f64>| v.map(num).unwrap_or_else(|| "–".into());
        out.push_str(&format!(
            "| {} | {} | {}{ci} | {} | {} | {} | {} | {} |\n",
            rank + 1,
            m.name,
            num(s.mean),
            num(s.median),
            opt(s.sd),
            trials_label(s),
            opt(cell.variance.within_unit_sd),
            m.letters
        ));
    }
    out.push_str(&format!(
        "\nMethods sharing a letter are not resolved apart. Pairs: Wilcoxon signed-rank test of \
         the per-unit differences, Holm's correction over {} pairs, α = {}; intervals: \
         bootstrap over units.\n\n| A − B | mean [95 % CI] | p | p (Holm) | verdict |\n\
         |---|---|---|---|---|\n",
        c.pairs_compared, c.alpha
    ));
    for p in &c.pairs {
        let ci =
            p.ci.as_ref()
                .map(|ci| format!(" [{}, {}]", num(ci.low), num(ci.high)))
                .unwrap_or_default();
        out.push_str(&format!(
            "| {} − {} | {}{ci} | {} | {} | {} |\n",
            p.a,
            p.b,
            num(p.mean_difference),
            p_value(p.wilcoxon.p_value),
            p_value(p.p_holm),
            p
        ));
    }
    let resolved = c
        .pairs
        .iter()
        .filter(|p| matches!(p.verdict, Verdict::ALower | Verdict::BLower))
        .count();
    let cannot = c
        .pairs
        .iter()
        .filter(|p| matches!(p.verdict, Verdict::CannotResolve { .. }))
        .count();
    out.push_str(&format!(
        "\n{resolved} of {} pairs resolved at α = {}.",
        c.pairs_compared, c.alpha
    ));
    if cannot == c.pairs_compared {
        out.push_str(&format!(
            " {} units cannot resolve any pair, whatever they measure: run more units (windows, \
             sequences, renderings), not more trials.",
            r.units.len()
        ));
    }
    out.push('\n');
    out
}
