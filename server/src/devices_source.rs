//! Frame sources from the devices crate (gaitcast-devices): the in-process emulator and
//! hardware from a devices file, adapted to [`crate::source::FrameSource`].
//!
//! The devices crate's acquisition runs one reader per device, clock sync and the frame assembler;
//! the pipeline thread pulls each [`AssembledFrame`] from the acquisition's bounded queue (the acquisition
//! drops and counts frames when it is full) and turns it into a [`SourceFrame`] (sagittal
//! angle, gyro and tilt by the devices crate's mounting convention) with the raw device frames
//! received since the previous frame (for frames.bin).

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use gaitcast_devices::acquisition::{spawn_devices, Acquisition, AcquisitionConfig, DeviceSource};
use gaitcast_devices::emulator::{generate_frames, EmulatorControl, GaitCondition};
use gaitcast_devices::reader::RawFrame;
use gaitcast_devices::{
    frontal_tilt_deg, fused_sagittal_angle_deg, sagittal_gyro_dps, AssembledFrame, DevicesConfig,
    ImuSample, ShoeSample,
};
use gaitcast_method::{SagittalSample, Trial, TrialBuilder};
use gaitcast_wire::{DeviceHealth, EmulatorRequest};

use crate::source::{
    FrameReceiver, FrameSource, ImuInput, LegInput, SourceError, SourceFrame, StartedSource,
};

/// Raw device frames buffered between the readers and the pipeline (4 devices x ~2.5 s).
const RAW_CAPACITY: usize = 1024;
/// Assembled frames buffered between the assembler and the pipeline (2.5 s).
const FRAME_CAPACITY: usize = 256;

/// The devices crate's acquisition as a [`FrameSource`].
struct DevicesFrameSource {
    description: String,
    acquisition: Mutex<Acquisition>,
    control: Option<EmulatorControl>,
    stop: Arc<AtomicBool>,
}

impl FrameSource for DevicesFrameSource {
    fn describe(&self) -> String {
        self.description.clone()
    }
    fn health(&self) -> Vec<DeviceHealth> {
        gaitcast_wire::sync::lock(&self.acquisition, "device acquisition")
            .health()
            .into_iter()
            .map(finite_health)
            .collect()
    }
    fn control(&self, request: &EmulatorRequest) -> Result<(), SourceError> {
        let control = self
            .control
            .as_ref()
            .ok_or_else(|| SourceError::NotEmulated(self.description.clone()))?;
        control
            .apply(request)
            .map(|_| ())
            .map_err(|e| SourceError::Refused(e.to_string()))
    }
    fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
        let mut acquisition = gaitcast_wire::sync::lock(&self.acquisition, "device acquisition");
        let dropped = acquisition
            .counters()
            .frames_dropped
            .load(Ordering::Relaxed);
        if dropped > 0 {
            tracing::warn!(
                dropped,
                "assembled frames the pipeline did not take in time"
            );
        }
        acquisition.stop();
    }
}

/// JSON has no NaN (serde writes `null`, which a client cannot read as a number): a
/// non-finite rate reads 0, a non-finite optional figure reads "unknown".
fn finite_health(mut h: DeviceHealth) -> DeviceHealth {
    let opt = |v: Option<f64>| v.filter(|x| x.is_finite());
    if !h.rate_hz.is_finite() {
        h.rate_hz = 0.0;
    }
    h.last_seen_ms_ago = opt(h.last_seen_ms_ago);
    h.clock_offset_ms = opt(h.clock_offset_ms);
    h.clock_drift_ppm = opt(h.clock_drift_ppm);
    h
}

/// Starts emulated devices in-process (they speak the real protocol to the real readers).
pub fn start_emulated(seed: u64) -> anyhow::Result<StartedSource> {
    start(DeviceSource::emulated_in_process(seed), "emulator".into())
}

/// Starts the hardware devices named in the devices file `path`.
pub fn start_hardware(path: &Path) -> anyhow::Result<StartedSource> {
    let config =
        DevicesConfig::load(path).with_context(|| format!("devices file {}", path.display()))?;
    start(
        DeviceSource::Devices(config),
        format!("devices:{}", path.display()),
    )
}

fn start(source: DeviceSource, description: String) -> anyhow::Result<StartedSource> {
    let mut config = AcquisitionConfig::new(source);
    config.raw_capacity = Some(RAW_CAPACITY);
    config.frame_capacity = FRAME_CAPACITY;
    let mut acquisition =
        spawn_devices(config).with_context(|| format!("could not start {description}"))?;
    let frames = acquisition
        .take_frames()
        .context("device acquisition gave no frame stream")?;
    let raw = acquisition.take_raw_frames();
    let control = acquisition.emulator();
    let stop = Arc::new(AtomicBool::new(false));
    let receiver = DevicesReceiver {
        frames,
        raw,
        stop: stop.clone(),
    };
    let handle = Arc::new(DevicesFrameSource {
        description,
        acquisition: Mutex::new(acquisition),
        control,
        stop,
    });
    Ok(StartedSource {
        handle,
        frames: Box::new(receiver),
    })
}

/// Pulls assembled frames (and the raw device frames that came with them) on the pipeline
/// thread. When the pipeline falls behind, the device acquisition drops and counts frames.
struct DevicesReceiver {
    frames: Receiver<AssembledFrame>,
    raw: Option<Receiver<RawFrame>>,
    stop: Arc<AtomicBool>,
}

impl FrameReceiver for DevicesReceiver {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<SourceFrame, RecvTimeoutError> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(RecvTimeoutError::Disconnected);
        }
        let frame = self.frames.recv_timeout(timeout)?;
        let mut source_frame = to_source_frame(&frame);
        if let Some(raw) = &self.raw {
            source_frame.raw.extend(raw.try_iter());
        }
        Ok(source_frame)
    }
}

fn imu_input(imu: &ImuSample) -> ImuInput {
    ImuInput {
        angle_deg: fused_sagittal_angle_deg(imu),
        sag_gyro_dps: sagittal_gyro_dps(imu),
        tilt_frontal_deg: frontal_tilt_deg(imu),
        gyro_dps: imu.gyro_dps,
        acc_ms2: imu.acc_ms2,
    }
}

fn leg_input(imu: Option<&ImuSample>, shoe: Option<&ShoeSample>) -> LegInput {
    LegInput {
        imu: imu.map(imu_input),
        shoe_raw_counts: shoe.map(|s| s.counts),
    }
}

/// The pipeline's view of one assembled frame.
pub fn to_source_frame(frame: &AssembledFrame) -> SourceFrame {
    SourceFrame {
        seq: frame.seq,
        t_host_ms: frame.t_host_ms,
        legs: [
            leg_input(frame.left_imu.as_ref(), frame.left_shoe.as_ref()),
            leg_input(frame.right_imu.as_ref(), frame.right_shoe.as_ref()),
        ],
        raw: Vec::new(),
    }
}

/// Trials (one per leg) of `minutes` of emulated level walking, for a first model: observed
/// `shank_angle_deg`, `shank_sag_gyro_dps`; controlled the four `<sensor>_counts`; gaps NaN.
pub fn emulated_trials(minutes: f64, seed: u64) -> anyhow::Result<Vec<Trial>> {
    let frames: Vec<SourceFrame> = generate_frames(GaitCondition::default(), minutes, seed)
        .map(|f| to_source_frame(&f))
        .collect();
    anyhow::ensure!(
        !frames.is_empty(),
        "the emulator generated no frames for {minutes} min"
    );
    Ok([0usize, 1]
        .iter()
        .map(|&leg| {
            trial_of(
                &frames,
                leg,
                &format!("emulated-seed{seed}:{}", ["left", "right"][leg]),
            )
        })
        .collect())
}

fn trial_of(frames: &[SourceFrame], leg: usize, name: &str) -> Trial {
    let mut trial = TrialBuilder::new(name, gaitcast_wire::FRAME_RATE_HZ);
    for frame in frames {
        let input = &frame.legs[leg];
        trial.push(
            input.imu.as_ref().map(|m| SagittalSample {
                angle_deg: m.angle_deg,
                sag_gyro_dps: m.sag_gyro_dps,
            }),
            input.shoe_raw_counts,
        );
    }
    trial.build()
}

/// Test fixture: `minutes` of emulated walking as its frames and both legs' training trials
/// carrying the emulator's raw gyro and accelerometer axes (docs/protocol.md frame) as
/// `imu_raw`; `ap_sign` multiplies the antero-posterior accelerometer axis (-1: a mount the
/// live path's fixed axes would read wrongly).
#[cfg(test)]
pub(crate) fn emulated_trials_with_raw_axes(
    minutes: f64,
    seed: u64,
    ap_sign: f64,
) -> (Vec<SourceFrame>, Vec<Trial>) {
    let frames: Vec<SourceFrame> = generate_frames(GaitCondition::default(), minutes, seed)
        .map(|f| to_source_frame(&f))
        .collect();
    let trials = emulated_trials(minutes, seed)
        .expect("emulated trials")
        .into_iter()
        .enumerate()
        .map(|(leg, mut t)| {
            let raw = |name: &str, f: &dyn Fn(&ImuInput) -> f64| gaitcast_method::Channel {
                name: name.to_string(),
                values: frames
                    .iter()
                    .map(|fr| fr.legs[leg].imu.as_ref().map_or(f64::NAN, f))
                    .collect(),
            };
            t.imu_raw = vec![
                raw("gyro_x_dps", &|m| m.gyro_dps[0]),
                raw("gyro_y_dps", &|m| m.gyro_dps[1]),
                raw("gyro_z_dps", &|m| m.gyro_dps[2]),
                raw("acc_x_ms2", &|m| m.acc_ms2[0]),
                raw("acc_y_ms2", &|m| ap_sign * m.acc_ms2[1]),
                raw("acc_z_ms2", &|m| m.acc_ms2[2]),
            ];
            t
        })
        .collect();
    (frames, trials)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn health_with_nan_still_reads_back_as_json() {
        let h = DeviceHealth {
            role: gaitcast_wire::DeviceRole::LeftImu,
            port: "emulator:left_imu".into(),
            state: gaitcast_wire::LinkState::Connecting,
            firmware: None,
            frames: 0,
            crc_errors: 0,
            framing_errors: 0,
            seq_gaps: 0,
            raw_copy_dropped: 0,
            bytes: 0,
            rate_hz: f64::NAN,
            last_seen_ms_ago: Some(f64::INFINITY),
            clock_offset_ms: Some(f64::NAN),
            clock_drift_ppm: Some(3.0),
            last_error: None,
        };
        let fixed = finite_health(h);
        let text = serde_json::to_string(&fixed).expect("serialise");
        let back: DeviceHealth = serde_json::from_str(&text).expect("read back");
        assert_eq!(
            (
                back.rate_hz,
                back.last_seen_ms_ago,
                back.clock_offset_ms,
                back.clock_drift_ppm
            ),
            (0.0, None, None, Some(3.0))
        );
    }

    #[test]
    fn emulated_trials_have_both_legs_and_real_signal() {
        let trials = emulated_trials(0.2, 3).expect("trials");
        assert_eq!(trials.len(), 2);
        for t in &trials {
            t.validate().expect("valid trial");
            assert_eq!(t.len(), 1200);
            let heel = &t.controlled[0].values;
            let max = heel
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::MIN, f64::max);
            let min = heel
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::MAX, f64::min);
            assert!(max - min > 200.0, "heel force barely moves: {min}..{max}");
            let angle = &t.observed[0].values;
            let span = angle.iter().copied().fold(f64::MIN, f64::max)
                - angle.iter().copied().fold(f64::MAX, f64::min);
            assert!(span > 10.0, "shank angle span {span} deg");
        }
    }
}
