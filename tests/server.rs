//! The server in-process on an ephemeral port, driven by real HTTP and websocket clients.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::{Cursor, Read};
use std::time::Duration;

use gaitcast_tests::*;
use gaitcast_wire::{ServerMsg, SessionSummary};

/// Frames per second over a window, with tolerant bounds (a shared 2-core machine).
fn assert_rate(frames: usize, window_secs: f64, what: &str) {
    let rate = frames as f64 / window_secs;
    assert!(
        (80.0..=120.0).contains(&rate),
        "{what}: {rate:.1} frames/s ({frames} in {window_secs} s), expected ~100"
    );
}

#[test]
fn hello_first_then_frames_at_100_hz_in_order() {
    let t = start_synthetic(false, |_| {});
    let mut ws = ws_connect(t.addr(), "").expect("connect");
    match ws_next(&mut ws).expect("first message") {
        ServerMsg::Hello {
            v, frame_rate_hz, ..
        } => {
            assert_eq!(v, gaitcast_wire::WIRE_VERSION);
            assert_eq!(frame_rate_hz, 100.0);
        }
        other => panic!("first message must be hello, got {other:?}"),
    }
    let got = collect_for(&mut ws, Duration::from_secs(2));
    assert_rate(got.frames.len(), 2.0, "one client");
    assert_eq!(got.dropped, 0);
    assert!(
        got.frames.windows(2).all(|w| w[1].seq > w[0].seq),
        "frames out of order"
    );
    let f = got.frames.last().expect("a frame");
    assert!(
        f.left.tibia_angle_deg.is_some() && f.right.force_counts[0].is_some(),
        "measured values present: {f:?}"
    );
    assert!(
        f.sent_ms >= f.t_ms,
        "sent_ms {} before frame time {}",
        f.sent_ms,
        f.t_ms
    );
    assert!(
        got.others
            .iter()
            .any(|m| matches!(m, ServerMsg::Health { devices, .. } if devices.len() == 4)),
        "health about once a second"
    );
}

#[test]
fn subscribe_decimates() {
    let t = start_synthetic(false, |_| {});
    let mut ws = ws_connect(t.addr(), "").expect("connect");
    ws.send(tokio_tungstenite::tungstenite::Message::text(
        r#"{"type":"subscribe","v":1,"max_rate_hz":10}"#,
    ))
    .expect("send");
    // Let frames queued before the subscribe drain.
    let _ = collect_for(&mut ws, Duration::from_millis(300));
    let got = collect_for(&mut ws, Duration::from_secs(2));
    let rate = got.frames.len() as f64 / 2.0;
    assert!(
        (7.0..=11.0).contains(&rate),
        "asked 10 Hz, got {rate} frames/s"
    );
    ws.send(tokio_tungstenite::tungstenite::Message::text("not json"))
        .expect("send");
    let errs = collect_for(&mut ws, Duration::from_millis(300));
    assert!(
        errs.others
            .iter()
            .any(|m| matches!(m, ServerMsg::Error { .. })),
        "bad client message gets an error"
    );
    // A clean close: the server answers the closing handshake.
    ws.close(None).expect("close");
    let end = std::time::Instant::now() + Duration::from_secs(3);
    let closed = loop {
        match ws.read() {
            Ok(_) if std::time::Instant::now() < end => continue,
            Ok(_) => break false,
            Err(tokio_tungstenite::tungstenite::Error::ConnectionClosed) => break true,
            Err(e) => panic!("closing handshake not answered: {e}"),
        }
    };
    assert!(closed, "server kept sending after the close");
}

#[test]
fn stuck_and_killed_clients_do_not_disturb_another() {
    let t = start_synthetic(false, |c| c.client_queue_frames = 50);
    // Three clients that never read after the handshake, and one that is killed mid-stream.
    let stuck: Vec<Ws> = (0..3)
        .map(|_| ws_connect(t.addr(), "").expect("connect stuck"))
        .collect();
    let mut killed = ws_connect(t.addr(), "").expect("connect killed");
    let _ = collect_for(&mut killed, Duration::from_millis(200));
    drop(killed); // TCP close without a websocket close handshake
    let mut reader = ws_connect(t.addr(), "").expect("connect reader");
    let _ = collect_for(&mut reader, Duration::from_millis(200));
    let got = collect_for(&mut reader, Duration::from_secs(3));
    assert_rate(got.frames.len(), 3.0, "reader next to stuck clients");
    assert_eq!(got.dropped, 0, "the reading client lost frames");
    let status = get(t.addr(), "/api/status").json();
    assert!(
        status["frames"].as_u64().unwrap_or(0) >= 300,
        "pipeline kept running: {status}"
    );
    assert!(
        wait_until(Duration::from_secs(5), || get(t.addr(), "/api/status")
            .json()["ws_clients"]
            == 4),
        "killed client still registered"
    );
    drop(stuck);
}

#[test]
fn predictions_appear_once_the_first_model_is_trained() {
    let t = start_synthetic(true, |_| {});
    let mut ws = ws_connect(t.addr(), "").expect("connect");
    let trained = wait_until(Duration::from_secs(20), || {
        get(t.addr(), "/api/status").json()["active_model_id"].is_string()
    });
    assert!(
        trained,
        "no model after 20 s: {}",
        get(t.addr(), "/api/status").text()
    );
    let _ = collect_for(&mut ws, Duration::from_millis(500));
    let got = collect_for(&mut ws, Duration::from_secs(2));
    assert_rate(got.frames.len(), 2.0, "with predictions");
    let with_pred = got
        .frames
        .iter()
        .filter(|f| f.left.predicted_now[0].is_some() && f.right.predicted_ahead[1].is_some())
        .count();
    assert!(
        with_pred * 10 >= got.frames.len() * 9,
        "{with_pred} of {} frames have predictions",
        got.frames.len()
    );
    let f = got.frames.last().expect("frame");
    assert_eq!(
        [f.left.prior_steps_learned, f.right.prior_steps_learned],
        [None, None],
        "the prior adapts only with --adapt"
    );
    let phase = f.left.phase.expect("phase");
    assert!((0.0..1.0).contains(&phase), "phase {phase}");
    let heel = f.left.predicted_now[0].expect("heel");
    assert!(heel.sd > 0.0 && heel.sd.is_finite(), "sd {heel:?}");
    assert_eq!(f.horizon_ms, 100.0);
    let models = get(t.addr(), "/api/models").json();
    assert_eq!(models.as_array().map(|a| a.len()), Some(1), "{models}");
    assert_eq!(models[0]["active"], true);
}

/// `--adapt`: once the model is live, every frame says per leg how many steps the prior has
/// learned, the count grows with the steps walked, and a recorded session keeps it in its
/// session.json. Without `--adapt` the field is null (the other tests' servers).
#[test]
fn the_adapting_prior_reports_its_steps_over_the_websocket_and_in_session_json() {
    let t = start_synthetic(true, |c| c.adapt = true);
    let mut ws = ws_connect(t.addr(), "").expect("connect");
    let trained = wait_until(Duration::from_secs(20), || {
        get(t.addr(), "/api/status").json()["active_model_id"].is_string()
    });
    assert!(trained, "no model: {}", get(t.addr(), "/api/status").text());
    assert_eq!(get(t.addr(), "/api/status").json()["live_adaptation"], true);
    let start = post(t.addr(), "/api/sessions", r#"{"subject":"s02"}"#);
    assert_eq!(start.status, 201, "{}", start.text());
    let id = start.json()["id"].as_str().expect("id").to_string();
    let _ = collect_for(&mut ws, Duration::from_millis(300));
    let got = collect_for(&mut ws, Duration::from_secs(3));
    let stop = post(t.addr(), &format!("/api/sessions/{id}/stop"), "");
    assert_eq!(stop.status, 200, "{}", stop.text());
    let steps =
        |f: &gaitcast_wire::Frame| [f.left.prior_steps_learned, f.right.prior_steps_learned];
    assert!(
        got.frames
            .iter()
            .all(|f| steps(f).iter().all(Option::is_some)),
        "a frame without the steps learned: {:?}",
        got.frames.iter().map(steps).find(|s| s.contains(&None))
    );
    let (first, last) = (
        steps(&got.frames[0]).map(Option::unwrap_or_default),
        steps(got.frames.last().expect("frames")).map(Option::unwrap_or_default),
    );
    // 3 s at 0.9 steps per second per leg: at least one more step learned on each leg
    assert!(
        last[0] > first[0] && last[1] > first[1],
        "steps learned from {first:?} to {last:?} in 3 s"
    );
    let meta: serde_json::Value = serde_json::from_slice(
        &std::fs::read(t.recordings().join(&id).join("session.json")).expect("session.json"),
    )
    .expect("session.json is JSON");
    for (leg, (a, b)) in ["left", "right"]
        .iter()
        .zip([(first[0], last[0]), (first[1], last[1])])
    {
        let rec = &meta["prior_adaptation"][leg];
        let (r0, r1) = (rec["first_row"].as_u64(), rec["last_row"].as_u64());
        assert!(
            r0.is_some_and(|r0| r0 <= u64::from(a)) && r1.is_some_and(|r1| r1 >= u64::from(b)),
            "{leg}: session.json says {rec} for a session that saw {a}..{b} steps"
        );
    }
}

#[test]
fn recording_round_trips_through_download() {
    let t = start_synthetic(false, |_| {});
    let start = post(
        t.addr(),
        "/api/sessions",
        r#"{"subject":"s01","condition":"level","speed_mph":2.5}"#,
    );
    assert_eq!(start.status, 201, "{}", start.text());
    let id = start.json()["id"].as_str().expect("id").to_string();
    assert!(id.ends_with("_s01"), "{id}");
    let again = post(t.addr(), "/api/sessions", "{}");
    assert_eq!(
        again.status,
        409,
        "second start while recording: {}",
        again.text()
    );
    std::thread::sleep(Duration::from_secs(2));
    let listed: Vec<SessionSummary> =
        serde_json::from_value(get(t.addr(), "/api/sessions").json()).expect("summaries");
    assert_eq!(
        listed
            .iter()
            .find(|s| s.id == id)
            .map(|s| s.status.as_str()),
        Some("recording")
    );
    let stop = post(t.addr(), &format!("/api/sessions/{id}/stop"), "");
    assert_eq!(stop.status, 200, "{}", stop.text());
    let summary: SessionSummary = serde_json::from_value(stop.json()).expect("summary");
    assert_eq!(summary.status, "complete");
    assert_eq!(summary.labels.speed_mph, Some(2.5));
    assert!(
        (150..=260).contains(&summary.frames),
        "{} frames in ~2 s",
        summary.frames
    );

    let csv = get(t.addr(), &format!("/api/sessions/{id}/download?format=csv"));
    assert_eq!(csv.status, 200);
    assert!(csv
        .header("content-type")
        .unwrap_or("")
        .starts_with("text/csv"));
    let text = csv.text();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert!(
        header.contains(&"left_heel_counts") && header.contains(&"right_phase"),
        "{header:?}"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len() as u64, summary.frames);
    let seq_col = header.iter().position(|h| *h == "seq").expect("seq column");
    let seqs: Vec<u64> = rows
        .iter()
        .map(|r| {
            r.split(',')
                .nth(seq_col)
                .and_then(|v| v.parse().ok())
                .expect("seq")
        })
        .collect();
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "recorded rows skip frames"
    );

    let mcap_bytes = get(
        t.addr(),
        &format!("/api/sessions/{id}/download?format=mcap"),
    )
    .body;
    let mut messages = 0;
    for message in mcap::MessageStream::new(&mcap_bytes).expect("mcap") {
        let message = message.expect("mcap message");
        assert_eq!(
            message.channel.message_encoding, "json",
            "topic {}",
            message.channel.topic
        );
        serde_json::from_slice::<serde_json::Value>(&message.data).expect("JSON message body");
        messages += 1;
    }
    assert!(
        messages as u64 >= summary.frames,
        "{messages} MCAP messages for {} frames",
        summary.frames
    );

    let zip_bytes = get(t.addr(), &format!("/api/sessions/{id}/download?format=zip")).body;
    let mut archive = zip::ZipArchive::new(Cursor::new(zip_bytes)).expect("zip");
    let names: Vec<String> = archive.file_names().map(str::to_string).collect();
    assert!(
        names.iter().any(|n| n.ends_with("samples.csv"))
            && names.iter().any(|n| n.ends_with("session.json")),
        "{names:?}"
    );
    let meta_name = names
        .iter()
        .find(|n| n.ends_with("session.json"))
        .cloned()
        .expect("meta");
    let mut meta = String::new();
    archive
        .by_name(&meta_name)
        .expect("entry")
        .read_to_string(&mut meta)
        .expect("read");
    assert!(meta.contains("\"s01\""), "{meta}");

    let del = http(t.addr(), "DELETE", &format!("/api/sessions/{id}"), &[], b"").expect("delete");
    assert_eq!(del.status, 204, "{}", del.text());
    assert!(!t.recordings().join(&id).exists());
    assert_eq!(
        get(t.addr(), &format!("/api/sessions/{id}/download")).status,
        404
    );
}

#[test]
fn bad_requests_get_4xx_json_errors() {
    let t = start_synthetic(false, |_| {});
    let cases: &[(&str, &str, &str, u16)] = &[
        ("GET", "/api/nope", "", 404),
        (
            "GET",
            "/api/sessions/..%2F..%2Fetc%2Fpasswd/download",
            "",
            400,
        ),
        (
            "GET",
            "/api/sessions/..%2F..%2Fetc/download?format=csv",
            "",
            400,
        ),
        ("DELETE", "/api/sessions/..", "", 400),
        ("GET", "/api/sessions/no-such-session/download", "", 404),
        ("POST", "/api/sessions", "{\"subject\": ", 400),
        ("POST", "/api/sessions", "[1,2]", 400),
        ("POST", "/api/models/no-such-model/activate", "", 404),
        ("POST", "/api/models/%2E%2E/activate", "", 400),
        ("POST", "/api/models", "{\"sessions\": []}", 400),
        ("POST", "/api/models", "{\"sessions\": [\"missing\"]}", 404),
        (
            "POST",
            "/api/calibration/tare",
            "{\"leg\": \"middle\"}",
            400,
        ),
        (
            "POST",
            "/api/calibration/mount",
            "{\"subject\": \"../x\"}",
            400,
        ),
        ("POST", "/api/emulator", "{}", 409),
        ("POST", "/api/sessions/not-recording/stop", "", 409),
        ("DELETE", "/api/status", "", 405),
    ];
    for (method, path, body, status) in cases {
        let r = http(
            t.addr(),
            method,
            path,
            &[("Content-Type", "application/json")],
            body.as_bytes(),
        )
        .expect("request");
        assert_eq!(r.status, *status, "{method} {path}: {}", r.text());
        let err = r.json();
        assert!(
            err["error"].as_str().is_some_and(|e| !e.is_empty()),
            "{method} {path}: {err}"
        );
    }
    let bad_format = post(t.addr(), "/api/sessions", "{}");
    let id = bad_format.json()["id"].as_str().expect("id").to_string();
    let r = get(t.addr(), &format!("/api/sessions/{id}/download?format=xls"));
    assert_eq!(r.status, 400);
    assert!(r.json()["error"].as_str().unwrap_or("").contains("xls"));
    let malformed = post(t.addr(), "/api/calibration/tare", "{\"leg\": \"left\"");
    assert!(
        malformed.json()["error"]
            .as_str()
            .unwrap_or("")
            .contains("line 1, column"),
        "{}",
        malformed.text()
    );
}

#[test]
fn calibration_tare_and_mount() {
    let t = start_synthetic(false, |_| {});
    std::thread::sleep(Duration::from_millis(1200));
    // The synthetic subject walks: the guards refuse (foot not off the ground, shank moving)
    // until the request overrides them, and the override is listed.
    let r = post(t.addr(), "/api/calibration/tare", r#"{"leg": "left"}"#);
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("not off the ground"), "{}", r.text());
    let r = post(
        t.addr(),
        "/api/calibration/tare",
        r#"{"leg": "left", "override_off_ground": true}"#,
    );
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["overrides"][0]["action"], "tare", "{}", r.text());
    let tare = r.json()["left"]["tare_counts"]
        .as_array()
        .expect("tare")
        .clone();
    // Synthetic shoes read 30 counts of preload plus the load; the mean over 0.5 s is >= 30.
    assert!(
        tare.iter().all(|v| v.as_f64().unwrap_or(0.0) >= 30.0),
        "{tare:?}"
    );
    assert_eq!(r.json()["right"]["tare_taken_ms"], serde_json::Value::Null);
    let r = post(
        t.addr(),
        "/api/calibration/mount",
        r#"{"subject": "s07", "left_distance_above_ankle_cm": 14}"#,
    );
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.text().contains("not still"), "{}", r.text());
    assert!(!t.recordings().join("subjects/s07.json").exists());
    let r = post(
        t.addr(),
        "/api/calibration/mount",
        r#"{"subject": "s07", "left_distance_above_ankle_cm": 14, "override_still": true}"#,
    );
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["left"]["mount"]["distance_above_ankle_cm"], 14.0);
    assert!(t.recordings().join("subjects/s07.json").is_file());
    let r = get(t.addr(), "/api/calibration?subject=s07");
    assert_eq!(
        r.json()["subject_reference"]["left"]["tilt_reference_deg"],
        2.0,
        "{}",
        r.text()
    );
    // The tared force now reads the load above the stored zero.
    let mut ws = ws_connect(t.addr(), "").expect("connect");
    let got = collect_for(&mut ws, Duration::from_millis(500));
    let f = got.frames.last().expect("frame");
    let raw = f.left.force_raw_counts[0].expect("raw");
    let tared = f.left.force_counts[0].expect("tared");
    assert!((raw - tared - tare[0].as_f64().unwrap_or(0.0)).abs() < 1e-9);
}

#[test]
fn token_is_required_on_api_and_ws_when_set() {
    let t = start_synthetic(false, |c| c.token = Some("lab-secret".into()));
    let r = get(t.addr(), "/api/status");
    assert_eq!(r.status, 401);
    assert!(r.json()["error"].as_str().unwrap_or("").contains("token"));
    let wrong = http(
        t.addr(),
        "GET",
        "/api/status",
        &[("Authorization", "Bearer nope")],
        b"",
    )
    .expect("get");
    assert_eq!(wrong.status, 401);
    let ok = http(
        t.addr(),
        "GET",
        "/api/status",
        &[("Authorization", "Bearer lab-secret")],
        b"",
    )
    .expect("get");
    assert_eq!(ok.status, 200, "{}", ok.text());
    // The token is not taken from API or websocket URLs (it would end up in logs and
    // history); the page login and the cookie are tested in tests/hardening.rs.
    let in_url = get(t.addr(), "/api/devices?token=lab-secret");
    assert_eq!(in_url.status, 401, "{}", in_url.text());
    assert!(
        in_url.text().contains("not accepted in an API"),
        "{}",
        in_url.text()
    );
    assert!(
        ws_connect(t.addr(), "").is_err(),
        "ws without token accepted"
    );
    assert!(
        ws_connect(t.addr(), "?token=lab-secret").is_err(),
        "ws with the token in its URL accepted"
    );
}

#[test]
fn binding_beyond_loopback_without_token_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut config = test_config(&dir, gaitcast::SourceSpec::Emulated { seed: 1 });
    config.bind = "0.0.0.0".parse().expect("addr");
    let err = gaitcast::RunningServer::start(config)
        .err()
        .expect("must refuse");
    assert!(format!("{err:#}").contains("--token"), "{err:#}");
}

#[test]
fn index_page_explains_how_to_build_the_frontend() {
    let t = start_synthetic(false, |_| {});
    let r = get(t.addr(), "/");
    assert_eq!(r.status, 200);
    assert!(r.text().contains("cargo build --release"), "{}", r.text());
    // With a built bundle, index.html and .wasm are served from static/.
    let static_dir = t.dir.path().join("static");
    std::fs::create_dir_all(static_dir.join("pkg")).expect("mkdir");
    std::fs::write(static_dir.join("index.html"), "<html>gaitcast-index</html>").expect("write");
    std::fs::write(static_dir.join("pkg/app_bg.wasm"), b"\0asm\x01\0\0\0").expect("write");
    assert!(get(t.addr(), "/").text().contains("gaitcast-index"));
    let wasm = get(t.addr(), "/pkg/app_bg.wasm");
    assert_eq!(wasm.status, 200);
    assert_eq!(wasm.header("content-type"), Some("application/wasm"));
    assert_eq!(get(t.addr(), "/pkg/missing.js").status, 404);
    // Nothing outside static/ is served, however the path is spelled.
    let secret = t.dir.path().join("secret.txt");
    std::fs::write(&secret, "do-not-serve").expect("write");
    for path in [
        "/../secret.txt",
        "/%2e%2e/secret.txt",
        "/..%2fsecret.txt",
        "/pkg/..%2f..%2fsecret.txt",
        "/%2e%2e%5csecret.txt",
    ] {
        let r = get(t.addr(), path);
        assert!(
            !r.text().contains("do-not-serve"),
            "{path} served a file outside static/"
        );
        assert!((400..500).contains(&r.status), "{path}: {}", r.status);
    }
}

/// The default `serve` setup: in-process emulated devices (real protocol, real readers) and a
/// first model trained from emulated walking with the real method.
#[test]
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
fn emulated_devices_stream_predictions_and_obey_emulator_controls() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = test_config(&dir, gaitcast::SourceSpec::Emulated { seed: 5 });
    let server = gaitcast::RunningServer::start(config).expect("server");
    let addr = server.addr;
    let trained = wait_until(Duration::from_secs(25), || {
        get(addr, "/api/status").json()["active_model_id"].is_string()
    });
    assert!(
        trained,
        "no first model after 25 s: {}",
        get(addr, "/api/status").text()
    );
    let mut ws = ws_connect(addr, "").expect("connect");
    let both_predicted = |f: &gaitcast_wire::Frame| {
        f.left.predicted_now[0].is_some() && f.right.predicted_now[0].is_some()
    };
    // Clock sync needs prompt samples from every device before frames are complete: the
    // devices crate documents a start-up transient of a few seconds on a loaded machine.
    let started = std::time::Instant::now();
    assert!(
        settle(&mut ws, Duration::from_secs(15), both_predicted).is_some(),
        "predictions never settled in 15 s"
    );
    if started.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_secs(3) - started.elapsed());
        let _ = collect_for(&mut ws, Duration::from_millis(100));
    }
    let got = collect_for(&mut ws, Duration::from_secs(2));
    assert_rate(got.frames.len(), 2.0, "emulated devices");
    let with_pred = got
        .frames
        .iter()
        .filter(|f| f.left.predicted_now[0].is_some() && f.right.predicted_now[0].is_some())
        .count();
    let missing: Vec<(u64, bool, bool, bool)> = got
        .frames
        .iter()
        .filter(|f| f.left.predicted_now[0].is_none() || f.right.predicted_now[0].is_none())
        .map(|f| {
            (
                f.seq,
                f.left.tibia_angle_deg.is_some(),
                f.right.tibia_angle_deg.is_some(),
                f.left.phase.is_some(),
            )
        })
        .take(12)
        .collect();
    assert!(with_pred * 10 >= got.frames.len() * 9, "{with_pred} of {} frames have predictions; first without (seq, left imu, right imu, left phase): {missing:?}", got.frames.len());
    let devices = get(addr, "/api/devices").json();
    assert_eq!(devices.as_array().map(Vec::len), Some(4), "{devices}");
    assert!(
        devices
            .as_array()
            .into_iter()
            .flatten()
            .all(|d| d["state"] == "streaming"),
        "{devices}"
    );

    // Foot off the ground on the left shoe: its tared forces fall to about zero.
    let r = post(
        addr,
        "/api/emulator",
        r#"{"faults": {"foot_off_ground": true}, "device": "left_shoe"}"#,
    );
    assert_eq!(r.status, 200, "{}", r.text());
    if settle(&mut ws, Duration::from_secs(5), |f| f.left.foot_off_ground).is_none() {
        let last = collect_for(&mut ws, Duration::from_millis(200))
            .frames
            .pop();
        panic!(
            "foot-off-ground fault never showed; last left leg: {:?}",
            last.map(|f| f.left)
        );
    }
    let got = collect_for(&mut ws, Duration::from_secs(1));
    let off = got.frames.iter().filter(|f| f.left.foot_off_ground).count();
    assert!(
        off * 10 >= got.frames.len() * 9,
        "{off} of {} frames off the ground",
        got.frames.len()
    );
    // IMU dropouts: the measured angle has gaps, the prediction goes on through them.
    let r = post(
        addr,
        "/api/emulator",
        r#"{"faults": {"dropout": true}, "device": "left_imu"}"#,
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let _ = collect_for(&mut ws, Duration::from_millis(300));
    let got = collect_for(&mut ws, Duration::from_secs(1));
    let gaps: Vec<_> = got
        .frames
        .iter()
        .filter(|f| f.left.tibia_angle_deg.is_none())
        .collect();
    assert!(
        gaps.len() >= 5,
        "dropout fault gave only {} IMU gaps in 1 s",
        gaps.len()
    );
    let predicted = gaps
        .iter()
        .filter(|f| f.left.predicted_now[0].is_some() && f.left.phase.is_some())
        .count();
    assert!(
        predicted * 10 >= gaps.len() * 9,
        "{predicted} of {} IMU gaps have a prediction",
        gaps.len()
    );
    let refused = post(addr, "/api/emulator", r#"{"speed_mph": 9.0}"#);
    assert_eq!(refused.status, 400, "{}", refused.text());
    assert!(
        refused.json()["error"].as_str().unwrap_or("").contains("9"),
        "{}",
        refused.text()
    );

    // A session records the raw device frames too.
    let id = post(addr, "/api/sessions", "{}").json()["id"]
        .as_str()
        .expect("id")
        .to_string();
    std::thread::sleep(Duration::from_millis(1000));
    assert_eq!(
        post(addr, &format!("/api/sessions/{id}/stop"), "").status,
        200
    );
    let raw = std::fs::metadata(dir.path().join("recordings").join(&id).join("frames.bin"))
        .map(|m| m.len())
        .unwrap_or(0);
    assert!(
        raw > 4 * 50 * 20,
        "frames.bin has {raw} bytes for ~1 s of 4 devices"
    );
}

#[test]
fn a_model_trains_from_recorded_sessions_and_goes_live() {
    let t = start_synthetic(false, |_| {});
    let mut ws = ws_connect(t.addr(), "").expect("connect");
    let id = post(t.addr(), "/api/sessions", r#"{"subject":"s02"}"#).json()["id"]
        .as_str()
        .expect("id")
        .to_string();
    // Tare while recording: the session's metadata gets the calibration too.
    std::thread::sleep(Duration::from_millis(700));
    let tare = post(
        t.addr(),
        "/api/calibration/tare",
        r#"{"override_off_ground": true}"#,
    );
    assert_eq!(tare.status, 200, "{}", tare.text());
    std::thread::sleep(Duration::from_millis(5800));
    assert_eq!(
        post(t.addr(), &format!("/api/sessions/{id}/stop"), "").status,
        200
    );
    let meta: serde_json::Value = serde_json::from_slice(
        &std::fs::read(t.recordings().join(&id).join("session.json")).expect("session.json"),
    )
    .expect("json");
    assert!(
        meta["calibration"]["left"]["tare_taken_ms"].is_number(),
        "tare not in session.json: {}",
        meta["calibration"]
    );

    let r = post(
        t.addr(),
        "/api/models",
        &format!(r#"{{"sessions": ["{id}"]}}"#),
    );
    assert_eq!(r.status, 202, "{}", r.text());
    let job = r.json()["job_id"].as_str().expect("job id").to_string();
    let mut model_id = None;
    let mut stages = Vec::new();
    let end = std::time::Instant::now() + Duration::from_secs(20);
    while model_id.is_none() && std::time::Instant::now() < end {
        for m in collect_for(&mut ws, Duration::from_millis(200)).others {
            if let ServerMsg::Train { progress, .. } = m {
                assert_eq!(progress.job_id, job);
                assert_eq!(progress.error, None, "training failed");
                stages.push((progress.fraction, progress.stage.clone()));
                model_id = progress.model_id.or(model_id);
            }
        }
    }
    let model_id = model_id.expect("a train message naming the new model");
    // Real progress: steps between start and done, the held-out scoring among them, never
    // going back.
    let between: Vec<f64> = stages
        .iter()
        .map(|(f, _)| *f)
        .filter(|f| *f > 0.0 && *f < 1.0)
        .collect();
    assert!(between.len() >= 4, "{stages:?}");
    assert!(between.windows(2).all(|w| w[0] <= w[1]), "{stages:?}");
    assert!(
        stages
            .iter()
            .any(|(_, s)| s.starts_with("scoring the held-out data")),
        "{stages:?}"
    );
    let models = get(t.addr(), "/api/models").json();
    let row = models
        .as_array()
        .and_then(|a| a.iter().find(|m| m["id"] == model_id.as_str()))
        .cloned()
        .expect("model listed");
    assert_eq!(row["active"], true);
    assert_eq!(row["sessions"][0], id.as_str());
    // Held-out figures stored with the model: both legs' last 20 %, per force channel.
    assert!(
        row["trained_on"].as_str().unwrap_or("").contains(&id),
        "{row}"
    );
    let eval: gaitcast_wire::ModelEval =
        serde_json::from_value(row["eval"].clone()).expect("a ModelEval in the model's meta");
    assert_eq!(eval.test_trials, 2, "{eval:?}");
    assert!(
        (1.0..5.0).contains(&eval.test_secs),
        "2 legs x 20 % of a 6.5 s (longer under load) recording: {eval:?}"
    );
    let heel = &eval.channels["heel_counts"];
    let nrmse = heel.nrmse.expect("heel nrmse");
    assert!(nrmse > 0.0 && nrmse < 1.0, "{heel:?}");
    assert!(heel.rmse_counts.is_some_and(|r| r > 0.0), "{heel:?}");
    assert!(
        heel.coverage_2sigma
            .is_some_and(|c| (0.0..=1.0).contains(&c)),
        "{heel:?}"
    );
    assert!(heel.rmse_ahead_counts.is_some(), "{heel:?}");
    assert!(heel.n > 100, "{heel:?}");
    assert_eq!(
        get(t.addr(), "/api/status").json()["active_model_id"],
        model_id.as_str()
    );
    let got = collect_for(&mut ws, Duration::from_millis(500));
    assert!(
        got.frames.iter().any(|f| f.left.predicted_now[0].is_some()),
        "no predictions from the new model"
    );
    let again = post(t.addr(), &format!("/api/models/{model_id}/activate"), "");
    assert_eq!(again.status, 200, "{}", again.text());
}

#[test]
fn a_session_cut_by_a_crash_is_listed_as_interrupted_and_still_downloads() {
    let t = start_synthetic(false, |_| {});
    // A writer that never finishes (the process died mid-session): rows flushed so far stay.
    let meta = gaitcast_recording::SessionMeta::new(
        "crashed-1",
        100.0,
        vec![gaitcast_wire::Leg::Left],
        "live",
    );
    let columns = vec![
        "t_s".to_string(),
        "seq".to_string(),
        "left_heel_counts".to_string(),
    ];
    let mut writer =
        gaitcast_recording::SessionWriter::create(&t.recordings(), meta, columns, None)
            .expect("writer");
    for i in 0..30 {
        writer
            .append_values(&[Some(f64::from(i) / 100.0), Some(f64::from(i)), Some(100.0)])
            .expect("row");
    }
    writer.flush().expect("flush");
    std::mem::forget(writer);
    let listed: Vec<SessionSummary> =
        serde_json::from_value(get(t.addr(), "/api/sessions").json()).expect("summaries");
    let row = listed.iter().find(|s| s.id == "crashed-1").expect("listed");
    assert_eq!(row.status, "interrupted");
    assert_eq!(row.frames, 30);
    let csv = get(t.addr(), "/api/sessions/crashed-1/download?format=csv");
    assert_eq!(csv.status, 200, "{}", csv.text());
    assert_eq!(csv.text().lines().count(), 31);
}

/// The model library on the live server: a model library trained from sessions labelled with their
/// condition recognises the condition live, says so on the websocket and records it.
#[test]
fn a_model_library_from_labelled_sessions_reports_the_condition() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut config = test_config(&dir, gaitcast::SourceSpec::Emulated { seed: 9 });
    config.first_model = false;
    let server = gaitcast::RunningServer::start(config).expect("server");
    let addr = server.addr;
    // Record only once every device streams complete frames (start-up transient, see
    // `settle`): a step with a gap is not used for training.
    {
        let mut ws = ws_connect(addr, "").expect("connect");
        let complete = |f: &gaitcast_wire::Frame| {
            f.left.tibia_angle_deg.is_some()
                && f.right.tibia_angle_deg.is_some()
                && f.left.force_counts[0].is_some()
                && f.right.force_counts[0].is_some()
        };
        assert!(
            settle(&mut ws, Duration::from_secs(15), complete).is_some(),
            "frames never complete in 15 s"
        );
    }
    let mut ids = Vec::new();
    for condition in ["level", "incline"] {
        let r = post(
            addr,
            "/api/emulator",
            &format!(r#"{{"condition": "{condition}"}}"#),
        );
        assert_eq!(r.status, 200, "{}", r.text());
        std::thread::sleep(Duration::from_millis(500)); // let the gait settle into the new condition
        let id = post(
            addr,
            "/api/sessions",
            &format!(r#"{{"subject": "s03", "condition": "{condition}"}}"#),
        )
        .json()["id"]
            .as_str()
            .expect("id")
            .to_string();
        // 10 s: enough strides (at least 4 usable steps per leg) even when a step or two at
        // the start is cut by the condition change.
        std::thread::sleep(Duration::from_secs(10));
        assert_eq!(
            post(addr, &format!("/api/sessions/{id}/stop"), "").status,
            200
        );
        ids.push(id);
    }
    let mut ws = ws_connect(addr, "").expect("connect");
    let body = serde_json::json!({ "sessions": ids, "library": true }).to_string();
    let r = post(addr, "/api/models", &body);
    assert_eq!(r.status, 202, "{}", r.text());
    let mut trained = None;
    let end = std::time::Instant::now() + Duration::from_secs(25);
    while std::time::Instant::now() < end && trained.is_none() {
        for m in collect_for(&mut ws, Duration::from_millis(200)).others {
            if let ServerMsg::Train { progress, .. } = m {
                assert_eq!(progress.error, None, "library training failed");
                trained = progress.model_id.or(trained);
            }
        }
    }
    let model_id = trained.expect("library trained");
    assert!(model_id.starts_with("lib-"), "{model_id}");
    // The selector needs its likelihood window (a few strides) to settle: watch 4 s, judge
    // the last 2 s (a `condition` message comes on every change and once a second).
    let _settle = collect_for(&mut ws, Duration::from_secs(2));
    let conditions: Vec<(String, Vec<(String, f64)>)> =
        collect_for(&mut ws, Duration::from_secs(2))
            .others
            .into_iter()
            .filter_map(|m| match m {
                ServerMsg::Condition {
                    condition: Some(c),
                    weights,
                    ..
                } => Some((c, weights)),
                _ => None,
            })
            .collect();
    let (condition, weights) = conditions
        .last()
        .cloned()
        .expect("condition messages once the library is live");
    let names: Vec<&str> = weights.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, vec!["incline", "level"]);
    let total: f64 = weights.iter().map(|(_, w)| w).sum();
    assert!((total - 1.0).abs() < 1e-6, "weights sum to {total}");
    // The emulator walks the incline now: the library should say so.
    assert_eq!(condition, "incline", "recognised {condition} with weights {weights:?} while walking the incline ({conditions:?})");
    // And a session records the recognised condition per frame.
    let id = post(addr, "/api/sessions", "{}").json()["id"]
        .as_str()
        .expect("id")
        .to_string();
    std::thread::sleep(Duration::from_millis(600));
    assert_eq!(
        post(addr, &format!("/api/sessions/{id}/stop"), "").status,
        200
    );
    let csv = get(addr, &format!("/api/sessions/{id}/download")).text();
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "condition")
        .expect("condition column");
    let last = csv
        .lines()
        .last()
        .expect("row")
        .split(',')
        .nth(col)
        .unwrap_or("")
        .to_string();
    assert_eq!(last, "incline");
}

/// `gaitcast serve --devices FILE`: the emulator on real pty pairs, read through the devices
/// file like hardware.
#[test]
fn serve_reads_hardware_ports_from_a_devices_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let control =
        gaitcast_devices::EmulatorControl::new(gaitcast_devices::EmulatorState::default());
    let emulator = gaitcast_devices::emulator::pty::start_pty(
        &dir.path().join("ports"),
        &gaitcast_wire::DeviceRole::ALL,
        control,
        4,
    )
    .expect("pty emulator");
    let devices = emulator.devices_config().expect("devices config");
    let file = dir.path().join("devices.toml");
    std::fs::write(&file, devices.to_toml().expect("toml")).expect("write devices file");
    let mut config = test_config(&dir, gaitcast::SourceSpec::DevicesFile(file.clone()));
    config.first_model = false;
    let server = gaitcast::RunningServer::start(config).expect("server");
    let status = get(server.addr, "/api/status").json();
    assert_eq!(status["source"], format!("devices:{}", file.display()));
    let mut ws = ws_connect(server.addr, "").expect("connect");
    let every_device = |f: &gaitcast_wire::Frame| {
        f.left.tibia_angle_deg.is_some() && f.right.force_raw_counts[0].is_some()
    };
    assert!(
        settle(&mut ws, Duration::from_secs(10), every_device).is_some(),
        "pty devices never gave complete frames in 10 s"
    );
    let got = collect_for(&mut ws, Duration::from_secs(2));
    assert_rate(got.frames.len(), 2.0, "pty devices");
    let complete = got
        .frames
        .iter()
        .filter(|f| f.left.tibia_angle_deg.is_some() && f.right.force_raw_counts[0].is_some())
        .count();
    assert!(
        complete * 10 >= got.frames.len() * 9,
        "{complete} of {} frames have every device",
        got.frames.len()
    );
    let health = get(server.addr, "/api/devices").json();
    let ports: Vec<String> = health
        .as_array()
        .into_iter()
        .flatten()
        .map(|d| d["port"].as_str().unwrap_or("").to_string())
        .collect();
    assert!(
        ports
            .iter()
            .all(|p| p.starts_with(&dir.path().join("ports").display().to_string())),
        "{ports:?}"
    );
    // Hardware is not an emulator: its controls are refused.
    assert_eq!(
        post(server.addr, "/api/emulator", r#"{"condition": "level"}"#).status,
        409
    );
    drop(emulator);
}
