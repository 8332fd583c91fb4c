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

/// Extra observed channels derived from the raw accelerometer, in a mount-independent frame:
/// `acc_long_ms2` = the axis along the shank (`acc_x`, about +9.8 standing; carries the
/// impact at heel strike), `acc_ap_ms2` = the antero-posterior axis with the mount's sign
/// removed (`s * acc_y`, `s` = the sign that relates `gyro_z` to the sagittal rate: a sensor
/// strapped on mirrored flips y and z together).
pub const ACC_CHANNELS: &[&str] = &["acc_long_ms2", "acc_ap_ms2"];

/// The sign relating `gyro_z` to the sagittal rate (observed channel named `*sag_gyro*`, else
/// the second observed channel) over the trial: +1 or -1; `None` without `gyro_z`.
pub fn mount_z_sign(trial: &Trial) -> Option<f64> {
    let sag = trial
        .observed
        .iter()
        .find(|c| c.name.contains("sag_gyro"))
        .or_else(|| trial.observed.get(1))?;
    let gz = find(&trial.imu_raw, &["gyro_z"])?;
    let s: f64 = gz
        .values
        .iter()
        .zip(&sag.values)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| a * b)
        .sum();
    Some(if s >= 0.0 { 1.0 } else { -1.0 })
}

/// Appends the named [`ACC_CHANNELS`] to the trial's observed channels (those already
/// present are kept as they are). Errors name the missing raw channel.
pub fn with_extra_observed(trial: &Trial, names: &[&str]) -> Result<Trial, MethodError> {
    let mut out = trial.clone();
    let bad = |what: String| MethodError::BadTrial {
        trial: trial.name.clone(),
        what,
    };
    for &name in names {
        if out.observed.iter().any(|c| c.name == name) {
            continue;
        }
        let values = match name {
            "acc_long_ms2" => find(&trial.imu_raw, &["acc_x"])
                .ok_or_else(|| bad("imu_raw has no `acc_x` channel".into()))?
                .values
                .clone(),
            "acc_ap_ms2" => {
                let ay = find(&trial.imu_raw, &["acc_y"])
                    .ok_or_else(|| bad("imu_raw has no `acc_y` channel".into()))?;
                let s = mount_z_sign(trial)
                    .ok_or_else(|| bad("imu_raw has no `gyro_z` channel (mount sign)".into()))?;
                ay.values.iter().map(|v| s * v).collect()
            }
            other => return Err(bad(format!("unknown extra observed channel `{other}`"))),
        };
        if values.len() != trial.len() {
            return Err(bad(format!("`{name}` has a different length")));
        }
        out.observed.push(Channel {
            name: name.to_string(),
            values,
        });
    }
    Ok(out)
}
