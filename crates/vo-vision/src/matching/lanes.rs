//! What the scalar loops and the vector kernels share, laid out for eight lanes a step: the
//! padding after every array a kernel reads, word-major target rows, the search circle, and the
//! tile kernels' left keypoints and scratch.

/// Zero words after each word block of [`word_major`] rows, and NaN columns after the
/// positions the vector kernels read: a kernel loads eight lanes from any position without a
/// bounds mask.
pub(super) const LANE_PAD: usize = 8;

/// Word-major rows for the vector kernels: word `k` of position `p` at `k * stride + p`, with
/// `stride` = `positions + LANE_PAD` (the padding words zero).
pub(super) fn word_major<const N: usize>(
    positions: usize,
    word: impl Fn(usize, usize) -> u64,
) -> Vec<u64> {
    let stride = positions + LANE_PAD;
    let mut by_word = Vec::with_capacity(N * stride);
    for k in 0..N {
        by_word.extend((0..positions).map(|p| word(k, p)));
        by_word.extend([0; LANE_PAD]);
    }
    by_word
}

/// `values` followed by [`LANE_PAD`] NaNs (never inside a window, band or circle).
pub(super) fn lane_padded(values: impl IntoIterator<Item = f32>) -> Vec<f32> {
    let mut v: Vec<f32> = values.into_iter().collect();
    v.extend([f32::NAN; LANE_PAD]);
    v
}

/// A search circle: centre and squared radius.
#[derive(Debug, Clone, Copy)]
pub(super) struct Circle {
    pub(super) x: f32,
    pub(super) y: f32,
    pub(super) r2: f32,
}

/// A left keypoint as the tile kernel reads it: its candidates' window and its descriptor.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub(super) struct TileLeft<const N: usize> {
    pub(super) x0: f32,
    pub(super) x1: f32,
    pub(super) y0: f32,
    pub(super) y1: f32,
    /// The last right row of its band.
    pub(super) last_row: usize,
    pub(super) index: usize,
    pub(super) words: [u64; N],
}

/// Scratch for the tile kernels: a group's `x0` and `x1`, each padded to whole vectors.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Default)]
pub(super) struct TileBounds {
    pub(super) x0: Vec<f32>,
    pub(super) x1: Vec<f32>,
}
