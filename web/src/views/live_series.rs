//! The Live view's force series, updated sample by sample instead of rebuilt per frame.
//!
//! x is absolute stream time: seconds since the leg's `origin_ms` (the first sample's time
//! when the series were (re)started), so a point once placed never moves; the plot scrolls by
//! moving its bounds and labels the axis relative to now. Decimation buckets are fixed in
//! absolute time too ([`MinMaxSeries`]): a new sample changes only the newest bucket, and the
//! line does not shimmer as the history slides.

use egui_plot::{PlotBounds, PlotPoint};

/// Seconds since `origin_ms` of a frame time (ms since the Unix epoch).
pub fn x_of(t_ms: f64, origin_ms: f64) -> f64 {
    (t_ms - origin_ms) / 1000.0
}

/// Min-max decimation over buckets fixed in absolute time (multiples of `bucket_ms` since the
/// Unix epoch): each bucket keeps
/// its first sample, its minimum and its maximum, and its first gap (a NaN point, which
/// egui_plot draws as a break), in time order (the same points
/// [`crate::ring::decimate_min_max`] keeps per bucket).
#[derive(Debug, Clone)]
pub struct MinMaxSeries {
    bucket_ms: f64,
    origin_ms: f64,
    /// Kept points; `points[start..]` are in the history.
    points: Vec<PlotPoint>,
    start: usize,
    /// The newest bucket (still open) and how many of the last points are its.
    open: Option<Bucket>,
    open_len: usize,
}

/// One bucket's picks: `(t_ms, y)`.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    index: i64,
    first: (f64, f64),
    min: Option<(f64, f64)>,
    max: Option<(f64, f64)>,
    gap: Option<f64>,
    /// The newest sample: drawn while the bucket is open, so the line reaches now.
    last: (f64, f64),
}

impl Bucket {
    fn new(index: i64, t_ms: f64, y: f64) -> Self {
        let mut b = Bucket {
            index,
            first: (t_ms, y),
            min: None,
            max: None,
            gap: None,
            last: (t_ms, y),
        };
        b.add(t_ms, y);
        b
    }

    fn add(&mut self, t_ms: f64, y: f64) {
        self.last = (t_ms, y);
        if !y.is_finite() {
            self.gap = self.gap.or(Some(t_ms));
            return;
        }
        if self.min.is_none_or(|m| y < m.1) {
            self.min = Some((t_ms, y));
        }
        if self.max.is_none_or(|m| y > m.1) {
            self.max = Some((t_ms, y));
        }
    }

    /// The picks in time order, each time once (`(t_ms, y)`, y NaN for the gap); with
    /// `open`, also the newest sample.
    fn picks(&self, open: bool) -> impl Iterator<Item = (f64, f64)> {
        let mut picks = [
            Some(self.first),
            self.min,
            self.max,
            self.gap.map(|t| (t, f64::NAN)),
            open.then_some(self.last),
        ];
        picks.sort_unstable_by(|a, b| match (a, b) {
            (Some(a), Some(b)) => a.0.total_cmp(&b.0),
            (Some(_), None) => std::cmp::Ordering::Less,
            (None, Some(_)) => std::cmp::Ordering::Greater,
            (None, None) => std::cmp::Ordering::Equal,
        });
        let mut last_t = None;
        picks.into_iter().flatten().filter(move |(t, _)| {
            let new = last_t != Some(t.to_bits());
            last_t = Some(t.to_bits());
            new
        })
    }
}

impl MinMaxSeries {
    pub fn new(bucket_ms: f64, origin_ms: f64) -> Self {
        Self {
            bucket_ms: bucket_ms.max(1e-3),
            origin_ms,
            points: Vec::new(),
            start: 0,
            open: None,
            open_len: 0,
        }
    }

    /// Takes in the next sample (`t_ms` not before the previous one's; `y` NaN = gap). Only
    /// the bucket state changes (a compare or two); a bucket's points are written when it
    /// closes, and the open bucket's by [`MinMaxSeries::finish`], once per batch of samples.
    pub fn push(&mut self, t_ms: f64, y: f64) {
        // Buckets of absolute time: a rebuild from any start makes the same buckets.
        let index = (t_ms / self.bucket_ms).floor() as i64;
        match &mut self.open {
            Some(b) if b.index == index => b.add(t_ms, y),
            _ => {
                // the bucket closes: its picks without the newest sample
                self.points.truncate(self.points.len() - self.open_len);
                self.open_len = 0;
                if let Some(closed) = self.open.take() {
                    self.emit(&closed, false);
                }
                self.open = Some(Bucket::new(index, t_ms, y));
            }
        }
    }

    /// After a batch of samples: writes the open bucket's points (with its newest sample, so
    /// the line reaches now).
    pub fn finish(&mut self) {
        self.points.truncate(self.points.len() - self.open_len);
        let before = self.points.len();
        if let Some(open) = self.open {
            self.emit(&open, true);
        }
        self.open_len = self.points.len() - before;
        self.start = self.start.min(before);
    }

    fn emit(&mut self, bucket: &Bucket, open: bool) {
        let origin_ms = self.origin_ms;
        self.points.extend(
            bucket
                .picks(open)
                .map(|(t, y)| PlotPoint::new(x_of(t, origin_ms), y)),
        );
    }

    /// Forgets the points before `t_ms` (the history's oldest sample).
    pub fn drop_before(&mut self, t_ms: f64) {
        let x = x_of(t_ms, self.origin_ms);
        let keep_from = self.points.len() - self.open_len;
        while self.start < keep_from && self.points[self.start].x < x {
            self.start += 1;
        }
        if self.start > 512 && self.start * 2 > self.points.len() {
            self.points.drain(..self.start);
            self.start = 0;
        }
    }

    /// The points in the history, oldest first.
    pub fn points(&self) -> &[PlotPoint] {
        &self.points[self.start..]
    }
}

/// One band sample: x (s since the origin), lower and upper edge (counts); NaN edges = gap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandPoint {
    pub x: f64,
    pub lo: f64,
    pub hi: f64,
}

impl BandPoint {
    pub fn is_gap(&self) -> bool {
        !(self.lo.is_finite() && self.hi.is_finite())
    }
}

/// A +-2 sigma band, every sample of the history kept (appended, dropped from the front);
/// drawing thins it to one point per `step_secs` of x ([`BandSeries::thinned`]).
#[derive(Debug, Clone, Default)]
pub struct BandSeries {
    points: Vec<BandPoint>,
    start: usize,
}

impl BandSeries {
    pub fn push(&mut self, p: BandPoint) {
        self.points.push(p);
    }

    /// Forgets the samples before `x` (s since the origin).
    pub fn drop_before(&mut self, x: f64) {
        while self.start < self.points.len() && self.points[self.start].x < x {
            self.start += 1;
        }
        if self.start > 512 && self.start * 2 > self.points.len() {
            self.points.drain(..self.start);
            self.start = 0;
        }
    }

    pub fn clear(&mut self) {
        self.points.clear();
        self.start = 0;
    }

    pub fn points(&self) -> &[BandPoint] {
        &self.points[self.start..]
    }

    /// The samples kept for drawing: the first of each `step_secs` bucket of absolute x, the
    /// newest sample, and every gap (which ends a run), in order.
    pub fn thinned(&self, step_secs: f64, mut keep: impl FnMut(BandPoint)) {
        let points = self.points();
        let step = step_secs.max(1e-6);
        let mut last_bucket = None;
        let mut last_gap = false;
        for (i, p) in points.iter().enumerate() {
            if p.is_gap() {
                if !last_gap {
                    keep(*p);
                }
                last_gap = true;
                last_bucket = None;
                continue;
            }
            let bucket = (p.x / step).floor() as i64;
            if last_bucket != Some(bucket) || i + 1 == points.len() {
                keep(*p);
            }
            last_bucket = Some(bucket);
            last_gap = false;
        }
    }

    /// Extends `bounds` with every finite edge.
    pub fn extend_bounds(&self, bounds: &mut PlotBounds) {
        for p in self.points().iter().filter(|p| !p.is_gap()) {
            bounds.extend_with(&PlotPoint::new(p.x, p.lo));
            bounds.extend_with(&PlotPoint::new(p.x, p.hi));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ring::decimate_min_max;

    #[test]
    fn min_max_buckets_keep_first_min_max_and_gaps_and_only_the_newest_changes() {
        // 10 ms samples, 50 ms buckets: 5 samples per bucket.
        let ys: Vec<f64> = (0..25)
            .map(|i| {
                if i == 12 {
                    f64::NAN
                } else {
                    ((i * 7) % 11) as f64
                }
            })
            .collect();
        let mut s = MinMaxSeries::new(50.0, 0.0);
        let mut after_10 = Vec::new();
        for (i, y) in ys.iter().enumerate() {
            s.push(i as f64 * 10.0, *y);
            s.finish();
            if i == 10 {
                after_10 = s.points().to_vec();
            }
        }
        // the closed buckets (0..5, 5..10) did not change when later samples came
        let closed = after_10.iter().filter(|p| p.x < 0.1 - 1e-9).count();
        assert_eq!(&s.points()[..closed], &after_10[..closed]);
        // the same picks as index buckets of the same samples
        let pts: Vec<[f64; 2]> = ys
            .iter()
            .enumerate()
            .map(|(i, y)| [i as f64 * 0.01, *y])
            .collect();
        let mut expected = Vec::new();
        for chunk in pts.chunks(5) {
            expected.extend(decimate_min_max(chunk, 3));
        }
        let mut got: Vec<[f64; 2]> = s.points().iter().map(|p| [p.x, p.y]).collect();
        // the open bucket also shows its newest sample (the line reaches now)
        assert_eq!(got.pop(), Some([0.24, ys[24]]));
        expected.retain(|p| p[0] != 0.24);
        assert_eq!(got.len(), expected.len(), "{got:?} vs {expected:?}");
        for (g, e) in got.iter().zip(&expected) {
            assert!((g[0] - e[0]).abs() < 1e-9, "{got:?} vs {expected:?}");
            assert!(g[1] == e[1] || (g[1].is_nan() && e[1].is_nan()), "{got:?}");
        }
        s.drop_before(100.0);
        assert!(s.points().iter().all(|p| p.x >= 0.1 - 1e-9));
        assert_eq!(s.points().last().map(|p| p.x), Some(0.24));
    }

    #[test]
    fn bands_thin_by_absolute_time_and_break_at_gaps() {
        let mut b = BandSeries::default();
        for i in 0..20 {
            let gap = i == 9 || i == 10;
            let v = if gap { f64::NAN } else { i as f64 };
            b.push(BandPoint {
                x: i as f64 * 0.25,
                lo: v - 1.0,
                hi: v + 1.0,
            });
        }
        let mut kept = Vec::new();
        b.thinned(1.0, |p| kept.push(p));
        let xs: Vec<String> = kept
            .iter()
            .map(|p| {
                if p.is_gap() {
                    "gap".to_string()
                } else {
                    format!("{:.2}", p.x)
                }
            })
            .collect();
        // one per 1 s bucket, a gap breaks the run and the sample after it starts the next,
        // and the newest sample ends the band
        assert_eq!(
            xs,
            ["0.00", "1.00", "2.00", "gap", "2.75", "3.00", "4.00", "4.75"]
        );
        let mut bounds = PlotBounds::NOTHING;
        b.drop_before(3.75);
        b.extend_bounds(&mut bounds);
        assert_eq!((bounds.min()[1], bounds.max()[1]), (14.0, 20.0));
    }
}
