//! The one way to make a training [`Trial`] for one leg, from per-tick samples (assembled
//! device frames, the live pipeline's frames, synthetic gait) or from whole columns (a
//! recording's samples.csv).
//!
//! Channel names and order come from the vocabulary (`gaitcast_wire::channels`):
//! - observed, in model order: [`TRIAL_ANGLE`] (sagittal shank angle, deg) then [`TRIAL_VEL`]
//!   (sagittal angular velocity, deg/s);
//! - controlled: `<sensor>_counts` in [`SHOE_SENSORS`] order for the sensors present;
//!   `heel_index` points at `heel_counts` when it is present.
//!
//! A missing sample is `NaN` (a gap, never filled in), so every channel has one value per tick.

use gaitcast_wire::channels::{TRIAL_ANGLE, TRIAL_VEL};
use gaitcast_wire::SHOE_SENSORS;

use crate::{Channel, Trial};

/// One leg's IMU inputs at one tick: the sagittal shank angle (deg) and its rate (deg/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SagittalSample {
    pub angle_deg: f64,
    pub sag_gyro_dps: f64,
}

/// Accumulates one leg's ticks and builds the [`Trial`]. Shapes: after `n` calls to
/// [`TrialBuilder::push`], every channel of the built trial holds `n` values.
#[derive(Debug, Clone)]
pub struct TrialBuilder {
    name: String,
    sample_rate_hz: f64,
    angle_deg: Vec<f64>,
    sag_gyro_dps: Vec<f64>,
    force_counts: [Vec<f64>; 4],
}

impl TrialBuilder {
    /// An empty trial called `name`, sampled at `sample_rate_hz`.
    pub fn new(name: impl Into<String>, sample_rate_hz: f64) -> Self {
        TrialBuilder {
            name: name.into(),
            sample_rate_hz,
            angle_deg: Vec::new(),
            sag_gyro_dps: Vec::new(),
            force_counts: Default::default(),
        }
    }

    /// Adds one tick. `None` marks the device's sample as missing at this tick (`NaN`).
    /// `force_counts` is in [`SHOE_SENSORS`] order (counts).
    pub fn push(&mut self, imu: Option<SagittalSample>, force_counts: Option<[f64; 4]>) {
        self.angle_deg.push(imu.map_or(f64::NAN, |s| s.angle_deg));
        self.sag_gyro_dps
            .push(imu.map_or(f64::NAN, |s| s.sag_gyro_dps));
        for (k, column) in self.force_counts.iter_mut().enumerate() {
            column.push(force_counts.map_or(f64::NAN, |c| c[k]));
        }
    }

    /// Number of ticks pushed so far.
    pub fn len(&self) -> usize {
        self.angle_deg.len()
    }

    /// Whether no tick has been pushed.
    pub fn is_empty(&self) -> bool {
        self.angle_deg.is_empty()
    }

    /// The trial: both observed channels and all four force channels, no raw IMU axes.
    pub fn build(self) -> Trial {
        let [heel, toe, met_inner, met_outer] = self.force_counts;
        trial_from_columns(
            self.name,
            self.sample_rate_hz,
            self.angle_deg,
            self.sag_gyro_dps,
            [Some(heel), Some(toe), Some(met_inner), Some(met_outer)],
            Vec::new(),
        )
    }
}

/// A trial from whole columns of one leg: the sagittal angle (deg) and rate (deg/s), the force
/// columns in [`SHOE_SENSORS`] order (`None` = that sensor is absent; counts), and the raw IMU
/// axes (`gyro_<axis>_dps`, `acc_<axis>_ms2`) when the source has them. Every column holds one
/// value per tick; [`Trial::validate`] checks that.
pub fn trial_from_columns(
    name: impl Into<String>,
    sample_rate_hz: f64,
    angle_deg: Vec<f64>,
    sag_gyro_dps: Vec<f64>,
    force_counts: [Option<Vec<f64>>; 4],
    imu_raw: Vec<Channel>,
) -> Trial {
    let mut controlled = Vec::new();
    let mut heel_index = None;
    for (sensor, values) in SHOE_SENSORS.iter().zip(force_counts) {
        let Some(values) = values else { continue };
        if *sensor == "heel" {
            heel_index = Some(controlled.len());
        }
        controlled.push(Channel {
            name: format!("{sensor}_counts"),
            values,
        });
    }
    Trial {
        name: name.into(),
        sample_rate_hz,
        imu_raw,
        observed: vec![
            Channel {
                name: TRIAL_ANGLE.into(),
                values: angle_deg,
            },
            Channel {
                name: TRIAL_VEL.into(),
                values: sag_gyro_dps,
            },
        ],
        controlled,
        heel_index,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_become_aligned_channels_with_gaps_as_nan() {
        let mut b = TrialBuilder::new("t", 100.0);
        b.push(
            Some(SagittalSample {
                angle_deg: 10.0,
                sag_gyro_dps: -5.0,
            }),
            Some([1.0, 2.0, 3.0, 4.0]),
        );
        b.push(None, Some([5.0, 6.0, 7.0, 8.0]));
        b.push(
            Some(SagittalSample {
                angle_deg: 11.0,
                sag_gyro_dps: -4.0,
            }),
            None,
        );
        assert_eq!(b.len(), 3);
        let t = b.build();
        t.validate().expect("aligned channels");
        assert_eq!(t.len(), 3);
        assert_eq!(t.observed[0].name, "shank_angle_deg");
        assert_eq!(t.observed[1].name, "shank_sag_gyro_dps");
        assert_eq!(t.observed[0].values[0], 10.0);
        assert!(t.observed[0].values[1].is_nan());
        assert_eq!(t.observed[1].values[2], -4.0);
        let names: Vec<&str> = t.controlled.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "heel_counts",
                "toe_counts",
                "met_inner_counts",
                "met_outer_counts"
            ]
        );
        assert_eq!(t.controlled[1].values[..2], [2.0, 6.0]);
        assert!(t.controlled[3].values[2].is_nan());
        assert_eq!(t.heel_index, Some(0));
    }

    #[test]
    fn absent_sensors_are_left_out_and_the_heel_index_follows() {
        let t = trial_from_columns(
            "c",
            50.0,
            vec![0.0; 2],
            vec![0.0; 2],
            [None, Some(vec![1.0; 2]), Some(vec![2.0; 2]), None],
            Vec::new(),
        );
        assert_eq!(t.controlled.len(), 2);
        assert_eq!(t.controlled[0].name, "toe_counts");
        assert_eq!(t.heel_index, None);
        let t = trial_from_columns(
            "c",
            50.0,
            vec![0.0; 2],
            vec![0.0; 2],
            [Some(vec![1.0; 2]), None, None, Some(vec![2.0; 2])],
            Vec::new(),
        );
        assert_eq!(t.heel_index, Some(0));
        assert_eq!(t.controlled[1].name, "met_outer_counts");
        assert_eq!(t.sample_rate_hz, 50.0);
    }
}
