//! The gaitcast server as a library: `gaitcast serve` (HTTP + websocket, live pipeline, hub,
//! recorder) and `gaitcast bench`, so the integration tests and the benchmark can start a
//! real server in-process on an ephemeral port ([`RunningServer::start`]).
//!
//! Data flow (see ARCHITECTURE.md): frame source (emulated or hardware devices) -> pipeline
//! thread (calibration -> per-leg live estimator [`live_model`] -> [`gaitcast_wire::Frame`]) -> [`hub::Hub`]
//! (bounded per-client queues) -> `/ws`, and -> recorder thread (session folder).

pub mod api;
pub mod auth;
pub mod axes_check;
pub mod calibration;
pub mod cmd_bench;
pub mod cmd_serve;
pub mod cmd_soak;
pub mod config;
pub mod devices_source;
pub mod download;
pub mod error;
pub mod foxglove_out;
pub mod hub;
pub mod ids;
pub mod listen;
pub mod live_adapt;
pub mod live_model;
pub mod live_out;
#[cfg(feature = "lsl")]
pub mod lsl_out;
pub mod model_eval;
pub mod models;
pub mod pipeline;
pub mod recorder;
pub mod server;
pub mod source;
pub mod state;
pub mod static_files;
pub mod tls;
pub mod trainer;
pub mod ws;

pub use config::{ServeConfig, SourceSpec};
pub use server::{serve_with, RunningServer, ServerHandle};
