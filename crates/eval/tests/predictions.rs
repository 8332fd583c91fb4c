//! Prediction files: export, then score the same files as an external tool's: the figures
//! must be identical; a malformed file is rejected with its name and line.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::f64::consts::TAU;

use gaitcast_eval::predictions::{file_name, score_external, write_predictions};
use gaitcast_method::{Channel, PhaseMethod, TrainConfig, Trial};

/// A walking trial: `stand_secs` standing, then steps at `f_hz`, then standing again.
/// Shank angle and its velocity trace a limit cycle; heel loads just after heel strike
/// (phase 0..0.3), toe around push-off (0.35..0.6).
fn walking_trial(name: &str, secs: f64, stand_secs: f64, f_hz: f64, seed: u64) -> Trial {
    let fs = 100.0;
    let n = (secs * fs) as usize;
    let (mut ang, mut vel, mut heel, mut toe) = (vec![], vec![], vec![], vec![]);
    let mut rng = seed;
    let mut noise = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng >> 33) as f64 / (1u64 << 31) as f64) - 0.5
    };
    for k in 0..n {
        let t = k as f64 / fs;
        let walking = t >= stand_secs && t < secs - stand_secs;
        let ph = if walking {
            ((t - stand_secs) * f_hz).fract()
        } else {
            0.0
        };
        let (a, v) = if walking {
            (
                25.0 * (TAU * ph).sin(),
                25.0 * TAU * f_hz * (TAU * ph).cos(),
            )
        } else {
            (0.0, 0.0)
        };
        ang.push(a + 0.3 * noise());
        vel.push(v + 2.0 * noise());
        let h = if !walking {
            1500.0
        } else if ph < 0.3 {
            3000.0 * (std::f64::consts::PI * ph / 0.3).sin()
        } else {
            0.0
        };
        let to = if !walking {
            1500.0
        } else if (0.35..0.6).contains(&ph) {
            2500.0 * (std::f64::consts::PI * (ph - 0.35) / 0.25).sin()
        } else {
            0.0
        };
        heel.push(h + 20.0 * noise());
        toe.push(to + 20.0 * noise());
    }
    Trial {
        name: name.into(),
        sample_rate_hz: fs,
        imu_raw: vec![],
        observed: vec![
            Channel {
                name: "shank_angle_deg".into(),
                values: ang,
            },
            Channel {
                name: "shank_sag_gyro_dps".into(),
                values: vel,
            },
        ],
        controlled: vec![
            Channel {
                name: "heel_counts".into(),
                values: heel,
            },
            Channel {
                name: "toe_counts".into(),
                values: toe,
            },
        ],
        heel_index: Some(0),
    }
}

#[test]
fn exported_predictions_score_the_same_as_external_and_bad_files_are_named() {
    let train: Vec<Trial> = (0..3)
        .map(|i| {
            walking_trial(
                &format!("train{i}_L:left"),
                24.0,
                2.0,
                0.9 + 0.02 * i as f64,
                i,
            )
        })
        .collect();
    let test = vec![
        walking_trial("test0_L:left", 20.0, 2.0, 0.92, 99),
        walking_trial("test1_R:right", 18.0, 2.0, 0.95, 98),
    ];
    let cfg = TrainConfig::default();
    let methods = [PhaseMethod::Cip, PhaseMethod::Ridge];
    let out = gaitcast_eval::run(&train, &test, &methods, 100.0, &cfg).expect("eval runs");
    let tmp = tempfile::tempdir().expect("tmp");
    let files = write_predictions(tmp.path(), &out.result.traces, &out.result.controlled_names)
        .expect("write");
    assert_eq!(files.len(), 4, "one file per method and test recording");
    let text = std::fs::read_to_string(tmp.path().join("cip").join(file_name("test0_L:left")))
        .expect("file exists");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("time_s,phase,scored,heel_counts_measured,heel_counts_now_mean,heel_counts_now_sd,heel_counts_ahead_mean,heel_counts_ahead_sd,toe_counts_measured,toe_counts_now_mean,toe_counts_now_sd,toe_counts_ahead_mean,toe_counts_ahead_sd")
    );
    assert_eq!(lines.count(), test[0].len(), "one row per sample");
    for m in ["cip", "ridge"] {
        let (ext, _) = score_external(
            "ext",
            &tmp.path().join(m),
            &test,
            &out.result.controlled_names,
            100.0,
            &cfg,
        )
        .expect("score external");
        let own = &out.result.methods[m];
        assert_eq!(ext.nrmse_now, own.nrmse_now, "{m} now");
        assert_eq!(ext.nrmse_ahead, own.nrmse_ahead, "{m} ahead");
        assert_eq!(ext.coverage_2sigma, own.coverage_2sigma, "{m} coverage");
        assert_eq!(ext.coverage_2sigma_ahead, own.coverage_2sigma_ahead);
        assert_eq!(ext.nrmse_now_per_trial, own.nrmse_now_per_trial);
        assert!(
            own.nrmse_now.is_finite() && own.nrmse_now < 0.5,
            "{m}: {}",
            own.nrmse_now
        );
    }
    // a malformed row: the error names the file and the line
    let bad = tmp.path().join("cip").join(file_name("test1_R:right"));
    let t = std::fs::read_to_string(&bad).expect("read");
    let mut rows: Vec<String> = t.lines().map(String::from).collect();
    rows[7] = rows[7].replacen(',', ",oops", 2);
    std::fs::write(&bad, rows.join("\n")).expect("write");
    let err = score_external(
        "ext",
        &tmp.path().join("cip"),
        &test,
        &out.result.controlled_names,
        100.0,
        &cfg,
    )
    .expect_err("malformed")
    .to_string();
    assert!(
        err.contains(&bad.display().to_string()) && err.contains(":8:"),
        "{err}"
    );
    // a missing file is named too
    std::fs::remove_file(&bad).expect("rm");
    let err = score_external(
        "ext",
        &tmp.path().join("cip"),
        &test,
        &out.result.controlled_names,
        100.0,
        &cfg,
    )
    .expect_err("missing")
    .to_string();
    assert!(err.contains("test1_R_right.csv"), "{err}");
}
