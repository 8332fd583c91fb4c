//! gaitcast browser dashboard.
//!
//! The app logic ([`app::Dashboard`]) and the views run natively (tests drive them with
//! egui_kittest through a [`transport::FakeTransport`]); `web.rs` adds the browser shell:
//! eframe on wgpu (WebGPU where available, WebGL2 otherwise), the `/ws` websocket, `fetch`
//! for the JSON API, and the `window.__gaitcast` test hook.

pub mod api;
pub mod app;
pub mod calibration;
pub mod frame_stats;
pub mod live_state;
pub mod png_export;
pub mod quality;
pub mod replay;
pub mod ring;
pub mod transport;
pub mod views;
pub mod widgets;

#[cfg(target_arch = "wasm32")]
mod web;

pub use app::{Dashboard, View};
