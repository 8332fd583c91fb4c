//! Step segmentation.
//!
//! - Training and scoring ([`heel_strikes_from_forces`]): heel strike = the heel force rising
//!   through a high threshold after the foot was unloaded (swing: the heel below a low
//!   threshold and every other force sensor of the shoe below its own low threshold;
//!   hysteresis), at least `min_step_secs` after the previous strike. Thresholds are fractions
//!   of each channel's 1st-99th percentile range above its 1st percentile. Requiring the whole
//!   foot to be unloaded keeps a heel-sensor bump during push-off (heel dipping below its low
//!   threshold and rising again while the toe carries the load) from counting as a strike,
//!   which also hid the real strike that followed within `min_step_secs`
//!   ([`heel_strikes_from_force`] is the heel-only rule).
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

/// Sample indices of heel strikes in `heel` (force, any unit), sampled at `rate_hz`, from the
/// heel sensor alone (no swing condition on the other sensors): [`heel_strikes_from_forces`]
/// with no other channel.
pub fn heel_strikes_from_force(heel: &[f64], rate_hz: f64, cfg: &ForceSegmentation) -> Vec<usize> {
    heel_strikes_from_forces(heel, &[], rate_hz, cfg)
}

/// The 1st and 99th percentiles of a force channel's finite values; `None` when the channel
/// has no range (flat, empty or all gaps).
fn p1_p99(values: &[f64]) -> Option<(f64, f64)> {
    let mut sorted: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let p1 = percentile_of_sorted(&sorted, 1.0);
    let p99 = percentile_of_sorted(&sorted, 99.0);
    (p99 > p1).then_some((p1, p99))
}

/// Sample indices of heel strikes in `heel` (force, any unit, `n` samples at `rate_hz`): the
/// heel rising through its high threshold after a sample where the whole foot was unloaded,
/// i.e. the heel below its low threshold and each channel of `others` (the shoe's other force
/// sensors, `n` samples each, any unit) below its own low threshold (module doc). A gap (NaN)
/// in another channel, or a flat channel, does not hold the detector back; channels of another
/// length than `heel` are ignored.
pub fn heel_strikes_from_forces(
    heel: &[f64],
    others: &[&[f64]],
    rate_hz: f64,
    cfg: &ForceSegmentation,
) -> Vec<usize> {
    let Some((p1, p99)) = p1_p99(heel) else {
        return Vec::new();
    };
    let hi = p1 + cfg.high_frac * (p99 - p1);
    let lo = p1 + cfg.low_frac * (p99 - p1);
    let min_gap = (cfg.min_step_secs * rate_hz).round() as usize;
    let others: Vec<(&[f64], f64)> = others
        .iter()
        .filter(|c| c.len() == heel.len())
        .filter_map(|c| p1_p99(c).map(|(p1, p99)| (*c, p1 + cfg.low_frac * (p99 - p1))))
        .collect();
    let foot_unloaded = |k: usize| others.iter().all(|(c, lo)| c[k].is_nan() || c[k] < *lo);
    let mut out: Vec<usize> = Vec::new();
    let mut armed = false;
    for (k, &v) in heel.iter().enumerate() {
        if !v.is_finite() {
            continue;
        }
        if v < lo {
            if foot_unloaded(k) {
                armed = true;
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Walking steps of 1.2 s at 100 Hz: heel loaded for 30 samples from `k = 0`, the toe from
    /// 25 to 85 (push-off), then swing (both unloaded) to 120. `bump` puts a heel-sensor rise
    /// at 65-72 during push-off (the heel below its low threshold since 30, then back up while
    /// the toe is loaded), 0.65 s after the strike and 0.55 s before the next.
    fn steps(n: usize, bump: bool) -> (Vec<f64>, Vec<f64>, Vec<usize>) {
        let (mut heel, mut toe, mut truth) = (vec![5.0; 50], vec![5.0; 50], Vec::new());
        for _ in 0..n {
            truth.push(heel.len());
            for k in 0..120 {
                let h = match k {
                    0..30 => 900.0,
                    65..72 if bump => 400.0,
                    _ => 5.0,
                };
                let t = if (25..85).contains(&k) { 800.0 } else { 5.0 };
                heel.push(h);
                toe.push(t);
            }
        }
        heel.extend([5.0; 50]);
        toe.extend([5.0; 50]);
        (heel, toe, truth)
    }

    #[test]
    fn a_heel_bump_during_push_off_is_not_a_strike_when_the_toe_is_loaded() {
        let cfg = ForceSegmentation::default();
        let (heel, toe, truth) = steps(6, true);
        // Heel alone: the bump 0.65 s after the first strike is taken for a strike, and the
        // real strike 0.55 s after the bump falls inside `min_step_secs` and is lost.
        let heel_only = heel_strikes_from_force(&heel, 100.0, &cfg);
        assert_ne!(
            heel_only, truth,
            "the heel-only rule should be fooled by the bump"
        );
        assert!(
            heel_only.iter().any(|k| !truth.contains(k)),
            "{heel_only:?}"
        );
        let found = heel_strikes_from_forces(&heel, &[&toe], 100.0, &cfg);
        assert_eq!(found, truth);
    }

    #[test]
    fn without_a_bump_both_rules_agree_and_gaps_or_flat_channels_do_not_block() {
        let cfg = ForceSegmentation::default();
        let (heel, mut toe, truth) = steps(5, false);
        assert_eq!(heel_strikes_from_force(&heel, 100.0, &cfg), truth);
        let flat = vec![3.0; heel.len()];
        let short = vec![1000.0; 10];
        // A toe that is NaN through every swing cannot veto; a flat or short channel is ignored.
        for (k, t) in toe.iter_mut().enumerate() {
            if k >= 50 && (k - 50) % 120 >= 85 {
                *t = f64::NAN;
            }
        }
        let found = heel_strikes_from_forces(&heel, &[&toe, &flat, &short], 100.0, &cfg);
        assert_eq!(found, truth);
    }

    #[test]
    fn a_foot_that_never_unloads_gives_no_strike_after_the_first_rearm() {
        let cfg = ForceSegmentation::default();
        let (heel, mut toe, truth) = steps(5, false);
        // The toe stays loaded from the first step on: only the first strike (armed in the
        // standing before it, toe unloaded) is found.
        for t in toe.iter_mut().skip(truth[0] + 1) {
            *t = 800.0;
        }
        let found = heel_strikes_from_forces(&heel, &[&toe], 100.0, &cfg);
        assert_eq!(found, vec![truth[0]]);
    }
}
