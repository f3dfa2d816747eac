//! Checks two rules of the project's module structure in every crate of the workspace
//! (`crates/*/src`, the fuzz crate aside), reading the sources with syn:
//!
//! 1. **No import cycle inside a crate.** A module is a source file (`lib.rs`/`main.rs` the
//!    crate root, `foo.rs` or `foo/mod.rs` the module `foo`; an inline `mod x { … }` counts as
//!    part of its file). A file imports another when its production code names a path that
//!    resolves into the other: `use crate::n::…`, `use super::…`, `use self::child::…`, or a
//!    qualified path in code (`crate::n::Item`, `super::Item`, `child::Item`). A path through a
//!    re-export (`pub use a::X;` in `lib.rs` or a `mod.rs`) is followed to the file that
//!    defines `X`. A private glob import (`use super::*`) imports only the names the code takes
//!    from it, each followed to where it is defined (a name the function binds itself, a
//!    parameter or a `let`, is no item). Declaring a child (`mod child;`) is not an import;
//!    using its items is. Files that import one another in a circle, directly or through
//!    others, are a cycle.
//! 2. **No file over [`MAX_PRODUCTION_LINES`] lines of production code**: its lines outside
//!    top-level `#[cfg(test)]` items (for the usual layout, the lines before the test module at
//!    the end).
//!
//! Test code (`#[cfg(test)]` and `#[test]` items, and the files a `#[cfg(test)] mod x;`
//! declares) is left out of both. `check` is run on the workspace by this crate's test;
//! `cargo run -p vo-structure --example check -- PATH` runs it on any checkout.

mod graph;
mod report;
mod tree;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use report::{CrateSummary, Cycle, Import, LongFile, Report, MAX_PRODUCTION_LINES};

/// Crates under `crates/` that are not checked: the fuzz crate is a workspace of its own.
pub const EXCLUDED_CRATES: [&str; 1] = ["vo-fuzz"];

/// Checks every crate under `workspace_root/crates` but [`EXCLUDED_CRATES`].
pub fn check(workspace_root: &Path) -> Report {
    let root = workspace_root
        .canonicalize()
        .unwrap_or_else(|_| workspace_root.to_path_buf());
    let mut report = Report::default();
    let mut crate_dirs: Vec<PathBuf> = match std::fs::read_dir(root.join("crates")) {
        Ok(entries) => entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.join("src").is_dir())
            .filter(|p| {
                let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                !EXCLUDED_CRATES.contains(&name)
            })
            .collect(),
        Err(e) => {
            report
                .problems
                .push(format!("{}: {e}", root.join("crates").display()));
            Vec::new()
        }
    };
    crate_dirs.sort();
    for dir in crate_dirs {
        check_crate(&root, &dir, &mut report);
    }
    report
}

/// The path relative to the workspace root, `/`-separated.
fn relative(root: &Path, path: &Path) -> String {
    let p = path.strip_prefix(root).unwrap_or(path);
    p.components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

/// The crate's roots: `src/lib.rs`, `src/main.rs`, `src/bin/*.rs`, `src/bin/*/main.rs`.
fn crate_roots(dir: &Path) -> Vec<PathBuf> {
    let src = dir.join("src");
    let mut roots: Vec<PathBuf> = ["lib.rs", "main.rs"]
        .iter()
        .map(|f| src.join(f))
        .filter(|p| p.is_file())
        .collect();
    if let Ok(entries) = std::fs::read_dir(src.join("bin")) {
        let mut bins: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter_map(|p| {
                if p.extension().is_some_and(|e| e == "rs") {
                    Some(p)
                } else {
                    Some(p.join("main.rs")).filter(|m| m.is_file())
                }
            })
            .collect();
        bins.sort();
        roots.extend(bins);
    }
    roots
}

fn check_crate(root: &Path, dir: &Path, report: &mut Report) {
    let krate = relative(root, dir);
    let mut files: BTreeMap<String, usize> = BTreeMap::new();
    let mut imports = 0;
    for crate_root in crate_roots(dir) {
        let tree = tree::Tree::load(&crate_root);
        report.problems.extend(tree.problems.iter().cloned());
        for f in &tree.files {
            files.insert(relative(root, &f.path), f.production_lines);
        }
        let found = graph::file_imports(&tree);
        let edges: Vec<(String, String)> = found
            .iter()
            .map(|(a, b, _, _)| (relative(root, a), relative(root, b)))
            .collect();
        let nodes: Vec<String> = tree.files.iter().map(|f| relative(root, &f.path)).collect();
        let mut grouped: BTreeMap<(String, String, String), Vec<usize>> = BTreeMap::new();
        for (from, to, line, path) in &found {
            let key = (relative(root, from), relative(root, to), path.clone());
            grouped.entry(key).or_default().push(*line);
        }
        let all: Vec<Import> = grouped
            .into_iter()
            .map(|((from, to, path), mut lines)| {
                lines.sort_unstable();
                lines.dedup();
                Import {
                    from,
                    to,
                    path,
                    lines,
                }
            })
            .collect();
        for files in graph::circles(&nodes, &edges) {
            let imports = all
                .iter()
                .filter(|i| files.contains(&i.from) && files.contains(&i.to))
                .cloned()
                .collect();
            let cycle = Cycle {
                krate: krate.clone(),
                files,
                imports,
            };
            if !report.cycles.contains(&cycle) {
                report.cycles.push(cycle);
            }
        }
        imports += all.len();
        for i in all {
            if !report.imports.contains(&i) {
                report.imports.push(i);
            }
        }
    }
    for (file, &production_lines) in &files {
        if production_lines > MAX_PRODUCTION_LINES {
            report.long_files.push(LongFile {
                krate: krate.clone(),
                file: file.clone(),
                production_lines,
            });
        }
    }
    report.crates.push(CrateSummary {
        krate,
        files: files.len(),
        imports,
    });
}
