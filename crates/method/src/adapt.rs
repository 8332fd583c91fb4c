//! Online adaptation of the weight prior to the person wearing the shoes (a mode of its own,
//! not the default): after each completed step the prior learns from the measured forces.
//!
//! Per leg, every sample's estimated phase (the running estimator's own phase), observed
//! values and measured controlled values are buffered. When the estimated phase wraps
//! (`> 0.8` then `< 0.2`), the buffered step is fitted on the model's basis per DOF with the
//! training ridge ([`crate::basis::Basis::fit`], as training fits its steps), giving the
//! step's weight vector `w` (length `n = D x B`, observed DOFs first). A step is used only if
//! its phases cover all ten tenths of the cycle and every DOF has at least
//! [`MIN_STEP_SAMPLES`] finite samples (else it is dropped: a partial step cannot be fitted).
//! The prior (mean `mu`, covariance `Sigma`) is then updated by the exponentially weighted
//! recursion of the mean and covariance (Finch 2009, "Incremental calculation of weighted
//! mean and variance", sections 4-5; West 1979):
//!
//! `d = w - mu`, `mu <- mu + alpha d`, `Sigma <- (1 - alpha) (Sigma + alpha d d^T)`,
//!
//! with `alpha_k = max(1 / (n0 + k), alpha_min)` for the `k`-th used step. With
//! `alpha = 1 / (n0 + k)` the mean is the conjugate Gaussian posterior mean with the training
//! prior counted as `n0` pseudo-steps (Murphy 2007, "Conjugate Bayesian analysis of the
//! Gaussian distribution", eq. 251, `mu_n = (kappa0 mu0 + n xbar) / (kappa0 + n)`); the floor
//! `alpha_min` turns it into exponential forgetting with a memory of about `1 / alpha_min`
//! steps, so the prior can follow slow changes (shoes, fatigue). The covariance update is
//! optional ([`AdaptConfig::adapt_cov`]); it keeps `Sigma` positive definite for
//! `alpha < 1`.
//!
//! The estimator takes the new prior at once ([`crate::Estimator::adapt_prior`]): its belief's
//! weight mean moves by the change of the prior mean (the deviation the observations caused is
//! kept) and its carry-over relaxation then pulls toward the new prior.
//!
//! Evaluation ([`evaluate_adaptation`]): on each test trial the adapter may read the measured
//! forces of the first [`AdaptEval::adapt_steps`] steps only (before that force heel strike);
//! then it is frozen, and both the adapted and the plain estimator are scored on the rest of
//! the trial (from that heel strike to the last), the same samples for both.
//!
//! A leg with fewer than `adapt_steps + 2` force heel strikes ([`AdaptEval::min_heel_strikes`]:
//! the adaptation steps plus one complete scored step) cannot be scored under this protocol.
//! It is skipped and listed with the reason ([`SkippedLeg`]), in the test legs and in the
//! held-out legs of the inner folds alike; the step count stays the protocol's constant (it is
//! not lowered per leg nor chosen from the test legs). When no inner fold or no test leg is
//! scorable, [`evaluate_adaptation_mode`] reports the adaptation as not scorable instead of
//! failing.

use serde::{Deserialize, Serialize};

use crate::basis::Basis;
use crate::estimator::{Estimator, PhaseMethod, StepEstimate};
use crate::evaluate::{prepare_eval_trials, score_traces_after, MethodResult, PhaseCoherence};
use crate::model::trial_heel_strikes;
use crate::prior::Prior;
use crate::select::grouped_folds;
use crate::{train, MethodError, Model, TrainConfig, Trial};

/// Fewest finite samples per DOF for a buffered step to be fitted.
pub const MIN_STEP_SAMPLES: usize = 30;

/// Settings of the prior adaptation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdaptConfig {
    /// `n0`: the training prior counts as this many steps of the person.
    pub prior_steps: f64,
    /// `alpha_min`: the smallest weight of a new step (forgetting floor).
    pub min_alpha: f64,
    /// Update the covariance too (else only the mean).
    pub adapt_cov: bool,
}

impl Default for AdaptConfig {
    fn default() -> Self {
        AdaptConfig {
            prior_steps: 5.0,
            min_alpha: 0.05,
            adapt_cov: false,
        }
    }
}

impl AdaptConfig {
    pub fn label(&self) -> String {
        format!(
            "prior_steps={} min_alpha={} adapt_cov={}",
            self.prior_steps, self.min_alpha, self.adapt_cov
        )
    }
}

/// The per-leg prior adapter (see the module doc).
#[derive(Debug, Clone)]
pub struct PriorAdapter {
    cfg: AdaptConfig,
    basis: Basis,
    ridge: f64,
    prior: Prior,
    steps_used: usize,
    last_phase: f64,
    phases: Vec<f64>,
    /// `[dof][sample]` of the current step, observed DOFs then controlled.
    values: Vec<Vec<f64>>,
    diff: Vec<f64>,
}

impl PriorAdapter {
    pub fn new(model: &Model, cfg: AdaptConfig) -> Self {
        let d = model.observed_names.len() + model.controlled_names.len();
        PriorAdapter {
            cfg,
            basis: model.basis,
            ridge: model.config.ridge,
            prior: model.prior.clone(),
            steps_used: 0,
            last_phase: f64::NAN,
            phases: Vec::new(),
            values: vec![Vec::new(); d],
            diff: Vec::new(),
        }
    }

    /// The current (adapted) prior.
    pub fn prior(&self) -> &Prior {
        &self.prior
    }

    /// Steps that have updated the prior.
    pub fn steps_used(&self) -> usize {
        self.steps_used
    }

    /// Adds one sample: the estimator's phase, the observed values (model order) and the
    /// measured controlled values (model order; NaN = not measured). Returns the new prior
    /// when this sample completed a usable step.
    pub fn push(&mut self, phase: f64, observed: &[f64], measured: &[f64]) -> Option<&Prior> {
        if !phase.is_finite() {
            return None;
        }
        let wrapped = self.last_phase > 0.8 && phase < 0.2;
        self.last_phase = phase;
        let mut updated = false;
        if wrapped {
            updated = self.finish_step();
            self.phases.clear();
            self.values.iter_mut().for_each(Vec::clear);
        }
        self.phases.push(phase);
        let n_obs = observed.len();
        for (d, col) in self.values.iter_mut().enumerate() {
            let v = if d < n_obs {
                observed[d]
            } else {
                measured.get(d - n_obs).copied().unwrap_or(f64::NAN)
            };
            col.push(v);
        }
        updated.then_some(&self.prior)
    }

    /// Fits the buffered step and updates the prior; false if the step is not usable.
    fn finish_step(&mut self) -> bool {
        let mut tenths = [false; 10];
        for &p in &self.phases {
            tenths[((p * 10.0) as usize).min(9)] = true;
        }
        if !tenths.iter().all(|&t| t) {
            return false;
        }
        let b = self.basis.len();
        let n = self.prior.dim();
        if n != b * self.values.len() {
            return false;
        }
        let mut w = Vec::with_capacity(n);
        for y in &self.values {
            if y.iter().filter(|v| v.is_finite()).count() < MIN_STEP_SAMPLES {
                return false;
            }
            match self.basis.fit(&self.phases, y, self.ridge) {
                Some(wd) if wd.iter().all(|x| x.is_finite()) => w.extend(wd),
                _ => return false,
            }
        }
        self.steps_used += 1;
        let alpha = (1.0 / (self.cfg.prior_steps.max(0.0) + self.steps_used as f64))
            .max(self.cfg.min_alpha)
            .clamp(0.0, 1.0);
        self.diff.clear();
        self.diff
            .extend(w.iter().zip(&self.prior.mean).map(|(wi, mi)| wi - mi));
        for (m, d) in self.prior.mean.iter_mut().zip(&self.diff) {
            *m += alpha * d;
        }
        if self.cfg.adapt_cov && alpha < 1.0 {
            for i in 0..n {
                let di = self.diff[i];
                let row = &mut self.prior.cov[i * n..(i + 1) * n];
                for (c, &dj) in row.iter_mut().zip(&self.diff) {
                    *c = (1.0 - alpha) * (*c + alpha * di * dj);
                }
            }
        }
        self.prior.n_steps += 1;
        true
    }
}

/// A live estimator whose prior adapts to the person after each completed step.
pub struct AdaptiveEstimator {
    inner: Box<dyn Estimator>,
    adapter: PriorAdapter,
    frozen: bool,
}

impl AdaptiveEstimator {
    /// `method` must support [`Estimator::adapt_prior`] (the joint `cip` and `bip` do).
    pub fn new(
        model: &Model,
        method: PhaseMethod,
        horizon_ms: f64,
        cfg: AdaptConfig,
    ) -> Result<Self, MethodError> {
        let mut inner = model.estimator(method, horizon_ms)?;
        if !inner.adapt_prior(&model.prior) {
            return Err(MethodError::BadConfig(format!(
                "method {method} cannot adapt its prior (the joint cip and bip can)"
            )));
        }
        Ok(AdaptiveEstimator {
            inner,
            adapter: PriorAdapter::new(model, cfg),
            frozen: false,
        })
    }

    /// One sample: the estimate from the observed values, then (unless frozen) the
    /// measured controlled values of this sample are buffered for the prior update.
    pub fn step(&mut self, observed: &[f64], measured: Option<&[f64]>) -> StepEstimate {
        let e = self.inner.step(observed);
        if let (Some(m), false) = (measured, self.frozen) {
            if let Some(p) = self.adapter.push(e.phase, observed, m) {
                self.inner.adapt_prior(p);
            }
        }
        e
    }

    /// Stops adapting (the prior keeps its last value).
    pub fn freeze(&mut self) {
        self.frozen = true;
    }

    pub fn steps_used(&self) -> usize {
        self.adapter.steps_used()
    }
}

/// The evaluation protocol of the adaptation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdaptEval {
    /// The adapter reads the measured forces of this many first steps of each test trial
    /// (force heel strikes 0..=adapt_steps); both estimators are scored after them. A
    /// protocol constant (`gaitcast eval --adapt-steps`), never chosen from the test legs.
    pub adapt_steps: usize,
    pub method: PhaseMethod,
    pub horizon_ms: f64,
}

impl Default for AdaptEval {
    fn default() -> Self {
        AdaptEval {
            adapt_steps: 5,
            method: PhaseMethod::Cip,
            horizon_ms: 100.0,
        }
    }
}

impl AdaptEval {
    /// Fewest force heel strikes a leg needs to be scored: `adapt_steps` complete steps to
    /// adapt on (heel strikes `0..=adapt_steps`), then one more complete step to score.
    pub fn min_heel_strikes(&self) -> usize {
        self.adapt_steps + 2
    }
}

/// A leg the adaptation did not score, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedLeg {
    /// The trial (leg) name.
    pub leg: String,
    /// Force heel strikes found in it (0 when they could not be found).
    pub heel_strikes: usize,
    pub reason: String,
}

/// Splits prepared trials into the indices of those the protocol can score (at least
/// [`AdaptEval::min_heel_strikes`] force heel strikes) and the skipped ones with the reason.
pub fn scorable_legs(
    trials: &[Trial],
    ev: &AdaptEval,
    cfg: &TrainConfig,
) -> (Vec<usize>, Vec<SkippedLeg>) {
    let need = ev.min_heel_strikes();
    let (mut kept, mut skipped) = (Vec::new(), Vec::new());
    for (i, t) in trials.iter().enumerate() {
        match trial_heel_strikes(t, &cfg.segmentation) {
            Ok(hs) if hs.len() >= need => kept.push(i),
            Ok(hs) => skipped.push(SkippedLeg {
                leg: t.name.clone(),
                heel_strikes: hs.len(),
                reason: format!(
                    "{} force heel strikes, fewer than the {need} needed to adapt on {} steps and score one more",
                    hs.len(),
                    ev.adapt_steps
                ),
            }),
            Err(e) => skipped.push(SkippedLeg {
                leg: t.name.clone(),
                heel_strikes: 0,
                reason: format!("its heel strikes could not be found: {e}"),
            }),
        }
    }
    (kept, skipped)
}

/// Runs `method` over a prepared trial, adapting (with `adapt`) on the samples before the
/// `ev.adapt_steps`-th force heel strike, or plain when `adapt` is `None`.
fn run_adaptive_trial(
    model: &Model,
    trial: &Trial,
    adapt: Option<AdaptConfig>,
    ev: &AdaptEval,
    cfg: &TrainConfig,
) -> Result<(crate::evaluate::Trace, usize), MethodError> {
    let (mut tr, _) = crate::evaluate::run_trial(model, ev.method, ev.horizon_ms, trial)?;
    let hs = trial_heel_strikes(trial, &cfg.segmentation)?;
    tr.heel_strikes.clone_from(&hs);
    let Some(acfg) = adapt else {
        return Ok((tr, 0));
    };
    let stop = hs.get(ev.adapt_steps).copied().unwrap_or(0);
    let mut est = AdaptiveEstimator::new(model, ev.method, ev.horizon_ms, acfg)?;
    let (mut obs, mut meas) = (
        vec![0.0; trial.observed.len()],
        vec![0.0; trial.controlled.len()],
    );
    for k in 0..trial.len() {
        for (o, c) in obs.iter_mut().zip(&trial.observed) {
            *o = c.values[k];
        }
        for (o, c) in meas.iter_mut().zip(&trial.controlled) {
            *o = c.values[k];
        }
        if k == stop {
            est.freeze();
        }
        let e = est.step(&obs, Some(&meas));
        tr.phase[k] = e.phase;
        for c in 0..tr.now.len() {
            tr.now[c][k] = e.now[c];
            tr.ahead[c][k] = e.ahead[c];
        }
    }
    tr.method = format!("{}-adapt", ev.method);
    Ok((tr, est.steps_used()))
}

/// One adapted-vs-plain comparison on the same scored samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptComparison {
    pub config: Option<AdaptConfig>,
    pub protocol: AdaptEval,
    pub plain: MethodResult,
    pub adapted: MethodResult,
    pub plain_phase: PhaseCoherence,
    pub adapted_phase: PhaseCoherence,
    /// Test legs scored (those with at least [`AdaptEval::min_heel_strikes`] heel strikes).
    pub legs_scored: usize,
    /// Test legs left out of both scores, with the reason.
    pub legs_skipped: Vec<SkippedLeg>,
    /// Mean number of steps per scored leg that updated the prior.
    pub mean_steps_used: f64,
}

/// Scores `adapt` against the plain estimator on the scorable prepared legs `kept` (a
/// caller's [`scorable_legs`]) with a trained model.
fn compare(
    model: &Model,
    kept: &[Trial],
    skipped: &[SkippedLeg],
    adapt: Option<AdaptConfig>,
    ev: &AdaptEval,
    cfg: &TrainConfig,
) -> Result<AdaptComparison, MethodError> {
    if kept.is_empty() {
        return Err(not_scorable_error(ev));
    }
    let (mut plain, mut adapted, mut used) = (Vec::new(), Vec::new(), 0usize);
    for t in kept {
        plain.push(run_adaptive_trial(model, t, None, ev, cfg)?.0);
        let (tr, u) = run_adaptive_trial(model, t, adapt, ev, cfg)?;
        adapted.push(tr);
        used += u;
    }
    let names = &model.controlled_names;
    let (p, pp) = score_traces_after(kept, &plain, names, cfg, ev.adapt_steps)?;
    let (a, ap) = score_traces_after(kept, &adapted, names, cfg, ev.adapt_steps)?;
    Ok(AdaptComparison {
        config: adapt,
        protocol: *ev,
        plain: p,
        adapted: a,
        plain_phase: pp,
        adapted_phase: ap,
        legs_scored: kept.len(),
        legs_skipped: skipped.to_vec(),
        mean_steps_used: used as f64 / kept.len() as f64,
    })
}

fn not_scorable_error(ev: &AdaptEval) -> MethodError {
    MethodError::BadConfig(no_test_leg_message(ev))
}

fn no_test_leg_message(ev: &AdaptEval) -> String {
    format!(
        "no test leg has the {} force heel strikes needed to adapt on {} steps and score one more",
        ev.min_heel_strikes(),
        ev.adapt_steps
    )
}

/// The scorable legs of prepared `test` (cloned) and the skipped ones.
fn split_scorable(
    test: &[Trial],
    ev: &AdaptEval,
    cfg: &TrainConfig,
) -> (Vec<Trial>, Vec<SkippedLeg>) {
    let (idx, skipped) = scorable_legs(test, ev, cfg);
    (idx.iter().map(|&i| test[i].clone()).collect(), skipped)
}

/// Trains on `train` and compares the adapted with the plain estimator on the scorable legs
/// of `test` (module doc); the others are listed in `legs_skipped`. `adapt = None` compares
/// the plain estimator with itself (adaptation off). An error when no leg is scorable.
pub fn evaluate_adaptation(
    train_trials: &[Trial],
    test: &[Trial],
    cfg: &TrainConfig,
    adapt: Option<AdaptConfig>,
    ev: &AdaptEval,
) -> Result<AdaptComparison, MethodError> {
    let test_t = prepare_eval_trials(test, cfg)?;
    let (kept, skipped) = split_scorable(&test_t, ev, cfg);
    if kept.is_empty() {
        return Err(not_scorable_error(ev));
    }
    let train_t = prepare_eval_trials(train_trials, cfg)?;
    let model = train(&train_t, cfg)?;
    compare(&model, &kept, &skipped, adapt, ev, cfg)
}

/// The candidate adaptation settings searched by [`select_adaptation`]: `n0` in
/// {0.3, 1, 3, 10, 30} x covariance update on / off. (0.3 was added in session 9 because the
/// inner cross-validation chose the grid's smallest weight, 1, on three of four splits of the
/// 2-step protocol; with `n0 = 0.3` the first used step moves the mean by `alpha = 0.77`.)
pub fn default_adapt_grid() -> Vec<AdaptConfig> {
    let mut out = Vec::new();
    for adapt_cov in [false, true] {
        for prior_steps in [0.3, 1.0, 3.0, 10.0, 30.0] {
            out.push(AdaptConfig {
                prior_steps,
                adapt_cov,
                ..AdaptConfig::default()
            });
        }
    }
    out
}

/// One row of the adaptation selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptSelectionRow {
    /// `off` or [`AdaptConfig::label`].
    pub setting: String,
    /// Mean over scored folds of (NRMSE now + NRMSE ahead) / 2 after the adaptation steps
    /// (NaN, `null` in JSON, when no fold scored it).
    pub inner_score: f64,
    pub inner_coverage: f64,
}

/// An inner fold the adaptation selection could not score.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedFold {
    /// The fold's groups (see [`crate::select::grouped_folds`]).
    pub groups: Vec<String>,
    /// Its held-out legs, none of them scorable.
    pub legs: Vec<SkippedLeg>,
}

/// What the adaptation selection chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptSelection {
    /// `None`: adaptation off, because no candidate beat the plain estimator in the inner
    /// folds or because no fold could be scored (`folds_scored == 0`).
    pub chosen: Option<AdaptConfig>,
    pub rows: Vec<AdaptSelectionRow>,
    pub folds: usize,
    /// Folds with at least one scorable held-out leg (only those legs are scored).
    pub folds_scored: usize,
    /// Folds without a scorable held-out leg (no model is trained for them).
    pub folds_skipped: Vec<SkippedFold>,
    /// Held-out legs scored and skipped over all folds.
    pub legs_scored: usize,
    pub legs_skipped: usize,
}

impl AdaptSelection {
    /// Whether any inner fold was scored (else the choice is no choice).
    pub fn scorable(&self) -> bool {
        self.folds_scored > 0
    }
}

/// Chooses the adaptation setting (or none) by grouped cross-validation inside `trials`
/// with the protocol `ev` (groups as [`crate::select`]); every fold with a scorable
/// held-out leg trains one model with `cfg`, on which every candidate and the plain
/// estimator are scored on the same held-out samples of its scorable legs. Folds without a
/// scorable leg are skipped and listed; when none is left the selection is returned with
/// `folds_scored == 0` and nothing chosen.
pub fn select_adaptation(
    trials: &[Trial],
    cfg: &TrainConfig,
    grid: &[AdaptConfig],
    folds: usize,
    ev: &AdaptEval,
) -> Result<AdaptSelection, MethodError> {
    let folds = grouped_folds(trials, folds);
    if folds.len() < 2 {
        return Err(MethodError::BadConfig(
            "adaptation selection needs at least 2 groups of training trials".into(),
        ));
    }
    let prepared = prepare_eval_trials(trials, cfg)?;
    let cands: Vec<Option<AdaptConfig>> = std::iter::once(None)
        .chain(grid.iter().copied().map(Some))
        .collect();
    let mut sums = vec![(0.0, 0.0, 0usize); cands.len()];
    let (mut folds_skipped, mut legs_scored, mut legs_skipped) = (Vec::new(), 0, 0);
    for (k, (test_idx, groups)) in folds.iter().enumerate() {
        let held_out: Vec<Trial> = test_idx.iter().map(|&i| prepared[i].clone()).collect();
        let (kept, skipped) = split_scorable(&held_out, ev, cfg);
        legs_scored += kept.len();
        legs_skipped += skipped.len();
        if kept.is_empty() {
            folds_skipped.push(SkippedFold {
                groups: groups.clone(),
                legs: skipped,
            });
            continue;
        }
        let train_t: Vec<Trial> = folds
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .flat_map(|(_, f)| f.0.iter().map(|&i| prepared[i].clone()))
            .collect();
        let model = train(&train_t, cfg)?;
        for (ci, c) in cands.iter().enumerate() {
            let r = compare(&model, &kept, &skipped, *c, ev, cfg)?;
            let m = &r.adapted;
            if m.nrmse_now.is_finite() && m.nrmse_ahead.is_finite() {
                sums[ci].0 += 0.5 * (m.nrmse_now + m.nrmse_ahead);
                sums[ci].1 += m.coverage_2sigma;
                sums[ci].2 += 1;
            }
        }
    }
    let mean = |x: f64, n: usize| if n == 0 { f64::NAN } else { x / n as f64 };
    let rows: Vec<AdaptSelectionRow> = cands
        .iter()
        .zip(&sums)
        .map(|(c, s)| AdaptSelectionRow {
            setting: c.map_or_else(|| "off".to_string(), |c| c.label()),
            inner_score: mean(s.0, s.2),
            inner_coverage: mean(s.1, s.2),
        })
        .collect();
    let best = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r.inner_score.is_finite())
        .min_by(|a, b| a.1.inner_score.total_cmp(&b.1.inner_score))
        .map(|(i, _)| i);
    Ok(AdaptSelection {
        chosen: best.and_then(|i| cands[i]),
        rows,
        folds_scored: folds.len() - folds_skipped.len(),
        folds: folds.len(),
        folds_skipped,
        legs_scored,
        legs_skipped,
    })
}

/// The whole adaptation evaluation of `gaitcast eval --adapt` (JSON `"adaptation"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdaptOutcome {
    pub protocol: AdaptEval,
    /// Fewest force heel strikes of a scored leg ([`AdaptEval::min_heel_strikes`]).
    pub min_heel_strikes: usize,
    pub selection: AdaptSelection,
    /// The test comparison; `None` when it was not scorable (see `not_scorable`).
    pub comparison: Option<AdaptComparison>,
    /// Test legs scored for the adaptation.
    pub legs_scored: usize,
    /// Test legs not scored for the adaptation, with the reason.
    pub legs_skipped: Vec<SkippedLeg>,
    /// Why the adaptation could not be scored on the test legs at all, if so.
    pub not_scorable: Option<String>,
}

/// [`select_adaptation`] inside `train`, then [`evaluate_adaptation`] of the chosen setting
/// on the scorable legs of `test`. Not fatal when nothing is scorable: legs (and inner
/// folds) without enough steps are counted as skipped, and when no inner fold or no test
/// leg can be scored the outcome says so in `not_scorable` and has no comparison.
pub fn evaluate_adaptation_mode(
    train_trials: &[Trial],
    test: &[Trial],
    cfg: &TrainConfig,
    grid: &[AdaptConfig],
    folds: usize,
    ev: &AdaptEval,
) -> Result<AdaptOutcome, MethodError> {
    let test_t = prepare_eval_trials(test, cfg)?;
    let (kept, mut skipped) = split_scorable(&test_t, ev, cfg);
    let selection = select_adaptation(train_trials, cfg, grid, folds, ev)?;
    let not_scorable = if !selection.scorable() {
        Some(format!(
            "no inner fold of the training recordings has a leg with the {} force heel strikes needed (adapt on {} steps, score one more), so no setting could be chosen",
            ev.min_heel_strikes(),
            ev.adapt_steps
        ))
    } else if kept.is_empty() {
        Some(no_test_leg_message(ev))
    } else {
        None
    };
    let comparison = if not_scorable.is_none() {
        let train_t = prepare_eval_trials(train_trials, cfg)?;
        let model = train(&train_t, cfg)?;
        Some(compare(&model, &kept, &skipped, selection.chosen, ev, cfg)?)
    } else {
        for t in &kept {
            skipped.push(SkippedLeg {
                leg: t.name.clone(),
                heel_strikes: trial_heel_strikes(t, &cfg.segmentation).map_or(0, |h| h.len()),
                reason: "long enough, but no adaptation setting could be chosen".into(),
            });
        }
        None
    };
    Ok(AdaptOutcome {
        protocol: *ev,
        min_heel_strikes: ev.min_heel_strikes(),
        selection,
        legs_scored: comparison.as_ref().map_or(0, |c| c.legs_scored),
        legs_skipped: skipped,
        comparison,
        not_scorable,
    })
}
