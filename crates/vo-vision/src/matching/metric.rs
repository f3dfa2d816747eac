//! Descriptor distances as packed keys: the metric trait over binary words and float rows, and
//! the choice of the fastest metric for a pair of descriptor sets.

use std::ops::Range;

use super::avx2_limits;
use super::lanes::{word_major, Circle, LANE_PAD};
use super::nearest::{unless_not, Nearest, NO_DISTANCE};
#[cfg(target_arch = "x86_64")]
use super::{avx2, avx512};
use crate::keypoint::Descriptors;
use crate::simd::Level;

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
pub(super) fn euclidean(x: &[f32], y: &[f32]) -> f32 {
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
pub(super) fn row_count(d: &Descriptors) -> usize {
    match d {
        Descriptors::Binary {
            data,
            bytes_per_row: w,
        } => data.len().checked_div(*w).unwrap_or(0),
        Descriptors::Float { data, dims } => data.len().checked_div(*dims).unwrap_or(0),
    }
}

/// Distances between query rows and target rows, prepared once per matching call: query rows
/// stay in their own order, target rows are copied into the order the search visits them
/// (`target_rows[p]` is the descriptor row at position `p`), so a run of positions is one
/// contiguous block. A binary row is compared as 64-bit words (one `popcnt` each).
///
/// Distances are handed out as `u32` keys that order as the distances do: the bit count for
/// binary rows, the IEEE bits of the (non-negative) float distance otherwise.
pub(super) trait Metric {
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
pub(super) struct StereoRun {
    pub(super) positions: Range<usize>,
    pub(super) band: Option<(f32, f32)>,
}

pub(super) fn scalar_stereo_run<M: Metric>(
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

pub(super) fn scalar_radius_run<M: Metric>(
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
pub(super) fn word(c: &[u8]) -> u64 {
    u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
}

/// Up to eight bytes as a little-endian word, zero-padded (padding adds no differing bits).
pub(super) fn partial_word(c: &[u8]) -> u64 {
    let mut bytes = [0u8; 8];
    for (b, &v) in bytes.iter_mut().zip(c) {
        *b = v;
    }
    u64::from_le_bytes(bytes)
}

/// A binary row (at most `8 N` bytes) as `N` words. Whole words are read with fixed-size
/// loads: a copy of variable length per word costs a `memcpy` call each.
pub(super) fn pack_words<const N: usize>(row: &[u8]) -> [u64; N] {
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
pub(super) fn row_word(data: &[u8], width: usize, row: usize, k: usize) -> u64 {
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
pub(super) fn row_at<T>(data: &[T], width: usize, r: u32) -> Option<&[T]> {
    let start = (r as usize).checked_mul(width)?;
    data.get(start..start.checked_add(width)?)
}

/// Binary rows of at most `8 N` bytes (ORB: 32 bytes, `N` = 4; BRISK: 64, `N` = 8).
pub(super) struct Words<const N: usize> {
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

/// Binary rows wider than 64 bytes: `words` 64-bit words a row.
pub(super) struct ManyWords {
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
pub(super) struct FloatRows<'a> {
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
pub(super) trait WithMetric {
    type Output;
    fn run<M: Metric>(self, metric: &M) -> Self::Output;
}

/// Runs `work` with the metric between `queries` (own order) and the `target_rows` of
/// `targets` (search order). The sets must be [`compatible`].
pub(super) fn with_metric<W: WithMetric>(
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
