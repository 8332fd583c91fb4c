//! Property tests of the filter's fast kernels against plain dense formulas (nalgebra, an
//! independent implementation): each fast kernel must give the same numbers as the textbook
//! expression it implements, to rounding, on random SPD covariances of awkward sizes (not
//! multiples of the kernels' block and group sizes).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]
#![allow(clippy::needless_range_loop)]

use gaitcast_method::basis::{Basis, Design};
use gaitcast_method::condition::{Belief, Kept, ObsRow};
use gaitcast_method::linalg;
use gaitcast_method::prior::Prior;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// A random SPD `n x n` matrix `A A^T / k + 0.05 I` from uniform entries in `vals`
/// (`n * k` of them), and its largest absolute entry.
fn spd(vals: &[f64], n: usize, k: usize) -> DMatrix<f64> {
    let a = DMatrix::from_row_slice(n, k, &vals[..n * k]);
    &a * a.transpose() / k as f64 + DMatrix::identity(n, n) * 0.05
}

fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().iter().copied().collect()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// `linalg::sym_downdate(A, W)` = `A - W^T W` (W is `m x n`), exactly symmetric, for
    /// `n` in 1..45 and `m` in 1..13 (one or two groups of terms, partial row blocks).
    #[test]
    fn sym_downdate_equals_dense_formula(vals in prop::collection::vec(-1.0..1.0f64, 45 * 12), wv in prop::collection::vec(-1.0..1.0f64, 12 * 45), n in 1usize..45, m in 1usize..13) {
        let a = spd(&vals, n, 12);
        let w = DMatrix::from_row_slice(m, n, &wv[..m * n]);
        let want = &a - w.transpose() * &w;
        let mut got = row_major(&a);
        linalg::sym_downdate(&mut got, n, &row_major(&w), m);
        let want = row_major(&want);
        let scale = max_abs(&want).max(1.0);
        for (x, y) in got.iter().zip(&want) {
            prop_assert!((x - y).abs() <= 1e-12 * scale, "{x} vs {y}");
        }
        for i in 0..n {
            for k in 0..n {
                prop_assert_eq!(got[i * n + k].to_bits(), got[k * n + i].to_bits());
            }
        }
    }

    /// The joint EKF's update (`Belief::update` with a phase entry, thesis 2.4 / 2.2.2) equals
    /// the dense Kalman formulas `S = H Sigma H^T + R`, `K = Sigma H^T S^-1`,
    /// `mu+ = mu + K (y - h)`, `Sigma+ = Sigma - K S K^T`, with `H` built densely from the
    /// basis rows (in their DOF blocks) and the phase coefficients (in the phase column);
    /// its NIS equals `nu_ch^T S_ch^-1 nu_ch` of the channel rows. State `2 + D B` with
    /// `D = 3`, `B = 5` (17), 1..=3 channel rows (one may be a gap) and 0..=2 phase rows.
    #[test]
    fn joint_ekf_update_equals_dense_kalman(vals in prop::collection::vec(-1.0..1.0f64, 17 * 20), rows in prop::collection::vec(0.0..1.0f64, 15), coefs in prop::collection::vec(-3.0..3.0f64, 5), ys in prop::collection::vec(-2.0..2.0f64, 5), rs in prop::collection::vec(0.01..1.0f64, 5), n_ch in 1usize..=3, n_ph in 0usize..=2, gap in 0usize..4) {
        let (d_count, b) = (3usize, 5usize);
        let n = 2 + d_count * b;
        let cov = spd(&vals, n, 20);
        let mean = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin());
        let mut bel = Belief::new(mean.iter().copied().collect(), row_major(&cov));
        bel.phase_index = Some(0);
        let mut obs = Vec::new();
        for c in 0..n_ch {
            let value = if gap == c { f64::NAN } else { ys[c] };
            obs.push(ObsRow { offset: 2 + c * b, row: &rows[c * b..(c + 1) * b], value, noise_var: rs[c], phase_coef: coefs[c], predicted: Some(0.1 * c as f64) });
        }
        for p in 0..n_ph {
            obs.push(ObsRow { offset: 0, row: &[], value: ys[3 + p], noise_var: rs[3 + p], phase_coef: 1.0, predicted: Some(0.0) });
        }
        // dense oracle over the finite rows only
        let used: Vec<&ObsRow<'_>> = obs.iter().filter(|o| o.value.is_finite()).collect();
        let m = used.len();
        let mut h = DMatrix::zeros(m, n);
        let mut nu = DVector::zeros(m);
        let mut r = DMatrix::zeros(m, m);
        for (j, o) in used.iter().enumerate() {
            for (q, &x) in o.row.iter().enumerate() {
                h[(j, o.offset + q)] += x;
            }
            h[(j, 0)] += o.phase_coef;
            nu[j] = o.value - o.predicted.unwrap();
            r[(j, j)] = o.noise_var;
        }
        prop_assert!(bel.update(&obs));
        if m == 0 {
            return Ok(());
        }
        let s = &h * &cov * h.transpose() + &r;
        let s_inv = s.clone().try_inverse().expect("S invertible");
        let k = &cov * h.transpose() * &s_inv;
        let mean_want = &mean + &k * &nu;
        let cov_want = &cov - &k * &s * k.transpose();
        let cov_want = row_major(&cov_want);
        let scale = max_abs(&cov_want).max(1.0);
        for (x, y) in bel.cov().unwrap().iter().zip(&cov_want) {
            prop_assert!((x - y).abs() <= 1e-9 * scale, "cov {x} vs {y}");
        }
        let mscale = mean_want.iter().fold(1.0f64, |a, x| a.max(x.abs()));
        for (x, y) in bel.mean.iter().zip(mean_want.iter()) {
            prop_assert!((x - y).abs() <= 1e-9 * mscale, "mean {x} vs {y}");
        }
        let m_ch = used.iter().take_while(|o| !o.row.is_empty()).count();
        if m_ch > 0 {
            let sc = s.view((0, 0), (m_ch, m_ch)).clone_owned();
            let nc = nu.rows(0, m_ch).clone_owned();
            let want = (nc.transpose() * sc.try_inverse().expect("S_ch invertible") * &nc)[(0, 0)];
            let (got, rows_got) = bel.last_nis().expect("nis");
            prop_assert_eq!(rows_got, m_ch);
            prop_assert!((got - want).abs() <= 1e-9 * want.abs().max(1.0), "nis {got} vs {want}");
        }
    }
    /// `Design::fit` (rows and factor shared by the trajectories of one step) gives
    /// bit-identical weights to `Basis::fit` on the same phases, for trajectories with and
    /// without gaps (a gap changes the usable samples, so the factor must be rebuilt), on
    /// von Mises and Fourier bases; `Design::eval` equals `Basis::eval`.
    #[test]
    fn design_fit_is_bit_identical_to_basis_fit(ys in prop::collection::vec(-50.0..50.0f64, 4 * 90), len in 30usize..90, gaps in prop::collection::vec(0usize..90, 0..4), fourier in any::<bool>(), ridge_exp in -9.0..-3.0f64) {
        let basis = if fourier { Basis::Fourier { n_harmonics: 5 } } else { Basis::von_mises_auto(12, 1.0) };
        let phase: Vec<f64> = (0..len).map(|k| (k as f64 + 0.3) / len as f64).collect();
        let ridge = 10f64.powf(ridge_exp);
        let mut design = Design::new(&basis, &phase);
        for t in 0..4 {
            let mut y = ys[t * 90..t * 90 + len].to_vec();
            if t == 2 {
                for &g in &gaps {
                    if g < len {
                        y[g] = f64::NAN;
                    }
                }
            }
            let want = basis.fit(&phase, &y, ridge).expect("fit");
            let got = design.fit(&y, ridge).expect("design fit");
            prop_assert_eq!(want.len(), got.len());
            for (a, b) in want.iter().zip(&got) {
                prop_assert_eq!(a.to_bits(), b.to_bits(), "{} vs {}", a, b);
            }
            for k in 0..len {
                prop_assert_eq!(design.eval(k, &got).to_bits(), basis.eval(phase[k], &want).to_bits());
            }
        }
        // no usable sample: None, as Basis::fit
        let none = vec![f64::NAN; len];
        prop_assert!(design.fit(&none, ridge).is_none());
        prop_assert!(basis.fit(&phase, &none, ridge).is_none());
    }
    /// `linalg::add_scaled_rows` is bit-identical to one axpy per row in row order (the
    /// form it replaced), for 1..20 rows (partial groups of 8) and any length <= n.
    #[test]
    fn add_scaled_rows_equals_sequential_axpys(src in prop::collection::vec(-1e3..1e3f64, 20 * 37), coef in prop::collection::vec(-2.0..2.0f64, 20), init in prop::collection::vec(-1.0..1.0f64, 37), rows in 1usize..20, len in 0usize..=37) {
        let n = 37;
        let mut want = init[..len].to_vec();
        for b in 0..rows {
            for k in 0..len {
                want[k] += coef[b] * src[b * n + k];
            }
        }
        let mut got = init[..len].to_vec();
        linalg::add_scaled_rows(&mut got, &coef[..rows], &src, n);
        for (a, b) in got.iter().zip(&want) {
            prop_assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    /// `Basis::row_and_d_row_into` is bit-identical to `row_into` and `d_row_into`.
    #[test]
    fn row_and_d_row_equal_the_separate_rows(phase in -2.0..3.0f64, nb in 1usize..25, fourier in any::<bool>()) {
        let basis = if fourier { Basis::Fourier { n_harmonics: nb } } else { Basis::von_mises_auto(nb, 1.0) };
        let b = basis.len();
        let (mut r0, mut d0, mut r1, mut d1) = (vec![0.0; b], vec![0.0; b], vec![0.0; b], vec![0.0; b]);
        basis.row_into(phase, &mut r0);
        basis.d_row_into(phase, &mut d0);
        basis.row_and_d_row_into(phase, &mut r1, &mut d1);
        for (x, y) in r0.iter().chain(&d0).zip(r1.iter().chain(&d1)) {
            prop_assert_eq!(x.to_bits(), y.to_bits());
        }
    }
    /// `linalg::sym_downdate` is bit-identical to the downdate it replaced in
    /// `Belief::update`: rank-2 passes over the upper triangle (`c -= a0 x0 + a1 x1`, an odd
    /// last term alone), then the upper triangle copied onto the lower.
    #[test]
    fn sym_downdate_is_bit_identical_to_rank2_passes(vals in prop::collection::vec(-1.0..1.0f64, 45 * 12), wv in prop::collection::vec(-1.0..1.0f64, 20 * 45), n in 1usize..45, m in 1usize..20) {
        let a = row_major(&spd(&vals, n, 12));
        let u = &wv[..m * n];
        let mut want = a.clone();
        for i in 0..n {
            let row = &mut want[i * n + i..(i + 1) * n];
            let mut j = 0;
            while j + 1 < m {
                let (a0, a1) = (u[j * n + i], u[(j + 1) * n + i]);
                let c0 = &u[j * n + i..(j + 1) * n];
                let c1 = &u[(j + 1) * n + i..(j + 2) * n];
                for ((c, &x0), &x1) in row.iter_mut().zip(c0).zip(c1) {
                    *c -= a0 * x0 + a1 * x1;
                }
                j += 2;
            }
            if j < m {
                let a0 = u[j * n + i];
                for (c, &x0) in row.iter_mut().zip(&u[j * n + i..(j + 1) * n]) {
                    *c -= a0 * x0;
                }
            }
        }
        for i in 0..n {
            for k in 0..i {
                want[i * n + k] = want[k * n + i];
            }
        }
        let mut got = a;
        linalg::sym_downdate(&mut got, n, u, m);
        for (x, y) in got.iter().zip(&want) {
            prop_assert_eq!(x.to_bits(), y.to_bits(), "{} vs {}", x, y);
        }
    }

    /// `linalg::downdate_rect` on any rectangle (rows `r0..r1`, columns `c0..c1` with
    /// `r1 <= c1`, lengths not multiples of the vector width, `m` across up to three term
    /// groups) gives each entry the
    /// bits `linalg::sym_downdate` gives it (upper and lower triangle alike) and leaves
    /// every other entry as it was.
    #[test]
    fn downdate_rect_is_bit_identical_to_sym_downdate(vals in prop::collection::vec(-1.0..1.0f64, 45 * 12), wv in prop::collection::vec(-1.0..1.0f64, 20 * 45), n in 1usize..45, m in 1usize..20, r in (0usize..45, 0usize..45), c in (0usize..45, 0usize..45)) {
        let a = row_major(&spd(&vals, n, 12));
        let u = &wv[..m * n];
        let sorted = |(x, y): (usize, usize)| {
            let (x, y) = (x % (n + 1), y % (n + 1));
            (x.min(y), x.max(y))
        };
        let ((r0, r1), (c0, c1)) = (sorted(r), sorted(c));
        // its precondition: no row right of the last column (row i reads w[j][i] up to c1)
        let r1 = r1.min(c1);
        let r0 = r0.min(r1);
        let mut full = a.clone();
        linalg::sym_downdate(&mut full, n, u, m);
        let mut got = a.clone();
        linalg::downdate_rect(&mut got, n, u, m, r0..r1, c0..c1);
        for i in 0..n {
            for k in 0..n {
                let want = if (r0..r1).contains(&i) && (c0..c1).contains(&k) { full[i * n + k] } else { a[i * n + k] };
                prop_assert_eq!(got[i * n + k].to_bits(), want.to_bits(), "entry {},{}", i, k);
            }
        }
    }
}

/// Relative difference of `got` from `want`, scaled by `max(|want|, 1)`.
fn rel(got: f64, want: f64) -> f64 {
    (got - want).abs() / want.abs().max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// A belief that keeps only the joint EKF's live blocks (`Belief::with_blocks`: head =
    /// phase, rate and observed DOFs; one block per unobserved DOF) gives the same outputs
    /// as the full belief over a random sequence of the filter's operations (the phase-rate
    /// predict, the carry-over relaxation, updates with channel rows carrying EKF phase
    /// coefficients, gaps and direct phase rows): means of every entry, the read mean and
    /// variance of every DOF at random basis rows, the NIS, the phase variance and every
    /// covariance entry it keeps (both triangles through `cov_entry`), within 1e-12
    /// relative, after every step. The entries it does not keep
    /// cannot be read: `cov()` is `None`, `cov_entry` is `None` between two blocks, a read
    /// spanning two blocks has a NaN variance, and an observation of a tail block (or one
    /// not covering exactly one head block) is refused.
    /// (The entries it drops start as NaN, so any use of one would show.)
    #[test]
    fn kept_blocks_give_the_full_filter_outputs(
        vals in prop::collection::vec(-1.0..1.0f64, 40 * 12),
        pvals in prop::collection::vec(-1.0..1.0f64, 40 * 12),
        rows in prop::collection::vec(0.0..1.0f64, 30 * 4 * 6),
        ys in prop::collection::vec(-2.0..2.0f64, 30 * 6),
        coefs in prop::collection::vec(-3.0..3.0f64, 30 * 4),
        relax_a in prop::collection::vec(0.3..1.0f64, 30),
        b in 2usize..6, d_obs in 1usize..4, d_ctl in 1usize..4, n_ph in 0usize..3,
        gap_every in 2usize..7,
    ) {
        let head = 2 + d_obs * b;
        let n = head + d_ctl * b;
        let nw = n - 2;
        let cov = row_major(&spd(&vals, n, 12));
        let mean: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let prior = Prior {
            mean: (0..nw).map(|i| (i as f64 * 0.11).cos()).collect(),
            cov: row_major(&spd(&pvals, nw, 12)),
            shrinkage: 0.0,
            n_steps: 1,
        };
        let mut full = Belief::new(mean.clone(), cov.clone());
        full.phase_index = Some(0);
        let mut kept = Belief::with_blocks(mean, cov, 2, head, b).expect("layout");
        kept.phase_index = Some(0);
        prop_assert_eq!(kept.kept(), Kept::HeadAndBlocks { lead: 2, head, block: b });
        for t in 0..30 {
            for bel in [&mut full, &mut kept] {
                bel.predict_phase_rate(0.01, 0.5);
                if t % 3 == 2 {
                    bel.relax_weights(&prior, 2, relax_a[t]);
                }
            }
            let mut obs = Vec::new();
            for d in 0..d_obs {
                let r = &rows[(t * 4 + d) * 6..(t * 4 + d) * 6 + b];
                let value = if (t + d) % gap_every == 0 { f64::NAN } else { ys[t * 6 + d] };
                obs.push(ObsRow { offset: 2 + d * b, row: r, value, noise_var: 0.05 + 0.1 * d as f64, phase_coef: coefs[t * 4 + d], predicted: Some(0.1 * d as f64) });
            }
            for p in 0..n_ph {
                obs.push(ObsRow { offset: 0, row: &[], value: 0.01 * ys[t * 6 + 4 + p], noise_var: 0.01, phase_coef: 1.0, predicted: Some(0.0) });
            }
            let (uf, uk) = (full.update(&obs), kept.update(&obs));
            prop_assert_eq!(uf, uk);
            let fc = full.cov().unwrap();
            for i in 0..n {
                prop_assert!(rel(kept.mean[i], full.mean[i]) <= 1e-12, "mean {i} at {t}");
            }
            for c in 0..d_ctl {
                let off = head + c * b;
                let r = &rows[((t + 7) % 30 * 4 + c) * 6..((t + 7) % 30 * 4 + c) * 6 + b];
                let (mk, vk) = kept.read(off, r);
                let (mf, vf) = full.read(off, r);
                prop_assert!(rel(mk, mf) <= 1e-12 && rel(vk, vf) <= 1e-12, "read {c} at {t}: {mk} {vk} vs {mf} {vf}");
            }
            // the observed DOFs too (read from the head's upper triangle)
            for d in 0..d_obs {
                let r = &rows[((t + 3) % 30 * 4 + d) * 6..((t + 3) % 30 * 4 + d) * 6 + b];
                let ((mk, vk), (mf, vf)) = (kept.read(2 + d * b, r), full.read(2 + d * b, r));
                prop_assert!(rel(mk, mf) <= 1e-12 && rel(vk, vf) <= 1e-12, "read observed {d} at {t}: {vk} vs {vf}");
            }
            prop_assert_eq!(kept.last_nis().is_some(), full.last_nis().is_some());
            if let (Some((qk, mk)), Some((qf, mf))) = (kept.last_nis(), full.last_nis()) {
                prop_assert!(mk == mf && rel(qk, qf) <= 1e-12, "NIS at {t}");
            }
            prop_assert!(rel(kept.cov_entry(0, 0).unwrap(), fc[0]) <= 1e-12, "phase variance at {t}");
            // every entry it keeps, in both triangles
            for i in 0..n {
                for k in 0..n {
                    if let Some(v) = kept.cov_entry(i, k) {
                        prop_assert!(rel(v, fc[i * n + k]) <= 1e-12, "entry {i},{k} at {t}");
                    }
                }
            }
        }
        // what it does not keep cannot be read
        prop_assert!(kept.cov().is_none());
        if d_ctl > 1 {
            prop_assert!(kept.cov_entry(head, head + b).is_none());
            prop_assert!(kept.cov_entry(n - 1, head).is_none());
            prop_assert!(kept.read(head + 1, &rows[..b]).1.is_nan());
        }
        prop_assert!(kept.cov_entry(head, 0).is_some() && kept.cov_entry(head + b - 1, head).is_some());
        let before = kept.clone();
        prop_assert!(before == kept, "a clone equals its belief (its dropped NaN entries aside)");
        // an observation of a tail block, or not covering exactly one head block, is refused
        for (off, len) in [(head, b), (3, b), (2, b - 1)] {
            let probe = [ObsRow { offset: off, row: &rows[..len], value: 1.0, noise_var: 1.0, phase_coef: 0.0, predicted: None }];
            prop_assert!(!kept.update(&probe));
            prop_assert!(kept == before, "a refused update changed the belief");
        }
        // a read of a head square that is not one block comes from the upper triangle
        if d_obs > 1 {
            let r = &rows[..b];
            let ((mk, vk), (mf, vf)) = (kept.read(3, r), full.read(3, r));
            prop_assert!(rel(mk, mf) <= 1e-12 && rel(vk, vf) <= 1e-12, "unaligned head read {vk} vs {vf}");
        }
    }
}
