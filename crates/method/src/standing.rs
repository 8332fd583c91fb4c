//! Per-trial standing calibration of the forces (allowed by the walking-pipino README: a lab
//! zeroes and scales its shoes at the start of a session).
//!
//! The standing window is every sample before the IMU first shows motion (|sagittal velocity|
//! above `motion_threshold_dps`), less a `margin_secs` guard. By default every controlled
//! channel is divided by one scale, the mean of the channels' medians over that window (the
//! trial's heel/toe ratio is kept); with `per_channel` each channel is divided by its own median
//! (floored at 10 % of the largest channel's median so a sensor that carries no load while
//! standing does not blow up). Nothing after the window is read to set the scale.

use serde::{Deserialize, Serialize};

use crate::segment::percentile;
use crate::{MethodError, Trial};

/// Settings of the standing calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StandingCalibration {
    pub motion_threshold_dps: f64,
    pub margin_secs: f64,
    /// Shortest usable standing window (s).
    pub min_window_secs: f64,
    /// Scale each channel by its own standing median (else all channels of the foot by the
    /// mean of their standing medians, which keeps the trial's heel/toe ratio).
    pub per_channel: bool,
}

impl Default for StandingCalibration {
    fn default() -> Self {
        StandingCalibration {
            motion_threshold_dps: 60.0,
            margin_secs: 0.3,
            min_window_secs: 0.3,
            per_channel: false,
        }
    }
}

/// Scale applied to each controlled channel, and the window used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    pub scale: Vec<f64>,
    pub window_end_sample: usize,
}

/// Computes the per-channel scales from the standing window. `velocity_index` names the
/// sagittal angular velocity among the observed channels.
pub fn standing_scales(
    trial: &Trial,
    velocity_index: usize,
    cal: &StandingCalibration,
) -> Result<CalibrationResult, MethodError> {
    let bad = |w: String| MethodError::BadTrial {
        trial: trial.name.clone(),
        what: w,
    };
    let vel = &trial
        .observed
        .get(velocity_index)
        .ok_or_else(|| bad(format!("no observed channel {velocity_index} (velocity)")))?
        .values;
    let first_motion = vel
        .iter()
        .position(|v| v.abs() > cal.motion_threshold_dps)
        .unwrap_or(vel.len());
    let end = first_motion.saturating_sub((cal.margin_secs * trial.sample_rate_hz) as usize);
    if (end as f64) < cal.min_window_secs * trial.sample_rate_hz {
        return Err(bad(format!(
            "standing calibration needs {:.1} s of standing before the first motion; motion starts at sample {first_motion}",
            cal.min_window_secs
        )));
    }
    let meds: Vec<f64> = trial
        .controlled
        .iter()
        .map(|c| percentile(&c.values[..end], 50.0))
        .collect();
    let top = meds
        .iter()
        .copied()
        .filter(|m| m.is_finite())
        .fold(0.0, f64::max);
    if !(top > 0.0) {
        return Err(bad(
            "standing calibration: no force channel is loaded while standing".into(),
        ));
    }
    let scale = if cal.per_channel {
        meds.iter()
            .map(|m| if m.is_finite() { m.max(0.1 * top) } else { top })
            .collect()
    } else {
        let finite: Vec<f64> = meds.iter().copied().filter(|m| m.is_finite()).collect();
        let mean = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
        vec![mean; meds.len()]
    };
    Ok(CalibrationResult {
        scale,
        window_end_sample: end,
    })
}

/// Returns the trial with every controlled channel divided by its standing scale.
pub fn calibrate_standing(
    trial: &Trial,
    velocity_index: usize,
    cal: &StandingCalibration,
) -> Result<Trial, MethodError> {
    let r = standing_scales(trial, velocity_index, cal)?;
    let mut out = trial.clone();
    for (c, s) in out.controlled.iter_mut().zip(&r.scale) {
        for v in c.values.iter_mut() {
            *v /= s;
        }
    }
    Ok(out)
}
