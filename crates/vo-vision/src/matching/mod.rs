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
//! VPOPCNTQ or AVX2 (the process's kernel level, [`crate::simd`]); the plain loops are the
//! fallback and the reference the kernels are tested against. There, stereo matching of binary
//! rows of at most 64 bytes is organised by row tiles instead of per left keypoint
//! ([`StereoTiles`]): it compares the same pairs with the same packed keys, so it returns the
//! same matches.

use std::ops::Range;

use vo_config::StereoMatchParams;

use crate::simd::Level;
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
    /// The targets word-major ([`word_major`]) for the radius kernel of `level`; only at a
    /// vector level whose kernel can index every position.
    by_word: Option<Vec<u64>>,
    level: Level,
}

impl<const N: usize> Words<N> {
    fn new(
        queries: &[u8],
        targets: &[u8],
        width: usize,
        target_rows: &[u32],
        level: Level,
    ) -> Self {
        let targets: Vec<[u64; N]> = target_rows
            .iter()
            .map(|&r| row_at(targets, width, r).map_or([0; N], pack_words))
            .collect();
        let level = match level {
            // The AVX2 kernel packs positions into 32-bit lanes.
            Level::Avx2 if targets.len() >= avx2_limits::MAX_INDEX => Level::Scalar,
            l => l,
        };
        let by_word =
            (level != Level::Scalar).then(|| word_major::<N>(targets.len(), |k, p| targets[p][k]));
        Self {
            queries: queries.chunks_exact(width).map(pack_words).collect(),
            targets,
            by_word,
            level,
        }
    }
}

/// Zero words after each word block of [`word_major`] rows, and NaN columns after the
/// positions the vector kernels read: a kernel loads eight lanes from any position without a
/// bounds mask.
const LANE_PAD: usize = 8;

/// Word-major rows for the vector kernels: word `k` of position `p` at `k * stride + p`, with
/// `stride` = `positions + LANE_PAD` (the padding words zero).
fn word_major<const N: usize>(positions: usize, word: impl Fn(usize, usize) -> u64) -> Vec<u64> {
    let stride = positions + LANE_PAD;
    let mut by_word = Vec::with_capacity(N * stride);
    for k in 0..N {
        by_word.extend((0..positions).map(|p| word(k, p)));
        by_word.extend([0; LANE_PAD]);
    }
    by_word
}

/// `values` followed by [`LANE_PAD`] NaNs (never inside a window, band or circle).
fn lane_padded(values: impl IntoIterator<Item = f32>) -> Vec<f32> {
    let mut v: Vec<f32> = values.into_iter().collect();
    v.extend([f32::NAN; LANE_PAD]);
    v
}

/// The AVX2 kernels' packing of `(distance, index)` into 32-bit lanes, and its bounds (also
/// where AVX2 is not compiled in, for the fallbacks' decisions).
mod avx2_limits {
    /// Index bits of a packed lane word; the distance (at most 512 bits) takes the rest.
    pub(super) const INDEX_BITS: u32 = 22;
    /// Positions and left indices the AVX2 kernels can pack.
    pub(super) const MAX_INDEX: usize = 1 << INDEX_BITS;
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
            let padded = run.end + LANE_PAD;
            assert!(padded <= xs.len() && padded <= ys.len());
            assert!(
                run.end <= self.targets.len()
                    && by_word.len() == N * (self.targets.len() + LANE_PAD)
            );
            match self.level {
                // SAFETY: `by_word` exists at a vector level only when the process's probe
                // found its CPU features (`simd::active`, or a test running a level the CPU
                // runs); the asserts are the kernels' bounds requirements.
                Level::Avx512 => unsafe {
                    avx512::radius_run(&q, by_word, xs, ys, run, circle, nn);
                },
                // SAFETY: as above; `Words::new` chose AVX2 only for fewer than
                // `MAX_INDEX` positions.
                Level::Avx2 => unsafe {
                    avx2::radius_run(&q, by_word, xs, ys, run, circle, nn);
                },
                Level::Scalar => scalar_radius_run(self, q, run, xs, ys, circle, nn),
            }
            return;
        }
        scalar_radius_run(self, q, run, xs, ys, circle, nn);
    }
}

/// AVX2: eight 32-bit packed lanes a step, popcounts by nibble table.
#[cfg(target_arch = "x86_64")]
mod avx2;
/// AVX-512 (VPOPCNTQ): eight 64-bit lanes a step.
#[cfg(target_arch = "x86_64")]
mod avx512;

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
    level: Level,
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
            1..=8 => work.run(&Words::<1>::new(dq, dt, *w, target_rows, level)),
            9..=16 => work.run(&Words::<2>::new(dq, dt, *w, target_rows, level)),
            17..=32 => work.run(&Words::<4>::new(dq, dt, *w, target_rows, level)),
            33..=64 => work.run(&Words::<8>::new(dq, dt, *w, target_rows, level)),
            // Zero width: no rows, so nothing is compared.
            _ => work.run(&ManyWords::new(dq, dt, (*w).max(1), target_rows)),
        },
        (Descriptors::Float { data: dq, dims }, Descriptors::Float { data: dt, .. }) => {
            work.run(&FloatRows::new(dq, dt, *dims, target_rows))
        }
        // Incompatible kinds: nothing is comparable (the callers return before this).
        _ => work.run(&Words::<1>::new(&[], &[], 1, &[], Level::Scalar)),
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

/// Binary stereo matching by row tiles, with the AVX-512 or AVX2 kernel (`stereo_tile_group`):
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
    /// AVX-512 or AVX2.
    level: Level,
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
struct TileGroups<const N: usize> {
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

/// Scratch for the tile kernels: a group's `x0` and `x1`, each padded to whole vectors.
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

struct RadiusJob<'a> {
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
mod tests;
