//! A second learned regressor: gradient-boosted trees from the IMU window to the forces
//! (`trees`; combined with cip as `cip-trees`, [`crate::blend`], what runs live).
//!
//! Input at sample `t` (causal): the standardised window `x_t` of [`crate::regress`] (every
//! observed channel at the lags [`crate::regress::RIDGE_LAGS`], 0-300 ms back; length `C L`),
//! without a phase: the trees find the gait cycle's structure in the window itself. Output:
//! per controlled channel an ensemble for the value now (`y_t`) and one for the horizon
//! (`y_{t+h}`), each [`crate::boost::fit_boost`] with the shipped [`BoostConfig`] (least
//! squares, Friedman 2001). Where the ridge is linear in the window with coefficients that vary
//! with the clock phase, the trees are nonlinear in it (thresholds on the shank's angle,
//! rate and accelerations, and their interactions), which the force's on/off shape calls for.
//!
//! Predictive sd: per channel and phase decile (the `mean` template's clock phase, as for the
//! ridge), the RMS of held-out residuals of the same trees fitted on grouped folds inside the
//! training trials (the groups of [`crate::select`]: no subject or trial on both sides), so
//! the band is measured on people (or trials) the fit did not see. Training samples: every
//! sample from a trial's first to its last heel strike (heel force for the scoring window
//! only, as in [`crate::evaluate()`]).

use serde::{Deserialize, Serialize};

use crate::boost::{fit_boost, Boost, BoostConfig};
use crate::estimator::{Estimator, Gaussian, StepEstimate};
use crate::model::trial_heel_strikes;
use crate::regress::{
    binned_rms, channel_stats, clock_phases, sd_bin, standardised, window, WindowInput, RIDGE_LAGS,
    SD_BINS,
};
use crate::select::grouped_folds;
use crate::{MethodError, Model, TrainConfig, Trial};

/// Grouped folds inside the training trials for the held-out sd.
pub const TREES_CV_FOLDS: usize = 4;

/// The trained regressor (stored in the model file as `trees`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TreesModel {
    pub lags: Vec<usize>,
    /// Per observed channel: mean and sd used to standardise.
    pub chan_mean: Vec<f64>,
    pub chan_sd: Vec<f64>,
    /// `[controlled]` ensembles now and at the horizon.
    pub now: Vec<Boost>,
    pub ahead: Vec<Boost>,
    /// `[controlled][phase bin]` held-out residual sd (the channel's unit).
    pub sd_now: Vec<Vec<f64>>,
    pub sd_ahead: Vec<Vec<f64>>,
    pub horizon_samples: usize,
    /// Held-out (NRMSE now + ahead)/2 on the sd's folds (NRMSE per channel over the pooled
    /// held-out samples, by the p1-p99 range of the training targets), for the record.
    pub cv_score: f64,
}

impl TreesModel {
    /// Whether the stored sizes fit a model of `n_obs` observed and `n_ctl` controlled
    /// channels (checked when a model file is loaded); the reason when not.
    pub fn check(&self, n_obs: usize, n_ctl: usize) -> Result<(), String> {
        if self.lags.is_empty() {
            return Err("trees: no lags".into());
        }
        if self.chan_mean.len() != n_obs || self.chan_sd.len() != n_obs {
            return Err(format!(
                "trees: {} / {} channel means / sds for {n_obs} observed channels",
                self.chan_mean.len(),
                self.chan_sd.len()
            ));
        }
        if self.now.len() != n_ctl || self.ahead.len() != n_ctl {
            return Err(format!(
                "trees: {} / {} ensembles (now / ahead) for {n_ctl} controlled channels",
                self.now.len(),
                self.ahead.len()
            ));
        }
        let sd_ok = |s: &[Vec<f64>]| s.len() == n_ctl && s.iter().all(|r| r.len() == SD_BINS);
        if !sd_ok(&self.sd_now) || !sd_ok(&self.sd_ahead) {
            return Err(format!(
                "trees: sds are not {n_ctl} rows of {SD_BINS} phase bins (now and ahead)"
            ));
        }
        let n_window = n_obs * self.lags.len();
        for e in self.now.iter().chain(&self.ahead) {
            e.check(n_window).map_err(|m| format!("trees: {m}"))?;
        }
        Ok(())
    }
}

/// The training design: windows, targets (`[target][row]`, now then ahead per controlled
/// channel; NaN where not usable), clock phases and the fold of each row.
struct Design {
    windows: Vec<Vec<f64>>,
    targets: Vec<Vec<f64>>,
    phases: Vec<f64>,
    fold_of_row: Vec<usize>,
}

fn design(
    trials: &[Trial],
    model: &Model,
    cfg: &TrainConfig,
    chan_mean: &[f64],
    chan_sd: &[f64],
    h: usize,
    fold_of_trial: &[usize],
) -> Result<Design, MethodError> {
    let n_chan = chan_mean.len();
    let nc = model.controlled_names.len();
    let mut d = Design {
        windows: Vec::new(),
        targets: vec![Vec::new(); 2 * nc],
        phases: Vec::new(),
        fold_of_row: Vec::new(),
    };
    for (ti, t) in trials.iter().enumerate() {
        let hs = trial_heel_strikes(t, &cfg.segmentation)?;
        let (Some(&a), Some(&b)) = (hs.first(), hs.last()) else {
            continue;
        };
        let phases = clock_phases(model, t);
        let std = standardised(t, chan_mean, chan_sd);
        for k in a..=b {
            let hist = |c: usize, l: usize| std[c][k.saturating_sub(l)];
            let mut x = Vec::with_capacity(n_chan * RIDGE_LAGS.len());
            window(&hist, n_chan, RIDGE_LAGS, &mut x);
            d.windows.push(x);
            for c in 0..nc {
                let v = &t.controlled[c].values;
                d.targets[c].push(v[k]);
                d.targets[nc + c].push(if k + h <= b { v[k + h] } else { f64::NAN });
            }
            d.phases.push(phases[k]);
            d.fold_of_row.push(fold_of_trial[ti]);
        }
    }
    Ok(d)
}

/// One target's held-out residuals (`[row]`, NaN outside the scored folds) and its ensemble
/// fitted on all rows.
type TargetFit = (Vec<f64>, Boost);

/// Fits the trees to the (prepared, calibrated) training trials of `model` for a forecast
/// `horizon_ms` ahead: `folds` grouped fits for the held-out sd, then one on all rows.
pub fn fit_trees(
    trials: &[Trial],
    model: &Model,
    cfg: &TrainConfig,
    horizon_ms: f64,
    folds: usize,
) -> Result<TreesModel, MethodError> {
    let n_chan = model.observed_names.len();
    let nc = model.controlled_names.len();
    let h = (horizon_ms / 1000.0 * model.sample_rate_hz).round() as usize;
    let (chan_mean, chan_sd) = channel_stats(trials, n_chan);
    let fold_list = grouped_folds(trials, folds);
    let mut fold_of_trial = vec![0usize; trials.len()];
    for (k, f) in fold_list.iter().enumerate() {
        for &i in &f.0 {
            fold_of_trial[i] = k;
        }
    }
    let d = design(trials, model, cfg, &chan_mean, &chan_sd, h, &fold_of_trial)?;
    // as many rows as the ridge needs for its smallest design (6 phases x one channel)
    let needed = 4 * (1 + n_chan * RIDGE_LAGS.len());
    if d.windows.len() < needed {
        return Err(MethodError::NotEnoughSteps {
            found: d.windows.len(),
            needed,
            detail: "walking samples for the boosted trees".into(),
        });
    }
    let nf = fold_list.len();
    // per target (independent): held-out residuals on the grouped folds, then the fit on all
    // rows; the targets run on up to `available_parallelism` named threads
    let per_target = |ti: usize| -> Result<TargetFit, MethodError> {
        let target = &d.targets[ti];
        let fit = |keep: &dyn Fn(usize) -> bool| -> Result<Boost, MethodError> {
            let y: Vec<f64> = target
                .iter()
                .enumerate()
                .map(|(i, &v)| if keep(i) { v } else { f64::NAN })
                .collect();
            fit_boost(&d.windows, &y, &BoostConfig::default()).ok_or_else(|| {
                MethodError::NotEnoughSteps {
                    found: 0,
                    needed: 1,
                    detail: "usable rows for a fold of the boosted trees".into(),
                }
            })
        };
        let mut res = vec![f64::NAN; target.len()];
        if nf >= 2 {
            for k in 0..nf {
                let e = fit(&|i| d.fold_of_row[i] != k)?;
                for (i, r) in res.iter_mut().enumerate() {
                    if d.fold_of_row[i] == k {
                        *r = target[i] - e.predict(&d.windows[i]);
                    }
                }
            }
        }
        Ok((res, fit(&|_| true)?))
    };
    let (res, all): (Vec<Vec<f64>>, Vec<Boost>) =
        per_index_on_threads(d.targets.len(), &per_target)?
            .into_iter()
            .unzip();
    let mut cv_score = 0.0;
    for (ti, r) in res.iter().enumerate() {
        let range = crate::metrics::range_p1_p99(&d.targets[ti % nc.max(1)]).max(1e-12);
        let (s, n) = r
            .iter()
            .filter(|v| v.is_finite())
            .fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
        cv_score += (s / n.max(1) as f64).sqrt() / range;
    }
    cv_score /= res.len().max(1) as f64;
    let sds: Vec<Vec<f64>> = res.iter().map(|r| binned_rms(&d.phases, r)).collect();
    Ok(TreesModel {
        lags: RIDGE_LAGS.to_vec(),
        chan_mean,
        chan_sd,
        now: all[..nc].to_vec(),
        ahead: all[nc..].to_vec(),
        sd_now: sds[..nc].to_vec(),
        sd_ahead: sds[nc..].to_vec(),
        horizon_samples: h,
        cv_score,
    })
}

/// `f(0), ..., f(n - 1)` on up to `available_parallelism` named threads (in this thread when
/// there is one core, or no threads as on wasm32), in index order; the first error wins.
fn per_index_on_threads<T: Send>(
    n: usize,
    f: &(dyn Fn(usize) -> Result<T, MethodError> + Sync),
) -> Result<Vec<T>, MethodError> {
    let n_threads = std::thread::available_parallelism()
        .map_or(1, std::num::NonZeroUsize::get)
        .clamp(1, n.max(1));
    if n_threads == 1 {
        return (0..n).map(f).collect();
    }
    let mut out: Vec<Option<Result<T, MethodError>>> = (0..n).map(|_| None).collect();
    let mut thread_error = None;
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..n_threads)
            .map(|t| {
                std::thread::Builder::new()
                    .name(format!("trees-fit-{t}"))
                    .spawn_scoped(s, move || {
                        (t..n)
                            .step_by(n_threads)
                            .map(|i| (i, f(i)))
                            .collect::<Vec<_>>()
                    })
            })
            .collect();
        for h in handles {
            let joined = h
                .map_err(|e| e.to_string())
                .and_then(|h| h.join().map_err(|_| "it panicked".to_string()));
            match joined {
                Ok(done) => {
                    for (i, r) in done {
                        out[i] = Some(r);
                    }
                }
                Err(e) => thread_error = Some(e),
            }
        }
    });
    out.into_iter()
        .map(|r| {
            r.unwrap_or_else(|| {
                Err(MethodError::Numerical(format!(
                    "a boosted-trees fitting thread failed: {}",
                    thread_error.as_deref().unwrap_or("no result")
                )))
            })
        })
        .collect()
}

/// The live `trees` estimator: the window ring, the clock phase (for the sd's phase bin and
/// the reported phase; the trees do not read it).
pub struct TreesEstimator {
    model: Model,
    trees: TreesModel,
    input: WindowInput,
    x: Vec<f64>,
}

impl TreesEstimator {
    pub fn new(model: Model) -> Result<Self, MethodError> {
        let trees = model.trees.clone().ok_or_else(|| {
            MethodError::BadConfig(
                "this model has no boosted trees (evaluate trains them when asked for `trees` \
                 or `cip-trees`; `gaitcast train` and the server's trainer always do)"
                    .into(),
            )
        })?;
        Ok(TreesEstimator {
            input: WindowInput::new(&model, &trees.lags, &trees.chan_mean, &trees.chan_sd),
            x: Vec::new(),
            trees,
            model,
        })
    }
}

impl Estimator for TreesEstimator {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        let (phase, rate, heel_strike) = self.input.step(observed, &mut self.x);
        let h_secs = self.trees.horizon_samples as f64 / self.model.sample_rate_hz;
        let (bin, bin_ahead) = (sd_bin(phase), sd_bin(phase + rate * h_secs));
        let x = &self.x;
        let read = |e: &[Boost], sd: &[Vec<f64>], b: usize| -> Vec<Gaussian> {
            e.iter()
                .zip(sd)
                .map(|(e, s)| Gaussian {
                    mean: e.predict(x),
                    sd: s[b],
                })
                .collect()
        };
        StepEstimate {
            phase,
            phase_rate_hz: rate,
            heel_strike,
            now: read(&self.trees.now, &self.trees.sd_now, bin),
            ahead: read(&self.trees.ahead, &self.trees.sd_ahead, bin_ahead),
            // a regression has no innovation
            fit_nis: f64::NAN,
        }
    }

    fn reset(&mut self) {
        self.input.reset();
    }
}
