//! Sagittal shank angle from gyro and accelerometer when a recording has no fused angle.
//!
//! Used by the import (which writes the estimate as `{leg}_shank_angle_deg`) and by
//! [`crate::Recording::trial`] for recordings without an angle column. The filter itself is
//! the method library's causal complementary filter
//! ([`gaitcast_method::orientation::sagittal_angle_deg`]): the gyro integrates the sagittal
//! rate and the accelerometer's inclination pulls the integral back with time constant
//! [`TAU_SECS`], so gyro drift cannot accumulate while walking.

use gaitcast_method::orientation::{accel_tilt_deg, sagittal_angle_deg, ComplementaryFilter};
use gaitcast_wire::Leg;

use crate::Recording;

/// Time constant of the accelerometer correction (s), the value the method library uses
/// for data without a fused angle (`gaitcast_method::with_estimated_angle`).
pub const TAU_SECS: f64 = 1.0;

/// Shank angle (deg) from the sagittal gyro (deg/s), the accelerometer axis along the shank
/// and the antero-posterior axis (m/s^2); `ap_sign` orients the inclination like the gyro.
/// Output has the input length; NaN where an input is a gap.
pub fn shank_angle_deg(
    gyro_sag_dps: &[f64],
    acc_long_ms2: &[f64],
    acc_ap_ms2: &[f64],
    ap_sign: f64,
    sample_rate_hz: f64,
) -> Vec<f64> {
    sagittal_angle_deg(
        gyro_sag_dps,
        acc_long_ms2,
        acc_ap_ms2,
        ap_sign,
        ComplementaryFilter {
            tau_secs: TAU_SECS,
            dt_secs: 1.0 / sample_rate_hz,
        },
    )
}

/// The sign of the antero-posterior accelerometer axis that makes the inclination turn the
/// same way as the sagittal gyro (Pearson correlation of its derivative with the gyro).
pub fn infer_ap_sign(
    gyro_sag_dps: &[f64],
    acc_long_ms2: &[f64],
    acc_ap_ms2: &[f64],
    sample_rate_hz: f64,
) -> f64 {
    let incl: Vec<f64> = acc_long_ms2
        .iter()
        .zip(acc_ap_ms2)
        .map(|(&l, &p)| accel_tilt_deg(l, p, 1.0))
        .collect();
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

/// Estimate a leg's shank angle from its `{leg}_acc_z_ms2` (along the shank) and
/// `{leg}_acc_y_ms2` (antero-posterior) columns, the sensor frame of the channel vocabulary
/// (`gaitcast_wire::channels::RAW_IMU_AXES`), and the sagittal gyro, inferring the sign of
/// the antero-posterior axis from the data. `None` if those columns are absent.
pub fn estimate_from_recording(
    rec: &Recording,
    leg: Leg,
    gyro_sag_dps: &[f64],
) -> Option<Vec<f64>> {
    let l = leg.as_str();
    let long = rec.numeric(&format!("{l}_acc_z_ms2"))?;
    let ap = rec.numeric(&format!("{l}_acc_y_ms2"))?;
    let fs = rec.meta.sample_rate_hz;
    let sign = infer_ap_sign(gyro_sag_dps, long, ap, fs);
    Some(shank_angle_deg(gyro_sag_dps, long, ap, sign, fs))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shank swinging sinusoidally: exact angle known, gyro = its derivative plus a bias,
    /// accelerometer = gravity seen at that angle plus a linear-acceleration disturbance.
    #[test]
    fn angle_tracks_a_known_swing_despite_gyro_bias_and_the_ap_sign_is_found() {
        let fs = 100.0;
        let (amp_deg, f_hz, bias_dps, g) = (30.0, 0.9, 3.0, 9.81);
        let (mut gyro, mut long, mut ap, mut truth) = (vec![], vec![], vec![], vec![]);
        for k in 0..3000 {
            let t = k as f64 / fs;
            let w = std::f64::consts::TAU * f_hz;
            let th = amp_deg * (w * t).sin();
            truth.push(th);
            gyro.push(amp_deg * w * (w * t).cos() + bias_dps);
            long.push(g * th.to_radians().cos());
            ap.push(g * th.to_radians().sin() + 2.0 * (std::f64::consts::TAU * 2.7 * t).sin());
        }
        let est = shank_angle_deg(&gyro, &long, &ap, 1.0, fs);
        // Pure integration would drift by bias * t = 3 deg/s * 30 s = 90 deg.
        let max_err = est[1000..]
            .iter()
            .zip(&truth[1000..])
            .map(|(e, t)| (e - t).abs())
            .fold(0.0, f64::max);
        assert!(max_err < 10.0, "max error {max_err} deg");
        assert_eq!(infer_ap_sign(&gyro, &long, &ap, fs), 1.0);
        let flipped: Vec<f64> = ap.iter().map(|v| -v).collect();
        assert_eq!(infer_ap_sign(&gyro, &long, &flipped, fs), -1.0);
    }
}
