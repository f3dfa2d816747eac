//! Stereo matching in the epipolar band over the right keypoints' row bins (`row_bins`), and
//! for binary rows of at most 64 bytes by row tiles.

use vo_config::StereoMatchParams;

use super::avx2_limits;
#[cfg(target_arch = "x86_64")]
use super::lanes::{lane_padded, word_major, TileBounds, TileLeft, LANE_PAD};
use super::metric::{compatible, row_count, with_metric, Metric, StereoRun, WithMetric};
#[cfg(target_arch = "x86_64")]
use super::metric::{pack_words, row_at, row_word, Words};
use super::nearest::{Nearest, MAX_KEYPOINTS, NONE};
use super::row_bins::{column_key, RowBins, MAX_IMAGE_ROWS};
#[cfg(target_arch = "x86_64")]
use super::{avx2, avx512};
use crate::keypoint::{Descriptors, Keypoint};
use crate::simd::Level;

/// A left–right correspondence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMatch {
    /// Index of the left keypoint.
    pub left: usize,
    /// Index of the right keypoint.
    pub right: usize,
    /// Descriptor distance (Hamming bits for binary descriptors, L2 for float ones).
    pub distance: f32,
}

/// Matches left keypoints to right keypoints of a rectified pair: candidates lie within
/// `max_row_difference_px` of the left row and at a disparity `x_l − x_r` in
/// `[min_disparity_px, max_disparity_px]`; k = 2 ratio test, then an optional left–right check.
/// A keypoint with a non-finite position or without a descriptor row is never matched; nor is
/// a right keypoint at row 2²⁰ or beyond (`MAX_IMAGE_ROWS`).
pub fn stereo_match(
    left: &[Keypoint],
    left_desc: &Descriptors,
    right: &[Keypoint],
    right_desc: &Descriptors,
    params: &StereoMatchParams,
) -> Vec<StereoMatch> {
    let level = crate::simd::active();
    stereo_match_at(left, left_desc, right, right_desc, params, level)
}

/// [`stereo_match`] with the kernels of `level` (capped at what the CPU runs), for
/// benchmarks and tests that compare the kernels in one process. The result is the same at
/// every level.
pub fn stereo_match_at(
    left: &[Keypoint],
    left_desc: &Descriptors,
    right: &[Keypoint],
    right_desc: &Descriptors,
    params: &StereoMatchParams,
    level: Level,
) -> Vec<StereoMatch> {
    // Never a kernel the CPU cannot run, whoever asks.
    let level = level.min(crate::simd::cpu_level());
    if left.is_empty() || right.is_empty() || !compatible(left_desc, right_desc) {
        return Vec::new();
    }
    let right_rows = row_count(right_desc);
    let bins = RowBins::new(right, |j, k| {
        j < right_rows && k.x.is_finite() && k.y.is_finite() && k.y < MAX_IMAGE_ROWS
    });
    // The AVX2 tiles pack positions and left indices into 32-bit lanes.
    let packable = bins.len() < avx2_limits::MAX_INDEX && left.len() < avx2_limits::MAX_INDEX;
    #[cfg(target_arch = "x86_64")]
    if level == Level::Avx512 || (level == Level::Avx2 && packable) {
        if let (
            Descriptors::Binary {
                data: left_bytes,
                bytes_per_row: width,
            },
            Descriptors::Binary {
                data: right_bytes, ..
            },
        ) = (left_desc, right_desc)
        {
            let tiles = StereoTiles {
                left,
                left_bytes,
                right_bytes,
                width: *width,
                bins: &bins,
                params,
                level,
            };
            match *width {
                1..=8 => return tiles.run::<1>(),
                9..=16 => return tiles.run::<2>(),
                17..=32 => return tiles.run::<4>(),
                33..=64 => return tiles.run::<8>(),
                // Wider rows take the general path.
                _ => {}
            }
        }
    }
    // The general path has no vector kernel (the tiles are the stereo kernels).
    with_metric(
        left_desc,
        right_desc,
        &bins.index,
        Level::Scalar,
        StereoJob {
            left,
            left_rows: row_count(left_desc),
            bins: &bins,
            params,
        },
    )
}

pub(super) struct StereoJob<'a> {
    left: &'a [Keypoint],
    left_rows: usize,
    bins: &'a RowBins,
    params: &'a StereoMatchParams,
}

impl WithMetric for StereoJob<'_> {
    type Output = Vec<StereoMatch>;

    fn run<M: Metric>(self, metric: &M) -> Vec<StereoMatch> {
        let StereoJob {
            left,
            left_rows,
            bins,
            params,
        } = self;
        let rows = bins.rows();
        if rows == 0 {
            return Vec::new();
        }
        let window = StereoWindow::new(params, rows);
        let matchable = left.len().min(left_rows).min(MAX_KEYPOINTS);
        // Per right position: the packed (distance key, left index) of its best left keypoint.
        let mut best_for_right = vec![NONE; bins.len()];
        let mut nearest = vec![Nearest::EMPTY; left.len()];
        let mut runs = Vec::new();
        for (i, kl) in left[..matchable].iter().enumerate() {
            let Some(w) = window.of(kl) else { continue };
            runs.clear();
            for r in w.rows {
                let positions = bins.columns_within(r, w.x0, w.x1);
                // Row r ≥ 1 holds r ≤ y < r + 1: no entry needs the band test when the band
                // covers [r, r + 1] (every row of a whole-pixel detector such as FAST).
                let whole_row = r > 0 && w.y0 <= r as f32 && w.y1 >= (r + 1) as f32;
                if !positions.is_empty() {
                    runs.push(StereoRun {
                        positions,
                        band: (!whole_row).then_some((w.y0, w.y1)),
                    });
                }
            }
            let mut nn = Nearest::EMPTY;
            metric.offer_stereo_runs(
                metric.query(i),
                &runs,
                &bins.ys,
                i,
                &mut best_for_right,
                &mut nn,
            );
            nearest[i] = nn;
        }
        stereo_results::<M>(&nearest, &best_for_right, bins, params)
    }
}

/// Binary stereo matching by row tiles, with the AVX-512 or AVX2 kernel (`stereo_tile_group`):
/// left keypoints whose bands start at the same right row form a group, and each group meets
/// each run of eight right positions of its rows once, for all its keypoints whose disparity
/// windows reach the run. The target words of the run, its best-left words and the group's
/// two-nearest words stay in registers or in one small array, and no per-keypoint run set-up
/// is needed: the left keypoints of a group are sorted by column, so the ones a run reaches
/// are a sliding range. Same candidates and packed keys as [`StereoJob`], so the same result.
#[cfg(target_arch = "x86_64")]
pub(super) struct StereoTiles<'a> {
    left: &'a [Keypoint],
    left_bytes: &'a [u8],
    right_bytes: &'a [u8],
    width: usize,
    bins: &'a RowBins,
    params: &'a StereoMatchParams,
    /// AVX-512 or AVX2.
    level: Level,
}

#[cfg(target_arch = "x86_64")]
impl StereoTiles<'_> {
    /// Only called at a vector level the CPU has, with rows of at most `8 N` bytes, and for
    /// AVX2 with fewer than `avx2_limits::MAX_INDEX` left and right keypoints.
    fn run<const N: usize>(self) -> Vec<StereoMatch> {
        let StereoTiles {
            left,
            left_bytes,
            right_bytes,
            width,
            bins,
            params,
            level,
        } = self;
        let rows = bins.rows();
        if rows == 0 || width == 0 {
            return Vec::new();
        }
        let window = StereoWindow::new(params, rows);
        let matchable = left.len().min(left_bytes.len() / width).min(MAX_KEYPOINTS);
        // The keypoints that may have candidates, with the first right row of their band.
        let mut firsts = Vec::with_capacity(matchable);
        let mut entries = Vec::with_capacity(matchable);
        for (i, kl) in left[..matchable].iter().enumerate() {
            let Some(c) = window.of(kl) else { continue };
            let (first, last) = (*c.rows.start(), *c.rows.end());
            // A NaN upper column bound or an empty row range admits no candidate; a NaN
            // lower bound (NaN largest disparity) is none, as in `RowBins::columns_within`.
            if c.x1.is_nan() || first > last {
                continue;
            }
            let Some(row) = row_at(left_bytes, width, i as u32) else {
                continue;
            };
            firsts.push(first);
            entries.push(TileLeft {
                x0: if c.x0.is_nan() {
                    f32::NEG_INFINITY
                } else {
                    c.x0
                },
                x1: c.x1,
                y0: c.y0,
                y1: c.y1,
                last_row: last,
                index: i,
                words: pack_words::<N>(row),
            });
        }
        // Grouped by first row (counting sort), as (column key, entry) words.
        let mut starts = vec![0usize; rows + 1];
        for &f in &firsts {
            starts[f + 1] += 1;
        }
        for r in 0..rows {
            starts[r + 1] += starts[r];
        }
        let mut fill = starts.clone();
        let mut order = vec![0u64; entries.len()];
        for (e, (&f, entry)) in firsts.iter().zip(&entries).enumerate() {
            let slot = &mut fill[f];
            order[*slot] = u64::from(column_key(left[entry.index].x)) << 32 | e as u64;
            *slot += 1;
        }
        // Word-major target rows, written word block by word block: no zero fill first, no
        // scattered writes.
        let len = bins.len();
        let by_word = word_major::<N>(len, |k, p| {
            row_word(right_bytes, width, bins.index[p] as usize, k)
        });
        let mut nearest = vec![Nearest::EMPTY; left.len()];
        let mut bounds = TileBounds::default();
        let groups = TileGroups {
            order,
            starts,
            entries,
        };
        let padded_len = N * (len + LANE_PAD);
        let best_for_right = match level {
            Level::Avx512 => {
                let mut best_for_right = vec![NONE; len];
                let mut state = Vec::new();
                groups.for_each(|first, group| {
                    assert!(by_word.len() == padded_len && best_for_right.len() == len);
                    assert!(group
                        .iter()
                        .all(|l| l.last_row < rows && l.index < nearest.len()));
                    // SAFETY: the tiles run at a vector level only when the CPU has it
                    // (`stereo_match_at` caps the level at the CPU's); the asserts are the
                    // kernel's bounds requirements (the bins' rows are within `xs` and `ys`).
                    unsafe {
                        avx512::stereo_tile_group(
                            group,
                            first,
                            bins,
                            &by_word,
                            &mut best_for_right,
                            &mut nearest,
                            &mut state,
                            &mut bounds,
                        );
                    }
                });
                best_for_right
            }
            Level::Avx2 | Level::Scalar => {
                let xs = lane_padded(bins.xs.iter().copied());
                let ys = lane_padded(bins.ys.iter().copied());
                let mut best_for_right = vec![avx2::NONE32; len + LANE_PAD];
                let mut state = Vec::new();
                groups.for_each(|first, group| {
                    assert!(by_word.len() == padded_len && best_for_right.len() == len + LANE_PAD);
                    assert!(xs.len() == len + LANE_PAD && ys.len() == len + LANE_PAD);
                    assert!(len < avx2_limits::MAX_INDEX);
                    assert!(group.iter().all(|l| l.last_row < rows
                        && l.index < nearest.len()
                        && l.index < avx2_limits::MAX_INDEX));
                    // SAFETY: as above (a scalar level never reaches the tiles); the asserts
                    // are the kernel's bounds requirements.
                    unsafe {
                        avx2::stereo_tile_group(
                            group,
                            first,
                            bins,
                            (&xs, &ys),
                            &by_word,
                            &mut best_for_right,
                            &mut nearest,
                            &mut state,
                            &mut bounds,
                        );
                    }
                });
                best_for_right[..len]
                    .iter()
                    .map(|&w| avx2::widen(w))
                    .collect()
            }
        };
        stereo_results::<Words<N>>(&nearest, &best_for_right, bins, params)
    }
}

/// The tile kernels' groups: left keypoints whose bands start at the same right row, by
/// column.
#[cfg(target_arch = "x86_64")]
pub(super) struct TileGroups<const N: usize> {
    /// `(column key, entry)` words, grouped by first row.
    order: Vec<u64>,
    /// `starts[r]..starts[r + 1]` are the words of first row `r`.
    starts: Vec<usize>,
    entries: Vec<TileLeft<N>>,
}

#[cfg(target_arch = "x86_64")]
impl<const N: usize> TileGroups<N> {
    /// Calls `f(first row, group)` for each non-empty group, in row order.
    fn for_each(mut self, mut f: impl FnMut(usize, &[TileLeft<N>])) {
        let mut group = Vec::new();
        for first in 0..self.starts.len().saturating_sub(1) {
            let keys = &mut self.order[self.starts[first]..self.starts[first + 1]];
            if keys.is_empty() {
                continue;
            }
            // By column: the kernels' sliding range needs `x0` and `x1` non-decreasing
            // (rounding is monotone).
            keys.sort_unstable();
            group.clear();
            group.extend(
                keys.iter()
                    .map(|&key| self.entries[(key & 0xffff_ffff) as usize]),
            );
            f(first, &group);
        }
    }
}

/// The stereo candidates of a left keypoint: right keypoints with `x0 ≤ x ≤ x1` and
/// `y0 ≤ y ≤ y1`, all of them in the right rows `rows`.
#[derive(Debug, Clone)]
pub(super) struct Candidates {
    x0: f32,
    x1: f32,
    y0: f32,
    y1: f32,
    rows: std::ops::RangeInclusive<usize>,
}

/// The band and disparity range of a matching call, in the single precision both matchers
/// compare in.
pub(super) struct StereoWindow {
    band: f32,
    min_disparity: f32,
    max_disparity: f32,
    /// Right rows in the bins.
    rows: usize,
}

impl StereoWindow {
    fn new(params: &StereoMatchParams, rows: usize) -> Self {
        Self {
            band: params.max_row_difference_px as f32,
            min_disparity: params.min_disparity_px as f32,
            max_disparity: params.max_disparity_px as f32,
            rows,
        }
    }

    /// Where the candidates of a left keypoint lie; `None` when it has none for certain (a
    /// non-finite position, a NaN or empty band, a band above the image).
    fn of(&self, kl: &Keypoint) -> Option<Candidates> {
        let (x, y) = (kl.x, kl.y);
        if !(x.is_finite() && y.is_finite()) || self.rows == 0 {
            return None;
        }
        let (y0, y1) = (y - self.band, y + self.band);
        if y0.is_nan() || y1.is_nan() || y0 > y1 || y1 < 0.0 {
            return None;
        }
        let first = y0.max(0.0) as usize;
        let last = (y1 as usize).min(self.rows - 1);
        Some(Candidates {
            x0: x - self.max_disparity,
            x1: x - self.min_disparity,
            y0,
            y1,
            rows: first..=last,
        })
    }
}

/// The matches from each left keypoint's two nearest (`nearest`, by left index) and each right
/// position's best left (`best_for_right`): the ratio test, then the left–right check.
pub(super) fn stereo_results<M: Metric>(
    nearest: &[Nearest],
    best_for_right: &[u64],
    bins: &RowBins,
    params: &StereoMatchParams,
) -> Vec<StereoMatch> {
    nearest
        .iter()
        .enumerate()
        .filter_map(|(i, nn)| {
            let (p, distance) = nn.passes(params.ratio, M::distance)?;
            let mutual = (best_for_right[p] & 0xffff_ffff) as usize == i;
            (mutual || !params.left_right_check).then(|| StereoMatch {
                left: i,
                right: bins.index[p] as usize,
                distance,
            })
        })
        .collect()
}
