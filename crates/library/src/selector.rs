//! The expert selector: windowed predictive log-likelihood per expert, softmax weights, and a
//! hysteresis rule for the active expert.
//!
//! - Score of expert `k` at sample `t`: the mean of its per-sample prior predictive
//!   log-likelihoods ([`crate::predictive::log_predictive`]) over the last
//!   `window_strides` strides (samples where it had no phase are skipped), times
//!   `independent_samples_per_stride * window_strides`. Consecutive samples at 100 Hz are
//!   strongly correlated, so summing every sample's log-likelihood would overstate the
//!   evidence; the score instead counts the window as that many independent looks (a tempered
//!   likelihood). Units: nats.
//! - Weights: `softmax(score)` over the experts (the posterior over experts under a flat
//!   prior, given the tempered evidence).
//! - Hysteresis: until the first full window the active expert is simply the best score
//!   (acquisition). After that, a challenger replaces the active expert only when its score
//!   exceeds the active one's by `switch_margin_nats` on every sample for `hold_strides`
//!   strides in a row.
//! - Re-arming: an inactive expert that has trailed the active one by more than the margin
//!   for `rearm_strides` strides is restarted (its estimator reset to the prior; its tracker
//!   locks again from the next observations). An expert's own phase tracker can lose lock while it
//!   watches a condition it does not model; without this it may never lock again when its
//!   condition returns.
//! - Robustness: a sample whose Mahalanobis distance exceeds `outlier_sd` per DOF counts as
//!   an outlier (its log-likelihood is capped), so an expert whose phase estimate is briefly
//!   wrong loses a bounded amount of evidence.

use serde::{Deserialize, Serialize};

/// How the library forms its output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SelectionMode {
    /// The active expert's estimate, unchanged.
    #[default]
    Switch,
    /// Moment-matched mixture of every expert's estimate with the softmax weights.
    Blend,
}

/// Settings of the selector (stored in the library file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SelectorConfig {
    pub mode: SelectionMode,
    /// Length of the likelihood window, in mean strides of the experts.
    pub window_strides: f64,
    /// Number of effectively independent samples per stride (tempering of the evidence).
    pub independent_samples_per_stride: f64,
    /// Score lead (nats) a challenger needs over the active expert.
    pub switch_margin_nats: f64,
    /// How long (strides) the lead must hold before the switch.
    pub hold_strides: f64,
    /// Mahalanobis distance (in sd per observed DOF) beyond which a sample is an outlier
    /// whose log-likelihood is held at the value there ([`crate::predictive::log_predictive`]).
    pub outlier_sd: f64,
    /// An inactive expert that has trailed the active one by more than the margin for this
    /// many strides is restarted from its prior, so that an expert whose phase tracking was
    /// lost on another condition can lock again.
    pub rearm_strides: f64,
}

impl Default for SelectorConfig {
    fn default() -> Self {
        SelectorConfig {
            mode: SelectionMode::Switch,
            window_strides: 1.5,
            independent_samples_per_stride: 10.0,
            switch_margin_nats: 3.0,
            hold_strides: 0.3,
            outlier_sd: 3.0,
            rearm_strides: 2.0,
        }
    }
}

impl SelectorConfig {
    /// Checks the ranges; the error says which field is wrong.
    pub fn check(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("selector.{name} must be > 0, got {v}"))
            }
        };
        pos("window_strides", self.window_strides)?;
        pos(
            "independent_samples_per_stride",
            self.independent_samples_per_stride,
        )?;
        pos("outlier_sd", self.outlier_sd)?;
        pos("rearm_strides", self.rearm_strides)?;
        if !(self.switch_margin_nats >= 0.0 && self.switch_margin_nats.is_finite()) {
            return Err(format!(
                "selector.switch_margin_nats must be >= 0, got {}",
                self.switch_margin_nats
            ));
        }
        if !(self.hold_strides >= 0.0 && self.hold_strides.is_finite()) {
            return Err(format!(
                "selector.hold_strides must be >= 0, got {}",
                self.hold_strides
            ));
        }
        Ok(())
    }
}

/// Running mean of the last `len` finite values (NaN = missing sample).
#[derive(Debug, Clone)]
pub struct Window {
    buf: Vec<f64>,
    next: usize,
    filled: usize,
    sum: f64,
    finite: usize,
    pushes: u64,
}

impl Window {
    pub fn new(len: usize) -> Self {
        Window {
            buf: vec![f64::NAN; len.max(1)],
            next: 0,
            filled: 0,
            sum: 0.0,
            finite: 0,
            pushes: 0,
        }
    }

    pub fn push(&mut self, v: f64) {
        let old = self.buf[self.next];
        if old.is_finite() {
            self.sum -= old;
            self.finite -= 1;
        }
        self.buf[self.next] = v;
        if v.is_finite() {
            self.sum += v;
            self.finite += 1;
        }
        self.next = (self.next + 1) % self.buf.len();
        self.filled = (self.filled + 1).min(self.buf.len());
        self.pushes += 1;
        // re-sum once per lap so rounding from add/subtract cannot accumulate
        if self.next == 0 {
            self.sum = self.buf.iter().filter(|x| x.is_finite()).sum();
        }
    }

    /// Mean of the finite values in the window; NaN if none.
    pub fn mean(&self) -> f64 {
        if self.finite == 0 {
            f64::NAN
        } else {
            self.sum / self.finite as f64
        }
    }

    pub fn is_full(&self) -> bool {
        self.filled == self.buf.len()
    }

    pub fn reset(&mut self) {
        *self = Window::new(self.buf.len());
    }
}

/// Softmax of scores (NaN or -inf = weight 0); uniform if no score is finite.
pub fn softmax(scores: &[f64]) -> Vec<f64> {
    let max = scores
        .iter()
        .copied()
        .filter(|s| s.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        let n = scores.len().max(1) as f64;
        return scores.iter().map(|_| 1.0 / n).collect();
    }
    let e: Vec<f64> = scores
        .iter()
        .map(|&s| if s.is_finite() { (s - max).exp() } else { 0.0 })
        .collect();
    let z: f64 = e.iter().sum();
    e.into_iter().map(|x| x / z).collect()
}

/// The hysteresis state machine over expert indices.
#[derive(Debug, Clone)]
pub struct Hysteresis {
    pub active: usize,
    acquired: bool,
    challenger: Option<(usize, usize)>,
    margin_nats: f64,
    hold_samples: usize,
}

impl Hysteresis {
    pub fn new(margin_nats: f64, hold_samples: usize) -> Self {
        Hysteresis {
            active: 0,
            acquired: false,
            challenger: None,
            margin_nats,
            hold_samples,
        }
    }

    /// One sample of scores; `window_full` ends the acquisition. Returns the active index.
    pub fn step(&mut self, scores: &[f64], window_full: bool) -> usize {
        let best = scores
            .iter()
            .enumerate()
            .filter(|(_, s)| s.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i);
        let Some(best) = best else { return self.active };
        if !self.acquired {
            self.active = best;
            self.acquired = window_full;
            return self.active;
        }
        let cur = scores.get(self.active).copied().unwrap_or(f64::NAN);
        let leads =
            best != self.active && (!cur.is_finite() || scores[best] - cur > self.margin_nats);
        if !leads {
            self.challenger = None;
            return self.active;
        }
        let count = match self.challenger {
            Some((c, n)) if c == best => n + 1,
            _ => 1,
        };
        if count >= self.hold_samples.max(1) {
            self.active = best;
            self.challenger = None;
        } else {
            self.challenger = Some((best, count));
        }
        self.active
    }

    pub fn reset(&mut self) {
        self.active = 0;
        self.acquired = false;
        self.challenger = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_mean_skips_missing_and_forgets_old_values() {
        let mut w = Window::new(3);
        w.push(1.0);
        w.push(f64::NAN);
        assert_eq!(w.mean(), 1.0);
        w.push(3.0);
        assert!(w.is_full());
        assert_eq!(w.mean(), 2.0);
        w.push(5.0); // drops 1.0
        assert_eq!(w.mean(), 4.0);
    }

    #[test]
    fn softmax_sums_to_one_and_ignores_nan() {
        let w = softmax(&[0.0, f64::NAN, 2.0_f64.ln()]);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(w[1], 0.0);
        assert!((w[2] / w[0] - 2.0).abs() < 1e-12);
        let u = softmax(&[f64::NAN, f64::NAN]);
        assert_eq!(u, vec![0.5, 0.5]);
    }

    #[test]
    fn hysteresis_needs_margin_for_hold_samples() {
        let mut h = Hysteresis::new(1.0, 3);
        assert_eq!(h.step(&[0.0, -5.0], true), 0);
        // small lead: never switches
        for _ in 0..10 {
            assert_eq!(h.step(&[0.0, 0.5], true), 0);
        }
        // large lead, interrupted before the hold is over: stays
        h.step(&[0.0, 2.0], true);
        h.step(&[0.0, 2.0], true);
        assert_eq!(h.step(&[0.0, 0.2], true), 0);
        // sustained: switches on the third sample
        assert_eq!(h.step(&[0.0, 2.0], true), 0);
        assert_eq!(h.step(&[0.0, 2.0], true), 0);
        assert_eq!(h.step(&[0.0, 2.0], true), 1);
    }
}
