//! Table 7's memory measured alone (the hidden `internal-measure-memory` subcommand, run by the
//! sweep for the jobs it isolates): the figure is the job's own, whatever the sweep's process
//! holds or allocates beside it.

use std::sync::atomic::{AtomicBool, Ordering};

use vo_harness::isolated::{IsolatedMemory, MemoryProbe};
use vo_harness::measure::ImageMeasurement;
use vo_harness::sweep::{run_sweep_with, Record, SweepOptions};

const HELD_MB: usize = 512;
const CHURN_MB: usize = 256;

fn config() -> vo_config::BenchConfig {
    let text = format!(
        r#"{{
  "name": "table7-memory",
  "datasets": [
    {{ "name": "kitti", "kitti_root": "{}", "sequence": "06", "first": 0, "last": 2,
      "scenes": [ {{ "label": "straight road", "frames": [0] }} ] }}
  ],
  "detectors": [ {{ "detector": "fast" }}, {{ "detector": "kaze" }} ],
  "resolutions": ["native"],
  "degradations": [ {{ "kind": "none" }} ],
  "experiments": [ {{ "name": "table 7", "descriptors": ["orb"] }} ]
}}"#,
        vo_dataset::testdata::carried_kitti_root().display()
    );
    vo_config::from_json_str(&text, "table7-memory.json").unwrap()
}

fn probe() -> MemoryProbe {
    MemoryProbe {
        program: env!("CARGO_BIN_EXE_vobench").into(),
        args: vec!["internal-measure-memory".into()],
        select: |_| true,
    }
}

fn options(out: &std::path::Path, resume: bool) -> SweepOptions {
    SweepOptions {
        jobs: 1,
        resume,
        exclusive_timing: false,
        out_dir: Some(out.to_path_buf()),
        progress: false,
        ..SweepOptions::default()
    }
}

fn measurements(out: &std::path::Path) -> Vec<(vo_config::DetectorKind, ImageMeasurement)> {
    std::fs::read_to_string(out.join("records.jsonl"))
        .unwrap()
        .lines()
        .map(|l| match serde_json::from_str::<Record>(l).unwrap() {
            Record::Image {
                job, measurement, ..
            } => (job.detector, measurement),
            Record::Vo { .. } => panic!("no VO run was planned"),
        })
        .collect()
}

/// Touches every page of `mb` MB (a zeroed allocation may stay unmapped).
fn touched(mb: usize) -> Vec<u8> {
    let mut v = vec![0u8; mb << 20];
    for page in v.chunks_mut(4096) {
        page[0] = 1;
    }
    std::hint::black_box(v)
}

#[test]
fn the_memory_figure_excludes_what_runs_beside_the_job() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let config = config();
    let stop = AtomicBool::new(false);
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let outcome = std::thread::scope(|s| {
        // A concurrent job in the sweep's process: it holds 512 MB throughout and allocates
        // and frees another 256 MB again and again while the jobs are measured.
        s.spawn(|| {
            let held = touched(HELD_MB);
            ready_tx.send(()).unwrap();
            while !stop.load(Ordering::Relaxed) {
                drop(touched(CHURN_MB));
            }
            drop(held);
        });
        ready_rx.recv().unwrap();
        let outcome = run_sweep_with(&config, dir.path(), &options(&out, false), Some(&probe()));
        stop.store(true, Ordering::Relaxed);
        outcome
    })
    .unwrap();
    assert_eq!(
        (outcome.ran, outcome.failed.len()),
        (2, 0),
        "{:?}",
        outcome.failed
    );

    let records = measurements(&out);
    let own = |d: vo_config::DetectorKind| -> IsolatedMemory {
        records
            .iter()
            .find(|(k, _)| *k == d)
            .and_then(|(_, m)| m.isolated_memory)
            .unwrap_or_else(|| panic!("no {d} record with the memory measured alone"))
    };
    for (detector, m) in &records {
        let alone = m.isolated_memory.unwrap();
        // The sweep's own, process-wide figure did see the concurrent job…
        assert!(
            m.peak_memory_mb.unwrap() >= HELD_MB as f64,
            "{detector}: {:?}",
            m.peak_memory_mb
        );
        // …the figures measured alone do not: not the memory held beside the job (the peak
        // stays under it, KAZE's included)…
        assert!(alone.peak_mb < HELD_MB as f64, "{detector}: {alone:?}");
        assert!(alone.baseline_mb > 1.0, "{detector}: {alone:?}");
        assert!(
            (alone.peak_mb - alone.baseline_mb - alone.increment_mb).abs() < 1e-9,
            "{detector}: {alone:?}"
        );
    }
    // The figure is the detector's: KAZE's nonlinear scale space needs far more than FAST.
    let (fast, kaze) = (
        own(vo_config::DetectorKind::Fast),
        own(vo_config::DetectorKind::Kaze),
    );
    // …nor the memory allocated while the job ran: FAST's own figure is far below it.
    assert!(
        fast.increment_mb > 0.0 && fast.increment_mb < CHURN_MB as f64 / 4.0,
        "{fast:?}"
    );
    assert!(
        kaze.increment_mb > 10.0 * fast.increment_mb,
        "KAZE {kaze:?} vs FAST {fast:?}"
    );
    // The same program, the same images: the baselines agree whatever the detector.
    assert!(
        (kaze.baseline_mb - fast.baseline_mb).abs() < 5.0,
        "KAZE {kaze:?} vs FAST {fast:?}"
    );

    // A record without the figures (written before they existed) still reads, and a resumed
    // sweep that isolates the job measures it again; the others are kept.
    let jobs = out.join("jobs");
    let fast_file = std::fs::read_dir(&jobs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            std::fs::read_to_string(p)
                .unwrap()
                .contains(r#""detector":"fast""#)
        })
        .unwrap();
    let mut old: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&fast_file).unwrap()).unwrap();
    old["measurement"]
        .as_object_mut()
        .unwrap()
        .remove("isolated_memory");
    std::fs::write(&fast_file, old.to_string()).unwrap();
    let plain = vo_harness::sweep::run_sweep(&config, dir.path(), &options(&out, true)).unwrap();
    assert_eq!((plain.skipped, plain.ran), (2, 0));
    let records = measurements(&out);
    assert!(records.iter().any(|(_, m)| m.isolated_memory.is_none()));
    let resumed =
        run_sweep_with(&config, dir.path(), &options(&out, true), Some(&probe())).unwrap();
    assert_eq!((resumed.skipped, resumed.ran), (1, 1));
    assert!(measurements(&out)
        .iter()
        .all(|(_, m)| m.isolated_memory.is_some()));
}

#[test]
fn the_subcommand_rejects_a_request_that_is_not_one() {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_vobench"))
        .arg("internal-measure-memory")
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(3));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("not a memory request"), "{stderr}");
    // Hidden: not for users.
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_vobench"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(!String::from_utf8_lossy(&help.stdout).contains("internal-measure-memory"));
}
