//! The model trainer linked into this build: the method crate's training (single models) and
//! the model library's (one expert per condition label), behind [`Trainer`]. What it trains
//! runs live through [`crate::live_model`].

use std::path::Path;
use std::sync::Arc;

use anyhow::Context;
use gaitcast_library::{AnyModel, ModelLibrary, SelectorConfig};
use gaitcast_method::{TrainConfig, Trial};
use gaitcast_recording::Recording;

use crate::models::{Progress, Trainer};

/// Minutes of emulated walking the first model is trained from (per condition).
pub const FIRST_MODEL_MINUTES: f64 = 1.0;

/// The trainer linked into this build.
pub fn trainer() -> Option<Arc<dyn Trainer>> {
    Some(Arc::new(MethodTrainer))
}

/// Trains with the method's default configuration.
pub struct MethodTrainer;

impl MethodTrainer {
    /// Trains from trials (one per leg and recording) with the default configuration.
    pub fn train(trials: &[Trial], progress: Progress<'_>) -> anyhow::Result<Arc<AnyModel>> {
        let steps_hint: usize = trials.iter().map(Trial::len).sum();
        progress(
            0.5,
            &format!("training on {} trials ({steps_hint} samples)", trials.len()),
        );
        let model =
            gaitcast_method::train(trials, &TrainConfig::default()).context("training failed")?;
        progress(0.95, "saving");
        Ok(Arc::new(AnyModel::Single(Box::new(model))))
    }
}

impl Trainer for MethodTrainer {
    fn train_sessions(
        &self,
        recordings_dir: &Path,
        session_ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Arc<AnyModel>> {
        let mut trials = Vec::new();
        for (i, id) in session_ids.iter().enumerate() {
            progress(
                0.4 * i as f64 / session_ids.len().max(1) as f64,
                &format!("reading session {id}"),
            );
            let dir = gaitcast_recording::session_dir(recordings_dir, id)?;
            let rec = Recording::open(&dir).with_context(|| format!("session {id}"))?;
            trials.extend(rec.trials().with_context(|| format!("session {id}"))?);
        }
        Self::train(&trials, progress)
    }

    fn train_first(&self, progress: Progress<'_>) -> anyhow::Result<Arc<AnyModel>> {
        progress(0.05, "generating emulated walking");
        let trials = crate::devices_source::emulated_trials(FIRST_MODEL_MINUTES, 11)?;
        Self::train(&trials, progress)
    }

    fn train_library(
        &self,
        recordings_dir: &Path,
        session_ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Arc<AnyModel>> {
        let mut recordings = Vec::new();
        for (i, id) in session_ids.iter().enumerate() {
            progress(
                0.4 * i as f64 / session_ids.len().max(1) as f64,
                &format!("reading session {id}"),
            );
            let dir = gaitcast_recording::session_dir(recordings_dir, id)?;
            recordings.push(Recording::open(&dir).with_context(|| format!("session {id}"))?);
        }
        progress(
            0.5,
            &format!(
                "training one expert per condition from {} sessions",
                recordings.len()
            ),
        );
        let lib = ModelLibrary::train_from_recordings(
            &recordings,
            &TrainConfig::default(),
            SelectorConfig::default(),
        )
        .context("training the model library failed")?;
        progress(0.95, "saving");
        Ok(Arc::new(AnyModel::Library(Box::new(lib))))
    }
}
