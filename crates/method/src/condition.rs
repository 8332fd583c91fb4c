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
//! `n^2 m / 2` multiply-adds per sample for the downdate plus `n B m` for `P`. The joint
//! EKF's belief keeps only the blocks its outputs depend on ([`Kept::HeadAndBlocks`]):
//! at 4 observed and 4 controlled DOFs of 16 bases (`n = 130`) that is 6,979 of the
//! 8,515 upper entries, and the mirror copy shrinks to the 66 x 66 head.
//!
//! Process model across time (stated here, used by every estimator): the belief relaxes toward
//! the prior as an Ornstein-Uhlenbeck process in phase,
//! `w - mu0 <- a (w - mu0)`, `Sigma <- a^2 Sigma + (1 - a^2) Sigma0`, `a = rho^(dphase)`,
//! where `rho` in [0, 1] is the fraction of the deviation that survives one full cycle. The
//! belief therefore carries over across heel strike instead of resetting.

use crate::linalg;
use crate::prior::Prior;

/// Which covariance entries a [`Belief`] keeps up to date.
///
/// The joint EKF (thesis 2.4; [`crate::bip`]) never observes the controlled DOFs: its `H`
/// has entries only in the phase column and the observed DOFs' blocks, and its outputs read
/// each controlled DOF's own diagonal block. So the covariance between two *different*
/// controlled DOFs feeds nothing but itself: `P = Sigma H^T` reads only the rows of the
/// head (phase, rate, observed weights), the downdate `Sigma -= U U^T` of one entry needs
/// only its own row and column of `U`, and the carry-over relaxation and the phase-rate
/// predict are elementwise. Such a belief skips those entries (for 4 controlled DOFs of 16
/// bases, 6 of the 10 controlled-controlled blocks of 16 x 16 in the upper triangle) and
/// most of the lower triangle of the head rows (the transpose of their upper triangle);
/// no accessor returns what is not kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kept {
    /// Every entry of the `n x n` covariance (the plain conditioning of thesis 2.2.2).
    All,
    /// State `[lead | head blocks | tail blocks]`: `lead` entries (phase, rate), then
    /// blocks of `block` entries up to `head` (the observed DOFs' weights), then blocks of
    /// `block` entries that no observation touches (the controlled DOFs'). Kept: the upper
    /// triangle of the head rows (row `i < head`, columns `i..n`), and every block's own
    /// `block x block` diagonal block in full (both triangles: for the reads, and for `P`
    /// of an observation of a head block). Not kept: the entries between two different
    /// tail blocks, and the rest of the lower triangle of the head rows and below them
    /// (the transpose of kept entries, which is what [`Belief::cov_entry`] returns).
    HeadAndBlocks {
        lead: usize,
        head: usize,
        block: usize,
    },
}

/// Gaussian belief over the weights.
#[derive(Debug)]
pub struct Belief {
    pub mean: Vec<f64>,
    /// `n x n` row-major; only the entries [`Belief::kept`] names are up to date.
    cov: Vec<f64>,
    pub n: usize,
    /// Index of a phase entry in the state (BIP), whose column enters `H` via `phase_coef`.
    pub phase_index: Option<usize>,
    kept: Kept,
    /// Normalised innovation squared of the last update's channel rows (see
    /// [`Belief::last_nis`]): `(nu^T S^-1 nu, number of channel rows)`.
    nis: (f64, usize),
    // scratch (no allocation per sample)
    p: Vec<f64>,
    s: Vec<f64>,
    e: Vec<f64>,
    u: Vec<f64>,
}

/// Equal beliefs: the same layout, state and covariance over the entries they keep (the
/// dropped entries of a [`Kept::HeadAndBlocks`] belief hold NaN, which would never compare
/// equal), the same last NIS. The scratch buffers are not compared.
impl PartialEq for Belief {
    fn eq(&self, o: &Self) -> bool {
        let n = self.n;
        self.n == o.n
            && self.kept == o.kept
            && self.phase_index == o.phase_index
            && self.mean == o.mean
            && self.cov.len() == o.cov.len()
            && (self.nis == o.nis
                || (self.nis.0.is_nan() && o.nis.0.is_nan() && self.nis.1 == o.nis.1))
            && (0..n).all(|i| (0..n).all(|k| self.cov_entry(i, k) == o.cov_entry(i, k)))
    }
}

impl Clone for Belief {
    fn clone(&self) -> Self {
        Belief {
            mean: self.mean.clone(),
            cov: self.cov.clone(),
            n: self.n,
            phase_index: self.phase_index,
            kept: self.kept,
            nis: self.nis,
            p: self.p.clone(),
            s: self.s.clone(),
            e: self.e.clone(),
            u: self.u.clone(),
        }
    }

    /// Field by field into the existing buffers (no allocation when the sizes match).
    fn clone_from(&mut self, o: &Self) {
        self.mean.clone_from(&o.mean);
        self.cov.clone_from(&o.cov);
        self.n = o.n;
        self.phase_index = o.phase_index;
        self.kept = o.kept;
        self.nis = o.nis;
        self.p.clone_from(&o.p);
        self.s.clone_from(&o.s);
        self.e.clone_from(&o.e);
        self.u.clone_from(&o.u);
    }
}

/// [`Belief::update`] as a [`pulp::WithSimd`] op for [`linalg::simd`].
struct UpdateOp<'a, 'o> {
    bel: &'a mut Belief,
    obs: &'a [ObsRow<'o>],
}

impl pulp::WithSimd for UpdateOp<'_, '_> {
    type Output = bool;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> bool {
        self.bel.update_inner(self.obs)
    }
}

/// [`Belief::read`] as a [`pulp::WithSimd`] op for [`linalg::simd`].
struct ReadOp<'a> {
    bel: &'a Belief,
    offset: usize,
    row: &'a [f64],
}

impl pulp::WithSimd for ReadOp<'_> {
    type Output = (f64, f64);
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> (f64, f64) {
        self.bel.read_inner(self.offset, self.row)
    }
}

/// [`Belief::relax_weights`] as a [`pulp::WithSimd`] op for [`linalg::simd`].
struct RelaxOp<'a> {
    bel: &'a mut Belief,
    prior: &'a Prior,
    offset: usize,
    a: f64,
}

impl pulp::WithSimd for RelaxOp<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.bel
            .relax_weights_inner(self.prior, self.offset, self.a);
    }
}

/// `P[:, j] = Sigma[:, o..o + B] phi` (`pj`, length `n`) for an observation of the head
/// block at `o` of a [`Kept::HeadAndBlocks`] belief (`B` = the block size): entry `i` is
/// `sum_b phi_b Sigma[o + b][i]`, each term read from the row that keeps it: row `i` at
/// column `o + b` for the rows above the block (`i < o`), row `o + b` for the others (the
/// block's own rows keep both triangles of the diagonal block). Each entry is summed from
/// 0 in the order `b = 0, 1, ...`, as [`linalg::add_scaled_rows`] sums it over full rows,
/// so the result is bit-identical to that of the full, mirrored matrix. Rows above the
/// block are dot products of `B` contiguous entries (eight rows at a time: independent
/// chains); the rest is one [`linalg::add_scaled_rows`] over the block's rows from column
/// `o` on.
#[inline(always)]
fn p_column_upper(pj: &mut [f64], cov: &[f64], n: usize, o: usize, phi: &[f64]) {
    let bl = phi.len();
    // rows above the block: their columns o..o + B
    let mut i = 0;
    while i + 8 <= o {
        let mut acc = [0.0f64; 8];
        let r: [&[f64]; 8] = std::array::from_fn(|q| &cov[(i + q) * n + o..(i + q) * n + o + bl]);
        for (b, &f) in phi.iter().enumerate() {
            for q in 0..8 {
                acc[q] += f * r[q][b];
            }
        }
        pj[i..i + 8].copy_from_slice(&acc);
        i += 8;
    }
    for (i, x) in pj.iter_mut().enumerate().take(o).skip(i) {
        let r = &cov[i * n + o..i * n + o + bl];
        let mut acc = 0.0;
        for (&f, &v) in phi.iter().zip(r) {
            acc += f * v;
        }
        *x = acc;
    }
    // the block's own rows and those below: the block's rows from column o on
    let rest = &mut pj[o..];
    rest.fill(0.0);
    if bl > 0 {
        linalg::add_scaled_rows(rest, phi, &cov[o * n + o..], n);
    }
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
            kept: Kept::All,
            nis: (f64::NAN, 0),
            p: Vec::new(),
            s: Vec::new(),
            e: Vec::new(),
            u: Vec::new(),
        }
    }

    /// Kalman update on the given observations. Observations with a non-finite value are
    /// skipped (a gap: predict only). Returns `false` (and leaves the belief unchanged) if the
    /// innovation covariance is not positive definite, or if, in a [`Kept::HeadAndBlocks`]
    /// belief, an observation's basis row does not cover exactly one head block or its
    /// phase entry is outside the head (the rows it would need are not all kept).
    pub fn update(&mut self, obs: &[ObsRow<'_>]) -> bool {
        linalg::simd(UpdateOp { bel: self, obs })
    }

    /// [`Belief::update`]'s body, inlined into [`linalg::simd`].
    #[inline(always)]
    fn update_inner(&mut self, obs: &[ObsRow<'_>]) -> bool {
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
        if let Kept::HeadAndBlocks { lead, head, block } = self.kept {
            // a channel row covers exactly one head block; a phase entry is in the head
            let outside = (0..m).any(|j| {
                let o = valid(j);
                let (off, len) = (o.offset, o.row.len());
                (len > 0
                    && (len != block
                        || off < lead
                        || !(off - lead).is_multiple_of(block)
                        || off + len > head))
                    || (o.phase_coef != 0.0 && self.phase_index.is_none_or(|pi| pi >= head))
            });
            if outside {
                return false;
            }
        }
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
        // A head-and-blocks belief keeps only the upper triangle of its head rows, so the
        // entries above those rows come from the rows' own columns (`p_column_upper`).
        for j in 0..m {
            let o = valid(j);
            self.p_column(j, o);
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
            for (x, &pv) in self.mean[..n].iter_mut().zip(&self.p[j * n..(j + 1) * n]) {
                *x += pv * a;
            }
        }
        // U = P L^-T (row i of U solves L u_i = P_i), stored column-major: u[j*n + i], i.e.
        // W = U^T is m x n row-major. Forward substitution on whole columns,
        // u_j = (p_j - sum_{k<j} L_jk u_k) / L_jj: per element the same operations in the
        // same order as a row-wise solve, but contiguous over i. P is not needed any more:
        // U is solved in its buffer (the two buffers are swapped, nothing is copied).
        std::mem::swap(&mut self.p, &mut self.u);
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
        self.downdate(m);
        true
    }

    /// Column `j` of `P = Sigma H^T` for observation `o` (`p[j*n .. (j+1)*n]`): the
    /// observation's basis row against its block's rows, plus its phase coefficient times
    /// the phase entry's row.
    #[inline(always)]
    fn p_column(&mut self, j: usize, o: &ObsRow<'_>) {
        let n = self.n;
        let upper = matches!(self.kept, Kept::HeadAndBlocks { .. });
        let pj = &mut self.p[j * n..(j + 1) * n];
        if upper {
            p_column_upper(pj, &self.cov, n, o.offset, o.row);
        } else {
            pj.fill(0.0);
            linalg::add_scaled_rows(pj, o.row, &self.cov[o.offset * n..], n);
        }
        if let (Some(pi), true) = (self.phase_index, o.phase_coef != 0.0) {
            let c = o.phase_coef;
            if upper {
                // column pi above row pi, then row pi from the diagonal on
                for (i, x) in pj[..pi].iter_mut().enumerate() {
                    *x += c * self.cov[i * n + pi];
                }
                let r = &self.cov[pi * n + pi..(pi + 1) * n];
                for (x, &v) in pj[pi..].iter_mut().zip(r) {
                    *x += c * v;
                }
            } else {
                let r = &self.cov[pi * n..(pi + 1) * n];
                for (x, &v) in pj.iter_mut().zip(r) {
                    *x += c * v;
                }
            }
        }
    }

    /// `Sigma -= U U^T = W^T W` (`W = self.u`, `m x n`) on the kept entries.
    #[inline(always)]
    fn downdate(&mut self, m: usize) {
        let n = self.n;
        // Sigma -= U U^T = W^T W: one symmetric rank-m pass over the kept entries, kept
        // exactly symmetric where both triangles are kept.
        match self.kept {
            Kept::All => linalg::sym_downdate(&mut self.cov, n, &self.u, m),
            Kept::HeadAndBlocks { lead, head, block } => {
                let (c, u) = (&mut self.cov, &self.u);
                // Each entry is independent of the others, so the order is free (the bits
                // are the same): the head blocks from the last one (whose rows `P` read
                // last, still in L1), then the lead rows, then the tail blocks (which the
                // reads of the controlled DOFs take next). Each head block's rows from the
                // block's first column: the upper triangle right of the block, and the
                // diagonal block in both triangles.
                for lo in (lead..head).step_by(block).rev() {
                    linalg::downdate_rect(c, n, u, m, lo..lo + block, lo..n);
                }
                // the lead rows: their upper triangle
                linalg::sym_downdate_part(c, n, u, m, 0..lead, n, false);
                // each tail block: its own diagonal block only, both triangles
                for lo in (head..n).step_by(block) {
                    linalg::downdate_rect(c, n, u, m, lo..lo + block, lo..lo + block);
                }
            }
        }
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

    /// A belief over a state `[lead | head blocks | tail blocks]` ([`Kept::HeadAndBlocks`])
    /// that keeps only those entries of `cov` (`n x n` row-major, symmetric,
    /// `n = mean.len()`); the others are dropped at once. `None` if the sizes do not fit
    /// (`cov` not `n x n`, `block == 0`, `lead > head > n`, or `head - lead` or `n - head`
    /// not a multiple of `block`).
    pub fn with_blocks(
        mean: Vec<f64>,
        cov: Vec<f64>,
        lead: usize,
        head: usize,
        block: usize,
    ) -> Option<Self> {
        let n = mean.len();
        if cov.len() != n * n
            || block == 0
            || lead > head
            || head > n
            || !(head - lead).is_multiple_of(block)
            || !(n - head).is_multiple_of(block)
        {
            return None;
        }
        let mut b = Belief::new(mean, cov);
        b.kept = Kept::HeadAndBlocks { lead, head, block };
        // make the dropped entries visibly stale (NaN) rather than silently old
        for i in 0..head {
            // left of the diagonal, except inside the row's own head block
            let lo = if i < lead {
                i
            } else {
                lead + (i - lead) / block * block
            };
            b.cov[i * n..i * n + lo].fill(f64::NAN);
        }
        for i in head..n {
            let lo = head + (i - head) / block * block;
            for (k, c) in b.cov[i * n..(i + 1) * n].iter_mut().enumerate() {
                if !(lo..lo + block).contains(&k) {
                    *c = f64::NAN;
                }
            }
        }
        Some(b)
    }

    /// Which covariance entries this belief keeps.
    pub fn kept(&self) -> Kept {
        self.kept
    }

    /// The whole `n x n` covariance (row-major); `None` unless every entry is kept
    /// ([`Kept::All`]).
    pub fn cov(&self) -> Option<&[f64]> {
        (self.kept == Kept::All).then_some(&self.cov[..])
    }

    /// The whole covariance to modify in place (it must stay symmetric); `None` unless
    /// every entry is kept.
    pub fn cov_mut(&mut self) -> Option<&mut [f64]> {
        (self.kept == Kept::All).then_some(&mut self.cov[..])
    }

    /// Covariance entry `(i, k)`; `None` if the belief does not keep it (between two
    /// different blocks of a [`Kept::HeadAndBlocks`] belief) or it is out of range.
    pub fn cov_entry(&self, i: usize, k: usize) -> Option<f64> {
        let n = self.n;
        if i >= n || k >= n {
            return None;
        }
        match self.kept {
            Kept::All => Some(self.cov[i * n + k]),
            Kept::HeadAndBlocks { lead, head, block } => {
                let same_block =
                    |lo: usize| i >= lo && k >= lo && (i - lo) / block == (k - lo) / block;
                let (i, k) = if (i < head && k < head && same_block(lead))
                    || (i >= head && k >= head && same_block(head))
                {
                    (i, k)
                } else if i < head || k < head {
                    // the upper triangle of a head row holds it, or its transpose
                    (i.min(k), i.max(k))
                } else {
                    // two different tail blocks
                    return None;
                };
                Some(self.cov[i * n + k])
            }
        }
    }

    /// The BIP constant-velocity predict of the covariance (thesis 2.4, [`crate::bip`]):
    /// `Sigma <- F Sigma F^T + Q` with `F = I + dt e0 e1^T` (entry 0 the phase in cycles,
    /// entry 1 its rate in cycles/s) and `Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]` on that
    /// 2 x 2 block. Row 0 gets `dt` row 1, then column 0 gets `dt` column 1 (on the rows
    /// kept). Needs `n >= 2`, and both entries in the lead of a [`Kept::HeadAndBlocks`]
    /// belief (otherwise it does nothing).
    pub fn predict_phase_rate(&mut self, dt: f64, q: f64) {
        let nn = self.n;
        if nn < 2 {
            return;
        }
        let s = &mut self.cov;
        match self.kept {
            Kept::All => {
                for j in 0..nn {
                    s[j] += dt * s[nn + j];
                }
                for i in 0..nn {
                    s[i * nn] += dt * s[i * nn + 1];
                }
                s[nn] += q * dt * dt / 2.0;
            }
            // entries 0 and 1 must be head rows
            Kept::HeadAndBlocks { lead, .. } if lead < 2 => return,
            Kept::HeadAndBlocks { .. } => {
                // the upper triangle only: row 0 (its entry (1, 0) is the kept (0, 1),
                // not yet changed when entry 0 reads it), then entry (0, 0) of column 0;
                // the rest of column 0 is the transpose of row 0, which gets the same
                // values (F Sigma F^T is symmetric, and so is each product here)
                s[0] += dt * s[1];
                for j in 1..nn {
                    s[j] += dt * s[nn + j];
                }
                s[0] += dt * s[1];
            }
        }
        s[0] += q * dt * dt * dt / 3.0;
        s[1] += q * dt * dt / 2.0;
        s[nn + 1] += q * dt;
    }

    /// The carry-over relaxation (module doc) of the weights `w` at state entries
    /// `offset .. offset + prior.dim()` by the factor `a = rho^dphase` in [0, 1]:
    /// `w - mu0 <- a (w - mu0)`, `Sigma_ww <- a^2 Sigma_ww + (1 - a^2) Sigma0`, and the
    /// covariance of `w` with the `offset` entries before it (phase, rate) scaled by `a`.
    /// Only kept entries are touched. Does nothing if the sizes do not fit.
    pub fn relax_weights(&mut self, prior: &Prior, offset: usize, a: f64) {
        linalg::simd(RelaxOp {
            bel: self,
            prior,
            offset,
            a,
        });
    }

    /// [`Belief::relax_weights`]'s body, inlined into [`linalg::simd`].
    #[inline(always)]
    fn relax_weights_inner(&mut self, prior: &Prior, offset: usize, a: f64) {
        let nn = self.n;
        let n = prior.dim();
        if offset + n != nn || prior.cov.len() != n * n {
            return;
        }
        let (a2, b2) = (a * a, 1.0 - a * a);
        let kept = self.kept;
        for i in 0..n {
            self.mean[i + offset] = prior.mean[i] + a * (self.mean[i + offset] - prior.mean[i]);
            // columns kept in row `i + offset`, as weight indices
            let cols = match kept {
                Kept::HeadAndBlocks { head, block, .. } if i + offset >= head => {
                    let lo = head + (i + offset - head) / block * block;
                    lo - offset..lo + block - offset
                }
                // a head row's upper triangle, from its own head block's start
                Kept::HeadAndBlocks { lead, block, .. } => {
                    let r = i + offset;
                    let lo = if r < lead {
                        r
                    } else {
                        lead + (r - lead) / block * block
                    };
                    lo.max(offset) - offset..n
                }
                Kept::All => 0..n,
            };
            // Sigma_ww <- a^2 Sigma_ww + (1 - a^2) Sigma0, one contiguous run of a row
            let row = &mut self.cov
                [(i + offset) * nn + offset + cols.start..(i + offset) * nn + offset + cols.end];
            for (c, &c0) in row
                .iter_mut()
                .zip(&prior.cov[i * n + cols.start..i * n + cols.end])
            {
                *c = a2 * *c + b2 * c0;
            }
            // the entries left of the weights in this row are kept only in a full belief
            // (in a head-and-blocks one they are lower triangle or below the head rows)
            let left_kept = matches!(kept, Kept::All);
            for j in 0..offset {
                if left_kept {
                    self.cov[(i + offset) * nn + j] *= a;
                }
                self.cov[j * nn + i + offset] *= a;
            }
        }
    }

    /// A belief over an arbitrary state (mean, `n x n` covariance).
    pub fn new(mean: Vec<f64>, cov: Vec<f64>) -> Belief {
        let n = mean.len();
        Belief {
            mean,
            cov,
            n,
            phase_index: None,
            kept: Kept::All,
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
        self.relax_weights(prior, 0, a);
    }

    /// Mean and variance of `Phi(row)^T w_d` for the DOF at `offset` (no measurement noise).
    /// In a [`Kept::HeadAndBlocks`] belief a square inside one block reads that block;
    /// another square in the head is read from the upper triangle; the variance is NaN if
    /// the belief does not keep the `row.len()` square at `(offset, offset)` (it spans two
    /// tail blocks, or the head and a tail block).
    pub fn read(&self, offset: usize, row: &[f64]) -> (f64, f64) {
        linalg::simd(ReadOp {
            bel: self,
            offset,
            row,
        })
    }

    /// [`Belief::read`]'s body, inlined into [`linalg::simd`].
    #[inline(always)]
    fn read_inner(&self, offset: usize, row: &[f64]) -> (f64, f64) {
        let mean = linalg::dot(&self.mean[offset..offset + row.len()], row);
        let end = offset + row.len();
        let var = match self.kept {
            Kept::All => linalg::quad_form_block(&self.cov, self.n, offset, row),
            // inside one block (head or tail): its diagonal block is kept in full
            Kept::HeadAndBlocks { lead, head, block }
                if row.is_empty()
                    || (offset >= lead
                        && end <= head
                        && (offset - lead) / block == (end - 1 - lead) / block)
                    || (offset >= head && (offset - head) / block == (end - 1 - head) / block) =>
            {
                linalg::quad_form_block(&self.cov, self.n, offset, row)
            }
            Kept::HeadAndBlocks { head, .. } if end <= head => {
                linalg::quad_form_block_upper(&self.cov, self.n, offset, row)
            }
            Kept::HeadAndBlocks { .. } => return (mean, f64::NAN),
        };
        (mean, var.max(0.0))
    }
}
