//! Errors of the evaluation and report.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Method(#[from] gaitcast_method::MethodError),
    #[error(transparent)]
    Library(#[from] gaitcast_library::LibraryError),
    /// The gait generator refused a condition.
    #[error("emulator: {0}")]
    Emulator(String),
    #[error("{0}")]
    Input(String),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("plot {}: {message}", path.display())]
    Plot { path: PathBuf, message: String },
}
