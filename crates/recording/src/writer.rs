//! Crash-safe, append-only writer of a session folder.
//!
//! Rows are formatted whole into a pending buffer and written to `samples.csv` with one
//! `write_all` at least every [`FLUSH_INTERVAL`] (checked on every append; call
//! [`SessionWriter::flush`] from a timer if rows may stop arriving). A crash therefore loses
//! at most the last interval, and leaves a file whose rows are complete except possibly the
//! very last, which the reader drops for interrupted sessions.

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use gaitcast_wire::DeviceRole;
use mcap::write::NoSeek;

use crate::error::{io_at, RecordingError, Result};
use crate::mcap_sink::{McapSink, MCAP_FILE};
use crate::meta::{
    session_dir, validate_id, write_meta_atomic, LiveSessions, SessionMeta, SessionStatus,
    FRAMES_FILE, SAMPLES_FILE,
};

/// Longest time rows wait in memory before they reach the file: what a crash loses, plus the
/// frames still queued to the writer. 200 ms keeps a `kill -9` under the 0.5 s the lab asks
/// for with margin on a busy machine (BENCHMARKS.md, `gaitcast soak`), at 5 writes a second.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(200);

/// One cell of a samples row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell<'a> {
    /// No data for this frame (written as an empty cell; never invented).
    Gap,
    /// A number; non-finite values are written as gaps.
    Num(f64),
    /// Free text (for example the `condition` column); quoted when needed.
    Text(&'a str),
}

impl From<Option<f64>> for Cell<'_> {
    fn from(v: Option<f64>) -> Self {
        v.map_or(Cell::Gap, Cell::Num)
    }
}

/// Wire code of a device role in `frames.bin` (docs/recording-format.md).
pub fn role_code(role: DeviceRole) -> u8 {
    match role {
        DeviceRole::LeftImu => 0,
        DeviceRole::RightImu => 1,
        DeviceRole::LeftShoe => 2,
        DeviceRole::RightShoe => 3,
    }
}

/// Check a column list: non-empty, unique names of `[A-Za-z0-9_]`, including `t_s`.
pub fn validate_columns(columns: &[String]) -> Result<()> {
    if !columns.iter().any(|c| c == "t_s") {
        return Err(RecordingError::Columns(
            "the `t_s` column (time since start, s) is required".into(),
        ));
    }
    for (i, c) in columns.iter().enumerate() {
        if c.is_empty() || !c.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_') {
            return Err(RecordingError::Columns(format!(
                "column {} name {c:?} must be non-empty letters, digits and `_`",
                i + 1
            )));
        }
        if columns[..i].contains(c) {
            return Err(RecordingError::Columns(format!(
                "column {c:?} appears twice"
            )));
        }
    }
    Ok(())
}

/// Writes one session folder. Create it with [`SessionWriter::create`], append rows (and raw
/// frames), then [`SessionWriter::finish`]. Dropping it without `finish` leaves the session
/// marked `recording` on disk, which readers report as interrupted.
#[derive(Debug)]
pub struct SessionWriter {
    dir: PathBuf,
    meta: SessionMeta,
    columns: Vec<String>,
    samples: File,
    pending_rows: Vec<u8>,
    frames: Option<File>,
    pending_frames: Vec<u8>,
    last_flush: Instant,
    rows: u64,
    raw_frames: u64,
    live: Option<LiveSessions>,
    /// The MCAP copy written alongside samples.csv ([`SessionWriter::write_mcap_too`]).
    /// Buffered chunks (no seeking): a chunk reaches the file only whole, at a flush, so a
    /// process killed at any point leaves complete chunks and never a placeholder length.
    mcap: Option<McapSink<NoSeek<BufWriter<File>>>>,
    finished: bool,
}

impl SessionWriter {
    /// Create `root/<meta.id>/`, write `session.json` (status `recording`) and the header of
    /// `samples.csv`. Fails if the folder exists. `columns` fixes the row layout for the whole
    /// session (see docs/recording-format.md for the names). If `live` is given, the id is
    /// registered there until `finish` or drop.
    pub fn create(
        root: &Path,
        mut meta: SessionMeta,
        columns: Vec<String>,
        live: Option<&LiveSessions>,
    ) -> Result<Self> {
        validate_id(&meta.id)?;
        validate_columns(&columns)?;
        let dir = session_dir(root, &meta.id)?;
        fs::create_dir_all(root).map_err(io_at(root))?;
        match fs::create_dir(&dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                return Err(RecordingError::Exists(dir))
            }
            Err(e) => {
                return Err(RecordingError::Io {
                    path: dir,
                    source: e,
                })
            }
        }
        meta.status = SessionStatus::Recording;
        meta.stopped_ms = None;
        write_meta_atomic(&dir, &meta)?;
        let samples_path = dir.join(SAMPLES_FILE);
        let mut samples = OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&samples_path)
            .map_err(io_at(&samples_path))?;
        let header = format!("{}\n", columns.join(","));
        samples
            .write_all(header.as_bytes())
            .map_err(io_at(&samples_path))?;
        if let Some(l) = live {
            l.insert(&meta.id);
        }
        Ok(SessionWriter {
            dir,
            meta,
            columns,
            samples,
            pending_rows: Vec::with_capacity(64 * 1024),
            frames: None,
            pending_frames: Vec::new(),
            last_flush: Instant::now(),
            rows: 0,
            raw_frames: 0,
            live: live.cloned(),
            mcap: None,
            finished: false,
        })
    }

    /// Also write every row to `session.mcap` in the folder (see [`crate::mcap_sink`]), from
    /// the next row on. Its chunks are closed at every flush, so after a crash it holds the
    /// same rows as samples.csv.
    pub fn write_mcap_too(&mut self) -> Result<()> {
        if self.mcap.is_some() {
            return Ok(());
        }
        let path = self.dir.join(MCAP_FILE);
        let file = OpenOptions::new()
            .create_new(true)
            .write(true)
            .open(&path)
            .map_err(io_at(&path))?;
        self.mcap = Some(McapSink::new_streaming(
            NoSeek::new(BufWriter::new(file)),
            &self.columns,
            &self.meta,
        )?);
        Ok(())
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }
    pub fn id(&self) -> &str {
        &self.meta.id
    }
    pub fn meta(&self) -> &SessionMeta {
        &self.meta
    }
    pub fn columns(&self) -> &[String] {
        &self.columns
    }
    /// Rows appended so far (flushed or pending).
    pub fn rows_written(&self) -> u64 {
        self.rows
    }
    /// Raw device frames appended so far.
    pub fn raw_frames_written(&self) -> u64 {
        self.raw_frames
    }

    /// Append one row; `cells` in the order of the column list given at creation.
    pub fn append_row(&mut self, cells: &[Cell<'_>]) -> Result<()> {
        if cells.len() != self.columns.len() {
            return Err(RecordingError::RowLength {
                expected: self.columns.len(),
                got: cells.len(),
            });
        }
        for (i, cell) in cells.iter().enumerate() {
            if i > 0 {
                self.pending_rows.push(b',');
            }
            write_cell(&mut self.pending_rows, cell);
        }
        self.pending_rows.push(b'\n');
        if let Some(m) = self.mcap.as_mut() {
            m.write_row(cells)?;
        }
        self.rows += 1;
        self.flush_if_due()
    }

    /// Append one all-numeric row (`None` = gap).
    pub fn append_values(&mut self, values: &[Option<f64>]) -> Result<()> {
        let cells: Vec<Cell<'_>> = values.iter().map(|v| Cell::from(*v)).collect();
        self.append_row(&cells)
    }

    /// Append one raw device frame to `frames.bin` (created on first use): host time (us since
    /// the Unix epoch), role and the frame bytes as received (COBS, without the delimiter).
    pub fn append_raw_frame(
        &mut self,
        host_time_us: u64,
        role: DeviceRole,
        bytes: &[u8],
    ) -> Result<()> {
        let len = u16::try_from(bytes.len())
            .map_err(|_| RecordingError::FrameTooLong { len: bytes.len() })?;
        self.pending_frames
            .extend_from_slice(&host_time_us.to_le_bytes());
        self.pending_frames.push(role_code(role));
        self.pending_frames.extend_from_slice(&len.to_le_bytes());
        self.pending_frames.extend_from_slice(bytes);
        self.raw_frames += 1;
        self.flush_if_due()
    }

    /// Flush if [`FLUSH_INTERVAL`] has passed since the last flush.
    pub fn flush_if_due(&mut self) -> Result<()> {
        if self.last_flush.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Write everything pending to the files now.
    pub fn flush(&mut self) -> Result<()> {
        self.last_flush = Instant::now();
        if let Some(m) = self.mcap.as_mut() {
            // MCAP first: after a crash it holds at least the rows samples.csv holds.
            m.flush()?;
        }
        if !self.pending_rows.is_empty() {
            let path = self.dir.join(SAMPLES_FILE);
            self.samples
                .write_all(&self.pending_rows)
                .map_err(io_at(&path))?;
            self.pending_rows.clear();
        }
        if !self.pending_frames.is_empty() {
            let path = self.dir.join(FRAMES_FILE);
            if self.frames.is_none() {
                let f = OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&path)
                    .map_err(io_at(&path))?;
                self.frames = Some(f);
            }
            if let Some(f) = self.frames.as_mut() {
                f.write_all(&self.pending_frames).map_err(io_at(&path))?;
            }
            self.pending_frames.clear();
        }
        Ok(())
    }

    /// Change the metadata mid-session (labels, calibration, model id) and rewrite
    /// `session.json` atomically. The id and status cannot be changed this way.
    pub fn update_meta(&mut self, change: impl FnOnce(&mut SessionMeta)) -> Result<()> {
        let mut m = self.meta.clone();
        change(&mut m);
        m.id = self.meta.id.clone();
        m.status = SessionStatus::Recording;
        m.stopped_ms = None;
        write_meta_atomic(&self.dir, &m)?;
        self.meta = m;
        Ok(())
    }

    /// Flush, sync and mark the session complete with its stop time. Returns the final
    /// metadata.
    pub fn finish(mut self) -> Result<SessionMeta> {
        self.flush()?;
        let samples_path = self.dir.join(SAMPLES_FILE);
        self.samples.sync_all().map_err(io_at(&samples_path))?;
        if let Some(f) = self.frames.as_ref() {
            f.sync_all().map_err(io_at(self.dir.join(FRAMES_FILE)))?;
        }
        self.meta.status = SessionStatus::Complete;
        self.meta.stopped_ms = Some(gaitcast_wire::now_ms().max(self.meta.started_ms));
        self.meta.frames = Some(self.rows);
        if let Some(m) = self.mcap.take() {
            let path = self.dir.join(MCAP_FILE);
            let file = m
                .finish(Some(&self.meta))?
                .into_inner()
                .into_inner()
                .map_err(|e| RecordingError::Io {
                    path: path.clone(),
                    source: e.into_error(),
                })?;
            file.sync_all().map_err(io_at(&path))?;
        }
        write_meta_atomic(&self.dir, &self.meta)?;
        self.finished = true;
        if let Some(l) = self.live.take() {
            l.remove(&self.meta.id);
        }
        Ok(self.meta.clone())
    }
}

impl Drop for SessionWriter {
    fn drop(&mut self) {
        if !self.finished {
            // Best effort: keep what was appended. The session stays `recording` on disk and
            // is reported interrupted from now on.
            if let Err(e) = self.flush() {
                eprintln!(
                    "gaitcast-recording: session {}: final flush failed: {e}",
                    self.meta.id
                );
            }
            if let Some(l) = self.live.take() {
                l.remove(&self.meta.id);
            }
        }
    }
}

#[allow(
    clippy::let_underscore_must_use,
    reason = "io::Write for Vec<u8> cannot fail"
)]
fn write_cell(buf: &mut Vec<u8>, cell: &Cell<'_>) {
    match cell {
        Cell::Gap => {}
        Cell::Num(v) if v.is_finite() => {
            // Display for f64 is the shortest text that reads back to the same value.
            let _ = write!(buf, "{v}");
        }
        Cell::Num(_) => {}
        Cell::Text(t) => {
            if t.contains([',', '"', '\n', '\r']) {
                buf.push(b'"');
                for b in t.bytes() {
                    if b == b'"' {
                        buf.push(b'"');
                    }
                    buf.push(b);
                }
                buf.push(b'"');
            } else {
                buf.extend_from_slice(t.as_bytes());
            }
        }
    }
}
