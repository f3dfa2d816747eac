//! `#[ignore]` marks the slow tier only: `.ci/run` runs `cargo test -- --ignored` after README's
//! test command, so an ignored test with another reason would run in CI without anyone meaning
//! it to, and one without a reason would say nothing of why README's command skips it.

use std::path::{Path, PathBuf};

/// The reason every `#[ignore = …]` starts with.
const SLOW_TIER: &str = "slow tier";

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Each `#[ignore…]` attribute in `source` whose reason does not start with [`SLOW_TIER`], as
/// (line number, line).
fn stray_ignores(source: &str) -> Vec<(usize, String)> {
    source
        .lines()
        .enumerate()
        .filter(|(_, l)| l.trim_start().starts_with("#[ignore"))
        .filter(|(_, l)| {
            let reason = l
                .split_once('=')
                .map(|(_, r)| r.trim().trim_start_matches('"'));
            !reason.is_some_and(|r| r.starts_with(SLOW_TIER))
        })
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .collect()
}

#[test]
fn every_ignored_test_is_in_the_slow_tier() {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    for entry in std::fs::read_dir(&crates).unwrap() {
        let dir = entry.unwrap().path();
        for part in ["src", "tests"] {
            rust_files(&dir.join(part), &mut files);
        }
    }
    assert!(
        files.len() > 100,
        "{} files under {}",
        files.len(),
        crates.display()
    );
    let mut stray = Vec::new();
    let mut slow = 0;
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        slow += text.matches("#[ignore = \"slow tier").count();
        stray.extend(
            stray_ignores(&text)
                .into_iter()
                .map(|(n, l)| format!("{}:{n}: {l}", file.display())),
        );
    }
    assert!(
        stray.is_empty(),
        "ignored outside the slow tier:\n{}",
        stray.join("\n")
    );
    assert!(
        slow > 0,
        "no slow-tier test found: is the pattern still the one used?"
    );
}

#[test]
fn a_reason_other_than_the_slow_tier_is_caught() {
    let source = [
        "#[test]",
        "#[ignore]",
        "fn a() {}",
        "    #[ignore = \"by hand\"]",
        "fn b() {}",
        "#[ignore = \"slow tier (.ci/run): 51 frames\"]",
        "fn c() {}",
    ]
    .join("\n");
    assert_eq!(
        stray_ignores(&source),
        [
            (2, "#[ignore]".to_string()),
            (4, "#[ignore = \"by hand\"]".to_string())
        ]
    );
}
