//! Trajectory figures: the estimates against the ground truth at equal aspect, beside a zoom on
//! the largest deviation (where the overview hides the differences), and small multiples, one
//! panel per estimate, for when the estimates overlap.

use crate::chart::{Chart, Figure, Panels};
use crate::style::SeriesStyle;

/// One estimated path in the plane of the plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// The detector whose style it is drawn in; `None`: an estimate of no named detector.
    pub detector: Option<String>,
    /// Legend text.
    pub name: String,
    /// The path's points in the plot's plane (units of its axis titles), one per frame.
    pub points: Vec<(f64, f64)>,
}

impl Track {
    fn style(&self) -> SeriesStyle {
        match &self.detector {
            Some(d) => SeriesStyle::detector(d),
            None => SeriesStyle::estimate(),
        }
    }
}

/// The axis titles of the plot's plane, e.g. ("x (m)", "z (m)") for KITTI's x–z plane.
pub type Plane<'a> = (&'a str, &'a str);

/// Panel size (logical px) of the overview, the zoom and each small multiple.
const PANEL: (u32, u32) = (800, 720);
const SMALL_PANEL: (u32, u32) = (540, 520);
/// The zoom shows at least this share of the overview's extent, and the deviation with this
/// much room around it.
const MIN_ZOOM_SHARE: f64 = 0.04;
const ZOOM_ROOM: f64 = 1.6;

/// The largest distance between an estimate and the ground truth at the same index:
/// (track, index, distance).
pub fn largest_deviation(
    ground_truth: &[(f64, f64)],
    tracks: &[Track],
) -> Option<(usize, usize, f64)> {
    let mut best: Option<(usize, usize, f64)> = None;
    for (t, track) in tracks.iter().enumerate() {
        for (i, (e, g)) in track.points.iter().zip(ground_truth).enumerate() {
            let d = (e.0 - g.0).hypot(e.1 - g.1);
            if d.is_finite() && best.is_none_or(|b| d > b.2) {
                best = Some((t, i, d));
            }
        }
    }
    best
}

fn extent(paths: &[&[(f64, f64)]]) -> Option<((f64, f64), (f64, f64))> {
    let mut it = paths
        .iter()
        .flat_map(|p| p.iter())
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .peekable();
    it.peek()?;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in it {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    Some(((x0, x1), (y0, y1)))
}

/// The zoom window: a square around the estimate and ground-truth points of the largest
/// deviation, with room around them.
pub fn zoom_window(
    ground_truth: &[(f64, f64)],
    tracks: &[Track],
) -> Option<((f64, f64), (f64, f64))> {
    let (t, i, d) = largest_deviation(ground_truth, tracks)?;
    let (e, g) = (tracks[t].points[i], ground_truth[i]);
    let paths: Vec<&[(f64, f64)]> = std::iter::once(ground_truth)
        .chain(tracks.iter().map(|t| t.points.as_slice()))
        .collect();
    let ((x0, x1), (y0, y1)) = extent(&paths)?;
    let span = (x1 - x0).max(y1 - y0);
    let half = (0.5 * d * ZOOM_ROOM)
        .max(0.5 * span * MIN_ZOOM_SHARE)
        .max(1e-6);
    let (cx, cy) = (0.5 * (e.0 + g.0), 0.5 * (e.1 + g.1));
    Some(((cx - half, cx + half), (cy - half, cy + half)))
}

fn base(title: String, plane: Plane, ground_truth: &[(f64, f64)], tracks: &[&Track]) -> Chart {
    let mut c = Chart::new(title, plane.0, plane.1)
        .equal_aspect()
        .ground_truth(ground_truth.to_vec());
    for t in tracks {
        c = c.series(t.name.clone(), t.points.clone(), t.style());
    }
    c
}

/// The overview at equal aspect with the zoom window outlined, beside the zoom on the largest
/// deviation. `title` may carry a second line (dataset and sequence).
pub fn overview_and_zoom(
    title: &str,
    plane: Plane,
    ground_truth: &[(f64, f64)],
    tracks: &[Track],
) -> Figure {
    let all: Vec<&Track> = tracks.iter().collect();
    let mut overview = base("whole path".into(), plane, ground_truth, &all);
    let mut panels = Vec::new();
    match zoom_window(ground_truth, tracks) {
        Some(window) => {
            let (t, i, d) = largest_deviation(ground_truth, tracks).unwrap_or((0, 0, 0.0));
            overview.highlight = Some(window);
            let zoom = base(
                format!(
                    "zoom: largest deviation, {} at point {i}: {} m",
                    tracks[t].name,
                    crate::axis::format_number(d, if d < 10.0 { 2 } else { 1 })
                ),
                plane,
                ground_truth,
                &all,
            )
            .window(window.0, window.1);
            panels.push(overview);
            panels.push(zoom);
        }
        None => panels.push(overview),
    }
    let columns = panels.len();
    Panels::new(title, columns, PANEL, panels).into()
}

/// One panel per estimate against the ground truth, all at the same scale.
pub fn small_multiples(
    title: &str,
    plane: Plane,
    ground_truth: &[(f64, f64)],
    tracks: &[Track],
) -> Figure {
    let paths: Vec<&[(f64, f64)]> = std::iter::once(ground_truth)
        .chain(tracks.iter().map(|t| t.points.as_slice()))
        .collect();
    let window = extent(&paths).map(|((x0, x1), (y0, y1))| {
        let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1e-6);
        ((x0 - pad, x1 + pad), (y0 - pad, y1 + pad))
    });
    let charts: Vec<Chart> = tracks
        .iter()
        .map(|t| {
            let c = base(t.name.clone(), plane, ground_truth, &[t]);
            match window {
                Some((x, y)) => c.window(x, y),
                None => c,
            }
        })
        .collect();
    let columns = charts.len().clamp(1, 3);
    Panels::new(title, columns, SMALL_PANEL, charts).into()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(slope: f64, n: usize) -> Vec<(f64, f64)> {
        (0..n).map(|i| (i as f64, slope * i as f64)).collect()
    }

    fn tracks() -> Vec<Track> {
        vec![
            Track {
                detector: Some("fast".into()),
                name: "FAST".into(),
                points: line(0.01, 100),
            },
            Track {
                detector: Some("orb".into()),
                name: "ORB".into(),
                points: line(0.05, 100),
            },
        ]
    }

    #[test]
    fn the_zoom_frames_the_largest_deviation() {
        let gt = line(0.0, 100);
        let (t, i, d) = largest_deviation(&gt, &tracks()).unwrap();
        assert_eq!((t, i), (1, 99));
        assert!((d - 4.95).abs() < 1e-9);
        let ((x0, x1), (y0, y1)) = zoom_window(&gt, &tracks()).unwrap();
        for (x, y) in [(99.0, 0.0), (99.0, 4.95)] {
            assert!(x > x0 && x < x1 && y > y0 && y < y1, "({x}, {y}) outside");
        }
        // A zoom, not the whole: far smaller than the 99 m path.
        assert!(x1 - x0 < 20.0);
        let Figure::Panels(p) = overview_and_zoom("t", ("x (m)", "z (m)"), &gt, &tracks()) else {
            panic!("two panels expected")
        };
        assert_eq!(p.charts.len(), 2);
        assert!(p.charts.iter().all(|c| c.equal_aspect));
        assert_eq!(
            p.charts[0].highlight,
            p.charts[1].x_range.zip(p.charts[1].y_range)
        );
    }

    #[test]
    fn small_multiples_give_each_estimate_a_panel_at_one_scale() {
        let gt = line(0.0, 100);
        let Figure::Panels(p) = small_multiples("t", ("x (m)", "z (m)"), &gt, &tracks()) else {
            panic!("panels expected")
        };
        assert_eq!(p.charts.len(), 2);
        assert_eq!(p.charts[0].x_range, p.charts[1].x_range);
        for (c, name) in p.charts.iter().zip(["FAST", "ORB"]) {
            let names: Vec<&str> = c.series.iter().map(|s| s.name.as_str()).collect();
            assert_eq!(names, ["ground truth", name]);
        }
        assert!(Figure::Panels(p).render_svg().unwrap().contains("ORB"));
    }
}
