//! Held-out evaluation at training time.
//!
//! Every training path (sessions, model library, first model from emulated walking) keeps
//! the last [`HOLDOUT_FRACTION`] of each trial (one leg of one session) out of training. After
//! training, each held-out part is predicted causally by the trained model exactly as the
//! live pipeline runs it ([`AnyModel::estimator`] with [`AnyModel::live_method`]: phase by
//! Phase Projection, Kalman conditioning of the weight prior on the observed IMU channels,
//! thesis ch. 4, combined with the model's boosted trees when it has them): a fresh
//! estimator starts [`WARMUP_SECS`] before the held-out part (on training samples, which are
//! not scored) so it has locked on the limit cycle when scoring starts.
//!
//! Figures per controlled channel (gaitcast-method's metrics conventions):
//! - RMSE in counts and NRMSE = RMSE / (p99 - p1 of the measured held-out samples);
//! - +-2 sigma coverage: fraction of samples with |measured - mean| <= 2 sd (0.95 expected of
//!   a calibrated Gaussian);
//! - the same for the forecast made at sample k for k + horizon, scored against the
//!   measurement at k + horizon (aligned to the time it is for).
//!
//! The shipped model is the one trained without the held-out part, so the figures describe
//! it. No setting is chosen by these figures.

use std::collections::BTreeMap;

use anyhow::Context;
use gaitcast_eval::emulate::slice_trial;
use gaitcast_library::{normalise_label, AnyModel, LabelledTrial};
use gaitcast_method::metrics;
use gaitcast_method::orientation::with_extra_observed;
use gaitcast_method::{Channel, Trial};
use gaitcast_recording::Recording;
use gaitcast_wire::{ChannelEval, ModelEval};

/// Share of each trial held out (its end).
pub const HOLDOUT_FRACTION: f64 = 0.2;
/// Training samples run before each held-out part to let the estimator lock on (s).
pub const WARMUP_SECS: f64 = 3.0;
/// Shortest held-out part (s): about one stride.
pub const MIN_HELD_OUT_SECS: f64 = 1.0;
/// Report evaluation progress every this many samples.
const PROGRESS_EVERY_SAMPLES: usize = 500;

/// One held-out part: the trial from `warmup` samples before the split to its end.
#[derive(Debug, Clone)]
pub struct HeldOut {
    pub trial: Trial,
    /// Leading samples (training data) that warm the estimator up and are not scored.
    pub warmup: usize,
}

impl HeldOut {
    /// Samples scored.
    pub fn scored(&self) -> usize {
        self.trial.len().saturating_sub(self.warmup)
    }
}

/// Training trials and held-out parts.
#[derive(Debug, Clone, Default)]
pub struct Split {
    pub train: Vec<Trial>,
    pub held_out: Vec<HeldOut>,
}

/// Splits one trial: the first `1 - HOLDOUT_FRACTION` for training, the rest held out.
pub fn split_trial(t: &Trial) -> anyhow::Result<(Trial, HeldOut)> {
    let n = t.len();
    let rate = t.sample_rate_hz;
    let cut = ((n as f64) * (1.0 - HOLDOUT_FRACTION)).round() as usize;
    let held_secs = (n - cut.min(n)) as f64 / rate;
    anyhow::ensure!(
        held_secs >= MIN_HELD_OUT_SECS,
        "trial {} is {:.1} s long: too short to hold out {:.0} % ({held_secs:.1} s < {MIN_HELD_OUT_SECS:.0} s) for the evaluation; record at least {:.0} s",
        t.name,
        n as f64 / rate,
        100.0 * HOLDOUT_FRACTION,
        MIN_HELD_OUT_SECS / HOLDOUT_FRACTION
    );
    let warmup = ((WARMUP_SECS * rate).round() as usize).min(cut);
    let start = cut - warmup;
    Ok((
        slice_trial(t, 0, cut, &t.name),
        HeldOut {
            trial: slice_trial(t, start, n, &t.name),
            warmup,
        },
    ))
}

/// Splits every trial (see [`split_trial`]).
pub fn split(trials: &[Trial]) -> anyhow::Result<Split> {
    let mut out = Split::default();
    for t in trials {
        let (train, held) = split_trial(t)?;
        out.train.push(train);
        out.held_out.push(held);
    }
    Ok(out)
}

/// Splits every session's trials for a model library: the training parts labelled with the
/// session's `labels.condition` (normalised as the library does), and the held-out parts.
pub fn split_labelled(
    recordings: &[Recording],
) -> anyhow::Result<(Vec<LabelledTrial>, Vec<HeldOut>)> {
    let mut labelled = Vec::new();
    let mut held_out = Vec::new();
    for rec in recordings {
        let condition = normalise_label(&rec.meta.labels.condition);
        anyhow::ensure!(
            !condition.is_empty(),
            "session `{}` has no condition label (labels.condition in session.json): a library needs one per session",
            rec.meta.id
        );
        let trials = rec
            .trials()
            .with_context(|| format!("session {}", rec.meta.id))?;
        let parts = split(&trials)?;
        held_out.extend(parts.held_out);
        labelled.extend(parts.train.into_iter().map(|trial| LabelledTrial {
            condition: condition.clone(),
            trial,
        }));
    }
    Ok((labelled, held_out))
}

fn unprefixed(name: &str) -> &str {
    name.strip_prefix("left_")
        .or_else(|| name.strip_prefix("right_"))
        .unwrap_or(name)
}

/// The held-out trial with the accelerometer channels the model observes appended
/// ([`with_extra_observed`]: mapped with the shank axes found from the data, as at training;
/// the trainer keeps these channels only when those axes are the live path's, so the scored
/// inputs are the ones the live model would get).
fn with_model_channels(t: &Trial, observed: &[String]) -> anyhow::Result<Trial> {
    let missing: Vec<&str> = observed
        .iter()
        .map(|n| unprefixed(n))
        .filter(|n| !t.observed.iter().any(|c| unprefixed(&c.name) == *n))
        .collect();
    if missing.is_empty() {
        return Ok(t.clone());
    }
    with_extra_observed(t, &missing)
        .with_context(|| format!("held-out trial {}: the model's observed channels", t.name))
}

/// Index of each of `names` in `channels` (leg prefixes ignored).
fn channel_indices(
    names: &[String],
    channels: &[Channel],
    what: &str,
    trial: &str,
) -> anyhow::Result<Vec<usize>> {
    names
        .iter()
        .map(|n| {
            channels
                .iter()
                .position(|c| unprefixed(&c.name) == unprefixed(n))
                .with_context(|| format!("held-out trial {trial} has no {what} channel {n:?}"))
        })
        .collect()
}

/// Pooled held-out samples of one channel.
#[derive(Default)]
struct Pool {
    measured: Vec<f64>,
    mean: Vec<f64>,
    sd: Vec<f64>,
}

impl Pool {
    fn push(&mut self, measured: f64, mean: f64, sd: f64) {
        self.measured.push(measured);
        self.mean.push(mean);
        self.sd.push(sd);
    }
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Runs the model over every held-out part and scores it (see the module doc). `progress`
/// gets the fraction of held-out samples processed (0..1).
pub fn evaluate(
    model: &AnyModel,
    held_out: &[HeldOut],
    horizon_ms: f64,
    progress: &dyn Fn(f64),
) -> anyhow::Result<ModelEval> {
    let observed = model.observed_names();
    let controlled = model.controlled_names();
    let total: usize = held_out.iter().map(|h| h.trial.len()).sum();
    let mut done = 0usize;
    let mut now: Vec<Pool> = controlled.iter().map(|_| Pool::default()).collect();
    let mut ahead: Vec<Pool> = controlled.iter().map(|_| Pool::default()).collect();
    let mut test_secs = 0.0;
    for h in held_out {
        let t = &with_model_channels(&h.trial, observed)?;
        let obs_idx = channel_indices(observed, &t.observed, "observed", &t.name)?;
        let ctl_idx = channel_indices(controlled, &t.controlled, "controlled", &t.name)?;
        let mut est = model
            .estimator(model.live_method(horizon_ms), horizon_ms)
            .context("the trained model could not start an estimator")?;
        let n = t.len();
        let horizon = (horizon_ms / 1000.0 * t.sample_rate_hz).round() as usize;
        let mut obs = vec![0.0; obs_idx.len()];
        // Forecasts made at each sample, kept until the sample they are for.
        let mut forecasts: Vec<Vec<(f64, f64)>> = Vec::with_capacity(n);
        for k in 0..n {
            for (o, &i) in obs.iter_mut().zip(&obs_idx) {
                *o = t.observed[i].values[k];
            }
            let e = est.step(&obs);
            if k >= h.warmup {
                for (c, &i) in ctl_idx.iter().enumerate() {
                    if let Some(g) = e.now.get(c) {
                        now[c].push(t.controlled[i].values[k], g.mean, g.sd);
                    }
                }
            }
            forecasts.push(e.ahead.iter().map(|g| (g.mean, g.sd)).collect());
            if horizon > 0 && k >= horizon && k >= h.warmup {
                for (c, &i) in ctl_idx.iter().enumerate() {
                    if let Some(&(mean, sd)) = forecasts[k - horizon].get(c) {
                        ahead[c].push(t.controlled[i].values[k], mean, sd);
                    }
                }
            }
            done += 1;
            if done.is_multiple_of(PROGRESS_EVERY_SAMPLES) {
                progress(done as f64 / total.max(1) as f64);
            }
        }
        test_secs += h.scored() as f64 / t.sample_rate_hz;
    }
    let mut channels = BTreeMap::new();
    for (c, name) in controlled.iter().enumerate() {
        let range = metrics::range_p1_p99(&now[c].measured);
        let s_now = metrics::score(&now[c].measured, &now[c].mean, &now[c].sd, range);
        let s_ahead = metrics::score(&ahead[c].measured, &ahead[c].mean, &ahead[c].sd, range);
        channels.insert(
            unprefixed(name).to_string(),
            ChannelEval {
                nrmse: finite(s_now.nrmse),
                rmse_counts: finite(s_now.rmse),
                coverage_2sigma: finite(s_now.coverage_2sigma),
                nrmse_ahead: finite(s_ahead.nrmse),
                rmse_ahead_counts: finite(s_ahead.rmse),
                coverage_2sigma_ahead: finite(s_ahead.coverage_2sigma),
                n: s_now.n,
            },
        );
    }
    progress(1.0);
    let mean_of = |f: &dyn Fn(&ChannelEval) -> Option<f64>| {
        let v: Vec<f64> = channels.values().filter_map(f).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let mean = ChannelEval {
        nrmse: mean_of(&|c| c.nrmse),
        rmse_counts: mean_of(&|c| c.rmse_counts),
        coverage_2sigma: mean_of(&|c| c.coverage_2sigma),
        nrmse_ahead: mean_of(&|c| c.nrmse_ahead),
        rmse_ahead_counts: mean_of(&|c| c.rmse_ahead_counts),
        coverage_2sigma_ahead: mean_of(&|c| c.coverage_2sigma_ahead),
        n: channels.values().map(|c| c.n).sum(),
    };
    Ok(ModelEval {
        held_out: format!(
            "last {:.0} % of each of {} trials ({test_secs:.0} s), not used in training",
            100.0 * HOLDOUT_FRACTION,
            held_out.len()
        ),
        holdout_fraction: HOLDOUT_FRACTION,
        warmup_secs: WARMUP_SECS,
        horizon_ms,
        test_trials: held_out.len(),
        test_secs,
        channels,
        mean,
        method: model.live_method(horizon_ms).to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(n: usize) -> Trial {
        let ch = |name: &str| Channel {
            name: name.into(),
            values: (0..n).map(|i| i as f64).collect(),
        };
        Trial {
            name: "s1/left".into(),
            sample_rate_hz: 100.0,
            imu_raw: Vec::new(),
            observed: vec![ch("shank_angle_deg"), ch("shank_sag_gyro_dps")],
            controlled: vec![ch("heel_counts")],
            heel_index: Some(0),
        }
    }

    #[test]
    fn split_holds_out_the_end_with_a_warm_up_from_training_data() {
        let (train, held) = split_trial(&trial(2000)).expect("split");
        assert_eq!(train.len(), 1600);
        assert_eq!(held.warmup, 300);
        assert_eq!(held.trial.len(), 700);
        assert_eq!(held.trial.observed[0].values[0], 1300.0);
        assert_eq!(
            held.trial.observed[0].values[300], 1600.0,
            "scoring starts at the split"
        );
        assert_eq!(held.scored(), 400);
        split_trial(&trial(500)).expect("5 s hold out exactly the 1 s minimum");
        let err = split_trial(&trial(400)).expect_err("4 s").to_string();
        assert!(
            err.contains("too short") && err.contains("s1/left"),
            "{err}"
        );
    }

    /// Trains on 80 % of 20 s of emulated walking and scores the rest: sane figures; the same
    /// held-out data with the heel forces doubled scores worse (the figures see the data).
    #[test]
    fn evaluate_scores_held_out_walking_and_sees_a_distorted_copy() {
        let trials = crate::devices_source::emulated_trials(20.0 / 60.0, 5).expect("walking");
        let parts = split(&trials).expect("split");
        let model = gaitcast_method::train(&parts.train, &gaitcast_method::TrainConfig::default())
            .expect("train");
        let model = AnyModel::Single(Box::new(model));
        let fractions = std::sync::Mutex::new(Vec::new());
        let progress = |f: f64| fractions.lock().expect("lock").push(f);
        let eval = evaluate(&model, &parts.held_out, 100.0, &progress).expect("evaluate");
        assert_eq!(eval.test_trials, 2);
        assert!(
            (7.0..9.0).contains(&eval.test_secs),
            "2 x 4 s: {}",
            eval.test_secs
        );
        let heel = &eval.channels["heel_counts"];
        let nrmse = heel.nrmse.expect("nrmse");
        assert!(nrmse > 0.0 && nrmse < 0.5, "{heel:?}");
        let coverage = heel.coverage_2sigma.expect("coverage");
        assert!((0.3..=1.0).contains(&coverage), "{heel:?}");
        assert_eq!(heel.n, 800, "two legs x 4 s x 100 Hz scored");
        assert!(heel.nrmse_ahead.is_some(), "{heel:?}");
        let fractions = fractions.into_inner().expect("lock");
        assert!(fractions.len() >= 3, "{fractions:?}");
        assert_eq!(fractions.last(), Some(&1.0));

        let mut distorted = parts.held_out.clone();
        for h in &mut distorted {
            for v in &mut h.trial.controlled[0].values {
                *v *= 2.0;
            }
        }
        let worse = evaluate(&model, &distorted, 100.0, &|_| {}).expect("evaluate");
        let worse_rmse = worse.channels["heel_counts"].rmse_counts.expect("rmse");
        assert!(
            worse_rmse > 1.5 * heel.rmse_counts.expect("rmse"),
            "{worse_rmse} vs {heel:?}"
        );
    }
}
