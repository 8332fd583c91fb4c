//! Phase dial: a clock face with phase 0 (heel strike) at the top, turning clockwise.

use egui::{Color32, Pos2, Sense, Stroke, Vec2};

use crate::widgets::colors;

/// Screen angle (radians, egui's y-down frame) of a phase in cycles: 0 at 12 o'clock,
/// increasing clockwise. Shape: scalar in, scalar out.
pub fn dial_angle_rad(phase: f64) -> f32 {
    (phase.rem_euclid(1.0) * std::f64::consts::TAU - std::f64::consts::FRAC_PI_2) as f32
}

/// Draws the dial for `phase` (cycles, or `None` when unknown) with `text` (the numbers, e.g.
/// phase and cadence: see `live_cache::dial_text`) inside it.
pub fn phase_dial_ui(ui: &mut egui::Ui, phase: Option<f64>, text: Option<&str>, size_px: f32) {
    let (rect, _) = ui.allocate_exact_size(Vec2::splat(size_px), Sense::hover());
    // The panel's painter, not one clipped to the dial: a clip rectangle of its own would be
    // one more draw call per frame (everything is drawn inside `rect`, but for the caption's
    // ends at small sizes).
    let painter = ui.painter();
    let center = rect.center();
    let radius = size_px * 0.42;
    let visuals = ui.visuals();
    let dark = visuals.dark_mode;
    painter.circle(
        center,
        radius,
        visuals.extreme_bg_color,
        Stroke::new(1.5, visuals.text_color()),
    );
    painter.text(
        rect.center_bottom(),
        egui::Align2::CENTER_BOTTOM,
        "phase, 0 = heel strike",
        egui::FontId::proportional(9.0),
        visuals.weak_text_color(),
    );
    for tick in 0..10 {
        let angle = dial_angle_rad(tick as f64 / 10.0);
        let dir = Vec2::angled(angle);
        let inner = if tick == 0 { 0.70 } else { 0.85 };
        let stroke = Stroke::new(
            if tick == 0 { 2.5 } else { 1.0 },
            colors::phase_color(tick as f64 / 10.0, dark),
        );
        painter.line_segment(
            [center + dir * radius * inner, center + dir * radius],
            stroke,
        );
    }
    match phase {
        Some(phase) => {
            let tip: Pos2 = center + Vec2::angled(dial_angle_rad(phase)) * radius * 0.9;
            let colour = colors::phase_color(phase, dark);
            painter.line_segment([center, tip], Stroke::new(3.0, colour));
            painter.circle_filled(tip, 4.0, colour);
            painter.text(
                center + Vec2::new(0.0, radius * 0.35),
                egui::Align2::CENTER_CENTER,
                text.unwrap_or_default(),
                egui::FontId::proportional(11.0),
                visuals.text_color(),
            );
        }
        None => {
            painter.text(
                center,
                egui::Align2::CENTER_CENTER,
                "no phase",
                egui::FontId::proportional(11.0),
                Color32::GRAY,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_is_top_and_quarter_is_right() {
        let top = Vec2::angled(dial_angle_rad(0.0));
        assert!(top.y < -0.99, "{top:?}");
        let right = Vec2::angled(dial_angle_rad(0.25));
        assert!(right.x > 0.99, "{right:?}");
    }
}
