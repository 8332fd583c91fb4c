//! Recording sessions from the live pipeline into session folders (crates/recording).
//!
//! The pipeline offers every frame with [`Recorder::offer`], which never blocks: rows go
//! through a bounded queue to a named writer thread that appends them to `samples.csv`
//! (and raw device frames to `frames.bin`) and flushes at least every 0.5 s. If the disk is
//! so slow that the queue fills, frames are not written (their `seq` numbers are missing
//! from the file, which marks the gap) and counted in `frames_lost`. Websocket clients play
//! no part in this path.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gaitcast_recording::{columns, Cell, DeviceInfo, LiveSessions, SessionMeta, SessionWriter};
use gaitcast_wire::{DeviceHealth, Frame, Leg, LegFrame, SessionLabels};

use crate::source::{ImuInput, RawDeviceFrame};

/// Rows queued for the writer thread (10 s at 100 Hz).
pub const RECORDER_QUEUE_FRAMES: usize = 1000;

/// One frame for the recorder: the wire frame plus what the wire frame does not carry.
pub struct RecordRow {
    pub frame: Arc<Frame>,
    /// Raw IMU axes, `[left, right]`.
    pub imu: [Option<ImuInput>; 2],
    pub raw: Vec<RawDeviceFrame>,
    /// Condition recognised by a model library, if one is live.
    pub condition: Option<String>,
}

enum RecMsg {
    Row(Box<RecordRow>),
    Calibration(serde_json::Value),
    Stop,
}

/// Why a recording request failed.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error("session {0} is already recording; stop it first")]
    AlreadyRecording(String),
    #[error("session {0} is not the one recording")]
    NotRecording(String),
    #[error(transparent)]
    Recording(#[from] gaitcast_recording::RecordingError),
    #[error("could not start the recorder thread: {0}")]
    Thread(std::io::Error),
    #[error("the recorder thread of session {0} panicked; rows up to the last flush are on disk")]
    Panicked(String),
}

struct Active {
    id: String,
    tx: SyncSender<RecMsg>,
    thread: std::thread::JoinHandle<Result<SessionMeta, gaitcast_recording::RecordingError>>,
    written: Arc<AtomicU64>,
    lost: Arc<AtomicU64>,
}

/// What a session start needs to know about the server.
pub struct StartContext {
    pub labels: SessionLabels,
    pub devices: Vec<DeviceHealth>,
    pub calibration: serde_json::Value,
    pub model_id: Option<String>,
}

/// The live recorder: at most one session at a time.
pub struct Recorder {
    root: PathBuf,
    live: LiveSessions,
    current: Mutex<Option<Active>>,
}

impl Recorder {
    pub fn new(root: PathBuf) -> Self {
        Self {
            root,
            live: LiveSessions::new(),
            current: Mutex::new(None),
        }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Ids with a live writer (others still marked `recording` on disk are interrupted).
    pub fn live_sessions(&self) -> &LiveSessions {
        &self.live
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<Active>> {
        // Every update replaces the whole Option, so a poisoned lock is still consistent.
        self.current
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The recording session id and rows written so far.
    pub fn status(&self) -> Option<(String, u64, u64)> {
        self.lock().as_ref().map(|a| {
            (
                a.id.clone(),
                a.written.load(Ordering::Relaxed),
                a.lost.load(Ordering::Relaxed),
            )
        })
    }

    /// Starts a session folder and its writer thread; returns the new id.
    pub fn start(&self, ctx: StartContext, now_ms: f64) -> Result<String, RecorderError> {
        let mut current = self.lock();
        if let Some(active) = current.as_ref() {
            return Err(RecorderError::AlreadyRecording(active.id.clone()));
        }
        let id = self.unique_id(&ctx.labels.subject, now_ms);
        let mut meta = SessionMeta::new(&id, 100.0, Leg::BOTH.to_vec(), "live");
        meta.labels = ctx.labels;
        meta.calibration = ctx.calibration;
        meta.model_id = ctx.model_id;
        meta.devices = ctx
            .devices
            .iter()
            .map(|d| DeviceInfo {
                role: d.role,
                port: d.port.clone(),
                firmware: d.firmware.clone(),
            })
            .collect();
        let writer = SessionWriter::create(&self.root, meta, live_columns(), Some(&self.live))?;
        let (tx, rx) = std::sync::mpsc::sync_channel(RECORDER_QUEUE_FRAMES);
        let written = Arc::new(AtomicU64::new(0));
        let thread_written = Arc::clone(&written);
        let thread = std::thread::Builder::new()
            .name("gaitcast-recorder".into())
            .spawn(move || write_loop(writer, &rx, &thread_written))
            .map_err(RecorderError::Thread)?;
        *current = Some(Active {
            id: id.clone(),
            tx,
            thread,
            written,
            lost: Arc::new(AtomicU64::new(0)),
        });
        Ok(id)
    }

    /// Offers a frame to the recording session, if any. Never blocks.
    pub fn offer(&self, row: RecordRow) {
        let current = self.lock();
        let Some(active) = current.as_ref() else {
            return;
        };
        match active.tx.try_send(RecMsg::Row(Box::new(row))) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                active.lost.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Whether a session is recording (cheap check for the pipeline).
    pub fn is_recording(&self) -> bool {
        self.lock().is_some()
    }

    /// Stores new calibration in the recording session's metadata.
    pub fn set_calibration(&self, calibration: serde_json::Value) {
        if let Some(active) = self.lock().as_ref() {
            // Blocking send: calibration is rare and must not be lost.
            let _ended = active.tx.send(RecMsg::Calibration(calibration));
        }
    }

    /// Stops session `id`: drains its queue, flushes, marks it complete.
    pub fn stop(&self, id: &str) -> Result<SessionMeta, RecorderError> {
        let active = {
            let mut current = self.lock();
            match current.as_ref() {
                Some(a) if a.id == id => current.take(),
                _ => None,
            }
        };
        let Some(active) = active else {
            return Err(RecorderError::NotRecording(id.to_string()));
        };
        let _thread_may_have_ended = active.tx.send(RecMsg::Stop);
        let meta = active
            .thread
            .join()
            .map_err(|_| RecorderError::Panicked(active.id.clone()))??;
        Ok(meta)
    }

    /// Stops whatever is recording (server shutdown).
    pub fn stop_any(&self) -> Option<Result<SessionMeta, RecorderError>> {
        let id = self.lock().as_ref().map(|a| a.id.clone())?;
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

fn write_loop(
    mut writer: SessionWriter,
    rx: &Receiver<RecMsg>,
    written: &AtomicU64,
) -> Result<SessionMeta, gaitcast_recording::RecordingError> {
    let started_ms = writer.meta().started_ms;
    let mut values = Vec::with_capacity(writer.columns().len());
    loop {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(RecMsg::Row(row)) => {
                row_values(&row, started_ms, &mut values);
                let mut cells: Vec<Cell<'_>> = values.iter().map(|v| Cell::from(*v)).collect();
                cells.push(row.condition.as_deref().map_or(Cell::Gap, Cell::Text));
                writer.append_row(&cells)?;
                for raw in &row.raw {
                    writer.append_raw_frame(raw.host_time_us, raw.role, &raw.bytes)?;
                }
                written.fetch_add(1, Ordering::Relaxed);
            }
            Ok(RecMsg::Calibration(cal)) => writer.update_meta(|m| m.calibration = cal)?,
            Ok(RecMsg::Stop) | Err(RecvTimeoutError::Disconnected) => return writer.finish(),
            Err(RecvTimeoutError::Timeout) => {}
        }
        writer.flush_if_due()?;
    }
}

/// The samples columns of a live session: `columns::live_both_legs()` then `condition`.
pub fn live_columns() -> Vec<String> {
    let mut c = columns::live_both_legs();
    c.push("condition".into());
    c
}

/// One samples row in the order of `columns::live_both_legs()` (the `condition` cell follows).
pub fn row_values(row: &RecordRow, started_ms: f64, out: &mut Vec<Option<f64>>) {
    out.clear();
    out.push(Some((row.frame.t_ms - started_ms) / 1000.0));
    out.push(Some(row.frame.seq as f64));
    for (leg, imu) in [
        (&row.frame.left, row.imu[0]),
        (&row.frame.right, row.imu[1]),
    ] {
        push_leg(leg, imu.as_ref(), out);
    }
}

fn push_leg(leg: &LegFrame, imu: Option<&ImuInput>, out: &mut Vec<Option<f64>>) {
    // measured: angle, sagittal gyro, tilt, gyro xyz, acc xyz, four tared forces
    out.extend([leg.tibia_angle_deg, leg.tibia_vel_dps, leg.tilt_frontal_deg]);
    out.extend((0..3).map(|i| imu.map(|m| m.gyro_dps[i])));
    out.extend((0..3).map(|i| imu.map(|m| m.acc_ms2[i])));
    out.extend(leg.force_counts);
    // live extras: four raw forces, phase, then per sensor pred, pred_sd, ahead, ahead_sd
    out.extend(leg.force_raw_counts);
    out.push(leg.phase);
    for (now, ahead) in leg.predicted_now.iter().zip(&leg.predicted_ahead) {
        out.extend([
            now.map(|e| e.mean),
            now.map(|e| e.sd),
            ahead.map(|e| e.mean),
            ahead.map(|e| e.sd),
        ]);
    }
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
        row_values(&row, 500.0, &mut values);
        let names = columns::live_both_legs();
        assert_eq!(values.len(), names.len());
        let at = |name: &str| values[names.iter().position(|n| n == name).expect(name)];
        assert_eq!(at("t_s"), Some(2.0));
        assert_eq!(at("seq"), Some(42.0));
        assert_eq!(at("right_toe_counts"), Some(7.0));
        assert_eq!(at("left_phase"), Some(0.25));
        assert_eq!(at("right_met_outer_ahead_counts"), Some(9.0));
        assert_eq!(at("right_met_outer_ahead_sd_counts"), Some(2.0));
        assert_eq!(at("right_acc_y_ms2"), Some(9.81));
        assert_eq!(at("left_acc_y_ms2"), None, "no IMU = gap, never invented");
    }
}
