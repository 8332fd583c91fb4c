//! Real-data check on walking-pipino (fails when ../shared is absent: CI has it): the
//! across-people split with the per-trial standing calibration. cip must beat the mean
//! baseline and meet the bar (NRMSE <= 0.25), with a sane +-2 sd coverage.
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

#[path = "common/pipino.rs"]
mod pipino;

use gaitcast_method::{evaluate, PhaseMethod, TrainConfig, Trial};

#[test]
fn across_people_cip_beats_mean() {
    let dir = pipino::dataset_dir().expect(
        "walking-pipino dataset not found at ../shared/datasets/walking-pipino/trials (set PIPINO_DIR): this test needs it",
    );
    let splits = pipino::splits(&dir).expect("splits");
    let (_, tr, te) = splits
        .into_iter()
        .find(|s| s.0 == "across")
        .expect("across split");
    let train: Vec<Trial> = tr
        .iter()
        .map(|p| pipino::read_trial(p).expect("read"))
        .collect();
    let test: Vec<Trial> = te
        .iter()
        .map(|p| pipino::read_trial(p).expect("read"))
        .collect();
    assert_eq!(
        (train.len(), test.len()),
        (26, 12),
        "13 + 6 subjects, two legs each"
    );
    let cfg = TrainConfig {
        standing_calibration: true,
        ..TrainConfig::default()
    };
    let r = evaluate(
        &train,
        &test,
        &[PhaseMethod::Cip, PhaseMethod::Mean],
        100.0,
        &cfg,
    )
    .expect("evaluate");
    let (cip, mean) = (&r.methods["cip"], &r.methods["mean"]);
    eprintln!(
        "across, calibrated: cip {:.3}/{:.3} cov {:.3}; mean {:.3}/{:.3}",
        cip.nrmse_now, cip.nrmse_ahead, cip.coverage_2sigma, mean.nrmse_now, mean.nrmse_ahead
    );
    assert!(
        cip.nrmse_now < mean.nrmse_now && cip.nrmse_ahead < mean.nrmse_ahead,
        "cip must beat mean"
    );
    assert!(cip.nrmse_now <= 0.25 && cip.nrmse_ahead <= 0.25);
    assert!(
        (0.85..=0.995).contains(&cip.coverage_2sigma),
        "coverage {}",
        cip.coverage_2sigma
    );
    let json = serde_json::to_value(&r).expect("json");
    assert!(json["methods"]["cip"]["channels"]["heel_counts"]["now"]["nrmse"].is_number());
    assert!(json["phase"]["heel_strike_sd_pct"].is_number());
}
