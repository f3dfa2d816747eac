//! `vobench compare`: a sweep's VO runs on three windows, as the three-window table
//! was, cannot resolve any pair of detectors, and the command says so rather than ranking them.

use std::path::Path;
use std::process::Command;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_vobench"))
        .args(args)
        .output()
        .expect("vobench runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// FAST, GFTT and ORB on the carried frames 0–8 in three windows of three frames.
fn windowed_sweep(dir: &Path) -> std::path::PathBuf {
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = serde_json::json!({
        "name": "compare-test",
        "datasets": [{ "name": "kitti06", "kitti_root": kitti.to_string_lossy(), "sequence": "06",
                       "first": 0, "last": 8 }],
        "detectors": [{ "detector": "fast" }, { "detector": "gftt" }, { "detector": "orb" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"], "windows": { "length_frames": 3 } },
        "experiments": [{ "name": "vo", "per_image": false, "vo": true }]
    });
    sweep(dir, &config)
}

/// Runs `vobench sweep` on `config` (written beside its run folder) with two workers; returns
/// the run folder.
fn sweep(dir: &Path, config: &serde_json::Value) -> std::path::PathBuf {
    let path = dir.join("config.json");
    std::fs::write(&path, config.to_string()).unwrap();
    let out = dir.join("run");
    let (code, stdout, stderr) = run(&[
        "sweep",
        path.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    out
}

#[test]
fn three_windows_cannot_resolve_a_pair_and_the_tables_say_so() {
    let tmp = tempfile::tempdir().unwrap();
    let out = windowed_sweep(tmp.path());
    let out = out.to_str().unwrap();

    let (code, stdout, stderr) = run(&["compare", out, "--metric", "ape"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("3 methods on 3 units"), "{stdout}");
    assert!(stdout.contains("kitti06 frames 3–5"), "{stdout}");
    // Exact two-sided Wilcoxon on 3 units: at best p = 0.25, ×3 pairs under Holm.
    assert_eq!(
        stdout.matches("cannot be resolved with 3 units").count(),
        3,
        "{stdout}"
    );
    assert!(stdout.contains("0 of 3 pairs resolved"), "{stdout}");
    assert!(stdout.contains("not more trials"), "{stdout}");

    let (code, json, stderr) = run(&["compare", out, "--metric", "frame_ms", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["metric"], "frame_ms");
    assert_eq!(v["units"].as_array().unwrap().len(), 3);
    let pairs = v["comparison"]["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 3);
    for p in pairs {
        assert_eq!(p["verdict"]["verdict"], "cannot_resolve", "{p}");
    }
    for c in v["cells"].as_array().unwrap() {
        assert_eq!(c["summary"]["units"], 3, "{c}");
        // A bootstrap interval of a mean lies within the values resampled (to the rounding
        // of a mean of equal values).
        let values: Vec<f64> = c["unit_values"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let (min, max) = values
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        let ci = &c["summary"]["ci"];
        let (low, high) = (ci["low"].as_f64().unwrap(), ci["high"].as_f64().unwrap());
        let slack = 1e-12 * max.abs();
        assert!(
            min - slack <= low && low <= high && high <= max + slack,
            "{c}"
        );
    }

    // t_rel needs 100 m segments, which windows of 3 frames do not have: the error names the
    // record, and exits as bad input.
    let (code, _, stderr) = run(&["compare", out, "--metric", "t_rel"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("100 m segment"), "{stderr}");
    let (code, _, stderr) = run(&["compare", out, "--metric", "speed"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("ape, t_rel, rpe, frame_ms, lost"),
        "{stderr}"
    );
    let missing = tmp.path().join("nothing-here");
    let (code, _, stderr) = run(&["compare", missing.to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("nothing-here"), "{stderr}");
}

#[test]
fn dose_response_prints_each_detectors_curve_and_writes_its_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = serde_json::json!({
        "name": "dose-test",
        "datasets": [{ "name": "kitti06", "kitti_root": kitti.to_string_lossy(), "sequence": "06",
                       "first": 0, "last": 5 }],
        "detectors": [{ "detector": "fast" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"], "windows": { "length_frames": 3 },
                "dose_response": [{ "kind": "motion_blur", "levels": [9] }] },
        "experiments": [{ "name": "vo", "per_image": false, "vo": true }]
    });
    let out = sweep(tmp.path(), &config);
    let csv = tmp.path().join("dose.csv");
    let stem = tmp.path().join("figures/dose");
    let (code, stdout, stderr) = run(&[
        "dose-response",
        out.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--figure",
        stem.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("## FAST under motion_blur"), "{stdout}");
    assert!(stdout.contains("| 0 (clean) |"), "{stdout}");
    assert!(stdout.contains("| 9 |"), "{stdout}");
    assert!(stdout.contains("robustness"), "{stdout}");
    let csv = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(
        rows.len(),
        3,
        "a header, the clean level and one severity: {csv}"
    );
    assert!(rows[2].starts_with("\"FAST\",motion_blur,9,"), "{csv}");
    // The figure: FAST's curve with its interval beside it.
    let svg = std::fs::read_to_string(tmp.path().join("figures/dose_motion_blur.svg")).unwrap();
    assert!(svg.contains("Dose-response: motion blur"), "{svg}");
    assert!(svg.contains("FAST 95 % CI"), "the interval's legend entry");
    assert!(tmp.path().join("figures/dose_motion_blur.png").is_file());

    // A share outside (0, 1] is bad input (exit 3).
    let (code, _, stderr) = run(&["dose-response", out.to_str().unwrap(), "--lost-share", "0"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("--lost-share"), "{stderr}");
}

#[test]
fn pareto_lists_each_detectors_front_with_the_table1_setting_marked_and_draws_it() {
    let tmp = tempfile::tempdir().unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = serde_json::json!({
        "name": "pareto-test",
        "datasets": [{ "name": "kitti06", "kitti_root": kitti.to_string_lossy(), "sequence": "06",
                       "first": 0, "last": 5 }],
        "detectors": [{ "detector": "fast", "grid": { "threshold": [10, 60] } },
                      { "detector": "gftt" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"], "windows": { "length_frames": 3 } },
        "experiments": [{ "name": "vo", "per_image": false, "vo": true }]
    });
    let out = sweep(tmp.path(), &config);
    let stem = tmp.path().join("figures/pareto");
    let csv = tmp.path().join("pareto.csv");
    let (code, stdout, stderr) = run(&[
        "pareto",
        out.to_str().unwrap(),
        "--figure",
        stem.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("3 settings on 2 units"), "{stdout}");
    // FAST's Table 1 threshold (10) is marked; a threshold of 60 keeps far fewer corners, so
    // it is faster: it is on FAST's front whatever its accuracy.
    let row = |setting: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with(&format!("| FAST | {setting} |")))
            .unwrap_or_else(|| panic!("no FAST {setting} row: {stdout}"))
            .to_string()
    };
    assert!(
        row("threshold=10").ends_with("| yes |"),
        "{}",
        row("threshold=10")
    );
    let fast60 = row("threshold=60");
    let fast60: Vec<&str> = fast60.split(" | ").map(str::trim).collect();
    assert_eq!(fast60[4], "yes", "{fast60:?}");
    assert!(stdout.contains("| GFTT | configured |"), "{stdout}");
    let csv = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(
        csv.contains("\"FAST threshold=60\",fast,\"threshold=60\","),
        "{csv}"
    );
    let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
    assert!(svg.contains("real-time budget 400 ms"), "the budget line");
    assert!(svg.contains("30 Hz"), "the 30 Hz line");
    assert!(
        svg.contains("Table 1 setting"),
        "the Table 1 mark in the legend"
    );
    assert!(stem.with_extension("png").is_file());

    // Time is the other axis, not an accuracy.
    let (code, _, stderr) = run(&["pareto", out.to_str().unwrap(), "--metric", "frame_ms"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("--metric frame_ms"), "{stderr}");

    // A grid key the detector does not have is refused before any job runs, naming it.
    let mut bad = config.clone();
    bad["detectors"][1]["grid"] = serde_json::json!({ "threshold": [10] });
    let path = tmp.path().join("bad.json");
    std::fs::write(&path, bad.to_string()).unwrap();
    let (code, _, stderr) = run(&["sweep", path.to_str().unwrap(), "--plan"]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("detectors[1].grid.threshold"), "{stderr}");
    assert!(
        stderr.contains("GFTT has no parameter \"threshold\""),
        "{stderr}"
    );
}

/// `n` renderings of the synthetic straight route, `frames` frames each, as datasets: each
/// rendering seed a new world, so each rendering is a unit of its own.
fn renderings(dir: &Path, n: u64, frames: usize) -> Vec<serde_json::Value> {
    (1..=n)
        .map(|seed| {
            serde_json::json!({
                "name": format!("straight-s{seed}"),
                "kitti_root": dir.join(format!("straight-s{seed}")).to_string_lossy(),
                "sequence": "00",
                "synthetic": { "route": "straight", "frames": frames, "seed": seed }
            })
        })
        .collect()
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): ten renderings, 15 s"]
fn noise_injected_into_one_method_is_resolved_in_the_right_direction() {
    let tmp = tempfile::tempdir().unwrap();
    // Ten renderings, FAST on clean images and under Gaussian noise of σ 24 grey levels: the
    // noise must come out as a resolved difference, in the right direction. (On six, one
    // rendering of six went the other way by a little: p = 0.0625, not resolved.)
    let config = serde_json::json!({
        "name": "injected",
        "datasets": renderings(tmp.path(), 10, 6),
        "detectors": [{ "detector": "fast" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"] },
        "experiments": [{ "name": "vo", "per_image": false, "vo": true,
                          "dose_response": [{ "kind": "gaussian_noise", "levels": [24] }] }]
    });
    let out = sweep(tmp.path(), &config);
    let (code, stdout, stderr) = run(&["compare", out.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["units"].as_array().unwrap().len(), 10);
    let pair = &report["comparison"]["pairs"][0];
    assert_eq!(pair["a"], "FAST");
    assert_eq!(pair["b"], "FAST gaussian_noise 24");
    assert_eq!(pair["verdict"]["verdict"], "a_lower", "{pair}");
}

#[test]
fn trials_of_one_run_resolve_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    // One run of each detector with eight RANSAC trials is one unit: nothing can be resolved,
    // however far apart the trials put the detectors.
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = serde_json::json!({
        "name": "trials-only",
        "trials": 8,
        "datasets": [{ "name": "kitti06", "kitti_root": kitti.to_string_lossy(), "sequence": "06",
                       "first": 0, "last": 4 }],
        "detectors": [{ "detector": "fast" }, { "detector": "orb" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"] },
        "experiments": [{ "name": "vo", "per_image": false, "vo": true }]
    });
    let trials_dir = tmp.path().join("trials");
    std::fs::create_dir_all(&trials_dir).unwrap();
    let out = sweep(&trials_dir, &config);
    for metric in ["ape", "frame_ms"] {
        let (code, stdout, stderr) = run(&["compare", out.to_str().unwrap(), "--metric", metric]);
        assert_eq!(code, 0, "{stderr}");
        assert!(
            stdout.contains("| 8 × 1 |"),
            "eight trials of one unit: {stdout}"
        );
        assert!(stdout.contains("0 of 1 pairs resolved"), "{stdout}");
        assert!(
            stdout.contains("1 unit cannot resolve any pair, whatever they measure"),
            "{stdout}"
        );
    }
}

#[test]
fn report_writes_each_sections_tables_and_figures_and_compares_only_the_configured_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let run_dir = crate::common::small_study(tmp.path());
    let out = tmp.path().join("report");
    let (code, stdout, stderr) = run(&[
        "report",
        run_dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--resamples",
        "500",
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let headings: Vec<&str> = md.lines().filter(|l| l.starts_with("## ")).collect();
    assert_eq!(
        headings,
        [
            "## Which detector: the clean runs at the configured parameters",
            "## Dose-response: APE after SE(3) alignment, RMSE (mm)",
            "## Accuracy against time: APE after SE(3) alignment, RMSE (mm)",
            "## Planned and measured cost",
        ],
        "{md}"
    );
    // The comparison holds the two detectors' own runs only: not FAST's blurred runs nor
    // GFTT's second setting, which have sections of their own.
    let ape: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("tables/compare_ape.json")).unwrap(),
    )
    .unwrap();
    let methods: Vec<&str> = ape["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["method"].as_str().unwrap())
        .collect();
    assert_eq!(methods, ["FAST", "GFTT"], "{ape}");
    assert_eq!(ape["units"].as_array().unwrap().len(), 3);
    for c in ape["cells"].as_array().unwrap() {
        assert_eq!(c["summary"]["trials"], 6, "2 trials × 3 units: {c}");
    }
    assert!(md.contains("3 units cannot resolve any pair"), "{md}");
    // t_rel needs 100 m: said, not failed.
    assert!(md.contains("not compared"), "{md}");
    assert!(md.contains("100 m segment"), "{md}");
    // The dose-response: FAST's clean and blurred levels, its breakdown; the front: GFTT's two
    // settings and FAST's one.
    assert!(md.contains("| FAST | motion_blur |"), "{md}");
    let pareto = std::fs::read_to_string(out.join("tables/pareto.csv")).unwrap();
    assert_eq!(pareto.lines().count(), 4, "{pareto}");
    assert!(pareto.contains("\"GFTT max_corners=300\""), "{pareto}");
    for f in ["dose_motion_blur", "pareto"] {
        for ext in ["svg", "png"] {
            let p = out.join(format!("figures/{f}.{ext}"));
            assert!(p.is_file(), "{}", p.display());
        }
    }
    // The cost: every record counted once, and the plan's prediction beside the measurement.
    let records = std::fs::read_to_string(run_dir.join("records.jsonl"))
        .unwrap()
        .lines()
        .count();
    let all = md
        .lines()
        .find(|l| l.starts_with("| all |"))
        .unwrap_or_else(|| panic!("no total row: {md}"));
    let cells: Vec<&str> = all.split('|').map(str::trim).collect();
    assert_eq!(cells[2], records.to_string(), "{all}");
    let (planned, measured): (f64, f64) = (cells[3].parse().unwrap(), cells[4].parse().unwrap());
    assert!(planned > 0.0 && measured > 0.0, "{all}");
    // Every table is in tables/, and in the HTML page under its id, with both figures inlined.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let mut tables = 0;
    for e in std::fs::read_dir(out.join("tables")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            let id = p.file_stem().unwrap().to_string_lossy().into_owned();
            assert!(html.contains(&format!("<table id=\"{id}\">")), "{id}");
            tables += 1;
        }
    }
    // 4 metrics × (ranking, pairs); breakdowns and one curve; the settings; the cost.
    assert_eq!(tables, 4 * 2 + 2 + 1 + 1);
    assert_eq!(html.matches("<svg class=\"figure\"").count(), 2);
    assert!(!html.contains("<script"));

    // A folder without records names the file.
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let (code, _, stderr) = run(&["report", empty.to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("records.jsonl"), "{stderr}");
}

#[test]
#[ignore = "slow tier (.ci/run runs it: cargo test --release -- --ignored): 800 runs on ten renderings, 235 s of CPU"]
fn methods_that_do_not_differ_are_not_resolved_in_at_least_95_percent_of_studies() {
    use vo_harness::sweep::Record;
    use vo_harness::units::{unit_table, UnitMetric};
    use vo_metrics::comparison::{compare_methods, ComparisonOptions, MethodUnits, Verdict};
    // Whole studies repeated with fresh seeds: FAST on ten renderings, clean and under
    // Gaussian noise of σ 8 (whose noise follows the trial), 2 × STUDIES trials each. Study s
    // compares trial 2s with trial 2s + 1 of one method as two "methods" on the same units:
    // they differ only by their seeds (RANSAC's, and the noise's), as two detectors that do
    // not differ would, so each verdict is a draw under the null.
    const STUDIES: usize = 20;
    let tmp = tempfile::tempdir().unwrap();
    let config = serde_json::json!({
        "name": "null",
        "trials": 2 * STUDIES,
        "datasets": renderings(tmp.path(), 10, 6),
        "detectors": [{ "detector": "fast" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"] },
        "experiments": [{ "name": "vo", "per_image": false, "vo": true,
                          "dose_response": [{ "kind": "gaussian_noise", "levels": [8] }] }]
    });
    let out = sweep(tmp.path(), &config);
    let records: Vec<Record> = std::fs::read_to_string(out.join("records.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let table = unit_table(&records, UnitMetric::Ape).unwrap();
    assert_eq!(table.units.len(), 10);
    let mut options = ComparisonOptions::default();
    options.bootstrap.resamples = 999;
    for method in &table.methods {
        let trial = |t: usize| -> Vec<f64> { method.trials.iter().map(|u| u[t]).collect() };
        let mut resolved = 0;
        let mut differing = 0;
        for s in 0..STUDIES {
            let (a, b) = (trial(2 * s), trial(2 * s + 1));
            differing += usize::from(a != b);
            let c = compare_methods(
                &[
                    MethodUnits {
                        name: "A",
                        unit_values: &a,
                    },
                    MethodUnits {
                        name: "B",
                        unit_values: &b,
                    },
                ],
                &options,
            )
            .unwrap();
            resolved += usize::from(matches!(
                c.pairs[0].verdict,
                Verdict::ALower | Verdict::BLower
            ));
        }
        eprintln!(
            "{}: {resolved} of {STUDIES} null studies resolved ({differing} with differing trials)",
            method.method
        );
        assert!(
            resolved * 20 <= STUDIES,
            "{}: {resolved} of {STUDIES} null studies resolved a difference",
            method.method
        );
        if method.method.contains("gaussian_noise") {
            // The noise's seeds follow the trial: its trials differ, so the null is tested,
            // not passed for want of any difference.
            assert_eq!(differing, STUDIES, "{}", method.method);
        }
    }
}

#[test]
fn a_sweep_with_both_back_ends_compares_each_detector_with_and_without_the_window() {
    let tmp = tempfile::tempdir().unwrap();
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let config = serde_json::json!({
        "name": "backends",
        "datasets": [{ "name": "kitti06", "kitti_root": kitti.to_string_lossy(), "sequence": "06",
                       "first": 0, "last": 8 }],
        "detectors": [{ "detector": "fast" }, { "detector": "orb" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"], "windows": { "length_frames": 3 },
                "backends": ["none", { "window": { "keyframes": 3 } }] },
        "experiments": [{ "name": "vo", "per_image": false, "vo": true }]
    });
    let out = sweep(tmp.path(), &config);
    let records: Vec<serde_json::Value> = std::fs::read_to_string(out.join("records.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // 2 detectors × 3 windows × 2 back-ends.
    assert_eq!(records.len(), 12);
    let windowed: Vec<_> = records
        .iter()
        .filter(|r| r["job"]["backend"]["window"]["keyframes"] == 3)
        .collect();
    assert_eq!(windowed.len(), 6);
    // The paper's pipeline writes its jobs as before (no back-end key: the same ids).
    assert!(records
        .iter()
        .filter(|r| r["job"].get("backend").is_none())
        .all(|r| !r["job_id"].as_str().unwrap().is_empty()));
    let (code, stdout, stderr) = run(&["compare", out.to_str().unwrap(), "--metric", "ape"]);
    assert_eq!(code, 0, "{stderr}");
    for method in ["FAST", "FAST + window", "ORB", "ORB + window"] {
        assert!(
            stdout.contains(&format!("| {method} |")),
            "{method}: {stdout}"
        );
    }
    // One back-end's runs alone: its two detectors, on the same three units.
    for (backend, kept, left_out) in [
        ("window", ["FAST + window", "ORB + window"], ["FAST", "ORB"]),
        ("none", ["FAST", "ORB"], ["FAST + window", "ORB + window"]),
    ] {
        let (code, stdout, stderr) = run(&[
            "compare",
            out.to_str().unwrap(),
            "--backend",
            backend,
            "--json",
        ]);
        assert_eq!(code, 0, "{stderr}");
        let json: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        let methods: Vec<&str> = json["cells"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["method"].as_str().unwrap())
            .collect();
        assert_eq!(methods.len(), 2, "{methods:?}");
        assert!(kept.iter().all(|m| methods.contains(m)), "{methods:?}");
        assert!(left_out.iter().all(|m| !methods.contains(m)), "{methods:?}");
        assert_eq!(json["units"].as_array().unwrap().len(), 3);
    }
    // The same sweep without the axis plans the paper's jobs under the same ids.
    let mut plain = config.clone();
    plain["vo"].as_object_mut().unwrap().remove("backends");
    plain["name"] = "plain".into();
    let plain_dir = tmp.path().join("plain");
    std::fs::create_dir_all(&plain_dir).unwrap();
    let plain_out = sweep(&plain_dir, &plain);
    let ids = |dir: &Path, window: bool| {
        let mut v: Vec<String> = std::fs::read_to_string(dir.join("records.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter(|r| r["job"].get("backend").is_some() == window)
            .map(|r| r["job_id"].as_str().unwrap().to_string())
            .collect();
        v.sort();
        v
    };
    assert_eq!(ids(&out, false), ids(&plain_out, false));
    // A back-end the sweep did not run is named.
    let (code, _, stderr) = run(&[
        "compare",
        plain_out.to_str().unwrap(),
        "--backend",
        "window",
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("no VO runs with the back-end window"),
        "{stderr}"
    );
}
