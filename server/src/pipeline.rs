//! The live pipeline thread: source frame -> calibration -> per-leg live estimator ([`crate::live_model`]) -> wire
//! [`Frame`] -> hub (websocket fan-out) and recorder.
//!
//! One named thread (`gaitcast-pipeline`). No output can block it: the hub drops
//! oldest per client, the recorder queue and the live outputs' queues ([`crate::live_out`],
//! Foxglove and LSL) drop the new frame and count it when full.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::Arc;
use std::time::Duration;

use gaitcast_method::ConditionReadout;
use gaitcast_wire::{Frame, LegCalibration, LegFrame, ServerMsg, WIRE_VERSION};

use crate::calibration::Calibration;
use crate::hub::Hub;
use crate::live_model::{LiveLeg, LiveLegs};
use crate::live_out::{LiveFrame, LiveTap};
use crate::models::ModelStore;
use crate::recorder::{RecordRow, Recorder};
use crate::source::{FrameReceiver, LegInput, SourceFrame};

/// A foot whose tared sensors all read below this is judged off the ground (counts, of 4095).
pub const OFF_GROUND_COUNTS: f64 = 40.0;

/// What the pipeline thread shares with the rest of the server.
pub struct PipelineDeps {
    pub hub: Arc<Hub>,
    pub calibration: Arc<Calibration>,
    pub models: Arc<ModelStore>,
    pub recorder: Arc<Recorder>,
    pub horizon_ms: f64,
    /// The live outputs' queues (Foxglove, LSL), offered every frame.
    pub live: Vec<LiveTap>,
    /// The opt-in prior adaptation of the live estimators (`gaitcast serve --adapt`).
    pub adapt: Option<gaitcast_method::adapt::AdaptConfig>,
}

/// Starts the pipeline thread. It ends when the source disconnects or `stop` is set.
pub fn spawn(
    mut frames: Box<dyn FrameReceiver>,
    deps: PipelineDeps,
    stop: Arc<AtomicBool>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("gaitcast-pipeline".into())
        .spawn(move || run(&mut *frames, &deps, &stop))
}

fn run(frames: &mut dyn FrameReceiver, deps: &PipelineDeps, stop: &AtomicBool) {
    let mut live = LiveLegs::with_adaptation(deps.adapt);
    let mut condition = ConditionReporter::default();
    while !stop.load(Ordering::Relaxed) {
        let source_frame = match frames.recv_timeout(Duration::from_millis(100)) {
            Ok(f) => f,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        live.refresh(&deps.models, deps.horizon_ms);
        let cal = deps.calibration.observe(&source_frame.legs);
        let (frame, recognised) = process(&source_frame, &cal, live.legs_mut(), deps.horizon_ms);
        let frame = Arc::new(frame);
        deps.hub.publish(Arc::clone(&frame));
        if let Some(msg) = condition.update(recognised.as_ref()) {
            deps.hub.event(msg);
        }
        if !deps.live.is_empty() {
            offer_live(&deps.live, &frame, &source_frame, recognised.as_ref());
        }
        if deps.recorder.is_recording() {
            let imu = [source_frame.legs[0].imu, source_frame.legs[1].imu];
            let condition = recognised.map(|c| c.condition);
            deps.recorder.offer(RecordRow {
                frame,
                imu,
                raw: source_frame.raw,
                condition,
            });
        }
    }
    tracing::info!("pipeline thread ends");
}

/// Offers the frame to every live output (each offer is one `try_send`).
fn offer_live(
    taps: &[LiveTap],
    frame: &Arc<Frame>,
    source: &SourceFrame,
    recognised: Option<&ConditionReadout>,
) {
    let imu = [source.legs[0].imu, source.legs[1].imu];
    let condition: Option<Arc<str>> = recognised.map(|c| Arc::from(c.condition.as_str()));
    for tap in taps {
        tap.offer(LiveFrame {
            frame: Arc::clone(frame),
            imu,
            condition: condition.clone(),
        });
    }
}

/// Sends `condition` messages: at once when the recognised condition changes, and once a
/// second (100 frames) with the current weights.
#[derive(Default)]
struct ConditionReporter {
    last: Option<String>,
    frames_since: u32,
}

impl ConditionReporter {
    fn update(&mut self, recognised: Option<&ConditionReadout>) -> Option<ServerMsg> {
        let Some(c) = recognised else {
            return self.last.take().map(|_| ServerMsg::Condition {
                v: WIRE_VERSION,
                condition: None,
                weights: Vec::new(),
            });
        };
        self.frames_since += 1;
        let changed = self.last.as_deref() != Some(c.condition.as_str());
        if !changed && self.frames_since < 100 {
            return None;
        }
        self.frames_since = 0;
        self.last = Some(c.condition.clone());
        Some(ServerMsg::Condition {
            v: WIRE_VERSION,
            condition: Some(c.condition.clone()),
            weights: c.weights.clone(),
        })
    }
}

/// Builds the wire frame for one source frame, and the condition a model library recognised
/// (from the left leg, else the right).
fn process(
    source: &SourceFrame,
    cal: &[LegCalibration; 2],
    legs: Option<&mut [LiveLeg; 2]>,
    horizon_ms: f64,
) -> (Frame, Option<ConditionReadout>) {
    let (left_pred, right_pred) = match legs {
        Some([l, r]) => (Some(l), Some(r)),
        None => (None, None),
    };
    let (left, left_condition) = leg_frame(&source.legs[0], &cal[0], left_pred);
    let (right, right_condition) = leg_frame(&source.legs[1], &cal[1], right_pred);
    let frame = Frame {
        seq: source.seq,
        t_ms: source.t_host_ms,
        left,
        right,
        horizon_ms,
        sent_ms: 0.0,
    };
    (frame, left_condition.or(right_condition))
}

/// One leg: calibration applied, then the leg's estimator stepped on the IMU channels (see
/// [`LiveLeg::step`] for IMU gaps).
fn leg_frame(
    input: &LegInput,
    cal: &LegCalibration,
    live: Option<&mut LiveLeg>,
) -> (LegFrame, Option<ConditionReadout>) {
    let mut out = LegFrame::default();
    if let Some(raw) = input.shoe_raw_counts {
        out.force_raw_counts = raw.map(Some);
        let tared: [f64; 4] = std::array::from_fn(|i| raw[i] - cal.tare_counts[i]);
        out.force_counts = tared.map(Some);
        out.foot_off_ground = tared.iter().all(|f| *f < OFF_GROUND_COUNTS);
    }
    let imu = input.imu.map(|mut imu| {
        imu.angle_deg -= cal.mount.as_ref().map_or(0.0, |m| m.angle_offset_deg);
        out.tibia_angle_deg = Some(imu.angle_deg);
        out.tibia_vel_dps = Some(imu.sag_gyro_dps);
        out.tilt_frontal_deg = Some(imu.tilt_frontal_deg);
        imu
    });
    let condition = live.and_then(|leg| leg.step(imu.as_ref(), &mut out));
    (out, condition)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::live_model::{ObservedInput, MAX_PREDICT_THROUGH_GAP_FRAMES};
    use crate::source::ImuInput;
    use gaitcast_method::{Estimator, Gaussian, StepEstimate};
    use gaitcast_wire::MountReference;

    /// Echoes its observed input as the heel estimate so the test sees what it was fed.
    struct Echo;
    impl Estimator for Echo {
        fn step(&mut self, observed: &[f64]) -> StepEstimate {
            StepEstimate {
                phase: 0.5,
                phase_rate_hz: 1.0,
                heel_strike: false,
                now: vec![Gaussian {
                    mean: observed[0],
                    sd: observed[1],
                }],
                ahead: vec![],
                fit_nis: 1.25,
            }
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn calibration_is_applied_and_gaps_stay_gaps() {
        let input = LegInput {
            imu: Some(ImuInput {
                angle_deg: 30.0,
                sag_gyro_dps: 5.0,
                ..Default::default()
            }),
            shoe_raw_counts: Some([100.0, 50.0, 10.0, 0.0]),
        };
        let cal = LegCalibration {
            tare_counts: [20.0, 20.0, 0.0, 0.0],
            tare_taken_ms: Some(0.0),
            mount: Some(MountReference {
                angle_offset_deg: 10.0,
                ..Default::default()
            }),
            imu_axes: None,
        };
        let mut p = LiveLeg::new(
            Box::new(Echo),
            vec![ObservedInput::AngleDeg, ObservedInput::SagGyroDps],
            vec![Some(0)],
        );
        let (leg, _) = leg_frame(&input, &cal, Some(&mut p));
        assert_eq!(
            leg.force_counts,
            [Some(80.0), Some(30.0), Some(10.0), Some(0.0)]
        );
        assert_eq!(leg.force_raw_counts[0], Some(100.0));
        assert!(!leg.foot_off_ground);
        assert_eq!(leg.tibia_angle_deg, Some(20.0));
        assert_eq!(
            leg.predicted_now[0],
            Some(Gaussian {
                mean: 20.0,
                sd: 5.0
            }),
            "model sees the mounted angle"
        );
        assert_eq!(leg.predicted_now[1], None);
        assert_eq!(leg.fit_nis, Some(1.25), "the estimator's fit statistic");
        let (no_model, _) = leg_frame(&input, &cal, None);
        assert_eq!(no_model.fit_nis, None, "no model, no fit statistic");

        // An IMU gap: nothing measured is invented; the estimator predicts on (Echo answers
        // phase 0.5 and echoes the NaN input, which goes on the wire as no estimate)...
        for _ in 0..MAX_PREDICT_THROUGH_GAP_FRAMES {
            let (gap, _) = leg_frame(&LegInput::default(), &cal, Some(&mut p));
            assert_eq!(gap.force_counts, [None; 4]);
            assert_eq!(gap.tibia_angle_deg, None);
            assert_eq!(gap.phase, Some(0.5));
            assert_eq!(gap.predicted_now, [None; 4]);
        }
        // ... for at most 0.5 s; then the leg shows no estimate until the IMU is back.
        let (long_gap, _) = leg_frame(&LegInput::default(), &cal, Some(&mut p));
        assert_eq!(long_gap.phase, None);
        let (back, _) = leg_frame(&input, &cal, Some(&mut p));
        assert_eq!(back.phase, Some(0.5));
        assert_eq!(p.gap_frames(), 0);
    }

    /// An estimator that has not locked on yet (NaN everywhere).
    struct NotYet;
    impl Estimator for NotYet {
        fn step(&mut self, _observed: &[f64]) -> StepEstimate {
            let nan = Gaussian {
                mean: f64::NAN,
                sd: f64::NAN,
            };
            StepEstimate {
                phase: f64::NAN,
                phase_rate_hz: f64::NAN,
                heel_strike: false,
                now: vec![nan],
                ahead: vec![nan],
                fit_nis: f64::NAN,
            }
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn nan_estimates_are_gaps_and_the_frame_stays_valid_json() {
        let input = LegInput {
            imu: Some(ImuInput::default()),
            shoe_raw_counts: None,
        };
        let mut p = LiveLeg::new(
            Box::new(NotYet),
            vec![ObservedInput::AngleDeg],
            vec![Some(0)],
        );
        let (leg, _) = leg_frame(&input, &LegCalibration::default(), Some(&mut p));
        assert_eq!(
            (leg.phase, leg.predicted_now[0], leg.predicted_ahead[0]),
            (None, None, None)
        );
        assert_eq!(
            leg.fit_nis, None,
            "an undefined fit statistic is null on the wire"
        );
        let frame = Frame {
            left: leg,
            ..Default::default()
        };
        let text = serde_json::to_string(&frame).expect("serialise");
        let back: Frame = serde_json::from_str(&text).expect("a client can read it back");
        assert_eq!(back, frame);
    }

    #[test]
    fn condition_messages_on_change_and_once_a_second() {
        let mut r = ConditionReporter::default();
        let level = ConditionReadout {
            condition: "level".into(),
            weights: vec![("level".into(), 0.9), ("stairs".into(), 0.1)],
        };
        let stairs = ConditionReadout {
            condition: "stairs".into(),
            weights: vec![("level".into(), 0.2), ("stairs".into(), 0.8)],
        };
        let sent: Vec<usize> = (0..250)
            .filter(|i| {
                r.update(Some(if *i < 150 { &level } else { &stairs }))
                    .is_some()
            })
            .collect();
        assert_eq!(sent, vec![0, 100, 150]);
        assert!(matches!(
            r.update(None),
            Some(ServerMsg::Condition {
                condition: None,
                ..
            })
        ));
        assert!(r.update(None).is_none());
    }

    #[test]
    fn unloaded_foot_is_off_the_ground() {
        let input = LegInput {
            imu: None,
            shoe_raw_counts: Some([300.0, 310.0, 290.0, 305.0]),
        };
        let cal = LegCalibration {
            tare_counts: [290.0, 290.0, 290.0, 290.0],
            ..Default::default()
        };
        assert!(leg_frame(&input, &cal, None).0.foot_off_ground);
        assert!(
            !leg_frame(&input, &LegCalibration::default(), None)
                .0
                .foot_off_ground
        );
    }
}
