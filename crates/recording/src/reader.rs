//! Reading a session folder back: metadata, samples (validated), raw frames, and the
//! conversion of one leg to a [`gaitcast_method::Trial`].

use std::fs;
use std::path::{Path, PathBuf};

use gaitcast_method::{Channel, Trial};
use gaitcast_wire::{Leg, SessionSummary, SHOE_SENSORS};

use crate::error::{io_at, RecordingError, Result};
use crate::meta::{
    read_meta, resolve_status, validate_id, LiveSessions, SessionMeta, SessionStatus, FRAMES_FILE,
    META_FILE, SAMPLES_FILE,
};

/// Unit suffixes of numeric columns (docs/recording-format.md). Columns with other names are
/// kept as text and never rejected.
const NUMERIC_SUFFIXES: [&str; 10] = [
    "_deg", "_dps", "_ms2", "_counts", "_s", "_hz", "_ms", "_us", "_mph", "_pct",
];

/// Whether a samples column holds numbers (by its name).
pub fn is_numeric_column(name: &str) -> bool {
    name == "seq" || name.ends_with("_phase") || NUMERIC_SUFFIXES.iter().any(|s| name.ends_with(s))
}

/// The values of one samples column.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    /// One value per row; `NaN` marks a gap (empty cell).
    Numeric(Vec<f64>),
    /// One string per row; empty = gap.
    Text(Vec<String>),
}

/// One column of samples.csv.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    pub name: String,
    pub data: ColumnData,
}

/// One raw device frame from frames.bin.
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame {
    pub host_time_us: u64,
    /// 0 left_imu, 1 right_imu, 2 left_shoe, 3 right_shoe.
    pub role: u8,
    pub bytes: Vec<u8>,
}

/// A session folder read into memory and validated.
#[derive(Debug, Clone)]
pub struct Recording {
    pub dir: PathBuf,
    /// Metadata with the status resolved (`recording` without a live writer = `interrupted`).
    pub meta: SessionMeta,
    pub columns: Vec<Column>,
    rows: usize,
    /// Things that were tolerated, in words (e.g. a truncated last row of an interrupted
    /// session, dropped).
    pub warnings: Vec<String>,
}

impl Recording {
    /// Open and validate a session folder. A session still marked `recording` is reported
    /// interrupted: use [`Recording::open_with_live`] from the process that owns live writers.
    pub fn open(dir: &Path) -> Result<Recording> {
        Self::open_with_live(dir, None)
    }

    /// As [`Recording::open`], treating the ids in `live` as owned by a live writer.
    pub fn open_with_live(dir: &Path, live: Option<&LiveSessions>) -> Result<Recording> {
        let mut meta = read_meta(dir)?;
        validate_id(&meta.id).map_err(|e| RecordingError::Import {
            path: dir.join(META_FILE),
            message: e.to_string(),
        })?;
        let mut warnings = Vec::new();
        if dir.file_name().and_then(|n| n.to_str()) != Some(meta.id.as_str()) {
            warnings.push(format!(
                "folder name {:?} differs from the id {:?} in session.json",
                dir.file_name().unwrap_or_default(),
                meta.id
            ));
        }
        meta.status = resolve_status(&meta, live);
        let may_be_cut = meta.status != SessionStatus::Complete;
        let path = dir.join(SAMPLES_FILE);
        let bytes = fs::read(&path).map_err(io_at(&path))?;
        let (columns, rows) = parse_samples(&path, &bytes, may_be_cut, &mut warnings)?;
        Ok(Recording {
            dir: dir.to_path_buf(),
            meta,
            columns,
            rows,
            warnings,
        })
    }

    pub fn id(&self) -> &str {
        &self.meta.id
    }
    /// Number of sample rows.
    pub fn len(&self) -> usize {
        self.rows
    }
    pub fn is_empty(&self) -> bool {
        self.rows == 0
    }
    pub fn column_names(&self) -> Vec<&str> {
        self.columns.iter().map(|c| c.name.as_str()).collect()
    }
    /// A numeric column by name (`NaN` = gap).
    pub fn numeric(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .find(|c| c.name == name)
            .and_then(|c| match &c.data {
                ColumnData::Numeric(v) => Some(v.as_slice()),
                ColumnData::Text(_) => None,
            })
    }
    /// A text column by name.
    pub fn text(&self, name: &str) -> Option<&[String]> {
        self.columns
            .iter()
            .find(|c| c.name == name)
            .and_then(|c| match &c.data {
                ColumnData::Text(v) => Some(v.as_slice()),
                ColumnData::Numeric(_) => None,
            })
    }
    /// Legs that have at least a sagittal gyro column.
    pub fn legs_present(&self) -> Vec<Leg> {
        Leg::BOTH
            .into_iter()
            .filter(|l| {
                self.numeric(&format!("{}_shank_sag_gyro_dps", l.as_str()))
                    .is_some()
            })
            .collect()
    }

    /// The summary row of `GET /api/sessions`.
    pub fn summary(&self) -> SessionSummary {
        summary_of(&self.meta, self.rows as u64)
    }

    /// Read frames.bin (empty if absent). A record cut at the end (crash) is dropped.
    pub fn raw_frames(&self) -> Result<Vec<RawFrame>> {
        read_raw_frames(&self.dir.join(FRAMES_FILE))
    }

    /// One leg as a method [`Trial`] (thesis 4.1: observed = tibia IMU, controlled = forces).
    ///
    /// - observed, in this order: `shank_angle_deg` (deg, the `{leg}_shank_angle_deg` column,
    ///   or estimated from the sagittal gyro and the accelerometer when absent, see
    ///   [`crate::orientation_fallback`]) and `shank_sag_gyro_dps` (deg/s);
    /// - controlled: the `{leg}_{heel,toe,met_inner,met_outer}_counts` columns present, in
    ///   [`SHOE_SENSORS`] order, named `heel_counts` etc.; `heel_index` points at heel;
    /// - imu_raw: the raw `gyro_{x,y,z}_dps` and `acc_{x,y,z}_ms2` columns present.
    ///
    /// All channels have `len()` samples; gaps are `NaN`.
    pub fn trial(&self, leg: Leg) -> Result<Trial> {
        let l = leg.as_str();
        let missing = |what: String| RecordingError::Channel {
            id: self.meta.id.clone(),
            message: what,
        };
        let gyro_name = format!("{l}_shank_sag_gyro_dps");
        let gyro = self
            .numeric(&gyro_name)
            .ok_or_else(|| {
                missing(format!(
                    "no `{gyro_name}` column: this recording has no {l} shank IMU"
                ))
            })?
            .to_vec();
        let angle = match self.numeric(&format!("{l}_shank_angle_deg")) {
            Some(a) => a.to_vec(),
            None => crate::orientation_fallback::estimate_from_recording(self, leg, &gyro)
                .ok_or_else(|| missing(format!("no `{l}_shank_angle_deg` column and no accelerometer columns to estimate it")))?,
        };
        let mut imu_raw = Vec::new();
        for axis in ["x", "y", "z"] {
            for (kind, unit) in [("gyro", "dps"), ("acc", "ms2")] {
                let name = format!("{kind}_{axis}_{unit}");
                if let Some(v) = self.numeric(&format!("{l}_{name}")) {
                    imu_raw.push(Channel {
                        name,
                        values: v.to_vec(),
                    });
                }
            }
        }
        let mut controlled = Vec::new();
        let mut heel_index = None;
        for sensor in SHOE_SENSORS {
            if let Some(v) = self.numeric(&format!("{l}_{sensor}_counts")) {
                if sensor == "heel" {
                    heel_index = Some(controlled.len());
                }
                controlled.push(Channel {
                    name: format!("{sensor}_counts"),
                    values: v.to_vec(),
                });
            }
        }
        if controlled.is_empty() {
            return Err(missing(format!("no `{l}_<sensor>_counts` force columns")));
        }
        Ok(Trial {
            name: format!("{}:{l}", self.meta.id),
            sample_rate_hz: self.meta.sample_rate_hz,
            imu_raw,
            observed: vec![
                Channel {
                    name: "shank_angle_deg".into(),
                    values: angle,
                },
                Channel {
                    name: "shank_sag_gyro_dps".into(),
                    values: gyro,
                },
            ],
            controlled,
            heel_index,
        })
    }

    /// Every leg present as a trial.
    pub fn trials(&self) -> Result<Vec<Trial>> {
        self.legs_present()
            .into_iter()
            .map(|l| self.trial(l))
            .collect()
    }
}

/// The summary of a session from its metadata and row count.
pub fn summary_of(meta: &SessionMeta, rows: u64) -> SessionSummary {
    let duration_secs = match meta.stopped_ms {
        Some(stop) if meta.status == SessionStatus::Complete && rows == 0 => {
            ((stop - meta.started_ms) / 1000.0).max(0.0)
        }
        _ if meta.sample_rate_hz > 0.0 => rows as f64 / meta.sample_rate_hz,
        _ => 0.0,
    };
    SessionSummary {
        id: meta.id.clone(),
        labels: meta.labels.clone(),
        status: meta.status.as_str().to_string(),
        started_ms: meta.started_ms,
        duration_secs,
        frames: rows,
    }
}

/// The sessions under `root`, and the folders that could not be read (with why).
#[derive(Debug, Default)]
pub struct SessionListing {
    /// Newest first.
    pub sessions: Vec<SessionSummary>,
    pub unreadable: Vec<(PathBuf, RecordingError)>,
}

/// List the session folders under `root` (a missing root is an empty list). Reads only
/// session.json and counts the rows of samples.csv, so it stays cheap for long sessions.
pub fn list_sessions(root: &Path, live: Option<&LiveSessions>) -> Result<SessionListing> {
    let mut out = SessionListing::default();
    let entries = match fs::read_dir(root) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => {
            return Err(RecordingError::Io {
                path: root.to_path_buf(),
                source: e,
            })
        }
    };
    for entry in entries {
        let entry = entry.map_err(io_at(root))?;
        let dir = entry.path();
        if !dir.is_dir() || !dir.join(META_FILE).exists() {
            continue;
        }
        match summarise_dir(&dir, live) {
            Ok(s) => out.sessions.push(s),
            Err(e) => out.unreadable.push((dir, e)),
        }
    }
    out.sessions.sort_by(|a, b| {
        b.started_ms
            .total_cmp(&a.started_ms)
            .then_with(|| a.id.cmp(&b.id))
    });
    Ok(out)
}

fn summarise_dir(dir: &Path, live: Option<&LiveSessions>) -> Result<SessionSummary> {
    let mut meta = read_meta(dir)?;
    meta.status = resolve_status(&meta, live);
    let path = dir.join(SAMPLES_FILE);
    let bytes = fs::read(&path).map_err(io_at(&path))?;
    let lines = bytes.iter().filter(|&&b| b == b'\n').count() as u64;
    Ok(summary_of(&meta, lines.saturating_sub(1)))
}

/// Parse samples.csv. `may_be_cut`: the session did not finish, so a last line without its
/// newline is a row cut by the crash and is dropped (with a warning) instead of rejected.
fn parse_samples(
    path: &Path,
    bytes: &[u8],
    may_be_cut: bool,
    warnings: &mut Vec<String>,
) -> Result<(Vec<Column>, usize)> {
    let csv_err = |line: u64, column: Option<String>, message: String| RecordingError::Csv {
        path: path.to_path_buf(),
        line,
        column,
        message,
    };
    let mut body = bytes;
    if may_be_cut && !bytes.is_empty() && !bytes.ends_with(b"\n") {
        let cut = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
        if cut > 0 {
            let line = bytes[..cut].iter().filter(|&&b| b == b'\n').count() + 1;
            warnings.push(format!(
                "{}: line {line} was cut off by the interruption ({} bytes) and was dropped",
                path.display(),
                bytes.len() - cut
            ));
            body = &bytes[..cut];
        }
    }
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(body);
    let mut records = rdr.records();
    let header = match records.next() {
        None => {
            return Err(csv_err(
                1,
                None,
                "the file is empty: expected a header line of column names".into(),
            ))
        }
        Some(r) => r.map_err(|e| csv_err(1, None, e.to_string()))?,
    };
    let names: Vec<String> = header.iter().map(|s| s.trim().to_string()).collect();
    for (i, n) in names.iter().enumerate() {
        if n.is_empty() {
            return Err(csv_err(
                1,
                Some(format!("{}", i + 1)),
                "empty column name in the header".into(),
            ));
        }
        if names[..i].contains(n) {
            return Err(csv_err(
                1,
                Some(format!("{} ({n})", i + 1)),
                "duplicate column name".into(),
            ));
        }
    }
    if !names.iter().any(|n| n == "t_s") {
        return Err(csv_err(
            1,
            None,
            format!(
                "the header has no `t_s` column (found: {})",
                names.join(",")
            ),
        ));
    }
    let numeric: Vec<bool> = names.iter().map(|n| is_numeric_column(n)).collect();
    let mut num_data: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut text_data: Vec<Vec<String>> = vec![Vec::new(); names.len()];
    let mut rows = 0usize;
    for rec in records {
        let rec = rec.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            csv_err(line, None, e.to_string())
        })?;
        let line = rec.position().map_or(rows as u64 + 2, |p| p.line());
        if rec.len() == 1 && rec.get(0).is_some_and(|s| s.trim().is_empty()) {
            continue; // blank line
        }
        if rec.len() != names.len() {
            return Err(csv_err(
                line,
                None,
                format!(
                    "{} cells, but the header has {} columns (truncated or corrupted row)",
                    rec.len(),
                    names.len()
                ),
            ));
        }
        for (i, cell) in rec.iter().enumerate() {
            if numeric[i] {
                let t = cell.trim();
                let v = if t.is_empty() {
                    f64::NAN
                } else {
                    t.parse::<f64>().map_err(|_| {
                        csv_err(
                            line,
                            Some(format!("{} ({})", i + 1, names[i])),
                            format!("{t:?} is not a number"),
                        )
                    })?
                };
                num_data[i].push(v);
            } else {
                text_data[i].push(cell.to_string());
            }
        }
        rows += 1;
    }
    let columns = names
        .into_iter()
        .enumerate()
        .map(|(i, name)| Column {
            data: if numeric[i] {
                ColumnData::Numeric(std::mem::take(&mut num_data[i]))
            } else {
                ColumnData::Text(std::mem::take(&mut text_data[i]))
            },
            name,
        })
        .collect();
    Ok((columns, rows))
}

/// Read a frames.bin file; a missing file is empty; a record cut at the end is dropped.
pub fn read_raw_frames(path: &Path) -> Result<Vec<RawFrame>> {
    let bytes = match fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => {
            return Err(RecordingError::Io {
                path: path.to_path_buf(),
                source: e,
            })
        }
    };
    let mut out = Vec::new();
    let mut at = 0usize;
    while at + 11 <= bytes.len() {
        let mut t = [0u8; 8];
        t.copy_from_slice(&bytes[at..at + 8]);
        let role = bytes[at + 8];
        let len = usize::from(u16::from_le_bytes([bytes[at + 9], bytes[at + 10]]));
        let start = at + 11;
        if start + len > bytes.len() {
            break;
        }
        out.push(RawFrame {
            host_time_us: u64::from_le_bytes(t),
            role,
            bytes: bytes[start..start + len].to_vec(),
        });
        at = start + len;
    }
    Ok(out)
}
