//! CPU usage and peak memory of a measurement (the paper's Table 7 rows).
//!
//! CPU: user + system time of the calling thread (`getrusage(RUSAGE_THREAD)`; OpenCV runs at
//! one thread per worker, so a measurement's work is on that thread) over the wall time, in %.
//! 100 % = one core busy. Memory: `VmHWM` of `/proc/self/status`, the peak resident set of the
//! whole process (all workers), in MB — process-wide, not per measurement. A measurement
//! resets the peak to the current resident set when it starts ([`reset_peak_memory`]), so its
//! figure is the peak during it (plus whatever concurrent jobs hold), not a peak left by an
//! earlier job (a 3840×2160 KAZE detection holds gigabytes). What one job needs alone is
//! measured in a process of its own ([`crate::isolated`]): its resident size right before the
//! job ([`resident_memory_mb`]) and the peak during it.

use std::time::Instant;

fn thread_cpu_seconds() -> Option<f64> {
    // SAFETY: getrusage only writes the struct we pass.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) };
    (rc == 0).then(|| {
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        tv(usage.ru_utime) + tv(usage.ru_stime)
    })
}

/// Measures CPU time and wall time between `start` and `stop` on one thread.
#[derive(Debug, Clone, Default)]
pub struct ResourceMeter {
    start: Option<(Instant, f64)>,
    wall_s: f64,
    cpu_s: f64,
}

impl ResourceMeter {
    /// Starts measuring on the calling thread.
    pub fn start() -> Self {
        Self {
            start: thread_cpu_seconds().map(|c| (Instant::now(), c)),
            ..Self::default()
        }
    }

    /// Stops measuring; the figures cover start to stop.
    pub fn stop(&mut self) {
        if let (Some((t, c0)), Some(c1)) = (self.start, thread_cpu_seconds()) {
            self.wall_s = t.elapsed().as_secs_f64();
            self.cpu_s = (c1 - c0).max(0.0);
        }
    }

    /// CPU time / wall time × 100 (0 when nothing was measured).
    pub fn cpu_percent(&self) -> f64 {
        if self.wall_s > 0.0 {
            100.0 * self.cpu_s / self.wall_s
        } else {
            0.0
        }
    }
}

/// Resets the process's peak resident size (`VmHWM`) to its current resident size
/// (Linux ≥ 4.0: writing 5 to `/proc/self/clear_refs`). Returns whether it could.
pub fn reset_peak_memory() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Returns the memory the allocator holds free to the system (glibc's `malloc_trim`): a job
/// that freed gigabytes (KAZE at 4K) would otherwise leave them resident, and the next jobs'
/// memory, measured or budgeted, would sit on top of them.
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks and trims the allocator's own free lists.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// A `/proc/self/status` size field (`VmHWM:`, `VmRSS:`; kB there) in MB.
fn status_mb(field: &str) -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Peak resident memory of the process (MB), from `/proc/self/status` `VmHWM`.
pub fn peak_memory_mb() -> Option<f64> {
    status_mb("VmHWM:")
}

/// Current resident memory of the process (MB), from `/proc/self/status` `VmRSS`.
pub fn resident_memory_mb() -> Option<f64> {
    status_mb("VmRSS:")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn busy_work_counts_as_cpu_and_sleep_does_not() {
        // Spin until the thread itself has used 50 ms of CPU (not 50 ms of wall time: on a
        // loaded machine the thread may get a fraction of a core, and the figure must say so).
        let mut busy = ResourceMeter::start();
        let c0 = thread_cpu_seconds().unwrap();
        let mut x = 0u64;
        while thread_cpu_seconds().unwrap() - c0 < 0.05 {
            for _ in 0..10_000 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
            }
        }
        std::hint::black_box(x);
        busy.stop();
        assert!(busy.cpu_s >= 0.05, "{}", busy.cpu_s);
        // One thread cannot use more than one core (10 % for clock granularity).
        assert!(
            busy.cpu_percent() > 0.0 && busy.cpu_percent() < 110.0,
            "{}",
            busy.cpu_percent()
        );
        let mut idle = ResourceMeter::start();
        std::thread::sleep(std::time::Duration::from_millis(60));
        idle.stop();
        assert!(idle.wall_s >= 0.06);
        assert!(idle.cpu_percent() < 20.0, "{}", idle.cpu_percent());
        assert!(peak_memory_mb().unwrap() > 1.0);
        // The peak is never below the current size.
        let rss = resident_memory_mb().unwrap();
        assert!(rss > 1.0 && rss <= peak_memory_mb().unwrap(), "{rss}");
    }
}
