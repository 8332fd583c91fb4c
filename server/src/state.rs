//! Shared server state handed to every HTTP and websocket handler.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

use crate::calibration::Calibration;
use crate::config::ServeConfig;
use crate::hub::Hub;
use crate::models::ModelStore;
use crate::recorder::Recorder;
use crate::source::FrameSource;

/// Cheap to clone (all `Arc`s).
#[derive(Clone)]
pub struct AppState {
    pub config: Arc<ServeConfig>,
    pub hub: Arc<Hub>,
    pub calibration: Arc<Calibration>,
    pub models: Arc<ModelStore>,
    pub recorder: Arc<Recorder>,
    pub source: Arc<dyn FrameSource>,
    pub started: Instant,
    /// The address the server listens on (its port names the token cookie).
    pub local_addr: SocketAddr,
}
