//! The method crate (gaitcast-method) behind the server's [`LiveModel`] / [`Trainer`] traits.
//!
//! Live estimation uses [`PhaseMethod::Cip`]: phase by Phase Projection on the tibia limit
//! cycle, then Kalman conditioning of the learned weight prior on the observed IMU channels
//! (thesis ch. 4); the forecast reads the conditioned weights at the phase `horizon_ms` ahead.

use std::path::Path;
use std::sync::Arc;

use anyhow::Context;
use gaitcast_library::{is_library_json, LibraryEstimator, ModelLibrary, SelectorConfig};
use gaitcast_method::{Estimator, Model, PhaseMethod, TrainConfig, Trial};
use gaitcast_recording::Recording;
use gaitcast_wire::Estimate;

use crate::models::{Progress, Trainer};
use crate::predictor::{ConditionEstimate, LegEstimate, LegEstimator, LiveModel};

/// Minutes of emulated walking the first model is trained from (per condition).
pub const FIRST_MODEL_MINUTES: f64 = 1.0;

/// The trainer linked into this build.
pub fn trainer() -> Option<Arc<dyn Trainer>> {
    Some(Arc::new(MethodTrainer))
}

/// A trained method model.
pub struct MethodModel(pub Model);

struct MethodEstimator(Box<dyn Estimator>);

fn to_estimate(g: &gaitcast_method::Gaussian) -> Estimate {
    Estimate {
        mean: g.mean,
        sd: g.sd,
    }
}

/// The method's per-sample estimate in the server's terms.
fn leg_estimate(
    est: &gaitcast_method::StepEstimate,
    condition: Option<ConditionEstimate>,
) -> LegEstimate {
    LegEstimate {
        phase: est.phase,
        phase_rate_hz: est.phase_rate_hz,
        heel_strike: est.heel_strike,
        now: est.now.iter().map(to_estimate).collect(),
        ahead: est.ahead.iter().map(to_estimate).collect(),
        condition,
    }
}

impl LegEstimator for MethodEstimator {
    fn step(&mut self, observed: &[f64]) -> LegEstimate {
        leg_estimate(&self.0.step(observed), None)
    }
}

/// A model library (issue 5): one CIP expert per walking condition, the live one chosen by
/// predictive likelihood over the last step with hysteresis (gaitcast-library).
pub struct LibraryModel(pub ModelLibrary);

struct LibraryLegEstimator(LibraryEstimator);

impl LegEstimator for LibraryLegEstimator {
    fn step(&mut self, observed: &[f64]) -> LegEstimate {
        let est = self.0.step(observed);
        let condition = ConditionEstimate {
            condition: self.0.active_condition().to_string(),
            weights: self.0.weights(),
        };
        leg_estimate(&est, Some(condition))
    }
}

impl LiveModel for LibraryModel {
    fn id(&self) -> String {
        self.0.id.clone()
    }
    fn observed_names(&self) -> Vec<String> {
        self.0
            .experts
            .first()
            .map(|e| e.model.observed_names().to_vec())
            .unwrap_or_default()
    }
    fn controlled_names(&self) -> Vec<String> {
        self.0
            .experts
            .first()
            .map(|e| e.model.controlled_names().to_vec())
            .unwrap_or_default()
    }
    fn estimator(&self, horizon_ms: f64) -> anyhow::Result<Box<dyn LegEstimator>> {
        Ok(Box::new(LibraryLegEstimator(
            self.0.estimator(PhaseMethod::Cip, horizon_ms)?,
        )))
    }
    fn to_json(&self) -> anyhow::Result<String> {
        Ok(self.0.to_json()?)
    }
}

impl LiveModel for MethodModel {
    fn id(&self) -> String {
        self.0.id().to_string()
    }
    fn observed_names(&self) -> Vec<String> {
        self.0.observed_names().to_vec()
    }
    fn controlled_names(&self) -> Vec<String> {
        self.0.controlled_names().to_vec()
    }
    fn estimator(&self, horizon_ms: f64) -> anyhow::Result<Box<dyn LegEstimator>> {
        let est = self.0.estimator(PhaseMethod::Cip, horizon_ms)?;
        Ok(Box::new(MethodEstimator(est)))
    }
    fn to_json(&self) -> anyhow::Result<String> {
        Ok(self.0.to_json()?)
    }
}

/// Trains with the method's default configuration.
pub struct MethodTrainer;

impl MethodTrainer {
    /// Trains from trials (one per leg and recording) with the default configuration.
    pub fn train(trials: &[Trial], progress: Progress<'_>) -> anyhow::Result<Arc<dyn LiveModel>> {
        let steps_hint: usize = trials.iter().map(Trial::len).sum();
        progress(
            0.5,
            &format!("training on {} trials ({steps_hint} samples)", trials.len()),
        );
        let model =
            gaitcast_method::train(trials, &TrainConfig::default()).context("training failed")?;
        progress(0.95, "saving");
        Ok(Arc::new(MethodModel(model)))
    }
}

impl Trainer for MethodTrainer {
    fn train_sessions(
        &self,
        recordings_dir: &Path,
        session_ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Arc<dyn LiveModel>> {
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

    fn train_first(&self, progress: Progress<'_>) -> anyhow::Result<Arc<dyn LiveModel>> {
        progress(0.05, "generating emulated walking");
        let trials = crate::devices_source::emulated_trials(FIRST_MODEL_MINUTES, 11)?;
        Self::train(&trials, progress)
    }

    fn train_library(
        &self,
        recordings_dir: &Path,
        session_ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Arc<dyn LiveModel>> {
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
        Ok(Arc::new(LibraryModel(lib)))
    }

    fn load(&self, json: &str) -> anyhow::Result<Arc<dyn LiveModel>> {
        if is_library_json(json) {
            return Ok(Arc::new(LibraryModel(ModelLibrary::from_json(json)?)));
        }
        Ok(Arc::new(MethodModel(Model::from_json(json)?)))
    }
}
