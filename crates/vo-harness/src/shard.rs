//! Splitting a sweep's plan into shards for a cluster: a cost model, a balanced deterministic
//! assignment, and the shard spec (`K/N`, or Slurm's array variables).
//!
//! Every task of a cluster run computes the same assignment on its own from the same plan and
//! the same cost model, so no coordinator is needed: the plan is deterministic (fixed order,
//! content-hash ids) and the assignment below depends only on the costs and the plan order.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vo_config::DetectorKind;

use crate::job::PlannedJob;
pub use crate::job::{cost_key, cost_key_name, CostKey};
use crate::memory::MemoryModel;
use crate::record::Record;

/// A shard of a plan: `index` in `0..count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardSpec {
    /// This shard's number, from 0.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

/// Why a shard (`K/N`) cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardSpecError {
    /// Not of the form `K/N`.
    #[error("shard {text:?}: expected K/N with 0 ≤ K < N, for example 0/4")]
    Syntax {
        /// The text given.
        text: String,
    },
    /// The index is not below the count.
    #[error(
        "shard {index}/{count}: the index must be below the count (shards are numbered from 0)"
    )]
    IndexOutOfRange {
        /// The shard index.
        index: usize,
        /// The shard count.
        count: usize,
    },
    /// The shard count is 0.
    #[error("shard {text:?}: the shard count must be at least 1")]
    ZeroCount {
        /// The text given.
        text: String,
    },
    /// A Slurm job-array variable is not a whole number.
    #[error("{variable}={value:?} is not a whole number (from Slurm's job array environment)")]
    Environment {
        /// The environment variable.
        variable: &'static str,
        /// Its value.
        value: String,
    },
}

impl std::str::FromStr for ShardSpec {
    type Err = ShardSpecError;
    fn from_str(text: &str) -> Result<Self, ShardSpecError> {
        let syntax = || ShardSpecError::Syntax {
            text: text.to_string(),
        };
        let (k, n) = text.split_once('/').ok_or_else(syntax)?;
        let index: usize = k.trim().parse().map_err(|_| syntax())?;
        let count: usize = n.trim().parse().map_err(|_| syntax())?;
        ShardSpec::new(index, count).map_err(|e| match e {
            ShardSpecError::ZeroCount { .. } => ShardSpecError::ZeroCount {
                text: text.to_string(),
            },
            e => e,
        })
    }
}

impl std::fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl ShardSpec {
    /// Shard `index` of `count`; an error when the count is 0 or the index not below it.
    pub fn new(index: usize, count: usize) -> Result<Self, ShardSpecError> {
        if count == 0 {
            return Err(ShardSpecError::ZeroCount {
                text: format!("{index}/{count}"),
            });
        }
        if index >= count {
            return Err(ShardSpecError::IndexOutOfRange { index, count });
        }
        Ok(Self { index, count })
    }

    /// The shard of a Slurm array task: `SLURM_ARRAY_TASK_ID` (minus `SLURM_ARRAY_TASK_MIN`,
    /// so `--array=1-4` works too) of `SLURM_ARRAY_TASK_COUNT`. `None` outside an array job.
    pub fn from_slurm_env() -> Result<Option<Self>, ShardSpecError> {
        Self::from_vars(|name| std::env::var(name).ok())
    }

    /// [`Self::from_slurm_env`] with the variables from `var`.
    pub fn from_vars(var: impl Fn(&str) -> Option<String>) -> Result<Option<Self>, ShardSpecError> {
        let number = |variable: &'static str| -> Result<Option<usize>, ShardSpecError> {
            match var(variable) {
                None => Ok(None),
                Some(value) => value
                    .trim()
                    .parse()
                    .map(Some)
                    .map_err(|_| ShardSpecError::Environment { variable, value }),
            }
        };
        let (Some(id), Some(count)) = (
            number("SLURM_ARRAY_TASK_ID")?,
            number("SLURM_ARRAY_TASK_COUNT")?,
        ) else {
            return Ok(None);
        };
        let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let index = id
            .checked_sub(min)
            .ok_or(ShardSpecError::IndexOutOfRange { index: id, count })?;
        Self::new(index, count).map(Some)
    }
}

/// Predicted seconds of a job: `overhead_s + per_megapixel_frame_s × frames × megapixels`,
/// per job kind and detector. Detection and description dominate and grow with the pixel
/// count; a VO run costs its frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CostModel {
    /// Seconds per frame and megapixel (a stereo pair per frame).
    pub per_megapixel_frame_s: BTreeMap<String, f64>,
    /// Seconds a job costs besides its frames (reading the images, starting).
    pub overhead_s: f64,
    /// Per detector, the share of a VO frame's time that is its extraction (detection,
    /// description, stereo matching): what a job reading another's extractions saves.
    #[serde(default)]
    pub extraction_share: BTreeMap<String, f64>,
    /// Each job's predicted peak memory.
    #[serde(default = "MemoryModel::built_in")]
    pub memory: MemoryModel,
    /// Where the figures come from.
    pub source: String,
}

/// Built-in seconds per frame and megapixel, by job kind and detector: the medians of the
/// wall times in `results/cluster/paper-local-records.jsonl` (`scripts/bench-cluster.sh`; a
/// test checks they still follow from those records). Only ratios between jobs matter for the
/// balance.
const BUILT_IN_COSTS: [(bool, DetectorKind, f64); 10] = [
    (false, DetectorKind::Fast, 0.37),
    (false, DetectorKind::Gftt, 0.13),
    (false, DetectorKind::Orb, 2.8),
    (false, DetectorKind::Brisk, 0.88),
    (false, DetectorKind::Kaze, 4.5),
    (true, DetectorKind::Fast, 0.062),
    (true, DetectorKind::Gftt, 0.054),
    (true, DetectorKind::Orb, 0.093),
    (true, DetectorKind::Brisk, 0.29),
    (true, DetectorKind::Kaze, 2.1),
];

/// XFeat's VO figure, which the cluster records predate: the median over the clean VO runs of
/// `results/paper/sweep/records.jsonl` (2026-12-24, b1b16dc), their frames' own times where a
/// run read its extractions from another.
const BUILT_IN_XFEAT_VO: f64 = 0.48;

/// Per detector, the share of a clean VO frame's time spent extracting: the medians over the
/// VO runs of `results/paper/sweep/records.jsonl` (b1b16dc; a test checks they follow).
const BUILT_IN_EXTRACTION_SHARE: [(DetectorKind, f64); 6] = [
    (DetectorKind::Fast, 0.85),
    (DetectorKind::Gftt, 0.955),
    (DetectorKind::Orb, 0.94),
    (DetectorKind::Brisk, 0.984),
    (DetectorKind::Kaze, 0.996),
    (DetectorKind::Xfeat, 0.936),
];

/// Seconds a job costs besides its frames: decoding the images and setting up.
const BUILT_IN_OVERHEAD_S: f64 = 0.02;

/// Why a cost model cannot be fitted to a records file.
#[derive(Debug, thiserror::Error)]
pub enum CostsError {
    /// The records file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The records file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A line is not a sweep record.
    #[error("{path}: line {line}: not a sweep record: {message}")]
    Record {
        /// The records file.
        path: PathBuf,
        /// The line number (from 1).
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// No record carries its wall time.
    #[error("{path}: no record carries its wall time (records written before vobench kept it): nothing to fit a cost model to")]
    Empty {
        /// The records file.
        path: PathBuf,
    },
}

impl CostModel {
    /// The model with the built-in figures.
    pub fn built_in() -> Self {
        Self {
            per_megapixel_frame_s: BUILT_IN_COSTS
                .iter()
                .map(|&(vo, detector, s)| (cost_key_name(CostKey { vo, detector }), s))
                .chain([(
                    cost_key_name(CostKey {
                        vo: true,
                        detector: DetectorKind::Xfeat,
                    }),
                    BUILT_IN_XFEAT_VO,
                )])
                .collect(),
            overhead_s: BUILT_IN_OVERHEAD_S,
            extraction_share: BUILT_IN_EXTRACTION_SHARE
                .iter()
                .map(|&(d, share)| (d.name().to_string(), share))
                .collect(),
            memory: MemoryModel::built_in(),
            source: "built-in defaults".into(),
        }
    }

    /// The model fitted to the records of an earlier run (a `records.jsonl`): for each kind and
    /// detector present, the median of the measured seconds per frame and megapixel; the
    /// built-in figures for the others.
    pub fn from_records_file(path: &Path) -> Result<Self, CostsError> {
        let text = std::fs::read_to_string(path).map_err(|source| CostsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut records = Vec::new();
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let r: Record = serde_json::from_str(line).map_err(|e| CostsError::Record {
                path: path.to_path_buf(),
                line: i + 1,
                message: e.to_string(),
            })?;
            records.push(r);
        }
        let model = Self::fitted(&records, &path.display().to_string());
        if model.source.ends_with("(0 records)") {
            return Err(CostsError::Empty {
                path: path.to_path_buf(),
            });
        }
        Ok(model)
    }

    /// [`Self::from_records_file`] on records in memory; `source` names them.
    pub fn fitted(records: &[Record], source: &str) -> Self {
        let mut samples: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        let mut shares: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        let mut used = 0;
        for r in records {
            if let Some((detector, share)) = extraction_share_of(r) {
                shares.entry(detector).or_default().push(share);
            }
            if let Some((key, seconds, frames, megapixels)) = observed(r) {
                if frames > 0 && megapixels > 0.0 && seconds.is_finite() && seconds >= 0.0 {
                    let work = (seconds - BUILT_IN_OVERHEAD_S).max(0.0);
                    samples
                        .entry(cost_key_name(key))
                        .or_default()
                        .push(work / (frames as f64 * megapixels));
                    used += 1;
                }
            }
        }
        let mut model = Self::built_in();
        for (key, mut v) in samples {
            v.sort_by(f64::total_cmp);
            model.per_megapixel_frame_s.insert(key, v[v.len() / 2]);
        }
        for (detector, mut v) in shares {
            v.sort_by(f64::total_cmp);
            model.extraction_share.insert(detector, v[v.len() / 2]);
        }
        model.source = format!("fitted to {source} ({used} records)");
        model.memory = MemoryModel::fitted(records, source);
        model
    }

    /// Predicted seconds of a job of `frames` frames at `megapixels` per image.
    pub fn predict(&self, key: CostKey, frames: usize, megapixels: f64) -> f64 {
        let unit = self
            .per_megapixel_frame_s
            .get(&cost_key_name(key))
            .copied()
            .unwrap_or_else(|| {
                // A detector without a figure costs as much as the dearest known one: better
                // to over-reserve a shard than to pile unknown work onto one.
                self.per_megapixel_frame_s
                    .values()
                    .copied()
                    .fold(0.0, f64::max)
            });
        self.overhead_s + unit * frames as f64 * megapixels
    }

    /// Predicted peak memory of a planned job (MB).
    pub fn job_memory_mb(&self, job: &PlannedJob) -> f64 {
        self.memory.predict(cost_key(&job.spec), job.megapixels)
    }

    /// Predicted seconds of a planned job.
    pub fn job_cost(&self, job: &PlannedJob) -> f64 {
        self.predict(cost_key(&job.spec), job.frames, job.megapixels)
    }

    /// Predicted seconds of a planned VO job that reads its frames' extractions from another
    /// job's (a trial of a window after the first).
    pub fn follower_cost(&self, job: &PlannedJob) -> f64 {
        self.predict_follower(cost_key(&job.spec), job.frames, job.megapixels)
    }

    /// Predicted seconds of a job reading its extractions from another's: its frames less
    /// their extraction share (none known: no saving).
    pub fn predict_follower(&self, key: CostKey, frames: usize, megapixels: f64) -> f64 {
        let share = self
            .extraction_share
            .get(key.detector.name())
            .copied()
            .unwrap_or(0.0);
        let full = self.predict(key, frames, megapixels);
        self.overhead_s + (full - self.overhead_s) * (1.0 - share)
    }
}

/// A record's kind and detector, measured seconds, frames and megapixels per image. Only
/// records with their wall time count: the timed stages of older records leave out most of an
/// image job's time (its repeatability and matching-score evaluation above all).
fn observed(r: &Record) -> Option<(CostKey, f64, usize, f64)> {
    let (vo, detector, wall_ms, frames, (width, height)) = match r {
        Record::Image {
            job,
            measurement: m,
            wall_ms,
            ..
        } => (false, job.detector, *wall_ms, 1, (m.width, m.height)),
        Record::Vo {
            job,
            measurement: m,
            wall_ms,
            ..
        } => {
            // A run that read its extractions from another job's took less than its frames'
            // own times, which hold the extraction as first measured: the cost unshared.
            let frames_ms: f64 = m.frame_timings.iter().map(|t| t.total_ms).sum();
            let wall_ms = wall_ms.map(|w| w.max(frames_ms));
            (true, job.detector, wall_ms, m.frames, (m.width, m.height))
        }
    };
    Some((
        CostKey { vo, detector },
        wall_ms? / 1e3,
        frames,
        f64::from(width) * f64::from(height) / 1e6,
    ))
}

/// A clean VO record's detector and the share of its frames' time spent extracting.
fn extraction_share_of(r: &Record) -> Option<(String, f64)> {
    let Record::Vo {
        job, measurement, ..
    } = r
    else {
        return None;
    };
    if job.degradation.is_some() {
        return None;
    }
    let (mut extraction, mut total) = (0.0, 0.0);
    for t in &measurement.frame_timings {
        extraction += t.load_ms + t.detect_ms + t.describe_ms + t.stereo_match_ms;
        total += t.total_ms;
    }
    (total > 0.0).then(|| {
        (
            job.detector.name().to_string(),
            (extraction / total).min(1.0),
        )
    })
}

/// [`assign`] over groups of jobs that must share a shard (`groups[j]`: job `j`'s group, dense
/// from 0): a VO job reading another's extractions runs where that one does. Each group costs
/// the sum of its jobs.
pub fn assign_groups(costs: &[f64], groups: &[usize], shards: usize) -> Vec<usize> {
    let count = groups.iter().max().map_or(0, |m| m + 1);
    let mut totals = vec![0.0; count];
    for (c, &g) in costs.iter().zip(groups) {
        totals[g] += c;
    }
    let of_group = assign(&totals, shards);
    groups.iter().map(|&g| of_group[g]).collect()
}

/// How much a split by memory may lengthen the predicted makespan against [`assign_groups`]'s
/// and still be taken: a few per cent of wall time for tasks that ask for less memory.
pub const MEMORY_SPLIT_MAKESPAN_TOLERANCE: f64 = 1.05;
/// How much less memory (the shards' largest jobs summed) a split by memory must ask for to
/// be taken: below this saving the shards are balanced by time alone.
pub const MEMORY_SPLIT_MIN_SAVING: f64 = 0.8;

/// [`assign_groups`], with the large-memory jobs put together when that costs little time:
/// groups ordered by their largest job's memory (`memory[j]`: job `j`'s) are cut into `shards`
/// runs of about equal cost, so a few shards hold the large jobs and the rest small ones
/// (a task asks for its shard's largest job). Taken only when the shards' largest jobs sum to
/// at most [`MEMORY_SPLIT_MIN_SAVING`] of the time-balanced split's and the makespan stays
/// within [`MEMORY_SPLIT_MAKESPAN_TOLERANCE`] of it; else the time-balanced split. Returns the
/// assignment and whether it is the memory split.
pub fn assign_groups_by_memory(
    costs: &[f64],
    memory: &[f64],
    groups: &[usize],
    shards: usize,
) -> (Vec<usize>, bool) {
    let by_time = assign_groups(costs, groups, shards);
    let shards = shards.max(1);
    let count = groups.iter().max().map_or(0, |m| m + 1);
    let mut cost = vec![0.0; count];
    let mut mem = vec![0.0f64; count];
    for ((&c, &m), &g) in costs.iter().zip(memory).zip(groups) {
        cost[g] += c;
        mem[g] = mem[g].max(m);
    }
    let mut order: Vec<usize> = (0..count).collect();
    order.sort_by(|&a, &b| mem[b].total_cmp(&mem[a]).then(a.cmp(&b)));
    let total: f64 = cost.iter().sum();
    let ideal = total / shards as f64;
    let mut of_group = vec![0; count];
    let mut before = 0.0;
    for g in order {
        // The shard whose share of the cumulative cost holds the group's midpoint.
        let mid = before + cost[g] / 2.0;
        of_group[g] = if ideal > 0.0 {
            ((mid / ideal) as usize).min(shards - 1)
        } else {
            0
        };
        before += cost[g];
    }
    let by_memory: Vec<usize> = groups.iter().map(|&g| of_group[g]).collect();
    let asked = |a: &[usize]| -> f64 {
        let mut largest = vec![0.0f64; shards];
        for (&m, &s) in memory.iter().zip(a) {
            largest[s] = largest[s].max(m);
        }
        largest.iter().sum()
    };
    let makespan = |a: &[usize]| Balance::of(costs, a, shards).makespan_s;
    let saves = asked(&by_memory) <= MEMORY_SPLIT_MIN_SAVING * asked(&by_time);
    let in_time = makespan(&by_memory) <= MEMORY_SPLIT_MAKESPAN_TOLERANCE * makespan(&by_time);
    if saves && in_time {
        (by_memory, true)
    } else {
        (by_time, false)
    }
}

/// Assigns jobs of the given costs (in plan order) to `shards` shards: longest first, each
/// into the least-loaded shard (the lowest-numbered among equals); equal costs keep plan
/// order. Deterministic: the same costs always give the same assignment.
pub fn assign(costs: &[f64], shards: usize) -> Vec<usize> {
    let shards = shards.max(1);
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by(|&a, &b| costs[b].total_cmp(&costs[a]).then(a.cmp(&b)));
    // A min-heap on (load, shard): the least-loaded shard, the lowest index among equals.
    let mut heap: std::collections::BinaryHeap<std::cmp::Reverse<(OrdF64, usize)>> = (0..shards)
        .map(|s| std::cmp::Reverse((OrdF64(0.0), s)))
        .collect();
    let mut out = vec![0; costs.len()];
    for j in order {
        let std::cmp::Reverse((OrdF64(load), s)) = heap.pop().expect("at least one shard");
        out[j] = s;
        heap.push(std::cmp::Reverse((OrdF64(load + costs[j]), s)));
    }
    out
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct OrdF64(f64);
impl Eq for OrdF64 {}
impl PartialOrd for OrdF64 {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for OrdF64 {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// How well an assignment balances: each shard's predicted load against the ideal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Balance {
    /// Number of shards.
    pub shards: usize,
    /// Each shard's predicted load (s).
    pub loads_s: Vec<f64>,
    /// Predicted load of all jobs together (s).
    pub total_s: f64,
    /// The largest shard's load: the predicted wall time of the whole run.
    pub makespan_s: f64,
    /// sum / N.
    pub ideal_s: f64,
    /// No assignment can beat max(sum / N, the largest job).
    pub bound_s: f64,
    /// The costliest job's prediction (s).
    pub largest_job_s: f64,
}

impl Balance {
    /// The balance of `costs` assigned to shards by `assignment`.
    pub fn of(costs: &[f64], assignment: &[usize], shards: usize) -> Self {
        let shards = shards.max(1);
        let mut loads_s = vec![0.0; shards];
        for (&c, &s) in costs.iter().zip(assignment) {
            loads_s[s] += c;
        }
        let total_s: f64 = costs.iter().sum();
        let largest_job_s = costs.iter().copied().fold(0.0, f64::max);
        let ideal_s = total_s / shards as f64;
        Self {
            shards,
            makespan_s: loads_s.iter().copied().fold(0.0, f64::max),
            loads_s,
            total_s,
            ideal_s,
            bound_s: ideal_s.max(largest_job_s),
            largest_job_s,
        }
    }

    /// makespan / (sum / N).
    pub fn ratio_to_ideal(&self) -> f64 {
        if self.ideal_s > 0.0 {
            self.makespan_s / self.ideal_s
        } else {
            1.0
        }
    }

    /// makespan / max(sum / N, largest job): how far from the best any assignment could do.
    pub fn ratio_to_bound(&self) -> f64 {
        if self.bound_s > 0.0 {
            self.makespan_s / self.bound_s
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_specs_parse_and_bad_ones_are_named() {
        assert_eq!(
            "2/4".parse::<ShardSpec>().unwrap(),
            ShardSpec { index: 2, count: 4 }
        );
        assert!(matches!(
            "3/2".parse::<ShardSpec>(),
            Err(ShardSpecError::IndexOutOfRange { index: 3, count: 2 })
        ));
        assert!(matches!(
            "0/0".parse::<ShardSpec>(),
            Err(ShardSpecError::ZeroCount { .. })
        ));
        for bad in ["x/4", "1", "1/", "/4", "-1/4", "1/4/5"] {
            assert!(
                matches!(bad.parse::<ShardSpec>(), Err(ShardSpecError::Syntax { .. })),
                "{bad}"
            );
        }
        assert!("3/2"
            .parse::<ShardSpec>()
            .unwrap_err()
            .to_string()
            .contains("numbered from 0"));
    }

    #[test]
    fn slurm_array_variables_give_the_shard() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |name: &str| {
                pairs
                    .iter()
                    .find(|(k, _)| *k == name)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(ShardSpec::from_vars(env(&[])).unwrap(), None);
        assert_eq!(
            ShardSpec::from_vars(env(&[
                ("SLURM_ARRAY_TASK_ID", "3"),
                ("SLURM_ARRAY_TASK_COUNT", "4")
            ]))
            .unwrap(),
            Some(ShardSpec { index: 3, count: 4 })
        );
        // --array=1-4: ids 1..=4, shards 0..=3.
        assert_eq!(
            ShardSpec::from_vars(env(&[
                ("SLURM_ARRAY_TASK_ID", "4"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
                ("SLURM_ARRAY_TASK_MIN", "1")
            ]))
            .unwrap(),
            Some(ShardSpec { index: 3, count: 4 })
        );
        assert!(matches!(
            ShardSpec::from_vars(env(&[
                ("SLURM_ARRAY_TASK_ID", "four"),
                ("SLURM_ARRAY_TASK_COUNT", "4")
            ])),
            Err(ShardSpecError::Environment {
                variable: "SLURM_ARRAY_TASK_ID",
                ..
            })
        ));
    }

    #[test]
    fn longest_first_assignment_is_balanced_and_deterministic() {
        // Costs from a deterministic generator with a heavy tail, like KAZE VO beside FAST.
        let mut x: u64 = 7;
        let costs: Vec<f64> = (0..500)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (x >> 11) as f64 / (1u64 << 53) as f64;
                0.05 + 3.0 * u * u * u
            })
            .collect();
        for shards in [1, 2, 8, 64] {
            let a = assign(&costs, shards);
            assert_eq!(a, assign(&costs, shards), "deterministic");
            assert!(a.iter().all(|&s| s < shards));
            let b = Balance::of(&costs, &a, shards);
            assert!((b.loads_s.iter().sum::<f64>() - b.total_s).abs() < 1e-9);
            // Graham's bound for longest-first: makespan ≤ (4/3 − 1/(3N)) × optimum, and the
            // optimum is at least the bound; in practice it is far tighter.
            assert!(b.ratio_to_bound() <= 4.0 / 3.0, "{shards}: {b:?}");
            if shards <= 8 {
                assert!(
                    b.ratio_to_ideal() < 1.01,
                    "{shards}: {}",
                    b.ratio_to_ideal()
                );
            }
        }
        // One job larger than the ideal: the bound is that job, and it gets a shard of its own.
        let costs = [10.0, 1.0, 1.0, 1.0, 1.0];
        let a = assign(&costs, 4);
        let b = Balance::of(&costs, &a, 4);
        assert_eq!(b.makespan_s, 10.0);
        assert_eq!(b.bound_s, 10.0);
        assert!(a[1..].iter().all(|&s| s != a[0]));
    }

    /// The built-in figures are the committed paper sweep's medians (within a factor 1.5:
    /// rounding, and records re-measured since), not guesses.
    #[test]
    fn built_in_costs_follow_the_committed_records() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../results/cluster/paper-local-records.jsonl");
        let fitted = CostModel::from_records_file(&path).unwrap();
        let built_in = CostModel::built_in();
        for (key, &b) in &built_in.per_megapixel_frame_s {
            let f = fitted.per_megapixel_frame_s[key];
            eprintln!("{key}: built-in {b:.4}, committed records {f:.4} s per frame and megapixel");
            assert!(
                b / f > 1.0 / 1.5 && b / f < 1.5,
                "{key}: built-in {b}, fitted {f}"
            );
        }
    }

    /// XFeat's VO figure and the extraction shares are the committed paper run's (its windows'
    /// trials read their extractions from the whole runs).
    #[test]
    fn xfeat_and_extraction_shares_follow_the_committed_paper_records() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/paper/sweep/records.jsonl");
        let fitted = CostModel::from_records_file(&path).unwrap();
        let built_in = CostModel::built_in();
        let (b, f) = (
            built_in.per_megapixel_frame_s["vo/xfeat"],
            fitted.per_megapixel_frame_s["vo/xfeat"],
        );
        assert!(
            b / f > 1.0 / 1.5 && b / f < 1.5,
            "vo/xfeat: built-in {b}, fitted {f}"
        );
        assert_eq!(built_in.extraction_share.len(), 6);
        for (detector, &b) in &built_in.extraction_share {
            let f = fitted.extraction_share[detector];
            eprintln!("{detector}: built-in extraction share {b}, committed records {f:.3}");
            assert!((b - f).abs() < 0.03, "{detector}: built-in {b}, fitted {f}");
        }
    }

    #[test]
    fn a_follower_costs_its_frames_less_their_extraction() {
        let m = CostModel::built_in();
        let key = CostKey {
            vo: true,
            detector: DetectorKind::Kaze,
        };
        let full = m.predict(key, 10, 0.47);
        let rest = m.predict_follower(key, 10, 0.47) - m.overhead_s;
        assert!(
            (rest - (full - m.overhead_s) * (1.0 - 0.996)).abs() < 1e-12,
            "{rest}"
        );
    }

    #[test]
    fn large_memory_jobs_share_few_shards_when_that_costs_little_time() {
        // 400 small jobs (200 MB) and 8 large ones (4 GB) of like cost, in 8 shards.
        let mut costs = vec![1.0; 408];
        let mut memory = vec![200.0; 408];
        for k in 0..8 {
            costs[k * 50] = 2.0;
            memory[k * 50] = 4000.0;
        }
        let groups: Vec<usize> = (0..408).collect();
        let (a, grouped) = assign_groups_by_memory(&costs, &memory, &groups, 8);
        assert!(grouped);
        let large_shards: std::collections::BTreeSet<usize> = (0..8).map(|k| a[k * 50]).collect();
        assert_eq!(large_shards.len(), 1, "the large jobs share one shard");
        let by_time = assign_groups(&costs, &groups, 8);
        let b = |a: &[usize]| Balance::of(&costs, a, 8).makespan_s;
        assert!(b(&a) <= MEMORY_SPLIT_MAKESPAN_TOLERANCE * b(&by_time));
        // Deterministic.
        assert_eq!(a, assign_groups_by_memory(&costs, &memory, &groups, 8).0);
        // Jobs alike in memory: the time-balanced split, unchanged.
        let flat = vec![300.0; 408];
        let (a, grouped) = assign_groups_by_memory(&costs, &flat, &groups, 8);
        assert!(!grouped);
        assert_eq!(a, by_time);
        // One large job costing a shard's worth of time alone: grouping would lengthen the
        // run, so the time-balanced split stays.
        let mut costs = vec![1.0; 20];
        costs[0] = 6.0;
        let mut memory = vec![100.0; 20];
        memory[0] = 5000.0;
        memory[1] = 5000.0;
        let groups: Vec<usize> = (0..20).collect();
        let (a, _) = assign_groups_by_memory(&costs, &memory, &groups, 4);
        assert!(
            Balance::of(&costs, &a, 4).makespan_s
                <= MEMORY_SPLIT_MAKESPAN_TOLERANCE
                    * Balance::of(&costs, &assign_groups(&costs, &groups, 4), 4).makespan_s
        );
    }

    #[test]
    fn groups_share_a_shard_and_are_balanced_by_their_sums() {
        // Jobs 0 and 2 form one group (5 + 1), job 1 its own (4), job 3 its own (3).
        let a = assign_groups(&[5.0, 4.0, 1.0, 3.0], &[0, 1, 0, 2], 2);
        assert_eq!(a[0], a[2]);
        assert_ne!(a[1], a[0]);
        assert_eq!(a[3], a[1], "the lighter shard takes the last group");
    }

    #[test]
    fn unknown_detectors_cost_like_the_dearest() {
        let mut m = CostModel::built_in();
        m.per_megapixel_frame_s.remove("vo/kaze");
        let kaze = m.predict(
            CostKey {
                vo: true,
                detector: DetectorKind::Kaze,
            },
            100,
            0.5,
        );
        let image_kaze = m.predict(
            CostKey {
                vo: false,
                detector: DetectorKind::Kaze,
            },
            100,
            0.5,
        );
        assert_eq!(kaze, image_kaze);
    }
}
