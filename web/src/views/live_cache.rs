//! The Live view's plot data per leg, built when the leg's history changed (a new frame
//! arrived, a replay seeked, the history was cleared) or the plot width changed, and reused
//! by every frame painted in between: the decimated force series and bands, the heel
//! strikes, the limit-cycle trail with its iso-phase markers, the centre-of-force trail and
//! the quality verdict.
//!
//! Texts that change with every sample (the quality verdict with its figures, the phase
//! dial's numbers) are refreshed at most every [`TEXT_REFRESH_MS`] of stream time: each new
//! text is a new galley to lay out, and nobody reads numbers changing 60 times a second.

use egui_plot::{PlotBounds, PlotPoint};
use gaitcast_wire::Leg;

use crate::live_state::LegSample;
use crate::quality::{leg_quality, Quality};
use crate::ring::{decimate_min_max_with, Ring};
use crate::views::series::{
    centroid, force_series, heel_strike_times, iso_phase_markers, limit_cycle_points, thin_band,
    thin_points, BandRuns,
};
use crate::widgets::foot::center_of_force;

/// Seconds of limit-cycle trail drawn.
pub const TRAIL_SECS: f64 = 3.0;
/// Seconds of centre-of-force trail drawn.
pub const COF_TRAIL_SECS: f64 = 1.0;
/// Number of iso-phase lines drawn on the limit cycle.
pub const ISO_PHASE_LINES: usize = 10;
/// Stream time (ms) between refreshes of the quality verdict and the dial's numbers.
pub const TEXT_REFRESH_MS: f64 = 250.0;

/// What the plot data was built from: equal keys mean equal data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CacheKey {
    len: usize,
    oldest_seq: Option<u64>,
    newest_seq: Option<u64>,
    newest_t_ms: Option<u64>,
    max_points: usize,
    has_model: bool,
}

impl CacheKey {
    pub fn of(ring: &Ring<LegSample>, max_points: usize, has_model: bool) -> Self {
        Self {
            len: ring.len(),
            oldest_seq: ring.iter().next().map(|s| s.seq),
            newest_seq: ring.last().map(|s| s.seq),
            newest_t_ms: ring.last().map(|s| s.t_ms.to_bits()),
            max_points,
            has_model,
        }
    }
}

/// One force sensor's plot series (x in s relative to the newest sample, y in counts),
/// decimated to the plot width.
#[derive(Debug, Clone)]
pub struct SensorPlot {
    pub measured: Vec<PlotPoint>,
    pub predicted: Vec<PlotPoint>,
    pub predicted_band: BandRuns,
    pub ahead: Vec<PlotPoint>,
    pub ahead_band: BandRuns,
    /// Bounds of both bands (for the plot's automatic bounds).
    pub band_bounds: PlotBounds,
}

impl SensorPlot {
    fn build(ring: &Ring<LegSample>, sensor: usize, max_points: usize) -> Self {
        let series = force_series(ring, sensor);
        let decimated = |points: &[[f64; 2]]| {
            let mut out = Vec::with_capacity(points.len().min(max_points + 3));
            decimate_min_max_with(points, max_points, |p| out.push(PlotPoint::new(p[0], p[1])));
            out
        };
        // A band is smooth: half the line's points draw it (one mesh, no fringe).
        let predicted_band = thin_band(&series.predicted_band, max_points / 2);
        let ahead_band = thin_band(&series.ahead_band, max_points / 2);
        let mut band_bounds = PlotBounds::NOTHING;
        for (xs, lo, hi) in predicted_band.iter().chain(&ahead_band) {
            for ((x, lo), hi) in xs.iter().zip(lo).zip(hi) {
                band_bounds.extend_with(&PlotPoint::new(*x, *lo));
                band_bounds.extend_with(&PlotPoint::new(*x, *hi));
            }
        }
        Self {
            measured: decimated(&series.measured),
            predicted: decimated(&series.predicted),
            predicted_band,
            ahead: thin_points(&series.ahead, max_points)
                .into_iter()
                .map(|p| PlotPoint::new(p[0], p[1]))
                .collect(),
            ahead_band,
            band_bounds,
        }
    }
}

/// Everything the Live view draws for one leg that depends only on its history.
#[derive(Debug, Clone)]
pub struct LegPlotData {
    key: CacheKey,
    pub sensors: [SensorPlot; 4],
    /// Heel strikes (s relative to the newest sample).
    pub strikes: Vec<f64>,
    /// Limit-cycle points of the last [`TRAIL_SECS`]: (angle deg, velocity deg/s), phase.
    pub trail: Vec<([f64; 2], Option<f64>)>,
    /// Iso-phase markers over the whole history: (phase, [angle deg, velocity deg/s]).
    pub markers: Vec<(f64, [f64; 2])>,
    /// Centre of the trail.
    pub center: Option<[f64; 2]>,
    /// Centres of force of the last [`COF_TRAIL_SECS`], oldest first (foot units).
    pub cof_trail: Vec<[f32; 2]>,
    pub quality: Quality,
    /// The phase dial's numbers (phase, stride rate), when there is a phase.
    pub dial_text: Option<String>,
    /// Stream time (ms) of the newest sample when the quality and the dial text were made.
    texts_t_ms: f64,
}

/// The phase dial's numbers of the newest sample: phase and, when known, strides per minute.
pub fn dial_text(sample: Option<&LegSample>) -> Option<String> {
    let s = sample?;
    let phase = s.leg.phase?;
    Some(match s.leg.phase_rate_hz {
        Some(rate) => format!("{phase:.2}\n{:.0} str/min", rate * 60.0),
        None => format!("{phase:.2}"),
    })
}

impl LegPlotData {
    /// Builds the plot data of `ring` with about `max_points` points per force line. The
    /// quality verdict and the dial text are taken from `previous` while it is younger than
    /// [`TEXT_REFRESH_MS`] of stream time and the model state is the same.
    pub fn build(
        leg: Leg,
        ring: &Ring<LegSample>,
        max_points: usize,
        has_model: bool,
        previous: Option<Self>,
    ) -> Self {
        let sensors = std::array::from_fn(|sensor| SensorPlot::build(ring, sensor, max_points));
        let trail = limit_cycle_points(ring, TRAIL_SECS);
        let markers = iso_phase_markers(&limit_cycle_points(ring, f64::INFINITY), ISO_PHASE_LINES);
        let center = centroid(&trail);
        let newest_t_ms = ring.last().map_or(f64::NAN, |s| s.t_ms);
        let fresh = previous.filter(|p| {
            let age_ms = newest_t_ms - p.texts_t_ms;
            p.key.has_model == has_model
                && p.dial_text.is_some() == ring.last().is_some_and(|s| s.leg.phase.is_some())
                && (0.0..TEXT_REFRESH_MS).contains(&age_ms)
        });
        let (quality, dial_text, texts_t_ms) = match fresh {
            Some(p) => (p.quality, p.dial_text, p.texts_t_ms),
            None => (
                leg_quality(ring, has_model),
                dial_text(ring.last()),
                newest_t_ms,
            ),
        };
        Self {
            key: CacheKey::of(ring, max_points, has_model),
            sensors,
            strikes: heel_strike_times(ring),
            trail,
            markers,
            center,
            cof_trail: cof_trail(leg, ring),
            quality,
            dial_text,
            texts_t_ms,
        }
    }
}

/// Centres of force over the last [`COF_TRAIL_SECS`], oldest first.
fn cof_trail(leg: Leg, ring: &Ring<LegSample>) -> Vec<[f32; 2]> {
    let Some(newest) = ring.last() else {
        return Vec::new();
    };
    let since_ms = newest.t_ms - COF_TRAIL_SECS * 1000.0;
    ring.iter()
        .filter(|s| s.t_ms >= since_ms)
        .filter_map(|s| center_of_force(leg, &s.leg.force_counts))
        .collect()
}

/// The plot data of both legs, kept between frames.
#[derive(Debug, Clone, Default)]
pub struct LiveCache {
    legs: [Option<LegPlotData>; 2],
    /// How often the data was (re)built, per leg (for tests and the bench).
    pub builds: u64,
}

impl LiveCache {
    /// The plot data of `leg`, rebuilt only when its history, the width or the model changed.
    pub fn leg(
        &mut self,
        leg: Leg,
        ring: &Ring<LegSample>,
        max_points: usize,
        has_model: bool,
    ) -> &LegPlotData {
        let key = CacheKey::of(ring, max_points, has_model);
        let slot = &mut self.legs[usize::from(leg == Leg::Right)];
        let previous = match slot.take() {
            Some(data) if data.key == key => {
                return slot.insert(data);
            }
            other => other,
        };
        self.builds += 1;
        slot.insert(LegPlotData::build(
            leg, ring, max_points, has_model, previous,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_wire::{Estimate, LegFrame};

    fn sample(seq: u64) -> LegSample {
        let e = Some(Estimate {
            mean: seq as f64,
            sd: 2.0,
        });
        let leg = LegFrame {
            force_counts: [Some(seq as f64); 4],
            predicted_now: [e; 4],
            ..Default::default()
        };
        LegSample {
            seq,
            t_ms: seq as f64 * 10.0,
            leg,
            horizon_ms: 100.0,
        }
    }

    #[test]
    fn plot_data_is_rebuilt_only_when_the_history_or_the_width_changes() {
        let mut ring = Ring::with_capacity(50);
        for seq in 0..50 {
            ring.push(sample(seq));
        }
        let mut cache = LiveCache::default();
        let first = cache.leg(Leg::Left, &ring, 100, true).sensors[0]
            .measured
            .clone();
        cache.leg(Leg::Left, &ring, 100, true);
        assert_eq!(cache.builds, 1, "same history, same width: reused");
        assert_eq!(first.last().map(|p| (p.x, p.y)), Some((0.0, 49.0)));
        ring.push(sample(50));
        let newer = &cache.leg(Leg::Left, &ring, 100, true).sensors[0].measured;
        assert_eq!(newer.last().map(|p| (p.x, p.y)), Some((0.0, 50.0)));
        assert_eq!(cache.builds, 2, "a new frame: rebuilt");
        cache.leg(Leg::Left, &ring, 40, true);
        assert_eq!(cache.builds, 3, "another width: rebuilt");
        cache.leg(Leg::Right, &ring, 40, true);
        assert_eq!(cache.builds, 4, "each leg has its own data");
        ring.clear();
        assert!(cache.leg(Leg::Left, &ring, 40, true).sensors[0]
            .measured
            .is_empty());
        assert_eq!(cache.builds, 5, "a cleared history: rebuilt");
    }
}
