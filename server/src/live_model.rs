//! The one path from a trained model to a live per-leg estimate.
//!
//! ```text
//! model file (gaitcast-model or gaitcast-model-library JSON)
//!   --AnyModel::from_json--> AnyModel (ModelStore::active, swapped atomically)
//!   --AnyModel::estimator(AnyModel::live_method(horizon_ms), horizon_ms)-->
//!      one Box<dyn gaitcast_method::Estimator> per leg
//!   per frame: IMU (mount offset applied) --observed_vector--> Estimator::step
//!   --> StepEstimate {phase, rate, heel strike, now/ahead [Gaussian]} --to_slots--> LegFrame
//!   --> Estimator::condition (a library's recognised condition; None for a single model)
//! ```
//!
//! Live estimation uses [`AnyModel::live_method`]: [`gaitcast_method::PhaseMethod::Cip`] (phase by Phase
//! Projection on the tibia limit cycle, then Kalman conditioning of the learned weight prior
//! on the observed IMU channels, thesis ch. 4; the forecast reads the conditioned weights at
//! the phase `horizon_ms` ahead), combined with the model's boosted trees as
//! [`gaitcast_method::PhaseMethod::CipTrees`] when the model carries them for this horizon (every
//! model `gaitcast train` and the server's trainer make at 100 ms; gaitcast-method's
//! `blend`). A model library runs one `cip` estimator per condition and picks the active
//! expert by predictive likelihood with hysteresis (gaitcast-library).

use gaitcast_library::AnyModel;
use gaitcast_method::adapt::AdaptConfig;
use gaitcast_method::orientation::ShankAxes;
use gaitcast_method::{ConditionReadout, Estimator, Gaussian, StepEstimate};
use gaitcast_wire::{LegFrame, SHOE_SENSORS};

use crate::live_adapt::LiveAdapter;
use crate::models::ModelStore;
use crate::source::ImuInput;

/// Through an IMU gap up to this many frames (0.5 s) the estimator keeps predicting from its
/// phase rate with no observation (its sd grows); after that the leg shows no prediction.
pub const MAX_PREDICT_THROUGH_GAP_FRAMES: u32 = 50;

/// Which IMU quantity an observed channel is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObservedInput {
    AngleDeg,
    SagGyroDps,
    TiltFrontalDeg,
    /// `acc_long_ms2`: accelerometer along the shank, +9.8 standing (method crate's
    /// `orientation::ACC_CHANNELS`).
    AccLongMs2,
    /// `acc_ap_ms2`: accelerometer antero-posterior axis, posterior-positive.
    AccApMs2,
    /// `gyro_offplane_dps`: magnitude of the gyro about the long and antero-posterior axes
    /// (method crate's `orientation::GYRO_OFFPLANE`).
    GyroOffplaneDps,
}

/// The accelerometer axes of the lab IMUs in the method's shank frame. Under the mounting
/// convention of docs/protocol.md ("IMU axes": +x to the subject's right, +y anterior, +z
/// proximal along the tibia) the long axis is +z and the posterior axis is -y, which is what
/// `gaitcast_method::orientation::detect_shank_axes` finds on recordings made with that
/// convention (so a model trained on them sees the same channels live).
pub const LAB_AXES: ShankAxes = ShankAxes {
    long_axis: 2,
    long_sign: 1.0,
    ap_axis: 1,
    ap_sign: -1.0,
};

/// Why a model's channels cannot be run live.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ChannelError {
    #[error("model observes channel {0:?}, which the live IMUs do not provide (known: shank_angle_deg, shank_sag_gyro_dps, tilt_frontal_deg, acc_long_ms2, acc_ap_ms2, gyro_offplane_dps)")]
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
            "acc_long_ms2" => Ok(ObservedInput::AccLongMs2),
            "acc_ap_ms2" => Ok(ObservedInput::AccApMs2),
            "gyro_offplane_dps" => Ok(ObservedInput::GyroOffplaneDps),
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

/// Builds the observed vector, `angle_offset_deg` already subtracted by the caller. The
/// accelerometer channels are the raw `acc_ms2` in the [`LAB_AXES`] frame, the off-plane rate
/// the raw `gyro_dps` about its long and antero-posterior axes.
pub fn observed_vector(inputs: &[ObservedInput], imu: &ImuInput, out: &mut Vec<f64>) {
    out.clear();
    let [acc_long, acc_ap] = LAB_AXES.project(imu.acc_ms2);
    out.extend(inputs.iter().map(|i| match i {
        ObservedInput::AngleDeg => imu.angle_deg,
        ObservedInput::SagGyroDps => imu.sag_gyro_dps,
        ObservedInput::TiltFrontalDeg => imu.tilt_frontal_deg,
        ObservedInput::AccLongMs2 => acc_long,
        ObservedInput::AccApMs2 => acc_ap,
        ObservedInput::GyroOffplaneDps => {
            imu.gyro_dps[LAB_AXES.long_axis].hypot(imu.gyro_dps[LAB_AXES.ap_axis])
        }
    }));
}

/// Places model-order estimates into the four sensor slots.
pub fn to_slots(slots: &[Option<usize>], values: &[Gaussian]) -> [Option<Gaussian>; 4] {
    let mut out = [None; 4];
    for (slot, value) in slots.iter().zip(values) {
        if let Some(i) = slot {
            out[*i] = Some(*value);
        }
    }
    out
}

/// One leg's running estimator and how to feed and read it.
pub struct LiveLeg {
    estimator: Box<dyn Estimator>,
    inputs: Vec<ObservedInput>,
    slots: Vec<Option<usize>>,
    observed: Vec<f64>,
    /// Consecutive frames without IMU data.
    gap_frames: u32,
    /// The opt-in prior adaptation ([`crate::live_adapt`]).
    adapter: Option<LiveAdapter>,
}

impl LiveLeg {
    /// A leg fed `inputs` (model order) whose controlled channels fill `slots`.
    pub fn new(
        estimator: Box<dyn Estimator>,
        inputs: Vec<ObservedInput>,
        slots: Vec<Option<usize>>,
    ) -> LiveLeg {
        LiveLeg {
            estimator,
            observed: Vec::with_capacity(inputs.len()),
            inputs,
            slots,
            gap_frames: 0,
            adapter: None,
        }
    }

    /// Both legs' estimators for `model`.
    pub fn pair(model: &AnyModel, horizon_ms: f64) -> anyhow::Result<[LiveLeg; 2]> {
        Self::pair_adaptive(model, horizon_ms, None)
    }

    /// [`LiveLeg::pair`], with the prior adapting after each completed step when `adapt` is
    /// set and the model is a single model ([`crate::live_adapt`]).
    pub fn pair_adaptive(
        model: &AnyModel,
        horizon_ms: f64,
        adapt: Option<AdaptConfig>,
    ) -> anyhow::Result<[LiveLeg; 2]> {
        let inputs = observed_inputs(model.observed_names())?;
        let slots = controlled_slots(model.controlled_names());
        let leg = || -> anyhow::Result<LiveLeg> {
            let mut leg = LiveLeg::new(
                model.estimator(model.live_method(horizon_ms), horizon_ms)?,
                inputs.clone(),
                slots.clone(),
            );
            leg.adapter =
                adapt.and_then(|cfg| LiveAdapter::for_leg(model, &mut *leg.estimator, cfg));
            Ok(leg)
        };
        Ok([leg()?, leg()?])
    }

    /// Steps that have adapted this leg's prior; `None` when it does not adapt.
    pub fn adaptation_steps(&self) -> Option<usize> {
        self.adapter.as_ref().map(LiveAdapter::steps_used)
    }

    /// [`LiveLeg::adaptation_steps`] as the wire's `LegFrame::prior_steps_learned`.
    fn prior_steps_learned(&self) -> Option<u32> {
        self.adaptation_steps()
            .map(|n| u32::try_from(n).unwrap_or(u32::MAX))
    }

    /// Consecutive frames this leg has had no IMU data.
    pub fn gap_frames(&self) -> u32 {
        self.gap_frames
    }

    /// Steps the estimator on this frame's IMU reading (`None` = gap) and fills the estimate
    /// fields of `out`. Returns the recognised condition of a model library.
    ///
    /// A short IMU gap (up to [`MAX_PREDICT_THROUGH_GAP_FRAMES`]) steps with NaN observations
    /// (the method's "gap" input: predict only, no Kalman update); a longer gap leaves the
    /// estimate fields empty and does not step (nothing is invented).
    pub fn step(&mut self, imu: Option<&ImuInput>, out: &mut LegFrame) -> Option<ConditionReadout> {
        out.prior_steps_learned = self.prior_steps_learned();
        match imu {
            Some(imu) => {
                self.gap_frames = 0;
                observed_vector(&self.inputs, imu, &mut self.observed);
            }
            None if self.gap_frames < MAX_PREDICT_THROUGH_GAP_FRAMES => {
                self.gap_frames += 1;
                self.observed.clear();
                self.observed.resize(self.inputs.len(), f64::NAN);
            }
            None => return None,
        }
        let est = self.estimator.step(&self.observed);
        if let (Some(a), Some(_)) = (self.adapter.as_mut(), imu) {
            a.after_step(
                &mut *self.estimator,
                &est,
                &self.observed,
                &out.force_counts,
                &self.slots,
            );
        }
        fill_estimate(out, &est, &self.slots);
        out.prior_steps_learned = self.prior_steps_learned();
        self.estimator.condition()
    }
}

/// Copies a step estimate into the wire's per-leg fields. Before the estimator has locked on
/// it answers NaN: that is "no estimate" on the wire (JSON has no NaN; serde would write
/// null where the client expects a number).
fn fill_estimate(out: &mut LegFrame, est: &StepEstimate, slots: &[Option<usize>]) {
    out.phase = finite(est.phase);
    out.phase_rate_hz = finite(est.phase_rate_hz);
    out.heel_strike = est.heel_strike;
    out.predicted_now = to_slots(slots, &est.now).map(finite_estimate);
    out.predicted_ahead = to_slots(slots, &est.ahead).map(finite_estimate);
    out.fit_nis = finite(est.fit_nis).map(|x| x as f32);
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn finite_estimate(e: Option<Gaussian>) -> Option<Gaussian> {
    e.filter(|e| e.mean.is_finite() && e.sd.is_finite())
}

/// Both legs' estimators for the active model generation, rebuilt when it changes.
pub struct LiveLegs {
    generation: u64,
    legs: Option<[LiveLeg; 2]>,
    adapt: Option<AdaptConfig>,
}

impl Default for LiveLegs {
    fn default() -> Self {
        LiveLegs {
            generation: u64::MAX,
            legs: None,
            adapt: None,
        }
    }
}

impl LiveLegs {
    /// No legs yet; their priors adapt with `adapt` (`gaitcast serve --adapt`) when set.
    pub fn with_adaptation(adapt: Option<AdaptConfig>) -> Self {
        LiveLegs {
            adapt,
            ..LiveLegs::default()
        }
    }

    /// Rebuilds the estimators when the active model changed. A model whose channels cannot
    /// run live is logged once and leaves both legs without estimates.
    pub fn refresh(&mut self, models: &ModelStore, horizon_ms: f64) {
        let generation = models.generation();
        if generation == self.generation {
            return;
        }
        self.generation = generation;
        self.legs = models
            .active()
            .and_then(|model| match LiveLeg::pair_adaptive(&model, horizon_ms, self.adapt) {
                Ok(legs) => {
                    tracing::info!(model_id = %model.id(), "live estimators use model");
                    Some(legs)
                }
                Err(e) => {
                    tracing::error!(model_id = %model.id(), error = %format!("{e:#}"), "model cannot run live");
                    None
                }
            });
    }

    /// `[left, right]`, or `None` without a runnable model.
    pub fn legs_mut(&mut self) -> Option<&mut [LiveLeg; 2]> {
        self.legs.as_mut()
    }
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
        let est = |m| Gaussian { mean: m, sd: 1.0 };
        let slots = to_slots(
            &controlled_slots(&ctl),
            &[est(1.0), est(2.0), est(3.0), est(4.0)],
        );
        assert_eq!(
            slots,
            [Some(est(2.0)), Some(est(1.0)), None, Some(est(4.0))]
        );
    }

    /// A real single model and a real one-expert library built from it run through the same
    /// path and give the same numbers; only the library reports a condition.
    #[test]
    fn single_models_and_libraries_share_one_path() {
        let trials = crate::devices_source::emulated_trials(0.5, 5).expect("emulated trials");
        let model = gaitcast_method::train(&trials, &gaitcast_method::TrainConfig::default())
            .expect("train");
        let lib = gaitcast_library::ModelLibrary::from_experts(
            vec![gaitcast_library::Expert {
                condition: "level".into(),
                model: model.clone(),
            }],
            gaitcast_library::SelectorConfig::default(),
        )
        .expect("library");
        let single = AnyModel::from_json(&model.to_json().expect("json")).expect("load single");
        let library = AnyModel::from_json(&lib.to_json().expect("json")).expect("load library");
        assert!(matches!(single, AnyModel::Single(_)));
        assert!(matches!(library, AnyModel::Library(_)));
        assert_eq!(single.observed_names(), library.observed_names());
        let [mut a, _] = LiveLeg::pair(&single, 100.0).expect("single legs");
        let [mut b, _] = LiveLeg::pair(&library, 100.0).expect("library legs");
        let t = &trials[0];
        let (mut fa, mut fb) = (LegFrame::default(), LegFrame::default());
        let mut locked = 0;
        for k in 0..t.len() {
            let imu = ImuInput {
                angle_deg: t.observed[0].values[k],
                sag_gyro_dps: t.observed[1].values[k],
                ..Default::default()
            };
            let ca = a.step(Some(&imu), &mut fa);
            let cb = b.step(Some(&imu), &mut fb);
            assert_eq!(fa, fb, "sample {k}");
            assert_eq!(ca, None);
            assert_eq!(cb.map(|c| c.condition).as_deref(), Some("level"));
            locked += usize::from(fa.predicted_now[0].is_some());
        }
        assert!(
            locked > t.len() / 2,
            "estimates on {locked} of {} samples",
            t.len()
        );
    }

    /// Emulated lab walking with the raw IMU axes: the training trials carry the emulator's
    /// raw gyro and accelerometer (docs/protocol.md axes), so the method finds the shank frame
    /// from the data. A model observing the accelerometer channels then runs live from
    /// `ImuInput::acc_ms2` and gives exactly what the method's own evaluation loop gives on
    /// the prepared trial.
    #[test]
    fn accelerometer_models_run_live_with_the_channels_they_were_trained_on() {
        use gaitcast_method::orientation::{ACC_CHANNELS, GYRO_OFFPLANE};
        let acc: Vec<&str> = ACC_CHANNELS.to_vec();
        let mut acc_gyro = acc.clone();
        acc_gyro.push(GYRO_OFFPLANE);
        for extra in [acc, acc_gyro] {
            extra_channels_run_live_as_evaluated(&extra);
        }
    }

    /// The off-plane rate live (`ImuInput::gyro_dps` about the lab axes' long and AP axes)
    /// is what the method derives from the recorded raw gyro.
    fn extra_channels_run_live_as_evaluated(extra: &[&str]) {
        use gaitcast_method::orientation::detect_shank_axes;
        let (frames, trials) = crate::devices_source::emulated_trials_with_raw_axes(0.5, 3, 1.0);
        assert_eq!(trials[0].len(), frames.len());
        for t in &trials {
            assert_eq!(detect_shank_axes(t).expect("axes"), LAB_AXES, "{}", t.name);
        }
        let cfg = gaitcast_method::TrainConfig {
            extra_observed: extra.iter().map(|s| s.to_string()).collect(),
            ..gaitcast_method::TrainConfig::default()
        };
        let model = gaitcast_method::train(&trials, &cfg).expect("train");
        assert_eq!(
            &model.observed_names[2..],
            extra
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .as_slice()
        );
        let prepared = gaitcast_method::model::prepare_trial(&trials[0], &cfg).expect("prepare");
        // every extra channel moves, so a wrong axis or sign live would show
        for (name, ch) in extra.iter().zip(&prepared.observed[2..]) {
            let (lo, hi) = ch
                .values
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
            assert!(hi - lo > 1.0, "{name} spans {lo}..{hi}");
        }
        let (trace, _) = gaitcast_method::evaluate::run_trial(
            &model,
            model.live_method(100.0),
            100.0,
            &prepared,
        )
        .expect("run");
        let any = AnyModel::Single(Box::new(model));
        let [mut leg, _] = LiveLeg::pair(&any, 100.0).expect("an accelerometer model runs live");
        let heel = controlled_slots(any.controlled_names());
        let mut frame = LegFrame::default();
        let mut compared = 0;
        for (k, fr) in frames.iter().enumerate() {
            let imu = fr.legs[0].imu;
            leg.step(imu.as_ref(), &mut frame);
            for (c, slot) in heel.iter().enumerate() {
                let (Some(slot), want) = (slot, trace.now[c][k]) else {
                    continue;
                };
                match frame.predicted_now[*slot] {
                    Some(got) => {
                        assert!(
                            (got.mean - want.mean).abs() <= 1e-9 * want.mean.abs().max(1.0),
                            "sample {k} channel {c}: live {} vs evaluation {}",
                            got.mean,
                            want.mean
                        );
                        compared += 1;
                    }
                    None => assert!(!want.mean.is_finite(), "sample {k}: live gave nothing"),
                }
            }
        }
        assert!(
            compared > frames.len(),
            "compared {compared} values ({extra:?})"
        );
    }
}
