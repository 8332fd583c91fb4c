//! Bayesian Interaction Primitives (thesis 2.4, as READING-NOTES corrects it) and its ensemble
//! variant, on the same cyclic basis and prior as CIP.
//!
//! BIP state `s = [phase (cycles), phase rate (cycles/s), w]`. Constant-velocity model:
//! `phase_t = phase_{t-1} + dt rate_{t-1}`, rate and weights constant, process noise on the
//! phase block only, `Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]` (white phase acceleration with
//! intensity `q` = `bip_phase_accel_var`). The weights additionally relax toward the prior by
//! the carry-over model of [`crate::condition`]. Measurement `z_d = Phi(phase)^T w_d` for the
//! observed DOFs, Jacobian `H = [Phi'(phase)^T w_d, 0, Phi(phase)^T in block d]`. The phase is
//! taken mod 1 after predict and update (the periodic basis makes that exact), the rate is
//! clamped to [0.2, 2.5] Hz. Both filters start at the first IMU heel strike with the
//! detector's training phase; before it they hold the prior at that phase.
//!
//! Ensemble BIP: `E` members `[phase, rate, w]` drawn from the prior, propagated with the same
//! model plus sampled process noise, updated with perturbed observations (noise drawn with the
//! measurement *standard deviation*), gain `K = A (HA)^T / (E-1) S^-1`. Phase anomalies are
//! cyclic differences from the circular mean; each member wraps on its own.

use crate::condition::{Belief, ObsRow};
use crate::estimator::{Estimator, FitMonitor, Gaussian, StepEstimate};
use crate::linalg;
use crate::phase::{circular_mean_sd, wrap01, wrap_diff};
use crate::segment::ImuHeelStrike;
use crate::{MethodError, Model};

const MIN_RATE_HZ: f64 = 0.2;
const MAX_RATE_HZ: f64 = 2.5;

/// Where the EKF gets a direct phase measurement from, besides the observed DOFs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhaseAid {
    /// None: plain BIP.
    None,
    /// Phase Projection (the joint CIP filter).
    Projection,
    /// Polar angle of the phase portrait.
    Polar,
}

/// The BIP EKF (optionally aided by a phase measurement: the joint CIP filter).
pub struct BipEstimator {
    aid: PhaseAid,
    pending_dphase: f64,
    model: Model,
    horizon_secs: f64,
    dt_secs: f64,
    hs: ImuHeelStrike,
    state: Option<Belief>,
    row: Vec<f64>,
    drow: Vec<f64>,
    scratch: Vec<f64>,
    noise: Vec<f64>,
    fit: FitMonitor,
}

impl BipEstimator {
    pub fn new(model: Model, horizon_secs: f64) -> Result<Self, MethodError> {
        Self::with_aid(model, horizon_secs, PhaseAid::None)
    }

    /// An EKF whose phase is also measured by `aid` (and, when aided, by the IMU heel-strike
    /// detector at its training phase). Aided filters start at once from the aid's phase.
    pub fn with_aid(model: Model, horizon_secs: f64, aid: PhaseAid) -> Result<Self, MethodError> {
        let b = model.basis.len();
        let noise = (0..model.observed_names.len())
            .map(|d| model.config.obs_noise_scale * model.residual_var[d])
            .collect();
        Ok(BipEstimator {
            aid,
            pending_dphase: 0.0,
            hs: ImuHeelStrike::new(model.imu_heel_strike, model.sample_rate_hz),
            dt_secs: 1.0 / model.sample_rate_hz,
            state: None,
            row: vec![0.0; b],
            drow: vec![0.0; b],
            scratch: vec![0.0; b],
            noise,
            fit: FitMonitor::new(model.sample_rate_hz),
            horizon_secs,
            model,
        })
    }

    /// The filter's start: phase at the detector's training phase (sd `phase_sd`), rate at
    /// the training mean, weights at the prior. State `[phase, rate, w]` (`2 + D B`), kept
    /// as [`Kept::HeadAndBlocks`](crate::condition::Kept): lead = phase and rate, one head
    /// block per observed DOF, one
    /// block per controlled DOF (no observation touches those, so the covariance between
    /// two controlled DOFs is not needed; see [`crate::condition::Kept`]).
    fn initial(&self, phase: f64, phase_sd: f64) -> Option<Belief> {
        let n = self.model.prior.dim();
        let nn = n + 2;
        let mut mean = vec![0.0; nn];
        mean[0] = phase;
        mean[1] = self.model.rate_mean_hz;
        mean[2..].copy_from_slice(&self.model.prior.mean);
        let mut cov = vec![0.0; nn * nn];
        cov[0] = phase_sd * phase_sd;
        cov[nn + 1] = self.model.rate_sd_hz.max(0.02).powi(2);
        for i in 0..n {
            cov[(i + 2) * nn + 2..(i + 2) * nn + 2 + n]
                .copy_from_slice(&self.model.prior.cov[i * n..(i + 1) * n]);
        }
        let b = self.model.basis.len();
        let head = 2 + self.model.observed_names.len() * b;
        let mut bel = Belief::with_blocks(mean, cov, 2, head, b)?;
        bel.phase_index = Some(0);
        Some(bel)
    }

    fn predict(&mut self) {
        let dt = self.dt_secs;
        let q = self.model.config.bip_phase_accel_var;
        let rho = self.model.config.carryover_per_cycle;
        let prior = &self.model.prior;
        let Some(s) = self.state.as_mut() else { return };
        let rate = s.mean[1];
        s.mean[0] += dt * rate;
        // P <- F P F^T + Q, F = I + dt e0 e1^T
        s.predict_phase_rate(dt, q);
        // carry-over relaxation of the weight block, applied in batches of >= 0.05 cycles
        // (a^x a^y = a^(x+y), so batching only delays it by a few samples; it saves an n^2 pass
        // on most samples)
        self.pending_dphase += (rate * dt).max(0.0);
        let dphase = self.pending_dphase;
        if dphase >= 0.05 && rho < 1.0 {
            self.pending_dphase = 0.0;
            let a = rho.max(0.0).powf(dphase);
            s.relax_weights(prior, 2, a);
        }
        s.mean[0] = wrap01(s.mean[0]);
    }
}

impl Estimator for BipEstimator {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        let vi = self.model.config.velocity_index;
        let v = observed.get(vi).copied().unwrap_or(f64::NAN);
        let heel_strike = self.hs.step(v);
        let ai = self.model.config.angle_index;
        let a = observed.get(ai).copied().unwrap_or(f64::NAN);
        // the aid's phase measurement: (phase, sd)
        let aid = match self.aid {
            PhaseAid::None => None,
            _ if !(a.is_finite() && v.is_finite()) => None,
            PhaseAid::Projection => {
                let (z, conf) = self.model.surface.project(a, v);
                (conf >= self.model.config.tracker.min_confidence).then(|| {
                    (
                        z,
                        (self.model.surface.phase_sd_at(z)
                            * self.model.config.tracker.meas_sd_scale)
                            .max(self.model.config.tracker.min_meas_sd),
                    )
                })
            }
            PhaseAid::Polar => Some((self.model.polar.phase(a, v), 0.05)),
        };
        if self.state.is_none() {
            if heel_strike && (self.aid == PhaseAid::None || self.model.config.start_at_heel_strike)
            {
                self.state = self.initial(self.model.clock.detector_phase, 0.02);
            } else if let (Some((z, sd)), false) = (aid, self.model.config.start_at_heel_strike) {
                self.state = self.initial(z, sd);
            }
        }
        self.predict();
        let b = self.model.basis.len();
        let hs_aid = (heel_strike
            && self.aid != PhaseAid::None
            && self.model.config.fuse_heel_strike)
            .then(|| {
                (
                    self.model.clock.detector_phase,
                    self.model.clock.detector_phase_sd.max(0.01),
                )
            });
        if let Some(s) = self.state.as_mut() {
            let phase = s.mean[0];
            self.model
                .basis
                .row_and_d_row_into(phase, &mut self.row, &mut self.drow);
            let n_obs = self.model.observed_names.len().min(14);
            let mut obs: [ObsRow<'_>; 16] = [ObsRow {
                offset: 0,
                row: &[],
                value: f64::NAN,
                noise_var: 1.0,
                phase_coef: 0.0,
                predicted: None,
            }; 16];
            for (d, o) in obs.iter_mut().enumerate().take(n_obs) {
                let off = 2 + d * b;
                let w = &s.mean[off..off + b];
                *o = ObsRow {
                    offset: off,
                    row: &self.row,
                    value: observed.get(d).copied().unwrap_or(f64::NAN),
                    noise_var: self.noise[d],
                    phase_coef: linalg::dot(&self.drow, w),
                    predicted: Some(linalg::dot(&self.row, w)),
                };
            }
            // direct phase measurements (gated on their innovation), in the same update
            let mut k = n_obs;
            for (z, sd) in aid.into_iter().chain(hs_aid) {
                let innov = wrap_diff(z, phase);
                let phase_var = s.cov_entry(0, 0).unwrap_or(f64::NAN);
                if innov.abs() <= self.model.config.tracker.gate_sd * (phase_var + sd * sd).sqrt() {
                    obs[k] = ObsRow {
                        offset: 0,
                        row: &[],
                        value: phase + innov,
                        noise_var: sd * sd,
                        phase_coef: 1.0,
                        predicted: Some(phase),
                    };
                    k += 1;
                }
            }
            s.update(&obs[..k]);
            self.fit.push(s.last_nis());
            s.mean[0] = wrap01(s.mean[0]);
            s.mean[1] = s.mean[1].clamp(MIN_RATE_HZ, MAX_RATE_HZ);
        }
        // Before the filter starts, hold the prior at the detector's phase (where the first
        // heel strike will come).
        let (phase, rate) = match &self.state {
            Some(s) => (s.mean[0], s.mean[1]),
            None => (self.model.clock.detector_phase, 0.0),
        };
        let mut out = StepEstimate {
            phase,
            phase_rate_hz: rate,
            heel_strike,
            now: Vec::new(),
            ahead: Vec::new(),
            fit_nis: self.fit.value(),
        };
        let ahead = wrap01(phase + rate * self.horizon_secs);
        match &self.state {
            Some(s) => {
                self.model
                    .read_controlled(s, phase, &mut self.scratch, 2, &mut out.now);
                self.model
                    .read_controlled(s, ahead, &mut self.scratch, 2, &mut out.ahead);
            }
            None => {
                let p = Belief::from_prior(&self.model.prior);
                self.model
                    .read_controlled(&p, phase, &mut self.scratch, 0, &mut out.now);
                self.model
                    .read_controlled(&p, ahead, &mut self.scratch, 0, &mut out.ahead);
            }
        }
        out
    }

    fn adapt_prior(&mut self, prior: &crate::prior::Prior) -> bool {
        let n = self.model.prior.dim();
        if prior.dim() != n || prior.cov.len() != n * n {
            return false;
        }
        if let Some(s) = self.state.as_mut() {
            for ((m, new), old) in s.mean[2..]
                .iter_mut()
                .zip(&prior.mean)
                .zip(&self.model.prior.mean)
            {
                *m += new - old;
            }
        }
        self.model.prior.clone_from(prior);
        true
    }

    fn reset(&mut self) {
        self.state = None;
        self.pending_dphase = 0.0;
        self.hs.reset();
        self.fit.reset();
    }
}

/// Small deterministic RNG (splitmix64 + Box-Muller), wasm-safe.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Ensemble BIP.
pub struct EnkfEstimator {
    model: Model,
    horizon_secs: f64,
    dt_secs: f64,
    hs: ImuHeelStrike,
    /// Prior Cholesky factor (n x n, lower).
    chol: Vec<f64>,
    members: Vec<Vec<f64>>,
    rng: Rng,
    noise: Vec<f64>,
    row: Vec<f64>,
    fit: FitMonitor,
}

impl EnkfEstimator {
    pub fn new(model: Model, horizon_secs: f64) -> Result<Self, MethodError> {
        let n = model.prior.dim();
        let (chol, _) = linalg::cholesky_jittered(&model.prior.cov, n).ok_or_else(|| {
            MethodError::Numerical("prior covariance has no Cholesky factor".into())
        })?;
        let noise = (0..model.observed_names.len())
            .map(|d| model.config.obs_noise_scale * model.residual_var[d])
            .collect();
        Ok(EnkfEstimator {
            hs: ImuHeelStrike::new(model.imu_heel_strike, model.sample_rate_hz),
            dt_secs: 1.0 / model.sample_rate_hz,
            chol,
            members: Vec::new(),
            rng: Rng::new(model.config.seed),
            noise,
            row: vec![0.0; model.basis.len()],
            fit: FitMonitor::new(model.sample_rate_hz),
            horizon_secs,
            model,
        })
    }

    fn prior_draw(&mut self, out: &mut [f64]) {
        let n = self.model.prior.dim();
        let z: Vec<f64> = (0..n).map(|_| self.rng.normal()).collect();
        for i in 0..n {
            out[i] = self.model.prior.mean[i]
                + linalg::dot(&self.chol[i * n..i * n + i + 1], &z[..i + 1]);
        }
    }

    fn init(&mut self) {
        let n = self.model.prior.dim();
        let e = self.model.config.enkf_members.max(4);
        self.members.clear();
        for _ in 0..e {
            let mut x = vec![0.0; n + 2];
            x[0] = wrap01(self.model.clock.detector_phase + 0.02 * self.rng.normal());
            x[1] = (self.model.rate_mean_hz + self.model.rate_sd_hz * self.rng.normal())
                .clamp(MIN_RATE_HZ, MAX_RATE_HZ);
            self.prior_draw(&mut x[2..]);
            self.members.push(x);
        }
    }

    fn predict(&mut self) {
        let dt = self.dt_secs;
        let q = self.model.config.bip_phase_accel_var;
        let rho = self.model.config.carryover_per_cycle.clamp(0.0, 1.0);
        let n = self.model.prior.dim();
        let mut draw = vec![0.0; n];
        for i in 0..self.members.len() {
            let (p, r) = (self.members[i][0], self.members[i][1]);
            let np = p + r * dt + (q * dt * dt * dt / 3.0).sqrt() * self.rng.normal();
            self.members[i][1] =
                (r + (q * dt).sqrt() * self.rng.normal()).clamp(MIN_RATE_HZ, MAX_RATE_HZ);
            self.members[i][0] = wrap01(np);
            if np >= 1.0 {
                // carry-over at this member's heel strike: w <- mu0 + rho (w - mu0) + sqrt(1-rho^2) L z
                self.prior_draw(&mut draw);
                let b = (1.0 - rho * rho).sqrt();
                for k in 0..n {
                    let m0 = self.model.prior.mean[k];
                    let w = &mut self.members[i][k + 2];
                    *w = m0 + rho * (*w - m0) + b * (draw[k] - m0);
                }
            }
        }
    }

    fn update(&mut self, observed: &[f64]) {
        let bsz = self.model.basis.len();
        let n_obs = self.model.observed_names.len();
        let obs_idx: Vec<usize> = (0..n_obs)
            .filter(|&d| observed.get(d).is_some_and(|v| v.is_finite()))
            .collect();
        let m = obs_idx.len();
        let e = self.members.len();
        if m == 0 || e < 2 {
            return;
        }
        let nn = self.members[0].len();
        // predicted observations
        let mut h = vec![0.0; e * m];
        for (i, x) in self.members.iter().enumerate() {
            self.model.basis.row_into(x[0], &mut self.row);
            for (j, &d) in obs_idx.iter().enumerate() {
                let off = 2 + d * bsz;
                h[i * m + j] = linalg::dot(&self.row, &x[off..off + bsz]);
            }
        }
        let phases: Vec<f64> = self.members.iter().map(|x| x[0]).collect();
        let (pbar, _) = circular_mean_sd(&phases);
        let mut xbar = vec![0.0; nn];
        for x in &self.members {
            for k in 1..nn {
                xbar[k] += x[k] / e as f64;
            }
        }
        let mut hbar = vec![0.0; m];
        for i in 0..e {
            for j in 0..m {
                hbar[j] += h[i * m + j] / e as f64;
            }
        }
        let anom = |x: &Vec<f64>, k: usize| {
            if k == 0 {
                wrap_diff(x[0], pbar)
            } else {
                x[k] - xbar[k]
            }
        };
        // S = HA HA^T/(E-1) + R ; C = A HA^T/(E-1)
        let mut s = vec![0.0; m * m];
        let mut c = vec![0.0; nn * m];
        for i in 0..e {
            for j in 0..m {
                let hj = h[i * m + j] - hbar[j];
                for l in 0..m {
                    s[j * m + l] += hj * (h[i * m + l] - hbar[l]) / (e - 1) as f64;
                }
                for k in 0..nn {
                    c[k * m + j] += anom(&self.members[i], k) * hj / (e - 1) as f64;
                }
            }
        }
        for (j, &d) in obs_idx.iter().enumerate() {
            s[j * m + j] += self.noise[d];
        }
        if !linalg::cholesky_in_place(&mut s, m) {
            return;
        }
        // NIS of the ensemble-mean innovation: |L^-1 (y - mean h)|^2 with S = L L^T.
        let mut nu: Vec<f64> = obs_idx
            .iter()
            .enumerate()
            .map(|(j, &d)| observed[d] - hbar[j])
            .collect();
        linalg::forward_subst(&s, m, &mut nu);
        self.fit.push(Some((nu.iter().map(|x| x * x).sum(), m)));
        for i in 0..e {
            let mut innov: Vec<f64> = obs_idx
                .iter()
                .enumerate()
                .map(|(j, &d)| {
                    observed[d] + self.noise[d].sqrt() * self.rng.normal() - h[i * m + j]
                })
                .collect();
            linalg::forward_subst(&s, m, &mut innov);
            linalg::backward_subst_t(&s, m, &mut innov);
            let x = &mut self.members[i];
            for k in 0..nn {
                x[k] += linalg::dot(&c[k * m..(k + 1) * m], &innov);
            }
            x[0] = wrap01(x[0]);
            x[1] = x[1].clamp(MIN_RATE_HZ, MAX_RATE_HZ);
        }
    }

    fn read(&mut self, horizon_secs: f64, out: &mut Vec<Gaussian>) {
        let bsz = self.model.basis.len();
        let n_obs = self.model.observed_names.len();
        out.clear();
        let e = self.members.len() as f64;
        for c in 0..self.model.controlled_names.len() {
            let d = n_obs + c;
            let off = 2 + d * bsz;
            let (mut s1, mut s2) = (0.0, 0.0);
            for x in &self.members {
                self.model
                    .basis
                    .row_into(x[0] + x[1] * horizon_secs, &mut self.row);
                let v = linalg::dot(&self.row, &x[off..off + bsz]);
                s1 += v;
                s2 += v * v;
            }
            let mean = s1 / e;
            let var = (s2 / e - mean * mean).max(0.0) * e / (e - 1.0).max(1.0);
            out.push(Gaussian {
                mean,
                sd: self.model.config.output_sd_scale * (var + self.model.residual_var[d]).sqrt(),
            });
        }
    }
}

impl Estimator for EnkfEstimator {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        let vi = self.model.config.velocity_index;
        let v = observed.get(vi).copied().unwrap_or(f64::NAN);
        let heel_strike = self.hs.step(v);
        if heel_strike && self.members.is_empty() {
            self.init();
        }
        if self.members.is_empty() {
            let phase = self.model.clock.detector_phase;
            let mut out = StepEstimate {
                phase,
                phase_rate_hz: 0.0,
                heel_strike,
                now: Vec::new(),
                ahead: Vec::new(),
                fit_nis: self.fit.value(),
            };
            let p = Belief::from_prior(&self.model.prior);
            let mut scratch = vec![0.0; self.model.basis.len()];
            self.model
                .read_controlled(&p, phase, &mut scratch, 0, &mut out.now);
            out.ahead = out.now.clone();
            return out;
        }
        self.predict();
        self.update(observed);
        let phases: Vec<f64> = self.members.iter().map(|x| x[0]).collect();
        let (phase, _) = circular_mean_sd(&phases);
        let rate = self.members.iter().map(|x| x[1]).sum::<f64>() / self.members.len() as f64;
        let mut out = StepEstimate {
            phase,
            phase_rate_hz: rate,
            heel_strike,
            now: Vec::new(),
            ahead: Vec::new(),
            fit_nis: self.fit.value(),
        };
        let mut now = Vec::new();
        self.read(0.0, &mut now);
        let mut ahead = Vec::new();
        self.read(self.horizon_secs, &mut ahead);
        out.now = now;
        out.ahead = ahead;
        out
    }

    fn reset(&mut self) {
        self.members.clear();
        self.hs.reset();
        self.fit.reset();
        self.rng = Rng::new(self.model.config.seed);
    }
}
