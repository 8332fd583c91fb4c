//! Foot outline seen from above with a pressure map interpolated between the four shoe
//! sensors, a colour scale in counts, and the centre of force with its trail on top.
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

/// Whether `p` lies inside the polygon `poly` (even-odd rule).
pub fn inside(poly: &[[f32; 2]], p: [f32; 2]) -> bool {
    let mut inside = false;
    let mut j = poly.len().wrapping_sub(1);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Pressure at `p` (unit foot frame) interpolated from the sensor loads by inverse squared
/// distance (Shepard), counts. `None` when no sensor has a reading. A display aid between four
/// point sensors, not a measurement.
pub fn interpolated_load(leg: Leg, loads: &[Option<f64>; 4], p: [f32; 2]) -> Option<f64> {
    let mut weight_sum = 0.0;
    let mut value_sum = 0.0;
    for (i, load) in loads.iter().enumerate() {
        let Some(load) = load.filter(|l| l.is_finite()) else {
            continue;
        };
        let [sx, sy] = sensor_pos(leg, i);
        let d2 = f64::from((p[0] - sx).powi(2) + (p[1] - sy).powi(2)) + 0.004;
        let w = 1.0 / d2;
        weight_sum += w;
        value_sum += w * load.max(0.0);
    }
    (weight_sum > 0.0).then(|| value_sum / weight_sum)
}

/// Cells per foot width of the pressure map.
const MAP_CELLS_ACROSS: usize = 10;
/// Segments of the centre-of-force trail drawn (the trail's samples are thinned to these).
const TRAIL_SEGMENTS: usize = 24;
/// Width of the colour scale bar (points).
const SCALE_WIDTH: f32 = 10.0;

/// Draws the foot: a pressure map (interpolated between the four sensors) inside the sole
/// outline, the sensors as rings, the centre-of-force trail on top, and a colour scale
/// (0 .. `full_scale_counts` counts) at the right. `loads` in counts, `trail` recent centres
/// of force (oldest first).
pub fn foot_ui(
    ui: &mut egui::Ui,
    leg: Leg,
    loads: &[Option<f64>; 4],
    full_scale_counts: f64,
    trail: &[[f32; 2]],
    size: Vec2,
) {
    let (rect, _) = ui.allocate_exact_size(size, Sense::hover());
    // The panel's painter, not one clipped to the foot: everything is drawn inside `rect`, and
    // a clip rectangle of its own would be one more draw call per frame.
    let painter = ui.painter();
    let visuals = ui.visuals();
    let foot_width = size.y * 0.45;
    let frame = Rect::from_min_size(
        rect.min + Vec2::new(2.0, size.y * 0.025),
        Vec2::new(foot_width, size.y * 0.95),
    );
    let mirror = |p: [f32; 2]| match leg {
        Leg::Left => p,
        Leg::Right => [1.0 - p[0], p[1]],
    };
    let outline_unit: Vec<[f32; 2]> = LEFT_OUTLINE.iter().map(|p| mirror(*p)).collect();
    let outline: Vec<Pos2> = outline_unit.iter().map(|p| to_screen(frame, *p)).collect();
    painter.add(Shape::convex_polygon(
        outline.clone(),
        visuals.faint_bg_color,
        Stroke::NONE,
    ));
    // Pressure map: square cells whose centre lies inside the sole, all in one mesh (4
    // vertices per cell, no anti-aliasing fringe: the cells tile the sole).
    let cell = 1.0 / MAP_CELLS_ACROSS as f32;
    let rows = (MAP_CELLS_ACROSS as f32 * frame.height() / frame.width()).ceil() as usize;
    let cell_v = 1.0 / rows as f32;
    let full = full_scale_counts.max(1.0);
    let mut map = egui::Mesh::default();
    for r in 0..rows {
        for c in 0..MAP_CELLS_ACROSS {
            let centre = [(c as f32 + 0.5) * cell, (r as f32 + 0.5) * cell_v];
            if !inside(&outline_unit, centre) {
                continue;
            }
            let Some(load) = interpolated_load(leg, loads, centre) else {
                continue;
            };
            let min = to_screen(frame, [c as f32 * cell, r as f32 * cell_v]);
            let max = to_screen(frame, [(c + 1) as f32 * cell, (r + 1) as f32 * cell_v]);
            map.add_colored_rect(
                Rect::from_min_max(min, max),
                colors::load_color(load / full).gamma_multiply(0.85),
            );
        }
    }
    painter.add(Shape::mesh(map));
    painter.add(Shape::closed_line(
        outline,
        Stroke::new(1.5, visuals.text_color()),
    ));
    let ring_radius = frame.width() * 0.09;
    for (i, load) in loads.iter().enumerate() {
        let center = to_screen(frame, sensor_pos(leg, i));
        let stroke = match load {
            Some(load) if load.is_finite() => Stroke::new(1.0, visuals.text_color()),
            _ => Stroke::new(1.0, colors::UNKNOWN),
        };
        painter.circle_stroke(center, ring_radius, stroke);
    }
    // The trail in at most TRAIL_SEGMENTS segments fading with age, in the theme's strong
    // text colour (white would vanish on the light theme's panel).
    let step = trail.len().div_ceil(TRAIL_SEGMENTS).max(1);
    let mut trail_points: Vec<Pos2> = trail
        .iter()
        .step_by(step)
        .map(|p| to_screen(frame, *p))
        .collect();
    if let Some(last) = trail.last() {
        if !(trail.len() - 1).is_multiple_of(step) {
            trail_points.push(to_screen(frame, *last));
        }
    }
    let trail_color = visuals.strong_text_color();
    let n = trail_points.len().max(1) as f32;
    for (k, pair) in trail_points.windows(2).enumerate() {
        let alpha = (k as f32 + 1.0) / n;
        let color = trail_color.gamma_multiply(0.3 + alpha * 0.7);
        painter.line_segment([pair[0], pair[1]], Stroke::new(2.0, color));
    }
    if let Some(last) = trail_points.last() {
        painter.circle(
            *last,
            4.0,
            visuals.extreme_bg_color,
            Stroke::new(2.0, trail_color),
        );
    }
    scale_ui(painter, rect, frame, full_scale_counts, visuals);
}

/// The colour scale right of the foot: 0 at the bottom, full scale at the top, in counts.
fn scale_ui(
    painter: &egui::Painter,
    rect: Rect,
    frame: Rect,
    full_scale_counts: f64,
    visuals: &egui::Visuals,
) {
    let bar = Rect::from_min_max(
        egui::pos2(frame.right() + 8.0, frame.top() + 6.0),
        egui::pos2(frame.right() + 8.0 + SCALE_WIDTH, frame.bottom() - 16.0),
    );
    const STEPS: usize = 24;
    for k in 0..STEPS {
        let f0 = k as f32 / STEPS as f32;
        let f1 = (k + 1) as f32 / STEPS as f32;
        let y0 = bar.bottom() - f1 * bar.height();
        let y1 = bar.bottom() - f0 * bar.height();
        painter.rect_filled(
            Rect::from_x_y_ranges(bar.x_range(), y0..=y1),
            0.0,
            colors::load_color(f64::from(f0 + f1) / 2.0),
        );
    }
    let font = egui::FontId::proportional(9.0);
    let color = visuals.text_color();
    let text_x = bar.right() + 2.0;
    for (value, y) in [
        (full_scale_counts, bar.top()),
        (full_scale_counts / 2.0, bar.center().y),
        (0.0, bar.bottom()),
    ] {
        painter.text(
            egui::pos2(text_x, y),
            egui::Align2::LEFT_CENTER,
            format!("{value:.0}"),
            font.clone(),
            color,
        );
    }
    painter.text(
        egui::pos2(bar.left(), rect.bottom() - 2.0),
        egui::Align2::LEFT_BOTTOM,
        "counts",
        font,
        color,
    );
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
    fn the_map_interpolates_inside_the_sole() {
        let loads = [Some(1000.0), Some(0.0), Some(0.0), None];
        let at_heel = interpolated_load(Leg::Left, &loads, sensor_pos(Leg::Left, 0)).unwrap_or(0.0);
        let at_toe = interpolated_load(Leg::Left, &loads, sensor_pos(Leg::Left, 1)).unwrap_or(1e9);
        assert!(at_heel > 900.0 && at_toe < 100.0, "{at_heel} {at_toe}");
        assert_eq!(interpolated_load(Leg::Left, &[None; 4], [0.5, 0.5]), None);
        assert!(inside(&LEFT_OUTLINE, [0.5, 0.5]));
        assert!(!inside(&LEFT_OUTLINE, [0.02, 0.98]));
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
