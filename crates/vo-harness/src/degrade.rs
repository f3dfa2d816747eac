//! Image degradations of the paper's Section 3.1.3 and a dose-response's, in plain Rust on
//! [`GrayImage`], deterministic under the seed; only the JPEG round trip goes through OpenCV's
//! codec (`vo_vision::jpeg`).
//!
//! "Applied identically to left and right": both images get the same degradation with the same
//! parameters; the salt-and-pepper pattern is drawn from the same seed but a stream keyed on
//! (seed, frame, repeat, side), so the two cameras get equally strong, independent noise (as
//! sensor noise is). An identical pattern in both images would create false zero-disparity
//! "matches" of the noise itself.

use vo_config::Degradation;
use vo_dataset::GrayImage;
use vo_vision::VisionError;

/// One step of the splitmix64 generator (Steele, Lea, Flood 2014).
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Which image of the pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The left image.
    Left = 0,
    /// The right image.
    Right = 1,
}

/// The noise stream key of one image.
pub fn noise_key(seed: u64, frame: usize, repeat: u32, side: Side) -> u64 {
    let mut s = seed;
    let mut k = splitmix64(&mut s);
    for v in [frame as u64, u64::from(repeat), side as u64] {
        let mut t = k ^ v;
        k = splitmix64(&mut t);
    }
    k
}

/// Replaces `fraction` of the pixels (in expectation), half by 0 and half by 255.
pub fn salt_pepper(image: &GrayImage, fraction: f64, key: u64) -> GrayImage {
    let mut out = image.clone();
    let mut state = key;
    // Compare against the top 53 bits as a uniform number in [0, 1).
    let threshold = (fraction.clamp(0.0, 1.0) * (1u64 << 53) as f64) as u64;
    for v in &mut out.data {
        let r = splitmix64(&mut state);
        if (r >> 11) < threshold {
            *v = if r & 1 == 0 { 0 } else { 255 };
        }
    }
    out
}

/// Adds zero-mean Gaussian noise of standard deviation `sigma` (grey levels) to every pixel,
/// rounded and clamped to [0, 255]; the normal numbers come from splitmix64 by Box–Muller.
pub fn gaussian_noise(image: &GrayImage, sigma: f64, key: u64) -> GrayImage {
    let mut out = image.clone();
    if sigma <= 0.0 {
        return out;
    }
    let mut state = key;
    // A uniform number in (0, 1]: the top 53 bits, shifted off 0 so the logarithm is finite.
    let mut uniform = || ((splitmix64(&mut state) >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
    for pair in out.data.chunks_mut(2) {
        let radius = sigma * (-2.0 * uniform().ln()).sqrt();
        let angle = std::f64::consts::TAU * uniform();
        let noise = [radius * angle.cos(), radius * angle.sin()];
        for (v, n) in pair.iter_mut().zip(noise) {
            *v = (f64::from(*v) + n).round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// Horizontal motion blur: each pixel the mean of the `length` pixels centred on it along its
/// row (`length` odd; borders replicate the edge pixel), rounded.
pub fn motion_blur(image: &GrayImage, length: u32) -> GrayImage {
    let (w, h) = (image.width as usize, image.height as usize);
    let half = (length / 2) as usize;
    if w == 0 || h == 0 || half == 0 {
        return image.clone();
    }
    let count = 2 * half + 1;
    let mut out = image.clone();
    let mut padded = vec![0u32; w + 2 * half];
    for y in 0..h {
        let row = &image.data[y * w..(y + 1) * w];
        for (i, p) in padded.iter_mut().enumerate() {
            *p = u32::from(row[i.saturating_sub(half).min(w - 1)]);
        }
        let mut sum: u32 = padded[..count].iter().sum();
        for x in 0..w {
            out.data[y * w + x] = ((sum + count as u32 / 2) / count as u32) as u8;
            if x + count < padded.len() {
                sum = sum + padded[x + count] - padded[x];
            }
        }
    }
    out
}

/// Kernel width for σ when not given: 2·⌈3σ⌉ + 1.
pub fn blur_kernel_size(sigma: f64, kernel_size: u32) -> usize {
    if kernel_size > 0 {
        kernel_size as usize
    } else {
        2 * (3.0 * sigma).ceil().max(1.0) as usize + 1
    }
}

/// Separable Gaussian blur; borders replicate the edge pixel.
pub fn gaussian_blur(image: &GrayImage, sigma: f64, kernel_size: u32) -> GrayImage {
    let (w, h) = (image.width as usize, image.height as usize);
    if w == 0 || h == 0 || sigma <= 0.0 {
        return image.clone();
    }
    let size = blur_kernel_size(sigma, kernel_size);
    let r = (size / 2) as isize;
    let mut kernel: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let sum: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let clampi = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        let row = &image.data[y * w..(y + 1) * w];
        for x in 0..w {
            let mut acc = 0f32;
            for (k, &kv) in kernel.iter().enumerate() {
                acc += kv * f32::from(row[clampi(x as isize + k as isize - r, w)]);
            }
            tmp[y * w + x] = acc;
        }
    }
    let mut out = GrayImage::filled(image.width, image.height, 0);
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0f32;
            for (k, &kv) in kernel.iter().enumerate() {
                acc += kv * tmp[clampi(y as isize + k as isize - r, h) * w + x];
            }
            out.data[y * w + x] = acc.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// The barrel-distortion model about the image centre: a pixel at normalised radius r of the
/// distorted image shows the clean image at radius r·(1 + k1·r² + k2·r⁴); r is the distance
/// from the centre ((w−1)/2, (h−1)/2) divided by the half diagonal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrelModel {
    /// Centre column (pixels).
    pub cx: f64,
    /// Centre row (pixels).
    pub cy: f64,
    /// The half diagonal (pixels) radii are divided by.
    pub norm: f64,
    /// Coefficient of r².
    pub k1: f64,
    /// Coefficient of r⁴.
    pub k2: f64,
}

impl BarrelModel {
    /// The model of a `width` × `height` image.
    pub fn new(width: u32, height: u32, k1: f64, k2: f64) -> Self {
        let cx = (f64::from(width) - 1.0) / 2.0;
        let cy = (f64::from(height) - 1.0) / 2.0;
        Self {
            cx,
            cy,
            norm: (cx * cx + cy * cy).sqrt().max(1.0),
            k1,
            k2,
        }
    }

    fn factor(&self, r: f64) -> f64 {
        let r2 = r * r;
        1.0 + self.k1 * r2 + self.k2 * r2 * r2
    }

    /// Where a distorted-image pixel samples the clean image (the remap).
    pub fn clean_of_distorted(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = ((x - self.cx) / self.norm, (y - self.cy) / self.norm);
        let f = self.factor((dx * dx + dy * dy).sqrt());
        (self.cx + dx * f * self.norm, self.cy + dy * f * self.norm)
    }

    /// Where a clean-image point appears in the distorted image (Newton on the radius).
    pub fn distorted_of_clean(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = ((x - self.cx) / self.norm, (y - self.cy) / self.norm);
        let ru = (dx * dx + dy * dy).sqrt();
        if ru < 1e-12 {
            return (x, y);
        }
        let mut rd = ru;
        for _ in 0..30 {
            let f = rd * self.factor(rd) - ru;
            let df = 1.0 + 3.0 * self.k1 * rd * rd + 5.0 * self.k2 * rd.powi(4);
            if df.abs() < 1e-12 {
                break;
            }
            let step = f / df;
            rd -= step;
            if step.abs() < 1e-13 {
                break;
            }
        }
        let s = rd / ru;
        (self.cx + dx * s * self.norm, self.cy + dy * s * self.norm)
    }
}

/// Bilinear sample; `None` outside the image.
fn bilinear(image: &GrayImage, x: f64, y: f64) -> Option<f64> {
    let (w, h) = (image.width as usize, image.height as usize);
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let p = |xx: usize, yy: usize| f64::from(image.data[yy * w + xx]);
    Some(
        (1.0 - fy) * ((1.0 - fx) * p(x0, y0) + fx * p(x1, y0))
            + fy * ((1.0 - fx) * p(x0, y1) + fx * p(x1, y1)),
    )
}

/// Barrel distortion by inverse mapping with bilinear interpolation; pixels that sample outside
/// the clean image are black.
pub fn barrel(image: &GrayImage, k1: f64, k2: f64) -> GrayImage {
    let model = BarrelModel::new(image.width, image.height, k1, k2);
    let mut out = GrayImage::filled(image.width, image.height, 0);
    if image.data.is_empty() {
        return out;
    }
    let w = image.width as usize;
    for (i, v) in out.data.iter_mut().enumerate() {
        let (sx, sy) = model.clean_of_distorted((i % w) as f64, (i / w) as f64);
        *v = bilinear(image, sx, sy).map_or(0, |s| s.round().clamp(0.0, 255.0) as u8);
    }
    out
}

/// The mean gray level.
pub fn mean_level(image: &GrayImage) -> f64 {
    if image.data.is_empty() {
        return 0.0;
    }
    image.data.iter().map(|&v| f64::from(v)).sum::<f64>() / image.data.len() as f64
}

/// v' = mean + gain·(v − mean) + offset, clamped: gain > 1 enhances contrast ("brightened" in
/// the paper's Table 5: the bright parts saturate), gain < 1 reduces it ("darkened").
pub fn contrast(image: &GrayImage, gain: f64, offset: f64) -> GrayImage {
    let mean = mean_level(image);
    map_levels(image, |v| {
        (mean + gain * (v - mean) + offset)
            .round()
            .clamp(0.0, 255.0) as u8
    })
}

/// v' = 255·(v / 255)^γ, rounded.
pub fn gamma(image: &GrayImage, gamma: f64) -> GrayImage {
    map_levels(image, |v| (255.0 * (v / 255.0).powf(gamma)).round() as u8)
}

/// Every pixel's grey level mapped by `f`, through a table of its 256 values.
fn map_levels(image: &GrayImage, f: impl Fn(f64) -> u8) -> GrayImage {
    let lut: Vec<u8> = (0..=255u8).map(|v| f(f64::from(v))).collect();
    GrayImage {
        width: image.width,
        height: image.height,
        data: image.data.iter().map(|&v| lut[v as usize]).collect(),
    }
}

/// Each output sample of `n_out` the mean of `src` over its span of `src.len() / n_out`
/// samples, partly covered samples weighted by their cover: an area average.
fn area_resample(src: &[f64], n_out: usize) -> Vec<f64> {
    let scale = src.len() as f64 / n_out as f64;
    (0..n_out)
        .map(|k| {
            let (a, b) = (k as f64 * scale, (k + 1) as f64 * scale);
            let mut sum = 0.0;
            let mut i = a.floor() as usize;
            while (i as f64) < b && i < src.len() {
                let cover = (b.min(i as f64 + 1.0) - a.max(i as f64)).max(0.0);
                sum += cover * src[i];
                i += 1;
            }
            sum / scale
        })
        .collect()
}

/// `src` sampled at `n_out` points spread as pixel centres over the same extent, linearly
/// interpolated and held at the ends.
fn linear_resample(src: &[f64], n_out: usize) -> Vec<f64> {
    let scale = src.len() as f64 / n_out as f64;
    let last = src.len() - 1;
    (0..n_out)
        .map(|k| {
            let u = ((k as f64 + 0.5) * scale - 0.5).clamp(0.0, last as f64);
            let i = u.floor() as usize;
            let f = u - i as f64;
            let j = (i + 1).min(last);
            (1.0 - f) * src[i] + f * src[j]
        })
        .collect()
}

/// `resample` applied to every row, then to every column: `w × h` → `w_out × h_out`.
fn resample_2d(
    data: &[f64],
    (w, h): (usize, usize),
    (w_out, h_out): (usize, usize),
    resample: fn(&[f64], usize) -> Vec<f64>,
) -> Vec<f64> {
    let rows: Vec<f64> = data
        .chunks(w)
        .flat_map(|row| resample(row, w_out))
        .collect();
    let mut out = vec![0.0; w_out * h_out];
    let mut column = vec![0.0; h];
    for x in 0..w_out {
        for (y, c) in column.iter_mut().enumerate() {
            *c = rows[y * w_out + x];
        }
        for (y, v) in resample(&column, h_out).into_iter().enumerate() {
            out[y * w_out + x] = v;
        }
    }
    out
}

/// Shrunk `factor` times per axis by an area average, then enlarged back to the image's size
/// by bilinear interpolation: the image keeps its size and calibration, and loses the detail
/// a sensor of fewer pixels would not see.
pub fn downscale(image: &GrayImage, factor: f64) -> GrayImage {
    let (w, h) = (image.width as usize, image.height as usize);
    if w == 0 || h == 0 || factor <= 1.0 {
        return image.clone();
    }
    let small = (
        ((w as f64 / factor).round() as usize).max(1),
        ((h as f64 / factor).round() as usize).max(1),
    );
    let data: Vec<f64> = image.data.iter().map(|&v| f64::from(v)).collect();
    let shrunk = resample_2d(&data, (w, h), small, area_resample);
    let back = resample_2d(&shrunk, small, (w, h), linear_resample);
    GrayImage {
        width: image.width,
        height: image.height,
        data: back
            .into_iter()
            .map(|v| v.round().clamp(0.0, 255.0) as u8)
            .collect(),
    }
}

/// Applies a configured degradation; `key` seeds the noise ([`noise_key`]). Only the JPEG
/// round trip can fail (its codec's error).
pub fn apply(
    image: &GrayImage,
    degradation: &Degradation,
    key: u64,
) -> Result<GrayImage, VisionError> {
    Ok(match degradation {
        Degradation::None => image.clone(),
        Degradation::SaltPepper(p) => salt_pepper(image, p.fraction, key),
        Degradation::Blur(p) => gaussian_blur(image, p.sigma, p.kernel_size),
        Degradation::Barrel(p) => barrel(image, p.k1, p.k2),
        Degradation::ContrastUp(p) | Degradation::ContrastDown(p) => {
            contrast(image, degradation.contrast_gain().unwrap_or(1.0), p.offset)
        }
        Degradation::GaussianNoise(p) => gaussian_noise(image, p.sigma, key),
        Degradation::MotionBlur(p) => motion_blur(image, p.length_px),
        Degradation::Gamma(p) => gamma(image, p.gamma),
        Degradation::LowContrast(p) => contrast(image, 1.0 / p.factor, 0.0),
        Degradation::Downscale(p) => downscale(image, p.factor),
        Degradation::Jpeg(p) => vo_vision::jpeg::jpeg_round_trip(image, p.quality)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_noise_has_the_asked_spread_and_follows_its_key() {
        let flat = GrayImage::filled(200, 100, 128);
        let noisy = gaussian_noise(&flat, 10.0, 7);
        let n = noisy.data.len() as f64;
        let mean = noisy.data.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let sd = (noisy
            .data
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        // 20 000 samples: the mean within 0.3 and the sd within 3 % of σ.
        assert!((mean - 128.0).abs() < 0.3, "{mean}");
        assert!((sd - 10.0).abs() < 0.3, "{sd}");
        assert_eq!(noisy, gaussian_noise(&flat, 10.0, 7));
        assert_ne!(noisy, gaussian_noise(&flat, 10.0, 8));
        assert_eq!(gaussian_noise(&flat, 0.0, 7), flat);
    }

    #[test]
    fn motion_blur_smears_along_rows_only() {
        let mut impulse = GrayImage::filled(21, 5, 0);
        impulse.data[2 * 21 + 10] = 250;
        let blurred = motion_blur(&impulse, 5);
        let row: Vec<u8> = blurred.data[2 * 21..3 * 21].to_vec();
        assert_eq!(&row[8..13], &[50, 50, 50, 50, 50]);
        assert_eq!(row[7], 0);
        assert_eq!(row[13], 0);
        assert!(
            blurred.data[21..2 * 21].iter().all(|&v| v == 0),
            "other rows untouched"
        );
        let flat = GrayImage::filled(9, 3, 77);
        assert_eq!(
            motion_blur(&flat, 7),
            flat,
            "a constant stays (borders replicate)"
        );
        assert_eq!(motion_blur(&impulse, 1), impulse);
    }

    fn ramp(w: u32, h: u32) -> GrayImage {
        let mut img = GrayImage::filled(w, h, 0);
        for y in 0..h {
            for x in 0..w {
                img.data[(y * w + x) as usize] = ((x * 7 + y * 3) % 200 + 20) as u8;
            }
        }
        img
    }

    #[test]
    fn salt_pepper_fraction_and_determinism() {
        let img = GrayImage::filled(200, 100, 128);
        let key = noise_key(1, 3, 0, Side::Left);
        let a = salt_pepper(&img, 0.30, key);
        let b = salt_pepper(&img, 0.30, key);
        assert_eq!(a, b);
        let changed = a.data.iter().filter(|&&v| v != 128).count() as f64 / 20_000.0;
        assert!((changed - 0.30).abs() < 0.015, "{changed}");
        let salt = a.data.iter().filter(|&&v| v == 255).count() as f64 / 20_000.0;
        assert!((salt - 0.15).abs() < 0.015, "{salt}");
        let right = salt_pepper(&img, 0.30, noise_key(1, 3, 0, Side::Right));
        assert_ne!(a, right);
        assert_ne!(key, noise_key(2, 3, 0, Side::Left));
    }

    #[test]
    fn blur_keeps_constant_and_smooths_an_impulse() {
        let flat = GrayImage::filled(30, 20, 90);
        assert_eq!(gaussian_blur(&flat, 2.0, 0), flat);
        let mut imp = GrayImage::filled(41, 41, 0);
        imp.data[20 * 41 + 20] = 255;
        let b = gaussian_blur(&imp, 1.0, 0);
        assert_eq!(blur_kernel_size(1.0, 0), 7);
        // Peak 255/(2πσ²) ≈ 40.6.
        assert!(
            (i32::from(b.get(20, 20)) - 41).abs() <= 1,
            "{}",
            b.get(20, 20)
        );
        assert_eq!(b.get(21, 20), b.get(19, 20));
        assert_eq!(b.get(20, 21), b.get(21, 20));
    }

    #[test]
    fn barrel_model_inverts_and_keeps_the_centre() {
        let m = BarrelModel::new(1241, 376, 0.2, 0.05);
        for &(x, y) in &[(0.0, 0.0), (100.0, 50.0), (1240.0, 375.0), (620.0, 187.5)] {
            let (u, v) = m.clean_of_distorted(x, y);
            let (bx, by) = m.distorted_of_clean(u, v);
            assert!((bx - x).abs() < 1e-6 && (by - y).abs() < 1e-6, "{x},{y}");
        }
        // Corner samples from further out: r(1 + k1 + k2) = 1.25 at the corner.
        let (u, _) = m.clean_of_distorted(0.0, 0.0);
        assert!((u - (620.0 - 1.25 * 620.0)).abs() < 1e-6);
        let img = ramp(64, 48);
        let d = barrel(&img, 0.0, 0.0);
        assert_eq!(d, img);
        let d = barrel(&img, 0.3, 0.0);
        assert_ne!(d, img);
    }

    #[test]
    fn gamma_keeps_the_ends_and_darkens_the_mid_tones() {
        let img = GrayImage {
            width: 3,
            height: 1,
            data: vec![0, 128, 255],
        };
        assert_eq!(gamma(&img, 1.0).data, img.data);
        // 255 · (128 / 255)² = 64.25.
        assert_eq!(gamma(&img, 2.0).data, [0, 64, 255]);
        let low = apply(
            &img,
            &Degradation::LowContrast(vo_config::LowContrastParams { factor: 2.0 }),
            0,
        )
        .expect("plain Rust");
        assert_eq!(low.data, contrast(&img, 0.5, 0.0).data);
    }

    #[test]
    fn downscale_keeps_the_size_and_smooth_images_and_loses_fine_detail() {
        let (w, h) = (64u32, 40u32);
        let ramp = GrayImage {
            width: w,
            height: h,
            data: (0..w * h)
                .map(|i| (20 + 2 * (i % w) + i / w) as u8)
                .collect(),
        };
        let down = downscale(&ramp, 4.0);
        assert_eq!((down.width, down.height), (w, h));
        assert_eq!(downscale(&ramp, 1.0), ramp);
        // A linear ramp survives an area average and a linear enlargement, away from the ends
        // (where the enlargement holds the last sample).
        for y in 4..(h as usize - 4) {
            for x in 4..(w as usize - 4) {
                let (a, b) = (ramp.data[y * w as usize + x], down.data[y * w as usize + x]);
                assert!(a.abs_diff(b) <= 1, "({x}, {y}): {a} → {b}");
            }
        }
        // A one-pixel checkerboard averages out to its mean.
        let checker = GrayImage {
            width: w,
            height: h,
            data: (0..w * h)
                .map(|i| if (i % w + i / w) % 2 == 0 { 0 } else { 254 })
                .collect(),
        };
        let grey = downscale(&checker, 2.0);
        assert!(grey.data.iter().all(|&v| v == 127), "{:?}", &grey.data[..8]);
        // A factor that does not divide the size: every output pixel stays in range and the
        // mean is kept.
        let odd = downscale(&ramp, 3.3);
        let mean = |i: &GrayImage| mean_level(i);
        assert!((mean(&odd) - mean(&ramp)).abs() < 1.0);
    }

    #[test]
    fn contrast_up_and_down_about_the_mean() {
        let img = ramp(50, 40);
        let m = mean_level(&img);
        let up = contrast(&img, 1.5, 0.0);
        let down = contrast(&img, 0.5, 0.0);
        let spread = |i: &GrayImage| {
            let mu = mean_level(i);
            i.data
                .iter()
                .map(|&v| (f64::from(v) - mu).abs())
                .sum::<f64>()
        };
        assert!(spread(&up) > spread(&img) && spread(&down) < spread(&img));
        assert!((mean_level(&down) - m).abs() < 1.0);
        assert_eq!(contrast(&img, 1.0, 0.0), img);
    }
}
