//! Cyclic basis functions over phase in [0, 1) (thesis 4.1.2).
//!
//! - von Mises: `psi_i(phase) = exp(kappa (cos(2 pi (phase - c_i)) - 1))`, `c_i = i / B`
//!   (centres spaced on the circle, so 0 and 1 are the same point and there is no gap).
//! - Fourier: `[1, cos(2 pi k phase), sin(2 pi k phase)]` for integer harmonics `k = 1..=K`
//!   (integer harmonics are the only frequencies that agree at 0 and 360 degrees).
//!
//! A trajectory sampled at phases `p_j` is `y_j ~ Phi(p_j)^T w`; [`Basis::fit`] is the ridge
//! least-squares estimate `w = (Phi^T Phi + lambda I)^-1 Phi^T y`.

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

use crate::linalg;

/// Which family of cyclic basis functions, with its size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Basis {
    /// `n_bases` von Mises bumps with concentration `kappa` (dimensionless).
    VonMises { n_bases: usize, kappa: f64 },
    /// Constant plus `n_harmonics` cosine/sine pairs: `1 + 2 n_harmonics` functions.
    Fourier { n_harmonics: usize },
}

impl Basis {
    /// A von Mises basis whose neighbouring bumps cross at half height times `width_factor`
    /// (1.0: `psi` is 0.5 at the neighbouring centre; larger = wider bumps).
    pub fn von_mises_auto(n_bases: usize, width_factor: f64) -> Basis {
        let spacing = TAU / n_bases.max(1) as f64;
        let kappa = std::f64::consts::LN_2 / (1.0 - spacing.cos()) / (width_factor * width_factor);
        Basis::VonMises { n_bases, kappa }
    }

    /// Number of basis functions (weights per DOF).
    pub fn len(&self) -> usize {
        match *self {
            Basis::VonMises { n_bases, .. } => n_bases,
            Basis::Fourier { n_harmonics } => 1 + 2 * n_harmonics,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Fills `out` (length [`Basis::len`]) with the basis row at `phase` (cycles; any real,
    /// taken mod 1).
    pub fn row_into(&self, phase: f64, out: &mut [f64]) {
        match *self {
            Basis::VonMises { n_bases, kappa } => {
                for (i, o) in out.iter_mut().enumerate().take(n_bases) {
                    let c = i as f64 / n_bases as f64;
                    *o = (kappa * ((TAU * (phase - c)).cos() - 1.0)).exp();
                }
            }
            Basis::Fourier { n_harmonics } => {
                out[0] = 1.0;
                for k in 1..=n_harmonics {
                    let a = TAU * k as f64 * phase;
                    out[2 * k - 1] = a.cos();
                    out[2 * k] = a.sin();
                }
            }
        }
    }

    /// The basis row at `phase` as a new vector.
    pub fn row(&self, phase: f64) -> Vec<f64> {
        let mut v = vec![0.0; self.len()];
        self.row_into(phase, &mut v);
        v
    }

    /// Derivative of the basis row with respect to phase (per cycle), into `out`.
    pub fn d_row_into(&self, phase: f64, out: &mut [f64]) {
        match *self {
            Basis::VonMises { n_bases, kappa } => {
                for (i, o) in out.iter_mut().enumerate().take(n_bases) {
                    let c = i as f64 / n_bases as f64;
                    let a = TAU * (phase - c);
                    *o = (kappa * (a.cos() - 1.0)).exp() * (-kappa * a.sin() * TAU);
                }
            }
            Basis::Fourier { n_harmonics } => {
                out[0] = 0.0;
                for k in 1..=n_harmonics {
                    let f = TAU * k as f64;
                    let a = f * phase;
                    out[2 * k - 1] = -f * a.sin();
                    out[2 * k] = f * a.cos();
                }
            }
        }
    }

    /// [`Basis::row_into`] and [`Basis::d_row_into`] at the same phase in one pass (each
    /// cosine, sine and exponential once); the values are bit-identical to the two calls.
    pub fn row_and_d_row_into(&self, phase: f64, row: &mut [f64], d_row: &mut [f64]) {
        match *self {
            Basis::VonMises { n_bases, kappa } => {
                for (i, (o, d)) in row
                    .iter_mut()
                    .zip(d_row.iter_mut())
                    .enumerate()
                    .take(n_bases)
                {
                    let c = i as f64 / n_bases as f64;
                    let a = TAU * (phase - c);
                    let e = (kappa * (a.cos() - 1.0)).exp();
                    *o = e;
                    *d = e * (-kappa * a.sin() * TAU);
                }
            }
            Basis::Fourier { n_harmonics } => {
                row[0] = 1.0;
                d_row[0] = 0.0;
                for k in 1..=n_harmonics {
                    let f = TAU * k as f64;
                    let a = f * phase;
                    let (sn, cs) = (a.sin(), a.cos());
                    row[2 * k - 1] = cs;
                    row[2 * k] = sn;
                    d_row[2 * k - 1] = -f * sn;
                    d_row[2 * k] = f * cs;
                }
            }
        }
    }

    /// Ridge least-squares weights of one DOF: `y[j]` observed at `phase[j]`.
    /// `ridge` is lambda relative to the mean diagonal of `Phi^T Phi` (dimensionless).
    /// Returns `None` when there are no finite samples.
    pub fn fit(&self, phase: &[f64], y: &[f64], ridge: f64) -> Option<Vec<f64>> {
        let b = self.len();
        let mut ata = vec![0.0; b * b];
        let mut aty = vec![0.0; b];
        let mut row = vec![0.0; b];
        let mut n = 0usize;
        for (&p, &v) in phase.iter().zip(y) {
            if !v.is_finite() || !p.is_finite() {
                continue;
            }
            n += 1;
            self.row_into(p, &mut row);
            for i in 0..b {
                aty[i] += row[i] * v;
                for j in 0..b {
                    ata[i * b + j] += row[i] * row[j];
                }
            }
        }
        if n == 0 {
            return None;
        }
        let mean_diag = (0..b).map(|i| ata[i * b + i]).sum::<f64>() / b as f64;
        let lambda = ridge.max(1e-12) * mean_diag.max(1e-300);
        for i in 0..b {
            ata[i * b + i] += lambda;
        }
        linalg::spd_solve(&ata, b, &aty)
    }

    /// The reproduced value `Phi(phase)^T w`.
    pub fn eval(&self, phase: f64, w: &[f64]) -> f64 {
        let mut row = vec![0.0; self.len()];
        self.row_into(phase, &mut row);
        linalg::dot(&row, w)
    }
}

/// The basis rows at one fixed set of phases, for fitting several trajectories sampled at
/// those phases (every DOF of one training step) with [`Basis::fit`]'s ridge least squares
/// (thesis 4.1.2, `w = (Phi^T Phi + lambda I)^-1 Phi^T y`): the rows are computed once, and
/// `Phi^T Phi` with its Cholesky factor once per set of usable samples (a trajectory's
/// non-finite samples drop out, so a trajectory with other gaps gets its own factor).
///
/// [`Design::fit`] performs the same floating-point operations in the same order as
/// [`Basis::fit`] on the same phases, so the weights are bit-identical; it only skips
/// recomputing what does not depend on `y`.
#[derive(Debug, Clone)]
pub struct Design {
    b: usize,
    /// `len x b` row-major: row `k` is `Phi(phase[k])` (zeros where the phase is not finite).
    rows: Vec<f64>,
    phase_ok: Vec<bool>,
    /// The last factor: (usable-sample mask, ridge, Cholesky factor of `Phi^T Phi + lambda I`
    /// or `None` if there was no usable sample or it was not positive definite).
    cache: Option<(Vec<bool>, f64, Option<Vec<f64>>)>,
    mask: Vec<bool>,
}

impl Design {
    /// The rows of `basis` at `phase` (cycles), `phase.len() x basis.len()`.
    pub fn new(basis: &Basis, phase: &[f64]) -> Design {
        let b = basis.len();
        let mut rows = vec![0.0; phase.len() * b];
        for (&p, r) in phase.iter().zip(rows.chunks_exact_mut(b.max(1))) {
            if p.is_finite() {
                basis.row_into(p, r);
            }
        }
        Design {
            b,
            rows,
            phase_ok: phase.iter().map(|p| p.is_finite()).collect(),
            cache: None,
            mask: Vec::new(),
        }
    }

    /// Number of phases (samples).
    pub fn len(&self) -> usize {
        self.phase_ok.len()
    }

    pub fn is_empty(&self) -> bool {
        self.phase_ok.is_empty()
    }

    /// Row `k`, `Phi(phase[k])` (length `B`).
    pub fn row(&self, k: usize) -> &[f64] {
        &self.rows[k * self.b..(k + 1) * self.b]
    }

    /// `Phi(phase[k])^T w`, as [`Basis::eval`].
    pub fn eval(&self, k: usize, w: &[f64]) -> f64 {
        linalg::dot(self.row(k), w)
    }

    /// [`Basis::fit`] of `y` (one value per phase; non-finite = not observed) with the same
    /// `ridge`; `None` when no sample is usable or the system is not positive definite.
    /// Panics if `y` is shorter than the phases.
    pub fn fit(&mut self, y: &[f64], ridge: f64) -> Option<Vec<f64>> {
        let b = self.b;
        let y = &y[..self.len()];
        self.mask.clear();
        self.mask.extend(
            y.iter()
                .zip(&self.phase_ok)
                .map(|(v, &ok)| ok && v.is_finite()),
        );
        let fresh = match &self.cache {
            Some((mask, r, _)) => *mask != self.mask || r.to_bits() != ridge.to_bits(),
            None => true,
        };
        if fresh {
            let factor = self.factor(ridge);
            self.cache = Some((self.mask.clone(), ridge, factor));
        }
        let l = self.cache.as_ref().and_then(|c| c.2.as_ref())?;
        let mut aty = vec![0.0; b];
        for (k, &v) in y.iter().enumerate() {
            if !self.mask[k] {
                continue;
            }
            let row = &self.rows[k * b..(k + 1) * b];
            for i in 0..b {
                aty[i] += row[i] * v;
            }
        }
        linalg::forward_subst(l, b, &mut aty);
        linalg::backward_subst_t(l, b, &mut aty);
        Some(aty)
    }

    /// Cholesky factor of `Phi^T Phi + lambda I` over the samples in `self.mask`.
    fn factor(&self, ridge: f64) -> Option<Vec<f64>> {
        let b = self.b;
        let mut ata = vec![0.0; b * b];
        let mut n = 0usize;
        for (k, _) in self.mask.iter().enumerate().filter(|(_, &u)| u) {
            n += 1;
            let row = &self.rows[k * b..(k + 1) * b];
            // upper triangle only; the lower one is the same sums (x y = y x exactly)
            for i in 0..b {
                let (ri, rest) = (row[i], &row[i..]);
                for (a, &rj) in ata[i * b + i..(i + 1) * b].iter_mut().zip(rest) {
                    *a += ri * rj;
                }
            }
        }
        if n == 0 {
            return None;
        }
        for i in 0..b {
            for j in 0..i {
                ata[i * b + j] = ata[j * b + i];
            }
        }
        let mean_diag = (0..b).map(|i| ata[i * b + i]).sum::<f64>() / b as f64;
        let lambda = ridge.max(1e-12) * mean_diag.max(1e-300);
        for i in 0..b {
            ata[i * b + i] += lambda;
        }
        linalg::cholesky_in_place(&mut ata, b).then_some(ata)
    }
}

/// Reproduction error of a basis on a set of trajectories, as in thesis Table 5.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReproductionError {
    /// Mean squared error of the fit, in the trajectory's unit squared.
    pub mse: f64,
    /// Mean absolute percentage error over samples whose |reference| exceeds 10 % of the
    /// trajectories' range (near-zero references are excluded), in percent.
    pub mape_pct: f64,
    /// Mean |fit(1^-) - fit(0)| as a percentage of the range: the gap at 0/360 degrees.
    pub gap_pct: f64,
}

/// Fits each trajectory (sampled uniformly in phase over one cycle, `k / len`) with `basis`
/// and reports MSE, stance MAPE and the 0/360 gap. The fit of a Fourier or von Mises basis is
/// periodic, so its gap is zero by construction; a non-periodic model would show one.
pub fn reproduction_error(
    basis: &Basis,
    trajectories: &[Vec<f64>],
    ridge: f64,
) -> ReproductionError {
    let (mut se, mut n, mut ape, mut na, mut gap, mut ng) = (0.0, 0usize, 0.0, 0usize, 0.0, 0usize);
    let all: Vec<f64> = trajectories
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let range = (hi - lo).max(1e-12);
    for y in trajectories {
        if y.len() < 2 {
            continue;
        }
        let phase: Vec<f64> = (0..y.len()).map(|k| k as f64 / y.len() as f64).collect();
        let Some(w) = basis.fit(&phase, y, ridge) else {
            continue;
        };
        for (p, &v) in phase.iter().zip(y) {
            if !v.is_finite() {
                continue;
            }
            let f = basis.eval(*p, &w);
            se += (f - v) * (f - v);
            n += 1;
            if (v - lo).abs() > 0.1 * range && v.abs() > 1e-12 {
                ape += ((f - v) / v).abs();
                na += 1;
            }
        }
        let end = basis.eval(1.0 - 1e-9, &w);
        let start = basis.eval(0.0, &w);
        gap += (end - start).abs() / range * 100.0;
        ng += 1;
    }
    ReproductionError {
        mse: se / n.max(1) as f64,
        mape_pct: ape / na.max(1) as f64 * 100.0,
        gap_pct: gap / ng.max(1) as f64,
    }
}
