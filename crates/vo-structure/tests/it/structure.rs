//! The workspace's module structure (vo_structure::check): no import cycle inside a crate, no
//! file over 1 000 lines of production code.

use std::path::Path;

/// Violations the check found when it was written (issue 31), each to be removed by the change
/// that fixes it, and so kept from coming back: a violation not listed fails, and so does an
/// entry no longer found. Keys as `Report::violation_keys` gives them.
const KNOWN: &[&str] = &[
    "cycle crates/vo-vision/src/convert/keypoint_layout.rs crates/vo-vision/src/convert/mod.rs",
    "cycle crates/vo-vision/src/matching/avx2.rs crates/vo-vision/src/matching/avx512.rs \
     crates/vo-vision/src/matching/metric.rs crates/vo-vision/src/matching/mod.rs \
     crates/vo-vision/src/matching/nearest.rs crates/vo-vision/src/matching/radius.rs \
     crates/vo-vision/src/matching/stereo.rs",
    "long crates/vo-vision/src/odometry.rs",
];

#[test]
fn no_import_cycle_and_no_long_file_in_any_crate() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let report = vo_structure::check(&root);
    println!("{report}");
    assert!(
        report.problems.is_empty(),
        "the check could not read all the code:\n{}",
        report.problems.join("\n")
    );
    for krate in ["crates/vo-harness", "crates/vobench", "crates/vo-structure"] {
        assert!(
            report
                .crates
                .iter()
                .any(|c| c.krate == krate && c.files > 0),
            "{krate} not checked"
        );
    }
    let found = report.violation_keys();
    let new: Vec<&String> = found
        .iter()
        .filter(|k| !KNOWN.contains(&k.as_str()))
        .collect();
    let fixed: Vec<&&str> = KNOWN
        .iter()
        .filter(|k| !found.iter().any(|f| f == *k))
        .collect();
    assert!(
        new.is_empty() && fixed.is_empty(),
        "\n{report}\nnew violations (see above): {new:#?}\nno longer found, remove them from \
         KNOWN: {fixed:#?}"
    );
}
