//! The bootstrap's random indices: ChaCha8 seeded from a u64, so a confidence interval is
//! the same bit for bit on every machine and build.

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A seeded stream of uniform indices. The mapping from the generator's u64s to an index is
/// written here (Lemire's multiply-and-reject, unbiased) rather than taken from `rand`'s
/// distributions, so the stream depends only on ChaCha8, whose output its specification
/// fixes, and on `rand_core`'s documented `seed_from_u64`.
pub(crate) struct Resampler {
    rng: ChaCha8Rng,
}

impl Resampler {
    /// The stream of `seed`.
    pub(crate) fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// A uniform index in `0..n`; `n` must be positive.
    pub(crate) fn index(&mut self, n: usize) -> usize {
        let n = n as u64;
        // The high word of x·n is uniform in 0..n once the low words below 2⁶⁴ mod n, which
        // would make the first values one draw more likely, are rejected (Lemire 2019,
        // "Fast random integer generation in an interval", ACM TOMACS 29(1)).
        let threshold = n.wrapping_neg() % n;
        loop {
            let product = u128::from(self.rng.next_u64()) * u128::from(n);
            if (product as u64) >= threshold {
                return (product >> 64) as usize;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_is_pinned() {
        // The first indices of seed 7: a change of generator, seeding or mapping changes
        // every recorded interval, so it must show here first.
        let mut r = Resampler::new(7);
        let first: Vec<usize> = (0..12).map(|_| r.index(10)).collect();
        assert_eq!(first, PINNED_SEED_7);
        let mut a = Resampler::new(1);
        let mut b = Resampler::new(1);
        assert!((0..1000).all(|_| a.index(37) == b.index(37)));
    }

    const PINNED_SEED_7: [usize; 12] = [1, 1, 7, 7, 6, 3, 0, 8, 3, 9, 2, 3];

    #[test]
    fn indices_are_in_range_and_roughly_uniform() {
        let mut r = Resampler::new(3);
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[r.index(5)] += 1;
        }
        // 10 000 expected each; 4 standard deviations are about 360.
        assert!(
            counts.iter().all(|&c| c.abs_diff(10_000) < 400),
            "{counts:?}"
        );
        assert_eq!(r.index(1), 0);
    }
}
