//! The real `gaitcast` binary with real third-party readers (Python packages from the venv
//! that scripts/setup.sh creates): the crash-safe MCAP written while recording.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod common;
use common::run_python;

/// A server process killed when dropped, so a failing assertion leaves no server running.
struct Server(Child);

impl Server {
    /// SIGKILL (on unix: no shutdown, no flush, no summary) and reap.
    fn kill(&mut self) -> std::io::Result<()> {
        self.0.kill()?;
        self.0.wait().map(|_| ())
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _already_gone = self.kill();
    }
}

/// The server binary on an ephemeral port with emulated devices; returns it and its address.
fn start_server(recordings: &Path, extra: &[&str]) -> (Server, SocketAddr) {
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
    let child = Server(child);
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
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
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
    child.kill().expect("kill -9");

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
    eprintln!(
        "python mcap after kill -9: {} ({csv_rows} CSV rows), reader stopped at: {}",
        got["topics"], got["error"]
    );
    // The file ends after its last complete chunk: the reader runs out of bytes there
    // (EndOfFile), it never meets a chunk whose length is still a placeholder.
    assert!(
        got["error"]
            .as_str()
            .is_some_and(|e| e.starts_with("EndOfFile")),
        "the reader stopped on {} rather than at the end of the last complete chunk",
        got["error"]
    );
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

/// Records a short live session (with a user event), stops it, and returns the recordings
/// folder, the session id and the server (still running, for downloads).
fn recorded_session(tmp: &Path, seconds: f64) -> (Server, SocketAddr, String) {
    let (child, addr) = start_server(tmp, &[]);
    let (status, body) = http(
        addr,
        "POST",
        "/api/sessions",
        r#"{"subject":"Ada L","condition":"level","speed_mph":2.5}"#,
    );
    assert_eq!(status, 201, "{body}");
    let id = serde_json::from_str::<serde_json::Value>(&body).expect("json")["id"]
        .as_str()
        .expect("id")
        .to_string();
    std::thread::sleep(Duration::from_secs_f64(seconds / 2.0));
    let (status, body) = http(addr, "POST", "/api/events", r#"{"label":"stumble"}"#);
    assert_eq!(status, 202, "{body}");
    std::thread::sleep(Duration::from_secs_f64(seconds / 2.0));
    let (status, body) = http(addr, "POST", &format!("/api/sessions/{id}/stop"), "");
    assert_eq!(status, 200, "{body}");
    (child, addr, id)
}

fn close_enough(c3d: f64, csv: f64) -> bool {
    (c3d - csv).abs() <= 1e-6 * csv.abs().max(1.0)
}

/// Every heel strike, toe-off and user event of the CSV as (label, context, frame index).
fn csv_events(rec: &gaitcast_recording::Recording) -> Vec<(String, String, usize)> {
    let mut expected = Vec::new();
    for (leg, ctx) in [("left", "Left"), ("right", "Right")] {
        for (flag, label) in [("heel_strike", "Foot Strike"), ("toe_off", "Foot Off")] {
            let Some(col) = rec.numeric(&format!("{leg}_{flag}")) else {
                continue;
            };
            for (k, v) in col.iter().enumerate() {
                if *v > 0.5 {
                    expected.push((label.to_string(), ctx.to_string(), k));
                }
            }
        }
    }
    if let Some(ev_col) = rec.text("event") {
        for (k, e) in ev_col.iter().enumerate() {
            if !e.is_empty() {
                expected.push((e.clone(), "General".to_string(), k));
            }
        }
    }
    expected.sort();
    expected
}

/// The events a C3D reader printed, as (label, context, frame index at 100 Hz), sorted.
fn c3d_events(got: &serde_json::Value) -> Vec<(String, String, usize)> {
    let mut seen: Vec<(String, String, usize)> = got["events"]
        .as_array()
        .expect("events")
        .iter()
        .map(|e| {
            let t = e["time_s"].as_f64().expect("time");
            (
                e["label"].as_str().expect("label").to_string(),
                e["context"].as_str().expect("context").to_string(),
                (t * 100.0).round() as usize,
            )
        })
        .collect();
    seen.sort();
    seen
}

/// Checks what a C3D reader (read_c3d.py) printed against the CSV:
/// rates, sample counts, channel names in order, units, scales, every value, every event,
/// subject and labels. Returns the number of values compared.
fn check_c3d_against_csv(
    reader: &str,
    got: &serde_json::Value,
    rec: &gaitcast_recording::Recording,
) -> usize {
    let rows = rec.len();
    // The only warning allowed: python c3d notes that the file has no 3D points (by design).
    let warnings = got["warnings"].as_array().expect("warnings");
    assert!(
        warnings.iter().all(|w| w == "No point data found in file."),
        "{reader}: {warnings:?}"
    );
    assert_eq!(got["point_rate"], 100.0, "{reader}");
    assert_eq!(got["analog_rate"], 100.0, "{reader}");
    assert_eq!(got["frames"].as_u64(), Some(rows as u64), "{reader}");
    assert_eq!(got["frame_count"].as_u64(), Some(rows as u64), "{reader}");
    let labels: Vec<String> = serde_json::from_value(got["labels"].clone()).expect("labels");
    let units: Vec<String> = serde_json::from_value(got["units"].clone()).expect("units");
    let numeric: Vec<&str> = rec
        .column_names()
        .into_iter()
        .filter(|c| rec.numeric(c).is_some())
        .collect();
    assert_eq!(
        labels, numeric,
        "{reader}: analog labels are the numeric CSV columns in order"
    );
    let unit = |c: &str| units[labels.iter().position(|l| l == c).expect(c)].as_str();
    assert_eq!(unit("left_heel_counts"), "counts", "{reader}");
    assert_eq!(unit("right_tibia_angle_deg"), "deg", "{reader}");
    assert_eq!(unit("left_tibia_vel_dps"), "deg/s", "{reader}");
    assert_eq!(unit("t_s"), "s", "{reader}");
    assert!(
        got["scales"]
            .as_array()
            .expect("scales")
            .iter()
            .all(|s| s == 1.0),
        "{reader}"
    );
    assert_eq!(got["gen_scale"], 1.0, "{reader}");
    let mut compared = 0usize;
    for c in &numeric {
        let csv = rec.numeric(c).expect("numeric");
        let c3d = got["analog"][*c].as_array().expect("channel");
        assert_eq!(c3d.len(), csv.len(), "{reader}: {c}: sample count");
        for (k, (a, b)) in c3d.iter().zip(csv).enumerate() {
            match a.as_f64() {
                None => assert!(b.is_nan(), "{reader}: {c}[{k}]: C3D gap, CSV {b}"),
                Some(a) => {
                    assert!(close_enough(a, *b), "{reader}: {c}[{k}]: C3D {a}, CSV {b}");
                    compared += 1;
                }
            }
        }
    }
    assert!(
        compared > rows * 30,
        "{reader}: only {compared} values compared"
    );
    let expected = csv_events(rec);
    assert!(
        expected.iter().any(|e| e.0 == "stumble"),
        "no user event in the CSV"
    );
    assert!(
        expected.iter().any(|e| e.0 == "Foot Off"),
        "no toe-off in the CSV"
    );
    assert_eq!(c3d_events(got), expected, "{reader}: events");
    assert_eq!(got["subject"][0], "Ada L", "{reader}");
    assert_eq!(
        got["gaitcast"]["SESSION_ID"],
        rec.meta.id.as_str(),
        "{reader}"
    );
    assert_eq!(got["gaitcast"]["CONDITION"], "level", "{reader}");
    assert_eq!(got["gaitcast"]["SPEED_MPH"], 2.5, "{reader}");
    eprintln!(
        "{reader}: {} frames, {} analog channels, {} events, {compared} values match the CSV",
        got["frames"],
        labels.len(),
        expected.len()
    );
    compared
}

/// Checks the strict .sto reader's output against the CSV: rows, time, every force value.
fn check_sto_against_csv(got: &serde_json::Value, rec: &gaitcast_recording::Recording) {
    let rows = rec.len();
    let t = rec.numeric("t_s").expect("t_s");
    assert_eq!(got["rows"].as_u64(), Some(rows as u64));
    assert_eq!(got["header"]["gaitcast_rows_left_out"], "0");
    let labels: Vec<String> = serde_json::from_value(got["labels"].clone()).expect("labels");
    assert_eq!(labels.len(), 1 + 2 * 4 * 3);
    assert!(labels.contains(&"right_met_outer_pred_sd_counts".to_string()));
    for (k, v) in got["columns"]["time"]
        .as_array()
        .expect("time")
        .iter()
        .enumerate()
    {
        assert!((v.as_f64().expect("t") - t[k]).abs() < 1e-6, "time[{k}]");
    }
    // The test server runs without a model: the predictions are gaps, compared as gaps.
    let (mut measured, mut predicted) = (0usize, 0usize);
    for l in &labels[1..] {
        let csv = rec.numeric(l).expect(l);
        for (k, v) in got["columns"][l].as_array().expect(l).iter().enumerate() {
            match v.as_f64() {
                None => assert!(csv[k].is_nan(), "{l}[{k}]"),
                Some(v) => {
                    assert_eq!(v, csv[k], "{l}[{k}]");
                    if l.contains("_pred") {
                        predicted += 1;
                    } else {
                        measured += 1;
                    }
                }
            }
        }
    }
    // Most rows carry all 8 forces (the first frames may come before a shoe's data).
    assert!(
        measured >= rows * 8 * 9 / 10,
        "only {measured} measured force values"
    );
    eprintln!(
        "strict .sto reader: {} rows x {} columns, {measured} measured and {predicted} predicted values match the CSV",
        got["rows"],
        labels.len()
    );
}

/// `gaitcast export --format FORMAT --out OUT DIR`, which must succeed.
fn export_cli(format: &str, dir: &Path, out_file: &Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_gaitcast"))
        .args(["export", "--format", format, "--out"])
        .arg(out_file)
        .arg(dir)
        .output()
        .expect("gaitcast export");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn c3d_and_sto_exports_read_back_with_python_readers() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (mut child, addr, id) = recorded_session(tmp.path(), 3.0);
    let dir = tmp.path().join(&id);
    let rec = gaitcast_recording::Recording::open(&dir).expect("recording");
    assert!(rec.len() >= 200, "only {} rows in 3 s", rec.len());

    // C3D over HTTP, the same bytes as `gaitcast export --format c3d`.
    let (status, c3d_bytes) =
        common::http_get_bytes(addr, &format!("/api/sessions/{id}/download?format=c3d"));
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&c3d_bytes));
    let (status, sto_bytes) =
        common::http_get_bytes(addr, &format!("/api/sessions/{id}/download?format=sto"));
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&sto_bytes));
    child.kill().expect("kill");
    let cli_c3d = tmp.path().join("cli.c3d");
    export_cli("c3d", &dir, &cli_c3d);
    assert_eq!(std::fs::read(&cli_c3d).expect("cli c3d"), c3d_bytes);
    let c3d_path = cli_c3d.to_str().expect("utf8");

    check_c3d_against_csv("python c3d", &run_python("read_c3d.py", &[c3d_path]), &rec);
    // ezc3d in its default strict mode refuses a file whose parameter records do not chain
    // exactly (a description length past 127 reads as negative there).
    check_c3d_against_csv(
        "ezc3d (strict)",
        &run_python("read_c3d_ezc3d.py", &[c3d_path]),
        &rec,
    );

    // Import of gaitcast's own C3D through a map naming its channels: the IMU and force
    // channels come back sample for sample.
    let own_map = r#"
time_column = "c3d_time_s"
sample_rate_hz = 100.0
[leg]
fixed = "left"
[gyro]
x = "left_tibia_vel_dps"
y = "left_gyro_y_dps"
z = "left_gyro_z_dps"
[acc]
x = "left_acc_x_ms2"
y = "left_acc_y_ms2"
z = "left_acc_z_ms2"
[sagittal]
gyro_axis = "x"
gyro_sign = { left = 1, right = 1 }
acc_long_axis = "z"
acc_ap_axis = "y"
acc_ap_sign = { left = 1, right = 1 }
[forces]
heel = "left_heel_counts"
toe = "left_toe_counts"
met_inner = "left_met_inner_counts"
met_outer = "left_met_outer_counts"
"#;
    let out_root = tmp.path().join("reimported");
    import_cli(own_map, &cli_c3d, &out_root);
    let back = gaitcast_recording::Recording::open(&out_root.join("cli")).expect("import");
    assert_eq!(back.len(), rec.len());
    for c in [
        "left_tibia_vel_dps",
        "left_gyro_y_dps",
        "left_gyro_z_dps",
        "left_acc_x_ms2",
        "left_acc_y_ms2",
        "left_acc_z_ms2",
        "left_heel_counts",
        "left_toe_counts",
        "left_met_inner_counts",
        "left_met_outer_counts",
    ] {
        let want: Vec<f64> = rec
            .numeric(c)
            .expect(c)
            .iter()
            .map(|v| f64::from(*v as f32))
            .collect();
        assert_same_series(c, back.numeric(c).expect(c), &want);
    }
    eprintln!(
        "C3D import (gaitcast's own file): {} rows x 10 channels match the CSV",
        back.len()
    );

    // OpenSim .sto through the CLI (the same bytes as the download), strict reader.
    let sto = tmp.path().join("forces.sto");
    export_cli("sto", &dir, &sto);
    assert_eq!(std::fs::read(&sto).expect("sto"), sto_bytes);
    check_sto_against_csv(
        &run_python("read_sto.py", &[sto.to_str().expect("utf8")]),
        &rec,
    );
}

/// A session with more heel strikes and toe-offs than a C3D parameter section holds: the
/// export still works, keeps every user event, counts what it left out, and the Python
/// reader agrees; a .sto of a session without forces is a clear 422 on download.
#[test]
fn a_long_session_keeps_every_user_event_in_c3d() {
    use gaitcast_recording::writer::{Cell, SessionWriter};
    let tmp = tempfile::tempdir().expect("tmp");
    let meta = gaitcast_recording::SessionMeta::new(
        "long-events",
        100.0,
        vec![gaitcast_wire::Leg::Left, gaitcast_wire::Leg::Right],
        "test",
    );
    let columns: Vec<String> = [
        "t_s",
        "seq",
        "left_heel_strike",
        "left_toe_off",
        "right_heel_strike",
        "right_toe_off",
        "event",
    ]
    .map(String::from)
    .to_vec();
    let mut w = SessionWriter::create(tmp.path(), meta, columns, None).expect("create");
    let rows = 10_000usize; // 100 s, a heel strike or toe-off in every row: 10,000 events
    for k in 0..rows {
        let flag = |n: usize| Cell::Num(if k % 4 == n { 1.0 } else { 0.0 });
        let label = format!("mark {k}");
        let event = if k % 1000 == 999 {
            Cell::Text(&label)
        } else {
            Cell::Text("")
        };
        w.append_row(&[
            Cell::Num(k as f64 / 100.0),
            Cell::Num(k as f64),
            flag(0),
            flag(1),
            flag(2),
            flag(3),
            event,
        ])
        .expect("row");
    }
    w.finish().expect("finish");
    let dir = tmp.path().join("long-events");
    let out = tmp.path().join("long.c3d");
    export_cli("c3d", &dir, &out);
    let got = run_python("read_c3d.py", &[out.to_str().expect("utf8")]);
    let events = c3d_events(&got);
    let users: Vec<&(String, String, usize)> = events.iter().filter(|e| e.1 == "General").collect();
    assert_eq!(users.len(), 10, "every user event is kept");
    assert!(
        users.iter().all(|e| e.0 == format!("mark {}", e.2)),
        "{users:?}"
    );
    let gait = events.len() - users.len();
    let left_out = got["gaitcast"]["EVENTS_LEFT_OUT"]
        .as_f64()
        .expect("left out") as usize;
    assert!(
        gait > 2000 && left_out > 0,
        "{gait} gait events kept, {left_out} left out"
    );
    assert_eq!(gait + left_out, rows);
    assert_eq!(got["frames"].as_u64(), Some(rows as u64));
    eprintln!(
        "long session: {gait} gait events and {} user events in EVENT, {left_out} left out",
        users.len()
    );

    // The session has no force columns: no .sto, said before any body byte.
    let (mut child, addr) = start_server(tmp.path(), &[]);
    let (status, body) =
        common::http_get_bytes(addr, "/api/sessions/long-events/download?format=sto");
    child.kill().expect("kill");
    let body = String::from_utf8_lossy(&body);
    assert_eq!(status, 422, "{body}");
    assert!(body.contains("no force column"), "{body}");
}

/// `gaitcast import --map MAP --out DIR FILE.c3d`, which must succeed.
fn import_cli(map_toml: &str, file: &Path, out_root: &Path) {
    let map = out_root.with_extension("toml");
    std::fs::write(&map, map_toml).expect("map");
    let out = Command::new(env!("CARGO_BIN_EXE_gaitcast"))
        .args(["import", "--map"])
        .arg(&map)
        .arg("--out")
        .arg(out_root)
        .arg(file)
        .output()
        .expect("gaitcast import");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Asserts that `got` equals `want` sample for sample (NaN = gap on both sides).
fn assert_same_series(what: &str, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{what}: sample count");
    for (k, (a, b)) in got.iter().zip(want).enumerate() {
        assert!(
            (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-9 * b.abs().max(1.0),
            "{what}[{k}]: imported {a}, expected {b}"
        );
    }
}

/// The map for the lab file write_c3d.py makes: its analog labels as a lab names them.
const LAB_C3D_MAP: &str = r#"
description = "lab C3D: shank IMU and insole cells as analog channels"
time_column = "c3d_time_s"
sample_rate_hz = 100.0
condition = "level"

[leg]
from_suffix = { "_R" = "right", "_L" = "left" }

[gyro]
x = "Shank Gyro X"
y = "Shank Gyro Y"
z = "Shank Gyro Z"

[acc]
x = "Shank Acc X"
y = "Shank Acc Y"
z = "Shank Acc Z"

[sagittal]
gyro_axis = "z"
gyro_sign = { right = 1, left = -1 }
acc_long_axis = "x"
acc_ap_axis = "y"
acc_ap_sign = { right = -1, left = 1 }

[forces]
heel = "Insole Heel"
toe = "Insole Toe"
"#;

/// A C3D written by the Python `c3d` package (integer data with scales, offsets and a general
/// scale, 2 markers, 2 analog samples per frame) imports through a map: every value is what
/// the Python reader reads.
#[test]
fn import_reads_the_analog_channels_of_a_c3d_written_by_python() {
    let tmp = tempfile::tempdir().expect("tmp");
    let lab = tmp.path().join("Lab_walk_R.c3d");
    let want = run_python("write_c3d.py", &[lab.to_str().expect("utf8")]);
    assert_eq!(want["point_rate"], 50.0);
    assert_eq!(want["analog_rate"], 100.0);
    let out_root = tmp.path().join("imported");
    import_cli(LAB_C3D_MAP, &lab, &out_root);
    let rec = gaitcast_recording::Recording::open(&out_root.join("Lab_walk_R")).expect("import");
    assert_eq!(rec.meta.legs, vec![gaitcast_wire::Leg::Right]);
    assert_eq!(rec.meta.sample_rate_hz, 100.0);
    assert_eq!(rec.meta.labels.subject, "Lab_walk");
    let series = |label: &str| -> Vec<f64> {
        serde_json::from_value(want["values"][label].clone()).expect(label)
    };
    let n = series("Insole Heel").len();
    assert_eq!(n, 600, "6 s at 100 Hz");
    let t: Vec<f64> = (0..n).map(|k| k as f64 / 100.0).collect();
    assert_same_series("t_s", rec.numeric("t_s").expect("t_s"), &t);
    // The raw axes in the sensor frame (x sagittal, y anterior, z proximal): on the right leg
    // the map says sagittal = +Z, anterior = -Y, along the shank = +X.
    for (column, label, sign) in [
        ("right_tibia_vel_dps", "Shank Gyro Z", 1.0),
        ("right_gyro_y_dps", "Shank Gyro Y", -1.0),
        ("right_gyro_z_dps", "Shank Gyro X", 1.0),
        ("right_acc_x_ms2", "Shank Acc Z", 1.0),
        ("right_acc_y_ms2", "Shank Acc Y", -1.0),
        ("right_acc_z_ms2", "Shank Acc X", 1.0),
        ("right_heel_counts", "Insole Heel", 1.0),
        ("right_toe_counts", "Insole Toe", 1.0),
    ] {
        let want: Vec<f64> = series(label).iter().map(|v| sign * v).collect();
        assert_same_series(column, rec.numeric(column).expect(column), &want);
    }
    assert!(rec.numeric("right_tibia_angle_deg").is_some());
    assert!(
        rec.column_names().iter().all(|c| !c.contains("EMG")),
        "a channel the map does not name is not imported"
    );
    eprintln!(
        "C3D import (Python-written file): {n} samples x 8 mapped channels match the Python reader"
    );
}
