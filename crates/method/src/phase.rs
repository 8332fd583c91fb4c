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
    if d > 0.5 {
        d - 1.0
    } else {
        d
    }
}

/// `x mod 1` in [0, 1).
#[inline]
pub fn wrap01(x: f64) -> f64 {
    let w = x.rem_euclid(1.0);
    if w >= 1.0 {
        0.0
    } else {
        w
    }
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
        (lo..hi)
            .filter(|&k| xs[k].is_finite())
            .max_by(|&a, &b| (sign * xs[a]).total_cmp(&(sign * xs[b])))
    };
    let f2 = argmax(vel, len / 4, len, 1.0)?;
    let f1 = argmax(angle, 1, f2, -1.0)?;
    (f1 > 0 && f1 < f2 && f2 < len - 1).then_some((f1, f2))
}

/// Registered phase of each sample of one step (length `len`), piecewise linear through the
/// step's own features mapped to the anchors; linear `k / len` if the features are missing.
pub fn register_step(
    len: usize,
    features: Option<(usize, usize)>,
    anchors: &FeatureAnchors,
) -> Vec<f64> {
    let Some((f1, f2)) = features else {
        return (0..len).map(|k| k as f64 / len as f64).collect();
    };
    let knots = [
        (0.0, 0.0),
        (f1 as f64, anchors.min_angle),
        (f2 as f64, anchors.peak_swing_vel),
        (len as f64, 1.0),
    ];
    (0..len)
        .map(|k| {
            let x = k as f64;
            let i = if x < knots[1].0 {
                0
            } else if x < knots[2].0 {
                1
            } else {
                2
            };
            let (x0, y0) = knots[i];
            let (x1, y1) = knots[i + 1];
            y0 + (y1 - y0) * (x - x0) / (x1 - x0).max(1e-9)
        })
        .collect()
}

/// One point of the template limit cycle: at `phase`, the training distribution of the
/// angle (deg) and velocity (deg/s), mean and sd.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TemplatePoint {
    pub phase: f64,
    pub angle_mean: f64,
    pub angle_sd: f64,
    pub vel_mean: f64,
    pub vel_sd: f64,
}

/// The Phase Projection surface (estimator 1), tabulated over the normalised
/// (angle, velocity) plane and interpolated bicubically (Catmull-Rom).
///
/// Each node holds the phase, as the vector `(cos 2 pi phase, sin 2 pi phase)`, that the
/// node's point projects to on the template limit cycle (the phase-registered mean cycle of the
/// training steps, whose registration runs through the biomechanical features): the average of
/// the template's phases weighted by the Gaussian likelihood of the node's point under the
/// step-to-step spread at each phase. The vector's length is the projection's confidence: near
/// 1 close to a single part of the cycle, smaller where distant parts of the cycle are equally
/// near. Phase is read as `atan2` of the interpolated vector, so it wraps from 1 to 0 without
/// a jump.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseSurface {
    pub norm: PortraitNorm,
    /// Nodes per axis; the grid spans `[-half_extent, half_extent]` in normalised units.
    pub n_nodes: usize,
    pub half_extent: f64,
    /// `n_nodes^2` phase vectors, index `ix * n_nodes + iy` (x = angle, y = velocity).
    pub cos: Vec<f64>,
    pub sin: Vec<f64>,
    pub anchors: FeatureAnchors,
    /// sd of the projected phase (cycles) at `k / phase_sd.len()`, from the template's
    /// Fisher information: `1 / sqrt((dmu_a/dphase)^2 / sd_a^2 + (dmu_v/dphase)^2 / sd_v^2)`.
    /// Small where the cycle moves fast through the plane, large where it lingers (mid-stance).
    pub phase_sd: Vec<f64>,
}

/// Settings for building the surface.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceConfig {
    pub n_nodes: usize,
    /// Grid half-width in normalised units (1 = half the training p2..p98 range).
    pub half_extent: f64,
    /// Floor on the template sd, in normalised units.
    pub min_sd: f64,
}

impl Default for SurfaceConfig {
    fn default() -> Self {
        SurfaceConfig {
            n_nodes: 61,
            half_extent: 1.6,
            min_sd: 0.04,
        }
    }
}

impl PhaseSurface {
    /// Builds the surface from the template limit cycle.
    pub fn from_template(
        norm: PortraitNorm,
        template: &[TemplatePoint],
        anchors: FeatureAnchors,
        cfg: &SurfaceConfig,
    ) -> PhaseSurface {
        let n = cfg.n_nodes.max(4);
        let h = cfg.half_extent;
        let tpl: Vec<(f64, f64, f64, f64, f64, f64)> = template
            .iter()
            .map(|t| {
                let xa = (t.angle_mean - norm.angle_centre_deg) / norm.angle_scale_deg;
                let sa = (t.angle_sd / norm.angle_scale_deg).max(cfg.min_sd);
                let yv = (t.vel_mean - norm.vel_centre_dps) / norm.vel_scale_dps;
                let sv = (t.vel_sd / norm.vel_scale_dps).max(cfg.min_sd);
                ((TAU * t.phase).cos(), (TAU * t.phase).sin(), xa, sa, yv, sv)
            })
            .collect();
        let mut cs = vec![0.0; n * n];
        let mut sn = vec![0.0; n * n];
        let mut logw = vec![0.0; tpl.len()];
        // log normaliser of each template point's Gaussian, the same at every node
        let log_norm: Vec<f64> = tpl.iter().map(|t| (t.3 * t.5).ln()).collect();
        for ix in 0..n {
            let x = -h + 2.0 * h * ix as f64 / (n - 1) as f64;
            for iy in 0..n {
                let y = -h + 2.0 * h * iy as f64 / (n - 1) as f64;
                let mut best = f64::NEG_INFINITY;
                for ((lw, t), ln) in logw.iter_mut().zip(&tpl).zip(&log_norm) {
                    let (da, dv) = ((x - t.2) / t.3, (y - t.4) / t.5);
                    *lw = -0.5 * (da * da + dv * dv) - ln;
                    best = best.max(*lw);
                }
                let (mut c, mut s, mut w) = (0.0, 0.0, 0.0);
                for (lw, t) in logw.iter().zip(&tpl) {
                    let e = (lw - best).exp();
                    c += e * t.0;
                    s += e * t.1;
                    w += e;
                }
                cs[ix * n + iy] = c / w;
                sn[ix * n + iy] = s / w;
            }
        }
        let m = tpl.len();
        let phase_sd = (0..m)
            .map(|k| {
                let (a, b) = (&tpl[(k + m - 1) % m], &tpl[(k + 1) % m]);
                let dp = 2.0 / m as f64;
                let (da, dv) = ((b.2 - a.2) / dp, (b.4 - a.4) / dp);
                let t = &tpl[k];
                let info = da * da / (t.3 * t.3) + dv * dv / (t.5 * t.5);
                (1.0 / info.max(1e-12)).sqrt().min(0.5)
            })
            .collect();
        PhaseSurface {
            norm,
            n_nodes: n,
            half_extent: h,
            cos: cs,
            sin: sn,
            anchors,
            phase_sd,
        }
    }

    /// sd of the projection (cycles) at `phase`.
    pub fn phase_sd_at(&self, phase: f64) -> f64 {
        let m = self.phase_sd.len();
        if m == 0 || !phase.is_finite() {
            return 0.05;
        }
        self.phase_sd[((wrap01(phase) * m as f64) as usize).min(m - 1)]
    }

    /// Projects a point of the phase portrait to (phase in [0, 1), confidence in [0, 1]).
    pub fn project(&self, angle_deg: f64, vel_dps: f64) -> (f64, f64) {
        let x = (angle_deg - self.norm.angle_centre_deg) / self.norm.angle_scale_deg;
        let y = (vel_dps - self.norm.vel_centre_dps) / self.norm.vel_scale_dps;
        if !x.is_finite() || !y.is_finite() {
            return (f64::NAN, 0.0);
        }
        let n = self.n_nodes;
        let last = (n - 1) as f64;
        let to_grid =
            |v: f64| ((v + self.half_extent) / (2.0 * self.half_extent) * last).clamp(0.0, last);
        let (gx, gy) = (to_grid(x), to_grid(y));
        let (xi, yi) = (
            (gx.floor() as isize).min(n as isize - 2),
            (gy.floor() as isize).min(n as isize - 2),
        );
        let (wx, wy) = (
            catmull_rom_weights(gx - xi as f64),
            catmull_rom_weights(gy - yi as f64),
        );
        let (mut c, mut s) = (0.0, 0.0);
        for (i, wxi) in wx.iter().enumerate() {
            let a = (xi - 1 + i as isize).clamp(0, n as isize - 1) as usize;
            for (j, wyj) in wy.iter().enumerate() {
                let b = (yi - 1 + j as isize).clamp(0, n as isize - 1) as usize;
                let w = wxi * wyj;
                c += w * self.cos[a * n + b];
                s += w * self.sin[a * n + b];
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

/// Settings of the phase tracker: a two-state Kalman filter `[phase, rate]` with a
/// constant-rate model and the projected phase as its measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackerConfig {
    /// White rate-change noise intensity, (cycles/s^2)^2 x s.
    pub rate_accel_var: f64,
    /// Multiplies the measurement sd of the projection (consecutive samples are correlated).
    pub meas_sd_scale: f64,
    /// Floor on the measurement sd (cycles).
    pub min_meas_sd: f64,
    /// Rate bounds (cycles/s).
    pub min_rate_hz: f64,
    pub max_rate_hz: f64,
    /// Below this projection confidence, only predict.
    pub min_confidence: f64,
    /// Innovations beyond this many sd are rejected; after `relock_after` rejections in a
    /// row the tracker re-locks on the measurement.
    pub gate_sd: f64,
    pub relock_after: usize,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            rate_accel_var: 0.5,
            meas_sd_scale: 3.0,
            min_meas_sd: 0.01,
            min_rate_hz: 0.0,
            max_rate_hz: 2.5,
            min_confidence: 0.2,
            gate_sd: 4.0,
            relock_after: 25,
        }
    }
}

/// State of the tracker. The output phase never runs backwards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseTracker {
    pub cfg: TrackerConfig,
    pub phase: Option<f64>,
    pub rate_hz: f64,
    pub initial_rate_hz: f64,
    pub initial_rate_sd_hz: f64,
    /// Covariance of (phase, rate): [p00, p01, p11].
    p: [f64; 3],
    rejected: usize,
}

impl PhaseTracker {
    pub fn new(cfg: TrackerConfig, initial_rate_hz: f64, initial_rate_sd_hz: f64) -> Self {
        let sd = initial_rate_sd_hz.max(0.05);
        PhaseTracker {
            cfg,
            phase: None,
            rate_hz: initial_rate_hz,
            initial_rate_hz,
            initial_rate_sd_hz: sd,
            p: [0.01, 0.0, sd * sd],
            rejected: 0,
        }
    }

    pub fn reset(&mut self) {
        *self = PhaseTracker::new(self.cfg, self.initial_rate_hz, self.initial_rate_sd_hz);
    }

    /// One sample: measured phase (NaN = none), its sd (cycles) and confidence; `dt_secs` the
    /// sample period. Returns (phase, advance this sample in cycles >= 0).
    pub fn step(
        &mut self,
        measured: f64,
        meas_sd: f64,
        confidence: f64,
        dt_secs: f64,
    ) -> (f64, f64) {
        self.step_multi(&[(measured, meas_sd, confidence)], dt_secs)
    }

    /// As [`PhaseTracker::step`] with several phase measurements `(phase, sd, confidence)`
    /// applied in turn (e.g. the projection and, on a detected heel strike, the detector's
    /// phase).
    pub fn step_multi(&mut self, measurements: &[(f64, f64, f64)], dt_secs: f64) -> (f64, f64) {
        let Some(prev) = self.phase else {
            if let Some(&(z, sd, _)) = measurements.iter().find(|m| m.0.is_finite()) {
                self.phase = Some(wrap01(z));
                self.p[0] = (sd * self.cfg.meas_sd_scale)
                    .max(self.cfg.min_meas_sd)
                    .powi(2);
                return (wrap01(z), 0.0);
            }
            return (f64::NAN, 0.0);
        };
        // predict
        let q = self.cfg.rate_accel_var;
        let (dt, [p00, p01, p11]) = (dt_secs, self.p);
        let mut x0 = prev + self.rate_hz * dt;
        let mut x1 = self.rate_hz;
        let mut np = [
            p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt * dt * dt / 3.0,
            p01 + dt * p11 + q * dt * dt / 2.0,
            p11 + q * dt,
        ];
        for &(measured, meas_sd, confidence) in measurements {
            if !(measured.is_finite() && confidence >= self.cfg.min_confidence) {
                continue;
            }
            let r = (meas_sd * self.cfg.meas_sd_scale)
                .max(self.cfg.min_meas_sd)
                .powi(2);
            let innov = wrap_diff(measured, x0);
            let s = np[0] + r;
            if self.rejected >= self.cfg.relock_after {
                x0 = measured;
                np = [r, 0.0, self.initial_rate_sd_hz.powi(2)];
                self.rejected = 0;
            } else if innov.abs() <= self.cfg.gate_sd * s.sqrt() {
                let (k0, k1) = (np[0] / s, np[1] / s);
                x0 += k0 * innov;
                x1 += k1 * innov;
                np = [(1.0 - k0) * np[0], (1.0 - k0) * np[1], np[2] - k1 * np[1]];
                self.rejected = 0;
            } else {
                self.rejected += 1;
            }
        }
        self.rate_hz = x1.clamp(self.cfg.min_rate_hz, self.cfg.max_rate_hz);
        self.p = np;
        let adv = wrap_diff(x0, prev).clamp(0.0, 0.25);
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
    /// Its circular sd over the training steps (cycles).
    #[serde(default)]
    pub detector_phase_sd: f64,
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
        ClockState {
            cfg,
            period_secs: cfg.mean_step_secs,
            since_secs: None,
        }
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
                (
                    wrap01(self.cfg.detector_phase + frac),
                    1.0 / self.period_secs,
                )
            }
        }
    }
}
