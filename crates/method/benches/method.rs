//! Criterion benches: one filter step per leg at 16 von Mises bases x 8 DOFs (4 observed:
//! sagittal angle, sagittal velocity, frontal and transverse angle; 4 controlled: heel, toe,
//! inner and outer metatarsal), and a training fit of 300 steps.
//!
//! `cargo bench -p gaitcast-method --bench method`
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]
#![allow(
    clippy::needless_range_loop,
    clippy::type_complexity,
    clippy::cloned_ref_to_slice_refs
)]

use criterion::{criterion_group, criterion_main, Criterion};
use gaitcast_method::basis::Basis;
use gaitcast_method::{train, Channel, PhaseMethod, TrainConfig, Trial};
use std::f64::consts::TAU;
use std::hint::black_box;

fn smooth_step(x: f64, w: f64) -> f64 {
    0.5 * (1.0 + (x / w).tanh())
}

/// Synthetic 8-DOF gait with `n_steps` steps of varying duration.
fn trial(name: &str, n_steps: usize, seed: u64) -> Trial {
    let rate_hz = 100.0;
    let mut ch: Vec<Vec<f64>> = vec![Vec::new(); 8];
    let mut p_total = 0.0_f64;
    let mut s = seed;
    let mut noise = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let mut dur = 1.0;
    let mut last_step = 0usize;
    while p_total < n_steps as f64 {
        let step = p_total.floor() as usize;
        if step != last_step {
            dur = 1.0 + 0.1 * noise();
            last_step = step;
        }
        let r = 1.0 / dur;
        let p = p_total.rem_euclid(1.0);
        let ang = 20.0 * (TAU * p).cos() + 6.0 * (2.0 * TAU * p + 0.6).sin() - 15.0;
        let vel = (-20.0 * TAU * (TAU * p).sin() + 12.0 * TAU * (2.0 * TAU * p + 0.6).cos()) * r;
        ch[0].push(ang + noise());
        ch[1].push(vel + 5.0 * noise());
        ch[2].push(3.0 * (TAU * p).sin() + noise());
        ch[3].push(2.0 * (2.0 * TAU * p).cos() + noise());
        ch[4].push(
            1000.0 * smooth_step(p - 0.002, 0.004) * smooth_step(0.45 - p, 0.03)
                + 20.0
                + 10.0 * noise(),
        );
        ch[5].push(
            800.0 * smooth_step(p - 0.2, 0.03) * smooth_step(0.62 - p, 0.02)
                + 30.0
                + 10.0 * noise(),
        );
        ch[6].push(
            500.0 * smooth_step(p - 0.1, 0.03) * smooth_step(0.55 - p, 0.03) + 10.0 * noise(),
        );
        ch[7].push(
            400.0 * smooth_step(p - 0.15, 0.03) * smooth_step(0.5 - p, 0.03) + 10.0 * noise(),
        );
        p_total += r / rate_hz;
    }
    let names = [
        "shank_angle_deg",
        "shank_sag_gyro_dps",
        "shank_frontal_deg",
        "shank_transverse_deg",
        "heel_counts",
        "toe_counts",
        "met_inner_counts",
        "met_outer_counts",
    ];
    let mk = |i: usize| Channel {
        name: names[i].into(),
        values: ch[i].clone(),
    };
    Trial {
        name: name.into(),
        sample_rate_hz: rate_hz,
        imu_raw: vec![],
        observed: (0..4).map(mk).collect(),
        controlled: (4..8).map(mk).collect(),
        heel_index: Some(0),
    }
}

fn cfg() -> TrainConfig {
    TrainConfig {
        basis: Basis::von_mises_auto(16, 1.0),
        ..TrainConfig::default()
    }
}

fn bench_step(c: &mut Criterion) {
    let trials: Vec<Trial> = (0..3).map(|i| trial(&format!("t{i}"), 30, i)).collect();
    let model = match train(&trials, &cfg()) {
        Ok(m) => m,
        Err(e) => panic!("bench model: {e}"),
    };
    let test = trial("test", 20, 99);
    let samples: Vec<Vec<f64>> = (0..test.len())
        .map(|k| test.observed.iter().map(|c| c.values[k]).collect())
        .collect();
    for method in PhaseMethod::ALL {
        let mut est = match model.estimator(method, 100.0) {
            Ok(e) => e,
            Err(e) => panic!("{method}: {e}"),
        };
        // run into walking so the filters are started
        for s in samples.iter().take(300) {
            est.step(s);
        }
        let mut k = 300;
        c.bench_function(&format!("step_16x8_{method}"), |b| {
            b.iter(|| {
                k = if k + 1 >= samples.len() { 300 } else { k + 1 };
                black_box(est.step(black_box(&samples[k])))
            })
        });
    }
}

fn bench_fit(c: &mut Criterion) {
    let trials: Vec<Trial> = (0..10).map(|i| trial(&format!("t{i}"), 31, i)).collect();
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    g.bench_function("train_300_steps_16x8", |b| {
        b.iter(|| black_box(train(black_box(&trials), &cfg()).map(|m| m.training.n_steps)))
    });
    g.finish();
}

criterion_group!(benches, bench_step, bench_fit);
criterion_main!(benches);
