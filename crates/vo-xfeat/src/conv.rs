//! The network's convolutions as one fused candle op: `relu(conv2d(x, w) + b)`.
//!
//! candle's own `conv2d` copies the input to channels-last with a scalar loop and runs a small
//! matrix product per 512-pixel tile, far slower than PyTorch for XFeat's shapes
//! (docs/performance.md).
//! Here each tile of output pixels gathers its receptive fields once (im2col) and one matrix
//! product (the `gemm` crate that candle itself uses, which picks its SIMD kernels at run time)
//! writes the tile straight into the channels-first output, the bias preloaded; ReLU follows on
//! the same tile while it is in cache. 1×1 convolutions need no gather at all; 3×3 ones with 64
//! channels or more run as Winograd F(2×2, 3×3); the first layer (one channel) directly.

use candle_core::{CpuStorage, CustomOp3, Layout, Shape};
use rayon::prelude::*;

/// Bytes of gathered input per tile: small enough to stay in a core's L2 cache.
const TILE_BYTES: usize = 256 * 1024;

/// `relu(conv2d(x, weight, stride, padding) + bias)` (ReLU optional), batch 1, NCHW.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FusedConv {
    pub stride: usize,
    pub padding: usize,
    pub relu: bool,
}

/// A convolution's sizes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConvShape {
    pub c_in: usize,
    pub height: usize,
    pub width: usize,
    pub c_out: usize,
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
}

impl ConvShape {
    pub fn out_height(&self) -> usize {
        (self.height + 2 * self.padding - self.kernel) / self.stride + 1
    }
    pub fn out_width(&self) -> usize {
        (self.width + 2 * self.padding - self.kernel) / self.stride + 1
    }
}

fn contiguous_f32<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> candle_core::Result<&'a [f32]> {
    let data = match s {
        CpuStorage::F32(v) => v.as_slice(),
        _ => candle_core::bail!("xfeat conv: {what} must be f32"),
    };
    match l.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => candle_core::bail!("xfeat conv: {what} must be contiguous"),
    }
}

impl CustomOp3 for FusedConv {
    fn name(&self) -> &'static str {
        "xfeat-fused-conv"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (b, c_in, height, width) = l1.shape().dims4()?;
        let (c_out, w_in, kh, kw) = l2.shape().dims4()?;
        if b != 1 || w_in != c_in || kh != kw || l3.shape().elem_count() != c_out {
            candle_core::bail!(
                "xfeat conv: input {:?}, weight {:?}, bias {:?} do not fit",
                l1.shape(),
                l2.shape(),
                l3.shape()
            );
        }
        let shape = ConvShape {
            c_in,
            height,
            width,
            c_out,
            kernel: kh,
            stride: self.stride,
            padding: self.padding,
        };
        if height + 2 * self.padding < kh || width + 2 * self.padding < kw {
            candle_core::bail!("xfeat conv: {height}x{width} input is smaller than the kernel");
        }
        let x = contiguous_f32(s1, l1, "input")?;
        let w = contiguous_f32(s2, l2, "weight")?;
        let bias = contiguous_f32(s3, l3, "bias")?;
        let out = conv_forward(x, w, bias, &shape, self.relu);
        Ok((
            CpuStorage::F32(out),
            Shape::from((1, c_out, shape.out_height(), shape.out_width())),
        ))
    }
}

/// The output as a raw pointer shared by the tiles, which write disjoint columns.
#[derive(Clone, Copy)]
struct OutPtr(*mut f32);
// SAFETY: every tile writes only the pixels of its own range, in every channel plane.
unsafe impl Send for OutPtr {}
unsafe impl Sync for OutPtr {}

impl OutPtr {
    /// Through a method, so that closures capture the (Sync) wrapper, not its pointer field.
    fn ptr(self) -> *mut f32 {
        self.0
    }
}

/// The convolution over all output pixels, tiles in parallel on the current rayon pool.
pub(crate) fn conv_forward(
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    s: &ConvShape,
    relu: bool,
) -> Vec<f32> {
    if s.c_in == 1 && s.kernel == 3 && s.stride == 1 && s.padding == 1 && s.width >= 2 {
        return conv_single_channel_3x3(x, w, bias, s, relu);
    }
    if s.c_in >= WINOGRAD_MIN_CHANNELS && s.kernel == 3 && s.stride == 1 && s.padding == 1 {
        return conv3x3_winograd(x, w, bias, s, relu);
    }
    let (ho, wo) = (s.out_height(), s.out_width());
    let pixels = ho * wo;
    let depth = s.c_in * s.kernel * s.kernel;
    let pointwise = s.kernel == 1 && s.stride == 1 && s.padding == 0;
    let tile = if pointwise {
        pixels.min(4096)
    } else {
        (TILE_BYTES / 4 / depth).clamp(128, 8192) / 16 * 16
    };
    let phases = (!pointwise).then(|| Phases::new(x, s));
    // Every element is written (bias) before gemm reads it, so the buffer is not zeroed first.
    let mut out = Vec::<f32>::with_capacity(s.c_out * pixels);
    let dst = OutPtr(out.as_mut_ptr());
    let tiles = pixels.div_ceil(tile);
    (0..tiles)
        .into_par_iter()
        .for_each_init(Vec::new, |gathered, t| {
            let start = t * tile;
            let len = tile.min(pixels - start);
            // SAFETY: `out` outlives the parallel loop; this tile's pixels [start, start + len)
            // of every channel lie inside it and no other tile touches them.
            unsafe {
                for (c, &b) in bias.iter().enumerate() {
                    let plane = dst.ptr().add(c * pixels + start);
                    for i in 0..len {
                        plane.add(i).write(b);
                    }
                }
            }
            let (lhs, lhs_cs) = match &phases {
                None => (x[start..].as_ptr(), pixels as isize),
                Some(phases) => {
                    gathered.resize(depth * len, 0.0);
                    gather(phases, s, start, len, wo, gathered);
                    (gathered.as_ptr(), len as isize)
                }
            };
            // dst(p, co) = Σ_k lhs(p, k) · rhs(k, co), rhs(k, co) = w[co·depth + k].
            // SAFETY: the strides describe `len × depth`, `depth × c_out` and `len × c_out`
            // matrices inside `x` (or `gathered`), `w` and `out`.
            unsafe {
                gemm::gemm(
                    len,
                    s.c_out,
                    depth,
                    dst.ptr().add(start),
                    pixels as isize,
                    1,
                    true,
                    lhs,
                    lhs_cs,
                    1,
                    w.as_ptr(),
                    depth as isize,
                    1,
                    1.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
                if relu {
                    for c in 0..s.c_out {
                        for v in
                            std::slice::from_raw_parts_mut(dst.ptr().add(c * pixels + start), len)
                        {
                            *v = v.max(0.0);
                        }
                    }
                }
            }
        });
    // SAFETY: the tiles cover [0, pixels) and each wrote all c_out planes of its range.
    unsafe { out.set_len(s.c_out * pixels) };
    out
}

/// The input split by column phase for a strided convolution: for stride `s`, phase `q` of a
/// row holds columns `q, q + s, q + 2s, …`, so that every gathered run is a contiguous copy.
/// For stride 1 it is the input itself.
struct Phases<'a> {
    data: std::borrow::Cow<'a, [f32]>,
    stride: usize,
    height: usize,
    /// Width of each phase's rows.
    widths: Vec<usize>,
    /// Offset of channel `ci`'s phase `q` plane: `offsets[ci * stride + q]`.
    offsets: Vec<usize>,
}

impl<'a> Phases<'a> {
    fn new(x: &'a [f32], s: &ConvShape) -> Self {
        let (h, w, st) = (s.height, s.width, s.stride);
        let widths: Vec<usize> = (0..st).map(|q| (w + st - 1 - q) / st).collect();
        let mut offsets = Vec::with_capacity(s.c_in * st);
        let mut at = 0;
        for _ in 0..s.c_in {
            for &pw in &widths {
                offsets.push(at);
                at += pw * h;
            }
        }
        if st == 1 {
            return Self {
                data: std::borrow::Cow::Borrowed(x),
                stride: st,
                height: h,
                widths,
                offsets,
            };
        }
        let mut data = vec![0.0f32; at];
        for ci in 0..s.c_in {
            for y in 0..h {
                let row = &x[(ci * h + y) * w..][..w];
                for (q, &pw) in widths.iter().enumerate() {
                    let dst = &mut data[offsets[ci * st + q] + y * pw..][..pw];
                    for (d, &v) in dst.iter_mut().zip(row[q..].iter().step_by(st)) {
                        *d = v;
                    }
                }
            }
        }
        Self {
            data: std::borrow::Cow::Owned(data),
            stride: st,
            height: h,
            widths,
            offsets,
        }
    }
}

/// im2col for output pixels `[start, start + len)`: row `(ci·k + ky)·k + kx` of `gathered`
/// (length `len`) holds `x[ci, y·stride + ky − pad, x·stride + kx − pad]`, zero outside.
fn gather(src: &Phases, s: &ConvShape, start: usize, len: usize, wo: usize, gathered: &mut [f32]) {
    let (k, st) = (s.kernel, src.stride);
    let pad = s.padding as isize;
    for ci in 0..s.c_in {
        for ky in 0..k {
            for kx in 0..k {
                // Column x·stride + o, o = kx − pad, is column x + base of phase `q`.
                let o = kx as isize - pad;
                let q = o.rem_euclid(st as isize) as usize;
                let base = (o - q as isize) / st as isize;
                let pw = src.widths[q] as isize;
                let plane = &src.data[src.offsets[ci * st + q]..][..src.widths[q] * src.height];
                let row = &mut gathered[((ci * k + ky) * k + kx) * len..][..len];
                let mut p = start;
                let mut j = 0;
                while j < len {
                    let (oy, ox) = (p / wo, p % wo);
                    let run = (wo - ox).min(len - j);
                    let iy = (oy * st) as isize + ky as isize - pad;
                    let seg = &mut row[j..j + run];
                    if iy < 0 || iy >= src.height as isize {
                        seg.fill(0.0);
                    } else {
                        let line = &plane[iy as usize * src.widths[q]..][..src.widths[q]];
                        // Outputs i in [lo, hi) read column ox + base + i, inside the row.
                        let first = ox as isize + base;
                        let lo = (-first).clamp(0, run as isize) as usize;
                        let hi = (pw - first).clamp(lo as isize, run as isize) as usize;
                        seg[..lo].fill(0.0);
                        seg[hi..].fill(0.0);
                        let f = (first + lo as isize) as usize;
                        seg[lo..hi].copy_from_slice(&line[f..f + (hi - lo)]);
                    }
                    j += run;
                    p += run;
                }
            }
        }
    }
}

/// From this many input channels a 3×3 stride-1 convolution runs as Winograd F(2×2, 3×3)
/// (Lavin and Gray, "Fast Algorithms for Convolutional Neural Networks", CVPR 2016): 16
/// multiplications per 2×2 outputs instead of 36. With fewer channels (XFeat's 24-channel
/// block) the transforms cost more than the products save.
const WINOGRAD_MIN_CHANNELS: usize = 64;
/// Output tiles (2×2 each) per block, in whole tile rows: the block's transformed input and
/// products stay near L2's size.
const WINOGRAD_TILES_PER_BLOCK: usize = 256;

/// `G g Gᵀ` for each output/input channel pair: `[16][c_out][c_in]`.
fn winograd_kernels(w: &[f32], c_out: usize, c_in: usize) -> Vec<f32> {
    let mut u = vec![0.0f32; 16 * c_out * c_in];
    for co in 0..c_out {
        for ci in 0..c_in {
            let g = &w[(co * c_in + ci) * 9..][..9];
            // G g: 4 × 3.
            let mut gg = [[0.0f32; 3]; 4];
            for c in 0..3 {
                let (a, b, d) = (g[c], g[3 + c], g[6 + c]);
                gg[0][c] = a;
                gg[1][c] = 0.5 * (a + b + d);
                gg[2][c] = 0.5 * (a - b + d);
                gg[3][c] = d;
            }
            // (G g) Gᵀ: 4 × 4.
            for (r, row) in gg.iter().enumerate() {
                let (a, b, d) = (row[0], row[1], row[2]);
                let t = [a, 0.5 * (a + b + d), 0.5 * (a - b + d), d];
                for (c, v) in t.iter().enumerate() {
                    u[((r * 4 + c) * c_out + co) * c_in + ci] = *v;
                }
            }
        }
    }
    u
}

/// The 3×3 stride-1 "same" convolution by Winograd F(2×2, 3×3), blocks of tile rows in
/// parallel: input transform `Bᵀ d B`, 16 matrix products with the transformed kernels, output
/// transform `Aᵀ m A` with the bias and ReLU.
fn conv3x3_winograd(x: &[f32], w: &[f32], bias: &[f32], s: &ConvShape, relu: bool) -> Vec<f32> {
    let (h, wd, ci_n, co_n) = (s.height, s.width, s.c_in, s.c_out);
    let (ty_n, tx_n) = (h.div_ceil(2), wd.div_ceil(2));
    // The input with a zero border: one pixel before, enough after for whole tiles.
    let (ph, pw) = (2 * ty_n + 2, 2 * tx_n + 2);
    let mut padded = vec![0.0f32; ci_n * ph * pw];
    for ci in 0..ci_n {
        for y in 0..h {
            let src = &x[(ci * h + y) * wd..][..wd];
            padded[(ci * ph + y + 1) * pw + 1..][..wd].copy_from_slice(src);
        }
    }
    let u = winograd_kernels(w, co_n, ci_n);
    let mut out = vec![0.0f32; co_n * h * wd];
    let dst = OutPtr(out.as_mut_ptr());
    let rows_per_block = (WINOGRAD_TILES_PER_BLOCK / tx_n).max(1);
    let blocks = ty_n.div_ceil(rows_per_block);
    (0..blocks).into_par_iter().for_each_init(
        || (Vec::new(), Vec::new()),
        |(v, m): &mut (Vec<f32>, Vec<f32>), b| {
            let ty0 = b * rows_per_block;
            let rows = rows_per_block.min(ty_n - ty0);
            let n = rows * tx_n;
            v.resize(16 * ci_n * n, 0.0);
            m.resize(16 * co_n * n, 0.0);
            // Input transform: V[ξ][ci][t], t = tile row · tx_n + tile column.
            for ci in 0..ci_n {
                let mut outs: Vec<&mut [f32]> =
                    v.chunks_exact_mut(n).skip(ci).step_by(ci_n).collect();
                for r in 0..rows {
                    let y = 2 * (ty0 + r);
                    let plane = &padded[ci * ph * pw..][..ph * pw];
                    let l0 = &plane[y * pw..][..pw];
                    let l1 = &plane[(y + 1) * pw..][..pw];
                    let l2 = &plane[(y + 2) * pw..][..pw];
                    let l3 = &plane[(y + 3) * pw..][..pw];
                    for tx in 0..tx_n {
                        let c = 2 * tx;
                        let t = r * tx_n + tx;
                        // Bᵀ d: column by column.
                        let mut bd = [[0.0f32; 4]; 4];
                        for k in 0..4 {
                            let (d0, d1, d2, d3) = (l0[c + k], l1[c + k], l2[c + k], l3[c + k]);
                            bd[0][k] = d0 - d2;
                            bd[1][k] = d1 + d2;
                            bd[2][k] = d2 - d1;
                            bd[3][k] = d1 - d3;
                        }
                        // (Bᵀ d) B.
                        for (i, row) in bd.iter().enumerate() {
                            outs[i * 4][t] = row[0] - row[2];
                            outs[i * 4 + 1][t] = row[1] + row[2];
                            outs[i * 4 + 2][t] = row[2] - row[1];
                            outs[i * 4 + 3][t] = row[1] - row[3];
                        }
                    }
                }
            }
            // M_ξ (tile × c_out) = V_ξ (tile × c_in) · U_ξᵀ (c_in × c_out).
            for xi in 0..16 {
                // SAFETY: V_ξ is n × ci_n column-major at v[ξ·ci_n·n..], U_ξ is c_out rows of
                // ci_n at u[ξ·co_n·ci_n..], M_ξ is n × co_n column-major at m[ξ·co_n·n..].
                unsafe {
                    gemm::gemm(
                        n,
                        co_n,
                        ci_n,
                        m.as_mut_ptr().add(xi * co_n * n),
                        n as isize,
                        1,
                        false,
                        v.as_ptr().add(xi * ci_n * n),
                        n as isize,
                        1,
                        u.as_ptr().add(xi * co_n * ci_n),
                        ci_n as isize,
                        1,
                        0.0,
                        1.0,
                        false,
                        false,
                        false,
                        gemm::Parallelism::None,
                    );
                }
            }
            // Output transform, bias, ReLU.
            for (co, &b) in bias.iter().enumerate().take(co_n) {
                let e: Vec<&[f32]> = m.chunks_exact(n).skip(co).step_by(co_n).collect();
                for r in 0..rows {
                    let y = 2 * (ty0 + r);
                    for tx in 0..tx_n {
                        let t = r * tx_n + tx;
                        let mut sr = [[0.0f32; 4]; 2];
                        for k in 0..4 {
                            let (m0, m1, m2, m3) =
                                (e[k][t], e[4 + k][t], e[8 + k][t], e[12 + k][t]);
                            sr[0][k] = m0 + m1 + m2;
                            sr[1][k] = m1 - m2 - m3;
                        }
                        for (i, row) in sr.iter().enumerate() {
                            if y + i >= h {
                                continue;
                            }
                            let pair = [row[0] + row[1] + row[2], row[1] - row[2] - row[3]];
                            for (j, val) in pair.iter().enumerate() {
                                let xx = 2 * tx + j;
                                if xx >= wd {
                                    continue;
                                }
                                let val = if relu { (val + b).max(0.0) } else { val + b };
                                // SAFETY: (co, y + i, xx) is inside the output and only this
                                // block's tiles write it.
                                unsafe { *dst.ptr().add((co * h + y + i) * wd + xx) = val };
                            }
                        }
                    }
                }
            }
        },
    );
    out
}

/// The one-input-channel 3×3 convolution (XFeat's first layer) directly: nine multiply-adds
/// per output are too few for a matrix product to pay for its packing.
fn conv_single_channel_3x3(
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    s: &ConvShape,
    relu: bool,
) -> Vec<f32> {
    let (h, wd) = (s.height, s.width);
    let mut out = vec![0.0f32; s.c_out * h * wd];
    out.par_chunks_mut(wd).enumerate().for_each(|(r, acc)| {
        let (co, y) = (r / h, r % h);
        let k = &w[co * 9..co * 9 + 9];
        acc.fill(bias[co]);
        for ky in 0..3 {
            let iy = y as isize + ky as isize - 1;
            if iy < 0 || iy >= h as isize {
                continue;
            }
            let line = &x[iy as usize * wd..][..wd];
            let (k0, k1, k2) = (k[ky * 3], k[ky * 3 + 1], k[ky * 3 + 2]);
            acc[0] += k1 * line[0] + k2 * line[1];
            for i in 1..wd - 1 {
                acc[i] += k0 * line[i - 1] + k1 * line[i] + k2 * line[i + 1];
            }
            acc[wd - 1] += k0 * line[wd - 2] + k1 * line[wd - 1];
        }
        if relu {
            for v in acc.iter_mut() {
                *v = v.max(0.0);
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor};

    /// A deterministic pseudo-random sequence (no rand dependency for a test's data).
    fn noise(n: usize, seed: u32) -> Vec<f32> {
        let mut state = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state as f32 / u32::MAX as f32) * 2.0 - 1.0
            })
            .collect()
    }

    /// Every layer shape XFeat has (3×3 stride 1 and 2, 1×1, one input channel, odd sizes)
    /// against candle's own conv2d + bias + ReLU.
    #[test]
    fn fused_conv_matches_candle_conv2d() {
        let cases = [
            (1, 4, 3, 1, 1, 37, 45),
            (4, 8, 3, 2, 1, 38, 45),
            (24, 64, 3, 2, 1, 19, 23),
            (24, 24, 3, 1, 1, 40, 300), // several tiles
            (8, 24, 3, 2, 1, 91, 301),  // stride 2, odd sizes, several tiles
            (1, 4, 3, 1, 1, 2, 2),      // the direct path at its smallest
            (64, 64, 3, 1, 1, 11, 13),  // Winograd, odd sizes (partial tiles)
            (64, 24, 3, 1, 1, 33, 290), // Winograd, several blocks
            (128, 128, 3, 1, 1, 1, 1),  // Winograd, a single partial tile
            (64, 65, 1, 1, 0, 11, 13),
            (128, 64, 1, 1, 0, 5, 7),
        ];
        for (i, &(c_in, c_out, k, stride, pad, h, w)) in cases.iter().enumerate() {
            let dev = Device::Cpu;
            let x = Tensor::from_vec(noise(c_in * h * w, i as u32), (1, c_in, h, w), &dev).unwrap();
            let wt = Tensor::from_vec(
                noise(c_out * c_in * k * k, 100 + i as u32),
                (c_out, c_in, k, k),
                &dev,
            )
            .unwrap();
            let b = Tensor::from_vec(noise(c_out, 200 + i as u32), c_out, &dev).unwrap();
            let expected = x
                .conv2d(&wt, pad, stride, 1, 1)
                .unwrap()
                .broadcast_add(&b.reshape((1, c_out, 1, 1)).unwrap())
                .unwrap()
                .relu()
                .unwrap();
            let ours = x
                .apply_op3_no_bwd(
                    &wt,
                    &b,
                    &FusedConv {
                        stride,
                        padding: pad,
                        relu: true,
                    },
                )
                .unwrap();
            assert_eq!(ours.dims(), expected.dims(), "case {i}");
            let diff = (ours - expected)
                .unwrap()
                .abs()
                .unwrap()
                .flatten_all()
                .unwrap()
                .max(0)
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(diff < 1e-4, "case {i}: max difference {diff}");
        }
    }
}
