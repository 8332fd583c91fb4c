//! A dense plot line (more samples than pixel columns, as the Live force plots are) as a plot
//! item that makes the same shape egui_plot's `Line` makes of it, in one pass.
//!
//! egui_plot's `Line` draws a line denser than a pixel as an epaint `BandShape`: the points of
//! each pixel column merged into a vertical range, widened by the line width (what it calls
//! band points). To get there it transforms every point twice into a new vector per visible
//! run (testing each segment against the clip rectangle), checks the run's x order, and
//! merges it into a second vector; that was about a tenth of the Live view's CPU per frame
//! natively. [`DenseLine`] finds the visible points by binary search (x increases), transforms
//! each once and merges it into its column as it goes, then hands epaint the same
//! `BandShape`. A run whose points are all at least a pixel apart (a zoomed-in paused plot) is
//! drawn as an ordinary line, as egui_plot does.
//!
//! Units: x in s, y in counts (plot space); positions in screen points.

use std::ops::RangeInclusive;

use egui::epaint::{BandPoint, BandShape, PathStroke};
use egui::{Color32, Pos2, Rangef, Shape, Ui};
use egui_plot::{PlotBounds, PlotGeometry, PlotItem, PlotItemBase, PlotPoint, PlotTransform};

/// A line of `width` screen points in `color` through `points` (x increasing; a NaN y is a
/// gap).
pub struct DenseLine<'a> {
    base: PlotItemBase,
    points: &'a [PlotPoint],
    color: Color32,
    width: f32,
}

impl<'a> DenseLine<'a> {
    pub fn new(name: &str, points: &'a [PlotPoint], color: Color32, width: f32) -> Self {
        Self {
            base: PlotItemBase::new(name.to_string()),
            points,
            color,
            width,
        }
    }
}

/// Merges one run's screen points (no gaps, x increasing) into pixel columns as egui_plot's
/// `band_points` does: a point within 1 point of x of its column's first point joins it; every
/// column but the first is then moved half a point right, and the last one ends at the last
/// point. Returns whether any point was merged (else the run is not denser than a pixel).
pub fn columns(points: &[Pos2], out: &mut Vec<BandPoint>) -> bool {
    out.clear();
    for p in points {
        match out.last_mut() {
            Some(c) if c.x <= p.x && p.x - c.x <= 1.0 => {
                c.y.min = c.y.min.min(p.y);
                c.y.max = c.y.max.max(p.y);
            }
            _ => out.push(BandPoint::new(p.x, p.y..=p.y)),
        }
    }
    for c in out.iter_mut().skip(1) {
        c.x += 0.5;
    }
    if let (Some(c), Some(p)) = (out.last_mut(), points.last()) {
        c.x = p.x;
    }
    out.len() < points.len()
}

/// Widens every column's range by `width` (half above, half below), as egui_plot does before
/// handing the band to epaint.
pub fn widen(columns: &mut [BandPoint], width: f32) {
    for c in columns {
        let center = c.y.center();
        let half = 0.5 * (c.y.span() + width);
        c.y = Rangef::new(center - half, center + half);
    }
}

impl PlotItem for DenseLine<'_> {
    fn shapes(&self, ui: &Ui, transform: &PlotTransform, shapes: &mut Vec<Shape>) {
        // The points in the clip rectangle's x range, and one neighbour on each side.
        let clip = ui.clip_rect();
        let (x0, x1) = {
            let a = transform.value_from_position(clip.min).x;
            let b = transform.value_from_position(clip.max).x;
            (a.min(b), a.max(b))
        };
        let start = self.points.partition_point(|p| p.x < x0).saturating_sub(1);
        let end = (self.points.partition_point(|p| p.x <= x1) + 1).min(self.points.len());
        let mut run: Vec<Pos2> = Vec::with_capacity(end.saturating_sub(start));
        let mut flush = |run: &mut Vec<Pos2>| {
            if run.len() >= 2 {
                let mut band = Vec::with_capacity(run.len());
                if columns(run, &mut band) && band.len() > 1 {
                    widen(&mut band, self.width);
                    shapes.push(BandShape::filled(band, self.color).into());
                } else {
                    shapes.push(Shape::line(
                        std::mem::take(run),
                        PathStroke::new(self.width, self.color),
                    ));
                }
            }
            run.clear();
        };
        for p in &self.points[start..end] {
            if p.y.is_finite() && p.x.is_finite() {
                run.push(transform.position_from_point(p));
            } else {
                flush(&mut run);
            }
        }
        flush(&mut run);
    }

    fn initialize(&mut self, _x_range: RangeInclusive<f64>) {}

    fn color(&self) -> Color32 {
        self.color
    }

    fn geometry(&self) -> PlotGeometry<'_> {
        PlotGeometry::Points(self.points)
    }

    fn bounds(&self) -> PlotBounds {
        let mut bounds = PlotBounds::NOTHING;
        for p in self.points {
            if p.x.is_finite() && p.y.is_finite() {
                bounds.extend_with(p);
            }
        }
        bounds
    }

    fn base(&self) -> &PlotItemBase {
        &self.base
    }

    fn base_mut(&mut self) -> &mut PlotItemBase {
        &mut self.base
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_of_a_pixel_column_merge_into_one_widened_range() {
        let pts = [
            Pos2::new(0.0, 5.0),
            Pos2::new(0.4, 1.0),
            Pos2::new(0.9, 7.0),
            Pos2::new(1.2, 3.0),
            Pos2::new(3.0, 4.0),
        ];
        let mut out = Vec::new();
        assert!(columns(&pts, &mut out), "points were merged");
        let got: Vec<(f32, f32, f32)> = out.iter().map(|c| (c.x, c.y.min, c.y.max)).collect();
        assert_eq!(got, vec![(0.0, 1.0, 7.0), (1.7, 3.0, 3.0), (3.0, 4.0, 4.0)]);
        widen(&mut out, 2.0);
        assert_eq!((out[0].y.min, out[0].y.max), (0.0, 8.0));
        assert_eq!((out[1].y.min, out[1].y.max), (2.0, 4.0));
        let sparse = [Pos2::new(0.0, 1.0), Pos2::new(2.0, 1.0)];
        assert!(!columns(&sparse, &mut out), "nothing to merge");
    }
}
