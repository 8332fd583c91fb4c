//! The live outputs of the real `gaitcast serve` binary, read by real third-party clients
//! from the venv that scripts/setup.sh creates: a Foxglove WebSocket protocol client (the
//! `websockets` package speaking the protocol, `foxglove.sdk.v1`, formerly
//! `foxglove.websocket.v1`) and, with the `lsl` feature, pylsl. Each script also reads the
//! dashboard websocket in the same window, so the values are compared frame by frame (by
//! `seq`).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::run_python;

/// A `gaitcast serve` child, killed on drop.
struct Server {
    child: Child,
    dashboard: SocketAddr,
    foxglove: Option<SocketAddr>,
    _recordings: tempfile::TempDir,
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Err(e) = self.child.kill() {
            eprintln!("could not kill the server: {e}");
        }
        let _exit_status = self.child.wait();
    }
}

/// Starts the binary on emulated devices with `extra` arguments; returns once it printed
/// its addresses (the Foxglove one when `--foxglove-port` is given).
fn start_server(extra: &[&str]) -> Server {
    let recordings = tempfile::tempdir().expect("tempdir");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gaitcast"))
        .args(["serve", "--port", "0", "--recordings"])
        .arg(recordings.path())
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start gaitcast");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let wants_foxglove = extra.contains(&"--foxglove-port");
    let mut dashboard = None;
    let mut foxglove = None;
    while dashboard.is_none() || (wants_foxglove && foxglove.is_none()) {
        let line = lines
            .next()
            .expect("gaitcast exited before printing its addresses")
            .expect("read stdout");
        if let Some(rest) = line.split("http://").nth(1) {
            dashboard = Some(
                rest.split('/')
                    .next()
                    .expect("address")
                    .parse()
                    .expect("addr"),
            );
        }
        if let Some(rest) = line.split("Foxglove WebSocket at ws://").nth(1) {
            foxglove = Some(rest.trim().parse().expect("foxglove address"));
        }
    }
    std::thread::Builder::new()
        .name("test-stdout".into())
        .spawn(move || for _ in lines.by_ref() {})
        .expect("thread");
    Server {
        child,
        dashboard: dashboard.expect("dashboard address"),
        foxglove,
        _recordings: recordings,
    }
}

/// Waits (at most 90 s) until the first model is trained and active, so that the frames
/// carry predictions.
fn wait_for_model(addr: SocketAddr) {
    let start = Instant::now();
    loop {
        let (status_code, body) = common::http_get_bytes(addr, "/api/status");
        assert_eq!(status_code, 200, "/api/status answered {status_code}");
        let body = String::from_utf8_lossy(&body).to_string();
        let active = serde_json::from_str::<Value>(&body)
            .ok()
            .and_then(|v| v.get("active_model_id").cloned())
            .is_some_and(|id| !id.is_null());
        if active {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(90),
            "no active model after 90 s: {body}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// The dashboard frame's value for a vocabulary channel (`None` = null or absent).
fn dashboard_value(frame: &Value, leg: &str, channel: &str) -> Option<f64> {
    let l = &frame[leg];
    let sensor = |name: &str| {
        gaitcast_wire::SHOE_SENSORS
            .iter()
            .position(|s| channel.starts_with(&format!("{s}_")) && channel.ends_with(name))
    };
    let est = |key: &str, part: &str, i: usize| l[key][i][part].as_f64();
    if let Some(i) = sensor("_raw_counts") {
        return l["force_raw_counts"][i].as_f64();
    }
    for (suffix, key, part) in [
        ("_pred_sd_counts", "predicted_now", "sd"),
        ("_pred_counts", "predicted_now", "mean"),
        ("_ahead_sd_counts", "predicted_ahead", "sd"),
        ("_ahead_counts", "predicted_ahead", "mean"),
    ] {
        if let Some(i) = sensor(suffix) {
            if !channel.contains("aligned") {
                return est(key, part, i);
            }
        }
    }
    if let Some(i) = sensor("_counts") {
        return l["force_counts"][i].as_f64();
    }
    l[channel].as_f64()
}

/// Channels the dashboard frame carries (the others are only in recordings and live outputs).
fn on_dashboard(channel: &str) -> bool {
    !(channel.starts_with("gyro_")
        || channel.starts_with("acc_")
        || channel.contains("aligned")
        || channel == "toe_off"
        || channel == "heel_strike")
}

#[test]
fn foxglove_client_sees_the_channels_with_units_at_100_hz() {
    let server = start_server(&["--foxglove-port", "0"]);
    let fox = server.foxglove.expect("foxglove address");
    assert!(
        fox.ip().is_loopback(),
        "binds to loopback by default: {fox}"
    );
    wait_for_model(server.dashboard);
    let seconds = 5.0;
    let got = run_python(
        "foxglove_client.py",
        &[
            &format!("ws://{fox}"),
            &format!("ws://{}/ws", server.dashboard),
            &seconds.to_string(),
        ],
    );
    let channels = got["channels"].as_object().expect("channels");
    let mut topics: Vec<&str> = channels.keys().map(|k| k.as_str()).collect();
    topics.sort_unstable();
    assert_eq!(
        topics,
        [
            "/events",
            "/frame",
            "/health",
            "/left/estimate",
            "/left/force",
            "/left/imu",
            "/right/estimate",
            "/right/force",
            "/right/imu"
        ]
    );
    // Every vocabulary channel is advertised in its leg's topic with its unit.
    for c in gaitcast_wire::channels::leg_channels() {
        if c.group == gaitcast_wire::channels::Group::Event {
            continue;
        }
        for leg in ["left", "right"] {
            let topic = format!("/{leg}/{}", c.group.as_str());
            assert_eq!(
                channels[&topic]["units"][&c.name].as_str(),
                Some(c.unit),
                "{topic} {}",
                c.name
            );
            assert_eq!(channels[&topic]["encoding"], "json");
            assert_eq!(channels[&topic]["schema_encoding"], "jsonschema");
        }
    }
    assert_eq!(channels["/health"]["units"]["t_s"], "s");
    let elapsed = got["seconds"].as_f64().expect("seconds");
    println!(
        "foxglove client: {} in {elapsed:.2} s, server {}",
        got["counts"], got["server_info"]["name"]
    );
    for topic in topics
        .iter()
        .filter(|t| t.starts_with("/left") || t.starts_with("/right") || **t == "/frame")
    {
        let n = got["counts"][*topic].as_f64().expect("count");
        let span = &got["spans"][*topic];
        let num = |k: &str| span[k].as_f64().expect("span field");
        let span_s = (num("last_ns") - num("first_ns")) / 1e9;
        let frames = num("last_seq") - num("first_seq") + 1.0;
        // The publishing rate (messages per second of frame time) and the frames lost on the
        // way; the client's own reading speed on a loaded machine is the looser third check.
        let rate = (n - 1.0) / span_s;
        println!(
            "{topic}: {n} messages over {span_s:.2} s of frame time = {rate:.1}/s, {frames} frames"
        );
        assert!(
            (95.0..=105.0).contains(&rate),
            "{topic}: {n} messages over {span_s:.2} s = {rate:.1}/s, expected about 100/s"
        );
        assert!(
            n >= 0.99 * frames,
            "{topic}: {n} messages for {frames} frames"
        );
        assert!(
            n / elapsed >= 80.0,
            "{topic}: the client read only {n} messages in {elapsed:.2} s"
        );
    }
    assert!(
        got["counts"]["/health"].as_u64().expect("health count") >= 3,
        "health about once a second"
    );
    assert!(
        got["counts"]["/events"].as_u64().expect("events") >= 4,
        "heel strikes and toe-offs of 5 s of walking"
    );
    assert_eq!(got["health"]["left_imu"]["state"], "streaming");
    check_foxglove_values(&got);
}

/// The same frame (by seq) has the same values on Foxglove and on the dashboard websocket.
fn check_foxglove_values(got: &Value) {
    let dash = got["dashboard"].as_object().expect("dashboard frames");
    let mut compared = 0;
    let mut predicted = 0;
    for leg in ["left", "right"] {
        for group in ["imu", "force", "estimate"] {
            let topic = format!("/{leg}/{group}");
            let msgs = got["foxglove"][&topic].as_object().expect("messages");
            for (seq, msg) in msgs {
                let Some(frame) = dash.get(seq) else { continue };
                for (field, value) in msg.as_object().expect("object") {
                    if field == "t_s" || field == "seq" || !on_dashboard(field) {
                        continue;
                    }
                    let expected = dashboard_value(frame, leg, field);
                    assert_eq!(
                        value.as_f64(),
                        expected,
                        "{topic} {field} at seq {seq}: foxglove {value}, dashboard {expected:?}"
                    );
                    compared += 1;
                    if field == "heel_pred_counts" && expected.is_some() {
                        predicted += 1;
                    }
                }
            }
        }
    }
    println!("foxglove vs dashboard: {compared} values equal, {predicted} with a prediction");
    assert!(compared > 500, "only {compared} values compared");
    assert!(
        predicted > 10,
        "the model predicted in only {predicted} compared frames"
    );
}

#[cfg(feature = "lsl")]
#[test]
fn pylsl_resolves_one_stream_per_leg_with_labels_units_and_device_time() {
    let server = start_server(&["--lsl"]);
    wait_for_model(server.dashboard);
    let seconds = 5.0;
    let got = run_python(
        "lsl_inlet.py",
        &[
            &format!("ws://{}/ws", server.dashboard),
            &seconds.to_string(),
        ],
    );
    let streams = got["streams"].as_object().expect("streams");
    let mut names: Vec<&str> = streams.keys().map(|k| k.as_str()).collect();
    names.sort_unstable();
    assert_eq!(
        names,
        ["gaitcast_left", "gaitcast_right"],
        "resolved: {}",
        got["resolved"]
    );
    let dash = got["dashboard"].as_object().expect("dashboard frames");
    let mut compared = 0;
    for (name, s) in streams {
        let leg = name.trim_start_matches("gaitcast_");
        assert_eq!(s["nominal_srate"], 100.0);
        assert_eq!(s["type"], "Gait");
        let labels: Vec<&str> = s["labels"]
            .as_array()
            .expect("labels")
            .iter()
            .map(|l| l.as_str().expect("label"))
            .collect();
        let units: Vec<&str> = s["units"]
            .as_array()
            .expect("units")
            .iter()
            .map(|l| l.as_str().expect("unit"))
            .collect();
        let vocab = gaitcast_wire::channels::leg_channels();
        assert_eq!(labels.len(), vocab.len() + 1);
        assert_eq!(s["channel_count"].as_u64(), Some(labels.len() as u64));
        assert_eq!((labels[0], units[0]), ("seq", "frames"));
        for (k, c) in vocab.iter().enumerate() {
            assert_eq!(labels[k + 1], format!("{leg}_{}", c.name));
            assert_eq!(units[k + 1], c.unit, "{}", c.name);
        }
        let count = s["count"].as_f64().expect("count");
        println!("pylsl {name}: {count} samples in {seconds} s");
        assert!(
            (450.0..=550.0).contains(&count),
            "{name}: {count} samples in {seconds} s, expected about 500"
        );
        // Timestamps: the frame's device-synchronised host time on the LSL clock.
        for d in s["stamp_minus_frame_s"].as_array().expect("stamps") {
            let d = d.as_f64().expect("number");
            assert!(
                d.abs() < 0.005,
                "{name}: LSL stamp off the frame time by {d} s"
            );
        }
        assert!(!s["stamp_minus_frame_s"]
            .as_array()
            .expect("stamps")
            .is_empty());
        for (seq, sample) in s["samples"].as_object().expect("samples") {
            let Some(frame) = dash.get(seq) else { continue };
            for c in vocab {
                if !on_dashboard(&c.name) {
                    continue;
                }
                let label = format!("{leg}_{}", c.name);
                let expected = dashboard_value(frame, leg, &c.name);
                assert_eq!(sample[&label].as_f64(), expected, "{label} at seq {seq}");
                compared += 1;
            }
        }
    }
    println!("pylsl vs dashboard: {compared} values equal");
    assert!(compared > 500, "only {compared} values compared");
}
