//! The real `gaitcast` binary with real third-party readers (Python packages from the venv
//! that scripts/setup.sh creates): the crash-safe MCAP written while recording.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// The venv's Python (scripts/setup.sh), or `GAITCAST_PYTHON`. Fails loudly when absent.
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("GAITCAST_PYTHON") {
        return p.into();
    }
    let p = repo().join("target/pyenv/bin/python");
    assert!(
        p.exists(),
        "{} is missing: run scripts/setup.sh (it creates the Python venv with mcap, c3d and pylsl)",
        p.display()
    );
    p
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs a script from scripts/interop with the venv's Python and parses its JSON output.
fn run_python(script: &str, args: &[&str]) -> serde_json::Value {
    let out = Command::new(python())
        .arg(repo().join("scripts/interop").join(script))
        .args(args)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{script} printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// The server binary on an ephemeral port with emulated devices; returns it and its address.
fn start_server(recordings: &Path, extra: &[&str]) -> (Child, SocketAddr) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gaitcast"))
        .args(["serve", "--port", "0", "--recordings"])
        .arg(recordings)
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start gaitcast");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let addr = loop {
        let line = lines
            .next()
            .expect("gaitcast exited before printing its address")
            .expect("read stdout");
        if let Some(rest) = line.split("http://").nth(1) {
            let addr = rest.split('/').next().expect("address");
            break addr.parse().expect("socket address");
        }
    };
    // Keep draining stdout so the server never blocks on a full pipe.
    std::thread::Builder::new()
        .name("test-stdout".into())
        .spawn(move || for _ in lines.by_ref() {})
        .expect("thread");
    (child, addr)
}

/// One HTTP/1.1 request over a real socket; returns status and body.
fn http(addr: SocketAddr, method: &str, path: &str, body: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .expect("write");
    let mut text = String::new();
    s.read_to_string(&mut text).expect("read");
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("status line");
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("").to_string();
    (status, body)
}

#[test]
fn mcap_written_while_recording_survives_kill_9() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (mut child, addr) = start_server(tmp.path(), &[]);
    let (status, body) = http(addr, "POST", "/api/sessions", r#"{"subject":"k9"}"#);
    assert_eq!(status, 201, "{body}");
    let id = serde_json::from_str::<serde_json::Value>(&body).expect("json")["id"]
        .as_str()
        .expect("id")
        .to_string();
    std::thread::sleep(Duration::from_millis(2500));
    let (status, body) = http(addr, "POST", "/api/events", r#"{"label":"stumble"}"#);
    assert_eq!(status, 202, "{body}");
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().expect("kill -9"); // SIGKILL on unix: no shutdown, no flush, no summary
    child.wait().expect("wait");

    let dir = tmp.path().join(&id);
    let rec = gaitcast_recording::Recording::open(&dir).expect("samples.csv readable");
    assert_eq!(
        rec.meta.status,
        gaitcast_recording::SessionStatus::Interrupted
    );
    assert_eq!(rec.meta.forecast_horizon_ms, Some(100.0));
    let csv_rows = rec.len() as u64;
    assert!(csv_rows >= 250, "only {csv_rows} rows in 4 s");

    let mcap_path = dir.join("session.mcap");
    let got = run_python("read_mcap.py", &[mcap_path.to_str().expect("utf8 path")]);
    eprintln!("python mcap after kill -9: {}", got["topics"]);
    let count = |topic: &str| got["topics"][topic].as_u64().unwrap_or(0);
    for topic in [
        "/frame",
        "/left/imu",
        "/left/force",
        "/left/estimate",
        "/right/imu",
        "/right/force",
        "/right/estimate",
    ] {
        // Each flush writes the MCAP chunk before the CSV rows, so MCAP holds at least the
        // rows samples.csv holds, and at most one flush interval (0.5 s) more.
        let n = count(topic);
        assert!(
            n >= csv_rows && n <= csv_rows + 60,
            "{topic}: {n} MCAP messages vs {csv_rows} CSV rows"
        );
    }
    let last_seq = got["last"]["/frame"]["seq"].as_f64().expect("seq");
    let csv_last_seq = *rec.numeric("seq").expect("seq").last().expect("rows");
    assert!(last_seq >= csv_last_seq, "{last_seq} < {csv_last_seq}");
    assert_eq!(got["units"]["/left/imu"]["tibia_angle_deg"], "deg");
    assert_eq!(got["units"]["/right/force"]["heel_counts"], "counts");
    assert_eq!(got["units"]["/left/estimate"]["phase_rate_hz"], "Hz");
    let events = got["events"].as_array().expect("events");
    assert!(
        events
            .iter()
            .any(|e| e["kind"] == "user" && e["label"] == "stumble"),
        "{events:?}"
    );
    for leg in ["left", "right"] {
        assert!(
            events
                .iter()
                .any(|e| e["kind"] == "toe_off" && e["leg"] == leg),
            "no {leg} toe-off in {events:?}"
        );
    }
    let csv_events = rec.text("event").expect("event column");
    assert_eq!(
        csv_events
            .iter()
            .filter(|e| e.as_str() == "stumble")
            .count(),
        1
    );
    assert!(got["metadata"]
        .as_array()
        .expect("metadata")
        .iter()
        .any(|m| m == "gaitcast.session"));
}
