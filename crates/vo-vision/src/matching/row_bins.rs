//! The right keypoints of a stereo match binned by integer row, each row sorted by column.

use std::ops::Range;

use super::nearest::MAX_KEYPOINTS;
use crate::keypoint::Keypoint;

/// Keypoints binned by integer row, each row's entries sorted by column (then index), with
/// their columns, rows and indices copied into that order.
pub(super) struct RowBins {
    /// `starts[r]..starts[r + 1]` are the positions of row `r`.
    starts: Vec<usize>,
    pub(super) xs: Vec<f32>,
    pub(super) ys: Vec<f32>,
    /// Keypoint index at each position.
    pub(super) index: Vec<u32>,
}

/// Rows beyond this are not image rows (a keypoint there is malformed and never a candidate):
/// the bound keeps the row table small whatever the input.
pub(super) const MAX_IMAGE_ROWS: f32 = 1_048_576.0;

impl RowBins {
    /// Bins the keypoints `keep` accepts (it must reject non-finite positions). Rows are
    /// clamped to [`MAX_IMAGE_ROWS`], so the table stays small whatever `keep` lets through.
    pub(super) fn new(points: &[Keypoint], keep: impl Fn(usize, &Keypoint) -> bool) -> Self {
        let row_of = |y: f32| (y.max(0.0) as usize).min(MAX_IMAGE_ROWS as usize);
        // Each point's row, or `u32::MAX` when it is not binned.
        let point_rows: Vec<u32> = points
            .iter()
            .take(MAX_KEYPOINTS)
            .enumerate()
            .map(|(j, k)| {
                if keep(j, k) {
                    row_of(k.y) as u32
                } else {
                    u32::MAX
                }
            })
            .collect();
        let binned = || point_rows.iter().filter(|&&r| r != u32::MAX);
        let rows = binned().map(|&r| r as usize + 1).max().unwrap_or(0);
        // Counting sort by row keeps index order; each row is then sorted by (column key,
        // index) words, the order of a stable sort by column.
        let mut starts = vec![0usize; rows + 1];
        for &r in binned() {
            starts[r as usize + 1] += 1;
        }
        for r in 0..rows {
            starts[r + 1] += starts[r];
        }
        let mut fill = starts.clone();
        let mut keys = vec![0u64; starts[rows]];
        for (j, &r) in point_rows.iter().enumerate() {
            if r != u32::MAX {
                let slot = &mut fill[r as usize];
                keys[*slot] = u64::from(column_key(points[j].x)) << 32 | j as u64;
                *slot += 1;
            }
        }
        for r in 0..rows {
            keys[starts[r]..starts[r + 1]].sort_unstable();
        }
        let index: Vec<u32> = keys.iter().map(|&k| k as u32).collect();
        Self {
            starts,
            xs: index.iter().map(|&j| points[j as usize].x).collect(),
            ys: index.iter().map(|&j| points[j as usize].y).collect(),
            index,
        }
    }

    /// Rows in the table (the last binned keypoint's row + 1).
    pub(super) fn rows(&self) -> usize {
        self.starts.len() - 1
    }

    /// Binned keypoints.
    pub(super) fn len(&self) -> usize {
        self.index.len()
    }

    /// The positions of row `r`.
    pub(super) fn row(&self, r: usize) -> Range<usize> {
        self.starts[r]..self.starts[r + 1]
    }

    /// The positions of row `r` with a column in `[x0, x1]` (none if `x1` is NaN; a NaN `x0`
    /// bounds nothing). The row
    /// is sorted by column, so both ends are counts of a prefix: counted branch-free for a
    /// short row (a search's unpredictable exits cost more there), binary search otherwise.
    pub(super) fn columns_within(&self, r: usize, x0: f32, x1: f32) -> Range<usize> {
        /// Rows up to this length are counted.
        const SHORT_ROW: usize = 64;
        let row = self.row(r);
        let xs = &self.xs[row.clone()];
        let (below, up_to) = if xs.len() <= SHORT_ROW {
            xs.iter().fold((0u32, 0u32), |(below, up_to), &x| {
                (below + u32::from(x < x0), up_to + u32::from(x <= x1))
            })
        } else {
            (
                xs.partition_point(|&x| x < x0) as u32,
                xs.partition_point(|&x| x <= x1) as u32,
            )
        };
        row.start + below as usize..row.start + below.max(up_to) as usize
    }
}

/// A word that orders as the column does: the order of `f32::total_cmp`.
pub(super) fn column_key(x: f32) -> u32 {
    let bits = x.to_bits();
    if bits >> 31 == 1 {
        !bits
    } else {
        bits | 1 << 31
    }
}
