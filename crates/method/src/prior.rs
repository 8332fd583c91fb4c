//! The weight prior (thesis 2.2.2): per-step weight vectors of all DOFs concatenated
//! (observed DOFs first, then controlled), their mean and a shrunk covariance.
//!
//! Shrinkage: `Sigma = (1 - lambda) S + lambda diag(S)`, with `lambda` estimated as in
//! Schafer & Strimmer (2005), target D (the Ledoit-Wolf idea with a diagonal target):
//! `lambda = sum_{i != j} Var(s_ij) / sum_{i != j} s_ij^2`, clamped to [0, 1]. With a few dozen
//! steps and a hundred weights the sample covariance is singular; this makes it usable.

use serde::{Deserialize, Serialize};

use crate::MethodError;

/// Gaussian prior over the concatenated weight vector (length `n`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prior {
    /// Mean weight vector, length `n`.
    pub mean: Vec<f64>,
    /// Covariance, `n x n` row-major.
    pub cov: Vec<f64>,
    /// Shrinkage intensity used (0 = sample covariance, 1 = diagonal).
    pub shrinkage: f64,
    /// Number of steps it was learned from.
    pub n_steps: usize,
}

impl Prior {
    /// State size `n`.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }
}

/// How the covariance is shrunk.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shrinkage {
    /// Estimate the intensity from the data (Schafer-Strimmer target D).
    LedoitWolfDiagonal,
    /// A fixed intensity in [0, 1].
    Fixed { lambda: f64 },
}

/// Learns the prior from `weights` (`n_steps` rows of length `n`).
pub fn fit_prior(weights: &[Vec<f64>], shrinkage: Shrinkage) -> Result<Prior, MethodError> {
    let d = weights.len();
    if d < 2 {
        return Err(MethodError::NotEnoughSteps {
            found: d,
            needed: 2,
            detail: "a covariance needs at least two steps".into(),
        });
    }
    let n = weights[0].len();
    if weights.iter().any(|w| w.len() != n) {
        return Err(MethodError::BadConfig(
            "weight vectors of different lengths".into(),
        ));
    }
    let mut mean = vec![0.0; n];
    for w in weights {
        for (m, v) in mean.iter_mut().zip(w) {
            *m += v / d as f64;
        }
    }
    let centred: Vec<Vec<f64>> = weights
        .iter()
        .map(|w| w.iter().zip(&mean).map(|(v, m)| v - m).collect())
        .collect();
    let mut s = vec![0.0; n * n];
    for x in &centred {
        for i in 0..n {
            for j in i..n {
                s[i * n + j] += x[i] * x[j];
            }
        }
    }
    let denom = (d - 1) as f64;
    for i in 0..n {
        for j in i..n {
            s[i * n + j] /= denom;
            s[j * n + i] = s[i * n + j];
        }
    }
    let lambda = match shrinkage {
        Shrinkage::Fixed { lambda } => lambda.clamp(0.0, 1.0),
        Shrinkage::LedoitWolfDiagonal => {
            // Var(s_ij) = d / (d-1)^3 * sum_k (w_kij - mean_k w_kij)^2, w_kij = x_ki x_kj.
            let mut num = 0.0;
            let mut den = 0.0;
            let df = d as f64;
            // the centred weights by column (weight i over the steps), so the sum over the
            // steps below reads contiguous memory (same terms in the same order)
            let cols: Vec<f64> = (0..n)
                .flat_map(|i| centred.iter().map(move |x| x[i]))
                .collect();
            for i in 0..n {
                let xi = &cols[i * d..(i + 1) * d];
                for j in (i + 1)..n {
                    let xj = &cols[j * d..(j + 1) * d];
                    let wbar = s[i * n + j] * denom / df;
                    let mut v = 0.0;
                    for (a, b) in xi.iter().zip(xj) {
                        let e = a * b - wbar;
                        v += e * e;
                    }
                    num += 2.0 * v * df / (denom * denom * denom);
                    den += 2.0 * s[i * n + j] * s[i * n + j];
                }
            }
            if den > 0.0 {
                (num / den).clamp(0.0, 1.0)
            } else {
                1.0
            }
        }
    };
    let mut cov = s;
    for i in 0..n {
        for j in 0..n {
            if i != j {
                cov[i * n + j] *= 1.0 - lambda;
            }
        }
    }
    // Floor the diagonal so that a weight that never varied still has a little variance.
    let mean_var = (0..n).map(|i| cov[i * n + i]).sum::<f64>() / n as f64;
    for i in 0..n {
        cov[i * n + i] = cov[i * n + i].max(1e-9 * mean_var.max(1e-300));
    }
    Ok(Prior {
        mean,
        cov,
        shrinkage: lambda,
        n_steps: d,
    })
}
