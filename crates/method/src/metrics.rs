//! Error metrics of the evaluation (stated in every report).
//!
//! - RMSE in the channel's unit.
//! - NRMSE = RMSE / (p99 - p1 of the measured channel over the scored test samples).
//! - MAPE over stance samples only: samples whose reference exceeds p1 + 10 % of the p1..p99
//!   range (the stance threshold convention of in-shoe pressure systems); near-zero swing
//!   samples are excluded because a percentage of ~0 is undefined.
//! - R2 = 1 - SSE / SST.
//! - Coverage: fraction of samples with |measured - mean| <= 2 sd.

use serde::{Deserialize, Serialize};

use crate::segment::percentile;

/// Scores of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ChannelScore {
    pub rmse: f64,
    pub nrmse: f64,
    pub mape_stance_pct: f64,
    pub r2: f64,
    pub coverage_2sigma: f64,
    /// The p99 - p1 range used to normalise.
    pub range: f64,
    pub n: usize,
}

/// Root mean squared error over pairs where both are finite.
pub fn rmse(measured: &[f64], predicted: &[f64]) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (m, p) in measured.iter().zip(predicted) {
        if m.is_finite() && p.is_finite() {
            s += (m - p) * (m - p);
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

/// p99 - p1 of the finite values.
pub fn range_p1_p99(values: &[f64]) -> f64 {
    percentile(values, 99.0) - percentile(values, 1.0)
}

/// All scores of one channel; `range` is the normalising range (pass
/// [`range_p1_p99`] of the measured samples, or a pooled one).
pub fn score(measured: &[f64], mean: &[f64], sd: &[f64], range: f64) -> ChannelScore {
    let lo = percentile(measured, 1.0);
    let (mut se, mut n, mut ape, mut na, mut cov, mut sum) =
        (0.0, 0usize, 0.0, 0usize, 0usize, 0.0);
    for ((&m, &p), &s) in measured.iter().zip(mean).zip(sd) {
        if !(m.is_finite() && p.is_finite()) {
            continue;
        }
        se += (m - p) * (m - p);
        sum += m;
        n += 1;
        if m > lo + 0.1 * range && m.abs() > 0.0 {
            ape += ((m - p) / m).abs();
            na += 1;
        }
        if s.is_finite() && (m - p).abs() <= 2.0 * s {
            cov += 1;
        }
    }
    if n == 0 {
        return ChannelScore {
            rmse: f64::NAN,
            nrmse: f64::NAN,
            mape_stance_pct: f64::NAN,
            r2: f64::NAN,
            coverage_2sigma: f64::NAN,
            range,
            n: 0,
        };
    }
    let mean_m = sum / n as f64;
    let sst: f64 = measured
        .iter()
        .zip(mean)
        .filter(|(m, p)| m.is_finite() && p.is_finite())
        .map(|(m, _)| (m - mean_m) * (m - mean_m))
        .sum();
    let r = (se / n as f64).sqrt();
    ChannelScore {
        rmse: r,
        nrmse: r / range,
        mape_stance_pct: if na > 0 {
            100.0 * ape / na as f64
        } else {
            f64::NAN
        },
        r2: if sst > 0.0 { 1.0 - se / sst } else { f64::NAN },
        coverage_2sigma: cov as f64 / n as f64,
        range,
        n,
    }
}
