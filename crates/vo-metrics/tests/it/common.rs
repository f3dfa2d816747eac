//! What the cross-checks share: a seeded generator for their cases, and the workspace venv's
//! python, where evo and scipy are installed (scripts/setup.sh).

use std::path::PathBuf;
use std::process::Command;

/// splitmix64: a tiny deterministic generator, so cases need no dependency and no file.
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal sample (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(f64::MIN_POSITIVE);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

pub fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The venv's python with `module` importable, or None (with a loud note naming what is then
/// not cross-checked) where python3 is absent. With python3 but without the venv or the module,
/// the test fails: the comparison would otherwise silently never run.
pub fn venv_python(module: &str, not_checked: &str) -> Option<PathBuf> {
    let venv_python = workspace().join(".venv/bin/python");
    let has_python3 = Command::new("python3")
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has_python3 && !venv_python.exists() {
        let note = format!(
            "SKIP {module} cross-check: python3 is not installed on this machine, so {module} \
             cannot run; {not_checked} NOT cross-checked against {module} here"
        );
        eprintln!("\n!!!!!!!! {note} !!!!!!!!\n");
        println!("{note}");
        return None;
    }
    let ok = Command::new(&venv_python)
        .args(["-c", &format!("import {module}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok,
        "{module} is not installed in {}: run scripts/setup.sh",
        venv_python.display()
    );
    Some(venv_python)
}
