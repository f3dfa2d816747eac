//! glibc allocator settings for the whole process.
//!
//! OpenCV's detectors allocate megabyte-sized temporaries per image (GFTT's eigenvalue image of
//! a KITTI frame is 1.8 MB). glibc serves blocks above its mmap threshold with a fresh `mmap`
//! and returns them with `munmap`, and trims the top of a thread's heap once it holds more free
//! memory than the trim threshold: each frame then faults its temporaries in again, page by
//! page. With the left and right images on two threads (`parallel_extraction`) the two
//! threads then queue on the process's address-space lock; the thresholds below bring a
//! 2-thread run's page faults down to the single-thread run's (measured: docs/performance.md).

/// Blocks below this are taken from the heap instead of `mmap`: glibc's own ceiling for its
/// adaptive threshold (32 MiB on 64-bit), fixed here so the first frames already reuse memory.
pub const MMAP_THRESHOLD_BYTES: i32 = 32 << 20;
/// A heap keeps up to this much free memory at its top instead of returning it: one arena heap
/// (64 MiB on 64-bit). The memory kept is memory the process used before, so peak RSS is
/// unchanged; RSS between peaks stays nearer the peak.
pub const TRIM_THRESHOLD_BYTES: i32 = 64 << 20;

/// Applies the thresholds (glibc only; elsewhere the system allocator's defaults stay).
pub fn keep_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; it is called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES);
    }
}
