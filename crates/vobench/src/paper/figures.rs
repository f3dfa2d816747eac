//! The paper's figures from the sweep records (vo-plot: PNG and SVG, titled, axes with units).

use std::path::{Path, PathBuf};

use vo_harness::sweep::Record;
use vo_plot::Chart;

use super::published as paper;
use super::tables::{Grid, Records, TableSet};

/// A chart whose x axis is categorical: the categories are numbered 1…n and named in the x
/// label (plotters' numeric axes stay as they are).
fn categorical_label(what: &str, categories: &[String]) -> String {
    let names: Vec<String> = categories
        .iter()
        .enumerate()
        .map(|(i, c)| format!("{} {c}", i + 1))
        .collect();
    format!("{what}: {}", names.join(", "))
}

/// Lines per grid row over the grid's columns as categories 1…n.
fn grid_by_rows(grid: &Grid, title: &str, what: &str, y_label: &str) -> Chart {
    let mut chart = Chart::new(title, categorical_label(what, &grid.columns), y_label);
    for (label, cells) in &grid.rows {
        let points: Vec<(f64, f64)> = cells
            .iter()
            .enumerate()
            .filter_map(|(j, v)| v.map(|v| ((j + 1) as f64, v)))
            .collect();
        if !points.is_empty() {
            chart = chart.line(label.clone(), points);
        }
    }
    chart
}

fn megapixels(label: &str) -> Option<f64> {
    let (w, h) = label.split_once('x')?;
    Some(w.parse::<f64>().ok()? * h.parse::<f64>().ok()? / 1e6)
}

/// Writes every figure into `dir`; returns the stems written (each as .png and .svg).
pub fn write_all(
    records: &[Record],
    tables: &TableSet,
    dir: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut charts: Vec<(String, Chart)> = Vec::new();
    let find = |id: &str| tables.pairs.iter().map(|(g, _)| g).find(|g| g.id == id);

    if let Some(t4) = find("table4_keypoints_vs_resolution") {
        let mut chart = Chart::new(
            "Fig. 5: keypoints vs image resolution",
            "image size (megapixels)",
            "keypoints in the left image",
        );
        for (label, cells) in &t4.rows {
            let points: Vec<(f64, f64)> = t4
                .columns
                .iter()
                .zip(cells)
                .filter_map(|(c, v)| Some((megapixels(c)?, (*v)?)))
                .collect();
            if !points.is_empty() {
                chart = chart.line(label.clone(), points);
            }
        }
        charts.push(("fig05_keypoints_vs_resolution".into(), chart));
    }
    if let Some(t5) = find("table5_keypoints_vs_degradation") {
        charts.push((
            "fig08_keypoints_vs_degradation".into(),
            grid_by_rows(
                t5,
                "Fig. 8: keypoints in the original and the degraded images",
                "image",
                "keypoints in the left image",
            ),
        ));
    }
    for (id, stem, title) in [
        (
            "table6_stereo_matching_orb",
            "fig09_matches_per_scene_orb",
            "Fig. 9: stereo matches per scene, ORB descriptor",
        ),
        (
            "table6_stereo_matching_brisk",
            "fig10_matches_per_scene_brisk",
            "Fig. 10: stereo matches per scene, BRISK descriptor",
        ),
    ] {
        let descriptor = if id.ends_with("orb") {
            vo_config::DescriptorKind::Orb
        } else {
            vo_config::DescriptorKind::Brisk
        };
        if find(id).is_some() {
            charts.push((stem.into(), matches_per_scene(records, descriptor, title)));
        }
    }

    let r = Records::new(records);
    let mut datasets: Vec<String> = Vec::new();
    for (j, _) in &r.vo {
        if !datasets.contains(&j.dataset) {
            datasets.push(j.dataset.clone());
        }
    }
    for ds in &datasets {
        let runs: Vec<_> = paper::DETECTORS
            .iter()
            .filter_map(|d| {
                r.vo.iter()
                    .find(|(j, _)| {
                        &j.dataset == ds
                            && j.detector.to_string().eq_ignore_ascii_case(d)
                            && j.descriptor == j.detector.default_descriptor()
                    })
                    .map(|(_, m)| (d.to_string(), *m))
            })
            .collect();
        let with_series: Vec<_> = runs
            .iter()
            .filter_map(|(d, m)| m.series.as_ref().map(|s| (d, s)))
            .collect();
        if let Some((_, first)) = with_series.first() {
            let mut chart = Chart::new(
                format!("Fig. 11: estimated trajectories vs ground truth ({ds})"),
                "x (m)",
                "z (m)",
            )
            .equal_aspect()
            .line(
                "ground truth",
                first
                    .ground_truth_xz_m
                    .iter()
                    .map(|p| (p[0], p[1]))
                    .collect(),
            );
            for (d, s) in &with_series {
                chart = chart.line(
                    d.as_str(),
                    s.estimate_xz_m.iter().map(|p| (p[0], p[1])).collect(),
                );
            }
            charts.push((format!("fig11_trajectories_{ds}"), chart));
            let per_frame =
                |title: String, y: &str, f: &dyn Fn(&vo_harness::measure::VoSeries) -> Vec<f64>| {
                    let mut chart = Chart::new(title, "frame", y);
                    for (d, s) in &with_series {
                        let v = f(s);
                        chart = chart.line(
                            d.as_str(),
                            v.iter().enumerate().map(|(i, y)| (i as f64, *y)).collect(),
                        );
                    }
                    chart
                };
            charts.push((
                format!("fig12_drift_{ds}"),
                per_frame(
                    format!("Fig. 12: drift D vs frame ({ds})"),
                    "drift D (m)",
                    &|s| s.drift_m.clone(),
                ),
            ));
            charts.push((
                format!("fig13_drift_change_{ds}"),
                per_frame(
                    format!("Fig. 13: drift change per frame ({ds})"),
                    "D(i) − D(i−1) (m)",
                    &|s| s.drift_m.windows(2).map(|w| w[1] - w[0]).collect(),
                ),
            ));
            charts.push((
                format!("fig14_ape_{ds}"),
                per_frame(
                    format!("Fig. 14: APE (translation, SE(3) Umeyama) vs frame ({ds})"),
                    "APE (m)",
                    &|s| s.ape_se3_m.clone(),
                ),
            ));
        }
        if !runs.is_empty() {
            let frames = runs
                .iter()
                .map(|(_, m)| m.frame_timings.len())
                .max()
                .unwrap_or(0);
            let mut chart = Chart::new(
                format!("Fig. 15: processing time per stereo pair ({ds})"),
                "frame",
                "time per stereo pair (ms)",
            );
            for (d, m) in &runs {
                chart = chart.line(
                    d.as_str(),
                    m.frame_timings
                        .iter()
                        .enumerate()
                        .map(|(i, t)| (i as f64, t.total_ms))
                        .collect(),
                );
            }
            chart = chart.line(
                format!(
                    "real-time budget {} ms (2.5 Hz)",
                    paper::REAL_TIME_BUDGET_MS
                ),
                vec![
                    (0.0, paper::REAL_TIME_BUDGET_MS),
                    (frames.saturating_sub(1) as f64, paper::REAL_TIME_BUDGET_MS),
                ],
            );
            charts.push((format!("fig15_frame_time_{ds}"), chart));
        }
    }

    let mut written = Vec::new();
    for (stem, chart) in charts {
        let path = dir.join(&stem);
        chart
            .write_png_svg(&path)
            .map_err(|e| anyhow::anyhow!("{stem}: {e}"))?;
        written.push(path);
    }
    Ok(written)
}

/// Matches per scene (x: scenes) per detector with one descriptor (Figs. 9–10).
fn matches_per_scene(
    records: &[Record],
    descriptor: vo_config::DescriptorKind,
    title: &str,
) -> Chart {
    let r = Records::new(records);
    let mut scenes: Vec<String> = Vec::new();
    for (j, _) in &r.image {
        if j.descriptor == descriptor
            && j.resolution == vo_config::Resolution::Native
            && j.degradation == "original"
            && !scenes.contains(&j.scene)
        {
            scenes.push(j.scene.clone());
        }
    }
    let mut chart = Chart::new(title, categorical_label("scene", &scenes), "stereo matches");
    for d in paper::DETECTORS {
        let points: Vec<(f64, f64)> = scenes
            .iter()
            .enumerate()
            .filter_map(|(i, s)| {
                let v: Vec<f64> = r
                    .image
                    .iter()
                    .filter(|(j, _)| {
                        &j.scene == s
                            && j.descriptor == descriptor
                            && j.detector.to_string().eq_ignore_ascii_case(d)
                            && j.resolution == vo_config::Resolution::Native
                            && j.degradation == "original"
                    })
                    .map(|(_, m)| m.stereo_matches as f64)
                    .collect();
                (!v.is_empty()).then(|| ((i + 1) as f64, v.iter().sum::<f64>() / v.len() as f64))
            })
            .collect();
        if !points.is_empty() {
            chart = chart.line(d, points);
        }
    }
    chart
}
