//! Models view: choose sessions, train a model or a model library with a progress bar, the
//! held-out evaluation figures stored with each model (NRMSE, RMSE in counts and +-2 sigma
//! coverage per channel), and make a model the live one.

use std::collections::BTreeSet;

use egui::RichText;
use gaitcast_wire::{ModelEval, ModelSummary, SessionSummary, TrainProgress};
use serde_json::Value;

use crate::api::ApiCall;
use crate::app::ViewCtx;
use crate::widgets::colors;

#[derive(Debug, Clone, Default)]
pub struct ModelsState {
    pub list: Vec<ModelSummary>,
    /// Session ids chosen for training.
    pub selected: BTreeSet<String>,
    pub progress: Option<TrainProgress>,
    pub last_job_id: Option<String>,
    pub train_error: Option<String>,
    /// Train a model library (one expert per condition label) instead of one model.
    pub library: bool,
    /// Walking condition the model library recognises, if any.
    pub condition: Option<String>,
}

/// Flattens an evaluation JSON value into `(name, value)` rows: nested objects give dotted
/// names, numbers are formatted with 4 significant digits, arrays are summarised.
pub fn eval_rows(value: &Value) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    flatten("", value, &mut rows);
    rows
}

fn flatten(prefix: &str, value: &Value, rows: &mut Vec<(String, String)>) {
    match value {
        Value::Object(map) => {
            for (key, v) in map {
                let name = if prefix.is_empty() {
                    key.clone()
                } else {
                    format!("{prefix}.{key}")
                };
                flatten(&name, v, rows);
            }
        }
        Value::Number(n) => rows.push((
            prefix.to_string(),
            n.as_f64().map_or(n.to_string(), |f| format!("{f:.4}")),
        )),
        Value::Array(items) if items.iter().all(Value::is_number) && items.len() <= 8 => {
            let parts: Vec<String> = items
                .iter()
                .filter_map(Value::as_f64)
                .map(|f| format!("{f:.3}"))
                .collect();
            rows.push((prefix.to_string(), parts.join(", ")));
        }
        Value::Array(items) => rows.push((prefix.to_string(), format!("[{} items]", items.len()))),
        Value::Null => rows.push((prefix.to_string(), "–".to_string())),
        other => rows.push((
            prefix.to_string(),
            other.to_string().trim_matches('"').to_string(),
        )),
    }
}

/// `id (subject, condition, 65 s)`, leaving out empty labels.
pub fn session_choice_text(session: &SessionSummary) -> String {
    let labels = [&session.labels.subject, &session.labels.condition];
    let mut parts: Vec<String> = labels
        .iter()
        .filter(|l| !l.is_empty())
        .map(|l| l.to_string())
        .collect();
    parts.push(format!("{:.0} s", session.duration_secs));
    format!("{} ({})", session.id, parts.join(", "))
}

pub fn models_ui(
    ui: &mut egui::Ui,
    ctx: &mut ViewCtx<'_>,
    state: &mut ModelsState,
    sessions: &[SessionSummary],
) {
    ui.columns(2, |columns| {
        train_ui(&mut columns[0], ctx, state, sessions);
        model_list_ui(&mut columns[1], ctx, state);
    });
}

fn train_ui(
    ui: &mut egui::Ui,
    ctx: &mut ViewCtx<'_>,
    state: &mut ModelsState,
    sessions: &[SessionSummary],
) {
    ui.heading("Train a model");
    ui.label("Choose the sessions to learn from:");
    let completed: Vec<_> = sessions
        .iter()
        .filter(|s| s.status != "recording")
        .collect();
    if completed.is_empty() {
        ui.label("no finished sessions yet: record some in Sessions");
    }
    egui::ScrollArea::vertical()
        .id_salt("train_sessions")
        .max_height(260.0)
        .show(ui, |ui| {
            for session in completed {
                let mut chosen = state.selected.contains(&session.id);
                let text = session_choice_text(session);
                let check = ui.checkbox(&mut chosen, text);
                if ctx
                    .actions
                    .target(&format!("train {}", session.id), check)
                    .changed()
                {
                    if chosen {
                        state.selected.insert(session.id.clone());
                    } else {
                        state.selected.remove(&session.id);
                    }
                }
            }
        });
    let training = state
        .progress
        .as_ref()
        .is_some_and(|p| p.model_id.is_none() && p.error.is_none());
    let library_box = ui
        .checkbox(
            &mut state.library,
            "model library: one expert per condition label",
        )
        .on_hover_text(
            "the live estimate picks the expert whose predictions fit the last step best",
        );
    ctx.actions.target("library", library_box);
    let conditions: BTreeSet<&str> = sessions
        .iter()
        .filter(|s| state.selected.contains(&s.id))
        .map(|s| s.labels.condition.trim())
        .collect();
    let unlabelled = state.library && conditions.contains("");
    if unlabelled {
        ui.colored_label(
            colors::WARN,
            "a library needs a condition label on every chosen session",
        );
    }
    let can_train = !state.selected.is_empty() && ctx.connected && !training && !unlabelled;
    let label = if state.library {
        "Train library"
    } else {
        "Train model"
    };
    let train = ui.add_enabled(can_train, egui::Button::new(label));
    if ctx.actions.target("Train model", train).clicked() {
        state.progress = None;
        state.train_error = None;
        ctx.actions.calls.push(ApiCall::Train {
            sessions: state.selected.iter().cloned().collect(),
            library: state.library,
        });
    }
    ui.small("the last 20 % of each chosen session is held out of training and used for the evaluation figures");
    if let Some(progress) = &state.progress {
        let bar = egui::ProgressBar::new(progress.fraction.clamp(0.0, 1.0) as f32)
            .show_percentage()
            .text(format!(
                "{} {:.0}%",
                progress.stage,
                progress.fraction * 100.0
            ));
        ui.add(bar);
        if let Some(model) = &progress.model_id {
            ui.colored_label(colors::OK, format!("trained model {model}"));
        }
        if let Some(error) = &progress.error {
            ui.colored_label(colors::ALARM, format!("training failed: {error}"));
        }
    }
    if let Some(error) = &state.train_error {
        ui.colored_label(colors::ALARM, format!("could not start training: {error}"));
    }
    if let Some(condition) = &state.condition {
        ui.label(format!("recognised condition: {condition}"));
    }
}

fn model_list_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, state: &mut ModelsState) {
    ui.horizontal(|ui| {
        ui.heading("Models");
        if ui.button("Refresh models").clicked() {
            ctx.actions.calls.push(ApiCall::ListModels);
        }
    });
    if state.list.is_empty() {
        ui.label("no models yet");
    }
    egui::ScrollArea::vertical()
        .id_salt("model_list")
        .show(ui, |ui| {
            for model in &state.list {
                egui::Frame::group(ui.style()).show(ui, |ui| model_ui(ui, ctx, model));
            }
        });
}

fn model_ui(ui: &mut egui::Ui, ctx: &mut ViewCtx<'_>, model: &ModelSummary) {
    ui.horizontal(|ui| {
        ui.strong(&model.id);
        if model.active {
            ui.label(RichText::new("• live").color(colors::OK).strong());
        } else if ctx
            .actions
            .target(
                &format!("Make live {}", model.id),
                ui.add_enabled(ctx.connected, egui::Button::new("Make live")),
            )
            .clicked()
        {
            ctx.actions
                .calls
                .push(ApiCall::ActivateModel(model.id.clone()));
        }
    });
    let trained_on = if !model.trained_on.is_empty() {
        model.trained_on.clone()
    } else if model.sessions.is_empty() {
        "(not recorded)".to_string()
    } else {
        format!(
            "{} session(s): {}",
            model.sessions.len(),
            model.sessions.join(", ")
        )
    };
    ui.small(format!("trained on {trained_on}"));
    match &model.eval {
        Some(eval) => match serde_json::from_value::<ModelEval>(eval.clone()) {
            Ok(eval) => model_eval_ui(ui, &model.id, &eval),
            Err(_) => {
                egui::Grid::new(("eval", &model.id))
                    .striped(true)
                    .show(ui, |ui| {
                        for (name, value) in eval_rows(eval) {
                            ui.label(name);
                            ui.monospace(value);
                            ui.end_row();
                        }
                    });
            }
        },
        None => {
            ui.small("no evaluation figures (trained before the held-out evaluation existed)");
        }
    }
}

/// `0.083`, or `–` when missing.
fn fmt_opt(value: Option<f64>, digits: usize) -> String {
    value.map_or("–".to_string(), |v| format!("{v:.digits$}"))
}

/// Coverage as a percentage, or `–`.
fn fmt_pct(value: Option<f64>) -> String {
    value.map_or("–".to_string(), |v| format!("{:.0} %", 100.0 * v))
}

/// The held-out figures: one row per channel and the mean.
fn model_eval_ui(ui: &mut egui::Ui, id: &str, eval: &ModelEval) {
    let method = if eval.method.is_empty() {
        String::new()
    } else {
        format!(" of {}", eval.method)
    };
    ui.small(format!(
        "held-out evaluation{method}: {}; forecast {:.0} ms ahead",
        eval.held_out, eval.horizon_ms
    ));
    egui::Grid::new(("eval", id)).striped(true).show(ui, |ui| {
        for header in [
            "channel",
            "NRMSE",
            "RMSE (counts)",
            "±2σ coverage",
            "NRMSE ahead",
            "±2σ ahead",
        ] {
            ui.strong(header);
        }
        ui.end_row();
        let rows = eval
            .channels
            .iter()
            .map(|(name, c)| (name.as_str(), c))
            .chain(std::iter::once(("mean", &eval.mean)));
        for (name, c) in rows {
            ui.label(name);
            ui.monospace(fmt_opt(c.nrmse, 3));
            ui.monospace(fmt_opt(c.rmse_counts, 0));
            ui.monospace(fmt_pct(c.coverage_2sigma));
            ui.monospace(fmt_opt(c.nrmse_ahead, 3));
            ui.monospace(fmt_pct(c.coverage_2sigma_ahead));
            ui.end_row();
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn eval_rows_flatten_nested_objects() {
        let rows = eval_rows(
            &json!({"cip": {"nrmse_now": 0.12345, "nrmse_ahead": 0.2}, "note": "held out", "folds": [1, 2]}),
        );
        assert!(
            rows.contains(&("cip.nrmse_now".to_string(), "0.1235".to_string())),
            "{rows:?}"
        );
        assert!(rows.contains(&("note".to_string(), "held out".to_string())));
        assert!(rows.contains(&("folds".to_string(), "1.000, 2.000".to_string())));
    }
}
