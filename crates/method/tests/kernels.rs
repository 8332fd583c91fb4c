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
use gaitcast_method::condition::{Belief, ObsRow};
use gaitcast_method::linalg;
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
        for (x, y) in bel.cov.iter().zip(&cov_want) {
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
}
