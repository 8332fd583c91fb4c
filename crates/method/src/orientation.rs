//! Sagittal shank angle from gyroscope + accelerometer by a causal complementary filter, for
//! data without a fused orientation (the walking-pipino files; live BNO055 data brings its own).
//!
//! Accelerometer tilt: `theta_acc = atan2(ap_sign * a_ap, a_long)` (deg), where `a_long` is
//! the axis along the shank (+1 g standing) and `a_ap` the antero-posterior axis; `ap_sign`
//! makes the tilt increase when the sagittal gyro is positive. Filter (per sample `dt`):
//! `theta_k = alpha (theta_{k-1} + omega_k dt) + (1 - alpha) theta_acc_k`,
//! `alpha = tau / (tau + dt)`, so the gyro carries the fast motion and gravity fixes the drift
//! with time constant `tau`. Gaps (NaN) hold the last angle and emit NaN.

use crate::{Channel, MethodError, Trial};

/// Complementary-filter settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComplementaryFilter {
    /// Time constant of the gravity correction (s).
    pub tau_secs: f64,
    /// Sample period (s).
    pub dt_secs: f64,
}

/// State of a running complementary filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComplementaryState {
    pub cfg: ComplementaryFilter,
    pub angle_deg: Option<f64>,
}

impl ComplementaryState {
    pub fn new(cfg: ComplementaryFilter) -> Self {
        ComplementaryState {
            cfg,
            angle_deg: None,
        }
    }

    /// One sample: sagittal rate (deg/s) and accelerometer tilt (deg). Returns the angle (deg).
    pub fn step(&mut self, gyro_sag_dps: f64, tilt_acc_deg: f64) -> f64 {
        if !gyro_sag_dps.is_finite() || !tilt_acc_deg.is_finite() {
            return f64::NAN;
        }
        let alpha = self.cfg.tau_secs / (self.cfg.tau_secs + self.cfg.dt_secs);
        let next = match self.angle_deg {
            None => tilt_acc_deg,
            Some(prev) => {
                alpha * (prev + gyro_sag_dps * self.cfg.dt_secs) + (1.0 - alpha) * tilt_acc_deg
            }
        };
        self.angle_deg = Some(next);
        next
    }
}

/// Accelerometer tilt in the sagittal plane (deg): `atan2(ap_sign * a_ap, a_long)`.
pub fn accel_tilt_deg(acc_long: f64, acc_ap: f64, ap_sign: f64) -> f64 {
    (ap_sign * acc_ap).atan2(acc_long).to_degrees()
}

/// Runs the filter over whole channels (causal: sample k uses samples <= k only).
pub fn sagittal_angle_deg(
    gyro_sag_dps: &[f64],
    acc_long: &[f64],
    acc_ap: &[f64],
    ap_sign: f64,
    cfg: ComplementaryFilter,
) -> Vec<f64> {
    let mut st = ComplementaryState::new(cfg);
    gyro_sag_dps
        .iter()
        .zip(acc_long.iter().zip(acc_ap))
        .map(|(&g, (&al, &aa))| st.step(g, accel_tilt_deg(al, aa, ap_sign)))
        .collect()
}

/// Name of the angle channel [`with_estimated_angle`] inserts.
pub const ANGLE_CHANNEL: &str = "shank_angle_deg";

fn find<'a>(chs: &'a [Channel], suffixes: &[&str]) -> Option<&'a Channel> {
    chs.iter()
        .find(|c| suffixes.iter().any(|s| c.name.contains(s)))
}

/// Returns a copy of `trial` whose observed channels start with an estimated sagittal shank
/// angle ([`ANGLE_CHANNEL`]), followed by the existing observed channels (the first of which
/// must be the sagittal angular velocity in deg/s, positive = distal shank swinging forward).
///
/// Reads `imu_raw` channels named with `acc_x` (along the shank), `acc_y` (antero-posterior)
/// and `gyro_z` (medio-lateral, used only for its sign relative to the sagittal rate: the
/// dataset flips z on the left leg). `tau_secs` = 1 s. If the trial already has an
/// `*angle*` observed channel it is returned unchanged.
pub fn with_estimated_angle(trial: &Trial) -> Result<Trial, MethodError> {
    if trial.observed.iter().any(|c| c.name.contains("angle")) {
        return Ok(trial.clone());
    }
    let bad = |what: &str| MethodError::BadTrial {
        trial: trial.name.clone(),
        what: what.to_string(),
    };
    let sag = trial
        .observed
        .first()
        .ok_or_else(|| bad("no observed channel (need the sagittal gyro, deg/s)"))?;
    let acc_long =
        find(&trial.imu_raw, &["acc_x"]).ok_or_else(|| bad("imu_raw has no `acc_x` channel"))?;
    let acc_ap =
        find(&trial.imu_raw, &["acc_y"]).ok_or_else(|| bad("imu_raw has no `acc_y` channel"))?;
    let n = sag.values.len();
    if acc_long.values.len() != n || acc_ap.values.len() != n {
        return Err(bad(
            "imu_raw channels and the sagittal gyro have different lengths",
        ));
    }
    // Sign: the sagittal rate is +-gyro_z; gravity in the sensor frame turns the other way.
    let zsign = match find(&trial.imu_raw, &["gyro_z"]) {
        Some(gz) if gz.values.len() == n => {
            let s: f64 = gz
                .values
                .iter()
                .zip(&sag.values)
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .map(|(a, b)| a * b)
                .sum();
            if s >= 0.0 {
                1.0
            } else {
                -1.0
            }
        }
        _ => 1.0,
    };
    let ap_sign = -zsign;
    let dt = 1.0 / trial.sample_rate_hz;
    let angle = sagittal_angle_deg(
        &sag.values,
        &acc_long.values,
        &acc_ap.values,
        ap_sign,
        ComplementaryFilter {
            tau_secs: 1.0,
            dt_secs: dt,
        },
    );
    let mut out = trial.clone();
    out.observed.insert(
        0,
        Channel {
            name: ANGLE_CHANNEL.to_string(),
            values: angle,
        },
    );
    Ok(out)
}

/// Extra observed channels derived from the raw accelerometer, in a frame that does not depend
/// on how the sensor's axes are mounted: `acc_long_ms2` = the axis along the shank, signed to
/// read about +9.8 standing (it carries the impact at heel strike); `acc_ap_ms2` = the
/// antero-posterior axis signed **posterior-positive** (it reads `-g sin(theta)` at a static
/// shank angle `theta`, + = distal shank forward). The raw axes and signs come from the
/// trial's own IMU data ([`detect_shank_axes`]), so walking-pipino's mounts (x along the shank,
/// z medio-lateral, mirrored on the left leg) and the lab's BNO055 convention (docs/protocol.md:
/// x medio-lateral, y anterior, z proximal) give the same channels.
pub const ACC_CHANNELS: &[&str] = &["acc_long_ms2", "acc_ap_ms2"];

/// The shank's rotation rate out of the sagittal plane (deg/s, >= 0): the magnitude of the
/// gyro about the long and antero-posterior axes of [`detect_shank_axes`] (axial rotation and
/// ab/adduction together), sign-free so that left and right legs and any mount agree.
pub const GYRO_OFFPLANE: &str = "gyro_offplane_dps";

/// Where the shank's long and antero-posterior directions lie among a trial's raw
/// accelerometer axes (0 = x, 1 = y, 2 = z), with the signs that give [`ACC_CHANNELS`]:
/// `acc_long_ms2 = long_sign * acc[long_axis]`, `acc_ap_ms2 = ap_sign * acc[ap_axis]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShankAxes {
    pub long_axis: usize,
    pub long_sign: f64,
    pub ap_axis: usize,
    pub ap_sign: f64,
}

impl ShankAxes {
    /// `[acc_long_ms2, acc_ap_ms2]` of one raw accelerometer sample (m/s^2, sensor axes).
    pub fn project(&self, acc_ms2: [f64; 3]) -> [f64; 2] {
        [
            self.long_sign * acc_ms2[self.long_axis],
            self.ap_sign * acc_ms2[self.ap_axis],
        ]
    }
}

fn raw_axes<'a>(trial: &'a Trial, kind: &str) -> Result<[&'a [f64]; 3], MethodError> {
    let mut out: [&[f64]; 3] = [&[], &[], &[]];
    for (i, a) in ["x", "y", "z"].iter().enumerate() {
        let name = format!("{kind}_{a}");
        let ch = find(&trial.imu_raw, &[name.as_str()]).ok_or_else(|| MethodError::BadTrial {
            trial: trial.name.clone(),
            what: format!("imu_raw has no `{name}` channel"),
        })?;
        if ch.values.len() != trial.len() {
            return Err(MethodError::BadTrial {
                trial: trial.name.clone(),
                what: format!("imu_raw `{}` has a different length", ch.name),
            });
        }
        out[i] = &ch.values;
    }
    Ok(out)
}

/// Half-width (s) of the centred moving mean that removes drift and offsets before the sign of
/// the antero-posterior axis is fitted in [`detect_shank_axes`].
pub const SIGN_DETREND_SECS: f64 = 1.0;

/// Least-squares coefficient `c1` of `a = c1 theta + c2 alpha` (all detrended by the
/// moving mean of +-[`SIGN_DETREND_SECS`]): `theta` (rad) = the integrated sagittal rate,
/// `alpha` (rad/s^2) = its central difference, `a` (m/s^2) = one raw accelerometer axis. For
/// the anterior axis `c1` is about `+g` (gravity, `g sin(theta)`) and `c2` the IMU's distance
/// below the knee (tangential acceleration `alpha r`). Fitting both keeps the sign right where
/// the tangential term dominates the tilt's derivative (at gait frequencies `Omega^2 r` can
/// exceed `g`). Non-finite samples are left out.
fn gravity_coefficient(trial: &Trial, sag_dps: &[f64], acc: &[f64]) -> f64 {
    let n = trial.len();
    let dt = 1.0 / trial.sample_rate_hz;
    let half = (SIGN_DETREND_SECS * trial.sample_rate_hz).round().max(1.0) as usize;
    let mut theta = Vec::with_capacity(n);
    let mut acc_sum = 0.0;
    for w in sag_dps {
        if w.is_finite() {
            acc_sum += w.to_radians() * dt;
        }
        theta.push(if w.is_finite() { acc_sum } else { f64::NAN });
    }
    let detrend = |x: &[f64]| -> Vec<f64> {
        moving_mean(x, half)
            .iter()
            .zip(x)
            .map(|(m, v)| v - m)
            .collect()
    };
    let (th, a) = (detrend(&theta), detrend(acc));
    let (mut s11, mut s22, mut s12, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 1..n.saturating_sub(1) {
        let alpha = (sag_dps[k + 1] - sag_dps[k - 1]).to_radians() / (2.0 * dt);
        let (x1, x2, y) = (th[k], alpha, a[k]);
        if !(x1.is_finite() && x2.is_finite() && y.is_finite()) {
            continue;
        }
        s11 += x1 * x1;
        s22 += x2 * x2;
        s12 += x1 * x2;
        b1 += x1 * y;
        b2 += x2 * y;
    }
    let det = s11 * s22 - s12 * s12;
    (b1 * s22 - b2 * s12) / det
}

/// Centred moving mean over `k - half ..= k + half`, finite values only (NaN where none).
fn moving_mean(x: &[f64], half: usize) -> Vec<f64> {
    let mut sum = vec![0.0; x.len() + 1];
    let mut cnt = vec![0usize; x.len() + 1];
    for (k, v) in x.iter().enumerate() {
        let fin = v.is_finite();
        sum[k + 1] = sum[k] + if fin { *v } else { 0.0 };
        cnt[k + 1] = cnt[k] + usize::from(fin);
    }
    (0..x.len())
        .map(|k| {
            let (a, b) = (k.saturating_sub(half), (k + half + 1).min(x.len()));
            let n = cnt[b] - cnt[a];
            if n == 0 {
                f64::NAN
            } else {
                (sum[b] - sum[a]) / n as f64
            }
        })
        .collect()
}

/// Finds [`ShankAxes`] from the IMU data of a trial alone (no force channel is read):
/// - long axis: the accelerometer axis with the largest |mean| (gravity; the shank is near
///   vertical on average), signed so that its mean is positive;
/// - sagittal gyro axis: the gyro axis with the largest normalised |sum gyro_i x sag| against
///   the trial's sagittal rate (observed channel named `*sag_gyro*`, else the second observed
///   channel); the antero-posterior axis is the third one;
/// - AP sign: `-sign(c1)`, `c1` the gravity coefficient of the axis against the integrated
///   sagittal rate with the tangential acceleration fitted alongside (`gravity_coefficient`),
///   so the signed axis reads `-g sin(theta)` (posterior-positive, see [`ACC_CHANNELS`]). On
///   walking-pipino this agrees with the documented mounts on all 94 files (`tests/pipino.rs`)
///   and on the emulator's pendulum shank, where the tilt's derivative alone has the wrong
///   sign, it finds the lab convention (server `live_model` tests).
///
/// These are constants per trial computed over the whole trial (an axis choice and two signs,
/// not a fitted scale). Errors name what is missing or degenerate.
pub fn detect_shank_axes(trial: &Trial) -> Result<ShankAxes, MethodError> {
    let bad = |what: String| MethodError::BadTrial {
        trial: trial.name.clone(),
        what,
    };
    let sag = trial
        .observed
        .iter()
        .find(|c| c.name.contains("sag_gyro"))
        .or_else(|| trial.observed.get(1))
        .ok_or_else(|| bad("no sagittal rate channel among the observed".into()))?;
    let acc = raw_axes(trial, "acc")?;
    let gyro = raw_axes(trial, "gyro")?;
    let mean_abs = |v: &[f64]| {
        let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        f.iter().sum::<f64>() / f.len().max(1) as f64
    };
    let means: Vec<f64> = acc.iter().map(|a| mean_abs(a)).collect();
    let long_axis = (0..3)
        .max_by(|&a, &b| means[a].abs().total_cmp(&means[b].abs()))
        .unwrap_or(0);
    let long_sign = if means[long_axis] >= 0.0 { 1.0 } else { -1.0 };
    let gyro_score = |g: &[f64]| {
        let (mut dot, mut nn) = (0.0, 0.0);
        for (a, b) in g.iter().zip(&sag.values) {
            if a.is_finite() && b.is_finite() {
                dot += a * b;
                nn += a * a;
            }
        }
        if nn > 0.0 {
            dot.abs() / nn.sqrt()
        } else {
            0.0
        }
    };
    let scores: Vec<f64> = gyro.iter().map(|g| gyro_score(g)).collect();
    let sag_axis = (0..3)
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap_or(0);
    if sag_axis == long_axis {
        return Err(bad(format!(
            "the sagittal gyro axis ({}) is the accelerometer's gravity axis: cannot tell the antero-posterior axis",
            ["x", "y", "z"][sag_axis]
        )));
    }
    let ap_axis = 3 - sag_axis - long_axis;
    let s = gravity_coefficient(trial, &sag.values, acc[ap_axis]);
    if !(s.is_finite() && s != 0.0) {
        return Err(bad(
            "the antero-posterior accelerometer does not follow the shank angle (no walking?): cannot sign it".into(),
        ));
    }
    Ok(ShankAxes {
        long_axis,
        long_sign,
        ap_axis,
        ap_sign: if s > 0.0 { -1.0 } else { 1.0 },
    })
}

/// Whether [`ACC_CHANNELS`] can be derived for this trial: its raw gyro and accelerometer
/// axes are present and [`detect_shank_axes`] finds the shank frame.
pub fn has_acc_channels(trial: &Trial) -> bool {
    detect_shank_axes(trial).is_ok()
}

/// Whether every trial [`has_acc_channels`] (false for no trial).
pub fn all_have_acc_channels<'a>(trials: impl IntoIterator<Item = &'a Trial>) -> bool {
    let mut n = 0usize;
    for t in trials {
        if !has_acc_channels(t) {
            return false;
        }
        n += 1;
    }
    n > 0
}

/// Appends the named [`ACC_CHANNELS`] to the trial's observed channels (those already
/// present are kept as they are), with the axes of [`detect_shank_axes`]. Errors name the
/// missing raw channel or the unknown name.
pub fn with_extra_observed(trial: &Trial, names: &[&str]) -> Result<Trial, MethodError> {
    let mut out = trial.clone();
    if names
        .iter()
        .all(|n| out.observed.iter().any(|c| c.name == *n))
    {
        return Ok(out);
    }
    let axes = detect_shank_axes(trial)?;
    let acc = raw_axes(trial, "acc")?;
    for &name in names {
        if out.observed.iter().any(|c| c.name == name) {
            continue;
        }
        if name == GYRO_OFFPLANE {
            let gyro = raw_axes(trial, "gyro")?;
            let (a, b) = (gyro[axes.long_axis], gyro[axes.ap_axis]);
            out.observed.push(Channel {
                name: name.to_string(),
                values: a.iter().zip(b).map(|(x, y)| x.hypot(*y)).collect(),
            });
            continue;
        }
        let (axis, sign) = match name {
            "acc_long_ms2" => (axes.long_axis, axes.long_sign),
            "acc_ap_ms2" => (axes.ap_axis, axes.ap_sign),
            other => {
                return Err(MethodError::BadTrial {
                    trial: trial.name.clone(),
                    what: format!("unknown extra observed channel `{other}`"),
                })
            }
        };
        out.observed.push(Channel {
            name: name.to_string(),
            values: acc[axis].iter().map(|v| sign * v).collect(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests unwrap")]
    use super::*;

    const G_MS2: f64 = 9.81;

    /// A walking-like trial: angle `theta(t) = 25 sin(2 pi t) + 8 sin(4 pi t + 0.5)` deg (two
    /// harmonics, as gait has), its rate and angular acceleration, and raw axes built by
    /// `mount(theta_rad, rate_dps, alpha_rad_s2) -> (gyro[3], acc[3])`.
    fn trial_with(mount: impl Fn(f64, f64, f64) -> ([f64; 3], [f64; 3])) -> Trial {
        let n = 500;
        let dt = 0.01;
        let w1 = 2.0 * std::f64::consts::PI;
        let f = |k: usize| {
            let t = k as f64 * dt;
            let th = 25.0 * (w1 * t).sin() + 8.0 * (2.0 * w1 * t + 0.5).sin();
            let rate = 25.0 * w1 * (w1 * t).cos() + 16.0 * w1 * (2.0 * w1 * t + 0.5).cos();
            let acc =
                -25.0 * w1 * w1 * (w1 * t).sin() - 32.0 * w1 * w1 * (2.0 * w1 * t + 0.5).sin();
            (th, rate, acc.to_radians())
        };
        let theta: Vec<f64> = (0..n).map(|k| f(k).0).collect();
        let rate: Vec<f64> = (0..n).map(|k| f(k).1).collect();
        let mut raw: Vec<Channel> = [
            "gyro_x_dps",
            "gyro_y_dps",
            "gyro_z_dps",
            "acc_x_ms2",
            "acc_y_ms2",
            "acc_z_ms2",
        ]
        .iter()
        .map(|s| Channel {
            name: s.to_string(),
            values: Vec::new(),
        })
        .collect();
        for k in 0..n {
            let (th, w, al) = f(k);
            let (g, a) = mount(th.to_radians(), w, al);
            for i in 0..3 {
                raw[i].values.push(g[i]);
                raw[3 + i].values.push(a[i]);
            }
        }
        Trial {
            name: "synthetic".into(),
            sample_rate_hz: 100.0,
            observed: vec![
                Channel {
                    name: "shank_angle_deg".into(),
                    values: theta,
                },
                Channel {
                    name: "shank_sag_gyro_dps".into(),
                    values: rate,
                },
            ],
            controlled: vec![Channel {
                name: "heel_counts".into(),
                values: vec![0.0; n],
            }],
            heel_index: Some(0),
            imu_raw: raw,
        }
    }

    /// The off-plane rate is the magnitude of the two gyro axes that are not sagittal,
    /// whichever sensor axes those are and whatever their signs.
    #[test]
    fn the_off_plane_rate_is_the_magnitude_of_the_non_sagittal_gyro_axes() {
        let off = |t: f64| (3.0 + 40.0 * t, -25.0 * (2.0 * t).cos());
        // Lab mount: sagittal x, long z, AP y; walking-pipino right: sagittal z, long x, AP y.
        let lab = |t: f64, w: f64, _: f64| {
            let (a, b) = off(t);
            ([w, -b, a], [0.0, G_MS2 * t.sin(), G_MS2 * t.cos()])
        };
        let pipino = |t: f64, w: f64, _: f64| {
            let (a, b) = off(t);
            ([-a, b, w], [G_MS2 * t.cos(), -G_MS2 * t.sin(), 0.0])
        };
        for (name, trial) in [("lab", trial_with(lab)), ("pipino", trial_with(pipino))] {
            let out = with_extra_observed(&trial, &[GYRO_OFFPLANE]).expect("off-plane rate");
            let ch = out.observed.last().expect("appended");
            assert_eq!(ch.name, GYRO_OFFPLANE);
            let theta = &trial.observed[0].values;
            for (k, v) in ch.values.iter().enumerate() {
                let (a, b) = off(theta[k].to_radians());
                assert!((v - a.hypot(b)).abs() < 1e-9, "{name} sample {k}: {v}");
            }
        }
        let err = with_extra_observed(&trial_with(lab), &["gyro_wobble_dps"]).expect_err("unknown");
        assert!(err.to_string().contains("gyro_wobble_dps"), "{err}");
    }

    /// walking-pipino's right and left mounts and the lab's BNO055 convention all give
    /// acc_long = +g cos(theta) and acc_ap = -g sin(theta).
    #[test]
    fn mounts_of_either_convention_give_the_same_shank_channels() {
        let pipino_right =
            |t: f64, w: f64, _: f64| ([0.0, 0.0, w], [G_MS2 * t.cos(), -G_MS2 * t.sin(), 0.0]);
        let pipino_left =
            |t: f64, w: f64, _: f64| ([0.0, 0.0, -w], [G_MS2 * t.cos(), G_MS2 * t.sin(), 0.0]);
        let lab = |t: f64, w: f64, _: f64| ([w, 0.0, 0.0], [0.0, G_MS2 * t.sin(), G_MS2 * t.cos()]);
        // Turned 180 deg about the anterior axis (x and z flip) / about the shank (x and y flip).
        let upside_down =
            |t: f64, w: f64, _: f64| ([-w, 0.0, 0.0], [0.0, G_MS2 * t.sin(), -G_MS2 * t.cos()]);
        let backwards =
            |t: f64, w: f64, _: f64| ([-w, 0.0, 0.0], [0.0, -G_MS2 * t.sin(), G_MS2 * t.cos()]);
        // The lab mount on a pendulum shank 0.4 m below the knee: at these frequencies the
        // tangential acceleration (Omega^2 r = 16-63 m/s^2 per rad) outweighs gravity's share.
        let pendulum = |t: f64, w: f64, alpha: f64| {
            let r = 0.4;
            let centripetal = w.to_radians().powi(2) * r;
            (
                [w, 0.0, 0.0],
                [
                    0.0,
                    G_MS2 * t.sin() + alpha * r,
                    G_MS2 * t.cos() + centripetal,
                ],
            )
        };
        let lab_axes = ShankAxes {
            long_axis: 2,
            long_sign: 1.0,
            ap_axis: 1,
            ap_sign: -1.0,
        };
        assert_eq!(
            detect_shank_axes(&trial_with(pendulum)).expect("axes"),
            lab_axes
        );
        let expect = [
            (
                ShankAxes {
                    long_axis: 0,
                    long_sign: 1.0,
                    ap_axis: 1,
                    ap_sign: 1.0,
                },
                trial_with(pipino_right),
            ),
            (
                ShankAxes {
                    long_axis: 0,
                    long_sign: 1.0,
                    ap_axis: 1,
                    ap_sign: -1.0,
                },
                trial_with(pipino_left),
            ),
            (
                ShankAxes {
                    long_axis: 2,
                    long_sign: 1.0,
                    ap_axis: 1,
                    ap_sign: -1.0,
                },
                trial_with(lab),
            ),
            (
                ShankAxes {
                    long_axis: 2,
                    long_sign: -1.0,
                    ap_axis: 1,
                    ap_sign: -1.0,
                },
                trial_with(upside_down),
            ),
            (
                ShankAxes {
                    long_axis: 2,
                    long_sign: 1.0,
                    ap_axis: 1,
                    ap_sign: 1.0,
                },
                trial_with(backwards),
            ),
        ];
        for (want, t) in &expect {
            assert_eq!(detect_shank_axes(t).expect("axes"), *want);
            let out = with_extra_observed(t, ACC_CHANNELS).expect("channels");
            assert_eq!(out.observed.len(), 4);
            for k in 0..t.len() {
                let th = t.observed[0].values[k].to_radians();
                assert!((out.observed[2].values[k] - G_MS2 * th.cos()).abs() < 1e-9);
                assert!((out.observed[3].values[k] + G_MS2 * th.sin()).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn missing_or_degenerate_axes_are_named() {
        let mut t = trial_with(|t, w, _| ([w, 0.0, 0.0], [0.0, G_MS2 * t.sin(), G_MS2 * t.cos()]));
        t.imu_raw.retain(|c| c.name != "acc_y_ms2");
        let err = with_extra_observed(&t, ACC_CHANNELS)
            .expect_err("no acc_y")
            .to_string();
        assert!(err.contains("acc_y"), "{err}");
        let t = trial_with(|_, w, _| ([w, 0.0, 0.0], [G_MS2, 0.0, 0.0]));
        let err = detect_shank_axes(&t)
            .expect_err("gyro axis = gravity axis")
            .to_string();
        assert!(err.contains("gravity"), "{err}");
        let t = trial_with(|t, w, _| ([w, 0.0, 0.0], [0.0, G_MS2 * t.sin(), G_MS2 * t.cos()]));
        let err = with_extra_observed(&t, &["acc_ml_ms2"])
            .expect_err("unknown")
            .to_string();
        assert!(err.contains("acc_ml_ms2"), "{err}");
    }
}
