//! The paper's Tables 2–7 and the drift table, built from sweep records only, and their
//! published counterparts (same shape) for the side-by-side report.
//!
//! A [`Grid`] is a table of numbers with labelled rows and columns; a missing cell (no record,
//! or a row the paper has and we do not) is `None` and prints as "—".

use std::collections::BTreeSet;

use vo_config::Degradation;
use vo_harness::job::{ImageJob, VoJob};
use vo_harness::record::{ImageMeasurement, Record, VoMeasurement};

use super::published as paper;

/// A table of numbers: `rows[i].1[j]` is the cell at row `i`, column `columns[j]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// File stem (`table2_left_keypoints`).
    pub id: String,
    pub title: String,
    /// Header of the row-label column.
    pub corner: String,
    pub columns: Vec<String>,
    pub rows: Vec<(String, Vec<Option<f64>>)>,
    /// Decimals per column (numbers are printed with these, in Markdown and CSV alike).
    pub decimals: Vec<usize>,
    /// Definitions and caveats printed under the table.
    pub notes: Vec<String>,
}

impl Grid {
    pub(crate) fn new(
        id: &str,
        title: &str,
        corner: &str,
        columns: Vec<String>,
        decimals: usize,
    ) -> Self {
        let n = columns.len();
        Self {
            id: id.into(),
            title: title.into(),
            corner: corner.into(),
            columns,
            rows: Vec::new(),
            decimals: vec![decimals; n],
            notes: Vec::new(),
        }
    }

    pub fn cell(&self, row: &str, column: &str) -> Option<f64> {
        let j = self.columns.iter().position(|c| c == column)?;
        let (_, cells) = self.rows.iter().find(|(r, _)| r == row)?;
        cells[j]
    }

    pub(crate) fn format(&self, j: usize, v: Option<f64>) -> Option<String> {
        v.filter(|x| x.is_finite())
            .map(|x| format!("{:.*}", self.decimals.get(j).copied().unwrap_or(2), x))
    }

    pub fn to_markdown(&self) -> String {
        format!("**{}**\n\n{}", self.title, self.to_markdown_body())
    }

    /// The table and its notes, without the title.
    pub fn to_markdown_body(&self) -> String {
        let mut out = String::new();
        out.push_str(&format!(
            "| {} | {} |\n",
            self.corner,
            self.columns.join(" | ")
        ));
        out.push_str(&format!("|---|{}\n", "---:|".repeat(self.columns.len())));
        for (label, cells) in &self.rows {
            let cells: Vec<String> = cells
                .iter()
                .enumerate()
                .map(|(j, v)| self.format(j, *v).unwrap_or_else(|| "—".into()))
                .collect();
            out.push_str(&format!("| {label} | {} |\n", cells.join(" | ")));
        }
        for n in &self.notes {
            out.push_str(&format!("\n{n}\n"));
        }
        out
    }

    pub fn to_csv(&self) -> String {
        let quote = |s: &str| {
            if s.contains([',', '"', '\n']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.to_string()
            }
        };
        let mut out = quote(&self.corner);
        for c in &self.columns {
            out.push(',');
            out.push_str(&quote(c));
        }
        out.push('\n');
        for (label, cells) in &self.rows {
            out.push_str(&quote(label));
            for (j, v) in cells.iter().enumerate() {
                out.push(',');
                out.push_str(&self.format(j, *v).unwrap_or_default());
            }
            out.push('\n');
        }
        out
    }

    /// ours / paper, cell by cell (matched by row and column labels); `None` where either is
    /// missing or the paper's is 0.
    pub fn ratio_to(&self, paper: &Grid) -> Grid {
        let mut g = Grid::new(
            &format!("{}_ratio", self.id),
            &format!("{} — ours / paper", self.title),
            &self.corner,
            self.columns.clone(),
            2,
        );
        for (label, cells) in &self.rows {
            let ratios = self
                .columns
                .iter()
                .zip(cells)
                .map(|(c, ours)| {
                    let p = paper.cell(label, c)?;
                    let o = (*ours)?;
                    (p != 0.0).then(|| o / p)
                })
                .collect();
            g.rows.push((label.clone(), ratios));
        }
        g
    }
}

/// The records of a sweep, split by kind.
pub struct Records<'a> {
    pub image: Vec<(&'a ImageJob, &'a ImageMeasurement)>,
    pub vo: Vec<(&'a VoJob, &'a VoMeasurement)>,
}

impl<'a> Records<'a> {
    pub fn new(records: &'a [Record]) -> Self {
        let mut image = Vec::new();
        let mut vo = Vec::new();
        for r in records {
            match r {
                Record::Image {
                    job, measurement, ..
                } => image.push((job, measurement)),
                // The paper's tables and figures are of whole clean runs; windows and
                // degraded runs are the comparisons' (`super::resolved`).
                Record::Vo {
                    job, measurement, ..
                } if job.window.is_none() && job.degradation.is_none() => {
                    vo.push((job, measurement))
                }
                Record::Vo { .. } => {}
            }
        }
        Self { image, vo }
    }

    /// Row or column labels of the detectors: the paper's five, then any other detector the
    /// records hold (XFeat, external ones), in `DetectorKind` order.
    pub fn detector_labels(&self) -> Vec<String> {
        let mut labels: Vec<String> = paper::DETECTORS.iter().map(|s| s.to_string()).collect();
        let present: std::collections::BTreeSet<vo_config::DetectorKind> = self
            .image
            .iter()
            .map(|(j, _)| j.detector)
            .chain(self.vo.iter().map(|(j, _)| j.detector))
            .filter(|d| !d.in_paper())
            .collect();
        labels.extend(present.into_iter().map(detector_label));
        labels
    }

    /// The back-ends the VO records were made with: the paper's pipeline (`none`) first, then
    /// the others in record order.
    pub fn backends(&self) -> Vec<vo_config::Backend> {
        let mut seen = vec![vo_config::Backend::None];
        for (j, _) in &self.vo {
            if !seen.contains(&j.backend) {
                seen.push(j.backend.clone());
            }
        }
        seen
    }

    /// Scenes in the paper's order first, then the others in record order.
    fn scenes(&self) -> Vec<String> {
        let mut seen: Vec<String> = Vec::new();
        for (j, _) in &self.image {
            if !seen.contains(&j.scene) {
                seen.push(j.scene.clone());
            }
        }
        let mut out: Vec<String> = paper::TABLE2_LEFT_KEYPOINTS
            .iter()
            .map(|(s, _)| s.to_string())
            .filter(|s| seen.contains(s))
            .collect();
        let rest: Vec<String> = seen.into_iter().filter(|s| !out.contains(s)).collect();
        out.extend(rest);
        out
    }

    /// Scenes that have a record matching `pred` (the scenes an experiment ran on).
    fn scenes_where(&self, pred: impl Fn(&ImageJob) -> bool) -> BTreeSet<String> {
        self.image
            .iter()
            .filter(|(j, _)| pred(j))
            .map(|(j, _)| j.scene.clone())
            .collect()
    }

    fn mean_image(
        &self,
        pred: impl Fn(&ImageJob) -> bool,
        value: impl Fn(&ImageMeasurement) -> f64,
    ) -> Option<f64> {
        let v: Vec<f64> = self
            .image
            .iter()
            .filter(|(j, _)| pred(j))
            .map(|(_, m)| value(m))
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }

    /// The mean of a field some records lack: `None` unless every matching record has it (a
    /// mean over part of the scenes would pass for one over all).
    fn mean_image_where_all_have(
        &self,
        pred: impl Fn(&ImageJob) -> bool,
        value: impl Fn(&ImageMeasurement) -> Option<f64>,
    ) -> Option<f64> {
        let v: Vec<f64> = self
            .image
            .iter()
            .filter(|(j, _)| pred(j))
            .map(|(_, m)| value(m))
            .collect::<Option<_>>()?;
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
}

fn is_native_original(j: &ImageJob) -> bool {
    j.resolution == vo_config::Resolution::Native && j.degradation == Degradation::ORIGINAL_LABEL
}

/// The label of a detector's row or column: the paper's name for its five, and for any other
/// detector (XFeat) its name marked as beyond the paper.
pub fn detector_label(d: vo_config::DetectorKind) -> String {
    use vo_config::DetectorKind;
    match d {
        d if d.in_paper() => d.name().to_ascii_uppercase(),
        DetectorKind::Xfeat => format!("XFeat {BEYOND_THE_PAPER}"),
        // external:NAME as it is: the label reads back as the detector (detector_of).
        DetectorKind::External(_) => format!("{} {BEYOND_THE_PAPER}", d.name()),
        d => format!("{} {BEYOND_THE_PAPER}", d.name().to_ascii_uppercase()),
    }
}

/// How a detector the paper did not measure is marked in every table and figure.
pub const BEYOND_THE_PAPER: &str = "(not in the paper)";

fn detector_of(label: &str) -> Option<vo_config::DetectorKind> {
    label.split(" (").next().unwrap_or(label).parse().ok()
}

fn default_descriptor(j: &ImageJob) -> bool {
    j.descriptor == j.detector.default_descriptor()
}

/// Tables 2 and 3: keypoints in the left (right) image per scene × detector, with the mean
/// over the scenes as the last row.
pub fn keypoints_per_scene(records: &Records, right: bool) -> Grid {
    let (id, title) = if right {
        (
            "table3_right_keypoints",
            "Table 3: keypoints detected in the right camera's image",
        )
    } else {
        (
            "table2_left_keypoints",
            "Table 2: keypoints detected in the left camera's image",
        )
    };
    let columns = records.detector_labels();
    let mut g = Grid::new(id, title, "Scene", columns.clone(), 0);
    let value = |m: &ImageMeasurement| {
        if right {
            m.keypoints_right as f64
        } else {
            m.keypoints_left as f64
        }
    };
    let mut sums = vec![(0.0, 0usize); columns.len()];
    for scene in records.scenes() {
        let cells: Vec<Option<f64>> = columns
            .iter()
            .map(|d| {
                let det = detector_of(d)?;
                // Detection does not depend on the descriptor: every descriptor's record of
                // the scene counts the same keypoints.
                records.mean_image(
                    |j| j.scene == scene && j.detector == det && is_native_original(j),
                    value,
                )
            })
            .collect();
        if cells.iter().all(Option::is_none) {
            continue;
        }
        for (s, c) in sums.iter_mut().zip(&cells) {
            if let Some(v) = c {
                s.0 += v;
                s.1 += 1;
            }
        }
        g.rows.push((scene, cells));
    }
    g.rows.push((
        "mean over scenes".into(),
        sums.iter()
            .map(|(s, n)| (*n > 0).then(|| s / *n as f64))
            .collect(),
    ));
    g.notes.push(
        "Native resolution, original images; detectors with the paper's Table 1 parameters.".into(),
    );
    g
}

/// The paper's Table 2 or 3, with its mean over the six scenes.
pub fn paper_keypoints_per_scene(right: bool) -> Grid {
    let (id, table) = if right {
        (
            "table3_right_keypoints_paper",
            &paper::TABLE3_RIGHT_KEYPOINTS,
        )
    } else {
        ("table2_left_keypoints_paper", &paper::TABLE2_LEFT_KEYPOINTS)
    };
    let columns: Vec<String> = paper::DETECTORS.iter().map(|s| s.to_string()).collect();
    let mut g = Grid::new(id, "paper", "Scene", columns, 0);
    for (scene, values) in table.iter() {
        g.rows
            .push((scene.to_string(), values.iter().map(|v| Some(*v)).collect()));
    }
    let n = table.len() as f64;
    g.rows.push((
        "mean over scenes".into(),
        (0..paper::DETECTORS.len())
            .map(|k| Some(table.iter().map(|(_, v)| v[k]).sum::<f64>() / n))
            .collect(),
    ));
    g
}

/// Tables 4 and 5's rows: per detector (its default descriptor), the mean left-image keypoint
/// count of the image jobs `in_column` puts in each column.
fn mean_keypoints_per_detector(
    records: &Records,
    columns: &[String],
    in_column: impl Fn(&ImageJob, &str) -> bool,
) -> Vec<(String, Vec<Option<f64>>)> {
    let mut rows = Vec::new();
    for d in &records.detector_labels() {
        let Some(det) = detector_of(d) else { continue };
        let cells = columns
            .iter()
            .map(|c| {
                records.mean_image(
                    |j| j.detector == det && default_descriptor(j) && in_column(j, c),
                    |m| m.keypoints_left as f64,
                )
            })
            .collect();
        rows.push((d.to_string(), cells));
    }
    rows
}

/// Table 4: left-image keypoints per detector at each of the paper's resolutions.
pub fn keypoints_vs_resolution(records: &Records) -> Grid {
    let columns: Vec<String> = paper::TABLE4_RESOLUTIONS
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut g = Grid::new(
        "table4_keypoints_vs_resolution",
        "Table 4: keypoints detected when the image is resized (left image; width x height, px)",
        "Method",
        columns.clone(),
        0,
    );
    let scenes = records.scenes_where(|j| j.resolution != vo_config::Resolution::Native);
    g.rows = mean_keypoints_per_detector(records, &columns, |j, column| {
        j.degradation == Degradation::ORIGINAL_LABEL && j.resolution.label() == column
    });
    g.notes.push(format!(
        "Scene(s): {}; resized from the native size with the configured interpolation \
         (the aspect ratio changes with the size).",
        scenes.into_iter().collect::<Vec<_>>().join(", ")
    ));
    g
}

pub fn paper_keypoints_vs_resolution() -> Grid {
    paper_detector_rows(
        "table4_paper",
        &paper::TABLE4_RESOLUTIONS,
        &paper::TABLE4_KEYPOINTS,
    )
}

/// A published table with one row per paper detector (Tables 4 and 5).
fn paper_detector_rows(name: &str, columns: &[&str; 6], values: &[[f64; 6]; 5]) -> Grid {
    let columns: Vec<String> = columns.iter().map(|s| s.to_string()).collect();
    let mut g = Grid::new(name, "paper", "Method", columns, 0);
    for (d, row) in paper::DETECTORS.iter().zip(values) {
        g.rows
            .push((d.to_string(), row.iter().map(|v| Some(*v)).collect()));
    }
    g
}

/// Table 5: left-image keypoints per detector in the original and each degraded image.
pub fn keypoints_vs_degradation(records: &Records) -> Grid {
    let columns: Vec<String> = paper::TABLE5_DEGRADATIONS
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut g = Grid::new(
        "table5_keypoints_vs_degradation",
        "Table 5: keypoints detected in the original and the degraded image (left image)",
        "Method",
        columns.clone(),
        0,
    );
    let scenes = records.scenes_where(|j| j.degradation != Degradation::ORIGINAL_LABEL);
    g.rows = mean_keypoints_per_detector(records, &columns, |j, column| {
        j.resolution == vo_config::Resolution::Native
            && j.degradation == column
            && scenes.contains(&j.scene)
    });
    g.notes.push(format!(
        "Scene(s): {}; native resolution.",
        scenes.into_iter().collect::<Vec<_>>().join(", ")
    ));
    g
}

pub fn paper_keypoints_vs_degradation() -> Grid {
    paper_detector_rows(
        "table5_paper",
        &paper::TABLE5_DEGRADATIONS,
        &paper::TABLE5_KEYPOINTS,
    )
}

const TABLE6_COLUMNS: [&str; 7] = [
    "right image",
    "left image",
    "matches",
    "% matched",
    "inliers",
    "outliers",
    "precision",
];

/// Table 6 (and its BRISK twin, the paper's Fig. 10): stereo matching per detector with one
/// descriptor, means over the scenes.
pub fn stereo_matching(records: &Records, descriptor: vo_config::DescriptorKind) -> Grid {
    let columns: Vec<String> = TABLE6_COLUMNS.iter().map(|s| s.to_string()).collect();
    let upper = descriptor.name().to_uppercase();
    let mut g = Grid::new(
        &format!("table6_stereo_matching_{}", descriptor.name()),
        &format!("Table 6: stereo matching with the {upper} descriptor (means over the scenes)"),
        "Method",
        columns,
        0,
    );
    g.decimals[3] = 1;
    g.decimals[6] = 2;
    for d in &records.detector_labels() {
        let Some(det) = detector_of(d) else { continue };
        let pred =
            |j: &ImageJob| j.detector == det && j.descriptor == descriptor && is_native_original(j);
        let mean = |f: &dyn Fn(&ImageMeasurement) -> f64| records.mean_image(pred, f);
        let right = mean(&|m| m.keypoints_right as f64);
        let left = mean(&|m| m.keypoints_left as f64);
        let matches = mean(&|m| m.stereo_matches as f64);
        let inliers = mean(&|m| m.stereo_inliers as f64);
        let outliers = mean(&|m| m.stereo_outliers as f64);
        let percent = match (matches, right) {
            (Some(m), Some(r)) if r > 0.0 => Some(100.0 * m / r),
            _ => None,
        };
        let precision = match (inliers, matches) {
            (Some(i), Some(m)) if m > 0.0 => Some(i / m),
            _ => None,
        };
        g.rows.push((
            d.to_string(),
            vec![right, left, matches, percent, inliers, outliers, precision],
        ));
    }
    g.notes.push(
        "% matched = mean matches / mean right-image keypoints (the paper's numbers follow \
         this: 2257 / 3904 = 57.8 %). A match is an inlier when |y_l − y_r| ≤ 1 px and SAD \
         block matching along the row finds its minimum within 1 px of the keypoint disparity; \
         precision = inliers / matches. The paper does not define its precision column and it \
         does not follow from its other columns (KAZE: 375 inliers of 675 matches, precision \
         1.0), so our precision is not comparable with it."
            .into(),
    );
    g
}

pub fn paper_stereo_matching() -> Grid {
    let columns: Vec<String> = TABLE6_COLUMNS.iter().map(|s| s.to_string()).collect();
    let mut g = Grid::new(
        "table6_paper",
        "paper (ORB descriptor)",
        "Method",
        columns,
        0,
    );
    g.decimals[3] = 1;
    g.decimals[6] = 2;
    for (d, r) in paper::DETECTORS.iter().zip(paper::TABLE6_ORB) {
        g.rows.push((
            d.to_string(),
            vec![
                Some(r.right),
                Some(r.left),
                Some(r.matches),
                Some(r.matched_percent),
                Some(r.inliers),
                Some(r.outliers),
                // Undefined in the paper: not compared.
                None,
            ],
        ));
    }
    g.notes.push(format!(
        "The paper's precision column (undefined there, not compared): {}.",
        paper::DETECTORS
            .iter()
            .zip(paper::TABLE6_ORB)
            .map(|(d, r)| format!("{d} {:.2}", r.precision))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    g
}

/// Table 7's memory rows: the job's own (the detector's), the process it ran in before it, and
/// their sum, the process's peak (what a whole-process figure such as the paper's measures).
pub const TABLE7_MEMORY_OWN: &str = "memory: job's own (MB)";
pub const TABLE7_MEMORY_BASELINE: &str = "memory: process baseline (MB)";
pub const TABLE7_MEMORY_PEAK: &str = "memory: process peak (MB)";

const TABLE7_ROWS: [&str; 11] = [
    "detection time (ms)",
    "keypoints",
    "keypoints / detection ms",
    "matches",
    "matching time (ms)",
    "matches / matching ms",
    "total time (ms)",
    "CPU (%)",
    TABLE7_MEMORY_OWN,
    TABLE7_MEMORY_BASELINE,
    TABLE7_MEMORY_PEAK,
];

/// The jobs Table 7 is built from: ORB descriptor, native resolution, original images (every
/// detector, every scene). `reproduce` measures their memory alone, in a process of their own.
pub fn is_table7_job(j: &ImageJob) -> bool {
    j.descriptor == vo_config::DescriptorKind::Orb && is_native_original(j)
}

/// Table 7: per detector (columns), ORB descriptor, means over the scenes.
pub fn timings(records: &Records) -> Grid {
    let columns = records.detector_labels();
    let mut g = Grid::new(
        "table7_timings",
        "Table 7: detection and matching times with the ORB descriptor (means over the scenes)",
        "",
        columns,
        2,
    );
    let mut rows: Vec<Vec<Option<f64>>> = vec![Vec::new(); TABLE7_ROWS.len()];
    for d in &g.columns {
        let det = detector_of(d);
        let pred = |j: &ImageJob| Some(j.detector) == det && is_table7_job(j);
        let mean = |f: &dyn Fn(&ImageMeasurement) -> f64| records.mean_image(pred, f);
        // The figures measured alone (`isolated_memory`), not the sweep's process-wide peak.
        let memory = |f: &dyn Fn(&vo_harness::isolated::IsolatedMemory) -> f64| {
            records.mean_image_where_all_have(pred, |m| m.isolated_memory.as_ref().map(f))
        };
        let detect = mean(&|m| m.detect_ms);
        let keypoints = mean(&|m| m.keypoints_right as f64);
        let matches = mean(&|m| m.stereo_matches as f64);
        let matching = mean(&|m| m.describe_ms + m.match_ms);
        let per = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) if b > 0.0 => Some(a / b),
            _ => None,
        };
        let total = match (detect, matching) {
            (Some(a), Some(b)) => Some(a + b),
            _ => None,
        };
        let values = [
            detect,
            keypoints,
            per(keypoints, detect),
            matches,
            matching,
            per(matches, matching),
            total,
            // XFeat computes on its own pool's thread, which the measuring thread's CPU time
            // does not include.
            mean(&|m| m.cpu_percent).filter(|_| det != Some(vo_config::DetectorKind::Xfeat)),
            memory(&|i| i.increment_mb),
            memory(&|i| i.baseline_mb),
            memory(&|i| i.peak_mb),
        ];
        for (row, v) in rows.iter_mut().zip(values) {
            row.push(v);
        }
    }
    for (label, cells) in TABLE7_ROWS.iter().zip(rows) {
        g.rows.push((label.to_string(), cells));
    }
    g.notes.push(
        "Per stereo pair: detection time = detection in both images; matching time = ORB \
         description of both images + stereo matching (the paper's total is detection + \
         matching, so description must be in one of them; it does not say which); keypoints = \
         the right image's count (as the paper's, whose Table 7 keypoints equal Table 6's right \
         column). CPU % = thread CPU time / wall time × 100 over the measurement (— for XFeat, \
         which computes on a thread of its own that this does not see). Timings and \
         CPU % were taken in the sweep, with other jobs running unless the records say \
         \"exclusive\". Memory: each of these jobs was run again alone, in a fresh vobench \
         process, so no other job adds to it: it loads the frame and prepares the images, takes \
         its resident size (the process baseline: the program, the libraries loaded, the \
         images), then builds the detector and descriptor, detects, describes and matches the \
         stereo pair; job's own = its peak resident size meanwhile (VmHWM, reset at the \
         baseline) − the baseline (building the detector counts: BRISK precomputes its \
         sampling pattern for every scale and rotation); process peak = baseline + job's own. A memory cell is — when a \
         record lacks these figures (records written before they existed)."
            .into(),
    );
    g
}

pub fn paper_timings() -> Grid {
    let columns: Vec<String> = paper::DETECTORS.iter().map(|s| s.to_string()).collect();
    let mut g = Grid::new("table7_paper", "paper", "", columns, 2);
    let t = &paper::TABLE7;
    let col = |f: &dyn Fn(usize) -> f64| (0..5).map(|k| Some(f(k))).collect::<Vec<_>>();
    let rows = [
        col(&|k| t[k].detection_ms),
        col(&|k| t[k].keypoints),
        col(&|k| paper::TABLE7_KEYPOINTS_PER_MS[k]),
        col(&|k| t[k].matches),
        col(&|k| t[k].matching_ms),
        col(&|k| paper::TABLE7_MATCHES_PER_MS[k]),
        col(&|k| t[k].total_ms),
        col(&|k| t[k].cpu_percent),
        // The paper gives one memory figure per detector, without saying how it measured it.
        vec![None; 5],
        vec![None; 5],
        col(&|k| t[k].memory_mb),
    ];
    for (label, cells) in TABLE7_ROWS.iter().zip(rows) {
        g.rows.push((label.to_string(), cells));
    }
    g.notes.push(
        "The paper's ratio rows are as printed; its matches/time row is not matches / matching \
         time (FAST: 2257 / 11 = 205, printed 354.97). Its one \"Memory Usage (MB)\" row comes \
         without a method; a program's memory read from outside is its process's size, so it \
         stands in our process-peak row (the paper has no baseline / own split)."
            .into(),
    );
    g
}

const DRIFT_COLUMNS: [&str; 9] = [
    "frames",
    "route (m)",
    "final drift D (m)",
    "drift (% of route)",
    "APE SE(3) rmse (m)",
    "KITTI t_rel (%)",
    "KITTI r_rel (deg/100 m)",
    "lost frames",
    "median frame (ms)",
];

/// How a row or series names a back-end after the detector: nothing for the paper's
/// pipeline, ` + window` for the sliding window.
pub fn backend_suffix(backend: &vo_config::Backend) -> String {
    if backend.is_none() {
        String::new()
    } else {
        format!(" + {}", backend.name())
    }
}

/// The drift at the last frame per dataset × detector × back-end (Section 3.2.1), with APE and
/// KITTI errors beside.
pub fn drift(records: &Records) -> Grid {
    let columns: Vec<String> = DRIFT_COLUMNS.iter().map(|s| s.to_string()).collect();
    let mut g = Grid::new(
        "table_drift",
        "Drift at the last frame (Section 3.2.1), with APE and KITTI segment errors",
        "Dataset / method",
        columns,
        2,
    );
    g.decimals[0] = 0;
    g.decimals[1] = 1;
    g.decimals[7] = 0;
    g.decimals[8] = 1;
    let mut datasets: Vec<String> = Vec::new();
    for (j, _) in &records.vo {
        if !datasets.contains(&j.dataset) {
            datasets.push(j.dataset.clone());
        }
    }
    let labels = records.detector_labels();
    let backends = records.backends();
    for ds in &datasets {
        for (d, backend) in labels
            .iter()
            .flat_map(|d| backends.iter().map(move |b| (d, b)))
        {
            let Some((_, m)) = records.vo.iter().find(|(j, _)| {
                &j.dataset == ds
                    && Some(j.detector) == detector_of(d)
                    && j.descriptor == j.detector.default_descriptor()
                    && &j.backend == backend
            }) else {
                continue;
            };
            let a = m.accuracy.as_ref();
            g.rows.push((
                format!("{ds} / {d}{}", backend_suffix(backend)),
                vec![
                    Some(m.frames as f64),
                    a.map(|a| a.gt_path_length_m),
                    a.map(|a| a.final_drift_m),
                    a.filter(|a| a.gt_path_length_m > 0.0)
                        .map(|a| 100.0 * a.final_drift_m / a.gt_path_length_m),
                    a.map(|a| a.ape_se3_rmse_m),
                    a.and_then(|a| a.kitti_t_rel_percent),
                    a.and_then(|a| a.kitti_r_rel_deg_per_100m),
                    Some(m.lost_frames as f64),
                    Some(m.median_frame_ms),
                ],
            ));
        }
    }
    g.notes.push(
        "D(N) = Σ ‖(p_i − p_{i−1}) − (g_i − g_{i−1})‖ over the ground-plane (x, z) positions, \
         unaligned (README, Metrics). KITTI errors need segments of at least 100 m (— when the \
         route is shorter). Default descriptor per detector (ORB for FAST and GFTT)."
            .into(),
    );
    g
}

/// The paper's drift, on its 2299 m route, in the rows of `ours` (matched by detector).
pub fn paper_drift_like(ours: &Grid) -> Grid {
    let mut g = Grid::new(
        "table_drift_paper",
        "paper (2299 m KITTI route)",
        &ours.corner,
        ours.columns.clone(),
        2,
    );
    g.decimals = ours.decimals.clone();
    for (label, _) in &ours.rows {
        let det = label.rsplit(" / ").next().unwrap_or("");
        let cells = match paper::detector_index(det) {
            Some(k) => {
                let mut c = vec![None; ours.columns.len()];
                c[3] = Some(100.0 * paper::DRIFT_FINAL_M[k] / paper::DRIFT_ROUTE_LENGTH_M);
                c
            }
            None => vec![None; ours.columns.len()],
        };
        g.rows.push((label.clone(), cells));
    }
    g.notes.push(format!(
        "The paper's final drift D on its {:.0} m route: {}. Routes differ in length and D \
             grows with the route, so only the drift as a percentage of the route is compared.",
        paper::DRIFT_ROUTE_LENGTH_M,
        paper::DETECTORS
            .iter()
            .zip(paper::DRIFT_FINAL_M)
            .map(|(d, m)| format!("{d} {m:.2} m"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    g
}

/// Every table of the reproduction, ours then the paper's (same shape, for the report).
pub struct TableSet {
    pub pairs: Vec<(Grid, Option<Grid>)>,
    /// The windowed runs' comparisons: which differences are resolved.
    pub resolved: super::resolved::Resolved,
}

pub fn build_all(records: &[Record]) -> TableSet {
    let r = Records::new(records);
    let t2 = keypoints_per_scene(&r, false);
    let t3 = keypoints_per_scene(&r, true);
    let t4 = keypoints_vs_resolution(&r);
    let t5 = keypoints_vs_degradation(&r);
    let t6o = stereo_matching(&r, vo_config::DescriptorKind::Orb);
    let t6b = stereo_matching(&r, vo_config::DescriptorKind::Brisk);
    let t7 = timings(&r);
    let td = drift(&r);
    let tdp = paper_drift_like(&td);
    TableSet {
        pairs: vec![
            (t2, Some(paper_keypoints_per_scene(false))),
            (t3, Some(paper_keypoints_per_scene(true))),
            (t4, Some(paper_keypoints_vs_resolution())),
            (t5, Some(paper_keypoints_vs_degradation())),
            (t6o, Some(paper_stereo_matching())),
            // The paper gives the BRISK-descriptor results only as a figure (Fig. 10).
            (t6b, None),
            (t7, Some(paper_timings())),
            (td, Some(tdp)),
        ],
        resolved: super::resolved::build(records),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use vo_config::{DescriptorKind, DetectorKind, Resolution};
    use vo_harness::isolated::IsolatedMemory;
    use vo_harness::measure::{Timing, VoAccuracy};

    fn image(
        scene: &str,
        detector: DetectorKind,
        descriptor: DescriptorKind,
        resolution: Resolution,
        degradation: &str,
        (left, right, matches, inliers): (usize, usize, usize, usize),
    ) -> Record {
        Record::Image {
            job_id: format!(
                "{scene}{detector}{descriptor}{degradation}{}",
                resolution.label()
            ),
            timing: Timing::Concurrent,
            wall_ms: None,
            own_memory_mb: None,
            job: ImageJob {
                dataset: "kitti".into(),
                scene: scene.into(),
                frame: 0,
                detector,
                descriptor,
                resolution,
                degradation_index: 0,
                degradation: degradation.into(),
                repeat: 0,
            },
            measurement: ImageMeasurement {
                width: 100,
                height: 50,
                keypoints_left: left,
                keypoints_right: right,
                detect_ms: 4.0,
                describe_ms: 1.0,
                match_ms: 3.0,
                external_detector_ms: None,
                described_left: left,
                described_right: right,
                stereo_matches: matches,
                matched_ratio_detected_left: 0.0,
                matched_ratio_detected_right: 0.0,
                matched_ratio_min: 0.0,
                stereo_inliers: inliers,
                stereo_outliers: matches - inliers,
                precision: 0.0,
                repeatability: None,
                correspondences: 0,
                matching_score: None,
                correct_matches: 0,
                cpu_percent: 90.0,
                peak_memory_mb: Some(120.0),
                isolated_memory: None,
            },
        }
    }

    pub(crate) fn vo(dataset: &str, detector: DetectorKind, drift: f64, length: f64) -> Record {
        Record::Vo {
            job_id: format!("vo{dataset}{detector}"),
            timing: Timing::Concurrent,
            wall_ms: None,
            own_memory_mb: None,
            job: VoJob {
                dataset: dataset.into(),
                detector,
                descriptor: detector.default_descriptor(),
                resolution: Resolution::Native,
                repeat: 0,
                trial: 0,
                degradation: None,
                window: None,
                setting: None,
                backend: Default::default(),
            },
            measurement: VoMeasurement {
                width: 100,
                height: 50,
                frames: 3,
                lost_frames: 0,
                mean_keypoints_left: 0.0,
                mean_stereo_matches: 0.0,
                mean_pnp_inliers: 0.0,
                accuracy: Some(VoAccuracy {
                    rpe_translation_mean_m: 0.0,
                    rpe_rotation_mean_deg: 0.0,
                    end_point_error_percent: 0.0,
                    ape_se3_rmse_m: 0.5,
                    kitti_t_rel_percent: None,
                    kitti_r_rel_deg_per_100m: None,
                    final_drift_m: drift,
                    gt_path_length_m: length,
                }),
                median_frame_ms: 10.0,
                cpu_percent: 100.0,
                peak_memory_mb: None,
                frame_timings: Vec::new(),
                series: None,
                seeds: None,
            },
        }
    }

    use DescriptorKind as Ds;
    use DetectorKind as Dk;

    fn records() -> Vec<Record> {
        let n = Resolution::Native;
        vec![
            // "garden" is not a paper scene: it comes after the paper's, in record order.
            image(
                "garden",
                Dk::Fast,
                Ds::Orb,
                n,
                "original",
                (100, 80, 40, 30),
            ),
            image(
                "houses",
                Dk::Fast,
                Ds::Orb,
                n,
                "original",
                (9416 * 2, 200, 100, 50),
            ),
            image(
                "houses",
                Dk::Fast,
                Ds::Brisk,
                n,
                "original",
                (9416 * 2, 200, 90, 60),
            ),
            image(
                "houses",
                Dk::Kaze,
                Ds::Kaze,
                n,
                "original",
                (500, 400, 1, 1),
            ),
            image(
                "houses",
                Dk::Kaze,
                Ds::Orb,
                n,
                "original",
                (500, 400, 300, 200),
            ),
            image("houses", Dk::Fast, Ds::Orb, n, "noisy", (1000, 900, 10, 5)),
            image(
                "houses",
                Dk::Gftt,
                Ds::Orb,
                Resolution::Size {
                    width: 640,
                    height: 480,
                },
                "original",
                (2808, 2000, 5, 5),
            ),
            vo("synthetic", Dk::Gftt, 2.0, 100.0),
        ]
    }

    #[test]
    fn scene_tables_have_the_papers_columns_and_a_mean_row() {
        let recs = records();
        let r = Records::new(&recs);
        let t2 = keypoints_per_scene(&r, false);
        assert_eq!(t2.columns, ["FAST", "GFTT", "ORB", "BRISK", "KAZE"]);
        let labels: Vec<&str> = t2.rows.iter().map(|(l, _)| l.as_str()).collect();
        assert_eq!(labels, ["houses", "garden", "mean over scenes"]);
        // Default descriptor only (KAZE's own), original images at native size only.
        assert_eq!(t2.cell("houses", "FAST"), Some(18832.0));
        assert_eq!(t2.cell("houses", "KAZE"), Some(500.0));
        assert_eq!(t2.cell("houses", "GFTT"), None);
        assert_eq!(
            t2.cell("mean over scenes", "FAST"),
            Some((18832.0 + 100.0) / 2.0)
        );
        let t3 = keypoints_per_scene(&r, true);
        assert_eq!(t3.cell("garden", "FAST"), Some(80.0));

        let paper = paper_keypoints_per_scene(false);
        assert_eq!(paper.rows.len(), 7);
        assert_eq!(paper.cell("houses", "FAST"), Some(9416.0));
        let ratio = t2.ratio_to(&paper);
        assert_eq!(ratio.cell("houses", "FAST"), Some(2.0));
        // A scene the paper does not have, and a detector we did not run: no ratio.
        assert_eq!(ratio.cell("garden", "FAST"), None);
        assert_eq!(ratio.cell("houses", "GFTT"), None);
        let md = t2.to_markdown();
        assert!(md.contains("| houses | 18832 | — | — | — | 500 |"), "{md}");
        assert_eq!(
            t2.to_csv().lines().next(),
            Some("Scene,FAST,GFTT,ORB,BRISK,KAZE")
        );
        assert!(t2.to_csv().contains("houses,18832,,,,500\n"));
    }

    #[test]
    fn resolution_and_degradation_tables_use_their_own_records() {
        let recs = records();
        let r = Records::new(&recs);
        let t4 = keypoints_vs_resolution(&r);
        assert_eq!(t4.columns.len(), 6);
        assert_eq!(t4.cell("GFTT", "640x480"), Some(2808.0));
        assert_eq!(t4.cell("GFTT", "1280x720"), None);
        assert_eq!(
            t4.ratio_to(&paper_keypoints_vs_resolution())
                .cell("GFTT", "640x480"),
            Some(1.0)
        );
        let t5 = keypoints_vs_degradation(&r);
        // Only the scenes with degraded images count: "garden" is not averaged in.
        assert_eq!(t5.cell("FAST", "original"), Some(18832.0));
        assert_eq!(t5.cell("FAST", "noisy"), Some(1000.0));
        assert_eq!(t5.cell("FAST", "blurred"), None);
    }

    #[test]
    fn stereo_matching_ratio_and_precision_follow_their_definitions() {
        let recs = records();
        let r = Records::new(&recs);
        let orb = stereo_matching(&r, DescriptorKind::Orb);
        // FAST with ORB: scenes garden and houses, means right 140, matches 70, inliers 40.
        assert_eq!(orb.cell("FAST", "right image"), Some(140.0));
        assert_eq!(orb.cell("FAST", "matches"), Some(70.0));
        assert_eq!(orb.cell("FAST", "% matched"), Some(50.0));
        assert_eq!(orb.cell("FAST", "precision"), Some(40.0 / 70.0));
        // KAZE keypoints with the ORB descriptor are in the ORB table.
        assert_eq!(orb.cell("KAZE", "matches"), Some(300.0));
        let brisk = stereo_matching(&r, DescriptorKind::Brisk);
        assert_eq!(brisk.cell("FAST", "matches"), Some(90.0));
        assert_eq!(brisk.cell("KAZE", "matches"), None);
        // The paper's precision is undefined: never compared.
        let paper = paper_stereo_matching();
        assert_eq!(paper.cell("FAST", "precision"), None);
        assert_eq!(paper.cell("FAST", "% matched"), Some(57.8));
        let ratio = orb.ratio_to(&paper);
        assert_eq!(ratio.cell("FAST", "precision"), None);
        assert_eq!(ratio.cell("FAST", "matches"), Some(70.0 / 2257.0));
        assert!(paper.notes[0].contains("KAZE 1.00"));
    }

    /// The record with the figures measured alone (baseline, own increment; peak = their sum).
    fn measured_alone(mut r: Record, baseline_mb: f64, increment_mb: f64) -> Record {
        if let Record::Image { measurement, .. } = &mut r {
            measurement.isolated_memory = Some(IsolatedMemory {
                baseline_mb,
                peak_mb: baseline_mb + increment_mb,
                increment_mb,
            });
        }
        r
    }

    #[test]
    fn table7_memory_is_the_jobs_own_increment_measured_alone() {
        let n = Resolution::Native;
        let fast = |scene| image(scene, Dk::Fast, Ds::Orb, n, "original", (10, 10, 5, 5));
        let recs = vec![
            measured_alone(fast("houses"), 30.0, 4.0),
            measured_alone(fast("garden"), 32.0, 8.0),
            // Not a Table 7 job (BRISK descriptor): its figures are not averaged in.
            measured_alone(
                image("houses", Dk::Fast, Ds::Brisk, n, "original", (1, 1, 1, 1)),
                500.0,
                500.0,
            ),
            // ORB: one scene measured alone, one older record without the figures.
            measured_alone(
                image("houses", Dk::Orb, Ds::Orb, n, "original", (1, 1, 1, 1)),
                30.0,
                9.0,
            ),
            image("garden", Dk::Orb, Ds::Orb, n, "original", (1, 1, 1, 1)),
        ];
        let t7 = timings(&Records::new(&recs));
        // The mean increment, not the process-wide peak of the sweep (120 MB in every record).
        assert_eq!(t7.cell(TABLE7_MEMORY_OWN, "FAST"), Some(6.0));
        assert_eq!(t7.cell(TABLE7_MEMORY_BASELINE, "FAST"), Some(31.0));
        assert_eq!(t7.cell(TABLE7_MEMORY_PEAK, "FAST"), Some(37.0));
        // A mean over part of the scenes would pass for all of them: none.
        assert_eq!(t7.cell(TABLE7_MEMORY_OWN, "ORB"), None);
        assert_eq!(t7.cell(TABLE7_MEMORY_OWN, "GFTT"), None);
        assert!(t7
            .to_markdown()
            .contains("| memory: job's own (MB) | 6.00 | — | — |"));
        // The paper's one figure is compared with the whole-process peak only.
        let ratio = t7.ratio_to(&paper_timings());
        assert_eq!(ratio.cell(TABLE7_MEMORY_PEAK, "FAST"), Some(37.0 / 62.0));
        assert_eq!(ratio.cell(TABLE7_MEMORY_OWN, "FAST"), None);
        assert_eq!(ratio.cell(TABLE7_MEMORY_BASELINE, "FAST"), None);
    }

    #[test]
    fn timing_and_drift_tables() {
        let recs = records();
        let r = Records::new(&recs);
        let t7 = timings(&r);
        assert_eq!(t7.rows.len(), 11);
        assert_eq!(t7.cell("detection time (ms)", "FAST"), Some(4.0));
        assert_eq!(t7.cell("matching time (ms)", "FAST"), Some(4.0));
        assert_eq!(t7.cell("total time (ms)", "FAST"), Some(8.0));
        assert_eq!(
            t7.cell("keypoints / detection ms", "FAST"),
            Some(140.0 / 4.0)
        );
        // Records without the figures measured alone: no memory, not the sweep's peak.
        assert_eq!(t7.cell(TABLE7_MEMORY_OWN, "FAST"), None);
        let p7 = paper_timings();
        assert_eq!(p7.cell("total time (ms)", "KAZE"), Some(432.05));
        assert_eq!(p7.cell(TABLE7_MEMORY_PEAK, "KAZE"), Some(210.0));

        let d = drift(&r);
        assert_eq!(d.rows.len(), 1);
        assert_eq!(d.rows[0].0, "synthetic / GFTT");
        assert_eq!(d.cell("synthetic / GFTT", "drift (% of route)"), Some(2.0));
        let p = paper_drift_like(&d);
        let pct = 100.0 * 75.66 / 2299.0;
        assert_eq!(p.cell("synthetic / GFTT", "drift (% of route)"), Some(pct));
        // Only the percentage is compared: the routes differ.
        let ratio = d.ratio_to(&p);
        assert_eq!(
            ratio.cell("synthetic / GFTT", "drift (% of route)"),
            Some(2.0 / pct)
        );
        assert_eq!(ratio.cell("synthetic / GFTT", "final drift D (m)"), None);
    }

    #[test]
    fn the_drift_table_has_a_row_per_back_end_the_records_hold() {
        let mut recs = vec![vo("synthetic", Dk::Gftt, 20.0, 1000.0)];
        let mut windowed = vo("synthetic", Dk::Gftt, 10.0, 1000.0);
        if let Record::Vo { job, .. } = &mut windowed {
            job.backend = vo_config::Backend::Window(Default::default());
        }
        recs.push(windowed);
        let d = drift(&Records::new(&recs));
        let rows: Vec<&str> = d.rows.iter().map(|r| r.0.as_str()).collect();
        assert_eq!(rows, ["synthetic / GFTT", "synthetic / GFTT + window"]);
        assert_eq!(d.cell("synthetic / GFTT", "drift (% of route)"), Some(2.0));
        assert_eq!(
            d.cell("synthetic / GFTT + window", "drift (% of route)"),
            Some(1.0)
        );
    }

    #[test]
    fn build_all_pairs_every_table_with_the_paper_except_brisk() {
        let set = build_all(&records());
        let ids: Vec<&str> = set.pairs.iter().map(|(g, _)| g.id.as_str()).collect();
        assert_eq!(ids.len(), 8);
        for (g, p) in &set.pairs {
            assert_eq!(
                p.is_none(),
                g.id == "table6_stereo_matching_brisk",
                "{}",
                g.id
            );
        }
    }
}
