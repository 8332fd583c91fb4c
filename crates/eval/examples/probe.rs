//! Development probe: prints the selector's scores around each condition change of an
//! emulated switching trial, and the time per sample of each estimator.
//! `cargo run --release -p gaitcast-library --example probe [segment_secs] [minutes]`
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::time::Instant;

use gaitcast_eval::emulate::{condition_change_trial, emulated_trial, split_at_heel_strike};
use gaitcast_gait::GaitCondition;
use gaitcast_library::{LabelledTrial, ModelLibrary, SelectorConfig};
use gaitcast_method::{Estimator, PhaseMethod, TrainConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let secs: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20.0);
    let minutes: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let cfg = TrainConfig::default();
    let mut train = Vec::new();
    for (i, c) in [
        GaitCondition::level(3.0),
        GaitCondition::incline(3.0, 6.0),
        GaitCondition::stairs(),
    ]
    .into_iter()
    .enumerate()
    {
        let t = emulated_trial(c.name(), c, minutes, 11 + i as u64)?;
        let (tr, _, _) = split_at_heel_strike(&t, 0.7, &cfg.segmentation)?;
        train.push(LabelledTrial {
            condition: c.name().into(),
            trial: tr,
        });
    }
    for (i, c) in [
        GaitCondition::level(3.0),
        GaitCondition::incline(3.0, 6.0),
        GaitCondition::stairs(),
    ]
    .into_iter()
    .enumerate()
    {
        let t = emulated_trial(c.name(), c, minutes, 11 + i as u64)?;
        let (tr, te, _) = split_at_heel_strike(&t, 0.7, &cfg.segmentation)?;
        let r = gaitcast_method::evaluate(
            &[tr],
            &[te],
            &[PhaseMethod::Cip, PhaseMethod::Mean],
            100.0,
            &cfg,
        )?;
        for (m, x) in &r.methods {
            eprintln!(
                "{}: {m} nrmse now {:.3} ahead {:.3}",
                c.name(),
                x.nrmse_now,
                x.nrmse_ahead
            );
        }
    }
    let t0 = Instant::now();
    let lib = ModelLibrary::train(&train, &cfg, SelectorConfig::default())?;
    eprintln!("train library: {:.2} s", t0.elapsed().as_secs_f64());
    let plan = [
        (GaitCondition::level(3.0), secs),
        (GaitCondition::incline(3.0, 6.0), secs),
        (GaitCondition::stairs(), secs),
        (GaitCondition::level(3.0), secs),
    ];
    let (trial, segs) = condition_change_trial("probe", &plan, 61)?;
    for method in [PhaseMethod::Cip, PhaseMethod::Mean] {
        let mut single = lib.experts[0].model.estimator(method, 100.0)?;
        let mut obs = vec![0.0; 2];
        let t0 = Instant::now();
        for k in 0..trial.len() {
            obs[0] = trial.observed[0].values[k];
            obs[1] = trial.observed[1].values[k];
            single.step(&obs);
        }
        eprintln!(
            "{method}: {:.1} us/sample (one expert)",
            t0.elapsed().as_secs_f64() * 1e6 / trial.len() as f64
        );
    }
    let mut est = lib.estimator(PhaseMethod::Cip, 100.0)?;
    let mut obs = vec![0.0; 2];
    let t0 = Instant::now();
    for k in 0..trial.len() {
        obs[0] = trial.observed[0].values[k];
        obs[1] = trial.observed[1].values[k];
        let e = est.step(&obs);
        if k % 25 == 0 {
            let seg = segs
                .iter()
                .find(|s| k >= s.start && k < s.end)
                .map(|s| s.condition.as_str())
                .unwrap_or("?");
            let sc: Vec<String> = est
                .scores()
                .iter()
                .map(|(c, s)| format!("{c}={s:8.1}"))
                .collect();
            let ph: Vec<String> = (0..est.n_experts())
                .map(|i| {
                    format!(
                        "{:.2}",
                        est.expert_estimate(i).map(|x| x.phase).unwrap_or(f64::NAN)
                    )
                })
                .collect();
            println!(
                "{:6.2}s truth={seg:8} active={:8} {} phases={} out_phase={:.2}",
                k as f64 / 100.0,
                est.active_condition(),
                sc.join(" "),
                ph.join(","),
                e.phase
            );
        }
    }
    eprintln!(
        "library: {:.1} us/sample",
        t0.elapsed().as_secs_f64() * 1e6 / trial.len() as f64
    );
    Ok(())
}
