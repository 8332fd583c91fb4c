//! `cip-trees` (`gaitcast_method::blend`): the live estimator is exactly the combination of
//! its two parts' traces (what the cross-validation of the weight scores), a model trained
//! with its regressors runs it live only at the trees' horizon, and a model file with a ridge
//! or trees of the wrong size is refused with the reason.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests unwrap")]

mod common;

use gaitcast_method::basis::Basis;
use gaitcast_method::blend::combine_traces;
use gaitcast_method::evaluate::run_trial;
use gaitcast_method::regress::train_with_regressors;
use gaitcast_method::select::{best_blend_weight, BlendRow};
use gaitcast_method::{train, MethodError, Model, PhaseMethod, TrainConfig, Trial};

const DURS: [f64; 6] = [1.0, 1.08, 0.95, 1.12, 1.03, 0.97];

/// Synthetic legs with a deterministic wobble on the forces, so that `cip` and `trees`
/// differ and the combination is not trivially either part.
fn trials() -> Vec<Trial> {
    (0..4)
        .map(|i| {
            let (mut t, _) = common::synthetic_trial(&format!("syn_{i}_L"), &DURS[i..], 14, 100.0);
            for c in &mut t.controlled {
                for (k, v) in c.values.iter_mut().enumerate() {
                    *v += 40.0 * ((k as f64) * 0.013 + i as f64).sin();
                }
            }
            t
        })
        .collect()
}

fn cfg(w: f64) -> TrainConfig {
    TrainConfig {
        basis: Basis::von_mises_auto(12, 1.0),
        blend_cip_weight: w,
        blend_sd_scale: 0.8,
        ..TrainConfig::default()
    }
}

#[test]
fn the_estimator_is_the_combination_of_its_two_parts() {
    let ts = trials();
    let (train_t, test) = ts.split_at(3);
    for w in [0.0, 0.3, 1.0] {
        let model = train_with_regressors(train_t, &cfg(w), 100.0).expect("train");
        let (blend, _) = run_trial(&model, PhaseMethod::CipTrees, 100.0, &test[0]).expect("run");
        let (cip, _) = run_trial(&model, PhaseMethod::Cip, 100.0, &test[0]).expect("run");
        let (trees, _) = run_trial(&model, PhaseMethod::Trees, 100.0, &test[0]).expect("run");
        let want = combine_traces(w, 0.8, &cip, &trees);
        assert_eq!(blend.phase, cip.phase, "the phase is cip's");
        assert_eq!(blend.now, want.now, "w = {w}");
        assert_eq!(blend.ahead, want.ahead, "w = {w}");
        // the parts differ, so the ends of the weight are one part each and 0.3 neither
        assert_ne!(cip.now, trees.now);
        if w == 0.3 {
            assert_ne!(blend.now, cip.now);
            assert_ne!(blend.now, trees.now);
        }
    }
}

#[test]
fn a_model_runs_cip_trees_live_only_with_trees_for_its_horizon() {
    let ts = trials();
    let with = train_with_regressors(&ts, &cfg(0.5), 100.0).expect("train");
    assert_eq!(with.live_method(100.0), PhaseMethod::CipTrees);
    assert_eq!(with.live_method(200.0), PhaseMethod::Cip);
    assert_eq!(with.live_method(f64::NAN), PhaseMethod::Cip);
    let without = train(&ts, &cfg(0.5)).expect("train");
    assert_eq!(without.live_method(100.0), PhaseMethod::Cip);
    // the ridge and the trees survive the model file
    let back = Model::from_json(&with.to_json().expect("json")).expect("load");
    assert_eq!(back.live_method(100.0), PhaseMethod::CipTrees);
    assert_eq!(back.ridge, with.ridge);
    assert_eq!(back.trees, with.trees);
    // and the estimator of a model without one says what is missing
    let err = without
        .estimator(PhaseMethod::CipTrees, 100.0)
        .err()
        .expect("no trees");
    assert!(err.to_string().contains("no boosted trees"), "{err}");
}

#[test]
fn a_model_file_with_a_ridge_of_the_wrong_size_is_refused_with_the_reason() {
    let model = train_with_regressors(&trials(), &cfg(0.5), 100.0).expect("train");
    let mut v: serde_json::Value = serde_json::from_str(&model.to_json().expect("json")).unwrap();
    let w = v["ridge"]["w_now"][0].as_array_mut().expect("weights");
    w.pop();
    let err = Model::from_json(&v.to_string()).expect_err("short ridge row");
    assert!(matches!(err, MethodError::ModelInconsistent(_)), "{err:?}");
    assert!(err.to_string().contains("ridge: weights"), "{err}");
    // a tree pointing outside itself, and an ensemble too few
    let mut v: serde_json::Value = serde_json::from_str(&model.to_json().expect("json")).unwrap();
    v["trees"]["now"][0]["trees"][0]["left"][0] = serde_json::json!(100_000);
    let err = Model::from_json(&v.to_string()).expect_err("bad tree");
    assert!(
        err.to_string()
            .contains("trees: a tree's node 0 points outside"),
        "{err}"
    );
    let mut v: serde_json::Value = serde_json::from_str(&model.to_json().expect("json")).unwrap();
    v["trees"]["ahead"].as_array_mut().expect("ensembles").pop();
    let err = Model::from_json(&v.to_string()).expect_err("too few ensembles");
    assert!(matches!(err, MethodError::ModelInconsistent(_)), "{err:?}");
    assert!(err.to_string().contains("ensembles (now / ahead)"), "{err}");
}

#[test]
fn the_best_weight_is_the_least_score_and_the_first_of_equal_ones() {
    let row = |w: f64, s: f64| BlendRow {
        cip_weight: w,
        inner_score: s,
        inner_nrmse_now: s,
        inner_nrmse_ahead: s,
    };
    let rows = [
        row(0.0, 0.3),
        row(0.4, f64::NAN),
        row(0.5, 0.2),
        row(0.6, 0.2),
        row(1.0, 0.25),
    ];
    assert_eq!(best_blend_weight(&rows), Some(0.5));
    assert_eq!(best_blend_weight(&[row(0.2, f64::NAN)]), None);
    assert_eq!(best_blend_weight(&[]), None);
}

/// The selection chooses the weight on the search's folds and then the combination's own sd
/// factor by its held-out NLL, and writes both into the configuration it returns.
#[test]
fn the_selection_writes_the_chosen_weight_and_band_into_the_configuration() {
    use gaitcast_method::select::{select, SelectConfig, Setting};
    let ts = trials();
    let sel = select(
        &ts,
        &cfg(0.5),
        &[vec![Setting::ObsNoise(30.0)]],
        &SelectConfig {
            folds: 2,
            ..SelectConfig::default()
        },
    )
    .expect("select");
    assert_eq!(
        sel.blend_rows.len(),
        gaitcast_method::blend::BLEND_CIP_WEIGHTS.len()
    );
    assert_eq!(
        Some(sel.blend_cip_weight),
        best_blend_weight(&sel.blend_rows)
    );
    assert_eq!(sel.config.blend_cip_weight, sel.blend_cip_weight);
    let best_sd = sel
        .blend_sd_rows
        .iter()
        .filter(|r| r.mean_nll.is_finite())
        .min_by(|a, b| a.mean_nll.total_cmp(&b.mean_nll))
        .expect("scored candidates");
    assert_eq!(sel.blend_sd_scale, best_sd.scale);
    assert_eq!(sel.config.blend_sd_scale, sel.blend_sd_scale);
    // the inner coverage of the candidates rises with the factor
    assert!(sel
        .blend_sd_rows
        .windows(2)
        .all(|w| w[0].inner_coverage <= w[1].inner_coverage));
}

#[test]
fn the_method_names_parse_and_the_old_combination_is_named_in_the_error() {
    for m in [
        PhaseMethod::Ridge,
        PhaseMethod::Trees,
        PhaseMethod::CipTrees,
    ] {
        assert_eq!(m.as_str().parse::<PhaseMethod>().expect("parses"), m);
    }
    let err = "cip-ridge"
        .parse::<PhaseMethod>()
        .expect_err("gone since session 11");
    assert!(matches!(err, MethodError::UnknownMethod(_)), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("cip-trees") && msg.contains("trees,"), "{msg}");
}
