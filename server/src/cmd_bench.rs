//! `gaitcast bench`: end-to-end latency from a frame's last byte written to a pty to the
//! websocket message that carries it, p50/p99, for sets of 4 emulated devices on pty pairs
//! and websocket clients.
//!
//! Each set of 4 devices (left/right IMU, left/right shoe) is served by its own in-process
//! server reading the ptys through the devices crate's serial readers, exactly as hardware
//! (`--devices FILE`), with a trained model running. A writer thread per set writes one
//! frame per device every 10 ms (real protocol: COBS + CRC-16, hello every second) and
//! notes when the last byte of each tick went out. The left shoe's `met_outer` count
//! carries the tick number (mod 4000), so a client finds the write time of every frame it
//! receives in `force_raw_counts[3]`. Clients are spread round-robin over the servers.

use std::io::Write;
use std::net::TcpStream;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use gaitcast_devices::emulator::{FrameGenerator, GaitCondition};
use gaitcast_devices::protocol::{
    encode_frame, standard_layout, DeviceKind, Frame, Hello, ImuRaw, Payload, ShoeRaw,
};
use gaitcast_devices::sample::role_index;
use gaitcast_devices::{AssembledFrame, DeviceConfig, DevicesConfig, WireFormat};
use gaitcast_wire::{DeviceRole, ServerMsg};
use serialport::{SerialPort, TTYPort};
use tokio_tungstenite::tungstenite;

use crate::config::{ServeConfig, SourceSpec};
use crate::models::{ModelMeta, ModelStore, Trainer};
use crate::server::RunningServer;

/// The tick number rides in the left shoe's met_outer count, modulo this.
const MARKER_MODULO: u64 = 4000;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Seconds measured per configuration (after 2 s of warm-up).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Websocket clients per configuration.
    #[arg(long, default_value_t = 8)]
    pub clients: usize,
    /// Device counts to measure (multiples of 4), comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![4usize, 32])]
    pub devices: Vec<usize>,
    /// Websocket batch interval (ms); 0 = send each frame at once.
    #[arg(long, default_value_t = 0)]
    pub batch_ms: u64,
    /// Live outputs to measure, comma separated; each device count runs once per entry, in
    /// this order. `foxglove` runs each server's Foxglove WebSocket server (loopback, any
    /// port) with one Foxglove client per server subscribed to every channel; `lsl` publishes
    /// each server's LSL outlets (`serve --lsl`; needs the `lsl` feature).
    #[arg(long, value_delimiter = ',', default_values_t = vec![BenchOutputs::None])]
    pub outputs: Vec<BenchOutputs>,
    /// Repeat the whole list of configurations this many times, interleaved, so that a change
    /// of the machine's load during the run reaches every configuration alike.
    #[arg(long, default_value_t = 1)]
    pub rounds: usize,
}

/// Which live outputs a measured server runs besides its websocket clients.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchOutputs {
    #[value(name = "none")]
    None,
    #[value(name = "foxglove")]
    Foxglove,
    #[value(name = "lsl")]
    Lsl,
    #[value(name = "foxglove+lsl")]
    FoxgloveLsl,
}

impl BenchOutputs {
    fn foxglove(self) -> bool {
        matches!(self, Self::Foxglove | Self::FoxgloveLsl)
    }

    fn lsl(self) -> bool {
        matches!(self, Self::Lsl | Self::FoxgloveLsl)
    }

    fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Foxglove => "foxglove",
            Self::Lsl => "lsl",
            Self::FoxgloveLsl => "foxglove+lsl",
        }
    }
}

impl std::fmt::Display for BenchOutputs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Default for Args {
    fn default() -> Self {
        Self {
            seconds: 10.0,
            clients: 8,
            devices: vec![4, 32],
            batch_ms: 0,
            outputs: vec![BenchOutputs::None],
            rounds: 1,
        }
    }
}

/// Latency figures of one configuration (ms).
#[derive(Debug, Clone)]
pub struct BenchResult {
    pub devices: usize,
    pub clients: usize,
    pub batch_ms: u64,
    pub frames_written: u64,
    pub frames_received: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// Last byte written to the server's `sent_ms` (wall clock; the part before the socket).
    pub server_p50_ms: f64,
    pub server_p99_ms: f64,
    /// The live outputs that ran, and the Foxglove messages its clients received.
    pub outputs: BenchOutputs,
    /// Which pass over the configurations (1-based, see `--rounds`).
    pub round: usize,
    pub foxglove_messages: u64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    crate::cmd_serve::init_logging_quiet();
    anyhow::ensure!(
        args.seconds > 0.0 && args.seconds.is_finite(),
        "--seconds must be positive"
    );
    anyhow::ensure!(args.clients > 0, "--clients must be at least 1");
    anyhow::ensure!(args.rounds > 0, "--rounds must be at least 1");
    anyhow::ensure!(
        !args.outputs.is_empty(),
        "--outputs needs at least one entry"
    );
    if args.outputs.iter().any(|o| o.lsl()) && !cfg!(feature = "lsl") {
        anyhow::bail!(
            "--outputs lsl: this binary was built without the `lsl` feature \
             (cargo build --release -p gaitcast --features lsl)"
        );
    }
    for &devices in &args.devices {
        anyhow::ensure!(
            devices >= 4 && devices % 4 == 0,
            "--devices {devices}: give multiples of 4"
        );
    }
    let work = std::env::temp_dir().join(format!("gaitcast-bench-{}", std::process::id()));
    std::fs::create_dir_all(&work).with_context(|| format!("cannot create {}", work.display()))?;
    let result = (|| {
        let models_dir = work.join("models");
        println!("training the benchmark model from emulated walking ...");
        prepare_model(&models_dir)?;
        let mut results = Vec::new();
        for round in 1..=args.rounds {
            for &devices in &args.devices {
                for &outputs in &args.outputs {
                    println!(
                        "round {round}: measuring {devices} devices, {} clients, live outputs \
                         {outputs}, {:.0} s ...",
                        args.clients, args.seconds
                    );
                    results.push(measure(
                        &work,
                        &models_dir,
                        devices / 4,
                        outputs,
                        round,
                        &args,
                    )?);
                }
            }
        }
        print_table(&results);
        Ok(())
    })();
    if let Err(e) = std::fs::remove_dir_all(&work) {
        tracing::warn!(dir = %work.display(), error = %e, "bench: could not remove the work dir");
    }
    result
}

/// Trains one model (as the server would at first start) into `dir`.
fn prepare_model(dir: &Path) -> anyhow::Result<()> {
    let trainer = crate::trainer::MethodTrainer;
    let trained = trainer.train_first(&|_, _| {})?;
    let model = trained.model;
    let store = ModelStore::new(dir.to_path_buf(), None);
    store.save(
        &model,
        &ModelMeta {
            id: model.id().to_string(),
            created_ms: gaitcast_wire::now_ms(),
            sessions: Vec::new(),
            eval: None,
            trained_on: trained.trained_on,
        },
    )?;
    Ok(())
}

/// Write times of ticks, ns since `base`, indexed by tick mod [`MARKER_MODULO`].
struct WriteLog {
    base: Instant,
    ns: Vec<AtomicU64>,
    /// The same instants as wall-clock ms since the Unix epoch (f64 bits), to compare with
    /// the server's `sent_ms`.
    wall_ms: Vec<AtomicU64>,
}

/// Four pty pairs and the server reading them.
struct DeviceSet {
    masters: Vec<(DeviceRole, TTYPort, TTYPort)>,
    server: RunningServer,
}

fn open_set(
    work: &Path,
    models_dir: &Path,
    index: usize,
    outputs: BenchOutputs,
    args: &Args,
) -> anyhow::Result<DeviceSet> {
    let mut masters = Vec::new();
    let mut devices = Vec::new();
    for role in DeviceRole::ALL {
        let (master, slave) = TTYPort::pair().context("cannot open a pty pair")?;
        let port = slave.name().context("pty slave has no name")?;
        devices.push(DeviceConfig {
            role,
            port,
            baud: 115_200,
            format: WireFormat::Binary,
            text: None,
        });
        masters.push((role, master, slave));
    }
    let dir = work.join(format!("set{index}"));
    std::fs::create_dir_all(&dir)?;
    let devices_file = dir.join("devices.toml");
    std::fs::write(&devices_file, DevicesConfig { device: devices }.to_toml()?)?;
    let config = ServeConfig {
        port: 0,
        recordings_dir: dir.join("recordings"),
        models_dir: Some(models_dir.to_path_buf()),
        static_dir: dir.join("static"),
        batch_ms: args.batch_ms,
        first_model: false,
        source: SourceSpec::DevicesFile(devices_file),
        foxglove: outputs
            .foxglove()
            .then_some(crate::foxglove_out::FoxgloveSpec {
                bind: std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST),
                port: 0,
            }),
        lsl: outputs.lsl(),
        ..Default::default()
    };
    let server = RunningServer::start(config)?;
    Ok(DeviceSet { masters, server })
}

/// One device frame of tick `k` for `role`.
fn device_frame(role: DeviceRole, k: u64, frame: &AssembledFrame) -> Frame {
    let kind = DeviceKind::of_role(role);
    let payload = match role {
        DeviceRole::LeftImu => {
            Payload::Imu(ImuRaw::from_sample(&frame.left_imu.unwrap_or_default()))
        }
        DeviceRole::RightImu => {
            Payload::Imu(ImuRaw::from_sample(&frame.right_imu.unwrap_or_default()))
        }
        DeviceRole::LeftShoe => {
            let mut shoe = frame.left_shoe.unwrap_or_default();
            shoe.counts[3] = (k % MARKER_MODULO) as f64;
            Payload::Shoe(ShoeRaw::from_sample(&shoe))
        }
        DeviceRole::RightShoe => {
            Payload::Shoe(ShoeRaw::from_sample(&frame.right_shoe.unwrap_or_default()))
        }
    };
    Frame {
        kind,
        device_id: role_index(role) as u8,
        seq: k as u16,
        device_ms: 5_000 + (k * 10) as u32,
        payload,
    }
}

fn hello_frame(role: DeviceRole, k: u64) -> Frame {
    let kind = DeviceKind::of_role(role);
    let hello = Hello {
        firmware: "gaitcast-bench 1.0.0".into(),
        channels: standard_layout(kind),
    };
    Frame {
        kind,
        device_id: role_index(role) as u8,
        seq: k as u16,
        device_ms: 5_000 + (k * 10) as u32,
        payload: Payload::Hello(hello),
    }
}

/// Writes ticks at 100 Hz until `stop`; returns ticks written.
fn write_ticks(
    masters: &mut [(DeviceRole, TTYPort, TTYPort)],
    log: &WriteLog,
    stop: &AtomicBool,
    seed: u64,
) -> anyhow::Result<u64> {
    let start = Instant::now();
    let mut signal = FrameGenerator::new(GaitCondition::default(), seed);
    let mut bytes = Vec::with_capacity(256);
    for k in 0u64.. {
        if stop.load(Ordering::Relaxed) {
            return Ok(k);
        }
        if let Some(wait) =
            (start + Duration::from_millis(k * 10)).checked_duration_since(Instant::now())
        {
            std::thread::sleep(wait);
        }
        let frame = signal.next().context("emulated signal ended")?;
        for (role, master, _slave) in masters.iter_mut() {
            bytes.clear();
            if k % 100 == 0 {
                bytes.extend(encode_frame(&hello_frame(*role, k)));
            }
            bytes.extend(encode_frame(&device_frame(*role, k, &frame)));
            master
                .write_all(&bytes)
                .with_context(|| format!("writing to the {} pty", role.as_str()))?;
        }
        let ns = log.base.elapsed().as_nanos() as u64;
        let slot = (k % MARKER_MODULO) as usize;
        log.wall_ms[slot].store(gaitcast_wire::now_ms().to_bits(), Ordering::Release);
        log.ns[slot].store(ns, Ordering::Release);
    }
    Ok(0)
}

/// Reads websocket messages until `stop`, recording latencies after `warm_up`.
/// Latencies one client saw (ms): last byte written to message received, and to the
/// server's `sent_ms` (the server-side part).
#[derive(Default)]
struct Latencies {
    received_ms: Vec<f64>,
    sent_ms: Vec<f64>,
}

fn client(
    addr: std::net::SocketAddr,
    logs: &[Arc<WriteLog>],
    set: usize,
    warm_up: Instant,
    stop: &AtomicBool,
    out: &Mutex<Latencies>,
) -> anyhow::Result<u64> {
    let stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_millis(500)))?;
    stream.set_nodelay(true)?;
    let (mut ws, _) = tungstenite::client(format!("ws://{addr}/ws"), stream)
        .map_err(|e| anyhow::anyhow!("websocket handshake: {e}"))?;
    let log = &logs[set];
    let mut latencies = Latencies::default();
    let mut received = 0;
    while !stop.load(Ordering::Relaxed) {
        let msg = match ws.read() {
            Ok(tungstenite::Message::Text(t)) => t,
            Ok(_) => continue,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(e) => return Err(anyhow::anyhow!("websocket read: {e}")),
        };
        let now_ns = log.base.elapsed().as_nanos() as u64;
        let Ok(ServerMsg::Frames { frames, .. }) = serde_json::from_str::<ServerMsg>(&msg) else {
            continue;
        };
        if Instant::now() < warm_up {
            continue;
        }
        for f in frames {
            let Some(marker) = f.left.force_raw_counts[3] else {
                continue;
            };
            let slot = (marker as u64 % MARKER_MODULO) as usize;
            let written_ns = log.ns[slot].load(Ordering::Acquire);
            if written_ns > 0 && now_ns >= written_ns {
                latencies
                    .received_ms
                    .push((now_ns - written_ns) as f64 / 1e6);
                latencies
                    .sent_ms
                    .push(f.sent_ms - f64::from_bits(log.wall_ms[slot].load(Ordering::Acquire)));
                received += 1;
            }
        }
    }
    let mut all = gaitcast_wire::sync::lock(out, "bench latencies");
    all.received_ms.extend(latencies.received_ms);
    all.sent_ms.extend(latencies.sent_ms);
    Ok(received)
}

fn measure(
    work: &Path,
    models_dir: &Path,
    sets: usize,
    outputs: BenchOutputs,
    round: usize,
    args: &Args,
) -> anyhow::Result<BenchResult> {
    let mut device_sets = (0..sets)
        .map(|i| open_set(work, models_dir, i, outputs, args))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let base = Instant::now();
    let logs: Vec<Arc<WriteLog>> = (0..sets)
        .map(|_| {
            let zeros = || (0..MARKER_MODULO).map(|_| AtomicU64::new(0)).collect();
            Arc::new(WriteLog {
                base,
                ns: zeros(),
                wall_ms: zeros(),
            })
        })
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let latencies = Arc::new(Mutex::new(Latencies::default()));
    let warm_up = Instant::now() + Duration::from_secs(2);
    let addrs: Vec<_> = device_sets.iter().map(|s| s.server.addr).collect();
    let foxglove_addrs: Vec<_> = device_sets
        .iter()
        .filter_map(|s| s.server.foxglove_addr)
        .collect();
    let result = std::thread::scope(|scope| -> anyhow::Result<BenchResult> {
        let writers: Vec<_> = device_sets
            .iter_mut()
            .enumerate()
            .map(|(i, set)| {
                let (log, stop) = (logs[i].clone(), stop.clone());
                std::thread::Builder::new()
                    .name(format!("bench-writer-{i}"))
                    .spawn_scoped(scope, move || {
                        write_ticks(&mut set.masters, &log, &stop, 100 + i as u64)
                    })
            })
            .collect::<Result<_, _>>()?;
        std::thread::sleep(Duration::from_millis(300));
        let clients: Vec<_> = (0..args.clients)
            .map(|c| {
                let (set, addr) = (c % sets, addrs[c % sets]);
                let (logs, stop, latencies) = (&logs, stop.clone(), latencies.clone());
                std::thread::Builder::new()
                    .name(format!("bench-client-{c}"))
                    .spawn_scoped(scope, move || {
                        client(addr, logs, set, warm_up, &stop, &latencies)
                    })
            })
            .collect::<Result<_, _>>()?;
        let foxglove_clients: Vec<_> = foxglove_addrs
            .iter()
            .enumerate()
            .map(|(i, addr)| {
                let (addr, stop) = (*addr, stop.clone());
                std::thread::Builder::new()
                    .name(format!("bench-foxglove-{i}"))
                    .spawn_scoped(scope, move || foxglove_client(addr, &stop))
            })
            .collect::<Result<_, _>>()?;
        std::thread::sleep(Duration::from_secs_f64(2.0 + args.seconds));
        stop.store(true, Ordering::Relaxed);
        let mut foxglove_messages = 0;
        for c in foxglove_clients {
            foxglove_messages += c
                .join()
                .map_err(|_| anyhow::anyhow!("Foxglove client thread panicked"))??;
        }
        let mut written = 0;
        for w in writers {
            written += w
                .join()
                .map_err(|_| anyhow::anyhow!("writer thread panicked"))??;
        }
        let mut received = 0;
        for c in clients {
            received += c
                .join()
                .map_err(|_| anyhow::anyhow!("client thread panicked"))??;
        }
        let (mut all, mut server_side) = match latencies.lock() {
            Ok(l) => (l.received_ms.clone(), l.sent_ms.clone()),
            Err(_) => anyhow::bail!("a client thread panicked while reporting"),
        };
        anyhow::ensure!(!all.is_empty(), "no frame reached a client");
        all.sort_by(f64::total_cmp);
        server_side.sort_by(f64::total_cmp);
        Ok(BenchResult {
            devices: sets * 4,
            clients: args.clients,
            batch_ms: args.batch_ms,
            frames_written: written,
            frames_received: received,
            p50_ms: percentile(&all, 0.50),
            p99_ms: percentile(&all, 0.99),
            max_ms: all.last().copied().unwrap_or(f64::NAN),
            server_p50_ms: percentile(&server_side, 0.50),
            server_p99_ms: percentile(&server_side, 0.99),
            outputs,
            round,
            foxglove_messages,
        })
    });
    for set in device_sets {
        set.server.stop();
    }
    result
}

/// A Foxglove WebSocket protocol client: subscribes to every advertised channel and counts
/// the binary message-data messages until `stop`.
fn foxglove_client(addr: std::net::SocketAddr, stop: &AtomicBool) -> anyhow::Result<u64> {
    use tungstenite::client::IntoClientRequest;
    let stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_millis(500)))?;
    stream.set_nodelay(true)?;
    let mut request = format!("ws://{addr}")
        .into_client_request()
        .map_err(|e| anyhow::anyhow!("Foxglove request: {e}"))?;
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        tungstenite::http::HeaderValue::from_static("foxglove.sdk.v1"),
    );
    let (mut ws, _) = tungstenite::client(request, stream)
        .map_err(|e| anyhow::anyhow!("Foxglove websocket handshake: {e}"))?;
    let mut subscribed = false;
    let mut messages = 0;
    while !stop.load(Ordering::Relaxed) {
        match ws.read() {
            Ok(tungstenite::Message::Text(t)) if !subscribed => {
                let v: serde_json::Value = serde_json::from_str(&t)?;
                if v["op"] != "advertise" {
                    continue;
                }
                let subs: Vec<serde_json::Value> = v["channels"]
                    .as_array()
                    .map(|a| {
                        a.iter()
                            .enumerate()
                            .map(|(i, c)| serde_json::json!({"id": i, "channelId": c["id"]}))
                            .collect()
                    })
                    .unwrap_or_default();
                let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                ws.send(tungstenite::Message::Text(msg.to_string().into()))
                    .map_err(|e| anyhow::anyhow!("Foxglove subscribe: {e}"))?;
                subscribed = true;
            }
            Ok(tungstenite::Message::Binary(b)) if b.first() == Some(&1) => messages += 1,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(anyhow::anyhow!("Foxglove websocket read: {e}")),
        }
    }
    Ok(messages)
}

/// Nearest-rank percentile of sorted values.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn print_table(results: &[BenchResult]) {
    println!();
    println!("| round | live outputs | devices | ws clients | batch ms | ticks written | frames received | p50 ms | p99 ms | max ms | to sent_ms p50 | to sent_ms p99 | Foxglove messages |");
    println!(
        "| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
    );
    for r in results {
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} |",
            r.round,
            r.outputs,
            r.devices,
            r.clients,
            r.batch_ms,
            r.frames_written,
            r.frames_received,
            r.p50_ms,
            r.p99_ms,
            r.max_ms,
            r.server_p50_ms,
            r.server_p99_ms,
            r.foxglove_messages
        );
    }
    let summary = ratio_summary(results);
    if !summary.is_empty() {
        println!();
        for line in summary {
            println!("{line}");
        }
    }
}

/// Median over rounds of a configuration's p99 and p50 (ms), and its ratio to the
/// configuration without live outputs at the same device count; and the ratio of the largest
/// to the smallest device count without live outputs. Empty with only one configuration.
fn ratio_summary(results: &[BenchResult]) -> Vec<String> {
    let median_of = |outputs: BenchOutputs, devices: usize, pick: fn(&BenchResult) -> f64| {
        let mut v: Vec<f64> = results
            .iter()
            .filter(|r| r.outputs == outputs && r.devices == devices)
            .map(pick)
            .collect();
        v.sort_by(f64::total_cmp);
        match v.len() {
            0 => None,
            n if n % 2 == 1 => Some(v[n / 2]),
            n => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
        }
    };
    let mut configs: Vec<(BenchOutputs, usize)> = Vec::new();
    for r in results {
        if !configs.contains(&(r.outputs, r.devices)) {
            configs.push((r.outputs, r.devices));
        }
    }
    if configs.len() < 2 {
        return Vec::new();
    }
    let mut lines = Vec::new();
    for &(outputs, devices) in &configs {
        let (Some(p50), Some(p99)) = (
            median_of(outputs, devices, |r| r.p50_ms),
            median_of(outputs, devices, |r| r.p99_ms),
        ) else {
            continue;
        };
        let mut line = format!(
            "{outputs}, {devices} devices: median over rounds p50 {p50:.3} ms, p99 {p99:.3} ms"
        );
        if outputs != BenchOutputs::None {
            if let Some(base) = median_of(BenchOutputs::None, devices, |r| r.p99_ms) {
                if base > 0.0 {
                    line.push_str(&format!("; p99 ratio to none: {:.2}", p99 / base));
                }
            }
        }
        lines.push(line);
    }
    let counts: Vec<usize> = configs
        .iter()
        .filter(|c| c.0 == BenchOutputs::None)
        .map(|c| c.1)
        .collect();
    if let (Some(&small), Some(&large)) = (counts.iter().min(), counts.iter().max()) {
        if small != large {
            if let (Some(a), Some(b)) = (
                median_of(BenchOutputs::None, small, |r| r.p99_ms),
                median_of(BenchOutputs::None, large, |r| r.p99_ms),
            ) {
                if a > 0.0 {
                    lines.push(format!(
                        "p99 ratio {large} devices / {small} devices (no live outputs): {:.2}",
                        b / a
                    ));
                }
            }
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 50.0);
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert_eq!(percentile(&v, 1.0), 100.0);
        assert_eq!(percentile(&[3.0], 0.99), 3.0);
        assert!(percentile(&[], 0.5).is_nan());
    }

    fn result(outputs: BenchOutputs, devices: usize, round: usize, p99_ms: f64) -> BenchResult {
        BenchResult {
            devices,
            clients: 8,
            batch_ms: 0,
            frames_written: 0,
            frames_received: 0,
            p50_ms: p99_ms / 2.0,
            p99_ms,
            max_ms: p99_ms,
            server_p50_ms: 0.0,
            server_p99_ms: 0.0,
            outputs,
            round,
            foxglove_messages: 0,
        }
    }

    #[test]
    fn ratios_use_the_median_over_rounds_at_the_same_device_count() {
        let results = [
            result(BenchOutputs::None, 4, 1, 2.0),
            result(BenchOutputs::Foxglove, 4, 1, 3.0),
            result(BenchOutputs::None, 4, 2, 4.0),
            result(BenchOutputs::Foxglove, 4, 2, 9.0),
            result(BenchOutputs::None, 4, 3, 3.0),
            result(BenchOutputs::Foxglove, 4, 3, 4.5),
            result(BenchOutputs::None, 32, 1, 6.0),
        ];
        let lines = ratio_summary(&results);
        assert_eq!(lines.len(), 4, "{lines:?}");
        assert!(
            lines[0].starts_with("none, 4 devices: median over rounds p50 1.500 ms, p99 3.000 ms"),
            "{}",
            lines[0]
        );
        assert!(
            lines[1].ends_with("p99 4.500 ms; p99 ratio to none: 1.50"),
            "{}",
            lines[1]
        );
        assert!(
            lines[3].ends_with("(no live outputs): 2.00"),
            "{}",
            lines[3]
        );
        assert!(ratio_summary(&results[..1]).is_empty());
    }
}
