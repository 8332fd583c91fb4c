//! Live view: per leg a phase dial, the limit cycle with trail and iso-phase lines, the foot
//! with the centre of force, and the four forces measured vs predicted (+-2 sd) with the
//! forecast drawn ahead of now.

use egui::{Color32, Vec2};
use egui_plot::{FilledArea, Line, LineStyle, Plot, PlotPoint, Points, Text, VLine};
use gaitcast_wire::Leg;

use crate::app::ViewCtx;
use crate::live_state::{LegSample, HISTORY_RANGE_SECS};
use crate::ring::{decimate_min_max, Ring};
use crate::views::series::{
    self, centroid, force_series, iso_phase_markers, limit_cycle_points, thin_band,
};
use crate::widgets::colors::{self, SENSOR, SENSOR_NAMES};
use crate::widgets::foot::{center_of_force, foot_ui};
use crate::widgets::phase_dial::phase_dial_ui;

/// Seconds of limit-cycle trail drawn.
const TRAIL_SECS: f64 = 3.0;
/// Seconds of centre-of-force trail drawn.
const COF_TRAIL_SECS: f64 = 1.0;
/// Number of iso-phase lines drawn on the limit cycle.
const ISO_PHASE_LINES: usize = 10;
/// Load drawn at full size on the foot (12-bit ADC after tare).
const FOOT_FULL_SCALE_COUNTS: f64 = 2500.0;

pub fn live_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>) {
    controls_ui(ui, ctx);
    ui.separator();
    let live = &*ctx.live;
    let history_secs = live.history_secs;
    ui.columns(2, |columns| {
        for (column, leg) in columns.iter_mut().zip(Leg::BOTH) {
            leg_ui(column, leg, live.leg(leg), history_secs);
        }
    });
}

fn controls_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>) {
    ui.horizontal(|ui| {
        let label = if ctx.live.paused { "Resume" } else { "Pause" };
        if ui.button(label).on_hover_text("space").clicked() {
            ctx.live.paused = !ctx.live.paused;
        }
        let mut history_secs = ctx.live.history_secs;
        let slider = egui::Slider::new(&mut history_secs, HISTORY_RANGE_SECS)
            .step_by(1.0)
            .text("history (s)");
        if ui.add(slider).changed() {
            ctx.live.set_history_secs(history_secs);
        }
        if ctx.live.paused {
            ui.colored_label(colors::WARN, "paused");
        }
        if ctx.live.left.is_empty() {
            ui.label("waiting for frames…");
        }
        condition_ui(ui, &ctx.live.condition, &ctx.live.condition_weights);
    });
}

/// The model library's recognised condition and each expert's weight.
fn condition_ui(ui: &mut egui::Ui, condition: &Option<String>, weights: &[(String, f64)]) {
    let Some(condition) = condition else { return };
    ui.separator();
    ui.strong(format!("condition: {condition}"));
    for (name, weight) in weights {
        ui.label(format!("{name} {:.0} %", 100.0 * weight));
    }
}

fn leg_ui(ui: &mut egui::Ui, leg: Leg, ring: &Ring<LegSample>, history_secs: f64) {
    let latest = ring.last();
    ui.strong(format!(
        "{} leg",
        if leg == Leg::Left { "Left" } else { "Right" }
    ));
    ui.horizontal(|ui| {
        phase_dial_ui(
            ui,
            latest.and_then(|s| s.leg.phase),
            latest.and_then(|s| s.leg.phase_rate_hz),
            110.0,
        );
        let loads = latest.map_or([None; 4], |s| s.leg.force_counts);
        foot_ui(
            ui,
            leg,
            &loads,
            FOOT_FULL_SCALE_COUNTS,
            &cof_trail(leg, ring),
            Vec2::new(70.0, 130.0),
        );
        limit_cycle_ui(ui, leg, ring);
    });
    let plot_height = ((ui.available_height() - 8.0) / 4.0).max(50.0);
    for sensor in 0..4 {
        force_plot_ui(ui, leg, ring, sensor, history_secs, plot_height);
    }
}

/// Centres of force over the last [`COF_TRAIL_SECS`], oldest first.
fn cof_trail(leg: Leg, ring: &Ring<LegSample>) -> Vec<[f32; 2]> {
    let Some(newest) = ring.last() else {
        return Vec::new();
    };
    let since_ms = newest.t_ms - COF_TRAIL_SECS * 1000.0;
    ring.iter()
        .filter(|s| s.t_ms >= since_ms)
        .filter_map(|s| center_of_force(leg, &s.leg.force_counts))
        .collect()
}

fn limit_cycle_ui(ui: &mut egui::Ui, leg: Leg, ring: &Ring<LegSample>) {
    let points = limit_cycle_points(ring, TRAIL_SECS);
    let markers = iso_phase_markers(&limit_cycle_points(ring, f64::INFINITY), ISO_PHASE_LINES);
    let center = centroid(&points);
    let plot = Plot::new(("limit_cycle", leg.as_str()))
        .height(130.0)
        .width(ui.available_width().max(120.0))
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .x_axis_label("tibia angle (deg)")
        .y_axis_label("deg/s")
        .show_grid(false);
    plot.show(ui, |plot_ui| {
        if let Some(c) = center {
            for (phase, marker) in &markers {
                let tip = [
                    c[0] + (marker[0] - c[0]) * 1.25,
                    c[1] + (marker[1] - c[1]) * 1.25,
                ];
                let color = colors::phase_color(*phase).gamma_multiply(0.6);
                plot_ui.line(
                    Line::new("phase lines", vec![c, tip])
                        .color(color)
                        .style(LineStyle::dashed_dense()),
                );
                let label = Text::new(
                    "phase labels",
                    PlotPoint::new(tip[0], tip[1]),
                    format!("{phase:.1}"),
                );
                plot_ui.text(label.color(color));
            }
        }
        trail_lines(plot_ui, &points);
        if let Some((current, phase)) = points.last() {
            let color = phase.map_or(Color32::WHITE, colors::phase_color);
            plot_ui.points(
                Points::new("now", vec![*current])
                    .radius(5.0)
                    .color(color)
                    .filled(true),
            );
        }
    });
}

/// The trail in chunks that fade with age, each coloured by its phase.
fn trail_lines(plot_ui: &mut egui_plot::PlotUi<'_>, points: &[([f64; 2], Option<f64>)]) {
    const CHUNKS: usize = 24;
    if points.len() < 2 {
        return;
    }
    let chunk_len = points.len().div_ceil(CHUNKS).max(2);
    let n_chunks = points.len().div_ceil(chunk_len);
    for (k, start) in (0..points.len()).step_by(chunk_len).enumerate() {
        let end = (start + chunk_len + 1).min(points.len());
        let chunk = &points[start..end];
        let phase = chunk.iter().find_map(|(_, p)| *p);
        let base = phase.map_or(Color32::LIGHT_GRAY, colors::phase_color);
        let alpha = 0.15 + 0.85 * (k as f32 + 1.0) / n_chunks as f32;
        let line: Vec<[f64; 2]> = chunk.iter().map(|(p, _)| *p).collect();
        plot_ui.line(
            Line::new("trail", line)
                .color(base.gamma_multiply(alpha))
                .width(1.5),
        );
    }
}

fn force_plot_ui(
    ui: &mut egui::Ui,
    leg: Leg,
    ring: &Ring<LegSample>,
    sensor: usize,
    history_secs: f64,
    height: f32,
) {
    let series = force_series(ring, sensor);
    // About one point per 2 px of plot width: min-max decimation keeps the envelope.
    let max_points = (ui.available_width() as usize / 2).clamp(60, 600);
    let horizon_secs = ring.last().map_or(0.0, |s| s.horizon_ms / 1000.0);
    let color = SENSOR[sensor];
    let plot = Plot::new(("force", leg.as_str(), sensor))
        .height(height)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .include_x(-history_secs)
        .include_x(horizon_secs.max(0.2))
        .include_y(0.0)
        .y_axis_label(SENSOR_NAMES[sensor])
        .show_x(false)
        .link_axis(egui::Id::unique(("force_x", leg.as_str())), [true, false]);
    plot.show(ui, |plot_ui| {
        for (xs, lo, hi) in thin_band(&series.predicted_band, max_points) {
            plot_ui
                .add(FilledArea::new("±2σ", &xs, &lo, &hi).fill_color(color.gamma_multiply(0.18)));
        }
        for (xs, lo, hi) in thin_band(&series.ahead_band, max_points) {
            plot_ui.add(
                FilledArea::new("forecast ±2σ", &xs, &lo, &hi)
                    .fill_color(Color32::GRAY.gamma_multiply(0.25)),
            );
        }
        plot_ui.line(
            Line::new("predicted", decimate_min_max(&series.predicted, max_points))
                .color(color.gamma_multiply(0.7))
                .style(LineStyle::dashed_dense()),
        );
        plot_ui.line(
            Line::new("measured", decimate_min_max(&series.measured, max_points))
                .color(color)
                .width(1.5),
        );
        plot_ui.line(
            Line::new("forecast", series::thin_points(&series.ahead, max_points))
                .color(Color32::LIGHT_GRAY)
                .style(LineStyle::dashed_loose()),
        );
        plot_ui.vline(VLine::new("now", 0.0).color(Color32::GRAY).width(1.0));
    });
}
