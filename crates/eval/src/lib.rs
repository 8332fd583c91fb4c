//! Offline evaluation of the method on recordings: runs the method library's pure engine
//! ([`gaitcast_method::evaluate()`]), adds the thesis' analyses ([`analyses`]), measures what
//! each predictor does while the subject stands, and writes a Markdown + PNG report
//! ([`report`]). [`emulate`] and [`experiments`] reproduce the thesis' condition experiments
//! (5.5-5.7), the switching experiment and the speed-transfer experiment on emulated walking
//! (the pure `gaitcast_gait` generator) with the model library (`gaitcast_library`).

pub mod analyses;
pub mod decompose;
pub mod emulate;
pub mod error;
pub mod experiments;
pub mod plots;
pub mod predictions;
pub mod report;

use gaitcast_method::basis::Basis;
use gaitcast_method::evaluate::Trace;
use gaitcast_method::phase::wrap_diff;
use gaitcast_method::{EvalResult, PhaseMethod, TrainConfig, Trial};
use serde::{Deserialize, Serialize};

pub use analyses::Analyses;
pub use error::EvalError;
pub use report::{write_report, ReportContext};

/// What a predictor does while the subject stands (before the first / after the last heel
/// strike), measured on its traces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StandingBehaviour {
    pub method: String,
    /// Total standing time scored (s).
    pub before_secs: f64,
    pub after_secs: f64,
    /// Mean forward phase progress while standing (cycles/s): 0 = the estimator holds its
    /// phase; about the walking step rate = it believes the subject walks on.
    pub before_phase_rate_hz: f64,
    pub after_phase_rate_hz: f64,
    /// Fraction of standing samples without a phase (NaN: estimator not started).
    pub before_no_phase_frac: f64,
}

fn phase_rate(phase: &[f64], fs: f64) -> (f64, f64, usize) {
    let (mut prog, mut nan) = (0.0, 0usize);
    for k in 0..phase.len() {
        if !phase[k].is_finite() {
            nan += 1;
            continue;
        }
        if k > 0 && phase[k - 1].is_finite() {
            prog += wrap_diff(phase[k], phase[k - 1]).max(0.0);
        }
    }
    let secs = phase.len() as f64 / fs;
    (if secs > 0.0 { prog / secs } else { f64::NAN }, secs, nan)
}

/// Standing behaviour per method, pooled over its test traces.
pub fn standing_behaviour(traces: &[Trace]) -> Vec<StandingBehaviour> {
    let mut methods: Vec<String> = traces.iter().map(|t| t.method.clone()).collect();
    methods.dedup();
    methods.sort();
    methods.dedup();
    methods
        .into_iter()
        .map(|m| {
            let (mut bp, mut bs, mut bn, mut ap, mut as_) = (0.0, 0.0, 0usize, 0.0, 0.0);
            for tr in traces.iter().filter(|t| t.method == m) {
                let (Some(&a), Some(&b)) = (tr.heel_strikes.first(), tr.heel_strikes.last()) else {
                    continue;
                };
                let (r, s, nan) = phase_rate(&tr.phase[..a], tr.sample_rate_hz);
                if s > 0.0 {
                    bp += r * s;
                    bs += s;
                    bn += nan;
                }
                let tail = &tr.phase[(b + 1).min(tr.phase.len())..];
                let (r, s, _) = phase_rate(tail, tr.sample_rate_hz);
                if s > 0.0 {
                    ap += r * s;
                    as_ += s;
                }
            }
            let fs = traces
                .first()
                .map_or(gaitcast_wire::FRAME_RATE_HZ, |t| t.sample_rate_hz);
            StandingBehaviour {
                method: m,
                before_secs: bs,
                after_secs: as_,
                before_phase_rate_hz: if bs > 0.0 { bp / bs } else { f64::NAN },
                after_phase_rate_hz: if as_ > 0.0 { ap / as_ } else { f64::NAN },
                before_no_phase_frac: if bs > 0.0 {
                    bn as f64 / (bs * fs)
                } else {
                    f64::NAN
                },
            }
        })
        .collect()
}

/// The result of `gaitcast eval`: the engine's scores, the analyses and the standing
/// behaviour.
#[derive(Debug, Clone)]
pub struct EvalOutput {
    pub result: EvalResult,
    pub analyses: Analyses,
    pub standing: Vec<StandingBehaviour>,
    /// Where each method's error is (oracle timing / amplitude, the stride floor of the test
    /// recordings; [`decompose`]).
    pub decomposition: decompose::ErrorDecomposition,
    /// The grouped cross-validation inside the training trials that chose the settings.
    pub selection: Option<gaitcast_method::select::Selection>,
    /// The online-adaptation comparison (`gaitcast eval --adapt`), when it ran.
    pub adaptation: Option<Adaptation>,
}

/// The adaptation mode's evaluation: its settings chosen by grouped cross-validation inside
/// the training trials, then the adapted and the plain estimator on the same scored test
/// samples, with the legs (and inner folds) that could not be scored counted
/// (`gaitcast_method::adapt`).
pub type Adaptation = gaitcast_method::adapt::AdaptOutcome;

impl EvalOutput {
    /// The `--json` object: the engine's `methods`, `phase` and context fields, plus
    /// `"analyses"`, `"standing_behaviour"`, `"error_decomposition"`, `"selection"` and
    /// `"adaptation"`.
    pub fn to_json(&self) -> Result<serde_json::Value, EvalError> {
        let mut v = serde_json::to_value(&self.result)
            .map_err(|e| EvalError::Input(format!("serialising the result: {e}")))?;
        if let Some(obj) = v.as_object_mut() {
            obj.insert(
                "analyses".into(),
                serde_json::to_value(&self.analyses)
                    .map_err(|e| EvalError::Input(e.to_string()))?,
            );
            obj.insert(
                "standing_behaviour".into(),
                serde_json::to_value(&self.standing)
                    .map_err(|e| EvalError::Input(e.to_string()))?,
            );
            obj.insert(
                "error_decomposition".into(),
                serde_json::to_value(&self.decomposition)
                    .map_err(|e| EvalError::Input(e.to_string()))?,
            );
            obj.insert(
                "selection".into(),
                serde_json::to_value(&self.selection)
                    .map_err(|e| EvalError::Input(e.to_string()))?,
            );
            obj.insert(
                "adaptation".into(),
                serde_json::to_value(&self.adaptation)
                    .map_err(|e| EvalError::Input(e.to_string()))?,
            );
        }
        Ok(v)
    }
}

/// Number of von Mises bases the analyses compare: the model's, or 12.
fn model_n_bases(result: &EvalResult) -> usize {
    match result.model.as_ref().map(|m| m.basis) {
        Some(Basis::VonMises { n_bases, .. }) => n_bases,
        Some(b) => b.len(),
        None => 12,
    }
}

/// The largest shift (ms) the timing oracle of [`decompose`] may apply to a step's
/// prediction: about twice the heel-strike phase spread within one person (4 % of a 1.1 s
/// cycle), so the oracle can undo a typical timing error but not slide onto the next event.
pub const ORACLE_MAX_SHIFT_MS: f64 = 80.0;

/// Train on `train`, evaluate `methods` on `test`, run the analyses on `train`.
pub fn run(
    train: &[Trial],
    test: &[Trial],
    methods: &[PhaseMethod],
    horizon_ms: f64,
    cfg: &TrainConfig,
) -> Result<EvalOutput, EvalError> {
    if train.is_empty() {
        return Err(EvalError::Input("no training trials".into()));
    }
    if test.is_empty() {
        return Err(EvalError::Input("no test trials".into()));
    }
    let result = gaitcast_method::evaluate(train, test, methods, horizon_ms, cfg)?;
    let analyses = analyses::run_analyses(train, cfg, model_n_bases(&result))?;
    let standing = standing_behaviour(&result.traces);
    let decomposition = decompose::decompose(
        &result.traces,
        &result.controlled_names,
        cfg.segmentation.min_step_secs,
        cfg.max_step_secs,
        ORACLE_MAX_SHIFT_MS,
    );
    Ok(EvalOutput {
        result,
        analyses,
        standing,
        decomposition,
        selection: None,
        adaptation: None,
    })
}
