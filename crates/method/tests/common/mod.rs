//! Synthetic gait for tests: a limit cycle with known phase and forces tied to it.
#![allow(dead_code)]

use gaitcast_method::{Channel, Trial};
use std::f64::consts::TAU;

/// Shank angle (deg) at phase p: a two-harmonic cycle (asymmetric like gait).
pub fn angle_at(p: f64) -> f64 {
    20.0 * (TAU * p).cos() + 6.0 * (2.0 * TAU * p + 0.6).sin() - 15.0
}

/// d angle / d phase (deg per cycle).
pub fn dangle_at(p: f64) -> f64 {
    -20.0 * TAU * (TAU * p).sin() + 12.0 * TAU * (2.0 * TAU * p + 0.6).cos()
}

fn smooth_step(x: f64, w: f64) -> f64 {
    0.5 * (1.0 + (x / w).tanh())
}

/// Heel force: loads sharply at phase 0 (heel strike), unloads around 0.45.
pub fn heel_at(p: f64) -> f64 {
    let p = p.rem_euclid(1.0);
    1000.0 * smooth_step(p - 0.002, 0.004) * smooth_step(0.45 - p, 0.03) + 20.0
}

/// Toe force: loads around 0.2, unloads around 0.62.
pub fn toe_at(p: f64) -> f64 {
    let p = p.rem_euclid(1.0);
    800.0 * smooth_step(p - 0.2, 0.03) * smooth_step(0.62 - p, 0.02) + 30.0
}

/// A trial of `n_steps` steps with per-step durations from `durations_secs` (cycled), plus the
/// true phase of every sample. Observed: angle (deg), velocity (deg/s); controlled: toe, heel.
pub fn synthetic_trial(
    name: &str,
    durations_secs: &[f64],
    n_steps: usize,
    rate_hz: f64,
) -> (Trial, Vec<f64>) {
    let dt = 1.0 / rate_hz;
    let (mut ang, mut vel, mut toe, mut heel, mut phase) = (vec![], vec![], vec![], vec![], vec![]);
    let mut p_total = 0.0_f64;
    let end = n_steps as f64;
    while p_total < end {
        let step = (p_total.floor() as usize) % durations_secs.len();
        let rate = 1.0 / durations_secs[step];
        let p = p_total.rem_euclid(1.0);
        ang.push(angle_at(p));
        vel.push(dangle_at(p) * rate);
        toe.push(toe_at(p));
        heel.push(heel_at(p));
        phase.push(p);
        p_total += rate * dt;
    }
    let t = Trial {
        name: name.to_string(),
        sample_rate_hz: rate_hz,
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
                name: "toe_counts".into(),
                values: toe,
            },
            Channel {
                name: "heel_counts".into(),
                values: heel,
            },
        ],
        heel_index: Some(1),
    };
    (t, phase)
}

/// Cyclic distance between phases.
pub fn cyc(a: f64, b: f64) -> f64 {
    gaitcast_method::phase::wrap_diff(a, b).abs()
}
