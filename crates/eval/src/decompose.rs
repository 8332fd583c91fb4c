//! Where the error is: each method's force error split into what an oracle that knew each
//! step's timing, or its amplitude and baseline, would remove, and the stride-to-stride floor
//! of the test recordings themselves.
//!
//! Definitions (all on the same samples, per controlled channel `c`):
//! - **Steps**: consecutive heel strikes of a test trial (heel force, `Trace::heel_strikes`),
//!   `[s, e)` with `min_step_secs <= (e - s) / fs <= max_step_secs`, of trials that have at
//!   least [`MIN_STEPS`] such steps (the floor needs two other steps of the same trial).
//! - **NRMSE** = `sqrt(SSE / n) / R_c`: SSE and `n` over the finite (measured, predicted) pairs
//!   of every step of every trial, `R_c` = p99 - p1 of those measured samples pooled
//!   (`metrics::range_p1_p99`), as in the engine's pooled NRMSE (which also scores the last
//!   heel strike's sample and the steps outside this definition, so it differs slightly).
//! - **as predicted**: the method's "now" mean `mu`.
//! - **oracle timing**: per step the best shift `d` (|d| <= `max_shift_ms`) of the prediction,
//!   `min_d SSE(y[k], mu[k + d])`: what a perfect phase, within that lag, would give.
//! - **oracle amplitude**: per step the least-squares gain and offset, `min_{a,b} SSE(y, a mu +
//!   b)`: what knowing each step's force scale and baseline would give.
//! - **oracle both**: the two together (`min_d min_{a,b}`).
//! - **stride floor** (no method): each step predicted by the mean of the *other* steps of
//!   the same trial, each time-normalised between its own heel strikes to [`FLOOR_POINTS`]
//!   phases (`analyses::resample_step`) and read back at `k / (e - s)`. It knows the true heel
//!   strikes, the step's duration and the trial's own typical step: no causal IMU-only
//!   predictor has any of these, so a method near this floor is limited by how much one
//!   person's steps differ from each other, not by its phase or its prior.
//! - **by the step's place**: the as-predicted NRMSE of the first step of each trial (gait
//!   initiation: it starts at the first heel strike), the last (termination: it ends at the
//!   last) and the others ([`StepPositionNrmse`]); the prior is learned from steady steps only.
//! - **heel-strike phase spread, robustly**: at the first sample of each step (a heel
//!   strike), the estimated phase's wrapped difference from its circular mean
//!   (`phase::circular_mean_sd`); the median of its absolute value (% of the cycle) and the
//!   count of strikes more than [`FAR_PHASE`] away. The engine's circular SD
//!   (`PhaseCoherence::heel_strike_sd_pct`) weighs those far strikes heavily: these two say
//!   whether a large SD is a general spread or a few strikes.

use std::collections::BTreeMap;

use gaitcast_method::evaluate::Trace;
use gaitcast_method::metrics::range_p1_p99;
use gaitcast_method::phase::{circular_mean_sd, wrap_diff};
use gaitcast_method::segment::percentile;
use serde::{Deserialize, Serialize};

use crate::analyses::resample_step;

/// Steps a trial needs to enter the decomposition (the floor leaves one out of at least two).
pub const MIN_STEPS: usize = 3;
/// A heel strike whose estimated phase is farther than this (cycles) from the circular mean
/// is counted as far.
pub const FAR_PHASE: f64 = 0.1;
/// Phases a step is resampled to for the stride floor's template.
pub const FLOOR_POINTS: usize = 101;

/// NRMSE of one channel under each oracle (definitions in the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OracleNrmse {
    pub as_predicted: f64,
    pub oracle_timing: f64,
    pub oracle_amplitude: f64,
    pub oracle_both: f64,
}

/// NRMSE as predicted (mean over the controlled channels, each normalised by the same pooled
/// range as the oracles) of the steps by their place in the trial: `first` = the step that
/// starts at the trial's first heel strike (gait initiation), `last` = the step that ends at
/// its last heel strike (gait termination), `middle` = the others; a step counts only if it
/// is one of the decomposition's steps (its duration in range). NaN where there is none.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepPositionNrmse {
    pub first: f64,
    pub middle: f64,
    pub last: f64,
    /// Steps in each place, `[first, middle, last]`.
    pub steps: [usize; 3],
}

/// Index into `[first, middle, last]` of step `[s, e)` of a trace with heel strikes `hs`.
fn position_of(hs: &[usize], s: usize, e: usize) -> usize {
    if hs.first() == Some(&s) {
        0
    } else if hs.last() == Some(&e) {
        2
    } else {
        1
    }
}

/// One method's decomposition: per controlled channel, and the mean over the channels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodDecomposition {
    pub channels: BTreeMap<String, OracleNrmse>,
    pub mean: OracleNrmse,
    /// As predicted, by the step's place in its trial.
    pub by_position: StepPositionNrmse,
    /// Median |wrapped phase - circular mean| at the steps' heel strikes, % of the cycle.
    pub heel_strike_phase_median_abs_dev_pct: f64,
    /// Heel strikes farther than [`FAR_PHASE`] from the circular mean, of `heel_strikes`.
    pub heel_strikes_far: usize,
    pub heel_strikes: usize,
}

/// The whole decomposition (`"error_decomposition"` in `gaitcast eval --json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorDecomposition {
    pub trials: usize,
    pub steps: usize,
    /// Trials left out for having fewer than [`MIN_STEPS`] steps.
    pub trials_too_short: usize,
    pub max_shift_ms: f64,
    /// Stride floor per channel, and its mean over the channels.
    pub stride_floor: BTreeMap<String, f64>,
    pub stride_floor_mean: f64,
    pub methods: BTreeMap<String, MethodDecomposition>,
}

/// Steps `[s, e)` of one trace by the module's definition.
fn steps_of(tr: &Trace, min_step_secs: f64, max_step_secs: f64) -> Vec<(usize, usize)> {
    tr.heel_strikes
        .windows(2)
        .map(|w| (w[0], w[1]))
        .filter(|&(s, e)| {
            let secs = (e - s) as f64 / tr.sample_rate_hz;
            e <= tr.phase.len() && secs >= min_step_secs && secs <= max_step_secs
        })
        .collect()
}

/// Sum of squared errors and pair count over the finite pairs of `y` and `p`.
fn sse(y: &[f64], p: &[f64]) -> (f64, usize) {
    y.iter()
        .zip(p)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .fold((0.0, 0), |(s, n), (a, b)| (s + (a - b) * (a - b), n + 1))
}

/// SSE of the least-squares fit `y ~ a p + b` over the finite pairs (offset only when `p` is
/// constant there).
fn sse_gain_offset(y: &[f64], p: &[f64]) -> f64 {
    let pairs: Vec<(f64, f64)> = y
        .iter()
        .zip(p)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(&a, &b)| (a, b))
        .collect();
    if pairs.is_empty() {
        return 0.0;
    }
    let n = pairs.len() as f64;
    let my = pairs.iter().map(|q| q.0).sum::<f64>() / n;
    let mp = pairs.iter().map(|q| q.1).sum::<f64>() / n;
    let spp: f64 = pairs.iter().map(|q| (q.1 - mp) * (q.1 - mp)).sum();
    let spy: f64 = pairs.iter().map(|q| (q.1 - mp) * (q.0 - my)).sum();
    let a = if spp > 1e-12 * n * (1.0 + mp * mp) {
        spy / spp
    } else {
        0.0
    };
    pairs
        .iter()
        .map(|&(yv, pv)| {
            let r = yv - my - a * (pv - mp);
            r * r
        })
        .sum()
}

/// The prediction shifted by `d` samples over `[s, e)`, or `None` if it leaves the trace or
/// is not finite wherever the measurement is.
fn shifted<'a>(y: &[f64], mu: &'a [f64], s: usize, e: usize, d: isize) -> Option<&'a [f64]> {
    let a = s.checked_add_signed(d)?;
    let b = e.checked_add_signed(d)?;
    let p = mu.get(a..b)?;
    y.iter()
        .zip(p)
        .all(|(yv, pv)| !yv.is_finite() || pv.is_finite())
        .then_some(p)
}

/// The four oracle SSEs of one step (module doc), with its pair count at `d = 0`.
fn step_oracles(y: &[f64], mu: &[f64], s: usize, e: usize, max_shift: usize) -> ([f64; 4], usize) {
    let ys = &y[s..e];
    let (base, n) = sse(ys, &mu[s..e]);
    let mut out = [base, base, sse_gain_offset(ys, &mu[s..e]), 0.0];
    out[3] = out[2];
    let m = max_shift as isize;
    for d in -m..=m {
        if let Some(p) = shifted(y, mu, s, e, d) {
            out[1] = out[1].min(sse(ys, p).0);
            out[3] = out[3].min(sse_gain_offset(ys, p));
        }
    }
    (out, n)
}

/// SSE and pair count of the stride floor of one channel of one trial's steps.
fn floor_sse(y: &[f64], steps: &[(usize, usize)]) -> (f64, usize) {
    let norm: Vec<Vec<f64>> = steps
        .iter()
        .map(|&(s, e)| resample_step(&y[s..e], FLOOR_POINTS))
        .collect();
    let (mut total, mut n) = (0.0, 0usize);
    for (i, &(s, e)) in steps.iter().enumerate() {
        let template: Vec<f64> = (0..FLOOR_POINTS)
            .map(|j| {
                let (sum, cnt) = norm
                    .iter()
                    .enumerate()
                    .filter(|(o, v)| *o != i && v[j].is_finite())
                    .fold((0.0, 0usize), |(a, c), (_, v)| (a + v[j], c + 1));
                if cnt == 0 {
                    f64::NAN
                } else {
                    sum / cnt as f64
                }
            })
            .collect();
        let len = e - s;
        let pred: Vec<f64> = (0..len)
            .map(|k| {
                let x = k as f64 / len as f64 * FLOOR_POINTS as f64;
                let j = (x.floor() as usize).min(FLOOR_POINTS - 1);
                let f = x - j as f64;
                let j1 = (j + 1).min(FLOOR_POINTS - 1);
                template[j] * (1.0 - f) + template[j1] * f
            })
            .collect();
        let (sq, c) = sse(&y[s..e], &pred);
        total += sq;
        n += c;
    }
    (total, n)
}

fn nrmse(sq: f64, n: usize, range: f64) -> f64 {
    if n == 0 || range.is_nan() || range <= 0.0 {
        f64::NAN
    } else {
        (sq / n as f64).sqrt() / range
    }
}

/// The decomposition of every method's traces (`traces` as in `EvalResult::traces`: one per
/// method and test trial; `controlled[c]` names `Trace::measured[c]` and `Trace::now[c]`).
/// The steps and ranges come from the first method's traces, so every method is scored on
/// the same samples.
pub fn decompose(
    traces: &[Trace],
    controlled: &[String],
    min_step_secs: f64,
    max_step_secs: f64,
    max_shift_ms: f64,
) -> ErrorDecomposition {
    let first = traces.first().map(|t| t.method.clone()).unwrap_or_default();
    let reference: Vec<&Trace> = traces.iter().filter(|t| t.method == first).collect();
    let mut trial_steps: BTreeMap<String, Vec<(usize, usize)>> = BTreeMap::new();
    let mut too_short = 0;
    for tr in &reference {
        let st = steps_of(tr, min_step_secs, max_step_secs);
        if st.len() >= MIN_STEPS {
            trial_steps.insert(tr.trial.clone(), st);
        } else {
            too_short += 1;
        }
    }
    let nc = controlled.len();
    let mut ranges = vec![f64::NAN; nc];
    let mut floor = BTreeMap::new();
    for c in 0..nc {
        let mut pooled = Vec::new();
        let (mut sq, mut n) = (0.0, 0usize);
        for tr in &reference {
            let (Some(st), Some(y)) = (trial_steps.get(&tr.trial), tr.measured.get(c)) else {
                continue;
            };
            for &(s, e) in st {
                pooled.extend_from_slice(&y[s..e]);
            }
            let (a, b) = floor_sse(y, st);
            sq += a;
            n += b;
        }
        ranges[c] = range_p1_p99(&pooled);
        floor.insert(controlled[c].clone(), nrmse(sq, n, ranges[c]));
    }
    let fs = reference.first().map_or(100.0, |t| t.sample_rate_hz);
    let max_shift = (max_shift_ms * fs / 1000.0).round().max(0.0) as usize;
    let mut methods = BTreeMap::new();
    let mut names: Vec<&String> = traces.iter().map(|t| &t.method).collect();
    names.sort();
    names.dedup();
    for m in names {
        let mut channels = BTreeMap::new();
        let mut pos_nrmse = [Vec::new(), Vec::new(), Vec::new()];
        let mut pos_steps = [0usize; 3];
        for c in 0..nc {
            let (mut acc, mut n) = ([0.0; 4], 0usize);
            let (mut pos_sq, mut pos_n) = ([0.0; 3], [0usize; 3]);
            for tr in traces.iter().filter(|t| &t.method == m) {
                let (Some(st), Some(y), Some(now)) = (
                    trial_steps.get(&tr.trial),
                    tr.measured.get(c),
                    tr.now.get(c),
                ) else {
                    continue;
                };
                let mu: Vec<f64> = now.iter().map(|g| g.mean).collect();
                for &(s, e) in st {
                    let (o, k) = step_oracles(y, &mu, s, e, max_shift);
                    for (a, v) in acc.iter_mut().zip(o) {
                        *a += v;
                    }
                    n += k;
                    let p = position_of(&tr.heel_strikes, s, e);
                    pos_sq[p] += o[0];
                    pos_n[p] += k;
                    if c == 0 {
                        pos_steps[p] += 1;
                    }
                }
            }
            let r = ranges[c];
            for p in 0..3 {
                pos_nrmse[p].push(nrmse(pos_sq[p], pos_n[p], r));
            }
            channels.insert(
                controlled[c].clone(),
                OracleNrmse {
                    as_predicted: nrmse(acc[0], n, r),
                    oracle_timing: nrmse(acc[1], n, r),
                    oracle_amplitude: nrmse(acc[2], n, r),
                    oracle_both: nrmse(acc[3], n, r),
                },
            );
        }
        let mean = mean_oracles(channels.values());
        let (median_dev_pct, far, strikes) = heel_strike_spread(traces, m, &trial_steps);
        let [first, middle, last] = pos_nrmse.map(|v| mean_of(v.into_iter()));
        methods.insert(
            m.clone(),
            MethodDecomposition {
                channels,
                mean,
                by_position: StepPositionNrmse {
                    first,
                    middle,
                    last,
                    steps: pos_steps,
                },
                heel_strike_phase_median_abs_dev_pct: median_dev_pct,
                heel_strikes_far: far,
                heel_strikes: strikes,
            },
        );
    }
    let stride_floor_mean = mean_of(floor.values().copied());
    ErrorDecomposition {
        trials: trial_steps.len(),
        steps: trial_steps.values().map(Vec::len).sum(),
        trials_too_short: too_short,
        max_shift_ms,
        stride_floor: floor,
        stride_floor_mean,
        methods,
    }
}

/// Heel-strike phase spread of method `m` at the first sample of each step (module doc): the
/// median |phase - circular mean| in % of the cycle, the strikes farther than [`FAR_PHASE`],
/// and the strikes counted.
fn heel_strike_spread(
    traces: &[Trace],
    m: &str,
    trial_steps: &BTreeMap<String, Vec<(usize, usize)>>,
) -> (f64, usize, usize) {
    let phases: Vec<f64> = traces
        .iter()
        .filter(|t| t.method == m)
        .filter_map(|t| trial_steps.get(&t.trial).map(|st| (t, st)))
        .flat_map(|(t, st)| st.iter().map(|&(s, _)| t.phase[s]))
        .filter(|p| p.is_finite())
        .collect();
    let (centre, _) = circular_mean_sd(&phases);
    let mut dev: Vec<f64> = phases.iter().map(|&p| wrap_diff(p, centre).abs()).collect();
    dev.sort_by(f64::total_cmp);
    (
        100.0 * percentile(&dev, 50.0),
        dev.iter().filter(|&&d| d > FAR_PHASE).count(),
        dev.len(),
    )
}

fn mean_of(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

fn mean_oracles<'a>(v: impl Iterator<Item = &'a OracleNrmse> + Clone) -> OracleNrmse {
    OracleNrmse {
        as_predicted: mean_of(v.clone().map(|o| o.as_predicted)),
        oracle_timing: mean_of(v.clone().map(|o| o.oracle_timing)),
        oracle_amplitude: mean_of(v.clone().map(|o| o.oracle_amplitude)),
        oracle_both: mean_of(v.map(|o| o.oracle_both)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_method::Gaussian;

    const FS: f64 = 100.0;

    /// A trace of `steps` heel-strike-to-heel-strike steps of `len` samples each: measured
    /// `amp[i] sin^2(pi k / len) + off[i]`, predicted `pred(k_global, measured)`.
    fn trace(
        method: &str,
        amp: &[f64],
        off: &[f64],
        len: usize,
        pred: impl Fn(usize, &[f64]) -> f64,
    ) -> Trace {
        // 20 samples of standing after the last heel strike, as a recording has.
        let n = amp.len() * len + 20;
        let mut y = vec![0.0; n];
        for (i, (&a, &o)) in amp.iter().zip(off).enumerate() {
            for k in 0..len {
                let x = std::f64::consts::PI * k as f64 / len as f64;
                y[i * len + k] = a * x.sin().powi(2) + o;
            }
        }
        for v in &mut y[amp.len() * len..] {
            *v = off.last().copied().unwrap_or(0.0);
        }
        let now: Vec<Gaussian> = (0..n)
            .map(|k| Gaussian {
                mean: pred(k, &y),
                sd: 1.0,
            })
            .collect();
        Trace {
            trial: "t".into(),
            method: method.into(),
            sample_rate_hz: FS,
            heel_strikes: (0..=amp.len()).map(|i| i * len).collect(),
            phase: vec![0.0; n],
            measured: vec![y],
            now: vec![now.clone()],
            ahead: vec![now],
            horizon_samples: 10,
            angle: vec![0.0; n],
            velocity: vec![0.0; n],
        }
    }

    fn run(traces: &[Trace]) -> ErrorDecomposition {
        decompose(traces, &["heel_counts".to_string()], 0.6, 2.0, 80.0)
    }

    #[test]
    fn a_gain_and_offset_per_step_is_what_the_amplitude_oracle_removes() {
        let amp = [1.0, 2.0, 0.5, 1.5];
        let off = [0.0, 0.3, -0.2, 0.1];
        // Predicted: the unit step shape (right timing, wrong amplitude and baseline).
        let tr = trace("m", &amp, &off, 100, |k, _| {
            (std::f64::consts::PI * (k % 100) as f64 / 100.0)
                .sin()
                .powi(2)
        });
        let d = run(&[tr]);
        let o = d.methods["m"].channels["heel_counts"];
        assert!(o.as_predicted > 0.1, "{o:?}");
        assert!(o.oracle_amplitude < 1e-9, "{o:?}");
        assert!(o.oracle_both <= o.oracle_amplitude + 1e-12, "{o:?}");
        // Timing cannot fix an amplitude error: at most a little better.
        assert!(o.oracle_timing > 0.5 * o.as_predicted, "{o:?}");
        assert_eq!((d.trials, d.steps, d.trials_too_short), (1, 4, 0));
    }

    #[test]
    fn a_late_prediction_is_what_the_timing_oracle_removes() {
        let amp = [1.0; 4];
        let off = [0.0; 4];
        // Predicted: the measurement 5 samples late (50 ms), exact otherwise.
        let tr = trace("m", &amp, &off, 100, |k, y| y[k.saturating_sub(5)]);
        let o = run(&[tr]).methods["m"].channels["heel_counts"];
        assert!(o.as_predicted > 0.05, "{o:?}");
        assert!(o.oracle_timing < 0.01 * o.as_predicted, "{o:?}");
    }

    #[test]
    fn the_stride_floor_is_the_leave_one_step_out_template_error() {
        // Identical steps: the other steps predict each one exactly (up to resampling).
        let same = trace("m", &[1.0; 4], &[0.0; 4], 100, |_, _| 0.0);
        let d = run(&[same]);
        assert!(d.stride_floor["heel_counts"] < 1e-3, "{d:?}");
        // Amplitudes 1, 2, 3: the others' means are 2.5, 2, 1.5, so the errors are
        // -1.5 w, 0, +1.5 w: SSE = 4.5 sum(w^2) over 300 samples, w = sin^2.
        let tr = trace("m", &[1.0, 2.0, 3.0], &[0.0; 3], 100, |_, _| 0.0);
        let d = run(std::slice::from_ref(&tr));
        let y = &tr.measured[0][..300];
        let w2: f64 = (0..100)
            .map(|k| (std::f64::consts::PI * k as f64 / 100.0).sin().powi(4))
            .sum();
        let expect = (4.5 * w2 / 300.0).sqrt() / range_p1_p99(y);
        let got = d.stride_floor["heel_counts"];
        assert!((got - expect).abs() < 0.02 * expect, "{got} vs {expect}");
    }

    #[test]
    fn one_far_heel_strike_is_counted_and_leaves_the_median_spread_small() {
        let mut tr = trace("m", &[1.0; 6], &[0.0; 6], 100, |_, _| 0.0);
        // Phase 0.98, 0.99, 0.0, 0.01, 0.02 at five strikes (a spread of 1 %) and 0.4 at one.
        for (i, p) in [0.98, 0.99, 0.0, 0.01, 0.02, 0.4].into_iter().enumerate() {
            tr.phase[i * 100] = p;
        }
        let m = &run(&[tr]).methods["m"];
        assert_eq!((m.heel_strikes, m.heel_strikes_far), (6, 1));
        assert!(
            m.heel_strike_phase_median_abs_dev_pct > 0.5
                && m.heel_strike_phase_median_abs_dev_pct < 3.5,
            "{m:?}"
        );
    }

    #[test]
    fn an_error_in_the_first_step_only_shows_in_the_first_place() {
        // Exact everywhere but the first step, which is predicted 0.5 too high.
        let tr = trace("m", &[1.0; 5], &[0.0; 5], 100, |k, y| {
            y[k] + if k < 100 { 0.5 } else { 0.0 }
        });
        let p = run(&[tr]).methods["m"].by_position;
        assert_eq!(p.steps, [1, 3, 1]);
        assert!(p.first > 0.1, "{p:?}");
        assert!(p.middle < 1e-12 && p.last < 1e-12, "{p:?}");
        // And the last step only in the last place.
        let tr = trace("m", &[1.0; 5], &[0.0; 5], 100, |k, y| {
            y[k] + if (400..500).contains(&k) { 0.5 } else { 0.0 }
        });
        let p = run(&[tr]).methods["m"].by_position;
        assert!(p.last > 0.1 && p.first < 1e-12 && p.middle < 1e-12, "{p:?}");
    }

    #[test]
    fn short_trials_are_counted_and_left_out() {
        let tr = trace("m", &[1.0, 2.0], &[0.0; 2], 100, |_, _| 0.0);
        let d = run(&[tr]);
        assert_eq!((d.trials, d.steps, d.trials_too_short), (0, 0, 1));
        assert!(d.stride_floor["heel_counts"].is_nan());
        assert!(d.methods["m"].mean.as_predicted.is_nan());
    }
}
