//! Who may talk to the server (docs/api.md, "Security model").
//!
//! [`browser_trust`] runs on every request:
//! - the `Host` must be a loopback name, the bound address, or a name given with
//!   `--allow-host` (a page on `http://evil.example` whose name was re-pointed at 127.0.0.1,
//!   "DNS rebinding", is refused with 421);
//! - a state-changing request (anything but GET/HEAD/OPTIONS) and the `/ws` upgrade must come
//!   from the server's own origin or one given with `--allow-origin` when they carry an
//!   `Origin` (browsers always send it on these); `Origin: null` is refused (403);
//! - an `/api` request with a body must say `Content-Type: application/json` (415) and stay
//!   under the body limit (413).
//!
//! [`require_token`] runs on `/api` and `/ws` when the server has a token: it is taken from an
//! `Authorization: Bearer` header (scripts) or the session cookie. The token travels in a URL
//! only once: `GET /?token=T` sets the cookie (HttpOnly, SameSite=Strict) and redirects to
//! `/`, so it leaves the address bar and the history.

use std::net::IpAddr;

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::config::ServeConfig;
use crate::error::ApiFailure;
use crate::state::AppState;

/// The host name of a `Host` header (lower case, brackets and port removed).
pub fn host_name(host: &str) -> Option<String> {
    let host = host.trim();
    let name = if let Some(rest) = host.strip_prefix('[') {
        rest.split_once(']')?.0
    } else {
        match host.rsplit_once(':') {
            Some((name, port)) if port.chars().all(|c| c.is_ascii_digit()) => name,
            _ => host,
        }
    };
    (!name.is_empty()).then(|| name.to_ascii_lowercase())
}

/// Whether `name` (from [`host_name`]) may be used to reach this server.
pub fn host_allowed(config: &ServeConfig, name: &str) -> bool {
    if name == "localhost" || name.ends_with(".localhost") {
        return true;
    }
    if let Ok(ip) = name.parse::<IpAddr>() {
        // An address cannot be re-pointed by DNS; bound to all interfaces, any of ours works.
        return ip.is_loopback() || ip == config.bind || config.bind.is_unspecified();
    }
    config
        .allow_hosts
        .iter()
        .any(|h| h.eq_ignore_ascii_case(name))
}

/// `scheme://host` with the scheme's default port removed, lower case.
fn normalise_origin(origin: &str) -> String {
    let o = origin.trim().trim_end_matches('/').to_ascii_lowercase();
    if let Some(rest) = o.strip_prefix("http://") {
        format!("http://{}", rest.strip_suffix(":80").unwrap_or(rest))
    } else if let Some(rest) = o.strip_prefix("https://") {
        format!("https://{}", rest.strip_suffix(":443").unwrap_or(rest))
    } else {
        o
    }
}

/// Why an `Origin` is refused, or `None` when it is the server's own or allowed.
pub fn origin_refusal(config: &ServeConfig, origin: &str, host: &str) -> Option<String> {
    if origin.trim() == "null" {
        return Some(
            "requests from an opaque origin (`Origin: null`: a sandboxed page or a local file) \
             may not control this server"
                .into(),
        );
    }
    let scheme = if config.tls.is_some() {
        "https"
    } else {
        "http"
    };
    let given = normalise_origin(origin);
    if given == normalise_origin(&format!("{scheme}://{host}")) {
        return None;
    }
    if config
        .allow_origins
        .iter()
        .any(|o| normalise_origin(o) == given)
    {
        return None;
    }
    Some(format!(
        "requests from origin {origin:?} may not control this server (only its own origin \
         {scheme}://{host}; allow others with --allow-origin)"
    ))
}

fn is_state_changing(method: &Method) -> bool {
    !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS)
}

fn is_ws_upgrade(headers: &HeaderMap) -> bool {
    headers
        .get(header::UPGRADE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.eq_ignore_ascii_case("websocket"))
}

/// Whether a request carries a body (a length above zero, or chunked).
fn has_body(headers: &HeaderMap) -> bool {
    headers.contains_key(header::TRANSFER_ENCODING)
        || content_length(headers).is_some_and(|n| n > 0)
}

fn content_length(headers: &HeaderMap) -> Option<u64> {
    headers
        .get(header::CONTENT_LENGTH)?
        .to_str()
        .ok()?
        .trim()
        .parse()
        .ok()
}

/// `application/json`, with or without parameters (`; charset=utf-8`).
fn is_json(content_type: &str) -> bool {
    content_type
        .split(';')
        .next()
        .is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json"))
}

/// Middleware on every route: Host allowlist, Origin check, content type and body size.
pub async fn browser_trust(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiFailure> {
    check_request(&state.config, &req)?;
    Ok(next.run(req).await)
}

/// The checks of [`browser_trust`], for one request.
pub fn check_request(config: &ServeConfig, req: &Request) -> Result<(), ApiFailure> {
    let headers = req.headers();
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .map(str::to_string)
        .or_else(|| req.uri().authority().map(|a| a.as_str().to_string()))
        .ok_or_else(|| ApiFailure::bad_request("the request has no Host header"))?;
    let name = host_name(&host)
        .ok_or_else(|| ApiFailure::bad_request(format!("malformed Host header {host:?}")))?;
    if !host_allowed(config, &name) {
        return Err(ApiFailure::new(
            StatusCode::MISDIRECTED_REQUEST,
            format!(
                "this server does not answer to the name {name:?} (loopback names and the \
                 bound address only; add names with --allow-host)"
            ),
        ));
    }
    if is_state_changing(req.method()) || is_ws_upgrade(headers) {
        if let Some(origin) = headers.get(header::ORIGIN) {
            let origin = origin.to_str().unwrap_or("<not text>");
            if let Some(why) = origin_refusal(config, origin, &host) {
                return Err(ApiFailure::new(StatusCode::FORBIDDEN, why));
            }
        }
    }
    if !req.uri().path().starts_with("/api") || !has_body(headers) {
        return Ok(());
    }
    if let Some(n) = content_length(headers) {
        if n > config.max_body_bytes as u64 {
            return Err(ApiFailure::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                format!(
                    "the request body is {n} bytes; API bodies are at most {} bytes",
                    config.max_body_bytes
                ),
            ));
        }
    }
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok());
    match content_type {
        Some(t) if is_json(t) => Ok(()),
        other => Err(ApiFailure::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            format!(
                "request bodies must be JSON with `Content-Type: application/json` (got {})",
                other.map_or_else(|| "no Content-Type".to_string(), |t| format!("{t:?}"))
            ),
        )),
    }
}

/// The name of the token cookie of the server listening on `port` (cookies are shared by
/// every port of a host, so two servers on one machine need different names).
pub fn cookie_name(port: u16) -> String {
    format!("gaitcast_token_{port}")
}

/// The value of cookie `name` in the request's `Cookie` headers.
fn cookie(headers: &HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|pair| {
            let (k, v) = pair.trim().split_once('=')?;
            (k == name).then(|| v.trim().to_string())
        })
}

/// Middleware on `/api` and `/ws`: passes the request on when no token is configured or the
/// request carries it (Bearer header or cookie).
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
    let from_cookie = cookie(req.headers(), &cookie_name(state.local_addr.port()));
    match from_header.or(from_cookie) {
        Some(given) if constant_time_eq(given.as_bytes(), expected.as_bytes()) => {
            Ok(next.run(req).await)
        }
        Some(_) => Err(ApiFailure::new(
            StatusCode::UNAUTHORIZED,
            "wrong access token",
        )),
        None if req.uri().query().and_then(token_from_query).is_some() => Err(ApiFailure::new(
            StatusCode::UNAUTHORIZED,
            "the access token is not accepted in an API or websocket URL: send \
                 `Authorization: Bearer <token>`, or open the dashboard once as /?token=<token> \
                 (it sets a cookie)",
        )),
        None => Err(ApiFailure::new(
            StatusCode::UNAUTHORIZED,
            "this server needs an access token: send `Authorization: Bearer <token>`, or open \
             the dashboard once as /?token=<token>",
        )),
    }
}

/// `GET /?token=T`: with the right token, set the cookie and redirect to the same page without
/// the token; `None` when the page URL carries no token (serve the page as usual).
pub fn page_login(state: &AppState, path: &str, query: Option<&str>) -> Option<Response> {
    let expected = state.config.token.as_deref()?;
    let query = query?;
    let given = token_from_query(query)?;
    if !constant_time_eq(given.as_bytes(), expected.as_bytes()) {
        return Some(
            ApiFailure::new(StatusCode::UNAUTHORIZED, "wrong access token in the URL")
                .into_response(),
        );
    }
    let rest: Vec<&str> = query
        .split('&')
        .filter(|p| !p.starts_with("token=") && !p.is_empty())
        .collect();
    let location = if rest.is_empty() {
        path.to_string()
    } else {
        format!("{path}?{}", rest.join("&"))
    };
    let secure = if state.config.tls.is_some() {
        "; Secure"
    } else {
        ""
    };
    let cookie = format!(
        "{}={expected}; Path=/; HttpOnly; SameSite=Strict{secure}",
        cookie_name(state.local_addr.port())
    );
    Some(
        (
            StatusCode::SEE_OTHER,
            [
                (header::LOCATION, location),
                (header::SET_COOKIE, cookie),
                (header::CACHE_CONTROL, "no-store".to_string()),
            ],
        )
            .into_response(),
    )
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

    #[test]
    fn host_names_and_origins() {
        assert_eq!(host_name("[::1]:8080").as_deref(), Some("::1"));
        assert_eq!(host_name("LocalHost:80").as_deref(), Some("localhost"));
        assert_eq!(host_name("127.0.0.1").as_deref(), Some("127.0.0.1"));
        let mut c = ServeConfig::default();
        assert!(host_allowed(&c, "localhost"));
        assert!(host_allowed(&c, "127.0.0.1"));
        assert!(host_allowed(&c, "::1"));
        assert!(!host_allowed(&c, "evil.example"));
        assert!(!host_allowed(&c, "10.0.0.5"));
        c.allow_hosts.push("lab-pc".into());
        assert!(host_allowed(&c, "lab-pc"));
        assert_eq!(
            origin_refusal(&c, "http://127.0.0.1:8080", "127.0.0.1:8080"),
            None
        );
        assert_eq!(origin_refusal(&c, "http://localhost", "localhost:80"), None);
        assert!(origin_refusal(&c, "http://evil.example", "127.0.0.1:8080").is_some());
        assert!(origin_refusal(&c, "null", "127.0.0.1:8080").is_some());
        assert!(origin_refusal(&c, "https://127.0.0.1:8080", "127.0.0.1:8080").is_some());
        c.allow_origins.push("http://lab-pc:9000".into());
        assert_eq!(
            origin_refusal(&c, "http://LAB-PC:9000", "127.0.0.1:8080"),
            None
        );
        assert!(is_json("application/json; charset=utf-8"));
        assert!(!is_json("text/plain"));
    }
}
