//! The Python package's pytest suite (python/tests: the protocol loop against a fake harness
//! and against this vobench, records as pandas tables, trajectories, the CLI wrappers, and the
//! tour notebook executed by nbclient), run in the venv scripts/python-setup.sh makes, with
//! this build's binary.

use std::path::Path;

#[test]
fn the_python_package_passes_its_pytest_suite_against_this_vobench() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python = workspace.join(".venv-py/bin/python");
    if !python.exists() {
        eprintln!(
            "NOTE: {} is missing (scripts/python-setup.sh makes it; setup.sh runs it): the Python package's tests did not run",
            python.display()
        );
        return;
    }
    let out = std::process::Command::new(&python)
        .args([
            "-m",
            "pytest",
            "python/tests",
            "-q",
            "-p",
            "no:cacheprovider",
        ])
        .current_dir(&workspace)
        .env("VOBENCH", env!("CARGO_BIN_EXE_vobench"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}");
    assert!(
        out.status.success(),
        "pytest failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Every test ran: a skip means the binary or an oracle was missing.
    let summary = stdout.lines().last().unwrap_or_default();
    assert!(!summary.contains("skipped"), "{summary}");
}
