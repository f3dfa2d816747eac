//! Trials and windows: a VO study's units are non-overlapping windows of a range, every
//! detector on the same ones, with trials nested inside them; a record names its seeds, and the
//! same seeds give the same record.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use vo_config::{trial_seed, BenchConfig, DEFAULT_PNP_SEED};
use vo_harness::sweep::{plan_config, run_sweep, HarnessError, Record, SweepOptions, SweepOutcome};
use vo_harness::units::{unit_table, UnitMetric};

/// VO only, FAST and ORB over the carried frames `first`–`last`.
fn config(first: usize, last: usize, trials: u32, window: Option<usize>) -> BenchConfig {
    let kitti = vo_dataset::testdata::carried_kitti_root();
    let mut vo = serde_json::json!({ "enabled": true, "resolutions": ["native"] });
    if let Some(length) = window {
        vo["windows"] = serde_json::json!({ "length_frames": length });
    }
    let text = serde_json::json!({
        "name": "units-test",
        "trials": trials,
        "datasets": [{ "name": "kitti06", "kitti_root": kitti.to_string_lossy(), "sequence": "06",
                       "first": first, "last": last }],
        "detectors": [{ "detector": "fast" }, { "detector": "orb" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": vo,
        "experiments": [{ "name": "vo", "per_image": false, "vo": true }]
    })
    .to_string();
    vo_config::from_json_str(&text, "units-test").unwrap()
}

fn sweep(config: &BenchConfig, dir: &Path, out: &str) -> Vec<Record> {
    sweep_with_cache(config, dir, out, None).0
}

/// A sweep with an extraction cache of `cache_mb` (`None`: the default).
fn sweep_with_cache(
    config: &BenchConfig,
    dir: &Path,
    out: &str,
    cache_mb: Option<usize>,
) -> (Vec<Record>, SweepOutcome) {
    let out = dir.join(out);
    let options = SweepOptions {
        jobs: 2,
        out_dir: Some(out.clone()),
        extraction_cache_mb: cache_mb,
        ..SweepOptions::default()
    };
    let outcome = run_sweep(config, dir, &options).unwrap();
    assert!(outcome.failed.is_empty(), "{:?}", outcome.failed);
    let text = std::fs::read_to_string(out.join("records.jsonl")).unwrap();
    let records = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    (records, outcome)
}

/// Frames of `records` whose extraction was read from the cache.
fn shared_frames(records: &[Record]) -> usize {
    records
        .iter()
        .map(|r| match r {
            Record::Vo { measurement, .. } => measurement
                .frame_timings
                .iter()
                .filter(|t| t.extraction_shared)
                .count(),
            _ => 0,
        })
        .sum()
}

/// A VO record without its timings: what the same job with the same seeds must reproduce.
fn non_timing(r: &Record) -> serde_json::Value {
    let Record::Vo {
        job, measurement, ..
    } = r
    else {
        panic!("not a VO record: {r:?}");
    };
    serde_json::json!({
        "job": job, "frames": measurement.frames, "lost": measurement.lost_frames,
        "keypoints": measurement.mean_keypoints_left, "matches": measurement.mean_stereo_matches,
        "inliers": measurement.mean_pnp_inliers, "accuracy": measurement.accuracy,
        "series": measurement.series, "seeds": measurement.seeds,
    })
}

#[test]
fn windows_and_trials_run_every_detector_on_the_same_units_with_named_seeds() {
    let tmp = tempfile::tempdir().unwrap();
    // 11 frames in windows of 3: frames 0–2, 3–5, 6–8; frames 9 and 10 fill no window.
    let config = config(0, 10, 2, Some(3));
    let plan = plan_config(&config, tmp.path(), None, None, false).unwrap();
    assert_eq!(plan.jobs.len(), 2 * 3 * 2, "detectors × windows × trials");
    let ids: HashSet<&str> = plan.jobs.iter().map(|j| j.id.as_str()).collect();
    assert_eq!(ids.len(), plan.jobs.len(), "every job its own id");
    // A window's second trial reads the first's extractions: the plan names the job it
    // follows, costs it the rest, and a split keeps the two in one shard.
    let by_id: BTreeMap<&str, &vo_harness::run_folder::PlanEntry> =
        plan.jobs.iter().map(|j| (j.id.as_str(), j)).collect();
    let followers: Vec<_> = plan.jobs.iter().filter(|j| j.follows.is_some()).collect();
    assert_eq!(followers.len(), 6, "one of each window's two trials");
    for f in &followers {
        let l = by_id[f.follows.as_deref().unwrap()];
        assert_eq!(
            (l.detector, l.frames, l.follows.as_ref()),
            (f.detector, f.frames, None)
        );
        assert!(
            f.cost_s < 0.5 * l.cost_s,
            "{} s after {} s",
            f.cost_s,
            l.cost_s
        );
    }
    let split = plan_config(&config, tmp.path(), None, Some(4), false).unwrap();
    let shard: BTreeMap<&str, Option<usize>> = split
        .jobs
        .iter()
        .map(|j| (j.id.as_str(), j.shard))
        .collect();
    for f in split.jobs.iter().filter(|j| j.follows.is_some()) {
        assert_eq!(f.shard, shard[f.follows.as_deref().unwrap()], "{}", f.id);
    }
    let used: HashSet<Option<usize>> = split.jobs.iter().map(|j| j.shard).collect();
    assert_eq!(used.len(), 4, "six pairs over four shards");

    let (records, outcome) = sweep_with_cache(&config, tmp.path(), "a", None);
    assert_eq!(records.len(), 12);
    // Two trials of each detector × window: one computes each frame's extraction, the other
    // reads it (the two may run at once, then one waits for the other).
    let stats = outcome.extraction_cache.expect("trials share a cache");
    assert_eq!((stats.hits, stats.misses), (18, 18), "{stats:?}");
    assert_eq!(shared_frames(&records), 18);
    let mut windows = BTreeMap::new();
    for r in &records {
        let Record::Vo {
            job, measurement, ..
        } = r
        else {
            panic!("only VO runs were planned");
        };
        let w = job.window.expect("a windowed job");
        windows.insert(w.index, (w.first_frame, w.last_frame));
        assert_eq!(measurement.frames, 3, "{job:?}");
        let seeds = measurement
            .seeds
            .as_ref()
            .expect("a new record names its seeds");
        assert_eq!(
            seeds.ransac,
            format!("{:016x}", trial_seed(DEFAULT_PNP_SEED, job.trial)),
            "{job:?}"
        );
    }
    assert_eq!(
        windows.into_values().collect::<Vec<_>>(),
        vec![(0, 2), (3, 5), (6, 8)]
    );

    // The table a comparison reads: both detectors on the same three units, two trials each.
    let table = unit_table(&records, UnitMetric::Ape).unwrap();
    assert_eq!(
        table.units,
        [
            "kitti06 frames 0–2",
            "kitti06 frames 3–5",
            "kitti06 frames 6–8"
        ]
    );
    assert_eq!(table.methods.len(), 2);
    for m in &table.methods {
        assert!(m.trials.iter().all(|t| t.len() == 2), "{m:?}");
    }

    // The same seeds, the same records, bit for bit (timings aside), also when every
    // extraction is computed: the cache changes nothing but the time.
    let (again, outcome) = sweep_with_cache(&config, tmp.path(), "b", Some(0));
    assert!(outcome.extraction_cache.is_none());
    assert_eq!(shared_frames(&again), 0);
    let by_id = |rs: &[Record]| -> BTreeMap<String, serde_json::Value> {
        rs.iter()
            .map(|r| (r.job_id().to_string(), non_timing(r)))
            .collect()
    };
    assert_eq!(by_id(&records), by_id(&again));

    // A window is the run of its frames as a range of their own: the same estimate, and a
    // ground truth that starts where the estimate does (frame 3's pose is not the identity).
    let range = sweep(&config_range(3, 5), tmp.path(), "range");
    let window_1_trial_0 = records
        .iter()
        .find(|r| match r {
            Record::Vo { job, .. } => {
                job.trial == 0
                    && job.detector == vo_config::DetectorKind::Fast
                    && job.window.is_some_and(|w| w.index == 1)
            }
            _ => false,
        })
        .unwrap();
    let strip_job = |mut v: serde_json::Value| {
        v.as_object_mut().unwrap().remove("job");
        v
    };
    let fast_range = range
        .iter()
        .find(|r| r.detector() == vo_config::DetectorKind::Fast)
        .unwrap();
    assert_eq!(
        strip_job(non_timing(window_1_trial_0)),
        strip_job(non_timing(fast_range))
    );
    let Record::Vo { measurement, .. } = fast_range else {
        unreachable!()
    };
    let accuracy = measurement.accuracy.as_ref().unwrap();
    // 3 frames at about 1 m a frame: an end-point error of metres would mean the ground truth
    // was left in frame 0's coordinates.
    assert!(
        accuracy.end_point_error_percent < 20.0,
        "{}",
        accuracy.end_point_error_percent
    );
}

fn config_range(first: usize, last: usize) -> BenchConfig {
    config(first, last, 1, None)
}

#[test]
fn a_window_longer_than_the_range_is_refused_before_any_job_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let config = config(0, 10, 1, Some(12));
    let e = plan_config(&config, tmp.path(), None, None, false).unwrap_err();
    assert!(matches!(e, HarnessError::WindowTooLong { .. }), "{e:?}");
    let message = e.to_string();
    assert!(message.contains("vo.windows.length_frames"), "{message}");
    assert!(message.contains("11"), "{message}");
    assert!(e.is_bad_input());
}

#[test]
fn severity_grids_degrade_whole_runs_with_noise_that_follows_the_trial() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = config(0, 8, 2, Some(3));
    config.detectors.truncate(1);
    config.vo.dose_response = vec![
        vo_config::SeverityGrid {
            kind: vo_config::SeverityKind::Blur,
            levels: vec![2.0, 6.0],
        },
        vo_config::SeverityGrid {
            kind: vo_config::SeverityKind::GaussianNoise,
            levels: vec![12.0],
        },
    ];
    let plan = plan_config(&config, tmp.path(), None, None, false).unwrap();
    assert_eq!(
        plan.jobs.len(),
        3 * 2 * 4,
        "windows × trials × (clean + three levels)"
    );
    let (records, outcome) = sweep_with_cache(&config, tmp.path(), "cached", None);
    assert_eq!(records.len(), 24);
    // The second trial of each of the 3 clean and 6 blurred windows reads the first's
    // extraction (9 × 3 frames); the noisy ones draw their noise per trial and share none.
    let stats = outcome.extraction_cache.expect("trials share a cache");
    assert_eq!(stats.hits, 9 * 3, "{stats:?}");

    let find = |degradation: Option<&str>, window: usize, trial: u32| {
        records
            .iter()
            .find_map(|r| match r {
                Record::Vo {
                    job, measurement, ..
                } if job.trial == trial
                    && job.window.is_some_and(|w| w.index == window)
                    && job
                        .degradation
                        .as_ref()
                        .map(vo_harness::job::degradation_label)
                        .as_deref()
                        == degradation =>
                {
                    Some(measurement.clone())
                }
                _ => None,
            })
            .unwrap()
    };
    for window in 0..3 {
        let keypoints = |d| find(d, window, 0).mean_keypoints_left;
        let (clean, mild, strong) = (
            keypoints(None),
            keypoints(Some("blur 2")),
            keypoints(Some("blur 6")),
        );
        assert!(
            clean > mild && mild > strong,
            "window {window}: FAST keypoints {clean} > {mild} > {strong} with more blur"
        );
        // Noise is drawn from the trial's seed: the two trials see other images.
        let (noisy_0, noisy_1) = (
            find(Some("gaussian_noise 12"), window, 0),
            find(Some("gaussian_noise 12"), window, 1),
        );
        assert_ne!(noisy_0.mean_keypoints_left, noisy_1.mean_keypoints_left);
        let noise_seeds = |m: &vo_harness::record::VoMeasurement| {
            m.seeds.as_ref().unwrap().degradation_noise.clone()
        };
        assert_eq!(
            noise_seeds(&noisy_1),
            Some(format!("{:016x}", trial_seed(config.seed, 1)))
        );
        assert_eq!(noise_seeds(&find(Some("blur 2"), window, 1)), None);
    }
    // The cache changes nothing but the time, noise or not.
    let (uncached, _) = sweep_with_cache(&config, tmp.path(), "uncached", Some(0));
    let by_id = |rs: &[Record]| -> BTreeMap<String, serde_json::Value> {
        rs.iter()
            .map(|r| (r.job_id().to_string(), non_timing(r)))
            .collect()
    };
    assert_eq!(by_id(&records), by_id(&uncached));

    // The curves: FAST under blur (0, 2, 6) and under noise (0, 12), on three units.
    let curves =
        vo_harness::dose::dose_response(&records, &vo_harness::dose::DoseOptions::default())
            .unwrap();
    let shape: Vec<(vo_config::SeverityKind, Vec<f64>)> = curves
        .iter()
        .map(|c| (c.kind, c.levels.iter().map(|l| l.level).collect()))
        .collect();
    assert_eq!(
        shape,
        [
            (vo_config::SeverityKind::Blur, vec![0.0, 2.0, 6.0]),
            (vo_config::SeverityKind::GaussianNoise, vec![0.0, 12.0]),
        ]
    );
    assert!(curves.iter().all(|c| c
        .levels
        .iter()
        .all(|l| l.value.units == 3 && l.value.trials == 6)));
}

#[test]
fn an_experiments_windows_and_trials_share_the_whole_runs_extraction() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = config(0, 8, 1, None);
    config.detectors.truncate(1);
    let experiment =
        |text: &str| -> vo_config::ExperimentSpec { serde_json::from_str(text).unwrap() };
    config.experiments = vec![
        experiment(r#"{"name": "whole", "per_image": false, "vo": true}"#),
        experiment(
            r#"{"name": "units", "per_image": false, "vo": true,
                "windows": {"length_frames": 3}, "trials": 2}"#,
        ),
    ];
    let plan = plan_config(&config, tmp.path(), None, None, false).unwrap();
    assert_eq!(
        plan.jobs.len(),
        1 + 3 * 2,
        "the whole run, then windows × trials"
    );
    let (records, outcome) = sweep_with_cache(&config, tmp.path(), "mixed", None);
    assert_eq!(records.len(), 7);
    // Each of the 9 frames is extracted once: by the whole run or by a window's first trial,
    // whichever asks first; the other two runs of that frame read it.
    let stats = outcome
        .extraction_cache
        .expect("windows share the whole run's frames");
    assert_eq!((stats.hits, stats.misses), (18, 9), "{stats:?}");
    let whole: Vec<&Record> = records
        .iter()
        .filter(|r| matches!(r, Record::Vo { job, .. } if job.window.is_none()))
        .collect();
    assert_eq!(whole.len(), 1);
    let Record::Vo { measurement, .. } = whole[0] else {
        unreachable!()
    };
    assert_eq!(measurement.frames, 9);

    // The windows are the runs a config of windows alone makes, bit for bit.
    let mut alone = config.clone();
    alone.experiments.remove(0);
    let (windows, outcome) = sweep_with_cache(&alone, tmp.path(), "alone", None);
    assert_eq!(outcome.extraction_cache.map(|s| s.misses), Some(9));
    let by_id = |rs: &[Record]| -> BTreeMap<String, serde_json::Value> {
        rs.iter()
            .filter(|r| matches!(r, Record::Vo { job, .. } if job.window.is_some()))
            .map(|r| (r.job_id().to_string(), non_timing(r)))
            .collect()
    };
    assert_eq!(by_id(&records), by_id(&windows));

    // One trial per window shares no frame: no cache is kept.
    alone.experiments[0].trials = Some(1);
    let (_, outcome) = sweep_with_cache(&alone, tmp.path(), "one-trial", None);
    assert!(outcome.extraction_cache.is_none());

    // An experiment's window longer than a dataset's range is refused under its own key.
    alone.experiments[0].windows = Some(vo_config::VoWindows { length_frames: 10 });
    let e = plan_config(&alone, tmp.path(), None, None, false).unwrap_err();
    assert!(
        e.to_string()
            .contains("experiments[0].windows.length_frames: 10 frames"),
        "{e}"
    );
}

#[test]
fn a_parameter_grid_makes_each_setting_a_method_of_its_own() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = config(0, 8, 1, Some(3));
    config.detectors.truncate(1);
    config.detectors[0].grid =
        serde_json::from_str(r#"{"threshold": [10, 30], "nonmax_suppression": [true, false]}"#)
            .unwrap();
    let plan = plan_config(&config, tmp.path(), None, None, false).unwrap();
    assert_eq!(plan.jobs.len(), 4 * 3, "settings × windows");
    let ids: HashSet<&str> = plan.jobs.iter().map(|j| j.id.as_str()).collect();
    assert_eq!(ids.len(), 12, "every setting its own jobs");
    let shape = vo_harness::plan::DatasetShape {
        name: "kitti06".into(),
        native_size: (1226, 370),
        all_frames: (0..=8).collect(),
        range_frames: (0..=8).collect(),
    };
    let jobs = vo_harness::plan::plan_jobs(&config, &[shape], &[String::new()]).unwrap();
    let mut labels = BTreeMap::new();
    for j in &jobs {
        let vo_harness::job::JobSpec::Vo(v) = &j.spec else {
            panic!("only VO jobs");
        };
        labels.insert(vo_harness::units::method_label(v), j.params.fast.clone());
    }
    assert_eq!(
        labels.keys().map(String::as_str).collect::<Vec<_>>(),
        [
            "FAST nonmax_suppression=false, threshold=10",
            "FAST nonmax_suppression=false, threshold=30",
            "FAST nonmax_suppression=true, threshold=10",
            "FAST nonmax_suppression=true, threshold=30",
        ]
    );
    let p = &labels["FAST nonmax_suppression=false, threshold=30"];
    assert_eq!((p.threshold, p.nonmax_suppression), (30, false));

    // Set in code past the config's validation, a bad key is still refused by the plan.
    config.detectors[0].grid = serde_json::from_str(r#"{"nfeatures": [100]}"#).unwrap();
    let e = plan_config(&config, tmp.path(), None, None, false).unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    assert!(e.to_string().contains("grid.nfeatures"), "{e}");
}

#[test]
fn experiments_choose_their_own_grids_and_severities_and_a_grids_base_setting_shares_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = config(0, 5, 1, Some(3));
    config.detectors.truncate(1);
    let experiment =
        |text: &str| -> vo_config::ExperimentSpec { serde_json::from_str(text).unwrap() };
    config.experiments = vec![
        experiment(r#"{"name": "clean", "per_image": false, "vo": true}"#),
        experiment(
            r#"{"name": "time", "per_image": false, "vo": true,
                "grids": {"fast": {"threshold": [10, 30]}}}"#,
        ),
        experiment(
            r#"{"name": "dose", "per_image": false, "vo": true,
                "dose_response": [{"kind": "blur", "levels": [2, 4]}]}"#,
        ),
    ];
    let plan = plan_config(&config, tmp.path(), None, None, false).unwrap();
    // 2 windows: clean 2; two settings 4; clean (planned once) and two blur levels 4.
    assert_eq!(plan.jobs.len(), 2 + 4 + 4);
    let (records, outcome) = sweep_with_cache(&config, tmp.path(), "experiments", None);
    assert_eq!(records.len(), 10);
    let settings: HashSet<Option<String>> = records
        .iter()
        .filter_map(|r| match r {
            Record::Vo { job, .. } => Some(job.setting.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(
        settings,
        HashSet::from([
            None,
            Some("threshold=10".into()),
            Some("threshold=30".into())
        ])
    );
    // FAST's Table 1 threshold is the configured one: that setting reads the clean windows'
    // 6 frames; threshold 30 and the blurred runs extract their own.
    let stats = outcome
        .extraction_cache
        .expect("a setting shares the clean runs' frames");
    assert_eq!(stats.hits, 6, "{stats:?}");

    // Each wrong experiment-level key is refused with its path, before any job runs.
    for (experiment, path) in [
        (
            serde_json::json!({ "vo": true, "grids": { "gftt": { "threshold": [1] } } }),
            "experiments[0].grids.gftt.threshold",
        ),
        (
            serde_json::json!({ "vo": true, "grids": { "orb": { "nfeatures": [500] } } }),
            "experiments[0].grids.orb",
        ),
        (
            serde_json::json!({ "vo": true,
                                "dose_response": [{ "kind": "blur", "levels": [2, 1] }] }),
            "experiments[0].dose_response[0].levels",
        ),
    ] {
        let text = serde_json::json!({
            "detectors": [{ "detector": "gftt" }],
            "experiments": [experiment]
        })
        .to_string();
        let e = vo_config::from_json_str::<BenchConfig>(&text, "b.json").unwrap_err();
        assert!(e.path.starts_with(&format!("b.json: {path}")), "{e}");
    }
}

#[test]
fn back_ends_multiply_the_jobs_and_their_count_is_bounded_before_planning() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = config(0, 8, 1, Some(3));
    config.vo.backends = vec![
        vo_config::Backend::None,
        vo_config::Backend::Window(Box::default()),
    ];
    let plan = plan_config(&config, tmp.path(), None, None, false).unwrap();
    assert_eq!(
        plan.jobs.len(),
        2 * 3 * 2,
        "detectors × windows × back-ends"
    );
    // 2 detectors × 3 windows × 1000 trials × 245 back-ends: refused by the bound, not
    // planned (which would allocate 1.5 million jobs first).
    config.trials = 1000;
    config.vo.backends = (2..=50)
        .flat_map(|keyframes| {
            (1..=5).map(move |iterations| {
                vo_config::Backend::Window(Box::new(vo_config::WindowParams {
                    keyframes,
                    iterations,
                    ..Default::default()
                }))
            })
        })
        .collect();
    let e = plan_config(&config, tmp.path(), None, None, false).unwrap_err();
    assert!(
        e.to_string().contains("more than the 1000000 accepted"),
        "{e}"
    );
}
