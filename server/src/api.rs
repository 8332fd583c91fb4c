//! The JSON API under `/api` (docs/api.md). Every failure is a 4xx/5xx with
//! [`gaitcast_wire::ApiError`] JSON.

use axum::extract::rejection::PathRejection;
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use gaitcast_recording::{Recording, SessionMeta};
use gaitcast_wire::{
    CalibrationState, ClearMountRequest, CreatedId, DeviceHealth, EmulatorRequest, ModelSummary,
    MountRequest, ServerMsg, ServerStatus, SessionLabels, SessionSummary, TareRequest,
    TrainRequest, UserEvent, UserEventRecorded, WIRE_VERSION,
};
use serde::Deserialize;

use crate::calibration::CalibrationError;
use crate::download::Format;
use crate::error::{path_id, ApiFailure, ApiResult, JsonBody};
use crate::models::{spawn_training, ModelError, TrainSource};
use crate::recorder::{RecorderError, StartContext, Stopped};
use crate::source::SourceError;
use crate::state::AppState;

/// The `/api` routes (to be nested under `/api`).
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/status", get(status))
        .route("/devices", get(devices))
        .route("/emulator", post(emulator))
        .route("/sessions", get(list_sessions).post(start_session))
        .route("/sessions/{id}", axum::routing::delete(delete_session))
        .route("/sessions/{id}/stop", post(stop_session))
        .route("/sessions/{id}/download", get(download_session))
        .route("/events", post(user_event))
        .route("/models", get(list_models).post(train_model))
        .route("/models/{id}/activate", post(activate_model))
        .route("/calibration", get(calibration))
        .route("/calibration/tare", post(tare))
        .route("/calibration/mount", post(mount))
        .route("/calibration/mount/clear", post(clear_mount))
        .fallback(unknown_route)
        .method_not_allowed_fallback(method_not_allowed)
}

async fn unknown_route(uri: Uri) -> ApiFailure {
    ApiFailure::not_found(format!("no API endpoint {}; see docs/api.md", uri.path()))
}

async fn method_not_allowed(method: axum::http::Method, uri: Uri) -> ApiFailure {
    ApiFailure::new(
        StatusCode::METHOD_NOT_ALLOWED,
        format!("{method} is not allowed on {}; see docs/api.md", uri.path()),
    )
}

/// Runs blocking file work off the async workers.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(ApiFailure::internal)?
}

async fn status(State(s): State<AppState>) -> Json<ServerStatus> {
    let recording = s.recorder.status();
    Json(ServerStatus {
        server_version: env!("CARGO_PKG_VERSION").to_string(),
        wire_version: WIRE_VERSION,
        source: s.source.describe(),
        active_model_id: s.models.active_id(),
        recording_session_id: recording.as_ref().map(|r| r.id.clone()),
        uptime_secs: s.started.elapsed().as_secs_f64(),
        horizon_ms: s.config.horizon_ms,
        ws_clients: s.hub.client_count(),
        frames: s.hub.published(),
        recording_status: recording.as_ref().map(|r| {
            if r.error.is_some() {
                "failed"
            } else {
                "recording"
            }
            .to_string()
        }),
        recording_error: recording.and_then(|r| r.error),
        live_adaptation: s.config.adapt,
    })
}

async fn devices(State(s): State<AppState>) -> Json<Vec<DeviceHealth>> {
    Json(s.source.health())
}

async fn emulator(
    State(s): State<AppState>,
    JsonBody(req): JsonBody<EmulatorRequest>,
) -> ApiResult<Json<EmulatorRequest>> {
    s.source.control(&req).map_err(|e| match e {
        SourceError::NotEmulated(_) => ApiFailure::conflict(e.to_string()),
        SourceError::Refused(_) => ApiFailure::bad_request(e.to_string()),
    })?;
    Ok(Json(req))
}

// ---- sessions ----

async fn list_sessions(State(s): State<AppState>) -> ApiResult<Json<Vec<SessionSummary>>> {
    let recorder = s.recorder.clone();
    blocking(move || {
        let mut listing =
            gaitcast_recording::list_sessions(recorder.root(), Some(recorder.live_sessions()))
                .map_err(ApiFailure::internal)?;
        for (path, err) in &listing.unreadable {
            tracing::warn!(path = %path.display(), error = %err, "unreadable session folder");
        }
        let live = recorder.status();
        for summary in &mut listing.sessions {
            if let Some(error) = recorder.failure_of(&summary.id) {
                summary.status = "failed".into();
                summary.error = Some(error);
            }
            if let Some(r) = live.as_ref().filter(|r| r.id == summary.id) {
                // Rows the writer has taken, not what reached the file yet.
                summary.frames = r.written;
                summary.duration_secs = r.written as f64 / gaitcast_wire::FRAME_RATE_HZ;
            }
        }
        Ok(Json(listing.sessions))
    })
    .await
}

fn publish_recording_state(s: &AppState) {
    let (session_id, frames_written) = match s.recorder.status() {
        Some(r) => (Some(r.id), r.written),
        None => (None, 0),
    };
    s.hub.event(ServerMsg::Recording {
        v: WIRE_VERSION,
        session_id,
        frames_written,
    });
}

async fn start_session(
    State(s): State<AppState>,
    JsonBody(labels): JsonBody<SessionLabels>,
) -> ApiResult<(StatusCode, Json<CreatedId>)> {
    let ctx = StartContext {
        labels,
        devices: s.source.health(),
        calibration: serde_json::to_value(s.calibration.state()).map_err(ApiFailure::internal)?,
        model_id: s.models.active_id(),
    };
    let recorder = s.recorder.clone();
    let id = blocking(move || {
        recorder
            .start(ctx, gaitcast_wire::now_ms())
            .map_err(|e| match e {
                RecorderError::AlreadyRecording(_) | RecorderError::Starting => {
                    ApiFailure::conflict(e.to_string())
                }
                RecorderError::NoSpace { .. } => {
                    ApiFailure::new(StatusCode::INSUFFICIENT_STORAGE, e.to_string())
                }
                other => ApiFailure::internal(other),
            })
    })
    .await?;
    publish_recording_state(&s);
    Ok((StatusCode::CREATED, Json(CreatedId { id })))
}

async fn stop_session(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
) -> ApiResult<Json<SessionSummary>> {
    let id = path_id("session", path)?;
    let recorder = s.recorder.clone();
    let summary = blocking(move || {
        let stopped = recorder.stop(&id).map_err(|e| match e {
            RecorderError::NotRecording(_) => ApiFailure::conflict(e.to_string()),
            other => ApiFailure::internal(other),
        })?;
        let (id, failure) = match stopped {
            Stopped::Complete(meta) => (meta.id, None),
            Stopped::Failed { id, error } => (id, Some(error)),
        };
        let dir = recorder.root().join(&id);
        let mut summary = Recording::open(&dir).map(|r| r.summary()).map_err(|e| {
            ApiFailure::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                format!("session {id} stopped but cannot be read back: {e}"),
            )
        })?;
        if let Some(error) = failure {
            summary.status = "failed".into();
            summary.error = Some(error);
        }
        Ok(summary)
    })
    .await?;
    publish_recording_state(&s);
    Ok(Json(summary))
}

/// `POST /api/events`: a user event ("mark event") into the session being recorded.
async fn user_event(
    State(s): State<AppState>,
    JsonBody(event): JsonBody<UserEvent>,
) -> ApiResult<(StatusCode, Json<UserEventRecorded>)> {
    let label = if event.label.trim().is_empty() {
        "mark".to_string()
    } else {
        event.label.trim().to_string()
    };
    let session_id = s.recorder.mark_event(&label).map_err(|e| match e {
        RecorderError::Idle => ApiFailure::conflict(e.to_string()),
        other => ApiFailure::new(StatusCode::SERVICE_UNAVAILABLE, other.to_string()),
    })?;
    Ok((
        StatusCode::ACCEPTED,
        Json(UserEventRecorded { session_id, label }),
    ))
}

/// The checked metadata of session `id` (validated), 404 if there is none, 422 if it
/// cannot be read.
fn session_meta(s: &AppState, id: &str) -> ApiResult<(std::path::PathBuf, SessionMeta)> {
    let dir = gaitcast_recording::session_dir(s.recorder.root(), id)
        .map_err(|e| ApiFailure::bad_request(e.to_string()))?;
    if !dir.join(gaitcast_recording::META_FILE).is_file() {
        return Err(ApiFailure::not_found(format!("no session {id:?}")));
    }
    let meta = gaitcast_recording::read_checked_meta(&dir, Some(s.recorder.live_sessions()))
        .map_err(|e| unreadable(id, &e))?;
    Ok((dir, meta))
}

fn unreadable(id: &str, e: &gaitcast_recording::RecordingError) -> ApiFailure {
    ApiFailure::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        format!("session {id} cannot be read: {e}"),
    )
}

#[derive(Deserialize)]
struct DownloadQuery {
    format: Option<String>,
}

async fn download_session(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
    query: Result<Query<DownloadQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let id = path_id("session", path)?;
    let Query(query) =
        query.map_err(|e| ApiFailure::bad_request(format!("bad query string: {e}")))?;
    let format = query.format.unwrap_or_else(|| "csv".into());
    let format = match format.as_str() {
        "csv" => Format::Csv,
        "mcap" => Format::Mcap,
        "zip" => Format::Zip,
        "c3d" => Format::C3d,
        "sto" => Format::Sto,
        other => {
            return Err(ApiFailure::bad_request(format!(
                "unknown download format {other:?}; use csv, mcap, zip, c3d or sto"
            )))
        }
    };
    let (dir, meta) = {
        let s = s.clone();
        let id = id.clone();
        blocking(move || session_meta(&s, &id)).await?
    };
    let (report, body) =
        crate::download::start(dir, meta, format, s.recorder.root().to_path_buf()).await?;
    let disposition = format!("attachment; filename=\"{id}.{}\"", format.ext());
    let mut response = (
        [
            (header::CONTENT_TYPE, format.content_type().to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        body,
    )
        .into_response();
    let headers = response.headers_mut();
    headers.insert("x-gaitcast-rows", report.rows.into());
    headers.insert("x-gaitcast-damaged-rows", report.damaged_rows.into());
    if report.damaged_rows > 0 {
        tracing::warn!(session = %id, damaged_rows = report.damaged_rows, "download leaves out damaged rows");
    }
    Ok(response)
}

async fn delete_session(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
) -> ApiResult<StatusCode> {
    let id = path_id("session", path)?;
    if s.recorder.current_id().is_some_and(|rec_id| rec_id == id) {
        return Err(ApiFailure::conflict(format!(
            "session {id} is recording; stop it before deleting it"
        )));
    }
    let state = s.clone();
    blocking(move || {
        let dir = gaitcast_recording::session_dir(state.recorder.root(), &id)
            .map_err(|e| ApiFailure::bad_request(e.to_string()))?;
        if !dir.join(gaitcast_recording::META_FILE).is_file() {
            return Err(ApiFailure::not_found(format!("no session {id:?}")));
        }
        std::fs::remove_dir_all(&dir).map_err(|e| {
            ApiFailure::internal(format!("could not delete {}: {e}", dir.display()))
        })?;
        Ok(StatusCode::NO_CONTENT)
    })
    .await
}

// ---- models ----

fn model_failure(e: ModelError) -> ApiFailure {
    match e {
        ModelError::Unknown(_) => ApiFailure::not_found(e.to_string()),
        ModelError::Load { .. } => ApiFailure::new(StatusCode::UNPROCESSABLE_ENTITY, e.to_string()),
        // Not text at all (garbage bytes): as unusable as a model that does not parse.
        ModelError::Io { ref source, .. } if source.kind() == std::io::ErrorKind::InvalidData => {
            ApiFailure::new(StatusCode::UNPROCESSABLE_ENTITY, e.to_string())
        }
        ModelError::BadId(_) => ApiFailure::bad_request(e.to_string()),
        ModelError::NoTrainer(_) => ApiFailure::unavailable(e.to_string()),
        other => ApiFailure::internal(other),
    }
}

async fn list_models(State(s): State<AppState>) -> ApiResult<Json<Vec<ModelSummary>>> {
    let models = s.models.clone();
    blocking(move || {
        let mut list = models.list();
        for m in &mut list {
            m.error = model_file_error(models.dir(), &m.id);
        }
        Ok(Json(list))
    })
    .await
}

/// Why `<dir>/<id>.json` cannot be a model (unreadable, not JSON, not an object), if so. A
/// cheap check for the listing; activating loads it fully.
fn model_file_error(dir: &std::path::Path, id: &str) -> Option<String> {
    let path = dir.join(format!("{id}.json"));
    let check = || -> Result<(), String> {
        let file = std::fs::File::open(&path).map_err(|e| e.to_string())?;
        let value: serde_json::Value = serde_json::from_reader(std::io::BufReader::new(file))
            .map_err(|e| format!("not valid JSON (truncated or damaged?): {e}"))?;
        if value.is_object() {
            Ok(())
        } else {
            Err("not a JSON object".into())
        }
    };
    check()
        .err()
        .map(|e| format!("model file {} cannot be used: {e}", path.display()))
}

async fn train_model(
    State(s): State<AppState>,
    JsonBody(req): JsonBody<TrainRequest>,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    if req.sessions.is_empty() {
        return Err(ApiFailure::bad_request(
            "`sessions` is empty: name the recorded sessions to train from",
        ));
    }
    for id in &req.sessions {
        let dir = gaitcast_recording::session_dir(s.recorder.root(), id)
            .map_err(|e| ApiFailure::bad_request(e.to_string()))?;
        if !dir.join(gaitcast_recording::META_FILE).is_file() {
            return Err(ApiFailure::not_found(format!(
                "no session {id:?} to train from"
            )));
        }
        if s.recorder.current_id().is_some_and(|rec| &rec == id) {
            return Err(ApiFailure::conflict(format!(
                "session {id} is still recording; stop it first"
            )));
        }
    }
    let job_id = s.models.next_job_id();
    let source = TrainSource::Sessions {
        recordings_dir: s.recorder.root().to_path_buf(),
        ids: req.sessions,
        library: req.library.unwrap_or(false),
    };
    spawn_training(
        s.models.clone(),
        s.hub.clone(),
        job_id.clone(),
        source,
        req.activate.unwrap_or(true),
        s.config.horizon_ms,
    )
    .map_err(model_failure)?;
    Ok((
        StatusCode::ACCEPTED,
        Json(serde_json::json!({ "job_id": job_id })),
    ))
}

async fn activate_model(
    State(s): State<AppState>,
    path: Result<Path<String>, PathRejection>,
) -> ApiResult<Json<ModelSummary>> {
    let id = path_id("model", path)?;
    let models = s.models.clone();
    let summary = blocking(move || {
        models.activate(&id).map_err(model_failure)?;
        models
            .list()
            .into_iter()
            .find(|m| m.id == id)
            .ok_or_else(|| ApiFailure::not_found(format!("no model {id:?}")))
    })
    .await?;
    Ok(Json(summary))
}

// ---- calibration ----

fn calibration_failure(e: CalibrationError) -> ApiFailure {
    match e {
        CalibrationError::NotEnoughData { .. }
        | CalibrationError::NotStill { .. }
        | CalibrationError::NotOffGround { .. } => ApiFailure::conflict(e.to_string()),
        CalibrationError::BadSubject(_) => ApiFailure::bad_request(e.to_string()),
        other => ApiFailure::internal(other),
    }
}

/// Stores the new calibration in the recording session's metadata too.
fn calibration_changed(s: &AppState, state: &CalibrationState) {
    match serde_json::to_value(state) {
        Ok(v) => s.recorder.set_calibration(v),
        Err(e) => tracing::error!(error = %e, "calibration not serialisable"),
    }
}

#[derive(Deserialize)]
struct CalibrationQuery {
    subject: Option<String>,
}

async fn calibration(
    State(s): State<AppState>,
    query: Result<Query<CalibrationQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Json<CalibrationState>> {
    let Query(query) =
        query.map_err(|e| ApiFailure::bad_request(format!("bad query string: {e}")))?;
    match query.subject {
        Some(subject) => {
            let cal = s.calibration.clone();
            blocking(move || {
                let state = cal.select_subject(&subject).map_err(calibration_failure)?;
                persist_calibration(&cal);
                Ok(Json(state))
            })
            .await
        }
        None => Ok(Json(s.calibration.state())),
    }
}

/// Saves the calibration in use for the next start; a failure is logged, not fatal (the
/// calibration itself was taken).
fn persist_calibration(cal: &crate::calibration::Calibration) {
    if let Err(e) = cal.persist() {
        tracing::error!(error = %e, "calibration not saved: a restart will lose it");
    }
}

async fn tare(
    State(s): State<AppState>,
    JsonBody(req): JsonBody<TareRequest>,
) -> ApiResult<Json<CalibrationState>> {
    let cal = s.calibration.clone();
    let state = blocking(move || {
        let state = cal
            .tare(&req, gaitcast_wire::now_ms())
            .map_err(calibration_failure)?;
        persist_calibration(&cal);
        Ok(state)
    })
    .await?;
    calibration_changed(&s, &state);
    Ok(Json(state))
}

async fn mount(
    State(s): State<AppState>,
    JsonBody(req): JsonBody<MountRequest>,
) -> ApiResult<Json<CalibrationState>> {
    let cal = s.calibration.clone();
    let state = blocking(move || {
        let state = cal
            .mount(&req, gaitcast_wire::now_ms())
            .map_err(calibration_failure)?;
        persist_calibration(&cal);
        Ok(state)
    })
    .await?;
    calibration_changed(&s, &state);
    Ok(Json(state))
}

/// `POST /api/calibration/mount/clear`: forgets a leg's mount reference (and, with a
/// subject, that subject's saved one).
async fn clear_mount(
    State(s): State<AppState>,
    JsonBody(req): JsonBody<ClearMountRequest>,
) -> ApiResult<Json<CalibrationState>> {
    let cal = s.calibration.clone();
    let state = blocking(move || {
        let state = cal.clear_mount(&req).map_err(calibration_failure)?;
        persist_calibration(&cal);
        Ok(state)
    })
    .await?;
    calibration_changed(&s, &state);
    Ok(Json(state))
}
