//! Access token check for `/api` and `/ws` (required when serving beyond loopback).
//!
//! A request carries the token as `Authorization: Bearer <token>` or `?token=<token>`
//! (browsers cannot set headers on a websocket, so the dashboard uses the query form).

use axum::extract::{Request, State};
use axum::http::{header, StatusCode};
use axum::middleware::Next;
use axum::response::Response;

use crate::error::ApiFailure;
use crate::state::AppState;

/// Middleware: passes the request on when no token is configured or the token matches.
pub async fn require_token(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiFailure> {
    let Some(expected) = state.config.token.as_deref() else {
        return Ok(next.run(req).await);
    };
    let from_header = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::to_string);
    let from_query = req.uri().query().and_then(token_from_query);
    match from_header.or(from_query) {
        Some(given) if constant_time_eq(given.as_bytes(), expected.as_bytes()) => Ok(next.run(req).await),
        Some(_) => Err(ApiFailure::new(StatusCode::UNAUTHORIZED, "wrong access token")),
        None => Err(ApiFailure::new(
            StatusCode::UNAUTHORIZED,
            "this server needs an access token: send `Authorization: Bearer <token>` or add `?token=<token>`",
        )),
    }
}

/// The `token` parameter of a query string, percent-decoded.
pub fn token_from_query(query: &str) -> Option<String> {
    query.split('&').find_map(|pair| {
        let value = pair.strip_prefix("token=")?;
        Some(percent_decode(value))
    })
}

fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |b: u8| (b as char).to_digit(16);
        match bytes[i] {
            b'%' if i + 2 < bytes.len() => match (hex(bytes[i + 1]), hex(bytes[i + 2])) {
                (Some(h), Some(l)) => {
                    out.push((h * 16 + l) as u8);
                    i += 3;
                    continue;
                }
                _ => out.push(b'%'),
            },
            b'+' => out.push(b' '),
            b => out.push(b),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Compares without an early exit on the first differing byte.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn token_is_read_from_the_query() {
        assert_eq!(token_from_query("a=1&token=s%3Dx&b=2"), Some("s=x".into()));
        assert_eq!(token_from_query("token=abc"), Some("abc".into()));
        assert_eq!(token_from_query("tokens=abc"), None);
        assert_eq!(token_from_query("token=50%"), Some("50%".into()));
        assert!(constant_time_eq(b"abc", b"abc"));
        assert!(!constant_time_eq(b"abc", b"abd"));
        assert!(!constant_time_eq(b"abc", b"ab"));
    }
}
