//! Repeatability and matching score by the Mikolajczyk–Schmid protocol, as OpenCV's
//! `evaluateFeatureDetector` (features2d/src/evaluation.cpp) computes it, in plain Rust and for
//! any ground-truth point mapping (not only a homography):
//!
//! 1. A keypoint is the circle of radius size/2; it is carried to the other image by the
//!    mapping's local affine approximation (the Jacobian at the keypoint, numerically), which
//!    turns it into an ellipse.
//! 2. As OpenCV: image-1 keypoints whose region's bounding box is not strictly inside image 1,
//!    and image-2 keypoints whose region mapped into image 1 is not inside image 1, are dropped;
//!    n = min(kept image-1, kept image-2 keypoints). (OpenCV's filter of the image-1 keypoints
//!    mapped into image 2 does not reach its count, so neither does it here.)
//! 3. In image 1, both regions are scaled so that the image-1 region has radius 30 px (centres
//!    not scaled, as OpenCV); the overlap |A∩B| / |A∪B| is counted on a grid of about 50×50
//!    samples. A pair with overlap ≥ 0.6 (overlap error < 0.4) is a candidate.
//! 4. Candidates are matched one to one greedily from the largest overlap; repeatability =
//!    correspondences / n.
//!
//! Matching score (Mikolajczyk & Schmid 2005): mutual nearest-neighbour descriptor matches
//! between the kept keypoints whose regions overlap ≥ 0.6, divided by n.
//!
//! Pairs are skipped without sampling when an upper bound of their overlap (from the lens of the
//! circumscribed circles) is under the threshold, and two circles (identity maps) get the exact
//! overlap instead of the sampled one: tens of thousands of keypoints take milliseconds.
//!
//! A property of the protocol as OpenCV implements it: regions are normalised to radius 30 but
//! centre offsets are not, so a small keypoint (FAST: size 7) corresponds to any keypoint within
//! about 10 px. Dense keypoints (salt-and-pepper noise makes 10⁵) then repeat almost fully by
//! chance; the matching score, which needs the descriptors to agree, does not.

/// Overlap error bound of the protocol (OpenCV: `1 - 0.4`).
pub const MAX_OVERLAP_ERROR: f64 = 0.4;
/// Regions are normalised to this radius before the overlap (OpenCV: 30 px).
pub const NORMALISED_RADIUS: f64 = 30.0;

/// Overlap samples across the smaller side of the pair's bounding box, as OpenCV.
pub const OPENCV_GRID_SAMPLES: f64 = 50.0;
/// The sweep's grid: agrees with OpenCV's repeatability on graf1/graf3 to 0.005 at a quarter
/// of the cost.
pub const FAST_GRID_SAMPLES: f64 = 25.0;

/// A ground-truth mapping from image 1 to image 2.
pub trait PointMap {
    /// Where the point (x, y) of image 1 lands in image 2 (pixels).
    fn forward(&self, x: f64, y: f64) -> (f64, f64);
    /// Where the point (x, y) of image 2 comes from in image 1 (pixels).
    fn backward(&self, x: f64, y: f64) -> (f64, f64);
}

/// A 3×3 homography (row-major) and its inverse.
#[derive(Debug, Clone, Copy)]
pub struct Homography {
    /// Maps image-1 points to image 2.
    pub h: [[f64; 3]; 3],
    /// The inverse of `h`.
    pub inv: [[f64; 3]; 3],
}

fn apply_h(h: &[[f64; 3]; 3], x: f64, y: f64) -> (f64, f64) {
    let w = h[2][0] * x + h[2][1] * y + h[2][2];
    (
        (h[0][0] * x + h[0][1] * y + h[0][2]) / w,
        (h[1][0] * x + h[1][1] * y + h[1][2]) / w,
    )
}

impl Homography {
    /// `None` when singular.
    pub fn new(h: [[f64; 3]; 3]) -> Option<Self> {
        let m = h;
        let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
        if det.abs() < 1e-15 || !det.is_finite() {
            return None;
        }
        let c = |r1: usize, c1: usize, r2: usize, c2: usize| {
            m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]
        };
        let inv = [
            [
                c(1, 1, 2, 2) / det,
                -c(0, 1, 2, 2) / det,
                c(0, 1, 1, 2) / det,
            ],
            [
                -c(1, 0, 2, 2) / det,
                c(0, 0, 2, 2) / det,
                -c(0, 0, 1, 2) / det,
            ],
            [
                c(1, 0, 2, 1) / det,
                -c(0, 0, 2, 1) / det,
                c(0, 0, 1, 1) / det,
            ],
        ];
        Some(Self { h, inv })
    }
}

impl PointMap for Homography {
    fn forward(&self, x: f64, y: f64) -> (f64, f64) {
        apply_h(&self.h, x, y)
    }
    fn backward(&self, x: f64, y: f64) -> (f64, f64) {
        apply_h(&self.inv, x, y)
    }
}

/// Parses the 3×3 matrix of an OpenCV FileStorage XML (`<data>` of nine numbers), such as
/// `H1to3p.xml`.
pub fn parse_opencv_matrix_xml(text: &str) -> Option<[[f64; 3]; 3]> {
    let start = text.find("<data>")? + "<data>".len();
    let end = start + text[start..].find("</data>")?;
    let values: Vec<f64> = text[start..end]
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .ok()?;
    (values.len() == 9).then(|| {
        [
            [values[0], values[1], values[2]],
            [values[3], values[4], values[5]],
            [values[6], values[7], values[8]],
        ]
    })
}

/// A keypoint region: centre and diameter (OpenCV's `KeyPoint::size`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyRegion {
    /// Centre column (pixels).
    pub x: f64,
    /// Centre row (pixels).
    pub y: f64,
    /// Diameter (pixels).
    pub size: f64,
}

/// An elliptic region x̃ᵀ [a b; b c] x̃ < 1 about (x, y).
#[derive(Debug, Clone, Copy)]
struct Ellipse {
    x: f64,
    y: f64,
    a: f64,
    b: f64,
    c: f64,
}

impl Ellipse {
    fn from_region(k: &KeyRegion) -> Self {
        let r = (k.size / 2.0).max(1e-3);
        let a = 1.0 / (r * r);
        Self {
            x: k.x,
            y: k.y,
            a,
            b: 0.0,
            c: a,
        }
    }

    /// Semi-axes (minor, major).
    fn axes(&self) -> (f64, f64) {
        let tr = self.a + self.c;
        let disc = (((self.a - self.c) / 2.0).powi(2) + self.b * self.b).sqrt();
        let (l1, l2) = (tr / 2.0 + disc, tr / 2.0 - disc);
        (1.0 / l1.max(1e-300).sqrt(), 1.0 / l2.max(1e-300).sqrt())
    }

    /// Half-widths of the bounding box.
    fn bbox(&self) -> (f64, f64) {
        let det = self.a * self.c - self.b * self.b;
        ((self.c / det).sqrt(), (self.a / det).sqrt())
    }

    /// Carried through `f` by its Jacobian at the centre: A' = J⁻ᵀ A J⁻¹.
    fn project(&self, f: impl Fn(f64, f64) -> (f64, f64)) -> Option<Self> {
        let (cx, cy) = f(self.x, self.y);
        let h = 1.0;
        let (px, py) = f(self.x + h, self.y);
        let (mx, my) = f(self.x - h, self.y);
        let (qx, qy) = f(self.x, self.y + h);
        let (nx, ny) = f(self.x, self.y - h);
        let j = [
            [(px - mx) / (2.0 * h), (qx - nx) / (2.0 * h)],
            [(py - my) / (2.0 * h), (qy - ny) / (2.0 * h)],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if !(det.abs() > 1e-12 && cx.is_finite() && cy.is_finite()) {
            return None;
        }
        // J⁻¹
        let ji = [
            [j[1][1] / det, -j[0][1] / det],
            [-j[1][0] / det, j[0][0] / det],
        ];
        let m = [[self.a, self.b], [self.b, self.c]];
        // A' = J⁻ᵀ M J⁻¹
        let mut t = [[0.0; 2]; 2];
        for r in 0..2 {
            for c in 0..2 {
                t[r][c] = (0..2).map(|k| m[r][k] * ji[k][c]).sum();
            }
        }
        let mut out = [[0.0; 2]; 2];
        for r in 0..2 {
            for c in 0..2 {
                out[r][c] = (0..2).map(|k| ji[k][r] * t[k][c]).sum();
            }
        }
        Some(Self {
            x: cx,
            y: cy,
            a: out[0][0],
            b: 0.5 * (out[0][1] + out[1][0]),
            c: out[1][1],
        })
    }

    /// Whether the bounding box lies strictly inside an image (OpenCV's
    /// `filterEllipticKeyPointsByImageSize`).
    fn inside(&self, size: (u32, u32)) -> bool {
        let (bw, bh) = self.bbox();
        self.x + bw < f64::from(size.0)
            && self.x - bw > 0.0
            && self.y + bh < f64::from(size.1)
            && self.y - bh > 0.0
    }

    fn is_circle(&self) -> bool {
        let scale = self.a.abs().max(self.c.abs());
        (self.a - self.c).abs() <= 1e-9 * scale && self.b.abs() <= 1e-9 * scale
    }

    fn scaled(&self, fac: f64) -> Self {
        Self {
            a: self.a * fac,
            b: self.b * fac,
            c: self.c * fac,
            ..*self
        }
    }
}

/// Area of the intersection of two circles at distance d.
fn lens_area(r1: f64, r2: f64, d: f64) -> f64 {
    if d >= r1 + r2 {
        return 0.0;
    }
    if d <= (r1 - r2).abs() {
        let r = r1.min(r2);
        return std::f64::consts::PI * r * r;
    }
    let a1 = ((d * d + r1 * r1 - r2 * r2) / (2.0 * d * r1))
        .clamp(-1.0, 1.0)
        .acos();
    let a2 = ((d * d + r2 * r2 - r1 * r1) / (2.0 * d * r2))
        .clamp(-1.0, 1.0)
        .acos();
    let tri = 0.5
        * ((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2))
            .max(0.0)
            .sqrt();
    r1 * r1 * a1 + r2 * r2 * a2 - tri
}

/// OpenCV's overlap of region `k1` with the mapped region `k2t` (both in image 1), or `None`
/// when the pair cannot reach `min_overlap`.
fn overlap(k1: &Ellipse, k2t: &Ellipse, min_overlap: f64, grid: f64) -> Option<f64> {
    let (ax1, ax2) = k1.axes();
    let max_dist = (ax1 * ax2).sqrt();
    let (dx, dy) = (k2t.x - k1.x, k2t.y - k1.y);
    let dist = (dx * dx + dy * dy).sqrt();
    if dist >= 4.0 * max_dist {
        return None;
    }
    let fac = (max_dist / NORMALISED_RADIUS).powi(2);
    let e1 = k1.scaled(fac);
    let e2 = k2t.scaled(fac);
    // Upper bound: lens of the circumscribed circles over the larger area.
    let (m1, n1) = e1.axes();
    let (m2, n2) = e2.axes();
    let pi = std::f64::consts::PI;
    let (area1, area2) = (pi * m1 * n1, pi * m2 * n2);
    let lens_ub = lens_area(n1, n2, dist).min(area1).min(area2);
    if lens_ub / (area1 + area2 - lens_ub) < min_overlap - 0.02 {
        return None;
    }
    // Two circles: the exact overlap (OpenCV samples it on a grid, to about 1 %).
    if e1.is_circle() && e2.is_circle() {
        let inter = lens_area(n1, n2, dist);
        let ov = inter / (area1 + area2 - inter);
        return (ov >= min_overlap).then_some(ov);
    }
    let (bw1, bh1) = e1.bbox();
    let (bw2, bh2) = e2.bbox();
    let maxx = bw1.max(dx + bw2).ceil();
    let minx = (-bw1).min(dx - bw2).floor();
    let maxy = bh1.max(dy + bh2).ceil();
    let miny = (-bh1).min(dy - bh2).floor();
    let mina = (maxx - minx).min(maxy - miny);
    let count = |steps: f64| -> (u64, u64) {
        let dr = mina / steps;
        let n = ((maxx - minx) / dr).floor() as i64;
        let ny = ((maxy - miny) / dr).floor() as i64;
        let (mut inter, mut union) = (0u64, 0u64);
        for i in 0..=n {
            let rx1 = minx + i as f64 * dr;
            let rx2 = rx1 - dx;
            for j in 0..=ny {
                let ry1 = miny + j as f64 * dr;
                let ry2 = ry1 - dy;
                let v1 = e1.a * rx1 * rx1 + 2.0 * e1.b * rx1 * ry1 + e1.c * ry1 * ry1;
                let v2 = e2.a * rx2 * rx2 + 2.0 * e2.b * rx2 * ry2 + e2.c * ry2 * ry2;
                let (in1, in2) = (v1 < 1.0, v2 < 1.0);
                inter += u64::from(in1 && in2);
                union += u64::from(in1 || in2);
            }
        }
        (inter, union)
    };
    if mina <= 0.0 {
        return None;
    }
    // A coarse grid first (about 12 samples across): most pairs are far below the threshold.
    let (ci, cu) = count(12.0);
    if cu == 0 || (ci as f64 / cu as f64) < min_overlap - 0.12 {
        return None;
    }
    let (inter, union) = count(grid);
    if inter == 0 {
        return None;
    }
    let ov = inter as f64 / union as f64;
    (ov >= min_overlap).then_some(ov)
}

/// The outcome of one image pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// correspondences / min(visible1, visible2); `None` when either set is empty.
    pub repeatability: Option<f64>,
    /// Candidate pairs kept one-to-one (the repeatability's numerator).
    pub correspondences: usize,
    /// Image-1 keypoints inside image 1, image-2 keypoints inside image 1 once mapped.
    pub visible1: usize,
    /// Image-2 keypoints that land inside image 1.
    pub visible2: usize,
    /// Candidate pairs (overlap ≥ 0.6): (index in kps1, index in kps2, overlap).
    pub candidates: Vec<(usize, usize, f64)>,
    /// Kept image-1 keypoints (index, position) and kept image-2 keypoints (index, position
    /// mapped into image 1).
    pub kept1: Vec<(usize, (f64, f64))>,
    /// Kept image-2 keypoints.
    pub kept2: Vec<(usize, (f64, f64))>,
}

/// Repeatability of `kps2` (image 2, of `size2`) with respect to `kps1` (image 1, of `size1`)
/// under the mapping image 1 → image 2, with OpenCV's overlap grid.
pub fn evaluate(
    kps1: &[KeyRegion],
    size1: (u32, u32),
    kps2: &[KeyRegion],
    size2: (u32, u32),
    map: &dyn PointMap,
) -> Evaluation {
    evaluate_with_grid(kps1, size1, kps2, size2, map, OPENCV_GRID_SAMPLES)
}

/// [`evaluate`] with `grid` overlap samples across a pair's bounding box.
pub fn evaluate_with_grid(
    kps1: &[KeyRegion],
    size1: (u32, u32),
    kps2: &[KeyRegion],
    _size2: (u32, u32),
    map: &dyn PointMap,
    grid_samples: f64,
) -> Evaluation {
    let min_overlap = 1.0 - MAX_OVERLAP_ERROR;
    let e1: Vec<(usize, Ellipse)> = kps1
        .iter()
        .enumerate()
        .filter_map(|(i, k)| {
            let e = Ellipse::from_region(k);
            e.project(|x, y| map.forward(x, y))?;
            e.inside(size1).then_some((i, e))
        })
        .collect();
    let e2t: Vec<(usize, Ellipse)> = kps2
        .iter()
        .enumerate()
        .filter_map(|(i, k)| {
            let t = Ellipse::from_region(k).project(|x, y| map.backward(x, y))?;
            t.inside(size1).then_some((i, t))
        })
        .collect();
    let n = e1.len().min(e2t.len());
    // Grid over the mapped image-2 regions for the neighbour search.
    let cell = 16.0f64;
    let key = |x: f64, y: f64| ((x / cell).floor() as i64, (y / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for (j, (_, e)) in e2t.iter().enumerate() {
        grid.entry(key(e.x, e.y)).or_default().push(j);
    }
    let mut candidates = Vec::new();
    for (i1, e) in &e1 {
        let (a1, a2) = e.axes();
        let reach = 4.0 * (a1 * a2).sqrt();
        let (gx0, gy0) = key(e.x - reach, e.y - reach);
        let (gx1, gy1) = key(e.x + reach, e.y + reach);
        for gx in gx0..=gx1 {
            for gy in gy0..=gy1 {
                let Some(list) = grid.get(&(gx, gy)) else {
                    continue;
                };
                for &j in list {
                    let (i2, t) = &e2t[j];
                    if let Some(ov) = overlap(e, t, min_overlap, grid_samples) {
                        candidates.push((*i1, *i2, ov));
                    }
                }
            }
        }
    }
    let correspondences = one_to_one(&candidates);
    Evaluation {
        repeatability: (n > 0).then(|| correspondences as f64 / n as f64),
        correspondences,
        visible1: e1.len(),
        visible2: e2t.len(),
        candidates,
        kept1: e1.iter().map(|(i, e)| (*i, (e.x, e.y))).collect(),
        kept2: e2t.iter().map(|(i, e)| (*i, (e.x, e.y))).collect(),
    }
}

/// One to one, greedily from the largest overlap (ties by indices: deterministic).
fn one_to_one(candidates: &[(usize, usize, f64)]) -> usize {
    let mut sorted = candidates.to_vec();
    sorted.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)).then(a.1.cmp(&b.1)));
    let mut used1 = std::collections::HashSet::new();
    let mut used2 = std::collections::HashSet::new();
    let mut correspondences = 0;
    for (i1, i2, _) in &sorted {
        if used1.contains(i1) || used2.contains(i2) {
            continue;
        }
        used1.insert(*i1);
        used2.insert(*i2);
        correspondences += 1;
    }
    correspondences
}

impl Evaluation {
    /// The evaluation of subsets of the two keypoint sets: `sub1[k]` is the index in the
    /// original image-1 set of the subset's k-th keypoint (likewise `sub2`). Equal to evaluating
    /// the subsets afresh (visibility and overlaps are per keypoint and per pair), without the
    /// overlap computations.
    pub fn restrict(&self, sub1: &[usize], sub2: &[usize]) -> Evaluation {
        let inverse = |sub: &[usize]| -> std::collections::HashMap<usize, usize> {
            sub.iter().enumerate().map(|(k, &i)| (i, k)).collect()
        };
        let (inv1, inv2) = (inverse(sub1), inverse(sub2));
        let kept1: Vec<(usize, (f64, f64))> = self
            .kept1
            .iter()
            .filter_map(|(i, p)| inv1.get(i).map(|&k| (k, *p)))
            .collect();
        let kept2: Vec<(usize, (f64, f64))> = self
            .kept2
            .iter()
            .filter_map(|(i, p)| inv2.get(i).map(|&k| (k, *p)))
            .collect();
        let candidates: Vec<(usize, usize, f64)> = self
            .candidates
            .iter()
            .filter_map(|&(a, b, ov)| Some((*inv1.get(&a)?, *inv2.get(&b)?, ov)))
            .collect();
        let correspondences = one_to_one(&candidates);
        let n = kept1.len().min(kept2.len());
        Evaluation {
            repeatability: (n > 0).then(|| correspondences as f64 / n as f64),
            correspondences,
            visible1: kept1.len(),
            visible2: kept2.len(),
            candidates,
            kept1,
            kept2,
        }
    }
}

/// Descriptor nearest neighbours are searched among the keypoints within this distance (px,
/// in image 1) of the ground-truth position: an exhaustive search is O(n₁·n₂), and noise makes
/// 10⁵ keypoints.
pub const MATCH_SEARCH_RADIUS_PX: f64 = 64.0;

/// Matching score: mutual nearest-neighbour descriptor matches (by `distance(i1, i2)`, over the
/// kept keypoints within [`MATCH_SEARCH_RADIUS_PX`] of each other) whose regions overlap (a
/// candidate pair of `eval`), over min(visible1, visible2). Returns (score, correct, mutual).
pub fn matching_score(
    eval: &Evaluation,
    distance: impl Fn(usize, usize) -> f32,
) -> (Option<f64>, usize, usize) {
    let cell = MATCH_SEARCH_RADIUS_PX;
    let key = |p: (f64, f64)| ((p.0 / cell).floor() as i64, (p.1 / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for (j, (_, p)) in eval.kept2.iter().enumerate() {
        grid.entry(key(*p)).or_default().push(j);
    }
    let r2 = MATCH_SEARCH_RADIUS_PX * MATCH_SEARCH_RADIUS_PX;
    let mut best1 = vec![(f32::INFINITY, usize::MAX); eval.kept1.len()];
    let mut best2 = vec![(f32::INFINITY, usize::MAX); eval.kept2.len()];
    for (a, (i1, p)) in eval.kept1.iter().enumerate() {
        let (gx, gy) = key(*p);
        for cx in gx - 1..=gx + 1 {
            for cy in gy - 1..=gy + 1 {
                let Some(list) = grid.get(&(cx, cy)) else {
                    continue;
                };
                for &b in list {
                    let (i2, q) = eval.kept2[b];
                    if (q.0 - p.0).powi(2) + (q.1 - p.1).powi(2) > r2 {
                        continue;
                    }
                    let d = distance(*i1, i2);
                    if d < best1[a].0 {
                        best1[a] = (d, b);
                    }
                    if d < best2[b].0 {
                        best2[b] = (d, a);
                    }
                }
            }
        }
    }
    let overlapping: std::collections::HashSet<(usize, usize)> =
        eval.candidates.iter().map(|&(a, b, _)| (a, b)).collect();
    let mut mutual = 0;
    let mut correct = 0;
    for (a, &(_, b)) in best1.iter().enumerate() {
        if b != usize::MAX && best2[b].1 == a {
            mutual += 1;
            if overlapping.contains(&(eval.kept1[a].0, eval.kept2[b].0)) {
                correct += 1;
            }
        }
    }
    let n = eval.visible1.min(eval.visible2);
    ((n > 0).then(|| correct as f64 / n as f64), correct, mutual)
}

/// The identity mapping (noise, blur, contrast).
pub struct Identity;

impl PointMap for Identity {
    fn forward(&self, x: f64, y: f64) -> (f64, f64) {
        (x, y)
    }
    fn backward(&self, x: f64, y: f64) -> (f64, f64) {
        (x, y)
    }
}

/// Resampling by (sx, sy) with pixel centres: u' = (u + 0.5)·s − 0.5 (as OpenCV's resize).
#[derive(Debug, Clone, Copy)]
pub struct Scale {
    /// Horizontal scale factor.
    pub sx: f64,
    /// Vertical scale factor.
    pub sy: f64,
}

impl PointMap for Scale {
    fn forward(&self, x: f64, y: f64) -> (f64, f64) {
        ((x + 0.5) * self.sx - 0.5, (y + 0.5) * self.sy - 0.5)
    }
    fn backward(&self, x: f64, y: f64) -> (f64, f64) {
        ((x + 0.5) / self.sx - 0.5, (y + 0.5) / self.sy - 0.5)
    }
}

impl PointMap for crate::degrade::BarrelModel {
    fn forward(&self, x: f64, y: f64) -> (f64, f64) {
        self.distorted_of_clean(x, y)
    }
    fn backward(&self, x: f64, y: f64) -> (f64, f64) {
        self.clean_of_distorted(x, y)
    }
}

/// `first`, then `second`.
pub struct Then<A, B>(pub A, pub B);

impl<A: PointMap, B: PointMap> PointMap for Then<A, B> {
    fn forward(&self, x: f64, y: f64) -> (f64, f64) {
        let (u, v) = self.0.forward(x, y);
        self.1.forward(u, v)
    }
    fn backward(&self, x: f64, y: f64) -> (f64, f64) {
        let (u, v) = self.1.backward(x, y);
        self.0.backward(u, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_points(n: usize, size: f64) -> Vec<KeyRegion> {
        (0..n)
            .flat_map(|i| {
                (0..n).map(move |j| KeyRegion {
                    x: 20.0 + 40.0 * i as f64,
                    y: 20.0 + 40.0 * j as f64,
                    size,
                })
            })
            .collect()
    }

    #[test]
    fn identical_sets_repeat_fully_and_shifted_ones_do_not() {
        let k = grid_points(10, 7.0);
        let e = evaluate(&k, (400, 400), &k, (400, 400), &Identity);
        assert_eq!(e.repeatability, Some(1.0));
        assert_eq!(e.correspondences, 100);
        let shifted: Vec<KeyRegion> = k
            .iter()
            .map(|p| KeyRegion {
                x: p.x + 20.0,
                ..*p
            })
            .collect();
        let e = evaluate(&k, (400, 400), &shifted, (400, 400), &Identity);
        assert_eq!(e.correspondences, 0);
        // A one-pixel shift of a 7 px keypoint (normalised to radius 30) still overlaps.
        let near: Vec<KeyRegion> = k.iter().map(|p| KeyRegion { x: p.x + 1.0, ..*p }).collect();
        let e = evaluate(&k, (400, 400), &near, (400, 400), &Identity);
        assert!(e.repeatability.unwrap() > 0.99);
    }

    #[test]
    fn scaled_keypoints_correspond_under_the_scale_map() {
        let k = grid_points(10, 10.0);
        let s = Scale { sx: 0.5, sy: 0.5 };
        let k2: Vec<KeyRegion> = k
            .iter()
            .map(|p| {
                let (x, y) = s.forward(p.x, p.y);
                KeyRegion { x, y, size: 5.0 }
            })
            .collect();
        let e = evaluate(&k, (400, 400), &k2, (200, 200), &s);
        assert_eq!(e.repeatability, Some(1.0));
        let e = evaluate(&k, (400, 400), &k2, (200, 200), &Identity);
        assert!(e.repeatability.unwrap() < 0.2);
    }

    #[test]
    fn parses_opencv_xml_and_inverts() {
        let xml = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<H13 type_id=\"opencv-matrix\">\n<rows>3</rows><cols>3</cols><dt>d</dt>\n<data>\n 7.6285898e-01  -2.9922929e-01   2.2567123e+02\n 3.3443473e-01   1.0143901e+00  -7.6999973e+01\n 3.4663091e-04  -1.4364524e-05   1.0000000e+00 </data></H13>\n</opencv_storage>\n";
        let h = parse_opencv_matrix_xml(xml).unwrap();
        assert_eq!(h[0][2], 225.67123);
        let h = Homography::new(h).unwrap();
        let (u, v) = h.forward(100.0, 200.0);
        let (x, y) = h.backward(u, v);
        assert!((x - 100.0).abs() < 1e-9 && (y - 200.0).abs() < 1e-9);
    }

    #[test]
    fn restricting_equals_evaluating_the_subsets() {
        let k1 = grid_points(8, 9.0);
        let k2: Vec<KeyRegion> = k1
            .iter()
            .enumerate()
            .map(|(i, p)| KeyRegion {
                x: p.x + (i % 5) as f64 * 1.7,
                y: p.y - (i % 3) as f64 * 2.1,
                size: 9.0 + (i % 4) as f64,
            })
            .collect();
        let s = Scale { sx: 1.1, sy: 0.9 };
        let k2s: Vec<KeyRegion> = k2
            .iter()
            .map(|p| {
                let (x, y) = s.forward(p.x, p.y);
                KeyRegion { x, y, ..*p }
            })
            .collect();
        let full = evaluate(&k1, (400, 400), &k2s, (440, 360), &s);
        let sub1: Vec<usize> = (0..k1.len()).filter(|i| i % 3 != 0).collect();
        let sub2: Vec<usize> = (0..k2s.len()).filter(|i| i % 4 != 1).collect();
        let pick = |k: &[KeyRegion], sub: &[usize]| sub.iter().map(|&i| k[i]).collect::<Vec<_>>();
        let direct = evaluate(
            &pick(&k1, &sub1),
            (400, 400),
            &pick(&k2s, &sub2),
            (440, 360),
            &s,
        );
        let restricted = full.restrict(&sub1, &sub2);
        assert_eq!(restricted.correspondences, direct.correspondences);
        assert_eq!(restricted.repeatability, direct.repeatability);
        assert_eq!(restricted.visible1, direct.visible1);
        assert_eq!(restricted.candidates.len(), direct.candidates.len());
        assert!(direct.correspondences > 10);
    }

    #[test]
    fn lens_area_limits() {
        let pi = std::f64::consts::PI;
        assert!((lens_area(1.0, 1.0, 0.0) - pi).abs() < 1e-12);
        assert_eq!(lens_area(1.0, 1.0, 2.0), 0.0);
        // Two unit circles at distance 1: 2π/3 − √3/2.
        assert!((lens_area(1.0, 1.0, 1.0) - (2.0 * pi / 3.0 - 3f64.sqrt() / 2.0)).abs() < 1e-9);
    }
}
