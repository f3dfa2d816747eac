use vo_config::StereoMatchParams;

use super::metric::*;
use super::nearest::*;
use super::radius::*;
use super::row_bins::*;
use super::stereo::*;
use super::*;
use crate::simd::Level;
use crate::{Descriptors, Keypoint};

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
            crate::simd::active(),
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
        crate::simd::active(),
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
            for level in crate::simd::runnable() {
                let fast = stereo_match_at(&left, &left_desc, &right, &right_desc, &params, level);
                assert_eq!(fast, slow, "seed {seed}, float {float}, {level}");
            }
            if seed == 1 {
                assert!(!slow.is_empty(), "the case must match something");
            }
        }
    }
    crate::simd::note_kernels_tested(
        "stereo_match_equals_brute_force_with_ties",
        &crate::simd::runnable(),
    );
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
        for level in crate::simd::runnable() {
            let fast = stereo_match_at(&left, &ld, &right, &rd, &params, level);
            assert_eq!(fast, slow, "seed {seed}, {level}");
        }
        matched += usize::from(!slow.is_empty());
    }
    assert!(matched >= 8, "only {matched} of 12 cases match something");
    crate::simd::note_kernels_tested(
        "stereo_tiles_equal_brute_force_on_dense_whole_pixel_rows",
        &crate::simd::runnable(),
    );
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
        let scalar = stereo_match_at(&left, &ld, &right, &rd, &params, Level::Scalar);
        for level in crate::simd::runnable() {
            let vector = stereo_match_at(&left, &ld, &right, &rd, &params, level);
            assert_eq!(
                vector, scalar,
                "band {band}, disparity {dmin}..{dmax}, {level}"
            );
        }
        if band == 2.0 && dmin == 0.5 && dmax == 20.0 {
            assert!(!scalar.is_empty());
        }
    }
    crate::simd::note_kernels_tested(
        "stereo_paths_agree_on_malformed_keypoints_and_parameters",
        &crate::simd::runnable(),
    );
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
            let query_desc = palette_descriptors(&mut rng, predicted.len(), distinct, float, bytes);
            let target_desc = palette_descriptors(&mut rng, targets.len(), distinct, float, bytes);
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
            for level in crate::simd::runnable() {
                let fast = radius_match_using(
                    &predicted,
                    &query_desc,
                    &targets,
                    &target_desc,
                    &search,
                    level,
                );
                assert_eq!(fast, slow, "seed {seed}, float {float}, {level}");
            }
            if seed == 1 {
                assert!(!slow.is_empty(), "the case must match something");
            }
        }
    }
    crate::simd::note_kernels_tested(
        "radius_match_equals_brute_force_with_ties",
        &crate::simd::runnable(),
    );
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

/// Real frames: features of the carried KITTI 06 excerpt (frames 0 and 1), from each binary
/// descriptor the pipeline pairs (ORB for FAST and GFTT, ORB's and BRISK's own).
/// One image's features.
type Features = (Vec<Keypoint>, Descriptors);

fn carried_features() -> Vec<(String, [Features; 3])> {
    use vo_config::{DescriptorKind, DetectorKind, DetectorParams};
    use vo_dataset::testdata::carried_kitti_root;
    use vo_dataset::{CameraPair, FrameSelection, KittiSequence, StereoDataset};
    let seq = KittiSequence::open(
        &carried_kitti_root(),
        "06",
        CameraPair::Gray,
        FrameSelection {
            first: 0,
            last: Some(1),
            step: 1,
        },
    )
    .unwrap();
    let (f0, f1) = (seq.load(0).unwrap(), seq.load(1).unwrap());
    [
        (DetectorKind::Fast, DescriptorKind::Orb),
        (DetectorKind::Gftt, DescriptorKind::Orb),
        (DetectorKind::Orb, DescriptorKind::Orb),
        (DetectorKind::Brisk, DescriptorKind::Brisk),
    ]
    .into_iter()
    .map(|(detector, descriptor)| {
        let mut x =
            crate::FeatureExtractor::new(detector, descriptor, &DetectorParams::default()).unwrap();
        let mut features = |image| x.detect_and_describe(image).unwrap();
        (
            format!("{detector}/{descriptor}"),
            [features(&f0.left), features(&f0.right), features(&f1.left)],
        )
    })
    .collect()
}

#[test]
fn kernels_agree_with_the_scalar_path_on_real_frames() {
    let params = StereoMatchParams::default();
    let levels = crate::simd::runnable();
    for (name, [(l0, ld0), (r0, rd0), (l1, ld1)]) in carried_features() {
        assert!(
            l0.len() > 500 && r0.len() > 500,
            "{name}: {} features",
            l0.len()
        );
        // Stereo, frame 0.
        let scalar = stereo_match_at(&l0, &ld0, &r0, &rd0, &params, Level::Scalar);
        assert!(
            scalar.len() > 200,
            "{name}: {} stereo matches",
            scalar.len()
        );
        for &level in &levels {
            let vector = stereo_match_at(&l0, &ld0, &r0, &rd0, &params, level);
            assert!(vector == scalar, "{name}: stereo matches differ at {level}");
        }
        // Temporal: frame 0's left features at their own positions (a zero-motion
        // prediction, as without a prior), within the wide and the narrow radius.
        let predicted: Vec<Option<(f32, f32)>> = l0.iter().map(|k| Some((k.x, k.y))).collect();
        let positions: Vec<(f32, f32)> = l1.iter().map(|k| (k.x, k.y)).collect();
        for radius in [20.0f32, 200.0] {
            let grid = KeypointGrid::new(&positions, 1226, 370, radius);
            let search = RadiusSearch {
                grid: &grid,
                radius,
                ratio: 0.9,
            };
            let run = |level| radius_match_using(&predicted, &ld0, &l1, &ld1, &search, level);
            let scalar = run(Level::Scalar);
            assert!(
                scalar.len() > 100,
                "{name}: {} temporal matches",
                scalar.len()
            );
            for &level in &levels {
                assert!(
                    run(level) == scalar,
                    "{name}: temporal matches differ at {level}, radius {radius}"
                );
            }
        }
    }
    crate::simd::note_kernels_tested("kernels_agree_with_the_scalar_path_on_real_frames", &levels);
}
