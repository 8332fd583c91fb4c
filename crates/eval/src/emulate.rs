//! Emulated trials for the experiments, straight from the pure gait generator
//! (`gaitcast_gait`: in process, no devices): frames -> one leg's method [`Trial`] with the same channel names
//! as `gaitcast_recording::Recording::trial` (observed `shank_angle_deg`,
//! `shank_sag_gyro_dps`; controlled `heel_counts`, `toe_counts`, `met_inner_counts`,
//! `met_outer_counts`), so models trained here load anywhere.
//!
//! Forces are the emulated 12-bit counts as the devices send them (an unloaded sensor reads
//! the emulator's floor of about 18 counts; no tare is applied).

use gaitcast_gait::{
    fused_sagittal_angle_deg, sagittal_gyro_dps, AssembledFrame, FrameGenerator, GaitCondition,
};
use gaitcast_method::model::trial_heel_strikes;
use gaitcast_method::segment::ForceSegmentation;
use gaitcast_method::{Channel, SagittalSample, Trial, TrialBuilder};
use gaitcast_wire::Leg;

use crate::EvalError;

/// Sample rate of the emulator (Hz).
pub const SAMPLE_RATE_HZ: f64 = gaitcast_wire::FRAME_RATE_HZ;

/// One leg of assembled frames as a trial; missing samples are NaN.
pub fn trial_from_frames(name: &str, frames: &[AssembledFrame], leg: Leg) -> Trial {
    let mut trial = TrialBuilder::new(name, SAMPLE_RATE_HZ);
    for frame in frames {
        trial.push(
            frame.imu(leg).map(|imu| SagittalSample {
                angle_deg: fused_sagittal_angle_deg(imu),
                sag_gyro_dps: sagittal_gyro_dps(imu),
            }),
            frame.shoe(leg).map(|shoe| shoe.counts),
        );
    }
    trial.build()
}

/// `minutes` of emulated walking in `condition` (left leg), deterministic for `seed`.
pub fn emulated_trial(
    name: &str,
    condition: GaitCondition,
    minutes: f64,
    seed: u64,
) -> Result<Trial, EvalError> {
    condition
        .validate()
        .map_err(|e| EvalError::Emulator(e.to_string()))?;
    let frames: Vec<AssembledFrame> =
        gaitcast_gait::generate_frames(condition, minutes, seed).collect();
    Ok(trial_from_frames(name, &frames, Leg::Left))
}

/// One stretch of a condition-change trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Label of the stretch ("level", "incline", "stairs").
    pub condition: String,
    /// First sample of the stretch in the concatenated trial.
    pub start: usize,
    /// One past its last sample.
    pub end: usize,
}

/// A trial that changes condition: each `(condition, seconds)` stretch comes from its own
/// emulator run (seed `seed + i`) and ends at the first left-leg stride boundary after
/// `seconds`, so every change falls at a left foot contact (the emulator's stride phase 0).
/// Returns the left leg's trial and the stretches.
pub fn condition_change_trial(
    name: &str,
    plan: &[(GaitCondition, f64)],
    seed: u64,
) -> Result<(Trial, Vec<Segment>), EvalError> {
    let mut frames: Vec<AssembledFrame> = Vec::new();
    let mut segments = Vec::new();
    for (i, &(cond, secs)) in plan.iter().enumerate() {
        cond.validate()
            .map_err(|e| EvalError::Emulator(e.to_string()))?;
        let mut gen = FrameGenerator::new(cond, seed.wrapping_add(i as u64));
        let start = frames.len();
        let min_samples = (secs * SAMPLE_RATE_HZ).round() as usize;
        let mut k = 0usize;
        let mut last_stride = None;
        loop {
            let t_s = k as f64 / SAMPLE_RATE_HZ;
            let (stride, _) = gen.synth_mut().leg_phase(Leg::Left, t_s);
            if k >= min_samples && last_stride.is_some_and(|s| s != stride) {
                break;
            }
            last_stride = Some(stride);
            let Some(mut f) = gen.next() else { break };
            f.seq = frames.len() as u64;
            f.t_host_ms = f.seq as f64 * 1000.0 / SAMPLE_RATE_HZ;
            frames.push(f);
            k += 1;
        }
        segments.push(Segment {
            condition: cond.name().to_string(),
            start,
            end: frames.len(),
        });
    }
    Ok((trial_from_frames(name, &frames, Leg::Left), segments))
}

/// Samples `a..b` of a trial (every channel), named `name`.
pub fn slice_trial(trial: &Trial, a: usize, b: usize, name: &str) -> Trial {
    let cut = |c: &Channel| Channel {
        name: c.name.clone(),
        values: c.values[a.min(c.values.len())..b.min(c.values.len())].to_vec(),
    };
    Trial {
        name: name.to_string(),
        sample_rate_hz: trial.sample_rate_hz,
        imu_raw: trial.imu_raw.iter().map(cut).collect(),
        observed: trial.observed.iter().map(cut).collect(),
        controlled: trial.controlled.iter().map(cut).collect(),
        heel_index: trial.heel_index,
    }
}

/// The thesis' split (5.5-5.7): the first `train_fraction` of the trial's steps train, the
/// rest test; the cut is at a heel strike of the heel force channel. Returns (train, test,
/// cut sample). Errors if the trial has fewer than 4 steps.
pub fn split_at_heel_strike(
    trial: &Trial,
    train_fraction: f64,
    seg: &ForceSegmentation,
) -> Result<(Trial, Trial, usize), EvalError> {
    let hs = trial_heel_strikes(trial, seg)?;
    if hs.len() < 5 {
        return Err(EvalError::Input(format!(
            "trial `{}` has {} heel strikes, need at least 5 to split into train and test steps",
            trial.name,
            hs.len()
        )));
    }
    let n_steps = hs.len() - 1;
    let k = ((train_fraction * n_steps as f64).round() as usize).clamp(2, n_steps - 1);
    let cut = hs[k];
    Ok((
        slice_trial(trial, 0, cut, &format!("{}:train", trial.name)),
        slice_trial(trial, cut, trial.len(), &format!("{}:test", trial.name)),
        cut,
    ))
}
