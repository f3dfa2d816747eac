//! The project checkout that holds the commands' defaults (the carried KITTI excerpt, the
//! committed timing baseline, the results folders), found at run time. A path fixed at compile
//! time made a binary built in one checkout read another checkout's files, and left a
//! `cargo install`ed binary without defaults.
//!
//! The checkout is the first folder, walking up, that holds a `Cargo.toml` with a
//! `[workspace]` table and the carried excerpt: first from the current directory, then from the
//! executable's folder (so `target/release/vobench` run from anywhere finds its own checkout).
//! The current directory's checkout wins.

use std::path::{Path, PathBuf};

use crate::exit::bad_input;

/// The carried KITTI 06 excerpt, relative to the checkout (a KITTI root).
pub const CARRIED_KITTI: &str = "crates/vo-dataset/testdata/kitti";

/// The checkout around the current directory, else around the executable.
pub fn find() -> Option<PathBuf> {
    let cwd = std::env::current_dir().ok();
    let exe = std::env::current_exe().ok();
    find_from(cwd.as_deref(), exe.as_deref())
}

fn find_from(cwd: Option<&Path>, exe: Option<&Path>) -> Option<PathBuf> {
    [cwd, exe.and_then(Path::parent)]
        .into_iter()
        .flatten()
        .find_map(|start| start.ancestors().find(|dir| is_checkout(dir)))
        .map(Path::to_path_buf)
}

/// Both marks, since either alone also fits other folders: any Cargo workspace, or a copy of
/// the test data.
fn is_checkout(dir: &Path) -> bool {
    dir.join(CARRIED_KITTI).is_dir()
        && std::fs::read_to_string(dir.join("Cargo.toml"))
            .is_ok_and(|text| text.lines().any(|line| line.trim() == "[workspace]"))
}

/// The default `what` (e.g. "output folder"), `relative` in the checkout; without a checkout, a
/// bad-input error naming the option that replaces the default (`option`, e.g. `--out DIR`).
pub fn path_in_checkout(relative: &Path, what: &str, option: &str) -> anyhow::Result<PathBuf> {
    match find() {
        Some(root) => Ok(root.join(relative)),
        None => Err(bad_input(anyhow::anyhow!(
            "no default {what}: it is {} in a vobench checkout, and there is none around the \
             current directory ({}) or the executable ({}); pass {option}",
            relative.display(),
            shown(std::env::current_dir()),
            shown(std::env::current_exe()),
        ))),
    }
}

/// An output folder: `given`, else `relative` in the checkout (named `--out DIR` when there is
/// none).
pub fn output_dir(given: Option<&PathBuf>, relative: &Path) -> anyhow::Result<PathBuf> {
    match given {
        Some(dir) => Ok(dir.clone()),
        None => path_in_checkout(relative, "output folder", "--out DIR"),
    }
}

/// The carried KITTI excerpt, the data of every command run without `--kitti`.
pub fn carried_kitti_root() -> anyhow::Result<PathBuf> {
    path_in_checkout(
        Path::new(CARRIED_KITTI),
        "data (the carried KITTI excerpt)",
        "--kitti ROOT",
    )
}

fn shown(path: std::io::Result<PathBuf>) -> String {
    path.map_or_else(|e| format!("unknown: {e}"), |p| p.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake checkout: the two marks, the excerpt an empty folder.
    fn checkout(dir: &Path) {
        std::fs::create_dir_all(dir.join(CARRIED_KITTI)).unwrap();
        std::fs::write(dir.join("Cargo.toml"), "[workspace]\nmembers = []\n").unwrap();
    }

    #[test]
    fn the_current_directory_wins_over_the_executable() {
        let tmp = tempfile::tempdir().unwrap();
        let (here, there) = (tmp.path().join("here"), tmp.path().join("there"));
        checkout(&here);
        checkout(&there);
        let cwd = here.join("crates/vobench");
        let exe = there.join("target/release/vobench");
        std::fs::create_dir_all(&cwd).unwrap();
        assert_eq!(find_from(Some(&cwd), Some(&exe)), Some(here.clone()));
        // Outside any checkout, the executable's is used.
        assert_eq!(find_from(Some(tmp.path()), Some(&exe)), Some(there));
        assert_eq!(
            find_from(None, Some(&exe)),
            find_from(Some(tmp.path()), Some(&exe))
        );
        assert_eq!(find_from(Some(tmp.path()), None), None);
    }

    #[test]
    fn a_folder_needs_both_marks() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        // A member crate's Cargo.toml has no [workspace]; the test data alone is no checkout.
        std::fs::create_dir_all(root.join(CARRIED_KITTI)).unwrap();
        std::fs::write(root.join("Cargo.toml"), "[package]\nname = \"x\"\n").unwrap();
        assert_eq!(find_from(Some(root), None), None);
        // Another Cargo workspace without the excerpt is not this project.
        let other = root.join("other");
        std::fs::create_dir_all(&other).unwrap();
        std::fs::write(other.join("Cargo.toml"), "[workspace]\n").unwrap();
        assert_eq!(find_from(Some(&other), None), None);
        std::fs::write(root.join("Cargo.toml"), "[workspace]\nmembers = []\n").unwrap();
        assert_eq!(find_from(Some(&other), None), Some(root.to_path_buf()));
    }
}
