//! Criterion benches: one sample through a single expert's estimator vs the three-expert
//! library (level, incline, stairs; switch and blend), default training configuration, on an
//! emulated level -> stairs stream; plus the predictive log-likelihood alone.
//!
//! `cargo bench -p gaitcast-library --bench library`
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use gaitcast_eval::emulate::{condition_change_trial, emulated_trial, split_at_heel_strike};
use gaitcast_gait::GaitCondition;
use gaitcast_library::predictive::{log_predictive, PredictiveScratch};
use gaitcast_library::{LabelledTrial, ModelLibrary, SelectionMode, SelectorConfig};
use gaitcast_method::{Estimator, PhaseMethod, TrainConfig, Trial};

fn setup() -> Option<(ModelLibrary, Trial)> {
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
        let t = emulated_trial(c.name(), c, 1.0, 3 + i as u64).ok()?;
        let (tr, _, _) = split_at_heel_strike(&t, 0.7, &cfg.segmentation).ok()?;
        train.push(LabelledTrial {
            condition: c.name().into(),
            trial: tr,
        });
    }
    let lib = ModelLibrary::train(&train, &cfg, SelectorConfig::default()).ok()?;
    let (trial, _) = condition_change_trial(
        "bench",
        &[
            (GaitCondition::level(3.0), 10.0),
            (GaitCondition::stairs(), 10.0),
        ],
        9,
    )
    .ok()?;
    Some((lib, trial))
}

fn run_stream(est: &mut dyn Estimator, trial: &Trial, k: &mut usize) {
    let n = trial.len();
    let obs = [
        trial.observed[0].values[*k % n],
        trial.observed[1].values[*k % n],
    ];
    black_box(est.step(black_box(&obs)));
    *k += 1;
}

fn bench(c: &mut Criterion) {
    let Some((lib, trial)) = setup() else {
        eprintln!("bench setup failed: could not train the library on emulated trials");
        return;
    };
    let level = lib.expert("level").cloned();
    let mut g = c.benchmark_group("library_step");
    if let Some(model) = &level {
        if let Ok(mut est) = model.estimator(PhaseMethod::Cip, 100.0) {
            let mut k = 0;
            g.bench_function("single_expert_cip", |b| {
                b.iter(|| run_stream(est.as_mut(), &trial, &mut k))
            });
        }
    }
    if let Ok(mut est) = lib.estimator(PhaseMethod::Cip, 100.0) {
        let mut k = 0;
        g.bench_function("library3_switch_cip", |b| {
            b.iter(|| run_stream(&mut est, &trial, &mut k))
        });
    }
    let blend = ModelLibrary {
        selector: SelectorConfig {
            mode: SelectionMode::Blend,
            ..lib.selector.clone()
        },
        ..lib.clone()
    };
    if let Ok(mut est) = blend.estimator(PhaseMethod::Cip, 100.0) {
        let mut k = 0;
        g.bench_function("library3_blend_cip", |b| {
            b.iter(|| run_stream(&mut est, &trial, &mut k))
        });
    }
    g.finish();
    if let Some(model) = &level {
        let mut s = PredictiveScratch::new(model);
        let mut k = 0usize;
        c.bench_function("log_predictive_one_expert", |b| {
            b.iter(|| {
                let n = trial.len();
                let obs = [
                    trial.observed[0].values[k % n],
                    trial.observed[1].values[k % n],
                ];
                k += 1;
                black_box(log_predictive(
                    model,
                    black_box((k % 100) as f64 / 100.0),
                    &obs,
                    3.0,
                    &mut s,
                ))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
