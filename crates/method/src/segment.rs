//! Step segmentation.
//!
//! - Training ([`heel_strikes_from_force`]): heel strike = the heel force rising through a
//!   high threshold after having been below a low one (hysteresis), at least `min_step_secs`
//!   after the previous strike. Thresholds are fractions of the channel's 1st-99th percentile
//!   range above its 1st percentile.
//! - Prediction ([`ImuHeelStrike`]): causal and IMU only. After the mid-swing peak of the
//!   sagittal angular velocity (above `swing_threshold_dps`), the shank decelerates and its
//!   velocity crosses zero going negative at the end of swing, close to initial contact (the
//!   dataset README: the FSR heel strike lags the gyro-derived contact by about 30 ms).

use serde::{Deserialize, Serialize};

/// Hysteresis thresholds for heel-strike detection from the heel force.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ForceSegmentation {
    /// Rising threshold, fraction of the p1..p99 range above p1.
    pub high_frac: f64,
    /// Re-arm threshold (must drop below before the next strike), same scale.
    pub low_frac: f64,
    /// Minimum time between strikes (s).
    pub min_step_secs: f64,
}

impl Default for ForceSegmentation {
    fn default() -> Self {
        ForceSegmentation {
            high_frac: 0.25,
            low_frac: 0.1,
            min_step_secs: 0.6,
        }
    }
}

/// Percentile (0..100) of the finite values, by linear interpolation; NaN if none.
pub fn percentile(values: &[f64], pct: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(|a, b| a.total_cmp(b));
    percentile_of_sorted(&v, pct)
}

/// [`percentile`] of values that are already finite and sorted ascending.
fn percentile_of_sorted(v: &[f64], pct: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let pos = (pct / 100.0).clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let i = pos.floor() as usize;
    let f = pos - i as f64;
    if i + 1 < v.len() {
        v[i] * (1.0 - f) + v[i + 1] * f
    } else {
        v[i]
    }
}

/// Sample indices of heel strikes in `heel` (force, any unit), sampled at `rate_hz`.
pub fn heel_strikes_from_force(heel: &[f64], rate_hz: f64, cfg: &ForceSegmentation) -> Vec<usize> {
    let mut sorted: Vec<f64> = heel.iter().copied().filter(|x| x.is_finite()).collect();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let p1 = percentile_of_sorted(&sorted, 1.0);
    let p99 = percentile_of_sorted(&sorted, 99.0);
    if !(p99 > p1) {
        return Vec::new();
    }
    let hi = p1 + cfg.high_frac * (p99 - p1);
    let lo = p1 + cfg.low_frac * (p99 - p1);
    let min_gap = (cfg.min_step_secs * rate_hz).round() as usize;
    let mut out: Vec<usize> = Vec::new();
    let mut armed = false;
    for (k, &v) in heel.iter().enumerate() {
        if !v.is_finite() {
            continue;
        }
        if v < lo {
            armed = true;
        } else if armed && v >= hi {
            if out.last().is_none_or(|&last| k - last >= min_gap) {
                out.push(k);
            }
            armed = false;
        }
    }
    out
}

/// Settings of the IMU-only heel-strike detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImuHeelStrikeConfig {
    /// Sagittal velocity that arms the detector (mid-swing), deg/s.
    pub swing_threshold_dps: f64,
    /// Minimum time between detections (s).
    pub min_step_secs: f64,
}

impl Default for ImuHeelStrikeConfig {
    fn default() -> Self {
        ImuHeelStrikeConfig {
            swing_threshold_dps: 120.0,
            min_step_secs: 0.6,
        }
    }
}

/// Causal IMU-only heel-strike detector (state machine on the sagittal angular velocity).
#[derive(Debug, Clone, PartialEq)]
pub struct ImuHeelStrike {
    pub cfg: ImuHeelStrikeConfig,
    armed: bool,
    since_last: usize,
    rate_hz: f64,
}

impl ImuHeelStrike {
    pub fn new(cfg: ImuHeelStrikeConfig, rate_hz: f64) -> Self {
        ImuHeelStrike {
            cfg,
            armed: false,
            since_last: usize::MAX / 2,
            rate_hz,
        }
    }

    pub fn reset(&mut self) {
        self.armed = false;
        self.since_last = usize::MAX / 2;
    }

    /// Feeds one sample of sagittal velocity (deg/s); `true` on the detected heel strike.
    pub fn step(&mut self, vel_dps: f64) -> bool {
        self.since_last = self.since_last.saturating_add(1);
        if !vel_dps.is_finite() {
            return false;
        }
        if vel_dps > self.cfg.swing_threshold_dps {
            self.armed = true;
            return false;
        }
        let min_gap = (self.cfg.min_step_secs * self.rate_hz) as usize;
        if self.armed && vel_dps < 0.0 && self.since_last >= min_gap {
            self.armed = false;
            self.since_last = 0;
            return true;
        }
        false
    }

    /// Samples since the last detection (large before the first).
    pub fn samples_since_last(&self) -> usize {
        self.since_last
    }
}

/// Runs [`ImuHeelStrike`] over a whole channel.
pub fn imu_heel_strikes(vel_dps: &[f64], rate_hz: f64, cfg: ImuHeelStrikeConfig) -> Vec<usize> {
    let mut d = ImuHeelStrike::new(cfg, rate_hz);
    vel_dps
        .iter()
        .enumerate()
        .filter_map(|(k, &v)| d.step(v).then_some(k))
        .collect()
}
