//! `vobench report RUN_DIR`: a sweep's statistical report. Which detectors its clean VO runs
//! tell apart on each metric (rankings with letter groups, paired verdicts, the spread within
//! and between units), its severity grids' dose-response curves with their breakdowns, its
//! parameter grids' accuracy-time Pareto fronts, and its planned cost against the measured one.
//! Written as `report.md` and a self-contained `report.html`, with every table in `tables/`
//! (Markdown, JSON, CSV) and every figure in `figures/` (PNG, SVG).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use vo_harness::dose::{dose_response, DoseOptions};
use vo_harness::pareto::pareto;
use vo_harness::run_folder::{read_plan_file, PlanFile, PLAN_FILE};
use vo_harness::sweep::Record;
use vo_harness::units::{unit_table, UnitMetric};
use vo_metrics::comparison::DEFAULT_ALPHA;

use super::compare::{parse_metric, records_path, BootstrapArgs};
use super::{dose_response as dose_cmd, pareto as pareto_cmd};
use crate::comparison::{self as compare, num};
use crate::exit::bad_input;
use crate::html::{escape, figure, inline_markdown, page, write_chart};
use crate::text_table::TextTable;

/// The metrics the detectors are compared on: accuracy, frame-to-frame error, time, losses,
/// and the KITTI error where units are long enough for it.
const COMPARED: [UnitMetric; 5] = [
    UnitMetric::Ape,
    UnitMetric::Rpe,
    UnitMetric::FrameMs,
    UnitMetric::Lost,
    UnitMetric::TRel,
];

#[derive(clap::Args)]
pub struct Args {
    /// A sweep's run folder (its records.jsonl, and plan.json for the planned cost).
    pub run: PathBuf,
    /// Where report.md, report.html, tables/ and figures/ go (default: beside the run folder,
    /// in its parent).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The accuracy of the dose-response curves and the Pareto fronts: ape, t_rel, rpe, lost.
    #[arg(long, default_value = "ape", value_parser = parse_metric)]
    pub accuracy: UnitMetric,
    /// Significance level over all pairs of a metric (Holm's correction).
    #[arg(long, default_value_t = DEFAULT_ALPHA)]
    pub alpha: f64,
    #[command(flatten)]
    pub bootstrap: BootstrapArgs,
}

/// One table of a section: its file stem under `tables/`, the table, a note under it.
struct Table {
    id: String,
    table: TextTable,
    note: String,
}

/// What a section shows, in order.
enum Block {
    Paragraph(String),
    Table(Table),
    /// A figure: its stem under `figures/`, its caption.
    Figure(String, String),
}

/// One section of the report, rendered alike into Markdown and HTML.
struct Section {
    id: String,
    title: String,
    blocks: Vec<Block>,
}

impl Section {
    fn new(id: &str, title: impl Into<String>) -> Self {
        Self {
            id: id.into(),
            title: title.into(),
            blocks: Vec::new(),
        }
    }

    fn paragraph(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Paragraph(text.into()));
    }

    fn table(&mut self, id: impl Into<String>, table: TextTable, note: impl Into<String>) {
        self.blocks.push(Block::Table(Table {
            id: id.into(),
            table,
            note: note.into(),
        }));
    }

    fn figure(&mut self, stem: impl Into<String>, caption: impl Into<String>) {
        self.blocks.push(Block::Figure(stem.into(), caption.into()));
    }

    fn tables(&self) -> impl Iterator<Item = &Table> {
        self.blocks.iter().filter_map(|b| match b {
            Block::Table(t) => Some(t),
            _ => None,
        })
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.accuracy == UnitMetric::FrameMs {
        return Err(bad_input(anyhow::anyhow!(
            "--accuracy frame_ms: time is the fronts' other axis; give ape, t_rel, rpe or lost"
        )));
    }
    if !(args.alpha > 0.0 && args.alpha < 1.0) {
        return Err(bad_input(anyhow::anyhow!(
            "--alpha {}: in (0, 1)",
            args.alpha
        )));
    }
    let path = records_path(&args.run);
    let records = super::reproduce::read_records(&path).map_err(bad_input)?;
    let bootstrap = compare::bootstrap(args.bootstrap.resamples, args.bootstrap.seed);
    bootstrap
        .validate()
        .map_err(|e| bad_input(anyhow::Error::new(e)))?;
    let run_dir = if args.run.is_dir() {
        args.run.clone()
    } else {
        args.run.parent().map(Path::to_path_buf).unwrap_or_default()
    };
    let out = match &args.out {
        Some(o) => o.clone(),
        None => run_dir
            .canonicalize()
            .ok()
            .and_then(|d| d.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    let (tables_dir, figures_dir) = (out.join("tables"), out.join("figures"));
    for d in [&tables_dir, &figures_dir] {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let source = path.display().to_string();
    let vo = records
        .iter()
        .filter(|r| matches!(r, Record::Vo { .. }))
        .count();
    if vo == 0 {
        return Err(bad_input(anyhow::anyhow!(
            "{source}: the records hold no VO run"
        )));
    }

    let mut sections = vec![comparisons(&records, &source, &args, &tables_dir)?];
    let dose_options = DoseOptions {
        metric: args.accuracy,
        bootstrap,
        ..DoseOptions::default()
    };
    if let Some(s) = dose_section(&records, &dose_options, &tables_dir, &figures_dir)? {
        sections.push(s);
    }
    if let Some(s) = pareto_section(&records, &args, &tables_dir, &figures_dir)? {
        sections.push(s);
    }
    // The plan, read once: the run's name and the planned cost come from it.
    let plan_path = run_dir.join(PLAN_FILE);
    let plan = if plan_path.exists() {
        Some(read_plan_file(&run_dir).map_err(|e| bad_input(anyhow::Error::new(e)))?)
    } else {
        None
    };
    sections.push(cost_section(&records, plan.as_ref(), &plan_path));

    let title = format!("Study report: {}", run_name(&run_dir, plan.as_ref()));
    let intro = format!(
        "{} records ({vo} VO runs) from `{source}`. Every interval is a bootstrap over units \
         (windows of a sequence, renderings of a route: the paired design's replicates), the \
         trials of a unit averaged first; {} resamples, seed {}.",
        records.len(),
        args.bootstrap.resamples,
        args.bootstrap.seed
    );
    let md = to_markdown(&title, &intro, &sections);
    vo_dataset::write_atomic(&out.join("report.md"), md.as_bytes())?;
    let html = to_html(&title, &intro, &sections, &figures_dir)?;
    vo_dataset::write_atomic(&out.join("report.html"), html.as_bytes())?;
    for s in &sections {
        for t in s.tables() {
            let file = tables_dir.join(format!("{}.md", t.id));
            let text = format!("{}\n{}\n", t.table.to_markdown(), t.note);
            vo_dataset::write_atomic(&file, text.as_bytes())?;
        }
    }
    println!("report: {}", out.join("report.md").display());
    println!("report: {}", out.join("report.html").display());
    Ok(())
}

/// The run's name: its config's, else its folder's.
fn run_name(run_dir: &Path, plan: Option<&PlanFile>) -> String {
    plan.map(|p| p.run.clone()).unwrap_or_else(|| {
        run_dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    })
}

/// The detectors' own runs: clean and at the configured parameters (not a severity grid's
/// degradation nor a parameter grid's setting).
fn detector_runs(records: &[Record]) -> Vec<Record> {
    records
        .iter()
        .filter(|r| {
            matches!(r, Record::Vo { job, .. } if job.degradation.is_none() && job.setting.is_none())
        })
        .cloned()
        .collect()
}

/// Which detectors differ, per metric: the ranking with letters and the pairs behind it.
fn comparisons(
    records: &[Record],
    source: &str,
    args: &Args,
    tables_dir: &Path,
) -> anyhow::Result<Section> {
    let own = detector_runs(records);
    let options = compare::options(args.alpha, args.bootstrap.resamples, args.bootstrap.seed);
    let mut s = Section::new(
        "which_detector",
        "Which detector: the clean runs at the configured parameters",
    );
    s.paragraph(
        "Per metric, lower is better. `sd within units (seed)` is the spread of a unit's trials \
         (RANSAC and noise seeds), `sd over units` the spread of the unit means (the data): \
         the variance components. Only the latter enters the intervals and tests.",
    );
    let mut units_said = false;
    for metric in COMPARED {
        let report = unit_table(&own, metric)
            .map_err(anyhow::Error::new)
            .and_then(|table| compare::compare(source, &table, &options));
        match report {
            Ok(r) => {
                vo_dataset::write_atomic(
                    &tables_dir.join(format!("compare_{}.json", metric.name())),
                    serde_json::to_string_pretty(&r)?.as_bytes(),
                )?;
                if !units_said {
                    s.paragraph(compare::units_line(&r).trim_end().replace('\n', " "));
                    units_said = true;
                }
                s.paragraph(format!(
                    "**{}**: {}",
                    r.caption,
                    compare::resolved_summary(&r)
                ));
                s.table(
                    format!("compare_{}_ranking", metric.name()),
                    compare::ranking_table(&r),
                    format!("{}: {}", r.caption, compare::method_note(&r)),
                );
                s.table(
                    format!("compare_{}_pairs", metric.name()),
                    compare::pairs_table(&r),
                    format!("{}: every pair's paired difference and verdict.", r.caption),
                );
            }
            Err(e) => s.paragraph(format!("**{}**: not compared: {e:#}", metric.caption())),
        }
    }
    Ok(s)
}

/// The severity grids' curves, when the records hold any.
fn dose_section(
    records: &[Record],
    options: &DoseOptions,
    tables_dir: &Path,
    figures_dir: &Path,
) -> anyhow::Result<Option<Section>> {
    let curves = match dose_response(records, options) {
        Ok(c) => c,
        Err(vo_harness::dose::DoseError::NoGrid) => return Ok(None),
        Err(e) => return Err(bad_input(anyhow::Error::new(e))),
    };
    vo_dataset::write_atomic(
        &tables_dir.join("dose_response.csv"),
        dose_cmd::to_csv(&curves).as_bytes(),
    )?;
    vo_dataset::write_atomic(
        &tables_dir.join("dose_response.json"),
        serde_json::to_string_pretty(&curves)?.as_bytes(),
    )?;
    let mut s = Section::new(
        "dose_response",
        format!("Dose-response: {}", options.metric.caption()),
    );
    s.paragraph(dose_cmd::method_note(options));
    s.table(
        "dose_breakdowns",
        dose_cmd::breakdown_table(&curves),
        "Breakdown: the first level that breaks, over all trials (then each trial's own); \
         `none within the grid` where no level does.",
    );
    for kind in dose_cmd::write_charts(&curves, options.metric, &figures_dir.join("dose"))? {
        s.figure(
            format!("dose_{}", kind.name()),
            format!(
                "{} against {}: each detector's mean over units, its 95 % interval dotted, its \
                 breakdown crossed.",
                options.metric.caption(),
                kind.level_name()
            ),
        );
    }
    for c in &curves {
        s.table(
            format!(
                "dose_{}_{}",
                c.kind.name(),
                c.method.to_ascii_lowercase().replace(['/', ' '], "_")
            ),
            dose_cmd::curve_table(c),
            format!(
                "{} under {}: {}",
                c.method,
                c.kind.name(),
                dose_cmd::curve_summary(c)
            ),
        );
    }
    Ok(Some(s))
}

/// The parameter grids' fronts, when the records hold any setting.
fn pareto_section(
    records: &[Record],
    args: &Args,
    tables_dir: &Path,
    figures_dir: &Path,
) -> anyhow::Result<Option<Section>> {
    let any_setting = records
        .iter()
        .any(|r| matches!(r, Record::Vo { job, .. } if job.setting.is_some()));
    if !any_setting {
        return Ok(None);
    }
    let bootstrap = compare::bootstrap(args.bootstrap.resamples, args.bootstrap.seed);
    let p =
        pareto(records, args.accuracy, &bootstrap).map_err(|e| bad_input(anyhow::Error::new(e)))?;
    vo_dataset::write_atomic(
        &tables_dir.join("pareto.csv"),
        pareto_cmd::to_csv(&p).as_bytes(),
    )?;
    vo_dataset::write_atomic(
        &tables_dir.join("pareto.json"),
        serde_json::to_string_pretty(&p)?.as_bytes(),
    )?;
    write_chart(&pareto_cmd::chart(&p), &figures_dir.join("pareto"))?;
    let mut s = Section::new(
        "pareto",
        format!("Accuracy against time: {}", args.accuracy.caption()),
    );
    s.paragraph(format!(
        "{} settings on {} units.",
        p.points.len(),
        p.units.len()
    ));
    s.figure(
        "pareto",
        "Each detector's settings, its front as a line, the paper's Table 1 settings crossed, \
         the 400 ms budget and 30 Hz as reference lines.",
    );
    s.table(
        "pareto",
        pareto_cmd::settings_table(&p, args.accuracy.caption()),
        pareto_cmd::front_note(&p),
    );
    Ok(Some(s))
}

/// The plan's predicted seconds against the jobs' measured wall times, per detector.
fn cost_section(records: &[Record], plan: Option<&PlanFile>, plan_path: &Path) -> Section {
    let mut s = Section::new("cost", "Planned and measured cost");
    let planned: BTreeMap<&str, f64> = match plan {
        Some(plan) => {
            s.paragraph(format!("Costs planned by: {}.", plan.costs));
            plan.jobs
                .iter()
                .map(|j| (j.id.as_str(), j.cost_s))
                .collect()
        }
        None => {
            s.paragraph(format!(
                "No {} beside the records: the measured cost only.",
                plan_path.display()
            ));
            BTreeMap::new()
        }
    };
    // detector label → (jobs, planned s, measured s, jobs without a wall time)
    let mut rows: BTreeMap<String, (usize, f64, f64, usize)> = BTreeMap::new();
    for r in records {
        let (label, wall_ms) = match r {
            Record::Vo { job, wall_ms, .. } => (format!("{} VO", job.detector.label()), *wall_ms),
            Record::Image { job, wall_ms, .. } => {
                (format!("{} per image", job.detector.label()), *wall_ms)
            }
        };
        let e = rows.entry(label).or_default();
        e.0 += 1;
        e.1 += planned.get(r.job_id()).copied().unwrap_or(0.0);
        match wall_ms {
            Some(ms) => e.2 += ms / 1e3,
            None => e.3 += 1,
        }
    }
    let mut t = TextTable::new(&["jobs of", "jobs", "planned (s)", "measured (s)", "ratio"]);
    let (mut jobs, mut plan_s, mut wall_s) = (0, 0.0, 0.0);
    for (label, (n, p, w, missing)) in &rows {
        jobs += n;
        plan_s += p;
        wall_s += w;
        let measured = if *missing > 0 {
            format!("{} ({missing} without a wall time)", num(*w))
        } else {
            num(*w)
        };
        t.push(vec![
            label.clone(),
            n.to_string(),
            num(*p),
            measured,
            ratio(*w, *p),
        ]);
    }
    t.push(vec![
        "all".into(),
        jobs.to_string(),
        num(plan_s),
        num(wall_s),
        ratio(wall_s, plan_s),
    ]);
    s.table(
        "cost",
        t,
        "Measured: the sum of the jobs' own wall times (one worker each; the sweep's elapsed \
         time is this over its workers, less the overlap). Jobs that shared another job's \
         extraction measure only their own part.",
    );
    s
}

fn ratio(measured: f64, planned: f64) -> String {
    if planned > 0.0 {
        format!("{:.2}", measured / planned)
    } else {
        "–".into()
    }
}

fn to_markdown(title: &str, intro: &str, sections: &[Section]) -> String {
    let mut md = format!("# {title}\n\n{intro}\n");
    for s in sections {
        md.push_str(&format!("\n## {}\n\n", s.title));
        for b in &s.blocks {
            match b {
                Block::Paragraph(p) => md.push_str(&format!("{p}\n\n")),
                Block::Figure(stem, caption) => {
                    md.push_str(&format!("![{caption}](figures/{stem}.svg)\n\n"))
                }
                Block::Table(t) => {
                    md.push_str(&format!("{}\n{}\n\n", t.table.to_markdown(), t.note))
                }
            }
        }
    }
    md
}

fn to_html(
    title: &str,
    intro: &str,
    sections: &[Section],
    figures_dir: &Path,
) -> anyhow::Result<String> {
    let mut b = format!(
        "<h1>{}</h1>\n<p>{}</p>\n",
        escape(title),
        inline_markdown(intro)
    );
    for s in sections {
        b.push_str(&format!(
            "<section id=\"{}\">\n<h2>{}</h2>\n",
            escape(&s.id),
            escape(&s.title)
        ));
        for block in &s.blocks {
            match block {
                Block::Paragraph(p) => b.push_str(&format!("<p>{}</p>\n", inline_markdown(p))),
                Block::Figure(stem, caption) => {
                    let svg_path = figures_dir.join(format!("{stem}.svg"));
                    let svg = std::fs::read_to_string(&svg_path)
                        .with_context(|| format!("reading {}", svg_path.display()))?;
                    b.push_str(&figure(
                        &svg,
                        caption,
                        &[
                            ("PNG", &format!("figures/{stem}.png")),
                            ("SVG", &format!("figures/{stem}.svg")),
                        ],
                    ));
                }
                Block::Table(t) => {
                    b.push_str(&t.table.to_html(&t.id));
                    b.push_str(&format!(
                        "<p class=\"note\">{}</p>\n",
                        inline_markdown(&t.note)
                    ));
                }
            }
        }
        b.push_str("</section>\n");
    }
    Ok(page(title, &b))
}
