//! The per-leg prediction-quality badge of the Live view: a traffic-light dot, the verdict in
//! words, and the reason under it (from [`crate::quality::Quality`]).

use egui::{RichText, Vec2};

use crate::quality::{
    Level, Quality, NIS_AMBER_MAX, NIS_GREEN_MAX, NRMSE_AMBER_MAX, NRMSE_GREEN_MAX,
};

/// Radius of the dot (points).
const DOT_RADIUS: f32 = 6.0;

/// The dot and "prediction good" (or doubtful, poor, unknown) on one line (call inside a horizontal layout).
pub fn quality_badge_ui(ui: &mut egui::Ui, quality: &Quality) -> egui::Response {
    let color = quality.level.color();
    let (rect, dot) =
        ui.allocate_exact_size(Vec2::splat(2.0 * DOT_RADIUS + 2.0), egui::Sense::hover());
    ui.painter().circle_filled(rect.center(), DOT_RADIUS, color);
    let word = ui.label(
        RichText::new(format!("prediction {}", quality.level.word()))
            .strong()
            .color(color),
    );
    dot.union(word).on_hover_text(thresholds_text())
}

/// The reason under the badge, wrapped; muted when all is well.
pub fn quality_reason_ui(ui: &mut egui::Ui, quality: &Quality) {
    let text = RichText::new(&quality.reason).small();
    let text = match quality.level {
        Level::Green | Level::Unknown => text.weak(),
        Level::Amber | Level::Red => text.color(quality.level.color()),
    };
    ui.add(egui::Label::new(text).wrap());
}

fn thresholds_text() -> String {
    format!(
        "From the last 3 s: the estimator's fit statistic (NIS per observed channel, about 1 \
         when the IMU data fit the model; good <= {NIS_GREEN_MAX}, doubtful <= {NIS_AMBER_MAX}) \
         and, with shoes on, the error of the prediction against the measured forces (NRMSE; \
         good <= {NRMSE_GREEN_MAX}, doubtful <= {NRMSE_AMBER_MAX}). The worse one sets the colour."
    )
}
