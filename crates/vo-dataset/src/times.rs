use std::path::Path;

use crate::DatasetError;

/// Reads a KITTI `times.txt`: one timestamp in seconds per line, non-decreasing.
pub fn read_times(path: &Path) -> Result<Vec<f64>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    parse_times(&text, path)
}

/// Parses `times.txt` text; `path` only names the source in errors.
pub fn parse_times(text: &str, path: &Path) -> Result<Vec<f64>, DatasetError> {
    let mut times = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let trimmed = line.trim();
        if trimmed.is_empty() {
            continue;
        }
        let t: f64 = trimmed.parse().map_err(|_| {
            DatasetError::parse(path, line_no, format!("not a number: {trimmed:?}"))
        })?;
        if !t.is_finite() {
            return Err(DatasetError::parse(path, line_no, "non-finite timestamp"));
        }
        if let Some(&prev) = times.last() {
            if t < prev {
                return Err(DatasetError::parse(
                    path,
                    line_no,
                    format!("timestamp {t} is before the previous one ({prev})"),
                ));
            }
        }
        times.push(t);
    }
    Ok(times)
}
