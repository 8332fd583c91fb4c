//! The model trainer linked into this build: the method crate's training (single models) and
//! the model library's (one expert per condition label), behind [`Trainer`]. What it trains
//! runs live through [`crate::live_model`].

use std::path::Path;
use std::sync::Arc;

use anyhow::Context;
use gaitcast_library::{AnyModel, ModelLibrary, SelectorConfig};
use gaitcast_method::orientation::detect_shank_axes;
use gaitcast_method::{TrainConfig, Trial};
use gaitcast_recording::Recording;

use crate::live_model::LAB_AXES;
use crate::model_eval::{split, split_labelled, HOLDOUT_FRACTION};
use crate::models::{Progress, Trained, Trainer};

/// Forecast horizon (ms) of the ridge and the boosted trees every single model is trained with: the
/// server's default `--horizon-ms`. At another horizon the live path runs `cip` alone
/// (`Model::live_method`).
pub const REGRESSOR_HORIZON_MS: f64 = 100.0;

/// Minutes of emulated walking the first model is trained from (per condition).
pub const FIRST_MODEL_MINUTES: f64 = 1.0;

/// The trainer linked into this build.
pub fn trainer() -> Option<Arc<dyn Trainer>> {
    Some(Arc::new(MethodTrainer))
}

/// The configuration the server trains with: the method's shipped configuration
/// ([`TrainConfig::default_for`]: the settings grouped cross-validation chose on real
/// recordings, with the accelerometer channels when every training trial has raw IMU axes),
/// except that the accelerometer channels are left out unless every trial's shank axes, as
/// `detect_shank_axes` finds them, are the [`LAB_AXES`] the live path maps the IMU with: a
/// model trained in another frame would be fed other axes live than it was trained on.
pub fn live_config<'a>(trials: impl IntoIterator<Item = &'a Trial> + Clone) -> TrainConfig {
    let mut cfg = TrainConfig::default_for(trials.clone());
    if !cfg.extra_observed.is_empty()
        && !trials
            .into_iter()
            .all(|t| detect_shank_axes(t).is_ok_and(|a| a == LAB_AXES))
    {
        cfg.extra_observed.clear();
    }
    cfg
}

/// Trains with [`live_config`] (and the ridge and the boosted trees for [`REGRESSOR_HORIZON_MS`], so the model
/// runs live as `cip-trees`) on all but the held-out end of each trial
/// ([`crate::model_eval`]).
pub struct MethodTrainer;

/// Words for the sessions a model is trained from.
fn sessions_text(ids: &[String]) -> String {
    format!("{} recorded session(s): {}", ids.len(), ids.join(", "))
}

impl MethodTrainer {
    /// Holds out the end of each trial (one per leg and recording) and trains on the rest
    /// with the shipped configuration ([`live_config`] of the training part).
    pub fn train(
        trials: &[Trial],
        trained_on: String,
        progress: Progress<'_>,
    ) -> anyhow::Result<Trained> {
        let parts = split(trials)?;
        let samples: usize = parts.train.iter().map(Trial::len).sum();
        progress(
            0.5,
            &format!(
                "training on {} trials ({samples} samples; the last {:.0} % of each held out)",
                parts.train.len(),
                100.0 * HOLDOUT_FRACTION
            ),
        );
        let model = gaitcast_method::regress::train_with_regressors(
            &parts.train,
            &live_config(&parts.train),
            REGRESSOR_HORIZON_MS,
        )
        .context("training failed")?;
        Ok(Trained {
            model: Arc::new(AnyModel::Single(Box::new(model))),
            held_out: parts.held_out,
            trained_on,
        })
    }
}

impl Trainer for MethodTrainer {
    fn train_sessions(
        &self,
        recordings_dir: &Path,
        session_ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Trained> {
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
        Self::train(&trials, sessions_text(session_ids), progress)
    }

    fn train_first(&self, progress: Progress<'_>) -> anyhow::Result<Trained> {
        progress(0.05, "generating emulated walking");
        let trials = crate::devices_source::emulated_trials(FIRST_MODEL_MINUTES, 11)?;
        let text = format!("emulated level walking, {FIRST_MODEL_MINUTES:.0} min (no recordings)");
        Self::train(&trials, text, progress)
    }

    fn train_library(
        &self,
        recordings_dir: &Path,
        session_ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Trained> {
        let mut recordings = Vec::new();
        for (i, id) in session_ids.iter().enumerate() {
            progress(
                0.4 * i as f64 / session_ids.len().max(1) as f64,
                &format!("reading session {id}"),
            );
            let dir = gaitcast_recording::session_dir(recordings_dir, id)?;
            recordings.push(Recording::open(&dir).with_context(|| format!("session {id}"))?);
        }
        let (labelled, held_out) = split_labelled(&recordings)?;
        progress(
            0.5,
            &format!(
                "training one expert per condition from {} sessions (the last {:.0} % of each trial held out)",
                recordings.len(),
                100.0 * HOLDOUT_FRACTION
            ),
        );
        let lib = ModelLibrary::train(
            &labelled,
            &live_config(labelled.iter().map(|t| &t.trial)),
            SelectorConfig::default(),
        )
        .context("training the model library failed")?;
        let trained_on = format!(
            "model library ({}) from {}",
            lib.conditions().join(", "),
            sessions_text(session_ids)
        );
        Ok(Trained {
            model: Arc::new(AnyModel::Library(Box::new(lib))),
            held_out,
            trained_on,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_method::orientation::ACC_CHANNELS;

    /// Emulated walking trials with the emulator's raw IMU axes (docs/protocol.md frame);
    /// `ap_flip` negates the antero-posterior accelerometer axis (a mount the live path's
    /// fixed axes would read wrongly).
    fn trials_with_raw_axes(ap_flip: f64) -> Vec<Trial> {
        crate::devices_source::emulated_trials_with_raw_axes(0.5, 3, ap_flip).1
    }

    /// The server trains with the cross-validated defaults; the accelerometer channels only
    /// when every trial has raw axes in the frame the live path maps (else the live model
    /// would be fed other axes than it was trained on).
    #[test]
    fn the_server_trains_with_the_shipped_settings_and_acc_only_in_the_live_frame() {
        let plain = crate::devices_source::emulated_trials(0.5, 3).expect("emulated trials");
        let cfg = live_config(&plain);
        assert_eq!(cfg, TrainConfig::default());
        assert_eq!(cfg.carryover_per_cycle, 0.6);
        assert_eq!(cfg.output_sd_scale, 2.7);
        assert_eq!(cfg.obs_noise_scale, 30.0);
        assert!(cfg.extra_observed.is_empty());

        let lab = trials_with_raw_axes(1.0);
        let cfg = live_config(&lab);
        let want: Vec<String> = ACC_CHANNELS.iter().map(|s| s.to_string()).collect();
        assert_eq!(cfg.extra_observed, want);
        assert_eq!(TrainConfig::default_for(&lab).extra_observed, want);

        let mixed: Vec<Trial> = lab.iter().take(1).chain(&plain[1..]).cloned().collect();
        assert!(live_config(&mixed).extra_observed.is_empty());
        assert!(TrainConfig::default_for(&mixed).extra_observed.is_empty());

        let flipped = trials_with_raw_axes(-1.0);
        assert_eq!(TrainConfig::default_for(&flipped).extra_observed, want);
        assert!(live_config(&flipped).extra_observed.is_empty());
    }

    /// A model that observes the accelerometer channels is scored on held-out data that
    /// carries them too (they are derived from the raw axes as at training).
    #[test]
    fn a_model_observing_the_accelerometer_is_scored_on_its_held_out_data() {
        let trials = trials_with_raw_axes(1.0);
        let trained =
            MethodTrainer::train(&trials, "lab axes".into(), &|_, _| {}).expect("trained");
        let observed = trained.model.observed_names();
        assert!(
            ACC_CHANNELS
                .iter()
                .all(|a| observed.iter().any(|o| o.ends_with(a))),
            "{observed:?}"
        );
        let eval = crate::model_eval::evaluate(&trained.model, &trained.held_out, 100.0, &|_| {})
            .expect("scored");
        let heel = eval.channels.get("heel_counts").expect("heel scored");
        assert!(heel.nrmse.is_some_and(|v| v > 0.0 && v < 1.0), "{heel:?}");
        // the server's models carry boosted trees for its default horizon, so they run and are
        // scored as cip-trees; at another horizon as cip
        assert_eq!(eval.method, "cip-trees");
        assert_eq!(
            trained.model.live_method(REGRESSOR_HORIZON_MS),
            gaitcast_method::PhaseMethod::CipTrees
        );
        assert_eq!(
            trained.model.live_method(250.0),
            gaitcast_method::PhaseMethod::Cip
        );
    }
}
