//! A comparison of methods over units as vobench prints it: per method its summary and
//! variance components, the ranking with letter groups and every pair's verdict
//! (`vo_metrics::comparison`), as Markdown and as tables for HTML. `vobench compare` prints it;
//! `reproduce`'s report holds one per metric.

use anyhow::Context;
use serde::Serialize;
use vo_harness::units::UnitTable;
use vo_metrics::comparison::{
    compare_methods, BootstrapOptions, CellSummary, CiMethod, Comparison, ComparisonOptions,
    MethodUnits, VarianceComponents, Verdict,
};

use crate::text_table::TextTable;

/// One method's cell: its summary over units and its variance components.
#[derive(Debug, Serialize)]
pub(crate) struct Cell {
    pub(crate) method: String,
    /// The method's value on each unit (its trials averaged), in `units` order.
    pub(crate) unit_values: Vec<f64>,
    pub(crate) summary: CellSummary,
    pub(crate) variance: VarianceComponents,
}

/// Everything `compare` found, as `--json` prints it.
#[derive(Debug, Serialize)]
pub(crate) struct Report {
    pub(crate) records: String,
    pub(crate) metric: &'static str,
    pub(crate) caption: &'static str,
    pub(crate) units: Vec<String>,
    pub(crate) incomplete_units: Vec<String>,
    pub(crate) cells: Vec<Cell>,
    pub(crate) comparison: Comparison,
}

/// BCa intervals over units from `resamples` resamples seeded with `seed`, as every command
/// of the comparisons draws them.
pub(crate) fn bootstrap(resamples: usize, seed: u64) -> BootstrapOptions {
    BootstrapOptions {
        resamples,
        seed,
        method: CiMethod::Bca,
        ..BootstrapOptions::default()
    }
}

/// The comparison's settings: BCa intervals over units, Holm at `alpha`.
pub(crate) fn options(alpha: f64, resamples: usize, seed: u64) -> ComparisonOptions {
    ComparisonOptions {
        alpha,
        bootstrap: bootstrap(resamples, seed),
        ..ComparisonOptions::default()
    }
}

/// Prints `report` as JSON with `json`, else as `markdown` makes it.
pub(crate) fn print<T: Serialize>(
    json: bool,
    report: &T,
    markdown: impl FnOnce(&T) -> String,
) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(report)?);
    } else {
        print!("{}", markdown(report));
    }
    Ok(())
}

/// The comparison of `table`'s methods; `records` names where the records came from.
pub(crate) fn compare(
    records: &str,
    table: &UnitTable,
    options: &ComparisonOptions,
) -> anyhow::Result<Report> {
    if let [only] = table.methods.as_slice() {
        anyhow::bail!(
            "{records}: one method ({}) has VO runs: nothing to compare it with",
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
        records: records.to_string(),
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

/// The interval of a value, " [low, high]", or nothing.
fn interval(ci: Option<&vo_metrics::comparison::ConfidenceInterval>) -> String {
    ci.map(|ci| format!(" [{}, {}]", num(ci.low), num(ci.high)))
        .unwrap_or_default()
}

/// The ranking: each method's mean with its interval, spread and letter group, best first.
pub(crate) fn ranking_table(r: &Report) -> TextTable {
    let mut t = TextTable::new(&[
        "rank",
        "method",
        "mean [95 % CI]",
        "median",
        "sd over units",
        "trials × units",
        "sd within units (seed)",
        "group",
    ]);
    let opt = |v: Option<f64>| v.map(num).unwrap_or_else(|| "–".into());
    for (rank, m) in r.comparison.methods.iter().enumerate() {
        let Some(cell) = r.cells.iter().find(|x| x.method == m.name) else {
            continue;
        };
        let s = &cell.summary;
        t.push(vec![
            (rank + 1).to_string(),
            m.name.clone(),
            format!("{}{}", num(s.mean), interval(s.ci.as_ref())),
            num(s.median),
            opt(s.sd),
            trials_label(s),
            opt(cell.variance.within_unit_sd),
            m.letters.clone(),
        ]);
    }
    t
}

/// How the ranking's groups and the pairs were computed.
pub(crate) fn method_note(r: &Report) -> String {
    format!(
        "Methods sharing a letter are not resolved apart. Pairs: Wilcoxon signed-rank test of \
         the per-unit differences, Holm's correction over {} pairs, α = {}; intervals: \
         bootstrap over units.",
        r.comparison.pairs_compared, r.comparison.alpha
    )
}

/// Every pair: the paired difference with its interval, the test and the verdict.
pub(crate) fn pairs_table(r: &Report) -> TextTable {
    let mut t = TextTable::new(&["A − B", "mean [95 % CI]", "p", "p (Holm)", "verdict"]);
    for p in &r.comparison.pairs {
        t.push(vec![
            format!("{} − {}", p.a, p.b),
            format!("{}{}", num(p.mean_difference), interval(p.ci.as_ref())),
            p_value(p.wilcoxon.p_value),
            p_value(p.p_holm),
            p.to_string(),
        ]);
    }
    t
}

/// How many pairs are resolved, and, when no outcome of so few units could resolve one, that.
pub(crate) fn resolved_summary(r: &Report) -> String {
    let c = &r.comparison;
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
    let mut out = format!(
        "{resolved} of {} pairs resolved at α = {}.",
        c.pairs_compared, c.alpha
    );
    if cannot == c.pairs_compared {
        let units = match r.units.len() {
            1 => "1 unit".to_string(),
            n => format!("{n} units"),
        };
        out.push_str(&format!(
            " {units} cannot resolve any pair, whatever they measure: run more units (windows, \
             sequences, renderings), not more trials."
        ));
    }
    out
}

/// The units compared, and those left out of the paired design.
pub(crate) fn units_line(r: &Report) -> String {
    let mut out = format!(
        "{} methods on {} units ({}); records: {}\n",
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
    out
}

pub(crate) fn to_markdown(r: &Report) -> String {
    format!(
        "# {}: lower is better\n\n{}\n{}\n{}\n\n{}\n{}\n",
        r.caption,
        units_line(r),
        ranking_table(r).to_markdown(),
        method_note(r),
        pairs_table(r).to_markdown(),
        resolved_summary(r)
    )
}
