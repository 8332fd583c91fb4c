//! Per-sample prediction files: `gaitcast eval --predictions DIR` writes them, and
//! `--external NAME=DIR` scores another tool's files of the same layout with the same metric
//! ([`gaitcast_method::evaluate::score_traces`]).
//!
//! Layout: `DIR/<method>/<recording>.csv` when written (an external tool's DIR holds the
//! `<recording>.csv` files directly), one file per test recording (leg), `<recording>` the
//! trial name with `:` replaced by `_` (e.g. `Young__20180621_9_L_left.csv`). One row per
//! sample of the recording, from its first sample:
//!
//! `time_s,phase,scored,<ch>_measured,<ch>_now_mean,<ch>_now_sd,<ch>_ahead_mean,<ch>_ahead_sd,...`
//!
//! for every controlled channel `<ch>` (e.g. `heel_counts`) in model order. `now_*` is the
//! estimate made at this sample for this sample; `ahead_*` is the forecast made `horizon`
//! earlier *for this sample's time* (so it lines up with `measured`; empty for the first
//! `horizon` samples). `phase` in [0, 1) (empty if the method has none); `scored` is 1 from the
//! first to the last heel strike of the recording (the window every figure is scored on), 0
//! elsewhere. Forces are in the evaluation's units (divided by the standing scale with
//! `--calibrate-standing`). An empty field is a missing value. When scoring, the measured
//! values and the scored window come from the test recordings, never from the file.

use std::path::{Path, PathBuf};

use gaitcast_method::evaluate::Trace;
use gaitcast_method::model::trial_heel_strikes;
use gaitcast_method::{Gaussian, TrainConfig, Trial};

use crate::error::EvalError;

/// File name of a trial's predictions.
pub fn file_name(trial_name: &str) -> String {
    let s: String = trial_name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{s}.csv")
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        String::new()
    }
}

fn header(controlled: &[String]) -> String {
    let mut h = String::from("time_s,phase,scored");
    for ch in controlled {
        for suf in ["measured", "now_mean", "now_sd", "ahead_mean", "ahead_sd"] {
            h.push_str(&format!(",{ch}_{suf}"));
        }
    }
    h
}

/// Writes one trace as a prediction file (layout in the module doc).
pub fn write_trace(path: &Path, tr: &Trace, controlled: &[String]) -> Result<(), EvalError> {
    let n = tr.phase.len();
    let h = tr.horizon_samples;
    let (a, b) = match (tr.heel_strikes.first(), tr.heel_strikes.last()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => (usize::MAX, 0),
    };
    let mut out = header(controlled);
    out.push('\n');
    for k in 0..n {
        out.push_str(&format!(
            "{},{},{}",
            num(k as f64 / tr.sample_rate_hz),
            num(tr.phase[k]),
            u8::from(k >= a && k <= b)
        ));
        for c in 0..controlled.len() {
            let now = tr.now[c][k];
            let ahead = if k >= h {
                tr.ahead[c][k - h]
            } else {
                Gaussian {
                    mean: f64::NAN,
                    sd: f64::NAN,
                }
            };
            out.push_str(&format!(
                ",{},{},{},{},{}",
                num(tr.measured[c][k]),
                num(now.mean),
                num(now.sd),
                num(ahead.mean),
                num(ahead.sd)
            ));
        }
        out.push('\n');
    }
    std::fs::write(path, out).map_err(|e| EvalError::Input(format!("{}: {e}", path.display())))
}

/// Writes every trace of `traces` under `dir/<method>/`. Returns the files written.
pub fn write_predictions(
    dir: &Path,
    traces: &[Trace],
    controlled: &[String],
) -> Result<Vec<PathBuf>, EvalError> {
    let mut files = Vec::new();
    for tr in traces {
        let d = dir.join(&tr.method);
        std::fs::create_dir_all(&d)
            .map_err(|e| EvalError::Input(format!("{}: {e}", d.display())))?;
        let p = d.join(file_name(&tr.trial));
        write_trace(&p, tr, controlled)?;
        files.push(p);
    }
    Ok(files)
}

/// Reads an external tool's prediction file for `trial` (already prepared as the evaluation
/// prepares it) into a trace for [`gaitcast_method::evaluate::score_traces`]. Errors name the
/// file and, for a bad row, its line.
pub fn read_external(
    path: &Path,
    method: &str,
    trial: &Trial,
    controlled: &[String],
    horizon_samples: usize,
    cfg: &TrainConfig,
) -> Result<Trace, EvalError> {
    let at =
        |line: usize, what: String| EvalError::Input(format!("{}:{line}: {what}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| {
        EvalError::Input(format!(
            "{}: {e} (expected one file per test recording)",
            path.display()
        ))
    })?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines
        .next()
        .ok_or_else(|| at(1, "empty file (no header)".into()))?
        .split(',')
        .map(|s| s.trim())
        .collect();
    let col = |name: &str| -> Result<usize, EvalError> {
        head.iter()
            .position(|h| *h == name)
            .ok_or_else(|| at(1, format!("no `{name}` column in the header")))
    };
    let phase_col = col("phase")?;
    let cols: Vec<[usize; 4]> = controlled
        .iter()
        .map(|ch| {
            Ok([
                col(&format!("{ch}_now_mean"))?,
                col(&format!("{ch}_now_sd"))?,
                col(&format!("{ch}_ahead_mean"))?,
                col(&format!("{ch}_ahead_sd"))?,
            ])
        })
        .collect::<Result<_, EvalError>>()?;
    let nc = controlled.len();
    let mut phase = Vec::with_capacity(trial.len());
    let mut now = vec![Vec::with_capacity(trial.len()); nc];
    let mut ahead_at = vec![Vec::with_capacity(trial.len()); nc];
    for (i, line) in lines.enumerate() {
        let ln = i + 2;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(|s| s.trim()).collect();
        if f.len() != head.len() {
            return Err(at(
                ln,
                format!("{} fields, the header has {}", f.len(), head.len()),
            ));
        }
        let val = |j: usize| -> Result<f64, EvalError> {
            if f[j].is_empty() {
                return Ok(f64::NAN);
            }
            f[j].parse::<f64>().map_err(|_| {
                at(
                    ln,
                    format!("`{}` in column `{}` is not a number", f[j], head[j]),
                )
            })
        };
        phase.push(val(phase_col)?);
        for c in 0..nc {
            let [nm, ns, am, asd] = cols[c];
            now[c].push(Gaussian {
                mean: val(nm)?,
                sd: val(ns)?,
            });
            ahead_at[c].push(Gaussian {
                mean: val(am)?,
                sd: val(asd)?,
            });
        }
    }
    if phase.len() != trial.len() {
        return Err(EvalError::Input(format!(
            "{}: {} rows, the recording `{}` has {} samples",
            path.display(),
            phase.len(),
            trial.name,
            trial.len()
        )));
    }
    // back to "forecast made at k for k + h"
    let n = trial.len();
    let nan = Gaussian {
        mean: f64::NAN,
        sd: f64::NAN,
    };
    let ahead: Vec<Vec<Gaussian>> = ahead_at
        .iter()
        .map(|a| {
            (0..n)
                .map(|k| {
                    if k + horizon_samples < n {
                        a[k + horizon_samples]
                    } else {
                        nan
                    }
                })
                .collect()
        })
        .collect();
    Ok(Trace {
        trial: trial.name.clone(),
        method: method.to_string(),
        sample_rate_hz: trial.sample_rate_hz,
        heel_strikes: trial_heel_strikes(trial, &cfg.segmentation)?,
        phase,
        measured: trial.controlled.iter().map(|c| c.values.clone()).collect(),
        now,
        ahead,
        horizon_samples,
        angle: Vec::new(),
        velocity: Vec::new(),
    })
}

/// Scores an external tool's prediction files in `dir` (one `<recording>.csv` per test
/// recording) on the raw test trials, with the evaluation's preparation and metric.
pub fn score_external(
    name: &str,
    dir: &Path,
    test: &[Trial],
    controlled: &[String],
    horizon_ms: f64,
    cfg: &TrainConfig,
) -> Result<
    (
        gaitcast_method::evaluate::MethodResult,
        gaitcast_method::evaluate::PhaseCoherence,
    ),
    EvalError,
> {
    let test_t = gaitcast_method::evaluate::prepare_eval_trials(test, cfg)?;
    let traces: Vec<Trace> = test_t
        .iter()
        .map(|t| {
            let h = (horizon_ms / 1000.0 * t.sample_rate_hz).round() as usize;
            read_external(&dir.join(file_name(&t.name)), name, t, controlled, h, cfg)
        })
        .collect::<Result<_, _>>()?;
    Ok(gaitcast_method::evaluate::score_traces(
        &test_t, &traces, controlled, cfg,
    )?)
}
