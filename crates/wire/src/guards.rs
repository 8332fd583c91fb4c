//! The conditions under which fitting and lacing steps may be taken (thesis 3.3), shared by
//! the server (which enforces them on `POST /api/calibration/mount` and `/tare`) and the
//! dashboard (which shows them and enables its buttons by the same rule).
//!
//! - A mount reference is taken while the subject stands still: over the last
//!   [`STILL_WINDOW_SECS`] every sagittal angular velocity sample is within
//!   [`STILL_MAX_VEL_DPS`]. A reference taken while walking stores a wrong angle offset.
//! - A tare is taken with the foot off the ground: the shank still (as above) AND the heel
//!   unloaded (mean raw heel reading at most [`OFF_GROUND_MAX_HEEL_COUNTS`]). Laces load the
//!   metatarsal sensors, hardly the heel, so a laced but lifted foot passes while a standing
//!   foot (about half the body weight on the heel) does not. A tare taken on the ground or
//!   while walking would subtract body weight from every later reading.
//!
//! Both can be overridden explicitly (`override_*` request fields); the server logs every
//! override and lists it in [`crate::CalibrationState::overrides`].

/// Window over which stillness is judged (s).
pub const STILL_WINDOW_SECS: f64 = 1.0;
/// Stillness threshold on the sagittal angular velocity (deg/s). Walking swings the shank at
/// 100-400 deg/s; a still or hanging shank stays within a few deg/s.
pub const STILL_MAX_VEL_DPS: f64 = 10.0;
/// Fewest velocity samples in the window for a stillness verdict (0.5 s at 100 Hz).
pub const STILL_MIN_SAMPLES: usize = 50;
/// A heel reading (raw counts, of 4095) above this means the foot bears weight.
pub const OFF_GROUND_MAX_HEEL_COUNTS: f64 = 300.0;
/// Index of the heel sensor in [`crate::SHOE_SENSORS`].
pub const HEEL: usize = 0;

/// Stillness of a shank from its sagittal angular velocities over the last
/// [`STILL_WINDOW_SECS`] (deg/s; non-finite values are skipped). `None` with fewer than
/// [`STILL_MIN_SAMPLES`] values: not enough data to say.
pub fn is_still(vel_dps: impl IntoIterator<Item = f64>) -> Option<bool> {
    let mut n = 0usize;
    let mut still = true;
    for v in vel_dps.into_iter().filter(|v| v.is_finite()) {
        n += 1;
        still &= v.abs() <= STILL_MAX_VEL_DPS;
    }
    (n >= STILL_MIN_SAMPLES).then_some(still)
}

/// Where a foot is, for lacing and tare.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FootState {
    /// Not enough IMU or shoe data in the window.
    NoData,
    /// The shank moves (walking): neither lacing nor tare can be judged.
    Moving,
    /// Still, with the heel loaded (mean raw heel counts given): standing.
    OnGround { heel_counts: f64 },
    /// Still and unloaded: lace and tare now.
    OffGround,
}

/// Judges the foot from the last [`STILL_WINDOW_SECS`] of sagittal velocities (deg/s) and
/// raw heel readings (counts). Pure, so the dashboard and the server agree.
pub fn foot_state(
    vel_dps: impl IntoIterator<Item = f64>,
    heel_raw_counts: impl IntoIterator<Item = f64>,
) -> FootState {
    let Some(still) = is_still(vel_dps) else {
        return FootState::NoData;
    };
    let heels: Vec<f64> = heel_raw_counts
        .into_iter()
        .filter(|v| v.is_finite())
        .collect();
    if heels.is_empty() {
        return FootState::NoData;
    }
    if !still {
        return FootState::Moving;
    }
    let heel_counts = heels.iter().sum::<f64>() / heels.len() as f64;
    if heel_counts > OFF_GROUND_MAX_HEEL_COUNTS {
        FootState::OnGround { heel_counts }
    } else {
        FootState::OffGround
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stillness_needs_enough_samples_and_small_velocities() {
        assert_eq!(is_still(vec![1.0; 10]), None);
        assert_eq!(is_still(vec![3.0; 100]), Some(true));
        let mut walking = vec![3.0; 100];
        walking[40] = -150.0;
        assert_eq!(is_still(walking), Some(false));
    }

    #[test]
    fn foot_states() {
        assert_eq!(
            foot_state(vec![2.0; 100], vec![60.0; 100]),
            FootState::OffGround
        );
        assert_eq!(
            foot_state(vec![2.0; 100], vec![900.0; 100]),
            FootState::OnGround { heel_counts: 900.0 }
        );
        assert_eq!(
            foot_state(vec![200.0; 100], vec![60.0; 100]),
            FootState::Moving
        );
        assert_eq!(foot_state(vec![2.0; 100], Vec::new()), FootState::NoData);
        assert_eq!(foot_state(vec![2.0; 5], vec![60.0; 5]), FootState::NoData);
    }
}
