//! The prior predictive likelihood of the observed DOFs under one expert (thesis 2.2.1 and
//! 2.2.2; Paraschos et al. 2013, eqs. 1-3): with weights `w ~ N(mu_w, Sigma_w)` and
//! `y_d(z) = Phi(z)^T w_d + eps_d`, `eps_d ~ N(0, r_d)`, the observed DOFs at phase `z` are
//! jointly Gaussian,
//!
//! ```text
//! mean_d   = Phi(z)^T mu_w[d]                       (d = observed DOF, B weights each)
//! cov_de   = Phi(z)^T Sigma_w[d, e] Phi(z) + r_d [d == e]
//! log p(y) = -1/2 (m ln 2 pi + ln det C + (y - mean)^T C^-1 (y - mean))
//! ```
//!
//! `r_d` is the model's basis-fit residual variance of DOF `d` (`Model::residual_var`).
//! Scoring each expert with this density at its own phase estimate is the recognition signal
//! of the library: the mixture-of-experts selector that thesis 6.2.2 ("continuous activity
//! switching via mixtures of symbiotic controllers") leaves as future work.

use gaitcast_method::linalg::{cholesky_in_place, dot, forward_subst};
use gaitcast_method::Model;

/// Largest number of observed DOFs scored jointly (the rest are ignored).
pub const MAX_OBSERVED: usize = 8;

/// `x^T A[off_a.., off_b..] y` for the `n x n` row-major `a` (blocks of `x.len()` x `y.len()`).
fn bilinear_block(a: &[f64], n: usize, off_a: usize, off_b: usize, x: &[f64], y: &[f64]) -> f64 {
    x.iter()
        .enumerate()
        .map(|(i, xi)| {
            xi * dot(
                &a[(off_a + i) * n + off_b..(off_a + i) * n + off_b + y.len()],
                y,
            )
        })
        .sum()
}

/// Scratch for [`log_predictive`] (no allocation per sample).
#[derive(Debug, Clone)]
pub struct PredictiveScratch {
    row: Vec<f64>,
    cov: Vec<f64>,
    err: Vec<f64>,
}

impl PredictiveScratch {
    pub fn new(model: &Model) -> Self {
        let m = model.observed_names.len().min(MAX_OBSERVED);
        PredictiveScratch {
            row: vec![0.0; model.basis.len()],
            cov: vec![0.0; m * m],
            err: vec![0.0; m],
        }
    }
}

/// Mean and variance of observed DOF `d` at `phase` under the model's prior predictive
/// (units of the DOF and its square).
pub fn predictive_moments(model: &Model, phase: f64, d: usize) -> (f64, f64) {
    let b = model.basis.len();
    let row = model.basis.row(phase);
    let n = model.prior.dim();
    let mean = dot(&model.prior.mean[d * b..(d + 1) * b], &row);
    let var = bilinear_block(&model.prior.cov, n, d * b, d * b, &row, &row) + model.residual_var[d];
    (mean, var)
}

/// Joint log density (nats) of the observed sample `observed` (in `Model::observed_names`
/// order) at `phase` under the model's prior predictive, robustified: the squared
/// Mahalanobis distance is capped at `m * outlier_sd^2` (`m` observed DOFs), i.e. a sample
/// further out than that counts as an outlier whose density is held at the cap, so one badly
/// placed phase cannot outweigh a stride of well explained samples. `None` when the phase or
/// any observed value is not finite, or the covariance is not positive definite.
pub fn log_predictive(
    model: &Model,
    phase: f64,
    observed: &[f64],
    outlier_sd: f64,
    s: &mut PredictiveScratch,
) -> Option<f64> {
    let m = model
        .observed_names
        .len()
        .min(MAX_OBSERVED)
        .min(observed.len());
    if m == 0 || !phase.is_finite() || observed[..m].iter().any(|v| !v.is_finite()) {
        return None;
    }
    let b = model.basis.len();
    let n = model.prior.dim();
    model.basis.row_into(phase, &mut s.row);
    let mm = s.cov.len().min(m * m);
    if mm < m * m {
        return None;
    }
    #[allow(
        clippy::needless_range_loop,
        reason = "the index addresses several parallel arrays"
    )]
    for d in 0..m {
        s.err[d] = observed[d] - dot(&model.prior.mean[d * b..(d + 1) * b], &s.row);
        for e in 0..=d {
            let mut c = bilinear_block(&model.prior.cov, n, d * b, e * b, &s.row, &s.row);
            if d == e {
                c += model.residual_var[d];
            }
            s.cov[d * m + e] = c;
            s.cov[e * m + d] = c;
        }
    }
    let cov = &mut s.cov[..m * m];
    if !cholesky_in_place(cov, m) {
        return None;
    }
    let log_det: f64 = (0..m).map(|i| 2.0 * cov[i * m + i].ln()).sum();
    let err = &mut s.err[..m];
    forward_subst(cov, m, err);
    let maha: f64 = err
        .iter()
        .map(|e| e * e)
        .sum::<f64>()
        .min(m as f64 * outlier_sd * outlier_sd);
    Some(-0.5 * (m as f64 * (2.0 * std::f64::consts::PI).ln() + log_det + maha))
}
