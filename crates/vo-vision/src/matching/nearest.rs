//! The branch-free store of a query's two nearest candidates, as packed `(distance key,
//! position)` words, and the bounds of that packing.

/// The two nearest candidates of a query, packed as `key << 32 | position` so that plain
/// `min`/`max` keep them: the smallest word is the nearest, ties going to the smallest
/// position (the first visited), and the second smallest word carries the second smallest
/// distance (equal to the best on a tie, as when candidates are offered one by one).
#[derive(Debug, Clone, Copy)]
pub(super) struct Nearest {
    pub(super) best: u64,
    second: u64,
}

/// A packed word that is never a candidate.
pub(super) const NONE: u64 = u64::MAX;

/// Keypoint indices and search positions are packed into 32 bits (see [`Nearest`]): keypoints
/// from this index on are never matched (no image holds that many).
pub(super) const MAX_KEYPOINTS: usize = u32::MAX as usize;

/// Distance key meaning "not comparable" (a float distance that is NaN or infinite): never a
/// candidate, as no key is smaller than a real one's.
pub(super) const NO_DISTANCE: u32 = u32::MAX;

impl Nearest {
    pub(super) const EMPTY: Self = Self {
        best: NONE,
        second: NONE,
    };

    /// Offers `word`; [`NONE`] changes nothing.
    #[inline(always)]
    pub(super) fn offer(&mut self, word: u64) {
        self.second = self.second.min(self.best.max(word));
        self.best = self.best.min(word);
    }

    /// The best position and distance key, when there is a comparable candidate.
    fn best(&self) -> Option<(usize, u32)> {
        let key = (self.best >> 32) as u32;
        (key != NO_DISTANCE).then_some(((self.best & 0xffff_ffff) as usize, key))
    }

    /// Lowe's ratio test on the best and second distances, `distance` giving the distance a
    /// key stands for (the metric's `Metric::distance`); a single candidate passes (geometry
    /// already bounded the search).
    pub(super) fn passes(&self, ratio: f64, distance: impl Fn(u32) -> f32) -> Option<(usize, f32)> {
        let (position, key) = self.best()?;
        let best = distance(key);
        let second_key = (self.second >> 32) as u32;
        let passes =
            second_key == NO_DISTANCE || f64::from(best) < ratio * f64::from(distance(second_key));
        passes.then_some((position, best))
    }
}

/// `word`, or [`NONE`] when `keep` is false (branch-free).
#[inline(always)]
pub(super) fn unless_not(keep: bool, word: u64) -> u64 {
    word | u64::from(!keep).wrapping_neg()
}
