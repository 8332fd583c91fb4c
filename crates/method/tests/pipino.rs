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

/// The shank frame found from the IMU data alone matches the dataset's documented mounts on
/// every file: x along the shank (+1 g), y antero-posterior, z medio-lateral and flipped on
/// the left leg, so the posterior-positive AP channel is +acc_y on the right, -acc_y on the left.
#[test]
fn shank_axes_found_from_the_data_match_the_documented_mounts() {
    let dir = pipino::dataset_dir().expect(
        "walking-pipino dataset not found at ../shared/datasets/walking-pipino/trials (set PIPINO_DIR): this test needs it",
    );
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("list")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 94, "{}", dir.display());
    for p in &files {
        let t = pipino::read_trial(p).expect("read");
        let axes = gaitcast_method::orientation::detect_shank_axes(&t).expect("axes");
        let right = t.name.ends_with("_R");
        assert_eq!(
            axes,
            gaitcast_method::orientation::ShankAxes {
                long_axis: 0,
                long_sign: 1.0,
                ap_axis: 1,
                ap_sign: if right { 1.0 } else { -1.0 },
            },
            "{}",
            t.name
        );
    }
}

/// The heel strikes the training and the scoring read (`trial_heel_strikes`: the heel rising
/// after the whole foot was unloaded) agree with the number of heel strikes the dataset ships
/// per file (`trials.tsv`) on more files than the heel-only rule does (docs/results-walking-
/// pipino.md, "What changed since the previous tables").
#[test]
fn heel_strikes_agree_with_the_datasets_own_counts_more_often_than_the_heel_only_rule() {
    use gaitcast_method::model::trial_heel_strikes;
    use gaitcast_method::segment::{heel_strikes_from_force, ForceSegmentation};
    let dir = pipino::dataset_dir().expect(
        "walking-pipino dataset not found at ../shared/datasets/walking-pipino/trials (set PIPINO_DIR): this test needs it",
    );
    let tsv = dir.parent().expect("dataset root").join("trials.tsv");
    let text = std::fs::read_to_string(&tsv).expect("trials.tsv");
    let seg = ForceSegmentation::default();
    let (mut files, mut agree_foot, mut agree_heel) = (0, 0, 0);
    for line in text.lines().skip(1) {
        let cols: Vec<&str> = line.split('\t').collect();
        let (file, count) = (cols[0], cols[2].parse::<usize>().expect("heel_strikes"));
        let t = pipino::read_trial(&dir.join(file)).expect("read");
        let h = t.heel_index.expect("heel");
        let foot = trial_heel_strikes(&t, &seg).expect("strikes").len();
        let heel = heel_strikes_from_force(&t.controlled[h].values, t.sample_rate_hz, &seg).len();
        files += 1;
        agree_foot += usize::from(foot == count);
        agree_heel += usize::from(heel == count);
    }
    eprintln!("heel-strike counts equal to trials.tsv: whole foot unloaded {agree_foot} of {files} files, heel only {agree_heel}");
    assert_eq!(files, 94);
    assert!(
        agree_foot > agree_heel,
        "whole-foot rule {agree_foot}, heel-only {agree_heel} of {files}"
    );
}
