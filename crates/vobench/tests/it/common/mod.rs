//! What several of vobench's integration tests share.

use std::path::{Path, PathBuf};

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
