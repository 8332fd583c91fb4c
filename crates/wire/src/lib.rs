//! Messages shared by the gaitcast server and the browser dashboard.
//!
//! Every websocket message is a JSON object `{"v": WIRE_VERSION, "type": "...", ...}` (see
//! [`ServerMsg`] and [`ClientMsg`]); docs/websocket.md documents them for other clients.
//! Units are in field names (`_deg`, `_dps`, `_ms`, `_counts`). Forces from the shoes are
//! 12-bit ADC counts after tare (`_counts`): the shoes are not calibrated to newtons.
//!
//! A client that reads a message with a `v` it does not know must say so rather than guess.

pub mod sync;

/// The frame rate of the whole system (Hz): every device samples at it, the pipeline assembles
/// one [`Frame`] per period, recordings hold one row per frame. The one place it is stated.
pub const FRAME_RATE_HZ: f64 = 100.0;
/// One frame period (ms), `1000 / FRAME_RATE_HZ`.
pub const FRAME_PERIOD_MS: f64 = 1000.0 / FRAME_RATE_HZ;

use serde::{Deserialize, Serialize};

pub mod channels;
pub mod guards;

/// Version of the websocket and JSON API messages. Bump on any breaking change.
pub const WIRE_VERSION: u32 = 1;

/// Left or right leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Leg {
    Left,
    Right,
}

impl Leg {
    pub const BOTH: [Leg; 2] = [Leg::Left, Leg::Right];
    pub fn as_str(self) -> &'static str {
        match self {
            Leg::Left => "left",
            Leg::Right => "right",
        }
    }
}

/// The four pressure sensors of a shoe, in wire order.
pub const SHOE_SENSORS: [&str; 4] = ["heel", "toe", "met_inner", "met_outer"];

/// A Gaussian estimate of one scalar: mean and standard deviation, same unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Estimate {
    pub mean: f64,
    pub sd: f64,
}

/// The state of one leg in one 100 Hz frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct LegFrame {
    /// Estimated gait phase in [0, 1), 0 = heel strike.
    pub phase: Option<f64>,
    /// Phase rate in cycles per second.
    pub phase_rate_hz: Option<f64>,
    /// Limit-cycle point: sagittal tibia angle (deg) ...
    pub tibia_angle_deg: Option<f64>,
    /// ... and sagittal tibia angular velocity (deg/s).
    pub tibia_vel_dps: Option<f64>,
    /// Frontal-plane tilt of the IMU (deg), for the fitting view.
    pub tilt_frontal_deg: Option<f64>,
    /// Measured forces after tare, in [`SHOE_SENSORS`] order (counts). `None` = gap.
    pub force_counts: [Option<f64>; 4],
    /// Raw forces before tare (counts), for the lacing view.
    pub force_raw_counts: [Option<f64>; 4],
    /// Predicted forces now (immediate estimation), same order, with sd (counts).
    pub predicted_now: [Option<Estimate>; 4],
    /// Forecast at `horizon_ms` ahead, same order (counts).
    pub predicted_ahead: [Option<Estimate>; 4],
    /// True on the frame where the IMU-only detector saw a heel strike.
    pub heel_strike: bool,
    /// Whether the foot is judged off the ground (all sensors near zero), for lacing.
    pub foot_off_ground: bool,
    /// How well the IMU observations fit the model: the estimator's normalised innovation
    /// squared per observed channel, averaged over about 3 s. About 1 when they fit; much
    /// larger when they do not (bad mount, wrong condition, lost lock). `None` when there is
    /// no model or the estimator has no such statistic yet (the `mean` template never has).
    #[serde(default)]
    pub fit_nis: Option<f32>,
    /// Steps this leg's weight prior has learned from: with `gaitcast serve --adapt` the prior
    /// adapts to the person after each completed step with the shoes on, and this counts the
    /// steps that updated it (it restarts at 0 when another model goes live). `None` when the
    /// leg's prior does not adapt (no `--adapt`, no model, or a model library).
    #[serde(default)]
    pub prior_steps_learned: Option<u32>,
}

/// One assembled 100 Hz frame for both legs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Frame {
    /// Frame sequence number since server start (100 per second); gaps in it are real gaps.
    pub seq: u64,
    /// Host time of the frame (ms since the Unix epoch).
    pub t_ms: f64,
    pub left: LegFrame,
    pub right: LegFrame,
    /// Forecast horizon of `predicted_ahead` (ms).
    pub horizon_ms: f64,
    /// Server time when this message was sent (ms since Unix epoch), for latency display.
    pub sent_ms: f64,
}

/// Which device a health record is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceRole {
    LeftImu,
    RightImu,
    LeftShoe,
    RightShoe,
}

impl DeviceRole {
    pub const ALL: [DeviceRole; 4] = [
        DeviceRole::LeftImu,
        DeviceRole::RightImu,
        DeviceRole::LeftShoe,
        DeviceRole::RightShoe,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            DeviceRole::LeftImu => "left_imu",
            DeviceRole::RightImu => "right_imu",
            DeviceRole::LeftShoe => "left_shoe",
            DeviceRole::RightShoe => "right_shoe",
        }
    }
}

/// Connection state of one device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkState {
    Connecting,
    Streaming,
    /// Open but no data for more than the watchdog time (500 ms).
    Stalled,
    /// Port gone (unplugged, EIO, read returned 0); reconnecting with backoff.
    Disconnected,
}

/// Health of one device.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviceHealth {
    pub role: DeviceRole,
    /// Serial port path, or `emulator:<role>`.
    pub port: String,
    pub state: LinkState,
    pub firmware: Option<String>,
    /// Good frames decoded.
    pub frames: u64,
    /// Binary frames whose CRC-16 did not match (the bytes arrived, damaged).
    pub crc_errors: u64,
    /// Frames that could not be delimited or parsed: bad COBS, wrong length or kind, and text
    /// lines that are too long, not UTF-8, or with the wrong fields or numbers.
    #[serde(default)]
    pub framing_errors: u64,
    /// Sequence numbers skipped: frames lost before they reached the host.
    pub seq_gaps: u64,
    /// Good frames left out of the raw copy (`frames.bin`) because its writer fell behind;
    /// the decoded samples still reached the pipeline and the recording.
    #[serde(default)]
    pub raw_copy_dropped: u64,
    pub bytes: u64,
    /// Measured frame rate over the last second (Hz).
    pub rate_hz: f64,
    /// Milliseconds since the last good frame; `None` if none yet.
    pub last_seen_ms_ago: Option<f64>,
    /// Estimated device clock offset against host (ms) and drift (ppm).
    pub clock_offset_ms: Option<f64>,
    pub clock_drift_ppm: Option<f64>,
    /// Last error, in words.
    pub last_error: Option<String>,
}

/// Progress of a model training job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainProgress {
    pub job_id: String,
    /// 0..1
    pub fraction: f64,
    pub stage: String,
    /// Set when done: the new model's id.
    pub model_id: Option<String>,
    /// Set when failed.
    pub error: Option<String>,
}

/// Server to client websocket messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMsg {
    /// First message after connect.
    Hello {
        v: u32,
        server_version: String,
        frame_rate_hz: f64,
        active_model_id: Option<String>,
        /// Names of the controlled channels of the active model, per leg.
        force_channels: Vec<String>,
    },
    /// A batch of consecutive frames (the server sends small batches, not one message per
    /// frame, to stay cheap on a busy machine). `dropped` counts frames this client lost to
    /// backpressure since the previous batch.
    Frames {
        v: u32,
        frames: Vec<Frame>,
        dropped: u64,
    },
    /// Device health, about once a second.
    Health { v: u32, devices: Vec<DeviceHealth> },
    /// Model training progress.
    Train { v: u32, progress: TrainProgress },
    /// Recording state changed.
    Recording {
        v: u32,
        session_id: Option<String>,
        frames_written: u64,
    },
    /// Model library: recognised walking condition and expert weights.
    Condition {
        v: u32,
        condition: Option<String>,
        weights: Vec<(String, f64)>,
    },
    /// Something went wrong that the user should see.
    Error { v: u32, message: String },
}

/// Client to server websocket messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClientMsg {
    /// Ask for at most `max_rate_hz` frames per second (the server decimates). Default 100.
    Subscribe { v: u32, max_rate_hz: f64 },
    /// Client-measured round trip for latency display.
    Ping { v: u32, client_ms: f64 },
}

/// `POST /api/events` body: a user event ("mark event"), written to the `event` column of the
/// frame being recorded when it arrives and to the MCAP `/events` channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct UserEvent {
    /// Free text, e.g. "stumble" or "start stairs"; empty = "mark".
    #[serde(default)]
    pub label: String,
}

/// `POST /api/events` answer: the session the event went into.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UserEventRecorded {
    pub session_id: String,
    /// The label as recorded ("mark" when the request's was empty).
    pub label: String,
}

/// Error body of every 4xx/5xx JSON API answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ApiError {
    pub error: String,
}

/// Labels of a recording session (`POST /api/sessions` body).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SessionLabels {
    #[serde(default)]
    pub subject: String,
    /// "level", "incline", "stairs" or free text.
    #[serde(default)]
    pub condition: String,
    #[serde(default)]
    pub speed_mph: Option<f64>,
    #[serde(default)]
    pub grade_pct: Option<f64>,
    #[serde(default)]
    pub notes: String,
}

/// One row of `GET /api/sessions`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionSummary {
    pub id: String,
    pub labels: SessionLabels,
    /// "recording", "complete", "interrupted", "failed" (a write error stopped it; `error`
    /// says which) or "unreadable" (its session.json cannot be read; `error` says why).
    pub status: String,
    pub started_ms: f64,
    pub duration_secs: f64,
    pub frames: u64,
    /// What went wrong with this session, for `failed` and `unreadable`.
    #[serde(default)]
    pub error: Option<String>,
}

/// One row of `GET /api/models`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelSummary {
    pub id: String,
    pub created_ms: f64,
    pub sessions: Vec<String>,
    pub active: bool,
    /// Held-out evaluation figures, when available: a [`ModelEval`] for models trained by
    /// this server (older model files may carry other shapes).
    #[serde(default)]
    pub eval: Option<serde_json::Value>,
    /// Why the model file cannot be used (not JSON, truncated), when it cannot; such a model
    /// is listed but cannot be activated.
    #[serde(default)]
    pub error: Option<String>,
    /// What the model was trained on, in words (e.g. "emulated walking, 1 min"); empty when
    /// unknown.
    #[serde(default)]
    pub trained_on: String,
}

/// Held-out evaluation stored with a model at training: the last `holdout_fraction` of each
/// training trial (leg of a session) was kept out of training and predicted causally by the
/// trained model (as live: a fresh estimator per trial, warmed up on the preceding
/// `warmup_secs` of training data, which are not scored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ModelEval {
    /// How the data were split, in words.
    pub held_out: String,
    pub holdout_fraction: f64,
    pub warmup_secs: f64,
    /// Forecast horizon of the `*_ahead` figures (ms).
    pub horizon_ms: f64,
    pub test_trials: usize,
    /// Held-out time scored, summed over trials (s).
    pub test_secs: f64,
    /// Per controlled channel (e.g. `heel_counts`).
    pub channels: std::collections::BTreeMap<String, ChannelEval>,
    /// Mean over the channels.
    pub mean: ChannelEval,
    /// The estimator the figures are of: the one the live path runs with this model
    /// (`cip-trees` or `cip`); empty in figures stored before it was recorded.
    #[serde(default)]
    pub method: String,
}

/// Held-out figures of one channel. `None` where nothing could be scored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ChannelEval {
    /// RMSE / (p99 - p1 of the measured held-out samples), immediate estimate.
    pub nrmse: Option<f64>,
    /// RMSE of the immediate estimate (counts).
    pub rmse_counts: Option<f64>,
    /// Fraction of held-out samples with |measured - mean| <= 2 sd (0..1; 0.95 expected).
    pub coverage_2sigma: Option<f64>,
    /// The same for the forecast made `horizon_ms` earlier, scored at the time it is for.
    pub nrmse_ahead: Option<f64>,
    pub rmse_ahead_counts: Option<f64>,
    pub coverage_2sigma_ahead: Option<f64>,
    /// Scored samples (immediate estimate).
    pub n: usize,
}

/// `GET /api/status` answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServerStatus {
    pub server_version: String,
    pub wire_version: u32,
    /// `emulator` or `devices:<file>`.
    pub source: String,
    pub active_model_id: Option<String>,
    /// The session being recorded, if any.
    pub recording_session_id: Option<String>,
    pub uptime_secs: f64,
    pub horizon_ms: f64,
    pub ws_clients: usize,
    /// Frames produced by the pipeline since start.
    pub frames: u64,
    /// "recording" or "failed" while `recording_session_id` is set.
    #[serde(default)]
    pub recording_status: Option<String>,
    /// The write error of a failed recording (disk full, I/O error).
    #[serde(default)]
    pub recording_error: Option<String>,
    /// Whether the live estimators' weight prior adapts to the person after each completed
    /// step with the shoes on (`gaitcast serve --adapt`); predictions then differ from the
    /// stored model's.
    #[serde(default)]
    pub live_adaptation: bool,
}

/// `POST /api/sessions` answer and other "here is the new id" answers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CreatedId {
    pub id: String,
}

/// `POST /api/models` body: train a model from recorded sessions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TrainRequest {
    pub sessions: Vec<String>,
    /// Activate the model when training succeeds (default true).
    #[serde(default)]
    pub activate: Option<bool>,
    /// Train a model library: one expert per condition label of the sessions
    /// (`labels.condition`), chosen live by predictive likelihood (default false).
    #[serde(default)]
    pub library: Option<bool>,
}

/// `POST /api/calibration/tare` body: `leg` null or absent = both legs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TareRequest {
    #[serde(default)]
    pub leg: Option<Leg>,
    /// Tare even though the foot is not judged off the ground ([`guards::foot_state`]); the
    /// server logs it and lists it in [`CalibrationState::overrides`].
    #[serde(default)]
    pub override_off_ground: bool,
}

/// `POST /api/calibration/mount/clear` body: forget the mount reference of `leg` (null or
/// absent = both legs) for this session; with `subject`, also delete that leg from the
/// subject's saved reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ClearMountRequest {
    #[serde(default)]
    pub leg: Option<Leg>,
    #[serde(default)]
    pub subject: Option<String>,
}

/// `POST /api/calibration/mount` body. Stores each IMU's current angle and tilt (averaged
/// over the last ~0.5 s) as its mount reference; with `subject`, also saves the reference to
/// `recordings/subjects/<subject>.json` for comparison in later sessions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MountRequest {
    /// `null` or absent = both legs.
    #[serde(default)]
    pub leg: Option<Leg>,
    #[serde(default)]
    pub subject: Option<String>,
    /// Measured distance of the IMU above the lateral malleolus (cm), per leg.
    #[serde(default)]
    pub left_distance_above_ankle_cm: Option<f64>,
    #[serde(default)]
    pub right_distance_above_ankle_cm: Option<f64>,
    /// Save even though the shank is not still ([`guards::is_still`]); the server logs it and
    /// lists it in [`CalibrationState::overrides`].
    #[serde(default)]
    pub override_still: bool,
}

/// An IMU's mount reference, from fitting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MountReference {
    /// Mean sagittal tibia angle when the reference was taken (deg); subtracted from the live
    /// sagittal angle.
    pub angle_offset_deg: f64,
    /// Mean frontal-plane tilt when the reference was taken (deg); the fitting view compares
    /// the live tilt with it.
    pub tilt_reference_deg: f64,
    pub distance_above_ankle_cm: Option<f64>,
    /// When it was taken (ms since the Unix epoch).
    pub taken_ms: f64,
}

/// Calibration of one leg.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct LegCalibration {
    /// Zero offsets subtracted from the raw shoe readings, [`SHOE_SENSORS`] order (counts).
    pub tare_counts: [f64; 4],
    /// When the tare was taken (ms since the Unix epoch); `None` = never.
    pub tare_taken_ms: Option<f64>,
    pub mount: Option<MountReference>,
    /// The live check of this IMU's axes against the lab mounting convention, from the data
    /// while the subject walks; `None` until enough walking was seen (not restored after a
    /// restart: it is re-checked live).
    #[serde(default)]
    pub imu_axes: Option<ImuAxesCheck>,
}

/// Whether an IMU is mounted as docs/protocol.md ("IMU axes") says (+x to the subject's right,
/// +y anterior, +z proximal along the tibia), judged from the data: the accelerometer axis
/// that carries gravity and its sign, and the antero-posterior axis whose reading follows the
/// shank angle (`gaitcast_method::orientation::detect_shank_axes` on the last seconds of
/// walking). The live model maps the IMU with the lab axes, so a mount that differs gives
/// wrong accelerometer channels and a wrong tilt until the IMU is refitted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImuAxesCheck {
    /// True when the data's shank frame is the lab convention's.
    pub matches_lab: bool,
    /// What was found, in words a user can act on (the axis and sign that differ).
    pub message: String,
    /// Seconds of walking the check read.
    pub window_secs: f64,
    /// When the check ran (ms since the Unix epoch).
    pub checked_ms: f64,
}

/// `GET /api/calibration` answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct CalibrationState {
    pub left: LegCalibration,
    pub right: LegCalibration,
    /// Subject of the last mount request, and that subject's saved reference (from an earlier
    /// session) when one exists, for the fitting view's "mount differs" warning.
    pub subject: Option<String>,
    pub subject_reference: Option<SubjectMount>,
    /// Said once after a restart: whether the tare offsets and mount references in use were
    /// restored from the recordings folder, or lost (then tare and mount again).
    #[serde(default)]
    pub notice: Option<String>,
    /// Calibration steps taken against a guard ([`guards`]) by explicit override, oldest
    /// first (kept in the session metadata with the rest of the calibration).
    #[serde(default)]
    pub overrides: Vec<CalibrationOverride>,
}

/// A calibration step taken although its condition did not hold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOverride {
    /// "mount" or "tare".
    pub action: String,
    pub leg: Leg,
    /// What did not hold, in words (e.g. "shank not still").
    pub condition: String,
    /// When (ms since the Unix epoch).
    pub taken_ms: f64,
}

/// `recordings/subjects/<subject>.json`: a subject's saved mount references.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SubjectMount {
    pub subject: String,
    pub left: Option<MountReference>,
    pub right: Option<MountReference>,
}

/// Faults the emulator can inject (`POST /api/emulator`). Each is on while true.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct EmulatorFaults {
    /// Random garbage bytes in the byte stream.
    #[serde(default)]
    pub garbage: bool,
    /// Lost frames.
    #[serde(default)]
    pub dropout: bool,
    /// The device disappears (as if unplugged).
    #[serde(default)]
    pub unplug: bool,
    /// Sensor slip: a mean shift of the IMU angle.
    #[serde(default)]
    pub slip: bool,
    /// Lacing preload on the shoe sensors.
    #[serde(default)]
    pub preload: bool,
    /// Foot held off the ground (shoes read near zero, IMU still).
    #[serde(default)]
    pub foot_off_ground: bool,
}

/// `POST /api/emulator` body. Absent fields are left as they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct EmulatorRequest {
    /// "level", "incline" or "stairs".
    #[serde(default)]
    pub condition: Option<String>,
    #[serde(default)]
    pub speed_mph: Option<f64>,
    #[serde(default)]
    pub grade_pct: Option<f64>,
    /// Faults, for every device or only `device`.
    #[serde(default)]
    pub faults: Option<EmulatorFaults>,
    #[serde(default)]
    pub device: Option<DeviceRole>,
}

/// Current time in ms since the Unix epoch as f64 (native only helper).
#[cfg(not(target_arch = "wasm32"))]
pub fn now_ms() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64() * 1000.0)
        .unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn server_msg_round_trips_with_type_tag() {
        let msg = ServerMsg::Frames {
            v: WIRE_VERSION,
            frames: vec![Frame {
                seq: 7,
                ..Default::default()
            }],
            dropped: 2,
        };
        let text = serde_json::to_string(&msg).expect("serialise");
        assert!(text.contains("\"type\":\"frames\""), "{text}");
        let back: ServerMsg = serde_json::from_str(&text).expect("parse");
        assert_eq!(back, msg);
    }
}
