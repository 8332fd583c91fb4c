//! Standing state: the forces under a still shank.
//!
//! The prior of CIP (thesis 3.2) describes walking: the weights of one gait cycle. While the
//! person stands, Phase Projection (thesis 4.1.1) holds the phase where the standing posture
//! projects (late swing on walking-pipino, about 0.94 of the cycle), so the conditioned prior
//! predicts a nearly unloaded foot under a standing person. This module is not part of the
//! thesis' method: it gives the estimators a standing state learned from the training
//! recordings' own standing periods.
//!
//! - **Still** ([`StillDetector`], causal, IMU only): no sample of the sagittal angular
//!   velocity above `motion_threshold_dps` (the threshold of the standing calibration,
//!   [`crate::standing::StandingCalibration`], 60 deg/s) in the last `window_secs`
//!   (`TrainConfig::max_step_secs`, 2 s: a walking step is never longer, and every step has a
//!   swing faster than that), or none yet since the recording started. A gap (NaN) is not
//!   motion.
//! - **Standing forces** ([`StandingForces::fit`]): over the still samples of each training
//!   trial (at least [`MIN_STILL_SECS`] of them with finite forces), each controlled
//!   channel's mean and variance; the channel's mean over the trials (each trial weighs the
//!   same) and the mixture sd `sqrt(mean_t(var_t + (mean_t - mean)^2))`. Units are the
//!   controlled channels' own (counts, or calibrated units after the standing calibration).
//! - **While still** ([`StandingAware`]): the estimate now and at the horizon is the standing
//!   forces' Gaussian, one per controlled channel; the phase, the fit statistic and the inner
//!   estimator's state go on as they would.

use serde::{Deserialize, Serialize};

use crate::estimator::{ConditionReadout, Estimator, Gaussian, StepEstimate};
use crate::prior::Prior;
use crate::Trial;

/// Fewest still samples (s) with finite forces for a training trial to count.
pub const MIN_STILL_SECS: f64 = 1.0;

/// Causal still detector on the sagittal angular velocity (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct StillDetector {
    threshold_dps: f64,
    window_samples: usize,
    /// Samples since the last |v| above the threshold; `None` before any motion.
    since_motion: Option<usize>,
}

impl StillDetector {
    pub fn new(threshold_dps: f64, window_secs: f64, rate_hz: f64) -> Self {
        StillDetector {
            threshold_dps,
            window_samples: (window_secs * rate_hz).round().max(1.0) as usize,
            since_motion: None,
        }
    }

    /// One sample of the sagittal angular velocity (deg/s): whether the shank is still now.
    pub fn step(&mut self, velocity_dps: f64) -> bool {
        if velocity_dps.abs() > self.threshold_dps {
            self.since_motion = Some(0);
        } else if let Some(n) = self.since_motion.as_mut() {
            *n = n.saturating_add(1);
        }
        self.since_motion.is_none_or(|n| n >= self.window_samples)
    }

    pub fn reset(&mut self) {
        self.since_motion = None;
    }
}

/// The forces while standing, per controlled channel (module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StandingForces {
    /// Mean per controlled channel, in the model's controlled order and units.
    pub mean: Vec<f64>,
    /// Standard deviation per controlled channel.
    pub sd: Vec<f64>,
    /// `|v|` above this is motion (deg/s).
    pub motion_threshold_dps: f64,
    /// Still = no motion in this long (s).
    pub window_secs: f64,
    /// Training trials that had enough still samples.
    pub trials: usize,
}

impl StandingForces {
    /// From the training trials' still samples; `None` when no trial has [`MIN_STILL_SECS`]
    /// of them. `velocity_index` names the sagittal angular velocity among the observed
    /// channels.
    pub fn fit(
        trials: &[Trial],
        velocity_index: usize,
        motion_threshold_dps: f64,
        window_secs: f64,
    ) -> Option<StandingForces> {
        let nc = trials.first()?.controlled.len();
        // Per trial and channel: (mean, variance) over its still samples.
        let mut per_trial: Vec<Vec<(f64, f64)>> = Vec::new();
        for t in trials {
            let vel = &t.observed.get(velocity_index)?.values;
            if t.controlled.len() != nc {
                continue;
            }
            let mut det = StillDetector::new(motion_threshold_dps, window_secs, t.sample_rate_hz);
            let still: Vec<bool> = vel.iter().map(|&v| det.step(v)).collect();
            let stats: Vec<(f64, f64, usize)> = t
                .controlled
                .iter()
                .map(|c| {
                    mean_var(
                        c.values
                            .iter()
                            .zip(&still)
                            .filter(|(_, s)| **s)
                            .map(|(v, _)| *v),
                    )
                })
                .collect();
            let min_n = (MIN_STILL_SECS * t.sample_rate_hz).ceil() as usize;
            if stats.iter().all(|s| s.2 >= min_n) {
                per_trial.push(stats.iter().map(|s| (s.0, s.1)).collect());
            }
        }
        if per_trial.is_empty() {
            return None;
        }
        let k = per_trial.len() as f64;
        let mean: Vec<f64> = (0..nc)
            .map(|c| per_trial.iter().map(|t| t[c].0).sum::<f64>() / k)
            .collect();
        let sd = (0..nc)
            .map(|c| {
                let v = per_trial
                    .iter()
                    .map(|t| t[c].1 + (t[c].0 - mean[c]).powi(2))
                    .sum::<f64>()
                    / k;
                v.sqrt()
            })
            .collect();
        Some(StandingForces {
            mean,
            sd,
            motion_threshold_dps,
            window_secs,
            trials: per_trial.len(),
        })
    }

    fn estimates(&self) -> Vec<Gaussian> {
        self.mean
            .iter()
            .zip(&self.sd)
            .map(|(&mean, &sd)| Gaussian { mean, sd })
            .collect()
    }
}

/// Mean, population variance and count of the finite values.
fn mean_var(values: impl Iterator<Item = f64>) -> (f64, f64, usize) {
    let (mut n, mut s, mut s2) = (0usize, 0.0, 0.0);
    for v in values.filter(|v| v.is_finite()) {
        n += 1;
        s += v;
        s2 += v * v;
    }
    if n == 0 {
        return (f64::NAN, f64::NAN, 0);
    }
    let m = s / n as f64;
    (m, (s2 / n as f64 - m * m).max(0.0), n)
}

/// An estimator that gives the standing forces while the shank is still (module doc).
pub struct StandingAware {
    inner: Box<dyn Estimator>,
    detector: StillDetector,
    standing: Vec<Gaussian>,
    velocity_index: usize,
}

impl StandingAware {
    pub fn new(
        inner: Box<dyn Estimator>,
        forces: &StandingForces,
        velocity_index: usize,
        rate_hz: f64,
    ) -> Self {
        StandingAware {
            inner,
            detector: StillDetector::new(forces.motion_threshold_dps, forces.window_secs, rate_hz),
            standing: forces.estimates(),
            velocity_index,
        }
    }
}

impl Estimator for StandingAware {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        let mut out = self.inner.step(observed);
        let v = observed
            .get(self.velocity_index)
            .copied()
            .unwrap_or(f64::NAN);
        if self.detector.step(v) && self.standing.len() == out.now.len() {
            out.now.clone_from(&self.standing);
            out.ahead.clone_from(&self.standing);
        }
        out
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.detector.reset();
    }

    fn condition(&self) -> Option<ConditionReadout> {
        self.inner.condition()
    }

    fn adapt_prior(&mut self, prior: &Prior) -> bool {
        self.inner.adapt_prior(prior)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Channel;

    fn trial(vel: Vec<f64>, heel: Vec<f64>) -> Trial {
        let n = vel.len();
        Trial {
            name: "t".into(),
            sample_rate_hz: 100.0,
            imu_raw: Vec::new(),
            observed: vec![
                Channel {
                    name: "shank_angle_deg".into(),
                    values: vec![0.0; n],
                },
                Channel {
                    name: "shank_sag_gyro_dps".into(),
                    values: vel,
                },
            ],
            controlled: vec![Channel {
                name: "heel_counts".into(),
                values: heel,
            }],
            heel_index: Some(0),
        }
    }

    #[test]
    fn still_before_any_motion_and_again_a_window_after_the_last() {
        let mut d = StillDetector::new(60.0, 2.0, 100.0);
        assert!((0..50).all(|_| d.step(5.0)), "still before motion");
        assert!(!d.step(200.0), "motion");
        // 199 quiet samples after the motion (one of them a gap) are inside the 2 s window,
        // the 200th is not.
        assert!((0..198).all(|_| !d.step(10.0)));
        assert!(
            !d.step(f64::NAN),
            "a gap is not motion, and the window is not over"
        );
        assert!(d.step(10.0));
        d.reset();
        assert!(d.step(0.0));
    }

    #[test]
    fn standing_forces_weigh_each_trial_the_same_and_skip_walking() {
        // Trial a: 3 s still at heel 100, then 1 s of motion at heel 900 (not still: left out).
        let mut va = vec![0.0; 300];
        va.extend(vec![150.0; 100]);
        let mut ha = vec![100.0; 300];
        ha.extend(vec![900.0; 100]);
        // Trial b: 10 s still at heel 300.
        let b = trial(vec![0.0; 1000], vec![300.0; 1000]);
        let f = StandingForces::fit(&[trial(va, ha), b], 1, 60.0, 2.0).expect("fit");
        assert_eq!(f.trials, 2);
        assert!((f.mean[0] - 200.0).abs() < 1e-9, "{f:?}");
        // Mixture sd of two point masses at 100 and 300: 100.
        assert!((f.sd[0] - 100.0).abs() < 1e-9, "{f:?}");
        // A trial that never stands still long enough is skipped; none at all gives None.
        let moving = trial(vec![150.0; 500], vec![500.0; 500]);
        assert!(StandingForces::fit(&[moving], 1, 60.0, 2.0).is_none());
    }
}
