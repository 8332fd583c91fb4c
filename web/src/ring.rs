//! Fixed-capacity ring buffer and plot decimation.
//!
//! The live views keep up to 60 s of 100 Hz frames per leg (6000 samples x about 30 channels);
//! plotting all of them every frame would cost more than a 16 ms frame budget on a small
//! machine, so plots go through [`decimate_min_max`], which keeps the visual envelope.

use std::collections::VecDeque;

/// A FIFO that drops its oldest element when full.
#[derive(Debug, Clone)]
pub struct Ring<T> {
    items: VecDeque<T>,
    capacity: usize,
}

impl<T> Ring<T> {
    /// A ring holding at most `capacity` items (at least 1).
    pub fn with_capacity(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            items: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Appends `item`, dropping the oldest item when the ring is full.
    pub fn push(&mut self, item: T) {
        if self.items.len() == self.capacity {
            self.items.pop_front();
        }
        self.items.push_back(item);
    }

    /// Changes the capacity; when shrinking, the oldest items are dropped.
    pub fn set_capacity(&mut self, capacity: usize) {
        self.capacity = capacity.max(1);
        while self.items.len() > self.capacity {
            self.items.pop_front();
        }
    }

    pub fn clear(&mut self) {
        self.items.clear();
    }

    /// Oldest to newest.
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = &T> + ExactSizeIterator {
        self.items.iter()
    }

    pub fn last(&self) -> Option<&T> {
        self.items.back()
    }
}

/// Reduces a polyline to at most about `max_points` points by keeping, for each bucket of
/// consecutive points, its first point and the points of minimum and maximum y, in x order.
///
/// Input: `(x, y)` points in increasing x; non-finite y values are kept as gaps (NaN), which
/// egui_plot draws as breaks. Output length <= `max_points + 3` for `max_points >= 3`.
pub fn decimate_min_max(points: &[[f64; 2]], max_points: usize) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(points.len().min(max_points.max(3) + 3));
    decimate_min_max_with(points, max_points, |p| out.push(p));
    out
}

/// [`decimate_min_max`] handing each kept point to `keep` in order, without building the
/// output (so a caller can convert the points while it collects them).
pub fn decimate_min_max_with(
    points: &[[f64; 2]],
    max_points: usize,
    mut keep: impl FnMut([f64; 2]),
) {
    let max_points = max_points.max(3);
    if points.len() <= max_points {
        points.iter().copied().for_each(keep);
        return;
    }
    let buckets = max_points / 3;
    let bucket_len = points.len().div_ceil(buckets);
    for chunk in points.chunks(bucket_len) {
        let mut picked = bucket_extremes(chunk);
        picked.sort_unstable();
        let mut last = None;
        for i in picked.into_iter().flatten() {
            if last != Some(i) {
                keep(chunk[i]);
                last = Some(i);
            }
        }
    }
}

/// Indices into `chunk` of its first point, its min-y and max-y points and its first gap
/// (non-finite y), each when there is one; unordered, possibly repeated.
fn bucket_extremes(chunk: &[[f64; 2]]) -> [Option<usize>; 4] {
    let mut min_i: Option<usize> = None;
    let mut max_i: Option<usize> = None;
    let mut gap_i: Option<usize> = None;
    for (i, p) in chunk.iter().enumerate() {
        if !p[1].is_finite() {
            // Keep one gap marker so the plotted line breaks where data is missing.
            gap_i = gap_i.or(Some(i));
            continue;
        }
        if min_i.is_none_or(|m| p[1] < chunk[m][1]) {
            min_i = Some(i);
        }
        if max_i.is_none_or(|m| p[1] > chunk[m][1]) {
            max_i = Some(i);
        }
    }
    [(!chunk.is_empty()).then_some(0), min_i, max_i, gap_i]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_drops_oldest_when_full() {
        let mut ring = Ring::with_capacity(3);
        for i in 0..5 {
            ring.push(i);
        }
        assert_eq!(ring.iter().copied().collect::<Vec<_>>(), vec![2, 3, 4]);
        ring.set_capacity(2);
        assert_eq!(ring.iter().copied().collect::<Vec<_>>(), vec![3, 4]);
    }

    #[test]
    fn decimation_keeps_extremes_and_bounds_length() {
        let points: Vec<[f64; 2]> = (0..6000)
            .map(|i| [i as f64, (i as f64 * 0.01).sin() * 100.0])
            .collect();
        let out = decimate_min_max(&points, 600);
        assert!(out.len() <= 603, "len {}", out.len());
        let max_in = points.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
        let max_out = out.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
        let min_in = points.iter().map(|p| p[1]).fold(f64::MAX, f64::min);
        let min_out = out.iter().map(|p| p[1]).fold(f64::MAX, f64::min);
        assert_eq!(max_in, max_out);
        assert_eq!(min_in, min_out);
        assert!(
            out.windows(2).all(|w| w[0][0] < w[1][0]),
            "x must stay increasing"
        );
    }

    #[test]
    fn decimation_keeps_gaps() {
        let mut points: Vec<[f64; 2]> = (0..1000).map(|i| [i as f64, 1.0]).collect();
        points[500][1] = f64::NAN;
        let out = decimate_min_max(&points, 30);
        assert!(out.iter().any(|p| p[1].is_nan()));
    }
}
