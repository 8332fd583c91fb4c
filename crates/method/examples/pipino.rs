//! Dev harness: evaluates every method on the walking-pipino splits of issue 2.
//!
//! `cargo run --release -p gaitcast-method --example pipino -- [within|across|both] [--cal]`
//! Reads ../shared/datasets/walking-pipino/trials/*.csv relative to the repository root
//! (or $PIPINO_DIR); prints one JSON object per split. Examples may do I/O; the library may not.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]
#![allow(
    clippy::needless_range_loop,
    clippy::type_complexity,
    clippy::cloned_ref_to_slice_refs,
    clippy::field_reassign_with_default
)]

#[path = "../tests/common/pipino.rs"]
mod pipino;

use gaitcast_method::{evaluate, PhaseMethod, TrainConfig, Trial};
use pipino::{read_trial, splits};

#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or("both".into());
    let Some(dir) = pipino::dataset_dir() else {
        println!("walking-pipino not found (../shared/datasets/walking-pipino/trials or $PIPINO_DIR): skipping");
        return Ok(());
    };
    let mut cfg = TrainConfig::default();
    cfg.standing_calibration = args.iter().any(|a| a == "--cal");
    cfg.select_basis = args.iter().any(|a| a == "--select");
    cfg.register_features = !args.iter().any(|a| a == "--noreg");
    if args.iter().any(|a| a == "--nofuse") {
        cfg.fuse_heel_strike = false;
    }
    if args.iter().any(|a| a == "--calchannel") {
        cfg.standing_calibration = true;
        cfg.standing_calibration_per_channel = true;
    }
    if args.iter().any(|a| a == "--decoupled") {
        cfg.cip_joint = false;
    }
    if args.iter().any(|a| a == "--startnow") {
        cfg.start_at_heel_strike = false;
    }
    for a in &args {
        if let Some(v) = a.strip_prefix("--noise=") {
            cfg.obs_noise_scale = v.parse().map_err(|e| format!("{e}"))?;
        }
        if let Some(v) = a.strip_prefix("--rho=") {
            cfg.carryover_per_cycle = v.parse().map_err(|e| format!("{e}"))?;
        }
        if let Some(v) = a.strip_prefix("--mscale=") {
            cfg.tracker.meas_sd_scale = v.parse().map_err(|e| format!("{e}"))?;
        }
        if let Some(v) = a.strip_prefix("--racc=") {
            cfg.tracker.rate_accel_var = v.parse().map_err(|e| format!("{e}"))?;
        }
        if let Some(v) = a.strip_prefix("--bases=") {
            cfg.basis = gaitcast_method::basis::Basis::von_mises_auto(
                v.parse().map_err(|e| format!("{e}"))?,
                1.0,
            );
        }
        if let Some(v) = a.strip_prefix("--q=") {
            cfg.bip_phase_accel_var = v.parse().map_err(|e| format!("{e}"))?;
        }
    }
    if args.iter().any(|a| a == "--table52") {
        // Thesis Table 5.2 on this data: reproduction of every training step of the within split.
        let (_, tr, _) = splits(&dir)?.into_iter().next().ok_or("no split")?;
        let trials: Vec<Trial> = tr.iter().map(|p| read_trial(p)).collect::<Result<_, _>>()?;
        let mut per_channel: Vec<(String, Vec<Vec<f64>>)> = Vec::new();
        for t in &trials {
            let hs = gaitcast_method::model::trial_heel_strikes(t, &cfg.segmentation)
                .map_err(|e| e.to_string())?;
            for (ci, c) in t.observed.iter().chain(&t.controlled).enumerate() {
                if per_channel.len() <= ci {
                    per_channel.push((c.name.clone(), Vec::new()));
                }
                for w in hs.windows(2) {
                    if (w[1] - w[0]) as f64 / t.sample_rate_hz <= cfg.max_step_secs {
                        per_channel[ci].1.push(c.values[w[0]..w[1]].to_vec());
                    }
                }
            }
        }
        use gaitcast_method::basis::{reproduction_error, Basis};
        for basis in [
            Basis::von_mises_auto(16, 1.0),
            Basis::von_mises_auto(20, 1.0),
            Basis::Fourier { n_harmonics: 7 },
            Basis::Fourier { n_harmonics: 3 },
        ] {
            for (name, trajs) in &per_channel {
                let r = reproduction_error(&basis, trajs, cfg.ridge);
                println!(
                    "table52 {basis:?} {name}: steps {} mse {:.3} mape_stance {:.2}% gap {:.4}%",
                    trajs.len(),
                    r.mse,
                    r.mape_pct,
                    r.gap_pct
                );
            }
        }
        return Ok(());
    }
    let methods = PhaseMethod::ALL;
    let mut all = splits(&dir)?;
    if args.iter().any(|a| a == "--perleg") {
        all = all
            .into_iter()
            .flat_map(|(l, tr, te)| {
                let leg = |v: &Vec<std::path::PathBuf>, s: &str| {
                    v.iter()
                        .filter(|p| p.to_string_lossy().ends_with(s))
                        .cloned()
                        .collect::<Vec<_>>()
                };
                [
                    (l, leg(&tr, "_L.csv"), leg(&te, "_L.csv")),
                    (l, leg(&tr, "_R.csv"), leg(&te, "_R.csv")),
                ]
            })
            .collect();
    }
    for (label, tr, te) in all {
        if which != "both" && which != label {
            continue;
        }
        let train: Vec<Trial> = tr.iter().map(|p| read_trial(p)).collect::<Result<_, _>>()?;
        let test: Vec<Trial> = te.iter().map(|p| read_trial(p)).collect::<Result<_, _>>()?;
        let r = evaluate(&train, &test, &methods, 100.0, &cfg).map_err(|e| e.to_string())?;
        println!(
            "== {label}: train {} files, test {} files, {} steps, cal={}",
            train.len(),
            test.len(),
            r.train_steps,
            cfg.standing_calibration
        );
        for (m, s) in &r.methods {
            let ch: Vec<String> = s
                .channels
                .iter()
                .map(|(n, c)| format!("{n} {:.3}/{:.3}", c.now.nrmse, c.ahead.nrmse))
                .collect();
            println!(
                "{m:10} now {:.3} ahead {:.3} pertrial {:.3}/{:.3} cov {:.3}/{:.3} r2 {:.2} mape {:.1}% stand {:.3}/{:.3} {:.1} us  [{}]  hs {:.1}+-{:.1}% po {:.1}+-{:.1}%",
                s.nrmse_now, s.nrmse_ahead, s.nrmse_now_per_trial, s.nrmse_ahead_per_trial, s.coverage_2sigma, s.coverage_2sigma_ahead, s.r2_now, s.mape_stance_pct_now, s.nrmse_standing_before, s.nrmse_standing_after, s.us_per_sample, ch.join(", "),
                r.phase.by_method[m].heel_strike_mean_pct, r.phase.by_method[m].heel_strike_sd_pct, r.phase.by_method[m].push_off_mean_pct, r.phase.by_method[m].push_off_sd_pct
            );
        }
        // phase error against the time-linear phase between heel-force heel strikes
        if let Ok(dump) = std::env::var("PIPINO_DUMP") {
            use std::io::Write;
            let mut f = std::fs::File::create(&dump).map_err(|e| e.to_string())?;
            for tr in &r.traces {
                for k in 0..tr.phase.len() {
                    let hs = tr.heel_strikes.contains(&k) as u8;
                    writeln!(
                        f,
                        "{},{},{},{},{},{},{},{},{}",
                        tr.trial,
                        tr.method,
                        k,
                        tr.angle[k],
                        tr.velocity[k],
                        tr.phase[k],
                        hs,
                        tr.measured[0][k],
                        tr.now[0][k].mean
                    )
                    .map_err(|e| e.to_string())?;
                }
            }
        }
        let mut by: std::collections::BTreeMap<String, (f64, usize, f64)> = Default::default();
        for tr in &r.traces {
            for w in tr.heel_strikes.windows(2) {
                let len = (w[1] - w[0]) as f64;
                if len > 200.0 {
                    continue;
                }
                for k in w[0]..w[1] {
                    let truth = (k - w[0]) as f64 / len;
                    let e = gaitcast_method::phase::wrap_diff(tr.phase[k], truth);
                    let ent = by.entry(tr.method.clone()).or_default();
                    if e.is_finite() {
                        ent.0 += e * e;
                        ent.1 += 1;
                        ent.2 += e;
                    }
                }
            }
        }
        for (m, (se, n, s)) in &by {
            println!(
                "phase {m:10} rms err {:.1}% bias {:.1}%",
                100.0 * (se / *n as f64).sqrt(),
                100.0 * s / *n as f64
            );
        }
        if args.iter().any(|a| a == "--json") {
            println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
        }
    }
    Ok(())
}
