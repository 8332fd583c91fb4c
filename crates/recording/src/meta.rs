//! `session.json`: the metadata of one session folder, and ids that are safe to use as folder
//! names.

use std::collections::HashSet;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use gaitcast_wire::{DeviceRole, Leg, SessionLabels};
use serde::{Deserialize, Serialize};

use crate::error::{io_at, RecordingError, Result};

/// Version of the session folder format this build writes and the newest it reads.
/// 1: samples named `{leg}_shank_angle_deg`, `{leg}_shank_sag_gyro_dps` (and a duplicate
/// `{leg}_gyro_x_dps`); read as version 2 names. 2: the channel vocabulary of
/// `gaitcast_wire::channels`, the aligned forecast, events, `forecast_horizon_ms`.
pub const FORMAT_VERSION: u32 = 2;

/// File names inside a session folder.
pub const META_FILE: &str = "session.json";
pub const SAMPLES_FILE: &str = "samples.csv";
pub const FRAMES_FILE: &str = "frames.bin";

/// Longest id accepted (characters).
pub const MAX_ID_LEN: usize = 128;

/// Lifecycle of a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SessionStatus {
    /// A live writer owns it (or owned it, if the process died: then readers report
    /// [`SessionStatus::Interrupted`]).
    Recording,
    /// Stopped cleanly; `stopped_ms` is set.
    Complete,
    /// Was recording when its writer went away without finishing (crash, kill, power cut).
    Interrupted,
    /// A write failed (disk full, I/O error): the writer stopped at once; `error` says why.
    /// Rows before the failure are readable.
    Failed,
}

impl SessionStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            SessionStatus::Recording => "recording",
            SessionStatus::Complete => "complete",
            SessionStatus::Interrupted => "interrupted",
            SessionStatus::Failed => "failed",
        }
    }
}

/// One device that fed the session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviceInfo {
    pub role: DeviceRole,
    /// Serial port path, or `emulator:<role>`.
    pub port: String,
    #[serde(default)]
    pub firmware: Option<String>,
}

/// How far the live weight prior had adapted (`gaitcast serve --adapt`) over a session's rows:
/// the leg's `LegFrame::prior_steps_learned` on the first and on the last row written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PriorStepsLearned {
    pub first_row: u32,
    pub last_row: u32,
}

/// The live prior adaptation of both legs in a session; a leg is `None` when its prior did not
/// adapt on any row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct PriorAdaptation {
    #[serde(default)]
    pub left: Option<PriorStepsLearned>,
    #[serde(default)]
    pub right: Option<PriorStepsLearned>,
}

impl PriorAdaptation {
    /// Takes in one row's steps learned per leg (`[left, right]`); returns whether that
    /// changed the record.
    pub fn observe(&mut self, steps: [Option<u32>; 2]) -> bool {
        let mut changed = false;
        for (slot, now) in [&mut self.left, &mut self.right].into_iter().zip(steps) {
            let Some(now) = now else { continue };
            match slot {
                Some(s) if s.last_row == now => {}
                Some(s) => {
                    s.last_row = now;
                    changed = true;
                }
                None => {
                    *slot = Some(PriorStepsLearned {
                        first_row: now,
                        last_row: now,
                    });
                    changed = true;
                }
            }
        }
        changed
    }
}

/// Contents of `session.json` (docs/recording-format.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionMeta {
    pub format_version: u32,
    pub id: String,
    #[serde(default)]
    pub labels: SessionLabels,
    pub sample_rate_hz: f64,
    pub legs: Vec<Leg>,
    #[serde(default)]
    pub devices: Vec<DeviceInfo>,
    /// Tare offsets and mount references, as the live pipeline stores them (free-form JSON).
    #[serde(default)]
    pub calibration: serde_json::Value,
    #[serde(default)]
    pub model_id: Option<String>,
    /// Horizon of the `{leg}_{sensor}_ahead_*` forecasts (ms): made at a row for `t_s` +
    /// this; the `_ahead_aligned_*` columns hold the forecast made this long before the row.
    /// `None` for sessions without forecasts (simulated, imported, format 1).
    #[serde(default)]
    pub forecast_horizon_ms: Option<f64>,
    /// The live prior adaptation over the rows (`gaitcast serve --adapt`); absent for a
    /// session recorded without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior_adaptation: Option<PriorAdaptation>,
    #[serde(default)]
    pub software_version: String,
    /// `live`, `simulate` or `import:<file>`.
    #[serde(default)]
    pub source: String,
    /// Session start, ms since the Unix epoch.
    pub started_ms: f64,
    #[serde(default)]
    pub stopped_ms: Option<f64>,
    pub status: SessionStatus,
    /// Rows in samples.csv, stored when the session is finished (so listing need not read
    /// the file); `None` for sessions still recording, interrupted, or written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<u64>,
    /// Why the session failed (status `failed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl SessionMeta {
    /// Metadata for a new session starting now, status `recording`.
    pub fn new(
        id: impl Into<String>,
        sample_rate_hz: f64,
        legs: Vec<Leg>,
        source: impl Into<String>,
    ) -> Self {
        SessionMeta {
            format_version: FORMAT_VERSION,
            id: id.into(),
            labels: SessionLabels::default(),
            sample_rate_hz,
            legs,
            devices: Vec::new(),
            calibration: serde_json::Value::Null,
            model_id: None,
            forecast_horizon_ms: None,
            prior_adaptation: None,
            software_version: env!("CARGO_PKG_VERSION").to_string(),
            source: source.into(),
            started_ms: gaitcast_wire::now_ms(),
            stopped_ms: None,
            status: SessionStatus::Recording,
            frames: None,
            error: None,
        }
    }
}

/// Check that `id` can name a session folder and nothing else: 1-128 characters of
/// `[A-Za-z0-9_.-]`, starting with a letter or digit (so no `..`, no separators, no absolute
/// paths, no hidden files).
pub fn validate_id(id: &str) -> Result<()> {
    let bad = |reason| {
        Err(RecordingError::InvalidId {
            id: id.to_string(),
            reason,
        })
    };
    if id.is_empty() {
        return bad("it is empty");
    }
    if id.chars().count() > MAX_ID_LEN {
        return bad("it is longer than 128 characters");
    }
    if id.contains('/') || id.contains('\\') {
        return bad("it contains a path separator");
    }
    if id.contains("..") {
        return bad("it contains `..`");
    }
    let first = id.chars().next().unwrap_or('.');
    if !first.is_ascii_alphanumeric() {
        return bad("it must start with a letter or digit");
    }
    if !id
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))
    {
        return bad("only letters, digits, `_`, `.` and `-` are allowed");
    }
    Ok(())
}

/// The folder of session `id` under `root`, after validating the id.
pub fn session_dir(root: &Path, id: &str) -> Result<PathBuf> {
    validate_id(id)?;
    Ok(root.join(id))
}

/// Turn an arbitrary name (e.g. a file stem) into a valid id by replacing forbidden characters
/// with `_`. Returns an error only if nothing usable is left.
pub fn sanitize_id(name: &str) -> Result<String> {
    let mut out: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .take(MAX_ID_LEN)
        .collect();
    while out.starts_with(['_', '-']) {
        out.remove(0);
    }
    validate_id(&out).map(|_| out)
}

/// Read and check `session.json` in `dir` (status as stored, not resolved).
pub fn read_meta(dir: &Path) -> Result<SessionMeta> {
    let path = dir.join(META_FILE);
    let text = fs::read_to_string(&path).map_err(io_at(&path))?;
    // Check the version before the full schema so a future file says so.
    let raw: serde_json::Value =
        serde_json::from_str(&text).map_err(|source| RecordingError::Meta {
            path: path.clone(),
            source,
        })?;
    if let Some(found) = raw.get("format_version").and_then(|v| v.as_u64()) {
        if found > u64::from(FORMAT_VERSION) {
            return Err(RecordingError::FutureVersion {
                path,
                found: u32::try_from(found).unwrap_or(u32::MAX),
                supported: FORMAT_VERSION,
            });
        }
    }
    serde_json::from_value(raw).map_err(|source| RecordingError::Meta { path, source })
}

/// Write `session.json` atomically: a temporary file in the same folder, synced, then renamed
/// over the old one, so a reader sees either the old or the new metadata, never half.
pub fn write_meta_atomic(dir: &Path, meta: &SessionMeta) -> Result<()> {
    let path = dir.join(META_FILE);
    let tmp = dir.join(".session.json.tmp");
    let text = serde_json::to_vec_pretty(meta).map_err(|source| RecordingError::Meta {
        path: path.clone(),
        source,
    })?;
    let mut f = fs::File::create(&tmp).map_err(io_at(&tmp))?;
    f.write_all(&text).map_err(io_at(&tmp))?;
    f.write_all(b"\n").map_err(io_at(&tmp))?;
    f.sync_all().map_err(io_at(&tmp))?;
    drop(f);
    fs::rename(&tmp, &path).map_err(io_at(&path))?;
    Ok(())
}

/// Ids of the sessions a live writer in this process owns. The server keeps one and passes it
/// to [`crate::SessionWriter::create`] and to the readers, so that a session still marked
/// `recording` on disk but not in this set is reported as interrupted.
#[derive(Debug, Clone, Default)]
pub struct LiveSessions(Arc<Mutex<HashSet<String>>>);

impl LiveSessions {
    pub fn new() -> Self {
        Self::default()
    }
    fn lock(&self) -> std::sync::MutexGuard<'_, HashSet<String>> {
        // A panic while holding this lock cannot leave the set inconsistent (single ops).
        gaitcast_wire::sync::lock(&self.0, "live sessions")
    }
    pub fn contains(&self, id: &str) -> bool {
        self.lock().contains(id)
    }
    pub(crate) fn insert(&self, id: &str) {
        self.lock().insert(id.to_string());
    }
    pub(crate) fn remove(&self, id: &str) {
        self.lock().remove(id);
    }
    /// The live ids, sorted.
    pub fn ids(&self) -> Vec<String> {
        let mut v: Vec<String> = self.lock().iter().cloned().collect();
        v.sort();
        v
    }
}

/// The status a reader reports: `recording` on disk without a live writer is `interrupted`.
pub fn resolve_status(meta: &SessionMeta, live: Option<&LiveSessions>) -> SessionStatus {
    match meta.status {
        SessionStatus::Recording if !live.is_some_and(|l| l.contains(&meta.id)) => {
            SessionStatus::Interrupted
        }
        s => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_that_could_escape_the_root_are_rejected() {
        for bad in [
            "", "..", "../x", "a/b", "a\\b", "/etc", ".hidden", "a..b", "-x", "a b", "x\0", "é",
        ] {
            assert!(validate_id(bad).is_err(), "{bad:?} accepted");
        }
        let long = "a".repeat(129);
        assert!(validate_id(&long).is_err());
        for good in [
            "a",
            "2026-12-14T18-30-00_s01",
            "Marzia__1_R",
            "x.y-z",
            &"b".repeat(128),
        ] {
            assert!(validate_id(good).is_ok(), "{good:?} rejected");
        }
    }

    #[test]
    fn session_dir_stays_under_root() {
        let root = Path::new("/data/recordings");
        assert_eq!(session_dir(root, "s1").ok(), Some(root.join("s1")));
        assert!(session_dir(root, "../../etc/passwd").is_err());
    }

    #[test]
    fn sanitize_makes_valid_ids() {
        assert_eq!(
            sanitize_id("Young 2018/05.18").ok().as_deref(),
            Some("Young_2018_05_18")
        );
        assert!(sanitize_id("///").is_err());
    }

    #[test]
    fn future_version_is_a_clear_error() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut meta = SessionMeta::new("s", 100.0, vec![Leg::Left], "test");
        meta.format_version = FORMAT_VERSION + 1;
        write_meta_atomic(dir.path(), &meta).expect("write");
        let err = read_meta(dir.path()).expect_err("must refuse");
        assert!(
            matches!(err, RecordingError::FutureVersion { found, .. } if found == FORMAT_VERSION + 1),
            "{err}"
        );
        assert!(err.to_string().contains("session.json"), "{err}");
    }

    #[test]
    fn prior_adaptation_keeps_the_first_and_the_last_count_and_is_absent_without() {
        let mut rec = PriorAdaptation::default();
        assert!(!rec.observe([None, None]));
        assert!(rec.observe([Some(3), None]));
        assert!(!rec.observe([Some(3), None]), "no change");
        assert!(rec.observe([Some(5), Some(0)]));
        let steps = |first_row, last_row| {
            Some(PriorStepsLearned {
                first_row,
                last_row,
            })
        };
        assert_eq!((rec.left, rec.right), (steps(3, 5), steps(0, 0)));
        let mut meta = SessionMeta::new("s", 100.0, vec![Leg::Left], "test");
        let plain = serde_json::to_string(&meta).expect("json");
        assert!(!plain.contains("prior_adaptation"), "{plain}");
        meta.prior_adaptation = Some(rec);
        let text = serde_json::to_string(&meta).expect("json");
        assert!(
            text.contains(r#""prior_adaptation":{"left":{"first_row":3,"last_row":5},"right":{"first_row":0,"last_row":0}}"#),
            "{text}"
        );
        let back: SessionMeta = serde_json::from_str(&text).expect("parse");
        assert_eq!(back.prior_adaptation, Some(rec));
    }

    #[test]
    fn status_without_live_writer_is_interrupted() {
        let meta = SessionMeta::new("s", 100.0, vec![Leg::Left], "test");
        let live = LiveSessions::new();
        assert_eq!(
            resolve_status(&meta, Some(&live)),
            SessionStatus::Interrupted
        );
        assert_eq!(resolve_status(&meta, None), SessionStatus::Interrupted);
        live.insert("s");
        assert_eq!(resolve_status(&meta, Some(&live)), SessionStatus::Recording);
    }
}
