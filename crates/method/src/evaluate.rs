//! The pure evaluation engine (no I/O): train on some trials, run each method causally over
//! each test trial from its first sample, and score it from the trial's first to its last heel
//! strike (heel force; used for scoring only). Standing before the first and after the last
//! heel strike is scored separately. Forecasts made at sample `t` for `t + horizon` are scored
//! against the measurement at `t + horizon` when that lies in the walking window.
//!
//! NRMSE pools all scored test samples of a channel: RMSE over them divided by their p99 - p1.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::estimator::{Gaussian, PhaseMethod};
use crate::metrics::{self, ChannelScore};
use crate::model::trial_heel_strikes;
use crate::phase::circular_mean_sd;
use crate::standing::{calibrate_standing, StandingCalibration};
use crate::{train, MethodError, Model, TrainConfig, Trial};

/// Scores of one channel of one method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelResult {
    pub now: ChannelScore,
    pub ahead: ChannelScore,
    /// Standing before the first heel strike (normalised by the walking range).
    pub standing_before: ChannelScore,
    /// Standing after the last heel strike.
    pub standing_after: ChannelScore,
}

/// Scores of one method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodResult {
    /// Mean over controlled channels of the NRMSE now (pooled over test trials).
    pub nrmse_now: f64,
    pub nrmse_ahead: f64,
    /// The same with each test trial normalised by its own p99 - p1 and the trial NRMSEs
    /// averaged (equal weight per trial): an alternative convention, for comparison.
    pub nrmse_now_per_trial: f64,
    pub nrmse_ahead_per_trial: f64,
    /// Fraction of scored samples (now, all channels) inside +-2 sd.
    pub coverage_2sigma: f64,
    pub coverage_2sigma_ahead: f64,
    pub mape_stance_pct_now: f64,
    pub r2_now: f64,
    /// Mean NRMSE while standing before / after walking.
    pub nrmse_standing_before: f64,
    pub nrmse_standing_after: f64,
    /// Mean wall-clock compute per sample (one leg), microseconds; NaN on wasm.
    pub us_per_sample: f64,
    pub channels: BTreeMap<String, ChannelResult>,
}

/// Phase coherence of one method (thesis 5.3.2), in % of the cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseCoherence {
    pub heel_strike_mean_pct: f64,
    pub heel_strike_sd_pct: f64,
    pub push_off_mean_pct: f64,
    pub push_off_sd_pct: f64,
    pub n_steps: usize,
}

/// Phase section: the `cip` figures at top level, every method under `by_method`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseResult {
    pub heel_strike_mean_pct: f64,
    pub heel_strike_sd_pct: f64,
    pub push_off_mean_pct: f64,
    pub push_off_sd_pct: f64,
    pub by_method: BTreeMap<String, PhaseCoherence>,
}

/// Per-sample trace of one method on one test trial, for plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    pub trial: String,
    pub method: String,
    pub sample_rate_hz: f64,
    /// Heel strikes (heel force) of the trial; scoring runs from the first to the last.
    pub heel_strikes: Vec<usize>,
    pub phase: Vec<f64>,
    /// `[channel][sample]`
    pub measured: Vec<Vec<f64>>,
    pub now: Vec<Vec<Gaussian>>,
    /// Forecast made at each sample for `sample + horizon_samples`.
    pub ahead: Vec<Vec<Gaussian>>,
    pub horizon_samples: usize,
    /// Observed angle and velocity, for the limit-cycle plot.
    pub angle: Vec<f64>,
    pub velocity: Vec<f64>,
}

/// The evaluation result (serialises to the `gaitcast eval --json` shape; traces are skipped).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    pub methods: BTreeMap<String, MethodResult>,
    pub phase: PhaseResult,
    pub horizon_ms: f64,
    pub standing_calibration: bool,
    pub train_trials: usize,
    pub test_trials: usize,
    pub train_steps: usize,
    pub model_id: String,
    pub controlled_names: Vec<String>,
    #[serde(skip)]
    pub traces: Vec<Trace>,
    #[serde(skip)]
    pub model: Option<Model>,
}

fn now_us() -> f64 {
    #[cfg(not(target_arch = "wasm32"))]
    {
        use std::sync::OnceLock;
        use std::time::Instant;
        static T0: OnceLock<Instant> = OnceLock::new();
        T0.get_or_init(Instant::now).elapsed().as_secs_f64() * 1e6
    }
    #[cfg(target_arch = "wasm32")]
    {
        f64::NAN
    }
}

/// Runs one estimator over a trial.
pub fn run_trial(
    model: &Model,
    method: PhaseMethod,
    horizon_ms: f64,
    trial: &Trial,
) -> Result<(Trace, f64), MethodError> {
    let mut est = model.estimator(method, horizon_ms)?;
    let n = trial.len();
    let nc = model.controlled_names.len();
    let mut tr = Trace {
        trial: trial.name.clone(),
        method: method.to_string(),
        sample_rate_hz: trial.sample_rate_hz,
        heel_strikes: Vec::new(),
        phase: Vec::with_capacity(n),
        measured: trial.controlled.iter().map(|c| c.values.clone()).collect(),
        now: vec![Vec::with_capacity(n); nc],
        ahead: vec![Vec::with_capacity(n); nc],
        horizon_samples: (horizon_ms / 1000.0 * trial.sample_rate_hz).round() as usize,
        angle: trial.observed[model.config.angle_index].values.clone(),
        velocity: trial.observed[model.config.velocity_index].values.clone(),
    };
    let mut obs = vec![0.0; trial.observed.len()];
    let t0 = now_us();
    for k in 0..n {
        for (o, c) in obs.iter_mut().zip(&trial.observed) {
            *o = c.values[k];
        }
        let e = est.step(&obs);
        tr.phase.push(e.phase);
        for c in 0..nc {
            tr.now[c].push(e.now[c]);
            tr.ahead[c].push(e.ahead[c]);
        }
    }
    let us = (now_us() - t0) / n.max(1) as f64;
    Ok((tr, us))
}

struct Pool {
    m: Vec<f64>,
    mu: Vec<f64>,
    sd: Vec<f64>,
}
impl Pool {
    fn new() -> Self {
        Pool {
            m: Vec::new(),
            mu: Vec::new(),
            sd: Vec::new(),
        }
    }
    fn push(&mut self, m: f64, g: Gaussian) {
        self.m.push(m);
        self.mu.push(g.mean);
        self.sd.push(g.sd);
    }
}

fn mean_of(xs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = xs.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// The trials as the evaluation sees them: the extra observed channels of `cfg` appended,
/// then the standing calibration when `cfg.standing_calibration` (the measured forces of
/// every trace and prediction file are in these units).
pub fn prepare_eval_trials(trials: &[Trial], cfg: &TrainConfig) -> Result<Vec<Trial>, MethodError> {
    let cal = StandingCalibration {
        per_channel: cfg.standing_calibration_per_channel,
        ..StandingCalibration::default()
    };
    trials
        .iter()
        .map(|t| {
            let t = crate::model::prepare_trial(t, cfg)?;
            if cfg.standing_calibration {
                calibrate_standing(&t, cfg.velocity_index, &cal)
            } else {
                Ok(t)
            }
        })
        .collect()
}

/// Trains on `train`, evaluates `methods` on `test` (see the module doc).
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn evaluate(
    train_trials: &[Trial],
    test: &[Trial],
    methods: &[PhaseMethod],
    horizon_ms: f64,
    cfg: &TrainConfig,
) -> Result<EvalResult, MethodError> {
    let train_t = prepare_eval_trials(train_trials, cfg)?;
    let test_t = prepare_eval_trials(test, cfg)?;
    let mut model = train(&train_t, cfg)?;
    if methods.contains(&PhaseMethod::Ridge) {
        model.ridge = Some(crate::regress::fit_ridge(
            &train_t,
            &model,
            cfg,
            horizon_ms,
            crate::regress::RIDGE_CV_FOLDS,
        )?);
    }
    if methods.contains(&PhaseMethod::Trees) || methods.contains(&PhaseMethod::CipTrees) {
        model.trees = Some(crate::trees::fit_trees(
            &train_t,
            &model,
            cfg,
            horizon_ms,
            crate::trees::TREES_CV_FOLDS,
        )?);
    }
    let mut methods_out = BTreeMap::new();
    let mut by_method = BTreeMap::new();
    let mut traces = Vec::new();
    for &method in methods {
        let (mut us_sum, mut us_n) = (0.0, 0usize);
        let mut method_traces = Vec::with_capacity(test_t.len());
        for t in &test_t {
            let (mut tr, us) = run_trial(&model, method, horizon_ms, t)?;
            us_sum += us * t.len() as f64;
            us_n += t.len();
            tr.heel_strikes = trial_heel_strikes(t, &cfg.segmentation)?;
            method_traces.push(tr);
        }
        let (mut mr, pc) = score_traces(&test_t, &method_traces, &model.controlled_names, cfg)?;
        mr.us_per_sample = us_sum / us_n.max(1) as f64;
        by_method.insert(method.to_string(), pc);
        methods_out.insert(method.to_string(), mr);
        traces.extend(method_traces);
    }
    let nan = PhaseCoherence {
        heel_strike_mean_pct: f64::NAN,
        heel_strike_sd_pct: f64::NAN,
        push_off_mean_pct: f64::NAN,
        push_off_sd_pct: f64::NAN,
        n_steps: 0,
    };
    let top = by_method
        .get("cip")
        .or_else(|| by_method.values().next())
        .cloned()
        .unwrap_or(nan);
    Ok(EvalResult {
        methods: methods_out,
        phase: PhaseResult {
            heel_strike_mean_pct: top.heel_strike_mean_pct,
            heel_strike_sd_pct: top.heel_strike_sd_pct,
            push_off_mean_pct: top.push_off_mean_pct,
            push_off_sd_pct: top.push_off_sd_pct,
            by_method,
        },
        horizon_ms,
        standing_calibration: cfg.standing_calibration,
        train_trials: train_trials.len(),
        test_trials: test.len(),
        train_steps: model.training.n_steps,
        model_id: model.id.clone(),
        controlled_names: model.controlled_names.clone(),
        traces,
        model: Some(model),
    })
}

/// Scores the traces of one method (one per test trial, same order; `trace.heel_strikes` and
/// `trace.horizon_samples` set; `trace.ahead[c][k]` = the forecast made at `k` for `k + h`)
/// against the test trials, as described in the module doc. `us_per_sample` is left NaN.
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn score_traces(
    test: &[Trial],
    traces: &[Trace],
    controlled_names: &[String],
    cfg: &TrainConfig,
) -> Result<(MethodResult, PhaseCoherence), MethodError> {
    score_traces_after(test, traces, controlled_names, cfg, 0)
}

/// [`score_traces`] with the scored window of every trial starting at its
/// `skip_steps`-th heel strike instead of the first (the adaptation protocol of
/// [`crate::adapt`]); a trial with fewer than `skip_steps + 2` heel strikes is not scored.
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn score_traces_after(
    test: &[Trial],
    traces: &[Trace],
    controlled_names: &[String],
    cfg: &TrainConfig,
    skip_steps: usize,
) -> Result<(MethodResult, PhaseCoherence), MethodError> {
    let nc = controlled_names.len();
    let toe = controlled_names.iter().position(|n| n.contains("toe"));
    if traces.len() != test.len() {
        return Err(MethodError::BadConfig(format!(
            "{} traces for {} test trials",
            traces.len(),
            test.len()
        )));
    }
    let mut now: Vec<Pool> = (0..nc).map(|_| Pool::new()).collect();
    let mut ahead: Vec<Pool> = (0..nc).map(|_| Pool::new()).collect();
    let mut before: Vec<Pool> = (0..nc).map(|_| Pool::new()).collect();
    let mut after: Vec<Pool> = (0..nc).map(|_| Pool::new()).collect();
    let (mut hs_ph, mut po_ph) = (Vec::new(), Vec::new());
    let (mut per_trial_now, mut per_trial_ahead) = (Vec::new(), Vec::new());
    for (t, tr) in test.iter().zip(traces) {
        let hs_all = trial_heel_strikes(t, &cfg.segmentation)?;
        let hs: &[usize] = match hs_all.get(skip_steps..) {
            Some(h) if skip_steps == 0 || h.len() >= 2 => h,
            _ => &[],
        };
        if tr.phase.len() != t.len()
            || tr.now.len() != nc
            || tr.ahead.len() != nc
            || tr.now.iter().chain(&tr.ahead).any(|c| c.len() != t.len())
        {
            return Err(MethodError::BadTrial {
                    trial: t.name.clone(),
                    what: format!(
                        "its {} trace has another length or channel count than the trial ({} samples, {nc} channels)",
                        tr.method,
                        t.len()
                    ),
                });
        }
        if let (Some(&a), Some(&b)) = (hs.first(), hs.last()) {
            let h = tr.horizon_samples;
            for c in 0..nc {
                let meas = &t.controlled[c].values;
                let win = &meas[a..=b];
                let range = metrics::range_p1_p99(win);
                let now_mu: Vec<f64> = tr.now[c][a..=b].iter().map(|g| g.mean).collect();
                per_trial_now.push(metrics::rmse(win, &now_mu) / range);
                let (mut m_ahead, mut p_ahead) = (Vec::new(), Vec::new());
                for k in a.saturating_sub(h)..=b.saturating_sub(h) {
                    if k + h >= a && k + h <= b {
                        m_ahead.push(meas[k + h]);
                        p_ahead.push(tr.ahead[c][k].mean);
                    }
                }
                per_trial_ahead.push(metrics::rmse(&m_ahead, &p_ahead) / range);
                for k in 0..t.len() {
                    if k < a {
                        before[c].push(meas[k], tr.now[c][k]);
                    } else if k > b {
                        after[c].push(meas[k], tr.now[c][k]);
                    } else {
                        now[c].push(meas[k], tr.now[c][k]);
                    }
                    if k + h >= a && k + h <= b {
                        ahead[c].push(meas[k + h], tr.ahead[c][k]);
                    }
                }
            }
            for w in hs.windows(2) {
                if (w[1] - w[0]) as f64 / t.sample_rate_hz > cfg.max_step_secs {
                    continue;
                }
                hs_ph.push(tr.phase[w[0]]);
                if let Some(ti) = toe {
                    let seg = &t.controlled[ti].values[w[0]..w[1]];
                    if let Some((i, _)) = seg
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| v.is_finite())
                        .max_by(|a, b| a.1.total_cmp(b.1))
                    {
                        po_ph.push(tr.phase[w[0] + i]);
                    }
                }
            }
        }
    }
    let mut channels = BTreeMap::new();
    let mut cov_n = (0usize, 0.0, 0usize, 0.0);
    for c in 0..nc {
        let range = metrics::range_p1_p99(&now[c].m);
        let s_now = metrics::score(&now[c].m, &now[c].mu, &now[c].sd, range);
        let s_ahead = metrics::score(&ahead[c].m, &ahead[c].mu, &ahead[c].sd, range);
        let s_b = metrics::score(&before[c].m, &before[c].mu, &before[c].sd, range);
        let s_a = metrics::score(&after[c].m, &after[c].mu, &after[c].sd, range);
        cov_n.0 += s_now.n;
        cov_n.1 += s_now.coverage_2sigma * s_now.n as f64;
        cov_n.2 += s_ahead.n;
        cov_n.3 += s_ahead.coverage_2sigma * s_ahead.n as f64;
        channels.insert(
            controlled_names[c].clone(),
            ChannelResult {
                now: s_now,
                ahead: s_ahead,
                standing_before: s_b,
                standing_after: s_a,
            },
        );
    }
    let avg = |f: &dyn Fn(&ChannelResult) -> f64| mean_of(channels.values().map(f));
    let (hm, hsd) = circular_mean_sd(&hs_ph);
    let (pm, psd) = circular_mean_sd(&po_ph);
    let pc = PhaseCoherence {
        heel_strike_mean_pct: 100.0 * hm,
        heel_strike_sd_pct: 100.0 * hsd,
        push_off_mean_pct: 100.0 * pm,
        push_off_sd_pct: 100.0 * psd,
        n_steps: hs_ph.len(),
    };
    let mr = MethodResult {
        nrmse_now: avg(&|c| c.now.nrmse),
        nrmse_ahead: avg(&|c| c.ahead.nrmse),
        nrmse_now_per_trial: mean_of(per_trial_now.iter().copied()),
        nrmse_ahead_per_trial: mean_of(per_trial_ahead.iter().copied()),
        coverage_2sigma: cov_n.1 / cov_n.0.max(1) as f64,
        coverage_2sigma_ahead: cov_n.3 / cov_n.2.max(1) as f64,
        mape_stance_pct_now: avg(&|c| c.now.mape_stance_pct),
        r2_now: avg(&|c| c.now.r2),
        nrmse_standing_before: avg(&|c| c.standing_before.nrmse),
        nrmse_standing_after: avg(&|c| c.standing_after.nrmse),
        us_per_sample: f64::NAN,
        channels,
    };
    Ok((mr, pc))
}
