//! API errors: every 4xx/5xx answer is JSON [`gaitcast_wire::ApiError`] saying what was wrong.

use axum::extract::rejection::PathRejection;
use axum::extract::{FromRequest, Path, Request};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use gaitcast_wire::ApiError;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::state::AppState;

/// An API failure: HTTP status and a message for the user.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiFailure {
    pub status: StatusCode,
    pub message: String,
}

impl ApiFailure {
    pub fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, message)
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, message)
    }
    pub fn conflict(message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, message)
    }
    pub fn unavailable(message: impl Into<String>) -> Self {
        Self::new(StatusCode::SERVICE_UNAVAILABLE, message)
    }
    /// A server-side failure; the full error chain goes to the log and the answer.
    pub fn internal(err: impl std::fmt::Display) -> Self {
        let message = format!("{err:#}");
        tracing::error!(%message, "internal error answering an API request");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, message)
    }
}

impl IntoResponse for ApiFailure {
    fn into_response(self) -> Response {
        (
            self.status,
            Json(ApiError {
                error: self.message,
            }),
        )
            .into_response()
    }
}

impl From<crate::ids::IdError> for ApiFailure {
    fn from(err: crate::ids::IdError) -> Self {
        Self::bad_request(err.to_string())
    }
}

/// Result of an API handler.
pub type ApiResult<T> = Result<T, ApiFailure>;

/// A JSON request body whose errors are [`ApiFailure`]s naming what was wrong: 400 for
/// malformed JSON (line and column), a body that is not an object, or a field the endpoint
/// does not know (named); 413 over the body limit; 408 when the client stops sending before
/// the body is complete. An empty body reads as `{}`, so endpoints whose fields are all
/// optional accept a bare POST. (The content type is checked before: crate::auth.)
pub struct JsonBody<T>(pub T);

impl<T: DeserializeOwned + Serialize> FromRequest<AppState> for JsonBody<T> {
    type Rejection = ApiFailure;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        let timeout = state.config.request_read_timeout;
        let read = axum::body::Bytes::from_request(req, state);
        let bytes = match tokio::time::timeout(timeout, read).await {
            Err(_) => {
                return Err(ApiFailure::new(
                    StatusCode::REQUEST_TIMEOUT,
                    format!("the request body did not arrive within {timeout:?}"),
                ))
            }
            Ok(Err(e)) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                return Err(ApiFailure::new(
                    StatusCode::PAYLOAD_TOO_LARGE,
                    format!(
                        "the request body is larger than the {} bytes API bodies may have",
                        state.config.max_body_bytes
                    ),
                ))
            }
            Ok(Err(e)) => {
                return Err(ApiFailure::bad_request(format!(
                    "could not read the request body: {e}"
                )))
            }
            Ok(Ok(b)) => b,
        };
        parse_json_body(&bytes).map(JsonBody)
    }
}

/// Parses a request body as a JSON object of `T` (empty = `{}`): errors name line and column
/// of malformed JSON, and any field `T` does not have.
pub fn parse_json_body<T: DeserializeOwned + Serialize>(bytes: &[u8]) -> ApiResult<T> {
    let text: &[u8] = if bytes.iter().all(u8::is_ascii_whitespace) {
        b"{}"
    } else {
        bytes
    };
    let value: serde_json::Value = serde_json::from_slice(text).map_err(|e| {
        ApiFailure::bad_request(format!(
            "malformed JSON body at line {}, column {}: {e}",
            e.line(),
            e.column()
        ))
    })?;
    if !value.is_object() {
        return Err(ApiFailure::bad_request(format!(
            "the request body must be a JSON object {{...}}, not {}",
            json_kind(&value)
        )));
    }
    let parsed: T = serde_json::from_value(value.clone())
        .map_err(|e| ApiFailure::bad_request(format!("bad request body: {e}")))?;
    // Every field of the request types serialises (none is skipped), so a key of the body
    // that is missing from the round trip is one the endpoint does not know.
    let known = serde_json::to_value(&parsed).map_err(ApiFailure::internal)?;
    if let Some(path) = unknown_field(&value, &known, "") {
        return Err(ApiFailure::bad_request(format!(
            "unknown field `{path}` in the request body{}",
            known_fields_hint(&known, &path)
        )));
    }
    Ok(parsed)
}

fn json_kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "an array",
        serde_json::Value::Object(_) => "an object",
    }
}

/// The first key of `given` (dotted path) that `known` does not have, recursing into objects.
fn unknown_field(given: &serde_json::Value, known: &serde_json::Value, at: &str) -> Option<String> {
    let (serde_json::Value::Object(g), serde_json::Value::Object(k)) = (given, known) else {
        return None;
    };
    for (key, value) in g {
        let path = if at.is_empty() {
            key.clone()
        } else {
            format!("{at}.{key}")
        };
        match k.get(key) {
            None => return Some(path),
            Some(inner) => {
                if let Some(p) = unknown_field(value, inner, &path) {
                    return Some(p);
                }
            }
        }
    }
    None
}

/// "; known fields: a, b" for the object that holds `path`'s last key.
fn known_fields_hint(known: &serde_json::Value, path: &str) -> String {
    let mut obj = known;
    let parts: Vec<&str> = path.split('.').collect();
    for part in &parts[..parts.len().saturating_sub(1)] {
        match obj.get(part) {
            Some(next) => obj = next,
            None => return String::new(),
        }
    }
    match obj.as_object() {
        Some(map) => format!(
            "; known fields: {}",
            map.keys().cloned().collect::<Vec<_>>().join(", ")
        ),
        None => String::new(),
    }
}

/// The `{id}` path parameter, validated as an id of `kind`.
pub fn path_id(kind: &'static str, path: Result<Path<String>, PathRejection>) -> ApiResult<String> {
    let Path(id) =
        path.map_err(|e| ApiFailure::bad_request(format!("bad {kind} id in the path: {e}")))?;
    crate::ids::validate_id(kind, &id)?;
    Ok(id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_body_reads_as_defaults_and_bad_json_names_its_column() {
        let labels: gaitcast_wire::SessionLabels = parse_json_body(b"  \n").expect("empty body");
        assert_eq!(labels, gaitcast_wire::SessionLabels::default());
        let err = parse_json_body::<gaitcast_wire::SessionLabels>(b"{\"subject\": 3").unwrap_err();
        assert_eq!(err.status, StatusCode::BAD_REQUEST);
        assert!(err.message.contains("line 1, column"), "{}", err.message);
        let err = parse_json_body::<gaitcast_wire::SessionLabels>(b"[]").unwrap_err();
        assert!(err.message.contains("an array"), "{}", err.message);
        let err =
            parse_json_body::<gaitcast_wire::SessionLabels>(b"{\"subjekt\":\"s01\"}").unwrap_err();
        assert!(err.message.contains("`subjekt`"), "{}", err.message);
        let err = parse_json_body::<gaitcast_wire::EmulatorRequest>(
            b"{\"faults\":{\"garbage\":true,\"fire\":true}}",
        )
        .unwrap_err();
        assert!(err.message.contains("`faults.fire`"), "{}", err.message);
        let ok: gaitcast_wire::EmulatorRequest =
            parse_json_body(b"{\"faults\":{\"garbage\":true},\"speed_mph\":2.5}").expect("known");
        assert_eq!(ok.speed_mph, Some(2.5));
    }
}
