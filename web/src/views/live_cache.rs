//! The Live view's plot data per leg, kept between frames and updated with the samples that
//! arrived since the last frame (not rebuilt): the decimated force series and bands
//! ([`crate::views::live_series`]), the heel strikes, the limit-cycle trail with its
//! iso-phase markers, the centre-of-force trail and the quality verdict. It is rebuilt from
//! the whole history only when that history is not a continuation of the previous one (a
//! replay seeked, the history was cleared or resized), or the plot width or the model state
//! changed.
//!
//! x is absolute: seconds since the leg's `origin_ms`, so the plotted points stay where they
//! are as time goes on; [`LegPlotData::now_x`] is the newest sample's x.
//!
//! Texts that change with every sample (the quality verdict with its figures, the phase
//! dial's numbers) and the iso-phase markers (means over the whole history) are refreshed at
//! most every [`TEXT_REFRESH_MS`] of stream time: each new text is a new galley to lay out,
//! and nobody reads numbers changing 60 times a second.

use egui_plot::{PlotBounds, PlotPoint};
use gaitcast_wire::Leg;

use crate::live_state::{estimate_or_nan, LegSample};
use crate::quality::{leg_quality, Level, Quality};
use crate::ring::Ring;
use crate::views::live_series::{x_of, BandPoint, BandSeries, MinMaxSeries};
use crate::views::series::{centroid, iso_phase_markers, limit_cycle_points};
use crate::widgets::foot::center_of_force;

/// Seconds of limit-cycle trail drawn.
pub const TRAIL_SECS: f64 = 3.0;
/// Seconds of centre-of-force trail drawn.
pub const COF_TRAIL_SECS: f64 = 1.0;
/// Number of iso-phase lines drawn on the limit cycle.
pub const ISO_PHASE_LINES: usize = 10;
/// Stream time (ms) between refreshes of the quality verdict, the dial's numbers and the
/// iso-phase markers.
pub const TEXT_REFRESH_MS: f64 = 250.0;

/// What the plot data was made for: a change of any of these rebuilds it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Setting {
    max_points: usize,
    history_secs: f64,
    has_model: bool,
}

/// The newest sample taken in, to find where the history continues.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Newest {
    seq: u64,
    t_ms: f64,
}

impl Newest {
    fn of(s: &LegSample) -> Self {
        Self {
            seq: s.seq,
            t_ms: s.t_ms,
        }
    }
}

/// One force sensor's plot series (x in s since the origin, y in counts).
#[derive(Debug, Clone)]
pub struct SensorPlot {
    pub measured: MinMaxSeries,
    pub predicted: MinMaxSeries,
    pub predicted_band: BandSeries,
    /// The forecast of the newest samples, placed at the time it is for (after now).
    pub ahead: Vec<PlotPoint>,
    pub ahead_band: BandSeries,
    /// Bounds of both bands (for the plot's automatic bounds).
    pub band_bounds: PlotBounds,
}

impl SensorPlot {
    fn new(line_bucket_ms: f64, origin_ms: f64) -> Self {
        Self {
            measured: MinMaxSeries::new(line_bucket_ms, origin_ms),
            predicted: MinMaxSeries::new(line_bucket_ms, origin_ms),
            predicted_band: BandSeries::default(),
            ahead: Vec::new(),
            ahead_band: BandSeries::default(),
            band_bounds: PlotBounds::NOTHING,
        }
    }

    fn push(&mut self, s: &LegSample, sensor: usize, origin_ms: f64) {
        let measured = s.leg.force_counts[sensor].unwrap_or(f64::NAN);
        self.measured.push(s.t_ms, measured);
        let (mean, sd) = estimate_or_nan(s.leg.predicted_now[sensor]);
        self.predicted.push(s.t_ms, mean);
        self.predicted_band.push(BandPoint {
            x: x_of(s.t_ms, origin_ms),
            lo: mean - 2.0 * sd,
            hi: mean + 2.0 * sd,
        });
    }

    /// After the new samples: drops what left the history, remakes the forecast of the
    /// newest samples and the bounds.
    fn finish(&mut self, ring: &Ring<LegSample>, sensor: usize, origin_ms: f64) {
        self.measured.finish();
        self.predicted.finish();
        if let Some(oldest) = ring.iter().next() {
            self.measured.drop_before(oldest.t_ms);
            self.predicted.drop_before(oldest.t_ms);
            self.predicted_band
                .drop_before(x_of(oldest.t_ms, origin_ms));
        }
        self.ahead.clear();
        self.ahead_band.clear();
        if let Some(newest) = ring.last() {
            // Forecasts made within the last horizon land after now: the last few samples.
            let mut tail: Vec<&LegSample> = ring
                .iter()
                .rev()
                .take_while(|s| s.horizon_ms > 0.0 && s.t_ms + s.horizon_ms > newest.t_ms)
                .collect();
            tail.reverse();
            for s in tail {
                let x = x_of(s.t_ms + s.horizon_ms, origin_ms);
                let (mean, sd) = estimate_or_nan(s.leg.predicted_ahead[sensor]);
                self.ahead.push(PlotPoint::new(x, mean));
                self.ahead_band.push(BandPoint {
                    x,
                    lo: mean - 2.0 * sd,
                    hi: mean + 2.0 * sd,
                });
            }
        }
        let mut bounds = PlotBounds::NOTHING;
        self.predicted_band.extend_bounds(&mut bounds);
        self.ahead_band.extend_bounds(&mut bounds);
        self.band_bounds = bounds;
    }
}

/// Everything the Live view draws for one leg that depends only on its history.
#[derive(Debug, Clone)]
pub struct LegPlotData {
    setting: Setting,
    newest: Option<Newest>,
    /// Frame time (ms since the Unix epoch) of x = 0.
    pub origin_ms: f64,
    /// x of the newest sample (s since the origin); 0 without samples.
    pub now_x: f64,
    pub sensors: [SensorPlot; 4],
    /// Band samples kept per this many seconds of x when drawn (half the line's points).
    pub band_step_secs: f64,
    /// Heel strikes (x, s since the origin).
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
    /// Stream time (ms) of the newest sample when the texts and markers were made.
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
    /// Empty plot data for `setting`, x counted from `origin_ms`.
    fn new(setting: Setting, origin_ms: f64) -> Self {
        // About `max_points` points per line: 3 per bucket (first, min, max).
        let span_ms = setting.history_secs * 1000.0;
        let line_bucket_ms = span_ms / (setting.max_points as f64 / 3.0).max(1.0);
        let band_step_secs = span_ms / 1000.0 / (setting.max_points as f64 / 2.0).max(1.0);
        Self {
            setting,
            newest: None,
            origin_ms,
            now_x: 0.0,
            sensors: std::array::from_fn(|_| SensorPlot::new(line_bucket_ms, origin_ms)),
            band_step_secs,
            strikes: Vec::new(),
            trail: Vec::new(),
            markers: Vec::new(),
            center: None,
            cof_trail: Vec::new(),
            quality: Quality {
                level: Level::Unknown,
                reason: String::new(),
                nis: None,
                nrmse: None,
                rmse_counts: None,
            },
            dial_text: None,
            texts_t_ms: f64::NAN,
        }
    }

    /// How many of `ring`'s newest samples are not yet in: `None` when the ring does not
    /// continue what was taken in (then the data is rebuilt).
    fn new_samples(&self, ring: &Ring<LegSample>) -> Option<usize> {
        // nothing taken in yet: start from the first sample (the origin)
        let newest = self.newest?;
        let pos = ring.iter().rev().position(|s| Newest::of(s) == newest)?;
        Some(pos)
    }

    /// Takes in the newest `count` samples of `ring` and remakes what depends on the whole
    /// window (the trails, and every [`TEXT_REFRESH_MS`] the texts and markers).
    fn update(&mut self, leg: Leg, ring: &Ring<LegSample>, count: usize) {
        let origin_ms = self.origin_ms;
        for s in ring.iter().skip(ring.len() - count) {
            for (sensor, plot) in self.sensors.iter_mut().enumerate() {
                plot.push(s, sensor, origin_ms);
            }
            if s.leg.heel_strike {
                self.strikes.push(x_of(s.t_ms, origin_ms));
            }
        }
        for (sensor, plot) in self.sensors.iter_mut().enumerate() {
            plot.finish(ring, sensor, origin_ms);
        }
        let oldest_x = ring.iter().next().map_or(0.0, |s| x_of(s.t_ms, origin_ms));
        self.strikes.retain(|x| *x >= oldest_x);
        self.newest = ring.last().map(Newest::of);
        let newest_t_ms = ring.last().map_or(f64::NAN, |s| s.t_ms);
        self.now_x = ring.last().map_or(0.0, |s| x_of(s.t_ms, origin_ms));
        self.trail = limit_cycle_points(ring, TRAIL_SECS);
        self.center = centroid(&self.trail);
        self.cof_trail = cof_trail(leg, ring);
        let age_ms = newest_t_ms - self.texts_t_ms;
        let phase_shown = ring.last().is_some_and(|s| s.leg.phase.is_some());
        let fresh =
            self.dial_text.is_some() == phase_shown && (0.0..TEXT_REFRESH_MS).contains(&age_ms);
        if !fresh {
            self.quality = leg_quality(ring, self.setting.has_model);
            self.dial_text = dial_text(ring.last());
            self.markers =
                iso_phase_markers(&limit_cycle_points(ring, f64::INFINITY), ISO_PHASE_LINES);
            self.texts_t_ms = newest_t_ms;
        }
    }
}

/// Centres of force over the last [`COF_TRAIL_SECS`], oldest first.
fn cof_trail(leg: Leg, ring: &Ring<LegSample>) -> Vec<[f32; 2]> {
    let Some(newest) = ring.last() else {
        return Vec::new();
    };
    let since_ms = newest.t_ms - COF_TRAIL_SECS * 1000.0;
    let mut trail: Vec<[f32; 2]> = ring
        .iter()
        .rev()
        .take_while(|s| s.t_ms >= since_ms)
        .filter_map(|s| center_of_force(leg, &s.leg.force_counts))
        .collect();
    trail.reverse();
    trail
}

/// The plot data of both legs, kept between frames.
#[derive(Debug, Clone, Default)]
pub struct LiveCache {
    legs: [Option<LegPlotData>; 2],
    /// How often the data was built from the whole history, per leg (for tests and the
    /// bench) ...
    pub builds: u64,
    /// ... and how often it took in new samples.
    pub updates: u64,
}

impl LiveCache {
    /// The quality verdict of `leg` as the Live view last drew it (refreshed every
    /// [`TEXT_REFRESH_MS`]), if it drew it with this model state.
    pub fn quality(&self, leg: Leg, has_model: bool) -> Option<&Quality> {
        self.legs[usize::from(leg == Leg::Right)]
            .as_ref()
            .filter(|d| d.setting.has_model == has_model)
            .map(|d| &d.quality)
    }

    /// The plot data of `leg`: as it was when `ring` has not changed, updated with the new
    /// samples when `ring` continues the history taken in, else rebuilt (also when the width,
    /// the history length or the model state changed).
    pub fn leg(
        &mut self,
        leg: Leg,
        ring: &Ring<LegSample>,
        max_points: usize,
        history_secs: f64,
        has_model: bool,
    ) -> &LegPlotData {
        let setting = Setting {
            max_points,
            history_secs,
            has_model,
        };
        let slot = &mut self.legs[usize::from(leg == Leg::Right)];
        let continued = slot
            .as_ref()
            .filter(|d| d.setting == setting)
            .and_then(|d| d.new_samples(ring));
        let previous_texts = slot
            .as_ref()
            .filter(|d| d.setting.has_model == has_model)
            .map(|d| {
                (
                    d.quality.clone(),
                    d.dial_text.clone(),
                    d.texts_t_ms,
                    d.markers.clone(),
                )
            });
        let data = match (slot.take(), continued) {
            (Some(data), Some(0)) => return slot.insert(data),
            (Some(mut data), Some(count)) => {
                self.updates += 1;
                data.update(leg, ring, count);
                data
            }
            _ => {
                self.builds += 1;
                let origin_ms = ring.iter().next().map_or(0.0, |s| s.t_ms);
                let mut data = LegPlotData::new(setting, origin_ms);
                // Keep the texts of the same model state (their refresh clock goes on).
                if let Some((quality, dial_text, texts_t_ms, markers)) = previous_texts {
                    data.quality = quality;
                    data.dial_text = dial_text;
                    data.texts_t_ms = texts_t_ms;
                    data.markers = markers;
                }
                data.update(leg, ring, ring.len());
                data
            }
        };
        slot.insert(data)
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
            heel_strike: seq.is_multiple_of(20),
            ..Default::default()
        };
        LegSample {
            seq,
            t_ms: seq as f64 * 10.0,
            leg,
            horizon_ms: 100.0,
        }
    }

    /// The plot data after samples arrived one by one equals the plot data built from the
    /// whole history at once, but in the oldest bucket (which the history cut).
    fn assert_same(a: &LegPlotData, b: &LegPlotData, from_t_ms: f64) {
        let abs = |d: &LegPlotData, pts: &[PlotPoint]| -> Vec<(i64, u64)> {
            pts.iter()
                .map(|p| ((d.origin_ms + p.x * 1000.0).round() as i64, p.y.to_bits()))
                .filter(|(t, _)| *t as f64 >= from_t_ms)
                .collect()
        };
        for (s, (pa, pb)) in a.sensors.iter().zip(&b.sensors).enumerate() {
            let measured = abs(a, pa.measured.points());
            assert!(measured.len() > 10, "sensor {s}: {measured:?}");
            assert_eq!(measured, abs(b, pb.measured.points()), "sensor {s}");
            assert_eq!(
                abs(a, pa.predicted.points()),
                abs(b, pb.predicted.points()),
                "sensor {s}"
            );
            assert_eq!(abs(a, &pa.ahead), abs(b, &pb.ahead), "sensor {s}");
        }
        let t = |d: &LegPlotData, x: f64| (d.origin_ms + x * 1000.0).round() as i64;
        assert_eq!(
            a.strikes.iter().map(|x| t(a, *x)).collect::<Vec<_>>(),
            b.strikes.iter().map(|x| t(b, *x)).collect::<Vec<_>>()
        );
        assert_eq!(t(a, a.now_x), t(b, b.now_x));
    }

    #[test]
    fn plot_data_takes_in_new_samples_and_is_rebuilt_only_when_the_history_breaks() {
        let mut ring = Ring::with_capacity(50);
        for seq in 0..50 {
            ring.push(sample(seq));
        }
        let mut cache = LiveCache::default();
        let first = cache.leg(Leg::Left, &ring, 100, 0.5, true).sensors[0]
            .measured
            .points()
            .to_vec();
        cache.leg(Leg::Left, &ring, 100, 0.5, true);
        assert_eq!(
            (cache.builds, cache.updates),
            (1, 0),
            "same history: reused"
        );
        assert_eq!(first.last().map(|p| (p.x, p.y)), Some((0.49, 49.0)));
        // 30 more samples, one by one: the history slides (capacity 50)
        for seq in 50..80 {
            ring.push(sample(seq));
            cache.leg(Leg::Left, &ring, 100, 0.5, true);
        }
        assert_eq!(
            (cache.builds, cache.updates),
            (1, 30),
            "new samples: taken in"
        );
        let data = cache.leg(Leg::Left, &ring, 100, 0.5, true).clone();
        assert_eq!(data.now_x, 0.79);
        let measured = data.sensors[0].measured.points();
        assert_eq!(measured.last().map(|p| (p.x, p.y)), Some((0.79, 79.0)));
        assert!(
            measured.iter().all(|p| p.x >= 0.3 - 1e-9),
            "older than the history"
        );
        assert_eq!(data.strikes, vec![0.4, 0.6]);
        // forecasts of the last 100 ms land after now, at most 100 ms ahead
        let ahead = &data.sensors[0].ahead;
        assert_eq!(ahead.len(), 10);
        assert!(ahead.iter().all(|p| p.x > 0.79 && p.x <= 0.89 + 1e-9));
        let mut rebuilt = LiveCache::default();
        // buckets of 0.5 s / (100 / 3) = 15 ms: from 315 ms on both hold whole buckets
        assert_same(&data, rebuilt.leg(Leg::Left, &ring, 100, 0.5, true), 315.0);

        cache.leg(Leg::Left, &ring, 40, 0.5, true);
        assert_eq!(cache.builds, 2, "another width: rebuilt");
        cache.leg(Leg::Right, &ring, 40, 0.5, true);
        assert_eq!(cache.builds, 3, "each leg has its own data");
        ring.clear();
        assert!(cache.leg(Leg::Left, &ring, 40, 0.5, true).sensors[0]
            .measured
            .points()
            .is_empty());
        assert_eq!(cache.builds, 4, "a cleared history: rebuilt");
        for seq in 200..210 {
            ring.push(sample(seq));
        }
        cache.leg(Leg::Left, &ring, 40, 0.5, true);
        assert_eq!(
            cache.builds, 5,
            "the first samples: built (they set the origin)"
        );
        ring.clear();
        for seq in 100..110 {
            ring.push(sample(seq));
        }
        let data = cache.leg(Leg::Left, &ring, 40, 0.5, true);
        assert_eq!(data.origin_ms, 1000.0);
        assert_eq!(
            cache.builds, 6,
            "a history that does not continue (a seek): rebuilt"
        );
    }
}
