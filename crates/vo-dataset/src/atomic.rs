use std::io::Write;
use std::path::Path;

use crate::DatasetError;

/// Writes a file atomically: the bytes go to a temporary file in the same folder, which is
/// flushed to disk and then renamed over `path`. A reader (or a run killed midway) sees either
/// the old file or the complete new one, never a truncated file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let file_name = path
        .file_name()
        .ok_or_else(|| DatasetError::Invalid {
            path: path.to_path_buf(),
            message: "not a file path".into(),
        })?
        .to_string_lossy();
    let tmp = dir.join(format!(".{file_name}{TEMPORARY_MARKER}{}", unique_suffix()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(DatasetError::io(path, e));
    }
    Ok(())
}

/// A suffix no other writer uses at the same time: the process id alone is not enough on a
/// shared file system, where tasks on two hosts may have the same pid and write the same file
/// (a cluster sweep's `config.json`), nor between threads writing the same path.
fn unique_suffix() -> String {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    format!("{}-{nanos:09}-{n}", std::process::id())
}

/// What every temporary name this module makes holds, after a leading dot: a writer killed
/// between creating its temporary and renaming or removing it leaves one behind, and
/// [`remove_temporaries`] finds them by it.
const TEMPORARY_MARKER: &str = ".tmp";

/// Removes the temporaries that writers killed midway left in `dir` (a Slurm task cancelled
/// while it wrote a record, say) and returns how many. Call it only when no writer can still
/// be working in `dir`: a live writer's temporary would go too, and its rename would fail.
pub fn remove_temporaries(dir: &Path) -> Result<usize, DatasetError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DatasetError::io(dir, e))?;
    let mut removed = 0;
    for entry in entries {
        let entry = entry.map_err(|e| DatasetError::io(dir, e))?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') && name.contains(TEMPORARY_MARKER) {
            let path = entry.path();
            match std::fs::remove_file(&path) {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(DatasetError::io(&path, e)),
            }
        }
    }
    Ok(removed)
}

/// Bytes written by [`check_writable`]: a file system block, so a full disk fails the check.
const WRITE_PROBE_BYTES: usize = 4096;

/// Checks that files can be written in `dir` before the work that will write them starts: a
/// read-only folder or file system, a full disk, or missing permissions fail here, with the
/// folder named, instead of after hours of work. Writes and syncs a probe file: an unnamed one
/// (`O_TMPFILE`) where the file system has them, so a process killed during the check leaves
/// nothing behind; elsewhere a named one, removed after.
pub fn check_writable(dir: &Path) -> Result<(), DatasetError> {
    let probe_block = |mut f: std::fs::File| -> std::io::Result<()> {
        f.write_all(&[0u8; WRITE_PROBE_BYTES])?;
        f.sync_all()
    };
    let result = match open_unnamed(dir) {
        Some(Ok(f)) => probe_block(f),
        Some(Err(e)) => Err(e),
        None => {
            let probe = dir.join(format!(
                ".vobench-write-probe{TEMPORARY_MARKER}{}",
                unique_suffix()
            ));
            let result = std::fs::File::create(&probe).and_then(probe_block);
            let _ = std::fs::remove_file(&probe);
            result
        }
    };
    result.map_err(|e| DatasetError::Io {
        path: dir.to_path_buf(),
        error: std::io::Error::new(e.kind(), format!("cannot write output here: {e}")),
    })
}

/// An unnamed file in `dir`, or `None` where the file system (NFS, some FUSE mounts) or the
/// platform has no `O_TMPFILE`; a refusal for any other reason (read-only, no space, no
/// permission) is the check's answer.
#[cfg(target_os = "linux")]
fn open_unnamed(dir: &Path) -> Option<std::io::Result<std::fs::File>> {
    use std::os::unix::fs::OpenOptionsExt;
    match std::fs::OpenOptions::new()
        .write(true)
        .mode(0o600)
        .custom_flags(libc::O_TMPFILE)
        .open(dir)
    {
        Ok(f) => Some(Ok(f)),
        Err(e)
            if matches!(
                e.raw_os_error(),
                Some(libc::EOPNOTSUPP) | Some(libc::EISDIR) | Some(libc::EINVAL)
            ) =>
        {
            None
        }
        Err(e) => Some(Err(e)),
    }
}

#[cfg(not(target_os = "linux"))]
fn open_unnamed(_dir: &Path) -> Option<std::io::Result<std::fs::File>> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_whole_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        write_atomic(&path, b"first version, longer").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn writable_folder_passes_and_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        check_writable(dir.path()).unwrap();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let err = check_writable(&dir.path().join("missing"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("missing") && err.contains("cannot write output here"),
            "{err}"
        );
    }

    #[test]
    fn temporaries_of_killed_writers_are_removed_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        write_atomic(&dir.path().join("kept.json"), b"{}").unwrap();
        std::fs::write(dir.path().join(".hidden-but-not-ours"), b"x").unwrap();
        // What a writer killed before its rename, and the named probe, leave.
        std::fs::write(dir.path().join(".kept.json.tmp123-000000001-0"), b"{").unwrap();
        std::fs::write(dir.path().join(".vobench-write-probe.tmp77"), b"").unwrap();
        assert_eq!(remove_temporaries(dir.path()).unwrap(), 2);
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, [".hidden-but-not-ours", "kept.json"]);
        assert!(remove_temporaries(&dir.path().join("missing")).is_err());
    }

    #[test]
    fn missing_folder_is_an_error_naming_the_file() {
        let err = write_atomic(Path::new("/nonexistent-dir/x/out.txt"), b"x").unwrap_err();
        assert!(
            err.to_string().contains("/nonexistent-dir/x/out.txt"),
            "{err}"
        );
    }
}
