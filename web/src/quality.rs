//! Prediction-quality verdict per leg for the Live view: green / amber / red with the reason.
//!
//! Two signals over the last [`QUALITY_WINDOW_SECS`] (about three strides):
//!
//! 1. The estimator's own fit statistic, `fit_nis` of the newest frame: the normalised
//!    innovation squared of the observed IMU channels divided by their number m, averaged by
//!    the server over about 3 s. A chi-square variable with m degrees of freedom divided by m
//!    has mean 1, so it is about 1 when the observations behave as the model expects:
//!    - green up to [`NIS_GREEN_MAX`] = 2: innovations about 1.4 sd on average;
//!    - amber up to [`NIS_AMBER_MAX`] = 4.6, the 99 % point of chi-square(2) / 2 (two
//!      observed channels): the 3 s average is as far out as 1 single sample in 100 should
//!      be;
//!    - red above: the observations are far from the model (mount moved, or the walking
//!      condition differs from the model's).
//! 2. When the shoes measure forces: the rolling error of the immediate prediction against
//!    them, pooled over the four sensors, as NRMSE (RMSE / (p99 - p1) of the measured
//!    window, the convention of the training evaluation): green up to 0.15, amber up to 0.25,
//!    red above. (A level-walking model on stairs measured RMSE 540-760 counts, NRMSE about
//!    0.3; a stairs model 73-104 counts, about 0.05.)
//!
//! The verdict is the worse of the two; the reason names the signal that set it. Without a
//! model or before the estimator has a phase for a second of the window it is "unknown".

use crate::live_state::LegSample;
use crate::ring::Ring;
use crate::widgets::colors;

/// Window of the verdict (s).
pub const QUALITY_WINDOW_SECS: f64 = 3.0;
pub const NIS_GREEN_MAX: f64 = 2.0;
pub const NIS_AMBER_MAX: f64 = 4.6;
pub const NRMSE_GREEN_MAX: f64 = 0.15;
pub const NRMSE_AMBER_MAX: f64 = 0.25;
/// Fewest samples in the window for a verdict (1 s at 100 Hz).
pub const MIN_SAMPLES: usize = 100;
/// A measured window whose p99 - p1 is below this is not walking (counts): no error verdict.
pub const MIN_RANGE_COUNTS: f64 = 50.0;

/// Traffic-light level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Not enough to judge (no model, no phase yet).
    Unknown,
    Green,
    Amber,
    Red,
}

impl Level {
    pub fn color(self) -> egui::Color32 {
        match self {
            Level::Unknown => colors::UNKNOWN,
            Level::Green => colors::OK,
            Level::Amber => colors::WARN,
            Level::Red => colors::ALARM,
        }
    }
    pub fn word(self) -> &'static str {
        match self {
            Level::Unknown => "unknown",
            Level::Green => "good",
            Level::Amber => "doubtful",
            Level::Red => "poor",
        }
    }
}

/// The verdict of one leg.
#[derive(Debug, Clone, PartialEq)]
pub struct Quality {
    pub level: Level,
    pub reason: String,
    /// The newest `fit_nis` in the window, when the server sends one.
    pub nis: Option<f64>,
    /// Pooled NRMSE and RMSE (counts) of the immediate prediction, when forces are measured.
    pub nrmse: Option<f64>,
    pub rmse_counts: Option<f64>,
}

fn level_of(value: f64, green_max: f64, amber_max: f64) -> Level {
    if value <= green_max {
        Level::Green
    } else if value <= amber_max {
        Level::Amber
    } else {
        Level::Red
    }
}

/// p-th percentile (0..100) of `values`, nearest rank; reorders `values` (a selection, not
/// a full sort: this runs for every leg whenever the verdict is refreshed).
fn percentile(values: &mut [f64], p: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let rank = ((p / 100.0) * (values.len() - 1) as f64).round() as usize;
    let (_, value, _) = values.select_nth_unstable_by(rank.min(values.len() - 1), f64::total_cmp);
    *value
}

/// Pooled (RMSE counts, NRMSE) of the immediate prediction over `samples`, all sensors;
/// `None` without enough measured-and-predicted pairs or a flat measured window.
pub fn rolling_error(samples: &[&LegSample]) -> Option<(f64, f64)> {
    let mut measured = Vec::new();
    let mut sq = 0.0;
    for s in samples {
        for (m, p) in s.leg.force_counts.iter().zip(&s.leg.predicted_now) {
            if let (Some(m), Some(p)) = (m, p) {
                if m.is_finite() && p.mean.is_finite() {
                    sq += (m - p.mean) * (m - p.mean);
                    measured.push(*m);
                }
            }
        }
    }
    if measured.len() < MIN_SAMPLES {
        return None;
    }
    let rmse = (sq / measured.len() as f64).sqrt();
    let range = percentile(&mut measured, 99.0) - percentile(&mut measured, 1.0);
    (range >= MIN_RANGE_COUNTS).then(|| (rmse, rmse / range))
}

/// The verdict for one leg's ring at its newest sample; `has_model` from the server's hello.
pub fn leg_quality(ring: &Ring<LegSample>, has_model: bool) -> Quality {
    let unknown = |reason: &str| Quality {
        level: Level::Unknown,
        reason: reason.to_string(),
        nis: None,
        nrmse: None,
        rmse_counts: None,
    };
    if !has_model {
        return unknown("no model is live: train or activate one in Models");
    }
    let Some(newest) = ring.last() else {
        return unknown("no frames yet");
    };
    let since_ms = newest.t_ms - QUALITY_WINDOW_SECS * 1000.0;
    let window: Vec<&LegSample> = ring.iter().filter(|s| s.t_ms >= since_ms).collect();
    let phased = window.iter().filter(|s| s.leg.phase.is_some()).count();
    if phased < MIN_SAMPLES {
        return unknown(
            "no phase estimate yet: walk a few strides (the estimator locks on the limit cycle)",
        );
    }
    let nis = window
        .iter()
        .rev()
        .find_map(|s| s.leg.fit_nis)
        .map(f64::from)
        .filter(|n| n.is_finite());
    let error = rolling_error(&window);
    judge(nis, error)
}

/// Combines the two signals (see the module doc).
pub fn judge(nis: Option<f64>, error: Option<(f64, f64)>) -> Quality {
    let nis_level = nis.map(|n| level_of(n, NIS_GREEN_MAX, NIS_AMBER_MAX));
    let err_level = error.map(|(_, e)| level_of(e, NRMSE_GREEN_MAX, NRMSE_AMBER_MAX));
    let (rmse_counts, nrmse) = error.unzip();
    let level = nis_level
        .into_iter()
        .chain(err_level)
        .max()
        .unwrap_or(Level::Unknown);
    let figures = {
        let mut parts = Vec::new();
        if let Some(n) = nis {
            parts.push(format!("NIS {n:.1}"));
        }
        if let Some((rmse, e)) = error {
            parts.push(format!("NRMSE {e:.2}, RMSE {rmse:.0} counts"));
        }
        parts.join("; ")
    };
    let reason = match level {
        Level::Unknown => "no fit statistic and no measured forces to compare with".to_string(),
        Level::Green => format!("model fits ({figures})"),
        _ if nis_level == Some(level) => format!(
            "observations {} the model ({figures}): check the mount or the model's condition",
            if level == Level::Red { "far from" } else { "drifting from" }
        ),
        _ => format!(
            "predictions {} the measured forces ({figures}): the model may not fit this walking; train one for this condition",
            if level == Level::Red { "far from" } else { "off" }
        ),
    };
    Quality {
        level,
        reason,
        nis,
        nrmse,
        rmse_counts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_follow_the_stated_thresholds() {
        assert_eq!(judge(Some(1.0), None).level, Level::Green);
        assert_eq!(judge(Some(3.0), None).level, Level::Amber);
        let red = judge(Some(7.0), Some((80.0, 0.05)));
        assert_eq!(red.level, Level::Red);
        assert!(
            red.reason.contains("observations far from the model"),
            "{}",
            red.reason
        );
        let bad_fit = judge(Some(1.1), Some((650.0, 0.31)));
        assert_eq!(bad_fit.level, Level::Red);
        assert!(
            bad_fit
                .reason
                .contains("predictions far from the measured forces"),
            "{}",
            bad_fit.reason
        );
        assert!(
            bad_fit.reason.contains("RMSE 650 counts"),
            "{}",
            bad_fit.reason
        );
        assert_eq!(judge(None, Some((90.0, 0.2))).level, Level::Amber);
        assert_eq!(judge(None, None).level, Level::Unknown);
    }
}
