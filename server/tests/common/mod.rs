//! What the interop and live-output tests share: the venv's Python (scripts/setup.sh) and
//! running one of the scripts in scripts/interop.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The venv's Python (scripts/setup.sh), or `GAITCAST_PYTHON`. Fails loudly when absent.
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("GAITCAST_PYTHON") {
        return p.into();
    }
    let p = repo().join("target/pyenv/bin/python");
    assert!(
        p.exists(),
        "{} is missing: run scripts/setup.sh (it creates the Python venv with mcap, c3d, pylsl and websockets)",
        p.display()
    );
    p
}

/// The repository root.
fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs a script from scripts/interop with the venv's Python and parses its JSON output.
pub fn run_python(script: &str, args: &[&str]) -> serde_json::Value {
    let out = Command::new(python())
        .arg(repo().join("scripts/interop").join(script))
        .args(args)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{script} printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}
