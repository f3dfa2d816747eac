//! A sweep over a `datasets[].euroc` entry: the raw EuRoC frames are rectified once, measured
//! per image and run through the VO with accuracy against the interpolated ground truth.

use vo_config::BenchConfig;
use vo_dataset::testdata::carried_euroc_dir;
use vo_harness::sweep::{run_sweep, SweepOptions};

#[test]
fn a_sweep_measures_a_euroc_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    // Relative to the config's folder, as a user would write it.
    vo_dataset::testdata::copy_tree(&carried_euroc_dir(), &tmp.path().join("data/V1")).unwrap();
    let json = r#"{
        "name": "euroc",
        "datasets": [{ "euroc": "data/V1/mav0", "scenes": [{ "label": "standing", "frames": [0] }] }],
        "detectors": [{ "detector": "fast" }],
        "resolutions": ["native"],
        "degradations": [{ "kind": "none" }],
        "vo": { "enabled": true, "resolutions": ["native"] }
    }"#;
    let config: BenchConfig = vo_config::from_json_str(json, "euroc.json").unwrap();
    assert_eq!(config.datasets[0].display_name(), "euroc-V1");
    let out = tmp.path().join("out");
    let outcome = run_sweep(
        &config,
        tmp.path(),
        &SweepOptions {
            jobs: 1,
            resume: false,
            exclusive_timing: false,
            out_dir: Some(out.clone()),
            progress: false,
            ..SweepOptions::default()
        },
    )
    .unwrap();
    assert!(outcome.failed.is_empty(), "{:?}", outcome.failed);
    let records: Vec<serde_json::Value> = std::fs::read_to_string(out.join("records.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let image = records
        .iter()
        .find(|r| r["type"] == "image")
        .expect("an image record");
    assert_eq!(image["job"]["dataset"], "euroc-V1");
    assert!(
        image["measurement"]["stereo_matches"].as_u64().unwrap() > 50,
        "{image}"
    );
    let vo = records
        .iter()
        .find(|r| r["type"] == "vo")
        .expect("a VO record");
    let m = &vo["measurement"];
    assert_eq!(m["frames"], 4, "{vo}");
    assert_eq!(m["lost_frames"], 0, "{vo}");
    // Standing still, against the ground truth at the image times.
    let ape = m["accuracy"]["ape_se3_rmse_m"].as_f64().expect("accuracy");
    assert!(ape < 0.003, "{ape}");

    // A dataset is EuRoC or synthetic, not both.
    let both = json.replace(
        r#""euroc": "data/V1/mav0""#,
        r#""euroc": "data/V1", "synthetic": {}"#,
    );
    let err = vo_config::from_json_str::<BenchConfig>(&both, "euroc.json").unwrap_err();
    assert!(err.to_string().contains("datasets[0].euroc"), "{err}");
}
