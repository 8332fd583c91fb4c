//! Kalman conditioning of the weight distribution (thesis 2.2.2, eqs. for K, mu+, Sigma+).
//!
//! State: the concatenated weight vector `w` (length `n = D * B`, DOF `d` occupies
//! `d*B .. (d+1)*B`). An observation of DOF `d` at phase `p` is `y_d = Phi(p)^T w_d + v`,
//! `v ~ N(0, r_d)`, so each row of `H` has only `B` non-zeros: the update forms
//! `P = Sigma H^T` (n x m) from those columns only, factors `S = H P + R` by Cholesky, and
//! updates `mu += P S^-1 e`, `Sigma -= (P L^-T)(P L^-T)^T`. That downdate equals the Joseph
//! form `(I-KH) Sigma (I-KH)^T + K R K^T` for the optimal gain and is symmetric by
//! construction: [`crate::linalg::sym_downdate`] computes each upper element once, in one
//! pass per row for all `m` rows of `P L^-T`, and copies it onto its mirror. Cost: about
//! `n^2 m / 2` multiply-adds per sample for the downdate plus `n B m` for `P`.
//!
//! Process model across time (stated here, used by every estimator): the belief relaxes toward
//! the prior as an Ornstein-Uhlenbeck process in phase,
//! `w - mu0 <- a (w - mu0)`, `Sigma <- a^2 Sigma + (1 - a^2) Sigma0`, `a = rho^(dphase)`,
//! where `rho` in [0, 1] is the fraction of the deviation that survives one full cycle. The
//! belief therefore carries over across heel strike instead of resetting.

use crate::linalg;
use crate::prior::Prior;

/// Gaussian belief over the weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Belief {
    pub mean: Vec<f64>,
    /// `n x n` row-major.
    pub cov: Vec<f64>,
    pub n: usize,
    /// Index of a phase entry in the state (BIP), whose column enters `H` via `phase_coef`.
    pub phase_index: Option<usize>,
    /// Normalised innovation squared of the last update's channel rows (see
    /// [`Belief::last_nis`]): `(nu^T S^-1 nu, number of channel rows)`.
    nis: (f64, usize),
    // scratch (no allocation per sample)
    p: Vec<f64>,
    s: Vec<f64>,
    e: Vec<f64>,
    u: Vec<f64>,
}

/// One scalar observation: DOF block offset, basis row, value, noise variance.
#[derive(Debug, Clone, Copy)]
pub struct ObsRow<'a> {
    /// Offset of the DOF's weights in the state (`d * B`).
    pub offset: usize,
    /// Basis row `Phi(phase)`, length `B`.
    pub row: &'a [f64],
    pub value: f64,
    /// Measurement noise variance, in the DOF's unit squared.
    pub noise_var: f64,
    /// Coefficient on the state's phase entry ([`Belief::phase_index`]), 0 if none: the
    /// EKF Jacobian `d(Phi(phase)^T w)/d phase` (thesis 2.4).
    pub phase_coef: f64,
    /// Predicted observation `h(mu)` when the model is nonlinear; `None` = `row^T mean`.
    pub predicted: Option<f64>,
}

impl Belief {
    /// The prior as a belief.
    pub fn from_prior(prior: &Prior) -> Belief {
        let n = prior.dim();
        Belief {
            mean: prior.mean.clone(),
            cov: prior.cov.clone(),
            n,
            phase_index: None,
            nis: (f64::NAN, 0),
            p: Vec::new(),
            s: Vec::new(),
            e: Vec::new(),
            u: Vec::new(),
        }
    }

    /// Kalman update on the given observations. Observations with a non-finite value are
    /// skipped (a gap: predict only). Returns `false` (and leaves the belief unchanged) if the
    /// innovation covariance is not positive definite.
    pub fn update(&mut self, obs: &[ObsRow<'_>]) -> bool {
        let n = self.n;
        let mut idx = [0usize; 32];
        let mut m = 0;
        for (i, o) in obs.iter().enumerate() {
            if o.value.is_finite() && m < idx.len() {
                idx[m] = i;
                m += 1;
            }
        }
        let valid = |j: usize| &obs[idx[j]];
        self.nis = (f64::NAN, 0);
        if m == 0 {
            return true;
        }
        self.p.resize(n * m, 0.0);
        self.s.resize(m * m, 0.0);
        self.e.resize(m, 0.0);
        // P[:, j] = Sigma[:, off_j .. off_j + B] * row_j, stored column-major (p[j*n + i]).
        // Sigma is exactly symmetric (kept so below), so its columns are its rows: P[:, j] is
        // a sum of B contiguous rows scaled by row_j (axpy, vectorises; no reduction chain).
        for j in 0..m {
            let o = valid(j);
            let pj = &mut self.p[j * n..(j + 1) * n];
            pj.fill(0.0);
            linalg::add_scaled_rows(pj, o.row, &self.cov[o.offset * n..], n);
            if let (Some(pi), true) = (self.phase_index, o.phase_coef != 0.0) {
                let r = &self.cov[pi * n..(pi + 1) * n];
                for (x, &c) in pj.iter_mut().zip(r) {
                    *x += o.phase_coef * c;
                }
            }
            let h = o.predicted.unwrap_or_else(|| {
                linalg::dot(&self.mean[o.offset..o.offset + o.row.len()], o.row)
            });
            self.e[j] = o.value - h;
        }
        for j in 0..m {
            let oj = valid(j);
            for k in 0..m {
                let pk = &self.p[k * n + oj.offset..k * n + oj.offset + oj.row.len()];
                self.s[j * m + k] = linalg::dot(oj.row, pk);
                if let Some(pi) = self.phase_index {
                    self.s[j * m + k] += oj.phase_coef * self.p[k * n + pi];
                }
            }
            self.s[j * m + j] += oj.noise_var;
        }
        // symmetrise S (rounding)
        for j in 0..m {
            for k in (j + 1)..m {
                let v = 0.5 * (self.s[j * m + k] + self.s[k * m + j]);
                self.s[j * m + k] = v;
                self.s[k * m + j] = v;
            }
        }
        if !linalg::cholesky_in_place(&mut self.s, m) {
            return false;
        }
        // alpha = S^-1 e ; mean += P alpha. After the forward substitution `e` holds
        // `L^-1 nu`; its leading `m_ch` entries depend only on the leading channel rows, so
        // their squared norm is `nu_ch^T S_ch^-1 nu_ch` (the channel rows' own NIS).
        linalg::forward_subst(&self.s, m, &mut self.e);
        let m_ch = (0..m).take_while(|&j| !valid(j).row.is_empty()).count();
        if m_ch > 0 {
            let q: f64 = self.e[..m_ch].iter().map(|x| x * x).sum();
            self.nis = (q, m_ch);
        }
        linalg::backward_subst_t(&self.s, m, &mut self.e);
        for j in 0..m {
            let a = self.e[j];
            for i in 0..n {
                self.mean[i] += self.p[j * n + i] * a;
            }
        }
        // U = P L^-T (row i of U solves L u_i = P_i), stored column-major: u[j*n + i], i.e.
        // W = U^T is m x n row-major. Forward substitution on whole columns,
        // u_j = (p_j - sum_{k<j} L_jk u_k) / L_jj: per element the same operations in the
        // same order as a row-wise solve, but contiguous over i.
        self.u.resize(n * m, 0.0);
        self.u.copy_from_slice(&self.p[..n * m]);
        for j in 0..m {
            let (done, rest) = self.u.split_at_mut(j * n);
            let uj = &mut rest[..n];
            for k in 0..j {
                let l = self.s[j * m + k];
                for (x, &y) in uj.iter_mut().zip(&done[k * n..(k + 1) * n]) {
                    *x -= l * y;
                }
            }
            let d = self.s[j * m + j];
            for x in uj.iter_mut() {
                *x /= d;
            }
        }
        // Sigma -= U U^T = W^T W: one symmetric rank-m pass, kept exactly symmetric.
        linalg::sym_downdate(&mut self.cov, n, &self.u, m);
        true
    }

    /// The normalised innovation squared of the last [`Belief::update`] over its *channel*
    /// rows (rows with a basis row; direct phase measurements, whose `row` is empty, are
    /// left out), `nu^T S^-1 nu` with `nu = y - h(mu)` and `S = H Sigma H^T + R` (before
    /// the update), and the number of such rows. The channel rows must come first in the
    /// update (every estimator here appends the phase aids after them). `None` if the last
    /// update had no finite channel observation.
    ///
    /// Under the model, `nu ~ N(0, S)`, so `NIS / rows` has mean 1 (Bar-Shalom, Li &
    /// Kirubarajan 2001, 5.4.2, the NIS consistency test).
    pub fn last_nis(&self) -> Option<(f64, usize)> {
        (self.nis.1 > 0 && self.nis.0.is_finite()).then_some(self.nis)
    }

    /// A belief over an arbitrary state (mean, `n x n` covariance).
    pub fn new(mean: Vec<f64>, cov: Vec<f64>) -> Belief {
        let n = mean.len();
        Belief {
            mean,
            cov,
            n,
            phase_index: None,
            nis: (f64::NAN, 0),
            p: Vec::new(),
            s: Vec::new(),
            e: Vec::new(),
            u: Vec::new(),
        }
    }

    /// Relaxes toward the prior: `a = rho^dphase` (see module doc). `dphase` in cycles >= 0.
    pub fn relax_toward(&mut self, prior: &Prior, rho_per_cycle: f64, dphase: f64) {
        if dphase <= 0.0 || rho_per_cycle >= 1.0 {
            return;
        }
        let a = rho_per_cycle.max(0.0).powf(dphase);
        let a2 = a * a;
        for (m, m0) in self.mean.iter_mut().zip(&prior.mean) {
            *m = m0 + a * (*m - m0);
        }
        for (c, c0) in self.cov.iter_mut().zip(&prior.cov) {
            *c = a2 * *c + (1.0 - a2) * c0;
        }
    }

    /// Mean and variance of `Phi(row)^T w_d` for the DOF at `offset` (no measurement noise).
    pub fn read(&self, offset: usize, row: &[f64]) -> (f64, f64) {
        let mean = linalg::dot(&self.mean[offset..offset + row.len()], row);
        let var = linalg::quad_form_block(&self.cov, self.n, offset, row).max(0.0);
        (mean, var)
    }
}
