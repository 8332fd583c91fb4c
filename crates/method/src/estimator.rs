//! Live estimators: one per leg, fed one sample of the observed DOFs at a time.
//!
//! - `cip`: Phase Projection ([`crate::phase::PhaseSurface`]) through the phase tracker, then
//!   the Kalman conditioning of [`crate::condition`] on all observed DOFs at that phase.
//! - `cip-polar`: the same with the polar-angle phase.
//! - `bip`, `enkf`: see [`crate::bip`].
//! - `mean`: the prior mean at the time-normalised phase since the last IMU heel strike; it
//!   uses no IMU value except the heel-strike detector, so every method must beat it.
//!
//! Every estimator reports the controlled DOFs now and at `horizon_ms` ahead
//! (phase + rate x horizon), as mean and sd; the sd includes the basis-fit residual variance
//! of the DOF so that it describes where a measurement is expected to fall.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::condition::{Belief, ObsRow};
use crate::phase::{ClockState, PhaseTracker};
use crate::segment::ImuHeelStrike;
use crate::{MethodError, Model};

/// The phase estimator (and filter) of an [`Estimator`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PhaseMethod {
    /// Phase Projection + Kalman conditioning (the thesis' method).
    #[serde(rename = "cip")]
    Cip,
    /// Polar-angle phase + Kalman conditioning.
    #[serde(rename = "cip-polar")]
    CipPolar,
    /// Bayesian Interaction Primitives (EKF over phase, phase rate and weights).
    #[serde(rename = "bip")]
    Bip,
    /// Ensemble BIP (ensemble Kalman filter).
    #[serde(rename = "enkf")]
    Enkf,
    /// Prior mean at the time-normalised phase (no conditioning).
    #[serde(rename = "mean")]
    Mean,
    /// Learned competitor: ridge regression from phase-aligned IMU windows
    /// ([`crate::regress`]); not in [`PhaseMethod::ALL`] (it needs its own training).
    #[serde(rename = "ridge")]
    Ridge,
    /// Learned competitor: gradient-boosted trees from the IMU window ([`crate::trees`]);
    /// not in [`PhaseMethod::ALL`] (it needs its own training).
    #[serde(rename = "trees")]
    Trees,
    /// `cip` and `trees` combined with the weight the selection chose ([`crate::blend`]);
    /// not in [`PhaseMethod::ALL`] (it needs the trees' training). What runs live.
    #[serde(rename = "cip-trees")]
    CipTrees,
}

impl PhaseMethod {
    pub const ALL: [PhaseMethod; 5] = [
        PhaseMethod::Cip,
        PhaseMethod::CipPolar,
        PhaseMethod::Bip,
        PhaseMethod::Enkf,
        PhaseMethod::Mean,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            PhaseMethod::Cip => "cip",
            PhaseMethod::CipPolar => "cip-polar",
            PhaseMethod::Bip => "bip",
            PhaseMethod::Enkf => "enkf",
            PhaseMethod::Mean => "mean",
            PhaseMethod::Ridge => "ridge",
            PhaseMethod::Trees => "trees",
            PhaseMethod::CipTrees => "cip-trees",
        }
    }
}

impl fmt::Display for PhaseMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for PhaseMethod {
    type Err = MethodError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PhaseMethod::ALL
            .into_iter()
            .chain([
                PhaseMethod::Ridge,
                PhaseMethod::Trees,
                PhaseMethod::CipTrees,
            ])
            .find(|m| m.as_str() == s.trim())
            .ok_or_else(|| MethodError::UnknownMethod(s.to_string()))
    }
}

/// A scalar Gaussian: mean and standard deviation in the DOF's unit. It is the wire's
/// `{mean, sd}` type itself (one type from the estimator to the browser), named for what it
/// is here.
pub use gaitcast_wire::Estimate as Gaussian;

/// What an estimator that chooses among per-condition experts (a model library) recognises:
/// the active expert's condition label and each expert's weight in 0..1, library order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConditionReadout {
    pub condition: String,
    pub weights: Vec<(String, f64)>,
}

/// The estimator's output for one sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct StepEstimate {
    /// Phase in [0, 1), 0 = heel strike; NaN before the estimator has a phase.
    pub phase: f64,
    /// Phase rate (cycles/s).
    pub phase_rate_hz: f64,
    /// The IMU-only detector saw a heel strike on this sample.
    pub heel_strike: bool,
    /// Controlled DOFs now, in [`Model::controlled_names`] order.
    pub now: Vec<Gaussian>,
    /// Controlled DOFs at the horizon ahead.
    pub ahead: Vec<Gaussian>,
    /// How well the observations fit the model: the normalised innovation squared of the
    /// observed channels, `nu^T S^-1 nu / m` (`m` = observed, non-gap channels this sample),
    /// averaged over an exponential window of [`FIT_NIS_WINDOW_SECS`] (about three strides).
    /// About 1 when the observations behave as the model expects; much larger when they do
    /// not (a shifted or flipped mount, another walking condition, a lost phase lock).
    /// NaN until the estimator has made [`FIT_NIS_MIN_SECS`] of updates, and always NaN for
    /// the `mean` template, which has no innovation.
    pub fit_nis: f64,
}

/// Time constant of the exponential window of [`StepEstimate::fit_nis`] (s).
pub const FIT_NIS_WINDOW_SECS: f64 = 3.0;
/// Updates needed before [`StepEstimate::fit_nis`] is defined (s of observed samples).
pub const FIT_NIS_MIN_SECS: f64 = 0.5;

/// The running [`StepEstimate::fit_nis`]: a bias-corrected exponential average of the
/// per-sample `NIS / m` over [`FIT_NIS_WINDOW_SECS`]. Samples without an observation (gaps,
/// before the filter starts) leave it unchanged.
#[derive(Debug, Clone, PartialEq)]
pub struct FitMonitor {
    alpha: f64,
    num: f64,
    den: f64,
    count: usize,
    min_count: usize,
}

impl FitMonitor {
    pub fn new(sample_rate_hz: f64) -> Self {
        let dt = 1.0 / sample_rate_hz.max(1e-9);
        FitMonitor {
            alpha: (dt / FIT_NIS_WINDOW_SECS).clamp(1e-6, 1.0),
            num: 0.0,
            den: 0.0,
            count: 0,
            min_count: (FIT_NIS_MIN_SECS / dt).ceil() as usize,
        }
    }

    /// Adds one sample's `(nu^T S^-1 nu, m)`; `None` (no observation) changes nothing.
    pub fn push(&mut self, nis: Option<(f64, usize)>) {
        let Some((q, m)) = nis else { return };
        if m == 0 || !q.is_finite() {
            return;
        }
        let a = self.alpha;
        self.num = (1.0 - a) * self.num + a * q / m as f64;
        self.den = (1.0 - a) * self.den + a;
        self.count += 1;
    }

    /// The windowed mean, NaN until defined.
    pub fn value(&self) -> f64 {
        if self.count >= self.min_count && self.den > 0.0 {
            self.num / self.den
        } else {
            f64::NAN
        }
    }

    pub fn reset(&mut self) {
        self.num = 0.0;
        self.den = 0.0;
        self.count = 0;
    }
}

/// A causal, per-leg estimator. `observed` is one sample of the observed DOFs in
/// [`Model::observed_names`] order; NaN entries are gaps (predict only).
pub trait Estimator: Send {
    fn step(&mut self, observed: &[f64]) -> StepEstimate;
    /// Forgets everything since construction (back to the prior).
    fn reset(&mut self);
    /// The recognised walking condition after the last step, for an estimator over
    /// per-condition experts; `None` (the default) for a single model.
    fn condition(&self) -> Option<ConditionReadout> {
        None
    }
    /// Takes a new weight prior (same size as the model's; [`crate::adapt`]): the belief's
    /// weight mean moves by the change of the prior mean and the carry-over relaxation
    /// then pulls toward the new prior. Returns false (the default) if this estimator
    /// cannot adapt.
    fn adapt_prior(&mut self, _prior: &crate::prior::Prior) -> bool {
        false
    }
}

impl Model {
    /// Builds a live estimator with a forecast `horizon_ms` ahead (>= 0); with the model's
    /// standing forces, if it has them, while the shank is still ([`crate::still`]).
    pub fn estimator(
        &self,
        method: PhaseMethod,
        horizon_ms: f64,
    ) -> Result<Box<dyn Estimator>, MethodError> {
        if !(horizon_ms >= 0.0 && horizon_ms.is_finite()) {
            return Err(MethodError::BadConfig(format!(
                "horizon_ms must be >= 0, got {horizon_ms}"
            )));
        }
        let h = horizon_ms / 1000.0;
        let inner = self.walking_estimator(method, h)?;
        Ok(match &self.standing {
            Some(f) => Box::new(crate::still::StandingAware::new(
                inner,
                f,
                self.config.velocity_index,
                self.sample_rate_hz,
            )),
            None => inner,
        })
    }

    /// The estimator of `method` without the standing state (`horizon_secs` >= 0).
    fn walking_estimator(
        &self,
        method: PhaseMethod,
        h: f64,
    ) -> Result<Box<dyn Estimator>, MethodError> {
        Ok(match method {
            PhaseMethod::Cip if self.config.cip_joint => {
                Box::new(crate::bip::BipEstimator::with_aid(
                    self.clone(),
                    h,
                    crate::bip::PhaseAid::Projection,
                )?)
            }
            PhaseMethod::CipPolar if self.config.cip_joint => Box::new(
                crate::bip::BipEstimator::with_aid(self.clone(), h, crate::bip::PhaseAid::Polar)?,
            ),
            PhaseMethod::Cip => Box::new(CipEstimator::new(self.clone(), true, h)),
            PhaseMethod::CipPolar => Box::new(CipEstimator::new(self.clone(), false, h)),
            PhaseMethod::Mean => Box::new(MeanEstimator::new(self.clone(), h)),
            PhaseMethod::Bip => Box::new(crate::bip::BipEstimator::new(self.clone(), h)?),
            PhaseMethod::Enkf => Box::new(crate::bip::EnkfEstimator::new(self.clone(), h)?),
            PhaseMethod::Ridge => {
                let r = crate::regress::RidgeEstimator::new(self.clone())?;
                let have = self.ridge.as_ref().map_or(0, |r| r.horizon_samples);
                self.check_horizon("the ridge regressor was", have, h)?;
                Box::new(r)
            }
            PhaseMethod::Trees => {
                let t = crate::trees::TreesEstimator::new(self.clone())?;
                let have = self.trees.as_ref().map_or(0, |t| t.horizon_samples);
                self.check_horizon("the boosted trees were", have, h)?;
                Box::new(t)
            }
            PhaseMethod::CipTrees => Box::new(crate::blend::BlendEstimator::new(
                self.walking_estimator(PhaseMethod::Cip, h)?,
                self.walking_estimator(PhaseMethod::Trees, h)?,
                self.config.blend_cip_weight,
                self.config.blend_sd_scale,
            )),
        })
    }

    /// A regressor trained for `have_samples` ahead refuses a forecast `h_secs` ahead that
    /// rounds to another number of samples.
    fn check_horizon(
        &self,
        what: &str,
        have_samples: usize,
        h_secs: f64,
    ) -> Result<(), MethodError> {
        let want = (h_secs * self.sample_rate_hz).round() as usize;
        if want == have_samples {
            Ok(())
        } else {
            Err(MethodError::BadConfig(format!(
                "{what} trained for a {have_samples}-sample horizon, asked for {want}"
            )))
        }
    }

    /// Offset of DOF `d` (observed first, then controlled) in the weight vector.
    pub fn dof_offset(&self, d: usize) -> usize {
        d * self.basis.len()
    }

    /// Reads the controlled DOFs at `phase` from a weight belief (sd includes residual noise).
    pub(crate) fn read_controlled(
        &self,
        bel: &Belief,
        phase: f64,
        row: &mut [f64],
        state_offset: usize,
        out: &mut Vec<Gaussian>,
    ) {
        out.clear();
        out.reserve_exact(self.controlled_names.len());
        if !phase.is_finite() {
            out.extend(self.controlled_names.iter().map(|_| Gaussian {
                mean: f64::NAN,
                sd: f64::NAN,
            }));
            return;
        }
        self.basis.row_into(phase, row);
        let n_obs = self.observed_names.len();
        let k = self.config.output_sd_scale;
        for c in 0..self.controlled_names.len() {
            let d = n_obs + c;
            let (m, v) = bel.read(state_offset + self.dof_offset(d), row);
            out.push(Gaussian {
                mean: m,
                sd: k * (v + self.residual_var[d]).sqrt(),
            });
        }
    }
}

/// Phase Projection (or polar) + Kalman conditioning.
pub struct CipEstimator {
    model: Model,
    projection: bool,
    horizon_secs: f64,
    dt_secs: f64,
    tracker: PhaseTracker,
    belief: Belief,
    hs: ImuHeelStrike,
    rows: Vec<Vec<f64>>,
    scratch: Vec<f64>,
    noise: Vec<f64>,
    fit: FitMonitor,
}

impl CipEstimator {
    pub fn new(model: Model, projection: bool, horizon_secs: f64) -> Self {
        let b = model.basis.len();
        let n_obs = model.observed_names.len();
        let noise = (0..n_obs)
            .map(|d| model.config.obs_noise_scale * model.residual_var[d])
            .collect();
        CipEstimator {
            tracker: PhaseTracker::new(model.config.tracker, model.rate_mean_hz, model.rate_sd_hz),
            belief: Belief::from_prior(&model.prior),
            hs: ImuHeelStrike::new(model.imu_heel_strike, model.sample_rate_hz),
            dt_secs: 1.0 / model.sample_rate_hz,
            rows: vec![vec![0.0; b]; 1],
            scratch: vec![0.0; b],
            noise,
            fit: FitMonitor::new(model.sample_rate_hz),
            projection,
            horizon_secs,
            model,
        }
    }
}

impl Estimator for CipEstimator {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        let m = &self.model;
        let (ai, vi) = (m.config.angle_index, m.config.velocity_index);
        let a = observed.get(ai).copied().unwrap_or(f64::NAN);
        let v = observed.get(vi).copied().unwrap_or(f64::NAN);
        let heel_strike = self.hs.step(v);
        let (z, sd, conf) = if !(a.is_finite() && v.is_finite()) {
            (f64::NAN, 1.0, 0.0)
        } else if self.projection {
            let (z, c) = m.surface.project(a, v);
            (z, m.surface.phase_sd_at(z), c)
        } else {
            (m.polar.phase(a, v), 0.02, 1.0)
        };
        let hs_meas = if heel_strike && m.config.fuse_heel_strike {
            (
                m.clock.detector_phase,
                m.clock.detector_phase_sd.max(0.01) / m.config.tracker.meas_sd_scale,
                1.0,
            )
        } else {
            (f64::NAN, 1.0, 0.0)
        };
        let (phase, adv) = self
            .tracker
            .step_multi(&[(z, sd, conf), hs_meas], self.dt_secs);
        let mut out = StepEstimate {
            phase,
            phase_rate_hz: self.tracker.rate_hz,
            heel_strike,
            now: Vec::new(),
            ahead: Vec::new(),
            fit_nis: f64::NAN,
        };
        if phase.is_finite() {
            self.belief
                .relax_toward(&m.prior, m.config.carryover_per_cycle, adv);
            m.basis.row_into(phase, &mut self.rows[0]);
            let row = &self.rows[0];
            let n_obs = m.observed_names.len();
            let mut obs: [ObsRow<'_>; 16] = [ObsRow {
                offset: 0,
                row,
                value: f64::NAN,
                noise_var: 1.0,
                phase_coef: 0.0,
                predicted: None,
            }; 16];
            let k = n_obs.min(16);
            for (d, o) in obs.iter_mut().enumerate().take(k) {
                *o = ObsRow {
                    offset: m.dof_offset(d),
                    row,
                    value: observed.get(d).copied().unwrap_or(f64::NAN),
                    noise_var: self.noise[d],
                    phase_coef: 0.0,
                    predicted: None,
                };
            }
            self.belief.update(&obs[..k]);
            self.fit.push(self.belief.last_nis());
        }
        out.fit_nis = self.fit.value();
        m.read_controlled(&self.belief, phase, &mut self.scratch, 0, &mut out.now);
        let ahead_phase = crate::phase::wrap01(phase + out.phase_rate_hz * self.horizon_secs);
        m.read_controlled(
            &self.belief,
            if phase.is_finite() {
                ahead_phase
            } else {
                f64::NAN
            },
            &mut self.scratch,
            0,
            &mut out.ahead,
        );
        out
    }

    fn reset(&mut self) {
        self.tracker.reset();
        self.belief = Belief::from_prior(&self.model.prior);
        self.hs.reset();
        self.fit.reset();
    }
}

/// The `mean` baseline.
pub struct MeanEstimator {
    model: Model,
    horizon_secs: f64,
    dt_secs: f64,
    clock: ClockState,
    hs: ImuHeelStrike,
    belief: Belief,
    scratch: Vec<f64>,
}

impl MeanEstimator {
    pub fn new(model: Model, horizon_secs: f64) -> Self {
        MeanEstimator {
            clock: ClockState::new(model.clock),
            hs: ImuHeelStrike::new(model.imu_heel_strike, model.sample_rate_hz),
            belief: Belief::from_prior(&model.prior),
            dt_secs: 1.0 / model.sample_rate_hz,
            scratch: vec![0.0; model.basis.len()],
            horizon_secs,
            model,
        }
    }
}

impl Estimator for MeanEstimator {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        let v = observed
            .get(self.model.config.velocity_index)
            .copied()
            .unwrap_or(f64::NAN);
        let heel_strike = self.hs.step(v);
        let (clock_phase, rate) = self.clock.step(heel_strike, self.dt_secs);
        // Before the first detection (standing), hold the heel-strike phase.
        let phase = if clock_phase.is_finite() {
            clock_phase
        } else {
            0.0
        };
        let mut out = StepEstimate {
            phase,
            phase_rate_hz: rate,
            heel_strike,
            now: Vec::new(),
            ahead: Vec::new(),
            // the template has no innovation
            fit_nis: f64::NAN,
        };
        self.model
            .read_controlled(&self.belief, phase, &mut self.scratch, 0, &mut out.now);
        let ahead = crate::phase::wrap01(phase + rate * self.horizon_secs);
        self.model
            .read_controlled(&self.belief, ahead, &mut self.scratch, 0, &mut out.ahead);
        out
    }

    fn reset(&mut self) {
        self.clock.reset();
        self.hs.reset();
    }
}
