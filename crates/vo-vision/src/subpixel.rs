//! Sub-pixel disparity by block matching along the row (plain Rust).
//!
//! Detectors give integer (FAST, GFTT) or pyramid-quantised positions, found independently in
//! the two images; a disparity off by half a pixel at 30 px is a 1.7 % depth error. Matching a
//! small patch of the left image along the right row and fitting a V through the SAD
//! minimum gives the disparity to about a tenth of a pixel.
//!
//! It runs for every stereo match (≈ 5000 a KITTI frame), so the patch rows are held as
//! machine words (a 7-byte row in a `u64`, an 11-byte search row in a `u128`, unused bytes 0)
//! and, on x86-64, compared with SSE2's `psadbw` (part of the x86-64 baseline): two rows per
//! 128-bit register, the junk byte of each row zero on both sides.

use vo_dataset::GrayImage;

use crate::Keypoint;

/// Half-size of the matched patch: 7×7 px.
pub const PATCH_RADIUS: i32 = 3;
const PATCH_SIDE: usize = (2 * PATCH_RADIUS + 1) as usize;
const PATCH_PIXELS: u32 = (PATCH_SIDE * PATCH_SIDE) as u32;
/// Integer disparity offsets searched about the descriptor match's disparity.
pub const SEARCH_RADIUS: i32 = 2;
const SEARCH_OFFSETS: usize = (2 * SEARCH_RADIUS + 1) as usize;
/// Right-image columns covering every searched patch: 11.
const SEARCH_WIDTH: usize = PATCH_SIDE + 2 * SEARCH_RADIUS as usize;
/// A patch flatter than this (mean absolute deviation, grey levels) has no disparity signal.
const MIN_PATCH_TEXTURE: f32 = 2.0;

/// The left patch, one row per word (byte i = column i, byte 7 = 0).
type PatchRows = [u64; PATCH_SIDE];
/// The right rows searched, one per word (byte i = column i, bytes 11.. = 0).
type BandRows = [u128; PATCH_SIDE];

/// The low `PATCH_SIDE` bytes of a word.
const PATCH_ROW_MASK: u64 = (1 << (8 * PATCH_SIDE)) - 1;
const BAND_ROW_MASK: u128 = (1 << (8 * SEARCH_WIDTH)) - 1;

/// The disparity of a stereo match of left keypoint `left_kp` and right keypoint `right_kp`:
/// refined by [`refine_disparity`] with `block_matching` (`None` where it finds none), else
/// the difference of the two keypoints' columns.
pub fn match_disparity(
    left: &GrayImage,
    right: &GrayImage,
    left_kp: &Keypoint,
    right_kp: &Keypoint,
    block_matching: bool,
) -> Option<f32> {
    let coarse = left_kp.x - right_kp.x;
    if block_matching {
        refine_disparity(left, right, left_kp.x, left_kp.y, coarse)
    } else {
        Some(coarse)
    }
}

/// Refines the disparity of a left point (x, y) whose descriptor match gave `disparity`.
///
/// Patches are compared at whole-pixel positions (the left patch about the nearest pixel, right
/// patches at whole-pixel shifts): interpolating one side only would smooth it and pull the
/// minimum towards whole disparities. The returned disparity is the patch's, and it is the
/// keypoint's own: where the disparity is locally constant the right image sees (x, y) at
/// x − disparity, whatever x's fraction (adding x − x0 would put the keypoint's sub-pixel
/// fraction into its depth).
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
    let (wu, rw) = (left.width as usize, right.width as usize);
    let (px0, py0) = ((x0 - r) as usize, (y0 - r) as usize);
    // Right columns from the largest disparity's patch start to the smallest's end.
    let rx0 = (x0 - (d0 + s) - r) as usize;
    let mut patch: PatchRows = [0; PATCH_SIDE];
    let mut band: BandRows = [0; PATCH_SIDE];
    for j in 0..PATCH_SIDE {
        patch[j] = load_patch_row(&left.data, (py0 + j) * wu + px0)?;
        band[j] = load_band_row(&right.data, (py0 + j) * rw + rx0)?;
    }
    if !is_textured(&patch) {
        return None;
    }
    disparity_from_costs(sads(&patch, &band), d0)
}

/// The `PATCH_SIDE` bytes at `offset` (`None` past the end of a malformed image).
fn load_patch_row(data: &[u8], offset: usize) -> Option<u64> {
    let bytes = data.get(offset..)?;
    match bytes.first_chunk::<8>() {
        // One 8-byte load, the byte past the row masked off.
        Some(word) => Some(u64::from_le_bytes(*word) & PATCH_ROW_MASK),
        None => {
            let mut word = [0u8; 8];
            word[..PATCH_SIDE].copy_from_slice(bytes.get(..PATCH_SIDE)?);
            Some(u64::from_le_bytes(word))
        }
    }
}

/// The `SEARCH_WIDTH` bytes at `offset` (`None` past the end of a malformed image).
fn load_band_row(data: &[u8], offset: usize) -> Option<u128> {
    let bytes = data.get(offset..)?;
    match bytes.first_chunk::<16>() {
        Some(word) => Some(u128::from_le_bytes(*word) & BAND_ROW_MASK),
        None => {
            let mut word = [0u8; 16];
            word[..SEARCH_WIDTH].copy_from_slice(bytes.get(..SEARCH_WIDTH)?);
            Some(u128::from_le_bytes(word))
        }
    }
}

/// The pixels of a patch in row-major order.
fn patch_pixels(patch: &PatchRows) -> impl Iterator<Item = u8> + '_ {
    patch
        .iter()
        .flat_map(|row| row.to_le_bytes().into_iter().take(PATCH_SIDE))
}

/// Whether the patch's mean absolute deviation reaches [`MIN_PATCH_TEXTURE`], decided exactly
/// as the f32 expression `Σ|v − mean| / n < MIN_PATCH_TEXTURE` (mean = Σv / n, summed in
/// row-major order) decides it, which [`f32_texture_is_flat`] evaluates.
///
/// In integers, n·Σ|v − Σv/n| = Σ|n·v − Σv| =: T exactly. The f32 expression differs from
/// T/n² by rounding only: the mean by ≤ 2⁻²⁴·255, each term by ≤ 2·2⁻²⁴·255, each of the 48
/// additions by ≤ 2⁻²⁴·(n·255), in all < 0.04 grey levels on the sum Σ|v − mean| (≈ 2 on
/// T), and the division by n and the comparison with 2.0 cannot move a sum that is ≥ 0.01
/// from 2n across the threshold. So T outside ±n of the threshold n²·2 decides as the f32
/// expression does, with a wide margin; inside (rare: almost flat patches), the f32 expression
/// itself decides.
fn is_textured(patch: &PatchRows) -> bool {
    let n = PATCH_PIXELS;
    let threshold = n * n * MIN_PATCH_TEXTURE as u32;
    let deviation = scaled_absolute_deviation(patch);
    if deviation + n <= threshold {
        false
    } else if deviation >= threshold + n {
        true
    } else {
        !f32_texture_is_flat(patch)
    }
}

/// The texture test in f32, term by term in row-major order (the decision is defined by it).
fn f32_texture_is_flat(patch: &PatchRows) -> bool {
    let count = PATCH_PIXELS as f32;
    let sum: u32 = patch_pixels(patch).map(u32::from).sum();
    let mean = sum as f32 / count;
    let spread: f32 = patch_pixels(patch)
        .map(|v| (f32::from(v) - mean).abs())
        .sum();
    spread / count < MIN_PATCH_TEXTURE
}

/// Σ|n·v − Σv| over the patch (n = 49 pixels; each term ≤ 49·255, fits i16).
fn scaled_absolute_deviation(patch: &PatchRows) -> u32 {
    #[cfg(target_arch = "x86_64")]
    {
        sse2::scaled_absolute_deviation(patch)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        portable::scaled_absolute_deviation(patch)
    }
}

/// SADs of the patch against the right row at every searched offset: index k is disparity
/// d0 + k − s, whose patch starts at band column 2s − k.
fn sads(patch: &PatchRows, band: &BandRows) -> [u32; SEARCH_OFFSETS] {
    #[cfg(target_arch = "x86_64")]
    {
        sse2::sads(patch, band)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        portable::sads(patch, band)
    }
}

/// The sub-pixel disparity from the SADs about d0 (`None`: minimum at the window's edge).
fn disparity_from_costs(sads: [u32; SEARCH_OFFSETS], d0: i64) -> Option<f32> {
    let s = i64::from(SEARCH_RADIUS);
    // Exact in f32 (≤ 49·255); the first of equal minima wins, as `min_by` picks it.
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
    Some((d0 + best as i64 - s) as f32 + offset.clamp(-0.5, 0.5))
}

/// Plain-Rust kernels: the path off x86-64, and the SSE2 kernels' check in the tests.
#[cfg(any(not(target_arch = "x86_64"), test))]
mod portable {
    use super::*;

    pub(super) fn scaled_absolute_deviation(patch: &PatchRows) -> u32 {
        let sum: i32 = patch_pixels(patch).map(i32::from).sum();
        patch_pixels(patch)
            .map(|v| (PATCH_PIXELS as i32 * i32::from(v) - sum).unsigned_abs())
            .sum()
    }

    pub(super) fn sads(patch: &PatchRows, band: &BandRows) -> [u32; SEARCH_OFFSETS] {
        let mut sads = [0u32; SEARCH_OFFSETS];
        for (&lrow, &rrow) in patch.iter().zip(band) {
            let lbytes = lrow.to_le_bytes();
            let rbytes = rrow.to_le_bytes();
            for (k, sad) in sads.iter_mut().enumerate() {
                let start = 2 * SEARCH_RADIUS as usize - k;
                *sad += lbytes[..PATCH_SIDE]
                    .iter()
                    .zip(&rbytes[start..start + PATCH_SIDE])
                    .map(|(&a, &b)| u32::from(a.abs_diff(b)))
                    .sum::<u32>();
            }
        }
        sads
    }
}

/// SSE2 kernels (the x86-64 baseline: always available there, no runtime detection).
#[cfg(target_arch = "x86_64")]
// The intrinsics used take no pointers: safe to call since Rust 1.87 where SSE2 is enabled,
// `unsafe` before (rust-version 1.80).
#[allow(unused_unsafe)]
mod sse2 {
    use super::*;
    use std::arch::x86_64::*;

    /// Two words in one register: `low` in bytes 0..8, `high` in 8..16.
    fn pair(low: u64, high: u64) -> __m128i {
        unsafe { _mm_set_epi64x(high as i64, low as i64) }
    }

    /// The patch as four registers of two rows each (the last row with a zero row).
    fn patch_registers(patch: &PatchRows) -> [__m128i; 4] {
        [
            pair(patch[0], patch[1]),
            pair(patch[2], patch[3]),
            pair(patch[4], patch[5]),
            pair(patch[6], 0),
        ]
    }

    /// The sum of both 64-bit lanes.
    fn lane_sum(v: __m128i) -> u32 {
        unsafe {
            let both = _mm_add_epi64(v, _mm_unpackhi_epi64(v, v));
            _mm_cvtsi128_si32(both) as u32
        }
    }

    pub(super) fn scaled_absolute_deviation(patch: &PatchRows) -> u32 {
        let rows = patch_registers(patch);
        unsafe {
            let zero = _mm_setzero_si128();
            // Byte sums against zero: the pixel sum (the zero bytes add nothing).
            let mut sum = _mm_sad_epu8(rows[0], zero);
            for &r in &rows[1..] {
                sum = _mm_add_epi64(sum, _mm_sad_epu8(r, zero));
            }
            let sum = _mm_set1_epi16(lane_sum(sum) as i16);
            let n = _mm_set1_epi16(PATCH_PIXELS as i16);
            // 16-bit lane 7 of each unpacked row is its padding byte: |0·n − Σv| must not count.
            let real = _mm_set_epi16(0, -1, -1, -1, -1, -1, -1, -1);
            let ones = _mm_set1_epi16(1);
            let mut total = _mm_setzero_si128();
            let mut add_row = |row: __m128i| {
                let d = _mm_sub_epi16(_mm_mullo_epi16(row, n), sum);
                let abs = _mm_and_si128(_mm_max_epi16(d, _mm_sub_epi16(zero, d)), real);
                total = _mm_add_epi32(total, _mm_madd_epi16(abs, ones));
            };
            for (i, &r) in rows.iter().enumerate() {
                add_row(_mm_unpacklo_epi8(r, zero));
                if i < 3 {
                    add_row(_mm_unpackhi_epi8(r, zero));
                }
            }
            let t = _mm_add_epi32(total, _mm_shuffle_epi32::<0b01_00_11_10>(total));
            let t = _mm_add_epi32(t, _mm_shuffle_epi32::<0b10_11_00_01>(t));
            _mm_cvtsi128_si32(t) as u32
        }
    }

    /// The SAD of the patch against the band rows shifted right by `START` bytes.
    fn sad_at<const START: i32>(left: &[__m128i; 4], band: &[__m128i; PATCH_SIDE]) -> u32 {
        unsafe {
            // Keeps bytes 0..7 of each row: the shifted-in 8th column is masked to 0, as in
            // the patch.
            let keep = _mm_set_epi64x(PATCH_ROW_MASK as i64, PATCH_ROW_MASK as i64);
            let row = |j: usize| _mm_srli_si128::<START>(band[j]);
            let two = |a: __m128i, b: __m128i| _mm_and_si128(_mm_unpacklo_epi64(a, b), keep);
            let s01 = _mm_sad_epu8(left[0], two(row(0), row(1)));
            let s23 = _mm_sad_epu8(left[1], two(row(2), row(3)));
            let s45 = _mm_sad_epu8(left[2], two(row(4), row(5)));
            let s6 = _mm_sad_epu8(left[3], two(row(6), _mm_setzero_si128()));
            lane_sum(_mm_add_epi64(
                _mm_add_epi64(s01, s23),
                _mm_add_epi64(s45, s6),
            ))
        }
    }

    pub(super) fn sads(patch: &PatchRows, band: &BandRows) -> [u32; SEARCH_OFFSETS] {
        let left = patch_registers(patch);
        let band = band.map(|w| pair(w as u64, (w >> 64) as u64));
        // Index k starts at band column 2s − k (SEARCH_RADIUS = 2).
        [
            sad_at::<4>(&left, &band),
            sad_at::<3>(&left, &band),
            sad_at::<2>(&left, &band),
            sad_at::<1>(&left, &band),
            sad_at::<0>(&left, &band),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The implementation before the word/SSE2 kernels (arrays, iterator sums, f32 texture
    /// test): the new one must return exactly what it returns.
    fn reference_refine_disparity(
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
        let (wu, rw) = (left.width as usize, right.width as usize);
        let (px0, py0) = ((x0 - r) as usize, (y0 - r) as usize);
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
        if spread / count < MIN_PATCH_TEXTURE {
            return None;
        }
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
        let rise = c0.max(c2) - c1;
        let offset = if rise > 0.0 {
            0.5 * (c0 - c2) / rise
        } else {
            0.0
        };
        let disparity_at_x0 = (d0 + best as i64 - s) as f32 + offset.clamp(-0.5, 0.5);
        Some(disparity_at_x0)
    }

    /// xorshift64*: reproducible test data without a dependency.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
        fn unit(&mut self) -> f32 {
            (self.next() >> 40) as f32 / (1u64 << 24) as f32
        }
    }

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

    /// A stereo pair of one of several kinds: white noise (with saturated extremes), the
    /// right image a noisy shifted copy of the left, nearly flat noise about the texture
    /// threshold, and flat blocks with textured ones.
    /// Returns the pair and the shift (px) of the right image.
    fn random_pair(rng: &mut Rng, kind: u64) -> (GrayImage, GrayImage, usize) {
        let w = 20 + rng.below(100) as u32;
        let h = 8 + rng.below(30) as u32;
        let mut l = GrayImage::filled(w, h, 0);
        let base = rng.below(256) as i64;
        for (i, v) in l.data.iter_mut().enumerate() {
            let (x, y) = (i as u32 % w, i as u32 / w);
            *v = match kind {
                0 => rng.below(256) as u8,
                // Mean absolute deviations of 2 on average: the texture threshold.
                1 => (base + rng.below(8) as i64).clamp(0, 255) as u8,
                2 => (base + rng.below(3) as i64 * 3 - 3).clamp(0, 255) as u8,
                _ if (x / 9 + y / 9) % 2 == 0 => base as u8,
                _ => (rng.below(2) * 255) as u8,
            };
        }
        let shift = rng.below(12) as usize;
        let mut r = GrayImage::filled(w, h, 0);
        for y in 0..h as usize {
            for x in 0..w as usize {
                let src = l.data[y * w as usize + (x + shift).min(w as usize - 1)];
                let noise = rng.below(5) as i16 - 2;
                r.data[y * w as usize + x] = (i16::from(src) + noise).clamp(0, 255) as u8;
            }
        }
        (l, r, shift)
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
    fn a_sub_pixel_keypoint_gets_its_surface_disparity() {
        // ORB's pyramid levels, BRISK, KAZE and XFeat place keypoints between pixels; on a
        // fronto-parallel surface each has the surface's disparity, not that plus its fraction.
        let (l, r) = textured_pair(12.3);
        for x in [59.6f32, 59.8, 60.2, 60.4, 60.49, 61.3] {
            let d = refine_disparity(&l, &r, x, 20.25, 12.0).unwrap();
            assert!((d - 12.3).abs() < 0.08, "x {x}: {d}");
        }
    }

    #[test]
    fn rejects_flat_patches_and_borders() {
        let flat = GrayImage::filled(100, 40, 80);
        assert!(refine_disparity(&flat, &flat, 50.0, 20.0, 5.0).is_none());
        let (l, r) = textured_pair(5.0);
        assert!(refine_disparity(&l, &r, 2.0, 20.0, 1.0).is_none());
        assert!(refine_disparity(&l, &r, 60.0, 1.0, 5.0).is_none());
    }

    #[test]
    fn matches_the_reference_implementation_exactly() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let (mut some, mut none) = (0, 0);
        for pair in 0..400 {
            let (l, mut r, shift) = random_pair(&mut rng, pair % 4);
            if pair % 25 == 0 {
                // A right image of another size: rejected by both.
                r = GrayImage::filled(r.width + 1, r.height, 7);
            }
            for _ in 0..250 {
                // Positions from outside the image to past its end, on and off half pixels.
                let margin = if rng.below(8) == 0 { 4 } else { 0 };
                let x =
                    rng.below(u64::from(l.width) + 2 * margin) as f32 - margin as f32 + rng.unit();
                let y =
                    rng.below(u64::from(l.height) + 2 * margin) as f32 - margin as f32 + rng.unit();
                let x = if rng.below(4) == 0 {
                    x.round() + 0.5
                } else {
                    x
                };
                // Mostly about the true shift (refined), sometimes anywhere (edge minima).
                let disparity = if rng.below(4) == 0 {
                    rng.below(20) as f32 - 4.0 + rng.unit()
                } else {
                    shift as f32 + rng.below(5) as f32 - 2.0 + rng.unit() - 0.5
                };
                let new = refine_disparity(&l, &r, x, y, disparity);
                let old = reference_refine_disparity(&l, &r, x, y, disparity);
                assert_eq!(
                    new.map(f32::to_bits),
                    old.map(f32::to_bits),
                    "pair {pair} ({}×{}) at ({x}, {y}) disparity {disparity}: {new:?} vs {old:?}",
                    l.width,
                    l.height
                );
                if new.is_some() {
                    some += 1;
                } else {
                    none += 1;
                }
            }
        }
        // Both outcomes occur often enough for the comparison to mean something.
        assert!(
            some > 15_000 && none > 15_000,
            "{some} refined, {none} rejected"
        );
    }

    /// Random patches from flat to noisy, many of them about the texture threshold.
    fn random_patch(rng: &mut Rng) -> PatchRows {
        let base = rng.below(256) as i64;
        let amplitude = [1, 2, 3, 4, 5, 6, 8, 256][rng.below(8) as usize];
        let mut patch = [0u64; PATCH_SIDE];
        for row in &mut patch {
            for i in 0..PATCH_SIDE {
                let v = (base + rng.below(amplitude) as i64 - amplitude as i64 / 2).clamp(0, 255);
                *row |= (v as u64) << (8 * i);
            }
        }
        patch
    }

    #[test]
    fn the_integer_texture_test_decides_as_the_f32_expression() {
        let mut rng = Rng(42);
        let n = PATCH_PIXELS;
        let threshold = n * n * MIN_PATCH_TEXTURE as u32;
        let mut near = 0;
        for _ in 0..200_000 {
            let patch = random_patch(&mut rng);
            assert_eq!(
                is_textured(&patch),
                !f32_texture_is_flat(&patch),
                "{patch:x?}"
            );
            let t = portable::scaled_absolute_deviation(&patch);
            // The exact integer against the f32 sum, far from the threshold too.
            let spread_f32: f32 = {
                let mean = patch_pixels(&patch).map(u32::from).sum::<u32>() as f32 / n as f32;
                patch_pixels(&patch)
                    .map(|v| (f32::from(v) - mean).abs())
                    .sum()
            };
            assert!(
                (spread_f32 - t as f32 / n as f32).abs() < 0.04,
                "{patch:x?}"
            );
            if t.abs_diff(threshold) < n {
                near += 1;
            }
        }
        assert!(near > 1000, "only {near} patches about the threshold");
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_sse2_kernels_agree_with_the_portable_ones() {
        let mut rng = Rng(7);
        for i in 0..100_000 {
            let patch = random_patch(&mut rng);
            let mut band = [0u128; PATCH_SIDE];
            for row in &mut band {
                // Saturated bytes are the likeliest to expose a signed/unsigned slip.
                *row = match i % 3 {
                    0 => u128::from(rng.next()) | u128::from(rng.next()) << 64,
                    1 => u128::MAX,
                    _ => u128::from(rng.next() & 0x8080_8080_8080_8080),
                } & BAND_ROW_MASK;
            }
            assert_eq!(sse2::sads(&patch, &band), portable::sads(&patch, &band));
            assert_eq!(
                sse2::scaled_absolute_deviation(&patch),
                portable::scaled_absolute_deviation(&patch)
            );
        }
        let white = [PATCH_ROW_MASK; PATCH_SIDE];
        assert_eq!(sse2::scaled_absolute_deviation(&white), 0);
        assert_eq!(
            sse2::sads(&white, &[0; PATCH_SIDE]),
            [49 * 255; SEARCH_OFFSETS]
        );
    }

    #[test]
    fn a_truncated_image_is_rejected_not_a_panic() {
        let (mut l, r) = textured_pair(5.0);
        l.data.truncate(l.data.len() - 200);
        assert_eq!(refine_disparity(&l, &r, 60.0, 37.0, 5.0), None);
    }
}
