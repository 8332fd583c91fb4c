//! A learned competitor: ridge regression from IMU windows to the forces (`ridge`).
//!
//! Features at sample `t` (causal): every observed channel at the lags [`RIDGE_LAGS`]
//! (0 to 300 ms back), each standardised by its training mean and sd, plus a constant: the
//! vector `x_t` (length `1 + C L`). They are aligned to the gait cycle by the clock phase of
//! the `mean` template (time since the last IMU heel strike over the running step period,
//! [`crate::phase::ClockState`]; no force is read): the regressor is
//! `f_t = psi(phase_t) (x) x_t`, with `psi` a normalised von Mises basis of
//! [`RIDGE_PHASE_BASES`] bumps (a partition of unity), i.e. a linear model of the window
//! whose coefficients vary smoothly with the phase. Two ridge solutions per force channel:
//! the value now (`y_t`) and at the horizon (`y_{t+h}`),
//! `w = (F^T F + lambda tr(F^T F)/p I)^-1 F^T y`.
//!
//! Honest settings: `lambda` is chosen from [`RIDGE_LAMBDAS`] by grouped cross-validation
//! inside the training trials (the groups and folds of [`crate::select`]; the normal
//! equations are accumulated per fold, so a fold's model is `total - fold`). The predictive
//! sd per channel and phase decile is the RMS of those held-out residuals, so the +-2 sd
//! band is calibrated on people (or trials) the fit did not see. Training samples: every
//! sample from a trial's first to its last heel strike (walking; heel force for scoring
//! windows only, as in [`crate::evaluate()`]).
//!
//! Song et al. (2024) report lightweight regressors of this kind matching LSTMs on ground
//! reaction forces from shank IMUs.

use serde::{Deserialize, Serialize};

use crate::basis::Basis;
use crate::estimator::{Estimator, Gaussian, StepEstimate};
use crate::model::trial_heel_strikes;
use crate::phase::{wrap01, ClockState};
use crate::segment::ImuHeelStrike;
use crate::select::grouped_folds;
use crate::{linalg, MethodError, Model, TrainConfig, Trial};

/// Lags of the window, in samples at 100 Hz (0-300 ms).
pub const RIDGE_LAGS: &[usize] = &[0, 2, 4, 7, 10, 15, 20, 30];
/// Number of phase bumps the window coefficients vary over.
pub const RIDGE_PHASE_BASES: usize = 6;
/// Candidate ridge strengths (relative to the mean diagonal of `F^T F`).
pub const RIDGE_LAMBDAS: &[f64] = &[1e-4, 1e-3, 1e-2, 1e-1];
/// Phase bins of the residual sd (shared with [`crate::trees`]).
pub(crate) const SD_BINS: usize = 10;

/// The trained regressor (stored in the model file as `ridge`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RidgeModel {
    pub lags: Vec<usize>,
    pub n_phase: usize,
    /// Per observed channel: mean and sd used to standardise.
    pub chan_mean: Vec<f64>,
    pub chan_sd: Vec<f64>,
    /// `[controlled][feature]`, now and at the horizon.
    pub w_now: Vec<Vec<f64>>,
    pub w_ahead: Vec<Vec<f64>>,
    /// `[controlled][phase bin]` held-out residual sd (the channel's unit).
    pub sd_now: Vec<Vec<f64>>,
    pub sd_ahead: Vec<Vec<f64>>,
    pub horizon_samples: usize,
    pub lambda: f64,
    /// Held-out (NRMSE now + ahead)/2 of each lambda: `(lambda, score)`.
    pub cv: Vec<(f64, f64)>,
}

/// Grouped folds inside the training trials that choose `lambda` and the held-out sd.
pub const RIDGE_CV_FOLDS: usize = 4;

impl RidgeModel {
    /// Whether the stored sizes fit a model of `n_obs` observed and `n_ctl` controlled
    /// channels (a model file's `ridge` is checked on load); the reason when not.
    pub fn check(&self, n_obs: usize, n_ctl: usize) -> Result<(), String> {
        let p = n_features(n_obs, self.lags.len(), self.n_phase);
        let weights_ok = |w: &[Vec<f64>]| w.len() == n_ctl && w.iter().all(|r| r.len() == p);
        let sd_ok = |s: &[Vec<f64>]| s.len() == n_ctl && s.iter().all(|r| r.len() == SD_BINS);
        if self.n_phase == 0 || self.lags.is_empty() {
            return Err("ridge: no phase bumps or no lags".into());
        }
        if self.chan_mean.len() != n_obs || self.chan_sd.len() != n_obs {
            return Err(format!(
                "ridge: {} / {} channel means / sds for {n_obs} observed channels",
                self.chan_mean.len(),
                self.chan_sd.len()
            ));
        }
        if !weights_ok(&self.w_now) || !weights_ok(&self.w_ahead) {
            return Err(format!(
                "ridge: weights are not {n_ctl} rows of {p} features (now and ahead)"
            ));
        }
        if !sd_ok(&self.sd_now) || !sd_ok(&self.sd_ahead) {
            return Err(format!(
                "ridge: sds are not {n_ctl} rows of {SD_BINS} phase bins (now and ahead)"
            ));
        }
        Ok(())
    }
}

/// Trains the model ([`crate::train`]), its ridge regressor and its boosted trees
/// ([`crate::trees`]) for a forecast `horizon_ms` ahead on the same trials, as
/// [`crate::evaluate()`] does: the model then runs `ridge`, `trees` and `cip-trees`
/// ([`crate::blend`], what the live path runs) too.
pub fn train_with_regressors(
    trials: &[Trial],
    cfg: &TrainConfig,
    horizon_ms: f64,
) -> Result<Model, MethodError> {
    let prepared = trials
        .iter()
        .map(|t| crate::model::prepare_trial(t, cfg))
        .collect::<Result<Vec<_>, _>>()?;
    let mut model = crate::train(&prepared, cfg)?;
    model.ridge = Some(fit_ridge(
        &prepared,
        &model,
        cfg,
        horizon_ms,
        RIDGE_CV_FOLDS,
    )?);
    model.trees = Some(crate::trees::fit_trees(
        &prepared,
        &model,
        cfg,
        horizon_ms,
        crate::trees::TREES_CV_FOLDS,
    )?);
    Ok(model)
}

fn phase_basis(n: usize) -> Basis {
    Basis::von_mises_auto(n, 1.0)
}

fn n_features(n_chan: usize, n_lags: usize, n_phase: usize) -> usize {
    n_phase * (1 + n_chan * n_lags)
}

/// Fills `x` with the standardised window (length `C L`, channel-major: channel `c` at lag
/// `lags[j]` is `x[c L + j]`); `hist(c, lag)` gives the standardised channel value.
pub(crate) fn window(
    hist: &dyn Fn(usize, usize) -> f64,
    n_chan: usize,
    lags: &[usize],
    x: &mut Vec<f64>,
) {
    x.clear();
    for c in 0..n_chan {
        for &l in lags {
            x.push(hist(c, l));
        }
    }
}

/// Fills `f` with `psi(phase) (x) [1, x]` (length `n_phase (1 + C L)`).
fn features(psi: &[f64], x: &[f64], f: &mut Vec<f64>) {
    f.clear();
    for &p in psi {
        f.push(p);
        for &xi in x {
            f.push(p * xi);
        }
    }
}

/// Per observed channel, the mean and sd (floored at 1e-9) of its finite samples over all
/// `trials`: the window's standardisation.
pub(crate) fn channel_stats(trials: &[Trial], n_chan: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut chan_mean, mut chan_sd) = (vec![0.0; n_chan], vec![1.0; n_chan]);
    for c in 0..n_chan {
        let v: Vec<f64> = trials
            .iter()
            .flat_map(|t| t.observed[c].values.iter().copied())
            .filter(|x| x.is_finite())
            .collect();
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len().max(1) as f64;
        chan_mean[c] = m;
        chan_sd[c] = var.sqrt().max(1e-9);
    }
    (chan_mean, chan_sd)
}

/// A trial's observed channels standardised (`[channel][sample]`, a gap read as 0 = the
/// training mean).
pub(crate) fn standardised(t: &Trial, chan_mean: &[f64], chan_sd: &[f64]) -> Vec<Vec<f64>> {
    (0..chan_mean.len())
        .map(|c| {
            t.observed[c]
                .values
                .iter()
                .map(|v| {
                    if v.is_finite() {
                        (v - chan_mean[c]) / chan_sd[c]
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

/// The phase bin of the residual sd.
pub(crate) fn sd_bin(phase: f64) -> usize {
    ((wrap01(phase) * SD_BINS as f64) as usize).min(SD_BINS - 1)
}

/// Per phase bin, the RMS of the finite residuals `res` (at `phases`); a bin with fewer than
/// 20 takes the RMS over all.
pub(crate) fn binned_rms(phases: &[f64], res: &[f64]) -> Vec<f64> {
    let mut ss = [0.0; SD_BINS];
    let mut nn = [0usize; SD_BINS];
    for (&ph, e) in phases.iter().zip(res) {
        if e.is_finite() {
            let bin = sd_bin(ph);
            ss[bin] += e * e;
            nn[bin] += 1;
        }
    }
    let all = ss.iter().sum::<f64>() / nn.iter().sum::<usize>().max(1) as f64;
    (0..SD_BINS)
        .map(|bin| {
            if nn[bin] >= 20 {
                (ss[bin] / nn[bin] as f64).sqrt()
            } else {
                all.sqrt()
            }
        })
        .collect()
}

/// What both window regressors (`ridge`, `trees`) run per live sample before their own
/// model: the IMU heel strike on the sagittal rate, the `mean` template's clock phase, and a
/// ring of the last `max(lags) + 1` standardised samples per observed channel (a gap holds
/// the channel's last value, 0 = the training mean before any).
pub(crate) struct WindowInput {
    clock: ClockState,
    hs: ImuHeelStrike,
    dt_secs: f64,
    velocity_index: usize,
    /// `[channel][k mod len]`, standardised.
    ring: Vec<Vec<f64>>,
    k: usize,
    chan_mean: Vec<f64>,
    chan_sd: Vec<f64>,
    lags: Vec<usize>,
}

impl WindowInput {
    /// The input of a regressor with these lags and channel standardisation.
    pub(crate) fn new(model: &Model, lags: &[usize], chan_mean: &[f64], chan_sd: &[f64]) -> Self {
        let len = lags.iter().copied().max().unwrap_or(0) + 1;
        WindowInput {
            clock: ClockState::new(model.clock),
            hs: ImuHeelStrike::new(model.imu_heel_strike, model.sample_rate_hz),
            dt_secs: 1.0 / model.sample_rate_hz,
            velocity_index: model.config.velocity_index,
            ring: vec![vec![f64::NAN; len]; model.observed_names.len()],
            k: 0,
            chan_mean: chan_mean.to_vec(),
            chan_sd: chan_sd.to_vec(),
            lags: lags.to_vec(),
        }
    }

    /// Takes in one sample (`observed` in the model's units), fills `x` with the window ending
    /// at it ([`window`]; before the window is full, the first sample repeats) and returns
    /// `(phase, phase rate in Hz, heel strike)` (phase 0 before the first heel strike).
    pub(crate) fn step(&mut self, observed: &[f64], x: &mut Vec<f64>) -> (f64, f64, bool) {
        let v = observed
            .get(self.velocity_index)
            .copied()
            .unwrap_or(f64::NAN);
        let heel_strike = self.hs.step(v);
        let (p, rate) = self.clock.step(heel_strike, self.dt_secs);
        let len = self.ring.first().map_or(1, |r| r.len());
        let slot = self.k % len;
        for (c, ring) in self.ring.iter_mut().enumerate() {
            let v = observed.get(c).copied().unwrap_or(f64::NAN);
            ring[slot] = if v.is_finite() {
                (v - self.chan_mean[c]) / self.chan_sd[c]
            } else if self.k == 0 {
                0.0
            } else {
                ring[(slot + len - 1) % len]
            };
        }
        let k = self.k;
        self.k += 1;
        let ring = &self.ring;
        let hist = |c: usize, l: usize| ring[c][(k - l.min(k)) % len];
        window(&hist, ring.len(), &self.lags, x);
        (if p.is_finite() { p } else { 0.0 }, rate, heel_strike)
    }

    pub(crate) fn reset(&mut self) {
        self.clock.reset();
        self.hs.reset();
        self.k = 0;
    }
}

fn psi_at(basis: &Basis, phase: f64, out: &mut [f64]) {
    basis.row_into(phase, out);
    let s: f64 = out.iter().sum();
    if s > 0.0 {
        for o in out.iter_mut() {
            *o /= s;
        }
    }
}

/// Causal clock phase of every sample of a trial (0 before the first IMU heel strike).
pub(crate) fn clock_phases(model: &Model, trial: &Trial) -> Vec<f64> {
    let vi = model.config.velocity_index;
    let mut clock = ClockState::new(model.clock);
    let mut hs = ImuHeelStrike::new(model.imu_heel_strike, model.sample_rate_hz);
    let dt = 1.0 / model.sample_rate_hz;
    trial.observed[vi]
        .values
        .iter()
        .map(|&v| {
            let (p, _) = clock.step(hs.step(v), dt);
            if p.is_finite() {
                p
            } else {
                0.0
            }
        })
        .collect()
}

/// One training sample: features, targets now, targets ahead (NaN = not usable), phase.
type Row = (Vec<f64>, Vec<f64>, Vec<f64>, f64);

struct Design {
    rows: Vec<Row>,
    fold_of_row: Vec<usize>,
}

/// Fits the regressor to the (prepared, calibrated) training trials of `model`.
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn fit_ridge(
    trials: &[Trial],
    model: &Model,
    cfg: &TrainConfig,
    horizon_ms: f64,
    folds: usize,
) -> Result<RidgeModel, MethodError> {
    let n_chan = model.observed_names.len();
    let nc = model.controlled_names.len();
    let lags = RIDGE_LAGS.to_vec();
    let h = (horizon_ms / 1000.0 * model.sample_rate_hz).round() as usize;
    // channel standardisation over all training samples
    let (chan_mean, chan_sd) = channel_stats(trials, n_chan);
    let basis = phase_basis(RIDGE_PHASE_BASES);
    let mut psi = vec![0.0; RIDGE_PHASE_BASES];
    let fold_list = grouped_folds(trials, folds);
    let mut fold_of_trial = vec![0usize; trials.len()];
    for (k, f) in fold_list.iter().enumerate() {
        for &i in &f.0 {
            fold_of_trial[i] = k;
        }
    }
    let mut design = Design {
        rows: Vec::new(),
        fold_of_row: Vec::new(),
    };
    for (ti, t) in trials.iter().enumerate() {
        let hs = trial_heel_strikes(t, &cfg.segmentation)?;
        let (Some(&a), Some(&b)) = (hs.first(), hs.last()) else {
            continue;
        };
        let phases = clock_phases(model, t);
        let std = standardised(t, &chan_mean, &chan_sd);
        let mut x = Vec::with_capacity(n_chan * lags.len());
        for k in a..=b {
            let hist = |c: usize, l: usize| std[c][k.saturating_sub(l)];
            psi_at(&basis, phases[k], &mut psi);
            window(&hist, n_chan, &lags, &mut x);
            let mut f = Vec::new();
            features(&psi, &x, &mut f);
            let now: Vec<f64> = (0..nc).map(|c| t.controlled[c].values[k]).collect();
            let ahead: Vec<f64> = (0..nc)
                .map(|c| {
                    if k + h <= b {
                        t.controlled[c].values[k + h]
                    } else {
                        f64::NAN
                    }
                })
                .collect();
            design.rows.push((f, now, ahead, phases[k]));
            design.fold_of_row.push(fold_of_trial[ti]);
        }
    }
    let p = n_features(n_chan, lags.len(), RIDGE_PHASE_BASES);
    if design.rows.len() < 4 * p {
        return Err(MethodError::NotEnoughSteps {
            found: design.rows.len(),
            needed: 4 * p,
            detail: "walking samples for the ridge regressor".into(),
        });
    }
    let nf = fold_list.len().max(1);
    // per fold: F^T F (p x p) and F^T y per target (2 nc targets)
    let nt = 2 * nc;
    let mut ftf = vec![vec![0.0; p * p]; nf];
    let mut fty = vec![vec![vec![0.0; p]; nt]; nf];
    // targets with NaN are excluded per target: accumulate per target would need separate
    // F^T F; the ahead target is NaN only in the last h samples of a trial, so those rows
    // are dropped from every target instead.
    for (r, &k) in design.rows.iter().zip(&design.fold_of_row) {
        let (f, now, ahead, _) = r;
        if now.iter().chain(ahead).any(|v| !v.is_finite()) {
            continue;
        }
        let a = &mut ftf[k];
        for i in 0..p {
            let fi = f[i];
            if fi == 0.0 {
                continue;
            }
            for j in i..p {
                a[i * p + j] += fi * f[j];
            }
        }
        for (ti, y) in now.iter().chain(ahead).enumerate() {
            for i in 0..p {
                fty[k][ti][i] += f[i] * y;
            }
        }
    }
    for a in &mut ftf {
        for i in 0..p {
            for j in 0..i {
                a[i * p + j] = a[j * p + i];
            }
        }
    }
    let total_a: Vec<f64> = (0..p * p).map(|i| ftf.iter().map(|a| a[i]).sum()).collect();
    let total_b: Vec<Vec<f64>> = (0..nt)
        .map(|t| (0..p).map(|i| fty.iter().map(|b| b[t][i]).sum()).collect())
        .collect();
    let solve = |a: &[f64], b: &[Vec<f64>], lam: f64| -> Option<Vec<Vec<f64>>> {
        let tr = (0..p).map(|i| a[i * p + i]).sum::<f64>() / p as f64;
        let mut m = a.to_vec();
        for i in 0..p {
            m[i * p + i] += lam * tr.max(1e-12);
        }
        b.iter().map(|bb| linalg::spd_solve(&m, p, bb)).collect()
    };
    // held-out predictions per lambda
    let ranges: Vec<f64> = (0..nc)
        .map(|c| {
            let v: Vec<f64> = design.rows.iter().map(|r| r.1[c]).collect();
            crate::metrics::range_p1_p99(&v)
        })
        .collect();
    let mut best: Option<(f64, f64, Vec<Vec<f64>>)> = None; // (score, lambda, residuals)
    let mut cv = Vec::new();
    for &lam in RIDGE_LAMBDAS {
        let mut fold_w = Vec::with_capacity(nf);
        for k in 0..nf {
            let a: Vec<f64> = (0..p * p).map(|i| total_a[i] - ftf[k][i]).collect();
            let b: Vec<Vec<f64>> = (0..nt)
                .map(|t| (0..p).map(|i| total_b[t][i] - fty[k][t][i]).collect())
                .collect();
            fold_w.push(solve(&a, &b, lam).ok_or_else(|| {
                MethodError::Numerical("ridge normal equations are singular".into())
            })?);
        }
        // residuals [target][row] (NaN where not usable)
        let mut res = vec![Vec::with_capacity(design.rows.len()); nt];
        for (r, &k) in design.rows.iter().zip(&design.fold_of_row) {
            let (f, now, ahead, _) = r;
            for (ti, y) in now.iter().chain(ahead).enumerate() {
                res[ti].push(y - linalg::dot(&fold_w[k][ti], f));
            }
        }
        let mut score = 0.0;
        for (ti, rs) in res.iter().enumerate() {
            let (s, n) = rs
                .iter()
                .filter(|v| v.is_finite())
                .fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
            score += (s / n.max(1) as f64).sqrt() / ranges[ti % nc].max(1e-12);
        }
        score /= nt as f64;
        cv.push((lam, score));
        if best.as_ref().is_none_or(|b| score < b.0) {
            best = Some((score, lam, res));
        }
    }
    let Some((_, lambda, res)) = best else {
        return Err(MethodError::BadConfig("no ridge candidate".into()));
    };
    let w = solve(&total_a, &total_b, lambda)
        .ok_or_else(|| MethodError::Numerical("ridge normal equations are singular".into()))?;
    // held-out residual sd per target and phase bin
    let row_phases: Vec<f64> = design.rows.iter().map(|r| r.3).collect();
    let sds: Vec<Vec<f64>> = res.iter().map(|r| binned_rms(&row_phases, r)).collect();
    Ok(RidgeModel {
        lags,
        n_phase: RIDGE_PHASE_BASES,
        chan_mean,
        chan_sd,
        w_now: w[..nc].to_vec(),
        w_ahead: w[nc..].to_vec(),
        sd_now: sds[..nc].to_vec(),
        sd_ahead: sds[nc..].to_vec(),
        horizon_samples: h,
        lambda,
        cv,
    })
}

/// The live `ridge` estimator: a ring of the last window of observations, the clock phase.
pub struct RidgeEstimator {
    model: Model,
    ridge: RidgeModel,
    basis: Basis,
    input: WindowInput,
    psi: Vec<f64>,
    x: Vec<f64>,
    f: Vec<f64>,
}

impl RidgeEstimator {
    pub fn new(model: Model) -> Result<Self, MethodError> {
        let ridge = model.ridge.clone().ok_or_else(|| {
            MethodError::BadConfig(
                "this model has no ridge regressor (evaluate trains one when asked for `ridge`)"
                    .into(),
            )
        })?;
        Ok(RidgeEstimator {
            basis: phase_basis(ridge.n_phase),
            input: WindowInput::new(&model, &ridge.lags, &ridge.chan_mean, &ridge.chan_sd),
            psi: vec![0.0; ridge.n_phase],
            x: Vec::new(),
            f: Vec::new(),
            ridge,
            model,
        })
    }
}

impl Estimator for RidgeEstimator {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        let (phase, rate, heel_strike) = self.input.step(observed, &mut self.x);
        psi_at(&self.basis, phase, &mut self.psi);
        features(&self.psi, &self.x, &mut self.f);
        let bin = sd_bin(phase);
        let h_secs = self.ridge.horizon_samples as f64 / self.model.sample_rate_hz;
        let bin_ahead = sd_bin(phase + rate * h_secs);
        let read = |w: &[Vec<f64>], sd: &[Vec<f64>], b: usize| -> Vec<Gaussian> {
            w.iter()
                .zip(sd)
                .map(|(wc, sc)| Gaussian {
                    mean: linalg::dot(wc, &self.f),
                    sd: sc[b],
                })
                .collect()
        };
        StepEstimate {
            phase,
            phase_rate_hz: rate,
            heel_strike,
            now: read(&self.ridge.w_now, &self.ridge.sd_now, bin),
            ahead: read(&self.ridge.w_ahead, &self.ridge.sd_ahead, bin_ahead),
            // a regression has no innovation
            fit_nis: f64::NAN,
        }
    }

    fn reset(&mut self) {
        self.input.reset();
    }
}
