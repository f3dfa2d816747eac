//! The workspace's declared minimum Rust (`rust-version` in Cargo.toml) is the one the code
//! needs: every member inherits it, and it is no older than what any dependency built here
//! declares (`cargo metadata`) or than the language features our own sources use.

use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A version as (major, minor): patch releases add no language or library features.
fn parse(version: &str) -> Option<(u32, u32)> {
    let mut parts = version.trim().split('.');
    Some((parts.next()?.parse().ok()?, parts.next()?.parse().ok()?))
}

fn declared() -> (u32, u32) {
    let text = std::fs::read_to_string(workspace().join("Cargo.toml")).unwrap();
    let line = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("rust-version"))
        .expect("Cargo.toml declares [workspace.package] rust-version");
    let value = line.trim().trim_start_matches('=').trim().trim_matches('"');
    parse(value).unwrap_or_else(|| panic!("rust-version {value:?} is not MAJOR.MINOR"))
}

#[test]
fn every_member_inherits_the_declared_rust_version() {
    let crates = workspace().join("crates");
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(&crates).unwrap() {
        let manifest = entry.unwrap().path().join("Cargo.toml");
        let Ok(text) = std::fs::read_to_string(&manifest) else {
            continue;
        };
        // vo-fuzz is its own workspace and builds only with nightly's libFuzzer flags.
        if text.contains("[workspace]") {
            continue;
        }
        if !text
            .lines()
            .any(|l| l.trim() == "rust-version.workspace = true")
        {
            missing.push(manifest.display().to_string());
        }
    }
    assert!(
        missing.is_empty(),
        "without rust-version.workspace = true: {missing:?}"
    );
}

/// What `cargo metadata` says each package built for this machine needs.
fn dependency_floors() -> Vec<((u32, u32), String)> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let host = Command::new(&cargo).arg("-vV").output().unwrap();
    let host = String::from_utf8_lossy(&host.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_string))
        .expect("cargo -vV names the host");
    let out = Command::new(&cargo)
        .args(["metadata", "--format-version", "1", "--locked", "--offline"])
        .args(["--filter-platform", &host])
        .current_dir(workspace())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let metadata: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let built: std::collections::HashSet<&str> = metadata["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|n| n["id"].as_str())
        .collect();
    metadata["packages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["id"].as_str().is_some_and(|id| built.contains(id)))
        .filter_map(|p| {
            let floor = parse(p["rust_version"].as_str()?)?;
            Some((
                floor,
                format!("{} {}", p["name"].as_str()?, p["version"].as_str()?),
            ))
        })
        .collect()
}

#[test]
fn the_declared_rust_version_is_what_the_dependencies_and_our_code_need() {
    let declared = declared();
    let dependencies = dependency_floors();
    assert!(
        dependencies.len() > 20,
        "cargo metadata gave {} floors",
        dependencies.len()
    );
    let floors: Vec<_> = dependencies
        .into_iter()
        .chain(language_floors_in_use())
        .collect();
    let newer: Vec<_> = floors.iter().filter(|(v, _)| *v > declared).collect();
    assert!(
        newer.is_empty(),
        "rust-version {declared:?} is older than {newer:?} need"
    );
    // No newer than needed either: a minimum above the real one turns users away for nothing.
    let needed = floors.iter().map(|(v, _)| *v).max().unwrap();
    assert_eq!(
        declared, needed,
        "rust-version {declared:?}, but nothing needs more than {needed:?}: declare the real minimum"
    );
}

/// A language feature of our own sources: the release that stabilised it, what it is, and a
/// test for its use in a source file.
type LanguageFloor = ((u32, u32), &'static str, fn(&str) -> bool);

/// Language features of our own sources newer than some dependency floor. Clippy's
/// `incompatible_msrv` lint (denied in CI) checks the standard library's items against the
/// declared version too: it found the AVX-512 one.
const LANGUAGE_FLOORS: [LanguageFloor; 2] = [
    (
        (1, 86),
        "a safe #[target_feature] function (target_feature 1.1)",
        safe_target_feature,
    ),
    (
        (1, 89),
        "AVX-512 intrinsics of std::arch (_mm512_*, __mmask8)",
        avx512_intrinsics,
    ),
];

/// A use of the AVX-512 intrinsics, stable since 1.89.
fn avx512_intrinsics(source: &str) -> bool {
    source.contains("_mm512_")
}

/// A `#[target_feature(…)]` attribute whose function is not `unsafe fn`.
fn safe_target_feature(source: &str) -> bool {
    let lines: Vec<&str> = source.lines().collect();
    lines.iter().enumerate().any(|(i, line)| {
        line.trim_start().starts_with("#[target_feature(")
            && lines[i + 1..]
                .iter()
                .map(|l| l.trim_start())
                .find(|l| !l.starts_with("#[") && !l.starts_with("//"))
                .is_some_and(|f| f.contains("fn ") && !f.contains("unsafe fn "))
    })
}

fn rust_sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The floors of the language features our sources use, each with the first file using it.
fn language_floors_in_use() -> Vec<((u32, u32), String)> {
    let mut sources = Vec::new();
    for entry in std::fs::read_dir(workspace().join("crates")).unwrap() {
        let src = entry.unwrap().path().join("src");
        if src.is_dir() {
            rust_sources(&src, &mut sources);
        }
    }
    LANGUAGE_FLOORS
        .iter()
        .filter_map(|(floor, feature, uses)| {
            let file = sources
                .iter()
                .find(|f| uses(&std::fs::read_to_string(f).unwrap()))?;
            Some((*floor, format!("{feature} in {}", file.display())))
        })
        .collect()
}

#[test]
fn a_safe_target_feature_function_is_told_from_an_unsafe_one() {
    assert!(safe_target_feature(
        "#[target_feature(enable = \"avx2\")]\n/// doc\n#[inline]\npub fn f() {}"
    ));
    assert!(!safe_target_feature(
        "#[target_feature(enable = \"avx2\")]\npub unsafe fn f() {}"
    ));
    assert!(!safe_target_feature("pub fn f() {}"));
}
