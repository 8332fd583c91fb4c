//! Gait synthesizer: both legs' tibia IMU (BNO055 fields) and shoe forces for a walking
//! condition. docs/emulator.md gives the shapes, the numbers and their sources.
//!
//! Time is in seconds from the synthesizer's start. A shared stride schedule drives both legs;
//! the right leg lags the left by half a stride. Each stride draws its own period, stance
//! fraction, angle amplitude/offset and force amplitudes (step-to-step variability), and the
//! base stride period follows a slow random walk (cadence variability). Within a stride, stride
//! parameters blend linearly into the next stride's so every signal is continuous.

use std::collections::VecDeque;

use gaitcast_wire::Leg;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use crate::sample::{ImuSample, ShoeSample};

/// m/s per mph.
pub const MS_PER_MPH: f64 = 0.44704;
/// Speed at which the level shapes are defined (3.0 mph, the thesis' level trial).
const REF_SPEED_MS: f64 = 3.0 * MS_PER_MPH;
/// Distance of the IMU below the knee joint centre (m), for the rotational accelerations.
const IMU_BELOW_KNEE_M: f64 = 0.30;
const GRAVITY_MS2: f64 = 9.81;

/// The walking task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConditionKind {
    /// Treadmill walking at a grade (0 = level; negative = downhill).
    Level,
    Incline,
    /// Stair ascent at a self-selected pace (speed and grade are ignored).
    Stairs,
}

/// A walking condition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaitCondition {
    pub kind: ConditionKind,
    /// Treadmill speed (mph), 1.8..=3.0 as in the thesis' trials.
    pub speed_mph: f64,
    /// Treadmill grade (%), -3..=6.
    pub grade_pct: f64,
}

/// Why a condition was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConditionError {
    #[error("unknown condition {0:?} (expected level, incline or stairs)")]
    Unknown(String),
    #[error("speed {0} mph outside the emulated range 1.8..=3.0 mph")]
    Speed(f64),
    #[error("grade {0} % outside the emulated range -3..=6 %")]
    Grade(f64),
}

impl Default for GaitCondition {
    fn default() -> Self {
        GaitCondition::level(3.0)
    }
}

impl GaitCondition {
    pub fn level(speed_mph: f64) -> Self {
        GaitCondition {
            kind: ConditionKind::Level,
            speed_mph,
            grade_pct: 0.0,
        }
    }
    pub fn incline(speed_mph: f64, grade_pct: f64) -> Self {
        GaitCondition {
            kind: ConditionKind::Incline,
            speed_mph,
            grade_pct,
        }
    }
    pub fn stairs() -> Self {
        GaitCondition {
            kind: ConditionKind::Stairs,
            speed_mph: 0.0,
            grade_pct: 0.0,
        }
    }

    /// Build from a name and optional speed/grade (defaults: 3.0 mph; incline 6 %).
    pub fn from_parts(
        name: &str,
        speed_mph: Option<f64>,
        grade_pct: Option<f64>,
    ) -> Result<Self, ConditionError> {
        let c = match name.trim().to_ascii_lowercase().as_str() {
            "level" => GaitCondition {
                kind: ConditionKind::Level,
                speed_mph: speed_mph.unwrap_or(3.0),
                grade_pct: grade_pct.unwrap_or(0.0),
            },
            "incline" | "slope" => {
                GaitCondition::incline(speed_mph.unwrap_or(3.0), grade_pct.unwrap_or(6.0))
            }
            "stairs" | "stair" => GaitCondition::stairs(),
            other => return Err(ConditionError::Unknown(other.to_string())),
        };
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<(), ConditionError> {
        if self.kind == ConditionKind::Stairs {
            return Ok(());
        }
        if !(1.8..=3.0).contains(&self.speed_mph) {
            return Err(ConditionError::Speed(self.speed_mph));
        }
        if !(-3.0..=6.0).contains(&self.grade_pct) {
            return Err(ConditionError::Grade(self.grade_pct));
        }
        Ok(())
    }

    /// "level", "incline" or "stairs" (a level condition with a non-zero grade is "incline").
    pub fn name(&self) -> &'static str {
        match self.kind {
            ConditionKind::Stairs => "stairs",
            _ if self.grade_pct != 0.0 => "incline",
            _ => "level",
        }
    }

    fn speed_ms(&self) -> f64 {
        self.speed_mph * MS_PER_MPH
    }
}

/// A raised-cosine bump over stance-normalised time: centre, half-width, amplitude (counts).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bump {
    centre: f64,
    half_width: f64,
    counts: f64,
}

fn bump(centre: f64, half_width: f64, counts: f64) -> Bump {
    Bump {
        centre,
        half_width,
        counts,
    }
}

impl Bump {
    /// Value at stance fraction `s` in [0, 1]; zero outside the bump and at s = 0 and 1.
    fn at(&self, s: f64) -> f64 {
        let lo = self.centre - self.half_width;
        let hi = self.centre + self.half_width;
        // keep the bump inside stance so forces start and end at zero
        let lo = lo.max(0.0);
        let hi = hi.min(1.0);
        if s <= lo || s >= hi {
            return 0.0;
        }
        let c = 0.5 * (lo + hi);
        let w = 0.5 * (hi - lo);
        self.counts * 0.5 * (1.0 + (std::f64::consts::PI * (s - c) / w).cos())
    }
}

/// The deterministic shape of one condition.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitShape {
    /// Mean stride period (s).
    pub stride_s: f64,
    /// Stance fraction of the stride (duty factor).
    pub duty: f64,
    /// Sagittal tibia angle keypoints (stride phase in [0,1), deg), periodic.
    angle_keys: Vec<(f64, f64)>,
    /// Per sensor (heel, toe, met_inner, met_outer): bumps over stance fraction.
    force: [Vec<Bump>; 4],
}

impl GaitShape {
    /// The shape of a condition (docs/emulator.md, "Conditions").
    pub fn of(cond: &GaitCondition) -> Self {
        match cond.kind {
            ConditionKind::Stairs => Self::stairs(),
            _ => Self::treadmill(cond.speed_ms(), cond.grade_pct),
        }
    }

    fn treadmill(v_ms: f64, grade: f64) -> Self {
        // Cadence rises with speed: about 90 steps/min at 0.8 m/s and 108 at 1.34 m/s.
        let cadence_spm = 64.0 + 33.0 * v_ms - 0.5 * grade;
        let stride_s = 120.0 / cadence_spm;
        // Stance lengthens as speed falls: ~62 % at 1.34 m/s, ~64 % at 0.8 m/s; uphill a bit more.
        let duty = 0.68 - 0.045 * v_ms + 0.002 * grade;
        let ang = 0.75 + 0.25 * v_ms / REF_SPEED_MS;
        // Uphill: shank less forward at contact and in terminal swing, more inclined in late stance.
        let fwd = |deg: f64| ang * deg - 0.7 * grade;
        let back = |deg: f64| ang * deg * (1.0 + 0.03 * grade);
        let angle_keys = vec![
            (0.00, fwd(21.0)),
            (0.10, fwd(8.0)),
            (0.25, ang * 0.0),
            (0.40, back(-8.0)),
            (0.50, back(-16.0)),
            (0.58, back(-30.0)),
            (0.66, back(-44.0)),
            (0.72, back(-40.0)),
            (0.80, back(-15.0)),
            (0.88, fwd(16.0)),
            (0.94, fwd(25.0)),
        ];
        let impact = (0.7 + 0.3 * v_ms / REF_SPEED_MS) * (1.0 - 0.06 * grade).max(0.3);
        let fore = (0.85 + 0.15 * v_ms / REF_SPEED_MS) * (1.0 + 0.04 * grade);
        let late = 0.01 * grade; // forefoot peak later uphill
        let force = [
            vec![
                bump(0.12, 0.12, 2300.0 * impact),
                bump(0.32, 0.20, 700.0 * impact),
            ],
            vec![
                bump(0.55 + late, 0.25, 350.0 * fore),
                bump(0.82 + late, 0.16, 1400.0 * fore),
            ],
            vec![
                bump(0.40, 0.30, 700.0),
                bump(0.76 + late, 0.20, 1400.0 * fore),
            ],
            vec![
                bump(0.35, 0.30, 900.0),
                bump(0.72 + late, 0.22, 1100.0 * fore),
            ],
        ];
        GaitShape {
            stride_s,
            duty,
            angle_keys,
            force,
        }
    }

    fn stairs() -> Self {
        // Stair ascent: slower stride, forefoot contact, shank mostly inclined proximal-forward.
        let angle_keys = vec![
            (0.00, -2.0),
            (0.10, -10.0),
            (0.25, -8.0),
            (0.45, -4.0),
            (0.55, -14.0),
            (0.62, -32.0),
            (0.72, -46.0),
            (0.82, -28.0),
            (0.92, -6.0),
        ];
        let force = [
            vec![bump(0.15, 0.12, 350.0)],
            vec![bump(0.50, 0.30, 700.0), bump(0.82, 0.15, 1900.0)],
            vec![bump(0.22, 0.20, 1400.0), bump(0.75, 0.20, 1800.0)],
            vec![bump(0.20, 0.20, 1500.0), bump(0.72, 0.20, 1500.0)],
        ];
        GaitShape {
            stride_s: 1.35,
            duty: 0.64,
            angle_keys,
            force,
        }
    }

    /// Sagittal tibia angle at stride phase `p` (deg): periodic cubic Hermite through the
    /// keypoints with finite-difference (Catmull-Rom) tangents.
    pub fn angle_deg(&self, p: f64) -> f64 {
        let k = &self.angle_keys;
        let n = k.len();
        let p = p.rem_euclid(1.0);
        let i = k.iter().rposition(|&(kp, _)| kp <= p).unwrap_or(0);
        let at = |j: isize| -> (f64, f64) {
            let nn = n as isize;
            let wraps = j.div_euclid(nn) as f64;
            let (kp, kv) = k[j.rem_euclid(nn) as usize];
            (kp + wraps, kv)
        };
        let i = i as isize;
        let (p0, v0) = at(i);
        let (p1, v1) = at(i + 1);
        let (pm, vm) = at(i - 1);
        let (p2, v2) = at(i + 2);
        let m0 = (v1 - vm) / (p1 - pm);
        let m1 = (v2 - v0) / (p2 - p0);
        let h = p1 - p0;
        let u = (p - p0) / h;
        let (u2, u3) = (u * u, u * u * u);
        (2.0 * u3 - 3.0 * u2 + 1.0) * v0
            + (u3 - 2.0 * u2 + u) * h * m0
            + (-2.0 * u3 + 3.0 * u2) * v1
            + (u3 - u2) * h * m1
    }

    /// Force of sensor `k` at stance fraction `s` (counts, before per-stride scaling).
    pub fn force_counts(&self, k: usize, s: f64) -> f64 {
        self.force[k].iter().map(|b| b.at(s)).sum()
    }
}

/// Faults that change what a leg's sensors measure.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegFaults {
    /// Sensor slip: added to the sagittal angle (deg) and, a quarter of it, to the tilt.
    pub slip_deg: f64,
    /// Lacing preload added to each shoe sensor (counts).
    pub preload_counts: [f64; 4],
    /// Foot held off the ground: shoe near zero, tibia hanging still.
    pub foot_off_ground: bool,
}

/// Default magnitudes of the on/off faults of the API.
pub const SLIP_DEG: f64 = 6.0;
/// Lacing preload: mostly on the metatarsal sensors, which sit under the laces (thesis 3.3).
pub const PRELOAD_COUNTS: [f64; 4] = [40.0, 60.0, 350.0, 300.0];

/// One stride's drawn parameters.
#[derive(Debug, Clone)]
struct Stride {
    start_s: f64,
    period_s: f64,
    shape: std::sync::Arc<GaitShape>,
    /// Per leg: stance fraction, angle scale, angle offset (deg), force scale per sensor.
    duty: [f64; 2],
    angle_scale: [f64; 2],
    angle_offset_deg: [f64; 2],
    force_scale: [[f64; 4]; 2],
}

/// Sensor noise levels (1 sd) before quantisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    pub euler_deg: f64,
    pub gyro_dps: f64,
    pub acc_ms2: f64,
    pub force_counts: f64,
    /// Reading of an unloaded sensor (counts).
    pub force_floor_counts: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            euler_deg: 0.15,
            gyro_dps: 0.8,
            acc_ms2: 0.08,
            force_counts: 6.0,
            force_floor_counts: 18.0,
        }
    }
}

/// The synthesizer for one subject (both legs).
#[derive(Debug)]
pub struct GaitSynth {
    condition: GaitCondition,
    shape: std::sync::Arc<GaitShape>,
    rng: rand::rngs::SmallRng,
    strides: VecDeque<Stride>,
    /// First stride index held in `strides`.
    first_index: i64,
    /// Slow random walk of the base stride period (relative deviation).
    cadence_walk: f64,
    faults: [LegFaults; 2],
    /// Mount: heading (deg) and frontal tilt (deg) of each IMU.
    mount_heading_deg: [f64; 2],
    mount_tilt_deg: [f64; 2],
    noise: NoiseModel,
}

fn leg_index(leg: Leg) -> usize {
    match leg {
        Leg::Left => 0,
        Leg::Right => 1,
    }
}

impl GaitSynth {
    /// Stride-to-stride coefficient of variation of the stride period.
    pub const STRIDE_CV: f64 = 0.02;

    pub fn new(condition: GaitCondition, seed: u64) -> Self {
        let shape = std::sync::Arc::new(GaitShape::of(&condition));
        let mut synth = GaitSynth {
            condition,
            shape,
            rng: rand::rngs::SmallRng::seed_from_u64(seed ^ 0x6761_6974),
            strides: VecDeque::new(),
            first_index: 0,
            cadence_walk: 0.0,
            faults: [LegFaults::default(); 2],
            mount_heading_deg: [92.0, 88.0],
            mount_tilt_deg: [1.5, -1.0],
            noise: NoiseModel::default(),
        };
        let first = synth.draw_stride(0.0);
        synth.strides.push_back(first);
        synth
    }

    pub fn condition(&self) -> GaitCondition {
        self.condition
    }

    /// Change the condition; strides drawn from now on use it.
    pub fn set_condition(&mut self, condition: GaitCondition) {
        if condition != self.condition {
            self.condition = condition;
            self.shape = std::sync::Arc::new(GaitShape::of(&condition));
        }
    }

    pub fn set_faults(&mut self, leg: Leg, faults: LegFaults) {
        self.faults[leg_index(leg)] = faults;
    }

    pub fn noise(&self) -> NoiseModel {
        self.noise
    }

    fn draw_stride(&mut self, start_s: f64) -> Stride {
        let n01 = |rng: &mut rand::rngs::SmallRng| -> f64 {
            Normal::new(0.0, 1.0).map(|d| d.sample(rng)).unwrap_or(0.0)
        };
        // AR(1) walk with a ~30-stride memory and 1.5 % stationary spread.
        let a = 0.97f64;
        self.cadence_walk =
            a * self.cadence_walk + (1.0 - a * a).sqrt() * 0.015 * n01(&mut self.rng);
        let period_s =
            self.shape.stride_s * (1.0 + self.cadence_walk + Self::STRIDE_CV * n01(&mut self.rng));
        let mut duty = [0.0; 2];
        let mut angle_scale = [0.0; 2];
        let mut angle_offset_deg = [0.0; 2];
        let mut force_scale = [[0.0; 4]; 2];
        for l in 0..2 {
            duty[l] = (self.shape.duty + 0.008 * n01(&mut self.rng)).clamp(0.5, 0.8);
            angle_scale[l] = 1.0 + 0.03 * n01(&mut self.rng);
            angle_offset_deg[l] = 0.6 * n01(&mut self.rng);
            for scale in force_scale[l].iter_mut() {
                *scale = (1.0 + 0.06 * n01(&mut self.rng)).max(0.5);
            }
        }
        Stride {
            start_s,
            period_s: period_s.max(0.5),
            shape: self.shape.clone(),
            duty,
            angle_scale,
            angle_offset_deg,
            force_scale,
        }
    }

    /// Make sure strides cover time `t_s` (plus the next one for blending).
    fn extend_to(&mut self, t_s: f64) {
        loop {
            let (end, count) = match self.strides.back() {
                Some(last) => (last.start_s + last.period_s, self.strides.len()),
                None => (0.0, 0),
            };
            if end > t_s + 3.0 && count >= 3 {
                break;
            }
            let next = self.draw_stride(end);
            self.strides.push_back(next);
        }
        // keep a few seconds behind for legs lagging and devices sampling slightly late
        while self.strides.len() > 4
            && self
                .strides
                .get(2)
                .is_some_and(|s| s.start_s + s.period_s < t_s - 3.0)
        {
            self.strides.pop_front();
            self.first_index += 1;
        }
    }

    /// Continuous stride count at time `t` (stride index + phase).
    fn global_phase(&self, t_s: f64) -> f64 {
        for (i, s) in self.strides.iter().enumerate() {
            if t_s < s.start_s + s.period_s {
                let p = ((t_s - s.start_s) / s.period_s).max(0.0);
                return self.first_index as f64 + i as f64 + p;
            }
        }
        self.first_index as f64 + self.strides.len() as f64
    }

    fn stride(&self, index: i64) -> Option<&Stride> {
        let i = index - self.first_index;
        if i < 0 {
            return self.strides.front();
        }
        self.strides.get(i as usize).or(self.strides.back())
    }

    /// Stride phase of `leg` at `t_s`: (stride index, phase in [0,1)). Phase 0 = foot contact.
    pub fn leg_phase(&mut self, leg: Leg, t_s: f64) -> (i64, f64) {
        self.extend_to(t_s);
        let lag = if leg == Leg::Right { 0.5 } else { 0.0 };
        let psi = self.global_phase(t_s) - lag;
        let j = psi.floor();
        (j as i64, psi - j)
    }

    /// Noise-free sagittal angle (deg) of `leg` at `t_s`, faults included.
    pub fn angle_clean_deg(&mut self, leg: Leg, t_s: f64) -> f64 {
        let l = leg_index(leg);
        let f = self.faults[l];
        if f.foot_off_ground {
            // leg hanging: small slow sway about vertical
            return 2.0 * (std::f64::consts::TAU * 0.4 * t_s).sin() + f.slip_deg;
        }
        let (j, p) = self.leg_phase(leg, t_s);
        let (Some(a), Some(b)) = (self.stride(j), self.stride(j + 1)) else {
            return f.slip_deg;
        };
        let lerp = |x: f64, y: f64| x + (y - x) * p;
        let va = a.shape.angle_deg(p);
        let vb = b.shape.angle_deg(p);
        let base = lerp(va, vb);
        base * lerp(a.angle_scale[l], b.angle_scale[l])
            + lerp(a.angle_offset_deg[l], b.angle_offset_deg[l])
            + f.slip_deg
    }

    fn tilt_clean_deg(&mut self, leg: Leg, t_s: f64) -> f64 {
        let l = leg_index(leg);
        let (_, p) = self.leg_phase(leg, t_s);
        let sway = if self.faults[l].foot_off_ground {
            0.0
        } else {
            2.5 * (std::f64::consts::TAU * p).sin()
        };
        self.mount_tilt_deg[l] + sway + 0.25 * self.faults[l].slip_deg
    }

    fn heading_clean_deg(&mut self, leg: Leg, t_s: f64) -> f64 {
        let l = leg_index(leg);
        let (_, p) = self.leg_phase(leg, t_s);
        self.mount_heading_deg[l] + 3.0 * (std::f64::consts::TAU * p + 1.0).sin()
    }

    /// Noise-free shoe forces (counts) of `leg` at `t_s`, faults included, floor included.
    pub fn forces_clean(&mut self, leg: Leg, t_s: f64) -> [f64; 4] {
        let l = leg_index(leg);
        let f = self.faults[l];
        let floor = self.noise.force_floor_counts;
        let mut out = [floor; 4];
        if !f.foot_off_ground {
            let (j, p) = self.leg_phase(leg, t_s);
            if let Some(st) = self.stride(j) {
                let duty = st.duty[l];
                if p < duty {
                    let s = p / duty;
                    for (k, o) in out.iter_mut().enumerate() {
                        *o += st.shape.force_counts(k, s) * st.force_scale[l][k];
                    }
                }
            }
        }
        for (o, pre) in out.iter_mut().zip(f.preload_counts) {
            *o += pre;
        }
        out
    }

    /// One noisy IMU sample of `leg` at `t_s` (before 16-bit quantisation).
    pub fn imu(&mut self, leg: Leg, t_s: f64, rng: &mut impl Rng) -> ImuSample {
        let h = 1e-3;
        let pitch = self.angle_clean_deg(leg, t_s);
        let pitch_prev = self.angle_clean_deg(leg, t_s - h);
        let pitch_next = self.angle_clean_deg(leg, t_s + h);
        let roll = self.tilt_clean_deg(leg, t_s);
        let roll_rate =
            (self.tilt_clean_deg(leg, t_s + h) - self.tilt_clean_deg(leg, t_s - h)) / (2.0 * h);
        let heading = self.heading_clean_deg(leg, t_s);
        let heading_rate = (self.heading_clean_deg(leg, t_s + h)
            - self.heading_clean_deg(leg, t_s - h))
            / (2.0 * h);
        let omega_dps = (pitch_next - pitch_prev) / (2.0 * h);
        let alpha_dps2 = (pitch_next - 2.0 * pitch + pitch_prev) / (h * h);
        let nz = self.noise;
        let mut gauss = |sd: f64| Normal::new(0.0, sd).map(|d| d.sample(rng)).unwrap_or(0.0);
        let euler_deg = [
            (heading + gauss(nz.euler_deg)).rem_euclid(360.0),
            roll + gauss(nz.euler_deg),
            pitch + gauss(nz.euler_deg),
        ];
        let q = quat_world_from_sensor(euler_deg[0], euler_deg[1], euler_deg[2]);
        // Shank as a pendulum about the knee: the IMU r below the knee sees tangential
        // alpha*r along +y and centripetal omega^2*r along +z (sensor axes).
        let w = omega_dps.to_radians();
        let a = alpha_dps2.to_radians();
        let lin = [
            gauss(nz.acc_ms2),
            a * IMU_BELOW_KNEE_M + gauss(nz.acc_ms2),
            w * w * IMU_BELOW_KNEE_M + gauss(nz.acc_ms2),
        ];
        let g_sensor = rotate_inverse(q, [0.0, 0.0, GRAVITY_MS2]);
        let acc = [
            lin[0] + g_sensor[0],
            lin[1] + g_sensor[1],
            lin[2] + g_sensor[2],
        ];
        ImuSample {
            euler_deg,
            quat: q,
            gyro_dps: [
                omega_dps + gauss(nz.gyro_dps),
                roll_rate + gauss(nz.gyro_dps),
                heading_rate + gauss(nz.gyro_dps),
            ],
            acc_ms2: acc,
            lin_acc_ms2: lin,
        }
    }

    /// One noisy shoe sample of `leg` at `t_s` (before 12-bit quantisation).
    pub fn shoe(&mut self, leg: Leg, t_s: f64, rng: &mut impl Rng) -> ShoeSample {
        let clean = self.forces_clean(leg, t_s);
        let sd = self.noise.force_counts;
        let noise = Normal::new(0.0, sd).ok();
        let counts = clean.map(|c| c + noise.map(|d| d.sample(rng)).unwrap_or(0.0));
        ShoeSample { counts }
    }
}

/// Quaternion (w, x, y, z) of world_from_sensor = Rz(heading) * Ry(roll) * Rx(pitch).
pub fn quat_world_from_sensor(heading_deg: f64, roll_deg: f64, pitch_deg: f64) -> [f64; 4] {
    let axis = |deg: f64, i: usize| {
        let half = deg.to_radians() / 2.0;
        let mut q = [half.cos(), 0.0, 0.0, 0.0];
        q[i + 1] = half.sin();
        q
    };
    quat_mul(
        quat_mul(axis(heading_deg, 2), axis(roll_deg, 1)),
        axis(pitch_deg, 0),
    )
}

fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// sensor_from_world applied to a world vector, for q = world_from_sensor.
fn rotate_inverse(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let conj = [q[0], -q[1], -q[2], -q[3]];
    let p = [0.0, v[0], v[1], v[2]];
    let r = quat_mul(quat_mul(conj, p), q);
    [r[1], r[2], r[3]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_spline_passes_through_keypoints_and_is_periodic() {
        let shape = GaitShape::of(&GaitCondition::level(3.0));
        for &(p, v) in &shape.angle_keys {
            assert!((shape.angle_deg(p) - v).abs() < 1e-9);
        }
        assert!((shape.angle_deg(0.0) - shape.angle_deg(1.0 - 1e-9)).abs() < 1e-5);
    }

    #[test]
    fn forces_are_zero_at_contact_and_in_swing() {
        for cond in [
            GaitCondition::level(3.0),
            GaitCondition::incline(3.0, 6.0),
            GaitCondition::stairs(),
        ] {
            let shape = GaitShape::of(&cond);
            for k in 0..4 {
                assert_eq!(shape.force_counts(k, 0.0), 0.0);
                assert_eq!(shape.force_counts(k, 1.0), 0.0);
            }
        }
    }

    #[test]
    fn gravity_reads_up_on_z_when_standing() {
        let q = quat_world_from_sensor(90.0, 0.0, 0.0);
        let g = rotate_inverse(q, [0.0, 0.0, GRAVITY_MS2]);
        assert!((g[2] - GRAVITY_MS2).abs() < 1e-9 && g[0].abs() < 1e-9 && g[1].abs() < 1e-9);
        // pitch +30 deg (distal shank forward): the top tilts posterior, gravity gains a -y
        // component... the up vector in sensor axes is (0, sin, cos) rotated back: y = +sin.
        let q = quat_world_from_sensor(0.0, 0.0, 30.0);
        let g = rotate_inverse(q, [0.0, 0.0, 1.0]);
        assert!((g[1] - 0.5).abs() < 1e-9, "{g:?}");
    }

    #[test]
    fn conditions_are_validated() {
        assert!(GaitCondition::from_parts("level", Some(3.5), None).is_err());
        assert!(GaitCondition::from_parts("incline", None, Some(8.0)).is_err());
        assert!(GaitCondition::from_parts("skipping", None, None).is_err());
        let c = GaitCondition::from_parts("incline", None, None).expect("default incline");
        assert_eq!(c.grade_pct, 6.0);
        assert_eq!(c.name(), "incline");
    }
}
