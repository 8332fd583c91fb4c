//! The +-2 sigma bands of one force plot (the prediction's and the forecast's) as ONE plot
//! item painted as ONE mesh: per band step two triangles between the upper and the lower
//! edge, no anti-aliasing fringe, drawn straight from the kept band samples, thinned to one
//! per step of absolute time as it goes (egui_plot's `FilledArea` copies its points into two
//! new vectors per band per frame and paints one mesh per run).

use std::ops::RangeInclusive;

use egui::{Color32, Mesh, Shape, Ui};
use egui_plot::{PlotBounds, PlotGeometry, PlotItem, PlotItemBase, PlotPoint, PlotTransform};

use crate::views::live_series::BandSeries;

/// A band to fill: its samples, the thinning step (s of x) and its (premultiplied) colour.
pub type Band<'a> = (&'a BandSeries, f64, Color32);

/// Bands to fill; x in s, y in counts.
pub struct BandMesh<'a> {
    base: PlotItemBase,
    bands: Vec<Band<'a>>,
    bounds: PlotBounds,
}

impl<'a> BandMesh<'a> {
    /// `bounds`: the bands' extent, precomputed (it feeds the plot's automatic bounds).
    pub fn new(name: &str, bands: Vec<Band<'a>>, bounds: PlotBounds) -> Self {
        Self {
            base: PlotItemBase::new(name.to_string()),
            bands,
            bounds,
        }
    }
}

/// Appends `band`, thinned to one sample per `step_secs` of x ([`BandSeries::thinned`]), to
/// `mesh` in `color`: two vertices per kept sample, two triangles per step; a gap ends a run.
/// Positions from `to_screen`.
pub fn add_band(
    mesh: &mut Mesh,
    band: &BandSeries,
    step_secs: f64,
    color: Color32,
    to_screen: impl Fn(f64, f64) -> egui::Pos2,
) {
    let mut in_run = false;
    band.thinned(step_secs, |p| {
        if p.is_gap() {
            in_run = false;
            return;
        }
        let i = mesh.vertices.len() as u32;
        mesh.colored_vertex(to_screen(p.x, p.hi), color);
        mesh.colored_vertex(to_screen(p.x, p.lo), color);
        if in_run {
            let (upper, lower) = (i - 2, i - 1);
            mesh.add_triangle(upper, lower, i);
            mesh.add_triangle(lower, i + 1, i);
        }
        in_run = true;
    });
}

impl PlotItem for BandMesh<'_> {
    fn shapes(&self, _ui: &Ui, transform: &PlotTransform, shapes: &mut Vec<Shape>) {
        let mut mesh = Mesh::default();
        for (band, step_secs, color) in &self.bands {
            add_band(&mut mesh, band, *step_secs, *color, |x, y| {
                transform.position_from_point(&PlotPoint::new(x, y))
            });
        }
        if !mesh.is_empty() {
            shapes.push(Shape::mesh(mesh));
        }
    }

    fn initialize(&mut self, _x_range: RangeInclusive<f64>) {}

    fn color(&self) -> Color32 {
        self.bands.first().map_or(Color32::TRANSPARENT, |b| b.2)
    }

    fn geometry(&self) -> PlotGeometry<'_> {
        PlotGeometry::None
    }

    fn bounds(&self) -> PlotBounds {
        self.bounds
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
    fn two_bands_make_one_mesh_of_two_triangles_per_step() {
        let band = |xs: &[f64], lo: f64| {
            let mut b = BandSeries::default();
            for x in xs {
                let gap = x.is_nan();
                b.push(crate::views::live_series::BandPoint {
                    x: if gap { 3.0 } else { *x },
                    lo: if gap { f64::NAN } else { lo },
                    hi: lo + 1.0,
                });
            }
            b
        };
        let predicted = band(&[0.0, 1.0, 2.0, f64::NAN, 4.0, 5.0], 0.0);
        let ahead = band(&[6.0, 7.0], 2.0);
        let mut mesh = Mesh::default();
        let at = |x: f64, y: f64| egui::pos2(x as f32, y as f32);
        add_band(&mut mesh, &predicted, 0.5, Color32::RED, at);
        add_band(&mut mesh, &ahead, 0.5, Color32::BLUE, at);
        assert_eq!(mesh.vertices.len(), 2 * (3 + 2 + 2));
        // Steps: 2 + 1 + 1, two triangles each, three indices per triangle.
        assert_eq!(mesh.indices.len(), 3 * 2 * (2 + 1 + 1));
        assert!(mesh.is_valid());
        // No triangle joins the two runs of the predicted band (the gap stays open).
        let run_of = |i: u32| usize::from(i >= 6) + usize::from(i >= 10);
        for tri in mesh.indices.chunks(3) {
            assert!(tri.iter().all(|i| run_of(*i) == run_of(tri[0])), "{tri:?}");
        }
        assert_eq!(mesh.vertices[10].color, Color32::BLUE);
    }
}
