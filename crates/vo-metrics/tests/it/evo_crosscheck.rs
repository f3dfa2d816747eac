//! Cross-check against evo (PyPI `evo`, installed into `<workspace>/.venv` by scripts/setup.sh):
//! APE and RPE statistics, alignment and timestamp pairing must agree to 1e-9 relative.
//!
//! Inputs: KITTI ground truth from `../shared/data/kitti-gt-poses` (skipped with a note when
//! absent), a route generated here (always), and copies perturbed here with a fixed seed
//! (noise, scale, a slow yaw drift). Files are written at full precision (`{:e}` prints the
//! shortest text that reads back to the same double), so both tools read identical numbers.
//!
//! Without python3 the test skips loudly; with python3 but without the venv it fails, since the
//! comparison would otherwise silently never run.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{UnitQuaternion, Vector3};
use vo_dataset::Trajectory;
use vo_geometry::{pose_to_row_major_3x4, Pose};
use vo_metrics::{align, ape, pair, rpe, AlignMode, Delta, Stats};

use crate::common::{venv_python, SplitMix64};

/// The agreement required between our statistics and evo's.
const RELATIVE_TOLERANCE: f64 = 1e-9;
/// Values smaller than this are compared absolutely (a relative difference of zeros is noise).
const ABSOLUTE_FLOOR: f64 = 1e-12;
const SEED: u64 = 0x5eed_2025;

const EVO_SCRIPT: &str = r#"
import copy, json, sys
from evo.tools import file_interface
from evo.core import metrics, sync
from evo.core.metrics import PoseRelation, Unit

jobs = json.load(open(sys.argv[1]))
out = []
for job in jobs:
    if job["format"] == "tum":
        ref = file_interface.read_tum_trajectory_file(job["ref"])
        est = file_interface.read_tum_trajectory_file(job["est"])
        ref, est = sync.associate_trajectories(ref, est, max_diff=job["tol"])
    else:
        ref = file_interface.read_kitti_poses_file(job["ref"])
        est = file_interface.read_kitti_poses_file(job["est"])
    est = copy.deepcopy(est)
    n = job["n"]
    scale = 1.0
    if job["align"] == "se3":
        _, _, scale = est.align(ref, correct_scale=False, n=n)
    elif job["align"] == "sim3":
        _, _, scale = est.align(ref, correct_scale=True, n=n)
    elif job["align"] == "scale":
        _, _, scale = est.align(ref, correct_only_scale=True, n=n)
    res = {"pairs": ref.num_poses, "scale": float(scale)}
    for name, rel in [("ape_t", PoseRelation.translation_part), ("ape_r", PoseRelation.rotation_angle_deg)]:
        m = metrics.APE(rel)
        m.process_data((ref, est))
        res[name] = {k: float(v) for k, v in m.get_all_statistics().items()}
    res["rpe"] = []
    for delta, unit in job["rpe"]:
        r = {}
        for name, rel in [("t", PoseRelation.translation_part), ("r", PoseRelation.rotation_angle_deg)]:
            m = metrics.RPE(rel, delta, Unit.frames if unit == "f" else Unit.meters,
                            all_pairs=False, pairs_from_reference=True)
            m.process_data((ref, est))
            r[name] = {k: float(v) for k, v in m.get_all_statistics().items()}
            r["pairs"] = len(m.error)
        res["rpe"].append(r)
    out.append(res)
print(json.dumps(out))
"#;

impl SplitMix64 {
    fn vector(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

#[derive(Clone, Copy, Debug)]
enum Perturbation {
    /// Position noise σ (m) and rotation noise σ (rad) on every pose.
    Noise { pos: f64, rot: f64 },
    /// A scale error on positions, plus noise.
    Scale(f64),
    /// A world-frame yaw growing by this many radians per frame, plus noise.
    YawDrift(f64),
}

fn perturb(gt: &[Pose], p: Perturbation, rng: &mut SplitMix64) -> Vec<Pose> {
    gt.iter()
        .enumerate()
        .map(|(i, g)| {
            let noise = Pose::new(rng.vector(0.05), rng.vector(0.002));
            match p {
                Perturbation::Noise { pos, rot } => {
                    Pose::new(g.translation.vector + rng.vector(pos), Vector3::zeros())
                        * Pose::from_parts(Default::default(), g.rotation)
                        * Pose::rotation(rng.vector(rot))
                }
                Perturbation::Scale(s) => {
                    let mut q = *g * noise;
                    q.translation.vector *= s;
                    q
                }
                Perturbation::YawDrift(w) => {
                    Pose::rotation(Vector3::y() * (w * i as f64)) * g * noise
                }
            }
        })
        .collect()
}

fn kitti_text(poses: &[Pose]) -> String {
    let mut s = String::new();
    for p in poses {
        let m = pose_to_row_major_3x4(p);
        let line: Vec<String> = m.iter().map(|v| format!("{v:e}")).collect();
        let _ = writeln!(s, "{}", line.join(" "));
    }
    s
}

fn tum_text(poses: &[Pose], stamps: &[f64]) -> String {
    let mut s = String::new();
    for (p, t) in poses.iter().zip(stamps) {
        let v = p.translation.vector;
        let q = p.rotation.coords;
        let _ = writeln!(
            s,
            "{t:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
            v.x, v.y, v.z, q[0], q[1], q[2], q[3]
        );
    }
    s
}

/// A generated 3D route (about 900 m, turns, some climb), so the check runs without shared data.
fn generated_route() -> Vec<Pose> {
    (0..900)
        .map(|i| {
            let t = i as f64;
            let yaw = 0.004 * t + 0.6 * (0.01 * t).sin();
            let pos = Vector3::new(
                80.0 * (0.006 * t).sin() + 0.3 * t,
                -2.0 * (0.003 * t).sin(),
                0.9 * t,
            );
            Pose::from_parts(
                pos.into(),
                UnitQuaternion::from_euler_angles(0.01 * (0.05 * t).sin(), yaw, 0.0),
            )
        })
        .collect()
}

struct Job {
    label: String,
    reference: PathBuf,
    estimate: PathBuf,
    tum_tolerance: Option<f64>,
    align: AlignMode,
    first_n: Option<usize>,
    deltas: Vec<Delta>,
    /// Compare the rotation statistics too (not for the raw KITTI file, whose 7-digit rotation
    /// blocks evo uses as they are while we project them onto SO(3)).
    rotations: bool,
}

fn align_name(m: AlignMode) -> &'static str {
    match m {
        AlignMode::None => "none",
        AlignMode::Se3 => "se3",
        AlignMode::Sim3 => "sim3",
        AlignMode::Scale => "scale",
    }
}

/// The venv's python with evo, or None where python3 is absent.
fn evo_python() -> Option<PathBuf> {
    venv_python("evo", "the metrics are")
}

fn run_evo(python: &Path, dir: &Path, jobs: &[Job]) -> serde_json::Value {
    let spec: Vec<serde_json::Value> = jobs
        .iter()
        .map(|j| {
            serde_json::json!({
                "ref": j.reference, "est": j.estimate,
                "format": if j.tum_tolerance.is_some() { "tum" } else { "kitti" },
                "tol": j.tum_tolerance.unwrap_or(0.0),
                "align": align_name(j.align),
                "n": j.first_n.map_or(-1, |n| n as i64),
                "rpe": j.deltas.iter().map(|d| match d {
                    Delta::Frames(n) => serde_json::json!([n, "f"]),
                    Delta::Metres(m) => serde_json::json!([m, "m"]),
                }).collect::<Vec<_>>(),
            })
        })
        .collect();
    let jobs_path = dir.join("jobs.json");
    let script_path = dir.join("evo_stats.py");
    std::fs::write(&jobs_path, serde_json::to_string(&spec).unwrap()).unwrap();
    std::fs::write(&script_path, EVO_SCRIPT).unwrap();
    let out = Command::new(python)
        .arg(&script_path)
        .arg(&jobs_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "evo failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Tracks the largest relative difference seen, and every one over the tolerance.
#[derive(Default)]
struct Agreement {
    max_relative: f64,
    compared: usize,
    failures: Vec<String>,
}

impl Agreement {
    fn check(&mut self, what: &str, ours: f64, evo: f64) {
        let scale = ours.abs().max(evo.abs());
        let diff = (ours - evo).abs();
        let relative = if scale > ABSOLUTE_FLOOR {
            diff / scale
        } else {
            0.0
        };
        self.compared += 1;
        self.max_relative = self.max_relative.max(relative);
        if relative > RELATIVE_TOLERANCE && diff > ABSOLUTE_FLOOR {
            self.failures.push(format!(
                "{what}: ours {ours:e}, evo {evo:e} (relative {relative:e})"
            ));
        }
    }

    fn stats(&mut self, what: &str, ours: &Stats, evo: &serde_json::Value) {
        for (name, v) in [
            ("rmse", ours.rmse),
            ("mean", ours.mean),
            ("median", ours.median),
            ("std", ours.std),
            ("min", ours.min),
            ("max", ours.max),
            ("sse", ours.sse),
        ] {
            let e = evo[name]
                .as_f64()
                .unwrap_or_else(|| panic!("{what}: evo has no {name}"));
            self.check(&format!("{what} {name}"), v, e);
        }
    }
}

fn compare(jobs: &[Job], evo: &serde_json::Value) -> Agreement {
    let mut agreement = Agreement::default();
    for (job, e) in jobs.iter().zip(evo.as_array().unwrap()) {
        let gt = Trajectory::read(&job.reference, None).unwrap();
        let est = Trajectory::read(&job.estimate, None).unwrap();
        let paired = pair(&gt, &est, job.tum_tolerance.unwrap_or(0.0)).unwrap();
        assert_eq!(
            paired.len() as u64,
            e["pairs"].as_u64().unwrap(),
            "{}: pair count",
            job.label
        );
        let a = align(&paired.est, &paired.gt, job.align, job.first_n).unwrap();
        assert!(a.warnings.is_empty(), "{}: {:?}", job.label, a.warnings);
        agreement.check(
            &format!("{} scale", job.label),
            a.scale,
            e["scale"].as_f64().unwrap(),
        );
        let aligned = a.apply(&paired.est);
        let r = ape(&paired.gt, &aligned).unwrap();
        agreement.stats(
            &format!("{} APE t", job.label),
            &r.translation_m,
            &e["ape_t"],
        );
        if job.rotations {
            agreement.stats(
                &format!("{} APE r", job.label),
                &r.rotation_deg,
                &e["ape_r"],
            );
        }
        for (delta, er) in job.deltas.iter().zip(e["rpe"].as_array().unwrap()) {
            let r = rpe(&paired.gt, &aligned, *delta).unwrap();
            let label = format!("{} RPE {delta:?}", job.label);
            assert_eq!(
                r.pairs.len() as u64,
                er["pairs"].as_u64().unwrap(),
                "{label}: pair count"
            );
            agreement.stats(&format!("{label} t"), &r.translation_m.unwrap(), &er["t"]);
            if job.rotations {
                agreement.stats(&format!("{label} r"), &r.rotation_deg.unwrap(), &er["r"]);
            }
        }
    }
    agreement
}

/// Jobs for one ground truth: perturbed copies under every alignment mode.
fn jobs_for(
    name: &str,
    gt: &[Pose],
    raw_reference: Option<&Path>,
    dir: &Path,
    rng: &mut SplitMix64,
) -> Vec<Job> {
    let reference = dir.join(format!("{name}_gt.txt"));
    std::fs::write(&reference, kitti_text(gt)).unwrap();
    let deltas = vec![Delta::Frames(1), Delta::Frames(10), Delta::Metres(100.0)];
    let mut jobs = Vec::new();
    for (tag, p, modes) in [
        (
            "noise",
            Perturbation::Noise {
                pos: 0.5,
                rot: 0.01,
            },
            vec![AlignMode::None, AlignMode::Se3],
        ),
        (
            "scale",
            Perturbation::Scale(1.04),
            vec![AlignMode::Sim3, AlignMode::Scale],
        ),
        (
            "yaw",
            Perturbation::YawDrift(2e-5),
            vec![AlignMode::None, AlignMode::Se3, AlignMode::Sim3],
        ),
    ] {
        let estimate = dir.join(format!("{name}_{tag}.txt"));
        std::fs::write(&estimate, kitti_text(&perturb(gt, p, rng))).unwrap();
        for &mode in &modes {
            for first_n in [None, Some(300)] {
                if first_n.is_some() && mode == AlignMode::None {
                    continue;
                }
                jobs.push(Job {
                    label: format!("{name}/{tag}/{}/{first_n:?}", align_name(mode)),
                    reference: reference.clone(),
                    estimate: estimate.clone(),
                    tum_tolerance: None,
                    align: mode,
                    first_n,
                    deltas: deltas.clone(),
                    rotations: true,
                });
            }
        }
        if let Some(raw) = raw_reference {
            jobs.push(Job {
                label: format!("{name}/{tag}/raw file/sim3"),
                reference: raw.to_path_buf(),
                estimate: estimate.clone(),
                tum_tolerance: None,
                align: AlignMode::Sim3,
                first_n: None,
                deltas: Vec::new(),
                rotations: false,
            });
        }
    }
    jobs
}

fn report(agreement: &Agreement, what: &str) {
    println!(
        "evo cross-check ({what}): {} values compared, max relative difference {:e}",
        agreement.compared, agreement.max_relative
    );
    assert!(
        agreement.failures.is_empty(),
        "{} values differ from evo by more than {RELATIVE_TOLERANCE:e}:\n{}",
        agreement.failures.len(),
        agreement.failures.join("\n")
    );
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a generated route through evo's metrics, 9 s (evo_ape's three formats stay in the command)"]
fn generated_route_and_tum_pairing_agree_with_evo() {
    let Some(python) = evo_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let mut rng = SplitMix64(SEED);
    let gt = generated_route();
    let mut jobs = jobs_for("generated", &gt, None, dir, &mut rng);

    // TUM files: 10 Hz ground truth; the estimate misses every 7th stamp and the others jitter
    // by up to ±6 ms, with a few beyond evo's default 10 ms tolerance.
    let gt_stamps: Vec<f64> = (0..gt.len()).map(|i| 1000.0 + 0.1 * i as f64).collect();
    let noisy = perturb(&gt, Perturbation::Scale(0.97), &mut rng);
    let (mut est_poses, mut est_stamps) = (Vec::new(), Vec::new());
    for (i, (p, s)) in noisy.iter().zip(&gt_stamps).enumerate() {
        if i % 7 == 3 {
            continue;
        }
        let jitter = if i % 50 == 0 {
            0.02
        } else {
            0.012 * (rng.uniform() - 0.5)
        };
        est_poses.push(*p);
        est_stamps.push(s + jitter);
    }
    let gt_tum = dir.join("gt.tum");
    let est_tum = dir.join("est.tum");
    std::fs::write(&gt_tum, tum_text(&gt, &gt_stamps)).unwrap();
    std::fs::write(&est_tum, tum_text(&est_poses, &est_stamps)).unwrap();
    for mode in [AlignMode::Se3, AlignMode::Sim3] {
        jobs.push(Job {
            label: format!("tum/{}", align_name(mode)),
            reference: gt_tum.clone(),
            estimate: est_tum.clone(),
            tum_tolerance: Some(vo_metrics::DEFAULT_STAMP_TOLERANCE_S),
            align: mode,
            first_n: None,
            deltas: vec![Delta::Frames(1), Delta::Metres(50.0)],
            rotations: true,
        });
    }
    let evo = run_evo(&python, dir, &jobs);
    let agreement = compare(&jobs, &evo);
    report(&agreement, "generated route, TUM pairing");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): KITTI 00 and 04, 4812 poses"]
fn kitti_ground_truth_agrees_with_evo() {
    let Some(python) = evo_python() else { return };
    let Some(shared) = vo_dataset::testdata::shared_data_dir() else {
        println!(
            "note: ../shared/data is absent; the KITTI part of the evo cross-check is skipped"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut rng = SplitMix64(SEED ^ 0xa11);
    let mut jobs = Vec::new();
    // 00: the long route (4541 poses, 3.7 km); 04: a short straight one (271 poses, ~400 m).
    for seq in ["00", "04"] {
        let raw = shared.join(format!("kitti-gt-poses/{seq}.txt"));
        let gt = Trajectory::read(&raw, None).unwrap();
        jobs.extend(jobs_for(seq, &gt.poses, Some(&raw), dir.path(), &mut rng));
    }
    let evo = run_evo(&python, dir.path(), &jobs);
    let agreement = compare(&jobs, &evo);
    report(&agreement, "KITTI 00 and 04");
}

/// One run of the `evo_ape` command itself (not its library), with what we expect it to match.
struct CliJob {
    label: String,
    /// `evo_ape` arguments before `--save_results`: mode, files, flags.
    args: Vec<String>,
    gt: PathBuf,
    est: PathBuf,
    align: AlignMode,
    rotation: bool,
}

fn align_flags(mode: AlignMode) -> &'static [&'static str] {
    match mode {
        AlignMode::None => &[],
        AlignMode::Se3 => &["-a"],
        AlignMode::Sim3 => &["-as"],
        AlignMode::Scale => &["-s"],
    }
}

/// Runs the `evo_ape` command's own entry point (`evo.cli.entry_points.ape`, what the
/// console script calls) once per job with that job's argument list, all in one Python
/// process: starting Python and importing evo took about 1.5 s a run, most of the test's time.
/// Then reads each result zip's statistics and error count.
const EVO_APE_DRIVER: &str = r#"
import io, json, sys, zipfile
import numpy as np
from evo.cli.entry_points import ape
out = []
for argv in json.load(open(sys.argv[1])):
    sys.argv = ["evo_ape"] + argv
    try:
        ape()
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    if code != 0:
        out.append({"exit": code})
        continue
    z = zipfile.ZipFile(argv[argv.index("--save_results") + 1])
    errors = np.load(io.BytesIO(z.read("error_array.npy")))
    out.append({"exit": 0, "stats": json.loads(z.read("stats.json")), "n": int(len(errors))})
sys.__stdout__.write("\n" + json.dumps(out) + "\n")
"#;

/// Runs `evo_ape` on every job (HOME in `dir`, so evo's settings file lands there) and returns
/// each run's statistics and error count.
fn run_evo_ape(python: &Path, dir: &Path, jobs: &[CliJob]) -> Vec<serde_json::Value> {
    let argvs: Vec<Vec<String>> = jobs
        .iter()
        .enumerate()
        .map(|(k, job)| {
            let mut argv = job.args.clone();
            let part = if job.rotation {
                "angle_deg"
            } else {
                "trans_part"
            };
            argv.extend(["-r".into(), part.into()]);
            argv.extend(align_flags(job.align).iter().map(|f| f.to_string()));
            let zip = dir.join(format!("ape_{k}.zip"));
            argv.extend(["--save_results".into(), zip.display().to_string()]);
            argv.push("--no_warnings".into());
            argv
        })
        .collect();
    let argv_path = dir.join("evo_ape_runs.json");
    std::fs::write(&argv_path, serde_json::to_string(&argvs).unwrap()).unwrap();
    let script = dir.join("evo_ape_driver.py");
    std::fs::write(&script, EVO_APE_DRIVER).unwrap();
    let out = Command::new(python)
        .arg(&script)
        .arg(&argv_path)
        .env("HOME", dir)
        .env("MPLBACKEND", "Agg")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the evo_ape driver failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // evo prints its results on stdout too; the driver's JSON is the last line.
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    let parsed: serde_json::Value = serde_json::from_str(last)
        .unwrap_or_else(|e| panic!("the driver's output is not JSON ({e}):\n{stdout}"));
    let runs = parsed.as_array().unwrap().clone();
    for (job, (run, argv)) in jobs.iter().zip(runs.iter().zip(&argvs)) {
        assert_eq!(
            run["exit"],
            0,
            "{}: evo_ape {argv:?} failed:\n{stdout}{}",
            job.label,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(runs.len(), jobs.len());
    runs
}

/// Our `evaluate` (which pairs the files itself) against each `evo_ape` run: pair count and
/// every APE statistic. Prints the RMSEs side by side.
fn compare_cli(jobs: &[CliJob], evo: &[serde_json::Value]) -> Agreement {
    let mut agreement = Agreement::default();
    for (job, e) in jobs.iter().zip(evo) {
        let gt = Trajectory::read(&job.gt, None).unwrap();
        let est = Trajectory::read(&job.est, None).unwrap();
        let options = vo_metrics::EvalOptions {
            align: job.align,
            ..Default::default()
        };
        let r = vo_metrics::evaluate(&gt, &est, &options).unwrap();
        assert_eq!(
            r.pairs as u64,
            e["n"].as_u64().unwrap(),
            "{}: pair count ({})",
            job.label,
            r.pairing_statement
        );
        let (ours, what) = if job.rotation {
            (&r.ape.rotation_deg, "APE r (deg)")
        } else {
            (&r.ape.translation_m, "APE t (m)")
        };
        let evo_rmse = e["stats"]["rmse"].as_f64().unwrap();
        println!(
            "{}: {what} rmse ours {:.12} evo_ape {evo_rmse:.12} difference {:.1e} ({} pairs, {})",
            job.label,
            ours.rmse,
            (ours.rmse - evo_rmse).abs(),
            r.pairs,
            r.pairing_statement
        );
        agreement.stats(&format!("{} {what}", job.label), ours, &e["stats"]);
    }
    agreement
}

/// The ground truths of the CLI cross-checks: the generated route always, KITTI 09 (the issue's
/// 1591 frames) when the shared data is there. `Some(path)` is a raw KITTI file.
fn cli_ground_truths() -> Vec<(String, Vec<Pose>, Option<PathBuf>)> {
    let mut out = vec![("generated".to_string(), generated_route(), None)];
    match vo_dataset::testdata::shared_data_dir() {
        Some(shared) => {
            let raw = shared.join("kitti-gt-poses/09.txt");
            let gt = Trajectory::read(&raw, None).unwrap();
            out.push(("kitti09".to_string(), gt.poses, Some(raw)));
        }
        None => eprintln!(
            "NOTE: ../shared/data is absent; the evo_ape cross-check ran on the generated route and the carried KITTI 06 excerpt only"
        ),
    }
    out
}

/// `evo_ape tum` on an associated pair: 10 Hz ground truth; an estimate that starts a fifth of
/// the way in, runs 2.5 s past the ground truth's end, lacks every 9th frame, and whose stamps
/// jitter by up to ±6 ms, every 40th by 20 ms (beyond the 10 ms tolerance).
#[test]
fn evo_ape_tum_agrees_on_an_associated_pair_with_partial_overlap() {
    let Some(python) = evo_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let mut rng = SplitMix64(SEED ^ 0x7a11);
    let mut jobs = Vec::new();
    for (name, gt, _) in cli_ground_truths() {
        let n = gt.len();
        let stamp = |i: usize| 1000.0 + 0.1 * i as f64;
        let gt_stamps: Vec<f64> = (0..n).map(stamp).collect();
        let noisy = perturb(&gt, Perturbation::Scale(0.97), &mut rng);
        let (mut est_poses, mut est_stamps) = (Vec::new(), Vec::new());
        for i in (n / 5..n + 25).filter(|i| i % 9 != 4) {
            let jitter = if i % 40 == 0 {
                0.02
            } else {
                0.012 * (rng.uniform() - 0.5)
            };
            // Past the ground truth's end the estimate goes on at its last pose: never paired.
            est_poses.push(noisy[i.min(n - 1)]);
            est_stamps.push(stamp(i) + jitter);
        }
        let gt_path = dir.join(format!("{name}_gt.tum"));
        let est_path = dir.join(format!("{name}_est.tum"));
        std::fs::write(&gt_path, tum_text(&gt, &gt_stamps)).unwrap();
        std::fs::write(&est_path, tum_text(&est_poses, &est_stamps)).unwrap();
        for align in [AlignMode::None, AlignMode::Se3, AlignMode::Sim3] {
            for rotation in [false, true] {
                jobs.push(CliJob {
                    label: format!("tum/{name}/{}", align_name(align)),
                    args: vec![
                        "tum".into(),
                        gt_path.display().to_string(),
                        est_path.display().to_string(),
                        "--t_max_diff".into(),
                        vo_metrics::DEFAULT_STAMP_TOLERANCE_S.to_string(),
                    ],
                    gt: gt_path.clone(),
                    est: est_path.clone(),
                    align,
                    rotation,
                });
            }
        }
    }
    let evo = run_evo_ape(&python, dir, &jobs);
    let agreement = compare_cli(&jobs, &evo);
    report(&agreement, "evo_ape tum, associated pair");
}

/// `evo_ape kitti` on a 13-column estimate paired by frame index: evo's kitti mode needs equal
/// lengths, so it gets the ground-truth lines the estimate's indices select (raw lines of the
/// real files) and the estimate without its index column; we evaluate the full 12-column ground
/// truth against the 13-column file, which pairs by frame index.
#[test]
fn evo_ape_kitti_agrees_on_a_13_column_estimate_paired_by_frame_index() {
    let Some(python) = evo_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let mut rng = SplitMix64(SEED ^ 0x13c0);
    let carried = vo_dataset::testdata::carried_kitti_root().join("poses/06.txt");
    let mut truths = cli_ground_truths();
    truths.push((
        "kitti06-excerpt".to_string(),
        Trajectory::read(&carried, None).unwrap().poses,
        Some(carried),
    ));
    let mut jobs = Vec::new();
    for (name, gt, raw) in truths {
        let n = gt.len();
        // Frames 0–2 missing, and one in 11 after them.
        let frames: Vec<usize> = (3..n).filter(|f| f % 11 != 5).collect();
        let noisy = perturb(&gt, Perturbation::YawDrift(2e-5), &mut rng);
        let est_poses: Vec<Pose> = frames.iter().map(|&f| noisy[f]).collect();
        let est12 = kitti_text(&est_poses);
        let est13: String = frames
            .iter()
            .zip(est12.lines())
            .map(|(f, line)| format!("{f} {line}\n"))
            .collect();
        // The full ground truth (ours) and the lines the indices select (evo's).
        let (gt_path, gt_text) = match &raw {
            Some(path) => (path.clone(), std::fs::read_to_string(path).unwrap()),
            None => {
                let path = dir.join(format!("{name}_gt.txt"));
                std::fs::write(&path, kitti_text(&gt)).unwrap();
                (path, kitti_text(&gt))
            }
        };
        let gt_lines: Vec<&str> = gt_text.lines().collect();
        let selected: String = frames
            .iter()
            .map(|&f| format!("{}\n", gt_lines[f]))
            .collect();
        let paths = [
            ("gt_selected.txt", selected),
            ("est12.txt", est12),
            ("est13.txt", est13),
        ]
        .map(|(suffix, text)| {
            let path = dir.join(format!("{name}_{suffix}"));
            std::fs::write(&path, text).unwrap();
            path
        });
        let [selected_path, est12_path, est13_path] = paths;
        for align in [AlignMode::None, AlignMode::Se3, AlignMode::Sim3] {
            // Rotations only at full precision: evo uses a raw file's 7-digit rotation blocks as
            // they are, while we project them onto SO(3).
            for rotation in [false, true] {
                if rotation && raw.is_some() {
                    continue;
                }
                jobs.push(CliJob {
                    label: format!("kitti13/{name}/{}", align_name(align)),
                    args: vec![
                        "kitti".into(),
                        selected_path.display().to_string(),
                        est12_path.display().to_string(),
                    ],
                    gt: gt_path.clone(),
                    est: est13_path.clone(),
                    align,
                    rotation,
                });
            }
        }
    }
    let evo = run_evo_ape(&python, dir, &jobs);
    let agreement = compare_cli(&jobs, &evo);
    report(&agreement, "evo_ape kitti, frame-index pairing");
}

/// `evo_ape euroc` on an EuRoC ground-truth CSV (nanosecond stamps, `qw` first, extra columns)
/// against a TUM estimate at 20 Hz that lacks every 7th frame and jitters by up to ±4 ms: the
/// generated route written as EuRoC's CSV, and the shared V1_01 excerpt's own file when present.
#[test]
fn evo_ape_euroc_agrees_on_a_ground_truth_csv_paired_by_timestamp() {
    let Some(python) = evo_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let mut rng = SplitMix64(SEED ^ 0xe0c);
    let generated = dir.join("generated_gt.csv");
    let route = generated_route();
    let stamps: Vec<f64> = (0..route.len())
        .map(|i| 1_403_715_273.0 + 0.05 * i as f64)
        .collect();
    Trajectory::with_stamps(route, stamps)
        .write(&generated, vo_dataset::TrajectoryFormat::Euroc, 0.05)
        .unwrap();
    let mut truths = vec![("generated".to_string(), generated)];
    match vo_dataset::testdata::shared_data_dir() {
        Some(shared) => truths.push((
            "v1_01".to_string(),
            shared.join("euroc/V1_01_easy-standing/mav0/state_groundtruth_estimate0/data.csv"),
        )),
        None => eprintln!(
            "NOTE: ../shared/data is absent; evo_ape euroc ran on the generated route only"
        ),
    }
    let mut jobs = Vec::new();
    for (name, gt_path) in truths {
        let gt = Trajectory::read(&gt_path, None).unwrap();
        let gt_stamps = gt.stamps.clone().unwrap();
        let noisy = perturb(&gt.poses, Perturbation::Scale(0.98), &mut rng);
        let (mut poses, mut est_stamps) = (Vec::new(), Vec::new());
        for i in (0..gt.len()).filter(|i| i % 7 != 3) {
            poses.push(noisy[i]);
            est_stamps.push(gt_stamps[i] + 0.008 * (rng.uniform() - 0.5));
        }
        let est_path = dir.join(format!("{name}_est.tum"));
        std::fs::write(&est_path, tum_text(&poses, &est_stamps)).unwrap();
        for align in [AlignMode::None, AlignMode::Se3] {
            jobs.push(CliJob {
                label: format!("euroc/{name}/{}", align_name(align)),
                args: vec![
                    "euroc".into(),
                    gt_path.display().to_string(),
                    est_path.display().to_string(),
                    "--t_max_diff".into(),
                    vo_metrics::DEFAULT_STAMP_TOLERANCE_S.to_string(),
                ],
                gt: gt_path.clone(),
                est: est_path.clone(),
                align,
                rotation: false,
            });
        }
    }
    let evo = run_evo_ape(&python, dir, &jobs);
    let agreement = compare_cli(&jobs, &evo);
    report(&agreement, "evo_ape euroc, CSV ground truth");
}
