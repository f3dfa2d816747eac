//! `vobench run --viz` and `vobench mono --viz` on the carried KITTI 06 excerpt: one picture a
//! frame with the expected content, an MP4 of them with ffmpeg, the same trajectory and records
//! as without drawing, and clear errors.

use std::path::{Path, PathBuf};
use std::process::Command;

use vo_plot::style::{BLUISH_GREEN, SKY_BLUE, VERMILLION};

/// Frames 0–4 of the excerpt: enough to track, quick to draw.
const LAST_FRAME: &str = "4";
const FRAMES: usize = 5;
/// The monocular pipeline bootstraps on frames 0 and 6: frames 0–8 track two frames after.
const MONO_LAST_FRAME: &str = "8";
const MONO_FRAMES: usize = 9;
/// The picture of a 1226×370 KITTI frame: title band, image, legend row, charts row.
const PICTURE_SIZE: (u32, u32) = (1226, 60 + 370 + 36 + 480);

fn run(args: &[&str]) -> (i32, String, String) {
    run_with(Command::new(env!("CARGO_BIN_EXE_vobench")).args(args))
}

fn run_with(command: &mut Command) -> (i32, String, String) {
    let out = command.output().expect("vobench runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The stats JSON without what varies from run to run (timings, memory).
fn records_without_timings(path: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(map) => {
                map.retain(|k, _| k != "timings" && k != "peak_memory_mb" && !k.ends_with("_ms"));
                map.values_mut().for_each(strip);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    strip(&mut v);
    v
}

/// Decoded 8-bit RGB pixels and size of a PNG.
fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn count_colour(rgb: &[u8], colour: [u8; 3]) -> usize {
    rgb.chunks_exact(3).filter(|p| *p == colour).count()
}

/// The rows of the picture that hold the 370-row image (below the 60-row title band; the
/// legend's samples below it are in the same colours).
fn image_band(rgb: &[u8], width: u32) -> &[u8] {
    let row = 3 * width as usize;
    &rgb[60 * row..(60 + 370) * row]
}

/// The pictures in `dir`, sorted.
fn pictures(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    files.sort();
    files
}

/// Runs `command` (run or mono) with `extra` into `dir/name.{txt,json}`.
fn run_into(command: &str, dir: &Path, name: &str, extra: &[&str]) -> (String, PathBuf, PathBuf) {
    let traj = dir.join(format!("{name}.txt"));
    let stats = dir.join(format!("{name}.json"));
    let mut args = vec![
        command,
        "--last",
        if command == "mono" {
            MONO_LAST_FRAME
        } else {
            LAST_FRAME
        },
        "--out",
        traj.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let (code, stdout, stderr) = run(&args);
    assert_eq!(code, 0, "{command} {extra:?}: {stderr}");
    (stdout, traj, stats)
}

#[test]
fn run_viz_draws_each_frame_by_state_and_changes_no_figure() {
    let dir = tempfile::tempdir().unwrap();
    let viz = dir.path().join("viz");
    let (_, plain_traj, plain_stats) = run_into("run", dir.path(), "plain", &["--detector", "orb"]);
    let (stdout, viz_traj, viz_stats) = run_into(
        "run",
        dir.path(),
        "drawn",
        &["--detector", "orb", "--viz", viz.to_str().unwrap()],
    );
    assert!(stdout.contains(&format!("({FRAMES} pictures)")), "{stdout}");
    // Drawing changes no measured figure.
    assert_eq!(
        std::fs::read(&plain_traj).unwrap(),
        std::fs::read(&viz_traj).unwrap()
    );
    assert_eq!(
        records_without_timings(&plain_stats),
        records_without_timings(&viz_stats)
    );
    let files = pictures(&viz);
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let expected: Vec<String> = (0..FRAMES).map(|f| format!("frame_{f:06}.png")).collect();
    assert_eq!(names, expected);
    let orb_line = vo_plot::detector_style("orb").colour;
    for (frame, path) in files.iter().enumerate() {
        let (w, h, rgb) = decode(path);
        assert_eq!((w, h), PICTURE_SIZE, "{}", path.display());
        // Not blank: the image's grays and the chart's lines.
        let distinct: std::collections::HashSet<&[u8]> = rgb.chunks_exact(3).collect();
        assert!(
            distinct.len() > 200,
            "frame {frame}: {} colours",
            distinct.len()
        );
        assert!(
            count_colour(&rgb, [0, 0, 0]) > 100,
            "frame {frame}: the ground truth"
        );
        assert!(
            count_colour(&rgb, orb_line) > 100,
            "frame {frame}: ORB's trajectory"
        );
        // Stereo matches on every frame; temporal inliers from the second frame on (the first
        // has nothing to track from), outnumbering the outliers.
        assert!(
            count_colour(image_band(&rgb, w), SKY_BLUE) > 1000,
            "frame {frame}: stereo matches"
        );
        let inliers = count_colour(image_band(&rgb, w), BLUISH_GREEN);
        let outliers = count_colour(image_band(&rgb, w), VERMILLION);
        if frame == 0 {
            assert_eq!(inliers, 0, "frame 0 has no temporal inliers");
        } else {
            assert!(
                inliers > 1000 && inliers > 5 * outliers,
                "frame {frame}: {inliers} vs {outliers}"
            );
        }
    }
}

#[test]
fn viz_video_has_one_frame_per_picture() {
    if Command::new("ffprobe").arg("-version").output().is_err()
        || Command::new("ffmpeg").arg("-version").output().is_err()
    {
        eprintln!(
            "NOTE: ffmpeg/ffprobe not on PATH (scripts/ffmpeg-local.sh install): the --viz-video \
             test checked NOTHING"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let viz = dir.path().join("viz");
    let (stdout, _, _) = run_into(
        "run",
        dir.path(),
        "video",
        &[
            "--detector",
            "fast",
            "--viz",
            viz.to_str().unwrap(),
            "--viz-video",
        ],
    );
    let video = viz.join("viz.mp4");
    assert!(stdout.contains("viz.mp4"), "{stdout}");
    assert!(std::fs::metadata(&video).unwrap().len() > 10_000);
    let probe = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=nb_read_frames,codec_name"])
        .args(["-of", "default=noprint_wrappers=1"])
        .arg(&video)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&probe.stdout);
    assert!(text.contains("codec_name=h264"), "{text}");
    assert!(text.contains(&format!("nb_read_frames={FRAMES}")), "{text}");
    // No partial file is left beside it.
    let left: Vec<_> = std::fs::read_dir(&viz)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): the monocular pipeline drawn, 7 s (the stereo drawing stays in the command)"]
fn mono_viz_draws_landmarks_and_changes_no_figure() {
    let dir = tempfile::tempdir().unwrap();
    let viz = dir.path().join("viz");
    let (_, plain_traj, plain_stats) = run_into("mono", dir.path(), "plain", &[]);
    let (stdout, viz_traj, viz_stats) = run_into(
        "mono",
        dir.path(),
        "drawn",
        &["--viz", viz.to_str().unwrap()],
    );
    assert!(
        stdout.contains(&format!("({MONO_FRAMES} pictures)")),
        "{stdout}"
    );
    assert_eq!(
        std::fs::read(&plain_traj).unwrap(),
        std::fs::read(&viz_traj).unwrap()
    );
    assert_eq!(
        records_without_timings(&plain_stats),
        records_without_timings(&viz_stats)
    );
    let files = pictures(&viz);
    assert_eq!(files.len(), MONO_FRAMES);
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&viz_stats).unwrap()).unwrap();
    for (path, record) in files.iter().zip(stats["frames"].as_array().unwrap()) {
        let (w, h, rgb) = decode(path);
        assert_eq!((w, h), PICTURE_SIZE, "{}", path.display());
        // Tracked landmarks are drawn green on the frames that have them.
        let tracked =
            record["landmarks"].as_u64().unwrap() - record["new_landmarks"].as_u64().unwrap();
        let green = count_colour(image_band(&rgb, w), BLUISH_GREEN);
        assert_eq!(
            tracked > 0,
            green > 0,
            "{}: {tracked} landmarks, {green} px",
            path.display()
        );
    }
    assert!(
        stats["frames"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r["landmarks"].as_u64() > Some(0)),
        "the excerpt bootstraps within {MONO_FRAMES} frames"
    );
}

#[test]
fn viz_errors_name_the_folder_and_ffmpeg() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let traj = dir.path().join("t.txt");
    let (code, _, stderr) = run(&[
        "run",
        "--last",
        "1",
        "--out",
        traj.to_str().unwrap(),
        "--viz",
        file.to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("--viz") && stderr.contains(file.to_str().unwrap()),
        "{stderr}"
    );
    // Without ffmpeg, --viz-video stops before the run, naming the program and its package.
    let empty = tempfile::tempdir().unwrap();
    let (code, _, stderr) = run_with(
        Command::new(env!("CARGO_BIN_EXE_vobench"))
            .env("PATH", empty.path())
            .args(["mono", "--last", "1", "--out", traj.to_str().unwrap()])
            .args([
                "--viz",
                dir.path().join("v").to_str().unwrap(),
                "--viz-video",
            ]),
    );
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("needs ffmpeg") && stderr.contains("apt-get install ffmpeg"),
        "{stderr}"
    );
    assert!(!traj.exists(), "the run did not start");
    // --viz-video alone is a usage error.
    let (code, _, _) = run(&["run", "--out", traj.to_str().unwrap(), "--viz-video"]);
    assert_eq!(code, 2);
}
