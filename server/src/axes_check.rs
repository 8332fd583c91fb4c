//! Live check of each IMU's mounting axes against the lab convention (docs/protocol.md, "IMU
//! axes": +x to the subject's right, +y anterior, +z proximal along the tibia), from the data
//! itself, so an IMU strapped upside down, turned, or facing backwards is reported instead of
//! silently feeding the model a wrong sagittal rate, angle and accelerometer channels (the
//! live path reads the sagittal rate as gyro x and maps the accelerometer with [`LAB_AXES`]).
//!
//! Per leg the last [`WINDOW_FRAMES`] IMU samples are kept (a gap empties the window: the
//! checks read consecutive samples). Every [`CHECK_EVERY_FRAMES`] frames of a full window:
//! 1. **Gravity** (standing or walking): the accelerometer axis with the largest mean
//!    |reading| carries gravity; it must be z with a positive mean (+z up the tibia).
//! 2. **Forward swing** (walking only: the sagittal rate above the IMU heel-strike detector's
//!    swing threshold, 120 deg/s, in either direction): the shank swings forward faster than
//!    it swings back, so gyro x's 99th percentile must exceed |its 1st percentile|; a mount
//!    turned about the tibia (facing backwards) reverses it.
//! 3. **Antero-posterior sign** (walking only): `gaitcast_method::orientation::
//!    detect_shank_axes` on the window (the gyro axis most aligned with the sagittal rate is
//!    medio-lateral; the remaining accelerometer axis is antero-posterior, signed by the
//!    least-squares gravity coefficient of its reading on the shank angle) must find the
//!    [`LAB_AXES`].
//!
//! Standing, only the first check can run, and a passing verdict says that the rest waits for
//! walking.

use std::collections::VecDeque;

use gaitcast_method::orientation::detect_shank_axes;
use gaitcast_method::segment::{percentile, ImuHeelStrikeConfig};
use gaitcast_method::trial_from_columns;
use gaitcast_method::Channel;
use gaitcast_wire::{ImuAxesCheck, FRAME_RATE_HZ};

use crate::live_model::LAB_AXES;
use crate::source::ImuInput;

/// Samples the checks read: 8 s at 100 Hz (several strides, as `detect_shank_axes` expects
/// of a trial).
pub const WINDOW_FRAMES: usize = 800;
/// Frames between two checks of a full window (2 s).
pub const CHECK_EVERY_FRAMES: usize = 200;

const AXIS: [&str; 3] = ["x", "y", "z"];

/// One leg's window and the frames since its last check.
#[derive(Debug, Default)]
pub struct AxesWatch {
    window: VecDeque<ImuInput>,
    since_check: usize,
}

impl AxesWatch {
    /// Takes one frame's IMU sample (`None` = gap) at `t_ms`; returns a new verdict when a
    /// check ran.
    pub fn push(&mut self, imu: Option<&ImuInput>, t_ms: f64) -> Option<ImuAxesCheck> {
        let Some(imu) = imu.filter(|m| finite(m)) else {
            self.window.clear();
            self.since_check = 0;
            return None;
        };
        if self.window.len() == WINDOW_FRAMES {
            self.window.pop_front();
        }
        self.window.push_back(*imu);
        self.since_check += 1;
        if self.window.len() < WINDOW_FRAMES || self.since_check < CHECK_EVERY_FRAMES {
            return None;
        }
        self.since_check = 0;
        Some(check(&self.window, t_ms))
    }
}

fn finite(m: &ImuInput) -> bool {
    m.angle_deg.is_finite()
        && m.sag_gyro_dps.is_finite()
        && m.gyro_dps.iter().chain(&m.acc_ms2).all(|v| v.is_finite())
}

/// The verdict on one full window (module doc).
fn check(window: &VecDeque<ImuInput>, t_ms: f64) -> ImuAxesCheck {
    let window_secs = window.len() as f64 / FRAME_RATE_HZ;
    let done = |matches_lab: bool, message: String| ImuAxesCheck {
        matches_lab,
        message,
        window_secs,
        checked_ms: t_ms,
    };
    let refit =
        "the live model reads the lab axes, so its inputs are wrong until the IMU is refitted";
    // 1. Gravity.
    let n = window.len() as f64;
    let mean: Vec<f64> = (0..3)
        .map(|a| window.iter().map(|m| m.acc_ms2[a]).sum::<f64>() / n)
        .collect();
    let long = (0..3)
        .max_by(|&a, &b| mean[a].abs().total_cmp(&mean[b].abs()))
        .unwrap_or(2);
    if long != LAB_AXES.long_axis {
        return done(
            false,
            format!(
                "the IMU is turned: gravity is on its {} axis ({:+.1} m/s^2), not z (+z must point up the tibia); {refit}",
                AXIS[long], mean[long]
            ),
        );
    }
    if mean[long] < 0.0 {
        return done(
            false,
            format!(
                "the IMU is upside down: gravity reads {:+.1} m/s^2 on z (+z must point up the tibia); {refit}",
                mean[long]
            ),
        );
    }
    // 2. Forward swing (walking only).
    let gx: Vec<f64> = window.iter().map(|m| m.gyro_dps[0]).collect();
    let (lo, hi) = (percentile(&gx, 1.0), percentile(&gx, 99.0));
    let swing = ImuHeelStrikeConfig::default().swing_threshold_dps;
    if hi.max(-lo) < swing {
        return done(
            true,
            "gravity along +z as the lab convention; the forward direction is checked once the subject walks".into(),
        );
    }
    if -lo > hi {
        return done(
            false,
            format!(
                "the IMU faces backwards: the shank's forward swing reads negative on gyro x (1st percentile {lo:.0} deg/s, 99th {hi:.0}; +x must point to the subject's right, +y forward); {refit}"
            ),
        );
    }
    // 3. Antero-posterior sign.
    let col = |f: &dyn Fn(&ImuInput) -> f64| window.iter().map(f).collect::<Vec<f64>>();
    let raw = |name: &str, f: &dyn Fn(&ImuInput) -> f64| Channel {
        name: name.to_string(),
        values: col(f),
    };
    let trial = trial_from_columns(
        "live IMU",
        FRAME_RATE_HZ,
        col(&|m| m.angle_deg),
        col(&|m| m.sag_gyro_dps),
        [None, None, None, None],
        vec![
            raw("gyro_x_dps", &|m| m.gyro_dps[0]),
            raw("gyro_y_dps", &|m| m.gyro_dps[1]),
            raw("gyro_z_dps", &|m| m.gyro_dps[2]),
            raw("acc_x_ms2", &|m| m.acc_ms2[0]),
            raw("acc_y_ms2", &|m| m.acc_ms2[1]),
            raw("acc_z_ms2", &|m| m.acc_ms2[2]),
        ],
    );
    match detect_shank_axes(&trial) {
        Ok(found) if found == LAB_AXES => done(
            true,
            format!("as the lab convention (docs/protocol.md, \"IMU axes\"): gravity along +z, forward swing positive on gyro x, anterior along +y, from the last {window_secs:.0} s of walking"),
        ),
        Ok(found) => done(
            false,
            format!(
                "the IMU's axes differ from the lab convention: the antero-posterior accelerometer is {}{} (lab: -y posterior-positive); {refit}",
                if found.ap_sign < 0.0 { "-" } else { "+" },
                AXIS[found.ap_axis]
            ),
        ),
        Err(e) => done(
            false,
            format!("the IMU axes could not be told from the last {window_secs:.0} s of walking: {e}"),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::devices_source::emulated_trials_with_raw_axes;

    /// Runs `frames` of one leg through a watch with the raw axes rotated by `rot` (a 3 x 3
    /// permutation with signs, sensor_new = rot * sensor_lab) and the live channels derived
    /// from them as the devices layer does (sagittal rate = gyro x; the fused pitch, a
    /// rotation about x, takes gyro x's sign); the last verdict.
    fn last_verdict(rot: [[f64; 3]; 3]) -> Option<ImuAxesCheck> {
        let (frames, _) = emulated_trials_with_raw_axes(0.25, 5, 1.0);
        let apply = |v: [f64; 3]| {
            let mut o = [0.0; 3];
            for (i, row) in rot.iter().enumerate() {
                o[i] = row.iter().zip(&v).map(|(r, x)| r * x).sum();
            }
            o
        };
        let mut watch = AxesWatch::default();
        let mut last = None;
        for (k, f) in frames.iter().enumerate() {
            let imu = f.legs[0].imu.map(|m| {
                let gyro_dps = apply(m.gyro_dps);
                ImuInput {
                    angle_deg: if rot[0][0] < 0.0 {
                        -m.angle_deg
                    } else {
                        m.angle_deg
                    },
                    sag_gyro_dps: gyro_dps[0],
                    gyro_dps,
                    acc_ms2: apply(m.acc_ms2),
                    ..m
                }
            });
            if let Some(v) = watch.push(imu.as_ref(), k as f64 * 10.0) {
                last = Some(v);
            }
        }
        last
    }

    const ID: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

    #[test]
    fn the_emulated_lab_mount_matches_and_turned_mounts_are_named() {
        let ok = last_verdict(ID).expect("a check ran on 15 s of walking");
        assert!(ok.matches_lab, "{ok:?}");
        assert!(ok.message.contains("as the lab convention"), "{ok:?}");
        assert_eq!(ok.window_secs, 8.0);
        // Upside down: 180 deg about the anterior axis (x and z change sign).
        let bad =
            last_verdict([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]).expect("checked");
        assert!(
            !bad.matches_lab && bad.message.contains("upside down"),
            "{bad:?}"
        );
        // Facing backwards: 180 deg about the tibia (x and y change sign).
        let bad =
            last_verdict([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]).expect("checked");
        assert!(
            !bad.matches_lab && bad.message.contains("faces backwards"),
            "{bad:?}"
        );
        // Turned 90 deg about the anterior axis: gravity on x.
        let bad =
            last_verdict([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]).expect("checked");
        assert!(
            !bad.matches_lab && bad.message.contains("gravity is on its x axis"),
            "{bad:?}"
        );
    }

    #[test]
    fn standing_checks_gravity_only_and_gaps_give_no_verdict() {
        let still = ImuInput {
            angle_deg: 2.0,
            sag_gyro_dps: 0.5,
            tilt_frontal_deg: 0.0,
            gyro_dps: [0.5, 0.0, 0.0],
            acc_ms2: [0.0, -0.3, 9.8],
        };
        let mut watch = AxesWatch::default();
        let verdicts: Vec<ImuAxesCheck> = (0..WINDOW_FRAMES + CHECK_EVERY_FRAMES)
            .filter_map(|k| watch.push(Some(&still), k as f64))
            .collect();
        // The first full window, then every CHECK_EVERY_FRAMES.
        assert_eq!(verdicts.len(), 2, "{verdicts:?}");
        assert_eq!(verdicts[0].checked_ms, (WINDOW_FRAMES - 1) as f64);
        assert!(
            verdicts
                .iter()
                .all(|v| v.matches_lab && v.message.contains("once the subject walks")),
            "{verdicts:?}"
        );
        let upside_down = ImuInput {
            acc_ms2: [0.0, 0.3, -9.8],
            ..still
        };
        let mut watch = AxesWatch::default();
        let v = (0..WINDOW_FRAMES + CHECK_EVERY_FRAMES)
            .find_map(|k| watch.push(Some(&upside_down), k as f64))
            .expect("a verdict standing");
        assert!(!v.matches_lab && v.message.contains("upside down"), "{v:?}");
        // Walking with a gap every 5 s never fills the 8 s window.
        let (frames, _) = emulated_trials_with_raw_axes(0.25, 5, 1.0);
        let mut watch = AxesWatch::default();
        for (k, f) in frames.iter().enumerate() {
            let imu = if k % 500 == 499 { None } else { f.legs[0].imu };
            assert_eq!(watch.push(imu.as_ref(), k as f64), None, "frame {k}");
        }
    }
}
