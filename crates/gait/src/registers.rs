//! The devices' register values: a physical sample quantised as the firmware does (16-bit
//! BNO055 registers at the datasheet's default scales, 12-bit shoe counts), and back. The
//! byte layout of these registers on the wire is the devices crate's protocol.

use crate::sample::{ImuSample, ShoeSample};

/// Largest 12-bit shoe reading.
pub const SHOE_MAX_COUNTS: u16 = 4095;

/// BNO055 scales (datasheet section 3.6.4/3.6.5, default units): raw LSB per unit.
pub const EULER_LSB_PER_DEG: f64 = 16.0;
pub const QUAT_LSB_PER_UNIT: f64 = 16384.0; // 2^14
pub const GYRO_LSB_PER_DPS: f64 = 16.0;
pub const ACC_LSB_PER_MS2: f64 = 100.0;

/// Raw BNO055 registers (i16, BNO055 default scales), as the IMU sends them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ImuRaw {
    /// heading, roll, pitch; 1/16 deg.
    pub euler: [i16; 3],
    /// w, x, y, z; 1/2^14.
    pub quat: [i16; 4],
    /// x, y, z; 1/16 deg/s.
    pub gyro: [i16; 3],
    /// x, y, z; 1/100 m/s^2, gravity included.
    pub acc: [i16; 3],
    /// x, y, z; 1/100 m/s^2, gravity removed.
    pub lin_acc: [i16; 3],
}

/// Raw 12-bit shoe readings: heel, toe, met_inner, met_outer (0..=4095 counts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ShoeRaw {
    pub counts: [u16; 4],
}

fn quantise_i16(value: f64, lsb_per_unit: f64) -> i16 {
    let raw = (value * lsb_per_unit).round();
    if raw.is_nan() {
        0
    } else {
        raw.clamp(i16::MIN as f64, i16::MAX as f64) as i16
    }
}

fn quantise3(v: [f64; 3], lsb: f64) -> [i16; 3] {
    v.map(|x| quantise_i16(x, lsb))
}

impl ImuRaw {
    /// Quantise physical values to BNO055 registers (round to nearest, saturate at i16).
    pub fn from_sample(s: &ImuSample) -> Self {
        ImuRaw {
            euler: quantise3(s.euler_deg, EULER_LSB_PER_DEG),
            quat: s.quat.map(|x| quantise_i16(x, QUAT_LSB_PER_UNIT)),
            gyro: quantise3(s.gyro_dps, GYRO_LSB_PER_DPS),
            acc: quantise3(s.acc_ms2, ACC_LSB_PER_MS2),
            lin_acc: quantise3(s.lin_acc_ms2, ACC_LSB_PER_MS2),
        }
    }
    /// Physical values from registers.
    pub fn to_sample(&self) -> ImuSample {
        let f3 = |v: [i16; 3], lsb: f64| v.map(|x| f64::from(x) / lsb);
        ImuSample {
            euler_deg: f3(self.euler, EULER_LSB_PER_DEG),
            quat: self.quat.map(|x| f64::from(x) / QUAT_LSB_PER_UNIT),
            gyro_dps: f3(self.gyro, GYRO_LSB_PER_DPS),
            acc_ms2: f3(self.acc, ACC_LSB_PER_MS2),
            lin_acc_ms2: f3(self.lin_acc, ACC_LSB_PER_MS2),
        }
    }
}

impl ShoeRaw {
    /// Quantise counts to 12 bits (round, clamp to 0..=4095).
    pub fn from_sample(s: &ShoeSample) -> Self {
        ShoeRaw {
            counts: s.counts.map(|c| {
                if c.is_nan() {
                    0
                } else {
                    c.round().clamp(0.0, f64::from(SHOE_MAX_COUNTS)) as u16
                }
            }),
        }
    }
    pub fn to_sample(&self) -> ShoeSample {
        ShoeSample {
            counts: self.counts.map(f64::from),
        }
    }
}
