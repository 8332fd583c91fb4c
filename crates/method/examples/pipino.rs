//! Dev harness on the walking-pipino splits, with the honest protocol only: every setting is
//! chosen by grouped cross-validation inside the training files (`gaitcast_method::select`),
//! then the test files are scored once. No option of this harness reads a test score to
//! choose anything.
//!
//! `cargo run --release -p gaitcast-method --example pipino -- [within|across|both] [--cal] [--json]`
//! Reads ../shared/datasets/walking-pipino/trials/*.csv relative to the repository root
//! (or $PIPINO_DIR). Examples may do I/O; the library may not.
#![allow(clippy::field_reassign_with_default, clippy::type_complexity)]

#[path = "../tests/common/pipino.rs"]
mod pipino;

use gaitcast_method::select::{default_grid, select, SelectConfig};
use gaitcast_method::{evaluate, PhaseMethod, TrainConfig, Trial};
use pipino::{read_trial, splits};

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or("both".into());
    let dir = pipino::dataset_dir().ok_or(
        "walking-pipino not found (../shared/datasets/walking-pipino/trials or $PIPINO_DIR)",
    )?;
    let mut base = TrainConfig::default();
    base.standing_calibration = args.iter().any(|a| a == "--cal");
    let mut methods = PhaseMethod::ALL.to_vec();
    methods.push(PhaseMethod::Ridge);
    for (label, tr, te) in splits(&dir)? {
        if which != "both" && which != label {
            continue;
        }
        let train: Vec<Trial> = tr.iter().map(|p| read_trial(p)).collect::<Result<_, _>>()?;
        let test: Vec<Trial> = te.iter().map(|p| read_trial(p)).collect::<Result<_, _>>()?;
        let t0 = std::time::Instant::now();
        let sel = select(&train, &base, &default_grid(), &SelectConfig::default())
            .map_err(|e| e.to_string())?;
        println!(
            "== {label}: chose {} (inner {:.4}, sd x {:.3}) in {:.1} s",
            sel.chosen.join(", "),
            sel.inner_score,
            sel.output_sd_scale,
            t0.elapsed().as_secs_f64()
        );
        let r = evaluate(&train, &test, &methods, 100.0, &sel.config).map_err(|e| e.to_string())?;
        for (m, s) in &r.methods {
            println!(
                "{m:10} now {:.3} ahead {:.3} cov {:.3}/{:.3} hs sd {:.2}% {:.1} us",
                s.nrmse_now,
                s.nrmse_ahead,
                s.coverage_2sigma,
                s.coverage_2sigma_ahead,
                r.phase.by_method[m].heel_strike_sd_pct,
                s.us_per_sample
            );
        }
        if args.iter().any(|a| a == "--json") {
            println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
        }
    }
    Ok(())
}
