//! [`LibraryEstimator`]: every expert's estimator on the same observed stream, a selector
//! scoring how well each explains the recent observed channels, and one output.
//!
//! Per sample (observed DOFs in the experts' shared `observed_names` order):
//! 1. each expert's estimator steps (its own phase estimate `z_k`);
//! 2. each expert's prior predictive log-likelihood of the observed sample at `z_k`
//!    ([`crate::predictive`]) enters its window; scores, softmax weights and the hysteretic
//!    active expert follow ([`crate::selector`]);
//! 3. output: the active expert's estimate (`switch`), or the moment-matched mixture
//!    `mean = sum w_k m_k`, `var = sum w_k (sd_k^2 + m_k^2) - mean^2` (`blend`), with phase,
//!    phase rate and the heel-strike flag of the active expert.
//!
//! A library of one expert returns that expert's estimate unchanged (same numbers as the
//! single model's estimator).

use gaitcast_method::{ConditionReadout, Estimator, Gaussian, Model, PhaseMethod, StepEstimate};

use crate::library::ModelLibrary;
use crate::predictive::{log_predictive, PredictiveScratch};
use crate::selector::{softmax, Hysteresis, SelectionMode, SelectorConfig, Window};
use crate::LibraryError;

struct ExpertRun {
    condition: String,
    model: Model,
    est: Box<dyn Estimator>,
    window: Window,
    scratch: PredictiveScratch,
    last: StepEstimate,
    /// Consecutive samples this expert trailed the active one by more than the margin.
    trailing_samples: usize,
}

/// The live estimator of a [`ModelLibrary`] (implements [`Estimator`]).
pub struct LibraryEstimator {
    experts: Vec<ExpertRun>,
    cfg: SelectorConfig,
    hysteresis: Hysteresis,
    scores: Vec<f64>,
    weights: Vec<f64>,
    /// Samples per window, for reporting.
    window_samples: usize,
    rearm_samples: usize,
    /// Number of expert restarts so far (re-arming).
    rearms: u64,
}

/// Mean stride (s) over the experts' training rates.
fn mean_stride_secs(lib: &ModelLibrary) -> f64 {
    let strides: Vec<f64> = lib
        .experts
        .iter()
        .map(|e| e.model.rate_mean_hz)
        .filter(|r| *r > 0.0 && r.is_finite())
        .map(|r| 1.0 / r)
        .collect();
    if strides.is_empty() {
        1.1
    } else {
        strides.iter().sum::<f64>() / strides.len() as f64
    }
}

impl LibraryEstimator {
    /// Builds an estimator of every expert with `method` and `horizon_ms`.
    pub fn new(
        lib: &ModelLibrary,
        method: PhaseMethod,
        horizon_ms: f64,
    ) -> Result<LibraryEstimator, LibraryError> {
        let first = lib
            .experts
            .first()
            .ok_or_else(|| LibraryError::Inconsistent("no experts".into()))?;
        let rate_hz = first.model.sample_rate_hz;
        let stride_samples = mean_stride_secs(lib) * rate_hz;
        let window_samples = (lib.selector.window_strides * stride_samples)
            .round()
            .max(1.0) as usize;
        let hold_samples = (lib.selector.hold_strides * stride_samples)
            .round()
            .max(1.0) as usize;
        let mut experts = Vec::with_capacity(lib.experts.len());
        for e in &lib.experts {
            let est =
                e.model
                    .estimator(method, horizon_ms)
                    .map_err(|source| LibraryError::Expert {
                        condition: e.condition.clone(),
                        source,
                    })?;
            experts.push(ExpertRun {
                condition: e.condition.clone(),
                scratch: PredictiveScratch::new(&e.model),
                model: e.model.clone(),
                est,
                window: Window::new(window_samples),
                last: StepEstimate::default(),
                trailing_samples: 0,
            });
        }
        let n = experts.len();
        Ok(LibraryEstimator {
            experts,
            cfg: lib.selector.clone(),
            hysteresis: Hysteresis::new(lib.selector.switch_margin_nats, hold_samples),
            scores: vec![f64::NAN; n],
            weights: vec![1.0 / n as f64; n],
            window_samples,
            rearm_samples: (lib.selector.rearm_strides * stride_samples)
                .round()
                .max(1.0) as usize,
            rearms: 0,
        })
    }

    /// The recognised condition (the active expert's label).
    pub fn active_condition(&self) -> &str {
        self.experts
            .get(self.hysteresis.active)
            .map(|e| e.condition.as_str())
            .unwrap_or("")
    }

    /// Index of the active expert (library order).
    pub fn active_index(&self) -> usize {
        self.hysteresis.active
    }

    /// Each expert's softmax weight, in library order.
    pub fn weights(&self) -> Vec<(String, f64)> {
        self.experts
            .iter()
            .zip(&self.weights)
            .map(|(e, w)| (e.condition.clone(), *w))
            .collect()
    }

    /// Each expert's current tempered window score (nats), in library order.
    pub fn scores(&self) -> Vec<(String, f64)> {
        self.experts
            .iter()
            .zip(&self.scores)
            .map(|(e, s)| (e.condition.clone(), *s))
            .collect()
    }

    /// The last estimate of expert `i` (library order): what an oracle that knows the
    /// condition would output.
    pub fn expert_estimate(&self, i: usize) -> Option<&StepEstimate> {
        self.experts.get(i).map(|e| &e.last)
    }

    pub fn n_experts(&self) -> usize {
        self.experts.len()
    }

    /// Likelihood window length (samples).
    pub fn window_samples(&self) -> usize {
        self.window_samples
    }

    fn update_selection(&mut self, observed: &[f64]) {
        let tempering = self.cfg.independent_samples_per_stride * self.cfg.window_strides;
        let mut full = true;
        for (k, e) in self.experts.iter_mut().enumerate() {
            let ll = log_predictive(
                &e.model,
                e.last.phase,
                observed,
                self.cfg.outlier_sd,
                &mut e.scratch,
            )
            .unwrap_or(f64::NAN);
            e.window.push(ll);
            full &= e.window.is_full();
            self.scores[k] = tempering * e.window.mean();
        }
        self.weights = softmax(&self.scores);
        let active = self.hysteresis.step(&self.scores, full);
        self.rearm(active);
    }

    /// Restarts inactive experts that have trailed for `rearm_samples` (see
    /// [`crate::selector`]); a restarted expert's phase tracker locks again from the next
    /// observations.
    fn rearm(&mut self, active: usize) {
        let lead = self.scores[active];
        let margin = self.cfg.switch_margin_nats;
        for (k, e) in self.experts.iter_mut().enumerate() {
            if k == active {
                e.trailing_samples = 0;
                continue;
            }
            let s = self.scores[k];
            let trails = !s.is_finite() || (lead.is_finite() && s < lead - margin);
            e.trailing_samples = if trails { e.trailing_samples + 1 } else { 0 };
            if e.trailing_samples >= self.rearm_samples {
                e.est.reset();
                e.trailing_samples = 0;
                self.rearms += 1;
            }
        }
    }

    /// How many times an inactive expert was restarted.
    pub fn rearms(&self) -> u64 {
        self.rearms
    }

    fn blend(&self) -> StepEstimate {
        let active = &self.experts[self.hysteresis.active].last;
        let mix = |pick: &dyn Fn(&StepEstimate) -> &Vec<Gaussian>| -> Vec<Gaussian> {
            let nc = pick(active).len();
            (0..nc)
                .map(|c| {
                    let (mut m1, mut m2, mut wsum) = (0.0, 0.0, 0.0);
                    for (e, &w) in self.experts.iter().zip(&self.weights) {
                        let Some(g) = pick(&e.last).get(c) else {
                            continue;
                        };
                        if w > 0.0 && g.mean.is_finite() && g.sd.is_finite() {
                            m1 += w * g.mean;
                            m2 += w * (g.sd * g.sd + g.mean * g.mean);
                            wsum += w;
                        }
                    }
                    if wsum <= 0.0 {
                        return pick(active)[c];
                    }
                    let mean = m1 / wsum;
                    Gaussian {
                        mean,
                        sd: (m2 / wsum - mean * mean).max(0.0).sqrt(),
                    }
                })
                .collect()
        };
        StepEstimate {
            phase: active.phase,
            phase_rate_hz: active.phase_rate_hz,
            heel_strike: active.heel_strike,
            now: mix(&|s: &StepEstimate| &s.now),
            ahead: mix(&|s: &StepEstimate| &s.ahead),
            // the fit of the active expert (the one whose phase is reported)
            fit_nis: active.fit_nis,
        }
    }
}

impl Estimator for LibraryEstimator {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        for e in &mut self.experts {
            e.last = e.est.step(observed);
        }
        if self.experts.len() == 1 {
            return self.experts[0].last.clone();
        }
        self.update_selection(observed);
        match self.cfg.mode {
            SelectionMode::Switch => self.experts[self.hysteresis.active].last.clone(),
            SelectionMode::Blend => self.blend(),
        }
    }

    fn reset(&mut self) {
        for e in &mut self.experts {
            e.est.reset();
            e.window.reset();
            e.last = StepEstimate::default();
            e.trailing_samples = 0;
        }
        self.hysteresis.reset();
        let n = self.experts.len();
        self.scores = vec![f64::NAN; n];
        self.weights = vec![1.0 / n as f64; n];
    }

    fn condition(&self) -> Option<ConditionReadout> {
        Some(ConditionReadout {
            condition: self.active_condition().to_string(),
            weights: self.weights(),
        })
    }
}
