//! Streaming session downloads: the export runs on a blocking thread and hands the body to
//! the connection in [`CHUNK_BYTES`] pieces through a bounded channel ([`QUEUED_CHUNKS`]),
//! so a download holds at most about 0.5 MB however long the session is. A client that
//! stops reading stalls the export thread (it waits on the full channel); a client that goes
//! away ends it (the next send fails).
//!
//! Before the body starts, samples.csv is read through once to count damaged rows (they go in
//! the `X-Gaitcast-Damaged-Rows` header). A zip, a C3D and an OpenSim .sto are built whole in
//! an unlinked temporary file under the recordings folder first (the zip format needs to
//! seek; a C3D or .sto that cannot be written, e.g. too many events for the C3D parameter
//! section, is then a clear `422` before the body rather than a cut transfer), and streamed
//! from it.

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll};

use axum::body::{Body, Bytes};
use axum::http::StatusCode;
use gaitcast_recording::{RecordingError, SamplesReport, SessionMeta};
use tokio::sync::{mpsc, oneshot};

use crate::error::{ApiFailure, ApiResult};

/// Bytes per body chunk.
pub const CHUNK_BYTES: usize = 64 * 1024;
/// Chunks waiting for the connection at most.
pub const QUEUED_CHUNKS: usize = 8;

/// A download and `gaitcast export` format (docs/interop.md).
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// samples.csv (readable rows)
    Csv,
    /// MCAP with JSON channels and units (Foxglove, PlotJuggler, Python `mcap`)
    Mcap,
    /// zip of the folder plus the MCAP
    Zip,
    /// C3D: analog channels with units, events, subject and labels as parameters
    C3d,
    /// OpenSim storage: per-leg forces measured and predicted, with a time column
    Sto,
}

impl Format {
    pub fn ext(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Mcap => "mcap",
            Format::Zip => "zip",
            Format::C3d => "c3d",
            Format::Sto => "sto",
        }
    }
    /// Whether the export is built in a temporary file before the body starts.
    fn staged(self) -> bool {
        matches!(self, Format::Zip | Format::C3d | Format::Sto)
    }
    /// Writes `dir`'s session in this format to `out` (the one dispatch behind the download
    /// and `gaitcast export`).
    pub fn write_to<W: std::io::Write + std::io::Seek>(
        self,
        dir: &std::path::Path,
        meta: &SessionMeta,
        out: W,
    ) -> Result<SamplesReport, RecordingError> {
        match self {
            Format::Csv => {
                let mut out = out;
                gaitcast_recording::export_csv_stream(dir, meta, &mut out)
            }
            Format::Mcap => gaitcast_recording::export_mcap_stream(dir, meta, out),
            Format::Zip => gaitcast_recording::export_zip_to(dir, meta, out),
            Format::C3d => gaitcast_recording::export_c3d_stream(dir, meta, out),
            Format::Sto => gaitcast_recording::export_sto_stream(dir, meta, out),
        }
    }
    pub fn content_type(self) -> &'static str {
        match self {
            Format::Csv => "text/csv; charset=utf-8",
            Format::Mcap => "application/octet-stream",
            Format::Zip => "application/zip",
            Format::C3d => "application/octet-stream",
            Format::Sto => "text/plain; charset=utf-8",
        }
    }
}

type Chunk = Result<Bytes, std::io::Error>;

/// A response body fed by the export thread.
struct ChannelBody(mpsc::Receiver<Chunk>);

impl http_body::Body for ChannelBody {
    type Data = Bytes;
    type Error = std::io::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, std::io::Error>>> {
        self.0
            .poll_recv(cx)
            .map(|chunk| chunk.map(|c| c.map(http_body::Frame::data)))
    }
}

/// `Write` into the body channel, [`CHUNK_BYTES`] at a time (blocking: export thread only).
struct ChannelWriter {
    tx: mpsc::Sender<Chunk>,
    buf: Vec<u8>,
}

impl ChannelWriter {
    fn new(tx: mpsc::Sender<Chunk>) -> Self {
        Self {
            tx,
            buf: Vec::with_capacity(CHUNK_BYTES),
        }
    }

    fn send_buf(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let chunk = Bytes::from(std::mem::replace(
            &mut self.buf,
            Vec::with_capacity(CHUNK_BYTES),
        ));
        self.tx.blocking_send(Ok(chunk)).map_err(|_| {
            std::io::Error::new(
                std::io::ErrorKind::BrokenPipe,
                "the client went away during the download",
            )
        })
    }
}

impl Write for ChannelWriter {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        let room = CHUNK_BYTES - self.buf.len();
        let n = data.len().min(room);
        self.buf.extend_from_slice(&data[..n]);
        if self.buf.len() >= CHUNK_BYTES {
            self.send_buf()?;
        }
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.send_buf()
    }
}

/// Starts exporting session `meta` (folder `dir`) as `format`; returns the row counts (for
/// the headers) once the body is about to start, and the body. `tmp_dir` holds the staged
/// file of a zip, C3D or .sto.
pub async fn start(
    dir: PathBuf,
    meta: SessionMeta,
    format: Format,
    tmp_dir: PathBuf,
) -> ApiResult<(SamplesReport, Body)> {
    let (tx, rx) = mpsc::channel::<Chunk>(QUEUED_CHUNKS);
    let (head_tx, head_rx) = oneshot::channel::<ApiResult<SamplesReport>>();
    let id = meta.id.clone();
    tokio::task::spawn_blocking(move || {
        let mut out = ChannelWriter::new(tx.clone());
        let result = export(&dir, &meta, format, &tmp_dir, head_tx, &mut out);
        let ended = result.and_then(|()| out.flush().map_err(|e| io_err(&meta.id, e)));
        if let Err(e) = ended {
            tracing::warn!(session = %meta.id, error = %e, "download ended early");
            // Aborts the body: the client sees a cut transfer, never a complete-looking one.
            let _client_gone = tx.blocking_send(Err(std::io::Error::other(e.to_string())));
        }
    });
    let report = head_rx.await.map_err(|_| {
        ApiFailure::internal(format!(
            "the export of session {id} ended before it started"
        ))
    })??;
    Ok((report, Body::new(ChannelBody(rx))))
}

fn io_err(id: &str, source: std::io::Error) -> RecordingError {
    RecordingError::Io {
        path: format!("{id} (download)").into(),
        source,
    }
}

/// How a failure before the body starts is answered.
fn failure_before_body(id: &str, e: &RecordingError) -> ApiFailure {
    if crate::recorder::is_no_space(e) {
        return ApiFailure::new(
            StatusCode::INSUFFICIENT_STORAGE,
            format!("no space to build the download of session {id}: {e}"),
        );
    }
    match e {
        RecordingError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            ApiFailure::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                format!("session {id} cannot be read: {e}"),
            )
        }
        RecordingError::Channel { .. } => ApiFailure::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("session {id} cannot be exported in this format: {e}"),
        ),
        RecordingError::Io { .. } | RecordingError::Mcap(_) | RecordingError::Zip(_) => {
            ApiFailure::internal(format!("could not export session {id}: {e}"))
        }
        _ => ApiFailure::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("session {id} cannot be read: {e}"),
        ),
    }
}

/// Runs on the export thread: counts (or builds the staged file), answers `head_tx`, streams.
fn export(
    dir: &std::path::Path,
    meta: &SessionMeta,
    format: Format,
    tmp_dir: &std::path::Path,
    head_tx: oneshot::Sender<ApiResult<SamplesReport>>,
    out: &mut ChannelWriter,
) -> Result<(), RecordingError> {
    let prepared = if format.staged() {
        build_staged(dir, meta, format, tmp_dir).map(|(report, file)| (report, Some(file)))
    } else {
        gaitcast_recording::export::scan_samples(dir, meta).map(|report| (report, None))
    };
    let (report, staged) = match prepared {
        Ok(p) => p,
        Err(e) => {
            let _request_may_be_gone = head_tx.send(Err(failure_before_body(&meta.id, &e)));
            return Ok(());
        }
    };
    if head_tx.send(Ok(report)).is_err() {
        return Ok(()); // the request was dropped
    }
    match (format, staged) {
        (_, Some(mut file)) => std::io::copy(&mut file, out)
            .map(|_| ())
            .map_err(|e| io_err(&meta.id, e)),
        (Format::Csv, None) => gaitcast_recording::export_csv_stream(dir, meta, out).map(|_| ()),
        (Format::Mcap, None) => gaitcast_recording::export_mcap_stream(dir, meta, out).map(|_| ()),
        (Format::Zip | Format::C3d | Format::Sto, None) => Ok(()),
    }
}

static TMP_SEQ: AtomicU64 = AtomicU64::new(0);

/// The zip, C3D or .sto of the session in a temporary file that is already unlinked
/// (nothing is left behind whatever happens), rewound.
fn build_staged(
    dir: &std::path::Path,
    meta: &SessionMeta,
    format: Format,
    tmp_dir: &std::path::Path,
) -> Result<(SamplesReport, File), RecordingError> {
    let n = TMP_SEQ.fetch_add(1, Ordering::Relaxed);
    let path = tmp_dir.join(format!(
        ".download-{}-{n}.{}.tmp",
        std::process::id(),
        format.ext()
    ));
    let io = |source| RecordingError::Io {
        path: path.clone(),
        source,
    };
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create_new(true)
        .open(&path)
        .map_err(io)?;
    std::fs::remove_file(&path).map_err(io)?;
    let report = {
        let mut buffered = std::io::BufWriter::with_capacity(CHUNK_BYTES, &mut file);
        let report = format.write_to(dir, meta, &mut buffered)?;
        buffered.flush().map_err(io)?;
        report
    };
    file.seek(SeekFrom::Start(0)).map_err(io)?;
    Ok((report, file))
}
