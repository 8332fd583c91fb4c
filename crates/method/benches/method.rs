//! Criterion benches: one filter step per leg at 16 von Mises bases x 8 DOFs (4 observed:
//! sagittal angle, sagittal velocity, frontal and transverse angle; 4 controlled: heel, toe,
//! inner and outer metatarsal), a training fit of 300 steps, and the joint filter's Kalman
//! update alone (state 130, 4 channel rows + 2 phase rows) against two earlier
//! implementations kept here: the plain one (`update_130x6_reference`, full downdate in `m`
//! rank-1 passes) and the one it replaced last (`update_130x6_previous`, upper triangle in
//! rank-2 passes plus a mirror), so they are compared within one run on the same state.
//!
//! `cargo bench -p gaitcast-method --bench method`
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]
#![allow(
    clippy::needless_range_loop,
    clippy::type_complexity,
    clippy::cloned_ref_to_slice_refs
)]

use criterion::{criterion_group, Criterion};
use gaitcast_method::basis::Basis;
use gaitcast_method::condition::{Belief, ObsRow};
use gaitcast_method::{train, Channel, PhaseMethod, TrainConfig, Trial};
use std::f64::consts::TAU;
use std::hint::black_box;

fn smooth_step(x: f64, w: f64) -> f64 {
    0.5 * (1.0 + (x / w).tanh())
}

/// Synthetic 8-DOF gait with `n_steps` steps of varying duration.
fn trial(name: &str, n_steps: usize, seed: u64) -> Trial {
    let rate_hz = 100.0;
    let mut ch: Vec<Vec<f64>> = vec![Vec::new(); 8];
    let mut p_total = 0.0_f64;
    let mut s = seed;
    let mut noise = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let mut dur = 1.0;
    let mut last_step = 0usize;
    while p_total < n_steps as f64 {
        let step = p_total.floor() as usize;
        if step != last_step {
            dur = 1.0 + 0.1 * noise();
            last_step = step;
        }
        let r = 1.0 / dur;
        let p = p_total.rem_euclid(1.0);
        let ang = 20.0 * (TAU * p).cos() + 6.0 * (2.0 * TAU * p + 0.6).sin() - 15.0;
        let vel = (-20.0 * TAU * (TAU * p).sin() + 12.0 * TAU * (2.0 * TAU * p + 0.6).cos()) * r;
        ch[0].push(ang + noise());
        ch[1].push(vel + 5.0 * noise());
        ch[2].push(3.0 * (TAU * p).sin() + noise());
        ch[3].push(2.0 * (2.0 * TAU * p).cos() + noise());
        ch[4].push(
            1000.0 * smooth_step(p - 0.002, 0.004) * smooth_step(0.45 - p, 0.03)
                + 20.0
                + 10.0 * noise(),
        );
        ch[5].push(
            800.0 * smooth_step(p - 0.2, 0.03) * smooth_step(0.62 - p, 0.02)
                + 30.0
                + 10.0 * noise(),
        );
        ch[6].push(
            500.0 * smooth_step(p - 0.1, 0.03) * smooth_step(0.55 - p, 0.03) + 10.0 * noise(),
        );
        ch[7].push(
            400.0 * smooth_step(p - 0.15, 0.03) * smooth_step(0.5 - p, 0.03) + 10.0 * noise(),
        );
        p_total += r / rate_hz;
    }
    let names = [
        "shank_angle_deg",
        "shank_sag_gyro_dps",
        "shank_frontal_deg",
        "shank_transverse_deg",
        "heel_counts",
        "toe_counts",
        "met_inner_counts",
        "met_outer_counts",
    ];
    let mk = |i: usize| Channel {
        name: names[i].into(),
        values: ch[i].clone(),
    };
    Trial {
        name: name.into(),
        sample_rate_hz: rate_hz,
        imu_raw: vec![],
        observed: (0..4).map(mk).collect(),
        controlled: (4..8).map(mk).collect(),
        heel_index: Some(0),
    }
}

fn cfg() -> TrainConfig {
    TrainConfig {
        basis: Basis::von_mises_auto(16, 1.0),
        ..TrainConfig::default()
    }
}

fn bench_step(c: &mut Criterion) {
    let trials: Vec<Trial> = (0..3).map(|i| trial(&format!("t{i}"), 30, i)).collect();
    // with its regressors, so `cip-trees` (what runs live) is measured too
    let model = match gaitcast_method::regress::train_with_regressors(&trials, &cfg(), 100.0) {
        Ok(m) => m,
        Err(e) => panic!("bench model: {e}"),
    };
    let test = trial("test", 20, 99);
    let samples: Vec<Vec<f64>> = (0..test.len())
        .map(|k| test.observed.iter().map(|c| c.values[k]).collect())
        .collect();
    for method in PhaseMethod::ALL.into_iter().chain([PhaseMethod::CipTrees]) {
        let mut est = match model.estimator(method, 100.0) {
            Ok(e) => e,
            Err(e) => panic!("{method}: {e}"),
        };
        // run into walking so the filters are started
        for s in samples.iter().take(300) {
            est.step(s);
        }
        let mut k = 300;
        c.bench_function(&format!("step_16x8_{method}"), |b| {
            b.iter(|| {
                k = if k + 1 >= samples.len() { 300 } else { k + 1 };
                black_box(est.step(black_box(&samples[k])))
            })
        });
    }
}

fn bench_fit(c: &mut Criterion) {
    let trials: Vec<Trial> = (0..10).map(|i| trial(&format!("t{i}"), 31, i)).collect();
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    g.bench_function("train_300_steps_16x8", |b| {
        b.iter(|| black_box(train(black_box(&trials), &cfg()).map(|m| m.training.n_steps)))
    });
    g.finish();
}

/// A dense belief (mean, full `n x n` covariance) for the earlier updates kept here.
#[derive(Clone)]
struct Dense {
    mean: Vec<f64>,
    cov: Vec<f64>,
    n: usize,
    phase_index: Option<usize>,
}

impl Dense {
    fn of(b: &Belief) -> Dense {
        Dense {
            mean: b.mean.clone(),
            cov: b.cov().expect("a full belief").to_vec(),
            n: b.n,
            phase_index: b.phase_index,
        }
    }
    fn copy_from(&mut self, o: &Dense) {
        self.mean.copy_from_slice(&o.mean);
        self.cov.copy_from_slice(&o.cov);
    }
}

/// The Kalman update as it was before the symmetric, row-wise version (full `n^2 m`
/// downdate in `m` passes, `P` from column dots, one sequential chain per dot), for the A/B
/// comparison. Same algebra as `Belief::update`.
struct Reference {
    p: Vec<f64>,
    s: Vec<f64>,
    e: Vec<f64>,
    u: Vec<f64>,
}

fn dot_seq(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Reference {
    fn update(&mut self, bel: &mut Dense, obs: &[ObsRow<'_>]) -> bool {
        let n = bel.n;
        let m = obs.len();
        self.p.resize(n * m, 0.0);
        self.s.resize(m * m, 0.0);
        self.e.resize(m, 0.0);
        for (j, o) in obs.iter().enumerate() {
            let b = o.row.len();
            for i in 0..n {
                let r = &bel.cov[i * n + o.offset..i * n + o.offset + b];
                self.p[j * n + i] = dot_seq(r, o.row);
            }
            if let (Some(pi), true) = (bel.phase_index, o.phase_coef != 0.0) {
                for i in 0..n {
                    self.p[j * n + i] += bel.cov[i * n + pi] * o.phase_coef;
                }
            }
            let h = o
                .predicted
                .unwrap_or_else(|| dot_seq(&bel.mean[o.offset..o.offset + b], o.row));
            self.e[j] = o.value - h;
        }
        for (j, oj) in obs.iter().enumerate() {
            for k in 0..m {
                let pk = &self.p[k * n + oj.offset..k * n + oj.offset + oj.row.len()];
                self.s[j * m + k] = dot_seq(oj.row, pk);
                if let Some(pi) = bel.phase_index {
                    self.s[j * m + k] += oj.phase_coef * self.p[k * n + pi];
                }
            }
            self.s[j * m + j] += oj.noise_var;
        }
        for j in 0..m {
            for k in (j + 1)..m {
                let v = 0.5 * (self.s[j * m + k] + self.s[k * m + j]);
                self.s[j * m + k] = v;
                self.s[k * m + j] = v;
            }
        }
        if !gaitcast_method::linalg::cholesky_in_place(&mut self.s, m) {
            return false;
        }
        gaitcast_method::linalg::forward_subst(&self.s, m, &mut self.e);
        gaitcast_method::linalg::backward_subst_t(&self.s, m, &mut self.e);
        for j in 0..m {
            let a = self.e[j];
            for i in 0..n {
                bel.mean[i] += self.p[j * n + i] * a;
            }
        }
        self.u.resize(n * m, 0.0);
        let mut tmp = [0.0f64; 32];
        for i in 0..n {
            for j in 0..m {
                tmp[j] = self.p[j * n + i];
            }
            gaitcast_method::linalg::forward_subst(&self.s, m, &mut tmp[..m]);
            for j in 0..m {
                self.u[j * n + i] = tmp[j];
            }
        }
        for j in 0..m {
            let col = &self.u[j * n..(j + 1) * n];
            for i in 0..n {
                let ui = col[i];
                if ui == 0.0 {
                    continue;
                }
                let row = &mut bel.cov[i * n..(i + 1) * n];
                for (c, &uk) in row.iter_mut().zip(col) {
                    *c -= ui * uk;
                }
            }
        }
        true
    }
}

/// The Kalman update as it was before the one-pass symmetric downdate (session 6: the
/// upper triangle downdated by two rank-1 terms per pass, then mirrored by
/// `linalg::mirror_upper`; `U` solved row by row), for the A/B comparison within one run.
struct Previous {
    p: Vec<f64>,
    s: Vec<f64>,
    e: Vec<f64>,
    u: Vec<f64>,
}

impl Previous {
    fn update(&mut self, bel: &mut Dense, obs: &[ObsRow<'_>]) -> bool {
        let n = bel.n;
        let mut idx = [0usize; 32];
        let mut m = 0;
        for (i, o) in obs.iter().enumerate() {
            if o.value.is_finite() && m < idx.len() {
                idx[m] = i;
                m += 1;
            }
        }
        let valid = |j: usize| &obs[idx[j]];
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
            for (b, &phi) in o.row.iter().enumerate() {
                if phi == 0.0 {
                    continue;
                }
                let r = &bel.cov[(o.offset + b) * n..(o.offset + b + 1) * n];
                for (x, &c) in pj.iter_mut().zip(r) {
                    *x += phi * c;
                }
            }
            if let (Some(pi), true) = (bel.phase_index, o.phase_coef != 0.0) {
                let r = &bel.cov[pi * n..(pi + 1) * n];
                for (x, &c) in pj.iter_mut().zip(r) {
                    *x += o.phase_coef * c;
                }
            }
            let h = o.predicted.unwrap_or_else(|| {
                gaitcast_method::linalg::dot(&bel.mean[o.offset..o.offset + o.row.len()], o.row)
            });
            self.e[j] = o.value - h;
        }
        for j in 0..m {
            let oj = valid(j);
            for k in 0..m {
                let pk = &self.p[k * n + oj.offset..k * n + oj.offset + oj.row.len()];
                self.s[j * m + k] = gaitcast_method::linalg::dot(oj.row, pk);
                if let Some(pi) = bel.phase_index {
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
        if !gaitcast_method::linalg::cholesky_in_place(&mut self.s, m) {
            return false;
        }
        // alpha = S^-1 e ; mean += P alpha.
        gaitcast_method::linalg::forward_subst(&self.s, m, &mut self.e);
        gaitcast_method::linalg::backward_subst_t(&self.s, m, &mut self.e);
        for j in 0..m {
            let a = self.e[j];
            for i in 0..n {
                bel.mean[i] += self.p[j * n + i] * a;
            }
        }
        // U = P L^-T (row i of U solves L u_i = P_i), stored column-major: u[j*n + i].
        self.u.resize(n * m, 0.0);
        let mut tmp = [0.0f64; 32];
        for i in 0..n {
            for j in 0..m {
                tmp[j] = self.p[j * n + i];
            }
            gaitcast_method::linalg::forward_subst(&self.s, m, &mut tmp[..m]);
            for j in 0..m {
                self.u[j * n + i] = tmp[j];
            }
        }
        // Sigma -= U U^T on the upper triangle only, row by row with the row's m rank-1
        // terms while it is in cache (contiguous, vectorises), then the lower
        // triangle is copied from the upper in tiles: half the multiply-adds of the full
        // downdate, and Sigma stays exactly symmetric.
        for i in 0..n {
            let row = &mut bel.cov[i * n + i..(i + 1) * n];
            let mut j = 0;
            // two rank-1 terms per pass over the row (half the loads and stores of the row)
            while j + 1 < m {
                let (a0, a1) = (self.u[j * n + i], self.u[(j + 1) * n + i]);
                let c0 = &self.u[j * n + i..(j + 1) * n];
                let c1 = &self.u[(j + 1) * n + i..(j + 2) * n];
                for ((c, &x0), &x1) in row.iter_mut().zip(c0).zip(c1) {
                    *c -= a0 * x0 + a1 * x1;
                }
                j += 2;
            }
            if j < m {
                let a0 = self.u[j * n + i];
                let c0 = &self.u[j * n + i..(j + 1) * n];
                for (c, &x0) in row.iter_mut().zip(c0) {
                    *c -= a0 * x0;
                }
            }
        }
        gaitcast_method::linalg::mirror_upper(&mut bel.cov, n);
        true
    }
}

/// State 130 = phase, rate and 8 DOFs x 16 bases (the trained prior, phase sd 0.02, rate sd
/// 0.1), 4 channel rows at phase 0.3 with EKF phase coefficients, 2 direct phase rows. The
/// update is applied to a fresh copy of the state each iteration (the copy is timed too, in
/// both variants alike).
/// The update bench's model, start state (see [`bench_update`]) and basis row and derivative
/// at phase 0.3.
fn update_start() -> (gaitcast_method::Model, Belief, Vec<f64>, Vec<f64>) {
    let trials: Vec<Trial> = (0..3).map(|i| trial(&format!("t{i}"), 30, i)).collect();
    let model = train(&trials, &cfg()).expect("bench model");
    let n = model.prior.dim();
    let nn = n + 2;
    let mut mean = vec![0.0; nn];
    mean[0] = 0.3;
    mean[1] = 1.0;
    mean[2..].copy_from_slice(&model.prior.mean);
    let mut cov = vec![0.0; nn * nn];
    cov[0] = 0.02 * 0.02;
    cov[nn + 1] = 0.01;
    for i in 0..n {
        cov[(i + 2) * nn + 2..(i + 2) * nn + 2 + n]
            .copy_from_slice(&model.prior.cov[i * n..(i + 1) * n]);
    }
    let mut start = Belief::new(mean, cov);
    start.phase_index = Some(0);
    let b = model.basis.len();
    let row = model.basis.row(0.3);
    let mut drow = vec![0.0; b];
    model.basis.d_row_into(0.3, &mut drow);
    (model, start, row, drow)
}

/// The update bench's 6 observation rows: 4 channels with EKF phase coefficients, 2 phase.
fn update_obs<'a>(
    model: &gaitcast_method::Model,
    start: &Belief,
    row: &'a [f64],
    drow: &[f64],
) -> Vec<ObsRow<'a>> {
    let b = model.basis.len();
    let mut obs: Vec<ObsRow<'a>> = (0..4)
        .map(|d| {
            let off = 2 + d * b;
            let w = &start.mean[off..off + b];
            ObsRow {
                offset: off,
                row,
                value: dot_seq(row, w) + 0.5,
                noise_var: 4.0 * model.residual_var[d],
                phase_coef: dot_seq(drow, w),
                predicted: Some(dot_seq(row, w)),
            }
        })
        .collect();
    for (z, sd) in [(0.31, 0.03), (0.29, 0.05)] {
        obs.push(ObsRow {
            offset: 0,
            row: &[],
            value: z,
            noise_var: sd * sd,
            phase_coef: 1.0,
            predicted: Some(0.3),
        });
    }
    obs
}

/// The joint EKF's layout of the same start state: lead = phase and rate, one head block
/// per observed DOF, one tail block per controlled DOF (16 each).
fn blocks_of(start: &Belief, b: usize) -> Belief {
    let mut bel = Belief::with_blocks(
        start.mean.clone(),
        start.cov().expect("a full belief").to_vec(),
        2,
        2 + 4 * b,
        b,
    )
    .expect("block layout");
    bel.phase_index = start.phase_index;
    bel
}

fn bench_update(c: &mut Criterion) {
    let (model, start, row, drow) = update_start();
    let obs = update_obs(&model, &start, &row, &drow);
    let dense = Dense::of(&start);
    // the implementations agree on this state
    let mut a = start.clone();
    let mut r = dense.clone();
    let mut reference = Reference {
        p: Vec::new(),
        s: Vec::new(),
        e: Vec::new(),
        u: Vec::new(),
    };
    assert!(a.update(&obs) && reference.update(&mut r, &obs));
    let a_cov = a.cov().expect("a full belief");
    let scale = a_cov.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (x, y) in a.mean.iter().zip(&r.mean).chain(a_cov.iter().zip(&r.cov)) {
        assert!((x - y).abs() <= 1e-9 * scale.max(1.0), "{x} vs {y}");
    }
    // ... and so does the previous one
    let mut pv = dense.clone();
    let mut previous = Previous {
        p: Vec::new(),
        s: Vec::new(),
        e: Vec::new(),
        u: Vec::new(),
    };
    assert!(previous.update(&mut pv, &obs));
    for (x, y) in a.mean.iter().zip(&pv.mean).chain(a_cov.iter().zip(&pv.cov)) {
        assert!((x - y).abs() <= 1e-9 * scale.max(1.0), "{x} vs {y}");
    }
    // ... and the kept blocks of the joint EKF's layout are the same bits
    let start_blocks = blocks_of(&start, model.basis.len());
    let mut bl = start_blocks.clone();
    assert!(bl.update(&obs));
    assert_blocks_equal(&bl, &a);
    let mut work = dense.clone();
    c.bench_function("update_130x6_previous", |bch| {
        bch.iter(|| {
            work.copy_from(&dense);
            black_box(previous.update(&mut work, black_box(&obs)))
        })
    });
    let mut work = start.clone();
    c.bench_function("update_130x6", |bch| {
        bch.iter(|| {
            work.clone_from(&start);
            black_box(work.update(black_box(&obs)))
        })
    });
    let mut work = start_blocks.clone();
    c.bench_function("update_130x6_blocks", |bch| {
        bch.iter(|| {
            work.clone_from(&start_blocks);
            black_box(work.update(black_box(&obs)))
        })
    });
    let mut work = start.clone();
    c.bench_function("update_130x6_copy_only", |bch| {
        bch.iter(|| {
            work.clone_from(&start);
            black_box(&work);
        })
    });
    let mut work = dense.clone();
    c.bench_function("update_130x6_reference", |bch| {
        bch.iter(|| {
            work.copy_from(&dense);
            black_box(reference.update(&mut work, black_box(&obs)))
        })
    });
}

/// Every entry `got` keeps equals `full`'s, bit for bit, and so do the means.
fn assert_blocks_equal(got: &Belief, full: &Belief) {
    let n = full.n;
    let fc = full.cov().expect("a full belief");
    assert_eq!(got.mean, full.mean);
    for i in 0..n {
        for k in 0..n {
            if let Some(v) = got.cov_entry(i, k) {
                assert_eq!(v.to_bits(), fc[i * n + k].to_bits(), "entry {i},{k}");
            }
        }
    }
}

criterion_group!(benches, bench_step, bench_fit, bench_update);

/// Per-call timing, interleaved: `GAITCAST_BENCH_PERCALL=<rounds> <bench binary> --bench`.
/// Each round times every case for a fixed number of calls, each call on its own clock, in
/// the same order; the report is the median, 10th percentile and minimum per call over all
/// rounds. On a shared machine a call that a context switch interrupts lands in the upper
/// tail, so the median is far less sensitive to the load than a mean over batches (the
/// criterion figures); it is what the A/B ratios of BENCHMARKS.md use.
fn percall(rounds: usize) {
    use std::time::Instant;
    let mut cases: Vec<(String, Box<dyn FnMut()>, usize)> = Vec::new();
    // the Kalman update at state 130 x 6 rows: current, previous, plain reference
    let (model, start, row, drow) = update_start();
    let row: &'static [f64] = Box::leak(row.into_boxed_slice());
    let obs: Vec<ObsRow<'static>> = update_obs(&model, &start, row, &drow);
    let obs: &'static [ObsRow<'static>] = Box::leak(obs.into_boxed_slice());
    let start: &'static Belief = Box::leak(Box::new(start));
    {
        let mut w = start.clone();
        cases.push((
            "update_130x6".into(),
            Box::new(move || {
                w.clone_from(start);
                black_box(w.update(black_box(obs)));
            }),
            400,
        ));
        let blocks: &'static Belief = Box::leak(Box::new(blocks_of(start, model.basis.len())));
        let mut w = blocks.clone();
        cases.push((
            "update_130x6_blocks".into(),
            Box::new(move || {
                w.clone_from(blocks);
                black_box(w.update(black_box(obs)));
            }),
            400,
        ));
        let dense: &'static Dense = Box::leak(Box::new(Dense::of(start)));
        let mut w = dense.clone();
        let mut prev = Previous {
            p: Vec::new(),
            s: Vec::new(),
            e: Vec::new(),
            u: Vec::new(),
        };
        cases.push((
            "update_130x6_previous".into(),
            Box::new(move || {
                w.copy_from(dense);
                black_box(prev.update(&mut w, black_box(obs)));
            }),
            400,
        ));
        let mut w = start.clone();
        cases.push((
            "update_130x6_copy_only".into(),
            Box::new(move || {
                w.clone_from(start);
                black_box(&w);
            }),
            400,
        ));
    }
    // the step, as bench_step
    let trials: Vec<Trial> = (0..3).map(|i| trial(&format!("t{i}"), 30, i)).collect();
    let step_model = train(&trials, &cfg()).expect("bench model");
    let test = trial("test", 20, 99);
    let samples: Vec<Vec<f64>> = (0..test.len())
        .map(|k| test.observed.iter().map(|c| c.values[k]).collect())
        .collect();
    let samples: &'static [Vec<f64>] = Box::leak(samples.into_boxed_slice());
    for method in [PhaseMethod::Cip, PhaseMethod::Bip, PhaseMethod::Mean] {
        let mut est = step_model.estimator(method, 100.0).expect("estimator");
        for s in samples.iter().take(300) {
            est.step(s);
        }
        let mut k = 300;
        cases.push((
            format!("step_16x8_{method}"),
            Box::new(move || {
                k = if k + 1 >= samples.len() { 300 } else { k + 1 };
                black_box(est.step(black_box(&samples[k])));
            }),
            1000,
        ));
    }
    // the fit, as bench_fit
    let fit_trials: Vec<Trial> = (0..10).map(|i| trial(&format!("t{i}"), 31, i)).collect();
    cases.push((
        "fit/train_300_steps_16x8".into(),
        Box::new(move || {
            black_box(train(black_box(&fit_trials), &cfg()).map(|m| m.training.n_steps)).ok();
        }),
        2,
    ));
    if let Ok(path) = std::env::var("GAITCAST_BENCH_DUMP") {
        dump_outputs(&path, &step_model, samples);
    }
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    for _ in 0..rounds {
        for (c, (_, f, calls)) in cases.iter_mut().enumerate() {
            for _ in 0..*calls {
                let t = Instant::now();
                f();
                times[c].push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
    }
    println!("case | calls | median us | p10 us | min us");
    for ((name, _, _), t) in cases.iter().zip(&mut times) {
        t.sort_by(|a, b| a.total_cmp(b));
        let q = |p: f64| t[((t.len() - 1) as f64 * p).round() as usize];
        println!(
            "{name} | {} | {:.2} | {:.2} | {:.2}",
            t.len(),
            q(0.5),
            q(0.1),
            t[0]
        );
    }
}

/// Writes what the benched code computes, to compare two builds (`GAITCAST_BENCH_DUMP=<file>`
/// with `GAITCAST_BENCH_PERCALL`): the ids of the step model and of the 300-step fit (a hash
/// of the whole model file), and for cip, bip and mean from a fresh start over the test
/// samples the phase, rate and every output mean and sd, one sample per line (shortest
/// round-trip decimal).
fn dump_outputs(path: &str, step_model: &gaitcast_method::Model, samples: &[Vec<f64>]) {
    use std::fmt::Write as _;
    let mut out = String::new();
    let fit_trials: Vec<Trial> = (0..10).map(|i| trial(&format!("t{i}"), 31, i)).collect();
    let fit_model = train(&fit_trials, &cfg()).expect("fit model");
    writeln!(out, "model {} fit {}", step_model.id(), fit_model.id()).ok();
    for method in [PhaseMethod::Cip, PhaseMethod::Bip, PhaseMethod::Mean] {
        let mut est = step_model.estimator(method, 100.0).expect("estimator");
        for (k, s) in samples.iter().enumerate() {
            let e = est.step(s);
            write!(out, "{method} {k} {:e} {:e}", e.phase, e.phase_rate_hz).ok();
            for g in e.now.iter().chain(&e.ahead) {
                write!(out, " {:e} {:e}", g.mean, g.sd).ok();
            }
            out.push('\n');
        }
    }
    std::fs::write(path, out).expect("write the dump");
}

/// Steps only, for an instruction count that the load does not move:
/// `GAITCAST_BENCH_STEPS=<method>,<calls> valgrind --tool=callgrind
/// --toggle-collect='*timed_steps*' <bench binary> --bench`. The step model and test samples
/// of [`bench_step`], 300 samples of warm-up, then `calls` steps inside [`timed_steps`].
fn steps_only(spec: &str) {
    let (method, calls) = spec.split_once(',').unwrap_or((spec, "1000"));
    let method: PhaseMethod = method.parse().expect("a method name");
    let calls: usize = calls.parse().expect("a number of calls");
    let trials: Vec<Trial> = (0..3).map(|i| trial(&format!("t{i}"), 30, i)).collect();
    let model = train(&trials, &cfg()).expect("bench model");
    let test = trial("test", 20, 99);
    let samples: Vec<Vec<f64>> = (0..test.len())
        .map(|k| test.observed.iter().map(|c| c.values[k]).collect())
        .collect();
    let mut est = model.estimator(method, 100.0).expect("estimator");
    for s in samples.iter().take(300) {
        est.step(s);
    }
    let sum = timed_steps(&mut *est, &samples, calls);
    println!("{method}: {calls} steps, sum of outputs {sum:e}");
}

/// `calls` steps of `est` over `samples[300..]` (cycling, as [`bench_step`]); returns the sum
/// of the output means so that nothing is optimised away.
#[inline(never)]
fn timed_steps(
    est: &mut dyn gaitcast_method::Estimator,
    samples: &[Vec<f64>],
    calls: usize,
) -> f64 {
    let mut k = 300;
    let mut sum = 0.0;
    for _ in 0..calls {
        k = if k + 1 >= samples.len() { 300 } else { k + 1 };
        let e = est.step(black_box(&samples[k]));
        sum += e.now.iter().chain(&e.ahead).map(|g| g.mean).sum::<f64>();
    }
    sum
}

fn main() {
    if let Ok(spec) = std::env::var("GAITCAST_BENCH_STEPS") {
        steps_only(&spec);
        return;
    }
    if let Some(rounds) = std::env::var("GAITCAST_BENCH_PERCALL")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        percall(rounds.max(1));
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
