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
//! `wasm-bindgen-cli-support` as a library (no CLI version to match), then `wasm-opt -Oz` from
//! the registry crate `wasm-opt` (binaryen 116): one on PATH when it is 116 or later, else the
//! one this script builds once per clone into `target/tools` with `cargo install` (Debian's
//! binaryen 108 produces bundles that fail to load, so an older wasm-opt is passed over). When
//! that cannot be built (no C++ compiler, no registry) the bundle is left unoptimised with a
//! warning; with `GAITCAST_REQUIRE_WASM_OPT=1` it stops the build instead, and
//! `GAITCAST_NO_WASM_OPT=1` skips the step.
//!
//! A fresh machine: rust-toolchain.toml names the wasm32 target, but rustup adds targets only
//! when it installs a toolchain, not to one already installed. So before the nested build this
//! script checks the sysroot of the compiler cargo uses; when the target's standard library is
//! missing it runs `rustup target add wasm32-unknown-unknown` for that toolchain, and when that
//! is impossible it stops with one line saying what to run.

use std::path::{Path, PathBuf};
use std::process::Command;

const WEB_PROFILE: &str = "wasm-release";
/// The registry crate `wasm-opt` (binaryen 116) that this script installs into
/// `target/tools` when no wasm-opt 116 or later is on PATH; without its default `dwarf`
/// feature (only needed for bundles with debug info; the release bundle has none).
const WASM_OPT_VERSION: &str = "0.116.1";
/// Optimisation level of binaryen's C++ in that build: 1 compiles in about half the time of
/// the release default (3), and the one `-Oz` pass per bundle stays short (BENCHMARKS.md,
/// "Web bundle size with and without wasm-opt").
const WASM_OPT_TOOL_OPT_LEVEL: &str = "1";
const WASM_TARGET: &str = "wasm32-unknown-unknown";
/// wasm-opt flags: size-first, with the WebAssembly features rustc enables by default for
/// wasm32-unknown-unknown (binaryen refuses a module using a feature it was not told about).
const WASM_OPT_ARGS: &[&str] = &[
    "-Oz",
    "--enable-bulk-memory",
    "--enable-mutable-globals",
    "--enable-sign-ext",
    "--enable-nontrapping-float-to-int",
    "--enable-reference-types",
    "--enable-multivalue",
];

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
    ensure_wasm_target()?;
    let wasm = build_wasm(&root)?;
    bind(&wasm, &pkg_dir)?;
    optimise(&root, &pkg_dir.join("gaitcast_web_bg.wasm"))
}

/// Makes sure the compiler cargo uses has the wasm32 standard library, adding it with rustup
/// when it is missing (a toolchain installed before rust-toolchain.toml named the target).
fn ensure_wasm_target() -> Result<(), String> {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_string());
    let has_target = || -> Result<bool, String> {
        let output = Command::new(&rustc)
            .args(["--print", "sysroot"])
            .output()
            .map_err(|e| format!("could not run `{rustc} --print sysroot`: {e}"))?;
        let sysroot = PathBuf::from(String::from_utf8_lossy(&output.stdout).trim());
        Ok(sysroot
            .join("lib/rustlib")
            .join(WASM_TARGET)
            .join("lib")
            .is_dir())
    };
    if has_target()? {
        return Ok(());
    }
    let missing = format!(
        "the Rust target {WASM_TARGET} is not installed: run `rustup target add {WASM_TARGET}` \
         (or build without the dashboard: GAITCAST_SKIP_WEB=1)"
    );
    let rustup = rustup_path().ok_or_else(|| missing.clone())?;
    println!("cargo:warning=adding the Rust target {WASM_TARGET} with rustup (needed once for the dashboard)");
    let mut command = Command::new(&rustup);
    command.args(["target", "add", WASM_TARGET]);
    if let Ok(toolchain) = std::env::var("RUSTUP_TOOLCHAIN") {
        command.args(["--toolchain", &toolchain]);
    }
    let output = command
        .output()
        .map_err(|e| format!("{missing}\n(running {}: {e})", rustup.display()))?;
    if !output.status.success() || !has_target()? {
        return Err(format!(
            "{missing}\n(`rustup target add` failed: {})",
            String::from_utf8_lossy(&output.stderr).trim()
        ));
    }
    Ok(())
}

/// rustup on PATH, or in `$CARGO_HOME/bin` / `~/.cargo/bin` where rustup-init puts it.
fn rustup_path() -> Option<PathBuf> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(path) = std::env::var_os("PATH") {
        candidates.extend(std::env::split_paths(&path).map(|dir| dir.join("rustup")));
    }
    if let Some(home) = std::env::var_os("CARGO_HOME") {
        candidates.push(PathBuf::from(home).join("bin").join("rustup"));
    }
    if let Some(home) = std::env::var_os("HOME") {
        candidates.push(
            PathBuf::from(home)
                .join(".cargo")
                .join("bin")
                .join("rustup"),
        );
    }
    candidates.into_iter().find(|path| path.is_file())
}

/// Runs `wasm-opt -Oz` in place (see [`wasm_opt`] for where the binary comes from). When no
/// usable wasm-opt can be found or built, or it fails, the bundle is left as bindgen wrote it
/// and a warning says why (the bundle works either way); with `GAITCAST_REQUIRE_WASM_OPT=1`
/// any of that stops the build instead (for CI and deployments that must serve the optimised
/// bundle). `GAITCAST_NO_WASM_OPT=1` skips the step on purpose.
fn optimise(root: &Path, wasm: &Path) -> Result<(), String> {
    let required = std::env::var("GAITCAST_REQUIRE_WASM_OPT").is_ok_and(|v| v == "1");
    let skip = |why: String| -> Result<(), String> {
        if required {
            Err(format!("{why} (GAITCAST_REQUIRE_WASM_OPT=1)"))
        } else {
            println!("cargo:warning={why}: the bundle is not size-optimised");
            Ok(())
        }
    };
    if std::env::var("GAITCAST_NO_WASM_OPT").is_ok_and(|v| v == "1") {
        return skip("GAITCAST_NO_WASM_OPT=1".to_string());
    }
    let wasm_opt = match wasm_opt(root) {
        Ok(path) => path,
        Err(why) => return skip(why),
    };
    let before = std::fs::metadata(wasm).map(|m| m.len()).unwrap_or(0);
    let tmp = wasm.with_extension("opt.wasm");
    let started = std::time::Instant::now();
    let status = Command::new(&wasm_opt)
        .args(WASM_OPT_ARGS)
        .arg(wasm)
        .arg("-o")
        .arg(&tmp)
        .status();
    match status {
        Ok(s) if s.success() => match std::fs::rename(&tmp, wasm) {
            Ok(()) => {
                let after = std::fs::metadata(wasm).map(|m| m.len()).unwrap_or(0);
                println!(
                    "cargo:warning=wasm-opt -Oz: {before} -> {after} bytes ({:.0} s, {})",
                    started.elapsed().as_secs_f64(),
                    wasm_opt.display()
                );
                Ok(())
            }
            Err(e) => skip(format!("wasm-opt output could not replace the bundle: {e}")),
        },
        other => {
            if let Err(e) = std::fs::remove_file(&tmp) {
                println!("cargo:warning=could not remove {}: {e}", tmp.display());
            }
            skip(format!("{} failed ({other:?})", wasm_opt.display()))
        }
    }
}

/// The wasm-opt to run: one of version 116 or later on PATH, else the one this script built
/// before in `target/tools/bin`, else it builds that one now from the registry crate
/// (`cargo install wasm-opt` into `target/tools`, once per clone: binaryen's C++ at
/// [`WASM_OPT_TOOL_OPT_LEVEL`], a persistent build dir so an interrupted build resumes).
/// Debian's binaryen (108) breaks the bundle, so an older wasm-opt on PATH is passed over.
fn wasm_opt(root: &Path) -> Result<PathBuf, String> {
    if usable_wasm_opt(Path::new("wasm-opt")).is_some() {
        return Ok(PathBuf::from("wasm-opt"));
    }
    let tools = root.join("target").join("tools");
    let own = tools.join("bin").join("wasm-opt");
    if usable_wasm_opt(&own).is_some() {
        return Ok(own);
    }
    println!(
        "cargo:warning=building wasm-opt {WASM_OPT_VERSION} (binaryen, C++) into {} for the bundle: once per clone, about 12 min on 2 cores",
        tools.display()
    );
    let (cargo, mut command) = nested_cargo();
    command
        .args(["install", "wasm-opt", "--version", WASM_OPT_VERSION])
        .args(["--locked", "--no-default-features", "--quiet", "--root"])
        .arg(&tools)
        .arg("--target-dir")
        .arg(tools.join("build"))
        .env("CARGO_PROFILE_RELEASE_OPT_LEVEL", WASM_OPT_TOOL_OPT_LEVEL);
    let output = command
        .output()
        .map_err(|e| format!("could not run `{cargo} install wasm-opt`: {e}"))?;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let lines: Vec<&str> = stderr.lines().collect();
        let tail = &lines[lines.len().saturating_sub(12)..];
        return Err(format!(
            "`{cargo} install wasm-opt --version {WASM_OPT_VERSION}` failed ({}; it needs a C++ compiler and the crates.io registry):\n{}",
            output.status,
            tail.join("\n")
        ));
    }
    usable_wasm_opt(&own).map(|_| own.clone()).ok_or_else(|| {
        format!(
            "{} was installed but does not run as wasm-opt 116 or later",
            own.display()
        )
    })
}

/// The `--version` line of `program` when it runs and is binaryen 116 or later.
fn usable_wasm_opt(program: &Path) -> Option<String> {
    let output = Command::new(program).arg("--version").output().ok()?;
    if !output.status.success() {
        return None;
    }
    let version = String::from_utf8_lossy(&output.stdout).trim().to_string();
    let major = version
        .split(|c: char| !c.is_ascii_digit())
        .find_map(|word| word.parse::<u32>().ok().filter(|v| *v >= 100))?;
    if major < 116 {
        println!("cargo:warning=`{}` is `{version}`, older than 116 (Debian's breaks the bundle): not used", program.display());
        return None;
    }
    Some(version)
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
    println!("cargo:rerun-if-env-changed=GAITCAST_REQUIRE_WASM_OPT");
    println!("cargo:rerun-if-env-changed=GAITCAST_NO_WASM_OPT");
}

/// The cargo that runs this script (its path, for messages, and a command of it) without the
/// outer build's environment ([`OUTER_ENV`]).
fn nested_cargo() -> (String, Command) {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let mut command = Command::new(&cargo);
    for name in OUTER_ENV {
        command.env_remove(name);
    }
    (cargo, command)
}

/// Runs the nested cargo build; returns the path of the built `.wasm`.
fn build_wasm(root: &Path) -> Result<PathBuf, String> {
    let target_dir = root.join("target").join("web");
    let (cargo, mut command) = nested_cargo();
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
