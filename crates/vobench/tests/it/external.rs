//! External detectors through the CLI: a sweep records a broken detector's failure and goes
//! on; a killed `vobench` leaves no detector behind; the flags refuse what they cannot use.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use crate::common::vobench;

fn fake_script() -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../vo-vision/tests/detectors/fake_detector.py")
        .display()
        .to_string()
}

fn fake(name: &str, mode: &str, after: u32) -> serde_json::Value {
    serde_json::json!({
        "detector": "external", "name": name,
        "command": ["python3", fake_script(), mode, after.to_string(), name],
        "descriptor": {"kind": "binary", "length": 32}
    })
}

/// Writes `config` into `dir` and returns `vobench sweep` of it on `jobs` workers into
/// `dir/run`, with that folder.
fn sweep_of(dir: &std::path::Path, config: &serde_json::Value, jobs: &str) -> (Command, PathBuf) {
    let path = dir.join("sweep.json");
    std::fs::write(&path, config.to_string()).unwrap();
    let run = dir.join("run");
    let mut command = vobench();
    command.args([
        "sweep",
        path.to_str().unwrap(),
        "--jobs",
        jobs,
        "--out",
        run.to_str().unwrap(),
    ]);
    (command, run)
}

#[test]
fn a_sweep_records_a_broken_detectors_failures_and_runs_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = serde_json::json!({
        "name": "external",
        "datasets": [{ "kitti_root": kitti.to_string_lossy(), "sequence": "06", "first": 0, "last": 3,
                       "scenes": [{ "label": "straight road", "frames": [0] }] }],
        "detectors": [{ "detector": "fast" }, fake("sweep-ok", "ok", 0), fake("sweep-exit", "exit", 1)],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"] }
    });
    let (mut sweep, run) = sweep_of(dir.path(), &config, "2");
    let out = sweep.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Failed jobs make the exit code 4, after every other job ran.
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("2 job(s) failed"), "{stderr}");
    let records = std::fs::read_to_string(run.join("records.jsonl")).unwrap();
    let records: Vec<serde_json::Value> = records
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let detectors: Vec<&str> = records
        .iter()
        .map(|r| r["job"]["detector"].as_str().unwrap())
        .collect();
    assert_eq!(records.len(), 4, "{detectors:?}");
    for d in ["fast", "external:sweep-ok"] {
        assert_eq!(
            detectors.iter().filter(|&&x| x == d).count(),
            2,
            "{d}: {detectors:?}"
        );
    }
    let image = records
        .iter()
        .find(|r| r["job"]["detector"] == "external:sweep-ok" && r["type"] != "vo")
        .unwrap();
    // The fake reports 0 ms of its own: all of detect_ms is transport.
    assert_eq!(image["measurement"]["external_detector_ms"], 0.0);
    assert!(image["measurement"]["detect_ms"].as_f64().unwrap() > 0.0);
    assert!(image["measurement"]["keypoints_left"].as_u64().unwrap() > 1000);
    let failed: Vec<String> = std::fs::read_dir(run.join("jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".failed.json"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    assert_eq!(failed.len(), 2);
    for f in &failed {
        for part in [
            "external:sweep-exit",
            "fake_detector.py exit 1 sweep-exit",
            "image 1 (1226×370 gray)",
            "exited with status 3",
            "giving up on purpose",
        ] {
            assert!(f.contains(part), "{part:?} not in {f}");
        }
    }
    // The config written into the run folder names the external detectors as they were given.
    let written = std::fs::read_to_string(run.join("config.json")).unwrap();
    assert!(
        written.contains("\"command\"") && written.contains("sweep-exit"),
        "{written}"
    );
}

fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        // Fields after the command's closing parenthesis: state, ppid, ...
        let rest = &stat[stat.rfind(')').map_or(0, |i| i + 2)..];
        let mut fields = rest.split_whitespace();
        let (state, ppid) = (fields.next(), fields.next());
        if state != Some("Z") && ppid == Some(pid.to_string().as_str()) {
            out.push(p);
        }
    }
    out
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s[s.rfind(')').map_or(0, |i| i + 2)..].starts_with('Z'))
        .unwrap_or(false)
}

/// Starts `vobench run` on a detector that hangs from image 2 on, waits for its detector to
/// start, sends `signal` to vobench and returns whether the detector was gone within 3 s.
fn detector_outlives_a_killed_vobench(name: &str, signal: i32) -> bool {
    let dir = tempfile::tempdir().unwrap();
    let command = format!("python3 {} hang 2 {name}", fake_script());
    let mut child = vobench()
        .args([
            "run",
            "--detector",
            &format!("external:{name}"),
            "--detector-command",
            &command,
        ])
        .args(["--out", dir.path().join("t.txt").to_str().unwrap()])
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(20);
    let detector = loop {
        if let Some(&d) = children_of(child.id()).first() {
            break d;
        }
        assert!(Instant::now() < until, "the detector never started");
        std::thread::sleep(Duration::from_millis(20));
    };
    // Let it reach the hang (image 2), so vobench is waiting on it.
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: a signal to the child process this test started.
    unsafe { libc::kill(child.id() as i32, signal) };
    child.wait().unwrap();
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until && alive(detector) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let outlived = alive(detector);
    if outlived {
        unsafe { libc::kill(detector as i32, libc::SIGKILL) };
    }
    outlived
}

#[test]
fn a_killed_or_terminated_vobench_takes_its_detector_with_it() {
    assert!(!detector_outlives_a_killed_vobench("kill-9", libc::SIGKILL));
    assert!(!detector_outlives_a_killed_vobench(
        "kill-term",
        libc::SIGTERM
    ));
}

#[test]
fn detector_command_without_an_external_detector_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = vobench()
        .args([
            "run",
            "--detector",
            "fast",
            "--detector-command",
            "python3 x.py",
        ])
        .args(["--out", dir.path().join("t.txt").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--detector-command is for one external detector"),
        "{stderr}"
    );
    let out = vobench()
        .args([
            "run",
            "--detector",
            "external:x",
            "--detector-command",
            "python3 'x.py",
        ])
        .args(["--out", dir.path().join("t.txt").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--detector-command \"python3 'x.py\""));
}

#[test]
fn reproduce_tabulates_an_external_detector_as_not_in_the_paper() {
    let dir = tempfile::tempdir().unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = serde_json::json!({
        "name": "reduced",
        "datasets": [{ "name": "kitti", "kitti_root": kitti.to_string_lossy(), "sequence": "06", "first": 0, "last": 2,
                       "scenes": [{ "label": "straight road", "frames": [0] }, { "label": "houses", "frames": [2] }] }],
        "detectors": [{ "detector": "fast" }, fake("rep-fake", "ok", 0)],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "experiments": [
            { "name": "scenes", "datasets": ["kitti"], "degradations": ["original"] },
            { "name": "drift", "datasets": ["kitti"], "per_image": false, "vo": true }
        ]
    });
    let path = dir.path().join("reduced.json");
    std::fs::write(&path, config.to_string()).unwrap();
    let out_dir = dir.path().join("out");
    let out = vobench()
        .args([
            "reproduce",
            "--config",
            path.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let label = "external:rep-fake (not in the paper)";
    let table2 = std::fs::read_to_string(out_dir.join("tables/table2_left_keypoints.md")).unwrap();
    let header = table2.lines().find(|l| l.starts_with("| Scene")).unwrap();
    assert!(header.ends_with(&format!("| {label} |")), "{header}");
    let report = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(report.contains(label), "the report does not name it");
    let drift =
        std::fs::read_to_string(out_dir.join("figures/fig11_trajectories_kitti.svg")).unwrap();
    assert!(
        drift.contains("rep-fake"),
        "the drift figure has no external detector's curve"
    );
}

#[test]
fn a_detector_killed_mid_sweep_fails_its_job_and_the_next_job_starts_a_new_one() {
    let dir = tempfile::tempdir().unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let name = format!("killed-{}", std::process::id());
    let config = serde_json::json!({
        "name": "killed",
        "datasets": [{ "kitti_root": kitti.to_string_lossy(), "sequence": "06", "first": 0, "last": 3,
                       "scenes": [{ "label": "a", "frames": [0] }, { "label": "b", "frames": [2] }] }],
        "detectors": [fake(&name, "sleep-ms=100", 0)],
        "resolutions": ["native", "640x480"],
        "degradations": [{ "kind": "none" }, { "kind": "blur", "sigma": 2.0 }],
        "vo": { "enabled": false }
    });
    let (mut sweep, run) = sweep_of(dir.path(), &config, "1");
    let sweep = sweep
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let detectors = || children_of(sweep.id());
    let until = Instant::now() + Duration::from_secs(20);
    let first = loop {
        if let Some(&d) = detectors().first() {
            break d;
        }
        assert!(Instant::now() < until, "the detector never started");
        std::thread::sleep(Duration::from_millis(10));
    };
    // Mid-job: the 100 ms answers make each job last 200 ms.
    std::thread::sleep(Duration::from_millis(150));
    // SAFETY: a signal to the detector this test's sweep started.
    unsafe { libc::kill(first as i32, libc::SIGKILL) };
    let out = sweep.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Not 141 (SIGPIPE): a write to the dead detector fails instead of killing vobench.
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("1 job(s) failed"), "{stderr}");
    assert!(
        stderr.contains("was killed by signal 9") || stderr.contains("closed its pipe"),
        "{stderr}"
    );
    let records = std::fs::read_to_string(run.join("records.jsonl")).unwrap();
    assert_eq!(
        records.lines().count(),
        7,
        "the other jobs ran with a new detector"
    );
}

#[test]
fn a_detector_that_stops_reading_is_an_error_not_a_sigpipe() {
    // vobench restores SIGPIPE's default (for `| head`); a write to a detector that closed its
    // input must fail, not kill vobench with 141 (the build before the fix did).
    let dir = tempfile::tempdir().unwrap();
    let name = format!("closes-{}", std::process::id());
    let command = format!("python3 {} close-stdin 1 {name}", fake_script());
    let out = vobench()
        .args([
            "run",
            "--detector",
            &format!("external:{name}"),
            "--detector-command",
            &command,
        ])
        .args(["--out", dir.path().join("t.txt").to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(
        stderr.contains("image 2 (1226×370 gray): the detector closed its pipe while vobench waited for the image"),
        "{stderr}"
    );
    let left = Command::new("pgrep").args(["-f", &name]).output().unwrap();
    assert!(left.stdout.is_empty(), "the detector outlived the run");
}
