//! Temporal matching: each query against the targets within a radius of its predicted position.

use super::grid::KeypointGrid;
use super::lanes::{lane_padded, Circle};
use super::metric::{compatible, row_count, with_metric, Metric, WithMetric};
use super::nearest::{Nearest, MAX_KEYPOINTS, NONE};
use crate::keypoint::{Descriptors, Keypoint};
use crate::simd::Level;

/// A correspondence between a query (a previous-frame feature) and a target keypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusMatch {
    /// Index of the query.
    pub query: usize,
    /// Index of the target keypoint.
    pub target: usize,
    /// Descriptor distance (Hamming bits for binary descriptors, L2 for float ones).
    pub distance: f32,
}

/// Matches each query, at its predicted position, against the targets within `radius` px that
/// `grid` (built on the targets' positions) offers; k = 2 ratio test, and each target keeps
/// only its best query (one-to-one). A query or target without a descriptor row, and a grid
/// entry that is not a target, is never matched.
pub fn radius_match(
    predicted: &[Option<(f32, f32)>],
    query_desc: &Descriptors,
    targets: &[Keypoint],
    target_desc: &Descriptors,
    grid: &KeypointGrid,
    radius: f32,
    ratio: f64,
) -> Vec<RadiusMatch> {
    let level = crate::simd::active();
    radius_match_at(
        level,
        predicted,
        query_desc,
        targets,
        target_desc,
        grid,
        radius,
        ratio,
    )
}

/// [`radius_match`] with the kernels of `level` (capped at what the CPU runs), for
/// benchmarks and tests that compare the kernels in one process. The result is the same at
/// every level.
#[allow(clippy::too_many_arguments)]
pub fn radius_match_at(
    level: Level,
    predicted: &[Option<(f32, f32)>],
    query_desc: &Descriptors,
    targets: &[Keypoint],
    target_desc: &Descriptors,
    grid: &KeypointGrid,
    radius: f32,
    ratio: f64,
) -> Vec<RadiusMatch> {
    let search = RadiusSearch {
        grid,
        radius,
        ratio,
    };
    radius_match_using(predicted, query_desc, targets, target_desc, &search, level)
}

/// Where and how [`radius_match`] searches.
pub(super) struct RadiusSearch<'a> {
    pub(super) grid: &'a KeypointGrid,
    pub(super) radius: f32,
    pub(super) ratio: f64,
}

pub(super) fn radius_match_using(
    predicted: &[Option<(f32, f32)>],
    query_desc: &Descriptors,
    targets: &[Keypoint],
    target_desc: &Descriptors,
    search: &RadiusSearch,
    level: Level,
) -> Vec<RadiusMatch> {
    // Never a kernel the CPU cannot run, whoever asks.
    let level = level.min(crate::simd::cpu_level());
    let RadiusSearch {
        grid,
        radius,
        ratio,
    } = *search;
    if !compatible(query_desc, target_desc) {
        return Vec::new();
    }
    let target_rows = row_count(target_desc);
    // Target positions in grid order; NaN (never within the radius) for an entry without a
    // keypoint or descriptor row.
    let entries = &grid.entries[..grid.entries.len().min(MAX_KEYPOINTS)];
    let position = |t: usize| match targets.get(t) {
        Some(k) if t < target_rows => (k.x, k.y),
        _ => (f32::NAN, f32::NAN),
    };
    let rows: Vec<u32> = entries
        .iter()
        .map(|&t| u32::try_from(t).unwrap_or(u32::MAX))
        .collect();
    with_metric(
        query_desc,
        target_desc,
        &rows,
        level,
        RadiusJob {
            predicted,
            query_rows: row_count(query_desc),
            positions: entries.len(),
            xs: lane_padded(entries.iter().map(|&t| position(t).0)),
            ys: lane_padded(entries.iter().map(|&t| position(t).1)),
            grid,
            radius,
            ratio,
        },
    )
}

pub(super) struct RadiusJob<'a> {
    predicted: &'a [Option<(f32, f32)>],
    query_rows: usize,
    /// Target positions in grid order; `xs` and `ys` are [`lane_padded`].
    positions: usize,
    xs: Vec<f32>,
    ys: Vec<f32>,
    grid: &'a KeypointGrid,
    radius: f32,
    ratio: f64,
}

impl WithMetric for RadiusJob<'_> {
    type Output = Vec<RadiusMatch>;

    fn run<M: Metric>(self, metric: &M) -> Vec<RadiusMatch> {
        let RadiusJob {
            predicted,
            query_rows,
            positions,
            xs,
            ys,
            grid,
            radius,
            ratio,
        } = self;
        let r2 = radius * radius;
        // Per query: its passing best (target position, distance); per target position: the
        // packed (distance key, query) of its best query.
        let mut chosen: Vec<Option<(usize, f32)>> = vec![None; predicted.len()];
        let mut best_for_target = vec![NONE; positions];
        let queries = predicted.len().min(query_rows).min(MAX_KEYPOINTS);
        for (q, pos) in predicted[..queries].iter().enumerate() {
            let Some((px, py)) = *pos else { continue };
            let query = metric.query(q);
            let circle = Circle { x: px, y: py, r2 };
            let mut nn = Nearest::EMPTY;
            for run in grid.runs_near(px, py, radius) {
                let run = run.start.min(positions)..run.end.min(positions);
                metric.offer_radius_run(query, run, &xs, &ys, circle, &mut nn);
            }
            if let Some((p, distance)) = nn.passes(ratio, M::distance) {
                chosen[q] = Some((p, distance));
                best_for_target[p] = best_for_target[p].min(nn.best >> 32 << 32 | q as u64);
            }
        }
        chosen
            .iter()
            .enumerate()
            .filter_map(|(q, c)| {
                let (p, distance) = (*c)?;
                ((best_for_target[p] & 0xffff_ffff) as usize == q).then(|| RadiusMatch {
                    query: q,
                    target: grid.entries[p],
                    distance,
                })
            })
            .collect()
    }
}
