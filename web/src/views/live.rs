//! Live view: per leg a phase dial, the foot pressure map with the centre of force, the limit
//! cycle with trail and iso-phase lines, and the four forces measured vs predicted (+-2 sd)
//! with the forecast drawn ahead of now and heel strikes marked.
//!
//! A legend names the series; every axis carries its unit; hovering a force plot reads out
//! every series of that leg at the pointer. While paused the force plots can be panned (drag)
//! and zoomed (scroll, pinch, box with the right button); resuming returns them to following
//! now.
//!
//! The plot data comes from [`LiveCache`]: updated with the samples that arrived since the
//! last frame, reused as it is by the frames painted in between. Its x is absolute (seconds
//! since the leg's origin), so the force plots scroll by their bounds and label the time axis
//! relative to now. The predicted and iso-phase lines are solid (a dashed line is one shape
//! per dash); only the short forecast is dotted. Each force line has at most about one point
//! per 2 px of its column, and a plot's two +-2 sigma bands are one mesh ([`BandMesh`]); the
//! measured and predicted lines are [`DenseLine`]s (egui_plot's band shape of a dense line,
//! made in one pass). The plots' backgrounds are painted by the view ([`PlotBackground`]), so
//! a plot costs two draw calls, not three.
//! Colours follow the theme ([`SeriesColors`]).

use egui::{Color32, RichText, Stroke, Vec2};
use egui_plot::{
    log_grid_spacer, uniform_grid_spacer, GridInput, GridMark, Line, LineStyle, Plot, PlotPoint,
    Points, Text, VLine,
};
use gaitcast_wire::Leg;

use crate::app::ViewCtx;
use crate::live_state::{LegSample, HISTORY_RANGE_SECS};
use crate::ring::Ring;
use crate::views::band_mesh::BandMesh;
use crate::views::dense_line::DenseLine;
use crate::views::live_cache::{LegPlotData, LiveCache, SensorPlot};
use crate::views::plot_background::PlotBackground;
use crate::views::series::readout_at;
use crate::widgets::colors::{self, SeriesColors, SENSOR_NAMES};
use crate::widgets::foot::foot_ui;
use crate::widgets::phase_dial::phase_dial_ui;
use crate::widgets::quality_badge::{quality_badge_ui, quality_reason_ui};

/// Load drawn at full scale on the foot map (12-bit ADC after tare).
pub const FOOT_FULL_SCALE_COUNTS: f64 = 2500.0;

// Series colours: [`SeriesColors`] of the current theme, shared by the plots and the legend.
/// The predicted line: solid and thinner than the measured one (2 px), in its own colour.
const PREDICTED_WIDTH: f32 = 1.0;
/// Smallest force plot (points): below it the tick labels no longer fit.
const MIN_FORCE_PLOT_HEIGHT: f32 = 50.0;

/// What the Live view keeps between frames.
#[derive(Debug, Clone, Default)]
pub struct LiveView {
    /// Readout of the series under the pointer (last frame), if a force plot is hovered.
    pub readout: Option<String>,
    /// Pause state of the previous frame (to reset the zoom on resume).
    was_paused: bool,
    /// Zoom/pan reset requested for the next frame.
    reset_zoom: bool,
    /// Plot data of both legs, rebuilt when their history changes.
    pub cache: LiveCache,
}

pub fn live_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, view: &mut LiveView) {
    if view.was_paused && !ctx.live.paused {
        view.reset_zoom = true;
    }
    view.was_paused = ctx.live.paused;
    controls_ui(ui, ctx, view);
    legend_ui(ui, ctx.live.latest(Leg::Left).map_or(0.0, |s| s.horizon_ms));
    ui.separator();
    let live = &*ctx.live;
    let history_secs = live.history_secs;
    let paused = live.paused;
    let reset = std::mem::take(&mut view.reset_zoom);
    let mut readout = None;
    let events = ctx.event_marks_ms;
    let model_live = live.active_model_id.is_some();
    let mut targets = Vec::new();
    let cache = &mut view.cache;
    ui.columns(2, |columns| {
        for (column, leg) in columns.iter_mut().zip(Leg::BOTH) {
            let opts = PlotOptions {
                history_secs,
                paused,
                reset,
                events,
                model_live,
            };
            let ring = live.leg(leg);
            if let Some(text) = leg_ui(column, leg, ring, cache, &opts, &mut targets) {
                readout = Some(text);
            }
        }
    });
    ctx.actions.targets.extend(targets);
    view.readout = readout;
}

fn controls_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, view: &mut LiveView) {
    ui.horizontal_wrapped(|ui| {
        let label = if ctx.live.paused { "Resume" } else { "Pause" };
        if ctx
            .actions
            .target(label, ui.button(label).on_hover_text("space"))
            .clicked()
        {
            ctx.live.paused = !ctx.live.paused;
        }
        let mut history_secs = ctx.live.history_secs;
        let slider = egui::Slider::new(&mut history_secs, HISTORY_RANGE_SECS)
            .step_by(1.0)
            .text("history (s)");
        if ui.add(slider).changed() {
            ctx.live.set_history_secs(history_secs);
        }
        let mark = ui
            .button("Mark event")
            .on_hover_text("key M: mark this moment (recorded with the session)");
        if ctx.actions.target("Mark event", mark).clicked() {
            ctx.actions.mark_event = true;
        }
        let export = ui
            .button("Export PNG")
            .on_hover_text("save a picture of the current view");
        if ctx.actions.target("Export PNG", export).clicked() {
            ctx.actions.screenshot = true;
        }
        if ctx.live.paused {
            ui.colored_label(
                colors::WARN,
                "paused: drag to pan, scroll to zoom, double-click to fit",
            );
            if ui.button("Reset zoom").clicked() {
                view.reset_zoom = true;
            }
        }
        if ctx.live.left.is_empty() {
            ui.label("waiting for frames…");
        }
        condition_ui(ui, &ctx.live.condition, &ctx.live.condition_weights);
    });
}

/// One legend row for every force plot: what each line style means.
fn legend_ui(ui: &mut egui::Ui, horizon_ms: f64) {
    let palette = SeriesColors::for_visuals(ui.visuals());
    ui.horizontal_wrapped(|ui| {
        let swatch = |ui: &mut egui::Ui, draw: &dyn Fn(&egui::Painter, egui::Rect)| {
            let (rect, _) = ui.allocate_exact_size(Vec2::new(26.0, 12.0), egui::Sense::hover());
            draw(ui.painter(), rect);
        };
        let y_mid = |r: egui::Rect| r.center().y;
        swatch(ui, &|p, r| {
            p.line_segment(
                [
                    egui::pos2(r.left(), y_mid(r)),
                    egui::pos2(r.right(), y_mid(r)),
                ],
                Stroke::new(2.0, palette.measured[0]),
            );
        });
        ui.label("measured (sensor colour)");
        swatch(ui, &|p, r| {
            p.line_segment(
                [
                    egui::pos2(r.left(), y_mid(r)),
                    egui::pos2(r.right(), y_mid(r)),
                ],
                Stroke::new(PREDICTED_WIDTH, palette.predicted),
            );
        });
        ui.label("predicted now");
        swatch(ui, &|p, r| {
            p.rect_filled(r.shrink2(Vec2::new(0.0, 2.0)), 0.0, palette.band(0));
        });
        ui.label("±2σ");
        swatch(ui, &|p, r| {
            p.extend(egui::Shape::dotted_line(
                &[
                    egui::pos2(r.left(), y_mid(r)),
                    egui::pos2(r.right(), y_mid(r)),
                ],
                palette.forecast,
                4.0,
                1.5,
            ));
        });
        ui.label(format!("forecast (+{horizon_ms:.0} ms, with ±2σ)"));
        swatch(ui, &|p, r| {
            p.line_segment(
                [
                    egui::pos2(r.center().x, r.top()),
                    egui::pos2(r.center().x, r.bottom()),
                ],
                Stroke::new(1.0, palette.heel_strike),
            );
        });
        ui.label("heel strike");
        swatch(ui, &|p, r| {
            p.line_segment(
                [
                    egui::pos2(r.center().x, r.top()),
                    egui::pos2(r.center().x, r.bottom()),
                ],
                Stroke::new(2.0, palette.event),
            );
        });
        ui.label("marked event");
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

struct PlotOptions<'a> {
    history_secs: f64,
    paused: bool,
    reset: bool,
    /// Marked events (frame time, ms since the Unix epoch).
    events: &'a [f64],
    /// Whether the server has a model live (replayed frames may carry predictions without).
    model_live: bool,
}

/// One leg; returns the cursor readout when one of its force plots is hovered.
fn leg_ui(
    ui: &mut egui::Ui,
    leg: Leg,
    ring: &Ring<LegSample>,
    cache: &mut LiveCache,
    opts: &PlotOptions<'_>,
    targets: &mut Vec<(String, egui::Rect)>,
) -> Option<String> {
    let latest = ring.last();
    let predicted = latest.is_some_and(|s| s.leg.predicted_now.iter().any(Option::is_some));
    // About one point per 2 px of plot width: min-max decimation keeps the envelope.
    let max_points = (ui.available_width() as usize / 2).clamp(60, 600);
    let data = cache.leg(
        leg,
        ring,
        max_points,
        opts.history_secs,
        opts.model_live || predicted,
    );
    let quality = &data.quality;
    ui.horizontal(|ui| {
        ui.strong(if leg == Leg::Left {
            "Left leg"
        } else {
            "Right leg"
        });
        quality_badge_ui(ui, quality);
        if let Some(steps) = latest.and_then(|s| s.leg.prior_steps_learned) {
            ui.label(RichText::new(prior_adaptation_text(steps)).small())
                .on_hover_text(PRIOR_ADAPTATION_HOVER);
        }
    });
    quality_reason_ui(ui, quality);
    ui.horizontal(|ui| {
        phase_dial_ui(
            ui,
            latest.and_then(|s| s.leg.phase),
            data.dial_text.as_deref(),
            110.0,
        );
        let loads = latest.map_or([None; 4], |s| s.leg.force_counts);
        foot_ui(
            ui,
            leg,
            &loads,
            FOOT_FULL_SCALE_COUNTS,
            &data.cof_trail,
            Vec2::new(104.0, 130.0),
        );
        limit_cycle_ui(ui, leg, data);
    });
    let (plot_height, axis_height) = force_plot_heights(ui);
    let horizon_secs = latest.map_or(0.0, |s| s.horizon_ms / 1000.0);
    let now_x = data.now_x;
    let events: Vec<f64> = opts
        .events
        .iter()
        .map(|t| (t - data.origin_ms) / 1000.0)
        .filter(|x| *x >= now_x - opts.history_secs && *x <= now_x + 0.5)
        .collect();
    let mut hovered_x = None;
    for (sensor, name) in SENSOR_NAMES.iter().enumerate() {
        let marks = Marks {
            strikes: &data.strikes,
            events: &events,
        };
        let height = if sensor == 3 {
            plot_height + axis_height
        } else {
            plot_height
        };
        let shape = PlotShape {
            sensor,
            height,
            horizon_secs,
        };
        let (x, rect) = force_plot_ui(ui, leg, data, &shape, opts, &marks);
        targets.push((format!("plot {} {name}", leg.as_str()), rect));
        if x.is_some() {
            hovered_x = x;
        }
    }
    let readout = hovered_x.and_then(|x| readout_at(ring, x - now_x, &SENSOR_NAMES));
    match &readout {
        Some(text) => ui.small(text),
        None => ui.small("hover a plot for the values at the pointer"),
    };
    readout
}

/// What the leg header says while the server adapts the leg's weight prior
/// (`gaitcast serve --adapt`): how many completed steps it has learned from.
pub fn prior_adaptation_text(steps: u32) -> String {
    let unit = if steps == 1 { "step" } else { "steps" };
    format!("prior adapting: {steps} {unit} learned")
}

const PRIOR_ADAPTATION_HOVER: &str = "The server adapts this leg's weight prior to the person \
     after each completed step with the shoes on (gaitcast serve --adapt), so the predictions \
     differ from the stored model's. It starts again when another model goes live.";

/// Height of each of the four force plots and of the time axis under the last one, so that
/// the plots, the time-axis title and the readout line fill the column without running into
/// the status line at any window height.
fn force_plot_heights(ui: &egui::Ui) -> (f32, f32) {
    let gap = ui.spacing().item_spacing.y;
    let small_row = ui.text_style_height(&egui::TextStyle::Small) + gap;
    let axis_height = ui.text_style_height(&egui::TextStyle::Body) + 2.0;
    // Below the plots: the time-axis title and the readout; between the four plots: gaps.
    let reserved = 2.0 * small_row + 4.0 * gap + axis_height;
    let plot_height = ((ui.available_height() - reserved) / 4.0).max(MIN_FORCE_PLOT_HEIGHT);
    (plot_height, axis_height)
}

/// Smallest 1-2-5 x 10^k step at least `x`.
pub fn nice_step(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let power = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * power)
        .find(|s| *s >= x * (1.0 - 1e-9))
        .unwrap_or(10.0 * power)
}

/// The labelled grid step for a visible range `bounds`: the 1-2-5 step giving about `labels`
/// steps across it, made finer until at least two of its multiples lie in the range (so a
/// short plot never shows a lone "0").
pub fn labelled_step(bounds: (f64, f64), labels: f64) -> f64 {
    let (lo, hi) = if bounds.0 <= bounds.1 {
        bounds
    } else {
        (bounds.1, bounds.0)
    };
    let mut step = nice_step((hi - lo) / labels);
    for _ in 0..3 {
        let multiples = (hi / step).floor() - (lo / step).ceil() + 1.0;
        if multiples >= 2.0 {
            break;
        }
        step = nice_step(step * 0.4);
    }
    step
}

/// Grid marks with about `labels` labelled steps across the visible range, so a small plot
/// still shows several tick values (egui_plot's default power-of-ten grid can leave only 0).
fn spacer(labels: f64) -> impl Fn(GridInput) -> Vec<GridMark> {
    uniform_grid_spacer(move |input: GridInput| {
        let step = labelled_step(input.bounds, labels);
        [step / 5.0, step, step * 5.0]
    })
}

fn limit_cycle_ui(ui: &mut egui::Ui, leg: Leg, data: &LegPlotData) {
    let points = &data.trail;
    let plot = Plot::new(("limit_cycle", leg.as_str()))
        .height(140.0)
        .width(ui.available_width().max(120.0))
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .x_axis_label("tibia angle (deg)")
        .y_axis_label("ang. velocity (deg/s)")
        .x_grid_spacer(spacer(4.0))
        .y_grid_spacer(spacer(3.0))
        .show_grid(false)
        .show_background(false);
    // Points without a phase: the theme's strong text colour (white would vanish on white).
    let neutral = ui.visuals().strong_text_color();
    let dark = ui.visuals().dark_mode;
    let background = PlotBackground::reserve(ui);
    let response = plot.show(ui, |plot_ui| {
        if let Some(c) = data.center {
            for (phase, marker) in &data.markers {
                let tip = [
                    c[0] + (marker[0] - c[0]) * 1.25,
                    c[1] + (marker[1] - c[1]) * 1.25,
                ];
                let color = colors::phase_color(*phase, dark).gamma_multiply(0.6);
                plot_ui.line(
                    Line::new("phase lines", vec![c, tip])
                        .color(color)
                        .width(1.0),
                );
                let label = Text::new(
                    "phase labels",
                    PlotPoint::new(tip[0], tip[1]),
                    phase_label(*phase),
                );
                plot_ui.text(label.color(color));
            }
        }
        trail_lines(plot_ui, points, neutral, dark);
        if let Some((current, phase)) = points.last() {
            let color = phase.map_or(neutral, |p| colors::phase_color(p, dark));
            plot_ui.points(
                Points::new("now", vec![*current])
                    .radius(5.0)
                    .color(color)
                    .filled(true),
            );
        }
    });
    background.paint(ui, *response.transform.frame());
}

/// An iso-phase line's label ("0.3"), without formatting a string per frame.
fn phase_label(phase: f64) -> &'static str {
    const LABELS: [&str; 10] = [
        "0.0", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9",
    ];
    LABELS[((phase.rem_euclid(1.0) * 10.0).round() as usize) % 10]
}

/// The trail in chunks that fade with age, each coloured by its phase.
/// `neutral`: the colour of points without a phase; `dark`: the theme ([`colors::phase_color`]).
fn trail_lines(
    plot_ui: &mut egui_plot::PlotUi<'_>,
    points: &[([f64; 2], Option<f64>)],
    neutral: Color32,
    dark: bool,
) {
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
        let base = phase.map_or(neutral, |p| colors::phase_color(p, dark));
        let alpha = 0.15 + 0.85 * (k as f32 + 1.0) / n_chunks as f32;
        let line: Vec<[f64; 2]> = chunk.iter().map(|(p, _)| *p).collect();
        plot_ui.line(
            Line::new("trail", line)
                .color(base.gamma_multiply(alpha))
                .width(1.5),
        );
    }
}

/// Vertical markers on the force plots (x in s since the leg's origin).
struct Marks<'a> {
    strikes: &'a [f64],
    events: &'a [f64],
}

/// Which force plot, and its size.
struct PlotShape {
    /// Index into [`SENSOR_NAMES`].
    sensor: usize,
    /// Height (points), including the time axis under the last plot.
    height: f32,
    /// Forecast horizon (s), kept in view.
    horizon_secs: f64,
}

/// One force plot; returns the pointer's x (s since the leg's origin) while hovered, and the
/// plot's screen rectangle.
fn force_plot_ui(
    ui: &mut egui::Ui,
    leg: Leg,
    data: &LegPlotData,
    shape: &PlotShape,
    opts: &PlotOptions<'_>,
    marks: &Marks<'_>,
) -> (Option<f64>, egui::Rect) {
    let PlotShape {
        sensor,
        height,
        horizon_secs,
    } = *shape;
    let series: &SensorPlot = &data.sensors[sensor];
    let now_x = data.now_x;
    let palette = SeriesColors::for_visuals(ui.visuals());
    let color = palette.measured[sensor];
    let band = palette.band(sensor);
    let forecast_band = palette.forecast_band();
    let interactive = opts.paused;
    let mut plot = Plot::new(("force", leg.as_str(), sensor))
        .height(height)
        .allow_drag(interactive)
        .allow_zoom(interactive)
        .allow_scroll(interactive)
        .allow_boxed_zoom(interactive)
        .allow_double_click_reset(interactive)
        .include_x(now_x - opts.history_secs)
        .include_x(now_x + horizon_secs.max(0.2))
        .include_y(0.0)
        // The unit on the axis, the name inside the plot: a rotated "outer met. (counts)" is
        // taller than a force plot of a small window.
        .y_axis_label("counts")
        .x_axis_formatter(move |mark, _| format!("{:.1} s", relative_secs(mark.value, now_x)))
        .x_grid_spacer(grid_from_now(now_x))
        .show_axes([sensor == 3, true])
        .y_grid_spacer(spacer(2.5))
        .show_x(false)
        .show_y(false)
        .show_background(false)
        .link_axis(egui::Id::unique(("force_x", leg.as_str())), [true, false])
        .link_cursor(
            egui::Id::unique(("force_cursor", leg.as_str())),
            [true, false],
        );
    if opts.reset || !interactive {
        plot = plot.reset();
    }
    let background = PlotBackground::reserve(ui);
    let response = plot.show(ui, |plot_ui| {
        plot_ui.add(BandMesh::new(
            "±2σ",
            vec![
                (&series.predicted_band, data.band_step_secs, band),
                // the forecast's few samples all drawn
                (&series.ahead_band, 0.0, forecast_band),
            ],
            series.band_bounds,
        ));
        for x in marks.strikes {
            plot_ui.vline(
                VLine::new("heel strike", *x)
                    .color(palette.heel_strike)
                    .width(1.0),
            );
        }
        for x in marks.events {
            plot_ui.vline(
                VLine::new("marked event", *x)
                    .color(palette.event)
                    .width(2.0),
            );
        }
        plot_ui.add(DenseLine::new(
            "measured",
            series.measured.points(),
            color,
            2.0,
        ));
        plot_ui.add(DenseLine::new(
            "predicted",
            series.predicted.points(),
            palette.predicted,
            PREDICTED_WIDTH,
        ));
        plot_ui.line(
            Line::new("forecast", &series.ahead[..])
                .color(palette.forecast)
                .width(2.0)
                .style(LineStyle::dotted_dense()),
        );
        plot_ui.vline(VLine::new("now", now_x).color(palette.now).width(1.0));
        plot_ui.pointer_coordinate().map(|p| p.x)
    });
    background.paint(ui, *response.transform.frame());
    let hovered = response.response.hovered();
    name_tag(ui, response.transform.frame(), SENSOR_NAMES[sensor], color);
    if sensor == 3 {
        ui.label(RichText::new("time relative to now (s)").small().weak());
    }
    (response.inner.filter(|_| hovered), response.response.rect)
}

/// `x` (s since the origin) in s relative to `now_x`, without a "-0.0".
fn relative_secs(x: f64, now_x: f64) -> f64 {
    let secs = x - now_x;
    if secs.abs() < 1e-6 {
        0.0
    } else {
        secs
    }
}

/// The time axis's grid, counted from now (marks at now - 1 s, now - 2 s, ...), so its labels
/// stay put while the data scrolls under them.
fn grid_from_now(now_x: f64) -> impl Fn(GridInput) -> Vec<GridMark> {
    let relative = log_grid_spacer(10);
    move |input: GridInput| {
        let shifted = GridInput {
            bounds: (input.bounds.0 - now_x, input.bounds.1 - now_x),
            base_step_size: input.base_step_size,
        };
        relative(shifted)
            .into_iter()
            .map(|m| GridMark {
                value: m.value + now_x,
                step_size: m.step_size,
            })
            .collect()
    }
}

/// A force plot's name in its top-left corner, on a dim backing so the data stays legible.
fn name_tag(ui: &egui::Ui, frame: &egui::Rect, name: &str, color: Color32) {
    let painter = ui.painter_at(*frame);
    let font = egui::TextStyle::Small.resolve(ui.style());
    let galley = painter.layout_no_wrap(name.to_string(), font, color);
    let pos = frame.left_top() + Vec2::new(4.0, 2.0);
    let backing = egui::Rect::from_min_size(pos, galley.size()).expand(2.0);
    painter.rect_filled(
        backing,
        2.0,
        ui.visuals().extreme_bg_color.gamma_multiply(0.8),
    );
    painter.galley(pos, galley, color);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps() {
        assert_eq!(nice_step(0.7), 1.0);
        assert_eq!(nice_step(130.0), 200.0);
        assert_eq!(nice_step(200.0), 200.0);
        assert_eq!(nice_step(260.0), 500.0);
        assert_eq!(nice_step(6.0), 10.0);
        assert_eq!(nice_step(f64::NAN), 1.0);
    }

    #[test]
    fn labelled_steps_leave_at_least_two_ticks() {
        // About 2.5 labels over -1500..1500 is a step of 2000: only 0 inside; 1000 gives three.
        assert_eq!(labelled_step((-1500.0, 1500.0), 2.5), 1000.0);
        assert_eq!(labelled_step((1500.0, -1500.0), 2.5), 1000.0);
        assert_eq!(labelled_step((0.0, 2400.0), 2.5), 1000.0);
        assert_eq!(labelled_step((-50.0, 2500.0), 2.5), 2000.0);
        assert_eq!(labelled_step((-120.0, 130.0), 2.5), 100.0);
        assert!(labelled_step((0.0, 0.0), 2.5) > 0.0);
    }
}
