//! Plot series built from the history rings (pure functions, tested without a UI).
//!
//! Time axis convention: x = seconds relative to the newest sample (`now`), so history is at
//! x < 0 and the forecast at x > 0.

use crate::live_state::{estimate_or_nan, LegSample};
use crate::ring::Ring;

/// A band (mean +- 2 sd) as contiguous runs without gaps: `(xs, lower, upper)` per run.
pub type BandRuns = Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>;

/// The series of one force sensor of one leg.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ForceSeries {
    /// Measured force after tare (counts); NaN = gap.
    pub measured: Vec<[f64; 2]>,
    /// Immediate estimate (counts).
    pub predicted: Vec<[f64; 2]>,
    pub predicted_band: BandRuns,
    /// Forecast, placed at its target time `t + horizon`, only where that is after now.
    pub ahead: Vec<[f64; 2]>,
    pub ahead_band: BandRuns,
}

/// Builds the series of sensor `sensor` (SHOE_SENSORS index) from `ring`.
pub fn force_series(ring: &Ring<LegSample>, sensor: usize) -> ForceSeries {
    let Some(newest) = ring.last() else {
        return ForceSeries::default();
    };
    let now_ms = newest.t_ms;
    let x_of = |t_ms: f64| (t_ms - now_ms) / 1000.0;
    let mut out = ForceSeries::default();
    let mut band = Vec::with_capacity(ring.len());
    let mut ahead_band = Vec::new();
    for s in ring.iter() {
        let x = x_of(s.t_ms);
        let measured = s.leg.force_counts[sensor].unwrap_or(f64::NAN);
        out.measured.push([x, measured]);
        let (mean, sd) = estimate_or_nan(s.leg.predicted_now[sensor]);
        out.predicted.push([x, mean]);
        band.push((x, mean - 2.0 * sd, mean + 2.0 * sd));
        let ahead_x = x_of(s.t_ms + s.horizon_ms);
        if s.horizon_ms > 0.0 && ahead_x > 0.0 {
            let (mean, sd) = estimate_or_nan(s.leg.predicted_ahead[sensor]);
            out.ahead.push([ahead_x, mean]);
            ahead_band.push((ahead_x, mean - 2.0 * sd, mean + 2.0 * sd));
        }
    }
    out.predicted_band = band_runs(&band);
    out.ahead_band = band_runs(&ahead_band);
    out
}

/// Splits `(x, lower, upper)` points into runs of finite values (gaps end a run).
pub fn band_runs(points: &[(f64, f64, f64)]) -> BandRuns {
    let mut runs: BandRuns = Vec::new();
    let mut current: (Vec<f64>, Vec<f64>, Vec<f64>) = Default::default();
    for &(x, lo, hi) in points {
        if lo.is_finite() && hi.is_finite() {
            current.0.push(x);
            current.1.push(lo);
            current.2.push(hi);
        } else if !current.0.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.0.is_empty() {
        runs.push(current);
    }
    runs
}

/// Keeps every `k`-th point of each run so a run has at most about `max_points` points.
pub fn thin_band(runs: &BandRuns, max_points: usize) -> BandRuns {
    let total: usize = runs.iter().map(|r| r.0.len()).sum();
    let step = total.div_ceil(max_points.max(1)).max(1);
    runs.iter()
        .map(|(xs, lo, hi)| {
            let pick = |v: &Vec<f64>| v.iter().step_by(step).copied().collect::<Vec<_>>();
            (pick(xs), pick(lo), pick(hi))
        })
        .collect()
}

/// Limit-cycle points `(tibia angle deg, angular velocity deg/s, phase)` of the samples
/// newer than `trail_secs` before the newest one; samples without angle or velocity skipped.
pub fn limit_cycle_points(ring: &Ring<LegSample>, trail_secs: f64) -> Vec<([f64; 2], Option<f64>)> {
    let Some(newest) = ring.last() else {
        return Vec::new();
    };
    let since_ms = newest.t_ms - trail_secs * 1000.0;
    ring.iter()
        .filter(|s| s.t_ms >= since_ms)
        .filter_map(|s| match (s.leg.tibia_angle_deg, s.leg.tibia_vel_dps) {
            (Some(a), Some(v)) if a.is_finite() && v.is_finite() => Some(([a, v], s.leg.phase)),
            _ => None,
        })
        .collect()
}

/// Iso-phase markers of the limit cycle. Phase Projection (thesis 4.1.1, Fig. 4.7) divides the
/// limit cycle into discrete phases by lines through the (angle, velocity) feature space; the
/// dashboard derives those lines from the streamed phase: for each phase `k / count`, the
/// mean of the points where the streamed phase crosses that value. Returns
/// `(phase, [angle_deg, vel_dps])` for phases that were crossed.
pub fn iso_phase_markers(points: &[([f64; 2], Option<f64>)], count: usize) -> Vec<(f64, [f64; 2])> {
    let mut sums = vec![([0.0, 0.0], 0usize); count];
    for pair in points.windows(2) {
        let (Some(p0), Some(p1)) = (pair[0].1, pair[1].1) else {
            continue;
        };
        for (k, sum) in sums.iter_mut().enumerate() {
            let target = k as f64 / count as f64;
            if crosses(p0, p1, target) {
                sum.0[0] += pair[1].0[0];
                sum.0[1] += pair[1].0[1];
                sum.1 += 1;
            }
        }
    }
    sums.into_iter()
        .enumerate()
        .filter(|(_, (_, n))| *n > 0)
        .map(|(k, (s, n))| (k as f64 / count as f64, [s[0] / n as f64, s[1] / n as f64]))
        .collect()
}

/// Whether the phase went past `target` from `p0` to `p1` (forward, wrapping at 1).
fn crosses(p0: f64, p1: f64, target: f64) -> bool {
    if p1 >= p0 {
        p0 < target && target <= p1
    } else {
        // wrapped through 1 -> 0
        target > p0 || target <= p1
    }
}

/// Mean of the points (the limit cycle's centre).
pub fn centroid(points: &[([f64; 2], Option<f64>)]) -> Option<[f64; 2]> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(sx, sy), (p, _)| (sx + p[0], sy + p[1]));
    Some([sx / n, sy / n])
}

/// Keeps every k-th point so at most about `max_points` remain.
pub fn thin_points(points: &[[f64; 2]], max_points: usize) -> Vec<[f64; 2]> {
    let step = points.len().div_ceil(max_points.max(1)).max(1);
    points.iter().step_by(step).copied().collect()
}

/// Times (s relative to the newest sample) of the frames flagged as heel strikes.
pub fn heel_strike_times(ring: &Ring<LegSample>) -> Vec<f64> {
    let Some(newest) = ring.last() else {
        return Vec::new();
    };
    ring.iter()
        .filter(|s| s.leg.heel_strike)
        .map(|s| (s.t_ms - newest.t_ms) / 1000.0)
        .collect()
}

/// The sample nearest to `x_secs` (relative to the newest sample), within 50 ms.
pub fn sample_at(ring: &Ring<LegSample>, x_secs: f64) -> Option<&LegSample> {
    let newest = ring.last()?.t_ms;
    let t_ms = newest + x_secs * 1000.0;
    let nearest = ring
        .iter()
        .min_by(|a, b| (a.t_ms - t_ms).abs().total_cmp(&(b.t_ms - t_ms).abs()))?;
    ((nearest.t_ms - t_ms).abs() <= 50.0).then_some(nearest)
}

/// The cursor readout at `x_secs`: every series of every sensor of the leg, counts.
/// E.g. `t -1.23 s · phase 0.42 · heel 812 (pred 790 ±60, fc 801) · toe ...`.
pub fn readout_at(ring: &Ring<LegSample>, x_secs: f64, names: &[&str; 4]) -> Option<String> {
    let s = sample_at(ring, x_secs)?;
    let value = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.0}"));
    let mut parts = vec![format!("t {x_secs:+.2} s")];
    if let Some(phase) = s.leg.phase {
        parts.push(format!("phase {phase:.2}"));
    }
    for (i, name) in names.iter().enumerate() {
        let pred = s.leg.predicted_now[i].map_or("–".to_string(), |e| {
            format!("{:.0} ±{:.0}", e.mean, 2.0 * e.sd)
        });
        parts.push(format!(
            "{name} {} (pred {pred})",
            value(s.leg.force_counts[i])
        ));
    }
    Some(parts.join(" · "))
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_wire::{Estimate, LegFrame};

    fn sample(
        i: u64,
        force: Option<f64>,
        pred: Option<Estimate>,
        ahead: Option<Estimate>,
    ) -> LegSample {
        let mut leg = LegFrame::default();
        leg.force_counts[0] = force;
        leg.predicted_now[0] = pred;
        leg.predicted_ahead[0] = ahead;
        LegSample {
            seq: i,
            t_ms: i as f64 * 10.0,
            leg,
            horizon_ms: 100.0,
        }
    }

    #[test]
    fn force_series_puts_now_at_zero_and_forecast_ahead() {
        let mut ring = Ring::with_capacity(100);
        for i in 0..50 {
            let e = Some(Estimate {
                mean: i as f64,
                sd: 1.0,
            });
            ring.push(sample(i, Some(i as f64), e, e));
        }
        let s = force_series(&ring, 0);
        assert_eq!(s.measured.last().map(|p| p[0]), Some(0.0));
        assert!((s.measured[0][0] + 0.49).abs() < 1e-9);
        // Forecasts of the last 100 ms land after now, at most 100 ms ahead.
        assert_eq!(s.ahead.len(), 10);
        assert!(s.ahead.iter().all(|p| p[0] > 0.0 && p[0] <= 0.1 + 1e-9));
        assert_eq!(s.predicted_band.len(), 1);
        let (xs, lo, hi) = &s.predicted_band[0];
        assert_eq!(xs.len(), 50);
        assert!((hi[10] - lo[10] - 4.0).abs() < 1e-9, "band is +-2 sd");
    }

    #[test]
    fn readout_lists_every_sensor_at_the_pointer_and_heel_strikes_are_placed() {
        let mut ring = Ring::with_capacity(100);
        for i in 0..50 {
            let e = Some(Estimate {
                mean: 2.0 * i as f64,
                sd: 5.0,
            });
            let mut s = sample(i, Some(i as f64), e, None);
            s.leg.heel_strike = i == 20;
            ring.push(s);
        }
        let names = ["heel", "toe", "met_inner", "met_outer"];
        let text = readout_at(&ring, -0.1, &names).expect("a sample 100 ms back");
        assert!(text.starts_with("t -0.10 s"), "{text}");
        assert!(text.contains("heel 39 (pred 78 ±10)"), "{text}");
        assert!(text.contains("toe – (pred –)"), "{text}");
        assert!(
            readout_at(&ring, -5.0, &names).is_none(),
            "outside the history"
        );
        assert_eq!(heel_strike_times(&ring), vec![-0.29]);
    }

    #[test]
    fn band_breaks_at_gaps() {
        let runs = band_runs(&[
            (0.0, 1.0, 2.0),
            (1.0, f64::NAN, f64::NAN),
            (2.0, 1.0, 2.0),
            (3.0, 1.0, 2.0),
        ]);
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[1].0, vec![2.0, 3.0]);
    }

    #[test]
    fn iso_phase_markers_find_crossings() {
        // A circle walked twice with phase = polar fraction.
        let points: Vec<([f64; 2], Option<f64>)> = (0..200)
            .map(|i| {
                let phase = (i % 100) as f64 / 100.0;
                let a = phase * std::f64::consts::TAU;
                ([a.cos() * 10.0, a.sin() * 100.0], Some(phase))
            })
            .collect();
        let markers = iso_phase_markers(&points, 4);
        assert_eq!(markers.len(), 4);
        let quarter = markers
            .iter()
            .find(|(p, _)| *p == 0.25)
            .expect("0.25 marker");
        assert!(
            quarter.1[0].abs() < 1.0 && (quarter.1[1] - 100.0).abs() < 1.0,
            "{quarter:?}"
        );
        let zero = markers
            .iter()
            .find(|(p, _)| *p == 0.0)
            .expect("wrap marker");
        assert!((zero.1[0] - 10.0).abs() < 0.1, "{zero:?}");
    }
}
