//! The summary of a run: its records' numeric fields averaged per group (type, dataset,
//! scene, detector, descriptor, resolution, degradation), as JSON and CSV, and which fields are
//! timings (they differ between any two runs).

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use crate::record::Record;

/// Means of one group of records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// type, dataset, scene ("*" = all scenes), detector, descriptor, resolution, degradation.
    pub key: BTreeMap<String, String>,
    /// Records in the group.
    pub count: usize,
    /// Mean of every numeric field over the group's records that have it (nested fields as
    /// `accuracy.ape_se3_rmse_m`).
    pub means: BTreeMap<String, f64>,
}

/// Group means of a run's records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The run's name.
    pub run: String,
    /// Records summarised.
    pub records: usize,
    /// The groups, in key order.
    pub groups: Vec<Group>,
}

/// Fields that hold timings or resource use: they differ between runs. Every memory figure
/// is in MB (`peak_memory_mb`, `isolated_memory.increment_mb`, …).
pub fn is_timing_field(name: &str) -> bool {
    name.ends_with("_ms") || name.ends_with("cpu_percent") || name.ends_with("_mb")
}

fn numeric_fields(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, f64)>) {
    match v {
        serde_json::Value::Number(n) => {
            if let Some(x) = n.as_f64() {
                out.push((prefix.to_string(), x));
            }
        }
        serde_json::Value::Object(map) => {
            for (k, v) in map {
                let name = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                numeric_fields(&name, v, out);
            }
        }
        _ => {}
    }
}

/// A group's key columns as (column, value) pairs.
type GroupKey = Vec<(String, String)>;
/// Per-field running (sum, count), for a group's means.
type FieldSums = BTreeMap<String, (f64, usize)>;

/// Aggregates records (in the given order) into group means.
pub fn summarize(run: &str, records: &[&Record]) -> Summary {
    let mut groups: BTreeMap<GroupKey, (usize, FieldSums)> = BTreeMap::new();
    for r in records {
        let (keys, measurement) = match r {
            Record::Image {
                job, measurement, ..
            } => {
                let base = |scene: &str| {
                    vec![
                        ("type".to_string(), "image".to_string()),
                        ("dataset".into(), job.dataset.clone()),
                        ("scene".into(), scene.to_string()),
                        ("detector".into(), job.detector.to_string()),
                        ("descriptor".into(), job.descriptor.to_string()),
                        ("resolution".into(), job.resolution.label()),
                        ("degradation".into(), job.degradation.clone()),
                    ]
                };
                (
                    vec![base(&job.scene), base("*")],
                    serde_json::to_value(measurement).unwrap_or_default(),
                )
            }
            Record::Vo {
                job, measurement, ..
            } => (
                vec![vec![
                    ("type".to_string(), "vo".to_string()),
                    ("dataset".into(), job.dataset.clone()),
                    ("scene".into(), "*".into()),
                    ("detector".into(), job.detector.to_string()),
                    ("descriptor".into(), job.descriptor.to_string()),
                    ("resolution".into(), job.resolution.label()),
                    ("degradation".into(), "original".into()),
                ]],
                serde_json::to_value(measurement).unwrap_or_default(),
            ),
        };
        let mut fields = Vec::new();
        numeric_fields("", &measurement, &mut fields);
        let mut seen_keys = BTreeSet::new();
        for key in keys {
            if !seen_keys.insert(key.clone()) {
                continue;
            }
            let g = groups.entry(key).or_default();
            g.0 += 1;
            for (name, x) in &fields {
                let e = g.1.entry(name.clone()).or_insert((0.0, 0));
                e.0 += x;
                e.1 += 1;
            }
        }
    }
    Summary {
        run: run.to_string(),
        records: records.len(),
        groups: groups
            .into_iter()
            .map(|(key, (count, sums))| Group {
                key: key.into_iter().collect(),
                count,
                means: sums
                    .into_iter()
                    .map(|(k, (s, n))| (k, s / n as f64))
                    .collect(),
            })
            .collect(),
    }
}

const KEY_COLUMNS: [&str; 7] = [
    "type",
    "dataset",
    "scene",
    "detector",
    "descriptor",
    "resolution",
    "degradation",
];

/// The summary as CSV: the key columns, the count, then one column per mean.
pub fn summary_csv(summary: &Summary) -> String {
    let fields: BTreeSet<&String> = summary.groups.iter().flat_map(|g| g.means.keys()).collect();
    let quote = |s: &str| {
        if s.contains([',', '"', '\n']) {
            format!("\"{}\"", s.replace('"', "\"\""))
        } else {
            s.to_string()
        }
    };
    let mut out = String::new();
    let mut header: Vec<String> = KEY_COLUMNS.iter().map(|s| s.to_string()).collect();
    header.push("count".into());
    header.extend(fields.iter().map(|s| s.to_string()));
    out.push_str(&header.join(","));
    out.push('\n');
    for g in &summary.groups {
        let mut row: Vec<String> = KEY_COLUMNS
            .iter()
            .map(|k| quote(g.key.get(*k).map(String::as_str).unwrap_or("")))
            .collect();
        row.push(g.count.to_string());
        for f in &fields {
            row.push(g.means.get(*f).map(|v| format!("{v}")).unwrap_or_default());
        }
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// The summary with the timing fields removed: what a resumed run must reproduce exactly.
pub fn without_timings(summary: &Summary) -> Summary {
    let mut s = summary.clone();
    for g in &mut s.groups {
        g.means.retain(|k, _| !is_timing_field(k));
    }
    s
}
