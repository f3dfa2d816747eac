//! The memory budget end to end: a real sweep under a small budget stays under it (its peak
//! resident size sampled from /proc while it runs), the plan shows each job's predicted memory,
//! and a bad budget is refused naming the flag.

use std::path::{Path, PathBuf};
use std::process::Stdio;

use crate::common::vobench;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// KAZE per-image jobs at 1280×720 on three carried frames: each holds about half a gigabyte
/// (its nonlinear scale space), far more than the process around it.
fn kaze_config(dir: &Path) -> PathBuf {
    let config = serde_json::json!({
        "name": "memory-budget-test",
        "datasets": [{
            "name": "kitti",
            "kitti_root": vo_dataset::testdata::carried_kitti_root().to_string_lossy(),
            "sequence": "06",
            "scenes": [{"label": "a", "frames": [0]}, {"label": "b", "frames": [5]}, {"label": "c", "frames": [10]}]
        }],
        "detectors": [{"detector": "kaze"}],
        "resolutions": ["1280x720"],
        "degradations": [{"kind": "none"}],
        "vo": {"enabled": false, "resolutions": []}
    });
    let path = dir.join("kaze.json");
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    path
}

/// The resident size of a process (bytes), from /proc/PID/statm.
fn resident_bytes(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/statm")).ok()?;
    let pages: u64 = text.split_whitespace().nth(1)?.parse().ok()?;
    // SAFETY: sysconf only reads a constant.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) } as u64;
    Some(pages * page)
}

/// Runs `vobench sweep CONFIG --jobs 2 --out OUT --memory-budget BUDGET` and samples its
/// resident size every 5 ms: (peak MB, stdout, stderr).
fn sampled_sweep(config: &Path, out: &Path, budget: &str) -> (f64, String, String) {
    let child = vobench()
        .args(["sweep", s(config), "--jobs", "2", "--out", s(out)])
        .args(["--memory-budget", budget])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let done = Arc::new(AtomicBool::new(false));
    let sampler = {
        let done = done.clone();
        std::thread::spawn(move || {
            let mut peak = 0u64;
            while !done.load(Ordering::Relaxed) {
                peak = peak.max(resident_bytes(pid).unwrap_or(0));
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            peak
        })
    };
    let output = child.wait_with_output().unwrap();
    done.store(true, Ordering::Relaxed);
    let peak_mb = sampler.join().unwrap() as f64 / (1 << 20) as f64;
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{stdout}{stderr}");
    let records = std::fs::read_to_string(out.join("records.jsonl")).unwrap();
    assert_eq!(records.lines().count(), 3, "the three jobs' records");
    (peak_mb, stdout, stderr)
}

#[test]
fn a_sweep_under_a_small_budget_stays_under_it() {
    let tmp = tempfile::tempdir().unwrap();
    let config = kaze_config(tmp.path());
    let out = vobench()
        .args(["sweep", s(&config), "--plan", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let predicted: Vec<f64> = plan["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["memory_mb"].as_f64().unwrap())
        .collect();
    assert_eq!(predicted.len(), 3);
    let largest = predicted.iter().copied().fold(0.0, f64::max);
    assert!(largest > 300.0, "KAZE at 720p predicted at {largest} MB");
    // Room for the process (about 60 MB here) and one job, not two.
    let budget_mb = 150.0 + 1.05 * largest;
    let budget = format!("{budget_mb:.0}M");

    let (peak_mb, stdout, stderr) = sampled_sweep(&config, &tmp.path().join("held"), &budget);
    let memory = stdout
        .lines()
        .find(|l| l.starts_with("memory "))
        .unwrap_or_else(|| panic!("no memory line in {stdout}"));
    eprintln!("budget {budget}, sampled peak {peak_mb:.0} MB; {memory}");
    assert!(
        memory.contains(&format!("--memory-budget {budget}")),
        "{memory}"
    );
    assert!(!stderr.contains("runs alone"), "{stderr}");
    assert!(
        peak_mb <= 1.10 * budget_mb,
        "peak resident {peak_mb:.0} MB above the {budget_mb:.0} MB budget + 10 %"
    );

    // The control: without the budget both workers hold a job at once and the same sweep
    // goes over it, so the budget is what kept the first run under.
    let (free_peak_mb, stdout, _) = sampled_sweep(&config, &tmp.path().join("free"), "none");
    eprintln!("no budget: sampled peak {free_peak_mb:.0} MB");
    assert!(!stdout.contains("memory "), "{stdout}");
    assert!(
        free_peak_mb > 1.10 * budget_mb,
        "without a budget the sweep peaked at {free_peak_mb:.0} MB, within {budget_mb:.0} MB + 10 %: \
         the test cannot tell a kept budget from none"
    );
}

#[test]
fn a_job_above_the_budget_runs_alone_with_a_warning_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("fast.json");
    let text = std::fs::read_to_string(kaze_config(tmp.path()))
        .unwrap()
        .replace("\"kaze\"", "\"fast\"")
        .replace("1280x720", "native");
    std::fs::write(&config, text).unwrap();
    // 1 MB: less than the process itself, so nothing is left for jobs.
    let out = vobench()
        .args(["sweep", s(&config), "--jobs", "2", "--memory-budget", "1M"])
        .args(["--out", s(&tmp.path().join("run"))])
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}{stderr}");
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("runs alone"))
        .collect();
    assert_eq!(warnings.len(), 3, "one warning per job: {stderr}");
    assert!(
        warnings
            .iter()
            .all(|w| w.starts_with("warning: job ") && w.contains("fast per-image at native")),
        "{stderr}"
    );
    assert!(stdout.contains("3 job(s) above it ran alone"), "{stdout}");
}

#[test]
fn a_bad_budget_is_refused_naming_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let config = kaze_config(tmp.path());
    for (bad, says) in [
        ("0", "above 0"),
        ("0G", "above 0"),
        ("lots", "not a memory size"),
        ("6X", "not a memory size"),
    ] {
        let out = vobench()
            .args(["sweep", s(&config), "--out", s(&tmp.path().join("run"))])
            .args(["--memory-budget", bad])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{bad}: {stderr}");
        assert!(
            stderr.contains("--memory-budget") && stderr.contains(says),
            "{bad}: {stderr}"
        );
        assert!(
            !tmp.path().join("run").exists(),
            "{bad}: wrote a run folder"
        );
    }
}

#[test]
fn the_plan_shows_each_jobs_predicted_memory_and_each_shards_largest() {
    let tmp = tempfile::tempdir().unwrap();
    let config = kaze_config(tmp.path());
    let out = vobench()
        .args(["sweep", s(&config), "--plan", "--shards", "2"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("mem_mb"), "{stdout}");
    let shard_lines: Vec<&str> = stdout.lines().filter(|l| l.starts_with("shard ")).collect();
    assert_eq!(shard_lines.len(), 2, "{stdout}");
    assert!(
        shard_lines.iter().all(|l| l.contains("largest job")),
        "{stdout}"
    );
    // slurm submit --dry-run: every task asks for its shard's memory.
    let dry_run = |more: &[&str]| {
        vobench()
            .args(["slurm", "submit", s(&config), "--out"])
            .arg(tmp.path().join("c"))
            .args(["--tasks", "2", "--dry-run"])
            .args(more)
            .output()
            .unwrap()
    };
    let out = dry_run(&[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("#SBATCH --mem="), "{stdout}");
    assert!(
        stdout.contains("--shard \"$SLURM_ARRAY_TASK_ID/2\""),
        "{stdout}"
    );
    assert!(stdout.contains("each task asks"), "{stdout}");
    let tasks: Vec<&str> = stdout.lines().filter(|l| l.starts_with("task ")).collect();
    assert_eq!(tasks.len(), 2, "{stdout}");
    assert!(
        tasks
            .iter()
            .all(|l| l.contains("largest job") && l.contains("asks ")),
        "{stdout}"
    );
    // With --mem-per-cpu too small for a shard's largest job: refused, naming the shard.
    let out = dry_run(&["--mem-per-cpu", "600"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("--mem-per-cpu 600") && stderr.contains("shard "),
        "{stderr}"
    );
}
