//! Assembling and running the server: state, frame source, pipeline thread, health ticker,
//! router and listener. [`serve_with`] is the entry point of `gaitcast serve`, the tests and
//! the benchmark.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use axum::routing::get;
use axum::Router;
use gaitcast_wire::{ServerMsg, WIRE_VERSION};
use tokio::sync::watch;
use tower_http::services::ServeDir;

use crate::calibration::Calibration;
use crate::config::{ServeConfig, SourceSpec};
use crate::hub::Hub;
use crate::live_out::LiveOutputs;
use crate::models::{spawn_training, ModelStore, TrainSource, Trainer};
use crate::recorder::Recorder;
use crate::source::{start_custom, StartedSource};
use crate::state::AppState;
use crate::{api, auth, pipeline, static_files, ws};

/// A running server. Drop or [`ServerHandle::shutdown`] to stop it.
pub struct ServerHandle {
    pub addr: SocketAddr,
    pub state: AppState,
    shutdown_tx: Option<watch::Sender<bool>>,
    serve_task: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
    pipeline_stop: Arc<AtomicBool>,
    pipeline: Option<std::thread::JoinHandle<()>>,
    live: Option<LiveOutputs>,
}

impl ServerHandle {
    /// Where the Foxglove WebSocket server listens (`--foxglove-port`), if it runs.
    pub fn foxglove_addr(&self) -> Option<SocketAddr> {
        self.live.as_ref().and_then(LiveOutputs::foxglove_addr)
    }

    /// The Lab Streaming Layer streams published (`--lsl`), described in words.
    pub fn lsl_streams(&self) -> Vec<String> {
        self.live
            .as_ref()
            .map(LiveOutputs::lsl_streams)
            .unwrap_or_default()
    }

    /// Stops accepting, ends the pipeline and the source, finishes a recording session.
    pub async fn shutdown(mut self) -> anyhow::Result<()> {
        self.stop_parts();
        if let Some(live) = self.live.take() {
            live.stop().await;
        }
        if let Some(task) = self.serve_task.take() {
            // Open websockets keep the graceful shutdown waiting; do not wait for them forever.
            match tokio::time::timeout(Duration::from_secs(2), task).await {
                Ok(joined) => joined
                    .context("server task panicked")?
                    .context("server failed")?,
                Err(_) => {
                    tracing::warn!("websocket clients still connected after 2 s; closing anyway")
                }
            }
        }
        Ok(())
    }

    /// Waits until the server ends by itself (listener error).
    pub async fn wait(mut self) -> anyhow::Result<()> {
        if let Some(task) = self.serve_task.take() {
            task.await
                .context("server task panicked")?
                .context("server failed")?;
        }
        Ok(())
    }

    fn stop_parts(&mut self) {
        if let Some(tx) = self.shutdown_tx.take() {
            let _already_stopped = tx.send(true);
        }
        self.pipeline_stop.store(true, Ordering::Relaxed);
        self.state.source.stop();
        if let Some(result) = self.state.recorder.stop_any() {
            match result {
                Ok(crate::recorder::Stopped::Complete(meta)) => {
                    tracing::info!(id = %meta.id, "recording finished at shutdown")
                }
                Ok(crate::recorder::Stopped::Failed { id, error }) => {
                    tracing::warn!(%id, %error, "the recording had failed before shutdown")
                }
                Err(e) => {
                    tracing::error!(error = %e, "recording could not be finished at shutdown")
                }
            }
        }
        if let Some(p) = self.pipeline.take() {
            let _pipeline_panicked_already_logged = p.join();
        }
    }
}

impl Drop for ServerHandle {
    fn drop(&mut self) {
        self.stop_parts();
    }
}

/// Starts the frame source named by the config.
fn start_source(config: &ServeConfig) -> anyhow::Result<StartedSource> {
    match &config.source {
        SourceSpec::Custom { factory, .. } => start_custom(factory),
        SourceSpec::Emulated { seed } => crate::devices_source::start_emulated(*seed),
        SourceSpec::DevicesFile(path) => crate::devices_source::start_hardware(path),
    }
}

/// Builds the router for `state`.
pub fn router(state: AppState) -> Router {
    let api = api::router().layer(axum::middleware::from_fn_with_state(
        state.clone(),
        auth::require_token,
    ));
    let live =
        Router::new()
            .route("/ws", get(ws::handler))
            .layer(axum::middleware::from_fn_with_state(
                state.clone(),
                auth::require_token,
            ));
    let body_limit = state.config.max_body_bytes;
    Router::new()
        .nest("/api", api)
        .merge(live)
        .route("/", get(static_files::index))
        .route("/index.html", get(static_files::index))
        .fallback_service(ServeDir::new(&state.config.static_dir))
        .layer(axum::extract::DefaultBodyLimit::max(body_limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::browser_trust,
        ))
        .with_state(state)
}

/// Starts everything and listens on the configured address (port 0 = ephemeral).
pub async fn serve_with(config: ServeConfig) -> anyhow::Result<ServerHandle> {
    config.validate()?;
    let trainer = crate::trainer::trainer();
    serve_with_trainer(config, trainer).await
}

/// As [`serve_with`], with a chosen model trainer (tests).
pub async fn serve_with_trainer(
    config: ServeConfig,
    trainer: Option<Arc<dyn Trainer>>,
) -> anyhow::Result<ServerHandle> {
    config.validate()?;
    let listener = tokio::net::TcpListener::bind(config.socket_addr())
        .await
        .with_context(|| format!("could not listen on {}", config.socket_addr()))?;
    let addr = listener
        .local_addr()
        .context("listener has no local address")?;
    let tls = match &config.tls {
        Some(files) => Some(crate::tls::acceptor(files)?),
        None => None,
    };
    let hub = Arc::new(Hub::new(config.client_queue_frames));
    let models = Arc::new(ModelStore::new(config.models_dir(), trainer));
    let calibration = Arc::new(Calibration::persistent(
        config.recordings_dir.join("subjects"),
        config.recordings_dir.join(crate::calibration::STATE_FILE),
    ));
    let recorder = Arc::new(Recorder::new(
        config.recordings_dir.clone(),
        config.horizon_ms,
    ));
    {
        let hub = hub.clone();
        recorder.set_failure_hook(Arc::new(move |id: &str, error: &str| {
            hub.event(ServerMsg::Error {
                v: WIRE_VERSION,
                message: format!("recording {id} failed and stopped: {error}"),
            });
        }));
    }
    let StartedSource {
        handle: source,
        frames,
    } = start_source(&config)?;
    let state = AppState {
        config: Arc::new(config),
        hub: hub.clone(),
        calibration: calibration.clone(),
        models: models.clone(),
        recorder: recorder.clone(),
        source,
        started: Instant::now(),
        local_addr: addr,
    };
    let (live, live_taps) = LiveOutputs::start(&state.config, &state.source).await?;
    let pipeline_stop = Arc::new(AtomicBool::new(false));
    let deps = pipeline::PipelineDeps {
        hub,
        calibration,
        models,
        recorder,
        horizon_ms: state.config.horizon_ms,
        live: live_taps,
        adapt: state.config.adapt.then_some(crate::live_adapt::LIVE_ADAPT),
    };
    let pipeline = pipeline::spawn(frames, deps, pipeline_stop.clone())
        .context("could not start the pipeline thread")?;
    first_model(&state);
    tokio::spawn(health_ticker(state.clone()));
    let (shutdown_tx, shutdown_rx) = watch::channel(false);
    let app = router(state.clone());
    let options = crate::listen::ListenOptions {
        request_read_timeout: state.config.request_read_timeout,
        tls,
    };
    let serve_task = tokio::spawn(crate::listen::serve(listener, app, options, shutdown_rx));
    tracing::info!(%addr, "gaitcast serving");
    Ok(ServerHandle {
        addr,
        state,
        shutdown_tx: Some(shutdown_tx),
        serve_task: Some(serve_task),
        pipeline_stop,
        pipeline: Some(pipeline),
        live: Some(live),
    })
}

/// Activates the remembered (or newest) model, or trains one from emulated walking.
fn first_model(state: &AppState) {
    let models = &state.models;
    if models.trainer().is_none() {
        tracing::warn!("no model trainer in this build: predictions stay empty");
        return;
    }
    let existing = models
        .remembered_active()
        .or_else(|| models.list().first().map(|m| m.id.clone()));
    if let Some(id) = existing {
        match models.activate(&id) {
            Ok(()) => return,
            Err(e) => tracing::error!(model_id = %id, error = %e, "could not load the saved model"),
        }
    }
    if !state.config.first_model {
        return;
    }
    let job_id = models.next_job_id();
    tracing::info!(%job_id, "no model yet: training one from emulated walking");
    if let Err(e) = spawn_training(
        models.clone(),
        state.hub.clone(),
        job_id,
        TrainSource::Emulated,
        true,
        state.config.horizon_ms,
    ) {
        tracing::error!(error = %e, "could not start training the first model");
    }
}

/// About once a second: device health and, while recording, the recording state.
async fn health_ticker(state: AppState) {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        if Arc::strong_count(&state.hub) <= 1 {
            return; // everything else is gone
        }
        state.hub.event(ServerMsg::Health {
            v: WIRE_VERSION,
            devices: state.source.health(),
        });
        if let Some(r) = state.recorder.status() {
            state.hub.event(ServerMsg::Recording {
                v: WIRE_VERSION,
                session_id: Some(r.id),
                frames_written: r.written,
            });
        }
    }
}

/// A server on its own runtime thread, for synchronous callers (tests, `gaitcast bench`).
pub struct RunningServer {
    pub addr: SocketAddr,
    pub state: AppState,
    /// The Foxglove WebSocket server's address, when the config asks for one.
    pub foxglove_addr: Option<SocketAddr>,
    stop_tx: Option<std::sync::mpsc::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RunningServer {
    /// Starts `config` on a new 2-worker runtime; returns once it listens.
    pub fn start(config: ServeConfig) -> anyhow::Result<Self> {
        Self::start_with(config, None)
    }

    /// As [`RunningServer::start`]; `trainer` replaces the method trainer when given.
    pub fn start_with(
        config: ServeConfig,
        trainer: Option<Arc<dyn Trainer>>,
    ) -> anyhow::Result<Self> {
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (stop_tx, stop_rx) = std::sync::mpsc::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("gaitcast-server".into())
            .spawn(move || {
                let runtime = match tokio::runtime::Builder::new_multi_thread()
                    .worker_threads(2)
                    .thread_name("gaitcast-http")
                    .enable_all()
                    .build()
                {
                    Ok(r) => r,
                    Err(e) => {
                        // The receiver waits in `start_with` until this send or the thread's end.
                        report_ready(
                            &ready_tx,
                            Err(anyhow::Error::new(e).context("could not start the tokio runtime")),
                        );
                        return;
                    }
                };
                runtime.block_on(async move {
                    let trainer = trainer.or_else(crate::trainer::trainer);
                    let handle = match serve_with_trainer(config, trainer).await {
                        Ok(h) => h,
                        Err(e) => {
                            report_ready(&ready_tx, Err(e));
                            return;
                        }
                    };
                    report_ready(
                        &ready_tx,
                        Ok((handle.addr, handle.state.clone(), handle.foxglove_addr())),
                    );
                    // A closed stop channel (the RunningServer was dropped) also means stop.
                    if let Err(e) = tokio::task::spawn_blocking(move || stop_rx.recv()).await {
                        tracing::error!(error = %e, "the server's stop waiter panicked");
                    }
                    if let Err(e) = handle.shutdown().await {
                        tracing::error!(error = %format!("{e:#}"), "server shutdown");
                    }
                });
            })?;
        let (addr, state, foxglove_addr) = ready_rx
            .recv()
            .context("server thread ended before listening")??;
        Ok(Self {
            addr,
            state,
            foxglove_addr,
            stop_tx: Some(stop_tx),
            thread: Some(thread),
        })
    }

    /// Stops the server and waits for it.
    pub fn stop(mut self) {
        self.stop_inner();
    }

    fn stop_inner(&mut self) {
        if let Some(tx) = self.stop_tx.take() {
            if tx.send(()).is_err() {
                tracing::debug!("the server thread had already ended");
            }
        }
        if let Some(t) = self.thread.take() {
            // A panic is logged by the join with the thread's name and message.
            let _logged_if_panicked = gaitcast_wire::sync::join(t);
        }
    }
}

type Ready = anyhow::Result<(SocketAddr, AppState, Option<SocketAddr>)>;

/// Sends the start-up result to `start_with`; if it has stopped waiting, says so in the log.
fn report_ready(tx: &std::sync::mpsc::Sender<Ready>, ready: Ready) {
    if tx.send(ready).is_err() {
        tracing::warn!("the server started after its caller stopped waiting");
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        self.stop_inner();
    }
}
