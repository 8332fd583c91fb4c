//! `cip-trees`: a fixed linear combination of the thesis' filter (`cip`) and the learned
//! regression (`trees`, gradient-boosted trees on the IMU window, [`crate::trees`]), not part
//! of the thesis' method. (Until session 11 the partner was the linear `ridge`, as
//! `cip-ridge`; docs/results-walking-pipino.md, "Boosted trees".)
//!
//! Per controlled DOF `d`, sample `t` and horizon (now, or the forecast for `t + h`), with
//! the two predictive Gaussians `N(mu_c, s_c^2)` (cip) and `N(mu_r, s_r^2)` (trees), in the
//! DOF's unit (counts):
//!
//! ```text
//! mu = w mu_c + (1 - w) mu_r
//! s  = k (w s_c + (1 - w) s_r)
//! ```
//!
//! `w` in [0, 1] is [`crate::TrainConfig::blend_cip_weight`], chosen by grouped
//! cross-validation inside the training recordings ([`crate::select`]; candidates
//! [`BLEND_CIP_WEIGHTS`]). The mean is the forecast combination of Bates & Granger (1969):
//! when the two errors are not perfectly correlated the combination's error is smaller than
//! the better one's for a range of `w`. With `k = 1` the sd is the sd of `w e_c + (1 - w) e_r`
//! when the two errors are perfectly correlated (correlation 1), the widest the combination
//! can be (each of `s_c`, after `output_sd_scale`, and `s_r` is calibrated on held-out groups);
//! the combination's error is smaller than that, so `k`
//! ([`crate::TrainConfig::blend_sd_scale`]) is chosen by the least held-out Gaussian NLL of
//! the combination itself, as `output_sd_scale` is for cip ([`crate::select`]). Phase, phase
//! rate, heel strike and the fit statistic are `cip`'s.

use crate::estimator::{Estimator, Gaussian, StepEstimate};
use crate::evaluate::Trace;
use crate::prior::Prior;

/// Candidate weights of `cip` in the combination (0 = trees alone, 1 = cip alone).
pub const BLEND_CIP_WEIGHTS: [f64; 11] = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];

/// The combination of two predictive Gaussians of one DOF (module doc): mean
/// `w a.mean + (1 - w) b.mean`, sd `k (w a.sd + (1 - w) b.sd)`. A NaN in one operand whose
/// weight is 0 does not reach the result.
pub fn combine(w: f64, k: f64, a: Gaussian, b: Gaussian) -> Gaussian {
    let mix = |x: f64, y: f64| {
        if w >= 1.0 {
            x
        } else if w <= 0.0 {
            y
        } else {
            w * x + (1.0 - w) * y
        }
    };
    Gaussian {
        mean: mix(a.mean, b.mean),
        sd: k * mix(a.sd, b.sd),
    }
}

/// The `cip-trees` trace of one trial from the `cip` trace `a` and the `trees` trace `b` of
/// the same trial (same length and channels): every `now` and `ahead` Gaussian combined by
/// [`combine`], phase and heel strikes from `a`. This is what [`BlendEstimator`] produces
/// sample by sample (test `the_estimator_is_the_combination_of_its_two_parts`), so the
/// cross-validation of `w` runs each part once and combines for every candidate.
pub fn combine_traces(w: f64, k: f64, a: &Trace, b: &Trace) -> Trace {
    let mix = |x: &[Vec<Gaussian>], y: &[Vec<Gaussian>]| -> Vec<Vec<Gaussian>> {
        x.iter()
            .zip(y)
            .map(|(xc, yc)| {
                xc.iter()
                    .zip(yc)
                    .map(|(&p, &q)| combine(w, k, p, q))
                    .collect()
            })
            .collect()
    };
    Trace {
        method: "cip-trees".into(),
        now: mix(&a.now, &b.now),
        ahead: mix(&a.ahead, &b.ahead),
        ..a.clone()
    }
}

/// The live estimator of `cip-trees`: both parts step on every sample.
pub struct BlendEstimator {
    cip: Box<dyn Estimator>,
    partner: Box<dyn Estimator>,
    cip_weight: f64,
    sd_scale: f64,
}

impl BlendEstimator {
    /// `cip_weight` is clamped to [0, 1] (NaN = cip alone); `sd_scale` is `k` of the module
    /// doc (a non-positive or NaN one is taken as 1).
    pub fn new(
        cip: Box<dyn Estimator>,
        partner: Box<dyn Estimator>,
        cip_weight: f64,
        sd_scale: f64,
    ) -> Self {
        BlendEstimator {
            cip,
            partner,
            cip_weight: if cip_weight.is_finite() {
                cip_weight.clamp(0.0, 1.0)
            } else {
                1.0
            },
            sd_scale: if sd_scale > 0.0 && sd_scale.is_finite() {
                sd_scale
            } else {
                1.0
            },
        }
    }
}

impl Estimator for BlendEstimator {
    fn step(&mut self, observed: &[f64]) -> StepEstimate {
        let mut e = self.cip.step(observed);
        let r = self.partner.step(observed);
        let (w, k) = (self.cip_weight, self.sd_scale);
        for (g, q) in e.now.iter_mut().zip(&r.now) {
            *g = combine(w, k, *g, *q);
        }
        for (g, q) in e.ahead.iter_mut().zip(&r.ahead) {
            *g = combine(w, k, *g, *q);
        }
        e
    }

    fn reset(&mut self) {
        self.cip.reset();
        self.partner.reset();
    }

    fn adapt_prior(&mut self, prior: &Prior) -> bool {
        self.cip.adapt_prior(prior)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, reason = "tests unwrap")]
    use super::*;

    fn g(mean: f64, sd: f64) -> Gaussian {
        Gaussian { mean, sd }
    }

    #[test]
    fn the_ends_of_the_weight_give_one_part_each_even_when_the_other_is_nan() {
        let a = g(10.0, 2.0);
        let b = g(f64::NAN, f64::NAN);
        assert_eq!(combine(1.0, 1.0, a, b), a);
        assert_eq!(combine(0.0, 1.0, b, a), a);
        let c = combine(0.25, 1.0, g(100.0, 4.0), g(200.0, 8.0));
        assert!((c.mean - 175.0).abs() < 1e-12, "{c:?}");
        assert!((c.sd - 7.0).abs() < 1e-12, "{c:?}");
        let c = combine(0.25, 0.5, g(100.0, 4.0), g(200.0, 8.0));
        assert!(
            (c.mean - 175.0).abs() < 1e-12,
            "the scale leaves the mean: {c:?}"
        );
        assert!((c.sd - 3.5).abs() < 1e-12, "{c:?}");
    }

    #[test]
    fn a_combination_of_two_independent_errors_beats_both_parts() {
        // truth 0; two predictors with independent errors of sd 1 and 1.2: the combination
        // at w = 0.5 has error sd sqrt(0.25 + 0.36) = 0.78, below both.
        let mut s = 1u64;
        let mut normal = || {
            let mut u = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (u1, u2) = (u(), u());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let (mut ea, mut eb, mut ec) = (0.0, 0.0, 0.0);
        let n = 20_000;
        for _ in 0..n {
            let a = g(normal(), 1.0);
            let b = g(1.2 * normal(), 1.2);
            let c = combine(0.5, 1.0, a, b);
            ea += a.mean * a.mean;
            eb += b.mean * b.mean;
            ec += c.mean * c.mean;
            assert!((c.sd - 1.1).abs() < 1e-12);
        }
        let (ra, rb, rc) = (
            (ea / n as f64).sqrt(),
            (eb / n as f64).sqrt(),
            (ec / n as f64).sqrt(),
        );
        assert!(rc < ra && rc < rb, "{ra} {rb} {rc}");
        assert!((rc - 0.61f64.sqrt()).abs() < 0.02, "{rc}");
    }
}
