//! Paths of the real data the project carries and of the shared data beside the checkout.

use std::path::PathBuf;

/// The KITTI 06 excerpt committed with the project (frames 0–10): a KITTI root folder.
///
/// For tests: the path is this checkout's, fixed at compile time. The `vobench` binary finds
/// the excerpt at run time instead (its `workspace` module), so it works from another checkout.
pub fn carried_kitti_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("testdata/kitti")
}

/// The sequence number of the carried excerpt.
pub const CARRIED_KITTI_SEQUENCE: &str = "06";

/// The EuRoC V1_01_easy excerpt committed with the project (its first 4 stereo pairs): the
/// folder holding `mav0/`.
pub fn carried_euroc_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("testdata/euroc/V1_01_easy-standing")
}

/// The Kalibr `camchain.yaml` written for the carried EuRoC frames (the same rig).
pub fn carried_kalibr_camchain() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("testdata/euroc/kalibr-camchain.yaml")
}

/// The 95-pair EuRoC excerpt of `../shared/data`, when it is there.
pub fn shared_euroc_dir() -> Option<PathBuf> {
    let dir = shared_data_dir()?.join("euroc/V1_01_easy-standing");
    dir.is_dir().then_some(dir)
}

/// `../shared/data` beside the project checkout, when it is there (tests read it if present).
pub fn shared_data_dir() -> Option<PathBuf> {
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = workspace.join("../shared/data");
    dir.is_dir().then(|| dir.canonicalize().unwrap_or(dir))
}

/// Camera 2's offset from camera 0 in KITTI's setup (about 6 cm to the left), for test copies
/// that present camera 0's images as camera 2's.
pub const CAMERA_2_OFFSET_X_M: f64 = -0.06;

/// Writes into `to` (a KITTI root) the carried excerpt as a left-only download (the VAMR
/// course's KITTI): `image_0`, a `calib.txt` with its `P0:` line alone, the poses; no `image_1`.
pub fn copy_left_only(to: &std::path::Path) -> std::io::Result<()> {
    copy_one_camera(to, 0, |p0| Ok(format!("P0:{p0}")))
}

/// Writes into `to` the carried excerpt as a camera-2 download: camera 0's images as `image_2`
/// and a `calib.txt` with a `P2:` line alone (P0's intrinsics, as the images are camera 0's,
/// and camera 2's offset [`CAMERA_2_OFFSET_X_M`]: `P2[0][3] = −fx · offset`).
pub fn copy_as_camera_2(to: &std::path::Path) -> std::io::Result<()> {
    copy_one_camera(to, 2, |p0| {
        let mut values: Vec<f64> = p0
            .split_whitespace()
            .map(|v| v.parse().map_err(std::io::Error::other))
            .collect::<std::io::Result<_>>()?;
        if values.len() != 12 {
            return Err(std::io::Error::other("the carried P0 is not 12 numbers"));
        }
        values[3] = -values[0] * CAMERA_2_OFFSET_X_M;
        let text: Vec<String> = values.iter().map(|v| format!("{v:e}")).collect();
        Ok(format!("P2: {}", text.join(" ")))
    })
}

fn copy_one_camera(
    to: &std::path::Path,
    camera: usize,
    calib_line: impl Fn(&str) -> std::io::Result<String>,
) -> std::io::Result<()> {
    let from = carried_kitti_root();
    let seq = std::path::Path::new("sequences").join(CARRIED_KITTI_SEQUENCE);
    copy_tree(
        &from.join(&seq).join("image_0"),
        &to.join(&seq).join(format!("image_{camera}")),
    )?;
    copy_tree(&from.join("poses"), &to.join("poses"))?;
    let calib = std::fs::read_to_string(from.join(&seq).join("calib.txt"))?;
    let p0 = calib
        .lines()
        .find_map(|l| l.strip_prefix("P0:"))
        .ok_or_else(|| std::io::Error::other("the carried calib.txt has no P0 line"))?;
    std::fs::write(to.join(&seq).join("calib.txt"), calib_line(p0)? + "\n")
}

/// Copies a folder tree (for tests that damage a copy of the carried data).
pub fn copy_tree(from: &std::path::Path, to: &std::path::Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let target = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            copy_tree(&entry.path(), &target)?;
        } else {
            std::fs::copy(entry.path(), &target)?;
        }
    }
    Ok(())
}
