//! What a check found: the import cycles, the over-long files, and the files it could not
//! read. Paths are relative to the workspace root, with `/` separators.

use std::fmt;

/// Most lines of production code a file may hold (the lines not in a top-level
/// `#[cfg(test)]` item).
pub const MAX_PRODUCTION_LINES: usize = 1000;

/// One file's module importing from another file's: a `use` or a path in code.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Import {
    /// The importing file.
    pub from: String,
    /// The file that defines what is imported.
    pub to: String,
    /// The path as written, e.g. `crate::sweep::Record`.
    pub path: String,
    /// The lines of `from` where it is written, in order.
    pub lines: Vec<usize>,
}

/// Files of one crate that import from one another in a circle (a strongly connected
/// component of the import graph with more than one file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cycle {
    /// The crate's folder, e.g. `crates/vo-harness`.
    pub krate: String,
    /// The files in the circle, sorted.
    pub files: Vec<String>,
    /// Every import between two files of the circle.
    pub imports: Vec<Import>,
}

/// A file with more production code than [`MAX_PRODUCTION_LINES`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LongFile {
    /// The crate's folder.
    pub krate: String,
    /// The file.
    pub file: String,
    /// Its lines outside top-level `#[cfg(test)]` items.
    pub production_lines: usize,
}

impl Cycle {
    /// The cycle's name, stable across edits that do not fix it: `cycle ` and the files,
    /// space-separated (the workspace test lists the known violations by these).
    pub fn key(&self) -> String {
        format!("cycle {}", self.files.join(" "))
    }
}

impl LongFile {
    /// The long file's name, as [`Cycle::key`]: `long ` and the file.
    pub fn key(&self) -> String {
        format!("long {}", self.file)
    }
}

/// One crate as checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CrateSummary {
    /// The crate's folder.
    pub krate: String,
    /// Production source files reached from its roots (`lib.rs`, `main.rs`, `bin/`).
    pub files: usize,
    /// Imports between two of its files.
    pub imports: usize,
}

/// The result of [`crate::check`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Report {
    /// The crates checked, in folder order.
    pub crates: Vec<CrateSummary>,
    /// Every import between two files of a crate.
    pub imports: Vec<Import>,
    /// The import cycles.
    pub cycles: Vec<Cycle>,
    /// The files over [`MAX_PRODUCTION_LINES`].
    pub long_files: Vec<LongFile>,
    /// Files that could not be read or parsed, and `mod` declarations without a file: a check
    /// with problems saw only part of the code.
    pub problems: Vec<String>,
}

impl Report {
    /// No cycle, no long file, no problem.
    pub fn is_clean(&self) -> bool {
        self.cycles.is_empty() && self.long_files.is_empty() && self.problems.is_empty()
    }

    /// The keys of the cycles and long files ([`Cycle::key`], [`LongFile::key`]).
    pub fn violation_keys(&self) -> Vec<String> {
        self.cycles
            .iter()
            .map(Cycle::key)
            .chain(self.long_files.iter().map(LongFile::key))
            .collect()
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for c in &self.crates {
            let cycles = self.cycles.iter().filter(|y| y.krate == c.krate).count();
            let long = self
                .long_files
                .iter()
                .filter(|l| l.krate == c.krate)
                .count();
            writeln!(
                f,
                "{}: {} files, {} imports between them, {cycles} cycles, {long} files over {} lines",
                c.krate, c.files, c.imports, MAX_PRODUCTION_LINES
            )?;
        }
        for c in &self.cycles {
            writeln!(
                f,
                "import cycle in {} ({} files): {}",
                c.krate,
                c.files.len(),
                c.files.join(", ")
            )?;
            for i in &c.imports {
                let lines: Vec<String> = i.lines.iter().map(usize::to_string).collect();
                writeln!(
                    f,
                    "  {}:{} `{}` -> {}",
                    i.from,
                    lines.join(","),
                    i.path,
                    i.to
                )?;
            }
        }
        for l in &self.long_files {
            writeln!(
                f,
                "{}: {} lines of production code (at most {})",
                l.file, l.production_lines, MAX_PRODUCTION_LINES
            )?;
        }
        for p in &self.problems {
            writeln!(f, "problem: {p}")?;
        }
        Ok(())
    }
}
