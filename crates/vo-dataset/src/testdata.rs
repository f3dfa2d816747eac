//! Paths of the real data the project carries and of the shared data beside the checkout.

use std::path::PathBuf;

/// The KITTI 06 excerpt committed with the project (frames 0–10): a KITTI root folder.
pub fn carried_kitti_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("testdata/kitti")
}

/// The sequence number of the carried excerpt.
pub const CARRIED_KITTI_SEQUENCE: &str = "06";

/// `../shared/data` beside the project checkout, when it is there (tests read it if present).
pub fn shared_data_dir() -> Option<PathBuf> {
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = workspace.join("../shared/data");
    dir.is_dir().then(|| dir.canonicalize().unwrap_or(dir))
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
