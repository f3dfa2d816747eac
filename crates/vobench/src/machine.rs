//! A one-line description of the machine a measurement ran on, for reports and baselines.

/// CPU model, core count and operating system, e.g. "Intel(R) Xeon(R) …, 2 cores, Debian
/// GNU/Linux 12 (bookworm)".
pub fn machine_description() -> String {
    let cpu = cpu_model();
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let os = std::fs::read_to_string("/etc/os-release")
        .ok()
        .and_then(|t| {
            t.lines().find(|l| l.starts_with("PRETTY_NAME=")).map(|l| {
                l.trim_start_matches("PRETTY_NAME=")
                    .trim_matches('"')
                    .to_string()
            })
        })
        .unwrap_or_else(|| std::env::consts::OS.into());
    format!("{cpu}, {cores} cores, {os}")
}

/// The CPU's model name (Linux `/proc/cpuinfo`), or "unknown CPU".
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// The CPU's vector-related feature flags (Linux `/proc/cpuinfo`): the SSE, AVX, FMA, BMI and
/// POPCNT families, in the kernel's order.
pub fn cpu_features() -> Vec<String> {
    const FAMILIES: [&str; 6] = ["sse", "ssse", "avx", "fma", "bmi", "popcnt"];
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("flags"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| {
                    v.split_whitespace()
                        .filter(|f| FAMILIES.iter().any(|p| f.starts_with(p)))
                        .map(str::to_string)
                        .collect()
                })
        })
        .unwrap_or_default()
}

/// `git rev-parse --short HEAD` (+ "-dirty" with uncommitted changes outside `out`, whose
/// files the run itself rewrites), or "unknown".
pub fn git_commit(out: &std::path::Path) -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match run(&["rev-parse", "--short", "HEAD"]) {
        Some(c) => {
            let exclude = format!(":(exclude){}", out.display());
            // An `out` outside the repository is not a valid pathspec: plain status then.
            let dirty = run(&[
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                &exclude,
            ])
            .or_else(|| run(&["status", "--porcelain", "--untracked-files=no"]))
            .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{c}-dirty")
            } else {
                c
            }
        }
        None => "unknown".into(),
    }
}

/// The 1-, 5- and 15-minute load averages (Linux), to show how busy the machine was.
pub fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = text.split_whitespace().map(|v| v.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}
