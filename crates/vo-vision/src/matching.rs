//! Descriptor matching restricted by geometry (plain Rust, no OpenCV): stereo candidates in the
//! epipolar band at a positive disparity, temporal candidates near a predicted position. Both
//! are k = 2 nearest neighbours with Lowe's ratio test; brute force over the whole image is
//! never needed.
//!
//! Both matchers copy the target keypoints' positions and descriptor rows, once per call, into
//! the order their searches visit them, so each search reads contiguous runs; the two nearest
//! candidates are kept branch-free as packed `(distance key, position)` words (see
//! [`Nearest`]). The result is the same as offering the candidates one by one in visiting
//! order: ties for the best go to the first visited, the second distance is the second
//! smallest of all, and a right (target) keypoint's best query is the smallest index among
//! equals. Binary descriptors take eight candidates a step where the CPU has AVX-512 with
//! VPOPCNTQ (detected at run time, see [`Simd`]); the plain loops are the fallback and the
//! reference the kernels are tested against. There, stereo matching of binary rows of at most
//! 64 bytes is organised by row tiles instead of per left keypoint ([`StereoTiles`]): it
//! compares the same pairs with the same packed keys, so it returns the same matches.

use std::ops::Range;

use vo_config::StereoMatchParams;

use crate::{Descriptors, Keypoint};

/// Distance between row `i` of `a` and row `j` of `b` (Hamming for binary, L2 for float).
/// Both sets must be of the same kind and width.
pub fn descriptor_distance(a: &Descriptors, i: usize, b: &Descriptors, j: usize) -> f32 {
    match (a, b) {
        (
            Descriptors::Binary {
                data: da,
                bytes_per_row: w,
            },
            Descriptors::Binary { data: db, .. },
        ) => hamming(&da[i * w..(i + 1) * w], &db[j * w..(j + 1) * w]) as f32,
        (Descriptors::Float { data: da, dims: w }, Descriptors::Float { data: db, .. }) => {
            euclidean(&da[i * w..(i + 1) * w], &db[j * w..(j + 1) * w])
        }
        _ => f32::INFINITY,
    }
}

/// Bits that differ between two byte strings of equal length.
pub fn hamming(a: &[u8], b: &[u8]) -> u32 {
    let mut total = 0;
    let mut ca = a.chunks_exact(8);
    let mut cb = b.chunks_exact(8);
    for (x, y) in (&mut ca).zip(&mut cb) {
        let x = u64::from_le_bytes([x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]]);
        let y = u64::from_le_bytes([y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7]]);
        total += (x ^ y).count_ones();
    }
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        total += (x ^ y).count_ones();
    }
    total
}

/// L2 distance, summed in order (the matchers and [`descriptor_distance`] share it, so they
/// agree to the bit).
fn euclidean(x: &[f32], y: &[f32]) -> f32 {
    x.iter()
        .zip(y)
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f32>()
        .sqrt()
}

/// Whether two descriptor sets can be compared.
pub fn compatible(a: &Descriptors, b: &Descriptors) -> bool {
    match (a, b) {
        (
            Descriptors::Binary {
                bytes_per_row: x, ..
            },
            Descriptors::Binary {
                bytes_per_row: y, ..
            },
        ) => x == y,
        (Descriptors::Float { dims: x, .. }, Descriptors::Float { dims: y, .. }) => x == y,
        _ => false,
    }
}

/// Whole descriptor rows in a set (a zero width has none, so it never matches).
fn row_count(d: &Descriptors) -> usize {
    match d {
        Descriptors::Binary {
            data,
            bytes_per_row: w,
        } => data.len().checked_div(*w).unwrap_or(0),
        Descriptors::Float { data, dims } => data.len().checked_div(*dims).unwrap_or(0),
    }
}

/// Keypoint indices and search positions are packed into 32 bits (see [`Nearest`]): keypoints
/// from this index on are never matched (no image holds that many).
const MAX_KEYPOINTS: usize = u32::MAX as usize;

/// Distance key meaning "not comparable" (a float distance that is NaN or infinite): never a
/// candidate, as no key is smaller than a real one's.
const NO_DISTANCE: u32 = u32::MAX;

/// Distances between query rows and target rows, prepared once per matching call: query rows
/// stay in their own order, target rows are copied into the order the search visits them
/// (`target_rows[p]` is the descriptor row at position `p`), so a run of positions is one
/// contiguous block. A binary row is compared as 64-bit words (one `popcnt` each).
///
/// Distances are handed out as `u32` keys that order as the distances do: the bit count for
/// binary rows, the IEEE bits of the (non-negative) float distance otherwise.
trait Metric {
    /// A query row, fetched once per query.
    type Query: Copy;
    fn query(&self, i: usize) -> Self::Query;
    /// The keys from query `q` to the targets at positions `range`, in order.
    fn keys(&self, q: Self::Query, range: Range<usize>) -> impl Iterator<Item = u32> + '_;
    /// The distance a key (other than [`NO_DISTANCE`]) stands for.
    fn distance(key: u32) -> f32;

    /// Offers left keypoint `i`'s stereo candidates, the positions of `runs` (one per right
    /// row of its band), to `nn`, and `i` to each candidate's best-left slot in
    /// `best_for_right` (packed `key << 32 | i`).
    fn offer_stereo_runs(
        &self,
        q: Self::Query,
        runs: &[StereoRun],
        ys: &[f32],
        i: usize,
        best_for_right: &mut [u64],
        nn: &mut Nearest,
    ) where
        Self: Sized,
    {
        for run in runs {
            scalar_stereo_run(self, q, run, ys, i, best_for_right, nn);
        }
    }

    /// Offers the temporal candidates at positions `run` within `circle` to `nn`.
    fn offer_radius_run(
        &self,
        q: Self::Query,
        run: Range<usize>,
        xs: &[f32],
        ys: &[f32],
        circle: Circle,
        nn: &mut Nearest,
    ) where
        Self: Sized,
    {
        scalar_radius_run(self, q, run, xs, ys, circle, nn);
    }
}

/// One right row's candidates of a left keypoint: a candidate counts only if its row in `ys`
/// is within `band` (`None`: the band covers the whole row).
#[derive(Debug, Clone)]
struct StereoRun {
    positions: Range<usize>,
    band: Option<(f32, f32)>,
}

/// A search circle: centre and squared radius.
#[derive(Debug, Clone, Copy)]
struct Circle {
    x: f32,
    y: f32,
    r2: f32,
}

fn scalar_stereo_run<M: Metric>(
    metric: &M,
    q: M::Query,
    run: &StereoRun,
    ys: &[f32],
    i: usize,
    best_for_right: &mut [u64],
    nn: &mut Nearest,
) {
    let StereoRun {
        positions: run,
        band,
    } = run.clone();
    let candidates = ys[run.clone()]
        .iter()
        .zip(&mut best_for_right[run.clone()])
        .zip(metric.keys(q, run.clone()));
    match band {
        None => {
            for (p, ((_, right_best), key)) in run.zip(candidates) {
                let key = u64::from(key) << 32;
                nn.offer(key | p as u64);
                *right_best = (*right_best).min(key | i as u64);
            }
        }
        Some((y0, y1)) => {
            for (p, ((&yr, right_best), key)) in run.zip(candidates) {
                let in_band = yr >= y0 && yr <= y1;
                let key = u64::from(key) << 32;
                nn.offer(unless_not(in_band, key | p as u64));
                *right_best = (*right_best).min(unless_not(in_band, key | i as u64));
            }
        }
    }
}

fn scalar_radius_run<M: Metric>(
    metric: &M,
    q: M::Query,
    run: Range<usize>,
    xs: &[f32],
    ys: &[f32],
    circle: Circle,
    nn: &mut Nearest,
) {
    let candidates = xs[run.clone()]
        .iter()
        .zip(&ys[run.clone()])
        .zip(metric.keys(q, run.clone()));
    for (p, ((&x, &y), key)) in run.zip(candidates) {
        let (dx, dy) = (x - circle.x, y - circle.y);
        let inside = dx * dx + dy * dy <= circle.r2;
        nn.offer(unless_not(inside, u64::from(key) << 32 | p as u64));
    }
}

/// Eight bytes as a little-endian word.
#[inline(always)]
fn word(c: &[u8]) -> u64 {
    u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
}

/// Up to eight bytes as a little-endian word, zero-padded (padding adds no differing bits).
fn partial_word(c: &[u8]) -> u64 {
    let mut bytes = [0u8; 8];
    for (b, &v) in bytes.iter_mut().zip(c) {
        *b = v;
    }
    u64::from_le_bytes(bytes)
}

/// A binary row (at most `8 N` bytes) as `N` words. Whole words are read with fixed-size
/// loads: a copy of variable length per word costs a `memcpy` call each.
fn pack_words<const N: usize>(row: &[u8]) -> [u64; N] {
    let mut words = [0u64; N];
    if row.len() == 8 * N {
        // Whole words only (ORB, BRISK): no remainder to pad.
        for (w, c) in words.iter_mut().zip(row.chunks_exact(8)) {
            *w = word(c);
        }
        return words;
    }
    let mut chunks = row.chunks_exact(8);
    let mut k = 0;
    for (w, c) in words.iter_mut().zip(&mut chunks) {
        *w = word(c);
        k += 1;
    }
    if let Some(w) = words.get_mut(k) {
        *w = partial_word(chunks.remainder());
    }
    words
}

/// Word `k` of row `row` of `data` (rows of `width` bytes), zero-padded past the row's end;
/// 0 when the row is not whole.
fn row_word(data: &[u8], width: usize, row: usize, k: usize) -> u64 {
    let Some(row) = row
        .checked_mul(width)
        .and_then(|start| data.get(start..start.checked_add(width)?))
    else {
        return 0;
    };
    match row.get(8 * k..).map(|rest| &rest[..rest.len().min(8)]) {
        Some(c) if c.len() == 8 => word(c),
        Some(c) => partial_word(c),
        None => 0,
    }
}

/// The row at `r` of `data` (rows of `width`), if it is whole.
fn row_at<T>(data: &[T], width: usize, r: u32) -> Option<&[T]> {
    let start = (r as usize).checked_mul(width)?;
    data.get(start..start.checked_add(width)?)
}

/// Binary rows of at most `8 N` bytes (ORB: 32 bytes, `N` = 4; BRISK: 64, `N` = 8).
struct Words<const N: usize> {
    queries: Vec<[u64; N]>,
    targets: Vec<[u64; N]>,
    /// The targets word-major (word `k` of position `p` at `k * targets.len() + p`), eight
    /// positions to a vector, for the AVX-512 radius kernel; only when the CPU has them.
    by_word: Option<Vec<u64>>,
}

impl<const N: usize> Words<N> {
    fn new(queries: &[u8], targets: &[u8], width: usize, target_rows: &[u32], simd: Simd) -> Self {
        let targets: Vec<[u64; N]> = target_rows
            .iter()
            .map(|&r| row_at(targets, width, r).map_or([0; N], pack_words))
            .collect();
        let by_word = matches!(simd, Simd::Avx512).then(|| {
            (0..N)
                .flat_map(|k| targets.iter().map(move |t| t[k]))
                .collect()
        });
        Self {
            queries: queries.chunks_exact(width).map(pack_words).collect(),
            targets,
            by_word,
        }
    }
}

impl<const N: usize> Metric for Words<N> {
    type Query = [u64; N];

    #[inline]
    fn query(&self, i: usize) -> [u64; N] {
        self.queries[i]
    }

    #[inline]
    fn keys(&self, q: [u64; N], range: Range<usize>) -> impl Iterator<Item = u32> + '_ {
        self.targets[range].iter().map(move |t| {
            let mut bits = 0;
            for k in 0..N {
                bits += (q[k] ^ t[k]).count_ones();
            }
            bits
        })
    }

    fn distance(key: u32) -> f32 {
        key as f32
    }

    fn offer_radius_run(
        &self,
        q: [u64; N],
        run: Range<usize>,
        xs: &[f32],
        ys: &[f32],
        circle: Circle,
        nn: &mut Nearest,
    ) {
        #[cfg(target_arch = "x86_64")]
        if let Some(by_word) = &self.by_word {
            assert!(run.end <= xs.len() && run.end <= ys.len());
            assert!(run.end <= self.targets.len() && by_word.len() == N * self.targets.len());
            // SAFETY: `by_word` exists only when `Simd::detect` found the kernel's CPU
            // features; the asserts are the kernel's bounds requirements.
            unsafe {
                avx512::radius_run(&q, by_word, xs, ys, run, circle, nn);
            }
            return;
        }
        scalar_radius_run(self, q, run, xs, ys, circle, nn);
    }
}

/// Which vector kernels the binary metrics may use.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Simd {
    /// Plain Rust (also the reference the kernels are tested against).
    Scalar,
    /// AVX-512 with VPOPCNTQ: eight candidates per step.
    Avx512,
}

impl Simd {
    /// The best the running CPU supports.
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if avx512::available() {
            return Self::Avx512;
        }
        Self::Scalar
    }
}

/// Eight candidates per step: Hamming distances by VPOPCNTQ on word-major target rows, the
/// geometric test as a lane mask, and lane-wise packed two-nearest words merged at the end
/// of the run. Same arithmetic as the scalar loops (IEEE single precision, no fused
/// multiply-add), so the same candidates and keys.
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;
    use std::ops::Range;

    use super::{Circle, Nearest, RowBins, TileBounds, TileLeft};

    pub(super) fn available() -> bool {
        is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512vl")
            && is_x86_feature_detected!("avx512vpopcntdq")
    }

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
            let w = unsafe {
                _mm512_maskz_loadu_epi64(live, by_word.as_ptr().add(k * stride + p).cast())
            };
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

    /// One group of the row tiles of [`super::StereoTiles`] (`lefts`, sorted by column, their
    /// bands starting at right row `first_row`): for each right row of their bands, each run
    /// of up to eight positions of the row, the keypoints whose windows reach the run offer it
    /// as candidates (the lane mask tests each one's window and band), keeping their lane-wise
    /// two nearest in `state` and the run's best lefts in a register; each keypoint's words
    /// are merged into `nearest` at the end.
    ///
    /// # Safety
    /// The CPU has avx512f, avx512vl and avx512vpopcntdq; `by_word.len()` is `N` times and
    /// `best_for_right.len()` once `bins.xs.len()`; every keypoint has `last_row` below
    /// `bins.rows()` and `index` below `nearest.len()`.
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
        let stride = bins.xs.len();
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
                    // SAFETY: live lanes are below `row.end` ≤ `stride`, the length of `xs`,
                    // `ys`, `best_for_right` and of each word block of `by_word`; masked-off
                    // lanes are not accessed.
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
                            _mm512_maskz_loadu_epi64(
                                live,
                                by_word.as_ptr().add(k * stride + p).cast(),
                            )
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
                            keep = _mm256_mask_cmp_ps_mask::<_CMP_GE_OQ>(
                                keep,
                                y,
                                _mm256_set1_ps(l.y0),
                            );
                            keep = _mm256_mask_cmp_ps_mask::<_CMP_LE_OQ>(
                                keep,
                                y,
                                _mm256_set1_ps(l.y1),
                            );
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
                        let candidate =
                            _mm512_mask_mov_epi64(none, keep, with_high_dwords(at, bits));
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

    /// The AVX-512 [`super::Metric::offer_radius_run`] of binary rows.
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
}

/// Binary rows wider than 64 bytes: `words` 64-bit words a row.
struct ManyWords {
    words: usize,
    queries: Vec<u64>,
    targets: Vec<u64>,
}

impl ManyWords {
    fn new(queries: &[u8], targets: &[u8], width: usize, target_rows: &[u32]) -> Self {
        let words = width.div_ceil(8);
        let pack = |row: &[u8]| -> Vec<u64> { row.chunks(8).map(partial_word).collect() };
        Self {
            words,
            queries: queries.chunks_exact(width).flat_map(pack).collect(),
            targets: target_rows
                .iter()
                .flat_map(|&r| row_at(targets, width, r).map_or(vec![0; words], pack))
                .collect(),
        }
    }
}

impl Metric for ManyWords {
    type Query = usize;

    fn query(&self, i: usize) -> usize {
        i
    }

    fn keys(&self, q: usize, range: Range<usize>) -> impl Iterator<Item = u32> + '_ {
        let query = &self.queries[q * self.words..(q + 1) * self.words];
        self.targets[range.start * self.words..range.end * self.words]
            .chunks_exact(self.words)
            .map(move |t| query.iter().zip(t).map(|(a, b)| (a ^ b).count_ones()).sum())
    }

    fn distance(key: u32) -> f32 {
        key as f32
    }
}

/// Float rows (KAZE, SIFT), L2.
struct FloatRows<'a> {
    dims: usize,
    queries: &'a [f32],
    targets: Vec<f32>,
}

impl<'a> FloatRows<'a> {
    fn new(queries: &'a [f32], targets: &[f32], dims: usize, target_rows: &[u32]) -> Self {
        Self {
            dims,
            queries,
            targets: target_rows
                .iter()
                .flat_map(|&r| {
                    row_at(targets, dims, r).map_or(vec![f32::NAN; dims], <[f32]>::to_vec)
                })
                .collect(),
        }
    }
}

impl Metric for FloatRows<'_> {
    type Query = usize;

    fn query(&self, i: usize) -> usize {
        i
    }

    fn keys(&self, q: usize, range: Range<usize>) -> impl Iterator<Item = u32> + '_ {
        let query = &self.queries[q * self.dims..(q + 1) * self.dims];
        // A zero width has no rows (`row_count`), so this is never reached with `dims` = 0.
        self.targets[range.start * self.dims..range.end * self.dims]
            .chunks_exact(self.dims.max(1))
            .map(move |t| {
                let d = euclidean(query, t);
                // Non-negative floats order as their bits; NaN and ∞ were never candidates.
                if d < f32::INFINITY {
                    d.to_bits()
                } else {
                    NO_DISTANCE
                }
            })
    }

    fn distance(key: u32) -> f32 {
        f32::from_bits(key)
    }
}

/// Work that needs a [`Metric`], run with the fastest one for the descriptors' kind and width.
trait WithMetric {
    type Output;
    fn run<M: Metric>(self, metric: &M) -> Self::Output;
}

/// Runs `work` with the metric between `queries` (own order) and the `target_rows` of
/// `targets` (search order). The sets must be [`compatible`].
fn with_metric<W: WithMetric>(
    queries: &Descriptors,
    targets: &Descriptors,
    target_rows: &[u32],
    simd: Simd,
    work: W,
) -> W::Output {
    match (queries, targets) {
        (
            Descriptors::Binary {
                data: dq,
                bytes_per_row: w,
            },
            Descriptors::Binary { data: dt, .. },
        ) => match *w {
            1..=8 => work.run(&Words::<1>::new(dq, dt, *w, target_rows, simd)),
            9..=16 => work.run(&Words::<2>::new(dq, dt, *w, target_rows, simd)),
            17..=32 => work.run(&Words::<4>::new(dq, dt, *w, target_rows, simd)),
            33..=64 => work.run(&Words::<8>::new(dq, dt, *w, target_rows, simd)),
            // Zero width: no rows, so nothing is compared.
            _ => work.run(&ManyWords::new(dq, dt, (*w).max(1), target_rows)),
        },
        (Descriptors::Float { data: dq, dims }, Descriptors::Float { data: dt, .. }) => {
            work.run(&FloatRows::new(dq, dt, *dims, target_rows))
        }
        // Incompatible kinds: nothing is comparable (the callers return before this).
        _ => work.run(&Words::<1>::new(&[], &[], 1, &[], Simd::Scalar)),
    }
}

/// The two nearest candidates of a query, packed as `key << 32 | position` so that plain
/// `min`/`max` keep them: the smallest word is the nearest, ties going to the smallest
/// position (the first visited), and the second smallest word carries the second smallest
/// distance (equal to the best on a tie, as when candidates are offered one by one).
#[derive(Debug, Clone, Copy)]
struct Nearest {
    best: u64,
    second: u64,
}

/// A packed word that is never a candidate.
const NONE: u64 = u64::MAX;

impl Nearest {
    const EMPTY: Self = Self {
        best: NONE,
        second: NONE,
    };

    /// Offers `word`; [`NONE`] changes nothing.
    #[inline(always)]
    fn offer(&mut self, word: u64) {
        self.second = self.second.min(self.best.max(word));
        self.best = self.best.min(word);
    }

    /// The best position and distance key, when there is a comparable candidate.
    fn best(&self) -> Option<(usize, u32)> {
        let key = (self.best >> 32) as u32;
        (key != NO_DISTANCE).then_some(((self.best & 0xffff_ffff) as usize, key))
    }

    /// Lowe's ratio test on the best and second distances; a single candidate passes
    /// (geometry already bounded the search).
    fn passes<M: Metric>(&self, ratio: f64) -> Option<(usize, f32)> {
        let (position, key) = self.best()?;
        let best = M::distance(key);
        let second_key = (self.second >> 32) as u32;
        let passes = second_key == NO_DISTANCE
            || f64::from(best) < ratio * f64::from(M::distance(second_key));
        passes.then_some((position, best))
    }
}

/// `word`, or [`NONE`] when `keep` is false (branch-free).
#[inline(always)]
fn unless_not(keep: bool, word: u64) -> u64 {
    word | u64::from(!keep).wrapping_neg()
}

/// A left–right correspondence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMatch {
    pub left: usize,
    pub right: usize,
    pub distance: f32,
}

/// Matches left keypoints to right keypoints of a rectified pair: candidates lie within
/// `max_row_difference_px` of the left row and at a disparity `x_l − x_r` in
/// `[min_disparity_px, max_disparity_px]`; k = 2 ratio test, then an optional left–right check.
/// A keypoint with a non-finite position or without a descriptor row is never matched; nor is
/// a right keypoint beyond [`MAX_IMAGE_ROWS`].
pub fn stereo_match(
    left: &[Keypoint],
    left_desc: &Descriptors,
    right: &[Keypoint],
    right_desc: &Descriptors,
    params: &StereoMatchParams,
) -> Vec<StereoMatch> {
    stereo_match_using(left, left_desc, right, right_desc, params, Simd::detect())
}

fn stereo_match_using(
    left: &[Keypoint],
    left_desc: &Descriptors,
    right: &[Keypoint],
    right_desc: &Descriptors,
    params: &StereoMatchParams,
    simd: Simd,
) -> Vec<StereoMatch> {
    if left.is_empty() || right.is_empty() || !compatible(left_desc, right_desc) {
        return Vec::new();
    }
    let right_rows = row_count(right_desc);
    let bins = RowBins::new(right, |j, k| {
        j < right_rows && k.x.is_finite() && k.y.is_finite() && k.y < MAX_IMAGE_ROWS
    });
    #[cfg(target_arch = "x86_64")]
    if simd == Simd::Avx512 {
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
    with_metric(
        left_desc,
        right_desc,
        &bins.index,
        simd,
        StereoJob {
            left,
            left_rows: row_count(left_desc),
            bins: &bins,
            params,
        },
    )
}

struct StereoJob<'a> {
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

/// Binary stereo matching by row tiles, with the AVX-512 kernel [`avx512::stereo_tiles`]:
/// left keypoints whose bands start at the same right row form a group, and each group meets
/// each run of eight right positions of its rows once, for all its keypoints whose disparity
/// windows reach the run. The target words of the run, its best-left words and the group's
/// two-nearest words stay in registers or in one small array, and no per-keypoint run set-up
/// is needed: the left keypoints of a group are sorted by column, so the ones a run reaches
/// are a sliding range. Same candidates and packed keys as [`StereoJob`], so the same result.
#[cfg(target_arch = "x86_64")]
struct StereoTiles<'a> {
    left: &'a [Keypoint],
    left_bytes: &'a [u8],
    right_bytes: &'a [u8],
    width: usize,
    bins: &'a RowBins,
    params: &'a StereoMatchParams,
}

/// A left keypoint as the tile kernel reads it: its candidates' window and its descriptor.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
struct TileLeft<const N: usize> {
    x0: f32,
    x1: f32,
    y0: f32,
    y1: f32,
    /// The last right row of its band.
    last_row: usize,
    index: usize,
    words: [u64; N],
}

#[cfg(target_arch = "x86_64")]
impl StereoTiles<'_> {
    /// Only called when `Simd::detect` found AVX-512 with VPOPCNTQ, with rows of at most
    /// `8 N` bytes.
    fn run<const N: usize>(self) -> Vec<StereoMatch> {
        let StereoTiles {
            left,
            left_bytes,
            right_bytes,
            width,
            bins,
            params,
        } = self;
        let rows = bins.rows();
        if rows == 0 || width == 0 {
            return Vec::new();
        }
        let window = StereoWindow::new(params, rows);
        let matchable = left.len().min(left_bytes.len() / width).min(MAX_KEYPOINTS);
        // The keypoints that may have candidates, grouped by the first right row of their
        // band (counting sort), as (column key, index) words.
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
        // Word-major target rows (word `k` of position `p` at `k * len + p`).
        // Written word block by word block: no zero fill first, no scattered writes.
        let len = bins.len();
        let mut by_word = Vec::with_capacity(N * len);
        for k in 0..N {
            by_word.extend(
                bins.index
                    .iter()
                    .map(|&j| row_word(right_bytes, width, j as usize, k)),
            );
        }
        let mut best_for_right = vec![NONE; len];
        let mut nearest = vec![Nearest::EMPTY; left.len()];
        let mut group = Vec::new();
        let mut state = Vec::new();
        let mut bounds = TileBounds::default();
        for first in 0..rows {
            let keys = &mut order[starts[first]..starts[first + 1]];
            if keys.is_empty() {
                continue;
            }
            // By column: the kernel's sliding range needs `x0` and `x1` non-decreasing
            // (rounding is monotone).
            keys.sort_unstable();
            group.clear();
            group.extend(
                keys.iter()
                    .map(|&key| entries[(key & 0xffff_ffff) as usize]),
            );
            assert!(by_word.len() == N * bins.xs.len() && best_for_right.len() == bins.xs.len());
            assert!(group
                .iter()
                .all(|l| l.last_row < rows && l.index < nearest.len()));
            // SAFETY: `StereoTiles` runs only when `Simd::detect` found the kernel's CPU
            // features; the asserts are its bounds requirements (the bins' rows are within
            // `xs` and `ys`).
            unsafe {
                avx512::stereo_tile_group(
                    &group,
                    first,
                    bins,
                    &by_word,
                    &mut best_for_right,
                    &mut nearest,
                    &mut state,
                    &mut bounds,
                );
            }
        }
        stereo_results::<Words<N>>(&nearest, &best_for_right, bins, params)
    }
}

/// Scratch for the tile kernel: a group's `x0` and `x1`, each padded to whole vectors.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Default)]
struct TileBounds {
    x0: Vec<f32>,
    x1: Vec<f32>,
}

/// A word that orders as the column does: the order of `f32::total_cmp`.
fn column_key(x: f32) -> u32 {
    let bits = x.to_bits();
    if bits >> 31 == 1 {
        !bits
    } else {
        bits | 1 << 31
    }
}

/// The stereo candidates of a left keypoint: right keypoints with `x0 ≤ x ≤ x1` and
/// `y0 ≤ y ≤ y1`, all of them in the right rows `rows`.
#[derive(Debug, Clone)]
struct Candidates {
    x0: f32,
    x1: f32,
    y0: f32,
    y1: f32,
    rows: std::ops::RangeInclusive<usize>,
}

/// The band and disparity range of a matching call, in the single precision both matchers
/// compare in.
struct StereoWindow {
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
fn stereo_results<M: Metric>(
    nearest: &[Nearest],
    best_for_right: &[u64],
    bins: &RowBins,
    params: &StereoMatchParams,
) -> Vec<StereoMatch> {
    nearest
        .iter()
        .enumerate()
        .filter_map(|(i, nn)| {
            let (p, distance) = nn.passes::<M>(params.ratio)?;
            let mutual = (best_for_right[p] & 0xffff_ffff) as usize == i;
            (mutual || !params.left_right_check).then(|| StereoMatch {
                left: i,
                right: bins.index[p] as usize,
                distance,
            })
        })
        .collect()
}

/// Keypoints binned by integer row, each row's entries sorted by column (then index), with
/// their columns, rows and indices copied into that order.
struct RowBins {
    /// `starts[r]..starts[r + 1]` are the positions of row `r`.
    starts: Vec<usize>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    /// Keypoint index at each position.
    index: Vec<u32>,
}

/// Rows beyond this are not image rows (a keypoint there is malformed and never a candidate):
/// the bound keeps the row table small whatever the input.
const MAX_IMAGE_ROWS: f32 = 1_048_576.0;

impl RowBins {
    /// Bins the keypoints `keep` accepts (it must reject non-finite positions). Rows are
    /// clamped to [`MAX_IMAGE_ROWS`], so the table stays small whatever `keep` lets through.
    fn new(points: &[Keypoint], keep: impl Fn(usize, &Keypoint) -> bool) -> Self {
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

    fn rows(&self) -> usize {
        self.starts.len() - 1
    }

    fn len(&self) -> usize {
        self.index.len()
    }

    fn row(&self, r: usize) -> Range<usize> {
        self.starts[r]..self.starts[r + 1]
    }

    /// The positions of row `r` with a column in `[x0, x1]` (none if `x1` is NaN; a NaN `x0`
    /// bounds nothing). The row
    /// is sorted by column, so both ends are counts of a prefix: counted branch-free for a
    /// short row (a search's unpredictable exits cost more there), binary search otherwise.
    fn columns_within(&self, r: usize, x0: f32, x1: f32) -> Range<usize> {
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

/// A uniform grid over keypoint positions for radius queries: one array of point indices,
/// cell by cell (row-major), each cell's in increasing index order.
pub struct KeypointGrid {
    cell: f32,
    cols: usize,
    rows: usize,
    /// `starts[c]..starts[c + 1]` are the positions of cell `c` in `entries`.
    starts: Vec<usize>,
    entries: Vec<usize>,
}

impl KeypointGrid {
    pub fn new(points: &[(f32, f32)], width: u32, height: u32, cell: f32) -> Self {
        let cell = cell.max(1.0);
        let cols = ((width as f32 / cell).ceil() as usize).max(1);
        let rows = ((height as f32 / cell).ceil() as usize).max(1);
        let cells: Vec<Option<usize>> = points
            .iter()
            .map(|&(x, y)| Self::cell_of(x, y, cell, cols, rows))
            .collect();
        let mut starts = vec![0usize; cols * rows + 1];
        for c in cells.iter().flatten() {
            starts[c + 1] += 1;
        }
        for c in 0..cols * rows {
            starts[c + 1] += starts[c];
        }
        let mut fill = starts.clone();
        let mut entries = vec![0usize; starts[cols * rows]];
        for (i, c) in cells.iter().enumerate() {
            if let Some(c) = *c {
                entries[fill[c]] = i;
                fill[c] += 1;
            }
        }
        Self {
            cell,
            cols,
            rows,
            starts,
            entries,
        }
    }

    fn cell_of(x: f32, y: f32, cell: f32, cols: usize, rows: usize) -> Option<usize> {
        if !(x.is_finite() && y.is_finite()) || x < 0.0 || y < 0.0 {
            return None;
        }
        let (cx, cy) = ((x / cell) as usize, (y / cell) as usize);
        (cx < cols && cy < rows).then_some(cy * cols + cx)
    }

    /// Calls `f` with every point index whose cell overlaps the square of half-side `radius`,
    /// cell row by cell row, then by cell column, then by index.
    pub fn for_each_near(&self, x: f32, y: f32, radius: f32, mut f: impl FnMut(usize)) {
        for run in self.runs_near(x, y, radius) {
            for &i in &self.entries[run] {
                f(i);
            }
        }
    }

    /// The positions in `entries` of the cells overlapping the square of half-side `radius`:
    /// one run per cell row (the row's overlapping cells are adjacent), in visiting order.
    fn runs_near(&self, x: f32, y: f32, radius: f32) -> impl Iterator<Item = Range<usize>> + '_ {
        let mut cells = None;
        if x.is_finite() && y.is_finite() {
            let x0 = ((x - radius) / self.cell).floor().max(0.0) as usize;
            let x1 = (((x + radius) / self.cell).floor().max(0.0) as usize).min(self.cols - 1);
            let y0 = ((y - radius) / self.cell).floor().max(0.0) as usize;
            let y1 = (((y + radius) / self.cell).floor().max(0.0) as usize).min(self.rows - 1);
            if x0 <= x1 {
                cells = Some((x0, x1, y0..=y1));
            }
        }
        cells.into_iter().flat_map(move |(x0, x1, cell_rows)| {
            cell_rows.map(move |cy| {
                let row = cy * self.cols;
                self.starts[row + x0]..self.starts[row + x1 + 1]
            })
        })
    }
}

/// A correspondence between a query (a previous-frame feature) and a target keypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusMatch {
    pub query: usize,
    pub target: usize,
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
    let search = RadiusSearch {
        grid,
        radius,
        ratio,
    };
    radius_match_using(
        predicted,
        query_desc,
        targets,
        target_desc,
        &search,
        Simd::detect(),
    )
}

/// Where and how [`radius_match`] searches.
struct RadiusSearch<'a> {
    grid: &'a KeypointGrid,
    radius: f32,
    ratio: f64,
}

fn radius_match_using(
    predicted: &[Option<(f32, f32)>],
    query_desc: &Descriptors,
    targets: &[Keypoint],
    target_desc: &Descriptors,
    search: &RadiusSearch,
    simd: Simd,
) -> Vec<RadiusMatch> {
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
        simd,
        RadiusJob {
            predicted,
            query_rows: row_count(query_desc),
            xs: entries.iter().map(|&t| position(t).0).collect(),
            ys: entries.iter().map(|&t| position(t).1).collect(),
            grid,
            radius,
            ratio,
        },
    )
}

struct RadiusJob<'a> {
    predicted: &'a [Option<(f32, f32)>],
    query_rows: usize,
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
            xs,
            ys,
            grid,
            radius,
            ratio,
        } = self;
        let r2 = radius * radius;
        let positions = xs.len();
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
            if let Some((p, distance)) = nn.passes::<M>(ratio) {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn kp(x: f32, y: f32) -> Keypoint {
        Keypoint {
            x,
            y,
            size: 7.0,
            angle: 0.0,
            response: 1.0,
            octave: 0,
            class_id: -1,
        }
    }

    fn binary(rows: &[[u8; 8]]) -> Descriptors {
        Descriptors::Binary {
            data: rows.iter().flatten().copied().collect(),
            bytes_per_row: 8,
        }
    }

    #[test]
    fn word_rows_agree_with_the_byte_distance() {
        // 8-byte, 32-byte (ORB), 64-byte (BRISK), 61-byte (AKAZE) and 80-byte rows: the
        // word-wise distance must equal the byte-wise one, including a partial last word, with
        // the target rows in the search's order (here reversed).
        for width in [8usize, 32, 61, 64, 80] {
            let row = |seed: u64| -> Vec<u8> {
                let mut s = seed;
                (0..width)
                    .map(|_| {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        (s >> 56) as u8
                    })
                    .collect()
            };
            let a = Descriptors::Binary {
                data: [row(1), row(2)].concat(),
                bytes_per_row: width,
            };
            let b = Descriptors::Binary {
                data: [row(3), row(4), row(5)].concat(),
                bytes_per_row: width,
            };
            let fast = with_metric(
                &a,
                &b,
                &[2, 1, 0],
                Simd::detect(),
                Table {
                    queries: 2,
                    targets: 3,
                },
            );
            let slow: Vec<f32> = (0..2)
                .flat_map(|i| (0..3).map(move |j| (i, 2 - j)))
                .map(|(i, j)| descriptor_distance(&a, i, &b, j))
                .collect();
            assert_eq!(fast, slow, "width {width}");
            assert!(slow.iter().all(|&d| d > 0.0));
        }
    }

    /// Every query's distances to every target position, through a [`Metric`].
    struct Table {
        queries: usize,
        targets: usize,
    }

    impl WithMetric for Table {
        type Output = Vec<f32>;
        fn run<M: Metric>(self, m: &M) -> Vec<f32> {
            (0..self.queries)
                .flat_map(|i| m.keys(m.query(i), 0..self.targets).collect::<Vec<_>>())
                .map(|key| {
                    if key == NO_DISTANCE {
                        f32::INFINITY
                    } else {
                        M::distance(key)
                    }
                })
                .collect()
        }
    }

    #[test]
    fn float_rows_agree_with_the_plain_distance() {
        let a = Descriptors::Float {
            data: vec![0.0, 1.0, 2.5, -3.0, 0.25, 7.0],
            dims: 3,
        };
        let b = Descriptors::Float {
            data: vec![1.0, 1.0, 1.0, 0.0, 1.0, 2.5, f32::NAN, 0.0, 0.0],
            dims: 3,
        };
        let fast = with_metric(
            &a,
            &b,
            &[0, 1, 2],
            Simd::detect(),
            Table {
                queries: 2,
                targets: 3,
            },
        );
        let slow: Vec<f32> = (0..2)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| descriptor_distance(&a, i, &b, j))
            .map(|d| if d.is_nan() { f32::INFINITY } else { d })
            .collect();
        assert_eq!(fast, slow);
        assert_eq!(fast[1], 0.0);
    }

    #[test]
    fn stereo_candidates_span_the_band_rows_and_the_disparity_range() {
        // One left keypoint; right keypoints on both band edges, just outside them, and at
        // both disparity limits: exactly the inside ones are candidates (all equal descriptors
        // would tie, so give each a distinct distance and check which is chosen).
        let params = StereoMatchParams {
            ratio: 1.0,
            left_right_check: false,
            ..StereoMatchParams::default()
        };
        let band = params.max_row_difference_px as f32;
        let (dmin, dmax) = (
            params.min_disparity_px as f32,
            params.max_disparity_px as f32,
        );
        let (x, y) = (400.0f32, 100.0f32);
        let right = vec![
            kp(x - dmin - 0.01, y),        // inside, smallest disparity
            kp(x - dmax + 0.01, y + band), // inside, largest disparity, band edge
            kp(x - 10.0, y - band - 0.01), // outside the band
            kp(x - dmax - 1.0, y),         // beyond the largest disparity
            kp(x + 1.0, y),                // negative disparity
        ];
        let query = [0u8; 8];
        for inside in [0usize, 1] {
            // The candidate under test is the nearest descriptor: 1 bit; others 2..6 bits,
            // except the outside ones, which are the nearest of all (0 bits) yet must not win.
            let rows: Vec<[u8; 8]> = (0..right.len())
                .map(|j| {
                    let bits: u8 = if j == inside {
                        1
                    } else if j < 2 {
                        3
                    } else {
                        0
                    };
                    [(1u16 << bits).wrapping_sub(1) as u8, 0, 0, 0, 0, 0, 0, 0]
                })
                .collect();
            let m = stereo_match(
                &[kp(x, y)],
                &binary(&[query]),
                &right,
                &binary(&rows),
                &params,
            );
            assert_eq!(m.len(), 1);
            assert_eq!(m[0].right, inside);
        }
    }

    #[test]
    fn malformed_keypoint_rows_are_never_candidates() {
        let left = vec![kp(100.0, 50.0)];
        let a = [0x5au8; 8];
        for y in [f32::NAN, f32::INFINITY, 1e30, -1e30] {
            let right = vec![kp(90.0, y), kp(90.0, 50.0)];
            let m = stereo_match(
                &left,
                &binary(&[a]),
                &right,
                &binary(&[a, a]),
                &StereoMatchParams::default(),
            );
            assert_eq!(m.len(), 1, "y = {y}");
            assert_eq!(m[0].right, 1, "y = {y}");
        }
    }

    #[test]
    fn hamming_counts_bits() {
        assert_eq!(hamming(&[0xff, 0x00, 0x0f], &[0x00, 0x00, 0xff]), 12);
        assert_eq!(hamming(&[1; 32], &[1; 32]), 0);
        assert_eq!(hamming(&[0u8; 32], &[0xffu8; 32]), 256);
    }

    #[test]
    fn stereo_match_respects_band_disparity_and_ratio() {
        let a = [0b1010_1010u8; 8];
        let b = [0b0101_0101u8; 8];
        let left = vec![kp(100.0, 50.0), kp(200.0, 80.0)];
        let left_desc = binary(&[a, b]);
        // Right 0: same descriptor as left 0 at disparity 10 (match). Right 1: same descriptor
        // as left 0 but 5 rows off (outside the band). Right 2: matches left 1 but at negative
        // disparity (impossible).
        let right = vec![kp(90.0, 50.5), kp(95.0, 55.0), kp(210.0, 80.0)];
        let right_desc = binary(&[a, a, b]);
        let m = stereo_match(
            &left,
            &left_desc,
            &right,
            &right_desc,
            &StereoMatchParams::default(),
        );
        assert_eq!(
            m,
            vec![StereoMatch {
                left: 0,
                right: 0,
                distance: 0.0
            }]
        );
    }

    #[test]
    fn ambiguous_stereo_candidates_fail_the_ratio_test() {
        let a = [0xaau8; 8];
        let left = vec![kp(100.0, 50.0)];
        let right = vec![kp(90.0, 50.0), kp(80.0, 50.0)];
        let m = stereo_match(
            &left,
            &binary(&[a]),
            &right,
            &binary(&[a, a]),
            &StereoMatchParams::default(),
        );
        assert!(m.is_empty());
    }

    #[test]
    fn left_right_check_keeps_the_mutual_best() {
        let a = [0x00u8; 8];
        let mut near_a = a;
        near_a[0] = 0b1;
        let left = vec![kp(100.0, 50.0), kp(101.0, 50.0)];
        let right = vec![kp(90.0, 50.0)];
        let params = StereoMatchParams::default();
        let m = stereo_match(&left, &binary(&[near_a, a]), &right, &binary(&[a]), &params);
        assert_eq!(m.iter().map(|m| m.left).collect::<Vec<_>>(), vec![1]);
        let no_check = StereoMatchParams {
            left_right_check: false,
            ..params
        };
        assert_eq!(
            stereo_match(
                &left,
                &binary(&[near_a, a]),
                &right,
                &binary(&[a]),
                &no_check
            )
            .len(),
            2
        );
    }

    #[test]
    fn radius_match_searches_only_near_the_prediction() {
        let a = [0x0fu8; 8];
        let targets = vec![kp(10.0, 10.0), kp(300.0, 100.0)];
        let target_desc = binary(&[a, a]);
        let pts: Vec<(f32, f32)> = targets.iter().map(|k| (k.x, k.y)).collect();
        let grid = KeypointGrid::new(&pts, 400, 200, 32.0);
        let predicted = vec![Some((305.0, 98.0)), Some((150.0, 150.0)), None];
        let m = radius_match(
            &predicted,
            &binary(&[a, a, a]),
            &targets,
            &target_desc,
            &grid,
            20.0,
            0.8,
        );
        assert_eq!(
            m,
            vec![RadiusMatch {
                query: 0,
                target: 1,
                distance: 0.0
            }]
        );
    }

    /// The plain definition the matchers must reproduce: candidates offered one at a time, in
    /// visiting order, to a branchy two-nearest; a candidate's best query by strict `<` in
    /// query order.
    #[derive(Clone, Copy)]
    struct OneByOne {
        best: usize,
        best_distance: f32,
        second_distance: f32,
    }

    impl OneByOne {
        fn new() -> Self {
            Self {
                best: usize::MAX,
                best_distance: f32::INFINITY,
                second_distance: f32::INFINITY,
            }
        }

        fn offer(&mut self, index: usize, distance: f32) {
            if distance < self.best_distance {
                self.second_distance = self.best_distance;
                self.best_distance = distance;
                self.best = index;
            } else if distance < self.second_distance {
                self.second_distance = distance;
            }
        }

        fn passes(&self, ratio: f64) -> bool {
            self.best != usize::MAX
                && (self.second_distance.is_infinite()
                    || f64::from(self.best_distance) < ratio * f64::from(self.second_distance))
        }
    }

    /// Brute-force stereo matching: every right keypoint is tested against every left one;
    /// candidates are visited by (integer row, column, index).
    fn brute_force_stereo(
        left: &[Keypoint],
        left_desc: &Descriptors,
        right: &[Keypoint],
        right_desc: &Descriptors,
        params: &StereoMatchParams,
    ) -> Vec<StereoMatch> {
        let band = params.max_row_difference_px as f32;
        let (dmin, dmax) = (
            params.min_disparity_px as f32,
            params.max_disparity_px as f32,
        );
        let row_of = |y: f32| y.max(0.0) as usize;
        let mut best_for_right = vec![(f32::INFINITY, usize::MAX); right.len()];
        let mut nearest = Vec::new();
        for (i, kl) in left.iter().enumerate() {
            let mut candidates: Vec<usize> = (0..right.len())
                .filter(|&j| {
                    let kr = &right[j];
                    kr.x.is_finite()
                        && kr.y.is_finite()
                        && kr.y < MAX_IMAGE_ROWS
                        && kr.y >= kl.y - band
                        && kr.y <= kl.y + band
                        && kr.x >= kl.x - dmax
                        && kr.x <= kl.x - dmin
                })
                .collect();
            candidates.sort_by(|&a, &b| {
                row_of(right[a].y)
                    .cmp(&row_of(right[b].y))
                    .then(right[a].x.total_cmp(&right[b].x))
                    .then(a.cmp(&b))
            });
            let mut nn = OneByOne::new();
            for j in candidates {
                let d = descriptor_distance(left_desc, i, right_desc, j);
                nn.offer(j, d);
                if d < best_for_right[j].0 {
                    best_for_right[j] = (d, i);
                }
            }
            nearest.push(nn);
        }
        nearest
            .iter()
            .enumerate()
            .filter(|(_, nn)| nn.passes(params.ratio))
            .filter(|(i, nn)| !params.left_right_check || best_for_right[nn.best].1 == *i)
            .map(|(i, nn)| StereoMatch {
                left: i,
                right: nn.best,
                distance: nn.best_distance,
            })
            .collect()
    }

    /// Brute-force radius matching over a grid of `cell` px: targets in the cells overlapping
    /// the query's square, within the circle, visited by (cell, index).
    #[allow(clippy::too_many_arguments)]
    fn brute_force_radius(
        predicted: &[Option<(f32, f32)>],
        query_desc: &Descriptors,
        targets: &[Keypoint],
        target_desc: &Descriptors,
        (width, height, cell): (u32, u32, f32),
        radius: f32,
        ratio: f64,
    ) -> Vec<RadiusMatch> {
        let cell = cell.max(1.0);
        let cols = ((width as f32 / cell).ceil() as usize).max(1);
        let rows = ((height as f32 / cell).ceil() as usize).max(1);
        let cell_xy = |x: f32, y: f32| -> Option<(usize, usize)> {
            if !(x.is_finite() && y.is_finite()) || x < 0.0 || y < 0.0 {
                return None;
            }
            let (cx, cy) = ((x / cell) as usize, (y / cell) as usize);
            (cx < cols && cy < rows).then_some((cx, cy))
        };
        let r2 = radius * radius;
        let mut best_for_target: Vec<Option<RadiusMatch>> = vec![None; targets.len()];
        for (q, pos) in predicted.iter().enumerate() {
            let Some((px, py)) = *pos else { continue };
            if !(px.is_finite() && py.is_finite()) {
                continue;
            }
            let x0 = ((px - radius) / cell).floor().max(0.0) as usize;
            let y0 = ((py - radius) / cell).floor().max(0.0) as usize;
            let x1 = (((px + radius) / cell).floor().max(0.0) as usize).min(cols - 1);
            let y1 = (((py + radius) / cell).floor().max(0.0) as usize).min(rows - 1);
            let mut candidates: Vec<(usize, usize)> = (0..targets.len())
                .filter_map(|t| {
                    let (cx, cy) = cell_xy(targets[t].x, targets[t].y)?;
                    let (dx, dy) = (targets[t].x - px, targets[t].y - py);
                    (cx >= x0 && cx <= x1 && cy >= y0 && cy <= y1 && dx * dx + dy * dy <= r2)
                        .then_some((cy * cols + cx, t))
                })
                .collect();
            candidates.sort();
            let mut nn = OneByOne::new();
            for (_, t) in candidates {
                nn.offer(t, descriptor_distance(query_desc, q, target_desc, t));
            }
            if !nn.passes(ratio) {
                continue;
            }
            let candidate = RadiusMatch {
                query: q,
                target: nn.best,
                distance: nn.best_distance,
            };
            let slot = &mut best_for_target[nn.best];
            if slot.is_none_or(|m| candidate.distance < m.distance) {
                *slot = Some(candidate);
            }
        }
        let mut out: Vec<RadiusMatch> = best_for_target.into_iter().flatten().collect();
        out.sort_by_key(|m| m.query);
        out
    }

    /// A small deterministic generator (PCG-style LCG).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> u32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 33) as u32
        }

        fn below(&mut self, n: u32) -> u32 {
            self.next() % n
        }

        /// A coordinate in `[0, extent)`: whole pixels half the time (ties and band edges, as
        /// FAST gives), else quarter pixels (as pyramid levels give).
        fn coordinate(&mut self, extent: u32) -> f32 {
            if self.below(2) == 0 {
                self.below(extent) as f32
            } else {
                self.below(extent * 4) as f32 / 4.0
            }
        }
    }

    /// `n` descriptor rows drawn from a palette of `distinct` rows, so distances tie often.
    fn palette_descriptors(
        rng: &mut Lcg,
        n: usize,
        distinct: u32,
        float: bool,
        width: usize,
    ) -> Descriptors {
        let pick: Vec<u32> = (0..n).map(|_| rng.below(distinct)).collect();
        if float {
            let dims = 5;
            let palette: Vec<f32> = (0..distinct as usize * dims)
                .map(|_| rng.below(3) as f32)
                .collect();
            Descriptors::Float {
                data: pick
                    .iter()
                    .flat_map(|&p| palette[p as usize * dims..][..dims].to_vec())
                    .collect(),
                dims,
            }
        } else {
            // Rows a few bits apart, so the ratio test passes some and fails others.
            let palette: Vec<u8> = (0..distinct as usize * width)
                .map(|_| [0x00u8, 0x01, 0x03, 0x80][rng.below(4) as usize])
                .collect();
            Descriptors::Binary {
                data: pick
                    .iter()
                    .flat_map(|&p| palette[p as usize * width..][..width].to_vec())
                    .collect(),
                bytes_per_row: width,
            }
        }
    }

    fn random_keypoints(rng: &mut Lcg, n: usize, width: u32, height: u32) -> Vec<Keypoint> {
        (0..n)
            .map(|_| kp(rng.coordinate(width), rng.coordinate(height)))
            .collect()
    }

    #[test]
    fn stereo_match_equals_brute_force_with_ties() {
        for float in [false, true] {
            for seed in 0..60u64 {
                let mut rng = Lcg(seed);
                // Mostly short rows; every third case rows of over 64 entries (binary search).
                let (width, height, n) = if seed % 3 == 2 {
                    (400, 3, 200)
                } else {
                    (80, 16, 60)
                };
                let (n_left, n_right) = (n + rng.below(60) as usize, n + rng.below(60) as usize);
                let left = random_keypoints(&mut rng, n_left, width, height);
                let right = random_keypoints(&mut rng, n_right, width, height);
                let distinct = 2 + rng.below(4);
                // ORB's 32 bytes mostly; also one-word, partial-word and BRISK's 64-byte rows.
                let width = [32, 8, 32, 61, 32, 64][seed as usize % 6];
                let left_desc = palette_descriptors(&mut rng, left.len(), distinct, float, width);
                let right_desc = palette_descriptors(&mut rng, right.len(), distinct, float, width);
                let params = StereoMatchParams {
                    ratio: [0.8, 1.0][seed as usize % 2],
                    left_right_check: seed % 3 != 0,
                    max_row_difference_px: [0.0, 1.0, 2.0, 2.5][seed as usize % 4],
                    min_disparity_px: 0.5,
                    max_disparity_px: 20.0,
                    ..StereoMatchParams::default()
                };
                let slow = brute_force_stereo(&left, &left_desc, &right, &right_desc, &params);
                // The plain-Rust path and the vector kernels (where the CPU has them).
                for simd in [Simd::Scalar, Simd::detect()] {
                    let fast =
                        stereo_match_using(&left, &left_desc, &right, &right_desc, &params, simd);
                    assert_eq!(fast, slow, "seed {seed}, float {float}, {simd:?}");
                }
                if seed == 1 {
                    assert!(!slow.is_empty(), "the case must match something");
                }
            }
        }
    }

    #[test]
    fn stereo_tiles_equal_brute_force_on_dense_whole_pixel_rows() {
        // FAST-like frames: whole-pixel positions, ≈ 40 keypoints a row (several runs of
        // eight right positions a row, and groups of more than 16 left keypoints, the first
        // group mixing three left rows), descriptors from a small palette (ties), and right
        // keypoints exactly on the edges of left keypoints' bands and disparity ranges, and
        // just past them.
        let mut matched = 0;
        for seed in 0..12u64 {
            let mut rng = Lcg(seed ^ 0x7113);
            let (width, height) = (160u32, 8u32);
            let whole = |rng: &mut Lcg, n: usize| -> Vec<Keypoint> {
                (0..n)
                    .map(|_| kp(rng.below(width) as f32, rng.below(height) as f32))
                    .collect()
            };
            let left = whole(&mut rng, 300);
            let mut right = whole(&mut rng, 300);
            for kl in &left[..40] {
                right.extend([
                    kp(kl.x - 20.0, kl.y + 2.0),
                    kp(kl.x - 1.0, kl.y - 2.0),
                    kp(kl.x - 20.5, kl.y),
                    kp(kl.x - 0.5, kl.y + 2.5),
                ]);
            }
            let bytes = [32, 64, 61][seed as usize % 3];
            // Enough rows that some keypoints pass the ratio test, few enough for ties.
            let distinct = 30 + rng.below(30);
            let ld = palette_descriptors(&mut rng, left.len(), distinct, false, bytes);
            let rd = palette_descriptors(&mut rng, right.len(), distinct, false, bytes);
            let params = StereoMatchParams {
                ratio: [0.8, 1.0][seed as usize % 2],
                left_right_check: seed % 4 != 3,
                max_row_difference_px: 2.0,
                min_disparity_px: 1.0,
                max_disparity_px: 20.0,
                ..StereoMatchParams::default()
            };
            let slow = brute_force_stereo(&left, &ld, &right, &rd, &params);
            for simd in [Simd::Scalar, Simd::detect()] {
                let fast = stereo_match_using(&left, &ld, &right, &rd, &params, simd);
                assert_eq!(fast, slow, "seed {seed}, {simd:?}");
            }
            matched += usize::from(!slow.is_empty());
        }
        assert!(matched >= 8, "only {matched} of 12 cases match something");
    }

    #[test]
    fn stereo_paths_agree_on_malformed_keypoints_and_parameters() {
        // Non-finite, negative and huge positions, descriptor rows missing on both sides,
        // and NaN, infinite, negative or empty bands and disparity ranges: the tile path (where
        // the CPU has it) gives what the scalar path gives.
        let mut rng = Lcg(99);
        let mut left = random_keypoints(&mut rng, 120, 80, 12);
        left.extend([
            kp(f32::NAN, 3.0),
            kp(10.0, f32::INFINITY),
            kp(30.0, -1.0),
            kp(30.0, -5.0),
            kp(40.0, 1e30),
            kp(f32::NEG_INFINITY, 2.0),
            kp(50.0, 5.0),
            kp(60.0, 6.0),
        ]);
        let mut right = random_keypoints(&mut rng, 120, 80, 12);
        right.extend([
            kp(20.0, -1.0),
            kp(25.0, -0.5),
            kp(f32::NAN, 4.0),
            kp(5.0, 1e30),
            kp(45.0, 5.0),
        ]);
        // The last two left keypoints and the last right one have no descriptor row.
        let ld = palette_descriptors(&mut rng, left.len() - 2, 40, false, 32);
        let rd = palette_descriptors(&mut rng, right.len() - 1, 40, false, 32);
        let cases = [
            (2.0, 0.5, 20.0),
            (f64::NAN, 0.5, 20.0),
            (2.0, f64::NAN, 20.0),
            (2.0, 0.5, f64::NAN),
            (2.0, 0.5, f64::INFINITY),
            (2.0, f64::NEG_INFINITY, 20.0),
            (f64::INFINITY, 0.5, 20.0),
            (-1.0, 0.5, 20.0),
            (2.0, 5.0, 1.0),
            (0.0, 0.5, 20.0),
        ];
        for (band, dmin, dmax) in cases {
            let params = StereoMatchParams {
                max_row_difference_px: band,
                min_disparity_px: dmin,
                max_disparity_px: dmax,
                ..StereoMatchParams::default()
            };
            let scalar = stereo_match_using(&left, &ld, &right, &rd, &params, Simd::Scalar);
            let detected = stereo_match_using(&left, &ld, &right, &rd, &params, Simd::detect());
            assert_eq!(detected, scalar, "band {band}, disparity {dmin}..{dmax}");
            if band == 2.0 && dmin == 0.5 && dmax == 20.0 {
                assert!(!scalar.is_empty());
            }
        }
    }

    #[test]
    fn column_keys_order_as_total_cmp() {
        let xs = [
            f32::NEG_INFINITY,
            -1e30,
            -2.5,
            -1e-40,
            -0.0,
            0.0,
            1e-40,
            0.5,
            3.0,
            f32::INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        for a in xs {
            for b in xs {
                assert_eq!(
                    column_key(a).cmp(&column_key(b)),
                    a.total_cmp(&b),
                    "{a} {b}"
                );
            }
        }
    }

    #[test]
    fn radius_match_equals_brute_force_with_ties() {
        for float in [false, true] {
            for seed in 0..40u64 {
                let mut rng = Lcg(seed ^ 0x5eed);
                let (width, height) = (100, 60);
                let targets = random_keypoints(&mut rng, 150, width, height);
                let predicted: Vec<Option<(f32, f32)>> = (0..120)
                    .map(|_| {
                        (rng.below(8) != 0).then(|| {
                            // Some predictions off the image, as projections can be.
                            let x = rng.coordinate(width + 40) - 20.0;
                            let y = rng.coordinate(height + 40) - 20.0;
                            (x, y)
                        })
                    })
                    .collect();
                let distinct = 2 + rng.below(4);
                let bytes = [32, 8, 32, 61, 32, 64][seed as usize % 6];
                let query_desc =
                    palette_descriptors(&mut rng, predicted.len(), distinct, float, bytes);
                let target_desc =
                    palette_descriptors(&mut rng, targets.len(), distinct, float, bytes);
                let radius = [5.0f32, 10.0, 12.5][seed as usize % 3];
                let ratio = [0.9, 1.0][seed as usize % 2];
                let points: Vec<(f32, f32)> = targets.iter().map(|k| (k.x, k.y)).collect();
                let grid = KeypointGrid::new(&points, width, height, radius);
                let search = RadiusSearch {
                    grid: &grid,
                    radius,
                    ratio,
                };
                let slow = brute_force_radius(
                    &predicted,
                    &query_desc,
                    &targets,
                    &target_desc,
                    (width, height, radius),
                    radius,
                    ratio,
                );
                for simd in [Simd::Scalar, Simd::detect()] {
                    let fast = radius_match_using(
                        &predicted,
                        &query_desc,
                        &targets,
                        &target_desc,
                        &search,
                        simd,
                    );
                    assert_eq!(fast, slow, "seed {seed}, float {float}, {simd:?}");
                }
                if seed == 1 {
                    assert!(!slow.is_empty(), "the case must match something");
                }
            }
        }
    }

    #[test]
    fn grid_visits_the_overlapping_cells_in_order() {
        // for_each_near (also used by the monocular pipeline) offers every point of the cells
        // overlapping the square, by cell row, cell column, then index.
        let mut rng = Lcg(7);
        let points: Vec<(f32, f32)> = (0..200)
            .map(|_| (rng.coordinate(64), rng.coordinate(40)))
            .collect();
        let cell = 8.0;
        let grid = KeypointGrid::new(&points, 64, 40, cell);
        for (x, y, radius) in [(30.0, 20.0, 8.0), (0.0, 0.0, 5.0), (63.0, 39.0, 12.0)] {
            let mut seen = Vec::new();
            grid.for_each_near(x, y, radius, |i| seen.push(i));
            let cell_of = |(px, py): (f32, f32)| ((py / cell) as usize, (px / cell) as usize);
            let (lo, hi) = (
                cell_of((x - radius, y - radius)),
                cell_of((x + radius, y + radius)),
            );
            let lo = (
                ((y - radius) / cell).floor().max(0.0) as usize,
                ((x - radius) / cell).floor().max(0.0) as usize,
            )
                .max(lo);
            let mut expected: Vec<((usize, usize), usize)> = points
                .iter()
                .enumerate()
                .map(|(i, &p)| (cell_of(p), i))
                .filter(|&((cy, cx), _)| cy >= lo.0 && cy <= hi.0 && cx >= lo.1 && cx <= hi.1)
                .collect();
            expected.sort();
            assert_eq!(seen, expected.iter().map(|e| e.1).collect::<Vec<_>>());
            assert!(!seen.is_empty());
        }
    }

    #[test]
    fn right_keypoints_past_the_image_row_bound_are_never_candidates() {
        // A left keypoint just inside the bound with a band reaching past it: the right
        // keypoint past MAX_IMAGE_ROWS has the identical descriptor yet is not a candidate;
        // the one inside, one bit off, is.
        let y = MAX_IMAGE_ROWS - 1.0;
        let a = [0x5au8; 8];
        let mut near_a = a;
        near_a[0] ^= 1;
        let params = StereoMatchParams {
            max_row_difference_px: 4.0,
            ..StereoMatchParams::default()
        };
        let left = vec![kp(100.0, y)];
        let right = vec![kp(90.0, MAX_IMAGE_ROWS), kp(90.0, y - 1.5), kp(80.0, 3e9)];
        let (ld, rd) = (binary(&[a]), binary(&[a, near_a, a]));
        let m = stereo_match(&left, &ld, &right, &rd, &params);
        assert_eq!(
            m,
            vec![StereoMatch {
                left: 0,
                right: 1,
                distance: 1.0
            }]
        );
        assert_eq!(m, brute_force_stereo(&left, &ld, &right, &rd, &params));
    }

    #[test]
    fn keypoints_without_descriptor_rows_are_never_matched() {
        // Fewer descriptor rows than keypoints (malformed input) must not panic: the
        // keypoints past the rows take no part.
        let a = [0x33u8; 8];
        let left = vec![kp(100.0, 50.0), kp(120.0, 50.0)];
        let right = vec![kp(90.0, 50.0), kp(110.0, 50.0)];
        let params = StereoMatchParams::default();
        let m = stereo_match(&left, &binary(&[a]), &right, &binary(&[a]), &params);
        assert_eq!(
            m,
            vec![StereoMatch {
                left: 0,
                right: 0,
                distance: 0.0
            }]
        );
        let points: Vec<(f32, f32)> = right.iter().map(|k| (k.x, k.y)).collect();
        let grid = KeypointGrid::new(&points, 200, 100, 20.0);
        let predicted = vec![Some((111.0, 50.0)), Some((91.0, 50.0))];
        let m = radius_match(
            &predicted,
            &binary(&[a, a]),
            &right,
            &binary(&[a]),
            &grid,
            20.0,
            0.9,
        );
        assert_eq!(
            m,
            vec![RadiusMatch {
                query: 1,
                target: 0,
                distance: 0.0
            }]
        );
    }
}
