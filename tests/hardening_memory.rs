//! Downloads stream: the server's peak memory while a long session downloads does not grow
//! with the session. Alone in its test binary, because it reads this process's peak resident
//! memory (Linux `VmHWM`, reset through `/proc/self/clear_refs`). The hour-long figures are
//! `gaitcast soak` (BENCHMARKS.md).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use gaitcast::recorder::live_columns;
use gaitcast_recording::{Cell, SessionMeta, SessionWriter};
use gaitcast_tests::*;
use gaitcast_wire::Leg;

/// `VmRSS` and `VmHWM` of this process (kB).
fn memory_kb() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let field = |name: &str| -> u64 {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or_else(|| panic!("no {name} in /proc/self/status"))
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// GET into a 64 kB buffer that is reused (the client holds nothing); status line and bytes.
fn download(addr: SocketAddr, path: &str) -> (String, u64) {
    let mut s = TcpStream::connect(addr).expect("connect");
    // A zip is built whole before its first byte: on a loaded 2-core machine that took over
    // 60 s for this session once. A real hang still fails, after 5 minutes.
    s.set_read_timeout(Some(Duration::from_secs(300)))
        .expect("timeout");
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .expect("send");
    let mut buf = vec![0u8; 64 * 1024];
    let mut head = Vec::new();
    let mut total = 0u64;
    loop {
        let n = s.read(&mut buf).expect("read");
        if n == 0 {
            break;
        }
        if head.is_empty() {
            head.extend_from_slice(&buf[..n.min(200)]);
        }
        total += n as u64;
    }
    let status = String::from_utf8_lossy(&head)
        .lines()
        .next()
        .unwrap_or("")
        .to_string();
    (status, total)
}

#[test]
fn downloads_stream_in_bounded_memory() {
    let t = start_synthetic(false, |_| {});
    let rows: usize = 30_000; // 5 minutes at 100 Hz, ~90 columns
    let started = Instant::now();
    let mut meta = SessionMeta::new("long", 100.0, Leg::BOTH.to_vec(), "test");
    meta.started_ms = 1_765_000_000_000.0;
    let columns = live_columns();
    let n_cols = columns.len();
    let mut w = SessionWriter::create(&t.recordings(), meta, columns, None).expect("create");
    let mut values: Vec<Option<f64>> = vec![None; n_cols - 1];
    for k in 0..rows {
        values[0] = Some(k as f64 / 100.0);
        values[1] = Some(k as f64);
        for (c, v) in values.iter_mut().enumerate().skip(2) {
            *v = Some(((k * 31 + c * 17) % 4096) as f64 * 0.731);
        }
        let mut cells: Vec<Cell<'_>> = values.iter().map(|v| Cell::from(*v)).collect();
        cells.push(Cell::Text("level"));
        w.append_row(&cells).expect("row");
    }
    w.finish().expect("finish");
    let csv_bytes = std::fs::metadata(t.recordings().join("long/samples.csv"))
        .expect("samples")
        .len();
    eprintln!(
        "wrote {rows} rows ({:.1} MB) in {:.1} s",
        csv_bytes as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );
    let mut report = Vec::new();
    for format in ["csv", "mcap", "zip"] {
        let (idle_kb, _) = memory_kb();
        std::fs::write("/proc/self/clear_refs", "5").expect("reset the peak RSS");
        let took = Instant::now();
        let (status, bytes) = download(
            t.addr(),
            &format!("/api/sessions/long/download?format={format}"),
        );
        let (_, peak_kb) = memory_kb();
        assert!(status.contains(" 200 "), "{format}: {status}");
        let above_mb = peak_kb.saturating_sub(idle_kb) as f64 / 1024.0;
        eprintln!(
            "{format}: {:.1} MB in {:.1} s, peak RSS {above_mb:.1} MB above idle",
            bytes as f64 / 1e6,
            took.elapsed().as_secs_f64()
        );
        report.push((format, bytes, above_mb));
    }
    for (format, bytes, above_mb) in report {
        // Built whole in memory, each would need at least its own size (and the parsed
        // columns, ~22 MB here); streamed, a few chunks and one MCAP chunk.
        assert!(
            above_mb < 16.0,
            "{format}: peak {above_mb:.1} MB above idle for a {:.1} MB download",
            bytes as f64 / 1e6
        );
        assert!(bytes > csv_bytes / 4, "{format}: only {bytes} bytes");
    }
}
