//! Lacing view (thesis 3.3): per shoe four live preload bars (raw counts before tare) with a
//! target band, foot-off-ground detection, the inner and outer metatarsal called out (lacing
//! loads them most), a tare button (zero offsets stored by the server, in the active session
//! too), and a short history so tightening can be seen.
//!
//! One status per shoe, from the server's rule ([`gaitcast_wire::guards::foot_state`]):
//! moving, on the ground, or off the ground. Preload is judged only off the ground (on the
//! ground the sensors carry body weight), so the view never says "on the ground" and
//! "pre-loaded" at once; tare is enabled only off the ground unless the logged override is
//! ticked.

use egui::{Color32, RichText, Sense, Stroke, Vec2};
use egui_plot::{HLine, Line, Plot};
use gaitcast_wire::guards::{self, FootState};
use gaitcast_wire::Leg;

use crate::api::ApiCall;
use crate::app::ViewCtx;
use crate::calibration::leg_index;
use crate::live_state::LegSample;
use crate::ring::{decimate_min_max, Ring};
use crate::widgets::colors::{self, SENSOR_NAMES};

/// Seconds of preload history plotted.
pub const LACING_HISTORY_SECS: f64 = 10.0;
/// Full scale of the bars (12-bit ADC).
const BAR_FULL_SCALE_COUNTS: f64 = 4095.0;
/// Indices of the metatarsal sensors in SHOE_SENSORS order.
pub const METATARSALS: [usize; 2] = [2, 3];

/// Inputs and feedback of the lacing view.
#[derive(Debug, Clone)]
pub struct LacingState {
    /// Highest preload (raw counts, foot off the ground) that counts as "not pre-loaded".
    pub target_max_counts: f64,
    /// Outcome of the last tare per leg.
    pub result: [Option<Result<String, String>>; 2],
    /// Per leg: tare although the foot is not off the ground (the server logs it).
    pub override_off_ground: [bool; 2],
}

impl Default for LacingState {
    fn default() -> Self {
        Self {
            target_max_counts: 200.0,
            result: [None, None],
            override_off_ground: [false; 2],
        }
    }
}

/// The foot's state over the last [`guards::STILL_WINDOW_SECS`] of `ring`, by the server's rule.
pub fn foot_state(ring: &Ring<LegSample>) -> FootState {
    let recent: Vec<&LegSample> = super::fitting::recent(ring, guards::STILL_WINDOW_SECS).collect();
    guards::foot_state(
        recent.iter().filter_map(|s| s.leg.tibia_vel_dps),
        recent
            .iter()
            .filter_map(|s| s.leg.force_raw_counts[guards::HEEL]),
    )
}

/// The one status line of a shoe and its colour.
pub fn foot_status_text(state: FootState) -> (String, Color32) {
    match state {
        FootState::OffGround => ("foot off the ground: lace now".into(), colors::OK),
        FootState::OnGround { heel_counts } => (
            format!("foot on the ground (heel {heel_counts:.0} counts): lift it to lace"),
            colors::WARN,
        ),
        FootState::Moving => (
            "leg moving: lift the foot and hold it still to lace".into(),
            colors::WARN,
        ),
        FootState::NoData => ("no shoe or IMU data".into(), colors::UNKNOWN),
    }
}

impl LacingState {
    pub fn set_result(&mut self, leg: Leg, result: Result<String, String>) {
        self.result[leg_index(leg)] = Some(result);
    }
}

/// How a sensor's preload compares with the target band.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preload {
    InBand,
    TooTight,
    NoData,
}

/// Classifies a raw reading (counts) against the band `[0, target_max_counts]`.
pub fn classify_preload(raw_counts: Option<f64>, target_max_counts: f64) -> Preload {
    match raw_counts {
        Some(v) if v.is_finite() && v <= target_max_counts => Preload::InBand,
        Some(v) if v.is_finite() => Preload::TooTight,
        _ => Preload::NoData,
    }
}

pub fn lacing_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, state: &mut LacingState) {
    ui.horizontal(|ui| {
        ui.add(
            egui::Slider::new(&mut state.target_max_counts, 20.0..=1000.0)
                .text("target: preload below (counts)"),
        );
    });
    ui.label("Lace with the foot off the ground until the foot is snug while the sensors stay in the target band; the inner and outer metatarsal sensors are the ones lacing loads most. Then tare.");
    ui.horizontal(|ui| {
        super::emulator_switch_ui(ui, ctx, "emulator: hold the feet off the ground", |f| {
            &mut f.foot_off_ground
        });
        super::emulator_switch_ui(ui, ctx, "emulator: lacing preload", |f| &mut f.preload);
    });
    ui.separator();
    ui.columns(2, |columns| {
        for (column, leg) in columns.iter_mut().zip(Leg::BOTH) {
            shoe_ui(column, leg, ctx, state);
        }
    });
}

fn shoe_ui(ui: &mut egui::Ui, leg: Leg, ctx: &mut ViewCtx<'_>, state: &mut LacingState) {
    let i = leg_index(leg);
    let ring = ctx.live.leg(leg);
    let latest = ring.last();
    ui.heading(format!(
        "{} shoe",
        if leg == Leg::Left { "Left" } else { "Right" }
    ));
    let foot = foot_state(ring);
    let (text, color) = foot_status_text(foot);
    ui.label(RichText::new(text).color(color).strong());
    let raw = latest.map_or([None; 4], |s| s.leg.force_raw_counts);
    let tare = ctx.calibration.tare(leg);
    ui.horizontal(|ui| {
        bar_scale_ui(ui);
        for (sensor, value) in raw.iter().enumerate() {
            let tared = value.zip(tare).map(|(v, t)| v - t[sensor]);
            preload_bar_ui(ui, sensor, *value, tared, state.target_max_counts);
        }
    });
    if foot == FootState::OffGround {
        let tight: Vec<&str> = (0..4)
            .filter(|&s| classify_preload(raw[s], state.target_max_counts) == Preload::TooTight)
            .map(|s| SENSOR_NAMES[s])
            .collect();
        if tight.is_empty() {
            ui.label("all sensors in the target band");
        } else {
            ui.colored_label(
                colors::ALARM,
                format!("pre-loaded: {} (loosen the laces)", tight.join(", ")),
            );
        }
    } else {
        ui.label(RichText::new("preload is judged with the foot off the ground").weak());
    }
    preload_history_ui(ui, leg, ring, state.target_max_counts);
    let off_ground = foot == FootState::OffGround;
    ui.horizontal(|ui| {
        let name = format!("Tare {}", leg.as_str());
        let enabled = ctx.connected && (off_ground || state.override_off_ground[i]);
        let button = ui.add_enabled(enabled, egui::Button::new(&name));
        let button = ctx.actions.target(&name, button);
        if button
            .on_hover_text("store the current readings as zero offsets")
            .clicked()
        {
            ctx.actions.calls.push(ApiCall::Tare {
                leg,
                override_guard: !off_ground,
            });
        }
        if let Some(offsets) = tare {
            ui.label(format!(
                "offsets {:.0} / {:.0} / {:.0} / {:.0}",
                offsets[0], offsets[1], offsets[2], offsets[3]
            ));
        }
    });
    if !off_ground {
        let name = format!("tare {} although not off the ground (logged)", leg.as_str());
        let check = ui.checkbox(&mut state.override_off_ground[i], &name);
        ctx.actions.target(&name, check);
        if !state.override_off_ground[i] {
            ui.small("to tare: lift the foot and hold it still");
        }
    }
    if let Some(o) = ctx.calibration.tare_override(leg) {
        ui.colored_label(
            colors::WARN,
            format!("this tare was taken by override ({})", o.condition),
        );
    }
    match &state.result[i] {
        Some(Ok(message)) => ui.colored_label(colors::OK, message),
        Some(Err(message)) => ui.colored_label(colors::ALARM, format!("tare failed: {message}")),
        None => ui.label(""),
    };
}

/// Tick values of the bars' log scale (raw counts).
pub const BAR_TICKS_COUNTS: [f64; 5] = [10.0, 100.0, 300.0, 1000.0, 4095.0];
/// Bar height (points).
const BAR_HEIGHT: f32 = 150.0;

/// Height fraction of `counts` on the bars' log scale.
fn bar_fraction(counts: f64) -> f32 {
    ((counts.max(0.0) + 1.0).ln() / (BAR_FULL_SCALE_COUNTS + 1.0).ln()).clamp(0.0, 1.0) as f32
}

/// The bars' axis: tick labels in raw counts on the log scale.
fn bar_scale_ui(ui: &mut egui::Ui) {
    ui.vertical(|ui| {
        let (rect, _) = ui.allocate_exact_size(Vec2::new(40.0, BAR_HEIGHT), Sense::hover());
        let painter = ui.painter_at(rect.expand(6.0));
        let color = ui.visuals().text_color();
        for tick in BAR_TICKS_COUNTS {
            let y = rect.bottom() - bar_fraction(tick) * rect.height();
            painter.line_segment(
                [
                    egui::pos2(rect.right() - 4.0, y),
                    egui::pos2(rect.right(), y),
                ],
                Stroke::new(1.0, color),
            );
            painter.text(
                egui::pos2(rect.right() - 6.0, y),
                egui::Align2::RIGHT_CENTER,
                format!("{tick:.0}"),
                egui::FontId::proportional(10.0),
                color,
            );
        }
        ui.small("raw counts");
        ui.small("(log)");
    });
}

/// One vertical bar: raw preload with the target band; metatarsals framed and labelled.
fn preload_bar_ui(
    ui: &mut egui::Ui,
    sensor: usize,
    raw_counts: Option<f64>,
    tared_counts: Option<f64>,
    target_max_counts: f64,
) {
    let metatarsal = METATARSALS.contains(&sensor);
    ui.vertical(|ui| {
        let (rect, _) = ui.allocate_exact_size(Vec2::new(56.0, BAR_HEIGHT), Sense::hover());
        let painter = ui.painter_at(rect);
        // Log scale so the small target band is visible next to full scale (ticks at the left).
        let y_of = |counts: f64| rect.bottom() - bar_fraction(counts) * rect.height();
        painter.rect_filled(rect, 2.0, ui.visuals().extreme_bg_color);
        for tick in BAR_TICKS_COUNTS {
            let y = y_of(tick);
            painter.line_segment(
                [egui::pos2(rect.left(), y), egui::pos2(rect.right(), y)],
                Stroke::new(0.5, ui.visuals().weak_text_color().gamma_multiply(0.5)),
            );
        }
        let band =
            egui::Rect::from_x_y_ranges(rect.x_range(), y_of(target_max_counts)..=rect.bottom());
        painter.rect_filled(band, 0.0, colors::OK.gamma_multiply(0.3));
        let status = classify_preload(raw_counts, target_max_counts);
        if let Some(v) = raw_counts.filter(|v| v.is_finite()) {
            let bar =
                egui::Rect::from_x_y_ranges(rect.x_range().shrink(12.0), y_of(v)..=rect.bottom());
            let color = if status == Preload::TooTight {
                colors::ALARM
            } else {
                colors::sensor(ui.visuals(), sensor)
            };
            painter.rect_filled(bar, 0.0, color);
        }
        if metatarsal {
            painter.rect_stroke(
                rect,
                2.0,
                Stroke::new(2.0, Color32::YELLOW),
                egui::StrokeKind::Inside,
            );
        }
        let name = RichText::new(SENSOR_NAMES[sensor]);
        ui.label(if metatarsal {
            name.strong().color(Color32::YELLOW)
        } else {
            name
        });
        ui.label(raw_counts.map_or("raw –".to_string(), |v| format!("raw {v:.0}")));
        ui.label(tared_counts.map_or("tared –".to_string(), |v| format!("tared {v:.0}")));
        if metatarsal {
            ui.small("laces load");
        }
    });
}

fn preload_history_ui(ui: &mut egui::Ui, leg: Leg, ring: &Ring<LegSample>, target_max_counts: f64) {
    let newest = ring.last().map_or(0.0, |s| s.t_ms);
    let recent: Vec<&LegSample> = ring
        .iter()
        .filter(|s| newest - s.t_ms <= LACING_HISTORY_SECS * 1000.0)
        .collect();
    let plot = Plot::new(("preload_history", leg.as_str()))
        .height(ui.available_height().clamp(80.0, 220.0) - 40.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .include_x(-LACING_HISTORY_SECS)
        .include_x(0.0)
        .include_y(0.0)
        .include_y(target_max_counts * 1.5)
        .y_axis_label("raw counts");
    let palette = colors::SeriesColors::for_visuals(ui.visuals());
    plot.show(ui, |plot_ui| {
        plot_ui.hline(HLine::new("target", target_max_counts).color(colors::OK));
        for (sensor, (name, color)) in SENSOR_NAMES.iter().zip(palette.measured).enumerate() {
            let points: Vec<[f64; 2]> = recent
                .iter()
                .map(|s| {
                    [
                        (s.t_ms - newest) / 1000.0,
                        s.leg.force_raw_counts[sensor].unwrap_or(f64::NAN),
                    ]
                })
                .collect();
            let width = if METATARSALS.contains(&sensor) {
                2.5
            } else {
                1.0
            };
            plot_ui.line(
                Line::new(*name, decimate_min_max(&points, 400))
                    .color(color)
                    .width(width),
            );
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preload_band() {
        assert_eq!(classify_preload(Some(50.0), 200.0), Preload::InBand);
        assert_eq!(classify_preload(Some(250.0), 200.0), Preload::TooTight);
        assert_eq!(classify_preload(None, 200.0), Preload::NoData);
        assert_eq!(classify_preload(Some(f64::NAN), 200.0), Preload::NoData);
    }
}
