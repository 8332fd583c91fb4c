//! Fitting view (thesis 3.3): each IMU's live frontal-plane tilt against a tolerance band,
//! the mounting steps (measured distance above the ankle; stand still; align), comparison
//! with the subject's saved reference mount with a warning when the sensor has shifted or
//! slipped, a button that saves the reference, and one that clears it.
//!
//! Saving is guarded like on the server ([`gaitcast_wire::guards`]): the button is enabled
//! only while the shank stands still, unless the user ticks the logged override.

use egui::{Color32, RichText, Sense, Stroke, Vec2};
use egui_plot::{HLine, Line, Plot};
use gaitcast_wire::Leg;

use crate::api::ApiCall;
use crate::app::ViewCtx;
use crate::calibration::leg_index;
use crate::live_state::LegSample;
use crate::ring::Ring;
use crate::widgets::colors;
use gaitcast_wire::MountReference;

/// Window over which stillness and the mean tilt are judged (s), as on the server.
pub const STILL_WINDOW_SECS: f64 = gaitcast_wire::guards::STILL_WINDOW_SECS;
/// Stillness threshold on the sagittal angular velocity (deg/s), as on the server.
pub const STILL_MAX_VEL_DPS: f64 = gaitcast_wire::guards::STILL_MAX_VEL_DPS;
/// A measured distance that differs from the reference by more than this is a different
/// mount position (cm).
pub const DISTANCE_TOLERANCE_CM: f64 = 1.0;
/// Range of the tilt gauge (deg either side of zero).
const GAUGE_RANGE_DEG: f64 = 15.0;
/// Seconds of tilt history plotted.
const TILT_HISTORY_SECS: f64 = 10.0;

/// Inputs and feedback of the fitting view.
#[derive(Debug, Clone)]
pub struct FittingState {
    pub subject: String,
    /// Measured distance from the ankle (lateral malleolus) to the bottom of the sensor
    /// shell (cm), per leg; 0 = not entered.
    pub distance_above_ankle_cm: [f64; 2],
    /// Allowed frontal tilt either side of the target (deg).
    pub tolerance_deg: f64,
    /// Outcome of the last "save reference" / "clear" per leg.
    pub result: [Option<Result<String, String>>; 2],
    /// Per leg: save even though the shank is not still (the server logs the override).
    pub override_still: [bool; 2],
}

impl Default for FittingState {
    fn default() -> Self {
        Self {
            subject: String::new(),
            distance_above_ankle_cm: [0.0; 2],
            tolerance_deg: 3.0,
            result: [None, None],
            override_still: [false; 2],
        }
    }
}

impl FittingState {
    pub fn set_result(&mut self, leg: Leg, result: Result<String, String>) {
        self.result[leg_index(leg)] = Some(result);
    }
}

/// Mean frontal tilt (deg) over the last `window_secs`; `None` without data.
pub fn mean_tilt_deg(ring: &Ring<LegSample>, window_secs: f64) -> Option<f64> {
    let values: Vec<f64> = recent(ring, window_secs)
        .filter_map(|s| s.leg.tilt_frontal_deg)
        .collect();
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Whether the shank is still over the last [`STILL_WINDOW_SECS`] (the server's rule,
/// [`gaitcast_wire::guards::is_still`]). `None` without enough velocity data.
pub fn is_still(ring: &Ring<LegSample>) -> Option<bool> {
    gaitcast_wire::guards::is_still(
        recent(ring, STILL_WINDOW_SECS).filter_map(|s| s.leg.tibia_vel_dps),
    )
}

pub(crate) fn recent(ring: &Ring<LegSample>, window_secs: f64) -> impl Iterator<Item = &LegSample> {
    let since_ms = ring
        .last()
        .map_or(f64::INFINITY, |s| s.t_ms - window_secs * 1000.0);
    ring.iter().filter(move |s| s.t_ms >= since_ms)
}

/// Comparison of the current mount with the saved reference.
#[derive(Debug, Clone, PartialEq)]
pub struct MountCheck {
    /// Current tilt minus reference tilt (deg), when both are known.
    pub tilt_shift_deg: Option<f64>,
    /// Entered distance minus reference distance (cm), when both are known.
    pub distance_diff_cm: Option<f64>,
    /// True when the sensor has shifted or slipped beyond tolerance.
    pub shifted: bool,
}

/// Compares the live `tilt_deg` and the entered `distance_cm` (0 = not entered) with
/// `reference` (thesis 3.3: one measured distance places the shell, the frontal-plane
/// alignment is checked by tilt).
pub fn check_mount(
    tilt_deg: Option<f64>,
    distance_cm: f64,
    reference: &MountReference,
    tolerance_deg: f64,
) -> MountCheck {
    let tilt_shift_deg = tilt_deg.map(|now| now - reference.tilt_reference_deg);
    let distance_diff_cm = (distance_cm > 0.0)
        .then_some(distance_cm)
        .zip(reference.distance_above_ankle_cm)
        .map(|(now, then)| now - then);
    let shifted = tilt_shift_deg.is_some_and(|d| d.abs() > tolerance_deg)
        || distance_diff_cm.is_some_and(|d| d.abs() > DISTANCE_TOLERANCE_CM);
    MountCheck {
        tilt_shift_deg,
        distance_diff_cm,
        shifted,
    }
}

pub fn fitting_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, state: &mut FittingState) {
    ui.horizontal(|ui| {
        let label = ui.label("Subject");
        let edit = ui
            .add(
                egui::TextEdit::singleline(&mut state.subject)
                    .hint_text("subject id")
                    .desired_width(120.0),
            )
            .labelled_by(label.id);
        let edit = ctx.actions.target("Subject", edit);
        let load = ui.add_enabled(
            !state.subject.trim().is_empty(),
            egui::Button::new("Load saved reference"),
        );
        if edit.lost_focus() || load.clicked() {
            let subject = state.subject.trim();
            ctx.actions.calls.push(ApiCall::Calibration(
                (!subject.is_empty()).then(|| subject.to_string()),
            ));
        }
        ui.add(
            egui::Slider::new(&mut state.tolerance_deg, 1.0..=10.0).text("tilt tolerance (deg)"),
        );
    });
    ui.label("Mount each IMU the measured distance above the ankle, have the subject stand still in a normal stance, and align the sensor with the frontal plane by eye (thesis 3.3).");
    super::emulator_switch_ui(ui, ctx, "emulator: sensor slip", |f| &mut f.slip);
    ui.separator();
    ui.columns(2, |columns| {
        for (column, leg) in columns.iter_mut().zip(Leg::BOTH) {
            imu_ui(column, leg, ctx, state);
        }
    });
}

fn imu_ui(ui: &mut egui::Ui, leg: Leg, ctx: &mut ViewCtx<'_>, state: &mut FittingState) {
    let i = leg_index(leg);
    let ring = ctx.live.leg(leg);
    let tilt = mean_tilt_deg(ring, STILL_WINDOW_SECS);
    let still = is_still(ring);
    let aligned = tilt.map(|t| t.abs() <= state.tolerance_deg);
    ui.heading(format!(
        "{} IMU",
        if leg == Leg::Left { "Left" } else { "Right" }
    ));
    let tilt_text = tilt.map_or("tilt –".to_string(), |t| format!("frontal tilt {t:+.1}°"));
    let tilt_color = match aligned {
        Some(true) => colors::OK,
        Some(false) => colors::ALARM,
        None => colors::UNKNOWN,
    };
    ui.label(RichText::new(tilt_text).size(20.0).color(tilt_color));
    tilt_gauge_ui(ui, tilt, state.tolerance_deg);
    tilt_history_ui(ui, leg, ring, state.tolerance_deg);

    ui.label(RichText::new("Mounting steps").strong());
    ui.horizontal(|ui| {
        ui.label(step_mark(Some(state.distance_above_ankle_cm[i] > 0.0)));
        let label = ui.label("1. distance above ankle (cm)");
        let drag = ui
            .add(
                egui::DragValue::new(&mut state.distance_above_ankle_cm[i])
                    .range(0.0..=40.0)
                    .speed(0.1),
            )
            .labelled_by(label.id);
        ctx.actions
            .target(&format!("distance {}", leg.as_str()), drag);
    });
    ui.horizontal(|ui| {
        ui.label(step_mark(still));
        ui.label(format!(
            "2. stand still (|ω| ≤ {STILL_MAX_VEL_DPS:.0}°/s for {STILL_WINDOW_SECS:.0} s)"
        ));
    });
    ui.horizontal(|ui| {
        ui.label(step_mark(aligned));
        ui.label(format!(
            "3. align with the frontal plane (±{:.1}°)",
            state.tolerance_deg
        ));
    });

    reference_ui(ui, leg, ctx, state, tilt);
    save_ui(ui, leg, ctx, state, still);
    // Last in the column and one line high, so a new verdict never moves the buttons above.
    axes_ui(ui, ctx.calibration.imu_axes(leg));
}

/// The server's check of the IMU's axes against the lab mounting convention (upside down,
/// turned, facing backwards), from the data: one line (the verdict and the first clause of
/// the server's message), the whole message on hover.
fn axes_ui(ui: &mut egui::Ui, check: Option<&gaitcast_wire::ImuAxesCheck>) {
    let (text, full, color) = match check {
        None => (
            "IMU axes: not checked yet".to_string(),
            "the server checks the IMU's axes against the lab convention on 8 s of its data"
                .to_string(),
            colors::UNKNOWN,
        ),
        Some(c) => {
            let head = c.message.split(';').next().unwrap_or_default();
            if c.matches_lab {
                (format!("IMU axes: {head}"), c.message.clone(), colors::OK)
            } else {
                (
                    format!("IMU AXES WRONG: {head}"),
                    c.message.clone(),
                    colors::ALARM,
                )
            }
        }
    };
    ui.add(egui::Label::new(RichText::new(text).color(color)).truncate())
        .on_hover_text(full);
}

/// The save button with its guard, the logged override, the clear button and the outcome.
fn save_ui(
    ui: &mut egui::Ui,
    leg: Leg,
    ctx: &mut ViewCtx<'_>,
    state: &mut FittingState,
    still: Option<bool>,
) {
    let i = leg_index(leg);
    let subject = state.subject.trim().to_string();
    let mut missing = Vec::new();
    if subject.is_empty() {
        missing.push("enter the subject".to_string());
    }
    if state.distance_above_ankle_cm[i] <= 0.0 {
        missing.push("enter the measured distance".to_string());
    }
    let still_ok = still == Some(true);
    if !still_ok && !state.override_still[i] {
        missing.push(format!(
            "have the subject stand still ({STILL_WINDOW_SECS:.0} s within ±{STILL_MAX_VEL_DPS:.0}°/s)"
        ));
    }
    if !ctx.connected {
        missing.push("wait for the server connection".to_string());
    }
    let can_save = missing.is_empty();
    ui.horizontal(|ui| {
        let name = format!("Save {} reference", leg.as_str());
        let button = ui.add_enabled(can_save, egui::Button::new(&name));
        if ctx.actions.target(&name, button).clicked() {
            ctx.actions.calls.push(ApiCall::Mount {
                leg,
                distance_above_ankle_cm: state.distance_above_ankle_cm[i],
                subject: subject.clone(),
                override_guard: !still_ok,
            });
        }
        let has_mount = ctx.calibration.mount_reference(leg).is_some();
        let name = format!("Clear {} mount", leg.as_str());
        let clear = ui.add_enabled(has_mount && ctx.connected, egui::Button::new(&name));
        let clear = ctx.actions.target(&name, clear).on_hover_text(
            "forget this leg's mount reference (and the subject's saved one): the live angle is no longer offset",
        );
        if clear.clicked() {
            ctx.actions.calls.push(ApiCall::ClearMount {
                leg,
                subject: (!subject.is_empty()).then(|| subject.clone()),
            });
        }
    });
    if !still_ok {
        let name = format!("save {} although not still (logged)", leg.as_str());
        let check = ui.checkbox(&mut state.override_still[i], &name);
        ctx.actions.target(&name, check);
    }
    if !can_save {
        ui.small(format!("to save: {}", missing.join("; ")));
    }
    if let Some(o) = ctx.calibration.mount_override(leg) {
        ui.colored_label(
            colors::WARN,
            format!("this reference was saved by override ({})", o.condition),
        );
    }
    match &state.result[i] {
        Some(Ok(message)) => ui.colored_label(colors::OK, message),
        Some(Err(message)) => ui.colored_label(colors::ALARM, format!("not saved: {message}")),
        None => ui.label(""),
    };
}

fn reference_ui(
    ui: &mut egui::Ui,
    leg: Leg,
    ctx: &ViewCtx<'_>,
    state: &FittingState,
    tilt: Option<f64>,
) {
    let i = leg_index(leg);
    let Some((reference, subject)) = ctx.calibration.mount_reference(leg) else {
        ui.label("No saved reference mount for this leg yet.");
        return;
    };
    let who = subject.map_or("this session".to_string(), |s| format!("{s}, saved"));
    let distance = reference
        .distance_above_ankle_cm
        .map_or("–".into(), |d| format!("{d:.1} cm"));
    ui.label(format!(
        "Reference ({who}): {distance} above ankle, tilt {:+.1}°",
        reference.tilt_reference_deg
    ));
    if subject.is_some_and(|s| !state.subject.trim().is_empty() && s != state.subject.trim()) {
        ui.colored_label(colors::WARN, "reference belongs to another subject");
    }
    let check = check_mount(
        tilt,
        state.distance_above_ankle_cm[i],
        reference,
        state.tolerance_deg,
    );
    if check.shifted {
        let mut words = Vec::new();
        if let Some(d) = check
            .tilt_shift_deg
            .filter(|d| d.abs() > state.tolerance_deg)
        {
            words.push(format!(
                "tilt differs by {d:+.1}° (tolerance ±{:.1}°)",
                state.tolerance_deg
            ));
        }
        if let Some(d) = check
            .distance_diff_cm
            .filter(|d| d.abs() > DISTANCE_TOLERANCE_CM)
        {
            words.push(format!("distance differs by {d:+.1} cm"));
        }
        let text = format!(
            "! SENSOR SHIFTED OR SLIPPED: {}. Re-mount it.",
            words.join(", ")
        );
        ui.label(
            RichText::new(text)
                .color(Color32::WHITE)
                .background_color(colors::ALARM)
                .strong(),
        );
    } else if check.tilt_shift_deg.is_some() {
        ui.colored_label(colors::OK, "matches the reference mount");
    }
}

fn step_mark(done: Option<bool>) -> RichText {
    match done {
        Some(true) => RichText::new("OK").color(colors::OK),
        Some(false) => RichText::new("NO").color(colors::ALARM),
        None => RichText::new("?").color(colors::UNKNOWN),
    }
}

/// A horizontal gauge from -15° to +15° with the tolerance band and the current tilt.
fn tilt_gauge_ui(ui: &mut egui::Ui, tilt: Option<f64>, tolerance_deg: f64) {
    let width = ui.available_width().min(360.0);
    let (rect, _) = ui.allocate_exact_size(Vec2::new(width, 22.0), Sense::hover());
    let painter = ui.painter_at(rect);
    let x_of = |deg: f64| {
        let f = ((deg + GAUGE_RANGE_DEG) / (2.0 * GAUGE_RANGE_DEG)).clamp(0.0, 1.0) as f32;
        rect.left() + f * rect.width()
    };
    painter.rect_filled(rect, 3.0, ui.visuals().extreme_bg_color);
    let band =
        egui::Rect::from_x_y_ranges(x_of(-tolerance_deg)..=x_of(tolerance_deg), rect.y_range());
    painter.rect_filled(band, 0.0, colors::OK.gamma_multiply(0.35));
    painter.line_segment(
        [
            egui::pos2(x_of(0.0), rect.top()),
            egui::pos2(x_of(0.0), rect.bottom()),
        ],
        Stroke::new(1.0, Color32::GRAY),
    );
    if let Some(t) = tilt {
        let x = x_of(t);
        let color = if t.abs() <= tolerance_deg {
            colors::OK
        } else {
            colors::ALARM
        };
        painter.line_segment(
            [egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())],
            Stroke::new(4.0, color),
        );
    }
}

fn tilt_history_ui(ui: &mut egui::Ui, leg: Leg, ring: &Ring<LegSample>, tolerance_deg: f64) {
    let newest = ring.last().map_or(0.0, |s| s.t_ms);
    let points: Vec<[f64; 2]> = ring
        .iter()
        .filter(|s| newest - s.t_ms <= TILT_HISTORY_SECS * 1000.0)
        .map(|s| {
            [
                (s.t_ms - newest) / 1000.0,
                s.leg.tilt_frontal_deg.unwrap_or(f64::NAN),
            ]
        })
        .collect();
    let plot = Plot::new(("tilt_history", leg.as_str()))
        .height(110.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .include_x(-TILT_HISTORY_SECS)
        .include_x(0.0)
        .include_y(-tolerance_deg * 2.0)
        .include_y(tolerance_deg * 2.0)
        .y_axis_label("tilt (deg)");
    let sensor_color = colors::sensor(ui.visuals(), 0);
    plot.show(ui, |plot_ui| {
        plot_ui.hline(HLine::new("+tol", tolerance_deg).color(colors::OK));
        plot_ui.hline(HLine::new("-tol", -tolerance_deg).color(colors::OK));
        plot_ui.line(
            Line::new("tilt", crate::ring::decimate_min_max(&points, 400))
                .color(sensor_color)
                .width(1.5),
        );
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitcast_wire::LegFrame;

    fn ring_with(tilt: f64, vel: f64) -> Ring<LegSample> {
        let mut ring = Ring::with_capacity(500);
        for i in 0..200 {
            let leg = LegFrame {
                tilt_frontal_deg: Some(tilt),
                tibia_vel_dps: Some(vel),
                ..Default::default()
            };
            ring.push(LegSample {
                seq: i,
                t_ms: i as f64 * 10.0,
                leg,
                horizon_ms: 0.0,
            });
        }
        ring
    }

    #[test]
    fn stillness_and_tilt() {
        assert_eq!(is_still(&ring_with(1.0, 2.0)), Some(true));
        assert_eq!(is_still(&ring_with(1.0, 50.0)), Some(false));
        assert_eq!(is_still(&Ring::with_capacity(3)), None);
        assert_eq!(mean_tilt_deg(&ring_with(2.5, 0.0), 1.0), Some(2.5));
        assert_eq!(mean_tilt_deg(&Ring::with_capacity(3), 1.0), None);
    }

    #[test]
    fn slip_is_detected_against_reference() {
        let reference = MountReference {
            angle_offset_deg: 0.0,
            tilt_reference_deg: 1.0,
            distance_above_ankle_cm: Some(10.0),
            taken_ms: 0.0,
        };
        assert!(!check_mount(Some(2.0), 10.5, &reference, 3.0).shifted);
        let tilted = check_mount(Some(6.0), 10.0, &reference, 3.0);
        assert!(tilted.shifted);
        assert_eq!(tilted.tilt_shift_deg, Some(5.0));
        assert!(
            check_mount(Some(1.0), 13.0, &reference, 3.0).shifted,
            "moved 3 cm"
        );
        assert!(
            !check_mount(Some(1.0), 0.0, &reference, 3.0).shifted,
            "distance not entered"
        );
    }
}
