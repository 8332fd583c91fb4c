//! Library file round trip, single-expert equivalence, recognition of condition changes and a
//! quick run of the experiments, all on short emulated trials.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::sync::OnceLock;

use gaitcast_eval::emulate::{emulated_trial, split_at_heel_strike};
use gaitcast_eval::experiments::{
    quick_train_config, run_all, switching_experiment, ExperimentConfig,
};
use gaitcast_gait::GaitCondition;
use gaitcast_library::{AnyModel, LabelledTrial, LibraryError, ModelLibrary, SelectorConfig};
use gaitcast_method::{Estimator, PhaseMethod, Trial};

const SEED: u64 = 11;

/// Training halves of 1-minute trials of the three conditions, and their test halves.
fn fixtures() -> &'static (Vec<LabelledTrial>, Vec<Trial>) {
    static F: OnceLock<(Vec<LabelledTrial>, Vec<Trial>)> = OnceLock::new();
    F.get_or_init(|| {
        let mut train = Vec::new();
        let mut test = Vec::new();
        for (i, c) in [
            GaitCondition::level(3.0),
            GaitCondition::incline(3.0, 6.0),
            GaitCondition::stairs(),
        ]
        .into_iter()
        .enumerate()
        {
            let t = emulated_trial(c.name(), c, 1.0, SEED + i as u64).expect("emulated trial");
            let (tr, te, _) =
                split_at_heel_strike(&t, 0.7, &quick_train_config().segmentation).expect("split");
            train.push(LabelledTrial {
                condition: c.name().to_string(),
                trial: tr,
            });
            test.push(te);
        }
        (train, test)
    })
}

fn library() -> &'static ModelLibrary {
    static L: OnceLock<ModelLibrary> = OnceLock::new();
    L.get_or_init(|| {
        ModelLibrary::train(
            &fixtures().0,
            &quick_train_config(),
            SelectorConfig::default(),
        )
        .expect("train library")
    })
}

#[test]
fn library_file_round_trips() {
    let lib = library();
    assert_eq!(lib.conditions(), vec!["incline", "level", "stairs"]);
    let json = lib.to_json().expect("to_json");
    let back = ModelLibrary::from_json(&json).expect("from_json");
    if &back != lib {
        let a = json.lines().collect::<Vec<_>>();
        let rejson = back.to_json().expect("json");
        let b = rejson.lines().collect::<Vec<_>>();
        let first = a.iter().zip(&b).position(|(x, y)| x != y);
        panic!(
            "round trip differs at line {first:?}: {:?} vs {:?}",
            first.map(|i| a[i]),
            first.map(|i| b[i])
        );
    }
    assert!(matches!(
        AnyModel::from_json(&json),
        Ok(AnyModel::Library(_))
    ));
    let single = lib.experts[0].model.to_json().expect("model json");
    assert!(matches!(
        AnyModel::from_json(&single),
        Ok(AnyModel::Single(_))
    ));
}

#[test]
fn malformed_and_future_library_files_are_refused() {
    let lib = library();
    let mut v: serde_json::Value =
        serde_json::from_str(&lib.to_json().expect("json")).expect("value");
    // future version
    let mut fut = v.clone();
    fut["format_version"] = serde_json::json!(99);
    match ModelLibrary::from_json(&fut.to_string()) {
        Err(LibraryError::FutureVersion {
            found: 99,
            supported: 1,
        }) => {}
        other => panic!("expected FutureVersion, got {other:?}"),
    }
    // wrong marker
    let mut wrong = v.clone();
    wrong["format"] = serde_json::json!("gaitcast-model");
    assert!(matches!(
        ModelLibrary::from_json(&wrong.to_string()),
        Err(LibraryError::WrongFormat(_))
    ));
    // truncated file: reports line and column
    let text = lib.to_json().expect("json");
    match ModelLibrary::from_json(&text[..text.len() / 2]) {
        Err(LibraryError::Parse(msg)) => {
            assert!(msg.contains("line") && msg.contains("column"), "{msg}")
        }
        other => panic!("expected Parse, got {other:?}"),
    }
    // an expert with a prior of the wrong size names the expert
    let mut bad = v.clone();
    bad["experts"][1]["model"]["prior"]["mean"] = serde_json::json!([1.0, 2.0]);
    match ModelLibrary::from_json(&bad.to_string()) {
        Err(e @ LibraryError::Expert { .. }) => {
            assert!(e.to_string().contains("experts[1] level"), "{e}")
        }
        other => panic!("expected Expert error, got {other:?}"),
    }
    // duplicate condition
    v["experts"][1]["condition"] = serde_json::json!("incline");
    assert!(matches!(
        ModelLibrary::from_json(&v.to_string()),
        Err(LibraryError::Inconsistent(_))
    ));
}

#[test]
fn single_condition_library_behaves_as_the_single_model() {
    let (train, test) = fixtures();
    let level: Vec<LabelledTrial> = train
        .iter()
        .filter(|t| t.condition == "level")
        .cloned()
        .collect();
    let lib = ModelLibrary::train(&level, &quick_train_config(), SelectorConfig::default())
        .expect("train");
    let model =
        gaitcast_method::train(&[level[0].trial.clone()], &quick_train_config()).expect("single");
    assert_eq!(lib.experts[0].model, model);
    // the test stream goes through a stairs stretch too, so the experts would disagree
    for method in [PhaseMethod::Cip, PhaseMethod::Mean] {
        let mut a = lib.estimator(method, 100.0).expect("library estimator");
        let mut b = model.estimator(method, 100.0).expect("model estimator");
        let mut obs = vec![0.0; 2];
        for t in [&test[1], &test[2]] {
            for k in 0..t.len() {
                obs[0] = t.observed[0].values[k];
                obs[1] = t.observed[1].values[k];
                // Compared through Debug: every field identical, and a NaN (`fit_nis` before
                // it is defined) equal to a NaN, which `==` on f64 would refuse.
                assert_eq!(
                    format!("{:?}", a.step(&obs)),
                    format!("{:?}", b.step(&obs)),
                    "{method} sample {k} of {}",
                    t.name
                );
            }
        }
        assert_eq!(a.active_condition(), "level");
        assert_eq!(a.weights(), vec![("level".to_string(), 1.0)]);
    }
}

#[test]
fn recognises_condition_changes_within_five_steps() {
    let cfg = ExperimentConfig::quick(SEED + 50);
    let r = switching_experiment(&cfg, &fixtures().0).expect("switching");
    assert_eq!(r.initial_condition, "level");
    assert_eq!(r.changes.len(), 3);
    for c in &r.changes {
        let steps = c.steps_to_switch.unwrap_or(usize::MAX);
        assert!(
            steps <= 5,
            "{} -> {}: switched after {:?} steps",
            c.from,
            c.to,
            c.steps_to_switch
        );
        assert!(
            c.flips_after_switch <= 1,
            "{} -> {}: {} flips after switching",
            c.from,
            c.to,
            c.flips_after_switch
        );
        assert!(
            c.correct_fraction > 0.7,
            "{} -> {}: right expert only {:.2} of the time",
            c.from,
            c.to,
            c.correct_fraction
        );
    }
    // experts that watched another condition for more than two strides were restarted
    assert!(r.rearms > 0, "no expert was re-armed");
    let lib = r
        .systems
        .iter()
        .find(|s| s.system.starts_with("library (switch)"))
        .expect("library row");
    let single = r
        .systems
        .iter()
        .find(|s| s.system.starts_with("single"))
        .expect("single row");
    let oracle = r
        .systems
        .iter()
        .find(|s| s.system.starts_with("oracle"))
        .expect("oracle row");
    // after the switch the library runs the oracle's expert
    assert!(
        (lib.after_nrmse_now - oracle.after_nrmse_now).abs() < 0.02,
        "library {} vs oracle {}",
        lib.after_nrmse_now,
        oracle.after_nrmse_now
    );
    assert!(lib.after_nrmse_now.is_finite() && single.after_nrmse_now.is_finite());
}

#[test]
fn weights_follow_the_condition() {
    let lib = library();
    let (_, test) = fixtures();
    let mut est = lib.estimator(PhaseMethod::Cip, 0.0).expect("estimator");
    let mut obs = vec![0.0; 2];
    let t = &test[2]; // stairs
    for k in 0..t.len() {
        obs[0] = t.observed[0].values[k];
        obs[1] = t.observed[1].values[k];
        est.step(&obs);
    }
    let w = est.weights();
    let sum: f64 = w.iter().map(|x| x.1).sum();
    assert!((sum - 1.0).abs() < 1e-9);
    let stairs = w
        .iter()
        .find(|x| x.0 == "stairs")
        .map(|x| x.1)
        .unwrap_or(0.0);
    assert!(stairs > 0.9, "weights on a stair trial: {w:?}");
    assert_eq!(est.active_condition(), "stairs");
}

#[test]
fn quick_experiments_run_and_report() {
    let mut cfg = ExperimentConfig::quick(SEED + 70);
    cfg.transfer_speeds_mph = vec![1.8, 3.0];
    cfg.transfer_minutes = 0.6;
    let r = run_all(&cfg).expect("experiments");
    assert_eq!(r.conditions.len(), 3);
    for c in &r.conditions {
        let cip = &c.result.methods["cip"];
        let mean = &c.result.methods["mean"];
        assert!(
            cip.nrmse_now.is_finite() && mean.nrmse_now.is_finite(),
            "{}",
            c.label
        );
        // The trial is split at the heel strike nearest 70 % of its length, and a minute of
        // emulated walking (or stair climbing) holds 40-70 strides.
        let total = c.train_steps + c.test_steps;
        let train_fraction = c.train_steps as f64 / total as f64;
        assert!(
            (40..=70).contains(&total) && (train_fraction - 0.7).abs() <= 2.0 / total as f64,
            "{}: {} train / {} test steps",
            c.label,
            c.train_steps,
            c.test_steps
        );
    }
    // two speeds, single-speed models only: 4 cells; the diagonal is closer than off-diagonal
    assert_eq!(r.transfer.len(), 4);
    let md = gaitcast_eval::experiments::markdown(&r, "gaitcast experiments --quick", &[]);
    for needle in [
        "5.5",
        "5.6",
        "5.7",
        "synthetic",
        "steps to switch",
        "Speed transfer",
        "oracle",
    ] {
        assert!(md.contains(needle), "report lacks {needle:?}");
    }
}
