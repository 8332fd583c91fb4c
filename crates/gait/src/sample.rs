//! Physical samples, the assembled frame of both legs, and the mounting convention.
//!
//! # Mounting convention (docs/protocol.md, "IMU axes")
//! The BNO055 is strapped to the anterior face of the tibia, the shell's lower edge a measured
//! distance above the ankle (thesis section 3.3), and its firmware remaps the axes
//! (BNO055 `AXIS_MAP_CONFIG`) so that, with the subject standing, sensor +x points to the
//! subject's right, +y points anterior (out of the shell face) and +z points proximal along the
//! tibia. With the BNO055's Euler output (heading, roll, pitch):
//! - pitch = rotation about +x (medio-lateral): the **sagittal tibia angle**, positive when
//!   the distal shank is forward of the knee (foot ahead, as at heel strike);
//! - roll = rotation about +y (anterior): the **frontal-plane tilt**, a right-hand rotation
//!   about the anterior axis (positive when the sensor's top, +z, leans toward the subject's
//!   right, +x);
//! - gyro x = the **sagittal angular velocity**, positive when the distal shank swings forward.
//!
//! The emulator generates data in this convention and the recording columns
//! `{leg}_shank_angle_deg` / `{leg}_shank_sag_gyro_dps` / `{leg}_tilt_frontal_deg` use it.

/// One BNO055 sample in physical units.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ImuSample {
    /// Euler angles in BNO055 register order: heading, roll, pitch (deg).
    pub euler_deg: [f64; 3],
    /// Orientation quaternion w, x, y, z (unit norm, dimensionless), world_from_sensor.
    pub quat: [f64; 4],
    /// Angular velocity about sensor x, y, z (deg/s).
    pub gyro_dps: [f64; 3],
    /// Accelerometer, gravity included, sensor axes (m/s^2).
    pub acc_ms2: [f64; 3],
    /// Linear acceleration (gravity removed), sensor axes (m/s^2).
    pub lin_acc_ms2: [f64; 3],
}

/// One pressure-shoe sample: heel, toe, met_inner, met_outer (12-bit ADC counts, 0..=4095).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ShoeSample {
    pub counts: [f64; 4],
}

/// Index of heading/roll/pitch in [`ImuSample::euler_deg`].
pub const EULER_HEADING: usize = 0;
pub const EULER_ROLL: usize = 1;
pub const EULER_PITCH: usize = 2;

/// Sagittal tibia angle (deg), + = distal shank forward: the BNO055's own fused pitch under the
/// mounting convention of this module (read from the sample, not estimated; compare
/// `gaitcast_method::orientation`, which estimates the angle from raw gyro and accelerometer).
pub fn fused_sagittal_angle_deg(imu: &ImuSample) -> f64 {
    imu.euler_deg[EULER_PITCH]
}

/// Sagittal angular velocity (deg/s), + = distal shank swinging forward: gyro x.
pub fn sagittal_gyro_dps(imu: &ImuSample) -> f64 {
    imu.gyro_dps[0]
}

/// Frontal-plane tilt of the IMU (deg): the BNO055 roll (rotation about the anterior axis).
pub fn frontal_tilt_deg(imu: &ImuSample) -> f64 {
    imu.euler_deg[EULER_ROLL]
}

/// One assembled frame (one tick of `gaitcast_wire::FRAME_RATE_HZ`) for both legs. `None` = no sample of that device within the
/// assembler's tolerance of this tick: a gap, never filled in.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct AssembledFrame {
    /// Tick number since the stream started; consecutive ticks differ by one (10 ms).
    pub seq: u64,
    /// Host time of the tick (ms since the Unix epoch for live devices; ms since the start for
    /// offline generation).
    pub t_host_ms: f64,
    pub left_imu: Option<ImuSample>,
    pub right_imu: Option<ImuSample>,
    pub left_shoe: Option<ShoeSample>,
    pub right_shoe: Option<ShoeSample>,
}

impl AssembledFrame {
    /// The IMU sample of a leg.
    pub fn imu(&self, leg: gaitcast_wire::Leg) -> Option<&ImuSample> {
        match leg {
            gaitcast_wire::Leg::Left => self.left_imu.as_ref(),
            gaitcast_wire::Leg::Right => self.right_imu.as_ref(),
        }
    }
    /// The shoe sample of a leg.
    pub fn shoe(&self, leg: gaitcast_wire::Leg) -> Option<&ShoeSample> {
        match leg {
            gaitcast_wire::Leg::Left => self.left_shoe.as_ref(),
            gaitcast_wire::Leg::Right => self.right_shoe.as_ref(),
        }
    }
    /// Number of devices present in this frame (0..=4).
    pub fn present(&self) -> usize {
        usize::from(self.left_imu.is_some())
            + usize::from(self.right_imu.is_some())
            + usize::from(self.left_shoe.is_some())
            + usize::from(self.right_shoe.is_some())
    }
}
