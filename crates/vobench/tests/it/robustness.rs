//! Failure behaviour of `vobench run` and `vobench sweep` end to end: a sequence with holes is
//! counted by cause, a run killed with SIGKILL resumes to the uninterrupted result, and a
//! read-only or full output file system fails clearly without touching earlier results.
//!
//! The file-system tests mount a tmpfs in a private mount namespace (`unshare --mount`, as
//! root, as CI runs); where that cannot be set up they print a loud SKIPPED note.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use vo_dataset::testdata::{carried_kitti_root, copy_tree};
use vo_dataset::{save_gray_png, GrayImage};

fn vobench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vobench"))
}

fn run(args: &[&str]) -> (i32, String, String) {
    let out = vobench().args(args).output().expect("vobench runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The stats JSON without the fields that differ between any two runs (timings).
fn stats_without_timings(path: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for frame in v["frames"].as_array_mut().unwrap() {
        frame.as_object_mut().unwrap().remove("timings");
    }
    v["summary"]
        .as_object_mut()
        .unwrap()
        .retain(|k, _| !k.ends_with("_ms"));
    // A measurement of the process, like the timings: a resumed run is another process.
    v.as_object_mut().unwrap().remove("peak_memory_mb");
    v
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn run_on_a_sequence_with_holes_counts_them_by_cause() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("kitti");
    copy_tree(&carried_kitti_root(), &root).unwrap();
    let png = |side: &str, frame: usize| {
        root.join("sequences/06")
            .join(side)
            .join(format!("{frame:06}.png"))
    };
    std::fs::remove_file(png("image_0", 3)).unwrap();
    std::fs::write(png("image_1", 5), b"").unwrap();
    for side in ["image_0", "image_1"] {
        save_gray_png(&png(side, 7), &GrayImage::filled(1226, 370, 255)).unwrap();
        std::fs::copy(png(side, 8), png(side, 9)).unwrap();
    }
    let traj = dir.path().join("out/traj.txt");
    let stats = dir.path().join("out/stats.json");
    let (code, stdout, stderr) = run(&[
        "run",
        "--kitti",
        s(&root),
        "--detector",
        "fast",
        "--out",
        s(&traj),
        "--stats",
        s(&stats),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("frames     11 (4 lost, 2 unreadable)"),
        "{stdout}"
    );
    assert!(
        stdout.contains(
            "lost by    1 missing_image, 1 empty_image, 1 uniform_image, 1 repeated_image"
        ),
        "{stdout}"
    );
    assert!(stderr.contains("1 frame(s) have no left image"), "{stderr}");
    assert_eq!(vo_dataset::Trajectory::read(&traj, None).unwrap().len(), 11);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let by_cause = &json["summary"]["lost_by_cause"];
    for cause in [
        "missing_image",
        "empty_image",
        "uniform_image",
        "repeated_image",
    ] {
        assert_eq!(by_cause[cause], 1, "{cause}: {by_cause}");
    }
    assert_eq!(json["frames"][3]["status"], "lost");
    assert_eq!(json["frames"][3]["cause"], "missing_image");
    assert!(json["frames"][3]["reason"]
        .as_str()
        .unwrap()
        .contains("image_0/000003.png"));
    assert_eq!(json["frames"][3]["fallback"], "constant_velocity");
}

/// Starts `vobench run` and kills it with SIGKILL once its checkpoint has reached `at_least`
/// frames; returns whether the kill came before the run ended.
fn kill_run_after_checkpoint(args: &[&str], checkpoint: &Path, at_least: usize) -> bool {
    let mut child = vobench()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("vobench starts");
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Ok(Some(_)) = child.try_wait() {
            return false;
        }
        let reached = std::fs::read_to_string(checkpoint)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["next_index"].as_u64())
            .is_some_and(|n| n as usize >= at_least);
        if reached || Instant::now() > deadline {
            child.kill().unwrap();
            child.wait().unwrap();
            return reached;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn run_killed_twice_and_resumed_equals_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let (code, _, stderr) = run(&[
        "run",
        "--detector",
        "fast",
        "--checkpoint-every",
        "2",
        "--out",
        s(&whole.join("traj.txt")),
        "--stats",
        s(&whole.join("stats.json")),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(
        files_in(&whole),
        ["stats.json", "traj.txt"],
        "the checkpoint is removed"
    );

    let parts = dir.path().join("parts");
    let traj = parts.join("traj.txt");
    let stats = parts.join("stats.json");
    let checkpoint = parts.join("traj.txt.checkpoint.json");
    let first = [
        "run",
        "--detector",
        "fast",
        "--checkpoint-every",
        "2",
        "--out",
        s(&traj),
        "--stats",
        s(&stats),
    ];
    let mut again = first.to_vec();
    again.push("--resume");
    // Killed after the first checkpoint, then again while resuming.
    assert!(
        kill_run_after_checkpoint(&first, &checkpoint, 2),
        "the run ended before the kill"
    );
    for (kill, at_least) in [(true, 6), (false, 0)] {
        // A kill leaves no output file, only the complete checkpoint.
        assert_eq!(files_in(&parts), ["traj.txt.checkpoint.json"]);
        let c: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&checkpoint).unwrap()).unwrap();
        assert!(c["next_index"].as_u64().unwrap() >= 2);
        // Without --resume the checkpoint is not overwritten.
        let (code, _, stderr) = run(&first);
        assert_eq!(code, 3, "{stderr}");
        assert!(
            stderr.contains("holds an interrupted run: pass --resume"),
            "{stderr}"
        );
        if kill {
            assert!(
                kill_run_after_checkpoint(&again, &checkpoint, at_least),
                "the resumed run ended before the kill"
            );
        } else {
            let (code, stdout, stderr) = run(&again);
            assert_eq!(code, 0, "{stderr}");
            assert!(stdout.contains("frames     11 (0 lost"), "{stdout}");
        }
    }
    assert_eq!(files_in(&parts), ["stats.json", "traj.txt"]);
    assert_eq!(
        std::fs::read(&traj).unwrap(),
        std::fs::read(whole.join("traj.txt")).unwrap(),
        "the resumed trajectory differs from the uninterrupted one"
    );
    assert_eq!(
        stats_without_timings(&stats),
        stats_without_timings(&whole.join("stats.json"))
    );

    // A checkpoint of another run is refused with exit 3.
    assert!(kill_run_after_checkpoint(&first, &checkpoint, 2));
    let (code, _, stderr) = run(&[
        "run",
        "--detector",
        "orb",
        "--out",
        s(&traj),
        "--stats",
        s(&stats),
        "--resume",
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("cannot resume: it was made with another configuration"),
        "{stderr}"
    );
}

/// Runs `script` with `sh -e` in a private mount namespace (so its mounts vanish with it), or
/// returns `None` after a loud note when mounting a tmpfs is not possible here.
fn in_private_mount(script: &str, envs: &[(&str, &Path)]) -> Option<Output> {
    let probe_dir = tempfile::tempdir().unwrap();
    let probe = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c"])
        .arg(format!(
            "mount -t tmpfs -o size=64k tmpfs {}",
            probe_dir.path().display()
        ))
        .output();
    if !probe.as_ref().is_ok_and(|o| o.status.success()) {
        eprintln!(
            "\n*** SKIPPED: cannot mount a tmpfs in a private mount namespace here (needs root \
             and unshare): {:?}. The read-only and full-disk checks did not run. ***\n",
            probe.map(|o| String::from_utf8_lossy(&o.stderr).into_owned())
        );
        return None;
    }
    let mut cmd = Command::new("unshare");
    cmd.args(["--mount", "--propagation", "private", "sh", "-ec", script]);
    cmd.env("VOBENCH", env!("CARGO_BIN_EXE_vobench"));
    for (k, v) in envs {
        cmd.env(k, v);
    }
    Some(cmd.output().expect("unshare runs"))
}

/// A folder with an earlier run's results in it, and their bytes.
fn earlier_results(dir: &Path) -> (PathBuf, Vec<(String, Vec<u8>)>) {
    let earlier = dir.join("earlier");
    let (code, _, stderr) = run(&[
        "run",
        "--detector",
        "fast",
        "--last",
        "3",
        "--out",
        s(&earlier.join("traj.txt")),
        "--stats",
        s(&earlier.join("stats.json")),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let bytes = files_in(&earlier)
        .into_iter()
        .map(|n| {
            let b = std::fs::read(earlier.join(&n)).unwrap();
            (n, b)
        })
        .collect();
    (earlier, bytes)
}

fn assert_unchanged(after: &Path, before: &[(String, Vec<u8>)]) {
    let names: Vec<String> = before.iter().map(|(n, _)| n.clone()).collect();
    assert_eq!(
        files_in(after),
        names,
        "files were added or removed (temporary files left?)"
    );
    for (name, bytes) in before {
        assert_eq!(
            &std::fs::read(after.join(name)).unwrap(),
            bytes,
            "{name} changed"
        );
    }
}

/// The script's preamble: a tmpfs of `size` at $MNT holding a copy of $EARLIER.
const MOUNT_WITH_EARLIER: &str = r#"
mount -t tmpfs -o size=$SIZE tmpfs "$MNT"
cp -a "$EARLIER/." "$MNT/"
"#;

/// After the command: its exit code and stderr, and a copy of what the mount holds.
const COLLECT: &str = r#"
echo "$code" > "$AFTER/../code"
cp -a "$MNT/." "$AFTER/"
"#;

#[test]
fn run_into_a_read_only_folder_fails_before_work_without_touching_earlier_results() {
    let dir = tempfile::tempdir().unwrap();
    let (earlier, before) = earlier_results(dir.path());
    let (mnt, after) = (dir.path().join("mnt"), dir.path().join("out/after"));
    std::fs::create_dir_all(&mnt).unwrap();
    std::fs::create_dir_all(&after).unwrap();
    let script = format!(
        "SIZE=1m\n{MOUNT_WITH_EARLIER}mount -o remount,ro \"$MNT\"\n\
         set +e; \"$VOBENCH\" run --detector fast --out \"$MNT/traj.txt\" --stats \"$MNT/stats.json\"; code=$?; set -e\n{COLLECT}"
    );
    let Some(out) = in_private_mount(
        &script,
        &[("MNT", &mnt), ("EARLIER", &earlier), ("AFTER", &after)],
    ) else {
        return;
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stderr}");
    let code = std::fs::read_to_string(dir.path().join("out/code")).unwrap();
    assert_eq!(code.trim(), "4", "{stderr}");
    assert!(
        stderr.contains(&format!("{}: cannot write output here", mnt.display()))
            && stderr.contains("Read-only file system"),
        "{stderr}"
    );
    assert!(!stdout.contains("frames"), "work started: {stdout}");
    assert_unchanged(&after, &before);
}

#[test]
fn run_onto_a_full_disk_fails_clearly_without_touching_earlier_results() {
    let dir = tempfile::tempdir().unwrap();
    let (earlier, before) = earlier_results(dir.path());
    let mnt = dir.path().join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    // Completely full: the check before work fails. 16 KiB left: the check passes and the
    // first checkpoint (over 100 KiB) is the first failed write.
    for (free_kib, expect) in [
        (0, "cannot write output here"),
        (16, "writing the checkpoint"),
    ] {
        let after = dir.path().join(format!("out{free_kib}/after"));
        std::fs::create_dir_all(&after).unwrap();
        let script = format!(
            "SIZE=1m\n{MOUNT_WITH_EARLIER}\
             dd if=/dev/zero of=\"$MNT/filler\" bs=4096 2>/dev/null || true\n\
             truncate -s -{free_kib}K \"$MNT/filler\"\n\
             set +e; \"$VOBENCH\" run --detector fast --checkpoint-every 2 --out \"$MNT/traj.txt\" --stats \"$MNT/stats.json\"; code=$?; set -e\n\
             rm \"$MNT/filler\"\n{COLLECT}"
        );
        let Some(out) = in_private_mount(
            &script,
            &[("MNT", &mnt), ("EARLIER", &earlier), ("AFTER", &after)],
        ) else {
            return;
        };
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        let code = std::fs::read_to_string(after.join("../code")).unwrap();
        assert_eq!(code.trim(), "4", "{free_kib} KiB free: {stderr}");
        assert!(
            stderr.contains(expect) && stderr.contains("No space left on device"),
            "{free_kib} KiB free: {stderr}"
        );
        assert_unchanged(&after, &before);
    }
}

fn small_sweep_config(dir: &Path, out: &Path) -> PathBuf {
    let config = serde_json::json!({
        "name": "fs-test",
        "output": out.to_string_lossy(),
        "datasets": [{
            "kitti_root": carried_kitti_root().to_string_lossy(),
            "sequence": "06",
            "scenes": [{"label": "straight road", "frames": [0, 1, 2, 3]}]
        }],
        "detectors": [{"detector": "fast"}, {"detector": "orb"}],
        "resolutions": ["native"],
        "degradations": [{"kind": "none"}, {"kind": "salt_pepper"}],
        "vo": {"enabled": false}
    });
    let path = dir.join(format!(
        "sweep-{}.json",
        out.file_name().unwrap().to_string_lossy()
    ));
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    path
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): sweeps into failing file systems, 19 s"]
fn sweep_into_a_read_only_or_full_file_system_fails_clearly_keeping_earlier_results() {
    let dir = tempfile::tempdir().unwrap();
    // An earlier, complete sweep: its folder must come through untouched.
    let earlier = dir.path().join("earlier");
    let earlier_run = earlier.join("run1");
    let (code, _, stderr) = run(&[
        "sweep",
        s(&small_sweep_config(dir.path(), &earlier_run)),
        "--jobs",
        "1",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let before: Vec<(String, Vec<u8>)> = files_in(&earlier_run)
        .into_iter()
        .filter(|n| n != "jobs")
        .map(|n| {
            let b = std::fs::read(earlier_run.join(&n)).unwrap();
            (n, b)
        })
        .collect();
    let jobs_before = files_in(&earlier_run.join("jobs"));
    let mnt = dir.path().join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    let config = small_sweep_config(dir.path(), &mnt.join("run2"));
    for (case, setup, expect) in [
        ("read-only", "mount -o remount,ro \"$MNT\"", "Read-only file system"),
        (
            "full",
            "dd if=/dev/zero of=\"$MNT/filler\" bs=4096 2>/dev/null || true\ntruncate -s -12K \"$MNT/filler\"",
            "No space left on device",
        ),
    ] {
        let after = dir.path().join(format!("{case}/after"));
        std::fs::create_dir_all(&after).unwrap();
        let script = format!(
            "SIZE=2m\n{MOUNT_WITH_EARLIER}{setup}\n\
             set +e; \"$VOBENCH\" sweep \"$CONFIG\" --jobs 1; code=$?; set -e\n\
             rm -f \"$MNT/filler\"\n{COLLECT}"
        );
        let Some(out) = in_private_mount(
            &script,
            &[("MNT", &mnt), ("EARLIER", &earlier), ("AFTER", &after), ("CONFIG", &config)],
        ) else {
            return;
        };
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        let code = std::fs::read_to_string(after.join("../code")).unwrap();
        assert_eq!(code.trim(), "4", "{case}: {stderr}");
        assert!(stderr.contains(expect), "{case}: {stderr}");
        assert!(!stderr.contains("panicked"), "{case}: {stderr}");
        let kept = after.join("run1");
        for (name, bytes) in &before {
            assert_eq!(&std::fs::read(kept.join(name)).unwrap(), bytes, "{case}: {name} changed");
        }
        assert_eq!(files_in(&kept.join("jobs")), jobs_before, "{case}");
        // What the failed sweep did write is whole: every job file and every line of the
        // record stream parses.
        let failed_run = after.join("run2");
        if let Ok(text) = std::fs::read_to_string(failed_run.join("records.jsonl")) {
            for line in text.lines() {
                serde_json::from_str::<serde_json::Value>(line)
                    .unwrap_or_else(|e| panic!("{case}: torn line in records.jsonl: {e}: {line}"));
            }
        }
        if let Ok(jobs) = std::fs::read_dir(failed_run.join("jobs")) {
            for job in jobs {
                let text = std::fs::read_to_string(job.unwrap().path()).unwrap();
                serde_json::from_str::<serde_json::Value>(&text).unwrap();
            }
        }
    }
}

#[test]
fn a_sweep_config_that_multiplies_to_billions_of_jobs_is_refused_before_planning() {
    let dir = tempfile::tempdir().unwrap();
    // A 4 KiB file: 200 frames × 7 detectors × 20 resolutions × 20 degradations × 1000 repeats
    // = 560 million jobs, which planning would hold in memory (tens of GB).
    let resolutions: Vec<String> = (0..20).map(|i| format!("{}x480", 640 + i)).collect();
    let degradations: Vec<serde_json::Value> = (0..20)
        .map(|i| serde_json::json!({"kind": "salt_pepper", "fraction": f64::from(i) / 100.0}))
        .collect();
    let detectors: Vec<serde_json::Value> =
        ["fast", "gftt", "orb", "brisk", "kaze", "akaze", "sift"]
            .map(|d| serde_json::json!({"detector": d}))
            .to_vec();
    let config = serde_json::json!({
        "name": "huge",
        "output": dir.path().join("out").to_string_lossy(),
        "repeats": 1000,
        "datasets": [{
            "kitti_root": carried_kitti_root().to_string_lossy(),
            "sequence": "06",
            "scenes": [{"label": "s", "frames": vec![0; 200]}]
        }],
        "detectors": detectors,
        "resolutions": resolutions,
        "degradations": degradations,
        "vo": {"enabled": false}
    });
    let path = dir.path().join("huge.json");
    std::fs::write(&path, serde_json::to_string(&config).unwrap()).unwrap();
    let t = Instant::now();
    let (code, _, stderr) = run(&["sweep", s(&path)]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("plans 560000000 jobs") && stderr.contains("more than the 1000000"),
        "{stderr}"
    );
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
}
