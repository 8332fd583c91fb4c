//! The model library on disk (`<models_dir>/<id>.json` + `<id>.meta.json`), the active model,
//! and background training jobs.
//!
//! The active model is swapped atomically: the pipeline checks [`ModelStore::generation`]
//! each frame and rebuilds its per-leg estimators when it changes.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

use gaitcast_library::AnyModel;
use gaitcast_wire::{ModelSummary, ServerMsg, TrainProgress, WIRE_VERSION};
use serde::{Deserialize, Serialize};

use crate::hub::Hub;
use crate::model_eval::HeldOut;

/// Reports training progress: (fraction 0..1, stage in words).
pub type Progress<'a> = &'a (dyn Fn(f64, &str) + Sync);

/// A trained model, the held-out ends of its training trials (scored after training by
/// [`crate::model_eval::evaluate`]) and what it was trained on, in words.
pub struct Trained {
    pub model: Arc<AnyModel>,
    pub held_out: Vec<HeldOut>,
    pub trained_on: String,
}

/// What trains models (the method crate and the model library behind a trait, so tests can
/// train on synthetic gait). Loading needs no trainer: [`AnyModel::from_json`] reads both
/// kinds of model file.
pub trait Trainer: Send + Sync {
    /// Trains from recorded sessions under `recordings_dir`.
    fn train_sessions(
        &self,
        recordings_dir: &Path,
        session_ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Trained>;
    /// Trains a model library (one expert per `labels.condition`) from recorded sessions.
    fn train_library(
        &self,
        recordings_dir: &Path,
        session_ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Trained>;
    /// Trains a first model from emulated walking (no recordings needed).
    fn train_first(&self, progress: Progress<'_>) -> anyhow::Result<Trained>;
}

/// `<id>.meta.json`: what the library shows about a model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelMeta {
    pub id: String,
    pub created_ms: f64,
    /// Sessions it was trained from; empty for the first model from emulated walking.
    pub sessions: Vec<String>,
    /// Held-out figures ([`gaitcast_wire::ModelEval`] for models trained by this server).
    #[serde(default)]
    pub eval: Option<serde_json::Value>,
    /// What it was trained on, in words; empty in older meta files.
    #[serde(default)]
    pub trained_on: String,
}

/// Why a model operation failed.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("no model {0:?} in the model library")]
    Unknown(String),
    #[error("model {id}: {source}")]
    Io { id: String, source: std::io::Error },
    #[error("model file {path} could not be loaded: {message}")]
    Load { path: PathBuf, message: String },
    #[error(transparent)]
    BadId(#[from] crate::ids::IdError),
    #[error("model training is not available in this build: {0}")]
    NoTrainer(String),
}

/// The model library and the active model.
pub struct ModelStore {
    dir: PathBuf,
    trainer: Option<Arc<dyn Trainer>>,
    active: RwLock<Option<Arc<AnyModel>>>,
    generation: AtomicU64,
    jobs: AtomicU64,
}

impl ModelStore {
    pub fn new(dir: PathBuf, trainer: Option<Arc<dyn Trainer>>) -> Self {
        Self {
            dir,
            trainer,
            active: RwLock::new(None),
            generation: AtomicU64::new(0),
            jobs: AtomicU64::new(0),
        }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn trainer(&self) -> Option<Arc<dyn Trainer>> {
        self.trainer.clone()
    }

    /// The active model, if any.
    pub fn active(&self) -> Option<Arc<AnyModel>> {
        self.active.read().ok().and_then(|a| a.clone())
    }

    pub fn active_id(&self) -> Option<String> {
        self.active().map(|m| m.id().to_string())
    }

    /// Changes each time the active model changes.
    pub fn generation(&self) -> u64 {
        self.generation.load(Ordering::Acquire)
    }

    /// Makes `model` the live model and remembers it in `<dir>/active`.
    pub fn set_active(&self, model: Arc<AnyModel>) -> Result<(), ModelError> {
        let id = model.id().to_string();
        if let Ok(mut a) = self.active.write() {
            *a = Some(model);
        }
        self.generation.fetch_add(1, Ordering::AcqRel);
        std::fs::create_dir_all(&self.dir)
            .and_then(|()| std::fs::write(self.dir.join("active"), &id))
            .map_err(|source| ModelError::Io { id, source })
    }

    /// Loads model `id` from the library and activates it.
    pub fn activate(&self, id: &str) -> Result<(), ModelError> {
        let model = self.load(id)?;
        self.set_active(model)
    }

    /// Loads model `id` from the library.
    pub fn load(&self, id: &str) -> Result<Arc<AnyModel>, ModelError> {
        crate::ids::validate_id("model", id)?;
        let path = self.dir.join(format!("{id}.json"));
        let json = match std::fs::read_to_string(&path) {
            Ok(j) => j,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(ModelError::Unknown(id.to_string()))
            }
            Err(source) => {
                return Err(ModelError::Io {
                    id: id.to_string(),
                    source,
                })
            }
        };
        AnyModel::from_json(&json)
            .map(Arc::new)
            .map_err(|e| ModelError::Load {
                path,
                message: e.to_string(),
            })
    }

    /// Saves a model and its metadata (temp file + rename each).
    pub fn save(&self, model: &AnyModel, meta: &ModelMeta) -> Result<(), ModelError> {
        let id = model.id().to_string();
        let io = |source| ModelError::Io {
            id: id.clone(),
            source,
        };
        std::fs::create_dir_all(&self.dir).map_err(io)?;
        let json = model.to_json().map_err(|e| ModelError::Load {
            path: self.dir.join(&id),
            message: e.to_string(),
        })?;
        write_atomic(&self.dir.join(format!("{id}.json")), json.as_bytes()).map_err(io)?;
        let meta_text =
            serde_json::to_vec_pretty(meta).map_err(|e| io(std::io::Error::other(e)))?;
        write_atomic(&self.dir.join(format!("{id}.meta.json")), &meta_text).map_err(io)
    }

    /// The library, newest first. Models without a meta file are listed with what is known.
    pub fn list(&self) -> Vec<ModelSummary> {
        let active = self.active_id();
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut out: Vec<ModelSummary> = entries
            .filter_map(Result::ok)
            .filter_map(|e| {
                let name = e.file_name().into_string().ok()?;
                let id = name.strip_suffix(".json")?;
                if id.ends_with(".meta") || crate::ids::validate_id("model", id).is_err() {
                    return None;
                }
                let meta = std::fs::read(self.dir.join(format!("{id}.meta.json")))
                    .ok()
                    .and_then(|b| serde_json::from_slice::<ModelMeta>(&b).ok());
                Some(ModelSummary {
                    id: id.to_string(),
                    created_ms: meta.as_ref().map_or(0.0, |m| m.created_ms),
                    sessions: meta.as_ref().map_or_else(Vec::new, |m| m.sessions.clone()),
                    active: active.as_deref() == Some(id),
                    trained_on: meta
                        .as_ref()
                        .map_or_else(String::new, |m| m.trained_on.clone()),
                    eval: meta.and_then(|m| m.eval),
                    error: None,
                })
            })
            .collect();
        out.sort_by(|a, b| {
            b.created_ms
                .total_cmp(&a.created_ms)
                .then_with(|| a.id.cmp(&b.id))
        });
        out
    }

    /// The model id remembered in `<dir>/active`, if its file still exists.
    pub fn remembered_active(&self) -> Option<String> {
        let id = std::fs::read_to_string(self.dir.join("active")).ok()?;
        let id = id.trim().to_string();
        self.dir.join(format!("{id}.json")).is_file().then_some(id)
    }

    /// A fresh job id.
    pub fn next_job_id(&self) -> String {
        let n = self.jobs.fetch_add(1, Ordering::Relaxed) + 1;
        format!("train-{n}-{}", gaitcast_wire::now_ms() as u64)
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// What a training job trains from.
#[derive(Debug, Clone)]
pub enum TrainSource {
    /// Emulated walking (first start).
    Emulated,
    /// Recorded sessions; with `library`, one expert per condition label.
    Sessions {
        recordings_dir: PathBuf,
        ids: Vec<String>,
        library: bool,
    },
}

/// Runs a training job on a named background thread, reporting progress to the hub. When it
/// succeeds the model is scored on its held-out data (forecasts `horizon_ms` ahead, as live),
/// saved with the figures and, if `activate`, made live.
pub fn spawn_training(
    store: Arc<ModelStore>,
    hub: Arc<Hub>,
    job_id: String,
    source: TrainSource,
    activate: bool,
    horizon_ms: f64,
) -> Result<(), ModelError> {
    let trainer = store
        .trainer()
        .ok_or_else(|| ModelError::NoTrainer("the method crate's trainer is not linked".into()))?;
    let thread_job = job_id.clone();
    std::thread::Builder::new()
        .name("gaitcast-train".into())
        .spawn(move || {
            let job = Job {
                id: &thread_job,
                activate,
                horizon_ms,
            };
            run_training(&store, &hub, &*trainer, &job, &source);
        })
        .map_err(|source| ModelError::Io { id: job_id, source })?;
    Ok(())
}

/// What a training job was asked for.
struct Job<'a> {
    id: &'a str,
    activate: bool,
    horizon_ms: f64,
}

/// Scores `model` on `held_out` ([`crate::model_eval`]), reporting progress from 0.6 to 0.95.
fn evaluate_held_out(
    model: &AnyModel,
    held_out: &[HeldOut],
    horizon_ms: f64,
    progress: Progress<'_>,
) -> anyhow::Result<serde_json::Value> {
    progress(0.6, "scoring the held-out data");
    let report = |done: f64| {
        progress(
            0.6 + 0.35 * done,
            &format!("scoring the held-out data ({:.0} %)", 100.0 * done),
        );
    };
    let eval = crate::model_eval::evaluate(model, held_out, horizon_ms, &report)?;
    Ok(serde_json::to_value(eval)?)
}

fn run_training(
    store: &ModelStore,
    hub: &Hub,
    trainer: &dyn Trainer,
    job: &Job<'_>,
    source: &TrainSource,
) {
    let (job_id, activate, horizon_ms) = (job.id, job.activate, job.horizon_ms);
    let send = |fraction: f64, stage: &str, model_id: Option<String>, error: Option<String>| {
        hub.event(ServerMsg::Train {
            v: WIRE_VERSION,
            progress: TrainProgress {
                job_id: job_id.to_string(),
                fraction,
                stage: stage.to_string(),
                model_id,
                error,
            },
        });
    };
    let progress = |fraction: f64, stage: &str| send(fraction.clamp(0.0, 1.0), stage, None, None);
    send(0.0, "starting", None, None);
    let (trained, sessions) = match source {
        TrainSource::Emulated => (trainer.train_first(&progress), Vec::new()),
        TrainSource::Sessions {
            recordings_dir,
            ids,
            library: false,
        } => (
            trainer.train_sessions(recordings_dir, ids, &progress),
            ids.clone(),
        ),
        TrainSource::Sessions {
            recordings_dir,
            ids,
            library: true,
        } => (
            trainer.train_library(recordings_dir, ids, &progress),
            ids.clone(),
        ),
    };
    let outcome = trained.and_then(|trained| {
        let model = trained.model;
        let eval = evaluate_held_out(&model, &trained.held_out, horizon_ms, &progress)?;
        progress(0.97, "saving");
        let meta = ModelMeta {
            id: model.id().to_string(),
            created_ms: gaitcast_wire::now_ms(),
            sessions,
            eval: Some(eval),
            trained_on: trained.trained_on,
        };
        store.save(&model, &meta)?;
        if activate {
            store.set_active(Arc::clone(&model))?;
        }
        Ok(model.id().to_string())
    });
    match outcome {
        Ok(id) => {
            tracing::info!(job_id, model_id = %id, "training finished");
            send(1.0, "done", Some(id), None);
        }
        Err(e) => {
            let message = format!("{e:#}");
            tracing::error!(job_id, %message, "training failed");
            send(1.0, "failed", None, Some(message));
        }
    }
}
