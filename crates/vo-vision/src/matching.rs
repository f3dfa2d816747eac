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
    // Right keypoints sorted by row, so a band is a contiguous slice.
    let mut by_row: Vec<usize> = (0..right.len()).collect();
    by_row.sort_by(|&a, &b| right[a].y.total_cmp(&right[b].y));
    let rows: Vec<f32> = by_row.iter().map(|&j| right[j].y).collect();
    let band = params.max_row_difference_px as f32;
    let (dmin, dmax) = (
        params.min_disparity_px as f32,
        params.max_disparity_px as f32,
    );

    let mut best_for_right = vec![(f32::INFINITY, usize::MAX); right.len()];
    let mut best_for_left = Vec::with_capacity(left.len());
    for (i, kl) in left.iter().enumerate() {
        let lo = rows.partition_point(|&y| y < kl.y - band);
        let hi = rows.partition_point(|&y| y <= kl.y + band);
        let mut nn = TwoNearest::new();
        for &j in &by_row[lo..hi] {
            let d = kl.x - right[j].x;
            if d < dmin || d > dmax {
                continue;
            }
            let dist = descriptor_distance(left_desc, i, right_desc, j);
            nn.offer(j, dist);
            if dist < best_for_right[j].0 {
                best_for_right[j] = (dist, i);
            }
        }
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
    let r2 = radius * radius;
    let mut best_for_target: Vec<Option<RadiusMatch>> = vec![None; targets.len()];
    for (q, pos) in predicted.iter().enumerate() {
        let Some((px, py)) = *pos else { continue };
        let mut nn = TwoNearest::new();
        grid.for_each_near(px, py, radius, |t| {
            let (dx, dy) = (targets[t].x - px, targets[t].y - py);
            if dx * dx + dy * dy <= r2 {
                nn.offer(t, descriptor_distance(query_desc, q, target_desc, t));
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
