//! Builds the browser dashboard (crate gaitcast-web) for wasm32 and binds it into
//! `static/pkg/` (gaitcast_web.js + gaitcast_web_bg.wasm), so `cargo run --release` serves a
//! current frontend from a fresh clone.
//!
//! When it runs: only for release-profile builds of the server (`PROFILE=release`) or with
//! `GAITCAST_BUILD_WEB=1`; never with `GAITCAST_SKIP_WEB=1`. Debug builds and `cargo check`
//! only warn when `static/pkg` is missing, so everyday checks stay fast.
//!
//! How: a nested `cargo rustc -p gaitcast-web --lib --crate-type cdylib` (crate-type given
//! explicitly so LTO is kept for the cdylib) with profile `wasm-release` into its own target
//! dir `target/web` (the outer cargo holds the lock on `target/`), then
//! `wasm-bindgen-cli-support` as a library (no CLI version to match). wasm-opt is not run:
//! Debian's binaryen produces bundles that fail to load (see /work/shared/notes/web-stack.md).

use std::path::{Path, PathBuf};
use std::process::Command;

const WEB_PROFILE: &str = "wasm-release";
const WASM_TARGET: &str = "wasm32-unknown-unknown";

/// Environment of the outer cargo that must not leak into the nested build (it would point
/// the nested build at the outer target, flags, jobserver or profile).
const OUTER_ENV: &[&str] = &[
    "CARGO_TARGET_DIR",
    "CARGO_BUILD_TARGET",
    "CARGO_ENCODED_RUSTFLAGS",
    "RUSTFLAGS",
    "CARGO_MAKEFLAGS",
    "MAKEFLAGS",
    "MFLAGS",
    "CARGO_PRIMARY_PACKAGE",
    "RUSTC_WORKSPACE_WRAPPER",
    "TARGET",
    "HOST",
    "PROFILE",
    "OPT_LEVEL",
    "DEBUG",
    "OUT_DIR",
    "NUM_JOBS",
];

fn main() {
    if let Err(message) = run() {
        eprintln!("error: building the gaitcast web frontend failed:\n{message}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let manifest_dir = PathBuf::from(env("CARGO_MANIFEST_DIR")?);
    let root = manifest_dir
        .parent()
        .ok_or("server/ has no parent directory")?
        .to_path_buf();
    declare_inputs(&root);
    let pkg_dir = root.join("static").join("pkg");

    if std::env::var("GAITCAST_SKIP_WEB").is_ok_and(|v| v == "1") {
        println!("cargo:warning=GAITCAST_SKIP_WEB=1: not building the web frontend (static/pkg is left as it is)");
        return Ok(());
    }
    let forced = std::env::var("GAITCAST_BUILD_WEB").is_ok_and(|v| v == "1");
    let release = std::env::var("PROFILE").is_ok_and(|p| p == "release");
    if !forced && !release {
        if !pkg_dir.join("gaitcast_web_bg.wasm").exists() {
            println!(
                "cargo:warning=static/pkg has no frontend bundle: the dashboard page will not load. \
                 Build it with `cargo build --release` or GAITCAST_BUILD_WEB=1."
            );
        }
        return Ok(());
    }

    println!("cargo:warning=building the web frontend (gaitcast-web, wasm32, profile {WEB_PROFILE}) into static/pkg; set GAITCAST_SKIP_WEB=1 to skip");
    let wasm = build_wasm(&root)?;
    bind(&wasm, &pkg_dir)
}

fn env(name: &str) -> Result<String, String> {
    std::env::var(name).map_err(|_| format!("cargo did not set {name}"))
}

fn declare_inputs(root: &Path) {
    for path in [
        "web/src",
        "web/Cargo.toml",
        "crates/wire/src",
        "crates/wire/Cargo.toml",
        "Cargo.lock",
    ] {
        println!("cargo:rerun-if-changed={}", root.join(path).display());
    }
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=GAITCAST_SKIP_WEB");
    println!("cargo:rerun-if-env-changed=GAITCAST_BUILD_WEB");
}

/// Runs the nested cargo build; returns the path of the built `.wasm`.
fn build_wasm(root: &Path) -> Result<PathBuf, String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let target_dir = root.join("target").join("web");
    let mut command = Command::new(&cargo);
    command
        .current_dir(root)
        .args([
            "rustc",
            "-p",
            "gaitcast-web",
            "--lib",
            "--crate-type",
            "cdylib",
        ])
        .args(["--target", WASM_TARGET, "--profile", WEB_PROFILE])
        .arg("--target-dir")
        .arg(&target_dir);
    for name in OUTER_ENV {
        command.env_remove(name);
    }
    let output = command
        .output()
        .map_err(|e| format!("could not run `{cargo}`: {e}"))?;
    if !output.status.success() {
        return Err(format!(
            "`{cargo} rustc -p gaitcast-web --target {WASM_TARGET} --profile {WEB_PROFILE}` failed ({}):\n{}",
            output.status,
            String::from_utf8_lossy(&output.stderr)
        ));
    }
    let wasm = target_dir
        .join(WASM_TARGET)
        .join(WEB_PROFILE)
        .join("gaitcast_web.wasm");
    if !wasm.exists() {
        return Err(format!(
            "the nested build succeeded but {} is missing",
            wasm.display()
        ));
    }
    Ok(wasm)
}

/// Generates `gaitcast_web.js` and `gaitcast_web_bg.wasm` (ES module for `--target web`).
fn bind(wasm: &Path, pkg_dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(pkg_dir).map_err(|e| format!("creating {}: {e}", pkg_dir.display()))?;
    wasm_bindgen_cli_support::Bindgen::new()
        .input_path(wasm)
        .out_name("gaitcast_web")
        .typescript(false)
        .omit_default_module_path(false)
        .web(true)
        .map_err(|e| format!("wasm-bindgen setup: {e:#}"))?
        .generate(pkg_dir)
        .map_err(|e| {
            format!(
                "wasm-bindgen on {} into {}: {e:#}",
                wasm.display(),
                pkg_dir.display()
            )
        })
}
