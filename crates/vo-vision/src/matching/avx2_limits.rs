//! The AVX2 kernels' packing of `(distance, index)` into 32-bit lanes, and its bounds (also
//! where AVX2 is not compiled in, for the fallbacks' decisions).

/// Index bits of a packed lane word; the distance (at most 512 bits) takes the rest.
pub(super) const INDEX_BITS: u32 = 22;
/// Positions and left indices the AVX2 kernels can pack.
pub(super) const MAX_INDEX: usize = 1 << INDEX_BITS;
