//! Training and the versioned model file.
//!
//! Training (thesis 2.2.2 and 4.1): cut each trial into steps at the heel strikes of its heel
//! force channel; register each step's phase through its biomechanical features; fit every DOF
//! of the step on the cyclic basis; concatenate the weights (observed DOFs first, then
//! controlled); learn the prior; build the phase surface, the polar phase and the clock phase
//! from the same steps; learn the IMU heel-strike detector's threshold and phase.

use serde::{Deserialize, Serialize};

use crate::basis::{Basis, Design};
use crate::condition::{Belief, ObsRow};
use crate::estimator::PhaseMethod;
use crate::phase::{
    self, ClockPhase, FeatureAnchors, PhaseSurface, PolarPhase, PortraitNorm, SurfaceConfig,
    TemplatePoint, TrackerConfig,
};
use crate::prior::{fit_prior, Prior, Shrinkage};
use crate::segment::{self, ForceSegmentation, ImuHeelStrikeConfig};
use crate::{MethodError, Trial};

/// Marker in the `format` field of a model file.
pub const MODEL_FORMAT: &str = "gaitcast-model";
/// Version of the model file this build writes; it reads versions <= this.
pub const MODEL_FORMAT_VERSION: u64 = 1;

/// Training configuration (also stored in the model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Observed DOF names in order; empty = take them from the first trial.
    pub observed_names: Vec<String>,
    /// Controlled DOF names in order; empty = take them from the first trial.
    pub controlled_names: Vec<String>,
    /// Index in the observed DOFs of the sagittal tibia angle (deg) ...
    pub angle_index: usize,
    /// ... and of the sagittal angular velocity (deg/s, + = distal shank swinging forward).
    pub velocity_index: usize,
    /// Basis (used as is unless `select_basis`).
    pub basis: Basis,
    /// Choose the number of bases and kappa by held-out reproduction error.
    pub select_basis: bool,
    /// Candidate numbers of von Mises bases for selection.
    pub candidate_n_bases: Vec<usize>,
    /// Candidate width factors (see [`Basis::von_mises_auto`]).
    pub candidate_widths: Vec<f64>,
    /// Ridge, relative to the mean diagonal of `Phi^T Phi`.
    pub ridge: f64,
    pub shrinkage: Shrinkage,
    pub segmentation: ForceSegmentation,
    /// Steps longer than this (s) are not used (pauses, turns).
    pub max_step_secs: f64,
    /// Steps whose duration differs from the median by more than this fraction are not used.
    pub step_duration_tolerance: f64,
    /// `cip`/`cip-polar` as one EKF over (phase, rate, weights) with the projection (or polar
    /// phase) and the IMU heel strike as direct phase measurements; else a separate phase
    /// tracker followed by the weight-only Kalman conditioning.
    pub cip_joint: bool,
    /// Aided filters start at the first IMU heel strike (else at the first projected phase).
    pub start_at_heel_strike: bool,
    /// Register step phase through the biomechanical features (else linear in time).
    pub register_features: bool,
    /// Fuse the IMU heel-strike detection into the phase tracker of `cip` / `cip-polar`.
    pub fuse_heel_strike: bool,
    pub surface: SurfaceConfig,
    pub tracker: TrackerConfig,
    /// Measurement noise of the observed DOFs = this x the basis-fit residual variance
    /// (consecutive samples are correlated, so the white-noise variance is inflated).
    pub obs_noise_scale: f64,
    /// Fraction of the belief's deviation from the prior kept after one full cycle (the
    /// carry-over process model of [`crate::condition`]).
    pub carryover_per_cycle: f64,
    /// Normalise every trial's forces by its standing period before the first step (the
    /// calibration the walking-pipino README allows; used by [`crate::evaluate()`]).
    pub standing_calibration: bool,
    /// Per-channel standing scale (else one scale per foot); see [`crate::standing`].
    pub standing_calibration_per_channel: bool,
    /// BIP: white phase-acceleration noise (cycles/s^2)^2 per second.
    pub bip_phase_accel_var: f64,
    /// Ensemble size for `enkf`.
    pub enkf_members: usize,
    /// Seed of the ensemble's random numbers.
    pub seed: u64,
    /// Width factor of the von Mises basis (see [`Basis::von_mises_auto`]); kept so that a
    /// change of the number of bases keeps the width (selection).
    pub basis_width: f64,
    /// Every output sd is multiplied by this (the +-2 sd recalibration of
    /// [`crate::select`], chosen on held-out groups of the training trials).
    pub output_sd_scale: f64,
    /// Extra observed channels derived from the raw IMU ([`crate::orientation::ACC_CHANNELS`]),
    /// appended after the trial's observed channels by [`prepare_trial`].
    pub extra_observed: Vec<String>,
    /// Weight of `cip` in the `cip-trees` combination ([`crate::blend`]; 0 = trees alone,
    /// 1 = cip alone), chosen by [`crate::select`] inside the training recordings.
    pub blend_cip_weight: f64,
    /// Factor on the `cip-trees` sd ([`crate::blend`]), chosen by [`crate::select`] by the
    /// combination's held-out Gaussian NLL.
    pub blend_sd_scale: f64,
}

/// The shipped defaults. The settings of the selection grid ([`crate::select::default_grid`])
/// and the output sd scale are what grouped cross-validation chose on all 94 walking-pipino
/// development recordings (imported with docs/import/walking-pipino.toml):
/// `gaitcast train --select --out model.json <the 94 imported recordings>` (4 grouped folds)
/// chose `obs_noise_scale=30, n_bases=20, width=1, carryover_per_cycle=0.6,
/// aid_sd_scale=30 (tracker.meas_sd_scale), observe_acc=true` (inner score 0.1443; 0.1451
/// with the noise and aid scales at 10, the previous choice) and, by the least mean held-out
/// Gaussian NLL over the subject-group folds ([`crate::select::nll_sd_scale`]),
/// `output_sd_scale = 3.5` (inner +-2 sd coverage 0.812 -> 0.961). The same command with the
/// corrected heel strikes and the standing state (session 10) chose `output_sd_scale = 2.7`
/// (held-out NLL 1.512 against 1.561 at 3.5; inner coverage 0.795 -> 0.961) and
/// a cip weight and band for the combination; with the boosted trees as cip's partner
/// (session 11, 282 s) it chose `blend_cip_weight = 0.3` (inner score 0.1397 of cip alone,
/// 0.1288 of the trees alone, 0.1267 at 0.3) and `blend_sd_scale = 1.35` (held-out NLL
/// 0.786 against 0.797 at 1.2; inner coverage 0.954; docs/method.md, "cip and trees
/// combined"), which are shipped, the other settings as in session 10; it also chose width
/// 0.7 (inner score 0.1397 against 0.1400 at 1), which is not, being within the noise of the
/// folds. The accelerometer
/// channels need raw IMU axes that not every trial has, so `default()` leaves
/// `extra_observed` empty and [`TrainConfig::default_for`] adds them when every training
/// trial has the axes. Settings outside the grid were set earlier by hand.
impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            observed_names: Vec::new(),
            controlled_names: Vec::new(),
            angle_index: 0,
            velocity_index: 1,
            basis: Basis::von_mises_auto(20, 1.0),
            select_basis: false,
            candidate_n_bases: vec![8, 12, 16, 20],
            candidate_widths: vec![0.7, 1.0, 1.4],
            ridge: 1e-6,
            shrinkage: Shrinkage::LedoitWolfDiagonal,
            segmentation: ForceSegmentation::default(),
            max_step_secs: 2.0,
            step_duration_tolerance: 0.25,
            fuse_heel_strike: true,
            register_features: true,
            cip_joint: true,
            start_at_heel_strike: true,
            surface: SurfaceConfig::default(),
            tracker: TrackerConfig {
                meas_sd_scale: 30.0,
                ..TrackerConfig::default()
            },
            obs_noise_scale: 30.0,
            carryover_per_cycle: 0.6,
            standing_calibration: false,
            standing_calibration_per_channel: false,
            bip_phase_accel_var: 0.1,
            enkf_members: 32,
            seed: 7,
            basis_width: 1.0,
            output_sd_scale: 2.7,
            extra_observed: Vec::new(),
            blend_cip_weight: 0.3,
            blend_sd_scale: 1.35,
        }
    }
}

impl TrainConfig {
    /// The shipped configuration for these training trials: [`TrainConfig::default()`] with
    /// the accelerometer channels ([`crate::orientation::ACC_CHANNELS`]) observed when every
    /// trial has the raw IMU axes they are found from
    /// ([`crate::orientation::has_acc_channels`]); without them (or with no trial) the
    /// default as is. This is what the cross-validated selection chose on real recordings
    /// (see the `Default` impl).
    pub fn default_for<'a>(trials: impl IntoIterator<Item = &'a Trial>) -> TrainConfig {
        let mut cfg = TrainConfig::default();
        if crate::orientation::all_have_acc_channels(trials) {
            cfg.extra_observed = crate::orientation::ACC_CHANNELS
                .iter()
                .map(|s| s.to_string())
                .collect();
        }
        cfg
    }
}

/// What training saw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    pub trials: Vec<String>,
    pub n_steps: usize,
    /// Held-out score of each candidate basis when selection ran: (label, normalised MSE).
    pub basis_selection: Vec<(String, f64)>,
    /// The settings chosen by grouped cross-validation (`lever=value`), when it ran.
    #[serde(default)]
    pub cv_selection: Vec<String>,
}

/// A trained model (serialised as the model file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    pub format: String,
    pub format_version: u64,
    pub id: String,
    pub config: TrainConfig,
    pub observed_names: Vec<String>,
    pub controlled_names: Vec<String>,
    pub sample_rate_hz: f64,
    pub basis: Basis,
    pub prior: Prior,
    /// Basis-fit residual variance per DOF (observed then controlled), unit squared.
    pub residual_var: Vec<f64>,
    pub surface: PhaseSurface,
    pub polar: PolarPhase,
    pub clock: ClockPhase,
    pub imu_heel_strike: ImuHeelStrikeConfig,
    /// Step rate over the training steps (cycles/s): mean and sd.
    pub rate_mean_hz: f64,
    pub rate_sd_hz: f64,
    pub training: TrainingSummary,
    /// The `ridge` competitor, when it was trained ([`crate::regress`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ridge: Option<crate::regress::RidgeModel>,
    /// The `trees` regressor, when it was trained ([`crate::trees`]); the model then runs
    /// `cip-trees` live.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trees: Option<crate::trees::TreesModel>,
    /// The forces while the shank is still, from the training recordings' standing periods
    /// ([`crate::still`]); every estimator of the model gives them while standing. `None` for
    /// models saved before it existed, or when no training trial stood still for
    /// [`crate::still::MIN_STILL_SECS`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub standing: Option<crate::still::StandingForces>,
}

/// One training step: per DOF (observed then controlled) the samples, plus its phases.
#[derive(Debug, Clone)]
pub(crate) struct Step {
    pub dofs: Vec<Vec<f64>>,
    pub phase: Vec<f64>,
    pub duration_secs: f64,
}

fn names_of(trial: &Trial) -> (Vec<String>, Vec<String>) {
    (
        trial.observed.iter().map(|c| c.name.clone()).collect(),
        trial.controlled.iter().map(|c| c.name.clone()).collect(),
    )
}

fn check_names(trial: &Trial, obs: &[String], ctl: &[String]) -> Result<(), MethodError> {
    let (o, c) = names_of(trial);
    if o != obs || c != ctl {
        return Err(MethodError::BadTrial {
            trial: trial.name.clone(),
            what: format!("channels {o:?} / {c:?} do not match the model's {obs:?} / {ctl:?}"),
        });
    }
    Ok(())
}

/// A trial as the model with configuration `cfg` sees it: the extra observed channels of
/// `cfg.extra_observed` appended (the standing calibration is applied by the caller).
pub fn prepare_trial(trial: &Trial, cfg: &TrainConfig) -> Result<Trial, MethodError> {
    if cfg.extra_observed.is_empty() {
        return Ok(trial.clone());
    }
    let names: Vec<&str> = cfg.extra_observed.iter().map(|s| s.as_str()).collect();
    crate::orientation::with_extra_observed(trial, &names)
}

/// Heel strikes of a trial from its heel force channel, armed only while every other force
/// channel of the shoe is unloaded too ([`segment::heel_strikes_from_forces`]; training and
/// scoring only).
pub fn trial_heel_strikes(
    trial: &Trial,
    seg: &ForceSegmentation,
) -> Result<Vec<usize>, MethodError> {
    let h = trial.heel_index.ok_or_else(|| MethodError::BadTrial {
        trial: trial.name.clone(),
        what: "no heel_index: cannot cut steps".into(),
    })?;
    let heel = &trial
        .controlled
        .get(h)
        .ok_or_else(|| MethodError::BadTrial {
            trial: trial.name.clone(),
            what: "heel_index out of range".into(),
        })?
        .values;
    let others: Vec<&[f64]> = trial
        .controlled
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != h)
        .map(|(_, c)| c.values.as_slice())
        .collect();
    Ok(segment::heel_strikes_from_forces(
        heel,
        &others,
        trial.sample_rate_hz,
        seg,
    ))
}

/// Cuts a trial into steps between its consecutive heel strikes `hs` (sample indices, from
/// [`trial_heel_strikes`]; raw samples, phase filled later).
fn cut_steps(trial: &Trial, hs: &[usize], cfg: &TrainConfig) -> Vec<Step> {
    let rate = trial.sample_rate_hz;
    let mut out = Vec::new();
    for w in hs.windows(2) {
        let (a, b) = (w[0], w[1]);
        let dur = (b - a) as f64 / rate;
        if dur < cfg.segmentation.min_step_secs || dur > cfg.max_step_secs {
            continue;
        }
        let dofs: Vec<Vec<f64>> = trial
            .observed
            .iter()
            .chain(&trial.controlled)
            .map(|c| c.values[a..b].to_vec())
            .collect();
        out.push(Step {
            dofs,
            phase: Vec::new(),
            duration_secs: dur,
        });
    }
    out
}

fn vm_label(b: &Basis) -> String {
    match b {
        Basis::VonMises { n_bases, kappa } => format!("von_mises B={n_bases} kappa={kappa:.2}"),
        Basis::Fourier { n_harmonics } => format!("fourier K={n_harmonics}"),
    }
}

/// Weights of every step on `basis` (concatenated per DOF) and per-DOF residual variance.
pub(crate) fn fit_weights(
    steps: &[Step],
    basis: &Basis,
    ridge: f64,
) -> Result<(Vec<Vec<f64>>, Vec<f64>), MethodError> {
    let n_dof = steps.first().map(|s| s.dofs.len()).unwrap_or(0);
    let mut rss = vec![0.0; n_dof];
    let mut cnt = vec![0usize; n_dof];
    let mut all = Vec::with_capacity(steps.len());
    for s in steps {
        // every DOF of a step shares its phases: the basis rows (and, without gaps, the
        // factor of Phi^T Phi) are computed once per step (same arithmetic as Basis::fit)
        let mut design = Design::new(basis, &s.phase);
        let mut w = Vec::with_capacity(n_dof * basis.len());
        for (d, y) in s.dofs.iter().enumerate() {
            let wd = design
                .fit(y, ridge)
                .ok_or_else(|| MethodError::Numerical(format!("basis fit failed on DOF {d}")))?;
            for (k, v) in y.iter().enumerate().take(design.len()) {
                if v.is_finite() {
                    let e = design.eval(k, &wd) - v;
                    rss[d] += e * e;
                    cnt[d] += 1;
                }
            }
            w.extend(wd);
        }
        all.push(w);
    }
    let var = rss
        .iter()
        .zip(&cnt)
        .map(|(r, &c)| (r / c.max(1) as f64).max(1e-12))
        .collect();
    Ok((all, var))
}

/// Held-out score of a basis: prior from even steps; each odd step is conditioned on its
/// observed DOFs at every 4th sample and its controlled DOFs are compared over all samples.
/// Returns the mean over controlled DOFs of MSE / variance.
fn heldout_score(
    steps: &[Step],
    basis: &Basis,
    cfg: &TrainConfig,
    n_obs: usize,
) -> Result<f64, MethodError> {
    let train: Vec<Step> = steps.iter().step_by(2).cloned().collect();
    let test: Vec<&Step> = steps.iter().skip(1).step_by(2).collect();
    let (w, var) = fit_weights(&train, basis, cfg.ridge)?;
    let prior = fit_prior(&w, cfg.shrinkage)?;
    let b = basis.len();
    let n_dof = var.len();
    let mut se = vec![0.0; n_dof];
    let mut cnt = 0usize;
    let mut all_vals: Vec<Vec<f64>> = vec![Vec::new(); n_dof];
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for s in &test {
        let mut bel = Belief::from_prior(&prior);
        for k in (0..s.phase.len()).step_by(4) {
            rows.clear();
            for _ in 0..n_obs {
                rows.push(basis.row(s.phase[k]));
            }
            let obs: Vec<ObsRow<'_>> = (0..n_obs)
                .map(|d| ObsRow {
                    offset: d * b,
                    row: &rows[d],
                    value: s.dofs[d][k],
                    noise_var: cfg.obs_noise_scale * var[d],
                    phase_coef: 0.0,
                    predicted: None,
                })
                .collect();
            bel.update(&obs);
        }
        for (k, &p) in s.phase.iter().enumerate() {
            let r = basis.row(p);
            for d in n_obs..n_dof {
                let v = s.dofs[d][k];
                if v.is_finite() {
                    let (m, _) = bel.read(d * b, &r);
                    se[d] += (m - v) * (m - v);
                    all_vals[d].push(v);
                }
            }
            cnt += 1;
        }
    }
    let mut score = 0.0;
    for d in n_obs..n_dof {
        let vals = &all_vals[d];
        let mean = vals.iter().sum::<f64>() / vals.len().max(1) as f64;
        let v =
            vals.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / vals.len().max(1) as f64;
        score += se[d] / vals.len().max(1) as f64 / v.max(1e-12);
    }
    let _ = cnt;
    Ok(score / (n_dof - n_obs).max(1) as f64)
}

/// Basis, prior and residual variances, borrowed together.
pub(crate) struct BasisPrior<'a> {
    pub basis: &'a Basis,
    pub prior: &'a Prior,
    pub residual_var: &'a [f64],
}

fn model_basis_prior<'a>(
    basis: &'a Basis,
    prior: &'a Prior,
    residual_var: &'a [f64],
) -> BasisPrior<'a> {
    BasisPrior {
        basis,
        prior,
        residual_var,
    }
}

/// The template limit cycle: at `n` phases, the prior's mean and sd (including the basis-fit
/// residual) of the angle DOF `ai` and velocity DOF `vi`.
pub(crate) fn template_cycle(
    bp: &BasisPrior<'_>,
    ai: usize,
    vi: usize,
    n: usize,
) -> Vec<TemplatePoint> {
    let b = bp.basis.len();
    let nn = bp.prior.dim();
    (0..n)
        .map(|k| {
            let p = k as f64 / n as f64;
            let row = bp.basis.row(p);
            let read = |d: usize| {
                let m = crate::linalg::dot(&bp.prior.mean[d * b..(d + 1) * b], &row);
                let v = crate::linalg::quad_form_block(&bp.prior.cov, nn, d * b, &row)
                    + bp.residual_var[d];
                (m, v.max(0.0).sqrt())
            };
            let (am, asd) = read(ai);
            let (vm, vsd) = read(vi);
            TemplatePoint {
                phase: p,
                angle_mean: am,
                angle_sd: asd,
                vel_mean: vm,
                vel_sd: vsd,
            }
        })
        .collect()
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// Trains a model from trials (each must have the same observed and controlled channels and a
/// `heel_index`). Errors name the trial and what is wrong.
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn train(trials: &[Trial], cfg: &TrainConfig) -> Result<Model, MethodError> {
    let prepared: Vec<Trial> = trials
        .iter()
        .map(|t| prepare_trial(t, cfg))
        .collect::<Result<_, _>>()?;
    let trials = &prepared[..];
    let first = trials.first().ok_or_else(|| MethodError::NotEnoughSteps {
        found: 0,
        needed: 2,
        detail: "no trials given".into(),
    })?;
    let (mut obs_names, mut ctl_names) = names_of(first);
    if !cfg.observed_names.is_empty() && cfg.extra_observed.is_empty() {
        obs_names = cfg.observed_names.clone();
    }
    if !cfg.controlled_names.is_empty() {
        ctl_names = cfg.controlled_names.clone();
    }
    let n_obs = obs_names.len();
    if cfg.angle_index >= n_obs || cfg.velocity_index >= n_obs {
        return Err(MethodError::BadConfig(format!(
            "angle_index {} / velocity_index {} but only {n_obs} observed DOFs {obs_names:?}",
            cfg.angle_index, cfg.velocity_index
        )));
    }
    if ctl_names.is_empty() {
        return Err(MethodError::BadConfig("no controlled DOFs".into()));
    }
    let rate = first.sample_rate_hz;
    let mut steps = Vec::new();
    let mut trial_names = Vec::new();
    let mut heel_strikes = Vec::with_capacity(trials.len());
    for t in trials {
        t.validate()?;
        check_names(t, &obs_names, &ctl_names)?;
        if (t.sample_rate_hz - rate).abs() > 1e-6 * rate {
            return Err(MethodError::BadTrial {
                trial: t.name.clone(),
                what: format!(
                    "sample rate {} Hz differs from {} Hz",
                    t.sample_rate_hz, rate
                ),
            });
        }
        let hs = trial_heel_strikes(t, &cfg.segmentation)?;
        steps.extend(cut_steps(t, &hs, cfg));
        heel_strikes.push(hs);
        trial_names.push(t.name.clone());
    }
    // Keep steps whose duration is within `step_duration_tolerance` of the median (drops the
    // first and last steps of a walk, stops and pauses).
    let mut durs: Vec<f64> = steps.iter().map(|s| s.duration_secs).collect();
    durs.sort_by(|a, b| a.total_cmp(b));
    if let Some(&med) = durs.get(durs.len() / 2) {
        let tol = cfg.step_duration_tolerance;
        steps.retain(|s| (s.duration_secs - med).abs() <= tol * med);
    }
    if steps.len() < 4 {
        return Err(MethodError::NotEnoughSteps {
            found: steps.len(),
            needed: 4,
            detail: format!(
                "heel strikes from the heel channel of {} trials, steps {}..{} s",
                trials.len(),
                cfg.segmentation.min_step_secs,
                cfg.max_step_secs
            ),
        });
    }
    let (ai, vi) = (cfg.angle_index, cfg.velocity_index);
    // Feature anchors: mean relative position of the features over the steps.
    let feats: Vec<Option<(usize, usize)>> = steps
        .iter()
        .map(|s| phase::step_features(&s.dofs[ai], &s.dofs[vi]))
        .collect();
    let (mut f1, mut f2, mut nf) = (0.0, 0.0, 0usize);
    for (s, f) in steps.iter().zip(&feats) {
        if let Some((a, b)) = f {
            let len = s.dofs[0].len() as f64;
            f1 += *a as f64 / len;
            f2 += *b as f64 / len;
            nf += 1;
        }
    }
    let anchors = if nf > 0 {
        FeatureAnchors {
            min_angle: f1 / nf as f64,
            peak_swing_vel: f2 / nf as f64,
        }
    } else {
        FeatureAnchors {
            min_angle: 0.6,
            peak_swing_vel: 0.8,
        }
    };
    for (s, f) in steps.iter_mut().zip(&feats) {
        s.phase = phase::register_step(
            s.dofs[0].len(),
            if cfg.register_features { *f } else { None },
            &anchors,
        );
    }
    // Basis.
    let mut basis = cfg.basis;
    let mut selection = Vec::new();
    if cfg.select_basis && steps.len() >= 6 {
        let mut best = (f64::INFINITY, basis);
        for &nb in &cfg.candidate_n_bases {
            for &wf in &cfg.candidate_widths {
                let cand = Basis::von_mises_auto(nb, wf);
                let score = heldout_score(&steps, &cand, cfg, n_obs)?;
                selection.push((vm_label(&cand), score));
                if score < best.0 {
                    best = (score, cand);
                }
            }
        }
        basis = best.1;
    }
    let (weights, residual_var) = fit_weights(&steps, &basis, cfg.ridge)?;
    let prior = fit_prior(&weights, cfg.shrinkage)?;
    // Phase portrait, polar and surface.
    let mut angles = Vec::new();
    let mut vels = Vec::new();
    let mut samples = Vec::new();
    for s in &steps {
        for k in 0..s.phase.len() {
            angles.push(s.dofs[ai][k]);
            vels.push(s.dofs[vi][k]);
            samples.push((s.dofs[ai][k], s.dofs[vi][k], s.phase[k]));
        }
    }
    let norm = PortraitNorm::fit(&angles, &vels);
    let hs_u: Vec<f64> = steps
        .iter()
        .map(|s| norm.polar(s.dofs[ai][0], s.dofs[vi][0]).0)
        .collect();
    let polar = PolarPhase {
        norm,
        offset: phase::circular_mean_sd(&hs_u).0,
    };
    let template = template_cycle(
        &model_basis_prior(&basis, &prior, &residual_var),
        ai,
        vi,
        200,
    );
    let surface = PhaseSurface::from_template(norm, &template, anchors, &cfg.surface);
    // IMU heel-strike detector: arm at 40 % of the median swing peak; learn where it fires.
    let peaks: Vec<f64> = steps
        .iter()
        .map(|s| {
            s.dofs[vi]
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    let imu_hs = ImuHeelStrikeConfig {
        swing_threshold_dps: 0.4 * segment::percentile(&peaks, 50.0),
        min_step_secs: cfg.segmentation.min_step_secs,
    };
    let mut det_phases = Vec::new();
    for (t, hs) in trials.iter().zip(&heel_strikes) {
        let imu = segment::imu_heel_strikes(&t.observed[vi].values, rate, imu_hs);
        for w in hs.windows(2) {
            let len = (w[1] - w[0]) as f64;
            if len / rate > cfg.max_step_secs {
                continue;
            }
            // the detection nearest to this heel strike, within half a step
            if let Some(&d) = imu.iter().min_by_key(|&&d| (d as i64 - w[0] as i64).abs()) {
                let off = (d as f64 - w[0] as f64) / len;
                if off.abs() < 0.5 {
                    det_phases.push(off);
                }
            }
        }
    }
    let (detector_phase, detector_phase_sd) = if det_phases.is_empty() {
        (0.0, 0.1)
    } else {
        let (m, sd) = phase::circular_mean_sd(&det_phases);
        (phase::wrap01(m), sd)
    };
    let durs: Vec<f64> = steps.iter().map(|s| s.duration_secs).collect();
    let rates: Vec<f64> = durs.iter().map(|d| 1.0 / d).collect();
    let rate_mean = rates.iter().sum::<f64>() / rates.len() as f64;
    let rate_sd = (rates
        .iter()
        .map(|r| (r - rate_mean) * (r - rate_mean))
        .sum::<f64>()
        / (rates.len() - 1).max(1) as f64)
        .sqrt();
    let clock = ClockPhase {
        detector_phase,
        detector_phase_sd,
        mean_step_secs: durs.iter().sum::<f64>() / durs.len() as f64,
        min_step_secs: cfg.segmentation.min_step_secs,
        max_step_secs: cfg.max_step_secs,
    };
    let mut model = Model {
        format: MODEL_FORMAT.to_string(),
        format_version: MODEL_FORMAT_VERSION,
        id: String::new(),
        config: cfg.clone(),
        observed_names: obs_names,
        controlled_names: ctl_names,
        sample_rate_hz: rate,
        basis,
        prior,
        residual_var,
        surface,
        polar,
        clock,
        imu_heel_strike: imu_hs,
        rate_mean_hz: rate_mean,
        rate_sd_hz: rate_sd,
        training: TrainingSummary {
            trials: trial_names,
            n_steps: steps.len(),
            basis_selection: selection,
            cv_selection: Vec::new(),
        },
        ridge: None,
        trees: None,
        standing: crate::still::StandingForces::fit(
            trials,
            cfg.velocity_index,
            crate::standing::StandingCalibration::default().motion_threshold_dps,
            cfg.max_step_secs,
        ),
    };
    let body = serde_json::to_vec(&model).map_err(|e| MethodError::ModelParse(e.to_string()))?;
    model.id = format!("cip-{:016x}", fnv1a(&body));
    Ok(model)
}

impl Model {
    /// The model file (pretty JSON).
    pub fn to_json(&self) -> Result<String, MethodError> {
        serde_json::to_string_pretty(self).map_err(|e| MethodError::ModelParse(e.to_string()))
    }

    /// Loads a model file: checks the `format` marker and version first, then the schema and
    /// the internal sizes. Truncated or malformed JSON reports its line and column.
    pub fn from_json(s: &str) -> Result<Model, MethodError> {
        let v: serde_json::Value = serde_json::from_str(s).map_err(|e| {
            MethodError::ModelParse(format!("{e} (line {}, column {})", e.line(), e.column()))
        })?;
        let format = v
            .get("format")
            .and_then(|f| f.as_str())
            .unwrap_or("<missing>");
        if format != MODEL_FORMAT {
            return Err(MethodError::WrongFormat(format.to_string()));
        }
        let ver = v
            .get("format_version")
            .and_then(|f| f.as_u64())
            .ok_or_else(|| {
                MethodError::ModelParse("missing or non-integer `format_version`".into())
            })?;
        if ver > MODEL_FORMAT_VERSION {
            return Err(MethodError::FutureVersion {
                found: ver,
                supported: MODEL_FORMAT_VERSION,
            });
        }
        let m: Model =
            serde_json::from_value(v).map_err(|e| MethodError::ModelParse(e.to_string()))?;
        m.check()?;
        Ok(m)
    }

    fn check(&self) -> Result<(), MethodError> {
        let b = self.basis.len();
        let d = self.observed_names.len() + self.controlled_names.len();
        let n = b * d;
        let bad = |w: String| Err(MethodError::ModelInconsistent(w));
        if b == 0 {
            return bad("empty basis".into());
        }
        if self.prior.mean.len() != n || self.prior.cov.len() != n * n {
            return bad(format!(
                "prior has {} means / {} covariance entries, expected {n} / {}",
                self.prior.mean.len(),
                self.prior.cov.len(),
                n * n
            ));
        }
        if self.residual_var.len() != d {
            return bad(format!(
                "residual_var has {} entries, expected {d}",
                self.residual_var.len()
            ));
        }
        if self.surface.cos.len() != self.surface.n_nodes * self.surface.n_nodes
            || self.surface.sin.len() != self.surface.cos.len()
        {
            return bad("phase surface grid size does not match n_nodes^2".into());
        }
        if self.config.angle_index >= self.observed_names.len()
            || self.config.velocity_index >= self.observed_names.len()
        {
            return bad("angle/velocity index outside the observed DOFs".into());
        }
        if !(self.sample_rate_hz > 0.0) {
            return bad(format!("sample rate {}", self.sample_rate_hz));
        }
        if let Some(r) = &self.ridge {
            r.check(self.observed_names.len(), self.controlled_names.len())
                .or_else(bad)?;
        }
        if let Some(t) = &self.trees {
            t.check(self.observed_names.len(), self.controlled_names.len())
                .or_else(bad)?;
        }
        Ok(())
    }

    /// The method the live path runs with this model at a forecast `horizon_ms` ahead:
    /// `cip-trees` ([`crate::blend`]) when the model carries boosted trees trained for that
    /// horizon ([`crate::regress::train_with_regressors`]), else `cip`.
    pub fn live_method(&self, horizon_ms: f64) -> PhaseMethod {
        let want = (horizon_ms / 1000.0 * self.sample_rate_hz).round();
        match &self.trees {
            Some(t) if horizon_ms.is_finite() && t.horizon_samples as f64 == want => {
                PhaseMethod::CipTrees
            }
            _ => PhaseMethod::Cip,
        }
    }

    pub fn id(&self) -> &str {
        &self.id
    }
    pub fn observed_names(&self) -> &[String] {
        &self.observed_names
    }
    pub fn controlled_names(&self) -> &[String] {
        &self.controlled_names
    }
    /// Number of weights per DOF.
    pub fn n_bases(&self) -> usize {
        self.basis.len()
    }
}
