//! The +-2 sigma bands of one force plot (the prediction's and the forecast's) as ONE plot
//! item painted as ONE mesh: per band step two triangles between the upper and the lower
//! edge, no anti-aliasing fringe, drawn straight from the cached band data (egui_plot's
//! `FilledArea` copies its points into two new vectors per band per frame and paints one
//! mesh per run).

use std::ops::RangeInclusive;

use egui::{Color32, Mesh, Shape, Ui};
use egui_plot::{PlotBounds, PlotGeometry, PlotItem, PlotItemBase, PlotPoint, PlotTransform};

use crate::views::series::BandRuns;

/// Bands to fill, each with its (premultiplied) colour; x in s, y in counts.
pub struct BandMesh<'a> {
    base: PlotItemBase,
    bands: Vec<(&'a BandRuns, Color32)>,
    bounds: PlotBounds,
}

impl<'a> BandMesh<'a> {
    /// `bounds`: the bands' extent, precomputed (it feeds the plot's automatic bounds).
    pub fn new(name: &str, bands: Vec<(&'a BandRuns, Color32)>, bounds: PlotBounds) -> Self {
        Self {
            base: PlotItemBase::new(name.to_string()),
            bands,
            bounds,
        }
    }
}

/// Appends `runs` to `mesh` in `color`, positions from `to_screen`.
pub fn add_band(
    mesh: &mut Mesh,
    runs: &BandRuns,
    color: Color32,
    to_screen: impl Fn(f64, f64) -> egui::Pos2,
) {
    for (xs, lo, hi) in runs {
        let first = mesh.vertices.len() as u32;
        for ((x, lo), hi) in xs.iter().zip(lo).zip(hi) {
            mesh.colored_vertex(to_screen(*x, *hi), color);
            mesh.colored_vertex(to_screen(*x, *lo), color);
        }
        for step in 0..(xs.len() as u32).saturating_sub(1) {
            let (upper, lower) = (first + 2 * step, first + 2 * step + 1);
            mesh.add_triangle(upper, lower, upper + 2);
            mesh.add_triangle(lower, lower + 2, upper + 2);
        }
    }
}

impl PlotItem for BandMesh<'_> {
    fn shapes(&self, _ui: &Ui, transform: &PlotTransform, shapes: &mut Vec<Shape>) {
        let mut mesh = Mesh::default();
        for (runs, color) in &self.bands {
            add_band(&mut mesh, runs, *color, |x, y| {
                transform.position_from_point(&PlotPoint::new(x, y))
            });
        }
        if !mesh.is_empty() {
            shapes.push(Shape::mesh(mesh));
        }
    }

    fn initialize(&mut self, _x_range: RangeInclusive<f64>) {}

    fn color(&self) -> Color32 {
        self.bands.first().map_or(Color32::TRANSPARENT, |b| b.1)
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
        let predicted: BandRuns = vec![
            (vec![0.0, 1.0, 2.0], vec![0.0; 3], vec![1.0; 3]),
            (vec![4.0, 5.0], vec![0.0; 2], vec![1.0; 2]),
        ];
        let ahead: BandRuns = vec![(vec![6.0, 7.0], vec![2.0; 2], vec![3.0; 2])];
        let mut mesh = Mesh::default();
        add_band(&mut mesh, &predicted, Color32::RED, |x, y| {
            egui::pos2(x as f32, y as f32)
        });
        add_band(&mut mesh, &ahead, Color32::BLUE, |x, y| {
            egui::pos2(x as f32, y as f32)
        });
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
