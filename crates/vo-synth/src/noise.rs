//! Hash-based procedural noise. Every value is a pure function of its integer inputs and the
//! seed, so renders do not depend on thread order and the same command writes the same bytes.

/// A 64-bit avalanche mix (splitmix64's finaliser): nearby inputs give unrelated outputs.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hash of a seed and up to three integers: one avalanche mix of a linear combination (enough
/// for textures and noise, and cheap enough to call per pixel).
#[inline]
pub fn hash3(seed: u64, a: i64, b: i64, c: i64) -> u64 {
    mix64(
        seed.wrapping_mul(0xd6e8_feb8_6659_fd93)
            ^ (a as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ (b as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
            ^ (c as u64).wrapping_mul(0x1656_67b1_9e37_79f9),
    )
}

/// `x.floor()` without a library call (the baseline x86-64 target has no rounding
/// instruction); see [`floor_i`] for its range and precision.
#[inline(always)]
pub fn floor(x: f64) -> f64 {
    floor_i(x).0
}

/// Truncation towards zero (no saturation or NaN checks, so this is one `cvttsd2si`; out of
/// range it gives `i64::MIN`).
#[inline(always)]
pub fn trunc_small(x: f64) -> i64 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: SSE2 is part of the x86-64 baseline.
        unsafe { std::arch::x86_64::_mm_cvttsd_si64(std::arch::x86_64::_mm_set_sd(x)) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        x as i64
    }
}

/// Shifts arguments of [`floor_i`] positive, so that truncation is the floor.
const FLOOR_OFFSET: i64 = 1 << 31;

/// `floor(x)` and the same value as an integer, for |x| < 2³¹ (world metres, lattice cells
/// and pixel indices are far inside): one truncation of `x + 2³¹`, no branch. Within 2⁻²²
/// below an integer it may give that integer (the sum rounds up), a step no texture shows;
/// out of range the result is meaningless but deterministic.
#[inline(always)]
pub fn floor_i(x: f64) -> (f64, i64) {
    let i = trunc_small(x + FLOOR_OFFSET as f64).wrapping_sub(FLOOR_OFFSET);
    (i as f64, i)
}

/// A uniform number in [0, 1) from a hash.
#[inline]
pub fn unit(h: u64) -> f64 {
    // Via i64: the value is below 2⁵³, so this is exact and one signed conversion (u64 → f64
    // costs a branch and several instructions on x86-64).
    (h >> 11) as i64 as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform number in [lo, hi) from a seed and integers.
#[inline]
pub fn uniform(seed: u64, a: i64, b: i64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * unit(hash3(seed, a, b, 0))
}

/// An approximately standard-normal number from one hash: the sum of four 16-bit uniforms,
/// centred and scaled to unit variance (Irwin–Hall, tails bounded at ±3.46 σ). Four times
/// cheaper than Box–Muller, and sensor noise needs no far tails.
#[inline]
pub fn gaussian(h: u64) -> f64 {
    let sum = (h & 0xffff) + ((h >> 16) & 0xffff) + ((h >> 32) & 0xffff) + (h >> 48);
    // Each term is uniform on [0, 65535]: mean 32767.5, variance 65536²/12.
    const MEAN: f64 = 4.0 * 32767.5;
    const SCALE: f64 = 1.0 / (65536.0 * 0.577_350_269_189_625_8); // 1 / sqrt(4 · 65536² / 12)
    (sum as i64 as f64 - MEAN) * SCALE
}

#[inline(always)]
fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// The cell of a lattice coordinate and the position in it (in [0, 1), or a hair below 0 where
/// [`floor_i`] rounds up, which noise interpolation tolerates). Coordinates stay within ±2³¹
/// cells, far beyond any route.
#[inline(always)]
fn cell(x: f64) -> (i64, f64) {
    let (f, i) = floor_i(x);
    (i, x - f)
}

/// The seed as value noise hashes it (32 bits).
#[inline(always)]
fn seed32(seed: u64) -> u32 {
    (seed ^ (seed >> 32)) as u32
}

/// Value noise in the cell (ix, iy) at offsets (fx, fy): hashed values on the integer
/// lattice, smoothly interpolated. Lattice coordinates wrap at 2³² cells. Each row of the
/// lattice is hashed once and each corner costs one more multiply; the corners stay integers
/// until one final scale.
#[inline(always)]
fn value2_cell(seed: u32, ix: i64, iy: i64, fx: f64, fy: f64) -> f64 {
    let (ix, iy) = (ix as u32, iy as u32);
    let (tx, ty) = (smooth(fx), smooth(fy));
    let row = |y: u32| {
        let r = (y ^ seed).wrapping_mul(0x9e37_79b9);
        r ^ (r >> 16)
    };
    let corner = |r: u32, x: u32| {
        let mut v = (r ^ x.wrapping_mul(0x2c1b_3c6d)).wrapping_mul(0x85eb_ca6b);
        v ^= v >> 15;
        f64::from(v >> 8)
    };
    let (r0, r1) = (row(iy), row(iy.wrapping_add(1)));
    let ix1 = ix.wrapping_add(1);
    let (v00, v10, v01, v11) = (
        corner(r0, ix),
        corner(r0, ix1),
        corner(r1, ix),
        corner(r1, ix1),
    );
    let a = v00 + (v10 - v00) * tx;
    let b = v01 + (v11 - v01) * tx;
    (a + (b - a) * ty) * (1.0 / 16_777_216.0)
}

/// 2D value noise in [0, 1]: hashed values on the integer lattice, smoothly interpolated.
/// Value noise is most of a frame's cost.
#[inline(always)]
pub fn value2(seed: u64, x: f64, y: f64) -> f64 {
    let ((ix, fx), (iy, fy)) = (cell(x), cell(y));
    value2_cell(seed32(seed), ix, iy, fx, fy)
}

/// Amplitude ratio between successive octaves.
const PERSISTENCE: f64 = 0.55;

/// Fractal value noise in [0, 1], filtered by the pixel footprint: an octave whose cells are
/// smaller than about three pixels would alias, so it fades to its mean (0.5) instead (and
/// finer ones are skipped). This is the texture half of anti-aliasing; supersampling handles
/// geometric edges.
///
/// `wavelength`: cell size of the coarsest octave (metres); each octave halves it.
/// `footprint`: the size of one pixel on the surface (metres).
#[inline(always)]
pub fn fbm(seed: u64, x: f64, y: f64, wavelength: f64, octaves: u32, footprint: f64) -> f64 {
    // Pixels per cell over 2: fully on at ≥ 4 pixels per cell, off at ≤ 2 (finer cells
    // would alias, and cost time for detail no pixel shows).
    // Multiplications by reciprocals the caller's other calls share (a division costs a
    // dozen multiplications' time; the compiler reuses `0.5 / footprint` and folds the rest).
    let pixels_per_cell = wavelength * (0.5 / footprint);
    let mut norm = 0.0;
    let mut amp = 1.0;
    let mut active: u32 = 0;
    let mut p = pixels_per_cell;
    for _ in 0..octaves {
        norm += amp;
        amp *= PERSISTENCE;
        if p > 1.0 {
            active += 1;
        }
        p *= 0.5;
    }
    if active == 0 {
        return 0.5;
    }
    // Each octave's cell index is the finest active one's shifted right (floor(x / 2) =
    // floor(floor(x) / 2), and scaling by powers of two is exact), so the lattice is located
    // once per axis instead of once per octave.
    let finest = active - 1;
    let scale = (1u64 << finest) as i64 as f64;
    let freq = scale * (1.0 / wavelength);
    let (xf, yf) = (x * freq, y * freq);
    let ((ixf, _), (iyf, _)) = (cell(xf), cell(yf));
    let mut deviation = 0.0;
    let mut amp = 1.0;
    let mut p = pixels_per_cell;
    // 2^-finest, exactly, without a division.
    let mut coarsen = f64::from_bits((1023 - u64::from(finest)) << 52);
    for o in 0..active {
        let shift = finest - o;
        let (ix, iy) = (ixf >> shift, iyf >> shift);
        let (xo, yo) = (xf * coarsen, yf * coarsen);
        let n = value2_cell(
            seed32(seed.wrapping_add(u64::from(o))),
            ix,
            iy,
            xo - ix as f64,
            yo - iy as f64,
        );
        deviation += amp * (n - 0.5) * (p - 1.0).min(1.0);
        amp *= PERSISTENCE;
        p *= 0.5;
        coarsen *= 2.0;
    }
    0.5 + deviation * (1.0 / norm)
}

/// A box-filtered indicator of `a ≤ x ≤ b` (one division: shading calls this a lot).
#[inline]
pub fn aa_band(a: f64, b: f64, x: f64, w: f64) -> f64 {
    let inv = 1.0 / w;
    let step = |edge: f64| ((x - edge) * inv + 0.5).clamp(0.0, 1.0);
    (step(a) - step(b)).max(0.0)
}

/// Rectangular asphalt repairs on a 7 m grid, one in three cells: sharp corners at road level
/// (the town's and the motorway's asphalt alike).
pub fn repair_patches(seed: u64, x: f64, z: f64, fp: f64, v: f64) -> f64 {
    const CELL: f64 = 7.0;
    let (i, j) = (floor(x * (1.0 / CELL)), floor(z * (1.0 / CELL)));
    let h = hash3(seed ^ 0x7e9a, i as i64, j as i64, 0);
    if unit(h) > 0.33 {
        return v;
    }
    let (lx, lz) = (x - i * CELL, z - j * CELL);
    let r = |k: u32| unit(mix64(h.wrapping_add(u64::from(k))));
    let (x0, z0) = (r(1) * 4.0, r(2) * 4.0);
    let (x1, z1) = (x0 + 0.8 + r(3) * 2.0, z0 + 0.8 + r(4) * 2.5);
    let cover = aa_band(x0, x1, lx, fp) * aa_band(z0, z1, lz, fp);
    let tone = if r(5) < 0.5 { 0.12 } else { 0.30 };
    v + (tone - v) * cover
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_has_unit_variance() {
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for i in 0..n {
            let g = gaussian(hash3(7, i, 0, 0));
            s += g;
            s2 += g * g;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
    }

    #[test]
    fn value_noise_is_continuous_and_bounded() {
        for i in 0..1000 {
            let x = i as f64 * 0.0137;
            let a = value2(3, x, 1.3);
            let b = value2(3, x + 1e-6, 1.3);
            assert!((0.0..=1.0).contains(&a));
            assert!((a - b).abs() < 1e-4);
        }
        // Far apart, values are unrelated (not one repeated tile).
        let differs = (0..100)
            .filter(|&i| {
                (value2(3, 0.5, 0.5) - value2(3, 0.5 + 64.0 * f64::from(i + 1), 0.5)).abs() > 1e-3
            })
            .count();
        assert!(differs > 95);
    }

    #[test]
    fn fbm_fades_to_mean_when_footprint_is_large() {
        assert!((fbm(1, 3.3, 4.4, 1.0, 4, 10.0) - 0.5).abs() < 1e-12);
        let sharp = fbm(1, 3.3, 4.4, 1.0, 4, 0.001);
        assert!((0.0..=1.0).contains(&sharp));
    }
}
