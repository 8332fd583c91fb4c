//! Unit checks of orientation, calibration and the IMU heel-strike detector against closed
//! forms built here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

mod common;

use gaitcast_method::orientation::{sagittal_angle_deg, with_estimated_angle, ComplementaryFilter};
use gaitcast_method::segment::{imu_heel_strikes, ImuHeelStrikeConfig};
use gaitcast_method::standing::{standing_scales, StandingCalibration};
use gaitcast_method::{Channel, Trial};

/// A shank swinging as theta(t) = 20 sin(2 pi t) deg: the filter driven by the exact rate and a
/// gravity vector rotated by theta recovers theta, causally, after it settles.
#[test]
fn complementary_filter_recovers_known_angle() {
    let dt = 0.01;
    let n = 1000;
    let theta: Vec<f64> = (0..n)
        .map(|k| 20.0 * (std::f64::consts::TAU * k as f64 * dt).sin())
        .collect();
    let rate: Vec<f64> = (0..n)
        .map(|k| 20.0 * std::f64::consts::TAU * (std::f64::consts::TAU * k as f64 * dt).cos())
        .collect();
    let g = 9.81;
    let acc_long: Vec<f64> = theta.iter().map(|t| g * t.to_radians().cos()).collect();
    let acc_ap: Vec<f64> = theta.iter().map(|t| g * t.to_radians().sin()).collect();
    // start 10 deg off: the accelerometer pulls it in with tau = 0.5 s
    let mut gyro = rate.clone();
    gyro[0] = 0.0;
    let est = sagittal_angle_deg(
        &gyro,
        &acc_long,
        &acc_ap,
        1.0,
        ComplementaryFilter {
            tau_secs: 0.5,
            dt_secs: dt,
        },
    );
    for k in 300..n {
        // the forward-Euler integration of the rate lags half a sample: < 0.7 deg
        assert!(
            (est[k] - theta[k]).abs() < 0.7,
            "sample {k}: {} vs {}",
            est[k],
            theta[k]
        );
    }
    // a gap emits NaN and does not poison what follows
    let mut gyro_gap = rate.clone();
    gyro_gap[500] = f64::NAN;
    let est2 = sagittal_angle_deg(
        &gyro_gap,
        &acc_long,
        &acc_ap,
        1.0,
        ComplementaryFilter {
            tau_secs: 0.5,
            dt_secs: dt,
        },
    );
    assert!(est2[500].is_nan() && est2[600].is_finite());
}

/// `with_estimated_angle` picks the antero-posterior sign from gyro_z vs the sagittal rate, so
/// the estimated angle rises while the sagittal rate is positive on both legs.
#[test]
fn estimated_angle_sign_follows_sagittal_rate() {
    let dt = 0.01;
    let n = 600;
    for zsign in [1.0, -1.0] {
        let theta: Vec<f64> = (0..n)
            .map(|k| 25.0 * (std::f64::consts::TAU * k as f64 * dt).sin())
            .collect();
        let sag: Vec<f64> = (0..n)
            .map(|k| 25.0 * std::f64::consts::TAU * (std::f64::consts::TAU * k as f64 * dt).cos())
            .collect();
        // sensor frame: gravity turns opposite to the sensor about +z
        let gz: Vec<f64> = sag.iter().map(|s| zsign * s).collect();
        let ay: Vec<f64> = theta
            .iter()
            .map(|t| -zsign * 9.81 * t.to_radians().sin())
            .collect();
        let ax: Vec<f64> = theta.iter().map(|t| 9.81 * t.to_radians().cos()).collect();
        let t = Trial {
            name: "leg".into(),
            sample_rate_hz: 100.0,
            imu_raw: vec![
                Channel {
                    name: "gyro_z_dps".into(),
                    values: gz,
                },
                Channel {
                    name: "acc_x_ms2".into(),
                    values: ax,
                },
                Channel {
                    name: "acc_y_ms2".into(),
                    values: ay,
                },
            ],
            observed: vec![Channel {
                name: "shank_sag_gyro_dps".into(),
                values: sag,
            }],
            controlled: vec![],
            heel_index: None,
        };
        let out = with_estimated_angle(&t).expect("angle");
        assert_eq!(out.observed[0].name, "shank_angle_deg");
        let est = &out.observed[0].values;
        for k in 300..n {
            assert!(
                (est[k] - theta[k]).abs() < 1.0,
                "zsign {zsign} sample {k}: {} vs {}",
                est[k],
                theta[k]
            );
        }
    }
}

/// The standing scale is read only before the first motion.
#[test]
fn standing_calibration_reads_only_the_standing_window() {
    let n = 400;
    let mut vel = vec![0.0; n];
    for v in vel.iter_mut().skip(200) {
        *v = 200.0;
    }
    let heel: Vec<f64> = (0..n)
        .map(|k| if k < 200 { 400.0 } else { 9999.0 })
        .collect();
    let toe: Vec<f64> = (0..n)
        .map(|k| if k < 200 { 200.0 } else { 9999.0 })
        .collect();
    let t = Trial {
        name: "cal".into(),
        sample_rate_hz: 100.0,
        imu_raw: vec![],
        observed: vec![
            Channel {
                name: "a".into(),
                values: vec![0.0; n],
            },
            Channel {
                name: "v".into(),
                values: vel,
            },
        ],
        controlled: vec![
            Channel {
                name: "toe".into(),
                values: toe,
            },
            Channel {
                name: "heel".into(),
                values: heel,
            },
        ],
        heel_index: Some(1),
    };
    let per_foot = standing_scales(&t, 1, &StandingCalibration::default()).expect("scales");
    assert_eq!(per_foot.window_end_sample, 170);
    assert_eq!(per_foot.scale, vec![300.0, 300.0]);
    let per_channel = standing_scales(
        &t,
        1,
        &StandingCalibration {
            per_channel: true,
            ..StandingCalibration::default()
        },
    )
    .expect("scales");
    assert_eq!(per_channel.scale, vec![200.0, 400.0]);
    // no standing at all is an error naming the trial
    let mut moving = t.clone();
    moving.observed[1].values = vec![200.0; n];
    let e = standing_scales(&moving, 1, &StandingCalibration::default()).expect_err("must fail");
    assert!(e.to_string().contains("cal"), "{e}");
}

/// The IMU detector fires once per synthetic step, near the end of swing.
#[test]
fn imu_heel_strike_once_per_step() {
    let (t, truth) = common::synthetic_trial("syn", &[1.0, 1.1], 8, 100.0);
    let det = imu_heel_strikes(
        &t.observed[1].values,
        100.0,
        ImuHeelStrikeConfig {
            swing_threshold_dps: 80.0,
            min_step_secs: 0.6,
        },
    );
    assert!((7..=8).contains(&det.len()), "{det:?}");
    for d in &det {
        let p = truth[*d];
        assert!(!(0.2..=0.8).contains(&p), "detection at phase {p}");
    }
}
