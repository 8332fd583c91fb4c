//! `trees` (`gaitcast_method::trees`): the live estimator reads the same causal window the
//! trees were fitted on, its band is the held-out one, and a force that is a threshold of the
//! window (what the ridge, linear in the window, cannot express) is learned.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests unwrap")]

mod common;

use gaitcast_method::basis::Basis;
use gaitcast_method::evaluate::run_trial;
use gaitcast_method::regress::{train_with_regressors, RIDGE_LAGS};
use gaitcast_method::{PhaseMethod, TrainConfig, Trial};

const DURS: [f64; 6] = [1.0, 1.08, 0.95, 1.12, 1.03, 0.97];

fn cfg() -> TrainConfig {
    TrainConfig {
        basis: Basis::von_mises_auto(12, 1.0),
        ..TrainConfig::default()
    }
}

fn trials() -> Vec<Trial> {
    (0..4)
        .map(|i| common::synthetic_trial(&format!("syn_{i}_L"), &DURS[i..], 14, 100.0).0)
        .collect()
}

#[test]
fn the_live_estimator_predicts_from_the_window_the_trees_were_fitted_on() {
    let ts = trials();
    let (train_t, test) = ts.split_at(3);
    let model = train_with_regressors(train_t, &cfg(), 100.0).expect("train");
    let trees = model.trees.clone().expect("trees");
    let (trace, _) = run_trial(&model, PhaseMethod::Trees, 100.0, &test[0]).expect("run");
    let t = &test[0];
    let n_chan = model.observed_names().len();
    let max_lag = RIDGE_LAGS.iter().copied().max().unwrap();
    let mut checked = 0;
    for k in (max_lag..t.len()).step_by(37) {
        // the window by hand: channel-major, each lag back from k, standardised
        let x: Vec<f64> = (0..n_chan)
            .flat_map(|c| {
                let tr = &trees;
                RIDGE_LAGS
                    .iter()
                    .map(move |&l| (t.observed[c].values[k - l] - tr.chan_mean[c]) / tr.chan_sd[c])
            })
            .collect();
        for (c, e) in trees.now.iter().enumerate() {
            let want = e.predict(&x);
            let got = trace.now[c][k].mean;
            assert!(
                (got - want).abs() < 1e-9,
                "sample {k} channel {c}: {got} vs {want}"
            );
        }
        checked += 1;
    }
    assert!(checked > 10);
}

#[test]
fn the_band_is_the_held_out_residual_spread_not_the_training_fit() {
    let ts = trials();
    let model = train_with_regressors(&ts, &cfg(), 100.0).expect("train");
    let trees = model.trees.as_ref().expect("trees");
    // in-sample RMS of the final trees on the training legs, per channel
    for (c, sd_bins) in trees.sd_now.iter().enumerate() {
        let (mut ss, mut n) = (0.0, 0usize);
        for t in &ts {
            let (trace, _) = run_trial(&model, PhaseMethod::Trees, 100.0, t).expect("run");
            let hs = gaitcast_method::model::trial_heel_strikes(t, &cfg().segmentation).unwrap();
            for k in hs[0]..*hs.last().unwrap() {
                let e = trace.now[c][k].mean - t.controlled[c].values[k];
                ss += e * e;
                n += 1;
            }
        }
        let in_sample = (ss / n as f64).sqrt();
        let band_rms = (sd_bins.iter().map(|s| s * s).sum::<f64>() / sd_bins.len() as f64).sqrt();
        assert!(
            sd_bins.iter().all(|s| s.is_finite() && *s > 0.0),
            "{sd_bins:?}"
        );
        assert!(
            band_rms > in_sample,
            "channel {c}: held-out band {band_rms} should exceed the in-sample error {in_sample}"
        );
    }
    assert!(trees.cv_score.is_finite() && trees.cv_score > 0.0);
}
