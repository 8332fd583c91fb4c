//! The one error type of this crate: every variant says what was wrong and where.

use std::path::PathBuf;

/// What went wrong reading, writing, exporting or importing a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A session id that could name something outside the recordings root, or is malformed.
    #[error("invalid recording id {id:?}: {reason}")]
    InvalidId { id: String, reason: &'static str },

    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },

    #[error("{}: invalid session metadata: {source}", path.display())]
    Meta {
        path: PathBuf,
        source: serde_json::Error,
    },

    #[error("{}: format_version {found} is newer than this build reads ({supported}); upgrade gaitcast", path.display())]
    FutureVersion {
        path: PathBuf,
        found: u32,
        supported: u32,
    },

    /// Malformed samples.csv: `line` is 1-based; `column` is `"<index> (<name>)"` when known.
    #[error("{}: line {line}{}: {message}", path.display(), column.as_ref().map(|c| format!(", column {c}")).unwrap_or_default())]
    Csv {
        path: PathBuf,
        line: u64,
        column: Option<String>,
        message: String,
    },

    #[error("session folder {} already exists; refusing to overwrite a recording", .0.display())]
    Exists(PathBuf),

    #[error("invalid column list: {0}")]
    Columns(String),

    #[error("row has {got} cells but the recording was created with {expected} columns")]
    RowLength { expected: usize, got: usize },

    #[error("raw frame of {len} bytes is longer than the 65535 a frames.bin record can hold")]
    FrameTooLong { len: usize },

    #[error("recording {id}: {message}")]
    Channel { id: String, message: String },

    #[error("import map {}: {message}", path.display())]
    Map { path: PathBuf, message: String },

    #[error("{}: {message}", path.display())]
    Import { path: PathBuf, message: String },

    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),

    #[error("zip export: {0}")]
    Zip(#[from] zip::result::ZipError),
}

pub type Result<T, E = RecordingError> = std::result::Result<T, E>;

/// Attach a path to an I/O error.
pub(crate) fn io_at(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> RecordingError {
    let path = path.into();
    move |source| RecordingError::Io { path, source }
}

impl RecordingError {
    /// The I/O error underneath, if this is one (a file write, or an MCAP write to its file).
    pub fn io_error(&self) -> Option<&std::io::Error> {
        match self {
            RecordingError::Io { source, .. } => Some(source),
            RecordingError::Mcap(mcap::McapError::Io(e)) => Some(e),
            _ => None,
        }
    }
}
