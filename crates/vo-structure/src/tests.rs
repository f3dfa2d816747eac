//! Each rule on small module trees written to a temporary workspace.

use std::path::Path;

use super::*;

/// A workspace holding one crate, `crates/demo`, with the given files under `src/`.
fn workspace(files: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (path, text) in files {
        let p = dir.path().join("crates/demo/src").join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    dir
}

fn checked(files: &[(&str, &str)]) -> Report {
    let dir = workspace(files);
    let report = check(dir.path());
    println!("{report}");
    assert!(report.problems.is_empty(), "{:?}", report.problems);
    report
}

fn src(files: &[&str]) -> Vec<String> {
    files
        .iter()
        .map(|f| format!("crates/demo/src/{f}"))
        .collect()
}

/// The imports as (from, to, line), a line each, sorted, with the `crates/demo/src/` prefix
/// left off.
fn imports(report: &Report) -> Vec<(String, String, usize)> {
    let short = |p: &str| p.trim_start_matches("crates/demo/src/").to_string();
    let mut out: Vec<(String, String, usize)> = report
        .imports
        .iter()
        .flat_map(|i| i.lines.iter().map(|&l| (short(&i.from), short(&i.to), l)))
        .collect();
    out.sort();
    out.dedup();
    out
}

fn edge(from: &str, to: &str, line: usize) -> (String, String, usize) {
    (from.to_string(), to.to_string(), line)
}

#[test]
fn a_two_module_cycle_is_reported_with_its_lines() {
    let report = checked(&[
        ("lib.rs", "mod a;\nmod b;\n"),
        ("a.rs", "use crate::b::B;\n\npub struct A(B);\n"),
        (
            "b.rs",
            "pub struct B;\n\npub fn f() -> Option<crate::a::A> {\n    None\n}\n",
        ),
    ]);
    assert_eq!(report.cycles.len(), 1, "{report}");
    let cycle = &report.cycles[0];
    assert_eq!(cycle.krate, "crates/demo");
    assert_eq!(cycle.files, src(&["a.rs", "b.rs"]));
    let lines: Vec<(String, Vec<usize>, String)> = cycle
        .imports
        .iter()
        .map(|i| (i.from.clone(), i.lines.clone(), i.path.clone()))
        .collect();
    assert_eq!(
        lines,
        vec![
            (
                src(&["a.rs"])[0].clone(),
                vec![1],
                "crate::b::B".to_string()
            ),
            (
                src(&["b.rs"])[0].clone(),
                vec![3],
                "crate::a::A".to_string()
            ),
        ]
    );
    assert_eq!(
        report.violation_keys(),
        vec!["cycle crates/demo/src/a.rs crates/demo/src/b.rs"]
    );
    // Declaring the modules is no import: lib.rs is in no cycle.
    assert!(!imports(&report).iter().any(|(from, _, _)| from == "lib.rs"));
}

#[test]
fn paths_in_macros_and_through_a_child_module_count() {
    let report = checked(&[
        ("lib.rs", "mod a;\nmod b;\n"),
        (
            "a.rs",
            "pub fn f() -> bool {\n    true\n}\n\npub fn g() {\n    assert!(crate::b::h());\n}\n",
        ),
        (
            "b.rs",
            "mod inner {\n    pub use crate::a::f;\n}\n\npub fn h() -> bool {\n    inner::f()\n}\n",
        ),
    ]);
    assert_eq!(
        imports(&report),
        vec![
            edge("a.rs", "b.rs", 6),
            edge("b.rs", "a.rs", 2),
            edge("b.rs", "a.rs", 6)
        ]
    );
    assert_eq!(report.cycles[0].files, src(&["a.rs", "b.rs"]));
}

#[test]
fn a_cycle_through_a_reexport_is_resolved_to_the_defining_file() {
    // a.rs names `crate::C`, which lib.rs re-exports from c.rs: the import is of c.rs, and
    // c.rs imports a.rs back. lib.rs only re-exports, so it is in no cycle.
    let report = checked(&[
        ("lib.rs", "mod a;\nmod c;\n\npub use c::C;\n"),
        ("a.rs", "pub struct A;\n\npub fn f(_: crate::C) {}\n"),
        ("c.rs", "use crate::a::A;\n\npub struct C(pub A);\n"),
    ]);
    assert_eq!(
        imports(&report),
        vec![
            edge("a.rs", "c.rs", 3),
            edge("c.rs", "a.rs", 1),
            edge("lib.rs", "c.rs", 4)
        ]
    );
    assert_eq!(report.cycles.len(), 1);
    assert_eq!(report.cycles[0].files, src(&["a.rs", "c.rs"]));
}

#[test]
fn a_reexport_through_lib_makes_no_false_cycle() {
    // lib.rs re-exports from a.rs and b.rs, whose items the others name through it: each such
    // path imports the defining file, not lib.rs, so no file is in a circle with lib.rs.
    let report = checked(&[
        (
            "lib.rs",
            "mod a;\nmod b;\nmod c;\nmod m;\n\npub use a::A;\npub use b::*;\n",
        ),
        ("a.rs", "pub struct A;\n"),
        ("b.rs", "pub fn f(_: crate::A) {}\n"),
        ("c.rs", "pub fn g(_: crate::m::X) {}\n"),
        // A mod.rs re-exporting its child's item, named by c.rs through it.
        ("m/mod.rs", "mod x;\n\npub use self::x::X;\n"),
        (
            "m/x.rs",
            "pub struct X(pub crate::A);\n\npub fn k() {\n    crate::f(crate::A);\n}\n",
        ),
    ]);
    assert!(report.cycles.is_empty(), "{report}");
    assert_eq!(
        imports(&report),
        vec![
            edge("b.rs", "a.rs", 1),
            edge("c.rs", "m/x.rs", 1),
            edge("lib.rs", "a.rs", 6),
            edge("lib.rs", "b.rs", 7),
            edge("m/mod.rs", "m/x.rs", 3),
            edge("m/x.rs", "a.rs", 1),
            edge("m/x.rs", "a.rs", 4),
            // `crate::f`: through lib.rs's glob re-export of b.rs.
            edge("m/x.rs", "b.rs", 4),
        ]
    );
}

#[test]
fn a_child_naming_its_parent_through_super_is_a_cycle() {
    for (parent, child) in [("p.rs", "p/child.rs"), ("p/mod.rs", "p/child.rs")] {
        let report = checked(&[
            ("lib.rs", "mod p;\n"),
            (
                parent,
                "mod child;\n\npub struct P;\n\npub fn g() {\n    child::h();\n}\n",
            ),
            (child, "pub fn h() {\n    let _ = super::P;\n}\n"),
        ]);
        let mut expected = vec![edge(child, parent, 2), edge(parent, child, 6)];
        expected.sort();
        assert_eq!(imports(&report), expected);
        assert_eq!(report.cycles.len(), 1, "{report}");
        let mut files = src(&[parent, child]);
        files.sort();
        assert_eq!(report.cycles[0].files, files);
    }
    // A child using its parent through a glob, and the parent only declaring the child: no
    // cycle. The glob imports what the child's code names: `P` from p.rs, `K` from k.rs (p.rs
    // imports it by name), `Vec` not from the crate.
    let report = checked(&[
        ("lib.rs", "mod k;\nmod p;\n"),
        ("k.rs", "pub struct K;\n"),
        ("p.rs", "mod child;\n\nuse crate::k::K;\n\npub struct P(pub K);\n"),
        (
            "p/child.rs",
            "use super::*;\n\npub fn h(_: P) -> Vec<u8> {\n    let _ = format!(\"{:?}\", K);\n    Vec::new()\n}\n",
        ),
    ]);
    assert_eq!(
        imports(&report),
        vec![
            edge("p.rs", "k.rs", 3),
            edge("p/child.rs", "k.rs", 4),
            edge("p/child.rs", "p.rs", 3),
        ]
    );
    assert!(report.cycles.is_empty());
}

#[test]
fn test_code_is_left_out() {
    let tests = "use crate::a::A;\n".repeat(1500);
    let report = checked(&[
        ("lib.rs", "mod a;\nmod b;\n\n#[cfg(test)]\nmod tests;\n"),
        (
            "a.rs",
            "use crate::b::B;\n\npub struct A(pub B);\n\n#[cfg(test)]\nmod tests {\n    use crate::b::B;\n}\n",
        ),
        (
            "b.rs",
            "pub struct B;\n\n#[cfg(test)]\nuse crate::a::A;\n\n#[cfg(all(test, unix))]\nfn t() -> crate::a::A {\n    todo!()\n}\n\n#[test]\nfn u() {\n    let _ = crate::a::A(B);\n}\n\nimpl B {\n    #[cfg(test)]\n    fn v() -> crate::a::A {\n        todo!()\n    }\n}\n",
        ),
        // Declared under cfg(test): neither imports nor lines count.
        ("tests.rs", &tests),
    ]);
    assert_eq!(imports(&report), vec![edge("a.rs", "b.rs", 1)]);
    assert!(report.cycles.is_empty(), "{report}");
    assert!(report.long_files.is_empty(), "{report}");
    assert_eq!(report.crates[0].files, 3, "tests.rs is not production code");
    // cfg(any(test, …)) and cfg(not(test)) are production code.
    let report = checked(&[
        ("lib.rs", "mod a;\nmod b;\n"),
        ("a.rs", "use crate::b::B;\n\npub struct A(pub B);\n"),
        (
            "b.rs",
            "pub struct B;\n\n#[cfg(any(test, unix))]\nuse crate::a::A;\n",
        ),
    ]);
    assert_eq!(report.cycles.len(), 1, "{report}");
}

#[test]
fn a_file_over_a_thousand_production_lines_is_caught() {
    let body = |n: usize| "const _: u8 = 0;\n".repeat(n);
    let test_module = format!("#[cfg(test)]\nmod tests {{\n{}}}\n", body(500));
    let report = checked(&[
        (
            "lib.rs",
            "mod long;\nmod limit;\nmod tested;\nmod middle;\n",
        ),
        ("long.rs", &body(1001)),
        ("limit.rs", &body(1000)),
        // 999 lines, a blank one, then a test module: 1000 lines of production code.
        ("tested.rs", &format!("{}\n{test_module}", body(999))),
        // A test item in the middle does not hide the production code after it.
        (
            "middle.rs",
            &format!("{}\n#[cfg(test)]\nfn t() {{}}\n\n{}", body(10), body(992)),
        ),
    ]);
    let long: Vec<(String, usize)> = report
        .long_files
        .iter()
        .map(|l| (l.file.clone(), l.production_lines))
        .collect();
    assert_eq!(
        long,
        vec![
            (src(&["long.rs"])[0].clone(), 1001),
            (src(&["middle.rs"])[0].clone(), 1004),
        ]
    );
    assert_eq!(
        report.violation_keys(),
        vec![
            "long crates/demo/src/long.rs",
            "long crates/demo/src/middle.rs"
        ]
    );
}

#[test]
fn unreadable_code_is_a_problem_not_a_pass() {
    let dir = workspace(&[
        ("lib.rs", "mod gone;\nmod broken;\n"),
        ("broken.rs", "fn (\n"),
    ]);
    let report = check(dir.path());
    assert_eq!(report.problems.len(), 2, "{:?}", report.problems);
    assert!(!report.is_clean());
    assert!(check(Path::new("/nonexistent/workspace")).problems.len() == 1);
}
