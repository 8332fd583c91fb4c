//! Sagittal shank angle from gyro and accelerometer when a recording has no fused angle.
//!
//! Used by the import (which writes the estimate as `{leg}_shank_angle_deg`) and by
//! [`crate::Recording::trial`] for recordings without an angle column. A causal complementary
//! filter (Mahony-style first-order fusion): the gyro integrates the sagittal rate and the
//! accelerometer's inclination pulls the integral back with time constant `tau_s`, so gyro
//! drift cannot accumulate while walking.

use gaitcast_wire::Leg;

use crate::Recording;

/// Time constant of the accelerometer correction (s). Longer than a stride (~1.1 s) so the
/// swing-phase linear accelerations average out, short enough to remove gyro bias drift.
pub const DEFAULT_TAU_S: f64 = 2.0;

/// Inclination of the shank in the sagittal plane from the accelerometer (deg):
/// `atan2(ap_sign * acc_ap, acc_long)`, 0 when the shank is vertical and at rest.
/// `acc_long_ms2`: along the shank (+g at rest); `acc_ap_ms2`: antero-posterior axis.
pub fn acc_inclination_deg(acc_long_ms2: f64, acc_ap_ms2: f64, ap_sign: f64) -> f64 {
    (ap_sign * acc_ap_ms2).atan2(acc_long_ms2).to_degrees()
}

/// Complementary filter, one sample at a time (all slices the same length `n`; output deg).
///
/// `theta_k = a (theta_{k-1} + omega_k dt) + (1 - a) theta_acc_k`, with `a = tau/(tau + dt)`.
/// Starts at the first valid accelerometer inclination. `NaN` inputs hold the previous angle
/// (gyro gap) or skip the correction (accelerometer gap); the output is `NaN` until the first
/// valid inclination.
pub fn complementary_angle_deg(gyro_sag_dps: &[f64], incl_deg: &[f64], sample_rate_hz: f64, tau_s: f64) -> Vec<f64> {
    let dt = 1.0 / sample_rate_hz;
    let a = tau_s / (tau_s + dt);
    let mut out = Vec::with_capacity(gyro_sag_dps.len());
    let mut theta = f64::NAN;
    for (&w, &acc) in gyro_sag_dps.iter().zip(incl_deg) {
        if theta.is_nan() {
            theta = acc;
        } else {
            let predicted = if w.is_finite() { theta + w * dt } else { theta };
            theta = if acc.is_finite() { a * predicted + (1.0 - a) * acc } else { predicted };
        }
        out.push(theta);
    }
    out
}

/// The sign of the antero-posterior accelerometer axis that makes the inclination turn the
/// same way as the sagittal gyro (Pearson correlation of its derivative with the gyro).
pub fn infer_ap_sign(gyro_sag_dps: &[f64], acc_long_ms2: &[f64], acc_ap_ms2: &[f64], sample_rate_hz: f64) -> f64 {
    let incl: Vec<f64> = acc_long_ms2.iter().zip(acc_ap_ms2).map(|(&l, &p)| acc_inclination_deg(l, p, 1.0)).collect();
    let half = 5usize;
    let (mut sxy, mut sx, mut sy, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in half..incl.len().saturating_sub(half) {
        let d = (incl[i + half] - incl[i - half]) * sample_rate_hz / (2 * half) as f64;
        let g = gyro_sag_dps[i];
        if d.is_finite() && g.is_finite() {
            sxy += d * g;
            sx += d;
            sy += g;
            n += 1.0;
        }
    }
    let cov = sxy - sx * sy / n.max(1.0);
    if cov < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// Estimate a leg's shank angle from its `{leg}_acc_x_ms2` (along the shank) and
/// `{leg}_acc_y_ms2` (antero-posterior) columns and the sagittal gyro, inferring the sign of
/// the antero-posterior axis from the data. `None` if those columns are absent.
pub fn estimate_from_recording(rec: &Recording, leg: Leg, gyro_sag_dps: &[f64]) -> Option<Vec<f64>> {
    let l = leg.as_str();
    let long = rec.numeric(&format!("{l}_acc_x_ms2"))?;
    let ap = rec.numeric(&format!("{l}_acc_y_ms2"))?;
    let fs = rec.meta.sample_rate_hz;
    let sign = infer_ap_sign(gyro_sag_dps, long, ap, fs);
    let incl: Vec<f64> = long.iter().zip(ap).map(|(&a, &p)| acc_inclination_deg(a, p, sign)).collect();
    Some(complementary_angle_deg(gyro_sag_dps, &incl, fs, DEFAULT_TAU_S))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shank swinging sinusoidally: exact angle known, gyro = its derivative plus a bias,
    /// accelerometer = gravity seen at that angle plus noise-like linear acceleration.
    #[test]
    fn complementary_filter_tracks_a_known_swing_despite_gyro_bias() {
        let fs = 100.0;
        let n = 3000;
        let amp_deg = 30.0;
        let f_hz = 0.9;
        let bias_dps = 3.0;
        let mut gyro = Vec::new();
        let mut incl = Vec::new();
        let mut truth = Vec::new();
        for k in 0..n {
            let t = k as f64 / fs;
            let th = amp_deg * (2.0 * std::f64::consts::PI * f_hz * t).sin();
            let w = amp_deg * 2.0 * std::f64::consts::PI * f_hz * (2.0 * std::f64::consts::PI * f_hz * t).cos();
            truth.push(th);
            gyro.push(w + bias_dps);
            let g = 9.81;
            let disturb = 2.0 * (2.0 * std::f64::consts::PI * 2.7 * t).sin();
            let (long, ap) = (g * th.to_radians().cos(), g * th.to_radians().sin() + disturb);
            incl.push(acc_inclination_deg(long, ap, 1.0));
        }
        let est = complementary_angle_deg(&gyro, &incl, fs, DEFAULT_TAU_S);
        // After the start-up transient, the error stays bounded (pure integration would
        // drift by bias * t = 3 deg/s * 30 s = 90 deg).
        let max_err = est[1000..].iter().zip(&truth[1000..]).map(|(e, t)| (e - t).abs()).fold(0.0, f64::max);
        assert!(max_err < 8.0, "max error {max_err} deg");
        assert_eq!(infer_ap_sign(&gyro, &incl.iter().map(|d| d.to_radians().cos()).collect::<Vec<_>>(), &incl.iter().map(|d| d.to_radians().sin()).collect::<Vec<_>>(), fs), 1.0);
        let flipped: Vec<f64> = incl.iter().map(|d| -d.to_radians().sin()).collect();
        let long: Vec<f64> = incl.iter().map(|d| d.to_radians().cos()).collect();
        assert_eq!(infer_ap_sign(&gyro, &long, &flipped, fs), -1.0);
    }
}
