//! Sub-pixel disparity by block matching along the row (plain Rust).
//!
//! Detectors give integer (FAST, GFTT) or pyramid-quantised positions, found independently in
//! the two images; a disparity off by half a pixel at 30 px is a 1.7 % depth error. Matching a
//! small patch of the left image along the right row and fitting a V through the SAD
//! minimum gives the disparity to about a tenth of a pixel.

use vo_dataset::GrayImage;

/// Half-size of the matched patch: 7×7 px.
pub const PATCH_RADIUS: i32 = 3;
/// Integer disparity offsets searched about the descriptor match's disparity.
pub const SEARCH_RADIUS: i32 = 2;

fn bilinear(img: &GrayImage, x: f32, y: f32) -> f32 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as usize, y0 as usize);
    let w = img.width as usize;
    let p = |xx: usize, yy: usize| f32::from(img.data[yy * w + xx]);
    let top = p(x0, y0) * (1.0 - fx) + p(x0 + 1, y0) * fx;
    let bottom = p(x0, y0 + 1) * (1.0 - fx) + p(x0 + 1, y0 + 1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// True when a patch about (x, y), shifted by up to `extra` px left, lies inside the image with
/// a pixel to spare for interpolation.
fn patch_inside(img: &GrayImage, x: f32, y: f32, extra: f32) -> bool {
    let r = PATCH_RADIUS as f32 + 1.0;
    x - r - extra >= 0.0
        && y - r >= 0.0
        && x + r < img.width as f32 - 1.0
        && y + r < img.height as f32 - 1.0
}

/// Refines the disparity of a left point (x, y) whose descriptor match gave `disparity`.
/// Returns `None` when the patch leaves the image, the SAD minimum lies at the edge of the
/// search window (the descriptor match was more than two pixels off: likely wrong), or the
/// patch is flat.
pub fn refine_disparity(
    left: &GrayImage,
    right: &GrayImage,
    x: f32,
    y: f32,
    disparity: f32,
) -> Option<f32> {
    let span = (SEARCH_RADIUS + 1) as f32;
    if !patch_inside(left, x, y, 0.0)
        || !patch_inside(right, x - disparity, y, span)
        || x - disparity + span >= right.width as f32 - PATCH_RADIUS as f32 - 2.0
    {
        return None;
    }
    let n = (2 * PATCH_RADIUS + 1) as usize;
    let mut patch = Vec::with_capacity(n * n);
    for j in -PATCH_RADIUS..=PATCH_RADIUS {
        for i in -PATCH_RADIUS..=PATCH_RADIUS {
            patch.push(bilinear(left, x + i as f32, y + j as f32));
        }
    }
    let mean = patch.iter().sum::<f32>() / patch.len() as f32;
    let spread = patch.iter().map(|v| (v - mean).abs()).sum::<f32>() / patch.len() as f32;
    // A patch flatter than this (mean absolute deviation, grey levels) has no disparity signal.
    const MIN_PATCH_TEXTURE: f32 = 2.0;
    if spread < MIN_PATCH_TEXTURE {
        return None;
    }
    let mut costs = [0f32; (2 * SEARCH_RADIUS + 1) as usize];
    for (k, cost) in costs.iter_mut().enumerate() {
        let d = disparity + (k as i32 - SEARCH_RADIUS) as f32;
        let mut sad = 0.0;
        let mut idx = 0;
        for j in -PATCH_RADIUS..=PATCH_RADIUS {
            for i in -PATCH_RADIUS..=PATCH_RADIUS {
                sad += (patch[idx] - bilinear(right, x - d + i as f32, y + j as f32)).abs();
                idx += 1;
            }
        }
        *cost = sad;
    }
    let (best, _) = costs.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    if best == 0 || best == costs.len() - 1 {
        return None;
    }
    let (c0, c1, c2) = (costs[best - 1], costs[best], costs[best + 1]);
    // SAD is V-shaped about its minimum, so fit a symmetric V (equiangular line fitting): a
    // parabola through SAD costs is biased towards the integer disparity.
    let rise = c0.max(c2) - c1;
    let offset = if rise > 0.0 {
        0.5 * (c0 - c2) / rise
    } else {
        0.0
    };
    Some(disparity + (best as i32 - SEARCH_RADIUS) as f32 + offset.clamp(-0.5, 0.5))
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
