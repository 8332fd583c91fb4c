//! Configuration of `gaitcast serve` (and of the in-process server the tests start).

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::time::Duration;

use crate::source::SourceFactory;

/// Where frames come from.
#[derive(Clone)]
pub enum SourceSpec {
    /// In-process emulated devices (the default), with this random seed.
    Emulated { seed: u64 },
    /// Hardware described by a devices TOML file (crates/devices).
    DevicesFile(PathBuf),
    /// A source built by the caller (tests, benchmarks).
    Custom {
        name: String,
        factory: SourceFactory,
    },
}

impl std::fmt::Debug for SourceSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceSpec::Emulated { seed } => write!(f, "Emulated {{ seed: {seed} }}"),
            SourceSpec::DevicesFile(p) => write!(f, "DevicesFile({})", p.display()),
            SourceSpec::Custom { name, .. } => write!(f, "Custom({name})"),
        }
    }
}

/// Everything `serve` needs.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    pub bind: IpAddr,
    /// 0 = an ephemeral port (tests).
    pub port: u16,
    /// Access token; required when `bind` is not loopback.
    pub token: Option<String>,
    pub recordings_dir: PathBuf,
    /// Models live here (default `<recordings_dir>/models`).
    pub models_dir: Option<PathBuf>,
    pub static_dir: PathBuf,
    /// Forecast horizon of `predicted_ahead` (ms).
    pub horizon_ms: f64,
    /// Websocket batch interval (ms): frames queued for a client within this time go in one
    /// `frames` message. 0 = send as soon as a frame is there (a client that lags still gets
    /// several per message).
    pub batch_ms: u64,
    /// Per-client websocket queue (frames); a slow client loses its oldest frames beyond it.
    pub client_queue_frames: usize,
    /// Train a first model from emulated walking when the models dir has none.
    pub first_model: bool,
    pub source: SourceSpec,
    /// Extra `Host` names accepted besides loopback names and the bound address (DNS names
    /// the lab uses to reach this machine), lower case, without port.
    pub allow_hosts: Vec<String>,
    /// Extra origins (`scheme://host[:port]`) allowed to change state and open `/ws`, besides
    /// the server's own origin.
    pub allow_origins: Vec<String>,
    /// TLS certificate chain and private key (PEM files); `None` serves plain HTTP.
    pub tls: Option<TlsFiles>,
    /// Longest time a client may take to send a request's headers, or a request body.
    pub request_read_timeout: Duration,
    /// Largest request body accepted (bytes); larger ones get 413.
    pub max_body_bytes: usize,
    /// The Foxglove WebSocket server (`--foxglove-port`), if wanted.
    pub foxglove: Option<crate::foxglove_out::FoxgloveSpec>,
    /// Publish Lab Streaming Layer streams (`--lsl`; needs the `lsl` cargo feature).
    pub lsl: bool,
    /// Adapt the live estimators' prior to the person after each completed step with the
    /// shoes on (`--adapt`; [`crate::live_adapt`]).
    pub adapt: bool,
}

/// PEM files for `--tls-cert` / `--tls-key`.
#[derive(Debug, Clone)]
pub struct TlsFiles {
    pub cert_chain: PathBuf,
    pub private_key: PathBuf,
}

/// Default of [`ServeConfig::request_read_timeout`].
pub const REQUEST_READ_TIMEOUT: Duration = Duration::from_secs(10);
/// Default of [`ServeConfig::max_body_bytes`]: API bodies are small JSON objects.
pub const MAX_BODY_BYTES: usize = 64 * 1024;

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: 8080,
            token: None,
            recordings_dir: PathBuf::from("recordings"),
            models_dir: None,
            static_dir: default_static_dir(),
            horizon_ms: 100.0,
            batch_ms: 20,
            client_queue_frames: 200,
            first_model: true,
            source: SourceSpec::Emulated { seed: 1 },
            allow_hosts: Vec::new(),
            allow_origins: Vec::new(),
            tls: None,
            request_read_timeout: REQUEST_READ_TIMEOUT,
            max_body_bytes: MAX_BODY_BYTES,
            foxglove: None,
            lsl: false,
            adapt: false,
        }
    }
}

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    #[error("--bind {0} serves beyond this machine: give an access token with --token T or GAITCAST_TOKEN")]
    TokenRequired(IpAddr),
    #[error("the access token is empty")]
    EmptyToken,
    #[error("--horizon-ms {0} must be finite and between 0 and 2000")]
    BadHorizon(f64),
    #[error("the client queue must hold at least one frame")]
    EmptyQueue,
    #[error("--allow-origin {0:?} must be scheme://host[:port] (for example http://lab-pc:8080), without a path")]
    BadOrigin(String),
    #[error("--allow-host {0:?} must be a host name without scheme, port or path")]
    BadHost(String),
    #[error("--lsl: this gaitcast was built without Lab Streaming Layer (build it with `--features lsl`)")]
    NoLsl,
}

impl ServeConfig {
    /// Checks the rules that protect the lab: a token beyond loopback, sane numbers.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match &self.token {
            Some(t) if t.is_empty() => return Err(ConfigError::EmptyToken),
            None if !self.bind.is_loopback() => return Err(ConfigError::TokenRequired(self.bind)),
            _ => {}
        }
        if !(self.horizon_ms.is_finite() && (0.0..=2000.0).contains(&self.horizon_ms)) {
            return Err(ConfigError::BadHorizon(self.horizon_ms));
        }
        if self.client_queue_frames == 0 {
            return Err(ConfigError::EmptyQueue);
        }
        for origin in &self.allow_origins {
            let ok = origin.split_once("://").is_some_and(|(scheme, rest)| {
                matches!(scheme, "http" | "https") && !rest.is_empty() && !rest.contains('/')
            });
            if !ok {
                return Err(ConfigError::BadOrigin(origin.clone()));
            }
        }
        for host in &self.allow_hosts {
            if host.is_empty() || host.contains(['/', ':', ' ']) {
                return Err(ConfigError::BadHost(host.clone()));
            }
        }
        if self.lsl && !cfg!(feature = "lsl") {
            return Err(ConfigError::NoLsl);
        }
        Ok(())
    }

    pub fn socket_addr(&self) -> SocketAddr {
        SocketAddr::new(self.bind, self.port)
    }

    pub fn models_dir(&self) -> PathBuf {
        self.models_dir
            .clone()
            .unwrap_or_else(|| self.recordings_dir.join("models"))
    }
}

/// `static/` in the current directory, else next to the workspace root of this build.
pub fn default_static_dir() -> PathBuf {
    let here = PathBuf::from("static");
    if here.is_dir() {
        return here;
    }
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("static");
    if repo.is_dir() {
        repo
    } else {
        here
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn token_required_beyond_loopback() {
        let mut c = ServeConfig {
            bind: "0.0.0.0".parse().expect("addr"),
            ..Default::default()
        };
        assert_eq!(c.validate(), Err(ConfigError::TokenRequired(c.bind)));
        c.token = Some(String::new());
        assert_eq!(c.validate(), Err(ConfigError::EmptyToken));
        c.token = Some("s3cret".into());
        assert_eq!(c.validate(), Ok(()));
        let local = ServeConfig {
            bind: "::1".parse().expect("addr"),
            ..Default::default()
        };
        assert_eq!(local.validate(), Ok(()));
    }

    #[test]
    fn horizon_is_checked() {
        let c = ServeConfig {
            horizon_ms: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(c.validate(), Err(ConfigError::BadHorizon(_))));
        let c = ServeConfig {
            horizon_ms: 5000.0,
            ..Default::default()
        };
        assert!(matches!(c.validate(), Err(ConfigError::BadHorizon(_))));
    }
}
