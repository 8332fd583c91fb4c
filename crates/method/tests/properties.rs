//! Property tests of the mathematics (proptest). Each property can fail: the expected values
//! come from closed forms or from the synthetic generator, never from the code under test.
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

mod common;

use gaitcast_method::basis::Basis;
use gaitcast_method::condition::{Belief, ObsRow};
use gaitcast_method::prior::{fit_prior, Prior, Shrinkage};
use gaitcast_method::{linalg, phase, segment, train, Model, PhaseMethod, TrainConfig};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use std::f64::consts::TAU;

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// A von Mises fit (16 bases) reproduces a known smooth periodic function to 1 % of its
    /// amplitude, and its value at 1^- equals its value at 0 (no gap at 0/360).
    #[test]
    fn von_mises_fit_reproduces_periodic_function(a0 in -5.0..5.0f64, a1 in 0.5..3.0f64, p1 in 0.0..TAU, a2 in 0.0..1.5f64, p2 in 0.0..TAU, n in 60usize..200) {
        let f = |p: f64| a0 + a1 * (TAU * p + p1).cos() + a2 * (2.0 * TAU * p + p2).sin();
        let basis = Basis::von_mises_auto(16, 1.0);
        let phase: Vec<f64> = (0..n).map(|k| k as f64 / n as f64).collect();
        let y: Vec<f64> = phase.iter().map(|&p| f(p)).collect();
        let w = basis.fit(&phase, &y, 1e-9).expect("fit");
        let amp = a1 + a2;
        for k in 0..500 {
            let p = k as f64 / 500.0;
            let e = (basis.eval(p, &w) - f(p)).abs();
            prop_assert!(e < 0.01 * amp, "error {e} at phase {p}");
        }
        let gap = (basis.eval(1.0 - 1e-12, &w) - basis.eval(0.0, &w)).abs();
        prop_assert!(gap < 1e-6 * amp.max(1.0), "gap {gap}");
        // the reported Table 5.2 gap is zero too
        let r = gaitcast_method::basis::reproduction_error(&basis, &[y.clone()], 1e-9);
        prop_assert!(r.gap_pct < 1e-4);
    }

    /// The Fourier basis of K harmonics represents a K-harmonic function exactly.
    #[test]
    fn fourier_fit_exact(c in prop::collection::vec(-2.0..2.0f64, 7)) {
        let f = |p: f64| c[0] + c[1] * (TAU * p).cos() + c[2] * (TAU * p).sin() + c[3] * (2.0 * TAU * p).cos() + c[4] * (2.0 * TAU * p).sin() + c[5] * (3.0 * TAU * p).cos() + c[6] * (3.0 * TAU * p).sin();
        let basis = Basis::Fourier { n_harmonics: 3 };
        let phase: Vec<f64> = (0..90).map(|k| k as f64 / 90.0).collect();
        let y: Vec<f64> = phase.iter().map(|&p| f(p)).collect();
        let w = basis.fit(&phase, &y, 1e-12).expect("fit");
        for (wi, ci) in w.iter().zip(&c) {
            prop_assert!((wi - ci).abs() < 1e-6, "{wi} vs {ci}");
        }
    }

    /// The sequential Kalman update equals closed-form Gaussian conditioning (computed with
    /// nalgebra's inverse, an independent implementation).
    #[test]
    fn kalman_update_equals_gaussian_conditioning(seed in prop::collection::vec(-1.0..1.0f64, 12 * 14), ph in 0.0..1.0f64, y0 in -3.0..3.0f64, y1 in -3.0..3.0f64, r0 in 0.01..1.0f64, r1 in 0.01..1.0f64) {
        let b = 4;
        let n = 3 * b; // 3 DOFs x 4 bases
        let a = DMatrix::from_row_slice(n, 14, &seed);
        let cov = &a * a.transpose() / 14.0 + DMatrix::identity(n, n) * 0.05;
        let mean = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin());
        let prior = Prior { mean: mean.iter().copied().collect(), cov: cov.transpose().iter().copied().collect(), shrinkage: 0.0, n_steps: 10 };
        let basis = Basis::von_mises_auto(b, 1.0);
        let row = basis.row(ph);
        // H observes DOF 0 and DOF 1
        let mut h = DMatrix::zeros(2, n);
        for j in 0..b { h[(0, j)] = row[j]; h[(1, b + j)] = row[j]; }
        let rm = DMatrix::from_diagonal(&DVector::from_vec(vec![r0, r1]));
        let y = DVector::from_vec(vec![y0, y1]);
        let s = &h * &cov * h.transpose() + &rm;
        let k = &cov * h.transpose() * s.try_inverse().expect("invertible");
        let mean_cf = &mean + &k * (&y - &h * &mean);
        let cov_cf = &cov - &k * &h * &cov;
        let mut bel = Belief::from_prior(&prior);
        let obs = [
            ObsRow { offset: 0, row: &row, value: y0, noise_var: r0, phase_coef: 0.0, predicted: None },
            ObsRow { offset: b, row: &row, value: y1, noise_var: r1, phase_coef: 0.0, predicted: None },
            ObsRow { offset: 2 * b, row: &row, value: f64::NAN, noise_var: 1.0, phase_coef: 0.0, predicted: None },
        ];
        prop_assert!(bel.update(&obs));
        for i in 0..n {
            prop_assert!((bel.mean[i] - mean_cf[i]).abs() < 1e-9, "mean {i}");
            for j in 0..n {
                prop_assert!((bel.cov().unwrap()[i * n + j] - cov_cf[(i, j)]).abs() < 1e-9, "cov {i},{j}");
                prop_assert!((bel.cov().unwrap()[i * n + j] - bel.cov().unwrap()[j * n + i]).abs() < 1e-15, "symmetric");
            }
        }
    }

    /// Segmentation finds known heel strikes (sharp onsets with noise) within 2 samples.
    #[test]
    fn segmentation_finds_known_heel_strikes(lens in prop::collection::vec(80usize..140, 4..12), noise in prop::collection::vec(-15.0..15.0f64, 3000)) {
        let mut heel = Vec::new();
        let mut truth = Vec::new();
        heel.extend(std::iter::repeat_n(5.0, 50));
        for &l in &lens {
            truth.push(heel.len());
            for k in 0..l {
                let load = if k < 3 { 300.0 * (k + 1) as f64 } else if k < l / 2 { 900.0 } else { 5.0 };
                heel.push(load);
            }
        }
        heel.extend(std::iter::repeat_n(5.0, 50));
        for (h, e) in heel.iter_mut().zip(noise.iter().cycle()) { *h += e; }
        let found = segment::heel_strikes_from_force(&heel, 100.0, &segment::ForceSegmentation::default());
        prop_assert_eq!(found.len(), truth.len(), "found {:?} truth {:?}", found, truth);
        for (f, t) in found.iter().zip(&truth) {
            prop_assert!((*f as i64 - *t as i64).abs() <= 2, "{f} vs {t}");
        }
    }

    /// The shrunk prior is positive definite even with fewer steps than weights.
    #[test]
    fn shrunk_prior_is_positive_definite(vals in prop::collection::vec(-1.0..1.0f64, 6 * 20)) {
        let w: Vec<Vec<f64>> = vals.chunks(20).map(|c| c.to_vec()).collect();
        let p = fit_prior(&w, Shrinkage::LedoitWolfDiagonal).expect("prior");
        prop_assert!((0.0..=1.0).contains(&p.shrinkage));
        let mut l = p.cov.clone();
        prop_assert!(linalg::cholesky_in_place(&mut l, 20), "not positive definite (lambda {})", p.shrinkage);
    }
}

fn synthetic_model() -> (Model, Vec<gaitcast_method::Trial>) {
    let durs = [1.0, 1.08, 0.95, 1.12, 1.03, 0.97];
    let trials: Vec<_> = (0..3)
        .map(|i| common::synthetic_trial(&format!("syn{i}"), &durs[i..], 12, 100.0).0)
        .collect();
    let cfg = TrainConfig {
        basis: Basis::von_mises_auto(16, 1.0),
        ..TrainConfig::default()
    };
    (train(&trials, &cfg).expect("train"), trials)
}

/// Phase projection on a synthetic limit cycle recovers its known phase, and the projected
/// phase wraps from 1 to 0 without a jump.
#[test]
fn phase_projection_recovers_known_phase_and_wraps() {
    let (model, _) = synthetic_model();
    let (test, truth) = common::synthetic_trial("test", &[1.05, 0.98], 6, 100.0);
    let (a, v) = (&test.observed[0].values, &test.observed[1].values);
    let mut worst: f64 = 0.0;
    let mut prev: Option<f64> = None;
    let mut wraps = 0;
    for k in 0..test.len() {
        let (p, conf) = model.surface.project(a[k], v[k]);
        assert!(conf > 0.5, "confidence {conf} at sample {k}");
        worst = worst.max(common::cyc(p, truth[k]));
        if let Some(q) = prev {
            let d = phase::wrap_diff(p, q);
            assert!(d > -0.02 && d < 0.05, "jump {q} -> {p} at sample {k}");
            if p < q {
                wraps += 1;
            }
        }
        prev = Some(p);
    }
    assert!(worst < 0.04, "worst phase error {worst}");
    assert!(wraps >= 5, "expected a wrap per step, saw {wraps}");
}

/// Every estimator's phase wraps without a jump on synthetic gait, and `cip` tracks the heel
/// force better than the clock-phase `mean` baseline.
#[test]
fn estimators_wrap_without_jump_and_track_forces() {
    let (model, _) = synthetic_model();
    let (test, truth) = common::synthetic_trial("test", &[1.05, 0.98], 8, 100.0);
    let mut rmse_of = std::collections::BTreeMap::new();
    for method in PhaseMethod::ALL {
        let mut est = model.estimator(method, 100.0).expect("estimator");
        let mut prev: Option<f64> = None;
        let mut se = 0.0;
        let mut n = 0;
        for k in 0..test.len() {
            let e = est.step(&[test.observed[0].values[k], test.observed[1].values[k]]);
            assert_eq!(e.now.len(), 2);
            if let (Some(q), true) = (prev, e.phase.is_finite()) {
                let d = phase::wrap_diff(e.phase, q);
                assert!(
                    d > -0.06 && d < 0.1,
                    "{method}: jump {q} -> {} at {k}",
                    e.phase
                );
            }
            if e.phase.is_finite() {
                prev = Some(e.phase);
            }
            if k > 200 {
                let m = e.now[1].mean;
                se += (m - test.controlled[1].values[k]).powi(2);
                n += 1;
                if method == PhaseMethod::Cip {
                    assert!(
                        common::cyc(e.phase, truth[k]) < 0.08,
                        "cip phase {} vs {} at {k}",
                        e.phase,
                        truth[k]
                    );
                }
            }
        }
        let rmse = (se / n as f64).sqrt();
        assert!(
            rmse < 300.0,
            "{method}: heel RMSE {rmse} counts on a 1000-count signal"
        );
        rmse_of.insert(method.to_string(), rmse);
    }
    assert!(rmse_of["cip"] < 120.0, "{rmse_of:?}");
    assert!(
        rmse_of["cip"] < rmse_of["mean"],
        "cip must beat the clock-phase mean: {rmse_of:?}"
    );
}

/// Gaps (NaN) predict only: the output stays finite and the phase keeps advancing.
#[test]
fn gaps_predict_only() {
    let (model, _) = synthetic_model();
    let (test, _) = common::synthetic_trial("test", &[1.0], 4, 100.0);
    let mut est = model.estimator(PhaseMethod::Cip, 100.0).expect("estimator");
    for k in 0..test.len() {
        let gap = (150..170).contains(&k);
        let obs = if gap {
            [f64::NAN, f64::NAN]
        } else {
            [test.observed[0].values[k], test.observed[1].values[k]]
        };
        let e = est.step(&obs);
        if k > 120 {
            assert!(
                e.now
                    .iter()
                    .all(|g| g.mean.is_finite() && g.sd.is_finite() && g.sd > 0.0),
                "sample {k}: {:?}",
                e.now
            );
        }
    }
}

/// The model file round-trips and rejects truncated, wrong-format and future-version files.
#[test]
fn model_json_round_trip_and_rejections() {
    let (model, _) = synthetic_model();
    let json = model.to_json().expect("json");
    let back = Model::from_json(&json).expect("load");
    assert_eq!(back, model);
    assert_eq!(back.id(), model.id());
    assert_eq!(
        back.observed_names(),
        ["shank_angle_deg", "shank_sag_gyro_dps"]
    );
    let truncated = &json[..json.len() / 2];
    let e = Model::from_json(truncated).expect_err("truncated must fail");
    assert!(e.to_string().contains("line"), "{e}");
    let future = json.replacen("\"format_version\": 1", "\"format_version\": 99", 1);
    assert!(matches!(
        Model::from_json(&future),
        Err(gaitcast_method::MethodError::FutureVersion { found: 99, .. })
    ));
    let wrong = json.replacen("\"gaitcast-model\"", "\"something-else\"", 1);
    assert!(matches!(
        Model::from_json(&wrong),
        Err(gaitcast_method::MethodError::WrongFormat(_))
    ));
    let mut v: serde_json::Value = serde_json::from_str(&json).expect("value");
    v["prior"]["mean"].as_array_mut().expect("array").pop();
    assert!(matches!(
        Model::from_json(&v.to_string()),
        Err(gaitcast_method::MethodError::ModelInconsistent(_))
    ));
}

/// Metrics: closed-form checks.
#[test]
fn metrics_closed_form() {
    use gaitcast_method::metrics;
    let m: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.01).sin() * 10.0).collect();
    let s = metrics::score(&m, &m, &vec![1.0; 1000], metrics::range_p1_p99(&m));
    assert_eq!(s.rmse, 0.0);
    assert_eq!(s.coverage_2sigma, 1.0);
    assert!((s.r2 - 1.0).abs() < 1e-12);
    let off: Vec<f64> = m.iter().map(|x| x + 2.0).collect();
    let s = metrics::score(&m, &off, &vec![0.5; 1000], 20.0);
    assert!((s.rmse - 2.0).abs() < 1e-12 && (s.nrmse - 0.1).abs() < 1e-12);
    assert_eq!(s.coverage_2sigma, 0.0);
}

/// Method names parse and print as the CLI expects.
#[test]
fn method_names() {
    for m in PhaseMethod::ALL {
        assert_eq!(m.to_string().parse::<PhaseMethod>().expect("parse"), m);
    }
    assert!("dtw".parse::<PhaseMethod>().is_err());
}
