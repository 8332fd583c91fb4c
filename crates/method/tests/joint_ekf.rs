//! Property tests of the joint phase-and-weight EKF that `cip` (with `cip_joint`) and `bip`
//! run (thesis 2.4; Campbell & Amor 2019, the BIP EKF): the state is `[phase, rate, w_1 .. w_D]`
//! and an observation of DOF `d` is `y_d = Phi(phase)^T w_d + v`, linearised at the mean:
//! `H_d = [dPhi(phase)^T w_d, 0, .., Phi(phase)^T (at w_d), ..]`, innovation `y_d - h(mu)`.
//! A direct phase measurement (the Phase Projection aid) is the row `[1, 0, .., 0]`.
//!
//! The expected values come from closed forms computed here with nalgebra's inverse (an
//! independent implementation), never from the code under test.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]
#![allow(clippy::needless_range_loop)]

use gaitcast_method::basis::Basis;
use gaitcast_method::condition::{Belief, ObsRow};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// Bases per DOF and DOFs of the test state (`n = 2 + D * B`).
const B: usize = 5;
const D: usize = 3;
const N: usize = 2 + D * B;

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// One EKF update with two observed DOFs (nonlinear in the phase) and a direct phase
    /// measurement equals the closed-form EKF update `K = P H^T (H P H^T + R)^-1`,
    /// `mu+ = mu + K (y - h(mu))`, `P+ = P - K H P`; the covariance stays symmetric, and the
    /// reported NIS is `nu_ch^T S_ch^-1 nu_ch` over the two channel rows only.
    #[test]
    fn joint_update_equals_the_closed_form_ekf(
        seed in prop::collection::vec(-1.0..1.0f64, N * (N + 3)),
        phase in 0.0..1.0f64,
        y0 in -3.0..3.0f64,
        y1 in -3.0..3.0f64,
        z_phase in -0.05..0.05f64,
        r0 in 0.01..1.0f64,
        r1 in 0.01..1.0f64,
        r_phase in 0.0001..0.01f64,
    ) {
        let a = DMatrix::from_row_slice(N, N + 3, &seed);
        let cov = &a * a.transpose() / (N + 3) as f64 + DMatrix::identity(N, N) * 0.05;
        let mut mean = DVector::from_fn(N, |i, _| (i as f64 * 0.37).sin());
        mean[0] = phase;
        mean[1] = 0.9;
        let basis = Basis::von_mises_auto(B, 1.0);
        let row = basis.row(phase);
        let mut drow = vec![0.0; B];
        basis.d_row_into(phase, &mut drow);
        let w = |d: usize| mean.rows(2 + d * B, B).iter().copied().collect::<Vec<f64>>();
        let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();

        // The closed form.
        let mut h = DMatrix::zeros(3, N);
        let mut pred = DVector::zeros(3);
        for (k, d) in [0usize, 1].into_iter().enumerate() {
            h[(k, 0)] = dot(&drow, &w(d));
            for j in 0..B {
                h[(k, 2 + d * B + j)] = row[j];
            }
            pred[k] = dot(&row, &w(d));
        }
        h[(2, 0)] = 1.0;
        pred[2] = phase;
        let y = DVector::from_vec(vec![y0, y1, phase + z_phase]);
        let rm = DMatrix::from_diagonal(&DVector::from_vec(vec![r0, r1, r_phase]));
        let s = &h * &cov * h.transpose() + &rm;
        let k = &cov * h.transpose() * s.clone().try_inverse().expect("invertible");
        let nu = &y - &pred;
        let mean_cf = &mean + &k * &nu;
        let cov_cf = &cov - &k * &h * &cov;
        let s_ch = s.view((0, 0), (2, 2)).into_owned();
        let nu_ch = nu.rows(0, 2).into_owned();
        let nis_cf = (nu_ch.transpose() * s_ch.try_inverse().expect("invertible") * &nu_ch)[(0, 0)];

        // The code under test, fed the rows the way the estimators build them.
        let mut bel = Belief::new(mean.iter().copied().collect(), cov.transpose().iter().copied().collect());
        bel.phase_index = Some(0);
        let (w0, w1) = (w(0), w(1));
        let obs = [
            ObsRow { offset: 2, row: &row, value: y0, noise_var: r0, phase_coef: dot(&drow, &w0), predicted: Some(dot(&row, &w0)) },
            ObsRow { offset: 2 + B, row: &row, value: y1, noise_var: r1, phase_coef: dot(&drow, &w1), predicted: Some(dot(&row, &w1)) },
            ObsRow { offset: 2 + 2 * B, row: &row, value: f64::NAN, noise_var: 1.0, phase_coef: 0.0, predicted: None },
            ObsRow { offset: 0, row: &[], value: phase + z_phase, noise_var: r_phase, phase_coef: 1.0, predicted: Some(phase) },
        ];
        prop_assert!(bel.update(&obs));
        for i in 0..N {
            prop_assert!((bel.mean[i] - mean_cf[i]).abs() < 1e-8, "mean {i}: {} vs {}", bel.mean[i], mean_cf[i]);
            for j in 0..N {
                prop_assert!((bel.cov().unwrap()[i * N + j] - cov_cf[(i, j)]).abs() < 1e-8, "cov {i},{j}");
                prop_assert!((bel.cov().unwrap()[i * N + j] - bel.cov().unwrap()[j * N + i]).abs() < 1e-15, "symmetric {i},{j}");
            }
        }
        let (nis, rows) = bel.last_nis().expect("channel rows were observed");
        prop_assert_eq!(rows, 2);
        prop_assert!((nis - nis_cf).abs() < 1e-8 * nis_cf.max(1.0), "NIS {nis} vs {nis_cf}");
    }

    /// The phase Jacobian the EKF uses, `dPhi(phase)^T w`, is the derivative of the predicted
    /// observation `Phi(phase)^T w` (central difference, per cycle), across the 0/1 wrap too.
    #[test]
    fn phase_jacobian_is_the_derivative_of_the_observation(
        w in prop::collection::vec(-2.0..2.0f64, 8),
        phase in 0.0..1.0f64,
        kappa_scale in 0.5..2.0f64,
    ) {
        let basis = Basis::von_mises_auto(8, kappa_scale);
        let mut drow = vec![0.0; 8];
        basis.d_row_into(phase, &mut drow);
        let jac: f64 = drow.iter().zip(&w).map(|(d, x)| d * x).sum();
        let eps = 1e-6;
        let wrap = |p: f64| p.rem_euclid(1.0);
        let fd = (basis.eval(wrap(phase + eps), &w) - basis.eval(wrap(phase - eps), &w)) / (2.0 * eps);
        let scale = w.iter().map(|x| x.abs()).sum::<f64>().max(1.0) * 50.0;
        prop_assert!((jac - fd).abs() < 1e-5 * scale, "jacobian {jac} vs finite difference {fd}");
    }
}

/// The EKF, iterated over many samples of a signal drawn from its own model, tracks a phase
/// that the prior has wrong by 0.1 cycle: after 2 s of 100 Hz observations of a known
/// two-channel periodic signal, the phase error is below 0.01 cycle and the weights' covariance
/// has shrunk. (A filter whose phase column were dropped from `H` would keep the 0.1 offset.)
#[test]
fn joint_filter_recovers_a_wrong_phase_from_the_observations() {
    let basis = Basis::von_mises_auto(B, 1.0);
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    // True weights: two smooth, distinct periodic channels.
    let w_true: Vec<Vec<f64>> = (0..2)
        .map(|d| {
            let phases: Vec<f64> = (0..100).map(|k| f64::from(k) / 100.0).collect();
            let y: Vec<f64> = phases
                .iter()
                .map(|p| (std::f64::consts::TAU * (p + 0.3 * d as f64)).sin() * 2.0)
                .collect();
            basis.fit(&phases, &y, 1e-9).expect("fit")
        })
        .collect();
    let n = 2 + 2 * B;
    let mut mean = vec![0.0; n];
    mean[0] = 0.1; // true phase starts at 0
    mean[1] = 1.0; // cycles per second, the true rate
    for d in 0..2 {
        mean[2 + d * B..2 + (d + 1) * B].copy_from_slice(&w_true[d]);
    }
    let mut cov = vec![0.0; n * n];
    cov[0] = 0.05;
    cov[n + 1] = 1e-6;
    for i in 2..n {
        cov[i * n + i] = 1e-4;
    }
    let w_var_before = cov[2 * n + 2];
    let mut bel = Belief::new(mean, cov);
    bel.phase_index = Some(0);
    let dt = 0.01;
    let mut row = vec![0.0; B];
    let mut drow = vec![0.0; B];
    for k in 1..=200 {
        // predict: phase += rate * dt (F = [[1, dt], [0, 1]] on the phase block)
        bel.mean[0] += bel.mean[1] * dt;
        let c = bel.cov_mut().expect("a full belief");
        let (p00, p01, p11) = (c[0], c[1], c[n + 1]);
        c[0] = p00 + 2.0 * dt * p01 + dt * dt * p11 + 1e-6;
        c[1] = p01 + dt * p11;
        c[n] = c[1];
        let true_phase = (f64::from(k) * dt).rem_euclid(1.0);
        let phase = bel.mean[0].rem_euclid(1.0);
        basis.row_into(phase, &mut row);
        basis.d_row_into(phase, &mut drow);
        let ys: Vec<f64> = (0..2).map(|d| basis.eval(true_phase, &w_true[d])).collect();
        let ws: Vec<Vec<f64>> = (0..2)
            .map(|d| bel.mean[2 + d * B..2 + (d + 1) * B].to_vec())
            .collect();
        let obs: Vec<ObsRow<'_>> = (0..2)
            .map(|d| ObsRow {
                offset: 2 + d * B,
                row: &row,
                value: ys[d],
                noise_var: 0.01,
                phase_coef: dot(&drow, &ws[d]),
                predicted: Some(dot(&row, &ws[d])),
            })
            .collect();
        assert!(bel.update(&obs), "update {k}");
    }
    let true_phase = 2.0f64.rem_euclid(1.0);
    let err = (bel.mean[0] - true_phase + 0.5).rem_euclid(1.0) - 0.5;
    assert!(err.abs() < 0.01, "phase error {err} cycles after 2 s");
    assert!(
        bel.cov().unwrap()[2 * n + 2] < w_var_before,
        "the weights were not conditioned"
    );
}
