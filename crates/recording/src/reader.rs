//! Reading a session folder back: metadata, samples (validated), raw frames, and the
//! conversion of one leg to a [`gaitcast_method::Trial`].

use std::fs;
use std::path::{Path, PathBuf};

use gaitcast_method::{trial_from_columns, Channel, Trial};
use gaitcast_wire::channels::column_name;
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
    name == "seq"
        || gaitcast_wire::channels::parse_column(name).is_some()
        || name.ends_with("_phase")
        || NUMERIC_SUFFIXES.iter().any(|s| name.ends_with(s))
}

/// The format 2 name of format 1 column `name`: `{leg}_shank_angle_deg` ->
/// `{leg}_tibia_angle_deg`, `{leg}_shank_sag_gyro_dps` -> `{leg}_tibia_vel_dps`; other names
/// unchanged.
pub fn format1_column_name(name: &str) -> String {
    if let Some((leg, rest)) = gaitcast_wire::channels::split_leg(name) {
        let renamed = gaitcast_wire::channels::leg_channels()
            .iter()
            .find(|ch| gaitcast_wire::channels::format1_name(&ch.name) == Some(rest));
        if let Some(ch) = renamed {
            return gaitcast_wire::channels::column_name(leg, &ch.name);
        }
    }
    name.to_string()
}

/// Reads a format 1 session under format 2 names ([`format1_column_name`]) and drops
/// `{leg}_gyro_x_dps` where it equals the sagittal velocity sample for sample (the duplicate
/// live and simulated sessions carried); an imported file's own gyro x is kept.
fn upgrade_v1_columns(columns: &mut Vec<Column>, warnings: &mut Vec<String>) {
    for c in columns.iter_mut() {
        c.name = format1_column_name(&c.name);
    }
    for leg in Leg::BOTH {
        let vel = gaitcast_wire::channels::column_name(leg, "tibia_vel_dps");
        let gx = gaitcast_wire::channels::column_name(leg, "gyro_x_dps");
        let values = |name: &str| {
            columns
                .iter()
                .find(|c| c.name == name)
                .and_then(|c| match &c.data {
                    ColumnData::Numeric(v) => Some(v.clone()),
                    ColumnData::Text(_) => None,
                })
        };
        if let (Some(a), Some(b)) = (values(&vel), values(&gx)) {
            let same = a
                .iter()
                .zip(&b)
                .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()));
            if same {
                columns.retain(|c| c.name != gx);
                warnings.push(format!(
                    "format 1 session: dropped {gx}, a duplicate of {vel}"
                ));
            }
        }
    }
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

/// One record of frames.bin read back: a device frame as it came off the wire, with the
/// role as the byte stored (0 left_imu, 1 right_imu, 2 left_shoe, 3 right_shoe; another value
/// is passed through as stored, for the caller to report). The live counterpart, with a typed
/// role, is `gaitcast_devices::reader::RawFrame`.
#[derive(Debug, Clone, PartialEq)]
pub struct FramesBinRecord {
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
    /// Rows of samples.csv that could not be read (wrong number of cells, a number column
    /// that is not a number, a cut last line of a finished session) and were left out.
    pub damaged_rows: u64,
    /// Things that were tolerated, in words (e.g. a truncated last row of an interrupted
    /// session, dropped; the first damaged rows, with file, line and column).
    pub warnings: Vec<String>,
}

impl Recording {
    /// Open and validate a session folder. A session still marked `recording` is reported
    /// interrupted: use [`Recording::open_with_live`] from the process that owns live writers.
    pub fn open(dir: &Path) -> Result<Recording> {
        Self::open_with_live(dir, None)
    }

    /// As [`Recording::open`], treating the ids in `live` as owned by a live writer.
    /// Damaged rows are left out and counted ([`Recording::damaged_rows`]); only an unreadable
    /// session.json or header, or an id that differs from the folder name, is an error.
    pub fn open_with_live(dir: &Path, live: Option<&LiveSessions>) -> Result<Recording> {
        let meta = read_checked_meta(dir, live)?;
        let mut samples = SampleRows::open(dir, meta.status)?;
        let names = samples.names().to_vec();
        let numeric = samples.numeric().to_vec();
        let mut num_data: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
        let mut text_data: Vec<Vec<String>> = vec![Vec::new(); names.len()];
        while let Some(row) = samples.next_row()? {
            for (i, cell) in row.iter().enumerate() {
                match cell {
                    CellValue::Num(v) => num_data[i].push(*v),
                    CellValue::Text(t) => text_data[i].push(t.clone()),
                }
            }
        }
        let mut columns = names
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
        let mut report = samples.finish();
        if meta.format_version < 2 {
            upgrade_v1_columns(&mut columns, &mut report.warnings);
        }
        Ok(Recording {
            dir: dir.to_path_buf(),
            meta,
            columns,
            rows: report.rows as usize,
            damaged_rows: report.damaged_rows,
            warnings: report.warnings,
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
    /// Legs that have at least a sagittal angular velocity column (`{leg}_tibia_vel_dps`).
    pub fn legs_present(&self) -> Vec<Leg> {
        Leg::BOTH
            .into_iter()
            .filter(|l| self.numeric(&column_name(*l, "tibia_vel_dps")).is_some())
            .collect()
    }

    /// The summary row of `GET /api/sessions`.
    pub fn summary(&self) -> SessionSummary {
        summary_of(&self.meta, self.rows as u64)
    }

    /// Read frames.bin (empty if absent). A record cut at the end (crash) is dropped.
    pub fn raw_frames(&self) -> Result<Vec<FramesBinRecord>> {
        read_raw_frames(&self.dir.join(FRAMES_FILE))
    }

    /// One leg as a method [`Trial`] (thesis 4.1: observed = tibia IMU, controlled = forces).
    ///
    /// - observed, in this order: `shank_angle_deg` (deg, the `{leg}_tibia_angle_deg` column,
    ///   or estimated from the sagittal gyro and the accelerometer when absent, see
    ///   [`crate::orientation_fallback`]) and `shank_sag_gyro_dps` (deg/s, the
    ///   `{leg}_tibia_vel_dps` column): the method library's names of these channels
    ///   ([`gaitcast_wire::channels::LegChannel::trial_name`]);
    /// - controlled: the `{leg}_{heel,toe,met_inner,met_outer}_counts` columns present, in
    ///   [`SHOE_SENSORS`] order, named `heel_counts` etc.; `heel_index` points at heel;
    /// - imu_raw: the leg's raw IMU axes ([`Recording::imu_raw`]).
    ///
    /// All channels have `len()` samples; gaps are `NaN`.
    pub fn trial(&self, leg: Leg) -> Result<Trial> {
        let l = leg.as_str();
        let missing = |what: String| RecordingError::Channel {
            id: self.meta.id.clone(),
            message: what,
        };
        let gyro_name = column_name(leg, "tibia_vel_dps");
        let gyro = self
            .numeric(&gyro_name)
            .ok_or_else(|| {
                missing(format!(
                    "no `{gyro_name}` column: this recording has no {l} shank IMU"
                ))
            })?
            .to_vec();
        let angle = match self.numeric(&column_name(leg, "tibia_angle_deg")) {
            Some(a) => a.to_vec(),
            None => crate::orientation_fallback::estimate_from_recording(self, leg, &gyro)
                .ok_or_else(|| missing(format!("no `{l}_tibia_angle_deg` column and no accelerometer columns to estimate it")))?,
        };
        let imu_raw = self.imu_raw(leg);
        let force_counts = SHOE_SENSORS.map(|sensor| {
            self.numeric(&format!("{l}_{sensor}_counts"))
                .map(<[f64]>::to_vec)
        });
        if force_counts.iter().all(Option::is_none) {
            return Err(missing(format!("no `{l}_<sensor>_counts` force columns")));
        }
        Ok(trial_from_columns(
            format!("{}:{l}", self.meta.id),
            self.meta.sample_rate_hz,
            angle,
            gyro,
            force_counts,
            imu_raw,
        ))
    }

    /// A leg's raw IMU axes as a trial's `imu_raw`, named `gyro_{x,y,z}_dps` and
    /// `acc_{x,y,z}_ms2`, from the vocabulary's raw-axis columns
    /// ([`gaitcast_wire::channels::RAW_IMU_AXES`]: gyro x is `{leg}_tibia_vel_dps`); the axes
    /// whose column is absent are left out. A format 1 session that kept a
    /// `{leg}_gyro_x_dps` of its own (an import of a file whose sagittal axis was not x, see
    /// `upgrade_v1_columns`) is in that file's axes: its six raw columns are read as they are.
    pub fn imu_raw(&self, leg: Leg) -> Vec<Channel> {
        let own_gyro_x = self.numeric(&column_name(leg, "gyro_x_dps")).is_some();
        gaitcast_wire::channels::RAW_IMU_AXES
            .iter()
            .filter_map(|a| {
                let column = if own_gyro_x { a.trial_name } else { a.channel };
                self.numeric(&column_name(leg, column)).map(|v| Channel {
                    name: a.trial_name.to_string(),
                    values: v.to_vec(),
                })
            })
            .collect()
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
        error: meta.error.clone(),
    }
}

/// The sessions under `root`, and the folders that could not be read (with why).
#[derive(Debug, Default)]
pub struct SessionListing {
    /// Newest first. Folders whose session.json cannot be read, or names another id, are
    /// listed too, under the folder name, with status `unreadable` and the error.
    pub sessions: Vec<SessionSummary>,
    /// The same unreadable folders with their errors (for the log); folders whose name is not
    /// a valid id are only here.
    pub unreadable: Vec<(PathBuf, RecordingError)>,
}

/// List the session folders under `root` (a missing root is an empty list). Cheap for long
/// sessions: reads session.json, which holds the row count of finished sessions, and for
/// others only the first and last lines of samples.csv (rows estimated from the last `t_s`).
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
            Err(e) => {
                let folder = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
                if validate_id(folder).is_ok() {
                    out.sessions.push(unreadable_summary(&dir, folder, &e));
                }
                out.unreadable.push((dir, e));
            }
        }
    }
    out.sessions.sort_by(|a, b| {
        b.started_ms
            .total_cmp(&a.started_ms)
            .then_with(|| a.id.cmp(&b.id))
    });
    Ok(out)
}

/// The listing row of a folder that cannot be read: its name, `unreadable`, the error, and
/// the folder's modification time as the start.
fn unreadable_summary(dir: &Path, folder: &str, err: &RecordingError) -> SessionSummary {
    let started_ms = fs::metadata(dir)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0.0, |d| d.as_secs_f64() * 1000.0);
    SessionSummary {
        id: folder.to_string(),
        labels: Default::default(),
        status: "unreadable".into(),
        started_ms,
        duration_secs: 0.0,
        frames: 0,
        error: Some(err.to_string()),
    }
}

/// session.json of `dir`, checked (valid id equal to the folder name) and its status
/// resolved.
pub fn read_checked_meta(dir: &Path, live: Option<&LiveSessions>) -> Result<SessionMeta> {
    let mut meta = read_meta(dir)?;
    let path = dir.join(META_FILE);
    validate_id(&meta.id).map_err(|e| RecordingError::Import {
        path: path.clone(),
        message: e.to_string(),
    })?;
    let folder = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if folder != meta.id {
        return Err(RecordingError::Import {
            path,
            message: format!(
                "session.json names the id {:?} but the folder is {folder:?}; rename the folder \
                 or fix the id so they agree",
                meta.id
            ),
        });
    }
    meta.status = resolve_status(&meta, live);
    Ok(meta)
}

fn summarise_dir(dir: &Path, live: Option<&LiveSessions>) -> Result<SessionSummary> {
    let meta = read_checked_meta(dir, live)?;
    let rows = match meta.frames {
        Some(n) => n,
        None => estimate_rows(&dir.join(SAMPLES_FILE), meta.sample_rate_hz)?,
    };
    Ok(summary_of(&meta, rows))
}

/// Bytes read from each end of samples.csv by [`estimate_rows`].
const TAIL_BYTES: u64 = 64 * 1024;

/// Rows of a samples.csv without reading it whole: the `t_s` of the last complete row times
/// the sample rate, plus one (exact for a session without lost frames). 0 without rows.
pub fn estimate_rows(path: &Path, sample_rate_hz: f64) -> Result<u64> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = fs::File::open(path).map_err(io_at(path))?;
    let len = f.metadata().map_err(io_at(path))?.len();
    let mut head = Vec::new();
    (&mut f)
        .take(TAIL_BYTES)
        .read_to_end(&mut head)
        .map_err(io_at(path))?;
    let Some(header_end) = head.iter().position(|&b| b == b'\n') else {
        return Ok(0);
    };
    let header = String::from_utf8_lossy(&head[..header_end]);
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let Some(t_col) = names.iter().position(|n| *n == "t_s") else {
        return Ok(0);
    };
    let from = len.saturating_sub(TAIL_BYTES).max(header_end as u64 + 1);
    f.seek(SeekFrom::Start(from)).map_err(io_at(path))?;
    let mut tail = Vec::new();
    f.read_to_end(&mut tail).map_err(io_at(path))?;
    let text = String::from_utf8_lossy(&tail);
    // Complete lines only (the last may be cut), newest first.
    let complete = match text.rfind('\n') {
        Some(end) => &text[..end],
        None => return Ok(0),
    };
    for line in complete.rsplit('\n') {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != names.len() {
            continue;
        }
        if let Ok(t) = cells[t_col].trim().parse::<f64>() {
            if t.is_finite() && t >= 0.0 && sample_rate_hz > 0.0 {
                return Ok((t * sample_rate_hz).round() as u64 + 1);
            }
        }
    }
    Ok(0)
}

/// One cell of a samples row as read.
#[derive(Debug, Clone, PartialEq)]
pub enum CellValue {
    /// A numeric column's value; `NaN` = gap.
    Num(f64),
    /// A text column's value; empty = gap.
    Text(String),
}

/// Detailed warnings kept per session; further damaged rows are only counted.
pub const MAX_DAMAGE_WARNINGS: usize = 10;

/// What reading a samples.csv found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SamplesReport {
    pub rows: u64,
    pub damaged_rows: u64,
    pub warnings: Vec<String>,
}

impl SamplesReport {
    /// A few lines for a download note: rows, damaged rows, the first damage.
    pub fn note(&self) -> String {
        let mut s = format!(
            "{} rows read, {} damaged rows left out.",
            self.rows, self.damaged_rows
        );
        for w in &self.warnings {
            s.push('\n');
            s.push_str(w);
        }
        s.push('\n');
        s
    }
}

/// samples.csv read row by row in constant memory: damaged rows are skipped and counted, a
/// last line cut by an interruption is dropped. Used by [`Recording::open`] and the exports.
pub struct SampleRows {
    path: PathBuf,
    names: Vec<String>,
    numeric: Vec<bool>,
    reader: csv::Reader<std::io::Take<std::io::BufReader<fs::File>>>,
    record: csv::ByteRecord,
    row: Vec<CellValue>,
    report: SamplesReport,
    /// Bytes after the last newline (a cut last line), and whether that is expected.
    cut_tail: Option<(u64, bool)>,
    last_line: u64,
    /// Damaged rows described in `report.warnings`.
    described: u64,
}

impl SampleRows {
    /// Opens `dir`/samples.csv and reads its header. `status`: a session that did not finish
    /// may end in a cut line (dropped with a warning); in a complete one that counts as a
    /// damaged row.
    pub fn open(dir: &Path, status: SessionStatus) -> Result<SampleRows> {
        use std::io::{Read, Seek, SeekFrom};
        let path = dir.join(SAMPLES_FILE);
        let mut f = fs::File::open(&path).map_err(io_at(&path))?;
        let len = f.metadata().map_err(io_at(&path))?.len();
        // Where the last complete line ends.
        let mut limit = len;
        if len > 0 {
            let from = len.saturating_sub(TAIL_BYTES);
            f.seek(SeekFrom::Start(from)).map_err(io_at(&path))?;
            let mut tail = Vec::new();
            f.read_to_end(&mut tail).map_err(io_at(&path))?;
            if tail.last() != Some(&b'\n') {
                if let Some(p) = tail.iter().rposition(|&b| b == b'\n') {
                    limit = from + p as u64 + 1;
                }
            }
            f.seek(SeekFrom::Start(0)).map_err(io_at(&path))?;
        }
        let cut_tail = (limit < len).then_some((len - limit, status != SessionStatus::Complete));
        let reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .from_reader(std::io::BufReader::with_capacity(64 * 1024, f).take(limit));
        let mut rows = SampleRows {
            path,
            names: Vec::new(),
            numeric: Vec::new(),
            reader,
            record: csv::ByteRecord::new(),
            row: Vec::new(),
            report: SamplesReport::default(),
            cut_tail,
            last_line: 1,
            described: 0,
        };
        rows.read_header()?;
        Ok(rows)
    }

    fn csv_err(&self, line: u64, column: Option<String>, message: String) -> RecordingError {
        RecordingError::Csv {
            path: self.path.clone(),
            line,
            column,
            message,
        }
    }

    fn read_header(&mut self) -> Result<()> {
        let mut header = csv::ByteRecord::new();
        let got = self
            .reader
            .read_byte_record(&mut header)
            .map_err(|e| self.csv_err(1, None, e.to_string()))?;
        if !got {
            return Err(self.csv_err(
                1,
                None,
                "the file is empty: expected a header line of column names".into(),
            ));
        }
        let names: Vec<String> = header
            .iter()
            .map(|s| String::from_utf8_lossy(s).trim().to_string())
            .collect();
        for (i, n) in names.iter().enumerate() {
            if n.is_empty() {
                return Err(self.csv_err(
                    1,
                    Some(format!("{}", i + 1)),
                    "empty column name in the header".into(),
                ));
            }
            if names[..i].contains(n) {
                return Err(self.csv_err(
                    1,
                    Some(format!("{} ({n})", i + 1)),
                    "duplicate column name".into(),
                ));
            }
        }
        if !names.iter().any(|n| n == "t_s") {
            return Err(self.csv_err(
                1,
                None,
                format!(
                    "the header has no `t_s` column (found: {})",
                    names.join(",")
                ),
            ));
        }
        self.numeric = names.iter().map(|n| is_numeric_column(n)).collect();
        self.names = names;
        Ok(())
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }
    /// The column names under their format 2 names ([`format1_column_name`] for a session of
    /// `format_version` 1; unchanged otherwise), in column order.
    pub fn format2_names(&self, format_version: u32) -> Vec<String> {
        if format_version < 2 {
            self.names.iter().map(|n| format1_column_name(n)).collect()
        } else {
            self.names.clone()
        }
    }
    /// Per column: holds numbers (by its name).
    pub fn numeric(&self) -> &[bool] {
        &self.numeric
    }
    /// The raw cells of the row last returned by [`SampleRows::next_row`].
    pub fn record(&self) -> &csv::ByteRecord {
        &self.record
    }

    fn damaged(&mut self, what: String) {
        self.report.damaged_rows += 1;
        if self.described < MAX_DAMAGE_WARNINGS as u64 {
            self.report.warnings.push(what);
            self.described += 1;
        }
    }

    /// The next readable row (damaged ones are skipped and counted), `None` at the end.
    pub fn next_row(&mut self) -> Result<Option<&[CellValue]>> {
        loop {
            let got = match self.reader.read_byte_record(&mut self.record) {
                Ok(g) => g,
                Err(e) => {
                    let line = e.position().map_or(self.last_line + 1, |p| p.line());
                    if matches!(e.kind(), csv::ErrorKind::Io(_)) {
                        return Err(self.csv_err(line, None, e.to_string()));
                    }
                    self.last_line = line;
                    self.damaged(format!(
                        "{}: line {line}: {e} (row left out)",
                        self.path.display()
                    ));
                    continue;
                }
            };
            if !got {
                return Ok(None);
            }
            let line = self
                .record
                .position()
                .map_or(self.last_line + 1, |p| p.line());
            self.last_line = line;
            let blank = self.record.len() == 1
                && self
                    .record
                    .get(0)
                    .is_some_and(|c| c.trim_ascii().is_empty());
            if blank {
                continue;
            }
            if self.record.len() != self.names.len() {
                let what = format!(
                    "{}: line {line}: {} cells, but the header has {} columns (truncated or \
                     corrupted row, left out)",
                    self.path.display(),
                    self.record.len(),
                    self.names.len()
                );
                self.damaged(what);
                continue;
            }
            match self.parse_row(line) {
                Ok(()) => {
                    self.report.rows += 1;
                    return Ok(Some(&self.row));
                }
                Err(what) => self.damaged(what),
            }
        }
    }

    /// Fills `self.row` from `self.record`, or says what is wrong with it.
    fn parse_row(&mut self, line: u64) -> std::result::Result<(), String> {
        self.row.clear();
        for (i, cell) in self.record.iter().enumerate() {
            let bad = |why: String| {
                format!(
                    "{}: line {line}, column {} ({}): {why} (row left out)",
                    self.path.display(),
                    i + 1,
                    self.names[i]
                )
            };
            let text = std::str::from_utf8(cell).map_err(|_| bad("not UTF-8 text".into()))?;
            if self.numeric[i] {
                let t = text.trim();
                let v = if t.is_empty() {
                    f64::NAN
                } else {
                    t.parse::<f64>()
                        .map_err(|_| bad(format!("{t:?} is not a number")))?
                };
                self.row.push(CellValue::Num(v));
            } else {
                self.row.push(CellValue::Text(text.to_string()));
            }
        }
        Ok(())
    }

    /// Ends the reading: rows, damaged rows and warnings (the cut last line included).
    pub fn finish(mut self) -> SamplesReport {
        if let Some((bytes, expected)) = self.cut_tail.take() {
            let line = self.last_line + 1;
            let what = format!(
                "{}: line {line} was cut off ({bytes} bytes without their newline) and was dropped",
                self.path.display()
            );
            if expected {
                self.report
                    .warnings
                    .push(format!("{what} (the session did not finish)"));
            } else {
                self.damaged(what);
            }
        }
        if self.report.damaged_rows > self.described {
            let more = self.report.damaged_rows - self.described;
            self.report
                .warnings
                .push(format!("... and {more} more damaged rows"));
        }
        self.report
    }
}

/// Read a frames.bin file; a missing file is empty; a record cut at the end is dropped.
pub fn read_raw_frames(path: &Path) -> Result<Vec<FramesBinRecord>> {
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
        out.push(FramesBinRecord {
            host_time_us: u64::from_le_bytes(t),
            role,
            bytes: bytes[start..start + len].to_vec(),
        });
        at = start + len;
    }
    Ok(out)
}
