//! `GET /` and the frontend files from static/ (tower-http ServeDir; `.wasm` is served as
//! `application/wasm`). When static/pkg/ (the wasm bundle built by server/build.rs) is
//! missing, `/` answers a page that says how to build it.

use std::path::Path;

use axum::extract::State;
use axum::http::{header, StatusCode, Uri};
use axum::response::{Html, IntoResponse, Response};

use crate::state::AppState;

/// The page shown when the frontend bundle has not been built.
pub fn not_built_page(static_dir: &Path) -> String {
    format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>gaitcast: dashboard not built</title></head>\
<body style=\"font-family:sans-serif;max-width:44em;margin:3em auto\">\
<h1>gaitcast is running, but the dashboard is not built</h1>\
<p>The browser dashboard (WebAssembly) was not found in <code>{}/pkg/</code>.</p>\
<p>Build it with <code>cargo build --release -p gaitcast</code> (or <code>GAITCAST_BUILD_WEB=1 cargo build -p gaitcast</code>) \
and restart the server; <code>cargo run --release</code> does both.</p>\
<p>The server itself works: the live stream is on <code>/ws</code> and the JSON API under <code>/api</code> \
(see docs/websocket.md and docs/api.md), e.g. <a href=\"/api/status\">/api/status</a>.</p>\
</body></html>",
        html_escape(&static_dir.display().to_string())
    )
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `GET /` and `GET /index.html`. With a token in the URL (`/?token=T`), sets the token
/// cookie and redirects to the page without it (crate::auth).
pub async fn index(State(state): State<AppState>, uri: Uri) -> Response {
    if let Some(login) = crate::auth::page_login(&state, uri.path(), uri.query()) {
        return login;
    }
    let dir = state.config.static_dir.clone();
    if !dir.join("pkg").is_dir() {
        return (StatusCode::OK, Html(not_built_page(&dir))).into_response();
    }
    match tokio::fs::read(dir.join("index.html")).await {
        Ok(bytes) => ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], bytes).into_response(),
        Err(e) => (
            StatusCode::NOT_FOUND,
            Html(format!(
                "<p>static/pkg exists but {}/index.html could not be read: {}</p>",
                html_escape(&dir.display().to_string()),
                html_escape(&e.to_string())
            )),
        )
            .into_response(),
    }
}
