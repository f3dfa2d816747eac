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
    let tmp = dir.join(format!(".{file_name}.tmp{}", unique_suffix()));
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

/// Bytes written by [`check_writable`]: a file system block, so a full disk fails the check.
const WRITE_PROBE_BYTES: usize = 4096;

/// Checks that files can be written in `dir` before the work that will write them starts: a
/// read-only folder or file system, a full disk, or missing permissions fail here, with the
/// folder named, instead of after hours of work. Writes, syncs and removes a probe file.
pub fn check_writable(dir: &Path) -> Result<(), DatasetError> {
    let probe = dir.join(format!(".vobench-write-probe.tmp{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&probe)?;
        f.write_all(&[0u8; WRITE_PROBE_BYTES])?;
        f.sync_all()
    })();
    let _ = std::fs::remove_file(&probe);
    result.map_err(|e| DatasetError::Io {
        path: dir.to_path_buf(),
        error: std::io::Error::new(e.kind(), format!("cannot write output here: {e}")),
    })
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
    fn missing_folder_is_an_error_naming_the_file() {
        let err = write_atomic(Path::new("/nonexistent-dir/x/out.txt"), b"x").unwrap_err();
        assert!(
            err.to_string().contains("/nonexistent-dir/x/out.txt"),
            "{err}"
        );
    }
}
