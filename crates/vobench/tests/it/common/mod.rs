//! What several of vobench's integration tests share.

use std::path::{Path, PathBuf};

/// The `vobench` binary, without Slurm's array variables: a test run inside a Slurm job must not
/// take them for a shard.
pub fn vobench() -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_vobench"));
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
    ] {
        c.env_remove(v);
    }
    c
}

/// A reduced paper study: `detectors`, frames 0–2 of the KITTI excerpt at `kitti_root` (two
/// scenes, one resize, one degradation, a 3-frame drift run) and a `synthetic_frames`-frame
/// `turn` route, both also in 3-frame windows with two trials each (the comparison's units):
/// the whole reproduce pipeline in seconds. Written as `dir/reduced.json`; a
/// relative `kitti_root` is read relative to `dir`.
pub fn reduced_paper_config(
    dir: &Path,
    kitti_root: &str,
    detectors: &[&str],
    synthetic_frames: usize,
) -> PathBuf {
    let detectors: Vec<_> = detectors
        .iter()
        .map(|d| serde_json::json!({ "detector": d }))
        .collect();
    let text = serde_json::json!({
        "name": "reduced",
        "datasets": [
            { "name": "kitti", "kitti_root": kitti_root, "sequence": "06", "first": 0, "last": 2,
              "scenes": [{ "label": "straight road", "frames": [0] }, { "label": "houses", "frames": [2] }] },
            { "name": "synthetic", "kitti_root": format!("cache/synthetic-turn-{synthetic_frames}"),
              "sequence": "00", "synthetic": { "route": "turn", "frames": synthetic_frames } }
        ],
        "detectors": detectors,
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }, { "kind": "salt_pepper" }],
        "experiments": [
            { "name": "scenes", "datasets": ["kitti"], "descriptors": ["orb", "brisk"], "degradations": ["original"] },
            { "name": "resolution", "datasets": ["kitti"], "scenes": ["straight road"], "resolutions": ["640x480"], "degradations": ["original"] },
            { "name": "degradations", "datasets": ["kitti"], "scenes": ["straight road"] },
            { "name": "drift", "datasets": ["synthetic", "kitti"], "per_image": false, "vo": true },
            { "name": "units", "datasets": ["synthetic", "kitti"], "per_image": false, "vo": true,
              "windows": { "length_frames": 3 }, "trials": 2 }
        ]
    });
    let path = dir.join("reduced.json");
    std::fs::write(&path, serde_json::to_string_pretty(&text).unwrap()).unwrap();
    path
}

/// A small study on the carried frames 0–8 in three 3-frame windows, two trials each: FAST and
/// GFTT at their configured parameters, FAST under one motion blur level, GFTT at a second
/// max_corners. Runs it with `vobench sweep` into `dir/run` and returns that folder.
pub fn small_study(dir: &std::path::Path) -> std::path::PathBuf {
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = serde_json::json!({
        "name": "small-study",
        "datasets": [{ "name": "kitti06", "kitti_root": kitti.to_string_lossy(), "sequence": "06",
                       "first": 0, "last": 8 }],
        "detectors": [{ "detector": "fast" }, { "detector": "gftt" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"] },
        "experiments": [
            { "name": "which", "per_image": false, "vo": true,
              "windows": { "length_frames": 3 }, "trials": 2 },
            { "name": "dose", "per_image": false, "vo": true, "detectors": ["fast"],
              "windows": { "length_frames": 3 }, "trials": 2,
              "dose_response": [{ "kind": "motion_blur", "levels": [9] }] },
            { "name": "grid", "per_image": false, "vo": true, "detectors": ["gftt"],
              "windows": { "length_frames": 3 },
              "grids": { "gftt": { "max_corners": [300] } } }
        ]
    });
    let path = dir.join("small-study.json");
    std::fs::write(&path, config.to_string()).unwrap();
    let out = dir.join("run");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_vobench"))
        .args(["sweep", path.to_str().unwrap(), "--jobs", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    out
}
