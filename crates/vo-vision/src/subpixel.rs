//! Sub-pixel disparity by block matching along the row (plain Rust).
//!
//! Detectors give integer (FAST, GFTT) or pyramid-quantised positions, found independently in
//! the two images; a disparity off by half a pixel at 30 px is a 1.7 % depth error. Matching a
//! small patch of the left image along the right row and fitting a V through the SAD
//! minimum gives the disparity to about a tenth of a pixel.

use vo_dataset::GrayImage;

/// Half-size of the matched patch: 7×7 px.
pub const PATCH_RADIUS: i32 = 3;
const PATCH_SIDE: usize = (2 * PATCH_RADIUS + 1) as usize;
/// Integer disparity offsets searched about the descriptor match's disparity.
pub const SEARCH_RADIUS: i32 = 2;

/// Refines the disparity of a left point (x, y) whose descriptor match gave `disparity`.
///
/// Patches are compared at whole-pixel positions (the left patch about the nearest pixel, right
/// patches at whole-pixel shifts): interpolating one side only would smooth it and pull the
/// minimum towards whole disparities. The returned disparity is relative to `x` itself.
/// `None` when the patch leaves the image, the SAD minimum lies at the edge of the search
/// window (the descriptor match was more than two pixels off: likely wrong), or the patch is
/// flat.
pub fn refine_disparity(
    left: &GrayImage,
    right: &GrayImage,
    x: f32,
    y: f32,
    disparity: f32,
) -> Option<f32> {
    let (x0, y0) = (x.round() as i64, y.round() as i64);
    let d0 = disparity.round() as i64;
    let r = i64::from(PATCH_RADIUS);
    let s = i64::from(SEARCH_RADIUS);
    let (w, h) = (i64::from(left.width), i64::from(left.height));
    if x0 - r < 0 || y0 - r < 0 || x0 + r >= w || y0 + r >= h {
        return None;
    }
    if x0 - d0 - s - r < 0
        || x0 - d0 + s + r >= i64::from(right.width)
        || i64::from(right.height) != h
    {
        return None;
    }
    // The left patch and the right rows it is compared with, copied into fixed-size arrays
    // (bounds checked above once, not per pixel) so the loops below unroll.
    const SEARCH_WIDTH: usize = PATCH_SIDE + 2 * SEARCH_RADIUS as usize;
    let (wu, rw) = (left.width as usize, right.width as usize);
    let (px0, py0) = ((x0 - r) as usize, (y0 - r) as usize);
    // Right columns from the largest disparity's patch start to the smallest's end.
    let rx0 = (x0 - (d0 + s) - r) as usize;
    let mut patch = [[0u8; PATCH_SIDE]; PATCH_SIDE];
    let mut band = [[0u8; SEARCH_WIDTH]; PATCH_SIDE];
    for j in 0..PATCH_SIDE {
        patch[j].copy_from_slice(&left.data[(py0 + j) * wu + px0..][..PATCH_SIDE]);
        band[j].copy_from_slice(&right.data[(py0 + j) * rw + rx0..][..SEARCH_WIDTH]);
    }
    let count = (PATCH_SIDE * PATCH_SIDE) as f32;
    let sum: u32 = patch.iter().flatten().map(|&v| u32::from(v)).sum();
    let mean = sum as f32 / count;
    let spread: f32 = patch
        .iter()
        .flatten()
        .map(|&v| (f32::from(v) - mean).abs())
        .sum();
    // A patch flatter than this (mean absolute deviation, grey levels) has no disparity signal.
    const MIN_PATCH_TEXTURE: f32 = 2.0;
    if spread / count < MIN_PATCH_TEXTURE {
        return None;
    }
    // costs[k] is the SAD at disparity d0 + k − s, whose patch starts at band column 2s − k.
    let mut sads = [0u32; (2 * SEARCH_RADIUS + 1) as usize];
    for (lrow, rrow) in patch.iter().zip(&band) {
        for (k, sad) in sads.iter_mut().enumerate() {
            let start = 2 * SEARCH_RADIUS as usize - k;
            *sad += lrow
                .iter()
                .zip(&rrow[start..start + PATCH_SIDE])
                .map(|(&a, &b)| u32::from(a.abs_diff(b)))
                .sum::<u32>();
        }
    }
    let costs = sads.map(|c| c as f32);
    let (best, _) = costs.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    if best == 0 || best == costs.len() - 1 {
        return None;
    }
    let (c0, c1, c2) = (costs[best - 1], costs[best], costs[best + 1]);
    // SAD is V-shaped about its minimum, so fit a symmetric V (equiangular line fitting): a
    // parabola through SAD costs is biased towards the whole-pixel disparity.
    let rise = c0.max(c2) - c1;
    let offset = if rise > 0.0 {
        0.5 * (c0 - c2) / rise
    } else {
        0.0
    };
    let disparity_at_x0 = (d0 + best as i64 - s) as f32 + offset.clamp(-0.5, 0.5);
    // Right column of the match: x0 − d; relative to the keypoint's own column x.
    Some(x - (x0 as f32 - disparity_at_x0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth random-ish texture and the same texture shifted by `shift` px (sampled
    /// analytically, so the true disparity is exact).
    fn textured_pair(shift: f32) -> (GrayImage, GrayImage) {
        let (w, h) = (120u32, 40u32);
        let f = |x: f32, y: f32| {
            128.0 + 50.0 * (0.31 * x).sin() * (0.23 * y).cos() + 40.0 * (0.17 * x + 0.11 * y).sin()
        };
        let mut l = GrayImage::filled(w, h, 0);
        let mut r = GrayImage::filled(w, h, 0);
        for y in 0..h {
            for x in 0..w {
                l.data[(y * w + x) as usize] = f(x as f32, y as f32).round() as u8;
                r.data[(y * w + x) as usize] = f(x as f32 + shift, y as f32).round() as u8;
            }
        }
        (l, r)
    }

    #[test]
    fn recovers_a_fractional_disparity() {
        let (l, r) = textured_pair(12.3);
        // The descriptor match said 12 (a pixel-quantised guess); refinement finds 12.3.
        let d = refine_disparity(&l, &r, 60.0, 20.0, 12.0).unwrap();
        assert!((d - 12.3).abs() < 0.08, "{d}");
        let d = refine_disparity(&l, &r, 60.0, 20.0, 13.0).unwrap();
        assert!((d - 12.3).abs() < 0.08, "{d}");
    }

    #[test]
    fn rejects_flat_patches_and_borders() {
        let flat = GrayImage::filled(100, 40, 80);
        assert!(refine_disparity(&flat, &flat, 50.0, 20.0, 5.0).is_none());
        let (l, r) = textured_pair(5.0);
        assert!(refine_disparity(&l, &r, 2.0, 20.0, 1.0).is_none());
        assert!(refine_disparity(&l, &r, 60.0, 1.0, 5.0).is_none());
    }
}
