//! A sweep's memory budget: a size given by the user (`6G`, `512M`, `1.5GiB`), or by default a
//! share of the memory this process may use, read from `/proc/meminfo` (`MemAvailable`) and
//! lowered to the cgroup's limit where one is set (a Slurm task, a container).

use std::path::Path;

/// The share of the available memory a sweep's budget takes by default: room is left for the
/// page cache the datasets are read through, for the allocator's slack and for other users.
pub const DEFAULT_BUDGET_SHARE: f64 = 0.75;

/// A sweep's memory budget.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryBudget {
    /// The budget (MB, 2^20 bytes).
    pub total_mb: f64,
    /// Where it comes from, for the summary: `--memory-budget 6G`, or the default's reading.
    pub source: String,
}

/// Why a size cannot be a memory budget.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BudgetError {
    /// Not a number with an optional unit.
    #[error("{text:?} is not a memory size: give a number and a unit, as 6G, 6GB, 1.5GiB or 512M (K, M, G, T; bytes without one)")]
    Syntax {
        /// The text given.
        text: String,
    },
    /// Zero, negative or not finite.
    #[error("{text:?}: a memory budget must be above 0")]
    NotPositive {
        /// The text given.
        text: String,
    },
    /// Neither `/proc/meminfo` nor a cgroup says how much memory there is.
    #[error("cannot read the available memory (/proc/meminfo: {0}); give the budget with --memory-budget")]
    Unreadable(String),
}

/// Parses a size: a number with an optional unit K, M, G or T (powers of 1024; `KB`, `KiB`,
/// `GB`… alike, any case), bytes without one. Returns MB.
pub fn parse_size_mb(text: &str) -> Result<f64, BudgetError> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let syntax = || BudgetError::Syntax {
        text: text.to_string(),
    };
    let value: f64 = number.parse().map_err(|_| syntax())?;
    let unit = unit.trim().to_ascii_lowercase();
    let unit = unit
        .strip_suffix("ib")
        .or_else(|| unit.strip_suffix('b'))
        .unwrap_or(&unit);
    let bytes_per = match unit {
        "" => 1.0,
        "k" => 1024.0,
        "m" => 1024.0 * 1024.0,
        "g" => 1024.0 * 1024.0 * 1024.0,
        "t" => 1024.0f64.powi(4),
        _ => return Err(syntax()),
    };
    let mb = value * bytes_per / (1024.0 * 1024.0);
    if !(mb.is_finite() && mb > 0.0) {
        return Err(BudgetError::NotPositive {
            text: text.to_string(),
        });
    }
    Ok(mb)
}

impl MemoryBudget {
    /// The budget the user gave.
    pub fn given(text: &str) -> Result<Self, BudgetError> {
        Ok(Self {
            total_mb: parse_size_mb(text)?,
            source: format!("--memory-budget {}", text.trim()),
        })
    }

    /// The default budget on this machine: [`DEFAULT_BUDGET_SHARE`] of the memory available.
    pub fn default_here() -> Result<Self, BudgetError> {
        let meminfo = std::fs::read_to_string("/proc/meminfo")
            .map_err(|e| BudgetError::Unreadable(e.to_string()))?;
        let cgroups = std::fs::read_to_string("/proc/self/cgroup").unwrap_or_default();
        let limit = cgroup_limit_mb(&cgroups, Path::new("/sys/fs/cgroup"));
        Self::default_of(&meminfo, limit)
    }

    /// The default budget from a `/proc/meminfo` text and a cgroup limit (MB, where set).
    pub fn default_of(meminfo: &str, cgroup_limit_mb: Option<f64>) -> Result<Self, BudgetError> {
        let available = meminfo_mb(meminfo, "MemAvailable:")
            .ok_or_else(|| BudgetError::Unreadable("no MemAvailable line".into()))?;
        let (base, from) = match cgroup_limit_mb {
            Some(limit) if limit < available => (limit, "the cgroup's memory limit"),
            _ => (available, "MemAvailable in /proc/meminfo"),
        };
        Ok(Self {
            total_mb: DEFAULT_BUDGET_SHARE * base,
            source: format!(
                "default: {:.0} % of {from}, {:.1} GiB",
                DEFAULT_BUDGET_SHARE * 100.0,
                base / 1024.0
            ),
        })
    }
}

/// A `/proc/meminfo` field (kB there) in MB.
fn meminfo_mb(meminfo: &str, field: &str) -> Option<f64> {
    let line = meminfo.lines().find(|l| l.starts_with(field))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// The memory limit of this process's cgroup (MB), from `/proc/self/cgroup`'s text and the
/// cgroup file systems under `root`: v2's `memory.max`, else v1's `memory.limit_in_bytes`
/// (whose "no limit" is a huge number, taken as none). `None` where no limit is set.
pub fn cgroup_limit_mb(proc_self_cgroup: &str, root: &Path) -> Option<f64> {
    let read = |p: std::path::PathBuf| -> Option<f64> {
        let text = std::fs::read_to_string(p).ok()?;
        let bytes: f64 = text.trim().parse().ok()?;
        // v1 without a limit: PAGE_COUNTER_MAX pages, about 2^63 bytes.
        (bytes > 0.0 && bytes < 2f64.powi(60)).then(|| bytes / (1024.0 * 1024.0))
    };
    let mut limits = Vec::new();
    for line in proc_self_cgroup.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next(), parts.next(), parts.next());
        let (Some(controllers), Some(path)) = (controllers, path) else {
            continue;
        };
        let path = path.trim_start_matches('/');
        if controllers.is_empty() {
            // v2: the unified hierarchy at the root, or under unified/ beside v1's.
            for base in [root.to_path_buf(), root.join("unified")] {
                limits.extend(read(base.join(path).join("memory.max")));
            }
        } else if controllers.split(',').any(|c| c == "memory") {
            limits.extend(read(
                root.join("memory").join(path).join("memory.limit_in_bytes"),
            ));
        }
    }
    limits.into_iter().reduce(f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_in_powers_of_1024_and_bad_ones_are_named() {
        assert_eq!(parse_size_mb("6G").unwrap(), 6144.0);
        assert_eq!(parse_size_mb("6GB").unwrap(), 6144.0);
        assert_eq!(parse_size_mb("1.5GiB").unwrap(), 1536.0);
        assert_eq!(parse_size_mb("512m").unwrap(), 512.0);
        assert_eq!(parse_size_mb(" 2048 K ").unwrap(), 2.0);
        assert_eq!(parse_size_mb("1048576").unwrap(), 1.0);
        assert_eq!(parse_size_mb("1T").unwrap(), 1024.0 * 1024.0);
        for bad in ["", "G", "six", "6X", "6 GBs", "-1G", "1.2.3G"] {
            assert!(
                matches!(parse_size_mb(bad), Err(BudgetError::Syntax { .. })),
                "{bad:?}: {:?}",
                parse_size_mb(bad)
            );
        }
        for zero in ["0", "0G", "0.0M"] {
            let e = parse_size_mb(zero).unwrap_err();
            assert!(matches!(e, BudgetError::NotPositive { .. }), "{zero}");
            assert!(e.to_string().contains("above 0"), "{e}");
        }
    }

    #[test]
    fn the_default_is_a_share_of_the_available_memory_or_of_the_cgroup_limit() {
        let meminfo = "MemTotal:       24000000 kB\nMemFree: 1 kB\nMemAvailable:   20971520 kB\n";
        let b = MemoryBudget::default_of(meminfo, None).unwrap();
        assert_eq!(b.total_mb, DEFAULT_BUDGET_SHARE * 20480.0);
        assert!(b.source.contains("MemAvailable"), "{}", b.source);
        let b = MemoryBudget::default_of(meminfo, Some(8192.0)).unwrap();
        assert_eq!(b.total_mb, DEFAULT_BUDGET_SHARE * 8192.0);
        assert!(b.source.contains("cgroup"), "{}", b.source);
        // A limit above what is available changes nothing.
        let b = MemoryBudget::default_of(meminfo, Some(1e6)).unwrap();
        assert_eq!(b.total_mb, DEFAULT_BUDGET_SHARE * 20480.0);
        assert!(matches!(
            MemoryBudget::default_of("MemTotal: 1 kB\n", None),
            Err(BudgetError::Unreadable(_))
        ));
    }

    #[test]
    fn cgroup_limits_are_read_from_v1_and_v2_and_no_limit_is_none() {
        let root = tempfile::tempdir().unwrap();
        let write = |rel: &str, text: &str| {
            let p = root.path().join(rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, text).unwrap();
        };
        write("memory/job_7/memory.limit_in_bytes", "4294967296\n");
        write("slurm/job_8/memory.max", "2147483648\n");
        write("memory/free/memory.limit_in_bytes", "9223372036854771712\n");
        write("unified/nolimit/memory.max", "max\n");
        assert_eq!(
            cgroup_limit_mb("4:memory:/job_7\n0::/\n", root.path()),
            Some(4096.0)
        );
        assert_eq!(
            cgroup_limit_mb("0::/slurm/job_8\n", root.path()),
            Some(2048.0)
        );
        assert_eq!(
            cgroup_limit_mb("4:memory:/free\n0::/nolimit\n", root.path()),
            None
        );
        assert_eq!(cgroup_limit_mb("", root.path()), None);
    }
}
