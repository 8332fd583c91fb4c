//! A plot's background painted by the view, in the clip rectangle around the plot, instead of
//! by egui_plot under the plot's own clip rectangle.
//!
//! egui_plot paints its background with the plot's clip rectangle, then the axis labels with
//! the surrounding one, then the grid and items with the plot's again: three clipped
//! primitives (draw calls) per plot, since epaint merges only neighbouring shapes of one clip
//! rectangle. The same rectangle painted with the surrounding clip joins the axis labels (and
//! whatever the view painted just before), so a plot costs two. The rectangle lies inside the
//! plot, so the clip changes no pixel but the half-pixel anti-aliasing fringe outside its edge
//! that the plot's clip cut off.

use egui::epaint::RectShape;
use egui::layers::ShapeIdx;
use egui::{Rect, Shape, StrokeKind, Ui, Visuals};

/// The place of a plot's background in the paint order, taken before the plot is shown (a plot
/// built with `show_background(false)`), filled once its rectangle is known.
pub struct PlotBackground(ShapeIdx);

impl PlotBackground {
    /// Takes the place under everything the plot will paint.
    pub fn reserve(ui: &Ui) -> Self {
        Self(ui.painter().add(Shape::Noop))
    }

    /// Paints the background of the plot whose frame is `plot_rect` (the plot response's
    /// `transform.frame()`) in the reserved place.
    pub fn paint(self, ui: &Ui, plot_rect: Rect) {
        ui.painter()
            .set(self.0, background_shape(ui.visuals(), plot_rect));
    }
}

/// The rectangle egui_plot 0.38 paints as a plot's background (`Plot::paint_background`).
pub fn background_shape(visuals: &Visuals, plot_rect: Rect) -> RectShape {
    RectShape::new(
        plot_rect,
        2,
        visuals.extreme_bg_color,
        visuals.widgets.noninteractive.bg_stroke,
        StrokeKind::Inside,
    )
}
