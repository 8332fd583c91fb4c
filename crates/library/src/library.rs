//! The model library: one expert [`Model`] per walking condition, and its versioned file.
//!
//! File (JSON): `{"format": "gaitcast-model-library", "format_version": 1, "id": ...,
//! "selector": {..}, "experts": [{"condition": "level", "model": <model file>}, ...]}`.
//! Each expert's `model` is exactly a `gaitcast-model` file and is loaded with
//! [`Model::from_json`], so every check of a single model file applies to each expert.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use gaitcast_method::{train, Estimator, Model, PhaseMethod, TrainConfig, Trial};

use crate::estimator::LibraryEstimator;
use crate::selector::SelectorConfig;
use crate::LibraryError;

/// Marker in the `format` field of a library file.
pub const LIBRARY_FORMAT: &str = "gaitcast-model-library";
/// Version this build writes; it reads versions <= this.
pub const LIBRARY_FORMAT_VERSION: u64 = 1;

/// One expert: the condition label and its model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Expert {
    /// Normalised label (trimmed, lower case), e.g. "level", "incline", "stairs".
    pub condition: String,
    pub model: Model,
}

/// A trial with its condition label (from `SessionLabels::condition`).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledTrial {
    pub condition: String,
    pub trial: Trial,
}

/// The library: experts in a fixed order (sorted by condition label) and the selector's
/// settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelLibrary {
    pub format: String,
    pub format_version: u64,
    pub id: String,
    pub selector: SelectorConfig,
    pub experts: Vec<Expert>,
}

/// Normalises a condition label: trimmed, lower case. Empty labels are refused by callers.
pub fn normalise_label(label: &str) -> String {
    label.trim().to_lowercase()
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

impl ModelLibrary {
    /// A library from already trained experts (labels normalised; must be unique and agree on
    /// channels and sample rate).
    pub fn from_experts(
        mut experts: Vec<Expert>,
        selector: SelectorConfig,
    ) -> Result<ModelLibrary, LibraryError> {
        for e in &mut experts {
            e.condition = normalise_label(&e.condition);
        }
        experts.sort_by(|a, b| a.condition.cmp(&b.condition));
        let mut lib = ModelLibrary {
            format: LIBRARY_FORMAT.into(),
            format_version: LIBRARY_FORMAT_VERSION,
            id: String::new(),
            selector,
            experts,
        };
        lib.check()?;
        let ids: Vec<&str> = lib.experts.iter().map(|e| e.model.id.as_str()).collect();
        let key = format!(
            "{}|{}",
            ids.join(","),
            serde_json::to_string(&lib.selector).map_err(|e| LibraryError::Parse(e.to_string()))?
        );
        lib.id = format!("lib-{:016x}", fnv1a(key.as_bytes()));
        Ok(lib)
    }

    /// Trains one expert per condition label from labelled trials (thesis 4.1 training for
    /// each group; every group needs enough steps on its own).
    pub fn train(
        trials: &[LabelledTrial],
        cfg: &TrainConfig,
        selector: SelectorConfig,
    ) -> Result<ModelLibrary, LibraryError> {
        if trials.is_empty() {
            return Err(LibraryError::BadInput("no labelled trials".into()));
        }
        let mut groups: BTreeMap<String, Vec<Trial>> = BTreeMap::new();
        for t in trials {
            let label = normalise_label(&t.condition);
            if label.is_empty() {
                return Err(LibraryError::BadInput(format!(
                    "trial `{}` has no condition label (set the session's labels.condition)",
                    t.trial.name
                )));
            }
            groups.entry(label).or_default().push(t.trial.clone());
        }
        let mut experts = Vec::with_capacity(groups.len());
        for (condition, ts) in groups {
            let model = train(&ts, cfg).map_err(|source| LibraryError::Expert {
                condition: condition.clone(),
                source,
            })?;
            experts.push(Expert { condition, model });
        }
        ModelLibrary::from_experts(experts, selector)
    }

    /// The condition labels, in expert order.
    pub fn conditions(&self) -> Vec<&str> {
        self.experts.iter().map(|e| e.condition.as_str()).collect()
    }

    /// The expert of a condition.
    pub fn expert(&self, condition: &str) -> Option<&Model> {
        let c = normalise_label(condition);
        self.experts
            .iter()
            .find(|e| e.condition == c)
            .map(|e| &e.model)
    }

    /// A live estimator running every expert with `method` and a forecast `horizon_ms` ahead.
    pub fn estimator(
        &self,
        method: PhaseMethod,
        horizon_ms: f64,
    ) -> Result<LibraryEstimator, LibraryError> {
        LibraryEstimator::new(self, method, horizon_ms)
    }

    /// The library file (pretty JSON).
    pub fn to_json(&self) -> Result<String, LibraryError> {
        serde_json::to_string_pretty(self).map_err(|e| LibraryError::Parse(e.to_string()))
    }

    /// Loads a library file: the `format` marker and version first, then every expert as a
    /// model file, then the consistency of the experts. Malformed JSON reports line and
    /// column; a bad expert reports its index and condition.
    pub fn from_json(s: &str) -> Result<ModelLibrary, LibraryError> {
        let v: serde_json::Value = serde_json::from_str(s).map_err(|e| {
            LibraryError::Parse(format!("{e} (line {}, column {})", e.line(), e.column()))
        })?;
        let format = v
            .get("format")
            .and_then(|f| f.as_str())
            .unwrap_or("<missing>");
        if format != LIBRARY_FORMAT {
            return Err(LibraryError::WrongFormat(format.to_string()));
        }
        let ver = v
            .get("format_version")
            .and_then(|f| f.as_u64())
            .ok_or_else(|| LibraryError::Parse("missing or non-integer `format_version`".into()))?;
        if ver > LIBRARY_FORMAT_VERSION {
            return Err(LibraryError::FutureVersion {
                found: ver,
                supported: LIBRARY_FORMAT_VERSION,
            });
        }
        let id = v
            .get("id")
            .and_then(|f| f.as_str())
            .ok_or_else(|| LibraryError::Parse("missing string `id`".into()))?
            .to_string();
        let selector: SelectorConfig = match v.get("selector") {
            Some(sel) => serde_json::from_value(sel.clone())
                .map_err(|e| LibraryError::Parse(format!("`selector`: {e}")))?,
            None => SelectorConfig::default(),
        };
        let arr = v
            .get("experts")
            .and_then(|e| e.as_array())
            .ok_or_else(|| LibraryError::Parse("missing array `experts`".into()))?;
        let mut experts = Vec::with_capacity(arr.len());
        for (i, e) in arr.iter().enumerate() {
            let condition = e
                .get("condition")
                .and_then(|c| c.as_str())
                .ok_or_else(|| {
                    LibraryError::Parse(format!("experts[{i}]: missing string `condition`"))
                })?
                .to_string();
            let mv = e.get("model").ok_or_else(|| {
                LibraryError::Parse(format!("experts[{i}] (`{condition}`): missing `model`"))
            })?;
            let model =
                Model::from_json(&mv.to_string()).map_err(|source| LibraryError::Expert {
                    condition: format!("experts[{i}] {condition}"),
                    source,
                })?;
            experts.push(Expert { condition, model });
        }
        let lib = ModelLibrary {
            format: LIBRARY_FORMAT.into(),
            format_version: ver,
            id,
            selector,
            experts,
        };
        lib.check()?;
        Ok(lib)
    }

    fn check(&self) -> Result<(), LibraryError> {
        let first = self
            .experts
            .first()
            .ok_or_else(|| LibraryError::Inconsistent("no experts".into()))?;
        for (i, e) in self.experts.iter().enumerate() {
            if e.condition.is_empty() || e.condition != normalise_label(&e.condition) {
                return Err(LibraryError::Inconsistent(format!(
                    "experts[{i}]: condition label {:?} must be non-empty, trimmed and lower case",
                    e.condition
                )));
            }
            if self.experts[..i].iter().any(|o| o.condition == e.condition) {
                return Err(LibraryError::Inconsistent(format!(
                    "experts[{i}]: condition `{}` appears twice",
                    e.condition
                )));
            }
            let m = &e.model;
            if m.observed_names != first.model.observed_names
                || m.controlled_names != first.model.controlled_names
            {
                return Err(LibraryError::Inconsistent(format!(
                    "expert `{}` has channels {:?} / {:?}, expert `{}` has {:?} / {:?}",
                    e.condition,
                    m.observed_names,
                    m.controlled_names,
                    first.condition,
                    first.model.observed_names,
                    first.model.controlled_names
                )));
            }
            if (m.sample_rate_hz - first.model.sample_rate_hz).abs()
                > 1e-9 * first.model.sample_rate_hz
            {
                return Err(LibraryError::Inconsistent(format!(
                    "expert `{}` is sampled at {} Hz, expert `{}` at {} Hz",
                    e.condition, m.sample_rate_hz, first.condition, first.model.sample_rate_hz
                )));
            }
        }
        self.selector.check().map_err(LibraryError::Inconsistent)
    }
}

/// A model file of either kind, told apart by its `format` marker.
#[derive(Debug, Clone)]
pub enum AnyModel {
    Single(Box<Model>),
    Library(Box<ModelLibrary>),
}

impl AnyModel {
    /// Loads a `gaitcast-model` or a `gaitcast-model-library` file.
    pub fn from_json(s: &str) -> Result<AnyModel, LibraryError> {
        if is_library_json(s) {
            Ok(AnyModel::Library(Box::new(ModelLibrary::from_json(s)?)))
        } else {
            Ok(AnyModel::Single(Box::new(Model::from_json(s)?)))
        }
    }

    /// The model's or the library's id.
    pub fn id(&self) -> &str {
        match self {
            AnyModel::Single(m) => m.id(),
            AnyModel::Library(l) => &l.id,
        }
    }

    /// Observed channel names, model order (a library's experts share them).
    pub fn observed_names(&self) -> &[String] {
        match self {
            AnyModel::Single(m) => m.observed_names(),
            AnyModel::Library(l) => l
                .experts
                .first()
                .map_or(&[][..], |e| e.model.observed_names()),
        }
    }

    /// Controlled channel names, model order (a library's experts share them).
    pub fn controlled_names(&self) -> &[String] {
        match self {
            AnyModel::Single(m) => m.controlled_names(),
            AnyModel::Library(l) => l
                .experts
                .first()
                .map_or(&[][..], |e| e.model.controlled_names()),
        }
    }

    /// The method the live path runs: a single model's
    /// [`gaitcast_method::Model::live_method`] (`cip-trees` when it carries boosted trees
    /// for this horizon, else `cip`); `cip` for a library.
    pub fn live_method(&self, horizon_ms: f64) -> PhaseMethod {
        match self {
            AnyModel::Single(m) => m.live_method(horizon_ms),
            AnyModel::Library(_) => PhaseMethod::Cip,
        }
    }

    /// A live estimator with `method` and a forecast `horizon_ms` ahead; a library's reports
    /// its recognised condition through [`gaitcast_method::Estimator::condition`].
    pub fn estimator(
        &self,
        method: PhaseMethod,
        horizon_ms: f64,
    ) -> Result<Box<dyn Estimator>, LibraryError> {
        match self {
            AnyModel::Single(m) => Ok(m.estimator(method, horizon_ms)?),
            AnyModel::Library(l) => Ok(Box::new(l.estimator(method, horizon_ms)?)),
        }
    }

    /// The model file (pretty JSON), of its own kind.
    pub fn to_json(&self) -> Result<String, LibraryError> {
        match self {
            AnyModel::Single(m) => Ok(m.to_json()?),
            AnyModel::Library(l) => l.to_json(),
        }
    }
}

/// Whether a file's `format` marker says it is a library (cheap check on the JSON text).
pub fn is_library_json(s: &str) -> bool {
    serde_json::from_str::<serde_json::Value>(s)
        .ok()
        .and_then(|v| {
            v.get("format")
                .and_then(|f| f.as_str())
                .map(|f| f == LIBRARY_FORMAT)
        })
        .unwrap_or(false)
}
