//! `gaitcast soak`: the long-session and failure figures of BENCHMARKS.md ("Lab server
//! hardening").
//!
//! 1. Writes a session of `--minutes` (default 60) of emulated walking in the live format
//!    (every column the server records, predictions included), faster than real time.
//! 2. Serves it and downloads it as CSV, MCAP and zip over a real socket, each to a counting
//!    sink, and reports the peak resident memory of this process above the idle server
//!    (Linux: `VmHWM` after resetting it through `/proc/self/clear_refs`).
//! 3. Runs `gaitcast serve` as a child process, records, kills it with SIGKILL and reports the
//!    data lost: time of the kill minus the time of the last row on disk (`--kills` times).
//! 4. With `--disk-full DIR` (root, and DIR an empty folder): mounts a 4 MB tmpfs there,
//!    records onto it, fills it and reports the time from the full disk to `failed` in
//!    `/api/status`.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use gaitcast_devices::emulator::{FrameGenerator, GaitCondition};
use gaitcast_recording::{Cell, SessionMeta, SessionWriter};
use gaitcast_wire::{Estimate, Frame, Leg, LegFrame};

use crate::config::{ServeConfig, SourceSpec};
use crate::recorder::{live_columns, row_values, RecordRow};
use crate::server::RunningServer;
use crate::source::LegInput;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Length of the soak session (minutes of 100 Hz frames).
    #[arg(long, default_value_t = 60.0)]
    pub minutes: f64,
    /// Working folder (default: a new folder under the system temp dir, removed at the end).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// kill -9 repetitions.
    #[arg(long, default_value_t = 3)]
    pub kills: usize,
    /// Also measure disk-full to `failed` on a tmpfs mounted at this empty folder (root).
    #[arg(long, value_name = "DIR")]
    pub disk_full: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    crate::cmd_serve::init_logging_quiet();
    if !(args.minutes > 0.0 && args.minutes <= 600.0) {
        bail!("--minutes {} must be in (0, 600]", args.minutes);
    }
    let (root, cleanup) = match &args.dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("gaitcast-soak-{}", std::process::id())),
            true,
        ),
    };
    let recordings = root.join("recordings");
    std::fs::create_dir_all(&recordings)
        .with_context(|| format!("cannot create {}", recordings.display()))?;
    println!(
        "gaitcast soak: {} min session in {}",
        args.minutes,
        root.display()
    );
    let id = format!("soak-{}min", args.minutes);
    let started = Instant::now();
    let rows = write_session(&recordings, &id, args.minutes)?;
    let size = dir_size(&recordings.join(&id));
    println!(
        "wrote {rows} rows ({:.0} MB) in {:.1} s ({:.0}x real time)",
        size as f64 / 1e6,
        started.elapsed().as_secs_f64(),
        args.minutes * 60.0 / started.elapsed().as_secs_f64()
    );
    downloads(&recordings, &id)?;
    kills(&root, args.kills)?;
    if let Some(dir) = &args.disk_full {
        disk_full(dir)?;
    }
    if cleanup {
        let _removed_or_already_gone = std::fs::remove_dir_all(&root);
    }
    Ok(())
}

/// One emulated frame as the live recorder would write it: measured values from the devices'
/// emulator, plausible predictions (measured +- 5 %, sd 40 counts) so every column is filled.
fn live_row(f: &gaitcast_devices::AssembledFrame, t0_ms: f64) -> RecordRow {
    let source = crate::devices_source::to_source_frame(f);
    let t_s = (source.t_host_ms - t0_ms) / 1000.0;
    let leg = |input: &LegInput, offset: f64| {
        let raw = input.shoe_raw_counts;
        let est = |k: usize, gain: f64| {
            raw.map(|r| Estimate {
                mean: r[k] * gain,
                sd: 40.0,
            })
        };
        LegFrame {
            phase: Some((t_s * 0.9 + offset).rem_euclid(1.0)),
            tibia_angle_deg: input.imu.map(|m| m.angle_deg),
            tibia_vel_dps: input.imu.map(|m| m.sag_gyro_dps),
            tilt_frontal_deg: input.imu.map(|m| m.tilt_frontal_deg),
            force_counts: std::array::from_fn(|k| raw.map(|r| r[k])),
            force_raw_counts: std::array::from_fn(|k| raw.map(|r| r[k])),
            predicted_now: std::array::from_fn(|k| est(k, 0.95)),
            predicted_ahead: std::array::from_fn(|k| est(k, 1.05)),
            ..Default::default()
        }
    };
    let frame = Frame {
        seq: source.seq,
        t_ms: source.t_host_ms,
        left: leg(&source.legs[0], 0.0),
        right: leg(&source.legs[1], 0.5),
        horizon_ms: 100.0,
        ..Default::default()
    };
    RecordRow {
        frame: Arc::new(frame),
        imu: [source.legs[0].imu, source.legs[1].imu],
        raw: Vec::new(),
        condition: Some("level".into()),
    }
}

/// Writes the soak session; returns its rows.
fn write_session(recordings: &Path, id: &str, minutes: f64) -> anyhow::Result<u64> {
    let condition = GaitCondition::from_parts("level", Some(2.5), Some(0.0))?;
    let mut meta = SessionMeta::new(id, gaitcast_wire::FRAME_RATE_HZ, Leg::BOTH.to_vec(), "soak");
    meta.labels.subject = "soak".into();
    meta.labels.condition = "level".into();
    let t0_ms = meta.started_ms;
    let mut writer = SessionWriter::create(recordings, meta, live_columns(), None)
        .with_context(|| format!("cannot create the soak session in {}", recordings.display()))?;
    let n = (minutes * 6000.0).round() as u64;
    let mut values = Vec::new();
    // The live recorder's row builder, at the server's default forecast horizon (100 ms).
    let mut builder = gaitcast_recording::RowBuilder::new(100.0, gaitcast_wire::FRAME_RATE_HZ);
    for f in FrameGenerator::new(condition, 1).take(n as usize) {
        let mut f = f;
        f.t_host_ms += t0_ms;
        let row = live_row(&f, t0_ms);
        row_values(&mut builder, &row, t0_ms, &mut values);
        let mut cells: Vec<Cell<'_>> = values.iter().map(|v| Cell::from(*v)).collect();
        cells.push(row.condition.as_deref().map_or(Cell::Gap, Cell::Text));
        cells.push(Cell::Gap); // event
        writer.append_row(&cells)?;
    }
    let rows = writer.rows_written();
    writer.finish()?;
    Ok(rows)
}

fn dir_size(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

/// `VmRSS` and `VmHWM` of this process (kB).
fn memory_kb() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// Resets `VmHWM` to the current RSS (Linux 4.0+).
fn reset_peak() -> anyhow::Result<()> {
    std::fs::write("/proc/self/clear_refs", "5")
        .context("cannot reset the peak RSS (/proc/self/clear_refs)")
}

/// No byte of a download for this long is an error (a zip is built whole before its first
/// byte, minutes for an hour-long session on a busy machine).
const DOWNLOAD_IDLE_SECS: u64 = 600;

/// What one download took.
struct Downloaded {
    /// The HTTP status line.
    status: String,
    /// Bytes received, headers included.
    bytes: u64,
    /// From the request to the first byte of the answer.
    first_byte_secs: f64,
}

/// GET `path`, reading the answer into a sink.
fn download(addr: SocketAddr, path: &str) -> anyhow::Result<Downloaded> {
    let mut s = TcpStream::connect(addr)?;
    s.set_read_timeout(Some(Duration::from_secs(DOWNLOAD_IDLE_SECS)))?;
    let asked = Instant::now();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )?;
    let mut buf = vec![0u8; 64 * 1024];
    let mut total = 0u64;
    let mut head = Vec::new();
    let mut first_byte_secs = None;
    loop {
        let n = s.read(&mut buf).with_context(|| {
            format!("reading the answer to GET {path} (nothing for {DOWNLOAD_IDLE_SECS} s, or the connection failed)")
        })?;
        if n == 0 {
            break;
        }
        first_byte_secs.get_or_insert_with(|| asked.elapsed().as_secs_f64());
        if head.len() < 4096 {
            head.extend_from_slice(&buf[..n.min(4096)]);
        }
        total += n as u64;
    }
    let status = String::from_utf8_lossy(&head)
        .lines()
        .next()
        .unwrap_or("")
        .to_string();
    Ok(Downloaded {
        status,
        bytes: total,
        first_byte_secs: first_byte_secs.unwrap_or(f64::NAN),
    })
}

fn downloads(recordings: &Path, id: &str) -> anyhow::Result<()> {
    let config = ServeConfig {
        port: 0,
        recordings_dir: recordings.to_path_buf(),
        first_model: false,
        source: SourceSpec::Emulated { seed: 1 },
        ..Default::default()
    };
    let server = RunningServer::start_with(config, None)?;
    std::thread::sleep(Duration::from_secs(2));
    println!("| download | bytes | first byte (s) | total (s) | peak RSS above idle (MB) |");
    println!("| --- | --- | --- | --- | --- |");
    for format in ["csv", "mcap", "zip"] {
        let (idle_kb, _) = memory_kb();
        reset_peak()?;
        let started = Instant::now();
        let got = download(
            server.addr,
            &format!("/api/sessions/{id}/download?format={format}"),
        )?;
        let secs = started.elapsed().as_secs_f64();
        let (_, peak_kb) = memory_kb();
        if !got.status.contains(" 200 ") {
            bail!("{format} download answered {:?}", got.status);
        }
        println!(
            "| {format} | {} | {:.1} | {secs:.1} | {:.1} |",
            got.bytes,
            got.first_byte_secs,
            peak_kb.saturating_sub(idle_kb) as f64 / 1024.0
        );
    }
    server.stop();
    Ok(())
}

/// `gaitcast serve` in a child process on a free port; its address.
fn spawn_serve(recordings: &Path) -> anyhow::Result<(std::process::Child, SocketAddr)> {
    let exe = std::env::current_exe().context("cannot find the gaitcast executable")?;
    let mut child = std::process::Command::new(exe)
        .args(["serve", "--port", "0", "--recordings"])
        .arg(recordings)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .context("cannot start gaitcast serve")?;
    let stdout = child.stdout.take().context("no stdout")?;
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line)?;
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|rest| rest.split('/').next())
        .and_then(|a| a.parse().ok())
        .with_context(|| format!("unexpected first line from gaitcast serve: {line:?}"))?;
    Ok((child, addr))
}

fn post(addr: SocketAddr, path: &str, body: &str) -> anyhow::Result<String> {
    let mut s = TcpStream::connect(addr)?;
    s.set_read_timeout(Some(Duration::from_secs(10)))?;
    write!(
        s,
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )?;
    let mut out = String::new();
    s.read_to_string(&mut out)?;
    Ok(out)
}

fn json_body(answer: &str) -> serde_json::Value {
    answer
        .split_once("\r\n\r\n")
        .and_then(|(_, b)| serde_json::from_str(b).ok())
        .unwrap_or(serde_json::Value::Null)
}

fn kills(root: &Path, times: usize) -> anyhow::Result<()> {
    let recordings = root.join("kill9");
    std::fs::create_dir_all(&recordings)?;
    let mut lost = Vec::new();
    for k in 0..times {
        let (mut child, addr) = spawn_serve(&recordings)?;
        std::thread::sleep(Duration::from_secs(3)); // emulated devices streaming
        let answer = post(addr, "/api/sessions", "{}")?;
        let id = json_body(&answer)["id"]
            .as_str()
            .with_context(|| format!("start answered {answer:?}"))?
            .to_string();
        // Different phases of the flush interval.
        let flush_ms = gaitcast_recording::FLUSH_INTERVAL.as_millis() as u64;
        std::thread::sleep(Duration::from_millis(
            2000 + flush_ms * k as u64 / times as u64,
        ));
        child.kill().context("kill -9")?;
        let killed_ms = gaitcast_wire::now_ms();
        let _exit_status_of_a_killed_child = child.wait();
        let rec = gaitcast_recording::Recording::open(&recordings.join(&id))?;
        let last_t = rec
            .numeric("t_s")
            .and_then(|t| t.last().copied())
            .unwrap_or(0.0);
        lost.push((killed_ms - rec.meta.started_ms) / 1000.0 - last_t);
    }
    let text: Vec<String> = lost.iter().map(|l| format!("{l:.2}")).collect();
    println!(
        "kill -9 while recording: data lost {} s ({} runs)",
        text.join(", "),
        lost.len()
    );
    Ok(())
}

fn disk_full(dir: &Path) -> anyhow::Result<()> {
    let status = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=4m", "tmpfs"])
        .arg(dir)
        .status()
        .context("cannot run mount")?;
    if !status.success() {
        bail!("could not mount a tmpfs at {} (needs root)", dir.display());
    }
    let result = disk_full_on(dir);
    let _unmounted = std::process::Command::new("umount")
        .arg("-l")
        .arg(dir)
        .status();
    result
}

fn disk_full_on(dir: &Path) -> anyhow::Result<()> {
    let config = ServeConfig {
        port: 0,
        recordings_dir: dir.join("recordings"),
        first_model: false,
        source: SourceSpec::Emulated { seed: 1 },
        ..Default::default()
    };
    let server = RunningServer::start_with(config, None)?;
    std::thread::sleep(Duration::from_secs(3));
    let mut times = Vec::new();
    for _ in 0..3 {
        let answer = post(server.addr, "/api/sessions", "{}")?;
        let id = json_body(&answer)["id"].as_str().map(str::to_string);
        let id = id.with_context(|| format!("start answered {answer:?}"))?;
        std::thread::sleep(Duration::from_millis(1200));
        let filler = dir.join("filler");
        let mut f = std::fs::File::create(&filler)?;
        while f.write_all(&[0u8; 16 * 1024]).is_ok() {}
        while f.write_all(&[0u8; 512]).is_ok() {}
        let full = Instant::now();
        let failed = loop {
            if server
                .state
                .recorder
                .status()
                .is_some_and(|s| s.error.is_some())
            {
                break Some(full.elapsed());
            }
            if full.elapsed() > Duration::from_secs(10) {
                break None;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        drop(f);
        std::fs::remove_file(&filler)?;
        let _stop_answer = post(server.addr, &format!("/api/sessions/{id}/stop"), "")?;
        match failed {
            Some(t) => times.push(t.as_secs_f64()),
            None => bail!("the session never failed on the full disk"),
        }
    }
    server.stop();
    let text: Vec<String> = times.iter().map(|t| format!("{:.0}", t * 1000.0)).collect();
    println!("disk full -> failed: {} ms (3 runs)", text.join(", "));
    Ok(())
}
