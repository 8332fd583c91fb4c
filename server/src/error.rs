//! API errors: every 4xx/5xx answer is JSON [`gaitcast_wire::ApiError`] saying what was wrong.

use axum::extract::rejection::PathRejection;
use axum::extract::{FromRequest, Path, Request};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use gaitcast_wire::ApiError;
use serde::de::DeserializeOwned;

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

/// A JSON request body whose errors are [`ApiFailure`]s with line and column. An empty body
/// reads as `{}`, so endpoints whose fields are all optional accept a bare POST.
pub struct JsonBody<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for JsonBody<T> {
    type Rejection = ApiFailure;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let bytes = axum::body::Bytes::from_request(req, state)
            .await
            .map_err(|e| {
                ApiFailure::bad_request(format!("could not read the request body: {e}"))
            })?;
        parse_json_body(&bytes).map(JsonBody)
    }
}

/// Parses a request body as JSON (empty = `{}`), errors naming line and column.
pub fn parse_json_body<T: DeserializeOwned>(bytes: &[u8]) -> ApiResult<T> {
    let text: &[u8] = if bytes.iter().all(u8::is_ascii_whitespace) {
        b"{}"
    } else {
        bytes
    };
    serde_json::from_slice(text).map_err(|e| {
        ApiFailure::bad_request(format!(
            "malformed JSON body at line {}, column {}: {e}",
            e.line(),
            e.column()
        ))
    })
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
    }
}
