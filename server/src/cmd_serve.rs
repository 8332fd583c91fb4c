//! `gaitcast serve`: the dashboard server (also what `gaitcast` with no subcommand runs).

use std::net::IpAddr;
use std::path::PathBuf;

use anyhow::Context;

use crate::config::{ServeConfig, SourceSpec};

#[derive(clap::Args, Default, Debug)]
pub struct Args {
    /// Use hardware devices described by this devices TOML file (default: emulated devices).
    #[arg(long, value_name = "FILE")]
    pub devices: Option<PathBuf>,
    /// Address to listen on. Anything but loopback requires --token (or GAITCAST_TOKEN).
    #[arg(long, value_name = "ADDR")]
    pub bind: Option<IpAddr>,
    /// Port to listen on (default 8080; 0 = any free port).
    #[arg(long)]
    pub port: Option<u16>,
    /// Access token checked on every API and websocket request.
    #[arg(long, env = "GAITCAST_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Recordings folder (sessions, models/, subjects/). Default recordings/.
    #[arg(long, value_name = "DIR")]
    pub recordings: Option<PathBuf>,
    /// Models folder (default: RECORDINGS/models).
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// Frontend folder (default static/ here or next to the repository root).
    #[arg(long = "static", value_name = "DIR")]
    pub static_dir: Option<PathBuf>,
    /// Forecast horizon (ms), default 100.
    #[arg(long)]
    pub horizon_ms: Option<f64>,
    /// Websocket batch interval (ms), default 20; 0 sends each frame at once.
    #[arg(long)]
    pub batch_ms: Option<u64>,
    /// Seed of the emulated devices.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also answer to this host name (besides localhost, loopback addresses and the bound
    /// address); repeat for several. Other names are refused (DNS rebinding).
    #[arg(long = "allow-host", value_name = "NAME")]
    pub allow_hosts: Vec<String>,
    /// Also accept state-changing requests and websockets from this origin
    /// (scheme://host or scheme://host:port); repeat for several. Default: the server's own origin only.
    #[arg(long = "allow-origin", value_name = "ORIGIN")]
    pub allow_origins: Vec<String>,
    /// Serve HTTPS with this PEM certificate chain (needs --tls-key).
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Also run a Foxglove WebSocket server (protocol foxglove.websocket.v1) on this port
    /// (0 = any free port): Foxglove connects to ws://127.0.0.1:PORT and plots the live
    /// frames. Read-only and without access control.
    #[arg(long, value_name = "PORT")]
    pub foxglove_port: Option<u16>,
    /// Address of the Foxglove server (default 127.0.0.1). It has no token check: anything
    /// but loopback lets every machine that reaches it read the live data.
    #[arg(long, value_name = "ADDR", requires = "foxglove_port")]
    pub foxglove_bind: Option<IpAddr>,
    /// Also publish one Lab Streaming Layer stream per leg (needs a build with `--features lsl`).
    #[arg(long)]
    pub lsl: bool,
    /// Adapt the live prior to the person: after each completed step with the shoes on, the
    /// step's measured forces update the model's weight prior (single models only).
    #[arg(long)]
    pub adapt: bool,
}

impl Args {
    /// The server configuration these arguments describe.
    pub fn to_config(&self) -> ServeConfig {
        let mut c = ServeConfig::default();
        if let Some(b) = self.bind {
            c.bind = b;
        }
        if let Some(p) = self.port {
            c.port = p;
        }
        c.token = self.token.clone();
        if let Some(r) = &self.recordings {
            c.recordings_dir = r.clone();
        }
        c.models_dir = self.models.clone();
        if let Some(s) = &self.static_dir {
            c.static_dir = s.clone();
        }
        if let Some(h) = self.horizon_ms {
            c.horizon_ms = h;
        }
        if let Some(b) = self.batch_ms {
            c.batch_ms = b;
        }
        c.allow_hosts = self
            .allow_hosts
            .iter()
            .map(|h| h.to_ascii_lowercase())
            .collect();
        c.allow_origins = self.allow_origins.clone();
        if let (Some(cert), Some(key)) = (&self.tls_cert, &self.tls_key) {
            c.tls = Some(crate::config::TlsFiles {
                cert_chain: cert.clone(),
                private_key: key.clone(),
            });
        }
        c.foxglove = self
            .foxglove_port
            .map(|port| crate::foxglove_out::FoxgloveSpec {
                bind: self
                    .foxglove_bind
                    .unwrap_or(IpAddr::V4(std::net::Ipv4Addr::LOCALHOST)),
                port,
            });
        c.lsl = self.lsl;
        c.adapt = self.adapt;
        c.source = match &self.devices {
            Some(path) => SourceSpec::DevicesFile(path.clone()),
            None => SourceSpec::Emulated { seed: self.seed },
        };
        c
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    init_logging();
    let config = args.to_config();
    config.validate()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .thread_name("gaitcast-http")
        .enable_all()
        .build()
        .context("could not start the async runtime")?;
    runtime.block_on(async move {
        let handle = crate::serve_with(config).await?;
        let scheme = if handle.state.config.tls.is_some() {
            "https"
        } else {
            "http"
        };
        let login = if handle.state.config.token.is_some() {
            "?token=<your token>"
        } else {
            ""
        };
        println!(
            "gaitcast: dashboard at {scheme}://{}/{login} (Ctrl-C to stop)",
            handle.addr
        );
        if let Some(addr) = handle.foxglove_addr() {
            if !addr.ip().is_loopback() {
                tracing::warn!(%addr, "the Foxglove server is reachable beyond this machine and has no access control");
            }
            println!("gaitcast: Foxglove WebSocket at ws://{addr}");
        }
        for stream in handle.lsl_streams() {
            println!("gaitcast: LSL stream {stream}");
        }
        let mut terminate =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                .context("could not listen for SIGTERM")?;
        tokio::select! {
            result = tokio::signal::ctrl_c() => result.context("could not listen for Ctrl-C")?,
            _ = terminate.recv() => {}
        }
        println!("gaitcast: stopping (a recording in progress is finished and flushed)");
        handle.shutdown().await
    })
}

/// Logs to stderr, `RUST_LOG` filter (default info).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _already_set_by_a_test = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Logs warnings and errors only (for `gaitcast bench`, whose output is a table).
pub fn init_logging_quiet() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _already_set = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}
