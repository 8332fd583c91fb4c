//! Device-side samples: a decoded sample of either kind placed on host time, and role helpers.
//! The physical sample types and the assembled frame live in `gaitcast_gait` (pure, no I/O)
//! and are re-exported here.

use gaitcast_wire::DeviceRole;

pub use gaitcast_gait::sample::{
    frontal_tilt_deg, fused_sagittal_angle_deg, sagittal_gyro_dps, AssembledFrame, ImuSample,
    ShoeSample, EULER_HEADING, EULER_PITCH, EULER_ROLL,
};

/// A decoded sample of either kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SampleData {
    Imu(ImuSample),
    Shoe(ShoeSample),
}

/// A sample from one device, placed on host time by clock sync.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceSample {
    pub role: DeviceRole,
    /// Sample time on the host clock (ms since the Unix epoch), from clock sync.
    pub t_host_ms: f64,
    /// When its last byte was read (ms since the Unix epoch).
    pub arrival_host_ms: f64,
    pub data: SampleData,
}

/// Index of a role in [`DeviceRole::ALL`] order.
pub fn role_index(role: DeviceRole) -> usize {
    match role {
        DeviceRole::LeftImu => 0,
        DeviceRole::RightImu => 1,
        DeviceRole::LeftShoe => 2,
        DeviceRole::RightShoe => 3,
    }
}

/// The leg a role belongs to.
pub fn role_leg(role: DeviceRole) -> gaitcast_wire::Leg {
    match role {
        DeviceRole::LeftImu | DeviceRole::LeftShoe => gaitcast_wire::Leg::Left,
        DeviceRole::RightImu | DeviceRole::RightShoe => gaitcast_wire::Leg::Right,
    }
}
