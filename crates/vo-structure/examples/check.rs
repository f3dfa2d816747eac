//! Checks the module structure of a checkout: `cargo run --release -p vo-structure --example
//! check -- PATH` (PATH the workspace root, the current folder without it). Prints what it
//! found; exits with 1 when a rule is broken.

use std::path::PathBuf;

fn main() {
    let root = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."));
    let report = vo_structure::check(&root);
    print!("{report}");
    if !report.is_clean() {
        std::process::exit(1);
    }
}
