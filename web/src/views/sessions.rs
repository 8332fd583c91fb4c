//! Sessions view: start/stop a labelled recording, the session list with duration, status
//! (interrupted ones marked) and notes, downloads (CSV, MCAP, zip), replay into the live
//! views, and delete with confirmation.
//!
//! Labels do not carry over silently: after a recording stops, the form keeps its labels but
//! the next recording starts only once the user keeps them or resets them.

use egui::RichText;
use gaitcast_wire::{SessionLabels, SessionSummary};

use crate::api::{download_path, ApiCall, DownloadFormat};
use crate::app::ViewCtx;
use crate::widgets::colors;

/// Conditions offered in the form (free text is allowed too).
pub const CONDITIONS: [&str; 4] = ["level", "incline", "decline", "stairs"];

/// The label form, the list and a pending delete confirmation.
#[derive(Debug, Clone, Default)]
pub struct SessionsState {
    pub labels: SessionLabels,
    pub speed_given: bool,
    pub grade_given: bool,
    pub list: Vec<SessionSummary>,
    /// Session id awaiting "really delete?".
    pub confirm_delete: Option<String>,
    /// The session whose labels are still in the form, until the user keeps or resets them.
    pub labels_from: Option<String>,
}

impl SessionsState {
    /// Clears the per-session labels (condition, speed, grade, notes); the subject stays.
    pub fn reset_labels(&mut self) {
        let subject = std::mem::take(&mut self.labels.subject);
        self.labels = SessionLabels {
            subject,
            ..Default::default()
        };
        self.speed_given = false;
        self.grade_given = false;
        self.labels_from = None;
    }
}

/// How the list shows a status.
pub fn status_text(status: &str) -> RichText {
    match status {
        "interrupted" => RichText::new("! interrupted").color(colors::WARN).strong(),
        "recording" => RichText::new("• recording").color(colors::ALARM),
        "complete" => RichText::new("complete").color(colors::OK),
        other => RichText::new(other.to_string()),
    }
}

/// The first line of `notes`, cut to 40 characters (with an ellipsis when cut).
pub fn notes_preview(notes: &str) -> String {
    const MAX_CHARS: usize = 40;
    let first = notes.lines().next().unwrap_or("");
    let cut = first.chars().count() > MAX_CHARS || notes.lines().nth(1).is_some();
    let mut text: String = first.chars().take(MAX_CHARS).collect();
    if cut {
        text.push('…');
    }
    text
}

/// `m:ss` of a duration in seconds.
pub fn format_duration(duration_secs: f64) -> String {
    let total = duration_secs.max(0.0).round() as u64;
    format!("{}:{:02}", total / 60, total % 60)
}

pub fn sessions_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, state: &mut SessionsState) {
    record_form_ui(ui, ctx, state);
    ui.separator();
    ui.horizontal(|ui| {
        ui.heading("Sessions");
        if ui.button("Refresh").clicked() {
            ctx.actions.calls.push(ApiCall::ListSessions);
        }
    });
    session_list_ui(ui, ctx, state);
    confirm_delete_ui(ui, ctx, state);
}

fn record_form_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, state: &mut SessionsState) {
    let labels = &mut state.labels;
    egui::Grid::new("record_form")
        .num_columns(2)
        .spacing([12.0, 6.0])
        .show(ui, |ui| {
            let label = ui.label("Subject");
            ui.add(egui::TextEdit::singleline(&mut labels.subject).hint_text("subject id"))
                .labelled_by(label.id);
            ui.end_row();
            let label = ui.label("Condition");
            ui.horizontal(|ui| {
                for condition in CONDITIONS {
                    ui.selectable_value(&mut labels.condition, condition.to_string(), condition);
                }
                ui.add(egui::TextEdit::singleline(&mut labels.condition).desired_width(100.0))
                    .labelled_by(label.id);
            });
            ui.end_row();
            let label = ui.label("Speed (mph)");
            ui.horizontal(|ui| {
                ui.checkbox(&mut state.speed_given, "")
                    .labelled_by(label.id);
                let speed = labels.speed_mph.get_or_insert(2.5);
                ui.add_enabled(
                    state.speed_given,
                    egui::DragValue::new(speed).range(0.0..=10.0).speed(0.1),
                )
                .labelled_by(label.id);
            });
            ui.end_row();
            let label = ui.label("Grade (%)");
            ui.horizontal(|ui| {
                ui.checkbox(&mut state.grade_given, "")
                    .labelled_by(label.id);
                let grade = labels.grade_pct.get_or_insert(0.0);
                ui.add_enabled(
                    state.grade_given,
                    egui::DragValue::new(grade).range(-20.0..=20.0).speed(0.5),
                )
                .labelled_by(label.id);
            });
            ui.end_row();
            let label = ui.label("Notes");
            ui.add(egui::TextEdit::multiline(&mut labels.notes).desired_rows(2))
                .labelled_by(label.id);
            ui.end_row();
        });
    if ctx.recording.session_id.is_none() {
        if let Some(previous) = state.labels_from.clone() {
            ui.horizontal_wrapped(|ui| {
                ui.colored_label(
                    colors::WARN,
                    format!(
                        "the labels above are those of {previous}: keep them for the next session?"
                    ),
                );
                if ctx
                    .actions
                    .target("Keep labels", ui.button("Keep labels"))
                    .clicked()
                {
                    state.labels_from = None;
                }
                if ctx
                    .actions
                    .target("Reset labels", ui.button("Reset labels"))
                    .clicked()
                {
                    state.reset_labels();
                }
            });
        }
    }
    let confirmed = state.labels_from.is_none();
    ui.horizontal(|ui| match &ctx.recording.session_id {
        None => {
            let start = ui.add_enabled(
                ctx.connected && confirmed,
                egui::Button::new("Start recording"),
            );
            let start = ctx.actions.target("Start recording", start);
            if start.clicked() {
                ctx.actions
                    .calls
                    .push(ApiCall::StartSession(labels_to_send(state)));
            }
        }
        Some(id) => {
            ui.label(
                RichText::new(format!(
                    "• recording {id}: {} frames",
                    ctx.recording.frames_written
                ))
                .color(colors::ALARM),
            );
            if ctx
                .actions
                .target("Stop recording", ui.button("Stop recording"))
                .clicked()
            {
                ctx.actions.calls.push(ApiCall::StopSession(id.clone()));
            }
        }
    });
}

/// The labels as sent: unchecked speed/grade are `None`.
pub fn labels_to_send(state: &SessionsState) -> SessionLabels {
    let mut labels = state.labels.clone();
    labels.subject = labels.subject.trim().to_string();
    if !state.speed_given {
        labels.speed_mph = None;
    }
    if !state.grade_given {
        labels.grade_pct = None;
    }
    labels
}

fn session_list_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, state: &mut SessionsState) {
    if state.list.is_empty() {
        ui.label("no sessions recorded yet");
        return;
    }
    egui::ScrollArea::vertical()
        .max_height(ui.available_height() - 30.0)
        .show(ui, |ui| {
            egui::Grid::new("session_list")
                .striped(true)
                .num_columns(8)
                .spacing([14.0, 4.0])
                .show(ui, |ui| {
                    for header in [
                        "session",
                        "subject",
                        "condition",
                        "status",
                        "duration",
                        "frames",
                        "notes",
                        "",
                    ] {
                        ui.strong(header);
                    }
                    ui.end_row();
                    for session in &state.list {
                        session_row_ui(ui, ctx, session, &mut state.confirm_delete);
                        ui.end_row();
                    }
                });
        });
}

fn session_row_ui(
    ui: &mut egui::Ui,
    ctx: &mut ViewCtx<'_>,
    session: &SessionSummary,
    confirm: &mut Option<String>,
) {
    ui.label(&session.id);
    ui.label(&session.labels.subject);
    let mut condition = session.labels.condition.clone();
    if let Some(speed) = session.labels.speed_mph {
        condition.push_str(&format!(" {speed:.1} mph"));
    }
    if let Some(grade) = session.labels.grade_pct {
        condition.push_str(&format!(" {grade:+.1}%"));
    }
    ui.label(condition);
    ui.label(status_text(&session.status));
    ui.label(format_duration(session.duration_secs));
    ui.label(session.frames.to_string());
    let notes = session.labels.notes.trim();
    if notes.is_empty() {
        ui.label("–");
    } else {
        ui.label(notes_preview(notes)).on_hover_text(notes);
    }
    ui.horizontal(|ui| {
        for format in DownloadFormat::ALL {
            if ui
                .small_button(format.as_str().to_uppercase())
                .on_hover_text("download")
                .clicked()
            {
                ctx.actions
                    .downloads
                    .push(download_path(&session.id, format));
            }
        }
        let recording_this = ctx.recording.session_id.as_deref() == Some(session.id.as_str());
        let replay = ui.add_enabled(!recording_this, egui::Button::new("Replay").small());
        if ctx
            .actions
            .target(&format!("Replay {}", session.id), replay)
            .clicked()
        {
            ctx.actions
                .calls
                .push(ApiCall::FetchReplayCsv(session.id.clone()));
        }
        if ui
            .add_enabled(!recording_this, egui::Button::new("Delete").small())
            .clicked()
        {
            *confirm = Some(session.id.clone());
        }
    });
}

fn confirm_delete_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, state: &mut SessionsState) {
    let Some(id) = state.confirm_delete.clone() else {
        return;
    };
    let modal = egui::Modal::new(egui::Id::unique("confirm_delete")).show(ui.ctx(), |ui| {
        ui.heading("Delete session?");
        ui.label(format!(
            "Session {id} and all its files will be deleted. This cannot be undone."
        ));
        ui.horizontal(|ui| {
            if ui.button("Delete for good").clicked() {
                ctx.actions.calls.push(ApiCall::DeleteSession(id.clone()));
                state.confirm_delete = None;
            }
            if ui.button("Cancel").clicked() {
                state.confirm_delete = None;
            }
        });
    });
    if modal.should_close() {
        state.confirm_delete = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_format() {
        assert_eq!(format_duration(0.4), "0:00");
        assert_eq!(format_duration(75.0), "1:15");
        assert_eq!(format_duration(-3.0), "0:00");
    }

    #[test]
    fn notes_preview_cuts_long_and_multi_line_notes() {
        assert_eq!(notes_preview("short"), "short");
        assert_eq!(notes_preview("line one\nline two"), "line one…");
        assert_eq!(notes_preview(&"x".repeat(50)).chars().count(), 41);
    }

    #[test]
    fn unchecked_speed_is_not_sent() {
        let mut state = SessionsState::default();
        state.labels.speed_mph = Some(3.0);
        state.labels.subject = " s01 ".into();
        let labels = labels_to_send(&state);
        assert_eq!(labels.speed_mph, None);
        assert_eq!(labels.subject, "s01");
        state.speed_given = true;
        assert_eq!(labels_to_send(&state).speed_mph, Some(3.0));
    }
}
