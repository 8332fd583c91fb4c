//! Recording sessions from the live pipeline into session folders (crates/recording).
//!
//! The pipeline offers every frame with [`Recorder::offer`], which never blocks: rows go
//! through a bounded queue ([`RECORDER_QUEUE_FRAMES`]; when it is full the newest frame is not
//! written, its `seq` is missing from the file, which marks the gap, and it counts in
//! `frames_lost`) to a named writer thread that appends them to `samples.csv` (and raw device
//! frames to `frames.bin`) and flushes at least every 0.2 s
//! ([`gaitcast_recording::FLUSH_INTERVAL`]). Websocket clients play no part
//! in this path, and no lock is held across disk work: a start creates the folder (and syncs
//! `session.json`) with the slot marked `Starting`, calibration changes are left in a slot the
//! writer thread picks up, and a stop joins the thread after releasing the lock.
//!
//! A write error fails the session at once: the writer thread stops, marks `session.json`
//! `failed` with the error when the disk still lets it, logs one line and calls the failure
//! hook (the server sends a websocket `error` message). The rows written before stay on disk
//! and download as usual; `GET /api/status` shows `recording_status: "failed"` until the
//! session is stopped or a new one starts.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gaitcast_recording::{
    columns, Cell, DeviceInfo, ImuAxes, LiveSessions, PriorAdaptation, RecordingError, RowBuilder,
    SessionMeta, SessionStatus, SessionWriter,
};
use gaitcast_wire::{DeviceHealth, Frame, Leg, SessionLabels};

use crate::source::{ImuInput, RawFrame};

/// Rows queued for the writer thread (10 s at 100 Hz).
pub const RECORDER_QUEUE_FRAMES: usize = 1000;

/// One frame for the recorder: the wire frame plus what the wire frame does not carry.
pub struct RecordRow {
    pub frame: Arc<Frame>,
    /// Raw IMU axes, `[left, right]`.
    pub imu: [Option<ImuInput>; 2],
    pub raw: Vec<RawFrame>,
    /// Condition recognised by a model library, if one is live.
    pub condition: Option<String>,
}

enum RecMsg {
    Row(Box<RecordRow>),
    /// A user event label, written into the next row's `event` cell.
    Event(String),
    Stop,
}

/// Why a recording request failed.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error("session {0} is already recording; stop it first")]
    AlreadyRecording(String),
    #[error("a session is being started; try again in a moment")]
    Starting,
    #[error("session {0} is not the one recording")]
    NotRecording(String),
    #[error("no space left for a new session in {}: {source}; free some space (or delete old sessions) and start again", path.display())]
    NoSpace {
        path: PathBuf,
        source: RecordingError,
    },
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("could not start the recorder thread: {0}")]
    Thread(std::io::Error),
    #[error("the recorder thread of session {0} panicked; rows up to the last flush are on disk")]
    Panicked(String),
    #[error("no session is recording: start one to record events")]
    Idle,
    #[error("the recorder of session {0} is not keeping up; the event was not recorded")]
    Busy(String),
}

/// Called once when a session fails: `(session id, error message)`.
pub type FailureHook = Arc<dyn Fn(&str, &str) + Send + Sync>;

/// What the writer thread and the handlers share about one session.
#[derive(Default)]
struct Shared {
    written: AtomicU64,
    lost: AtomicU64,
    /// The write error that ended the session, if one did.
    failed: Mutex<Option<String>>,
    /// New calibration for `session.json`, picked up by the writer thread.
    calibration: Mutex<Option<serde_json::Value>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // Every update replaces a whole value, so a poisoned lock is still consistent
    // (gaitcast_wire::sync: logged once, then used).
    gaitcast_wire::sync::lock(m, "recorder")
}

impl Shared {
    fn failure(&self) -> Option<String> {
        lock(&self.failed).clone()
    }
}

struct Active {
    id: String,
    tx: SyncSender<RecMsg>,
    thread: std::thread::JoinHandle<Result<SessionMeta, RecordingError>>,
    shared: Arc<Shared>,
}

enum Slot {
    Idle,
    /// A start is creating the folder (outside the lock).
    Starting,
    Active(Active),
}

/// What `GET /api/status` says about recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderStatus {
    pub id: String,
    pub written: u64,
    pub lost: u64,
    /// The write error that failed the session (status `failed`), if any.
    pub error: Option<String>,
}

/// What a session start needs to know about the server.
pub struct StartContext {
    pub labels: SessionLabels,
    pub devices: Vec<DeviceHealth>,
    pub calibration: serde_json::Value,
    pub model_id: Option<String>,
}

/// How a stop went: the final metadata, or the failure that had ended the session already.
#[derive(Debug)]
pub enum Stopped {
    Complete(Box<SessionMeta>),
    /// The session had failed; its rows up to the failure are on disk.
    Failed {
        id: String,
        error: String,
    },
}

/// The live recorder: at most one session at a time.
pub struct Recorder {
    root: PathBuf,
    /// Forecast horizon of the frames' `predicted_ahead` (ms), stored in session.json.
    horizon_ms: f64,
    live: LiveSessions,
    current: Mutex<Slot>,
    /// Sessions that failed in this process: id -> error (for the listing).
    failed: Arc<Mutex<Vec<(String, String)>>>,
    on_failure: Mutex<Option<FailureHook>>,
}

impl Recorder {
    pub fn new(root: PathBuf, horizon_ms: f64) -> Self {
        Self {
            root,
            horizon_ms,
            live: LiveSessions::new(),
            current: Mutex::new(Slot::Idle),
            failed: Arc::new(Mutex::new(Vec::new())),
            on_failure: Mutex::new(None),
        }
    }

    /// Sets what to do (besides the log line) when a session fails.
    pub fn set_failure_hook(&self, hook: FailureHook) {
        *lock(&self.on_failure) = Some(hook);
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Ids with a live writer (others still marked `recording` on disk are interrupted).
    pub fn live_sessions(&self) -> &LiveSessions {
        &self.live
    }

    /// The error of a session that failed while this server ran, if `id` is one.
    pub fn failure_of(&self, id: &str) -> Option<String> {
        lock(&self.failed)
            .iter()
            .find(|(f, _)| f == id)
            .map(|(_, e)| e.clone())
    }

    /// The recording session, rows written and lost so far, and its failure if it failed.
    pub fn status(&self) -> Option<RecorderStatus> {
        match &*lock(&self.current) {
            Slot::Active(a) => Some(RecorderStatus {
                id: a.id.clone(),
                written: a.shared.written.load(Ordering::Relaxed),
                lost: a.shared.lost.load(Ordering::Relaxed),
                error: a.shared.failure(),
            }),
            Slot::Idle | Slot::Starting => None,
        }
    }

    /// The id being recorded (also a failed one not yet stopped).
    pub fn current_id(&self) -> Option<String> {
        self.status().map(|s| s.id)
    }

    /// Starts a session folder and its writer thread; returns the new id. A failed session
    /// still in the slot is put away first. Nothing is left on disk when the start fails.
    pub fn start(&self, ctx: StartContext, now_ms: f64) -> Result<String, RecorderError> {
        let previous = {
            let mut current = lock(&self.current);
            match &*current {
                Slot::Active(a) if a.shared.failure().is_none() => {
                    return Err(RecorderError::AlreadyRecording(a.id.clone()))
                }
                Slot::Starting => return Err(RecorderError::Starting),
                Slot::Active(_) | Slot::Idle => {}
            }
            match std::mem::replace(&mut *current, Slot::Starting) {
                Slot::Active(failed) => Some(failed),
                Slot::Idle | Slot::Starting => None,
            }
        };
        let started = self.create(ctx, now_ms);
        let mut current = lock(&self.current);
        match started {
            Ok(active) => {
                let id = active.id.clone();
                *current = Slot::Active(active);
                drop(current);
                if let Some(failed) = previous {
                    // Its writer thread ended when the session failed: the join is immediate.
                    // A panic is logged once, by the join, with the thread's name and message.
                    let _logged_if_panicked = gaitcast_wire::sync::join(failed.thread);
                }
                Ok(id)
            }
            Err(e) => {
                // A failed session stays in place (still to be stopped), else nothing.
                *current = previous.map_or(Slot::Idle, Slot::Active);
                Err(e)
            }
        }
    }

    /// Creates the folder and the writer thread (no lock held: this syncs to disk).
    fn create(&self, ctx: StartContext, now_ms: f64) -> Result<Active, RecorderError> {
        let id = self.unique_id(&ctx.labels.subject, now_ms);
        let mut meta = SessionMeta::new(
            &id,
            gaitcast_wire::FRAME_RATE_HZ,
            Leg::BOTH.to_vec(),
            "live",
        );
        meta.labels = ctx.labels;
        meta.calibration = ctx.calibration;
        meta.model_id = ctx.model_id;
        meta.forecast_horizon_ms = Some(self.horizon_ms);
        meta.devices = ctx
            .devices
            .iter()
            .map(|d| DeviceInfo {
                role: d.role,
                port: d.port.clone(),
                firmware: d.firmware.clone(),
            })
            .collect();
        let dir = self.root.join(&id);
        let created = SessionWriter::create(&self.root, meta, live_columns(), Some(&self.live))
            .and_then(|mut w| w.write_mcap_too().map(|()| w));
        let writer = match created {
            Ok(w) => w,
            Err(e) => {
                remove_failed_start(&dir);
                return Err(if is_no_space(&e) {
                    RecorderError::NoSpace {
                        path: self.root.clone(),
                        source: e,
                    }
                } else {
                    RecorderError::Recording(e)
                });
            }
        };
        let builder = RowBuilder::new(self.horizon_ms, gaitcast_wire::FRAME_RATE_HZ);
        let (tx, rx) = std::sync::mpsc::sync_channel(RECORDER_QUEUE_FRAMES);
        let shared = Arc::new(Shared::default());
        let on_fail = OnFail {
            shared: Arc::clone(&shared),
            failed: Arc::clone(&self.failed),
            hook: lock(&self.on_failure).clone(),
        };
        let spawned = std::thread::Builder::new()
            .name(format!("gaitcast-recorder {id}"))
            .spawn(move || write_loop(writer, builder, &rx, &on_fail));
        let thread = match spawned {
            Ok(t) => t,
            Err(e) => {
                // The writer went with the closure; its drop left the folder `recording`.
                remove_failed_start(&dir);
                return Err(RecorderError::Thread(e));
            }
        };
        Ok(Active {
            id,
            tx,
            thread,
            shared,
        })
    }

    /// Offers a frame to the recording session, if any. Never blocks (the lock is only held
    /// for a `try_send`).
    pub fn offer(&self, row: RecordRow) {
        let current = lock(&self.current);
        let Slot::Active(active) = &*current else {
            return;
        };
        match active.tx.try_send(RecMsg::Row(Box::new(row))) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                active.shared.lost.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Whether a session is recording (cheap check for the pipeline).
    pub fn is_recording(&self) -> bool {
        matches!(&*lock(&self.current), Slot::Active(a) if lock(&a.shared.failed).is_none())
    }

    /// Stores new calibration in the recording session's metadata (the writer thread rewrites
    /// `session.json` within 0.2 s). Never blocks.
    pub fn set_calibration(&self, calibration: serde_json::Value) {
        if let Slot::Active(active) = &*lock(&self.current) {
            *lock(&active.shared.calibration) = Some(calibration);
        }
    }

    /// Records a user event into the session being recorded (the `event` cell of the next
    /// row the writer writes, and an `/events` message in session.mcap). Returns the
    /// session id. Never blocks.
    pub fn mark_event(&self, label: &str) -> Result<String, RecorderError> {
        let current = lock(&self.current);
        let active = match &*current {
            Slot::Active(a) if a.shared.failure().is_none() => a,
            _ => return Err(RecorderError::Idle),
        };
        let label = if label.trim().is_empty() {
            "mark".to_string()
        } else {
            label.trim().to_string()
        };
        active
            .tx
            .try_send(RecMsg::Event(label))
            .map_err(|_| RecorderError::Busy(active.id.clone()))?;
        Ok(active.id.clone())
    }

    /// Stops session `id`: drains its queue, flushes, marks it complete; or, when it had
    /// failed, puts it away and says so.
    pub fn stop(&self, id: &str) -> Result<Stopped, RecorderError> {
        let active = {
            let mut current = lock(&self.current);
            match &*current {
                Slot::Active(a) if a.id == id => {
                    match std::mem::replace(&mut *current, Slot::Idle) {
                        Slot::Active(a) => Some(a),
                        _ => None,
                    }
                }
                _ => None,
            }
        };
        let Some(active) = active else {
            return Err(RecorderError::NotRecording(id.to_string()));
        };
        // The queue may be full: a blocking send here is fine (no lock held, the writer
        // drains it), and it fails at once when the writer has ended.
        let _thread_may_have_ended = active.tx.send(RecMsg::Stop);
        let joined = active
            .thread
            .join()
            .map_err(|_| RecorderError::Panicked(active.id.clone()))?;
        match joined {
            Ok(meta) => Ok(Stopped::Complete(Box::new(meta))),
            Err(_) => Ok(Stopped::Failed {
                id: active.id.clone(),
                error: active
                    .shared
                    .failure()
                    .unwrap_or_else(|| "the session failed".into()),
            }),
        }
    }

    /// Stops whatever is recording (server shutdown).
    pub fn stop_any(&self) -> Option<Result<Stopped, RecorderError>> {
        let id = self.current_id()?;
        Some(self.stop(&id))
    }

    fn unique_id(&self, subject: &str, now_ms: f64) -> String {
        let stamp = utc_stamp(now_ms);
        let subject = crate::ids::sanitize_fragment(subject, 40);
        let base = if subject.is_empty() {
            stamp
        } else {
            format!("{stamp}_{subject}")
        };
        let mut id = base.clone();
        let mut n = 1;
        while self.root.join(&id).exists() {
            n += 1;
            id = format!("{base}-{n}");
        }
        id
    }
}

/// Removes the folder of a session whose start failed (its id was new, so it is ours).
fn remove_failed_start(dir: &Path) {
    if dir.is_dir() {
        if let Err(e) = std::fs::remove_dir_all(dir) {
            tracing::warn!(dir = %dir.display(), error = %e, "could not remove the folder of a session that failed to start");
        }
    }
}

/// ENOSPC or EDQUOT anywhere in the error.
pub fn is_no_space(e: &RecordingError) -> bool {
    e.io_error()
        .is_some_and(|source| matches!(source.raw_os_error(), Some(28 | 122)))
}

/// What the writer thread does when a write fails.
struct OnFail {
    shared: Arc<Shared>,
    failed: Arc<Mutex<Vec<(String, String)>>>,
    hook: Option<FailureHook>,
}

impl OnFail {
    /// Records the failure, marks `session.json` failed (if the disk lets it), logs one line.
    fn fail(&self, writer: &SessionWriter, error: &RecordingError) {
        let id = writer.id().to_string();
        let message = if is_no_space(error) {
            format!("the disk is full: {error}")
        } else {
            error.to_string()
        };
        *lock(&self.shared.failed) = Some(message.clone());
        lock(&self.failed).push((id.clone(), message.clone()));
        let mut meta = writer.meta().clone();
        meta.status = SessionStatus::Failed;
        meta.error = Some(message.clone());
        meta.stopped_ms = Some(gaitcast_wire::now_ms().max(meta.started_ms));
        let marked = gaitcast_recording::meta::write_meta_atomic(writer.dir(), &meta);
        tracing::error!(
            session = %id,
            error = %message,
            rows_kept = self.shared.written.load(Ordering::Relaxed),
            session_json_marked = marked.is_ok(),
            "recording failed: the session stopped; its rows up to the failure are kept"
        );
        if let Some(hook) = &self.hook {
            hook(&id, &message);
        }
    }
}

fn write_loop(
    mut writer: SessionWriter,
    mut builder: RowBuilder,
    rx: &Receiver<RecMsg>,
    on_fail: &OnFail,
) -> Result<SessionMeta, RecordingError> {
    match write_rows(&mut writer, &mut builder, rx, &on_fail.shared) {
        Ok(()) => writer.finish().inspect_err(|e| on_fail.fail_finished(e)),
        Err(e) => {
            on_fail.fail(&writer, &e);
            Err(e)
        }
    }
}

impl OnFail {
    /// `finish` failed (the last flush or sync): the writer is gone, so only report.
    fn fail_finished(&self, error: &RecordingError) {
        let message = error.to_string();
        *lock(&self.shared.failed) = Some(message.clone());
        tracing::error!(error = %message, "recording could not be finished; rows up to the last flush are kept");
    }
}

/// Writes rows until a stop (Ok) or the first write error.
fn write_rows(
    writer: &mut SessionWriter,
    builder: &mut RowBuilder,
    rx: &Receiver<RecMsg>,
    shared: &Shared,
) -> Result<(), RecordingError> {
    let started_ms = writer.meta().started_ms;
    let mut values = Vec::with_capacity(writer.columns().len());
    let mut events: Vec<String> = Vec::new();
    let mut adaptation = AdaptationRecord::default();
    loop {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(RecMsg::Row(row)) => {
                adaptation.observe(&row.frame);
                row_values(builder, &row, started_ms, &mut values);
                let event = events.join("; ");
                events.clear();
                let mut cells: Vec<Cell<'_>> = values.iter().map(|v| Cell::from(*v)).collect();
                cells.push(row.condition.as_deref().map_or(Cell::Gap, Cell::Text));
                cells.push(Cell::Text(&event));
                writer.append_row(&cells)?;
                for raw in &row.raw {
                    writer.append_raw_frame(raw.host_time_us, raw.role, &raw.bytes)?;
                }
                shared.written.fetch_add(1, Ordering::Relaxed);
            }
            Ok(RecMsg::Event(label)) => events.push(label),
            Ok(RecMsg::Stop) | Err(RecvTimeoutError::Disconnected) => {
                return adaptation.write(writer, true);
            }
            Err(RecvTimeoutError::Timeout) => {}
        }
        let calibration = lock(&shared.calibration).take();
        if let Some(cal) = calibration {
            writer.update_meta(|m| m.calibration = cal)?;
        }
        adaptation.write(writer, false)?;
        writer.flush_if_due()?;
    }
}

/// Rows between two rewrites of `session.json` for a changed prior adaptation (1 s): the
/// count changes once per step per leg, and each rewrite syncs the file.
const ADAPTATION_META_EVERY_ROWS: u64 = 100;

/// The session's [`PriorAdaptation`] as the rows arrive, written into `session.json` at most
/// every [`ADAPTATION_META_EVERY_ROWS`] rows and at the stop.
#[derive(Default)]
struct AdaptationRecord {
    record: Option<PriorAdaptation>,
    changed: bool,
    rows_since_write: u64,
}

impl AdaptationRecord {
    fn observe(&mut self, frame: &Frame) {
        self.rows_since_write += 1;
        let steps = [
            frame.left.prior_steps_learned,
            frame.right.prior_steps_learned,
        ];
        if steps.iter().all(Option::is_none) {
            return;
        }
        self.changed |= self.record.get_or_insert_default().observe(steps);
    }

    /// Rewrites `session.json` when the record changed and it is due (or `now`).
    fn write(&mut self, writer: &mut SessionWriter, now: bool) -> Result<(), RecordingError> {
        if !self.changed || !(now || self.rows_since_write >= ADAPTATION_META_EVERY_ROWS) {
            return Ok(());
        }
        let record = self.record;
        writer.update_meta(|m| m.prior_adaptation = record)?;
        self.changed = false;
        self.rows_since_write = 0;
        Ok(())
    }
}

/// The samples columns of a live session (`gaitcast_wire::channels::live_columns`): `t_s`,
/// `seq`, both legs' channels, `condition`, `event`.
pub fn live_columns() -> Vec<String> {
    columns::live_both_legs()
}

/// The numeric cells of one samples row (all columns but the trailing `condition` and
/// `event`).
pub fn row_values(
    builder: &mut RowBuilder,
    row: &RecordRow,
    started_ms: f64,
    out: &mut Vec<Option<f64>>,
) {
    let axes = |imu: Option<ImuInput>| {
        imu.map(|m| ImuAxes {
            gyro_dps: m.gyro_dps,
            acc_ms2: m.acc_ms2,
        })
    };
    builder.fill(
        &row.frame,
        [axes(row.imu[0]), axes(row.imu[1])],
        started_ms,
        out,
    );
}

/// `YYYY-MM-DDTHH-MM-SS` (UTC) for session ids.
pub fn utc_stamp(ms: f64) -> String {
    let secs = (ms / 1000.0).floor().max(0.0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}-{:02}-{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_wire::Estimate;

    #[test]
    fn utc_stamps_match_known_dates() {
        assert_eq!(utc_stamp(0.0), "1970-01-01T00-00-00");
        // 2026-12-14T18:30:05Z = 1797273005 s
        assert_eq!(utc_stamp(1_797_273_005_000.0), "2026-12-14T18-30-05");
        // 2024-02-29T23:59:59Z = 1709251199 s (leap day)
        assert_eq!(utc_stamp(1_709_251_199_000.0), "2024-02-29T23-59-59");
    }

    #[test]
    fn row_layout_matches_the_column_list() {
        let mut frame = Frame {
            seq: 42,
            t_ms: 2500.0,
            ..Default::default()
        };
        frame.right.force_counts[1] = Some(7.0);
        frame.left.phase = Some(0.25);
        frame.right.predicted_ahead[3] = Some(Estimate { mean: 9.0, sd: 2.0 });
        let imu = ImuInput {
            acc_ms2: [0.0, 9.81, 0.0],
            ..Default::default()
        };
        let row = RecordRow {
            frame: Arc::new(frame),
            imu: [None, Some(imu)],
            raw: Vec::new(),
            condition: None,
        };
        let mut values = Vec::new();
        let mut builder = RowBuilder::new(100.0, 100.0);
        row_values(&mut builder, &row, 500.0, &mut values);
        let names = columns::live_both_legs();
        assert_eq!(values.len(), names.len() - 2, "condition and event follow");
        let at = |name: &str| values[names.iter().position(|n| n == name).expect(name)];
        assert_eq!(at("t_s"), Some(2.0));
        assert_eq!(at("seq"), Some(42.0));
        assert_eq!(at("right_toe_counts"), Some(7.0));
        assert_eq!(at("left_phase"), Some(0.25));
        assert_eq!(at("right_met_outer_ahead_counts"), Some(9.0));
        assert_eq!(at("right_met_outer_ahead_sd_counts"), Some(2.0));
        assert_eq!(at("right_acc_y_ms2"), Some(9.81));
        assert_eq!(at("right_heel_strike"), Some(0.0));
        assert_eq!(at("left_acc_y_ms2"), None, "no IMU = gap, never invented");
    }
}
