//! The live predictor's interface, and the mapping from a model's channels to the wire's
//! per-leg fields.
//!
//! The pipeline holds a [`LiveModel`] (the method's trained model behind a small trait, so
//! the pipeline can be tested without training) and one [`LegEstimator`] per leg. Each frame
//! it feeds the leg's observed IMU channels (model order) and reads the phase and each
//! controlled channel now and `horizon_ms` ahead (thesis ch. 4: phase by Phase Projection,
//! then Kalman conditioning of the weight prior on the observed DOFs, eq. 4.x).

use gaitcast_wire::{Estimate, SHOE_SENSORS};

use crate::source::ImuInput;

/// One leg's estimate for one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LegEstimate {
    /// Phase in [0, 1), 0 = heel strike.
    pub phase: f64,
    /// Phase rate (cycles/s).
    pub phase_rate_hz: f64,
    pub heel_strike: bool,
    /// Controlled channels now, model order (their units: counts).
    pub now: Vec<Estimate>,
    /// Controlled channels at `horizon_ms` ahead, model order.
    pub ahead: Vec<Estimate>,
    /// With a model library: the recognised condition and each expert's weight.
    pub condition: Option<ConditionEstimate>,
}

/// The model library's view of the walking condition.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConditionEstimate {
    pub condition: String,
    /// (condition, weight in 0..1), library order.
    pub weights: Vec<(String, f64)>,
}

/// A stateful per-leg estimator (one per leg, reset on model swap).
pub trait LegEstimator: Send {
    /// `observed`: one value per observed channel of the model, model order.
    fn step(&mut self, observed: &[f64]) -> LegEstimate;
}

/// A trained model the pipeline can run.
pub trait LiveModel: Send + Sync {
    fn id(&self) -> String;
    /// Observed channel names, model order (e.g. `shank_angle_deg`, `shank_sag_gyro_dps`).
    fn observed_names(&self) -> Vec<String>;
    /// Controlled channel names, model order (e.g. `heel_counts`).
    fn controlled_names(&self) -> Vec<String>;
    /// A fresh estimator forecasting `horizon_ms` ahead.
    fn estimator(&self, horizon_ms: f64) -> anyhow::Result<Box<dyn LegEstimator>>;
    /// The model file's JSON text.
    fn to_json(&self) -> anyhow::Result<String>;
}

/// Which IMU quantity an observed channel is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObservedInput {
    AngleDeg,
    SagGyroDps,
    TiltFrontalDeg,
}

/// Why a model's channels cannot be run live.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ChannelError {
    #[error("model observes channel {0:?}, which the live IMUs do not provide (known: shank_angle_deg, shank_sag_gyro_dps, tilt_frontal_deg)")]
    UnknownObserved(String),
}

/// Strips a `left_`/`right_` prefix: models may name channels per leg.
fn unprefixed(name: &str) -> &str {
    name.strip_prefix("left_")
        .or_else(|| name.strip_prefix("right_"))
        .unwrap_or(name)
}

/// Maps each observed channel name to the IMU quantity that feeds it.
pub fn observed_inputs(names: &[String]) -> Result<Vec<ObservedInput>, ChannelError> {
    names
        .iter()
        .map(|n| match unprefixed(n) {
            "shank_angle_deg" | "tibia_angle_deg" => Ok(ObservedInput::AngleDeg),
            "shank_sag_gyro_dps" | "tibia_vel_dps" => Ok(ObservedInput::SagGyroDps),
            "tilt_frontal_deg" => Ok(ObservedInput::TiltFrontalDeg),
            _ => Err(ChannelError::UnknownObserved(n.clone())),
        })
        .collect()
}

/// For each controlled channel, the wire sensor slot it fills (`heel_counts` -> 0), or `None`
/// for a channel that is not a shoe sensor (it is predicted but not shown).
pub fn controlled_slots(names: &[String]) -> Vec<Option<usize>> {
    names
        .iter()
        .map(|n| {
            let base = unprefixed(n);
            let base = base.strip_suffix("_counts").unwrap_or(base);
            SHOE_SENSORS.iter().position(|s| *s == base)
        })
        .collect()
}

/// Builds the observed vector, `angle_offset_deg` already subtracted by the caller.
pub fn observed_vector(inputs: &[ObservedInput], imu: &ImuInput, out: &mut Vec<f64>) {
    out.clear();
    out.extend(inputs.iter().map(|i| match i {
        ObservedInput::AngleDeg => imu.angle_deg,
        ObservedInput::SagGyroDps => imu.sag_gyro_dps,
        ObservedInput::TiltFrontalDeg => imu.tilt_frontal_deg,
    }));
}

/// Places model-order estimates into the four sensor slots.
pub fn to_slots(slots: &[Option<usize>], values: &[Estimate]) -> [Option<Estimate>; 4] {
    let mut out = [None; 4];
    for (slot, value) in slots.iter().zip(values) {
        if let Some(i) = slot {
            out[*i] = Some(*value);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_map_by_name_with_or_without_leg_prefix() {
        let obs = vec![
            "shank_angle_deg".to_string(),
            "left_shank_sag_gyro_dps".to_string(),
        ];
        assert_eq!(
            observed_inputs(&obs),
            Ok(vec![ObservedInput::AngleDeg, ObservedInput::SagGyroDps])
        );
        assert!(observed_inputs(&["knee_deg".to_string()]).is_err());
        let ctl: Vec<String> = [
            "toe_counts",
            "right_heel_counts",
            "hip_moment",
            "met_outer_counts",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        assert_eq!(
            controlled_slots(&ctl),
            vec![Some(1), Some(0), None, Some(3)]
        );
        let est = |m| Estimate { mean: m, sd: 1.0 };
        let slots = to_slots(
            &controlled_slots(&ctl),
            &[est(1.0), est(2.0), est(3.0), est(4.0)],
        );
        assert_eq!(
            slots,
            [Some(est(2.0)), Some(est(1.0)), None, Some(est(4.0))]
        );
    }
}
