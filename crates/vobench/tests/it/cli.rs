//! The `vobench` binary end to end: subcommands, exit codes, messages.

use crate::common;

use std::process::Command;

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

#[test]
fn help_lists_the_subcommands() {
    let (code, stdout, _) = run(&["--help"]);
    assert_eq!(code, 0);
    for sub in [
        "info",
        "convert",
        "run",
        "mono",
        "eval",
        "synth",
        "sweep",
        "compare",
        "check-timings",
        "bench",
        "reproduce",
    ] {
        assert!(stdout.contains(sub), "{sub} missing from:\n{stdout}");
    }
}

#[test]
fn info_reads_the_carried_excerpt() {
    let (code, stdout, stderr) = run(&["info", "--check-images"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("frames     11"), "{stdout}");
    assert!(stdout.contains("baseline   0.537"), "{stdout}");
    assert!(stdout.contains("0.1 s apart"), "{stdout}");
}

/// A reader that has gone (`vobench … | head`) ends the command as it ends `cat`: killed by
/// SIGPIPE, which a shell reports as 141, and no panic message on stderr.
#[test]
fn a_closed_pipe_ends_a_command_quietly() {
    use std::os::unix::net::UnixStream;
    use std::os::unix::process::ExitStatusExt;
    /// SIGPIPE's number on Linux.
    const SIGPIPE: i32 = 13;
    let dir = tempfile::tempdir().unwrap();
    let gt = vo_dataset::testdata::carried_kitti_root().join("poses/06.txt");
    let tum = dir.path().join("gt.tum");
    let plan = common::reduced_paper_config(
        dir.path(),
        &vo_dataset::testdata::carried_kitti_root().to_string_lossy(),
        &["fast"],
        3,
    );
    let commands: [Vec<&str>; 4] = [
        vec!["info"],
        vec![
            "eval",
            "--gt",
            gt.to_str().unwrap(),
            "--est",
            gt.to_str().unwrap(),
        ],
        vec![
            "convert",
            gt.to_str().unwrap(),
            tum.to_str().unwrap(),
            "--to",
            "tum",
        ],
        vec!["sweep", plan.to_str().unwrap(), "--plan"],
    ];
    for args in commands {
        // A connected socket whose other end is closed: the first write fails with EPIPE.
        let (reader, writer) = UnixStream::pair().unwrap();
        drop(reader);
        let out = vobench()
            .args(&args)
            .stdout(std::process::Stdio::from(std::os::fd::OwnedFd::from(
                writer,
            )))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.signal(),
            Some(SIGPIPE),
            "{args:?}: {:?} {stderr}",
            out.status
        );
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    assert!(tum.is_file(), "convert wrote its file before it printed");
}

#[test]
fn bad_data_and_usage_errors_have_distinct_codes() {
    let (code, _, stderr) = run(&["info", "--kitti", "/nonexistent/root"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("/nonexistent/root/sequences/06"),
        "{stderr}"
    );
    let (code, _, _) = run(&["info", "--no-such-flag"]);
    assert_eq!(code, 2);
}

#[test]
fn convert_kitti_to_tum_and_back() {
    let dir = tempfile::tempdir().unwrap();
    let gt = vo_dataset::testdata::carried_kitti_root().join("poses/06.txt");
    let tum = dir.path().join("gt.tum");
    let back = dir.path().join("gt.txt");
    let (code, _, stderr) = run(&[
        "convert",
        gt.to_str().unwrap(),
        tum.to_str().unwrap(),
        "--to",
        "tum",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let (code, _, stderr) = run(&[
        "convert",
        tum.to_str().unwrap(),
        back.to_str().unwrap(),
        "--to",
        "kitti",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let a = vo_dataset::Trajectory::read(&gt, None).unwrap();
    let b = vo_dataset::Trajectory::read(&back, None).unwrap();
    assert_eq!(a.len(), b.len());
    for (p, q) in a.poses.iter().zip(&b.poses) {
        assert!((p.to_homogeneous() - q.to_homogeneous()).norm() < 1e-6);
    }
    let tum_text = std::fs::read_to_string(&tum).unwrap();
    assert!(
        tum_text.lines().nth(1).unwrap().starts_with("0.100000 "),
        "{tum_text}"
    );
    // A malformed input file is bad input, named with its line.
    std::fs::write(dir.path().join("bad.txt"), "1 2 3\n").unwrap();
    let (code, _, stderr) = run(&[
        "convert",
        dir.path().join("bad.txt").to_str().unwrap(),
        back.to_str().unwrap(),
        "--to",
        "kitti",
    ]);
    assert_eq!(code, 3);
    assert!(stderr.contains("bad.txt:1"), "{stderr}");
}

/// 13-column KITTI with skipped frames keeps its meaning only in a format that keeps the
/// indices: written as 12-column KITTI, line i would read back as frame i.
#[test]
fn convert_refuses_to_drop_frame_indices_unless_told() {
    let dir = tempfile::tempdir().unwrap();
    let pose = " 1 0 0 0 0 1 0 0 0 0 1 0\n";
    let skipped = dir.path().join("skipped.txt");
    std::fs::write(&skipped, format!("0{pose}1{pose}5{pose}")).unwrap();
    let out = dir.path().join("out.txt");
    let (code, _, stderr) = run(&[
        "convert",
        skipped.to_str().unwrap(),
        out.to_str().unwrap(),
        "--to",
        "kitti",
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("skipped.txt: pose 2 is frame 5")
            && stderr.contains("--drop-frame-indices"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing written");
    // kitti13 and TUM keep them (TUM as frame × interval).
    let (code, _, stderr) = run(&[
        "convert",
        skipped.to_str().unwrap(),
        out.to_str().unwrap(),
        "--to",
        "tum",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let stamps: Vec<String> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(|l| l.split(' ').next().unwrap().to_string())
        .collect();
    assert_eq!(stamps, ["0.000000", "0.100000", "0.500000"]);
    // Told to, it drops them and says so.
    let (code, _, stderr) = run(&[
        "convert",
        skipped.to_str().unwrap(),
        out.to_str().unwrap(),
        "--to",
        "kitti",
        "--drop-frame-indices",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("frame indices dropped"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), 3);
    // Frames 0, 1, 2 lose nothing: no flag needed.
    let dense = dir.path().join("dense.txt");
    std::fs::write(&dense, format!("0{pose}1{pose}2{pose}")).unwrap();
    let (code, _, stderr) = run(&[
        "convert",
        dense.to_str().unwrap(),
        out.to_str().unwrap(),
        "--to",
        "kitti",
    ]);
    assert_eq!(code, 0, "{stderr}");
}

/// A curved 400 m route in 1 m steps as KITTI text, with positions scaled by `scale`.
fn route_text(n: usize, scale: f64) -> String {
    let mut text = String::new();
    for i in 0..n {
        let t = i as f64;
        let yaw = 0.004 * t;
        let (s, c) = yaw.sin_cos();
        let (x, z) = (scale * 100.0 * (1.0 - yaw.cos()), scale * 250.0 * yaw.sin());
        text += &format!("{c:e} 0 {s:e} {x:e} 0 1 0 0 {:e} 0 {c:e} {z:e}\n", -s);
    }
    text
}

fn run_eval(gt: &std::path::Path, est: &std::path::Path, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec![
        "eval",
        "--gt",
        gt.to_str().unwrap(),
        "--est",
        est.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn eval_writes_summary_json_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let gt = dir.path().join("gt.txt");
    let est = dir.path().join("est.txt");
    std::fs::write(&gt, route_text(400, 1.0)).unwrap();
    std::fs::write(&est, route_text(400, 1.05)).unwrap();
    let json = dir.path().join("report.json");
    let plots = dir.path().join("plots");
    let (code, stdout, stderr) = run_eval(
        &gt,
        &est,
        &[
            "--json",
            json.to_str().unwrap(),
            "--plot",
            plots.to_str().unwrap(),
            "--delta",
            "50",
            "--delta-unit",
            "m",
        ],
    );
    assert_eq!(code, 0, "{stderr}");
    for line in [
        "APE t (m)",
        "RPE t (m)",
        "KITTI        t_rel",
        "drift        D(N)",
    ] {
        assert!(stdout.contains(line), "{line} missing from:\n{stdout}");
    }
    let text = std::fs::read_to_string(&json).unwrap();
    assert!(!text.contains("NaN") && !text.contains("null"), "{text}");
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    // Unaligned, a 5 % scale error is 5 % of each segment's chord, a bit less than its length.
    let t_rel = report["kitti"]["t_rel_percent"].as_f64().unwrap();
    assert!(t_rel > 4.8 && t_rel < 5.0, "{t_rel}");
    assert_eq!(report["pairs"], 400);
    assert_eq!(
        report["drift"]["paper_drift_m"].as_array().unwrap().len(),
        400
    );
    for stem in ["trajectory", "ape", "drift"] {
        let png = std::fs::read(plots.join(format!("{stem}.png"))).unwrap();
        assert!(
            png.starts_with(b"\x89PNG") && png.len() > 10_000,
            "{stem}.png"
        );
        let svg = std::fs::read_to_string(plots.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("(m)"), "{stem}.svg has no unit label");
    }
    // The figures' page: every SVG inlined, with captions, and nothing to run or fetch.
    let index = std::fs::read_to_string(plots.join("index.html")).unwrap();
    assert_eq!(index.matches("<svg class=\"figure\"").count(), 3, "{index}");
    assert_eq!(index.matches("<figcaption>").count(), 3);
    assert!(!index.contains("<script"));
    assert!(index.contains("est.txt vs ground truth gt.txt"));

    // Sim(3) alignment removes the scale error.
    let (code, stdout, stderr) = run_eval(&gt, &est, &["--align", "sim3"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("scale 0.952381"), "{stdout}");
    assert!(stdout.contains("t_rel 0.000 %"), "{stdout}");
}

#[test]
fn eval_short_trajectory_has_no_kitti_segment() {
    let gt = vo_dataset::testdata::carried_kitti_root().join("poses/06.txt");
    let (code, stdout, stderr) = run_eval(&gt, &gt, &["--align", "se3"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("KITTI        no segment"), "{stdout}");
    assert!(stdout.contains("rmse 0.0000"), "{stdout}");
}

#[test]
fn eval_bad_input_exits_3_naming_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let gt = dir.path().join("gt.txt");
    let short = dir.path().join("short.txt");
    let two = dir.path().join("two.txt");
    let bad = dir.path().join("bad.txt");
    std::fs::write(&gt, route_text(20, 1.0)).unwrap();
    std::fs::write(&short, route_text(19, 1.0)).unwrap();
    std::fs::write(&two, route_text(2, 1.0)).unwrap();
    std::fs::write(&bad, "1 2 3\n").unwrap();
    let (code, _, stderr) = run_eval(&gt, &short, &[]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("gt.txt has 20 poses") && stderr.contains("short.txt has 19"),
        "{stderr}"
    );
    let (code, _, stderr) = run_eval(&gt, &bad, &[]);
    assert_eq!(code, 3);
    assert!(stderr.contains("bad.txt:1"), "{stderr}");
    let (code, _, stderr) = run_eval(&two, &two, &["--align", "sim3"]);
    assert_eq!(code, 3);
    assert!(stderr.contains("at least 3 poses"), "{stderr}");
    let (code, _, stderr) = run_eval(&gt, &gt, &["--delta", "1.5"]);
    assert_eq!(code, 3, "{stderr}");
    let (code, _, _) = run_eval(&gt, &gt, &["--align", "affine"]);
    assert_eq!(code, 2);
}

/// KITTI text as 13-column lines: each of `frames` with its frame index first.
fn kitti13_text(kitti: &str, frames: impl IntoIterator<Item = usize>) -> String {
    let lines: Vec<&str> = kitti.lines().collect();
    frames
        .into_iter()
        .map(|f| format!("{f} {}\n", lines[f]))
        .collect()
}

fn json_of(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Issue 20: a 13-column estimate that skips its first frames, against the official 12-column
/// ground truth, pairs by frame index (formats detected, or each given), and says so.
#[test]
fn eval_pairs_a_13_column_estimate_skipping_its_first_frames_by_frame_index() {
    let dir = tempfile::tempdir().unwrap();
    let gt = dir.path().join("gt.txt");
    let est = dir.path().join("est.txt");
    let json = dir.path().join("report.json");
    let route = route_text(400, 1.0);
    std::fs::write(&gt, &route).unwrap();
    // Frames 2..400 of the ground truth itself: paired by frame the error is 0; paired line by
    // line (off by two frames, 2 m) it would not be.
    std::fs::write(&est, kitti13_text(&route, 2..400)).unwrap();
    let json_arg = json.to_str().unwrap();
    let (code, _, stderr) = run_eval(&gt, &gt, &["--json", json_arg]);
    assert_eq!(code, 0, "{stderr}");
    let complete = json_of(&json);
    assert_eq!(complete["pairing"]["method"], "index");
    assert_eq!(complete["kitti"]["segments_missing_frames"], 0);
    let complete_segments = complete["kitti"]["segments"].as_u64().unwrap();
    for formats in [
        &[][..],
        &["--gt-format", "kitti", "--est-format", "kitti13"][..],
    ] {
        let mut extra = formats.to_vec();
        extra.extend(["--json", json_arg]);
        let (code, stdout, stderr) = run_eval(&gt, &est, &extra);
        assert_eq!(code, 0, "{formats:?}: {stderr}");
        let how = if formats.is_empty() {
            "detected"
        } else {
            "given"
        };
        for line in [
            format!("ground truth {}: kitti ({how}), 400 poses", gt.display()),
            format!("estimate     {}: kitti13 ({how}), 398 poses", est.display()),
            "pairing      by frame index, 398 of 400 ground-truth frames (ground truth: line numbers; estimate: 13-column indices)".to_string(),
            // The route is 288 m: the segments from frame 0 (100 and 200 m) lack their first
            // frame; every other segment of the ground truth is there.
            format!(
                "({} segments; 2 more lack their first or last frame in the estimate)",
                complete_segments - 2
            ),
        ] {
            assert!(stdout.contains(&line), "{formats:?}: {line:?} missing from:\n{stdout}");
        }
        let report = json_of(&json);
        assert_eq!(report["pairing"]["method"], "frame_index");
        assert_eq!(
            report["pairing_statement"],
            "by frame index, 398 of 400 ground-truth frames (ground truth: line numbers; estimate: 13-column indices)"
        );
        assert_eq!(report["gt_file"]["format"], "kitti");
        assert_eq!(report["est_file"]["format"], "kitti13");
        assert_eq!(report["est_file"]["format_from"], how);
        assert_eq!(report["pairs"], 398);
        assert!(report["ape"]["translation_m"]["max"].as_f64().unwrap() < 1e-9);
        assert_eq!(report["kitti"]["segments_missing_frames"], 2);
        assert!(report["kitti"]["t_rel_percent"].as_f64().unwrap() < 1e-9);
    }
    // Against a 13-column ground truth of every other frame: the frames both files have.
    let gt13 = dir.path().join("gt13.txt");
    std::fs::write(&gt13, kitti13_text(&route, (0..400).step_by(2))).unwrap();
    let (code, stdout, stderr) = run_eval(&gt13, &est, &[]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("pairing      by frame index, 199 of 200 ground-truth frames (ground truth: 13-column indices; estimate: 13-column indices)"),
        "{stdout}"
    );
    assert!(stdout.contains("APE t (m)    rmse 0.0000"), "{stdout}");
    // --format names one format for both files: a mixed pair fails, saying what to use instead.
    let (code, _, stderr) = run_eval(&gt, &est, &["--format", "kitti13"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("gt.txt:1: expected 13 numbers")
            && stderr.contains("gt.txt reads as kitti; --format kitti13 applies to both files"),
        "{stderr}"
    );
    let (code, _, _) = run_eval(&gt, &est, &["--format", "kitti", "--est-format", "kitti13"]);
    assert_eq!(code, 2, "--format conflicts with --est-format");
}

/// The issue's own case on the real sequence 09 (1591 ground-truth poses), when the shared data
/// is there.
#[test]
fn eval_pairs_a_1589_pose_13_column_estimate_with_kitti_09() {
    let Some(shared) = vo_dataset::testdata::shared_data_dir() else {
        eprintln!("NOTE: ../shared/data is absent; the KITTI 09 pairing check read nothing");
        return;
    };
    let gt = shared.join("kitti-gt-poses/09.txt");
    let dir = tempfile::tempdir().unwrap();
    let est = dir.path().join("09_est13.txt");
    std::fs::write(
        &est,
        kitti13_text(&std::fs::read_to_string(&gt).unwrap(), 2..1591),
    )
    .unwrap();
    let (code, stdout, stderr) = run_eval(
        &gt,
        &est,
        &["--gt-format", "kitti", "--est-format", "kitti13"],
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("by frame index, 1589 of 1591 ground-truth frames"),
        "{stdout}"
    );
    assert!(stdout.contains("APE t (m)    rmse 0.0000"), "{stdout}");
}

#[test]
fn eval_refuses_repeated_or_decreasing_frame_indices_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let gt = dir.path().join("gt.txt");
    let route = route_text(20, 1.0);
    std::fs::write(&gt, &route).unwrap();
    let est = dir.path().join("est.txt");
    for (frames, message) in [
        (
            vec![0, 1, 1, 2],
            "est.txt:4: frame index 1 repeats the previous pose line's",
        ),
        (
            vec![0, 5, 4, 6],
            "est.txt:4: frame index 4 is before the previous pose line's (5)",
        ),
    ] {
        // A comment line first: the line numbers are the file's own.
        std::fs::write(
            &est,
            format!("# frame pose\n{}", kitti13_text(&route, frames)),
        )
        .unwrap();
        let (code, stdout, stderr) = run_eval(&gt, &est, &[]);
        assert_eq!(code, 3, "{stderr}");
        assert!(
            stderr.contains(message),
            "{message:?} missing from {stderr}"
        );
        assert!(
            stdout.is_empty() && !stderr.contains("panicked"),
            "{stdout}{stderr}"
        );
        // The same file as the ground truth is refused the same way.
        let (code, _, stderr) = run_eval(&est, &gt, &[]);
        assert_eq!(code, 3, "{stderr}");
        assert!(stderr.contains(message), "{stderr}");
    }
}

/// A 12-column ground truth given its times.txt pairs by timestamp with a TUM estimate.
#[test]
fn eval_gives_a_kitti_ground_truth_the_stamps_of_its_times_file() {
    let dir = tempfile::tempdir().unwrap();
    let gt = dir.path().join("gt.txt");
    std::fs::write(&gt, route_text(200, 1.0)).unwrap();
    // KITTI's times.txt: seconds since the start, about 0.1 s apart.
    let times = dir.path().join("times.txt");
    let time_of = |f: usize| 0.103_6 * f as f64;
    let times_text: String = (0..200).map(|f| format!("{:e}\n", time_of(f))).collect();
    std::fs::write(&times, times_text).unwrap();
    // The estimate: the ground truth's poses of frames 30..170 as TUM, stamped within ±4 ms.
    let full_tum = dir.path().join("full.tum");
    let (code, _, stderr) = run(&[
        "convert",
        gt.to_str().unwrap(),
        full_tum.to_str().unwrap(),
        "--to",
        "tum",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let full = std::fs::read_to_string(&full_tum).unwrap();
    let est_text: String = full
        .lines()
        .enumerate()
        .filter(|(f, _)| (30..170).contains(f))
        .map(|(f, line)| {
            let jitter = 0.004 * if f % 2 == 0 { 1.0 } else { -1.0 };
            let pose = line.split_once(' ').unwrap().1;
            format!("{:.9} {pose}\n", time_of(f) + jitter)
        })
        .collect();
    let est = dir.path().join("est.tum");
    std::fs::write(&est, est_text).unwrap();
    let json = dir.path().join("r.json");
    let (code, stdout, stderr) = run_eval(
        &gt,
        &est,
        &[
            "--gt-times",
            times.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{stderr}");
    for line in [
        format!(
            "ground truth {}: kitti (detected), 200 poses, timestamps from {}",
            gt.display(),
            times.display()
        ),
        "pairing      by timestamp within 0.01 s, 140 of 200 ground-truth poses and 140 of 140 estimated".to_string(),
    ] {
        assert!(stdout.contains(&line), "{line:?} missing from:\n{stdout}");
    }
    let report = json_of(&json);
    assert_eq!(report["gt_file"]["times_from"], times.to_str().unwrap());
    assert_eq!(report["pairing"]["method"], "timestamp");
    // Paired with the right frames: the poses are the ground truth's (to the TUM text's digits).
    assert!(report["ape"]["translation_m"]["max"].as_f64().unwrap() < 1e-6);
    // A 12-column estimate of the first 150 frames, both files with their times: by timestamp.
    let est12 = dir.path().join("est12.txt");
    std::fs::write(&est12, route_text(150, 1.0)).unwrap();
    let times_arg = times.to_str().unwrap();
    let (code, stdout, stderr) = run_eval(
        &gt,
        &est12,
        &["--gt-times", times_arg, "--est-times", times_arg],
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("pairing      by timestamp within 0.01 s, 150 of 200 ground-truth poses and 150 of 150 estimated")
            && stdout.contains("APE t (m)    rmse 0.0000"),
        "{stdout}"
    );
    // Without the times, a TUM estimate against a KITTI file pairs line by line: 140 ≠ 200.
    let (code, _, stderr) = run_eval(&gt, &est, &[]);
    assert_eq!(code, 3, "{stderr}");
    // A times file for a TUM file, or one too short, is refused naming the file.
    let (code, _, stderr) = run_eval(&gt, &est, &["--est-times", times.to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("est.tum is a TUM file"), "{stderr}");
    let short = dir.path().join("short_times.txt");
    std::fs::write(&short, "0\n0.1\n").unwrap();
    let (code, _, stderr) = run_eval(&gt, &est, &["--gt-times", short.to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr
            .contains("short_times.txt: 2 timestamps, but the trajectory has a pose for frame 199"),
        "{stderr}"
    );
}

#[test]
fn synth_writes_a_sequence_that_info_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let (code, stdout, stderr) = run(&["synth", "--out", out, "--frames", "5", "--seed", "2"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("synth 5 frames"), "{stdout}");
    assert!(stdout.contains("pairs/s"), "{stdout}");
    let seq = vo_dataset::KittiSequence::open(
        dir.path(),
        "00",
        vo_dataset::CameraPair::Gray,
        vo_dataset::FrameSelection::default(),
    )
    .unwrap();
    use vo_dataset::StereoDataset;
    assert_eq!(seq.len(), 5);
    assert_eq!((seq.rig().width, seq.rig().height), (1241, 376));
    assert!((seq.rig().baseline - 0.5372).abs() < 1e-9);
    assert_eq!(seq.ground_truth().unwrap().len(), 5);
    let (code, stdout, stderr) =
        run(&["info", "--kitti", out, "--sequence", "00", "--check-images"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("frames     5"), "{stdout}");
    // A route too short for the frames asked is the user's input, exit 3.
    let (code, _, stderr) = run(&[
        "synth", "--out", out, "--route", "turn", "--frames", "100000",
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("turn"), "{stderr}");
    let (code, _, _) = run(&["synth", "--out", out, "--route", "nowhere"]);
    assert_eq!(code, 2);
}

/// `--route highway` drives at its own highway speed unless `--max-speed` says otherwise.
#[test]
fn synth_highway_drives_at_highway_speed() {
    let speed = |extra: &[&str]| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().to_str().unwrap();
        let mut args = vec![
            "synth", "--out", out, "--route", "highway", "--frames", "3", "--width", "160",
            "--height", "48", "--fx", "90", "--fy", "90", "--cx", "80", "--cy", "24",
        ];
        args.extend_from_slice(extra);
        let (code, stdout, stderr) = run(&args);
        assert_eq!(code, 0, "{stderr}");
        assert!(stdout.contains("route highway"), "{stdout}");
        let poses = vo_dataset::Trajectory::read(&dir.path().join("poses/00.txt"), None).unwrap();
        let p = &poses.poses;
        (p[2].translation.vector - p[1].translation.vector).norm() * 10.0
    };
    let default = speed(&[]);
    assert!(
        (default - vo_synth::HIGHWAY_MAX_SPEED).abs() < 1e-6,
        "{default}"
    );
    let slower = speed(&["--max-speed", "20"]);
    assert!((slower - 20.0).abs() < 1e-6, "{slower}");
}

#[test]
fn synth_rig_errors_keep_the_nominal_calibration_and_run_plots_the_learnt_offset() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let (code, _, stderr) = run(&[
        "synth",
        "--out",
        out,
        "--frames",
        "4",
        "--route",
        "straight",
        "--width",
        "620",
        "--height",
        "188",
        "--fx",
        "359.428",
        "--fy",
        "359.428",
        "--cx",
        "303.35",
        "--cy",
        "92.36",
        "--disparity-offset",
        "0.3",
        "--vertical-misalignment",
        "-0.2",
        "--baseline-error",
        "0.01",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let calib = std::fs::read_to_string(dir.path().join("sequences/00/calib.txt")).unwrap();
    let p1: Vec<f64> = calib
        .lines()
        .find_map(|l| l.strip_prefix("P1: "))
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    // The nominal rig: principal point and baseline as given, not as rendered.
    assert!(
        (p1[2] - 303.35).abs() < 1e-9 && (p1[6] - 92.36).abs() < 1e-9,
        "{p1:?}"
    );
    assert!((-p1[3] / p1[0] - 0.5372).abs() < 1e-9, "{p1:?}");
    let plots = dir.path().join("plots");
    let (code, stdout, stderr) = run(&[
        "run",
        "--kitti",
        out,
        "--sequence",
        "00",
        "--detector",
        "fast",
        "--out",
        dir.path().join("traj.txt").to_str().unwrap(),
        "--plot",
        plots.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("plots"), "{stdout}");
    let svg = std::fs::read_to_string(plots.join("disparity_offset.svg")).unwrap();
    assert!(svg.contains("Learnt disparity offset"), "{svg}");
    assert!(plots.join("disparity_offset.png").metadata().unwrap().len() > 1000);
    // An error beyond its range is the user's input (exit 3), naming the knob.
    let (code, _, stderr) = run(&["synth", "--out", out, "--disparity-offset", "-7"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("disparity offset"), "{stderr}");
}

#[test]
fn mono_with_the_window_back_end_records_it() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("traj.txt");
    let stats = dir.path().join("stats.json");
    let (code, _, stderr) = run(&[
        "mono",
        "--backend",
        "window",
        "--out",
        traj.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!(
        json["config"]["backend"]["window"].is_object(),
        "{}",
        json["config"]
    );
    let frames = json["frames"].as_array().unwrap();
    let windowed = frames.iter().filter(|f| f["window"].is_object()).count();
    let tracked = frames.iter().filter(|f| f["status"] == "ok").count();
    assert!(
        tracked > 0 && windowed == tracked,
        "{windowed} of {tracked}"
    );
}

#[test]
fn run_with_the_window_back_end_records_it_in_the_config_and_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("traj.txt");
    let stats = dir.path().join("stats.json");
    let config = dir.path().join("window.json");
    std::fs::write(&config, r#"{"backend": {"window": {"keyframes": 4}}}"#).unwrap();
    let (code, stdout, stderr) = run(&[
        "run",
        "--detector",
        "fast",
        "--config",
        config.to_str().unwrap(),
        "--backend",
        "window",
        "--out",
        traj.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("frames     11 (0 lost"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(
        json["config"]["backend"]["window"]["keyframes"], 4,
        "--backend window keeps the config's window"
    );
    let frames = json["frames"].as_array().unwrap();
    assert_eq!(frames[0]["window"]["step"], "anchor");
    for f in &frames[1..] {
        assert_eq!(f["window"]["step"], "keyframe", "{f}");
        assert!(f["window"]["keyframes"].as_u64().unwrap() <= 4, "{f}");
        assert!(f["timings"]["window_ms"].as_f64().unwrap() > 0.0, "{f}");
    }
    // --backend none overrides the config: the paper's pipeline, no window in the records.
    let (code, _, stderr) = run(&[
        "run",
        "--detector",
        "fast",
        "--config",
        config.to_str().unwrap(),
        "--backend",
        "none",
        "--out",
        traj.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let text = std::fs::read_to_string(&stats).unwrap();
    assert!(!text.contains("window"), "no window in the records");
    let (code, _, stderr) = run(&[
        "run",
        "--backend",
        "bundle",
        "--out",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
}

#[test]
fn run_writes_one_pose_per_frame_and_stats() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("traj.txt");
    let stats = dir.path().join("stats.json");
    let plots = dir.path().join("plots");
    let (code, stdout, stderr) = run(&[
        "run",
        "--detector",
        "fast",
        "--out",
        traj.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
        "--plot",
        plots.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("frames     11 (0 lost"), "{stdout}");
    assert!(stdout.contains("accuracy   per frame"), "{stdout}");
    let poses = vo_dataset::Trajectory::read(&traj, None).unwrap();
    assert_eq!(poses.len(), 11);
    // The car drives forward (+z) about 12 m in these frames.
    let z = poses.poses[10].translation.z;
    assert!((11.0..13.0).contains(&z), "{z}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["frames"].as_array().unwrap().len(), 11);
    assert_eq!(json["frames"][0]["status"], "initial");
    assert_eq!(json["frames"][5]["status"], "ok");
    assert!(json["frames"][5]["timings"]["detect_ms"].as_f64().unwrap() > 0.0);
    assert!(json["accuracy"]["rpe_translation_mean_m"].as_f64().unwrap() < 0.02);
    // --plot: the run's figures in FAST's colour, the ground truth black, and their page.
    let fast = vo_plot::detector_style("fast").colour;
    let fast = format!("#{:02X}{:02X}{:02X}", fast[0], fast[1], fast[2]);
    let index = std::fs::read_to_string(plots.join("index.html")).unwrap();
    for stem in [
        "trajectory",
        "drift",
        "ape",
        "frame_time",
        "features",
        "disparity_offset",
    ] {
        let svg = std::fs::read_to_string(plots.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains(&fast), "{stem}: FAST's colour");
        assert!(plots.join(format!("{stem}.png")).exists(), "{stem}.png");
        assert!(
            index.contains(&format!("href=\"{stem}.png\"")),
            "index: {stem}"
        );
    }
    let trajectory = std::fs::read_to_string(plots.join("trajectory.svg")).unwrap();
    assert!(
        trajectory.contains("stroke=\"#000000\""),
        "the ground truth"
    );
    assert!(trajectory.contains("zoom: largest deviation, FAST"));
    assert_eq!(index.matches("<svg class=\"figure\"").count(), 6);
    assert!(stdout.contains("plots      "), "{stdout}");
}

#[test]
fn run_rejects_a_bad_config_with_its_key_path() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("odo.json");
    std::fs::write(&cfg, r#"{"pnp": {"reprojection_threshold_px": -1}}"#).unwrap();
    let traj = dir.path().join("traj.txt");
    let (code, _, stderr) = run(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("pnp.reprojection_threshold_px"), "{stderr}");
    assert!(!traj.exists());
}

/// `check-timings ARGS --update`, then the baseline it wrote holds `figures`.
fn write_timing_baseline(args: &[&str], baseline: &std::path::Path, figures: &[&str]) {
    let (code, _, stderr) = run(&[args, &["--update"]].concat());
    assert_eq!(code, 0, "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(baseline).unwrap()).unwrap();
    for figure in figures {
        let normalized = json["sets"][0]["figures"][figure]["normalized"].as_f64();
        assert!(normalized.is_some_and(|v| v > 0.0), "{figure}: {json}");
    }
}

#[test]
fn check_timings_catches_an_artificial_detection_slowdown() {
    let dir = tempfile::tempdir().unwrap();
    let baseline = dir.path().join("timings.json");
    let common = [
        "check-timings",
        "--detectors",
        "fast",
        "--repeats",
        "3",
        "--frames",
        "3",
        "--baseline",
        baseline.to_str().unwrap(),
    ];
    // FAST's front-end, and its sliding window as a stage of its own.
    write_timing_baseline(
        &common,
        &baseline,
        &["fast/detect", "fast+window/window", "fast+window/vo_frame"],
    );
    // Detection repeated 4 times through the hidden test flag (no code edit); the spread
    // bound is lifted so a busy test machine cannot turn the verdict into "too noisy".
    let (code, stdout, stderr) = run(&[
        &common[..],
        &["--repeat-detection", "4", "--max-spread", "100"],
    ]
    .concat());
    assert_eq!(code, 1, "{stdout}{stderr}");
    let row = stdout
        .lines()
        .find(|l| l.starts_with("fast/detect"))
        .unwrap();
    assert!(row.ends_with("REGRESSION"), "{row}");
    // No baseline: bad input.
    let (code, _, stderr) = run(&[
        "check-timings",
        "--detectors",
        "fast",
        "--repeats",
        "3",
        "--frames",
        "2",
        "--baseline",
        "/nonexistent/t.json",
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("/nonexistent/t.json"), "{stderr}");
}

/// `check-timings` with `VOBENCH_SIMD` set.
fn check_timings_at(level: &str, baseline: &std::path::Path, extra: &[&str]) -> (i32, String) {
    let out = vobench()
        .env("VOBENCH_SIMD", level)
        .args([
            "check-timings",
            "--detectors",
            "fast",
            "--repeats",
            "3",
            "--frames",
            "3",
            // Only the kernel bookkeeping is under test: no busy machine may fail it.
            "--tolerance",
            "100",
            "--baseline",
            baseline.to_str().unwrap(),
        ])
        .args(extra)
        .output()
        .expect("vobench runs");
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn timing_baselines_compare_only_figures_of_the_same_kernels() {
    if !vo_vision::simd::Level::Avx2.supported() {
        eprintln!(
            "NOTE: timing_baselines_compare_only_figures_of_the_same_kernels: this CPU has no \
             AVX2, so a second kernel set cannot be measured here; the test is SKIPPED"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let baseline = dir.path().join("timings.json");
    let (code, text) = check_timings_at("scalar", &baseline, &["--update"]);
    assert_eq!(code, 0, "{text}");
    // The AVX2 run's matching stages have no baseline of their kernels: a loud verdict of its
    // own that does not fail; OpenCV's stages compare with the scalar set's.
    let (code, text) = check_timings_at("avx2", &baseline, &[]);
    assert_eq!(code, 0, "{text}");
    let row = |text: &str, key: &str| -> String {
        text.lines()
            .find(|l| l.starts_with(key))
            .unwrap_or_else(|| panic!("no {key} row in:\n{text}"))
            .to_string()
    };
    // FAST's front-end and FAST with the window behind it (check-timings times both).
    for key in [
        "fast/stereo_match",
        "fast/temporal_match",
        "fast/vo_frame",
        "fast+window/stereo_match",
        "fast+window/temporal_match",
        "fast+window/vo_frame",
    ] {
        let r = row(&text, key);
        assert!(r.ends_with("NO BASELINE FOR THIS KERNEL SET"), "{r}");
        assert!(r.contains("match=avx2"), "{r}");
    }
    // The window's own stage has no vector kernels: compared with the scalar set's.
    let r = row(&text, "fast+window/window");
    assert!(r.ends_with("ok"), "{r}");
    let r = row(&text, "fast/detect");
    let fields: Vec<&str> = r.split_whitespace().collect();
    assert_eq!(fields[5..7], ["scalar", "opencv"], "{r}");
    assert!(
        text.contains("NOTE: 6 figure(s) have NO BASELINE FOR THIS KERNEL SET (avx2)"),
        "{text}"
    );
    // --update adds the AVX2 set beside the scalar one, and each level then compares with its
    // own set.
    let (code, text) = check_timings_at("avx2", &baseline, &["--update"]);
    assert_eq!(code, 0, "{text}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&baseline).unwrap()).unwrap();
    let levels: Vec<&str> = json["sets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["kernel_level"].as_str().unwrap())
        .collect();
    assert_eq!(levels, ["avx2", "scalar"]);
    assert_eq!(
        json["sets"][1]["figures"]["fast/stereo_match"]["kernels"],
        "match=scalar+subpixel=sse2"
    );
    assert!(!json["sets"][0]["cpu"]["features"]
        .as_array()
        .unwrap()
        .is_empty());
    for level in ["scalar", "avx2"] {
        let (code, text) = check_timings_at(level, &baseline, &[]);
        assert_eq!(code, 0, "{text}");
        let r = row(&text, "fast/stereo_match");
        let fields: Vec<&str> = r.split_whitespace().collect();
        assert_eq!(fields[5], level, "compared with its own level's set: {r}");
        assert_eq!(fields.last(), Some(&"ok"), "{r}");
        assert!(!text.contains("NO BASELINE"), "{text}");
    }
    // A mistyped level is refused before anything runs.
    let (code, text) = check_timings_at("avx3", &baseline, &[]);
    assert_eq!(code, 3, "{text}");
    assert!(text.contains("VOBENCH_SIMD=\"avx3\""), "{text}");
}

#[test]
fn every_kernel_level_gives_the_same_trajectory_and_records() {
    // The whole pipeline at each level this CPU runs: byte-identical trajectories, and the
    // same per-frame records apart from the timings.
    let levels = vo_vision::simd::runnable();
    let dir = tempfile::tempdir().unwrap();
    for detector in ["fast", "orb", "brisk"] {
        let mut outputs = Vec::new();
        for level in &levels {
            let traj = dir.path().join(format!("{detector}-{level}.txt"));
            let stats = dir.path().join(format!("{detector}-{level}.json"));
            let out = vobench()
                .env("VOBENCH_SIMD", level.name())
                .args(["run", "--detector", detector, "--out"])
                .arg(&traj)
                .arg("--stats")
                .arg(&stats)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let mut json: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
            let frames = json["frames"].as_array_mut().unwrap();
            assert_eq!(frames.len(), 11);
            for f in frames.iter_mut() {
                f.as_object_mut().unwrap().remove("timings");
            }
            outputs.push((std::fs::read(&traj).unwrap(), json["frames"].clone()));
        }
        for (level, output) in levels.iter().zip(&outputs).skip(1) {
            assert!(
                output.0 == outputs[0].0,
                "{detector}: trajectory differs at {level}"
            );
            assert_eq!(
                output.1, outputs[0].1,
                "{detector}: records differ at {level}"
            );
        }
    }
    vo_vision::simd::note_kernels_tested(
        "every_kernel_level_gives_the_same_trajectory_and_records",
        &levels,
    );
}

/// A mistyped dataset is refused before anything is written: no empty output folder is left.
#[test]
fn mono_and_run_check_their_data_before_they_create_an_output_folder() {
    let dir = tempfile::tempdir().unwrap();
    for command in ["mono", "run"] {
        let out = dir.path().join(command).join("traj.txt");
        let stats = dir
            .path()
            .join(format!("{command}-stats"))
            .join("stats.json");
        let (code, _, stderr) = run(&[
            command,
            "--kitti",
            "/nonexistent/root",
            "--out",
            out.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ]);
        assert_eq!(code, 3, "{command}: {stderr}");
        assert!(stderr.contains("/nonexistent/root"), "{command}: {stderr}");
        assert!(
            !out.parent().unwrap().exists(),
            "{command} created {}",
            out.display()
        );
        assert!(!stats.parent().unwrap().exists(), "{command}: stats folder");
    }
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the monocular pipeline over the excerpt, 11 s (mono on one camera stays in the command)"]
fn mono_runs_on_the_carried_excerpt() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mono/traj.txt");
    let stats = dir.path().join("mono/stats.json");
    let (code, stdout, stderr) = run(&[
        "mono",
        "--out",
        out.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
        "--detection-interval",
        "3",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("APE Sim(3) rmse"), "{stdout}");
    let traj = std::fs::read_to_string(&out).unwrap();
    assert_eq!(traj.lines().count(), 11, "one pose per frame");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["frames"].as_array().unwrap().len(), 11);
    assert_eq!(json["frames"][0]["status"], "bootstrap");
    assert_eq!(json["summary"]["detection_interval"], 3);
    assert!(json["accuracy"]["ape_sim3_rmse_m"].as_f64().unwrap() < 0.2);
    // Ground-truth scale is labelled; the parking reader rejects a folder without images.
    let (code, stdout, stderr) = run(&["mono", "--gt-scale", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("FROM GROUND TRUTH"), "{stdout}");
    let (code, _, stderr) = run(&[
        "mono",
        "--parking",
        dir.path().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{stderr}");
    // `vobench run --pipeline mono` is the same pipeline.
    let (code, stdout, stderr) =
        run(&["run", "--pipeline", "mono", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("mono       kitti/06"), "{stdout}");
}

/// Runs `vobench mono` on a KITTI root; returns the exit code, stdout, stderr and the
/// trajectory's lines.
fn run_mono_on(root: &std::path::Path, extra: &[&str]) -> (i32, String, String, usize) {
    let out = root.join("mono-traj.txt");
    let args = [
        "mono",
        "--kitti",
        root.to_str().unwrap(),
        "--detection-interval",
        "3",
        "--out",
        out.to_str().unwrap(),
    ];
    let (code, stdout, stderr) = run(&[&args[..], extra].concat());
    let lines = std::fs::read_to_string(&out).map_or(0, |t| t.lines().count());
    (code, stdout, stderr, lines)
}

#[test]
fn mono_runs_on_one_camera_without_the_right_images() {
    let dir = tempfile::tempdir().unwrap();
    // The VAMR course's download: image_0 and P0 only.
    let left_only = dir.path().join("left-only");
    vo_dataset::testdata::copy_left_only(&left_only).unwrap();
    let (code, stdout, stderr, poses) = run_mono_on(&left_only, &[]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(poses, 11, "one pose per frame");
    assert!(
        stdout.contains("mono       kitti/06 (camera 0)"),
        "{stdout}"
    );
    assert!(stdout.contains("APE Sim(3) rmse"), "{stdout}");
    // The stereo commands still need the right camera.
    let (code, _, stderr) = run(&["info", "--kitti", left_only.to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("image_1/000000.png"), "{stderr}");

    // Camera 2 alone: image_2 and P2.
    let colour = dir.path().join("camera-2");
    vo_dataset::testdata::copy_as_camera_2(&colour).unwrap();
    let (code, stdout, stderr, poses) = run_mono_on(&colour, &["--camera", "2"]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(poses, 11, "one pose per frame");
    assert!(
        stdout.contains("mono       kitti/06 (camera 2)"),
        "{stdout}"
    );
    // `run --pipeline mono --pair colour` is the same run on camera 2.
    let out = colour.join("run-traj.txt");
    let (code, stdout, stderr) = run(&[
        "run",
        "--pipeline",
        "mono",
        "--pair",
        "colour",
        "--kitti",
        colour.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("(camera 2)"), "{stdout}");
}

#[test]
fn mono_refuses_the_stereo_pair_and_a_camera_without_its_projection() {
    let (code, help, _) = run(&["mono", "--help"]);
    assert_eq!(code, 0);
    assert!(!help.contains("--pair"), "{help}");
    assert!(help.contains("--camera"), "{help}");
    let (code, _, stderr) = run(&["mono", "--pair", "colour", "--out", "/tmp/unused.txt"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--pair"), "{stderr}");
    let (code, _, stderr) = run(&["mono", "--camera", "1", "--out", "/tmp/unused.txt"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("0 (grayscale) or 2 (colour)"), "{stderr}");

    // image_2 is there but calib.txt has no P2.
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("kitti");
    vo_dataset::testdata::copy_left_only(&root).unwrap();
    let seq = root.join("sequences/06");
    vo_dataset::testdata::copy_tree(&seq.join("image_0"), &seq.join("image_2")).unwrap();
    let (code, _, stderr, poses) = run_mono_on(&root, &["--camera", "2"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("sequences/06/calib.txt") && stderr.contains("`P2:`"),
        "{stderr}"
    );
    assert_eq!(poses, 0, "no trajectory");
}

fn sweep_config(dir: &std::path::Path) -> std::path::PathBuf {
    let kitti =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../vo-dataset/testdata/kitti");
    let config = serde_json::json!({
        "name": "kill-test",
        "seed": 3,
        "datasets": [{
            "kitti_root": kitti.to_string_lossy(),
            "sequence": "06",
            "first": 0,
            "last": 2,
            "scenes": [{"label": "straight road", "frames": [0, 4]}, {"label": "houses", "frames": [8]}]
        }],
        "detectors": [{"detector": "fast"}, {"detector": "gftt"}],
        // One resolution: what is killed and resumed is the job list, not the sizes (the
        // resize is tested on its own); 20 jobs keep the kill well inside the run.
        "resolutions": ["native"],
        "degradations": [{"kind": "none"}, {"kind": "salt_pepper"}, {"kind": "barrel"}],
        "vo": {"enabled": true, "resolutions": ["native"]}
    });
    let path = dir.join("kill.json");
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    path
}

fn summary_without_timings(dir: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for g in v["groups"].as_array_mut().unwrap() {
        let means = g["means"].as_object_mut().unwrap();
        means.retain(|k, _| {
            !(k.ends_with("_ms") || k.ends_with("cpu_percent") || k.ends_with("peak_memory_mb"))
        });
    }
    v
}

fn sorted_job_ids(dir: &std::path::Path) -> Vec<String> {
    let mut ids: Vec<String> = std::fs::read_to_string(dir.join("records.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["job_id"].as_str().unwrap().to_string()
        })
        .collect();
    ids.sort();
    ids
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a sweep killed, resumed and run again, 9 s"]
fn sweep_killed_and_resumed_gives_the_same_aggregates() {
    let tmp = tempfile::tempdir().unwrap();
    let config = sweep_config(tmp.path());
    let config = config.to_str().unwrap();
    let full = tmp.path().join("full");
    let (code, stdout, stderr) = run(&[
        "sweep",
        config,
        "--jobs",
        "2",
        "--out",
        full.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("20 jobs (0 resumed, 20 run, 0 failed)"),
        "{stdout}"
    );

    // Kill a second run with SIGKILL once a few jobs have finished.
    let part = tmp.path().join("part");
    let mut child = vobench()
        .args([
            "sweep",
            config,
            "--jobs",
            "2",
            "--out",
            part.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let jobs = part.join("jobs");
    let t0 = std::time::Instant::now();
    loop {
        // Only finished records: a job's temporary file (renamed when complete) does not count.
        let n = std::fs::read_dir(&jobs)
            .map(|d| {
                d.filter(|e| {
                    e.as_ref()
                        .is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".json"))
                })
                .count()
            })
            .unwrap_or(0);
        if n >= 4 || t0.elapsed().as_secs() > 120 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let finished = std::fs::read_dir(&jobs)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".json")
        })
        .count();
    assert!(
        (4..20).contains(&finished),
        "{finished} jobs finished before the kill"
    );

    // Without --resume the folder is refused; with it the finished jobs are skipped.
    let (code, _, stderr) = run(&["sweep", config, "--out", part.to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("--resume"), "{stderr}");
    let (code, stdout, stderr) = run(&[
        "sweep",
        config,
        "--jobs",
        "2",
        "--resume",
        "--exclusive-timing",
        "--out",
        part.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains(&format!(
            "20 jobs ({finished} resumed, {} run",
            20 - finished
        )),
        "{stdout}"
    );
    assert_eq!(
        summary_without_timings(&full),
        summary_without_timings(&part)
    );
    assert_eq!(sorted_job_ids(&full), sorted_job_ids(&part));
    let csv = std::fs::read_to_string(part.join("summary.csv")).unwrap();
    assert!(csv.starts_with("type,dataset,scene,detector,descriptor,resolution,degradation,count"));
    let records = std::fs::read_to_string(part.join("records.jsonl")).unwrap();
    assert!(
        records.contains("\"timing\":\"exclusive\"")
            && records.contains("\"timing\":\"concurrent\"")
    );
}

#[test]
fn sweep_rejects_a_bad_config_with_its_key_path() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("bad.json");
    std::fs::write(
        &path,
        r#"{"degradations": [{"kind": "salt_pepper", "fraction": 2}]}"#,
    )
    .unwrap();
    let (code, _, stderr) = run(&["sweep", path.to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("degradations[0].fraction"), "{stderr}");
}

#[test]
fn bench_writes_a_row_per_detector_and_mode() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let (code, stdout, stderr) = run(&[
        "bench",
        "--detectors",
        "fast,orb",
        "--frames",
        "3",
        "--repeats",
        "1",
        "--parallel",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let rows = json["detectors"].as_array().unwrap();
    let keys: Vec<(String, bool)> = rows
        .iter()
        .map(|r| {
            (
                r["detector"].as_str().unwrap().to_string(),
                r["parallel_extraction"].as_bool().unwrap(),
            )
        })
        .collect();
    let want = [
        ("fast", false),
        ("fast", true),
        ("orb", false),
        ("orb", true),
    ];
    assert_eq!(
        keys,
        want.iter()
            .map(|(d, p)| (d.to_string(), *p))
            .collect::<Vec<_>>()
    );
    for r in rows {
        let (frame, floor, ratio) = (
            r["frame_ms"].as_f64().unwrap(),
            r["floor_ms"].as_f64().unwrap(),
            r["ratio"].as_f64().unwrap(),
        );
        assert!(frame > 0.0 && floor > 0.0 && ratio > 0.0, "{r}");
        assert_eq!(r["timed_frames"], 2);
    }
    assert!(json["load_ms"].as_f64().unwrap() > 0.0);
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| fast |") || l.starts_with("| orb |"))
            .count(),
        4
    );
    assert!(stdout.contains("frame / floor"));

    // Both back-ends in one run: the window's row against the front-end's alone.
    let (code, _, stderr) = run(&[
        "bench",
        "--detectors",
        "fast",
        "--backends",
        "window,none",
        "--frames",
        "3",
        "--repeats",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let rows = json["detectors"].as_array().unwrap();
    let backends: Vec<&str> = rows
        .iter()
        .map(|r| r["backend"].as_str().unwrap())
        .collect();
    assert_eq!(backends, ["none", "window"], "the front-end alone first");
    assert_eq!(rows[0]["window_ms"].as_f64(), Some(0.0));
    assert!(rows[1]["window_ms"].as_f64().unwrap() > 0.0, "{}", rows[1]);
    let over = rows[1]["frame_over_front_end"].as_f64().unwrap();
    let expected = rows[1]["frame_ms"].as_f64().unwrap() / rows[0]["frame_ms"].as_f64().unwrap();
    assert!((over - expected).abs() < 1e-9, "{over} {expected}");

    let (code, _, stderr) = run(&["bench", "--frames", "1", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("at least 2 frames"), "{stderr}");
}

/// The README's main command in a fresh clone: the committed run folder was written in another
/// checkout. Its paths are relative to the checkout, so the same study is recognised, set
/// aside and measured again; another study's folder is still refused (exit 8).
/// The reduced paper config on the carried KITTI excerpt, with FAST and GFTT.
fn reduced_paper_config(dir: &std::path::Path) -> std::path::PathBuf {
    let kitti = vo_dataset::testdata::carried_kitti_root();
    common::reduced_paper_config(dir, &kitti.to_string_lossy(), &["fast", "gftt"], 6)
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): two reproduce runs, 19 s"]
fn reproduce_runs_again_in_a_copy_of_the_checkout() {
    let dir = tempfile::tempdir().unwrap();
    let first = dir.path().join("checkout-a");
    vo_dataset::testdata::copy_tree(
        &vo_dataset::testdata::carried_kitti_root(),
        &first.join("kitti"),
    )
    .unwrap();
    // One detector: what is checked is the second run's handling of the first's folder.
    let config = common::reduced_paper_config(&first, "kitti", &["fast"], 6);
    let reproduce = |checkout: &std::path::Path| {
        run(&[
            "reproduce",
            "--config",
            checkout.join("reduced.json").to_str().unwrap(),
            "--out",
            checkout.join("paper").to_str().unwrap(),
            "--jobs",
            "2",
        ])
    };
    let (code, stdout, stderr) = reproduce(&first);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let written: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(first.join("paper/sweep/config.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(written["datasets"][0]["kitti_root"], "kitti");
    assert_eq!(
        written["datasets"][1]["kitti_root"],
        "paper/cache/synthetic-turn-6"
    );
    assert_eq!(written["output"], "paper/sweep");
    let records = |checkout: &std::path::Path| {
        std::fs::read_to_string(checkout.join("paper/sweep/records.jsonl"))
            .unwrap()
            .lines()
            .count()
    };

    let second = dir.path().join("checkout-b");
    vo_dataset::testdata::copy_tree(&first, &second).unwrap();
    let (code, stdout, stderr) = reproduce(&second);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("earlier    run moved to"), "{stdout}");
    assert!(
        !second.join("paper/sweep.previous").exists(),
        "the earlier run is removed once the new one has its records"
    );
    assert_eq!(records(&second), records(&first));
    assert!(stdout.contains("0 resumed"), "measured afresh: {stdout}");

    let other = std::fs::read_to_string(&config)
        .unwrap()
        .replace(r#""name": "reduced""#, r#""name": "another-study""#);
    std::fs::write(second.join("reduced.json"), other).unwrap();
    let (code, stdout, stderr) = reproduce(&second);
    assert_eq!(code, 8, "{stdout}\n{stderr}");
    assert!(stderr.contains("another configuration's"), "{stderr}");
    assert!(
        second.join("paper/sweep/jobs").is_dir(),
        "the refused folder is untouched"
    );
}

fn assert_csv_is_rectangular(path: &std::path::Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let widths: Vec<usize> = text.lines().map(|l| l.split(',').count()).collect();
    assert!(widths.len() >= 2, "{}: no rows", path.display());
    assert!(
        widths.iter().all(|w| *w == widths[0]),
        "{}: ragged rows {widths:?}",
        path.display()
    );
}

#[test]
fn reproduce_on_a_reduced_config_writes_every_table_figure_and_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let config = reduced_paper_config(dir.path());
    let out = dir.path().join("paper");
    let args = [
        "reproduce",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ];
    let (code, stdout, stderr) = run(&args);
    assert_eq!(code, 0, "{stdout}\n{stderr}");

    let tables = [
        "table2_left_keypoints",
        "table3_right_keypoints",
        "table4_keypoints_vs_resolution",
        "table5_keypoints_vs_degradation",
        "table6_stereo_matching_orb",
        "table6_stereo_matching_brisk",
        "table7_timings",
        "table_drift",
    ];
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for t in tables {
        assert_csv_is_rectangular(&out.join("tables").join(format!("{t}.csv")));
        let md = std::fs::read_to_string(out.join("tables").join(format!("{t}.md"))).unwrap();
        let title = md.lines().next().unwrap().trim_matches('*');
        assert!(report.contains(title), "report lacks {title}");
    }
    for needle in [
        "OpenCV 4.",
        "CPU:",
        "ours / paper",
        "not compared",
        "## Reading",
    ] {
        assert!(report.contains(needle), "report lacks {needle:?}");
    }
    let mut figures = vec![
        "fig05_keypoints_vs_resolution".to_string(),
        "fig08_keypoints_vs_degradation".into(),
        "fig09_matches_per_scene_orb".into(),
        "fig10_matches_per_scene_brisk".into(),
    ];
    for ds in ["synthetic", "kitti"] {
        for f in [
            "fig11_trajectories",
            "fig11_trajectories_per_detector",
            "fig12_drift",
            "fig13_drift_change",
            "fig14_ape",
            "fig15_frame_time",
        ] {
            figures.push(format!("{f}_{ds}"));
        }
    }
    let decode = |p: &std::path::Path| {
        let file = std::fs::File::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let reader = png::Decoder::new(file).read_info().unwrap();
        (reader.info().width, reader.info().height)
    };
    for f in &figures {
        let stem = out.join("figures").join(f);
        let (w, h) = decode(&stem.with_extension("png"));
        assert!(w > 100 && h > 100, "{f}: {w}x{h}");
        let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
        assert!(svg.contains("<svg"), "{f}.svg");
        assert!(report.contains(f.as_str()), "report does not list {f}");
    }
    // One style: FAST and GFTT have their colours (keyed by name) in every figure they are
    // in, the ground truth is the only black line and is dashed, Figs. 9–10 are grouped bars.
    let svg =
        |f: &str| std::fs::read_to_string(out.join("figures").join(format!("{f}.svg"))).unwrap();
    let uses = |svg: &str, c: [u8; 3], tag: &str| {
        let hex = format!("#{:02X}{:02X}{:02X}", c[0], c[1], c[2]);
        svg.split('<')
            .filter(|e| e.starts_with(tag) && e.contains(&hex))
            .count()
    };
    let fast = vo_plot::detector_style("fast").colour;
    let gftt = vo_plot::detector_style("gftt").colour;
    for f in &figures {
        let text = svg(f);
        for c in [fast, gftt] {
            assert!(
                uses(&text, c, "polyline") + uses(&text, c, "rect") > 0,
                "{f}: {c:?}"
            );
        }
        let black = uses(&text, [0, 0, 0], "polyline");
        if f.starts_with("fig11") {
            assert!(
                black > 10,
                "{f}: the ground truth as black dashes ({black})"
            );
        } else {
            assert_eq!(black, 0, "{f}: black is the ground truth's");
        }
    }
    for f in [
        "fig09_matches_per_scene_orb",
        "fig10_matches_per_scene_brisk",
    ] {
        let text = svg(f);
        // One bar per scene (2) and a legend swatch, per detector.
        assert_eq!(uses(&text, fast, "rect"), 3, "{f}");
        assert_eq!(uses(&text, gftt, "rect"), 3, "{f}");
        for scene in ["straight road", "houses"] {
            assert!(text.contains(&format!(">\n{scene}\n<")), "{f}: {scene}");
        }
    }
    // report.html: every table (ours, the paper's, the ratios), every figure inlined and every
    // overlay, in one page without scripts.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for t in tables {
        assert!(
            html.contains(&format!("<table id=\"{t}\">")),
            "report.html lacks {t}"
        );
    }
    assert!(html.contains("<table id=\"table2_left_keypoints_ratio\">"));
    // The comparison over the windows: one of the KITTI frames 0–2, two of the 6-frame route.
    // Three units cannot resolve the one pair, whatever they measure, and the report says so.
    for metric in ["ape", "frame_ms"] {
        let md = std::fs::read_to_string(out.join(format!("tables/resolved_{metric}.md"))).unwrap();
        assert!(md.contains("2 methods on 3 units"), "{md}");
        assert!(md.contains("| 2 × 3 |"), "two trials × three units: {md}");
        assert!(
            md.contains("3 units cannot resolve any pair, whatever they measure"),
            "{md}"
        );
        assert!(
            report.contains(md.lines().nth(4).unwrap()),
            "report.md: {metric}"
        );
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(format!("tables/resolved_{metric}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(
            json["comparison"]["pairs"][0]["verdict"]["verdict"],
            "cannot_resolve"
        );
        assert!(html.contains(&format!("<table id=\"resolved_{metric}_ranking\">")));
        assert!(html.contains(&format!("<table id=\"resolved_{metric}_pairs\">")));
    }
    assert!(
        report.contains("1 window of 3 frames of `kitti` and 2 windows of 3 frames of `synthetic`"),
        "{report}"
    );
    // The drift table keeps one whole run per dataset and detector.
    let drift = std::fs::read_to_string(out.join("tables/table_drift.csv")).unwrap();
    assert_eq!(drift.lines().count(), 1 + 2 * 2, "{drift}");
    let svgs = html.matches("<svg class=\"figure\"").count();
    assert_eq!(svgs, figures.len());
    assert_eq!(
        html.matches("<img class=\"overlay\"").count(),
        report.matches("](overlays/").count()
    );
    assert!(!html.contains("<script"));
    assert!(stdout.contains("html       "), "{stdout}");
    let fig15 = svg("fig15_frame_time_kitti");
    assert!(fig15.contains("real-time budget 400 ms"), "the budget line");
    assert!(
        fig15.contains("FAST (median "),
        "FAST's median in the legend"
    );
    assert!(fig15.contains("log scale"), "Fig. 15's log axis");
    assert!(
        svg("fig12_drift_kitti").contains("KITTI 06, frames 0–2"),
        "title names the data"
    );
    for o in [
        "fig02_fast",
        "fig02_gftt",
        "fig07_gftt_original",
        "fig07_gftt_noisy",
    ] {
        let (w, h) = decode(&out.join("overlays").join(format!("{o}.png")));
        assert_eq!((w, h), (1226, 370), "{o}");
        assert!(report.contains(o), "report does not list {o}");
    }
    // The sweep's records parse, and the synthetic route was rendered into the cache.
    let records = std::fs::read_to_string(out.join("sweep/records.jsonl")).unwrap();
    for l in records.lines() {
        serde_json::from_str::<serde_json::Value>(l).unwrap();
    }
    // Table 7's jobs (ORB descriptor, native, original) and only they were measured alone for
    // memory, and its memory rows hold their figures.
    let mut alone = 0;
    for l in records.lines() {
        let r: serde_json::Value = serde_json::from_str(l).unwrap();
        let job = &r["job"];
        let table7 = r["type"] == "image"
            && job["descriptor"] == "orb"
            && job["resolution"] == "native"
            && job["degradation"] == "original";
        let m = &r["measurement"]["isolated_memory"];
        assert_eq!(m.is_object(), table7, "{l}");
        if table7 {
            assert!(m["increment_mb"].as_f64().unwrap() > 0.0, "{l}");
            alone += 1;
        }
    }
    assert_eq!(alone, 4, "2 detectors × 2 scenes");
    let t7 = std::fs::read_to_string(out.join("tables/table7_timings.csv")).unwrap();
    for row in ["memory: job's own (MB)", "memory: process baseline (MB)"] {
        let line = t7
            .lines()
            .find(|l| l.starts_with(row))
            .unwrap_or_else(|| panic!("{t7}"));
        let cells: Vec<&str> = line.split(',').collect();
        // FAST and GFTT ran; the other detectors did not.
        assert!(cells[1].parse::<f64>().unwrap() > 0.0, "{line}");
        assert!(cells[2].parse::<f64>().unwrap() > 0.0, "{line}");
        assert_eq!(cells[3], "", "{line}");
    }
    let first_image = out.join("cache/synthetic-turn-6/sequences/00/image_0/000000.png");
    let rendered_at = std::fs::metadata(&first_image).unwrap().modified().unwrap();

    // With --resume nothing is redone and the cache is reused (without it, the study is
    // measured again: `reproduce_runs_again_in_a_copy_of_the_checkout`).
    let mut resumed = args.to_vec();
    resumed.push("--resume");
    let (code, stdout, stderr) = run(&resumed);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains(" 0 run"), "{stdout}");
    assert_eq!(
        std::fs::metadata(&first_image).unwrap().modified().unwrap(),
        rendered_at,
        "the identical synthetic rendering was reused"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sweep/records.jsonl")).unwrap(),
        records
    );
}

/// The committed results name the commit that produced them, so `reproduce` refuses to write
/// into a checkout's results/ from a tree with uncommitted changes unless told.
#[test]
fn reproduce_refuses_to_write_results_from_a_dirty_tree() {
    let dir = tempfile::tempdir().unwrap();
    let checkout = dir.path().join("checkout");
    vo_dataset::testdata::copy_tree(
        &vo_dataset::testdata::carried_kitti_root(),
        &checkout.join("crates/vo-dataset/testdata/kitti"),
    )
    .unwrap();
    std::fs::write(checkout.join("Cargo.toml"), "[workspace]\n").unwrap();
    let git = |args: &[&str]| {
        let out = Command::new("git")
            .args(["-c", "user.name=test", "-c", "user.email=test@example.org"])
            .args(args)
            .current_dir(&checkout)
            .output()
            .expect("git runs");
        assert!(out.status.success(), "git {args:?}: {out:?}");
    };
    git(&["init", "-q"]);
    git(&["add", "."]);
    git(&["commit", "-q", "-m", "carried frames"]);
    // An experiment file the config reader refuses (exit 3, naming its key): reaching that
    // error shows the dirty-tree check let the run through, without running a study.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"experiments": [{"scenes": ["crossroad"]}]}"#).unwrap();
    let reproduce = |extra: &[&str]| {
        let out = vobench()
            .args(["reproduce", "--config", bad.to_str().unwrap()])
            .args(extra)
            .current_dir(&checkout)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, stderr) = reproduce(&[]);
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains("experiments[0].scenes[0]"),
        "clean tree: {stderr}"
    );

    std::fs::write(checkout.join("Cargo.toml"), "[workspace]\n# edited\n").unwrap();
    let (code, stderr) = reproduce(&[]);
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains("uncommitted changes") && stderr.contains("--allow-dirty"),
        "{stderr}"
    );
    assert!(!checkout.join("results").exists(), "nothing written");
    // Named explicitly inside results/ (through `..`) is refused too; elsewhere, or told, not.
    let inside = checkout.join("crates/../results/mine");
    let (code, stderr) = reproduce(&["--out", inside.to_str().unwrap()]);
    assert!(
        code == Some(3) && stderr.contains("uncommitted changes"),
        "{stderr}"
    );
    let elsewhere = dir.path().join("elsewhere");
    for extra in [
        vec!["--out", elsewhere.to_str().unwrap()],
        vec!["--allow-dirty"],
    ] {
        let (code, stderr) = reproduce(&extra);
        assert_eq!(code, Some(3), "{extra:?}: {stderr}");
        assert!(
            stderr.contains("experiments[0].scenes[0]"),
            "{extra:?}: {stderr}"
        );
    }
}

/// A study without Tables 4 and 5 (no resized or degraded images) and without VO runs still
/// gets its other tables, Figs. 9–10 and the report; the figures it cannot draw are named.
#[test]
fn reproduce_draws_the_figures_its_experiments_allow_and_names_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("scenes-only.json");
    let text = serde_json::json!({
        "name": "scenes-only",
        "datasets": [{ "name": "kitti", "kitti_root": vo_dataset::testdata::carried_kitti_root(),
            "sequence": "06", "first": 0, "last": 2,
            "scenes": [{ "label": "straight road", "frames": [0] }] }],
        "detectors": [{ "detector": "fast" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "experiments": [{ "name": "scenes", "datasets": ["kitti"], "descriptors": ["orb"],
            "degradations": ["original"] }]
    });
    std::fs::write(&config, text.to_string()).unwrap();
    let out = dir.path().join("paper");
    let (code, stdout, stderr) = run(&[
        "reproduce",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(out
        .join("figures/fig09_matches_per_scene_orb.png")
        .is_file());
    for (stem, why) in [
        ("fig05_keypoints_vs_resolution", "no Table 4 measurements"),
        ("fig08_keypoints_vs_degradation", "no Table 5 measurements"),
        ("fig10_matches_per_scene_brisk", "BRISK descriptor"),
        ("fig11_trajectories", "no VO run"),
    ] {
        assert!(!out.join(format!("figures/{stem}.png")).exists(), "{stem}");
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with("not drawn  ") && l.contains(stem) && l.contains(why)),
            "{stem}: {stdout}"
        );
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("fig05_keypoints_vs_resolution: not drawn, no Table 4"),
        "{report}"
    );
    assert!(out.join("report.html").is_file());
}

#[test]
fn reproduce_rejects_a_bad_experiment_with_its_key_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.json");
    std::fs::write(&path, r#"{"experiments": [{"scenes": ["crossroad"]}]}"#).unwrap();
    let (code, _, stderr) = run(&[
        "reproduce",
        "--config",
        path.to_str().unwrap(),
        "--out",
        dir.path().join("o").to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("experiments[0].scenes[0]"), "{stderr}");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a reproduce run over a whole sequence, 15 s"]
fn reproduce_with_kitti_uses_the_whole_sequence_and_evenly_spaced_scenes() {
    let dir = tempfile::tempdir().unwrap();
    let config = reduced_paper_config(dir.path());
    let out = dir.path().join("paper");
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let (code, stdout, stderr) = run(&[
        "reproduce",
        "--config",
        config.to_str().unwrap(),
        "--kitti",
        kitti.to_str().unwrap(),
        "--sequence",
        "06",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    // The carried sequence has frames 0–10: six scenes at 0, 2, 4, 6, 8, 10, named by number.
    let t2 = std::fs::read_to_string(out.join("tables/table2_left_keypoints.csv")).unwrap();
    let scenes: Vec<&str> = t2
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(
        scenes,
        [
            "frame 000000",
            "frame 000002",
            "frame 000004",
            "frame 000006",
            "frame 000008",
            "frame 000010",
            "mean over scenes"
        ]
    );
    // The drift study ran on the whole sequence, and no synthetic route was needed.
    let drift = std::fs::read_to_string(out.join("tables/table_drift.csv")).unwrap();
    let rows: Vec<&str> = drift.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{drift}");
    assert!(
        rows.iter()
            .all(|r| r.starts_with("kitti / ") && r.split(',').nth(1) == Some("11")),
        "{drift}"
    );
    assert!(!out.join("cache").exists());
    // Tables 4 and 5 moved to the first chosen frame.
    let t5 =
        std::fs::read_to_string(out.join("tables/table5_keypoints_vs_degradation.md")).unwrap();
    assert!(t5.contains("Scene(s): frame 000000"), "{t5}");
}

/// The checkout these tests run in, as the binary sees it (canonical).
fn this_checkout() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

/// Runs `exe` with `args` in the folder `cwd`.
fn run_exe_in(
    exe: &std::path::Path,
    cwd: &std::path::Path,
    args: &[&str],
) -> (i32, String, String) {
    let out = Command::new(exe)
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("vobench runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_binary_outside_any_checkout_refuses_the_defaults_naming_their_options() {
    let tmp = tempfile::tempdir().unwrap();
    let exe = tmp.path().join("bin/vobench");
    std::fs::create_dir_all(exe.parent().unwrap()).unwrap();
    std::fs::copy(env!("CARGO_BIN_EXE_vobench"), &exe).unwrap();
    let cwd = tmp.path().join("elsewhere");
    std::fs::create_dir_all(&cwd).unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let kitti = kitti.to_str().unwrap();
    for (args, option) in [
        (vec!["info"], "--kitti ROOT"),
        (vec!["mono", "--out", "traj.txt"], "--kitti ROOT"),
        (vec!["check-timings", "--kitti", kitti], "--baseline FILE"),
        (vec!["bench", "--kitti", kitti], "--out DIR"),
        (vec!["reproduce"], "--out DIR"),
        (vec!["reproduce", "--out", "paper"], "--kitti ROOT"),
    ] {
        let (code, stdout, stderr) = run_exe_in(&exe, &cwd, &args);
        assert_eq!(code, 3, "{args:?}: {stdout}{stderr}");
        assert!(
            stderr.contains(&format!("pass {option}")) && stderr.contains("vobench checkout"),
            "{args:?}: {stderr}"
        );
    }
    assert_eq!(
        std::fs::read_dir(&cwd).unwrap().count(),
        0,
        "nothing written"
    );
    // With the data named, the copy runs anywhere.
    let (code, stdout, stderr) = run_exe_in(&exe, &cwd, &["info", "--kitti", kitti]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("frames     11"), "{stdout}");
}

#[test]
fn the_binary_run_from_outside_finds_its_own_checkout() {
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_vobench"))
        .canonicalize()
        .unwrap();
    if !exe.starts_with(this_checkout()) {
        eprintln!(
            "NOTE: {} is outside the checkout (CARGO_TARGET_DIR?); not checked",
            exe.display()
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (code, stdout, stderr) = run_exe_in(&exe, tmp.path(), &["info"]);
    assert_eq!(code, 0, "{stderr}");
    let data = this_checkout().join("crates/vo-dataset/testdata/kitti");
    assert!(
        stdout.contains(&format!("sequence   kitti/06 ({})", data.display())),
        "{stdout}"
    );
}

#[test]
fn the_checkout_around_the_current_directory_wins_over_the_executables() {
    let tmp = tempfile::tempdir().unwrap();
    let fake = tmp.path().canonicalize().unwrap().join("fake-checkout");
    let data = fake.join("crates/vo-dataset/testdata/kitti");
    std::fs::create_dir_all(data.parent().unwrap()).unwrap();
    std::os::unix::fs::symlink(vo_dataset::testdata::carried_kitti_root(), &data).unwrap();
    std::fs::write(fake.join("Cargo.toml"), "[workspace]\nmembers = []\n").unwrap();
    // Run from a folder deep inside it, past a Cargo workspace without the data.
    let cwd = fake.join("other-workspace/sub");
    std::fs::create_dir_all(&cwd).unwrap();
    std::fs::write(fake.join("other-workspace/Cargo.toml"), "[workspace]\n").unwrap();
    let (code, stdout, stderr) = run_exe_in(
        std::path::Path::new(env!("CARGO_BIN_EXE_vobench")),
        &cwd,
        &["info"],
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains(&format!("sequence   kitti/06 ({})", data.display())),
        "{stdout}"
    );
}

#[test]
fn run_with_xfeat_tracks_and_missing_weights_exit_3_naming_setup() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("traj.txt");
    let (code, stdout, stderr) = run(&[
        "run",
        "--detector",
        "xfeat",
        "--last",
        "4",
        "--out",
        traj.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("xfeat detector, xfeat descriptor"),
        "{stdout}"
    );
    assert!(stdout.contains("frames     5 (0 lost"), "{stdout}");
    let poses = vo_dataset::Trajectory::read(&traj, None).unwrap();
    let z = poses.poses[4].translation.z;
    assert!((3.5..5.5).contains(&z), "{z}");

    let cfg = dir.path().join("odo.json");
    std::fs::write(
        &cfg,
        r#"{"detector_params": {"xfeat": {"weights": "/nonexistent/xfeat.pt"}}}"#,
    )
    .unwrap();
    let missing = dir.path().join("missing.txt");
    for detector in [["--detector", "xfeat"], ["--descriptor", "xfeat"]] {
        let (code, _, stderr) = run(&[
            "run",
            detector[0],
            detector[1],
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            missing.to_str().unwrap(),
        ]);
        assert_eq!(code, 3, "{stderr}");
        assert!(
            stderr.contains("/nonexistent/xfeat.pt") && stderr.contains("scripts/setup.sh"),
            "{stderr}"
        );
        assert!(!missing.exists());
    }
    std::fs::write(
        &cfg,
        r#"{"detector_params": {"xfeat": {"detection_threshold": 1.0}}}"#,
    )
    .unwrap();
    let (code, _, stderr) = run(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        missing.to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("detector_params.xfeat.detection_threshold"),
        "{stderr}"
    );
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a second reduced reproduce run, 10 s (the reduced run stays in the command)"]
fn reproduce_adds_xfeat_beside_the_papers_detectors_and_detectors_restricts() {
    let dir = tempfile::tempdir().unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = dir.path().join("xfeat.json");
    std::fs::write(
        &config,
        format!(
            r#"{{
  "name": "xfeat",
  "datasets": [
    {{ "name": "kitti", "kitti_root": "{}", "sequence": "06", "first": 0, "last": 3,
      "scenes": [ {{ "label": "straight road", "frames": [0] }} ] }}
  ],
  "detectors": [ {{ "detector": "fast" }}, {{ "detector": "xfeat" }} ],
  "resolutions": ["native"],
  "degradations": [ {{ "kind": "none" }}, {{ "kind": "blur", "sigma": 3.0 }} ],
  "experiments": [
    {{ "name": "scenes", "datasets": ["kitti"], "descriptors": ["orb", "brisk"], "degradations": ["original"] }},
    {{ "name": "resolution", "datasets": ["kitti"], "resolutions": ["640x480"], "degradations": ["original"] }},
    {{ "name": "degradations", "datasets": ["kitti"] }},
    {{ "name": "drift", "datasets": ["kitti"], "per_image": false, "vo": true }}
  ]
}}"#,
            kitti.display()
        ),
    )
    .unwrap();
    let reproduce = |out: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "reproduce",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    let label = "XFeat (not in the paper)";
    let out = dir.path().join("all");
    let (code, stdout, stderr) = reproduce(&out, &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let t2 = std::fs::read_to_string(out.join("tables/table2_left_keypoints.csv")).unwrap();
    let header: Vec<&str> = t2.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == label)
        .unwrap_or_else(|| panic!("{t2}"));
    let road = t2.lines().find(|l| l.starts_with("straight road")).unwrap();
    let count: f64 = road.split(',').nth(col).unwrap().parse().unwrap();
    assert_eq!(count, 4096.0, "XFeat's top_k on a KITTI frame: {road}");
    let drift = std::fs::read_to_string(out.join("tables/table_drift.csv")).unwrap();
    assert!(drift.contains(&format!("kitti / {label}")), "{drift}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains(label),
        "the report marks XFeat as beyond the paper"
    );

    // --detectors keeps the paper's detectors only; naming one the config lacks is bad input.
    let paper_only = dir.path().join("paper-only");
    let (code, stdout, stderr) = reproduce(&paper_only, &["--detectors", "fast"]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let t2 = std::fs::read_to_string(paper_only.join("tables/table2_left_keypoints.csv")).unwrap();
    assert!(!t2.contains("XFeat"), "{t2}");
    let records = std::fs::read_to_string(paper_only.join("sweep/records.jsonl")).unwrap();
    assert!(!records.contains("\"xfeat\""), "no XFeat job ran");
    let (code, _, stderr) = reproduce(&dir.path().join("bad"), &["--detectors", "orb"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("no detector orb"), "{stderr}");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): XFeat benchmarked and checked, 7 s (the timing check's own tests stay in the command)"]
fn bench_and_check_timings_measure_xfeat() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let (code, stdout, stderr) = run(&[
        "bench",
        "--detectors",
        "xfeat",
        "--frames",
        "2",
        "--repeats",
        "1",
        // Both files in the test's folder: without --out, bench.md would go to the
        // checkout's results/bench.
        "--out",
        dir.path().to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let bench: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rows = bench["detectors"].as_array().unwrap();
    assert!(!rows.is_empty());
    for row in rows {
        assert_eq!(row["detector"], "xfeat", "{row}");
        assert_eq!(row["descriptor"], "xfeat", "{row}");
    }
    let baseline = dir.path().join("timings.json");
    let common = [
        "check-timings",
        "--detectors",
        "xfeat",
        "--repeats",
        "3",
        "--frames",
        "2",
        "--max-spread",
        "100",
        "--baseline",
        baseline.to_str().unwrap(),
    ];
    write_timing_baseline(&common, &baseline, &["xfeat/detect"]);
    // A verdict, whichever: this machine's load may move a timing between the two runs.
    let (code, stdout, stderr) = run(&common);
    assert!(matches!(code, 0 | 1 | 5), "{stdout}{stderr}");
    assert!(
        stdout.lines().any(|l| l.starts_with("xfeat/detect")),
        "{stdout}"
    );
}
