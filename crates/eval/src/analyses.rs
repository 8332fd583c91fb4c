//! The thesis' data analyses, recomputed on the training recordings (pure computations).
//!
//! - Basis comparison (thesis 5.4.1, Table 5.2): reproduce each DOF's mean step trajectory and
//!   every single step with von Mises and Fourier bases (thesis 4.1.2), plus the non-periodic
//!   Gaussian basis of the reference library intprim for contrast; MSE, MAPE and the gap
//!   between the fit at phase 0 and at phase 1 (0/360 degrees).
//! - PCA (thesis 5.2.1): principal components of all channels over the walking samples,
//!   each channel standardised (mean 0, sd 1: the thesis normalised "around each variable's
//!   mean"; with mixed units the sd scaling is needed for the result to mean anything).
//! - Phase coherence (thesis 5.3.2) is computed by the evaluation engine on the test steps
//!   (`EvalResult::phase`) and only gathered here.

use gaitcast_method::basis::Basis;
use gaitcast_method::model::trial_heel_strikes;
use gaitcast_method::{TrainConfig, Trial};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// Number of phase points a step is resampled to for the mean trajectory.
pub const PHASE_POINTS: usize = 100;

/// One training step: per DOF (observed then controlled) its samples.
#[derive(Debug, Clone)]
pub struct StepSamples {
    pub dofs: Vec<Vec<f64>>,
}

/// Cut trials into heel-strike-to-heel-strike steps (heel force, training-time only), keeping
/// steps no longer than `cfg.max_step_secs`. DOF order: observed then controlled.
pub fn steps_of(trials: &[Trial], cfg: &TrainConfig) -> Result<Vec<StepSamples>, EvalError> {
    let mut out = Vec::new();
    for t in trials {
        let hs = trial_heel_strikes(t, &cfg.segmentation)?;
        for w in hs.windows(2) {
            let (a, b) = (w[0], w[1]);
            if (b - a) as f64 / t.sample_rate_hz > cfg.max_step_secs || b - a < 10 {
                continue;
            }
            let dofs = t
                .observed
                .iter()
                .chain(&t.controlled)
                .map(|c| c.values[a..b].to_vec())
                .collect();
            out.push(StepSamples { dofs });
        }
    }
    Ok(out)
}

/// Linear resampling of one step onto `n` uniform phases `k / n` (gaps interpolated over,
/// NaN if the step has no finite sample).
pub fn resample_step(y: &[f64], n: usize) -> Vec<f64> {
    let len = y.len();
    (0..n)
        .map(|k| {
            let x = k as f64 / n as f64 * len as f64;
            let i = (x.floor() as usize).min(len - 1);
            let f = x - i as f64;
            let j = (i + 1).min(len - 1);
            match (y[i].is_finite(), y[j].is_finite()) {
                (true, true) => y[i] * (1.0 - f) + y[j] * f,
                (true, false) => y[i],
                (false, true) => y[j],
                _ => f64::NAN,
            }
        })
        .collect()
}

/// A basis to compare: its rows and how many weights it has.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CompareBasis {
    /// A periodic basis of the method library (von Mises or Fourier).
    Method(Basis),
    /// intprim's Gaussian basis: `n` centres evenly over [0, 1.01], width = centre spacing;
    /// not periodic.
    Gaussian { n: usize },
}

impl CompareBasis {
    pub fn len(&self) -> usize {
        match self {
            CompareBasis::Method(b) => b.len(),
            CompareBasis::Gaussian { n } => *n,
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn label(&self) -> String {
        match self {
            CompareBasis::Method(Basis::VonMises { n_bases, kappa }) => {
                format!("von Mises ({n_bases} bases, kappa {kappa:.2})")
            }
            CompareBasis::Method(Basis::Fourier { n_harmonics }) => format!(
                "Fourier ({n_harmonics} harmonics, {} weights)",
                1 + 2 * n_harmonics
            ),
            CompareBasis::Gaussian { n } => {
                format!("Gaussian, non-periodic ({n} bases, as intprim)")
            }
        }
    }
    /// Basis row at `phase` (cycles) into `out`.
    pub fn row_into(&self, phase: f64, out: &mut [f64]) {
        match self {
            CompareBasis::Method(b) => b.row_into(phase, out),
            CompareBasis::Gaussian { n } => {
                let spacing = 1.01 / (*n as f64 - 1.0).max(1.0);
                for (i, o) in out.iter_mut().enumerate() {
                    let c = i as f64 * spacing;
                    *o = (-(phase - c).powi(2) / (2.0 * spacing * spacing)).exp();
                }
            }
        }
    }
}

/// Ridge least squares `(A^T A + lambda mean_diag I) w = A^T y` over finite samples; `y[k]` at
/// phase `k / len`. `None` if fewer finite samples than weights or the solve fails.
pub fn fit_weights(basis: &CompareBasis, y: &[f64], ridge: f64) -> Option<Vec<f64>> {
    let b = basis.len();
    let rows: Vec<(f64, f64)> = y
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .map(|(k, &v)| (k as f64 / y.len() as f64, v))
        .collect();
    if rows.len() < b {
        return None;
    }
    let mut a = DMatrix::<f64>::zeros(rows.len(), b);
    let mut row = vec![0.0; b];
    for (r, (p, _)) in rows.iter().enumerate() {
        basis.row_into(*p, &mut row);
        for (c, v) in row.iter().enumerate() {
            a[(r, c)] = *v;
        }
    }
    let yv = DVector::from_iterator(rows.len(), rows.iter().map(|(_, v)| *v));
    let mut ata = a.transpose() * &a;
    let mean_diag = ata.diagonal().mean().max(1e-300);
    for i in 0..b {
        ata[(i, i)] += ridge.max(1e-12) * mean_diag;
    }
    let aty = a.transpose() * yv;
    ata.cholesky()
        .map(|c| c.solve(&aty).iter().copied().collect())
}

/// Evaluate a fitted basis at `phase`.
pub fn eval_fit(basis: &CompareBasis, w: &[f64], phase: f64) -> f64 {
    let mut row = vec![0.0; basis.len()];
    basis.row_into(phase, &mut row);
    row.iter().zip(w).map(|(a, b)| a * b).sum()
}

/// Reproduction error of one DOF (Table 5.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reproduction {
    /// Mean squared error, DOF unit squared.
    pub mse: f64,
    /// Mean absolute percentage error over samples whose reference lies more than 10 % of the
    /// trajectories' p1..p99 range above p1 (near-zero references excluded), %.
    pub mape_pct: f64,
    /// |fit(1) - fit(0)| / range, %: the discontinuity at 0/360 degrees.
    pub gap_pct: f64,
    pub n_trajectories: usize,
}

fn percentile(v: &[f64], pct: f64) -> f64 {
    gaitcast_method::segment::percentile(v, pct)
}

/// Fit every trajectory (phase `k / len`) and score the fits.
pub fn reproduction(basis: &CompareBasis, trajectories: &[Vec<f64>], ridge: f64) -> Reproduction {
    let all: Vec<f64> = trajectories
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let lo = percentile(&all, 1.0);
    let range = (percentile(&all, 99.0) - lo).max(1e-12);
    let (mut se, mut n, mut ape, mut na, mut gap, mut ng) = (0.0, 0usize, 0.0, 0usize, 0.0, 0usize);
    for y in trajectories {
        let Some(w) = fit_weights(basis, y, ridge) else {
            continue;
        };
        for (k, &v) in y.iter().enumerate() {
            if !v.is_finite() {
                continue;
            }
            let f = eval_fit(basis, &w, k as f64 / y.len() as f64);
            se += (f - v).powi(2);
            n += 1;
            if v > lo + 0.1 * range && v.abs() > 1e-12 {
                ape += ((f - v) / v).abs();
                na += 1;
            }
        }
        gap += (eval_fit(basis, &w, 1.0) - eval_fit(basis, &w, 0.0)).abs() / range * 100.0;
        ng += 1;
    }
    let div = |a: f64, b: usize| if b == 0 { f64::NAN } else { a / b as f64 };
    Reproduction {
        mse: div(se, n),
        mape_pct: 100.0 * div(ape, na),
        gap_pct: div(gap, ng),
        n_trajectories: ng,
    }
}

/// One row of the basis comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BasisRow {
    pub basis: String,
    pub n_weights: usize,
    pub dof: String,
    /// Fit of the mean trajectory over the steps (resampled to 100 phase points), as Table 5.2.
    pub mean_trajectory: Reproduction,
    /// Fit of every single step (its own samples).
    pub per_step: Reproduction,
}

/// Basis comparison on `steps`: von Mises with `n_bases` (the model's kappa rule), Fourier
/// with the harmonics that give about as many weights, and intprim's Gaussian basis.
pub fn basis_comparison(
    steps: &[StepSamples],
    dof_names: &[String],
    n_bases: usize,
    ridge: f64,
) -> Vec<BasisRow> {
    let harmonics = (n_bases.saturating_sub(1) / 2).max(1);
    let bases = [
        CompareBasis::Method(Basis::von_mises_auto(n_bases, 1.0)),
        CompareBasis::Method(Basis::Fourier {
            n_harmonics: harmonics,
        }),
        CompareBasis::Gaussian { n: n_bases },
    ];
    let mut rows = Vec::new();
    for (d, name) in dof_names.iter().enumerate() {
        let per_step: Vec<Vec<f64>> = steps
            .iter()
            .filter_map(|s| s.dofs.get(d).cloned())
            .collect();
        let resampled: Vec<Vec<f64>> = per_step
            .iter()
            .map(|y| resample_step(y, PHASE_POINTS))
            .collect();
        let mean: Vec<f64> = (0..PHASE_POINTS)
            .map(|k| {
                let v: Vec<f64> = resampled
                    .iter()
                    .map(|r| r[k])
                    .filter(|x| x.is_finite())
                    .collect();
                if v.is_empty() {
                    f64::NAN
                } else {
                    v.iter().sum::<f64>() / v.len() as f64
                }
            })
            .collect();
        for b in &bases {
            rows.push(BasisRow {
                basis: b.label(),
                n_weights: b.len(),
                dof: name.clone(),
                mean_trajectory: reproduction(b, std::slice::from_ref(&mean), ridge),
                per_step: reproduction(b, &per_step, ridge),
            });
        }
    }
    rows
}

/// PCA of the walking samples (thesis 5.2.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pca {
    pub channels: Vec<String>,
    pub n_samples: usize,
    /// Fraction of the total variance per component, largest first.
    pub explained: Vec<f64>,
    /// Cumulative fraction of the first four components (the thesis reports 82.0 %).
    pub first_four: f64,
    /// Share of the first four components' variance carried by each channel:
    /// `sum_k<4 lambda_k v_jk^2 / sum_k<4 lambda_k` (sums to 1 over channels).
    pub channel_share_first_four: Vec<f64>,
}

/// PCA over the samples from each trial's first to last heel strike, of every observed,
/// controlled and raw IMU channel (standardised); rows with a gap in any channel are skipped.
pub fn pca(trials: &[Trial], cfg: &TrainConfig) -> Result<Pca, EvalError> {
    let Some(first) = trials.first() else {
        return Err(EvalError::Input(
            "PCA needs at least one training trial".into(),
        ));
    };
    let channels: Vec<String> = first
        .observed
        .iter()
        .chain(&first.controlled)
        .chain(&first.imu_raw)
        .map(|c| c.name.clone())
        .collect();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for t in trials {
        let chans: Vec<&[f64]> = t
            .observed
            .iter()
            .chain(&t.controlled)
            .chain(&t.imu_raw)
            .map(|c| c.values.as_slice())
            .collect();
        let names: Vec<&str> = t
            .observed
            .iter()
            .chain(&t.controlled)
            .chain(&t.imu_raw)
            .map(|c| c.name.as_str())
            .collect();
        if names != channels.iter().map(String::as_str).collect::<Vec<_>>() {
            return Err(EvalError::Input(format!(
                "PCA: trial {} has channels {names:?}, the first trial {channels:?}",
                t.name
            )));
        }
        let hs = trial_heel_strikes(t, &cfg.segmentation)?;
        let (Some(&a), Some(&b)) = (hs.first(), hs.last()) else {
            continue;
        };
        for k in a..=b {
            let r: Vec<f64> = chans.iter().map(|c| c[k]).collect();
            if r.iter().all(|v| v.is_finite()) {
                rows.push(r);
            }
        }
    }
    let p = channels.len();
    let n = rows.len();
    if n <= p {
        return Err(EvalError::Input(format!(
            "PCA: only {n} walking samples for {p} channels"
        )));
    }
    let mut x = DMatrix::<f64>::from_fn(n, p, |i, j| rows[i][j]);
    for j in 0..p {
        let col = x.column(j);
        let mean = col.mean();
        let sd = (col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0))
            .sqrt()
            .max(1e-12);
        for i in 0..n {
            x[(i, j)] = (x[(i, j)] - mean) / sd;
        }
    }
    let cov = (x.transpose() * &x) / (n as f64 - 1.0);
    let eig = SymmetricEigen::new(cov);
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let total: f64 = eig.eigenvalues.iter().map(|v| v.max(0.0)).sum();
    let explained: Vec<f64> = order
        .iter()
        .map(|&i| eig.eigenvalues[i].max(0.0) / total)
        .collect();
    let k4 = order.iter().take(4).copied().collect::<Vec<_>>();
    let lam4: f64 = k4.iter().map(|&i| eig.eigenvalues[i].max(0.0)).sum();
    let share = (0..p)
        .map(|j| {
            k4.iter()
                .map(|&i| eig.eigenvalues[i].max(0.0) * eig.eigenvectors[(j, i)].powi(2))
                .sum::<f64>()
                / lam4
        })
        .collect();
    Ok(Pca {
        channels,
        n_samples: n,
        first_four: explained.iter().take(4).sum(),
        explained,
        channel_share_first_four: share,
    })
}

/// Everything under `"analyses"` in the JSON and the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Analyses {
    pub n_training_steps: usize,
    pub basis_comparison: Vec<BasisRow>,
    pub pca: Option<Pca>,
    /// Why PCA is missing, if it is.
    pub pca_error: Option<String>,
}

/// Run the analyses on the training trials.
pub fn run_analyses(
    train: &[Trial],
    cfg: &TrainConfig,
    n_bases: usize,
) -> Result<Analyses, EvalError> {
    let steps = steps_of(train, cfg)?;
    let names: Vec<String> = train
        .first()
        .map(|t| {
            t.observed
                .iter()
                .chain(&t.controlled)
                .map(|c| c.name.clone())
                .collect()
        })
        .unwrap_or_default();
    let basis_comparison = basis_comparison(&steps, &names, n_bases, cfg.ridge);
    let (pca, pca_error) = match pca(train, cfg) {
        Ok(p) => (Some(p), None),
        Err(e) => (None, Some(e.to_string())),
    };
    Ok(Analyses {
        n_training_steps: steps.len(),
        basis_comparison,
        pca,
        pca_error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_method::Channel;
    use std::f64::consts::TAU;

    #[test]
    fn periodic_bases_have_no_gap_and_the_gaussian_one_does() {
        // A smooth periodic function with a sharp local feature, sampled over one cycle.
        let y: Vec<f64> = (0..100)
            .map(|k| {
                let p = k as f64 / 100.0;
                10.0 + 5.0 * (TAU * p).sin() + 8.0 * (-((p - 0.6) / 0.05).powi(2)).exp()
            })
            .collect();
        let vm = CompareBasis::Method(Basis::von_mises_auto(16, 1.0));
        let g = CompareBasis::Gaussian { n: 16 };
        let rv = reproduction(&vm, std::slice::from_ref(&y), 1e-6);
        let rg = reproduction(&g, std::slice::from_ref(&y), 1e-6);
        assert!(rv.gap_pct < 1e-6, "von Mises gap {}", rv.gap_pct);
        assert!(
            rg.gap_pct > 0.1,
            "non-periodic basis should show a gap, got {}",
            rg.gap_pct
        );
        assert!(rv.mape_pct < 2.0, "von Mises MAPE {}", rv.mape_pct);
        let f = CompareBasis::Method(Basis::Fourier { n_harmonics: 7 });
        assert!(reproduction(&f, std::slice::from_ref(&y), 1e-6).gap_pct < 1e-6);
    }

    #[test]
    fn pca_of_a_circle_plus_noise_puts_two_components_first() {
        let n = 2000;
        let mk = |name: &str, f: &dyn Fn(f64) -> f64| Channel {
            name: name.into(),
            values: (0..n).map(|k| f(k as f64)).collect(),
        };
        // heel force: a pulse once per 100 samples so the segmentation finds steps.
        let heel = mk("heel_counts", &|k| {
            if (k as usize) % 100 < 20 {
                1000.0
            } else {
                0.0
            }
        });
        let t = Trial {
            name: "synthetic".into(),
            sample_rate_hz: 100.0,
            imu_raw: vec![],
            observed: vec![
                mk("a", &|k| (TAU * k / 100.0).cos()),
                mk("b", &|k| (TAU * k / 100.0).sin()),
            ],
            controlled: vec![heel, mk("tiny", &|k| 1e-3 * ((k * 7.3).sin()))],
            heel_index: Some(0),
        };
        let p = pca(&[t], &TrainConfig::default()).expect("pca");
        assert_eq!(p.channels.len(), 4);
        let s: f64 = p.explained.iter().sum();
        assert!((s - 1.0).abs() < 1e-9);
        assert!(p.explained.windows(2).all(|w| w[0] >= w[1] - 1e-12));
        let share: f64 = p.channel_share_first_four.iter().sum();
        assert!((share - 1.0).abs() < 1e-9);
    }

    #[test]
    fn resampling_keeps_the_endpoints_and_linear_values() {
        let y: Vec<f64> = (0..50).map(|k| 2.0 * k as f64).collect();
        let r = resample_step(&y, 100);
        assert_eq!(r.len(), 100);
        assert_eq!(r[0], 0.0);
        assert!((r[50] - 50.0).abs() < 1e-9);
    }
}
