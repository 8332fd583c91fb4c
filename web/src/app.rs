//! The dashboard: app state, event handling and the frame layout, independent of the browser.
//!
//! [`Dashboard::ui`] is called once per frame with the browser time; it drains the
//! [`Transport`], advances a replay, handles keyboard shortcuts, draws the header, device
//! strip and the current view, then sends the requests the views asked for.

use egui::{Color32, Key, RichText};
use gaitcast_wire::{
    CalibrationState, ClientMsg, CreatedId, DeviceHealth, ServerMsg, ServerStatus, WIRE_VERSION,
};
use serde_json::json;

use crate::api::{self, ApiCall};
use crate::calibration::Calibration;
use crate::live_state::LiveState;
use crate::replay::{parse_samples_csv, ReplayPlayer};
use crate::transport::{ApiReply, Incoming, Transport};
use crate::views::{fitting, lacing, live, models, sessions};
use crate::widgets::device_strip::device_strip_ui;

/// The five views, in keyboard order (keys 1-5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Live,
    Fitting,
    Lacing,
    Sessions,
    Models,
}

impl View {
    pub const ALL: [View; 5] = [
        View::Live,
        View::Fitting,
        View::Lacing,
        View::Sessions,
        View::Models,
    ];
    pub fn label(self) -> &'static str {
        match self {
            View::Live => "Live",
            View::Fitting => "Fitting",
            View::Lacing => "Lacing",
            View::Sessions => "Sessions",
            View::Models => "Models",
        }
    }
    fn key(self) -> Key {
        match self {
            View::Live => Key::Num1,
            View::Fitting => Key::Num2,
            View::Lacing => Key::Num3,
            View::Sessions => Key::Num4,
            View::Models => Key::Num5,
        }
    }
}

/// Websocket connection state as the header shows it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Connection {
    pub connected: bool,
    /// Times the socket was (re)opened.
    pub opens: u32,
    pub last_close_reason: Option<String>,
    pub server_version: Option<String>,
    /// The server's device source (`emulator` or `devices:<file>`), from `/api/status`.
    pub source: Option<String>,
}

/// Recording state from the server's `recording` messages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    pub session_id: Option<String>,
    pub frames_written: u64,
}

/// What views ask for during a frame; the dashboard performs it after drawing.
#[derive(Debug, Default)]
pub struct Actions {
    pub calls: Vec<ApiCall>,
    pub downloads: Vec<String>,
    pub stop_replay: bool,
    /// Take a PNG screenshot of the next frame and download it.
    pub screenshot: bool,
    /// Mark a user event now (button or key M).
    pub mark_event: bool,
    /// Replay controls.
    pub replay: Option<ReplayControl>,
    /// Screen rectangles (egui points = CSS px) of named controls, published in the test
    /// hook so a browser test can click them without guessing coordinates.
    pub targets: Vec<(String, egui::Rect)>,
    /// Names of the published targets that were disabled this frame.
    pub disabled: Vec<String>,
}

impl Actions {
    /// Publishes `response`'s rectangle under `name` (and whether it is disabled) and passes
    /// the response on.
    pub fn target(&mut self, name: &str, response: egui::Response) -> egui::Response {
        self.targets.push((name.to_string(), response.rect));
        if !response.enabled() {
            self.disabled.push(name.to_string());
        }
        response
    }
}

/// A change to the running replay asked for by its controls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplayControl {
    TogglePause,
    Speed(f64),
    Seek { position_secs: f64 },
}

/// Everything a view may read (and the live state it may change: pause, history length).
pub struct ViewCtx<'a> {
    pub live: &'a mut LiveState,
    pub now_ms: f64,
    pub connected: bool,
    pub calibration: &'a Calibration,
    pub recording: &'a Recording,
    /// Fault switches of the emulated devices; `Some` only when the server runs on the
    /// emulator (views then offer them to rehearse fitting and lacing).
    pub emulator: Option<&'a mut gaitcast_wire::EmulatorFaults>,
    /// User-marked events (frame time, ms since the Unix epoch), newest last.
    pub event_marks_ms: &'a [f64],
    pub actions: &'a mut Actions,
}

/// Frame-rate meter over the last second of frames.
#[derive(Debug, Clone, Default)]
pub struct FpsMeter {
    frame_times_ms: std::collections::VecDeque<f64>,
    /// Worst frame interval in the window (ms).
    pub worst_interval_ms: f64,
}

impl FpsMeter {
    pub fn tick(&mut self, now_ms: f64) {
        self.frame_times_ms.push_back(now_ms);
        while self
            .frame_times_ms
            .front()
            .is_some_and(|t| now_ms - t > 1000.0)
        {
            self.frame_times_ms.pop_front();
        }
        self.worst_interval_ms = self
            .frame_times_ms
            .iter()
            .zip(self.frame_times_ms.iter().skip(1))
            .map(|(a, b)| b - a)
            .fold(0.0, f64::max);
    }

    /// Frames per second over the window (0 with fewer than two frames).
    pub fn fps(&self) -> f64 {
        match (self.frame_times_ms.front(), self.frame_times_ms.back()) {
            (Some(first), Some(last)) if last > first => {
                (self.frame_times_ms.len() - 1) as f64 * 1000.0 / (last - first)
            }
            _ => 0.0,
        }
    }
}

fn parse_calibration(body: &str) -> Result<CalibrationState, String> {
    serde_json::from_str(body).map_err(|e| format!("bad calibration: {e}"))
}

/// Most errors kept for display and the test hook.
const MAX_ERRORS: usize = 20;
/// Most user event marks kept for the plots.
pub const MAX_EVENT_MARKS: usize = 200;

/// The whole app state.
pub struct Dashboard {
    transport: Box<dyn Transport>,
    pub view: View,
    pub live: LiveState,
    pub connection: Connection,
    pub recording: Recording,
    pub calibration: Calibration,
    pub fitting: fitting::FittingState,
    pub lacing: lacing::LacingState,
    pub sessions: sessions::SessionsState,
    pub models: models::ModelsState,
    pub live_view: live::LiveView,
    /// User-marked events (frame time of the newest frame when marked, ms since the Unix
    /// epoch), newest last, bounded by [`MAX_EVENT_MARKS`].
    pub event_marks_ms: Vec<f64>,
    /// Why the last replay ended, shown until dismissed.
    pub replay_notice: Option<String>,
    /// Screenshot handed over by egui's callback, encoded and downloaded next frame.
    screenshot_slot: std::sync::Arc<std::sync::Mutex<Option<std::sync::Arc<egui::ColorImage>>>>,
    /// PNG exports made (for the test hook).
    pub exports: u32,
    /// What happened to the last marked event, shown in the status line.
    pub event_notice: Option<String>,
    /// Fault switches last sent to the emulator.
    pub emulator_faults: gaitcast_wire::EmulatorFaults,
    pub replay: Option<ReplayPlayer>,
    /// Recent errors, newest last (bounded).
    pub errors: Vec<String>,
    pub error_count: u64,
    pub fps: FpsMeter,
    /// egui's own CPU time for the last frame (ms), set by the web shell.
    pub frame_cpu_ms: Option<f64>,
    /// The renderer painting the frames ("wgpu" on WebGPU, "glow" on WebGL2), set by the web
    /// shell; None natively.
    pub renderer: Option<String>,
    /// Per-frame CPU times of the last frames of this view at this size (web shell fills it).
    pub frame_stats: crate::frame_stats::FrameStats,
    /// View, screen size (points) and pause state of the previous frame, to restart
    /// `frame_stats`.
    stats_key: (View, [u32; 2], bool),
    pub now_ms: f64,
    pub frames_drawn: u64,
    status_texts: StatusTexts,
    /// Whether [`Dashboard::ui`] paints the window background itself (true); the web shell
    /// sets false and clears the canvas with the same colour instead.
    pub paint_background: bool,
    /// Click targets of the last frame (see [`Actions::targets`]).
    pub targets: Vec<(String, egui::Rect)>,
    /// Targets of the last frame that were disabled (see [`Actions::disabled`]).
    pub disabled_targets: Vec<String>,
    /// The fitting subject last copied into the session form.
    fitting_subject_seen: String,
    /// When the fitting view last asked for the calibration (ms, `now_ms`'s clock): it asks
    /// every [`CALIBRATION_POLL_MS`] so the server's IMU axes checks show as they change.
    calibration_polled_ms: f64,
}

/// Browser time (ms) between refreshes of the status numbers (`StatusTexts`).
pub const STATUS_REFRESH_MS: f64 = 250.0;

/// The header's and status line's numbers that change with almost every frame (frames
/// received, latency, frame rate), as texts remade at most every [`STATUS_REFRESH_MS`] of
/// browser time and at once when the connection comes or goes: each new text is a new galley
/// to lay out every frame at 60 fps, and nobody reads numbers changing 60 times a second.
#[derive(Debug, Default)]
struct StatusTexts {
    /// When the texts were made (browser ms) and whether the socket was connected then.
    refreshed: Option<(f64, bool)>,
    latency: String,
    fps: String,
    frames: String,
}

/// How often the fitting view refreshes `GET /api/calibration` (ms).
pub const CALIBRATION_POLL_MS: f64 = 2000.0;

impl Dashboard {
    pub fn new(transport: Box<dyn Transport>) -> Self {
        Self {
            transport,
            view: View::Live,
            live: LiveState::default(),
            connection: Connection::default(),
            recording: Recording::default(),
            calibration: Calibration::default(),
            fitting: fitting::FittingState::default(),
            lacing: lacing::LacingState::default(),
            sessions: sessions::SessionsState::default(),
            models: models::ModelsState::default(),
            live_view: live::LiveView::default(),
            event_marks_ms: Vec::new(),
            replay_notice: None,
            screenshot_slot: Default::default(),
            exports: 0,
            event_notice: None,
            emulator_faults: gaitcast_wire::EmulatorFaults::default(),
            replay: None,
            errors: Vec::new(),
            error_count: 0,
            fps: FpsMeter::default(),
            frame_cpu_ms: None,
            renderer: None,
            frame_stats: Default::default(),
            stats_key: (View::Live, [0, 0], false),
            now_ms: 0.0,
            frames_drawn: 0,
            status_texts: StatusTexts::default(),
            paint_background: true,
            targets: Vec::new(),
            disabled_targets: Vec::new(),
            fitting_subject_seen: String::new(),
            calibration_polled_ms: 0.0,
        }
    }

    /// One frame: events in, UI, requests out.
    pub fn ui(&mut self, ui: &mut egui::Ui, now_ms: f64) {
        // The background is painted once: by the renderer's clear colour in the browser (the
        // web shell's `clear_color` is `panel_fill`), else by one rectangle here. The panels
        // below have no fill of their own, so no pixel is filled twice with the same colour
        // (each full-window fill costs ~80 ms per frame in software WebGL at 1440x900;
        // BENCHMARKS.md, "Live frame rate").
        if self.paint_background {
            ui.painter()
                .rect_filled(ui.max_rect(), 0.0, ui.visuals().panel_fill);
        }
        self.now_ms = now_ms;
        self.frames_drawn += 1;
        let size = ui.ctx().content_rect().size();
        let key = (
            self.view,
            [size.x.round() as u32, size.y.round() as u32],
            self.live.paused,
        );
        if key != self.stats_key {
            self.stats_key = key;
            self.frame_stats.clear();
        }
        self.fps.tick(now_ms);
        let received = self.live.frames_received;
        self.pump_transport();
        // What the Live history took in this frame (nothing while paused).
        let taken_in = if self.live.paused {
            0
        } else {
            self.live.frames_received.saturating_sub(received)
        };
        self.frame_stats.push_intake(taken_in);
        self.refresh_status_texts(now_ms);
        if self.view == View::Fitting && now_ms - self.calibration_polled_ms >= CALIBRATION_POLL_MS
        {
            self.calibration_polled_ms = now_ms;
            self.transport.request(self.calibration_call());
        }
        self.advance_replay();
        self.save_screenshot();
        let mut actions = Actions::default();
        self.handle_keys(ui.ctx(), &mut actions);
        let bar = egui::Frame::side_top_panel(ui.style()).fill(egui::Color32::TRANSPARENT);
        let central = egui::Frame::central_panel(ui.style()).fill(egui::Color32::TRANSPARENT);
        egui::Panel::top("gaitcast_header")
            .frame(bar)
            .show(ui, |ui| self.header_ui(ui, &mut actions));
        egui::Panel::top("gaitcast_devices")
            .frame(bar)
            .show(ui, |ui| {
                let replaying = self.replay.as_ref().map(|r| r.session_id.as_str());
                device_strip_ui(ui, &self.live, now_ms, self.connection.connected, replaying);
            });
        egui::Panel::bottom("gaitcast_status")
            .frame(bar)
            .show(ui, |ui| self.status_line_ui(ui));
        egui::CentralPanel::default()
            .frame(central)
            .show(ui, |ui| self.view_ui(ui, &mut actions));
        self.carry_subject_over();
        if actions.screenshot {
            let slot = self.screenshot_slot.clone();
            let ctx = ui.ctx().clone();
            ui.ctx().request_screenshot(move |image| {
                if let Ok(mut slot) = slot.lock() {
                    *slot = Some(image);
                }
                ctx.request_repaint();
            });
        }
        self.perform(actions);
    }

    /// Hands a screenshot taken for "Export PNG" to the transport as a PNG download.
    pub fn save_screenshot(&mut self) {
        let image = self.screenshot_slot.lock().ok().and_then(|mut s| s.take());
        if let Some(image) = image {
            self.export_png(&image);
        }
    }

    /// Encodes `image` as PNG and downloads it as `gaitcast-<view>-<seq>.png`.
    pub fn export_png(&mut self, image: &egui::ColorImage) {
        match crate::png_export::encode_png(image) {
            Ok(bytes) => {
                let seq = self
                    .live
                    .latest(gaitcast_wire::Leg::Left)
                    .map_or(0, |s| s.seq);
                let name = format!("gaitcast-{}-{seq}.png", self.view.label().to_lowercase());
                self.transport.save_file(name, "image/png", bytes);
                self.exports += 1;
            }
            Err(error) => self.push_error(format!("PNG export: {error}")),
        }
    }

    /// Sends a mark to the server while recording (it lands in the session's `event` column);
    /// otherwise the mark is only drawn.
    fn send_event_mark(&mut self, _t_ms: f64) {
        if self.recording.session_id.is_some() {
            self.transport.request(ApiCall::MarkEvent {
                label: "mark".into(),
            });
        } else {
            self.event_notice = Some("event marked on the plots (not recording: not saved)".into());
        }
    }

    /// Marks a user event at the newest frame's time (and sends it to the server).
    pub fn mark_event(&mut self) {
        let Some(t_ms) = self.live.latest(gaitcast_wire::Leg::Left).map(|s| s.t_ms) else {
            return self.push_error("mark event: no frames yet".to_string());
        };
        if self.event_marks_ms.len() >= MAX_EVENT_MARKS {
            self.event_marks_ms.remove(0);
        }
        self.event_marks_ms.push(t_ms);
        if self.replay.is_none() {
            self.send_event_mark(t_ms);
        }
    }

    /// The subject entered in Fitting fills the session form's subject, unless the user typed
    /// another one there.
    fn carry_subject_over(&mut self) {
        let subject = self.fitting.subject.trim();
        if subject == self.fitting_subject_seen {
            return;
        }
        let form = self.sessions.labels.subject.trim();
        if form.is_empty() || form == self.fitting_subject_seen {
            self.sessions.labels.subject = subject.to_string();
        }
        self.fitting_subject_seen = subject.to_string();
    }

    fn view_ui(&mut self, ui: &mut egui::Ui, actions: &mut Actions) {
        let mut ctx = ViewCtx {
            live: &mut self.live,
            now_ms: self.now_ms,
            connected: self.connection.connected,
            calibration: &self.calibration,
            recording: &self.recording,
            emulator: (self.connection.source.as_deref() == Some("emulator"))
                .then_some(&mut self.emulator_faults),
            event_marks_ms: &self.event_marks_ms,
            actions,
        };
        match self.view {
            View::Live => live::live_ui(ui, &mut ctx, &mut self.live_view),
            View::Fitting => fitting::fitting_ui(ui, &mut ctx, &mut self.fitting),
            View::Lacing => lacing::lacing_ui(ui, &mut ctx, &mut self.lacing),
            View::Sessions => sessions::sessions_ui(ui, &mut ctx, &mut self.sessions),
            View::Models => models::models_ui(ui, &mut ctx, &mut self.models, &self.sessions.list),
        }
    }

    /// Switches view, fetching what the view shows.
    pub fn set_view(&mut self, view: View) {
        if view == self.view {
            return;
        }
        self.view = view;
        let calls: &[ApiCall] = match view {
            View::Live => &[],
            View::Fitting => &[],
            View::Lacing => &[ApiCall::Calibration(None)],
            View::Sessions => &[ApiCall::ListSessions],
            View::Models => &[ApiCall::ListModels, ApiCall::ListSessions],
        };
        for call in calls {
            self.transport.request(call.clone());
        }
        if view == View::Fitting {
            self.calibration_polled_ms = self.now_ms;
            self.transport.request(self.calibration_call());
        }
    }

    /// Calibration request, with the fitting view's subject when one is entered.
    fn calibration_call(&self) -> ApiCall {
        let subject = self.fitting.subject.trim();
        ApiCall::Calibration((!subject.is_empty()).then(|| subject.to_string()))
    }

    fn handle_keys(&mut self, ctx: &egui::Context, actions: &mut Actions) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let pressed = |key: Key| ctx.input(|i| i.key_pressed(key));
        if let Some(view) = View::ALL.into_iter().find(|v| pressed(v.key())) {
            self.set_view(view);
        }
        if pressed(Key::Space) {
            if self.replay.is_some() {
                actions.replay = Some(ReplayControl::TogglePause);
            } else {
                self.live.paused = !self.live.paused;
            }
        }
        if pressed(Key::M) {
            actions.mark_event = true;
        }
    }

    fn perform(&mut self, actions: Actions) {
        self.targets = actions.targets;
        self.disabled_targets = actions.disabled;
        if actions.mark_event {
            self.mark_event();
        }
        if let Some(control) = actions.replay {
            self.control_replay(control);
        }
        for call in actions.calls {
            self.transport.request(call);
        }
        for path in actions.downloads {
            self.transport.download(path);
        }
        if actions.stop_replay {
            self.stop_replay();
        }
    }

    fn pump_transport(&mut self) {
        for event in self.transport.poll() {
            self.handle(event);
        }
    }

    /// Applies one event from the transport.
    pub fn handle(&mut self, event: Incoming) {
        match event {
            Incoming::Connected => self.on_connected(),
            Incoming::Disconnected { reason } => {
                self.connection.connected = false;
                self.connection.last_close_reason = Some(reason);
            }
            Incoming::Server(msg) => self.on_server(msg),
            Incoming::BadMessage { error } => self.push_error(format!("websocket: {error}")),
            Incoming::Api { call, result } => self.on_api(call, result),
        }
    }

    fn on_connected(&mut self) {
        self.connection.connected = true;
        self.connection.opens += 1;
        self.transport.send(ClientMsg::Subscribe {
            v: WIRE_VERSION,
            max_rate_hz: gaitcast_wire::FRAME_RATE_HZ,
        });
        // Everything a view shows is fetched again: the server may have restarted.
        for call in [
            ApiCall::Status,
            self.calibration_call(),
            ApiCall::ListSessions,
            ApiCall::ListModels,
        ] {
            self.transport.request(call);
        }
    }

    fn on_server(&mut self, msg: ServerMsg) {
        match msg {
            ServerMsg::Hello {
                v,
                server_version,
                frame_rate_hz,
                active_model_id,
                force_channels,
            } => {
                if v != WIRE_VERSION {
                    self.push_error(format!(
                        "server speaks wire version {v}, this dashboard {WIRE_VERSION}: reload the page"
                    ));
                }
                self.connection.server_version = Some(server_version);
                self.live.set_frame_rate_hz(frame_rate_hz);
                self.live.active_model_id = active_model_id;
                self.live.force_channels = force_channels;
            }
            ServerMsg::Frames {
                frames, dropped, ..
            } => {
                if self.replay.is_some() {
                    // The replay owns the history; live frames are still counted.
                    let paused = std::mem::replace(&mut self.live.paused, true);
                    self.live.ingest(&frames, dropped, self.now_ms);
                    self.live.paused = paused;
                } else {
                    self.live.ingest(&frames, dropped, self.now_ms);
                }
            }
            ServerMsg::Health { devices, .. } => self.live.set_health(devices, self.now_ms),
            ServerMsg::Train { progress, .. } => {
                let done = progress.model_id.is_some() || progress.error.is_some();
                if let Some(error) = &progress.error {
                    self.push_error(format!("training {} failed: {error}", progress.job_id));
                }
                self.models.progress = Some(progress);
                if done {
                    // The new model may be live now: the list, the footer and the status follow.
                    self.transport.request(ApiCall::ListModels);
                    self.transport.request(ApiCall::Status);
                }
            }
            ServerMsg::Recording {
                session_id,
                frames_written,
                ..
            } => {
                let changed = session_id != self.recording.session_id;
                if changed && session_id.is_none() {
                    // A recording ended: its labels stay in the form until kept or reset.
                    self.sessions.labels_from = self.recording.session_id.clone();
                }
                self.recording = Recording {
                    session_id,
                    frames_written,
                };
                if changed {
                    self.transport.request(ApiCall::ListSessions);
                }
            }
            ServerMsg::Condition {
                condition, weights, ..
            } => {
                self.live.condition = condition.clone();
                self.live.condition_weights = weights;
                self.models.condition = condition;
            }
            ServerMsg::Error { message, .. } => self.push_error(format!("server: {message}")),
        }
    }

    fn on_api(&mut self, call: ApiCall, result: Result<ApiReply, String>) {
        let reply = match result {
            Ok(reply) if reply.is_success() => reply,
            Ok(reply) => {
                let message = api::error_message(reply.status, &reply.body);
                self.note_failure(&call, &message);
                return self.push_error(format!("{}: {message}", call.describe()));
            }
            Err(error) => {
                self.note_failure(&call, &error);
                return self.push_error(format!("{}: {error}", call.describe()));
            }
        };
        if let Err(error) = self.apply_reply(&call, &reply.body) {
            self.push_error(format!("{}: {error}", call.describe()));
        }
    }

    /// Tells the view that started `call` that it failed (for inline feedback).
    fn note_failure(&mut self, call: &ApiCall, message: &str) {
        match call {
            ApiCall::Tare { leg, .. } => self.lacing.set_result(*leg, Err(message.to_string())),
            ApiCall::Mount { leg, .. } | ApiCall::ClearMount { leg, .. } => {
                self.fitting.set_result(*leg, Err(message.to_string()))
            }
            ApiCall::Train { .. } => self.models.train_error = Some(message.to_string()),
            _ => {}
        }
    }

    fn apply_reply(&mut self, call: &ApiCall, body: &str) -> Result<(), String> {
        let parse_value = || {
            serde_json::from_str::<serde_json::Value>(body).map_err(|e| format!("bad JSON: {e}"))
        };
        match call {
            ApiCall::Status => {
                let status: ServerStatus =
                    serde_json::from_str(body).map_err(|e| format!("bad status: {e}"))?;
                self.connection.server_version = Some(status.server_version);
                self.connection.source = Some(status.source);
                self.live.active_model_id = status.active_model_id;
                if self.recording.session_id != status.recording_session_id {
                    self.recording = Recording {
                        session_id: status.recording_session_id,
                        frames_written: 0,
                    };
                }
            }
            ApiCall::Devices => {
                let devices: Vec<DeviceHealth> =
                    serde_json::from_str(body).map_err(|e| format!("bad device list: {e}"))?;
                self.live.set_health(devices, self.now_ms);
            }
            ApiCall::ListSessions => {
                self.sessions.list =
                    serde_json::from_str(body).map_err(|e| format!("bad session list: {e}"))?;
                self.sessions
                    .list
                    .sort_by(|a, b| b.started_ms.total_cmp(&a.started_ms));
            }
            ApiCall::StartSession(_) => {
                let created: CreatedId =
                    serde_json::from_str(body).map_err(|e| format!("bad answer: {e}"))?;
                self.recording.session_id.get_or_insert(created.id);
                self.transport.request(ApiCall::ListSessions);
            }
            ApiCall::StopSession(_) | ApiCall::DeleteSession(_) => {
                self.transport.request(ApiCall::ListSessions);
            }
            ApiCall::FetchReplayCsv(id) => {
                let frames = parse_samples_csv(body).map_err(|e| e.to_string())?;
                self.start_replay(id.clone(), frames);
            }
            ApiCall::ListModels => {
                self.models.list =
                    serde_json::from_str(body).map_err(|e| format!("bad model list: {e}"))?;
                if let Some(active) = self.models.list.iter().find(|m| m.active) {
                    self.live.active_model_id = Some(active.id.clone());
                }
            }
            ApiCall::Train { .. } => {
                let value = parse_value()?;
                self.models.train_error = None;
                self.models.last_job_id = value
                    .get("job_id")
                    .and_then(|v| v.as_str())
                    .map(str::to_string);
            }
            ApiCall::ActivateModel(_) => {
                let summary: gaitcast_wire::ModelSummary =
                    serde_json::from_str(body).map_err(|e| format!("bad model: {e}"))?;
                self.live.active_model_id = Some(summary.id);
                self.transport.request(ApiCall::ListModels);
            }
            ApiCall::Emulator(_) => {}
            ApiCall::MarkEvent { label } => {
                let value = parse_value()?;
                let session = value
                    .get("session_id")
                    .and_then(|v| v.as_str())
                    .unwrap_or("the session");
                self.event_notice = Some(format!("event \"{label}\" recorded in {session}"));
            }
            ApiCall::Tare {
                leg,
                override_guard,
            } => {
                self.calibration = Calibration::from_state(parse_calibration(body)?);
                let text = if *override_guard {
                    "tared by override (logged): zero offsets stored"
                } else {
                    "tared: zero offsets stored"
                };
                self.lacing.set_result(*leg, Ok(text.to_string()));
                self.lacing.override_off_ground[crate::calibration::leg_index(*leg)] = false;
            }
            ApiCall::ClearMount { leg, .. } => {
                self.calibration = Calibration::from_state(parse_calibration(body)?);
                self.fitting
                    .set_result(*leg, Ok(format!("{} mount cleared", leg.as_str())));
            }
            ApiCall::Mount {
                leg,
                subject,
                override_guard,
                ..
            } => {
                // The answer carries the subject's PREVIOUS saved reference (for comparison);
                // the new one is saved in its place.
                self.calibration = Calibration::from_state(parse_calibration(body)?);
                let how = if *override_guard {
                    " by override (logged)"
                } else {
                    ""
                };
                self.fitting
                    .set_result(*leg, Ok(format!("reference saved for {subject}{how}")));
                self.fitting.override_still[crate::calibration::leg_index(*leg)] = false;
            }
            ApiCall::Calibration(_) => {
                self.calibration = Calibration::from_state(parse_calibration(body)?)
            }
        }
        Ok(())
    }

    fn start_replay(&mut self, id: String, frames: Vec<gaitcast_wire::Frame>) {
        if frames.is_empty() {
            return self.push_error(format!("session {id} has no samples to replay"));
        }
        self.live.clear_history();
        self.live.paused = false;
        self.replay_notice = None;
        self.event_marks_ms.clear();
        self.replay = Some(ReplayPlayer::new(id, frames, self.now_ms));
        self.set_view(View::Live);
    }

    pub fn stop_replay(&mut self) {
        if self.replay.take().is_some() {
            self.live.clear_history();
            self.live.paused = false;
            self.event_marks_ms.clear();
        }
    }

    /// Applies a replay control: pause freezes the replay clock and the plots together.
    pub fn control_replay(&mut self, control: ReplayControl) {
        let history_secs = self.live.history_secs;
        let Some(player) = self.replay.as_mut() else {
            return;
        };
        match control {
            ReplayControl::TogglePause => {
                // The plots' pause drives the replay clock (see `advance_replay`).
                self.live.paused = !self.live.paused;
                player.paused = self.live.paused;
            }
            ReplayControl::Speed(speed) => player.set_speed(speed),
            ReplayControl::Seek { position_secs } => {
                let frames = player.seek(position_secs, history_secs);
                self.live.clear_history();
                for frame in &frames {
                    self.live.push_frame(frame);
                }
            }
        }
    }

    fn advance_replay(&mut self) {
        let Some(player) = self.replay.as_mut() else {
            return;
        };
        // Pausing the plots (button or space) pauses the replay clock too.
        player.paused = self.live.paused;
        for frame in player.due(self.now_ms) {
            self.live.push_frame(&frame);
        }
        if player.finished() && !player.paused {
            let (_, total) = player.progress_secs();
            self.replay_notice = Some(format!(
                "replay of {} ended ({total:.1} s played)",
                player.session_id
            ));
            self.replay = None;
        }
    }

    pub fn push_error(&mut self, message: String) {
        self.error_count += 1;
        self.errors.push(message);
        if self.errors.len() > MAX_ERRORS {
            self.errors.remove(0);
        }
    }

    fn header_ui(&mut self, ui: &mut egui::Ui, actions: &mut Actions) {
        ui.horizontal_wrapped(|ui| {
            ui.heading("gaitcast");
            ui.separator();
            for (i, view) in View::ALL.into_iter().enumerate() {
                let tab = actions.target(
                    view.label(),
                    ui.selectable_label(self.view == view, view.label()),
                );
                if tab.on_hover_text(format!("key {}", i + 1)).clicked() {
                    self.set_view(view);
                }
            }
            ui.separator();
            self.connection_ui(ui);
            if let Some(id) = &self.recording.session_id {
                ui.separator();
                let text = format!("• REC {id} ({} frames)", self.recording.frames_written);
                ui.label(
                    RichText::new(text)
                        .color(Color32::from_rgb(230, 60, 60))
                        .strong(),
                );
            }
        });
        self.replay_bar_ui(ui, actions);
    }

    /// The replay controls (pause, scrub, speed, stop) or the notice that a replay ended.
    fn replay_bar_ui(&mut self, ui: &mut egui::Ui, actions: &mut Actions) {
        if let Some(player) = &self.replay {
            ui.horizontal_wrapped(|ui| {
                let (played, total) = player.progress_secs();
                ui.label(
                    RichText::new(format!("REPLAY {}", player.session_id))
                        .color(crate::widgets::colors::REPLAY)
                        .strong(),
                );
                let label = if player.paused {
                    "Play"
                } else {
                    "Pause replay"
                };
                if actions
                    .target("Pause replay", ui.button(label).on_hover_text("space"))
                    .clicked()
                {
                    actions.replay = Some(ReplayControl::TogglePause);
                }
                let mut position = played;
                ui.spacing_mut().slider_width = 260.0;
                let label = ui.label("position");
                let slider =
                    egui::Slider::new(&mut position, 0.0..=total.max(0.01)).show_value(false);
                let slider =
                    actions.target("Replay position", ui.add(slider).labelled_by(label.id));
                ui.label(format!("{played:.1} / {total:.1} s"));
                if slider.changed() {
                    actions.replay = Some(ReplayControl::Seek {
                        position_secs: position,
                    });
                }
                ui.label("speed");
                for speed in crate::replay::SPEEDS {
                    let text = format!("{speed}x");
                    let button = ui.selectable_label(player.speed == speed, &text);
                    if actions.target(&format!("speed {text}"), button).clicked() {
                        actions.replay = Some(ReplayControl::Speed(speed));
                    }
                }
                if actions
                    .target("Stop replay", ui.button("Stop replay"))
                    .clicked()
                {
                    actions.stop_replay = true;
                }
            });
        } else if let Some(notice) = self.replay_notice.clone() {
            ui.horizontal_wrapped(|ui| {
                ui.label(
                    RichText::new(format!("{notice}: the plots show its last frames"))
                        .color(crate::widgets::colors::REPLAY)
                        .strong(),
                );
                if actions.target("Dismiss", ui.button("Dismiss")).clicked() {
                    self.replay_notice = None;
                    self.live.clear_history();
                }
            });
        }
    }

    fn connection_ui(&self, ui: &mut egui::Ui) {
        if self.connection.connected {
            ui.label(RichText::new("• connected").color(Color32::from_rgb(60, 180, 90)));
        } else {
            let text = if self.connection.opens == 0 {
                "• connecting…"
            } else {
                "• reconnecting…"
            };
            let label = ui.label(RichText::new(text).color(Color32::from_rgb(230, 160, 40)));
            if let Some(reason) = &self.connection.last_close_reason {
                label.on_hover_text(reason);
            }
        }
        ui.label(self.status_texts.latency.as_str());
        ui.label(self.status_texts.fps.as_str());
    }

    /// Remakes the status numbers' texts ([`StatusTexts`]) when they are due.
    fn refresh_status_texts(&mut self, now_ms: f64) {
        let connected = self.connection.connected;
        let texts = &mut self.status_texts;
        let due = texts.refreshed.is_none_or(|(ms, was_connected)| {
            now_ms - ms >= STATUS_REFRESH_MS || now_ms < ms || was_connected != connected
        });
        if !due {
            return;
        }
        texts.refreshed = Some((now_ms, connected));
        texts.latency = match self.live.latency_ms {
            Some(ms) if connected => format!("latency {ms:.0} ms"),
            _ => "latency –".to_string(),
        };
        texts.fps = format!("{:.0} fps", self.fps.fps());
        texts.frames = format!(
            "frames {} · gaps {} · dropped for this client {}",
            self.live.frames_received, self.live.seq_gaps, self.live.frames_dropped_by_server
        );
    }

    fn status_line_ui(&self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            ui.label(self.status_texts.frames.as_str());
            if let Some(model) = &self.live.active_model_id {
                ui.separator();
                ui.label(format!("model {model}"));
            }
            if let Some(notice) = &self.event_notice {
                ui.separator();
                ui.label(notice);
            }
            if let Some(version) = &self.connection.server_version {
                ui.separator();
                ui.label(format!("server {version}"));
            }
            if let Some(last) = self.errors.last() {
                ui.separator();
                let text = format!("! {last}");
                ui.label(RichText::new(text).color(Color32::from_rgb(230, 80, 60)))
                    .on_hover_text(self.errors.join("\n"));
            }
        });
    }

    /// The state summary for the browser test hook (`window.__gaitcast`).
    pub fn hook_summary(&self) -> serde_json::Value {
        use gaitcast_wire::Leg;
        let phase = |leg| self.live.latest(leg).and_then(|s| s.leg.phase);
        let predicting = |leg| {
            self.live
                .latest(leg)
                .is_some_and(|s| s.leg.predicted_now.iter().any(Option::is_some))
        };
        let foot = |leg| format!("{:?}", lacing::foot_state(self.live.leg(leg)));
        let raw = |leg| self.live.latest(leg).map(|s| s.leg.force_raw_counts);
        let still = |leg| fitting::is_still(self.live.leg(leg));
        let quality = |leg| {
            let has_model = self.live.active_model_id.is_some() || predicting(leg);
            // The verdict the Live view shows (no second pass over the history per publish).
            let shown = (self.view == View::Live)
                .then(|| self.live_view.cache.quality(leg, has_model).cloned())
                .flatten();
            let q =
                shown.unwrap_or_else(|| crate::quality::leg_quality(self.live.leg(leg), has_model));
            json!({ "level": format!("{:?}", q.level), "reason": q.reason, "nis": q.nis, "nrmse": q.nrmse })
        };
        let model_evals: std::collections::BTreeMap<&str, Option<f64>> = self
            .models
            .list
            .iter()
            .filter_map(|m| {
                let eval = m.eval.clone()?;
                let eval: gaitcast_wire::ModelEval = serde_json::from_value(eval).ok()?;
                Some((m.id.as_str(), eval.mean.nrmse))
            })
            .collect();
        let mut summary = json!({
            "connected": self.connection.connected,
            "opens": self.connection.opens,
            "view": self.view.label(),
            "frames_received": self.live.frames_received,
            "frames_drawn": self.frames_drawn,
            "last_phase": { "left": phase(Leg::Left), "right": phase(Leg::Right) },
            "predicting": { "left": predicting(Leg::Left), "right": predicting(Leg::Right) },
            "foot_state": { "left": foot(Leg::Left), "right": foot(Leg::Right) },
            "still": { "left": still(Leg::Left), "right": still(Leg::Right) },
            "quality": { "left": quality(Leg::Left), "right": quality(Leg::Right) },
            "model_evals": model_evals,
            "active_model_id": self.live.active_model_id,
            "recording": self.recording.session_id.is_some(),
            "session_id": self.recording.session_id,
            "paused": self.live.paused,
            "history_secs": self.live.history_secs,
            "history_len": self.live.left.len(),
            "replaying": self.replay.as_ref().map(|r| r.session_id.clone()),
            "replay_paused": self.replay.as_ref().map(|r| r.paused),
            "replay_speed": self.replay.as_ref().map(|r| r.speed),
            "replay_position_secs": self.replay.as_ref().map(|r| r.progress_secs().0),
            "replay_notice": self.replay_notice,
            "event_marks": self.event_marks_ms.len(),
            "exports": self.exports,
            "readout": self.live_view.readout,
            "devices": self.live.devices.iter().map(|d| (d.role.as_str(), format!("{:?}", d.state))).collect::<std::collections::BTreeMap<_, _>>(),
            "sessions": self.sessions.list.len(),
            "models": self.models.list.len(),
            "latency_ms": self.live.latency_ms,
            "fps": self.fps.fps(),
            "worst_frame_interval_ms": self.fps.worst_interval_ms,
            "frame_cpu_ms": self.frame_cpu_ms,
            "errors": self.errors,
            "targets": self.targets.iter().map(|(name, r)| (name.clone(), [r.min.x, r.min.y, r.width(), r.height()])).collect::<std::collections::BTreeMap<_, _>>(),
            "error_count": self.error_count,
        });
        // A second object: one json! of every field exceeds the macro recursion limit.
        let more = json!({
            "frame_cpu": self.frame_stats.cpu(),
            "frame_ui": self.frame_stats.ui(),
            // stream frames taken in per drawn frame (the summary's `_ms` fields are counts)
            "frame_intake": self.frame_stats.intake(),
            "renderer": self.renderer,
            "screen": self.stats_key.1,
            "raw_counts": { "left": raw(Leg::Left), "right": raw(Leg::Right) },
            "subject": self.fitting.subject,
            "session_subject": self.sessions.labels.subject,
            "disabled": self.disabled_targets,
        });
        if let (Some(all), serde_json::Value::Object(more)) = (summary.as_object_mut(), more) {
            all.extend(more);
        }
        summary
    }
}
