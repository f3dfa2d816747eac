//! The vector kernels this process may use: one probe of the CPU's features, taken once, capped
//! by the `VOBENCH_SIMD` environment variable so that one machine can run, time and test every
//! path (`VOBENCH_SIMD=scalar` on an AVX-512 machine runs what a machine without vectors runs).
//!
//! Every kernel has a plain-Rust fallback that gives bit-identical results; the level only
//! decides which one runs. SSE2 (the sub-pixel SAD) is the x86-64 baseline and is not capped.

use std::fmt;
use std::sync::OnceLock;

/// The environment variable that caps the kernel level (`avx512`, `avx2` or `scalar`).
pub const SIMD_ENV: &str = "VOBENCH_SIMD";

/// A kernel level, ordered: a level includes the ones below it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// Plain Rust (the reference the vector kernels are tested against).
    Scalar,
    /// AVX2: the binary matchers (nibble-table popcount) and the KLT inner loops.
    Avx2,
    /// AVX-512 F/VL with VPOPCNTQ: the binary matchers eight 64-bit lanes a step.
    Avx512,
}

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 3] = [Level::Scalar, Level::Avx2, Level::Avx512];

    /// The name `VOBENCH_SIMD` takes and reports print.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// Whether the running CPU can execute this level's kernels.
    pub fn supported(self) -> bool {
        match self {
            Level::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512vpopcntdq")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

impl fmt::Display for Level {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Level {
    type Err = SimdEnvError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Level::ALL
            .into_iter()
            .find(|l| l.name() == s.trim().to_ascii_lowercase())
            .ok_or_else(|| SimdEnvError {
                value: s.to_string(),
            })
    }
}

/// `VOBENCH_SIMD` holds a value that is not a level.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{SIMD_ENV}={value:?} is not a kernel level (expected avx512, avx2 or scalar)")]
pub struct SimdEnvError {
    /// The variable's value.
    pub value: String,
}

/// What the probe found.
#[derive(Debug, Clone)]
struct Probe {
    cpu: Level,
    cap: Result<Option<Level>, SimdEnvError>,
}

static PROBE: OnceLock<Probe> = OnceLock::new();

fn probe() -> &'static Probe {
    PROBE.get_or_init(|| Probe {
        cpu: Level::ALL
            .into_iter()
            .rev()
            .find(|l| l.supported())
            .unwrap_or(Level::Scalar),
        cap: match std::env::var(SIMD_ENV) {
            Ok(v) if !v.trim().is_empty() => v.parse().map(Some),
            _ => Ok(None),
        },
    })
}

/// The best level the running CPU supports.
pub fn cpu_level() -> Level {
    probe().cpu
}

/// The level the kernels run at: the CPU's best, capped by `VOBENCH_SIMD`. An invalid
/// `VOBENCH_SIMD` caps nothing here; [`check_env`] reports it (the command-line tool refuses
/// to start).
pub fn active() -> Level {
    let p = probe();
    match &p.cap {
        Ok(Some(cap)) => p.cpu.min(*cap),
        _ => p.cpu,
    }
}

/// The `VOBENCH_SIMD` value, if it is not a level.
pub fn check_env() -> Result<(), SimdEnvError> {
    probe().cap.clone().map(|_| ())
}

/// The levels this CPU can run, lowest first (for tests comparing every kernel with the
/// scalar path).
pub fn runnable() -> Vec<Level> {
    Level::ALL
        .into_iter()
        .filter(|l| *l <= cpu_level())
        .collect()
}

/// The levels this CPU cannot run: a test that compares kernels names them in a loud NOTE.
pub fn not_runnable() -> Vec<Level> {
    Level::ALL
        .into_iter()
        .filter(|l| *l > cpu_level())
        .collect()
}

/// Prints the loud note a kernel test owes its reader: which levels it ran, which it could
/// not run on this CPU.
pub fn note_kernels_tested(test: &str, ran: &[Level]) {
    let names = |ls: &[Level]| ls.iter().map(|l| l.name()).collect::<Vec<_>>().join(", ");
    eprintln!("{test}: kernels exercised: {}", names(ran));
    let missing = not_runnable();
    if !missing.is_empty() {
        eprintln!(
            "NOTE: {test}: this CPU cannot run the {} kernels; they were NOT tested here",
            names(&missing)
        );
    }
}

/// The kernels each pipeline stage runs at a level, for records and timing baselines: a
/// timing is comparable only with one measured on the same kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kernels {
    /// The kernel level the stages run at.
    pub level: Level,
}

impl Kernels {
    /// The kernels of this process.
    pub fn active() -> Self {
        Self { level: active() }
    }

    /// The binary-descriptor matcher's kernel (stereo row tiles and radius search); float
    /// descriptors always take the plain-Rust loops.
    pub fn matcher(self, binary: bool) -> &'static str {
        if !binary {
            return "scalar";
        }
        self.level.name()
    }

    /// The KLT's inner loops (AVX2 from the AVX2 level up).
    pub fn klt(self) -> &'static str {
        if self.level >= Level::Avx2 {
            "avx2"
        } else {
            "scalar"
        }
    }

    /// The sub-pixel SAD (the ISA's baseline vectors, never capped).
    pub fn subpixel(self) -> &'static str {
        if cfg!(target_arch = "x86_64") {
            "sse2"
        } else {
            "scalar"
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_parse_order_and_cap() {
        assert_eq!("AVX2".parse::<Level>(), Ok(Level::Avx2));
        assert_eq!(" scalar ".parse::<Level>(), Ok(Level::Scalar));
        assert_eq!("avx512".parse::<Level>(), Ok(Level::Avx512));
        let err = "sse9".parse::<Level>().unwrap_err();
        assert!(err.to_string().contains("VOBENCH_SIMD=\"sse9\""), "{err}");
        assert!(Level::Scalar < Level::Avx2 && Level::Avx2 < Level::Avx512);
        // The active level never exceeds what the CPU runs, and the scalar level always runs.
        assert!(active() <= cpu_level());
        assert!(runnable().contains(&Level::Scalar));
        assert_eq!(runnable().len() + not_runnable().len(), Level::ALL.len());
        assert!(runnable().iter().all(|l| l.supported()));
    }

    #[test]
    fn kernels_name_what_runs() {
        let scalar = Kernels {
            level: Level::Scalar,
        };
        assert_eq!(scalar.matcher(true), "scalar");
        assert_eq!(scalar.klt(), "scalar");
        let avx2 = Kernels { level: Level::Avx2 };
        assert_eq!(avx2.matcher(true), "avx2");
        assert_eq!(avx2.matcher(false), "scalar");
        assert_eq!(avx2.klt(), "avx2");
        let avx512 = Kernels {
            level: Level::Avx512,
        };
        assert_eq!(avx512.matcher(true), "avx512");
        assert_eq!(avx512.klt(), "avx2");
    }
}
