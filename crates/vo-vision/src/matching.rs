//! Descriptor matching restricted by geometry (plain Rust, no OpenCV): stereo candidates in the
//! epipolar band at a positive disparity, temporal candidates near a predicted position. Both
//! are k = 2 nearest neighbours with Lowe's ratio test; brute force over the whole image is
//! never needed.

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
            let (x, y) = (&da[i * w..(i + 1) * w], &db[j * w..(j + 1) * w]);
            x.iter()
                .zip(y)
                .map(|(p, q)| (p - q) * (p - q))
                .sum::<f32>()
                .sqrt()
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

/// Distances between the rows of two descriptor sets, prepared once per matching call so the
/// inner loops see fixed-width rows: a binary row is compared as `N` 64-bit words (one
/// `popcnt` each), not byte by byte.
trait Distance {
    fn distance(&self, i: usize, j: usize) -> f32;
}

/// Binary rows of exactly `N` words (ORB: 4, BRISK: 8).
struct Words<const N: usize> {
    a: Vec<[u64; N]>,
    b: Vec<[u64; N]>,
}

impl<const N: usize> Words<N> {
    fn new(a: &[u8], b: &[u8], bytes_per_row: usize) -> Self {
        let rows = |data: &[u8]| {
            data.chunks_exact(bytes_per_row)
                .map(|row| {
                    let mut words = [0u64; N];
                    for (w, chunk) in words.iter_mut().zip(row.chunks(8)) {
                        let mut bytes = [0u8; 8];
                        bytes[..chunk.len()].copy_from_slice(chunk);
                        *w = u64::from_le_bytes(bytes);
                    }
                    words
                })
                .collect()
        };
        Self {
            a: rows(a),
            b: rows(b),
        }
    }
}

impl<const N: usize> Distance for Words<N> {
    #[inline]
    fn distance(&self, i: usize, j: usize) -> f32 {
        let (x, y) = (&self.a[i], &self.b[j]);
        let mut bits = 0;
        for k in 0..N {
            bits += (x[k] ^ y[k]).count_ones();
        }
        bits as f32
    }
}

/// Rows of any other width (either kind), compared by [`descriptor_distance`].
struct AnyRows<'a> {
    a: &'a Descriptors,
    b: &'a Descriptors,
}

impl Distance for AnyRows<'_> {
    #[inline]
    fn distance(&self, i: usize, j: usize) -> f32 {
        descriptor_distance(self.a, i, self.b, j)
    }
}

/// Work that needs a [`Distance`], run with the fastest one for the descriptors' kind and width.
trait WithDistance {
    type Output;
    fn run<D: Distance>(self, distance: &D) -> Self::Output;
}

fn with_distance<W: WithDistance>(a: &Descriptors, b: &Descriptors, work: W) -> W::Output {
    match (a, b) {
        (
            Descriptors::Binary {
                data: da,
                bytes_per_row: 32,
            },
            Descriptors::Binary { data: db, .. },
        ) => work.run(&Words::<4>::new(da, db, 32)),
        (
            Descriptors::Binary {
                data: da,
                bytes_per_row: w,
            },
            Descriptors::Binary { data: db, .. },
        ) if *w > 32 && *w <= 64 => work.run(&Words::<8>::new(da, db, *w)),
        _ => work.run(&AnyRows { a, b }),
    }
}

/// The best and second-best candidate of a query.
#[derive(Debug, Clone, Copy)]
struct TwoNearest {
    best: usize,
    best_distance: f32,
    second_distance: f32,
}

impl TwoNearest {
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

    /// Lowe's ratio test; a single candidate passes (geometry already bounded the search).
    fn passes(&self, ratio: f64) -> bool {
        self.best != usize::MAX
            && (self.second_distance.is_infinite()
                || f64::from(self.best_distance) < ratio * f64::from(self.second_distance))
    }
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
pub fn stereo_match(
    left: &[Keypoint],
    left_desc: &Descriptors,
    right: &[Keypoint],
    right_desc: &Descriptors,
    params: &StereoMatchParams,
) -> Vec<StereoMatch> {
    if left.is_empty() || right.is_empty() || !compatible(left_desc, right_desc) {
        return Vec::new();
    }
    with_distance(
        left_desc,
        right_desc,
        StereoJob {
            left,
            right,
            params,
        },
    )
}

struct StereoJob<'a> {
    left: &'a [Keypoint],
    right: &'a [Keypoint],
    params: &'a StereoMatchParams,
}

impl WithDistance for StereoJob<'_> {
    type Output = Vec<StereoMatch>;

    fn run<D: Distance>(self, distance: &D) -> Vec<StereoMatch> {
        let StereoJob {
            left,
            right,
            params,
        } = self;
        let band = params.max_row_difference_px as f32;
        let (dmin, dmax) = (
            params.min_disparity_px as f32,
            params.max_disparity_px as f32,
        );
        // Right keypoints in rows one pixel high, each row sorted by column: a left keypoint's
        // candidates are, in each row of its band, one contiguous run of columns (its
        // disparity range), found by binary search.
        let rows = ImageRows::new(right);
        let mut best_for_right = vec![(f32::INFINITY, usize::MAX); right.len()];
        let mut best_for_left = Vec::with_capacity(left.len());
        for (i, kl) in left.iter().enumerate() {
            let mut nn = TwoNearest::new();
            rows.for_each_in(kl.y - band, kl.y + band, kl.x - dmax, kl.x - dmin, |j| {
                let dist = distance.distance(i, j);
                nn.offer(j, dist);
                if dist < best_for_right[j].0 {
                    best_for_right[j] = (dist, i);
                }
            });
            best_for_left.push(nn);
        }
        best_for_left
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
}

/// Keypoints binned by integer row, each row's entries sorted by column.
struct ImageRows {
    /// `starts[r]..starts[r + 1]` indexes the entries of row `r` in `entries`.
    starts: Vec<usize>,
    /// (column, row, keypoint index).
    entries: Vec<(f32, f32, usize)>,
}

/// Rows beyond this are not image rows (a keypoint there is malformed and never a candidate):
/// the bound keeps the row table small whatever the input.
const MAX_IMAGE_ROWS: f32 = 1_048_576.0;

impl ImageRows {
    fn new(points: &[Keypoint]) -> Self {
        let row_of = |y: f32| y.max(0.0) as usize;
        let usable = |k: &Keypoint| k.x.is_finite() && k.y.is_finite() && k.y < MAX_IMAGE_ROWS;
        let rows = points
            .iter()
            .filter(|k| usable(k))
            .map(|k| row_of(k.y) + 1)
            .max()
            .unwrap_or(0);
        let mut entries: Vec<(f32, f32, usize)> = points
            .iter()
            .enumerate()
            .filter(|(_, k)| usable(k))
            .map(|(j, k)| (k.x, k.y, j))
            .collect();
        entries.sort_by(|a, b| {
            row_of(a.1)
                .cmp(&row_of(b.1))
                .then(a.0.total_cmp(&b.0))
                .then(a.2.cmp(&b.2))
        });
        let mut starts = vec![0usize; rows + 1];
        for e in &entries {
            starts[row_of(e.1) + 1] += 1;
        }
        for r in 0..rows {
            starts[r + 1] += starts[r];
        }
        Self { starts, entries }
    }

    /// Calls `f` with every keypoint index with y in `[y0, y1]` and x in `[x0, x1]`, in
    /// increasing row, then column order.
    #[inline]
    fn for_each_in(&self, y0: f32, y1: f32, x0: f32, x1: f32, mut f: impl FnMut(usize)) {
        let rows = self.starts.len() - 1;
        if y0.is_nan() || y1.is_nan() || y0 > y1 || rows == 0 || y1 < 0.0 {
            return;
        }
        let first = y0.max(0.0) as usize;
        let last = (y1 as usize).min(rows - 1);
        for r in first..=last {
            let row = &self.entries[self.starts[r]..self.starts[r + 1]];
            let lo = row.partition_point(|e| e.0 < x0);
            for &(x, y, j) in &row[lo..] {
                if x > x1 {
                    break;
                }
                if y >= y0 && y <= y1 {
                    f(j);
                }
            }
        }
    }
}

/// A uniform grid over keypoint positions for radius queries.
pub struct KeypointGrid {
    cell: f32,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<usize>>,
}

impl KeypointGrid {
    pub fn new(points: &[(f32, f32)], width: u32, height: u32, cell: f32) -> Self {
        let cell = cell.max(1.0);
        let cols = ((width as f32 / cell).ceil() as usize).max(1);
        let rows = ((height as f32 / cell).ceil() as usize).max(1);
        let mut cells = vec![Vec::new(); cols * rows];
        for (i, &(x, y)) in points.iter().enumerate() {
            if let Some(c) = Self::cell_of(x, y, cell, cols, rows) {
                cells[c].push(i);
            }
        }
        Self {
            cell,
            cols,
            rows,
            cells,
        }
    }

    fn cell_of(x: f32, y: f32, cell: f32, cols: usize, rows: usize) -> Option<usize> {
        if !(x.is_finite() && y.is_finite()) || x < 0.0 || y < 0.0 {
            return None;
        }
        let (cx, cy) = ((x / cell) as usize, (y / cell) as usize);
        (cx < cols && cy < rows).then_some(cy * cols + cx)
    }

    /// Calls `f` with every point index whose cell overlaps the square of half-side `radius`.
    pub fn for_each_near(&self, x: f32, y: f32, radius: f32, mut f: impl FnMut(usize)) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let x0 = ((x - radius) / self.cell).floor().max(0.0) as usize;
        let y0 = ((y - radius) / self.cell).floor().max(0.0) as usize;
        let x1 = (((x + radius) / self.cell).floor().max(0.0) as usize).min(self.cols - 1);
        let y1 = (((y + radius) / self.cell).floor().max(0.0) as usize).min(self.rows - 1);
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                for &i in &self.cells[cy * self.cols + cx] {
                    f(i);
                }
            }
        }
    }
}

/// A correspondence between a query (a previous-frame feature) and a target keypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusMatch {
    pub query: usize,
    pub target: usize,
    pub distance: f32,
}

/// Matches each query, at its predicted position, against the targets within `radius` px;
/// k = 2 ratio test, and each target keeps only its best query (one-to-one).
pub fn radius_match(
    predicted: &[Option<(f32, f32)>],
    query_desc: &Descriptors,
    targets: &[Keypoint],
    target_desc: &Descriptors,
    grid: &KeypointGrid,
    radius: f32,
    ratio: f64,
) -> Vec<RadiusMatch> {
    if !compatible(query_desc, target_desc) {
        return Vec::new();
    }
    with_distance(
        query_desc,
        target_desc,
        RadiusJob {
            predicted,
            targets,
            grid,
            radius,
            ratio,
        },
    )
}

struct RadiusJob<'a> {
    predicted: &'a [Option<(f32, f32)>],
    targets: &'a [Keypoint],
    grid: &'a KeypointGrid,
    radius: f32,
    ratio: f64,
}

impl WithDistance for RadiusJob<'_> {
    type Output = Vec<RadiusMatch>;

    fn run<D: Distance>(self, distance: &D) -> Vec<RadiusMatch> {
        let RadiusJob {
            predicted,
            targets,
            grid,
            radius,
            ratio,
        } = self;
        let r2 = radius * radius;
        let mut best_for_target: Vec<Option<RadiusMatch>> = vec![None; targets.len()];
        for (q, pos) in predicted.iter().enumerate() {
            let Some((px, py)) = *pos else { continue };
            let mut nn = TwoNearest::new();
            grid.for_each_near(px, py, radius, |t| {
                let (dx, dy) = (targets[t].x - px, targets[t].y - py);
                if dx * dx + dy * dy <= r2 {
                    nn.offer(t, distance.distance(q, t));
                }
            });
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
        // 32-byte (ORB), 64-byte (BRISK) and 61-byte (AKAZE) rows: the word-wise distance must
        // equal the byte-wise one, including a partial last word.
        for width in [32usize, 61, 64] {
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
            struct Table;
            impl WithDistance for Table {
                type Output = Vec<f32>;
                fn run<D: Distance>(self, d: &D) -> Vec<f32> {
                    (0..2)
                        .flat_map(|i| (0..3).map(move |j| (i, j)))
                        .map(|(i, j)| d.distance(i, j))
                        .collect()
                }
            }
            let fast = with_distance(&a, &b, Table);
            let slow: Vec<f32> = (0..2)
                .flat_map(|i| (0..3).map(move |j| (i, j)))
                .map(|(i, j)| descriptor_distance(&a, i, &b, j))
                .collect();
            assert_eq!(fast, slow, "width {width}");
            assert!(slow.iter().all(|&d| d > 0.0));
        }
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
}
