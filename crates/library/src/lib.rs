//! A library of per-condition models (level, incline, stairs, ...) and a live selector that
//! recognises the walking mode (thesis 6.2.2, "continuous activity switching via
//! mixtures of symbiotic controllers").
//!
//! ```text
//! labelled sessions --group by labels.condition--> one gaitcast-model per condition
//!                   --> ModelLibrary (versioned JSON, "gaitcast-model-library")
//! live: observed sample --> every expert's estimator (own phase z_k)
//!       --> prior predictive log-likelihood of the observed DOFs at z_k, windowed over a stride
//!       --> softmax weights + hysteretic active expert --> active estimate (or blend)
//! ```
//!
//! The condition experiments that exercise it on emulated walking are in `gaitcast-eval`.

// Index loops mirror the equations (observed DOF d, expert k, sample k), as in gaitcast-method.
#![allow(clippy::needless_range_loop)]

mod error;
pub mod estimator;
pub mod library;
pub mod predictive;
pub mod selector;

pub use error::LibraryError;
pub use estimator::LibraryEstimator;
pub use library::{
    is_library_json, normalise_label, AnyModel, Expert, LabelledTrial, ModelLibrary,
    LIBRARY_FORMAT, LIBRARY_FORMAT_VERSION,
};
pub use selector::{SelectionMode, SelectorConfig};
