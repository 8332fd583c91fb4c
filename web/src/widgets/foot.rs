//! Foot outline seen from above with the four shoe sensors sized and coloured by load, and
//! the centre of force with its trail.
//!
//! Positions are in a unit foot frame: x across the foot in [0, 1] (0 = the left edge of the
//! drawing), y along it in [0, 1] (0 = toe tip, 1 = heel). The left foot's medial (inner)
//! side is on the right of the drawing; the right foot is mirrored.

use egui::{Pos2, Rect, Sense, Shape, Stroke, Vec2};
use gaitcast_wire::Leg;

use crate::widgets::colors;

/// Sensor positions in the unit foot frame for the LEFT foot, in SHOE_SENSORS order
/// (heel, toe, met_inner, met_outer).
const LEFT_SENSOR_POS: [[f32; 2]; 4] = [[0.50, 0.86], [0.62, 0.10], [0.66, 0.33], [0.30, 0.38]];

/// Outline of the left foot sole (unit frame), clockwise from the big toe.
const LEFT_OUTLINE: [[f32; 2]; 14] = [
    [0.62, 0.0],
    [0.78, 0.06],
    [0.82, 0.25],
    [0.76, 0.45],
    [0.68, 0.62],
    [0.70, 0.80],
    [0.62, 0.97],
    [0.45, 1.0],
    [0.30, 0.93],
    [0.26, 0.75],
    [0.20, 0.50],
    [0.16, 0.30],
    [0.25, 0.12],
    [0.45, 0.02],
];

/// A sensor's position in the unit frame for `leg` (right foot mirrored).
pub fn sensor_pos(leg: Leg, sensor: usize) -> [f32; 2] {
    let [x, y] = LEFT_SENSOR_POS[sensor.min(3)];
    match leg {
        Leg::Left => [x, y],
        Leg::Right => [1.0 - x, y],
    }
}

/// Centre of force in the unit frame: the load-weighted mean of the sensor positions,
/// counting only positive loads. `None` when there is no load (foot off the ground).
/// Input: loads in counts, SHOE_SENSORS order (`None` = gap, ignored).
pub fn center_of_force(leg: Leg, loads: &[Option<f64>; 4]) -> Option<[f32; 2]> {
    const MIN_TOTAL_COUNTS: f64 = 1.0;
    let mut total = 0.0;
    let mut x = 0.0;
    let mut y = 0.0;
    for (i, load) in loads.iter().enumerate() {
        let w = load.filter(|l| l.is_finite()).unwrap_or(0.0).max(0.0);
        let [px, py] = sensor_pos(leg, i);
        total += w;
        x += w * px as f64;
        y += w * py as f64;
    }
    (total >= MIN_TOTAL_COUNTS).then(|| [(x / total) as f32, (y / total) as f32])
}

fn to_screen(rect: Rect, p: [f32; 2]) -> Pos2 {
    rect.min + Vec2::new(p[0] * rect.width(), p[1] * rect.height())
}

/// Draws the foot. `loads` in counts, `full_scale_counts` the load drawn at full size and
/// red, `trail` recent centres of force (oldest first).
pub fn foot_ui(
    ui: &mut egui::Ui,
    leg: Leg,
    loads: &[Option<f64>; 4],
    full_scale_counts: f64,
    trail: &[[f32; 2]],
    size: Vec2,
) {
    let (rect, _) = ui.allocate_exact_size(size, Sense::hover());
    let painter = ui.painter_at(rect);
    let frame = Rect::from_center_size(rect.center(), Vec2::new(size.y * 0.45, size.y * 0.95));
    let mirror = |p: [f32; 2]| match leg {
        Leg::Left => p,
        Leg::Right => [1.0 - p[0], p[1]],
    };
    let outline: Vec<Pos2> = LEFT_OUTLINE
        .iter()
        .map(|p| to_screen(frame, mirror(*p)))
        .collect();
    let visuals = ui.visuals().clone();
    painter.add(Shape::convex_polygon(
        outline.clone(),
        visuals.faint_bg_color,
        Stroke::NONE,
    ));
    painter.add(Shape::closed_line(
        outline,
        Stroke::new(1.5, visuals.text_color()),
    ));
    let max_radius = frame.width() * 0.22;
    for (i, load) in loads.iter().enumerate() {
        let center = to_screen(frame, sensor_pos(leg, i));
        match load {
            Some(load) if load.is_finite() => {
                let fraction = (load / full_scale_counts.max(1.0)).clamp(0.0, 1.0);
                let radius = max_radius * (0.25 + 0.75 * fraction.sqrt() as f32);
                painter.circle_filled(center, radius, colors::load_color(fraction));
            }
            _ => {
                painter.circle_stroke(center, max_radius * 0.25, Stroke::new(1.0, colors::UNKNOWN));
            }
        }
    }
    let trail_points: Vec<Pos2> = trail.iter().map(|p| to_screen(frame, *p)).collect();
    let n = trail_points.len().max(1) as f32;
    for (k, pair) in trail_points.windows(2).enumerate() {
        let alpha = (k as f32 + 1.0) / n;
        let color = visuals.strong_text_color().gamma_multiply(alpha * 0.8);
        painter.line_segment([pair[0], pair[1]], Stroke::new(1.5, color));
    }
    if let Some(last) = trail_points.last() {
        painter.circle(
            *last,
            4.0,
            egui::Color32::BLACK,
            Stroke::new(2.0, visuals.strong_text_color()),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn center_of_force_follows_the_load() {
        let heel_only = center_of_force(Leg::Left, &[Some(500.0), Some(0.0), None, Some(-20.0)]);
        assert_eq!(heel_only, Some(sensor_pos(Leg::Left, 0)));
        let toe_heel = center_of_force(Leg::Left, &[Some(100.0), Some(100.0), None, None]).unwrap();
        let [hx, hy] = sensor_pos(Leg::Left, 0);
        let [tx, ty] = sensor_pos(Leg::Left, 1);
        assert!((toe_heel[0] - (hx + tx) / 2.0).abs() < 1e-6);
        assert!((toe_heel[1] - (hy + ty) / 2.0).abs() < 1e-6);
        assert_eq!(
            center_of_force(Leg::Right, &[Some(0.0); 4]),
            None,
            "no load, no centre"
        );
    }

    #[test]
    fn right_foot_is_mirrored_with_inner_met_medial() {
        let left_inner = sensor_pos(Leg::Left, 2);
        let right_inner = sensor_pos(Leg::Right, 2);
        assert!(
            left_inner[0] > 0.5,
            "left foot medial side is drawn on the right"
        );
        assert!(right_inner[0] < 0.5);
    }
}
