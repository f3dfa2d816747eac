//! The workspace's module structure (vo_structure::check): no import cycle inside a crate, no
//! file over 1 000 lines of production code.

use std::path::Path;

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
    assert!(found.is_empty(), "\n{report}\nviolations: {found:#?}");
}
