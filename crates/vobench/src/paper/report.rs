//! `report.md`: every table beside the paper's, the ratios, the machine and data, and a short
//! reading of the differences (its figures computed from the tables, so it stays true when the
//! pipeline's numbers change).

use super::published as paper;
use super::tables::{
    Grid, TableSet, TABLE7_MEMORY_BASELINE, TABLE7_MEMORY_OWN, TABLE7_MEMORY_PEAK,
};

/// What the run ran on.
pub struct RunContext {
    pub cpu: String,
    pub cores: usize,
    pub opencv: String,
    pub commit: String,
    /// One line per dataset.
    pub data: Vec<String>,
    pub timing: String,
    /// How Table 7's memory rows were measured.
    pub memory: String,
    pub command: String,
    /// The figures (stems relative to the output folder, captions) and the overlays.
    pub figures: Vec<(String, String)>,
    /// The figures the records gave no data for (stems, why).
    pub skipped_figures: Vec<(String, String)>,
    pub overlays: Vec<super::overlay::OverlayFile>,
}

/// min … max of the finite ratios of a row set, as "a–b×".
fn ratio_range(ratio: &Grid, rows: &[&str], columns: &[&str]) -> Option<String> {
    let v: Vec<f64> = ratio
        .rows
        .iter()
        .filter(|(r, _)| rows.is_empty() || rows.contains(&r.as_str()))
        .flat_map(|(_, cells)| {
            cells
                .iter()
                .zip(&ratio.columns)
                .filter(|(_, c)| columns.is_empty() || columns.contains(&c.as_str()))
                .filter_map(|(v, _)| *v)
        })
        .filter(|v| v.is_finite())
        .collect();
    if v.is_empty() {
        return None;
    }
    let lo = v.iter().cloned().fold(f64::MAX, f64::min);
    let hi = v.iter().cloned().fold(f64::MIN, f64::max);
    Some(format!("{lo:.2}–{hi:.2}×"))
}

fn find<'a>(tables: &'a TableSet, id: &str) -> Option<&'a (Grid, Option<Grid>)> {
    tables.pairs.iter().find(|(g, _)| g.id == id)
}

/// min–max of a row's cells ("62–210"), with `decimals`; one number when they print alike.
fn row_range(g: &Grid, row: &str, decimals: usize) -> Option<String> {
    let v: Vec<f64> = g
        .columns
        .iter()
        .filter_map(|c| g.cell(row, c))
        .filter(|v| v.is_finite())
        .collect();
    let lo = v.iter().cloned().reduce(f64::min)?;
    let hi = v.iter().cloned().reduce(f64::max)?;
    let (lo, hi) = (format!("{lo:.decimals$}"), format!("{hi:.decimals$}"));
    Some(if lo == hi { lo } else { format!("{lo}–{hi}") })
}

/// Table 7's memory: ours per detector (own + baseline = peak) beside the paper's figure.
fn memory_reading(tables: &TableSet) -> String {
    let Some((ours, theirs)) = find(tables, "table7_timings") else {
        return String::new();
    };
    let per_detector: Vec<String> = ours
        .columns
        .iter()
        .filter_map(|d| {
            let own = ours.cell(TABLE7_MEMORY_OWN, d)?;
            let baseline = ours.cell(TABLE7_MEMORY_BASELINE, d)?;
            let peak = ours.cell(TABLE7_MEMORY_PEAK, d)?;
            let published = theirs
                .as_ref()
                .and_then(|p| p.cell(TABLE7_MEMORY_PEAK, d))
                .map(|p| format!(", paper {p:.0}"))
                .unwrap_or_default();
            Some(format!(
                "{d} {own:.1} own + {baseline:.1} baseline = {peak:.1}{published}"
            ))
        })
        .collect();
    let published = theirs
        .as_ref()
        .and_then(|p| row_range(p, TABLE7_MEMORY_PEAK, 0))
        .unwrap_or_else(|| "—".into());
    if per_detector.is_empty() {
        return format!(
            " Memory: no record has the figures measured alone (records older than them), so \
             the memory rows are empty; the paper's are {published} MB."
        );
    }
    let ratio = theirs
        .as_ref()
        .and_then(|p| ratio_range(&ours.ratio_to(p), &[TABLE7_MEMORY_PEAK], &[]))
        .unwrap_or_else(|| "—".into());
    format!(
        " Memory: each Table 7 job was run again alone, in a fresh vobench process, so the \
         jobs the sweep runs beside it do not count. The memory row is the job's own (that \
         process's peak while it builds the detector, detects, describes and matches, minus \
         its resident size just before), {own} MB; the process baseline (program, libraries, \
         frame and images) is {baseline} MB; per detector, in MB: {}. The paper's {published} MB come without a method; read as \
         whole-process sizes of its program they compare with our process peak (ours / paper \
         {ratio}); they include that program's own baseline, which the paper does not give, \
         so its detectors' own memory cannot be set against ours.",
        per_detector.join("; "),
        own = row_range(ours, TABLE7_MEMORY_OWN, 1).unwrap_or_else(|| "—".into()),
        baseline = row_range(ours, TABLE7_MEMORY_BASELINE, 1).unwrap_or_else(|| "—".into()),
    )
}

/// The heading of the comparisons' section.
pub const RESOLVED_TITLE: &str = "Which differences are resolved: detectors over windows";

/// The words before the comparisons' tables.
pub fn resolved_intro(r: &super::resolved::Resolved) -> String {
    format!(
        "The tables above are one run per detector and cannot say which differences are real. \
         Here the same routes, cut into non-overlapping windows, are the units every detector \
         ran on (a paired design), with trials nested inside them. Each comparison is also in \
         `tables/` as Markdown and JSON (`resolved_<metric>`).{}",
        r.skipped
            .iter()
            .map(|(m, why)| format!(" {}: not compared, {why}.", m.name()))
            .collect::<String>()
    )
}

/// The comparisons as report.md's section.
fn resolved_markdown(r: &super::resolved::Resolved) -> String {
    use crate::comparison as compare;
    let mut md = format!("\n## {RESOLVED_TITLE}\n\n{}\n", resolved_intro(r));
    for c in &r.comparisons {
        md.push_str(&format!(
            "\n### {}: lower is better\n\n{}\n{}\n{}\n\n{}\n{}\n",
            c.caption,
            compare::units_line(c),
            compare::ranking_table(c).to_markdown(),
            compare::method_note(c),
            compare::pairs_table(c).to_markdown(),
            compare::resolved_summary(c)
        ));
    }
    md
}

/// The report's title, in report.md and report.html alike.
pub const TITLE: &str = "Reproduction of Budzan et al., Sensors 2025 (25, 6129): keypoint \
                         detectors for stereo visual odometry";

/// The reading of the differences, one Markdown list item each.
pub(crate) fn reading(tables: &TableSet) -> Vec<String> {
    let mut out = Vec::new();
    let range = |id: &str, rows: &[&str], cols: &[&str]| {
        find(tables, id)
            .and_then(|(ours, p)| p.as_ref().map(|p| ours.ratio_to(p)))
            .and_then(|r| ratio_range(&r, rows, cols))
            .unwrap_or_else(|| "—".into())
    };
    let (labelled, ours_total) = find(tables, "table2_left_keypoints")
        .map(|(g, _)| {
            let scenes: Vec<&String> = g
                .rows
                .iter()
                .map(|(r, _)| r)
                .filter(|r| r.as_str() != "mean over scenes")
                .collect();
            let labelled = scenes
                .iter()
                .filter(|r| {
                    paper::TABLE2_LEFT_KEYPOINTS
                        .iter()
                        .any(|(p, _)| *p == r.as_str())
                })
                .count();
            (labelled, scenes.len())
        })
        .unwrap_or((0, 0));
    out.push(format!(
        "- **Scene counts (Tables 2–3).** Over the scenes we have, our left-image counts are {} \
         the paper's (mean row: {}). The scenes are not the same frames: the paper gives no \
         frame numbers. {labelled} of our {ours_total} scenes carry one of the paper's six \
         labels, and that labelling is ours (the carried excerpt is one residential street; \
         with `--kitti` the scenes are evenly spaced frames named by number); the mean rows \
         average different scene sets. Same detectors and Table 1 parameters, so the ratios \
         say how alike the images are as much as how alike the implementations are.",
        range("table2_left_keypoints", &[], &[]),
        range("table2_left_keypoints", &["mean over scenes"], &[]),
    ));
    // Rows whose counts never rise as the image shrinks (the columns go from large to small).
    let falling = |g: &Grid| {
        let rows: Vec<&Vec<Option<f64>>> = g
            .rows
            .iter()
            .map(|(_, c)| c)
            .filter(|c| c.iter().filter(|v| v.is_some()).count() >= 2)
            .collect();
        let ok = rows
            .iter()
            .filter(|c| {
                let v: Vec<f64> = c.iter().flatten().copied().collect();
                v.windows(2).all(|w| w[1] <= w[0])
            })
            .count();
        (ok, rows.len())
    };
    let (ours_falling, ours_rows) = find(tables, "table4_keypoints_vs_resolution")
        .map(|(g, _)| falling(g))
        .unwrap_or((0, 0));
    out.push(format!(
        "- **Resolution (Table 4).** Ours / paper: {}. The paper resized its own images \
         (Section 3.1.2 says so), we resize a KITTI frame (upsampled to the larger sizes, with \
         a changed aspect ratio), so only the trend is comparable: our counts fall \
         monotonically with the size for {ours_falling} of {ours_rows} detectors (the paper's: \
         5 of 5).",
        range("table4_keypoints_vs_resolution", &[], &[]),
    ));
    // Each degradation's count relative to the original, ours and the paper's.
    let relative = |g: &Grid, column: &str| -> String {
        g.rows
            .iter()
            .filter_map(|(d, _)| {
                let o = g.cell(d, "original")?;
                let v = g.cell(d, column)?;
                (o > 0.0).then(|| format!("{d} {:.2}", v / o))
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some((ours, Some(theirs))) = find(tables, "table5_keypoints_vs_degradation") {
        out.push(format!(
            "- **Degradations (Table 5).** Ours / paper: {}. The paper's image is its own and \
             much larger (145 k FAST keypoints in the original), and it gives no blur, \
             distortion or contrast parameters (ours are in `bench-configs/paper.json`: σ = 3 px \
             blur, k1 = 0.2, k2 = 0.05 barrel, contrast gain 1.5 / 0.5 about the mean), so \
             compare each detector's count relative to its original: noisy / original, ours \
             {}; paper {}. Blurred / original, ours {}; paper {}. Our GFTT and ORB counts \
             stop at Table 1's caps (GFTT maxCorners = {}, ORB nfeatures = {}), whereas the \
             paper's Tables 4–5 report up to 293 581 GFTT and 179 624 ORB keypoints: those \
             experiments cannot have used its own Table 1 caps.",
            range("table5_keypoints_vs_degradation", &[], &[]),
            relative(ours, "noisy"),
            relative(theirs, "noisy"),
            relative(ours, "blurred"),
            relative(theirs, "blurred"),
            vo_config::PAPER_GFTT_MAX_CORNERS,
            vo_config::PAPER_ORB_NFEATURES,
        ));
    }
    out.push(format!(
        "- **Stereo matching (Table 6).** Matches / paper: {}; % matched / paper: {}. Our \
         matcher is the odometry's (epipolar band, ratio test, left–right check), which is \
         stricter than plain kNN matching. The paper's precision column is undefined there and \
         does not follow from its inliers and matches (KAZE: 375 / 675 with precision 1.0), so \
         we print our own defined precision and do not compare it.",
        range("table6_stereo_matching_orb", &[], &["matches"]),
        range("table6_stereo_matching_orb", &[], &["% matched"]),
    ));
    out.push(format!(
        "- **Timings (Table 7).** Detection time / paper: {}; total / paper: {}. Different \
         hardware (paper: {}), OpenCV version and load: our sweep timed jobs while others ran on \
         the other core unless the records say exclusive.{}",
        range("table7_timings", &["detection time (ms)"], &[]),
        range("table7_timings", &["total time (ms)"], &[]),
        paper::MACHINE,
        memory_reading(tables),
    ));
    out.push(format!(
        "- **Drift.** Drift as a percentage of the route, ours / paper: {}. The paper's route is \
         2299 m of KITTI with GPS ground truth; ours are the routes in the drift table (without \
         `--kitti`, a short synthetic route with exact ground truth and the carried KITTI \
         frames), so the percentage, not the metres, is the comparable figure; a full KITTI \
         sequence (`--kitti ROOT --sequence NN`) gives the long-route figure.",
        range("table_drift", &[], &["drift (% of route)"]),
    ));
    out.push(super::resolved::reading(&tables.resolved));
    out
}

pub fn render(tables: &TableSet, ctx: &RunContext) -> String {
    let mut md = String::new();
    md.push_str(&format!("# {TITLE}\n\n"));
    md.push_str(&format!("Produced by `{}`.\n\n", ctx.command));
    md.push_str("## Machine and data\n\n");
    md.push_str(&format!(
        "- CPU: {} ({} cores available); OpenCV {}, one OpenCV thread per worker; commit {}.\n",
        ctx.cpu, ctx.cores, ctx.opencv, ctx.commit
    ));
    md.push_str(&format!("- Timings: {}.\n", ctx.timing));
    md.push_str(&format!("- Memory (Table 7): {}.\n", ctx.memory));
    md.push_str(&format!("- The paper's machine: {}.\n", paper::MACHINE));
    for d in &ctx.data {
        md.push_str(&format!("- Data: {d}\n"));
    }
    md.push_str("\n## Reading\n\n");
    for r in reading(tables) {
        md.push_str(&r);
        md.push('\n');
    }
    md.push_str(
        "\nEach table below is ours, then the paper's in the same shape, then ours / paper \
         cell by cell (— where either is missing). The same tables are in `tables/` as \
         Markdown and CSV.\n",
    );
    for (ours, theirs) in &tables.pairs {
        md.push_str(&format!("\n## {}\n\n", ours.title));
        md.push_str(&ours.to_markdown_body());
        match theirs {
            Some(p) => {
                md.push('\n');
                md.push_str(&p.to_markdown());
                md.push('\n');
                md.push_str(&ours.ratio_to(p).to_markdown());
            }
            None => md.push_str(
                "\nThe paper gives these numbers only as a figure (Fig. 10), not as a table: \
                 nothing to compare cell by cell.\n",
            ),
        }
    }
    md.push_str(&resolved_markdown(&tables.resolved));
    md.push_str("\n## Figures\n\n");
    for (f, caption) in &ctx.figures {
        md.push_str(&format!("- [{f}]({f}.png) ([SVG]({f}.svg)): {caption}\n"));
    }
    for (stem, why) in &ctx.skipped_figures {
        md.push_str(&format!("- {stem}: not drawn, {why}.\n"));
    }
    md.push_str("\n## Keypoint overlays\n\n");
    for o in &ctx.overlays {
        md.push_str(&format!(
            "- [overlays/{f}](overlays/{f}): {c}\n",
            f = o.file,
            c = o.caption
        ));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper::tables::{paper_timings, Records};
    use vo_harness::sweep::Record;

    fn table7(records: &[Record]) -> TableSet {
        let t7 = super::super::tables::timings(&Records::new(records));
        TableSet {
            pairs: vec![(t7, Some(paper_timings()))],
            resolved: Default::default(),
        }
    }

    #[test]
    fn the_memory_reading_gives_own_baseline_and_peak_beside_the_papers_figure() {
        let text = r#"{"type":"image","job_id":"a","timing":"concurrent","job":{"dataset":"kitti",
            "scene":"houses","frame":0,"detector":"fast","descriptor":"orb","resolution":"native",
            "degradation_index":0,"degradation":"original","repeat":0},"measurement":{"width":10,
            "height":5,"keypoints_left":1,"keypoints_right":1,"detect_ms":1.0,"describe_ms":1.0,
            "match_ms":1.0,"described_left":1,"described_right":1,"stereo_matches":1,
            "matched_ratio_detected_left":1.0,"matched_ratio_detected_right":1.0,
            "matched_ratio_min":1.0,"stereo_inliers":1,"stereo_outliers":0,"precision":1.0,
            "repeatability":null,"correspondences":0,"matching_score":null,"correct_matches":0,
            "cpu_percent":50.0,"peak_memory_mb":400.0}}"#;
        let old: Record = serde_json::from_str(text).unwrap();
        let reading = memory_reading(&table7(std::slice::from_ref(&old)));
        assert!(reading.contains("no record has the figures"), "{reading}");
        assert!(reading.contains("62–210 MB"), "{reading}");
        assert!(!reading.contains("400"), "{reading}");

        let mut new = old;
        if let Record::Image { measurement, .. } = &mut new {
            measurement.isolated_memory = Some(vo_harness::isolated::IsolatedMemory {
                baseline_mb: 30.0,
                peak_mb: 34.5,
                increment_mb: 4.5,
            });
        }
        let reading = memory_reading(&table7(&[new]));
        assert!(
            reading.contains("FAST 4.5 own + 30.0 baseline = 34.5, paper 62"),
            "{reading}"
        );
        assert!(
            reading.contains(
                "the process baseline (program, libraries, frame and images) is 30.0 MB;"
            ),
            "{reading}"
        );
        let ratio = format!("{:.2}–{:.2}×", 34.5 / 62.0, 34.5 / 62.0);
        assert!(reading.contains(&ratio), "{reading}");
        assert!(!reading.contains("400"), "{reading}");
    }
}
