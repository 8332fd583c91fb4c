//! Shared helpers for the end-to-end tests: a server on an ephemeral port, a minimal HTTP/1.1
//! client over a real TCP socket, a websocket client, and a synthetic gait source and trainer
//! (test doubles used where the devices crate's emulator is not needed).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::SyncSender;
use std::sync::Arc;
use std::time::{Duration, Instant};

use gaitcast::models::{Progress, Trained, Trainer};
use gaitcast::source::{FrameSource, ImuInput, LegInput, SourceError, SourceFactory, SourceFrame};
use gaitcast::{RunningServer, ServeConfig, SourceSpec};
use gaitcast_method::{SagittalSample, Trial, TrialBuilder};
use gaitcast_wire::{DeviceHealth, DeviceRole, EmulatorRequest, LinkState, ServerMsg};
use tokio_tungstenite::tungstenite::{self, Message, WebSocket};

// ---------------------------------------------------------------- synthetic gait

/// A deterministic walking pattern: stride phase advancing at `cadence_hz`, right leg half a
/// cycle behind. Angles in deg, forces in counts (heel loads first, toe last in stance).
#[derive(Debug, Clone, Copy)]
pub struct SyntheticGait {
    pub cadence_hz: f64,
}

fn bump(phase: f64, start: f64, end: f64) -> f64 {
    if phase < start || phase > end {
        return 0.0;
    }
    let x = std::f64::consts::PI * (phase - start) / (end - start);
    x.sin().powi(2)
}

impl SyntheticGait {
    /// One leg at time `t_secs`, phase offset `offset` (cycles).
    pub fn leg(&self, t_secs: f64, offset: f64) -> LegInput {
        let tau = std::f64::consts::TAU;
        let phase = (self.cadence_hz * t_secs + offset).rem_euclid(1.0);
        let w = tau * self.cadence_hz;
        let angle_deg = 20.0 * (tau * phase).sin() + 6.0 * (2.0 * tau * phase + 1.0).sin();
        let sag_gyro_dps =
            20.0 * w * (tau * phase).cos() + 12.0 * w * (2.0 * tau * phase + 1.0).cos();
        let shoe = [
            2400.0 * bump(phase, 0.0, 0.32),
            2000.0 * bump(phase, 0.30, 0.62),
            1500.0 * bump(phase, 0.12, 0.55),
            1200.0 * bump(phase, 0.15, 0.5),
        ];
        LegInput {
            imu: Some(ImuInput {
                angle_deg,
                sag_gyro_dps,
                tilt_frontal_deg: 2.0,
                gyro_dps: [sag_gyro_dps, 0.0, 0.0],
                acc_ms2: [0.0, 9.81, 0.0],
            }),
            shoe_raw_counts: Some(shoe.map(|f| f + 30.0)),
        }
    }

    /// Trials (left and right) of `secs` seconds at the frame rate, for training; forces
    /// tared (the 30-count floor removed).
    pub fn trials(&self, secs: f64) -> Vec<Trial> {
        let rate_hz = gaitcast_wire::FRAME_RATE_HZ;
        let n = (secs * rate_hz) as usize;
        [0.0, 0.5]
            .iter()
            .enumerate()
            .map(|(k, offset)| {
                let mut trial = TrialBuilder::new(format!("synthetic:{k}"), rate_hz);
                for i in 0..n {
                    let leg = self.leg(i as f64 / rate_hz, *offset);
                    trial.push(
                        leg.imu.as_ref().map(|m| SagittalSample {
                            angle_deg: m.angle_deg,
                            sag_gyro_dps: m.sag_gyro_dps,
                        }),
                        leg.shoe_raw_counts.map(|c| c.map(|f| f - 30.0)),
                    );
                }
                trial.build()
            })
            .collect()
    }
}

/// A frame source producing [`SyntheticGait`] frames in real time at 100 Hz on a named
/// thread (test double for the emulator).
pub struct SyntheticSource {
    stop: Arc<AtomicBool>,
    frames_sent: Arc<std::sync::atomic::AtomicU64>,
}

impl FrameSource for SyntheticSource {
    fn describe(&self) -> String {
        "synthetic".into()
    }
    fn health(&self) -> Vec<DeviceHealth> {
        let frames = self.frames_sent.load(Ordering::Relaxed);
        DeviceRole::ALL
            .iter()
            .map(|role| DeviceHealth {
                role: *role,
                port: format!("synthetic:{}", role.as_str()),
                state: LinkState::Streaming,
                firmware: Some("synthetic 1".into()),
                frames,
                crc_errors: 0,
                framing_errors: 0,
                seq_gaps: 0,
                raw_copy_dropped: 0,
                bytes: 0,
                rate_hz: 100.0,
                last_seen_ms_ago: Some(0.0),
                clock_offset_ms: None,
                clock_drift_ppm: None,
                last_error: None,
            })
            .collect()
    }
    fn control(&self, _request: &EmulatorRequest) -> Result<(), SourceError> {
        Err(SourceError::NotEmulated("synthetic".into()))
    }
    fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

impl SyntheticSource {
    /// A factory for [`SourceSpec::Custom`].
    pub fn factory(gait: SyntheticGait) -> SourceFactory {
        Arc::new(move |tx: SyncSender<SourceFrame>| {
            let stop = Arc::new(AtomicBool::new(false));
            let frames_sent = Arc::new(std::sync::atomic::AtomicU64::new(0));
            let (s, f) = (stop.clone(), frames_sent.clone());
            std::thread::Builder::new()
                .name("synthetic-source".into())
                .spawn(move || {
                    let start = Instant::now();
                    let t0_ms = gaitcast_wire::now_ms();
                    for seq in 0u64.. {
                        if s.load(Ordering::Relaxed) {
                            break;
                        }
                        let due = start + Duration::from_millis(seq * 10);
                        if let Some(wait) = due.checked_duration_since(Instant::now()) {
                            std::thread::sleep(wait);
                        }
                        let t = seq as f64 / 100.0;
                        let frame = SourceFrame {
                            seq,
                            t_host_ms: t0_ms + t * 1000.0,
                            legs: [gait.leg(t, 0.0), gait.leg(t, 0.5)],
                            raw: Vec::new(),
                        };
                        match tx.try_send(frame) {
                            Ok(()) => {
                                f.fetch_add(1, Ordering::Relaxed);
                            }
                            Err(std::sync::mpsc::TrySendError::Full(_)) => {}
                            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => break,
                        }
                    }
                })?;
            Ok(Arc::new(SyntheticSource { stop, frames_sent }) as Arc<dyn FrameSource>)
        })
    }
}

/// Trains the real method on [`SyntheticGait`] trials (first model) and on sessions as usual.
pub struct SyntheticTrainer(pub SyntheticGait);

impl Trainer for SyntheticTrainer {
    fn train_sessions(
        &self,
        dir: &std::path::Path,
        ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Trained> {
        gaitcast::trainer::MethodTrainer.train_sessions(dir, ids, progress)
    }
    fn train_library(
        &self,
        dir: &std::path::Path,
        ids: &[String],
        progress: Progress<'_>,
    ) -> anyhow::Result<Trained> {
        gaitcast::trainer::MethodTrainer.train_library(dir, ids, progress)
    }
    fn train_first(&self, progress: Progress<'_>) -> anyhow::Result<Trained> {
        gaitcast::trainer::MethodTrainer::train(
            &self.0.trials(30.0),
            "synthetic gait, 30 s".to_string(),
            progress,
        )
    }
}

// ---------------------------------------------------------------- server

/// A server on an ephemeral loopback port with a temp recordings dir.
pub struct TestServer {
    pub server: RunningServer,
    pub dir: tempfile::TempDir,
}

impl TestServer {
    pub fn addr(&self) -> SocketAddr {
        self.server.addr
    }
    pub fn recordings(&self) -> PathBuf {
        self.dir.path().join("recordings")
    }
}

/// The test config: port 0, temp dirs, no batching delay.
pub fn test_config(dir: &tempfile::TempDir, source: SourceSpec) -> ServeConfig {
    ServeConfig {
        port: 0,
        recordings_dir: dir.path().join("recordings"),
        static_dir: dir.path().join("static"),
        batch_ms: 0,
        source,
        ..Default::default()
    }
}

/// Starts a server on the synthetic source; `first_model` trains one on synthetic gait.
pub fn start_synthetic(first_model: bool, edit: impl FnOnce(&mut ServeConfig)) -> TestServer {
    let dir = match tempfile::tempdir() {
        Ok(d) => d,
        Err(e) => panic!("tempdir: {e}"),
    };
    let gait = SyntheticGait { cadence_hz: 0.9 };
    let mut config = test_config(
        &dir,
        SourceSpec::Custom {
            name: "synthetic".into(),
            factory: SyntheticSource::factory(gait),
        },
    );
    config.first_model = first_model;
    edit(&mut config);
    let trainer: Arc<dyn Trainer> = Arc::new(SyntheticTrainer(gait));
    match RunningServer::start_with(config, Some(trainer)) {
        Ok(server) => TestServer { server, dir },
        Err(e) => panic!("server did not start: {e:#}"),
    }
}

// ---------------------------------------------------------------- HTTP

/// An HTTP answer.
#[derive(Debug)]
pub struct HttpResponse {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl HttpResponse {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
    pub fn json(&self) -> serde_json::Value {
        match serde_json::from_slice(&self.body) {
            Ok(v) => v,
            Err(e) => panic!("answer {} is not JSON ({e}): {}", self.status, self.text()),
        }
    }
}

/// One HTTP/1.1 request over a fresh TCP connection (`Connection: close`).
pub fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> std::io::Result<HttpResponse> {
    let mut stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_secs(20)))?;
    let mut req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("\r\n");
    stream.write_all(req.as_bytes())?;
    stream.write_all(body)?;
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw)?;
    parse_response(&raw).ok_or_else(|| {
        std::io::Error::other(format!(
            "unparseable HTTP answer: {:?}",
            String::from_utf8_lossy(&raw[..raw.len().min(300)])
        ))
    })
}

/// Sends `request` (a whole HTTP/1.1 request, as bytes) over a fresh TCP connection and reads
/// the answer until the server closes; for requests [`http`] cannot make (other Host headers,
/// bodies that lie about their length).
pub fn raw_http(addr: SocketAddr, request: &[u8]) -> std::io::Result<HttpResponse> {
    let mut stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_secs(20)))?;
    stream.write_all(request)?;
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw)?;
    parse_response(&raw).ok_or_else(|| {
        std::io::Error::other(format!(
            "unparseable HTTP answer: {:?}",
            String::from_utf8_lossy(&raw[..raw.len().min(300)])
        ))
    })
}

/// Parses an HTTP/1.1 answer (status line, headers, plain or chunked body).
pub fn parse_response(raw: &[u8]) -> Option<HttpResponse> {
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n")?;
    let head = std::str::from_utf8(&raw[..split]).ok()?;
    let mut lines = head.split("\r\n");
    let status: u16 = lines.next()?.split(' ').nth(1)?.parse().ok()?;
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| {
            l.split_once(':')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        })
        .collect();
    let rest = &raw[split + 4..];
    let chunked = headers
        .iter()
        .any(|(k, v)| k.eq_ignore_ascii_case("transfer-encoding") && v.contains("chunked"));
    let body = if chunked {
        dechunk(rest)?
    } else {
        rest.to_vec()
    };
    Some(HttpResponse {
        status,
        headers,
        body,
    })
}

fn dechunk(mut data: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    loop {
        let line_end = data.windows(2).position(|w| w == b"\r\n")?;
        let size_text = std::str::from_utf8(&data[..line_end]).ok()?;
        let size = usize::from_str_radix(size_text.split(';').next()?.trim(), 16).ok()?;
        data = &data[line_end + 2..];
        if size == 0 {
            return Some(out);
        }
        out.extend_from_slice(data.get(..size)?);
        data = data.get(size + 2..)?;
    }
}

/// GET, panicking on socket errors (the test fails with the reason).
pub fn get(addr: SocketAddr, path: &str) -> HttpResponse {
    http(addr, "GET", path, &[], b"").unwrap_or_else(|e| panic!("GET {path}: {e}"))
}

/// POST a JSON body.
pub fn post(addr: SocketAddr, path: &str, body: &str) -> HttpResponse {
    http(
        addr,
        "POST",
        path,
        &[("Content-Type", "application/json")],
        body.as_bytes(),
    )
    .unwrap_or_else(|e| panic!("POST {path}: {e}"))
}

// ---------------------------------------------------------------- websocket

/// A blocking websocket client over a plain TCP socket.
pub type Ws = WebSocket<TcpStream>;

/// Connects to `/ws` (with an optional query string), read timeout 5 s.
pub fn ws_connect(addr: SocketAddr, query: &str) -> Result<Ws, tungstenite::Error> {
    let stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    let url = format!("ws://{addr}/ws{query}");
    match tungstenite::client(url, stream) {
        Ok((ws, _response)) => Ok(ws),
        Err(tungstenite::HandshakeError::Failure(e)) => Err(e),
        Err(tungstenite::HandshakeError::Interrupted(_)) => {
            Err(tungstenite::Error::ConnectionClosed)
        }
    }
}

/// Reads the next server message (panics on a non-JSON or unknown message).
pub fn ws_next(ws: &mut Ws) -> Result<ServerMsg, tungstenite::Error> {
    loop {
        match ws.read()? {
            Message::Text(text) => {
                return Ok(serde_json::from_str(&text)
                    .unwrap_or_else(|e| panic!("unknown server message ({e}): {text}")));
            }
            Message::Close(_) => return Err(tungstenite::Error::ConnectionClosed),
            _ => continue,
        }
    }
}

/// Frames (and dropped count) received on `ws` during `window`, other messages collected.
pub struct Received {
    pub frames: Vec<gaitcast_wire::Frame>,
    pub dropped: u64,
    pub others: Vec<ServerMsg>,
}

pub fn collect_for(ws: &mut Ws, window: Duration) -> Received {
    let end = Instant::now() + window;
    let mut out = Received {
        frames: Vec::new(),
        dropped: 0,
        others: Vec::new(),
    };
    while Instant::now() < end {
        match ws_next(ws) {
            Ok(ServerMsg::Frames {
                frames, dropped, ..
            }) => {
                out.frames.extend(frames);
                out.dropped += dropped;
            }
            Ok(other) => out.others.push(other),
            Err(e) => panic!("websocket read failed: {e}"),
        }
    }
    out
}

/// Polls `cond` every 50 ms until it holds or `timeout` passes.
pub fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    cond()
}

/// Reads 300 ms windows until at least 90 % of the frames of three windows in a row satisfy `pred` (the
/// pipeline's start-up transient is over: clock sync has seen prompt samples, the estimators
/// have seen a first heel strike), or `timeout` passes. Returns the time it took, `None` if it
/// never settled. The steady-state assertions that follow measure a fresh window.
pub fn settle(
    ws: &mut Ws,
    timeout: Duration,
    pred: impl Fn(&gaitcast_wire::Frame) -> bool,
) -> Option<Duration> {
    let start = Instant::now();
    let mut good_windows = 0;
    while start.elapsed() < timeout {
        let got = collect_for(ws, Duration::from_millis(300));
        let ok = got.frames.iter().filter(|f| pred(f)).count();
        if !got.frames.is_empty() && ok * 10 >= got.frames.len() * 9 {
            good_windows += 1;
            if good_windows >= 3 {
                eprintln!("settled after {:?}", start.elapsed());
                return Some(start.elapsed());
            }
        } else {
            good_windows = 0;
        }
    }
    None
}
