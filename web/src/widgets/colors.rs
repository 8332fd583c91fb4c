//! Shared colours: one per shoe sensor, load colour map, alarm colours.
use egui::Color32;

pub const OK: Color32 = Color32::from_rgb(60, 170, 90);
pub const WARN: Color32 = Color32::from_rgb(230, 160, 40);
pub const ALARM: Color32 = Color32::from_rgb(220, 50, 50);
pub const UNKNOWN: Color32 = Color32::from_rgb(120, 120, 120);
/// Replay marks (header bar, device strip).
pub const REPLAY: Color32 = Color32::from_rgb(90, 150, 240);

/// Colour per sensor, in [`gaitcast_wire::SHOE_SENSORS`] order.
pub const SENSOR: [Color32; 4] = [
    Color32::from_rgb(90, 160, 255),
    Color32::from_rgb(255, 170, 60),
    Color32::from_rgb(120, 220, 120),
    Color32::from_rgb(230, 110, 200),
];

/// Human names of the sensors, same order.
pub const SENSOR_NAMES: [&str; 4] = ["heel", "toe", "inner met.", "outer met."];

/// Load colour from blue (0) through yellow to red (1); `fraction` is clamped.
pub fn load_color(fraction: f64) -> Color32 {
    let f = fraction.clamp(0.0, 1.0) as f32;
    let lerp = |a: f32, b: f32, t: f32| (a + (b - a) * t).round() as u8;
    if f < 0.5 {
        let t = f * 2.0;
        Color32::from_rgb(
            lerp(40.0, 240.0, t),
            lerp(90.0, 220.0, t),
            lerp(220.0, 40.0, t),
        )
    } else {
        let t = (f - 0.5) * 2.0;
        Color32::from_rgb(lerp(240.0, 220.0, t), lerp(220.0, 40.0, t), 40)
    }
}

/// Colour of a phase in [0, 1) on a hue wheel (for limit-cycle points and phase markers).
pub fn phase_color(phase: f64) -> Color32 {
    let hue = phase.rem_euclid(1.0) as f32;
    egui::ecolor::Hsva::new(hue, 0.75, 0.95, 1.0).into()
}
