//! Every committed benchmark configuration parses, validates and plans on the carried data.

use std::path::PathBuf;

use vo_config::BenchConfig;

#[test]
fn committed_configs_parse_and_validate() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../bench-configs");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let c: BenchConfig = vo_config::from_json_str(&text, &path.display().to_string())
            .unwrap_or_else(|e| panic!("{e}"));
        // Synthetic datasets are rendered into their root by the sweep.
        for d in c.datasets.iter().filter(|d| d.synthetic.is_none()) {
            // Configs on the real data beside the checkout (../shared/data): a fresh clone
            // without it still parses and validates them.
            if d.kitti_root.starts_with("../../shared/") && !dir.join(&d.kitti_root).is_dir() {
                eprintln!(
                    "NOTE: {}: {} is not here; its dataset is not checked",
                    path.display(),
                    d.kitti_root
                );
                continue;
            }
            assert!(
                dir.join(&d.kitti_root)
                    .join("sequences")
                    .join(&d.sequence)
                    .is_dir(),
                "{}: {} is not a KITTI root",
                path.display(),
                d.kitti_root
            );
        }
        n += 1;
    }
    assert!(n >= 3, "{n} configs");
    let default: BenchConfig = vo_config::from_json_str(
        &std::fs::read_to_string(dir.join("default.json")).unwrap(),
        "default.json",
    )
    .unwrap();
    assert_eq!(
        default,
        BenchConfig::default(),
        "default.json is the built-in default"
    );
}
