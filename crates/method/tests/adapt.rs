//! The online adaptation of the prior (`gaitcast_method::adapt`): its update is the stated
//! recursion, partial steps are not used, and on a "person" whose forces are 1.3x the
//! training subject's it learns the scale from the first steps; the evaluation scores the
//! plain and the adapted estimator on the same samples after those steps; a leg too short to
//! adapt on and score is skipped and counted, not fatal.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests unwrap")]

mod common;

use gaitcast_method::adapt::{
    evaluate_adaptation, evaluate_adaptation_mode, AdaptConfig, AdaptEval, PriorAdapter,
};
use gaitcast_method::basis::Basis;
use gaitcast_method::{train, TrainConfig, Trial};

const DURS: [f64; 6] = [1.0, 1.08, 0.95, 1.12, 1.03, 0.97];

fn training() -> Vec<Trial> {
    (0..3)
        .map(|i| common::synthetic_trial(&format!("syn_{i}_L"), &DURS[i..], 12, 100.0).0)
        .collect()
}

fn cfg() -> TrainConfig {
    TrainConfig {
        basis: Basis::von_mises_auto(12, 1.0),
        ..TrainConfig::default()
    }
}

/// Prior mean after k steps with `alpha_k = 1 / (n0 + k)` (no floor) is the conjugate
/// posterior mean `(n0 mu0 + sum w_k) / (n0 + k)`; a step that covers only part of the cycle
/// is dropped; with `adapt_cov` the covariance stays symmetric positive on its diagonal.
#[test]
fn the_prior_update_is_the_stated_recursion_and_partial_steps_are_dropped() {
    let model = train(&training(), &cfg()).expect("train");
    let n0 = 2.0;
    let acfg = AdaptConfig {
        prior_steps: n0,
        min_alpha: 0.0,
        adapt_cov: true,
    };
    let mut ad = PriorAdapter::new(&model, acfg);
    let mu0 = model.prior.mean.clone();
    let phases: Vec<f64> = (0..100).map(|k| k as f64 / 100.0).collect();
    let scales = [1.2, 0.9, 1.5];
    let mut sum_w = vec![0.0; mu0.len()];
    let step_values = |s: f64, p: f64| {
        [
            common::angle_at(p),
            common::dangle_at(p),
            s * common::toe_at(p),
            s * common::heel_at(p),
        ]
    };
    let mut updates = 0;
    for &s in &scales {
        let mut cols = vec![Vec::new(); 4];
        for &p in &phases {
            let v = step_values(s, p);
            for (c, x) in cols.iter_mut().zip(v) {
                c.push(x);
            }
            if ad.push(p, &v[..2], &v[2..]).is_some() {
                updates += 1;
            }
        }
        for (d, y) in cols.iter().enumerate() {
            let w = model
                .basis
                .fit(&phases, y, model.config.ridge)
                .expect("fit");
            for (i, wi) in w.iter().enumerate() {
                sum_w[d * model.basis.len() + i] += wi;
            }
        }
    }
    // the third step completes at the next wrap; a half step after it must not count
    for &p in phases.iter().take(50) {
        let v = step_values(1.0, p);
        if ad.push(p, &v[..2], &v[2..]).is_some() {
            updates += 1;
        }
    }
    assert_eq!(
        updates, 3,
        "three full steps update the prior, the half step does not"
    );
    // the wrap after the half step: it is dropped
    let v = step_values(1.0, 0.0);
    assert!(ad.push(0.95, &v[..2], &v[2..]).is_none());
    assert!(
        ad.push(0.01, &v[..2], &v[2..]).is_none(),
        "a half step is dropped"
    );
    assert_eq!(ad.steps_used(), 3);
    let k = 3.0;
    for (i, m) in ad.prior().mean.iter().enumerate() {
        let want = (n0 * mu0[i] + sum_w[i]) / (n0 + k);
        assert!(
            (m - want).abs() <= 1e-9 * want.abs().max(1.0),
            "weight {i}: {m} vs {want}"
        );
    }
    let n = ad.prior().dim();
    let cov = &ad.prior().cov;
    for i in 0..n {
        assert!(cov[i * n + i] > 0.0, "variance {i}");
        for j in 0..n {
            let (a, b) = (cov[i * n + j], cov[j * n + i]);
            assert!(
                (a - b).abs() <= 1e-12 * (a.abs() + b.abs()).max(1e-300),
                "symmetric at {i},{j}: {a} vs {b}"
            );
        }
    }
}

/// A person with 1.3x the training forces: the plain model cannot see the scale from the
/// IMU; the adapted one learns it from the first 5 steps and is scored after them.
#[test]
fn adaptation_learns_a_persons_force_scale_from_the_first_steps() {
    let (mut person, _) = common::synthetic_trial("person_L", &DURS, 16, 100.0);
    for c in &mut person.controlled {
        for v in &mut c.values {
            *v *= 1.3;
        }
    }
    let ev = AdaptEval::default();
    assert_eq!(ev.adapt_steps, 5);
    let acfg = AdaptConfig {
        prior_steps: 1.0,
        ..AdaptConfig::default()
    };
    let test = vec![person];
    let r = evaluate_adaptation(&training(), &test, &cfg(), Some(acfg), &ev).expect("adapt");
    println!(
        "plain {:.4}/{:.4} adapted {:.4}/{:.4}, {} steps used",
        r.plain.nrmse_now,
        r.plain.nrmse_ahead,
        r.adapted.nrmse_now,
        r.adapted.nrmse_ahead,
        r.mean_steps_used
    );
    assert_eq!(r.legs_scored, 1);
    assert!(r.legs_skipped.is_empty());
    assert!(
        (3.0..=5.0).contains(&r.mean_steps_used),
        "steps used {}",
        r.mean_steps_used
    );
    assert!(
        r.adapted.nrmse_now < 0.5 * r.plain.nrmse_now,
        "adapted {} vs plain {}",
        r.adapted.nrmse_now,
        r.plain.nrmse_now
    );
    assert!(r.adapted.nrmse_ahead < 0.5 * r.plain.nrmse_ahead);
    // adaptation off compares the plain estimator with itself on the same samples
    let off = evaluate_adaptation(&training(), &test, &cfg(), None, &ev).expect("off");
    assert_eq!(off.adapted.nrmse_now, off.plain.nrmse_now);
    assert_eq!(off.plain.nrmse_now, r.plain.nrmse_now);
    assert_eq!(off.adapted.coverage_2sigma, off.plain.coverage_2sigma);
}

/// A leg with too few steps for the protocol (5 to adapt on and one to score need 7 heel
/// strikes): it is skipped with its reason and the long leg is still scored; with only short
/// test legs, or only short training legs (no inner fold scorable), the outcome says "not
/// scorable" instead of failing.
#[test]
fn legs_too_short_to_adapt_and_score_are_skipped_not_fatal() {
    let ev = AdaptEval::default();
    assert_eq!(ev.min_heel_strikes(), 7);
    let grid = [AdaptConfig {
        prior_steps: 1.0,
        ..AdaptConfig::default()
    }];
    let (long, _) = common::synthetic_trial("long_L", &DURS, 16, 100.0);
    let (short, _) = common::synthetic_trial("short_L", &DURS, 5, 100.0);
    let mixed = vec![long, short.clone()];
    let out = evaluate_adaptation_mode(&training(), &mixed, &cfg(), &grid, 3, &ev)
        .expect("a short leg is not fatal");
    assert!(out.not_scorable.is_none(), "{:?}", out.not_scorable);
    assert_eq!(out.selection.folds, 3);
    assert_eq!(
        out.selection.folds_scored, 3,
        "the 12-step training legs are scorable"
    );
    assert_eq!(out.legs_scored, 1);
    assert_eq!(out.legs_skipped.len(), 1);
    let skip = &out.legs_skipped[0];
    assert_eq!(skip.leg, "short_L");
    assert!(
        skip.heel_strikes > 0 && skip.heel_strikes < 7,
        "{} heel strikes",
        skip.heel_strikes
    );
    assert!(skip.reason.contains("fewer than the 7"), "{}", skip.reason);
    let c = out.comparison.as_ref().expect("the long leg is compared");
    assert_eq!(c.legs_scored, 1);
    assert!(c.plain.nrmse_now.is_finite() && c.adapted.nrmse_now.is_finite());

    // only short test legs: the selection ran, the test comparison is not scorable
    let out = evaluate_adaptation_mode(
        &training(),
        std::slice::from_ref(&short),
        &cfg(),
        &grid,
        3,
        &ev,
    )
    .expect("only short test legs are not fatal");
    assert!(out.selection.scorable());
    assert!(out.comparison.is_none());
    assert_eq!(out.legs_scored, 0);
    assert_eq!(out.legs_skipped.len(), 1);
    let why = out.not_scorable.as_deref().expect("a reason");
    assert!(why.starts_with("no test leg has the 7"), "{why}");

    // only short training legs: no inner fold can be scored, nothing is chosen
    let short_train: Vec<Trial> = (0..3)
        .map(|i| common::synthetic_trial(&format!("shorttrain_{i}_L"), &DURS[i..], 5, 100.0).0)
        .collect();
    let mixed = vec![common::synthetic_trial("long_L", &DURS, 16, 100.0).0, short];
    let out = evaluate_adaptation_mode(&short_train, &mixed, &cfg(), &grid, 3, &ev)
        .expect("short training legs are not fatal");
    assert!(!out.selection.scorable());
    assert_eq!(out.selection.folds_skipped.len(), 3);
    assert_eq!(out.selection.legs_scored, 0);
    assert_eq!(out.selection.legs_skipped, 3);
    assert!(out.selection.chosen.is_none());
    assert!(out.selection.rows.iter().all(|r| r.inner_score.is_nan()));
    assert!(out.comparison.is_none());
    assert_eq!(out.legs_scored, 0);
    assert_eq!(out.legs_skipped.len(), 2, "both test legs are listed");
    assert!(out
        .legs_skipped
        .iter()
        .any(|l| l.leg == "long_L" && l.reason.contains("no adaptation setting could be chosen")));
    let why = out.not_scorable.as_deref().expect("a reason");
    assert!(why.contains("no inner fold"), "{why}");
    let json = serde_json::to_value(&out).expect("json");
    assert!(json["not_scorable"].is_string());
    assert_eq!(json["legs_skipped"].as_array().map(Vec::len), Some(2));
}
