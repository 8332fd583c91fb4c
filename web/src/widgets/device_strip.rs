//! The device strip: one badge per device with state, rate, drops and last seen; red when a
//! device stalls or disconnects.

use egui::{Color32, RichText};
use gaitcast_wire::DeviceRole;

use crate::live_state::{DeviceStatus, LiveState};
use crate::widgets::colors;

/// Badge colour of a status.
pub fn status_color(status: DeviceStatus) -> Color32 {
    match status {
        DeviceStatus::Ok => colors::OK,
        DeviceStatus::Connecting => colors::WARN,
        DeviceStatus::Alarm => colors::ALARM,
        DeviceStatus::Unknown => colors::UNKNOWN,
    }
}

/// The text of one badge, e.g. `left_imu: streaming 100 Hz, drops 0, 12 ms ago`.
pub fn badge_text(live: &LiveState, role: DeviceRole, now_ms: f64) -> String {
    badge_words(live, role, now_ms, false)
}

/// The short text of one badge for narrow windows, e.g. `left_imu: 100 Hz, 0 drops, 12 ms`:
/// the state is left out only while the device streams normally (the green badge says it).
pub fn compact_badge_text(live: &LiveState, role: DeviceRole, now_ms: f64) -> String {
    badge_words(live, role, now_ms, true)
}

fn badge_words(live: &LiveState, role: DeviceRole, now_ms: f64, compact: bool) -> String {
    let status = live.device_status(role, now_ms);
    let Some(device) = live.devices.iter().find(|d| d.role == role) else {
        return format!("{}: no data", role.as_str());
    };
    if status == DeviceStatus::Unknown {
        return format!("{}: health stale", role.as_str());
    }
    let state = match status {
        DeviceStatus::Alarm if device.state == gaitcast_wire::LinkState::Streaming => {
            "STALLED".to_string()
        }
        DeviceStatus::Alarm => format!("{:?}", device.state).to_uppercase(),
        _ => format!("{:?}", device.state).to_lowercase(),
    };
    let drops = device.crc_errors + device.framing_errors + device.seq_gaps;
    if compact {
        let state =
            if status == DeviceStatus::Ok && device.state == gaitcast_wire::LinkState::Streaming {
                String::new()
            } else {
                format!("{state} ")
            };
        let seen = device
            .last_seen_ms_ago
            .map_or("never seen".to_string(), |ms| format!("{ms:.0} ms"));
        return format!(
            "{}: {state}{:.0} Hz, {drops} drops, {seen}",
            role.as_str(),
            device.rate_hz
        );
    }
    let seen = device
        .last_seen_ms_ago
        .map_or("never seen".to_string(), |ms| format!("{ms:.0} ms ago"));
    format!(
        "{}: {state} {:.0} Hz, drops {drops}, {seen}",
        role.as_str(),
        device.rate_hz
    )
}

/// Draws the strip (wrapping on narrow windows). While a session is replayed the plots show
/// recorded data, so the strip says so instead of showing the live devices.
pub fn device_strip_ui(
    ui: &mut egui::Ui,
    live: &LiveState,
    now_ms: f64,
    connected: bool,
    replaying: Option<&str>,
) {
    if let Some(session) = replaying {
        ui.horizontal_wrapped(|ui| {
            let text = RichText::new(format!(
                "REPLAY of {session}: recorded data, the live devices are not shown"
            ))
            .color(Color32::WHITE);
            egui::Frame::new()
                .fill(colors::REPLAY)
                .corner_radius(4.0)
                .inner_margin(egui::Margin::symmetric(6, 2))
                .show(ui, |ui| ui.label(text));
        });
        return;
    }
    let margin = egui::Margin::symmetric(6, 2);
    let texts: Vec<String> = DeviceRole::ALL
        .iter()
        .map(|role| badge_text(live, *role, now_ms))
        .collect();
    // One row at every window width: the short texts when the full ones do not fit.
    let compact = strip_width(ui, &texts, margin) > ui.available_width();
    ui.horizontal_wrapped(|ui| {
        for (role, full) in DeviceRole::ALL.into_iter().zip(texts) {
            let status = if connected {
                live.device_status(role, now_ms)
            } else {
                DeviceStatus::Unknown
            };
            let color = status_color(status);
            let shown = if compact {
                compact_badge_text(live, role, now_ms)
            } else {
                full.clone()
            };
            let text = RichText::new(shown).color(Color32::WHITE);
            let badge = egui::Frame::new()
                .fill(color.gamma_multiply(0.85))
                .corner_radius(4.0)
                .inner_margin(margin);
            // A badge never wraps inside itself: if the row is full the whole badge moves on.
            let mut response = badge
                .show(ui, |ui| {
                    ui.add(egui::Label::new(text).wrap_mode(egui::TextWrapMode::Extend))
                })
                .response;
            if compact {
                response = response.on_hover_text(full);
            }
            if let Some(error) = live
                .devices
                .iter()
                .find(|d| d.role == role)
                .and_then(|d| d.last_error.as_ref())
            {
                response.on_hover_text(error);
            }
        }
    });
}

/// Width of the strip with these badge texts on one row (points).
fn strip_width(ui: &egui::Ui, texts: &[String], margin: egui::Margin) -> f32 {
    let font = egui::TextStyle::Body.resolve(ui.style());
    let spacing = ui.spacing().item_spacing.x;
    texts
        .iter()
        .map(|t| {
            let galley = ui
                .painter()
                .layout_no_wrap(t.clone(), font.clone(), Color32::WHITE);
            galley.size().x + margin.sum().x + spacing
        })
        .sum()
}
