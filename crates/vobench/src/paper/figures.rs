//! The paper's figures from the sweep records, in vo-plot's one style: each detector in its
//! own colour and marker, the ground truth black and dashed, titles naming the data.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use vo_config::Degradation;
use vo_harness::record::Record;
use vo_plot::trajectory::{self, Track};
use vo_plot::{BarChart, Chart, Figure, Scale};

use super::published as paper;
use super::tables::{self, Grid, Records, TableSet};

/// A written figure: its stem (`<stem>.png` and `<stem>.svg` exist) and its caption.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureFile {
    pub stem: PathBuf,
    pub caption: String,
}

/// A figure the records give no data for (its experiment is not in the configuration): its
/// stem and why it was not drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct SkippedFigure {
    pub stem: String,
    pub reason: String,
}

/// The figures written, in report order, and those the records gave no data for.
#[derive(Debug, Default)]
pub struct Figures {
    pub written: Vec<FigureFile>,
    pub skipped: Vec<SkippedFigure>,
}

/// A table with at least one measured cell.
fn has_cells(grid: &Grid) -> bool {
    grid.rows
        .iter()
        .any(|(_, cells)| cells.iter().any(Option::is_some))
}

/// What each dataset is, for titles ("KITTI 06, frames 0–10"), by dataset name.
pub type DataTitles = BTreeMap<String, String>;

fn data_title(titles: &DataTitles, dataset: &str) -> String {
    titles
        .get(dataset)
        .cloned()
        .unwrap_or_else(|| dataset.to_string())
}

/// The detectors of the records in table order (the paper's five first, others by name).
fn detector_order(names: impl IntoIterator<Item = String>) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for n in names {
        if !v.iter().any(|x| x.eq_ignore_ascii_case(&n)) {
            v.push(n);
        }
    }
    let rank = |n: &String| {
        paper::DETECTORS
            .iter()
            .position(|d| d.eq_ignore_ascii_case(n))
            .unwrap_or(paper::DETECTORS.len())
    };
    v.sort_by(|a, b| rank(a).cmp(&rank(b)).then_with(|| a.cmp(b)));
    v
}

fn pixels(label: &str) -> Option<f64> {
    let (w, h) = label.split_once('x')?;
    Some(w.parse::<f64>().ok()? * h.parse::<f64>().ok()?)
}

/// Where the image experiments of a table ran: "KITTI 06, straight road (frame 0)".
fn scene_title(
    records: &Records,
    titles: &DataTitles,
    pred: impl Fn(&vo_harness::measure::ImageJob) -> bool,
) -> String {
    let mut places: Vec<String> = Vec::new();
    for (j, _) in records.image.iter().filter(|(j, _)| pred(j)) {
        let p = format!(
            "{}, {} (frame {})",
            data_title(titles, &j.dataset),
            j.scene,
            j.frame
        );
        if !places.contains(&p) {
            places.push(p);
        }
    }
    if places.is_empty() {
        "no records".into()
    } else {
        places.join("; ")
    }
}

/// Fig. 5: keypoints per detector over the resolutions, as labels in pixel order (smallest
/// first); a log axis when the counts span more than 10×.
fn keypoints_vs_resolution(t4: &Grid, subtitle: &str) -> Chart {
    let mut order: Vec<(usize, f64)> = t4
        .columns
        .iter()
        .enumerate()
        // Sizes no detector was measured at are left out, as they would be empty labels.
        .filter(|(i, _)| t4.rows.iter().any(|(_, cells)| cells[*i].is_some()))
        .filter_map(|(i, c)| Some((i, pixels(c)?)))
        .collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1));
    let labels: Vec<String> = order.iter().map(|(i, _)| t4.columns[*i].clone()).collect();
    let mut chart = Chart::new(
        format!("Fig. 5: keypoints vs image resolution\n{subtitle}"),
        "image size (width x height, px)",
        "keypoints in the left image (count)",
    )
    .categories(labels)
    .y_scale(Scale::Auto)
    .y_integer();
    for (label, cells) in &t4.rows {
        let points: Vec<(f64, f64)> = order
            .iter()
            .enumerate()
            .filter_map(|(k, (i, _))| Some((k as f64, cells[*i]?)))
            .collect();
        if !points.is_empty() {
            chart = chart.detector(label, label.clone(), points);
        }
    }
    chart
}

/// Grouped bars: the grid's columns as groups, its rows (detectors) as bars.
fn bars_by_columns(grid: &Grid, title: String, what: &str, y_label: &str) -> BarChart {
    let mut chart = BarChart::new(title, what, y_label, grid.columns.clone())
        .y_scale(Scale::Auto)
        .y_integer();
    for (label, cells) in &grid.rows {
        if cells.iter().any(|v| v.is_some()) {
            chart = chart.detector(label, label.clone(), cells.clone());
        }
    }
    chart
}

/// Writes every figure the records give data for into `dir`; returns them in report order,
/// with the figures that were not drawn and why (a configuration without a Table 4 experiment
/// has no Fig. 5 to draw).
pub fn write_all(
    records: &[Record],
    tables: &TableSet,
    titles: &DataTitles,
    dir: &Path,
) -> anyhow::Result<Figures> {
    std::fs::create_dir_all(dir)?;
    let mut figures: Vec<(String, Figure, String)> = Vec::new();
    let mut skipped: Vec<SkippedFigure> = Vec::new();
    let mut skip = |stem: &str, reason: String| {
        skipped.push(SkippedFigure {
            stem: stem.into(),
            reason,
        })
    };
    let find = |id: &str| tables.pairs.iter().map(|(g, _)| g).find(|g| g.id == id);
    let r = Records::new(records);

    match find("table4_keypoints_vs_resolution").filter(|t4| has_cells(t4)) {
        None => skip(
            "fig05_keypoints_vs_resolution",
            "no Table 4 measurements: no experiment measures resized images".into(),
        ),
        Some(t4) => {
            let place = scene_title(&r, titles, |j| {
                j.resolution != vo_config::Resolution::Native
            });
            let chart = keypoints_vs_resolution(t4, &place);
            let log = if chart.y_is_log() {
                " Log count axis: the counts span more than 10×."
            } else {
                ""
            };
            figures.push((
                "fig05_keypoints_vs_resolution".into(),
                chart.into(),
                format!(
                "Keypoints per detector at each Table 4 size, smallest image first (Table 4 in \
                 numbers).{log}"
            ),
            ));
        }
    }
    match find("table5_keypoints_vs_degradation").filter(|t5| has_cells(t5)) {
        None => skip(
            "fig08_keypoints_vs_degradation",
            "no Table 5 measurements: no experiment measures degraded images".into(),
        ),
        Some(t5) => {
            let place = scene_title(&r, titles, |j| j.degradation != Degradation::ORIGINAL_LABEL);
            let bars = bars_by_columns(
                t5,
                format!("Fig. 8: keypoints in the original and the degraded images\n{place}"),
                "image",
                "keypoints in the left image (count)",
            );
            let log = if bars.y_is_log() {
                " Log count axis."
            } else {
                ""
            };
            figures.push((
                "fig08_keypoints_vs_degradation".into(),
                bars.into(),
                format!(
                "Keypoints per detector in the original image and each degradation (Table 5).{log}"
            ),
            ));
        }
    }
    for (id, stem, fig, descriptor) in [
        (
            "table6_stereo_matching_orb",
            "fig09_matches_per_scene_orb",
            "Fig. 9: stereo matches per scene, ORB descriptor",
            vo_config::DescriptorKind::Orb,
        ),
        (
            "table6_stereo_matching_brisk",
            "fig10_matches_per_scene_brisk",
            "Fig. 10: stereo matches per scene, BRISK descriptor",
            vo_config::DescriptorKind::Brisk,
        ),
    ] {
        let descriptor_name = descriptor.to_string().to_uppercase();
        if find(id).is_none()
            || !r
                .image
                .iter()
                .any(|(j, _)| in_matches_per_scene(j, descriptor))
        {
            skip(
                stem,
                format!(
                    "no Table 6 measurements with the {descriptor_name} descriptor at the native \
                     size on original images"
                ),
            );
        } else {
            let bars = matches_per_scene(&r, titles, descriptor, fig);
            let log = if bars.y_is_log() {
                " Log count axis."
            } else {
                ""
            };
            figures.push((
                stem.into(),
                bars.into(),
                format!(
                    "Stereo matches per scene and detector with the {descriptor_name} \
                     descriptor, native size, original images (Table 6).{log}"
                ),
            ));
        }
    }

    let mut datasets: Vec<String> = Vec::new();
    for (j, _) in &r.vo {
        if !datasets.contains(&j.dataset) {
            datasets.push(j.dataset.clone());
        }
    }
    if datasets.is_empty() {
        skip(
            "fig11_trajectories … fig15_frame_time",
            "no VO run: no experiment runs the odometry (`\"vo\": true`)".into(),
        );
    }
    for ds in &datasets {
        let place = data_title(titles, ds);
        let detectors = detector_order(
            r.vo.iter()
                .filter(|(j, _)| &j.dataset == ds)
                .map(|(j, _)| tables::detector_label(j.detector)),
        );
        // (legend, detector, whether a back-end ran behind it, run): each detector's run of
        // the paper's pipeline, then its run with each other back-end, drawn dashed beside it.
        let backends = r.backends();
        let runs: Vec<_> = detectors
            .iter()
            .flat_map(|d| backends.iter().map(move |b| (d, b)))
            .filter_map(|(d, b)| {
                r.vo.iter()
                    .find(|(j, _)| {
                        &j.dataset == ds
                            && tables::detector_label(j.detector) == *d
                            && j.descriptor == j.detector.default_descriptor()
                            && &j.backend == b
                    })
                    .map(|(_, m)| {
                        let legend = format!("{d}{}", tables::backend_suffix(b));
                        (legend, d.clone(), !b.is_none(), *m)
                    })
            })
            .collect();
        let with_series: Vec<_> = runs
            .iter()
            .filter_map(|(legend, d, behind, m)| m.series.as_ref().map(|s| (legend, d, *behind, s)))
            .collect();
        if let Some((_, _, _, first)) = with_series.first() {
            let xz = |v: &[[f64; 2]]| v.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
            let gt = xz(&first.ground_truth_xz_m);
            let tracks: Vec<Track> = with_series
                .iter()
                .map(|(legend, d, _, s)| Track {
                    detector: Some(d.to_lowercase()),
                    name: legend.to_string(),
                    points: xz(&s.estimate_xz_m),
                })
                .collect();
            let plane = ("x (m)", "z (m)");
            figures.push((
                format!("fig11_trajectories_{ds}"),
                trajectory::overview_and_zoom(
                    &format!(
                        "Fig. 11: estimated trajectories vs ground truth (x–z plane, from above)\n{place}"
                    ),
                    plane,
                    &gt,
                    &tracks,
                ),
                "Camera-0 positions in the x–z plane at equal aspect, unaligned as in the paper; \
                 right: a zoom on the largest deviation of any detector (outlined on the left)."
                    .into(),
            ));
            figures.push((
                format!("fig11_trajectories_per_detector_{ds}"),
                trajectory::small_multiples(
                    &format!("Fig. 11 per detector: each estimate vs ground truth\n{place}"),
                    plane,
                    &gt,
                    &tracks,
                ),
                "One panel per detector against the ground truth, all at the same scale, for \
                 where the estimates overlap."
                    .into(),
            ));
            let per_frame =
                |title: String, y: &str, f: &dyn Fn(&vo_harness::measure::VoSeries) -> Vec<f64>| {
                    let mut chart = Chart::new(title, "frame", y).x_integer();
                    for (legend, d, behind, s) in &with_series {
                        let v = f(s);
                        let mut style = vo_plot::SeriesStyle::detector(d);
                        if *behind {
                            style.dash = Some(vo_plot::Dash::Dashed);
                        }
                        chart = chart.series(
                            legend.as_str(),
                            v.iter().enumerate().map(|(i, y)| (i as f64, *y)).collect(),
                            style,
                        );
                    }
                    chart
                };
            figures.push((
                format!("fig12_drift_{ds}"),
                per_frame(
                    format!("Fig. 12: drift D vs frame\n{place}"),
                    "drift D (m)",
                    &|s| s.drift_m.clone(),
                )
                .into(),
                "The paper's drift D(N) at each frame, per detector.".into(),
            ));
            figures.push((
                format!("fig13_drift_change_{ds}"),
                per_frame(
                    format!("Fig. 13: drift change per frame\n{place}"),
                    "D(i) − D(i−1) (m)",
                    &|s| s.drift_m.windows(2).map(|w| w[1] - w[0]).collect(),
                )
                .into(),
                "The change of the drift from one frame to the next, per detector.".into(),
            ));
            figures.push((
                format!("fig14_ape_{ds}"),
                per_frame(
                    format!("Fig. 14: APE (translation, SE(3) Umeyama) vs frame\n{place}"),
                    "APE (m)",
                    &|s| s.ape_se3_m.clone(),
                )
                .into(),
                "Absolute position error of each frame after an SE(3) Umeyama alignment of the \
                 whole estimate."
                    .into(),
            ));
        }
        if !runs.is_empty() {
            let mut chart = Chart::new(
                format!("Fig. 15: processing time per stereo pair\n{place}"),
                "frame",
                "time per stereo pair (ms, log scale)",
            )
            .x_integer()
            .y_scale(Scale::Log10);
            for (legend, d, _, m) in &runs {
                let mut times: Vec<f64> = m.frame_timings.iter().map(|t| t.total_ms).collect();
                times.sort_by(f64::total_cmp);
                let median = times
                    .get(times.len() / 2)
                    .map(|&t| {
                        if times.len().is_multiple_of(2) && times.len() >= 2 {
                            0.5 * (t + times[times.len() / 2 - 1])
                        } else {
                            t
                        }
                    })
                    .unwrap_or(f64::NAN);
                chart = chart.detector(
                    d,
                    format!("{legend} (median {} ms)", vo_plot::format_number(median, 1)),
                    m.frame_timings
                        .iter()
                        .enumerate()
                        .map(|(i, t)| (i as f64, t.total_ms))
                        .collect(),
                );
            }
            chart = chart.reference(
                format!(
                    "real-time budget {} ms (2.5 Hz)",
                    paper::REAL_TIME_BUDGET_MS
                ),
                paper::REAL_TIME_BUDGET_MS,
            );
            figures.push((
                format!("fig15_frame_time_{ds}"),
                chart.into(),
                "Time per stereo pair (everything after loading) at each frame on a log axis, \
                 with the paper's 400 ms real-time budget; the legend gives each detector's \
                 median."
                    .into(),
            ));
        }
    }

    // Rendered in parallel: the PNGs' best compression is most of the cost.
    use rayon::prelude::*;
    let written = figures
        .par_iter()
        .with_max_len(1)
        .map(|(stem, figure, note)| {
            let path = dir.join(stem);
            figure
                .write_png_svg(&path)
                .map_err(|e| anyhow::anyhow!("{stem}: {e}"))?;
            Ok(FigureFile {
                stem: path,
                caption: format!("{}. {note}", figure.title().replace('\n', " — ")),
            })
        })
        .collect::<anyhow::Result<_>>()?;
    Ok(Figures { written, skipped })
}

/// The image jobs Figs. 9 and 10 draw: native size, original images, one descriptor.
fn in_matches_per_scene(
    j: &vo_harness::measure::ImageJob,
    descriptor: vo_config::DescriptorKind,
) -> bool {
    j.descriptor == descriptor
        && j.resolution == vo_config::Resolution::Native
        && j.degradation == Degradation::ORIGINAL_LABEL
}

/// Matches per scene (groups) per detector (bars) with one descriptor (Figs. 9–10).
fn matches_per_scene(
    r: &Records,
    titles: &DataTitles,
    descriptor: vo_config::DescriptorKind,
    title: &str,
) -> BarChart {
    let selected = |j: &vo_harness::measure::ImageJob| in_matches_per_scene(j, descriptor);
    let mut scenes: Vec<String> = Vec::new();
    let mut datasets: Vec<String> = Vec::new();
    for (j, _) in r.image.iter().filter(|(j, _)| selected(j)) {
        if !scenes.contains(&j.scene) {
            scenes.push(j.scene.clone());
        }
        let d = data_title(titles, &j.dataset);
        if !datasets.contains(&d) {
            datasets.push(d);
        }
    }
    let detectors = detector_order(
        r.image
            .iter()
            .filter(|(j, _)| selected(j))
            .map(|(j, _)| tables::detector_label(j.detector)),
    );
    let mut chart = BarChart::new(
        format!(
            "{title}\n{}, native size, original images",
            datasets.join("; ")
        ),
        "scene",
        "stereo matches (count)",
        scenes.clone(),
    )
    .y_scale(Scale::Auto)
    .y_integer();
    for d in &detectors {
        let values: Vec<Option<f64>> = scenes
            .iter()
            .map(|s| {
                let v: Vec<f64> = r
                    .image
                    .iter()
                    .filter(|(j, _)| {
                        &j.scene == s && selected(j) && tables::detector_label(j.detector) == *d
                    })
                    .map(|(_, m)| m.stereo_matches as f64)
                    .collect();
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
            })
            .collect();
        if values.iter().any(|v| v.is_some()) {
            chart = chart.detector(d, d.clone(), values);
        }
    }
    chart
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detectors_keep_table_order_with_newcomers_last() {
        let got = detector_order(["XFEAT", "KAZE", "FAST", "fast", "AKAZE"].map(String::from));
        assert_eq!(got, ["FAST", "KAZE", "AKAZE", "XFEAT"]);
    }

    #[test]
    fn fig5_orders_resolutions_by_pixels_and_goes_log_past_tenfold() {
        let mut g = Grid::new(
            "table4_keypoints_vs_resolution",
            "t",
            "Method",
            vec!["3840x2160".into(), "640x480".into(), "1280x720".into()],
            0,
        );
        g.rows
            .push(("FAST".into(), vec![Some(30000.0), Some(900.0), None]));
        g.rows
            .push(("KAZE".into(), vec![Some(5000.0), Some(400.0), Some(1200.0)]));
        let c = keypoints_vs_resolution(&g, "KITTI 06");
        assert_eq!(
            c.categories.as_deref().unwrap(),
            ["640x480", "1280x720", "3840x2160"]
        );
        let mut unmeasured = g.clone();
        unmeasured.rows[1].1[2] = None;
        let c2 = keypoints_vs_resolution(&unmeasured, "KITTI 06");
        assert_eq!(c2.categories.as_deref().unwrap(), ["640x480", "3840x2160"]);
        assert!(c.y_is_log(), "30000 / 400 > 10");
        // FAST's 3840x2160 count sits at the last category, its missing 1280x720 is skipped.
        assert_eq!(c.series[0].points, vec![(0.0, 900.0), (2.0, 30000.0)]);
        assert_eq!(c.series[0].style, vo_plot::SeriesStyle::detector("fast"));
    }
}
