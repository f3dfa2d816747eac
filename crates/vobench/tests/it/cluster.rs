//! Sweeps split into shards, merged, and run on a real single-node Slurm cluster
//! (`scripts/slurm-local.sh`): plans, shard specs, merge, failures, cancel and requeue.

use crate::common;
use crate::common::vobench;

use std::path::{Path, PathBuf};
use std::process::Command;

fn output(c: &mut Command) -> (i32, String, String) {
    let out = c.output().expect("vobench runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn run(args: &[&str]) -> (i32, String, String) {
    output(vobench().args(args))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A small sweep on the carried frames: three detectors, two degradations, three scenes, and
/// VO runs over frames 0–`last`.
fn small_config(dir: &Path, kitti: &Path, last: usize) -> PathBuf {
    small_config_of(dir, kitti, last, &["fast", "gftt", "orb"])
}

/// [`small_config`] with these detectors.
fn small_config_of(dir: &Path, kitti: &Path, last: usize, detectors: &[&str]) -> PathBuf {
    let detectors: Vec<serde_json::Value> = detectors
        .iter()
        .map(|d| serde_json::json!({ "detector": d }))
        .collect();
    let config = serde_json::json!({
        "name": "cluster-test",
        "seed": 3,
        "datasets": [{
            "name": "kitti",
            "kitti_root": kitti.to_string_lossy(),
            "sequence": "06",
            "first": 0,
            "last": last,
            "scenes": [{"label": "a", "frames": [0]}, {"label": "b", "frames": [5]}, {"label": "c", "frames": [10]}]
        }],
        "detectors": detectors,
        "resolutions": ["native"],
        "degradations": [{"kind": "none"}, {"kind": "blur", "sigma": 2.0}],
        "vo": {"enabled": true, "resolutions": ["native"]}
    });
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("small.json");
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    path
}

/// 3 detectors × (3 scenes × 2 degradations + 1 VO run).
const SMALL_JOBS: usize = 21;
/// The five detectors' sweep on the cluster: 5 × (3 × 2 + 1).
const CLUSTER_JOBS: usize = 35;

fn carried_kitti() -> PathBuf {
    vo_dataset::testdata::carried_kitti_root()
}

fn summary_without_timings(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for g in v["groups"].as_array_mut().unwrap() {
        g["means"]
            .as_object_mut()
            .unwrap()
            .retain(|k, _| !vo_harness::sweep::is_timing_field(k));
    }
    v
}

/// Job ids of records.jsonl, in file order.
fn record_ids(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("records.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["job_id"].as_str().unwrap().to_string()
        })
        .collect()
}

/// Names in `dir/jobs` ending in `suffix`.
fn job_files(dir: &Path, suffix: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir.join("jobs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(suffix))
        .collect();
    v.sort();
    v
}

fn plan_ids(dir: &Path) -> Vec<String> {
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plan.json")).unwrap()).unwrap();
    plan["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap().to_string())
        .collect()
}

/// Every planned job has exactly one record in records.jsonl, in plan order, one record file
/// each, no failure and no temporary file left.
fn assert_complete(dir: &Path) {
    let plan = plan_ids(dir);
    assert_eq!(
        record_ids(dir),
        plan,
        "records.jsonl is the plan's jobs, once each, in order"
    );
    let files = job_files(dir, "");
    let expected: Vec<String> = {
        let mut v: Vec<String> = plan.iter().map(|id| format!("{id}.json")).collect();
        v.sort();
        v
    };
    assert_eq!(
        files, expected,
        "jobs/ holds one record per planned job and nothing else"
    );
}

#[test]
fn a_plan_lists_every_job_with_its_cost_and_splits_it_evenly() {
    let tmp = tempfile::tempdir().unwrap();
    let config = small_config(tmp.path(), &carried_kitti(), 10);
    let (code, stdout, stderr) = run(&["sweep", s(&config), "--plan", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let plan: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let jobs = plan["jobs"].as_array().unwrap();
    assert_eq!(jobs.len(), SMALL_JOBS);
    let vo: Vec<_> = jobs.iter().filter(|j| j["kind"] == "vo").collect();
    assert_eq!(vo.len(), 3);
    assert!(vo
        .iter()
        .all(|j| j["frames"] == 11 && j["degradation"] == "original"));
    for j in jobs {
        assert!(j["cost_s"].as_f64().unwrap() > 0.0, "{j}");
        for key in [
            "id",
            "dataset",
            "detector",
            "descriptor",
            "resolution",
            "degradation",
        ] {
            assert!(j[key].is_string(), "{key} in {j}");
        }
    }
    // A VO run's cost grows with its frames: 11 frames cost more than 3.
    let short = small_config(&tmp.path().join("short"), &carried_kitti(), 2);
    let (code, stdout, stderr) = run(&["sweep", s(&short), "--plan", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let short: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let vo_cost = |jobs: &[serde_json::Value], det: &str| {
        jobs.iter()
            .find(|j| j["kind"] == "vo" && j["detector"] == det)
            .unwrap()["cost_s"]
            .as_f64()
            .unwrap()
    };
    for det in ["fast", "gftt", "orb"] {
        let (long, short) = (
            vo_cost(jobs, det),
            vo_cost(short["jobs"].as_array().unwrap(), det),
        );
        assert!(
            long > 2.0 * short,
            "{det}: 11 frames {long} s, 3 frames {short} s"
        );
    }

    let (code, stdout, stderr) = run(&["sweep", s(&config), "--plan", "--shards", "4"]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(
        stdout.lines().filter(|l| l.starts_with("shard ")).count(),
        4,
        "{stdout}"
    );
    let balance = stdout.lines().find(|l| l.starts_with("balance")).unwrap();
    assert!(balance.contains("4 shards: makespan"), "{balance}");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a sweep run three ways, 16 s (the merge's failure and bad-shard paths stay in the command)"]
fn shards_run_apart_and_their_merge_equals_a_local_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let config = small_config(tmp.path(), &carried_kitti(), 10);
    let local = tmp.path().join("local");
    let (code, _, stderr) = run(&["sweep", s(&config), "--jobs", "2", "--out", s(&local)]);
    assert_eq!(code, 0, "{stderr}");

    let sharded = tmp.path().join("sharded");
    // Shard 0 from --shard, shard 1 from Slurm's array variables.
    let (code, stdout, stderr) =
        run(&["sweep", s(&config), "--shard", "0/3", "--out", s(&sharded)]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("shard 0/3"), "{stdout}");
    let (code, stdout, stderr) = output(
        vobench()
            .args(["sweep", s(&config), "--out", s(&sharded)])
            .env("SLURM_ARRAY_TASK_ID", "1")
            .env("SLURM_ARRAY_TASK_COUNT", "3"),
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("shard 1/3"), "{stdout}");
    // Tasks never write the shared records.jsonl or the summary.
    assert!(!sharded.join("records.jsonl").exists());
    assert!(!sharded.join("summary.json").exists());

    // The merge refuses while shard 2 is missing, naming its jobs and shard, and writes nothing.
    let (code, _, stderr) = run(&["merge", s(&sharded)]);
    assert_eq!(code, 6, "{stderr}");
    assert!(
        stderr.contains("shard 2") && stderr.contains("no record"),
        "{stderr}"
    );
    assert!(!sharded.join("records.jsonl").exists());

    let (code, _, stderr) = run(&["sweep", s(&config), "--shard", "2/3", "--out", s(&sharded)]);
    assert_eq!(code, 0, "{stderr}");
    // A shard run again (a requeued task) redoes nothing.
    let (code, stdout, stderr) =
        run(&["sweep", s(&config), "--shard", "1/3", "--out", s(&sharded)]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("resumed, 0 run, 0 failed"), "{stdout}");
    // What a task cancelled mid-write leaves (a record's temporary, a named write probe): the
    // merge, which runs when every task has ended, removes them.
    let jobs = sharded.join("jobs");
    std::fs::write(
        jobs.join(".0123456789abcdef.json.tmp4242-000000001-0"),
        b"{",
    )
    .unwrap();
    std::fs::write(jobs.join(".vobench-write-probe.tmp4242"), b"").unwrap();

    let (code, stdout, stderr) = run(&["sweep", s(&config), "--out", s(&sharded), "--merge"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains(&format!("merged     {SMALL_JOBS} records")),
        "{stdout}"
    );
    assert_complete(&sharded);
    assert_eq!(
        summary_without_timings(&local),
        summary_without_timings(&sharded)
    );
    assert_eq!(record_ids(&local), record_ids(&sharded));
    let csv = |d: &Path| std::fs::read_to_string(d.join("summary.csv")).unwrap();
    assert_eq!(csv(&local).lines().next(), csv(&sharded).lines().next());
    assert_eq!(csv(&local).lines().count(), csv(&sharded).lines().count());
}

#[test]
fn bad_shards_foreign_folders_missing_slurm_and_empty_plans_have_their_own_codes() {
    let tmp = tempfile::tempdir().unwrap();
    let config = small_config(tmp.path(), &carried_kitti(), 2);
    let out = tmp.path().join("run");
    for bad in ["3/2", "0/0", "x/4"] {
        let (code, _, stderr) = run(&["sweep", s(&config), "--shard", bad, "--out", s(&out)]);
        assert_eq!(code, 7, "{bad}: {stderr}");
        assert!(stderr.contains("shard"), "{stderr}");
    }
    let (code, _, stderr) = output(
        vobench()
            .args(["sweep", s(&config), "--out", s(&out)])
            .env("SLURM_ARRAY_TASK_ID", "4")
            .env("SLURM_ARRAY_TASK_COUNT", "4"),
    );
    assert_eq!(code, 7, "{stderr}");
    assert!(!out.exists(), "nothing written for a bad shard");

    // A run folder of another config.
    let (code, _, stderr) = run(&["sweep", s(&config), "--shard", "0/2", "--out", s(&out)]);
    assert_eq!(code, 0, "{stderr}");
    let other = tmp.path().join("other.json");
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("\"seed\": 3", "\"seed\": 4");
    std::fs::write(&other, text).unwrap();
    for args in [
        vec!["sweep", s(&other), "--shard", "1/2", "--out", s(&out)],
        vec!["sweep", s(&other), "--out", s(&out), "--merge"],
        vec!["slurm", "submit", s(&other), "--out", s(&out), "--dry-run"],
    ] {
        let (code, _, stderr) = run(&args);
        assert_eq!(code, 8, "{args:?}: {stderr}");
        assert!(stderr.contains("another configuration"), "{stderr}");
    }

    // No sbatch on PATH; then an sbatch but no Slurm configuration.
    let fresh = tmp.path().join("fresh");
    let empty_path = tmp.path().join("bin-empty");
    std::fs::create_dir_all(&empty_path).unwrap();
    let (code, _, stderr) = output(
        vobench()
            .args(["slurm", "submit", s(&config), "--out", s(&fresh)])
            .env("PATH", &empty_path),
    );
    assert_eq!(code, 9, "{stderr}");
    assert!(stderr.contains("sbatch not found"), "{stderr}");
    let defaults = [
        "/etc/slurm/slurm.conf",
        "/etc/slurm-llnl/slurm.conf",
        "/run/slurm/conf/slurm.conf",
        "/var/spool/slurmd/conf-cache/slurm.conf",
    ];
    if defaults.iter().all(|p| !Path::new(p).exists()) {
        let fake = tmp.path().join("bin-fake");
        std::fs::create_dir_all(&fake).unwrap();
        let sbatch = fake.join("sbatch");
        std::fs::write(&sbatch, "#!/bin/sh\necho 1\n").unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&sbatch, std::fs::Permissions::from_mode(0o755)).unwrap();
        let (code, _, stderr) = output(
            vobench()
                .args(["slurm", "submit", s(&config), "--out", s(&fresh)])
                .env("PATH", &fake)
                .env_remove("SLURM_CONF"),
        );
        assert_eq!(code, 9, "{stderr}");
        assert!(stderr.contains("SLURM_CONF is unset"), "{stderr}");
    }
    assert!(!fresh.exists(), "nothing written before the checks");

    // A plan without jobs: its only experiment is VO runs, at no resolution.
    let empty = tmp.path().join("empty.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&config).unwrap()).unwrap();
    v["vo"] = serde_json::json!({"enabled": false, "resolutions": []});
    v["experiments"] = serde_json::json!([{"name": "none", "per_image": false, "vo": true}]);
    std::fs::write(&empty, v.to_string()).unwrap();
    let (code, _, stderr) = run(&[
        "slurm",
        "submit",
        s(&empty),
        "--out",
        s(&fresh),
        "--dry-run",
    ]);
    assert_eq!(code, 10, "{stderr}");
    assert!(stderr.contains("no jobs"), "{stderr}");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a shard run on bad data and its merge, 6 s (the merge's bad-shard and exit-code test stays in the command)"]
fn a_job_that_fails_on_bad_data_leaves_a_failure_record_the_merge_lists() {
    let tmp = tempfile::tempdir().unwrap();
    // The carried excerpt with frame 5's left image broken.
    let kitti = tmp.path().join("kitti");
    vo_dataset::testdata::copy_tree(&carried_kitti(), &kitti).unwrap();
    std::fs::write(kitti.join("sequences/06/image_0/000005.png"), b"not a png").unwrap();
    let config = small_config(tmp.path(), &kitti, 10);
    let out = tmp.path().join("run");
    let (code, stdout, stderr) = run(&["sweep", s(&config), "--shard", "0/1", "--out", s(&out)]);
    assert_ne!(code, 0, "{stdout}");
    assert!(stderr.contains("6 job(s) failed"), "{stderr}");
    let failures = job_files(&out, ".failed.json");
    assert_eq!(failures.len(), 6, "3 detectors × 2 degradations of scene b");
    let failure: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("jobs").join(&failures[0])).unwrap(),
    )
    .unwrap();
    assert_eq!(failure["bad_input"], true);
    assert!(
        failure["error"].as_str().unwrap().contains("000005.png"),
        "{failure}"
    );
    let (code, _, stderr) = run(&["merge", s(&out)]);
    assert_eq!(code, 6, "{stderr}");
    assert!(
        stderr.contains("6 of 21 planned jobs have no record"),
        "{stderr}"
    );
    assert!(
        stderr.contains("failed:") && stderr.contains("000005.png"),
        "{stderr}"
    );
    let (code, stdout, _) = run(&["slurm", "status", s(&out)]);
    assert_eq!(code, 6);
    assert!(
        stdout.contains("15 done, 6 without a record (6 failed)"),
        "{stdout}"
    );
}

/// The checkout's `scripts/slurm-local.sh`.
fn slurm_local(action: &str, state: &Path) -> (i32, String, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm-local.sh");
    output(
        Command::new("bash")
            .arg(script)
            .arg(action)
            .env("VOBENCH_SLURM_DIR", state),
    )
}

/// Stops the cluster when the test ends, passed or not.
struct Cluster {
    state: PathBuf,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let (code, _, stderr) = slurm_local("stop", &self.state);
        if code != 0 {
            eprintln!("slurm-local stop: {stderr}");
        }
    }
}

fn slurm(conf: &Path, program: &str, args: &[&str]) -> (i32, String, String) {
    output(Command::new(program).args(args).env("SLURM_CONF", conf))
}

fn wait_until(limit_s: u64, what: &str, mut done: impl FnMut() -> bool) {
    let t0 = std::time::Instant::now();
    while !done() {
        assert!(
            t0.elapsed().as_secs() < limit_s,
            "timed out after {limit_s} s waiting for {what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a real Slurm cluster, five detectors' sweep"]
fn a_real_slurm_cluster_runs_the_sweep_through_a_cancel_and_requeue() {
    let state = PathBuf::from("/tmp/vobench-slurm-test");
    let (code, stdout, stderr) = slurm_local("start", &state);
    if code == 3 {
        eprintln!(
            "NOTE: the Slurm cluster test did NOT run: this machine cannot install or start \
             Slurm ({}). Nothing was checked on a cluster.",
            stderr.trim()
        );
        return;
    }
    let cluster = Cluster {
        state: state.clone(),
    };
    assert_eq!(code, 0, "slurm-local start: {stdout}{stderr}");
    let conf = cluster.state.join("slurm.conf");

    let tmp = tempfile::tempdir().unwrap();
    let config = small_config_of(
        tmp.path(),
        &carried_kitti(),
        10,
        &["fast", "gftt", "orb", "brisk", "kaze"],
    );
    let local = tmp.path().join("local");
    let (code, _, stderr) = run(&["sweep", s(&config), "--jobs", "2", "--out", s(&local)]);
    assert_eq!(code, 0, "{stderr}");

    let out = tmp.path().join("cluster");
    let (code, stdout, stderr) = output(
        vobench()
            .args([
                "slurm",
                "submit",
                s(&config),
                "--out",
                s(&out),
                "--tasks",
                "4",
            ])
            .args([
                "--max-running",
                "2",
                "--cpus-per-task",
                "1",
                "--time",
                "00:10:00",
            ])
            .env("SLURM_CONF", &conf),
    );
    assert_eq!(code, 0, "{stderr}");
    let id_after = |prefix: &str| -> String {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(prefix))
            .and_then(|l| l.split_whitespace().next())
            .unwrap_or_else(|| panic!("no {prefix:?} in {stdout}"))
            .to_string()
    };
    let array = id_after("array job  ");
    let merge = id_after("merge job  ");

    // Cancel a task while it runs (two run at a time, so others are still pending and the
    // merge cannot start yet), then requeue it.
    let mut cancelled = None;
    wait_until(60, "a running task", || {
        let (_, text, _) = slurm(
            &conf,
            "squeue",
            &["-h", "-j", &array, "-t", "R", "-o", "%i"],
        );
        cancelled = text
            .lines()
            .map(str::trim)
            .find(|l| l.contains('_'))
            .map(String::from);
        cancelled.is_some()
    });
    let task = cancelled.unwrap();
    let (code, _, stderr) = slurm(&conf, "scancel", &[&task]);
    assert_eq!(code, 0, "scancel {task}: {stderr}");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let (code, _, stderr) = slurm(&conf, "scontrol", &["requeue", &task]);
    assert_eq!(code, 0, "scontrol requeue {task}: {stderr}");

    wait_until(300, "the array and the merge job to end", || {
        let (_, text, _) = slurm(&conf, "squeue", &["-h", "-j", &format!("{array},{merge}")]);
        text.trim().is_empty()
    });
    let logs = out.join("slurm/logs");
    let merge_log = std::fs::read_to_string(logs.join(format!("merge-{merge}.out"))).unwrap();
    assert!(
        merge_log.contains(&format!("merged     {CLUSTER_JOBS} records")),
        "{merge_log}"
    );
    // The cancelled task ran twice: its log holds both starts.
    let shard = task.rsplit('_').next().unwrap();
    let task_log = std::fs::read_to_string(logs.join(format!("task-{array}_{shard}.out"))).unwrap();
    assert!(
        task_log.contains("restart 1"),
        "the requeued task did not run again:\n{task_log}"
    );

    assert_complete(&out);
    assert_eq!(
        summary_without_timings(&local),
        summary_without_timings(&out)
    );
    let (code, stdout, stderr) = output(
        vobench()
            .args(["slurm", "status", s(&out)])
            .env("SLURM_CONF", &conf),
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains(&format!("{CLUSTER_JOBS} done, 0 without a record")),
        "{stdout}"
    );

    // The paper's study (reduced) the same way: the array, then reproduce --from-sweep.
    let study = tmp.path().join("study");
    let (code, stdout, stderr) = output(
        vobench()
            .args(["reproduce", "--slurm", "--config"])
            .arg(common::reduced_paper_config(
                tmp.path(),
                &carried_kitti().to_string_lossy(),
                &["fast", "gftt"],
                6,
            ))
            .args(["--out", s(&study), "--tasks", "2"])
            .env("SLURM_CONF", &conf),
    );
    assert_eq!(code, 0, "{stderr}");
    let (array, after) = (
        stdout
            .lines()
            .find_map(|l| l.strip_prefix("array job  "))
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .to_string(),
        stdout
            .lines()
            .find_map(|l| l.strip_prefix("merge job  "))
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .to_string(),
    );
    wait_until(300, "the study's jobs to end", || {
        let (_, text, _) = slurm(&conf, "squeue", &["-h", "-j", &format!("{array},{after}")]);
        text.trim().is_empty()
    });
    let log = std::fs::read_to_string(study.join(format!("slurm/logs/merge-{after}.out"))).unwrap();
    assert!(log.contains("report     "), "{log}");
    let report = std::fs::read_to_string(study.join("report.md")).unwrap();
    assert!(report.contains("cluster run of 2 task(s)"));
    for table in [
        "table2_left_keypoints.csv",
        "table7_timings.csv",
        "table_drift.csv",
    ] {
        assert!(study.join("tables").join(table).is_file(), "{table}");
    }

    // An external detector in a task that is cancelled: nothing it started outlives the task.
    let marker = format!("slurm-hang-{}", std::process::id());
    let fake = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../vo-vision/tests/detectors/fake_detector.py");
    let hang = serde_json::json!({
        "name": "external-cancel",
        "datasets": [{ "kitti_root": carried_kitti().to_string_lossy(), "sequence": "06",
                       "first": 0, "last": 3, "scenes": [{"label": "a", "frames": [0]}] }],
        "detectors": [{ "detector": "external", "name": marker,
                        "command": ["python3", fake.to_string_lossy(), "hang", "0", marker],
                        "timeout_ms": 600000 }],
        "resolutions": ["native"],
        "degradations": [{"kind": "none"}],
        "vo": {"enabled": false}
    });
    let hang_config = tmp.path().join("hang.json");
    std::fs::write(&hang_config, hang.to_string()).unwrap();
    let hang_out = tmp.path().join("hang");
    let (code, stdout, stderr) = output(
        vobench()
            .args([
                "slurm",
                "submit",
                s(&hang_config),
                "--out",
                s(&hang_out),
                "--tasks",
                "1",
            ])
            .args(["--time", "00:10:00"])
            .env("SLURM_CONF", &conf),
    );
    assert_eq!(code, 0, "{stderr}");
    let array = stdout
        .lines()
        .find_map(|l| l.strip_prefix("array job  "))
        .and_then(|l| l.split_whitespace().next())
        .unwrap()
        .to_string();
    let detectors = || {
        let out = Command::new("pgrep")
            .args(["-f", &marker])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .count()
    };
    wait_until(60, "the task's external detector to start", || {
        detectors() > 0
    });
    let (code, _, stderr) = slurm(&conf, "scancel", &[&array]);
    assert_eq!(code, 0, "scancel {array}: {stderr}");
    wait_until(60, "the cancelled task to end", || {
        let (_, text, _) = slurm(&conf, "squeue", &["-h", "-j", &array]);
        text.trim().is_empty()
    });
    wait_until(10, "the cancelled task's detector to be gone", || {
        detectors() == 0
    });
    drop(cluster);
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): a reduced study through Slurm"]
fn reproduce_builds_its_tables_from_a_sharded_run_and_submits_itself_to_slurm() {
    let tmp = tempfile::tempdir().unwrap();
    let config = common::reduced_paper_config(
        tmp.path(),
        &carried_kitti().to_string_lossy(),
        &["fast", "gftt"],
        6,
    );
    // The study run here, for reference.
    let here = tmp.path().join("here");
    let (code, _, stderr) = run(&[
        "reproduce",
        "--config",
        s(&config),
        "--out",
        s(&here),
        "--jobs",
        "2",
    ]);
    assert_eq!(code, 0, "{stderr}");

    // The same sweep as two shards into one folder, then the tables from it.
    let sweep = here.join("sweep");
    let (config_json, run_dir) = (sweep.join("config.json"), tmp.path().join("sharded"));
    for k in 0..2 {
        let (code, _, stderr) = run(&[
            "sweep",
            s(&config_json),
            "--shard",
            &format!("{k}/2"),
            "--out",
            s(&run_dir),
            "--isolate-table7-memory",
        ]);
        assert_eq!(code, 0, "{stderr}");
    }
    let from = tmp.path().join("from-sweep");
    let (code, stdout, stderr) =
        run(&["reproduce", "--from-sweep", s(&run_dir), "--out", s(&from)]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("merged"), "{stdout}");
    let report = std::fs::read_to_string(from.join("report.md")).unwrap();
    assert!(
        report.contains("cluster run of 2 task(s)"),
        "the report says where its sweep ran"
    );
    // Every table that holds no timing is the same as the local study's.
    let mut compared = 0;
    for e in std::fs::read_dir(here.join("tables")).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        if !name.ends_with(".csv") {
            continue;
        }
        let text = |d: &Path| std::fs::read_to_string(d.join("tables").join(&name)).unwrap();
        let (a, b) = (text(&here), text(&from));
        assert_eq!(a.lines().count(), b.lines().count(), "{name}");
        let text = a.to_lowercase();
        let timed = ["(ms)", " ms", "_ms", "cpu", "(mb)", "time"]
            .iter()
            .any(|w| text.contains(w));
        if !timed {
            assert_eq!(a, b, "{name}");
            compared += 1;
        }
    }
    assert!(compared >= 3, "{compared} timing-free tables compared");

    // reproduce --slurm --dry-run: the array runs the sweep shards with Table 7's memory
    // isolated, and the job after it builds the report from the merged run.
    let (code, stdout, stderr) = run(&[
        "reproduce",
        "--slurm",
        "--config",
        s(&config),
        "--out",
        s(&tmp.path().join("slurm")),
        "--tasks",
        "3",
        "--dry-run",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("#SBATCH --array=0-2"), "{stdout}");
    assert!(stdout.contains("--isolate-table7-memory"), "{stdout}");
    assert!(stdout.contains("reproduce --from-sweep"), "{stdout}");
    assert!(stdout.contains("--dependency=afterany"), "{stdout}");
}
