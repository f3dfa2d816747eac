//! The network's convolutions as one fused candle op: `relu(conv2d(x, w) + b)`.
//!
//! candle's own `conv2d` copies the input to channels-last with a scalar loop and runs a small
//! matrix product per 512-pixel tile; for XFeat's shapes that is about 15× slower than PyTorch.
//! Here each tile of output pixels gathers its receptive fields once (im2col) and one matrix
//! product (the `gemm` crate that candle itself uses, which picks its SIMD kernels at run time)
//! writes the tile straight into the channels-first output, the bias preloaded; ReLU follows on
//! the same tile while it is in cache. 1×1 convolutions need no gather at all.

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
            let dst = dst;
            // SAFETY: `out` outlives the parallel loop; this tile's pixels [start, start + len)
            // of every channel lie inside it and no other tile touches them.
            unsafe {
                for (c, &b) in bias.iter().enumerate() {
                    let plane = dst.0.add(c * pixels + start);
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
                    dst.0.add(start),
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
                        for v in std::slice::from_raw_parts_mut(dst.0.add(c * pixels + start), len)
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
