//! The `vobench` binary end to end: subcommands, exit codes, messages.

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
    for sub in ["info", "convert", "synth"] {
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
