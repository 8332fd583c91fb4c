//! Browser shell (wasm32 only): eframe start-up, the `/ws` websocket with automatic
//! reconnect, `fetch` for the JSON API, anchor downloads, and the `window.__gaitcast` hook.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use gaitcast_wire::{ClientMsg, ServerMsg};
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

use crate::api::ApiCall;
use crate::app::{Dashboard, View};
use crate::transport::{ApiReply, Incoming, Transport};

/// Events from JS callbacks, drained by the app each frame.
type Inbox = Rc<RefCell<VecDeque<Incoming>>>;

/// Most events buffered between two frames; beyond this the oldest are dropped (a hidden tab
/// draws no frames, and the stream must not grow memory without bound).
const INBOX_CAPACITY: usize = 2000;
const RECONNECT_MIN_MS: f64 = 500.0;
const RECONNECT_MAX_MS: f64 = 5000.0;
/// Publish the test hook at most this often (ms of browser time), on the next frame drawn:
/// every frame of a slow renderer, 10 times a second at 60 fps (the hook is JSON of the
/// whole state; building it every frame would cost as much as a plot).
const HOOK_EVERY_MS: f64 = 100.0;

fn push(inbox: &Inbox, ctx: &egui::Context, event: Incoming) {
    let mut queue = inbox.borrow_mut();
    if queue.len() >= INBOX_CAPACITY {
        queue.pop_front();
    }
    queue.push_back(event);
    drop(queue);
    ctx.request_repaint();
}

fn js_error(value: JsValue) -> String {
    value
        .as_string()
        .or_else(|| {
            value
                .dyn_ref::<js_sys::Error>()
                .map(|e| String::from(e.message()))
        })
        .unwrap_or_else(|| format!("{value:?}"))
}

/// One websocket with its callbacks; dropping it detaches the callbacks and closes it.
struct Socket {
    ws: web_sys::WebSocket,
    _on_open: Closure<dyn FnMut(JsValue)>,
    _on_close: Closure<dyn FnMut(web_sys::CloseEvent)>,
    _on_message: Closure<dyn FnMut(web_sys::MessageEvent)>,
}

impl Drop for Socket {
    fn drop(&mut self) {
        self.ws.set_onopen(None);
        self.ws.set_onclose(None);
        self.ws.set_onmessage(None);
        if let Err(e) = self.ws.close() {
            log::debug!("closing the websocket: {e:?}");
        }
    }
}

/// The access token from the page URL (`?token=...`), for servers started with `--token`
/// (docs/api.md). Percent-encoded as it appears in the URL.
fn page_token() -> Option<String> {
    let search = web_sys::window()?.location().search().ok()?;
    search
        .trim_start_matches('?')
        .split('&')
        .find_map(|pair| pair.strip_prefix("token="))
        .filter(|t| !t.is_empty())
        .map(str::to_string)
}

/// `path` with `token=` appended when the page has a token.
fn with_token(path: &str) -> String {
    match page_token() {
        Some(token) if path.contains('?') => format!("{path}&token={token}"),
        Some(token) => format!("{path}?token={token}"),
        None => path.to_string(),
    }
}

/// `ws://host/ws` (or `wss://` behind https) for the page's own origin.
fn ws_url() -> Result<String, String> {
    let location = web_sys::window().ok_or("no window")?.location();
    let protocol = location.protocol().map_err(js_error)?;
    let host = location.host().map_err(js_error)?;
    let scheme = if protocol == "https:" { "wss" } else { "ws" };
    Ok(format!("{scheme}://{host}{}", with_token("/ws")))
}

fn open_socket(inbox: &Inbox, ctx: &egui::Context) -> Result<Socket, String> {
    let ws = web_sys::WebSocket::new(&ws_url()?).map_err(js_error)?;
    let (i, c) = (inbox.clone(), ctx.clone());
    let on_open = Closure::<dyn FnMut(JsValue)>::new(move |_| push(&i, &c, Incoming::Connected));
    let (i, c) = (inbox.clone(), ctx.clone());
    let on_close = Closure::<dyn FnMut(web_sys::CloseEvent)>::new(move |e: web_sys::CloseEvent| {
        let reason = format!("closed (code {}) {}", e.code(), e.reason());
        push(&i, &c, Incoming::Disconnected { reason });
    });
    let (i, c) = (inbox.clone(), ctx.clone());
    let on_message =
        Closure::<dyn FnMut(web_sys::MessageEvent)>::new(move |e: web_sys::MessageEvent| {
            let event = match e.data().as_string() {
                Some(text) => match serde_json::from_str::<ServerMsg>(&text) {
                    Ok(msg) => Incoming::Server(msg),
                    Err(err) => Incoming::BadMessage {
                        error: format!("{err} in `{}`", text.chars().take(120).collect::<String>()),
                    },
                },
                None => Incoming::BadMessage {
                    error: "binary websocket message (expected JSON text)".into(),
                },
            };
            push(&i, &c, event);
        });
    ws.set_onopen(Some(on_open.as_ref().unchecked_ref()));
    ws.set_onclose(Some(on_close.as_ref().unchecked_ref()));
    ws.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
    Ok(Socket {
        ws,
        _on_open: on_open,
        _on_close: on_close,
        _on_message: on_message,
    })
}

/// The browser transport.
struct WebTransport {
    inbox: Inbox,
    ctx: egui::Context,
    socket: Option<Socket>,
    next_connect_ms: f64,
    backoff_ms: f64,
}

impl WebTransport {
    fn new(ctx: egui::Context) -> Self {
        Self {
            inbox: Rc::default(),
            ctx,
            socket: None,
            next_connect_ms: 0.0,
            backoff_ms: RECONNECT_MIN_MS,
        }
    }

    /// Opens a socket when there is none and the backoff has passed.
    fn maintain(&mut self, now_ms: f64) {
        let closed = self
            .socket
            .as_ref()
            .is_some_and(|s| s.ws.ready_state() == web_sys::WebSocket::CLOSED);
        if closed {
            self.socket = None;
            self.next_connect_ms = now_ms + self.backoff_ms;
            self.backoff_ms = (self.backoff_ms * 2.0).min(RECONNECT_MAX_MS);
        }
        if self.socket.is_none() && now_ms >= self.next_connect_ms {
            match open_socket(&self.inbox, &self.ctx) {
                Ok(socket) => self.socket = Some(socket),
                Err(error) => {
                    log::warn!("websocket: {error}");
                    self.next_connect_ms = now_ms + self.backoff_ms;
                }
            }
        }
        if self.socket.is_none() {
            let wait_ms = (self.next_connect_ms - now_ms).max(50.0);
            self.ctx
                .request_repaint_after(std::time::Duration::from_millis(wait_ms as u64));
        }
    }
}

impl Transport for WebTransport {
    fn send(&mut self, msg: ClientMsg) {
        let Some(socket) = &self.socket else { return };
        if socket.ws.ready_state() != web_sys::WebSocket::OPEN {
            return;
        }
        match serde_json::to_string(&msg) {
            Ok(text) => {
                if let Err(e) = socket.ws.send_with_str(&text) {
                    log::warn!("websocket send: {}", js_error(e));
                }
            }
            Err(e) => log::warn!("websocket send: {e}"),
        }
    }

    fn request(&mut self, call: ApiCall) {
        let inbox = self.inbox.clone();
        let ctx = self.ctx.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let result = fetch(&call).await;
            push(&inbox, &ctx, Incoming::Api { call, result });
        });
    }

    fn download(&mut self, path: String) {
        if let Err(e) = click_download_link(&with_token(&path)) {
            log::warn!("download {path}: {}", js_error(e));
        }
    }

    fn save_file(&mut self, name: String, mime: &str, bytes: Vec<u8>) {
        if let Err(e) = save_blob(&name, mime, &bytes) {
            log::warn!("save {name}: {}", js_error(e));
        }
    }

    fn poll(&mut self) -> Vec<Incoming> {
        let now_ms = js_sys::Date::now();
        let events: Vec<Incoming> = self.inbox.borrow_mut().drain(..).collect();
        if events.iter().any(|e| matches!(e, Incoming::Connected)) {
            self.backoff_ms = RECONNECT_MIN_MS;
        }
        self.maintain(now_ms);
        events
    }
}

async fn fetch(call: &ApiCall) -> Result<ApiReply, String> {
    let init = web_sys::RequestInit::new();
    init.set_method(call.method().as_str());
    let body = call.body();
    if let Some(body) = &body {
        init.set_body(&JsValue::from_str(body));
    }
    let request = web_sys::Request::new_with_str_and_init(&with_token(&call.path()), &init)
        .map_err(js_error)?;
    if body.is_some() {
        request
            .headers()
            .set("Content-Type", "application/json")
            .map_err(js_error)?;
    }
    let window = web_sys::window().ok_or("no window")?;
    let response: web_sys::Response = JsFuture::from(window.fetch_with_request(&request))
        .await
        .map_err(|e| format!("network error: {}", js_error(e)))?
        .dyn_into()
        .map_err(js_error)?;
    let text = JsFuture::from(response.text().map_err(js_error)?)
        .await
        .map_err(js_error)?;
    Ok(ApiReply {
        status: response.status(),
        body: text.as_string().unwrap_or_default(),
    })
}

fn click_download_link(path: &str) -> Result<(), JsValue> {
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let anchor: web_sys::HtmlAnchorElement = document.create_element("a")?.dyn_into()?;
    anchor.set_href(path);
    anchor.set_download("");
    let body = document.body().ok_or("no body")?;
    body.append_child(&anchor)?;
    anchor.click();
    anchor.remove();
    Ok(())
}

/// Offers `bytes` as a download named `name` through a Blob object URL.
fn save_blob(name: &str, mime: &str, bytes: &[u8]) -> Result<(), JsValue> {
    let parts = js_sys::Array::new();
    parts.push(&js_sys::Uint8Array::from(bytes));
    let options = web_sys::BlobPropertyBag::new();
    options.set_type(mime);
    let blob = web_sys::Blob::new_with_u8_array_sequence_and_options(&parts, &options)?;
    let url = web_sys::Url::create_object_url_with_blob(&blob)?;
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let anchor: web_sys::HtmlAnchorElement = document.create_element("a")?.dyn_into()?;
    anchor.set_href(&url);
    anchor.set_download(name);
    let body = document.body().ok_or("no body")?;
    body.append_child(&anchor)?;
    anchor.click();
    anchor.remove();
    // The URL is not revoked at once: the download may still be reading it. One image per
    // export stays referenced until the page closes.
    Ok(())
}

/// eframe app wrapping the dashboard.
struct WebApp {
    dashboard: Dashboard,
    /// Browser time (ms) the hook was last published.
    hook_published_ms: f64,
}

impl WebApp {
    fn new(cc: &eframe::CreationContext<'_>, renderer: eframe::Renderer) -> Self {
        let transport = WebTransport::new(cc.egui_ctx.clone());
        let mut dashboard = Dashboard::new(Box::new(transport));
        dashboard.renderer = Some(renderer.to_string());
        // The canvas is cleared with the panel colour ([`eframe::App::clear_color`] below):
        // the dashboard need not fill the window once more.
        dashboard.paint_background = false;
        Self {
            dashboard,
            hook_published_ms: f64::NEG_INFINITY,
        }
    }

    fn publish_hook(&self) {
        let Some(window) = web_sys::window() else {
            return;
        };
        let text = self.dashboard.hook_summary().to_string();
        if let Ok(value) = js_sys::JSON::parse(&text) {
            if let Err(e) = js_sys::Reflect::set(&window, &JsValue::from_str("__gaitcast"), &value)
            {
                log::debug!("publishing the test hook: {e:?}");
            }
        }
    }
}

impl eframe::App for WebApp {
    /// The panels' colour, opaque: the window background, painted by the clear of the render
    /// pass (no extra full-window fill; eframe's default is a translucent dark grey).
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.dashboard.frame_cpu_ms = frame.info().cpu_usage.map(|s| f64::from(s) * 1000.0);
        if let Some(ms) = self.dashboard.frame_cpu_ms {
            self.dashboard.frame_stats.push_cpu_ms(ms);
        }
        let performance = web_sys::window().and_then(|w| w.performance());
        let ui_start_ms = performance.as_ref().map(|p| p.now());
        self.dashboard.ui(ui, js_sys::Date::now());
        if let (Some(p), Some(start_ms)) = (&performance, ui_start_ms) {
            self.dashboard.frame_stats.push_ui_ms(p.now() - start_ms);
        }
        if self.dashboard.now_ms - self.hook_published_ms >= HOOK_EVERY_MS {
            self.hook_published_ms = self.dashboard.now_ms;
            self.publish_hook();
        }
        let animating = self.dashboard.connection.connected && self.dashboard.view == View::Live
            || self.dashboard.replay.is_some();
        if animating {
            ui.ctx().request_repaint();
        } else {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(250));
        }
    }
}

fn set_status_text(text: &str, is_error: bool) {
    let Some(document) = web_sys::window().and_then(|w| w.document()) else {
        return;
    };
    if let Some(element) = document.get_element_by_id("gaitcast_status") {
        element.set_text_content(Some(text));
        if let Err(e) = element.set_attribute("class", if is_error { "error" } else { "hidden" }) {
            log::warn!("styling the status line: {e:?}");
        }
    }
}

async fn run() -> Result<(), JsValue> {
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let canvas: web_sys::HtmlCanvasElement = document
        .get_element_by_id("gaitcast_canvas")
        .ok_or("index.html has no <canvas id=\"gaitcast_canvas\">")?
        .dyn_into()?;
    let renderer = choose_renderer().await;
    log::info!("renderer: {renderer}");
    eframe::WebRunner::new()
        .start(
            canvas,
            eframe::WebOptions {
                renderer,
                ..Default::default()
            },
            Box::new(move |cc| Ok(Box::new(WebApp::new(cc, renderer)))),
        )
        .await
}

/// eframe's wgpu painter where the browser has a WebGPU adapter, else eframe's glow painter on
/// WebGL2 (wgpu would fall back to WebGL2 there too, at a higher cost per frame: it draws into
/// a texture and copies that to the canvas, and its GL path takes more CPU; the Live view's
/// frame_cpu at 1440x900 in software WebGL2 about halves with glow, BENCHMARKS.md, "Live frame
/// CPU at 1440x900: the glow renderer on WebGL2").
async fn choose_renderer() -> eframe::Renderer {
    if eframe::wgpu::util::is_browser_webgpu_supported().await {
        eframe::Renderer::Wgpu
    } else {
        eframe::Renderer::Glow
    }
}

/// Entry point, run when the wasm module is instantiated.
#[wasm_bindgen(start)]
pub fn start() {
    // Fails only when a logger is already installed (a second start): keep that one.
    if eframe::WebLogger::init(log::LevelFilter::Info).is_err() {
        log::debug!("a logger was already installed");
    }
    wasm_bindgen_futures::spawn_local(async {
        match run().await {
            Ok(()) => set_status_text("", false),
            Err(e) => {
                let message = format!("gaitcast could not start: {}", js_error(e));
                log::error!("{message}");
                set_status_text(&message, true);
            }
        }
    });
}
