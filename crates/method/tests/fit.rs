//! The estimators' fit statistic (`StepEstimate::fit_nis`): about 1 on observations drawn from
//! the model's own generative process, large when the IMU is mounted differently.
//!
//! Data "from the model": weights drawn from the prior and relaxed toward it by the
//! carry-over process (`w - mu0 <- a (w - mu0) + sqrt(1 - a^2) L z`, `a = rho^dphase`), the
//! phase advancing at the model's mean step rate, and each observed channel
//! `Phi(phase)^T w_d` plus white noise of the model's measurement variance. The expected
//! value (1) comes from the NIS consistency test, not from the code under test.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]
#![allow(clippy::needless_range_loop)]

mod common;

use gaitcast_method::basis::Basis;
use gaitcast_method::bip::Rng;
use gaitcast_method::{linalg, train, Model, PhaseMethod, TrainConfig};

/// The synthetic model, with a stated measurement noise (angle 1 deg^2, rate 100 (deg/s)^2).
fn model() -> Model {
    let durs = [1.0, 1.08, 0.95, 1.12, 1.03, 0.97];
    let trials: Vec<_> = (0..3)
        .map(|i| common::synthetic_trial(&format!("syn{i}"), &durs[i..], 12, 100.0).0)
        .collect();
    let cfg = TrainConfig {
        basis: Basis::von_mises_auto(10, 1.0),
        obs_noise_scale: 1.0,
        enkf_members: 24,
        ..TrainConfig::default()
    };
    let mut m = train(&trials, &cfg).expect("train");
    m.residual_var[0] = 1.0;
    m.residual_var[1] = 100.0;
    m
}

/// `secs` of observations (angle, rate) drawn from the model; `angle_offset_deg` is added to
/// the angle (a shifted mount).
fn draw(m: &Model, secs: f64, angle_offset_deg: f64, seed: u64) -> Vec<[f64; 2]> {
    let n = m.prior.dim();
    let b = m.basis.len();
    let (l, _) = linalg::cholesky_jittered(&m.prior.cov, n).expect("prior Cholesky");
    let mut rng = Rng::new(seed);
    let mut dev = vec![0.0; n];
    let corr = |rng: &mut Rng, out: &mut [f64]| {
        let z: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        for i in 0..n {
            out[i] = linalg::dot(&l[i * n..i * n + i + 1], &z[..i + 1]);
        }
    };
    corr(&mut rng, &mut dev);
    let dt = 1.0 / m.sample_rate_hz;
    let rate = m.rate_mean_hz;
    let rho = m.config.carryover_per_cycle;
    let a = rho.powf(rate * dt);
    let mut fresh = vec![0.0; n];
    let mut phase = 0.3;
    let mut out = Vec::new();
    for _ in 0..(secs / dt) as usize {
        corr(&mut rng, &mut fresh);
        for i in 0..n {
            dev[i] = a * dev[i] + (1.0 - a * a).sqrt() * fresh[i];
        }
        let row = m.basis.row(phase);
        let mut y = [0.0; 2];
        for d in 0..2 {
            let w: Vec<f64> = (0..b)
                .map(|k| m.prior.mean[d * b + k] + dev[d * b + k])
                .collect();
            let noise_var = m.config.obs_noise_scale * m.residual_var[d];
            y[d] = linalg::dot(&row, &w) + noise_var.sqrt() * rng.normal();
        }
        y[0] += angle_offset_deg;
        out.push(y);
        phase = (phase + rate * dt).rem_euclid(1.0);
    }
    out
}

/// Mean of `fit_nis` over the last `tail_secs` of a run (every value there must be finite).
fn mean_fit(m: &Model, method: PhaseMethod, obs: &[[f64; 2]], tail_secs: f64) -> f64 {
    let mut est = m.estimator(method, 100.0).expect("estimator");
    let tail = (tail_secs * m.sample_rate_hz) as usize;
    let mut vals = Vec::new();
    for (k, y) in obs.iter().enumerate() {
        let e = est.step(y);
        if k + tail >= obs.len() {
            assert!(
                e.fit_nis.is_finite(),
                "{method}: fit_nis undefined at sample {k}"
            );
            vals.push(e.fit_nis);
        }
    }
    vals.iter().sum::<f64>() / vals.len() as f64
}

#[test]
fn fit_nis_is_about_one_on_model_data_and_large_on_a_shifted_mount() {
    let m = model();
    let good = draw(&m, 24.0, 0.0, 11);
    let shifted = draw(&m, 12.0, 10.0, 12);
    for method in [PhaseMethod::Cip, PhaseMethod::Bip, PhaseMethod::Enkf] {
        let fit = mean_fit(&m, method, &good, 16.0);
        let bad = mean_fit(&m, method, &shifted, 6.0);
        eprintln!(
            "{method}: fit_nis {fit:.3} on model data, {bad:.1} with the mount shifted 10 deg"
        );
        assert!(
            (0.6..=1.6).contains(&fit),
            "{method}: fit_nis {fit} on data drawn from the model (expected about 1)"
        );
        assert!(
            bad > 5.0 * fit.max(1.0),
            "{method}: fit_nis {bad} with a 10 deg mount shift is not clearly larger than {fit}"
        );
    }
}

#[test]
fn fit_nis_is_nan_before_updates_and_for_the_template() {
    let m = model();
    let obs = draw(&m, 5.0, 0.0, 13);
    let mut cip = m.estimator(PhaseMethod::Cip, 100.0).expect("cip");
    let first = cip.step(&obs[0]);
    assert!(first.fit_nis.is_nan(), "defined after one sample");
    let mut mean = m.estimator(PhaseMethod::Mean, 100.0).expect("mean");
    for y in &obs {
        assert!(
            mean.step(y).fit_nis.is_nan(),
            "the template has no innovation"
        );
    }
    // a gap leaves the statistic where it was
    let mut bip = m.estimator(PhaseMethod::Bip, 100.0).expect("bip");
    let mut last = f64::NAN;
    for y in &obs {
        last = bip.step(y).fit_nis;
    }
    assert!(last.is_finite());
    let gap = bip.step(&[f64::NAN, f64::NAN]).fit_nis;
    assert_eq!(gap, last);
}
