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
    /// Screen rectangles (egui points = CSS px) of named controls, published in the test
    /// hook so a browser test can click them without guessing coordinates.
    pub targets: Vec<(String, egui::Rect)>,
}

impl Actions {
    /// Publishes `response`'s rectangle under `name` and passes the response on.
    pub fn target(&mut self, name: &str, response: egui::Response) -> egui::Response {
        self.targets.push((name.to_string(), response.rect));
        response
    }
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
    /// Fault switches last sent to the emulator.
    pub emulator_faults: gaitcast_wire::EmulatorFaults,
    pub replay: Option<ReplayPlayer>,
    /// Recent errors, newest last (bounded).
    pub errors: Vec<String>,
    pub error_count: u64,
    pub fps: FpsMeter,
    /// egui's own CPU time for the last frame (ms), set by the web shell.
    pub frame_cpu_ms: Option<f64>,
    pub now_ms: f64,
    pub frames_drawn: u64,
    /// Click targets of the last frame (see [`Actions::targets`]).
    pub targets: Vec<(String, egui::Rect)>,
}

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
            emulator_faults: gaitcast_wire::EmulatorFaults::default(),
            replay: None,
            errors: Vec::new(),
            error_count: 0,
            fps: FpsMeter::default(),
            frame_cpu_ms: None,
            now_ms: 0.0,
            frames_drawn: 0,
            targets: Vec::new(),
        }
    }

    /// One frame: events in, UI, requests out.
    pub fn ui(&mut self, ui: &mut egui::Ui, now_ms: f64) {
        // eframe hands over a Ui without background: paint one so no frame shows the clear
        // colour where panels resize between frames.
        ui.painter()
            .rect_filled(ui.max_rect(), 0.0, ui.visuals().panel_fill);
        self.now_ms = now_ms;
        self.frames_drawn += 1;
        self.fps.tick(now_ms);
        self.pump_transport();
        self.advance_replay();
        self.handle_keys(ui.ctx());
        let mut actions = Actions::default();
        egui::Panel::top("gaitcast_header").show(ui, |ui| self.header_ui(ui, &mut actions));
        egui::Panel::top("gaitcast_devices").show(ui, |ui| {
            device_strip_ui(ui, &self.live, now_ms, self.connection.connected);
        });
        egui::Panel::bottom("gaitcast_status").show(ui, |ui| self.status_line_ui(ui));
        egui::CentralPanel::default().show(ui, |ui| self.view_ui(ui, &mut actions));
        self.perform(actions);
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
            actions,
        };
        match self.view {
            View::Live => live::live_ui(ui, &mut ctx),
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
            self.transport.request(self.calibration_call());
        }
    }

    /// Calibration request, with the fitting view's subject when one is entered.
    fn calibration_call(&self) -> ApiCall {
        let subject = self.fitting.subject.trim();
        ApiCall::Calibration((!subject.is_empty()).then(|| subject.to_string()))
    }

    fn handle_keys(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let pressed = |key: Key| ctx.input(|i| i.key_pressed(key));
        if let Some(view) = View::ALL.into_iter().find(|v| pressed(v.key())) {
            self.set_view(view);
        }
        if pressed(Key::Space) {
            self.live.paused = !self.live.paused;
        }
    }

    fn perform(&mut self, actions: Actions) {
        self.targets = actions.targets;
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
        for call in [
            ApiCall::Status,
            self.calibration_call(),
            ApiCall::ListSessions,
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
                    self.transport.request(ApiCall::ListModels);
                }
            }
            ServerMsg::Recording {
                session_id,
                frames_written,
                ..
            } => {
                let changed = session_id != self.recording.session_id;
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
            ApiCall::Tare(leg) => self.lacing.set_result(*leg, Err(message.to_string())),
            ApiCall::Mount { leg, .. } => self.fitting.set_result(*leg, Err(message.to_string())),
            ApiCall::Train(_) => self.models.train_error = Some(message.to_string()),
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
            }
            ApiCall::Train(_) => {
                let value = parse_value()?;
                self.models.train_error = None;
                self.models.last_job_id = value
                    .get("job_id")
                    .and_then(|v| v.as_str())
                    .map(str::to_string);
            }
            ApiCall::ActivateModel(_) => self.transport.request(ApiCall::ListModels),
            ApiCall::Emulator(_) => {}
            ApiCall::Tare(leg) => {
                self.calibration = Calibration::from_state(parse_calibration(body)?);
                self.lacing
                    .set_result(*leg, Ok("tared: zero offsets stored".to_string()));
            }
            ApiCall::Mount { leg, subject, .. } => {
                // The answer carries the subject's PREVIOUS saved reference (for comparison);
                // the new one is saved in its place.
                self.calibration = Calibration::from_state(parse_calibration(body)?);
                self.fitting
                    .set_result(*leg, Ok(format!("reference saved for {subject}")));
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
        self.replay = Some(ReplayPlayer::new(id, frames, self.now_ms));
        self.set_view(View::Live);
    }

    pub fn stop_replay(&mut self) {
        if self.replay.take().is_some() {
            self.live.clear_history();
        }
    }

    fn advance_replay(&mut self) {
        let Some(player) = self.replay.as_mut() else {
            return;
        };
        for frame in player.due(self.now_ms) {
            if !self.live.paused {
                self.live.push_frame(&frame);
            }
        }
        if player.finished() {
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
        ui.horizontal(|ui| {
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
            if let Some(player) = &self.replay {
                ui.separator();
                let (played, total) = player.progress_secs();
                ui.label(format!(
                    "replaying {} {played:.1}/{total:.1} s",
                    player.session_id
                ));
                if actions
                    .target("Stop replay", ui.button("Stop replay"))
                    .clicked()
                {
                    actions.stop_replay = true;
                }
            }
        });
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
        match self.live.latency_ms {
            Some(ms) if self.connection.connected => ui.label(format!("latency {ms:.0} ms")),
            _ => ui.label("latency –"),
        };
        ui.label(format!("{:.0} fps", self.fps.fps()));
    }

    fn status_line_ui(&self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label(format!(
                "frames {} · gaps {} · dropped for this client {}",
                self.live.frames_received, self.live.seq_gaps, self.live.frames_dropped_by_server
            ));
            if let Some(model) = &self.live.active_model_id {
                ui.separator();
                ui.label(format!("model {model}"));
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
        let phase = |leg| self.live.latest(leg).and_then(|s| s.leg.phase);
        json!({
            "connected": self.connection.connected,
            "opens": self.connection.opens,
            "view": self.view.label(),
            "frames_received": self.live.frames_received,
            "frames_drawn": self.frames_drawn,
            "last_phase": { "left": phase(gaitcast_wire::Leg::Left), "right": phase(gaitcast_wire::Leg::Right) },
            "recording": self.recording.session_id.is_some(),
            "session_id": self.recording.session_id,
            "paused": self.live.paused,
            "history_secs": self.live.history_secs,
            "history_len": self.live.left.len(),
            "replaying": self.replay.as_ref().map(|r| r.session_id.clone()),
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
        })
    }
}
