//! Cyclical Interaction Primitives (thesis chapters 2 and 4): phase estimation from the
//! tibia's limit cycle, cyclic bases, a weight prior learned from steps, and Kalman
//! conditioning on the observed (IMU) channels to estimate and forecast the foot forces.
//!
//! No I/O: this crate builds for wasm32. Time series come in as [`Trial`]s.
//!
//! ```text
//! trials --segment--> steps --register phase--> basis fit per DOF --> prior (mean, shrunk cov)
//!                                  \--> phase surface (Phase Projection), polar, clock
//! live:  (angle, velocity) --phase--> Kalman update of weights on observed DOFs
//!        --> controlled DOFs now and at +horizon, each mean +- sd
//! ```

// `!(x > 0.0)` is used on purpose: it is also true for NaN. Index loops mirror the equations.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

pub mod adapt;
pub mod basis;
pub mod bip;
pub mod blend;
pub mod boost;
pub mod condition;
mod error;
pub mod estimator;
pub mod evaluate;
pub mod linalg;
pub mod metrics;
pub mod model;
pub mod orientation;
pub mod phase;
pub mod prior;
pub mod regress;
pub mod segment;
pub mod select;
pub mod standing;
pub mod still;
pub mod trees;
pub mod trial_builder;

pub use error::MethodError;
pub use estimator::{
    ConditionReadout, Estimator, Gaussian, PhaseMethod, StepEstimate, FIT_NIS_WINDOW_SECS,
};
pub use evaluate::{evaluate, EvalResult};
pub use model::{train, Model, TrainConfig, MODEL_FORMAT, MODEL_FORMAT_VERSION};
pub use orientation::with_estimated_angle;
pub use trial_builder::{trial_from_columns, SagittalSample, TrialBuilder};

/// One named channel of a uniformly sampled time series. `NaN` marks a gap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Channel {
    /// Name with its unit, e.g. `shank_angle_deg`, `shank_sag_gyro_dps`, `heel_counts`.
    pub name: String,
    pub values: Vec<f64>,
}

/// One leg's recording, uniformly sampled.
///
/// Observed channels come from the tibia IMU; controlled channels are the foot forces that are
/// predicted. `heel_index` names the controlled channel used to cut steps at heel strike
/// during training (never read at prediction time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    pub name: String,
    pub sample_rate_hz: f64,
    /// Raw IMU channels for orientation estimation when no fused angle exists:
    /// gyro (deg/s) and accelerometer (m/s^2) in sensor axes, when available.
    pub imu_raw: Vec<Channel>,
    /// Observed DOFs in model order (e.g. sagittal shank angle deg, sagittal velocity deg/s).
    pub observed: Vec<Channel>,
    /// Controlled DOFs in model order (forces, counts or normalised).
    pub controlled: Vec<Channel>,
    /// Index into `controlled` of the heel sensor, for training-time segmentation.
    pub heel_index: Option<usize>,
}

impl Trial {
    /// Number of samples (length of the first observed channel).
    pub fn len(&self) -> usize {
        self.observed.first().map(|c| c.values.len()).unwrap_or(0)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks that every observed and controlled channel has [`Trial::len`] samples.
    pub fn validate(&self) -> Result<(), MethodError> {
        let n = self.len();
        for c in self.observed.iter().chain(&self.controlled) {
            if c.values.len() != n {
                return Err(MethodError::BadTrial {
                    trial: self.name.clone(),
                    what: format!(
                        "channel `{}` has {} samples, expected {}",
                        c.name,
                        c.values.len(),
                        n
                    ),
                });
            }
        }
        if !(self.sample_rate_hz > 0.0 && self.sample_rate_hz.is_finite()) {
            return Err(MethodError::BadTrial {
                trial: self.name.clone(),
                what: format!("sample rate {} Hz", self.sample_rate_hz),
            });
        }
        if let Some(h) = self.heel_index {
            if h >= self.controlled.len() {
                return Err(MethodError::BadTrial {
                    trial: self.name.clone(),
                    what: format!(
                        "heel_index {h} but only {} controlled channels",
                        self.controlled.len()
                    ),
                });
            }
        }
        Ok(())
    }
}
