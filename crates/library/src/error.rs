//! Error type of the model library.

use thiserror::Error;

/// Everything that can go wrong when training, loading or running a model library.
#[derive(Debug, Error)]
pub enum LibraryError {
    /// Training or running an expert failed in the method crate.
    #[error("expert `{condition}`: {source}")]
    Expert {
        condition: String,
        #[source]
        source: gaitcast_method::MethodError,
    },
    /// A method-crate error outside any one expert.
    #[error(transparent)]
    Method(#[from] gaitcast_method::MethodError),
    /// No labelled trials, an empty label, or similar.
    #[error("cannot build a model library: {0}")]
    BadInput(String),
    /// The library file is not valid JSON or does not match the schema.
    #[error("model library file is not valid: {0}")]
    Parse(String),
    /// The file has a different `format` marker.
    #[error("not a gaitcast model library: format is `{0}`, expected `gaitcast-model-library`")]
    WrongFormat(String),
    /// Written by a newer gaitcast.
    #[error("model library has format_version {found}, this build reads up to {supported}: upgrade gaitcast")]
    FutureVersion { found: u64, supported: u64 },
    /// The experts do not agree with each other (channels, rate) or the selector is out of range.
    #[error("model library is inconsistent: {0}")]
    Inconsistent(String),
}
