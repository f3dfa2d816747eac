//! Eight candidates per step with AVX2: Hamming distances by a nibble-table popcount
//! (`vpshufb`) summed per 64-bit word (`vpsadbw`) on word-major target rows, the geometric
//! test as a lane mask, and lane-wise two-nearest words merged at the end of a run.
//!
//! AVX2 has no unsigned 64-bit minimum, so a lane holds a 32-bit packed word
//! `distance << INDEX_BITS | index` (the distance is at most 512 bits; see
//! `avx2_limits`): it orders as the scalar path's 64-bit `distance << 32 | index`
//! does, so the same minima win. Same arithmetic as the scalar loops (IEEE single precision,
//! no fused multiply-add), so the same candidates and keys.
//!
//! The callers pad every array the kernels read by `LANE_PAD` entries, so eight lanes
//! are always loaded in full; lanes past a run's end are masked out of every decision.

use std::arch::x86_64::*;
use std::ops::Range;

use super::avx2_limits::{INDEX_BITS, MAX_INDEX};
use super::lanes::{Circle, TileBounds, TileLeft, LANE_PAD};
use super::nearest::{Nearest, NONE};
use super::row_bins::RowBins;

/// `INDEX_BITS` as the shift intrinsics take it.
const SHIFT: i32 = INDEX_BITS as i32;

/// A lane word that is never a candidate.
pub(super) const NONE32: u32 = u32::MAX;

/// The scalar path's 64-bit packed word for a lane word.
#[inline]
pub(super) fn widen(w: u32) -> u64 {
    if w == NONE32 {
        NONE
    } else {
        u64::from(w >> INDEX_BITS) << 32 | u64::from(w & (MAX_INDEX as u32 - 1))
    }
}

/// Lanes `0..n` (n ≤ 8) of a step, as a vector mask.
#[inline]
#[target_feature(enable = "avx2")]
fn lanes(n: usize) -> __m256i {
    _mm256_cmpgt_epi32(
        _mm256_set1_epi32(n as i32),
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
    )
}

/// Where `keep` is set, `word`; elsewhere [`NONE32`].
#[inline]
#[target_feature(enable = "avx2")]
fn unless_not(keep: __m256i, word: __m256i) -> __m256i {
    _mm256_or_si256(word, _mm256_xor_si256(keep, _mm256_set1_epi32(-1)))
}

/// The target words of eight positions from `p`: word `k` of positions `p..p + 4` in
/// `[k][0]`, of `p + 4..p + 8` in `[k][1]`.
///
/// # Safety
/// The CPU has AVX2; `p + 8 ≤ by_word.len() / N` (the padded stride).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn targets<const N: usize>(by_word: &[u64], p: usize) -> [[__m256i; 2]; N] {
    let stride = by_word.len() / N;
    debug_assert!(p + 8 <= stride);
    let mut t = [[_mm256_setzero_si256(); 2]; N];
    for (k, pair) in t.iter_mut().enumerate() {
        // SAFETY: words `k * stride + p .. + 8` are within `by_word` (the caller's bound).
        unsafe {
            let at = by_word.as_ptr().add(k * stride + p);
            pair[0] = _mm256_loadu_si256(at.cast());
            pair[1] = _mm256_loadu_si256(at.add(4).cast());
        }
    }
    t
}

/// The Hamming distances from `query` to the eight targets of `t`, as 32-bit lanes in position
/// order.
#[inline]
#[target_feature(enable = "avx2")]
fn distances<const N: usize>(query: &[u64; N], t: &[[__m256i; 2]; N]) -> __m256i {
    // Bit counts of the nibbles 0..16, twice (vpshufb looks up within each 128-bit half).
    let table = _mm256_setr_epi8(
        0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3,
        3, 4,
    );
    let nibble = _mm256_set1_epi8(0x0f);
    let byte_counts = |x: __m256i| {
        let low = _mm256_and_si256(x, nibble);
        let high = _mm256_and_si256(_mm256_srli_epi16::<4>(x), nibble);
        _mm256_add_epi8(
            _mm256_shuffle_epi8(table, low),
            _mm256_shuffle_epi8(table, high),
        )
    };
    // Byte counts summed over the words: at most 8 per word and 8 words, no overflow.
    let (mut first, mut last) = (_mm256_setzero_si256(), _mm256_setzero_si256());
    for (pair, &word) in t.iter().zip(query) {
        let q = _mm256_set1_epi64x(word as i64);
        first = _mm256_add_epi8(first, byte_counts(_mm256_xor_si256(pair[0], q)));
        last = _mm256_add_epi8(last, byte_counts(_mm256_xor_si256(pair[1], q)));
    }
    let zero = _mm256_setzero_si256();
    // One sum per 64-bit lane (below 2^16): positions 0–3 and 4–7.
    let (first, last) = (_mm256_sad_epu8(first, zero), _mm256_sad_epu8(last, zero));
    // Dwords 0, 4, 1, 5, 2, 6, 3, 7, then into position order.
    let mixed = _mm256_or_si256(first, _mm256_slli_epi64::<32>(last));
    _mm256_permutevar8x32_epi32(mixed, _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7))
}

/// The smallest lane of `v` (unsigned).
#[inline]
#[target_feature(enable = "avx2")]
fn min_lane(v: __m256i) -> u32 {
    let m = _mm_min_epu32(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
    let m = _mm_min_epu32(m, _mm_shuffle_epi32::<0b01_00_11_10>(m));
    let m = _mm_min_epu32(m, _mm_shuffle_epi32::<0b10_11_00_01>(m));
    _mm_cvtsi128_si32(m) as u32
}

/// Offers the two smallest of the lane-wise two-nearest words to `nn` (positions are
/// distinct, so the best's lane is unique).
#[inline]
#[target_feature(enable = "avx2")]
fn merge(best: __m256i, second: __m256i, nn: &mut Nearest) {
    let b = min_lane(best);
    let at_best = _mm256_cmpeq_epi32(best, _mm256_set1_epi32(b as i32));
    let others = _mm256_or_si256(best, at_best);
    let s = min_lane(_mm256_min_epu32(second, others));
    nn.offer(widen(b));
    nn.offer(widen(s));
}

/// Lane-wise two nearest: `candidate` offered to `(best, second)`.
#[inline]
#[target_feature(enable = "avx2")]
fn offer(state: &mut [__m256i; 2], candidate: __m256i) {
    state[1] = _mm256_min_epu32(state[1], _mm256_max_epu32(state[0], candidate));
    state[0] = _mm256_min_epu32(state[0], candidate);
}

/// One group of the row tiles of [`StereoTiles`](super::stereo::StereoTiles), as the AVX-512 kernel does it (see
/// there), with 32-bit lane words: `best_for_right` holds lane words too.
///
/// # Safety
/// The CPU has AVX2; `xs` and `ys` are `bins.xs` and `bins.ys` followed by [`LANE_PAD`]
/// entries, `best_for_right` is as long, and `by_word.len()` is `N` times
/// `bins.xs.len() + LANE_PAD`; `bins.xs.len()` and every keypoint's `index` are below
/// [`MAX_INDEX`]; every keypoint has `last_row` below `bins.rows()` and `index` below
/// `nearest.len()`.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn stereo_tile_group<const N: usize>(
    lefts: &[TileLeft<N>],
    first_row: usize,
    bins: &RowBins,
    (xs, ys): (&[f32], &[f32]),
    by_word: &[u64],
    best_for_right: &mut [u32],
    nearest: &mut [Nearest],
    state: &mut Vec<[__m256i; 2]>,
    bounds: &mut TileBounds,
) {
    debug_assert!(xs.len() == bins.xs.len() + LANE_PAD && ys.len() == xs.len());
    debug_assert!(best_for_right.len() == xs.len() && by_word.len() == N * xs.len());
    let none = _mm256_set1_epi32(-1);
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    state.clear();
    state.resize(lefts.len(), [none, none]);
    let last_row = lefts.iter().map(|l| l.last_row).max().unwrap_or(0);
    // The keypoints' column bounds, padded to whole vectors with +∞ (never counted).
    let padded = lefts.len().div_ceil(8) * 8;
    let pad = |v: &mut Vec<f32>, f: fn(&TileLeft<N>) -> f32| {
        v.clear();
        v.extend(lefts.iter().map(f));
        v.resize(padded, f32::INFINITY);
    };
    pad(&mut bounds.x0, |l| l.x0);
    pad(&mut bounds.x1, |l| l.x1);
    let bounds = &*bounds;
    // Whole-pixel detectors (FAST, GFTT) put a group's keypoints on one row.
    let one_band = lefts
        .iter()
        .all(|l| l.y0 == lefts[0].y0 && l.y1 == lefts[0].y1);
    for r in first_row..=last_row {
        let row = bins.row(r);
        let mut p = row.start;
        while p < row.end {
            let n = (row.end - p).min(8);
            let (c0, c1) = (xs[p], xs[p + n - 1]);
            // The keypoints `lo..hi` have windows reaching the run (`x1 ≥` its first column,
            // `x0 ≤` its last): prefix lengths of sorted bounds, counted branch-free.
            let (mut lo, mut hi) = (0, 0);
            for (x0, x1) in bounds.x0.chunks_exact(8).zip(bounds.x1.chunks_exact(8)) {
                // SAFETY: each chunk holds 8 values.
                let (x0, x1) =
                    unsafe { (_mm256_loadu_ps(x0.as_ptr()), _mm256_loadu_ps(x1.as_ptr())) };
                let below = _mm256_cmp_ps::<_CMP_LT_OQ>(x1, _mm256_set1_ps(c0));
                let up_to = _mm256_cmp_ps::<_CMP_LE_OQ>(x0, _mm256_set1_ps(c1));
                lo += _mm256_movemask_ps(below).count_ones();
                hi += _mm256_movemask_ps(up_to).count_ones();
            }
            let (lo, hi) = (lo as usize, hi as usize);
            if lo < hi {
                let live = lanes(n);
                // SAFETY: `p < row.end ≤ bins.xs.len()`, and every array read or written here
                // has `LANE_PAD` entries after that: all eight lanes are in bounds.
                let (x, y, slots, t) = unsafe {
                    (
                        _mm256_loadu_ps(xs.as_ptr().add(p)),
                        _mm256_loadu_ps(ys.as_ptr().add(p)),
                        best_for_right.as_mut_ptr().add(p).cast::<__m256i>(),
                        targets::<N>(by_word, p),
                    )
                };
                // SAFETY: as above.
                let mut run_best = unsafe { _mm256_loadu_si256(slots) };
                let at = _mm256_add_epi32(lane, _mm256_set1_epi32(p as i32));
                let within = |v: __m256, lo: f32, hi: f32| {
                    _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_GE_OQ>(v, _mm256_set1_ps(lo)),
                        _mm256_cmp_ps::<_CMP_LE_OQ>(v, _mm256_set1_ps(hi)),
                    )
                };
                // With one band for the whole group, its test is the run's.
                let live = _mm256_castsi256_ps(live);
                let in_band = if one_band {
                    _mm256_and_ps(live, within(y, lefts[0].y0, lefts[0].y1))
                } else {
                    live
                };
                for (l, s) in lefts[lo..hi].iter().zip(&mut state[lo..hi]) {
                    let mut keep = _mm256_and_ps(in_band, within(x, l.x0, l.x1));
                    if !one_band {
                        keep = _mm256_and_ps(keep, within(y, l.y0, l.y1));
                    }
                    let keep = _mm256_castps_si256(keep);
                    let bits = _mm256_slli_epi32::<SHIFT>(distances(&l.words, &t));
                    offer(s, unless_not(keep, _mm256_or_si256(bits, at)));
                    let mine = _mm256_or_si256(bits, _mm256_set1_epi32(l.index as i32));
                    run_best = _mm256_min_epu32(run_best, unless_not(keep, mine));
                }
                // SAFETY: as above; lanes past the run keep the values just read.
                unsafe { _mm256_storeu_si256(slots, run_best) };
            }
            p += 8;
        }
    }
    for (l, s) in lefts.iter().zip(state.iter()) {
        let mut nn = Nearest::EMPTY;
        merge(s[0], s[1], &mut nn);
        nearest[l.index] = nn;
    }
}

/// The AVX2 [`Metric::offer_radius_run`](super::metric::Metric::offer_radius_run) of binary rows.
///
/// # Safety
/// The CPU has AVX2; `run.end` is below [`MAX_INDEX`], `run.end + LANE_PAD` is at most
/// `xs.len()`, `ys.len()` and `by_word.len() / N`.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn radius_run<const N: usize>(
    q: &[u64; N],
    by_word: &[u64],
    xs: &[f32],
    ys: &[f32],
    run: Range<usize>,
    circle: Circle,
    nn: &mut Nearest,
) {
    debug_assert!(run.end < MAX_INDEX && run.end + LANE_PAD <= by_word.len() / N);
    let none = _mm256_set1_epi32(-1);
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let (cx, cy, r2) = (
        _mm256_set1_ps(circle.x),
        _mm256_set1_ps(circle.y),
        _mm256_set1_ps(circle.r2),
    );
    let mut state = [none, none];
    let mut p = run.start;
    while p < run.end {
        let live = lanes(run.end - p);
        // SAFETY: `p < run.end` and the arrays have `LANE_PAD` entries past `run.end`.
        let (x, y, t) = unsafe {
            (
                _mm256_loadu_ps(xs.as_ptr().add(p)),
                _mm256_loadu_ps(ys.as_ptr().add(p)),
                targets::<N>(by_word, p),
            )
        };
        let (dx, dy) = (_mm256_sub_ps(x, cx), _mm256_sub_ps(y, cy));
        // Separate multiplies and add, rounded as the scalar `dx * dx + dy * dy`.
        let d2 = _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy));
        let inside = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(d2, r2));
        let keep = _mm256_and_si256(live, inside);
        let bits = _mm256_slli_epi32::<SHIFT>(distances(q, &t));
        let at = _mm256_add_epi32(lane, _mm256_set1_epi32(p as i32));
        offer(&mut state, unless_not(keep, _mm256_or_si256(bits, at)));
        p += 8;
    }
    merge(state[0], state[1], nn);
}
