//! Phase estimators on the tibia's phase portrait (sagittal angle deg, angular velocity deg/s).
//! Phase is in cycles, [0, 1), 0 = heel strike. All are causal.
//!
//! - [`PortraitNorm`]: centres and scales angle and velocity from the training steps so the
//!   limit cycle is roughly a unit circle; its polar angle `u = atan2(dir * v_n, a_n) / 2 pi`.
//! - [`PolarPhase`] (Holgate, Sugar & Bohler 2009): `phase = u - u_hs`, `u_hs` = circular mean
//!   of `u` at the training heel strikes.
//! - [`PhaseSurface`] (Phase Projection, thesis 4.1.1): training samples get a phase
//!   registered through biomechanical features (heel strike = 0, minimum shank angle
//!   ~ toe-off, peak swing velocity, next heel strike = 1; piecewise linear between the
//!   features' mean phases: the "lines through the feature space"); a surface over the plane
//!   in polar coordinates (u periodic, radius r) holds the phase as a unit vector
//!   `(cos 2 pi phase, sin 2 pi phase)`, kernel-averaged from the samples (blended with the
//!   polar phase where data are sparse), and bicubic (Catmull-Rom) interpolation projects a new
//!   point to `atan2` of the interpolated vector. Periodic in `u`, so it wraps without a jump.
//! - [`ClockPhase`]: time since the last IMU heel strike over the running step period.
//! - [`PhaseTracker`]: alpha-beta filter (phase, rate) around a measured phase, which never
//!   runs backwards and gives the phase rate for forecasting.

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Signed cyclic difference `a - b` in (-0.5, 0.5].
#[inline]
pub fn wrap_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(1.0);
    if d > 0.5 { d - 1.0 } else { d }
}

/// `x mod 1` in [0, 1).
#[inline]
pub fn wrap01(x: f64) -> f64 {
    let w = x.rem_euclid(1.0);
    if w >= 1.0 { 0.0 } else { w }
}

/// Circular mean (cycles) and circular standard deviation (cycles) of phases.
pub fn circular_mean_sd(phases: &[f64]) -> (f64, f64) {
    let (mut c, mut s, mut n) = (0.0, 0.0, 0usize);
    for &p in phases.iter().filter(|p| p.is_finite()) {
        c += (TAU * p).cos();
        s += (TAU * p).sin();
        n += 1;
    }
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let r = ((c * c + s * s).sqrt() / n as f64).clamp(1e-12, 1.0);
    (wrap01(s.atan2(c) / TAU), (-2.0 * r.ln()).sqrt() / TAU)
}

/// Normalisation of the phase portrait.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PortraitNorm {
    pub angle_centre_deg: f64,
    pub angle_scale_deg: f64,
    pub vel_centre_dps: f64,
    pub vel_scale_dps: f64,
    /// +1 or -1 so that `u` increases as the gait cycle advances.
    pub direction: f64,
}

impl PortraitNorm {
    /// From training samples: centre = mid-range (p2..p98), scale = half that range; direction
    /// from the mean advance of the polar angle.
    pub fn fit(angle: &[f64], vel: &[f64]) -> PortraitNorm {
        let p = crate::segment::percentile;
        let (a2, a98, v2, v98) = (p(angle, 2.0), p(angle, 98.0), p(vel, 2.0), p(vel, 98.0));
        let mut n = PortraitNorm {
            angle_centre_deg: 0.5 * (a2 + a98),
            angle_scale_deg: (0.5 * (a98 - a2)).max(1e-6),
            vel_centre_dps: 0.5 * (v2 + v98),
            vel_scale_dps: (0.5 * (v98 - v2)).max(1e-6),
            direction: 1.0,
        };
        let mut adv = 0.0;
        for k in 1..angle.len().min(vel.len()) {
            let (u1, _) = n.polar(angle[k], vel[k]);
            let (u0, _) = n.polar(angle[k - 1], vel[k - 1]);
            if u1.is_finite() && u0.is_finite() {
                adv += wrap_diff(u1, u0);
            }
        }
        if adv < 0.0 {
            n.direction = -1.0;
        }
        n
    }

    /// Polar angle `u` in cycles [0, 1) and radius of the normalised point.
    #[inline]
    pub fn polar(&self, angle_deg: f64, vel_dps: f64) -> (f64, f64) {
        let a = (angle_deg - self.angle_centre_deg) / self.angle_scale_deg;
        let v = self.direction * (vel_dps - self.vel_centre_dps) / self.vel_scale_dps;
        (wrap01(v.atan2(a) / TAU), (a * a + v * v).sqrt())
    }
}

/// Polar-angle phase (estimator 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PolarPhase {
    pub norm: PortraitNorm,
    /// Polar angle (cycles) at heel strike.
    pub offset: f64,
}

impl PolarPhase {
    pub fn phase(&self, angle_deg: f64, vel_dps: f64) -> f64 {
        let (u, _) = self.norm.polar(angle_deg, vel_dps);
        wrap01(u - self.offset)
    }
}

/// Phase-registration anchors: mean phases of the biomechanical features.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FeatureAnchors {
    /// Mean phase of the minimum shank angle (about toe-off).
    pub min_angle: f64,
    /// Mean phase of the peak swing angular velocity.
    pub peak_swing_vel: f64,
}

/// Feature positions (sample offsets within a step of length `len`): (min angle, peak vel).
/// `None` if the features are not in gait order.
pub fn step_features(angle: &[f64], vel: &[f64]) -> Option<(usize, usize)> {
    let len = angle.len().min(vel.len());
    if len < 10 {
        return None;
    }
    let argmax = |xs: &[f64], lo: usize, hi: usize, sign: f64| {
        (lo..hi).filter(|&k| xs[k].is_finite()).max_by(|&a, &b| (sign * xs[a]).total_cmp(&(sign * xs[b])))
    };
    let f2 = argmax(vel, len / 4, len, 1.0)?;
    let f1 = argmax(angle, 1, f2, -1.0)?;
    (f1 > 0 && f1 < f2 && f2 < len - 1).then_some((f1, f2))
}

/// Registered phase of each sample of one step (length `len`), piecewise linear through the
/// step's own features mapped to the anchors; linear `k / len` if the features are missing.
pub fn register_step(len: usize, features: Option<(usize, usize)>, anchors: &FeatureAnchors) -> Vec<f64> {
    let Some((f1, f2)) = features else {
        return (0..len).map(|k| k as f64 / len as f64).collect();
    };
    let knots = [(0.0, 0.0), (f1 as f64, anchors.min_angle), (f2 as f64, anchors.peak_swing_vel), (len as f64, 1.0)];
    (0..len)
        .map(|k| {
            let x = k as f64;
            let i = if x < knots[1].0 { 0 } else if x < knots[2].0 { 1 } else { 2 };
            let (x0, y0) = knots[i];
            let (x1, y1) = knots[i + 1];
            y0 + (y1 - y0) * (x - x0) / (x1 - x0).max(1e-9)
        })
        .collect()
}

/// The Phase Projection surface (estimator 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseSurface {
    pub norm: PortraitNorm,
    /// Nodes in polar angle (periodic): `u_a = a / n_u`.
    pub n_u: usize,
    /// Nodes in radius: `r_b = r_min + b (r_max - r_min) / (n_r - 1)`.
    pub n_r: usize,
    pub r_min: f64,
    pub r_max: f64,
    /// `n_u * n_r` phase vectors (cos, sin), index `a * n_r + b`.
    pub cos: Vec<f64>,
    pub sin: Vec<f64>,
    pub anchors: FeatureAnchors,
}

/// Settings for building the surface.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceConfig {
    pub n_u: usize,
    pub n_r: usize,
    /// Kernel width in polar angle, in node spacings.
    pub kernel_u_nodes: f64,
    /// Kernel width in radius, in node spacings.
    pub kernel_r_nodes: f64,
    /// Weight of the polar-angle prior at each node (in effective samples).
    pub prior_weight: f64,
}

impl Default for SurfaceConfig {
    fn default() -> Self {
        SurfaceConfig { n_u: 72, n_r: 7, kernel_u_nodes: 1.0, kernel_r_nodes: 1.0, prior_weight: 2.0 }
    }
}

impl PhaseSurface {
    /// Builds the surface from training samples `(angle, vel, registered phase)`.
    pub fn fit(norm: PortraitNorm, polar_offset: f64, samples: &[(f64, f64, f64)], anchors: FeatureAnchors, cfg: &SurfaceConfig) -> PhaseSurface {
        let pts: Vec<(f64, f64, f64)> = samples
            .iter()
            .filter(|(a, v, p)| a.is_finite() && v.is_finite() && p.is_finite())
            .map(|&(a, v, p)| {
                let (u, r) = norm.polar(a, v);
                (u, r, p)
            })
            .collect();
        let radii: Vec<f64> = pts.iter().map(|p| p.1).collect();
        let r_min = crate::segment::percentile(&radii, 2.0).max(0.0);
        let r_max = crate::segment::percentile(&radii, 98.0).max(r_min + 1e-3);
        let (n_u, n_r) = (cfg.n_u.max(8), cfg.n_r.max(2));
        let du = 1.0 / n_u as f64;
        let dr = (r_max - r_min) / (n_r - 1) as f64;
        let (su, sr) = (cfg.kernel_u_nodes * du, cfg.kernel_r_nodes * dr);
        let mut cs = vec![0.0; n_u * n_r];
        let mut sn = vec![0.0; n_u * n_r];
        let mut wsum = vec![0.0; n_u * n_r];
        for &(u, r, p) in &pts {
            let (c, s) = ((TAU * p).cos(), (TAU * p).sin());
            let a0 = (u * n_u as f64).round() as isize;
            let span = (3.0 * cfg.kernel_u_nodes).ceil() as isize + 1;
            for da in -span..=span {
                let a = (a0 + da).rem_euclid(n_u as isize) as usize;
                let uu = wrap_diff(u, a as f64 * du) / su;
                let ku = (-0.5 * uu * uu).exp();
                for b in 0..n_r {
                    let rr = (r - (r_min + b as f64 * dr)) / sr;
                    let k = ku * (-0.5 * rr * rr).exp();
                    let i = a * n_r + b;
                    cs[i] += k * c;
                    sn[i] += k * s;
                    wsum[i] += k;
                }
            }
        }
        for a in 0..n_u {
            let p0 = wrap01(a as f64 * du - polar_offset);
            let (c0, s0) = ((TAU * p0).cos(), (TAU * p0).sin());
            for b in 0..n_r {
                let i = a * n_r + b;
                let w = wsum[i] + cfg.prior_weight;
                cs[i] = (cs[i] + cfg.prior_weight * c0) / w;
                sn[i] = (sn[i] + cfg.prior_weight * s0) / w;
            }
        }
        PhaseSurface { norm, n_u, n_r, r_min, r_max, cos: cs, sin: sn, anchors }
    }

    /// Projects a point of the phase portrait to (phase in [0, 1), confidence in [0, 1]).
    /// Confidence is the length of the interpolated phase vector: near 1 on the limit cycle,
    /// small where training samples of different phases overlap (e.g. near the centre).
    pub fn project(&self, angle_deg: f64, vel_dps: f64) -> (f64, f64) {
        let (u, r) = self.norm.polar(angle_deg, vel_dps);
        if !u.is_finite() || !r.is_finite() {
            return (f64::NAN, 0.0);
        }
        let x = u * self.n_u as f64;
        let dr = (self.r_max - self.r_min) / (self.n_r - 1) as f64;
        let y = ((r - self.r_min) / dr).clamp(0.0, (self.n_r - 1) as f64);
        let (xi, yi) = (x.floor() as isize, (y.floor() as isize).min(self.n_r as isize - 2));
        let (tx, ty) = (x - xi as f64, y - yi as f64);
        let wx = catmull_rom_weights(tx);
        let wy = catmull_rom_weights(ty);
        let (mut c, mut s) = (0.0, 0.0);
        for (i, wxi) in wx.iter().enumerate() {
            let a = (xi - 1 + i as isize).rem_euclid(self.n_u as isize) as usize;
            for (j, wyj) in wy.iter().enumerate() {
                let b = (yi - 1 + j as isize).clamp(0, self.n_r as isize - 1) as usize;
                let w = wxi * wyj;
                c += w * self.cos[a * self.n_r + b];
                s += w * self.sin[a * self.n_r + b];
            }
        }
        (wrap01(s.atan2(c) / TAU), (c * c + s * s).sqrt().min(1.0))
    }
}

/// Catmull-Rom (cubic, C1) weights for the four nodes around `t` in [0, 1).
#[inline]
fn catmull_rom_weights(t: f64) -> [f64; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

/// Alpha-beta tracker of (phase, rate) around a measured phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackerConfig {
    /// Phase gain in (0, 1]: 1 = follow the measurement.
    pub alpha: f64,
    /// Rate gain (per sample, dimensionless).
    pub beta: f64,
    /// Rate bounds (cycles/s).
    pub min_rate_hz: f64,
    pub max_rate_hz: f64,
    /// Below this measurement confidence, only predict.
    pub min_confidence: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig { alpha: 0.6, beta: 0.02, min_rate_hz: 0.0, max_rate_hz: 2.5, min_confidence: 0.2 }
    }
}

/// State of the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseTracker {
    pub cfg: TrackerConfig,
    pub phase: Option<f64>,
    pub rate_hz: f64,
    pub initial_rate_hz: f64,
}

impl PhaseTracker {
    pub fn new(cfg: TrackerConfig, initial_rate_hz: f64) -> Self {
        PhaseTracker { cfg, phase: None, rate_hz: initial_rate_hz, initial_rate_hz }
    }

    pub fn reset(&mut self) {
        self.phase = None;
        self.rate_hz = self.initial_rate_hz;
    }

    /// One sample: measured phase (NaN = none) and its confidence; `dt_secs` the sample period.
    /// Returns (phase, advance this sample in cycles >= 0).
    pub fn step(&mut self, measured: f64, confidence: f64, dt_secs: f64) -> (f64, f64) {
        let Some(prev) = self.phase else {
            if measured.is_finite() {
                self.phase = Some(wrap01(measured));
                return (wrap01(measured), 0.0);
            }
            return (f64::NAN, 0.0);
        };
        let pred = prev + self.rate_hz * dt_secs;
        let mut next = pred;
        if measured.is_finite() && confidence >= self.cfg.min_confidence {
            let innov = wrap_diff(measured, pred);
            next = pred + self.cfg.alpha * innov;
            self.rate_hz = (self.rate_hz + self.cfg.beta * innov / dt_secs).clamp(self.cfg.min_rate_hz, self.cfg.max_rate_hz);
        }
        let adv = wrap_diff(next, prev).clamp(0.0, 0.25);
        let out = wrap01(prev + adv);
        self.phase = Some(out);
        (out, adv)
    }
}

/// Time-normalised phase since the last IMU heel strike (estimator 3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClockPhase {
    /// Phase (in the heel-force convention) at which the IMU detector fires (cycles).
    pub detector_phase: f64,
    /// Training mean step period (s).
    pub mean_step_secs: f64,
    /// Bounds on the running period (s).
    pub min_step_secs: f64,
    pub max_step_secs: f64,
}

/// Running state of [`ClockPhase`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockState {
    pub cfg: ClockPhase,
    pub period_secs: f64,
    since_secs: Option<f64>,
}

impl ClockState {
    pub fn new(cfg: ClockPhase) -> Self {
        ClockState { cfg, period_secs: cfg.mean_step_secs, since_secs: None }
    }

    pub fn reset(&mut self) {
        *self = ClockState::new(self.cfg);
    }

    /// One sample. `heel_strike` from the IMU detector. Returns phase (NaN before the first
    /// detection) and rate (cycles/s). The phase saturates just below the next detection's
    /// phase if the step runs long.
    pub fn step(&mut self, heel_strike: bool, dt_secs: f64) -> (f64, f64) {
        if heel_strike {
            if let Some(s) = self.since_secs {
                let s = s + dt_secs;
                if s >= self.cfg.min_step_secs && s <= self.cfg.max_step_secs {
                    self.period_secs = 0.5 * self.period_secs + 0.5 * s;
                }
            }
            self.since_secs = Some(0.0);
        } else if let Some(s) = self.since_secs.as_mut() {
            *s += dt_secs;
        }
        match self.since_secs {
            None => (f64::NAN, 0.0),
            Some(s) => {
                let frac = (s / self.period_secs).min(0.999);
                (wrap01(self.cfg.detector_phase + frac), 1.0 / self.period_secs)
            }
        }
    }
}
