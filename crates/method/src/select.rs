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
//! Uncertainty calibration: after the search, the predictive sd is scaled by
//! `output_sd_scale = q / 2`, `q` = the [`SelectConfig::target_coverage`] quantile of
//! `|measured - mean| / sd` over every held-out sample of the chosen configuration (now and
//! ahead pooled), so that the +-2 sd band of the inner folds holds that fraction of samples.
//! This is a split-conformal style recalibration (Vovk, Gammerman & Shafer 2005) done on
//! held-out groups, so it calibrates for people (or trials) the model has not seen. By default
//! ([`Grouping::Stem`]) those folds are coarser than the search's: numbered recordings of one
//! stem stay together ([`stem_of`]; on walking-pipino one person's trials, or one day's
//! subjects), so the band is calibrated on people outside the fold's training set rather than
//! on other trials of a person it has seen (with recording folds, a training set dominated by
//! one person's many trials calibrates the band for that person). With fewer than 2 stems the
//! recording folds are used.

use serde::{Deserialize, Serialize};

use crate::basis::Basis;
use crate::estimator::PhaseMethod;
use crate::evaluate::{evaluate, EvalResult};
use crate::{MethodError, TrainConfig, Trial};

/// Settings of the selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectConfig {
    /// Number of grouped folds (at most the number of groups).
    pub folds: usize,
    /// The method whose inner score chooses the settings.
    pub method: PhaseMethod,
    pub horizon_ms: f64,
    /// Fraction of held-out samples the +-2 sd band should hold.
    pub target_coverage: f64,
    /// The groups of the folds the sd recalibration is computed on.
    pub sd_grouping: Grouping,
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
            target_coverage: 0.95,
            sd_grouping: Grouping::Stem,
        }
    }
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
            Setting::ObserveAcc(b) => b.to_string(),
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
            Setting::ObserveAcc(b) => {
                cfg.extra_observed = if b {
                    crate::orientation::ACC_CHANNELS
                        .iter()
                        .map(|s| s.to_string())
                        .collect()
                } else {
                    Vec::new()
                }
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
    /// Inner coverage of the chosen configuration before and after the sd scale.
    pub inner_coverage_before: f64,
    pub inner_coverage_after: f64,
    pub output_sd_scale: f64,
    /// Number of trainings + inner evaluations run.
    pub evaluations: usize,
    /// The groups of each fold the sd recalibration was computed on
    /// ([`SelectConfig::sd_grouping`]); the coverages above are on those folds.
    #[serde(default)]
    pub sd_fold_groups: Vec<Vec<String>>,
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

/// Inner cross-validation of one configuration: (score, now, ahead, coverage, z-values).
struct Inner {
    score: f64,
    now: f64,
    ahead: f64,
    coverage: f64,
    z: Vec<f64>,
}

fn z_values(r: &EvalResult, out: &mut Vec<f64>) {
    for tr in &r.traces {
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
    let mut z = Vec::new();
    for (k, (test_idx, _)) in folds.iter().enumerate() {
        let train: Vec<Trial> = folds
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .flat_map(|(_, f)| f.0.iter().map(|&i| trials[i].clone()))
            .collect();
        let test: Vec<Trial> = test_idx.iter().map(|&i| trials[i].clone()).collect();
        let r = evaluate(&train, &test, &[sel.method], sel.horizon_ms, cfg)?;
        let m = &r.methods[sel.method.as_str()];
        if m.nrmse_now.is_finite() && m.nrmse_ahead.is_finite() {
            now += m.nrmse_now;
            ahead += m.nrmse_ahead;
            cov += m.coverage_2sigma;
            n += 1;
        }
        z_values(&r, &mut z);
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
        z,
    })
}

/// The candidates of `grid` that `trials` can be trained with: [`Setting::ObserveAcc`]`(true)`
/// only when every trial has the raw IMU axes the accelerometer channels are derived from
/// ([`crate::orientation::all_have_acc_channels`], as [`TrainConfig::default_for`] decides).
/// Levers left without a value are dropped.
pub fn usable_grid(trials: &[Trial], grid: &[Vec<Setting>]) -> Vec<Vec<Setting>> {
    let has_acc = crate::orientation::all_have_acc_channels(trials);
    grid.iter()
        .map(|lever| {
            lever
                .iter()
                .copied()
                .filter(|s| has_acc || !matches!(s, Setting::ObserveAcc(true)))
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
    let z = &sd_inner.as_ref().unwrap_or(best).z;
    let q = crate::segment::percentile(z, 100.0 * sel.target_coverage);
    let scale = if q.is_finite() && q > 0.0 {
        q / 2.0
    } else {
        1.0
    };
    let after = z.iter().filter(|&&v| v <= 2.0 * scale).count() as f64 / z.len().max(1) as f64;
    let before = z.iter().filter(|&&v| v <= 2.0).count() as f64 / z.len().max(1) as f64;
    cfg.output_sd_scale = scale;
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
}
