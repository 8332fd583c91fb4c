//! Error type of the method library.

use thiserror::Error;

/// Everything that can go wrong in training, loading or running a model.
#[derive(Debug, Error)]
pub enum MethodError {
    /// A trial lacks a channel or has inconsistent lengths.
    #[error("trial `{trial}`: {what}")]
    BadTrial { trial: String, what: String },
    /// Not enough usable steps to learn a prior.
    #[error(
        "not enough steps to train: found {found} usable steps, need at least {needed} ({detail})"
    )]
    NotEnoughSteps {
        found: usize,
        needed: usize,
        detail: String,
    },
    /// A configuration value is out of range.
    #[error("bad configuration: {0}")]
    BadConfig(String),
    /// The model file is not valid JSON or does not match the schema.
    #[error("model file is not valid: {0}")]
    ModelParse(String),
    /// The model file has a different `format` marker.
    #[error("not a gaitcast model file: format is `{0}`, expected `gaitcast-model`")]
    WrongFormat(String),
    /// The model file was written by a newer gaitcast.
    #[error("model file has format_version {found}, this build reads up to {supported}: upgrade gaitcast")]
    FutureVersion { found: u64, supported: u64 },
    /// The model file is internally inconsistent (sizes do not agree).
    #[error("model file is inconsistent: {0}")]
    ModelInconsistent(String),
    /// A matrix that must be positive definite is not.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// The requested method cannot be built from this model.
    #[error("unknown phase method `{0}` (expected one of cip, cip-polar, bip, enkf, mean, ridge, trees, cip-trees; cip-ridge was replaced by cip-trees)")]
    UnknownMethod(String),
}
