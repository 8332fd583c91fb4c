//! Honest selection of the training settings: grouped cross-validation inside the training
//! trials only. No setting is ever chosen by a score on the test trials.
//!
//! Groups: every trial belongs to a group ([`group_of`]: its recording name without the leg,
//! e.g. `Young__20180518_1_L:left` -> `Young__20180518_1`), so both legs of one walk (and, on
//! walking-pipino's `Young__` recordings, one subject) are always on the same side of a split.
//! Groups are sorted by name and dealt round-robin into `folds` folds; fold `k` is held out
//! while the other folds train.
//!
//! Search: a small fixed grid of [`Setting`]s per lever ([`default_grid`]), searched by one
//! pass of coordinate descent in the grid's order: each lever takes the value with the best
//! inner score while the others stay at their current best (an evaluation is never repeated:
//! scores are cached by the full configuration). The inner score is the mean over folds of
//! `(NRMSE now + NRMSE at the horizon) / 2` of one method (pooled over the fold's held-out
//! trials, as [`crate::evaluate()`] scores).
//!
//! Uncertainty calibration: after the search, every predictive sd (now and forecast) is
//! multiplied by `output_sd_scale = s`, the value of [`SelectConfig::sd_scale_grid`] with the
//! least mean Gaussian negative log-likelihood of the held-out samples of the chosen
//! configuration ([`nll_sd_scale`]; the logarithmic score, a proper scoring rule: Gneiting &
//! Raftery 2007, eq. 21), each held-out fold weighing the same. This is done on held-out
//! groups, so it calibrates for people (or trials) the model has not seen. By default
//! ([`Grouping::Stem`]) those folds are coarser than the search's: numbered recordings of one
//! stem stay together ([`stem_of`]; on walking-pipino one person's trials, or one day's
//! subjects), so the band is calibrated on people outside the fold's training set rather than
//! on other trials of a person it has seen (with recording folds, a training set dominated by
//! one person's many trials calibrates the band for that person). With fewer than 2 stems the
//! recording folds are used.

use serde::{Deserialize, Serialize};

use crate::basis::Basis;
use crate::estimator::PhaseMethod;
use crate::evaluate::{evaluate, Trace};
use crate::{MethodError, TrainConfig, Trial};

/// Settings of the selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectConfig {
    /// Number of grouped folds (at most the number of groups).
    pub folds: usize,
    /// The method whose inner score chooses the settings.
    pub method: PhaseMethod,
    pub horizon_ms: f64,
    /// Candidate values of `output_sd_scale`, chosen by [`nll_sd_scale`].
    pub sd_scale_grid: Vec<f64>,
    /// The groups of the folds the sd recalibration is computed on.
    pub sd_grouping: Grouping,
    /// Also choose the weight of `cip` in `cip-trees` ([`crate::blend`]) on the search's
    /// folds, after everything else (`false` keeps the base configuration's weight).
    pub choose_blend: bool,
}

/// How trials are grouped into folds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Grouping {
    /// [`group_of`]: the recording without its leg.
    #[serde(rename = "recording")]
    Recording,
    /// [`stem_of`]: also without a trailing trial number, so numbered recordings of one stem
    /// (one subject's trials, or one day's subjects) stay together. Falls back to
    /// [`Grouping::Recording`] when that leaves fewer than 2 groups.
    #[serde(rename = "stem")]
    Stem,
}

impl Default for SelectConfig {
    fn default() -> Self {
        SelectConfig {
            folds: 4,
            method: PhaseMethod::Cip,
            horizon_ms: 100.0,
            sd_scale_grid: SD_SCALE_GRID.to_vec(),
            sd_grouping: Grouping::Stem,
            choose_blend: true,
        }
    }
}

/// The default candidates of `output_sd_scale` (a factor on every predictive sd): 0.7 to 4 in
/// steps of about 10 %, wide enough for an unscaled band that holds from well under to well
/// over the nominal fraction of held-out samples.
pub const SD_SCALE_GRID: [f64; 16] = [
    0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.35, 1.5, 1.7, 1.9, 2.1, 2.4, 2.7, 3.0, 3.5, 4.0,
];

/// Mean Gaussian negative log-likelihood of held-out samples when every predictive sd is
/// multiplied by `scale`, without the terms that do not depend on it. `z_by_fold[f]` holds
/// the standardised residuals `z = (measured - mean) / sd` (any sign, unitless) of held-out
/// fold `f` under the unscaled predictive `N(mean, sd^2)`. Per sample the NLL under
/// `N(mean, (scale sd)^2)` is `ln(scale) + z^2 / (2 scale^2) + ln(sd) + ln(2 pi) / 2`; the last
/// two terms are the same for every scale and are left out. Returns the mean over folds of
/// the fold's mean (each held-out group of people or trials weighs the same, however many
/// samples it has); folds without a finite `z` are left out; NaN if none is left.
pub fn mean_nll_of_scale(z_by_fold: &[Vec<f64>], scale: f64) -> f64 {
    let (mut sum, mut folds) = (0.0, 0usize);
    for z in z_by_fold {
        let (mut s, mut n) = (0.0, 0usize);
        for v in z.iter().filter(|v| v.is_finite()) {
            s += v * v;
            n += 1;
        }
        if n > 0 {
            sum += scale.ln() + s / n as f64 / (2.0 * scale * scale);
            folds += 1;
        }
    }
    if folds == 0 {
        f64::NAN
    } else {
        sum / folds as f64
    }
}

/// The value of `grid` with the least [`mean_nll_of_scale`] (the first on ties), with that
/// NLL; `None` if no fold has a finite `z` or the grid has no positive finite value. Without
/// the grid the minimum would be `scale^2 = mean over folds of mean(z^2)`.
pub fn nll_sd_scale(z_by_fold: &[Vec<f64>], grid: &[f64]) -> Option<(f64, f64)> {
    grid.iter()
        .filter(|s| s.is_finite() && **s > 0.0)
        .map(|&s| (s, mean_nll_of_scale(z_by_fold, s)))
        .filter(|(_, nll)| nll.is_finite())
        .fold(None, |best: Option<(f64, f64)>, c| match best {
            Some(b) if b.1 <= c.1 => Some(b),
            _ => Some(c),
        })
}

/// Mean over folds of the fraction of finite `|z|` within `2 scale` (the +-2 sd band after
/// the scale); folds without a finite `z` are left out; NaN if none is left.
pub fn mean_coverage_of_scale(z_by_fold: &[Vec<f64>], scale: f64) -> f64 {
    let per_fold: Vec<f64> = z_by_fold
        .iter()
        .filter_map(|z| {
            let fin: Vec<f64> = z.iter().copied().filter(|v| v.is_finite()).collect();
            (!fin.is_empty()).then(|| {
                fin.iter().filter(|v| v.abs() <= 2.0 * scale).count() as f64 / fin.len() as f64
            })
        })
        .collect();
    if per_fold.is_empty() {
        f64::NAN
    } else {
        per_fold.iter().sum::<f64>() / per_fold.len() as f64
    }
}

/// One candidate of the sd calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SdScaleRow {
    pub scale: f64,
    /// [`mean_nll_of_scale`] (relative: the scale-free terms are left out).
    pub mean_nll: f64,
    /// [`mean_coverage_of_scale`].
    pub inner_coverage: f64,
}

/// One value of one lever.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Setting {
    /// Number of von Mises bases (width factor kept).
    NBases(usize),
    /// von Mises width factor (number kept).
    Width(f64),
    /// `obs_noise_scale`: measurement noise = this x the basis-fit residual variance.
    ObsNoise(f64),
    /// `carryover_per_cycle`.
    Carryover(f64),
    /// `tracker.meas_sd_scale`: inflation of the Phase Projection's sd in the joint filter.
    AidSdScale(f64),
    /// `bip_phase_accel_var`.
    PhaseAccelVar(f64),
    /// Observe the accelerometer's long and antero-posterior axes too.
    ObserveAcc(bool),
    /// Observe the shank's off-plane rotation rate too ([`crate::orientation::GYRO_OFFPLANE`]).
    ObserveGyroOffplane(bool),
}

/// `cfg.extra_observed` with `names` present (`on`) or absent, the other channels kept in
/// their order.
fn set_extra(cfg: &mut TrainConfig, names: &[&str], on: bool) {
    cfg.extra_observed.retain(|c| !names.contains(&c.as_str()));
    if on {
        cfg.extra_observed
            .extend(names.iter().map(|s| s.to_string()));
    }
}

impl Setting {
    pub fn lever(&self) -> &'static str {
        match self {
            Setting::NBases(_) => "n_bases",
            Setting::Width(_) => "width",
            Setting::ObsNoise(_) => "obs_noise_scale",
            Setting::Carryover(_) => "carryover_per_cycle",
            Setting::AidSdScale(_) => "aid_sd_scale",
            Setting::PhaseAccelVar(_) => "bip_phase_accel_var",
            Setting::ObserveAcc(_) => "observe_acc",
            Setting::ObserveGyroOffplane(_) => "observe_gyro_offplane",
        }
    }

    pub fn value_label(&self) -> String {
        match self {
            Setting::NBases(n) => n.to_string(),
            Setting::Width(w)
            | Setting::ObsNoise(w)
            | Setting::Carryover(w)
            | Setting::AidSdScale(w)
            | Setting::PhaseAccelVar(w) => format!("{w}"),
            Setting::ObserveAcc(b) | Setting::ObserveGyroOffplane(b) => b.to_string(),
        }
    }

    /// Writes this setting into `cfg`.
    pub fn apply(&self, cfg: &mut TrainConfig) {
        let (n, w) = match cfg.basis {
            Basis::VonMises { n_bases, .. } => (n_bases, cfg.basis_width),
            b => (b.len(), cfg.basis_width),
        };
        match *self {
            Setting::NBases(nb) => cfg.basis = Basis::von_mises_auto(nb, w),
            Setting::Width(wf) => {
                cfg.basis_width = wf;
                cfg.basis = Basis::von_mises_auto(n, wf);
            }
            Setting::ObsNoise(x) => cfg.obs_noise_scale = x,
            Setting::Carryover(x) => cfg.carryover_per_cycle = x,
            Setting::AidSdScale(x) => cfg.tracker.meas_sd_scale = x,
            Setting::PhaseAccelVar(x) => cfg.bip_phase_accel_var = x,
            Setting::ObserveAcc(b) => set_extra(cfg, crate::orientation::ACC_CHANNELS, b),
            Setting::ObserveGyroOffplane(b) => {
                set_extra(cfg, &[crate::orientation::GYRO_OFFPLANE], b);
            }
        }
    }
}

/// The fixed grid, lever by lever, in search order.
pub fn default_grid() -> Vec<Vec<Setting>> {
    vec![
        [3.0, 10.0, 30.0, 100.0, 300.0]
            .map(Setting::ObsNoise)
            .to_vec(),
        [12, 16, 20].map(Setting::NBases).to_vec(),
        [0.7, 1.0, 1.4].map(Setting::Width).to_vec(),
        [0.1, 0.3, 0.6, 0.9].map(Setting::Carryover).to_vec(),
        [3.0, 10.0, 30.0].map(Setting::AidSdScale).to_vec(),
        [false, true].map(Setting::ObserveAcc).to_vec(),
        [false, true].map(Setting::ObserveGyroOffplane).to_vec(),
    ]
}

/// One evaluated candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionRow {
    pub lever: String,
    pub value: String,
    /// Mean over folds of (NRMSE now + NRMSE ahead) / 2.
    pub inner_score: f64,
    pub inner_nrmse_now: f64,
    pub inner_nrmse_ahead: f64,
    /// Inner +-2 sd coverage before the sd recalibration.
    pub inner_coverage: f64,
}

/// What the selection chose and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    pub config: TrainConfig,
    pub rows: Vec<SelectionRow>,
    /// The chosen value of every lever, `lever=value`.
    pub chosen: Vec<String>,
    pub folds: usize,
    /// The groups of each fold.
    pub fold_groups: Vec<Vec<String>>,
    pub method: String,
    pub inner_score: f64,
    /// Inner +-2 sd coverage of the chosen configuration before and after the sd scale (mean
    /// over the sd calibration's folds).
    pub inner_coverage_before: f64,
    pub inner_coverage_after: f64,
    pub output_sd_scale: f64,
    /// Number of trainings + inner evaluations run.
    pub evaluations: usize,
    /// The groups of each fold the sd recalibration was computed on
    /// ([`SelectConfig::sd_grouping`]); the coverages above are on those folds.
    #[serde(default)]
    pub sd_fold_groups: Vec<Vec<String>>,
    /// Every candidate of the sd calibration ([`nll_sd_scale`]) on those folds.
    #[serde(default)]
    pub sd_scale_rows: Vec<SdScaleRow>,
    /// The weight of `cip` in `cip-trees` the search's folds chose ([`blend_cv`]; the base
    /// configuration's when [`SelectConfig::choose_blend`] is off) and every candidate.
    #[serde(default)]
    pub blend_cip_weight: f64,
    #[serde(default)]
    pub blend_rows: Vec<BlendRow>,
    /// The factor on the combination's sd ([`crate::TrainConfig::blend_sd_scale`]) by the
    /// least held-out NLL of the combination at the chosen weight, on the sd calibration's
    /// folds, and every candidate.
    #[serde(default)]
    pub blend_sd_scale: f64,
    #[serde(default)]
    pub blend_sd_rows: Vec<SdScaleRow>,
}

/// One candidate weight of `cip` in `cip-trees`, scored on held-out folds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlendRow {
    pub cip_weight: f64,
    /// Mean over folds of (NRMSE now + NRMSE ahead) / 2 of the combination.
    pub inner_score: f64,
    pub inner_nrmse_now: f64,
    pub inner_nrmse_ahead: f64,
}

/// One held-out fold of the `cip-trees` cross-validation: the held-out trials as the
/// evaluation sees them and the `cip` and `trees` traces on them (trained on the other folds).
struct BlendFold {
    prepared: Vec<Trial>,
    cip: Vec<Trace>,
    partner: Vec<Trace>,
    controlled_names: Vec<String>,
}

impl BlendFold {
    fn combined(&self, w: f64, k: f64) -> Vec<Trace> {
        self.cip
            .iter()
            .zip(&self.partner)
            .map(|(a, b)| crate::blend::combine_traces(w, k, a, b))
            .collect()
    }
}

/// Per fold, `cip` and `trees` trained on the other folds and run once on the held-out legs.
fn blend_folds(
    trials: &[Trial],
    folds: &[(Vec<usize>, Vec<String>)],
    cfg: &TrainConfig,
    sel: &SelectConfig,
) -> Result<Vec<BlendFold>, MethodError> {
    (0..folds.len())
        .map(|k| {
            let (train, test) = fold_split(trials, folds, k);
            let r = evaluate(
                &train,
                &test,
                &[PhaseMethod::Cip, PhaseMethod::Trees],
                sel.horizon_ms,
                cfg,
            )?;
            let mut traces = r.traces;
            let partner = traces.split_off(test.len());
            Ok(BlendFold {
                prepared: crate::evaluate::prepare_eval_trials(&test, cfg)?,
                cip: traces,
                partner,
                controlled_names: r.controlled_names,
            })
        })
        .collect()
}

/// Scores every weight of [`crate::blend::BLEND_CIP_WEIGHTS`] by grouped cross-validation:
/// per fold `cip` and `trees` are trained on the other folds and run once on the held-out
/// legs, and their traces are combined for each weight ([`crate::blend::combine_traces`])
/// and scored as the inner score is (pooled NRMSE of the fold's held-out legs, folds
/// averaged). Returns one row per weight, in the grid's order.
pub fn blend_cv(
    trials: &[Trial],
    folds: &[(Vec<usize>, Vec<String>)],
    cfg: &TrainConfig,
    sel: &SelectConfig,
) -> Result<Vec<BlendRow>, MethodError> {
    blend_rows(&blend_folds(trials, folds, cfg, sel)?, cfg)
}

fn blend_rows(folds: &[BlendFold], cfg: &TrainConfig) -> Result<Vec<BlendRow>, MethodError> {
    let grid = crate::blend::BLEND_CIP_WEIGHTS;
    let mut now = vec![0.0; grid.len()];
    let mut ahead = vec![0.0; grid.len()];
    let mut n = 0usize;
    for f in folds {
        let mut fold = Vec::with_capacity(grid.len());
        for &w in &grid {
            let (m, _) = crate::evaluate::score_traces(
                &f.prepared,
                &f.combined(w, 1.0),
                &f.controlled_names,
                cfg,
            )?;
            fold.push((m.nrmse_now, m.nrmse_ahead));
        }
        if fold.iter().all(|(a, b)| a.is_finite() && b.is_finite()) {
            for (i, (a, b)) in fold.into_iter().enumerate() {
                now[i] += a;
                ahead[i] += b;
            }
            n += 1;
        }
    }
    if n == 0 {
        return Err(MethodError::BadConfig(
            "the cip-trees cross-validation scored no fold".into(),
        ));
    }
    let nf = n as f64;
    Ok(grid
        .iter()
        .enumerate()
        .map(|(i, &w)| BlendRow {
            cip_weight: w,
            inner_score: 0.5 * (now[i] + ahead[i]) / nf,
            inner_nrmse_now: now[i] / nf,
            inner_nrmse_ahead: ahead[i] / nf,
        })
        .collect())
}

/// Per held-out fold the standardised residuals of the combination with weight `w` and
/// `k = 1` (the input of [`nll_sd_scale`] for [`crate::TrainConfig::blend_sd_scale`]).
fn blend_z_by_fold(folds: &[BlendFold], w: f64) -> Vec<Vec<f64>> {
    folds
        .iter()
        .map(|f| {
            let mut z = Vec::new();
            z_values(&f.combined(w, 1.0), &mut z);
            z
        })
        .collect()
}

/// Chooses `cfg.blend_cip_weight` on the search's `folds` ([`blend_cv`]), then
/// `cfg.blend_sd_scale` by the least held-out NLL of the combination at that weight on the
/// sd calibration's `sd_folds` (people outside the fold's training set, as for cip's band).
/// When both are the same folds (fewer than 2 stems) the parts' traces are run once. Returns
/// the rows of both choices and the number of fold evaluations run.
fn choose_blend(
    trials: &[Trial],
    folds: &[(Vec<usize>, Vec<String>)],
    sd_folds: &[(Vec<usize>, Vec<String>)],
    cfg: &mut TrainConfig,
    sel: &SelectConfig,
) -> Result<(Vec<BlendRow>, Vec<SdScaleRow>, usize), MethodError> {
    let search = blend_folds(trials, folds, cfg, sel)?;
    let rows = blend_rows(&search, cfg)?;
    if let Some(w) = best_blend_weight(&rows) {
        cfg.blend_cip_weight = w;
    }
    // the weight does not enter the parts' traces, so the search's folds can be reused
    let same_folds = folds.iter().map(|f| &f.0).eq(sd_folds.iter().map(|f| &f.0));
    let own;
    let sd_blend = if same_folds {
        &search
    } else {
        own = blend_folds(trials, sd_folds, cfg, sel)?;
        &own
    };
    let evals = folds.len() + if same_folds { 0 } else { sd_folds.len() };
    let z = blend_z_by_fold(sd_blend, cfg.blend_cip_weight);
    if let Some((k, _)) = nll_sd_scale(&z, &sel.sd_scale_grid) {
        cfg.blend_sd_scale = k;
    }
    let sd_rows = sel
        .sd_scale_grid
        .iter()
        .map(|&s| SdScaleRow {
            scale: s,
            mean_nll: mean_nll_of_scale(&z, s),
            inner_coverage: mean_coverage_of_scale(&z, s),
        })
        .collect();
    Ok((rows, sd_rows, evals))
}

/// The weight of the row with the least inner score (the first of equal ones).
pub fn best_blend_weight(rows: &[BlendRow]) -> Option<f64> {
    rows.iter()
        .filter(|r| r.inner_score.is_finite())
        .fold(None::<&BlendRow>, |b, r| match b {
            Some(b) if b.inner_score <= r.inner_score => Some(b),
            _ => Some(r),
        })
        .map(|r| r.cip_weight)
}

/// The group of a trial: its name without a `:leg` suffix and without a trailing `_L`/`_R`.
pub fn group_of(trial_name: &str) -> String {
    let base = trial_name.split(':').next().unwrap_or(trial_name);
    for suf in ["_L", "_R", "_left", "_right"] {
        if let Some(s) = base.strip_suffix(suf) {
            return s.to_string();
        }
    }
    base.to_string()
}

/// The stem of a trial: [`group_of`] without a trailing `_<digits>` (a trial number) and
/// trailing underscores: `Marzia__12_L` -> `Marzia`, `Young__20180518_1_L` ->
/// `Young__20180518`. On walking-pipino that puts the one adult's 28 trials in one group and
/// the young subjects recorded on one day in another, so no person is on both sides.
pub fn stem_of(trial_name: &str) -> String {
    let g = group_of(trial_name);
    let stem = match g.rsplit_once('_') {
        Some((head, tail))
            if !head.is_empty() && !tail.is_empty() && tail.bytes().all(|b| b.is_ascii_digit()) =>
        {
            head
        }
        _ => g.as_str(),
    };
    let stem = stem.trim_end_matches('_');
    if stem.is_empty() {
        g
    } else {
        stem.to_string()
    }
}

/// Grouped folds: group names sorted and dealt round-robin. Returns per fold the indices of
/// its trials and its group names.
pub fn grouped_folds(trials: &[Trial], folds: usize) -> Vec<(Vec<usize>, Vec<String>)> {
    grouped_folds_by(trials, folds, group_of)
}

/// [`grouped_folds`] with another group function.
pub fn grouped_folds_by(
    trials: &[Trial],
    folds: usize,
    group: fn(&str) -> String,
) -> Vec<(Vec<usize>, Vec<String>)> {
    let mut groups: Vec<String> = trials.iter().map(|t| group(&t.name)).collect();
    groups.sort();
    groups.dedup();
    let k = folds.clamp(2, groups.len().max(2));
    let mut out: Vec<(Vec<usize>, Vec<String>)> = vec![(Vec::new(), Vec::new()); k];
    for (gi, g) in groups.iter().enumerate() {
        out[gi % k].1.push(g.clone());
    }
    for (i, t) in trials.iter().enumerate() {
        let g = group(&t.name);
        if let Some(f) = out.iter_mut().find(|f| f.1.contains(&g)) {
            f.0.push(i);
        }
    }
    out.retain(|f| !f.0.is_empty());
    out
}

/// The training trials (every fold but `k`) and the held-out trials (fold `k`) of `folds`.
fn fold_split(
    trials: &[Trial],
    folds: &[(Vec<usize>, Vec<String>)],
    k: usize,
) -> (Vec<Trial>, Vec<Trial>) {
    let train = folds
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != k)
        .flat_map(|(_, f)| f.0.iter().map(|&i| trials[i].clone()))
        .collect();
    let test = folds[k].0.iter().map(|&i| trials[i].clone()).collect();
    (train, test)
}

/// Inner cross-validation of one configuration: score, NRMSEs, coverage and per held-out
/// fold the standardised residuals.
struct Inner {
    score: f64,
    now: f64,
    ahead: f64,
    coverage: f64,
    z_by_fold: Vec<Vec<f64>>,
}

fn z_values(traces: &[Trace], out: &mut Vec<f64>) {
    for tr in traces {
        let (Some(&a), Some(&b)) = (tr.heel_strikes.first(), tr.heel_strikes.last()) else {
            continue;
        };
        let h = tr.horizon_samples;
        for c in 0..tr.measured.len() {
            for k in a..=b {
                let m = tr.measured[c][k];
                let g = tr.now[c][k];
                if m.is_finite() && g.mean.is_finite() && g.sd > 0.0 {
                    out.push((m - g.mean).abs() / g.sd);
                }
                if k >= h && k - h >= a {
                    let g = tr.ahead[c][k - h];
                    if m.is_finite() && g.mean.is_finite() && g.sd > 0.0 {
                        out.push((m - g.mean).abs() / g.sd);
                    }
                }
            }
        }
    }
}

fn inner_cv(
    trials: &[Trial],
    folds: &[(Vec<usize>, Vec<String>)],
    cfg: &TrainConfig,
    sel: &SelectConfig,
) -> Result<Inner, MethodError> {
    let (mut now, mut ahead, mut cov, mut n) = (0.0, 0.0, 0.0, 0usize);
    let mut z_by_fold = Vec::with_capacity(folds.len());
    for k in 0..folds.len() {
        let (train, test) = fold_split(trials, folds, k);
        let r = evaluate(&train, &test, &[sel.method], sel.horizon_ms, cfg)?;
        let m = &r.methods[sel.method.as_str()];
        if m.nrmse_now.is_finite() && m.nrmse_ahead.is_finite() {
            now += m.nrmse_now;
            ahead += m.nrmse_ahead;
            cov += m.coverage_2sigma;
            n += 1;
        }
        let mut z = Vec::new();
        z_values(&r.traces, &mut z);
        z_by_fold.push(z);
    }
    if n == 0 {
        return Err(MethodError::BadConfig(
            "inner cross-validation scored no fold".into(),
        ));
    }
    let nf = n as f64;
    Ok(Inner {
        score: 0.5 * (now + ahead) / nf,
        now: now / nf,
        ahead: ahead / nf,
        coverage: cov / nf,
        z_by_fold,
    })
}

/// The candidates of `grid` that `trials` can be trained with: [`Setting::ObserveAcc`]`(true)`
/// and [`Setting::ObserveGyroOffplane`]`(true)` only when every trial has the raw IMU axes
/// those channels are derived from ([`crate::orientation::all_have_acc_channels`], as
/// [`TrainConfig::default_for`] decides).
/// Levers left without a value are dropped.
pub fn usable_grid(trials: &[Trial], grid: &[Vec<Setting>]) -> Vec<Vec<Setting>> {
    let has_acc = crate::orientation::all_have_acc_channels(trials);
    grid.iter()
        .map(|lever| {
            lever
                .iter()
                .copied()
                .filter(|s| {
                    has_acc
                        || !matches!(
                            s,
                            Setting::ObserveAcc(true) | Setting::ObserveGyroOffplane(true)
                        )
                })
                .collect::<Vec<Setting>>()
        })
        .filter(|lever| !lever.is_empty())
        .collect()
}

/// Chooses the settings of `base` by grouped cross-validation on `trials` (see the module
/// doc). `grid` is searched lever by lever over its [`usable_grid`] (settings that need
/// missing channels, the accelerometer, are skipped when a trial lacks them).
pub fn select(
    trials: &[Trial],
    base: &TrainConfig,
    grid: &[Vec<Setting>],
    sel: &SelectConfig,
) -> Result<Selection, MethodError> {
    let folds = grouped_folds(trials, sel.folds);
    if folds.len() < 2 {
        return Err(MethodError::BadConfig(format!(
            "cross-validation needs at least 2 groups of training trials, found {}",
            folds.len()
        )));
    }
    let grid = usable_grid(trials, grid);
    let mut cfg = base.clone();
    cfg.output_sd_scale = 1.0;
    let mut cache: Vec<(String, Inner)> = Vec::new();
    let mut rows = Vec::new();
    let mut chosen = Vec::new();
    let key = |c: &TrainConfig| serde_json::to_string(c).unwrap_or_default();
    let mut evals = 0usize;
    for lever in &grid {
        let mut best: Option<(f64, TrainConfig, String)> = None;
        for s in lever {
            let mut c = cfg.clone();
            s.apply(&mut c);
            let k = key(&c);
            let pos = match cache.iter().position(|(kk, _)| *kk == k) {
                Some(p) => p,
                None => {
                    cache.push((k, inner_cv(trials, &folds, &c, sel)?));
                    evals += 1;
                    cache.len() - 1
                }
            };
            let r = &cache[pos].1;
            rows.push(SelectionRow {
                lever: s.lever().to_string(),
                value: s.value_label(),
                inner_score: r.score,
                inner_nrmse_now: r.now,
                inner_nrmse_ahead: r.ahead,
                inner_coverage: r.coverage,
            });
            if best.as_ref().is_none_or(|b| r.score < b.0) {
                best = Some((r.score, c, format!("{}={}", s.lever(), s.value_label())));
            }
        }
        if let Some((_, c, label)) = best {
            cfg = c;
            chosen.push(label);
        }
    }
    let k = key(&cfg);
    let pos = match cache.iter().position(|(kk, _)| *kk == k) {
        Some(p) => p,
        None => {
            cache.push((k, inner_cv(trials, &folds, &cfg, sel)?));
            evals += 1;
            cache.len() - 1
        }
    };
    let best = &cache[pos].1;
    let stem_folds = grouped_folds_by(trials, sel.folds, stem_of);
    let (sd_inner, sd_folds) = if sel.sd_grouping == Grouping::Stem && stem_folds.len() >= 2 {
        evals += 1;
        (Some(inner_cv(trials, &stem_folds, &cfg, sel)?), stem_folds)
    } else {
        (None, folds.clone())
    };
    let z = &sd_inner.as_ref().unwrap_or(best).z_by_fold;
    let scale = nll_sd_scale(z, &sel.sd_scale_grid).map_or(1.0, |(s, _)| s);
    let sd_scale_rows = sel
        .sd_scale_grid
        .iter()
        .map(|&s| SdScaleRow {
            scale: s,
            mean_nll: mean_nll_of_scale(z, s),
            inner_coverage: mean_coverage_of_scale(z, s),
        })
        .collect();
    let before = mean_coverage_of_scale(z, 1.0);
    let after = mean_coverage_of_scale(z, scale);
    cfg.output_sd_scale = scale;
    let (blend_rows, blend_sd_rows) = if sel.choose_blend {
        let (rows, sd_rows, n) = choose_blend(trials, &folds, &sd_folds, &mut cfg, sel)?;
        evals += n;
        (rows, sd_rows)
    } else {
        (Vec::new(), Vec::new())
    };
    let blend_cip_weight = cfg.blend_cip_weight;
    let blend_sd_scale = cfg.blend_sd_scale;
    Ok(Selection {
        config: cfg,
        rows,
        chosen,
        folds: folds.len(),
        fold_groups: folds.iter().map(|f| f.1.clone()).collect(),
        method: sel.method.to_string(),
        inner_score: best.score,
        inner_coverage_before: before,
        inner_coverage_after: after,
        output_sd_scale: scale,
        evaluations: evals,
        sd_fold_groups: sd_folds.iter().map(|f| f.1.clone()).collect(),
        sd_scale_rows,
        blend_cip_weight,
        blend_rows,
        blend_sd_scale,
        blend_sd_rows,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests unwrap")]
    use super::*;

    fn named(name: &str) -> Trial {
        Trial {
            name: name.to_string(),
            sample_rate_hz: 100.0,
            imu_raw: Vec::new(),
            observed: Vec::new(),
            controlled: Vec::new(),
            heel_index: None,
        }
    }

    /// Deterministic standard normal draws (Box-Muller on a fixed LCG).
    fn normals(n: usize, seed: u64) -> Vec<f64> {
        let mut x = seed;
        let mut uniform = || {
            x = x
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((x >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (u, v) = (uniform(), uniform());
                (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
            })
            .collect()
    }

    #[test]
    fn the_nll_scale_recovers_a_known_spread_and_weighs_folds_equally() {
        // Residuals 1.5x wider than the predictive sd says: the scale is 1.5.
        let z: Vec<Vec<f64>> = (0..4)
            .map(|f| normals(5000, f).iter().map(|v| 1.5 * v).collect())
            .collect();
        let (s, nll) = nll_sd_scale(&z, &SD_SCALE_GRID).unwrap();
        assert_eq!(s, 1.5, "chosen {s}");
        assert!(nll < mean_nll_of_scale(&z, 1.35) && nll < mean_nll_of_scale(&z, 1.7));
        let cov = mean_coverage_of_scale(&z, s);
        assert!((cov - 0.954).abs() < 0.01, "coverage after the scale {cov}");
        assert!(mean_coverage_of_scale(&z, 1.0) < 0.85);
        // Already calibrated: 1.
        let z1: Vec<Vec<f64>> = vec![normals(20_000, 9)];
        assert_eq!(nll_sd_scale(&z1, &SD_SCALE_GRID).unwrap().0, 1.0);
        // A large fold with spread 1 and a small one with spread 2: each fold weighs the
        // same, so scale^2 is about (1 + 4) / 2 (scale 1.58: grid 1.5 or 1.7), not the pooled
        // (10000 + 4 x 500) / 10500 (1.07).
        let z2 = vec![
            normals(10_000, 3),
            normals(500, 4).iter().map(|v| 2.0 * v).collect(),
        ];
        let s2 = nll_sd_scale(&z2, &SD_SCALE_GRID).unwrap().0;
        assert!(s2 == 1.5 || s2 == 1.7, "chosen {s2}");
        // Nothing finite to score.
        assert!(nll_sd_scale(&[vec![f64::NAN], vec![]], &SD_SCALE_GRID).is_none());
        assert!(nll_sd_scale(&z, &[0.0, -1.0]).is_none());
    }

    #[test]
    fn stems_keep_one_persons_or_one_days_numbered_recordings_together() {
        assert_eq!(stem_of("Marzia__12_L"), "Marzia");
        assert_eq!(stem_of("Marzia__12_R:right"), "Marzia");
        assert_eq!(stem_of("Young__20180518_1_L"), "Young__20180518");
        assert_eq!(stem_of("emulated-seed11:left"), "emulated-seed11");
        assert_eq!(stem_of("_12"), "_12");
        let trials: Vec<Trial> = [
            "Marzia__1_L",
            "Marzia__1_R",
            "Marzia__2_L",
            "Young__a_1_L",
            "Young__a_2_L",
            "Young__b_1_L",
        ]
        .map(named)
        .to_vec();
        let by_stem = grouped_folds_by(&trials, 4, stem_of);
        assert_eq!(by_stem.len(), 3, "{by_stem:?}");
        assert_eq!(by_stem[0], (vec![0, 1, 2], vec!["Marzia".to_string()]));
        assert_eq!(by_stem[1].0, vec![3, 4]);
        let by_recording = grouped_folds(&trials, 4);
        assert_eq!(by_recording.len(), 4);
        assert!(
            by_recording[0].0.contains(&0) && by_recording[0].0.contains(&1),
            "both legs of a recording stay together: {by_recording:?}"
        );
    }

    #[test]
    fn the_two_channel_levers_set_their_own_channels_and_need_raw_axes() {
        use crate::orientation::{ACC_CHANNELS, GYRO_OFFPLANE};
        let mut cfg = TrainConfig::default();
        Setting::ObserveGyroOffplane(true).apply(&mut cfg);
        Setting::ObserveAcc(true).apply(&mut cfg);
        let mut want: Vec<String> = vec![GYRO_OFFPLANE.into()];
        want.extend(ACC_CHANNELS.iter().map(|s| s.to_string()));
        assert_eq!(
            cfg.extra_observed, want,
            "each lever keeps the other's channels"
        );
        Setting::ObserveAcc(false).apply(&mut cfg);
        assert_eq!(cfg.extra_observed, vec![GYRO_OFFPLANE.to_string()]);
        Setting::ObserveGyroOffplane(false).apply(&mut cfg);
        assert!(cfg.extra_observed.is_empty());
        // trials without raw IMU axes cannot derive either channel: only `false` is left
        let grid = usable_grid(&[named("Young__x_1_L")], &default_grid());
        for lever in &grid {
            for s in lever {
                assert!(
                    !matches!(
                        s,
                        Setting::ObserveAcc(true) | Setting::ObserveGyroOffplane(true)
                    ),
                    "{s:?} offered without raw axes"
                );
            }
        }
        assert!(grid
            .iter()
            .any(|l| l == &vec![Setting::ObserveGyroOffplane(false)]));
    }
}
