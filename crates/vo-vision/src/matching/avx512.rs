//! Eight candidates per step: Hamming distances by VPOPCNTQ on word-major target rows, the
//! geometric test as a lane mask, and lane-wise packed two-nearest words merged at the end
//! of the run. Same arithmetic as the scalar loops (IEEE single precision, no fused
//! multiply-add), so the same candidates and keys.

use std::arch::x86_64::*;
use std::ops::Range;

use super::lanes::{Circle, TileBounds, TileLeft};
use super::nearest::Nearest;
use super::row_bins::RowBins;

/// Lanes `0..n` (n ≤ 8) of a step.
#[inline(always)]
fn lanes(n: usize) -> __mmask8 {
    ((1u32 << n) - 1) as __mmask8
}

/// Hamming distances from `q` to the targets at `p..p + 8` (zero-masked lanes outside
/// `live`).
///
/// # Safety
/// The CPU has avx512f and avx512vpopcntdq; every live lane `p + l` is below
/// `by_word.len() / N`.
#[inline]
#[target_feature(enable = "avx512f,avx512vpopcntdq")]
unsafe fn distances<const N: usize>(
    q: &[u64; N],
    by_word: &[u64],
    p: usize,
    live: __mmask8,
) -> __m512i {
    let stride = by_word.len() / N;
    let mut bits = _mm512_setzero_si512();
    for (k, &word) in q.iter().enumerate() {
        // SAFETY: the live lanes read `by_word[k * stride + p + l]` with `p + l < stride`;
        // masked-off lanes are not accessed (AVX-512 masked loads suppress them).
        let w =
            unsafe { _mm512_maskz_loadu_epi64(live, by_word.as_ptr().add(k * stride + p).cast()) };
        let x = _mm512_xor_si512(w, _mm512_set1_epi64(word as i64));
        bits = _mm512_add_epi64(bits, _mm512_popcnt_epi64(x));
    }
    bits
}

/// Offers the two smallest of the lane-wise two-nearest words to `nn` (positions are
/// distinct, so the best's lane is unique).
#[inline]
#[target_feature(enable = "avx512f")]
fn merge(best: __m512i, second: __m512i, nn: &mut Nearest) {
    let none = _mm512_set1_epi64(-1);
    let b = _mm512_reduce_min_epu64(best);
    let others = _mm512_mask_mov_epi64(
        best,
        _mm512_cmpeq_epu64_mask(best, _mm512_set1_epi64(b as i64)),
        none,
    );
    let s = _mm512_reduce_min_epu64(_mm512_min_epu64(second, others));
    nn.offer(b);
    nn.offer(s);
}

/// `high << 32 | low` lane-wise, for lanes of `high` and `low` below 2^32: the low dword of
/// each lane of `high` moved into the high dword of `low`'s.
#[inline]
#[target_feature(enable = "avx512f")]
fn with_high_dwords(low: __m512i, high: __m512i) -> __m512i {
    // Odd dwords (mask 0xaaaa) from the even dwords below them: _MM_PERM_CAAA moves dword
    // 0 into 1 and 2 into 3 in each 128-bit lane.
    _mm512_mask_shuffle_epi32::<_MM_PERM_CAAA>(low, 0xaaaa, high)
}

/// One group of the row tiles of [`StereoTiles`](super::stereo::StereoTiles) (`lefts`, sorted by column, their
/// bands starting at right row `first_row`): for each right row of their bands, each run
/// of up to eight positions of the row, the keypoints whose windows reach the run offer it
/// as candidates (the lane mask tests each one's window and band), keeping their lane-wise
/// two nearest in `state` and the run's best lefts in a register; each keypoint's words
/// are merged into `nearest` at the end.
///
/// # Safety
/// The CPU has avx512f, avx512vl and avx512vpopcntdq; `by_word.len()` is `N` times a stride
/// of at least `bins.xs.len()`, and `best_for_right.len()` is `bins.xs.len()`; every keypoint
/// has `last_row` below `bins.rows()` and `index` below `nearest.len()`.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,avx512vl,avx512vpopcntdq")]
pub(super) unsafe fn stereo_tile_group<const N: usize>(
    lefts: &[TileLeft<N>],
    first_row: usize,
    bins: &RowBins,
    by_word: &[u64],
    best_for_right: &mut [u64],
    nearest: &mut [Nearest],
    state: &mut Vec<[__m512i; 2]>,
    bounds: &mut TileBounds,
) {
    let none = _mm512_set1_epi64(-1);
    let lane = _mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0);
    let stride = by_word.len() / N;
    let (xs, ys) = (bins.xs.as_ptr(), bins.ys.as_ptr());
    // Per keypoint: lane-wise best and second packed words.
    state.clear();
    state.resize(lefts.len(), [none, none]);
    let last_row = lefts.iter().map(|l| l.last_row).max().unwrap_or(0);
    // The keypoints' column bounds, padded to whole vectors with +∞ (never counted).
    let padded = lefts.len().div_ceil(16) * 16;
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
        // The keypoints `lo..hi` have windows reaching the run: `x1 ≥` its first column
        // and `x0 ≤` its last.
        let mut p = row.start;
        while p < row.end {
            let n = (row.end - p).min(8);
            let (c0, c1) = (bins.xs[p], bins.xs[p + n - 1]);
            // Both are prefix lengths (the columns are sorted), counted branch-free: the
            // exits of a search would be unpredictable.
            let (mut lo, mut hi) = (0, 0);
            for (x0, x1) in bounds.x0.chunks_exact(16).zip(bounds.x1.chunks_exact(16)) {
                // SAFETY: each chunk holds 16 values.
                let (x0, x1) =
                    unsafe { (_mm512_loadu_ps(x0.as_ptr()), _mm512_loadu_ps(x1.as_ptr())) };
                lo += _mm512_cmp_ps_mask::<_CMP_LT_OQ>(x1, _mm512_set1_ps(c0)).count_ones();
                hi += _mm512_cmp_ps_mask::<_CMP_LE_OQ>(x0, _mm512_set1_ps(c1)).count_ones();
            }
            let (lo, hi) = (lo as usize, hi as usize);
            if lo < hi {
                let live = lanes(n);
                // SAFETY: live lanes are below `row.end` ≤ the length of `xs`, `ys`,
                // `best_for_right`, and ≤ `stride`, that of each word block of `by_word`;
                // masked-off lanes are not accessed.
                let (x, y, slots) = unsafe {
                    (
                        _mm256_maskz_loadu_ps(live, xs.add(p)),
                        _mm256_maskz_loadu_ps(live, ys.add(p)),
                        best_for_right.as_mut_ptr().add(p).cast::<i64>(),
                    )
                };
                let mut target = [_mm512_setzero_si512(); N];
                for (k, t) in target.iter_mut().enumerate() {
                    // SAFETY: as above.
                    *t = unsafe {
                        _mm512_maskz_loadu_epi64(live, by_word.as_ptr().add(k * stride + p).cast())
                    };
                }
                // SAFETY: as above.
                let mut run_best = unsafe { _mm512_maskz_loadu_epi64(live, slots) };
                let at = _mm512_add_epi64(lane, _mm512_set1_epi64(p as i64));
                // With one band for the whole group, its test is the run's.
                let in_band = if one_band {
                    let (y0, y1) = (lefts[0].y0, lefts[0].y1);
                    _mm256_mask_cmp_ps_mask::<_CMP_LE_OQ>(
                        _mm256_mask_cmp_ps_mask::<_CMP_GE_OQ>(live, y, _mm256_set1_ps(y0)),
                        y,
                        _mm256_set1_ps(y1),
                    )
                } else {
                    live
                };
                for (l, s) in lefts[lo..hi].iter().zip(&mut state[lo..hi]) {
                    // Each compare only keeps lanes the previous ones kept.
                    let mut keep = in_band;
                    if !one_band {
                        keep = _mm256_mask_cmp_ps_mask::<_CMP_GE_OQ>(keep, y, _mm256_set1_ps(l.y0));
                        keep = _mm256_mask_cmp_ps_mask::<_CMP_LE_OQ>(keep, y, _mm256_set1_ps(l.y1));
                    }
                    keep = _mm256_mask_cmp_ps_mask::<_CMP_GE_OQ>(keep, x, _mm256_set1_ps(l.x0));
                    keep = _mm256_mask_cmp_ps_mask::<_CMP_LE_OQ>(keep, x, _mm256_set1_ps(l.x1));
                    let mut bits = _mm512_setzero_si512();
                    for (t, &word) in target.iter().zip(&l.words) {
                        let x = _mm512_xor_si512(*t, _mm512_set1_epi64(word as i64));
                        bits = _mm512_add_epi64(bits, _mm512_popcnt_epi64(x));
                    }
                    // The packed words `bits << 32 | at` and `bits << 32 | index`: all three
                    // are below 2^32, so one dword shuffle each puts `bits` in the high half.
                    let candidate = _mm512_mask_mov_epi64(none, keep, with_high_dwords(at, bits));
                    s[1] = _mm512_min_epu64(s[1], _mm512_max_epu64(s[0], candidate));
                    s[0] = _mm512_min_epu64(s[0], candidate);
                    let mine = with_high_dwords(_mm512_set1_epi64(l.index as i64), bits);
                    run_best = _mm512_mask_min_epu64(run_best, keep, run_best, mine);
                }
                // SAFETY: as above.
                unsafe { _mm512_mask_storeu_epi64(slots, live, run_best) };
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

/// The AVX-512 [`Metric::offer_radius_run`](super::metric::Metric::offer_radius_run) of binary rows.
///
/// # Safety
/// The CPU has avx512f, avx512vl and avx512vpopcntdq; `run.end` is at most `xs.len()`,
/// `ys.len()` and `by_word.len() / N`.
#[target_feature(enable = "avx512f,avx512vl,avx512vpopcntdq")]
pub(super) unsafe fn radius_run<const N: usize>(
    q: &[u64; N],
    by_word: &[u64],
    xs: &[f32],
    ys: &[f32],
    run: Range<usize>,
    circle: Circle,
    nn: &mut Nearest,
) {
    let none = _mm512_set1_epi64(-1);
    let lane = _mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0);
    let (cx, cy, r2) = (
        _mm256_set1_ps(circle.x),
        _mm256_set1_ps(circle.y),
        _mm256_set1_ps(circle.r2),
    );
    let (mut best, mut second) = (none, none);
    let mut p = run.start;
    while p < run.end {
        let live = lanes((run.end - p).min(8));
        // SAFETY: live lanes are below `run.end` ≤ `xs.len()`, `ys.len()`; masked-off
        // lanes are not accessed.
        let (x, y) = unsafe {
            (
                _mm256_maskz_loadu_ps(live, xs.as_ptr().add(p)),
                _mm256_maskz_loadu_ps(live, ys.as_ptr().add(p)),
            )
        };
        let (dx, dy) = (_mm256_sub_ps(x, cx), _mm256_sub_ps(y, cy));
        // Separate multiplies and add, rounded as the scalar `dx * dx + dy * dy`.
        let d2 = _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy));
        let keep = live & _mm256_cmp_ps_mask::<_CMP_LE_OQ>(d2, r2);
        // SAFETY: live lanes are below `run.end` ≤ `by_word.len() / N`.
        let key = _mm512_slli_epi64::<32>(unsafe { distances(q, by_word, p, live) });
        let at = _mm512_add_epi64(lane, _mm512_set1_epi64(p as i64));
        let candidate = _mm512_mask_mov_epi64(none, keep, _mm512_or_si512(key, at));
        second = _mm512_min_epu64(second, _mm512_max_epu64(best, candidate));
        best = _mm512_min_epu64(best, candidate);
        p += 8;
    }
    merge(best, second, nn);
}
