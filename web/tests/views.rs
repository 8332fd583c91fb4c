//! egui_kittest tests of the dashboard's views, natively, against a fake transport: find
//! widgets by label, click, and check state and the API requests that come out.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use gaitcast_web::api::ApiCall;
use gaitcast_web::live_state::DeviceStatus;
use gaitcast_web::transport::{ApiReply, FakeTransport, Incoming};
use gaitcast_web::{Dashboard, View};
use gaitcast_wire::{
    CalibrationState, ClientMsg, DeviceHealth, DeviceRole, Estimate, Frame, Leg, LegCalibration,
    LegFrame, LinkState, ModelSummary, MountReference, ServerMsg, SessionLabels, SessionSummary,
    SubjectMount, TrainProgress, WIRE_VERSION,
};

/// The dashboard plus a browser clock the test controls.
struct App {
    dash: Dashboard,
    now_ms: f64,
}

fn harness() -> (Harness<'static, App>, FakeTransport) {
    let fake = FakeTransport::new();
    let app = App {
        dash: Dashboard::new(Box::new(fake.clone())),
        now_ms: 1_000_000.0,
    };
    let harness = Harness::builder()
        .with_size(egui::Vec2::new(1280.0, 720.0))
        .build_ui_state(|ui, app: &mut App| app.dash.ui(ui, app.now_ms), app);
    (harness, fake)
}

fn connect(harness: &mut Harness<'static, App>, fake: &FakeTransport) {
    fake.push(Incoming::Connected);
    harness.run();
}

fn ok(status: u16, body: &str) -> Result<ApiReply, String> {
    Ok(ApiReply {
        status,
        body: body.to_string(),
    })
}

/// `n` frames of walking-like data from `seq0`, 10 ms apart, ending at `end_ms`.
fn frames(seq0: u64, n: u64, end_ms: f64, tilt_deg: f64) -> Vec<Frame> {
    (0..n)
        .map(|k| {
            let seq = seq0 + k;
            let phase = (seq % 100) as f64 / 100.0;
            let angle = (phase * std::f64::consts::TAU).sin() * 20.0;
            let force = if phase < 0.6 {
                800.0 * (phase / 0.6 * std::f64::consts::PI).sin()
            } else {
                0.0
            };
            let e = Some(Estimate {
                mean: force,
                sd: 30.0,
            });
            let leg = LegFrame {
                phase: Some(phase),
                phase_rate_hz: Some(1.0),
                tibia_angle_deg: Some(angle),
                tibia_vel_dps: Some((phase * std::f64::consts::TAU).cos() * 120.0),
                tilt_frontal_deg: Some(tilt_deg),
                force_counts: [Some(force); 4],
                force_raw_counts: [Some(force + 50.0); 4],
                predicted_now: [e; 4],
                predicted_ahead: [e; 4],
                heel_strike: phase == 0.0,
                foot_off_ground: phase >= 0.6,
                fit_nis: Some(1.0),
            };
            Frame {
                seq,
                t_ms: end_ms - (n - 1 - k) as f64 * 10.0,
                left: leg.clone(),
                right: leg,
                horizon_ms: 100.0,
                sent_ms: end_ms - 20.0,
            }
        })
        .collect()
}

fn health(role: DeviceRole, state: LinkState, last_seen_ms_ago: f64) -> DeviceHealth {
    DeviceHealth {
        role,
        port: format!("emulator:{}", role.as_str()),
        state,
        firmware: None,
        frames: 100,
        crc_errors: 1,
        framing_errors: 0,
        seq_gaps: 2,
        raw_copy_dropped: 0,
        bytes: 1000,
        rate_hz: 100.0,
        last_seen_ms_ago: Some(last_seen_ms_ago),
        clock_offset_ms: None,
        clock_drift_ppm: None,
        last_error: None,
    }
}

fn session(id: &str, status: &str) -> SessionSummary {
    SessionSummary {
        id: id.to_string(),
        labels: SessionLabels {
            subject: "s01".into(),
            condition: "level".into(),
            ..Default::default()
        },
        status: status.to_string(),
        started_ms: 1.0,
        duration_secs: 65.0,
        frames: 6500,
        error: None,
    }
}

#[test]
fn connecting_subscribes_and_reconnect_subscribes_again() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    assert!(harness.state().dash.connection.connected);
    harness.get_by_label("• connected");
    fake.push(Incoming::Disconnected {
        reason: "server restarted".into(),
    });
    harness.run();
    assert!(!harness.state().dash.connection.connected);
    harness.get_by_label("• reconnecting…");
    connect(&mut harness, &fake);
    let sent = fake.log.borrow().sent.clone();
    let subscribes = sent
        .iter()
        .filter(|m| matches!(m, ClientMsg::Subscribe { .. }))
        .count();
    assert_eq!(subscribes, 2, "subscribe again after reconnect: {sent:?}");
    assert_eq!(harness.state().dash.connection.opens, 2);
}

#[test]
fn live_view_ingests_frames_and_reports_them_in_the_hook() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    let now = harness.state().now_ms;
    fake.push_server(ServerMsg::Frames {
        v: WIRE_VERSION,
        frames: frames(0, 300, now, 0.0),
        dropped: 4,
    });
    harness.run();
    harness.get_by_label("Left leg");
    harness.get_by_label("Right leg");
    let hook = harness.state().dash.hook_summary();
    assert_eq!(hook["frames_received"], 300);
    assert_eq!(hook["connected"], true);
    assert_eq!(hook["view"], "Live");
    assert_eq!(hook["last_phase"]["left"], 0.99);
    assert_eq!(hook["latency_ms"], 20.0);
    assert_eq!(harness.state().dash.live.frames_dropped_by_server, 4);
}

#[test]
fn pause_button_and_space_freeze_the_history() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    let now = harness.state().now_ms;
    fake.push_server(ServerMsg::Frames {
        v: WIRE_VERSION,
        frames: frames(0, 10, now, 0.0),
        dropped: 0,
    });
    harness.run();
    harness.get_by_label("Pause").click();
    harness.run();
    assert!(harness.state().dash.live.paused);
    fake.push_server(ServerMsg::Frames {
        v: WIRE_VERSION,
        frames: frames(10, 10, now + 100.0, 0.0),
        dropped: 0,
    });
    harness.run();
    assert_eq!(
        harness.state().dash.live.left.len(),
        10,
        "paused: history unchanged"
    );
    assert_eq!(
        harness.state().dash.live.frames_received,
        20,
        "but frames are still counted"
    );
    harness.key_press(egui::Key::Space);
    harness.run();
    assert!(!harness.state().dash.live.paused, "space resumes");
}

#[test]
fn history_length_slider_resizes_the_buffer() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    assert_eq!(harness.state().dash.live.left.capacity(), 1000);
    harness
        .get_by_role_and_label(egui::accesskit::Role::Slider, "history (s)")
        .set_value_accesskit(30.0);
    harness.run();
    assert_eq!(harness.state().dash.live.history_secs, 30.0);
    assert_eq!(harness.state().dash.live.left.capacity(), 3000);
}

#[test]
fn device_strip_turns_red_for_a_stalled_device() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    fake.push_server(ServerMsg::Health {
        v: WIRE_VERSION,
        devices: vec![
            health(DeviceRole::LeftImu, LinkState::Streaming, 5.0),
            health(DeviceRole::RightImu, LinkState::Stalled, 900.0),
            health(DeviceRole::LeftShoe, LinkState::Streaming, 800.0),
            health(DeviceRole::RightShoe, LinkState::Connecting, 0.0),
        ],
    });
    harness.run();
    let now = harness.state().now_ms;
    let live = &harness.state().dash.live;
    assert_eq!(
        live.device_status(DeviceRole::LeftImu, now),
        DeviceStatus::Ok
    );
    assert_eq!(
        live.device_status(DeviceRole::RightImu, now),
        DeviceStatus::Alarm
    );
    assert_eq!(
        live.device_status(DeviceRole::LeftShoe, now),
        DeviceStatus::Alarm,
        "silent 800 ms"
    );
    assert_eq!(
        live.device_status(DeviceRole::RightShoe, now),
        DeviceStatus::Connecting
    );
    harness.get_by_label_contains("right_imu: STALLED");
    harness.get_by_label_contains("left_shoe: STALLED");
    harness.get_by_label_contains("left_imu: streaming 100 Hz, drops 3");
    // Health that stops arriving is not trusted.
    harness.state_mut().now_ms += 5_000.0;
    harness.run();
    harness.get_by_label_contains("left_imu: health stale");
}

#[test]
fn tare_button_posts_the_leg_and_shows_the_result() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.key_press(egui::Key::Num3);
    harness.run();
    assert_eq!(harness.state().dash.view, View::Lacing);
    let button_rect = harness.get_by_label("Tare left").rect();
    let hook = harness.state().dash.hook_summary();
    let target = &hook["targets"]["Tare left"];
    assert_eq!(
        target[0].as_f64(),
        Some(f64::from(button_rect.min.x)),
        "hook publishes the click target: {target}"
    );
    assert_eq!(target[2].as_f64(), Some(f64::from(button_rect.width())));
    harness.get_by_label("Tare left").click();
    harness.run();
    assert!(
        fake.requests().contains(&ApiCall::Tare(Leg::Left)),
        "{:?}",
        fake.requests()
    );
    assert!(!fake.requests().contains(&ApiCall::Tare(Leg::Right)));
    let tared = CalibrationState {
        left: LegCalibration {
            tare_counts: [31.0, 29.0, 30.0, 28.0],
            tare_taken_ms: Some(5.0),
            mount: None,
        },
        ..Default::default()
    };
    fake.push(Incoming::Api {
        call: ApiCall::Tare(Leg::Left),
        result: ok(200, &serde_json::to_string(&tared).unwrap()),
    });
    harness.run();
    assert!(matches!(
        &harness.state().dash.lacing.result[0],
        Some(Ok(_))
    ));
    harness.get_by_label("offsets 31 / 29 / 30 / 28");
    fake.push(Incoming::Api {
        call: ApiCall::Tare(Leg::Right),
        result: ok(409, r#"{"error":"right shoe not streaming"}"#),
    });
    harness.run();
    harness.get_by_label_contains("tare failed: HTTP 409: right shoe not streaming");
    assert_eq!(harness.state().dash.error_count, 1);
}

#[test]
fn lacing_shows_off_ground_and_preloaded_sensors() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Lacing);
    let now = harness.state().now_ms;
    // Last frame: phase 0.99 -> foot off the ground, raw = 0 + 50 counts (in band).
    fake.push_server(ServerMsg::Frames {
        v: WIRE_VERSION,
        frames: frames(0, 100, now, 0.0),
        dropped: 0,
    });
    harness.run();
    assert_eq!(
        harness
            .get_all_by_label("foot off the ground: lace now")
            .count(),
        2
    );
    harness
        .get_all_by_label("all sensors in the target band")
        .next()
        .expect("band message");
    // A frame on the ground with a heavy load: pre-loaded.
    fake.push_server(ServerMsg::Frames {
        v: WIRE_VERSION,
        frames: frames(130, 1, now + 300.0, 0.0),
        dropped: 0,
    });
    harness.run();
    assert_eq!(
        harness
            .get_all_by_label("foot on the ground: lift it to lace")
            .count(),
        2
    );
    harness
        .get_all_by_label_contains("pre-loaded: heel, toe, inner met., outer met.")
        .next()
        .expect("preload warning");
}

#[test]
fn fitting_warns_when_the_sensor_slipped_and_saves_a_reference() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.key_press(egui::Key::Num2);
    harness.run();
    assert_eq!(harness.state().dash.view, View::Fitting);
    assert!(fake.requests().contains(&ApiCall::Calibration(None)));
    let calibration = CalibrationState {
        subject_reference: Some(SubjectMount {
            subject: "s01".into(),
            left: Some(MountReference {
                angle_offset_deg: 2.0,
                tilt_reference_deg: 0.5,
                distance_above_ankle_cm: Some(11.0),
                taken_ms: 1.0,
            }),
            right: None,
        }),
        ..Default::default()
    };
    let body = serde_json::to_string(&calibration).unwrap();
    fake.push(Incoming::Api {
        call: ApiCall::Calibration(Some("s01".into())),
        result: ok(200, &body),
    });
    let now = harness.state().now_ms;
    fake.push_server(ServerMsg::Frames {
        v: WIRE_VERSION,
        frames: frames(0, 200, now, 7.0),
        dropped: 0,
    });
    harness.run();
    harness.get_by_label_contains("SENSOR SHIFTED OR SLIPPED: tilt differs by +6.5°");
    assert!(harness.query_by_label("Save left reference").is_some());
    harness.get_by_label("Save left reference").click();
    harness.run();
    assert!(
        !fake
            .requests()
            .iter()
            .any(|c| matches!(c, ApiCall::Mount { .. })),
        "disabled without subject and distance"
    );
    {
        let fitting = &mut harness.state_mut().dash.fitting;
        fitting.subject = "s01".into();
        fitting.distance_above_ankle_cm[0] = 11.0;
    }
    harness.run();
    harness.get_by_label("Save left reference").click();
    harness.run();
    let mount = ApiCall::Mount {
        leg: Leg::Left,
        distance_above_ankle_cm: 11.0,
        subject: "s01".into(),
    };
    assert!(fake.requests().contains(&mount), "{:?}", fake.requests());
}

#[test]
fn sessions_list_marks_interrupted_and_deletes_only_after_confirmation() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.key_press(egui::Key::Num4);
    harness.run();
    let list = serde_json::to_string(&vec![
        session("s-ok", "complete"),
        session("s-crash", "interrupted"),
    ])
    .unwrap();
    fake.push(Incoming::Api {
        call: ApiCall::ListSessions,
        result: ok(200, &list),
    });
    harness.run();
    harness.get_by_label("! interrupted");
    harness.get_by_label("complete");
    assert_eq!(harness.get_all_by_label("1:05").count(), 2);
    harness
        .get_all_by_label("Delete")
        .next()
        .expect("delete button")
        .click();
    harness.run();
    assert!(
        !fake
            .requests()
            .iter()
            .any(|c| matches!(c, ApiCall::DeleteSession(_))),
        "not before confirming"
    );
    harness.get_by_label("Cancel").click();
    harness.run();
    assert!(harness.state().dash.sessions.confirm_delete.is_none());
    harness
        .get_all_by_label("Delete")
        .nth(1)
        .expect("second delete")
        .click();
    harness.run();
    harness.get_by_label("Delete for good").click();
    harness.run();
    assert!(
        fake.requests()
            .contains(&ApiCall::DeleteSession("s-crash".into())),
        "{:?}",
        fake.requests()
    );
    harness
        .get_all_by_label("MCAP")
        .next()
        .expect("mcap")
        .click();
    harness.run();
    assert_eq!(
        fake.log.borrow().downloads,
        vec!["/api/sessions/s-ok/download?format=mcap".to_string()]
    );
}

#[test]
fn start_and_stop_recording_send_labels_and_follow_the_server() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Sessions);
    {
        let sessions = &mut harness.state_mut().dash.sessions;
        sessions.labels.subject = "s07".into();
        sessions.labels.condition = "stairs".into();
        sessions.grade_given = true;
        sessions.labels.grade_pct = Some(3.0);
    }
    harness.run();
    harness.get_by_label("Start recording").click();
    harness.run();
    let started = fake.requests().into_iter().find_map(|c| match c {
        ApiCall::StartSession(labels) => Some(labels),
        _ => None,
    });
    let labels = started.expect("a start request");
    assert_eq!(
        (labels.subject.as_str(), labels.condition.as_str()),
        ("s07", "stairs")
    );
    assert_eq!((labels.speed_mph, labels.grade_pct), (None, Some(3.0)));
    fake.push_server(ServerMsg::Recording {
        v: WIRE_VERSION,
        session_id: Some("rec1".into()),
        frames_written: 50,
    });
    harness.run();
    assert_eq!(harness.state().dash.hook_summary()["recording"], true);
    harness.get_by_label("Stop recording").click();
    harness.run();
    assert!(fake
        .requests()
        .contains(&ApiCall::StopSession("rec1".into())));
}

#[test]
fn models_train_from_chosen_sessions_show_progress_and_activate() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.key_press(egui::Key::Num5);
    harness.run();
    assert_eq!(harness.state().dash.view, View::Models);
    let sessions = serde_json::to_string(&vec![session("walk1", "complete")]).unwrap();
    let models = serde_json::to_string(&vec![
        ModelSummary {
            id: "m-old".into(),
            created_ms: 1.0,
            sessions: vec!["x".into()],
            active: true,
            eval: None,
            error: None,
        },
        ModelSummary {
            id: "m-new".into(),
            created_ms: 2.0,
            sessions: vec!["walk1".into()],
            active: false,
            eval: Some(serde_json::json!({"cip": {"nrmse_now": 0.0812}})),
            error: None,
        },
    ])
    .unwrap();
    fake.push(Incoming::Api {
        call: ApiCall::ListSessions,
        result: ok(200, &sessions),
    });
    fake.push(Incoming::Api {
        call: ApiCall::ListModels,
        result: ok(200, &models),
    });
    harness.run();
    harness.get_by_label("cip.nrmse_now");
    harness.get_by_label("0.0812");
    harness.get_by_label_contains("walk1 (s01, level").click();
    harness.run();
    harness.get_by_label("Train model").click();
    harness.run();
    assert!(
        fake.requests()
            .contains(&ApiCall::Train(vec!["walk1".into()])),
        "{:?}",
        fake.requests()
    );
    let progress = TrainProgress {
        job_id: "j1".into(),
        fraction: 0.4,
        stage: "fitting prior".into(),
        model_id: None,
        error: None,
    };
    fake.push_server(ServerMsg::Train {
        v: WIRE_VERSION,
        progress,
    });
    harness.run();
    harness.get_by_label_contains("fitting prior 40%");
    harness.get_by_label("Make live").click();
    harness.run();
    assert!(fake
        .requests()
        .contains(&ApiCall::ActivateModel("m-new".into())));
}

#[test]
fn replay_feeds_a_session_csv_through_the_live_views() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Sessions);
    let csv = "t_s,seq,left_phase,left_heel_counts\n0.00,0,0.10,100\n0.50,50,0.60,200\n1.00,100,0.90,300\n";
    fake.push(Incoming::Api {
        call: ApiCall::FetchReplayCsv("s1".into()),
        result: ok(200, csv),
    });
    harness.run();
    assert_eq!(
        harness.state().dash.view,
        View::Live,
        "replay switches to the live view"
    );
    assert_eq!(
        harness.state().dash.live.left.len(),
        1,
        "first frame plays at once"
    );
    harness.get_by_label("Stop replay");
    harness.state_mut().now_ms += 600.0;
    harness.run();
    assert_eq!(
        harness.state().dash.live.left.len(),
        2,
        "1x speed: the 0.5 s frame after 0.6 s"
    );
    assert_eq!(
        harness.state().dash.hook_summary()["last_phase"]["left"],
        0.6
    );
    harness.get_by_label("Stop replay").click();
    harness.run();
    assert!(harness.state().dash.replay.is_none());
}

fn status(source: &str) -> String {
    serde_json::json!({
        "server_version": "0.1.0", "wire_version": 1, "source": source, "active_model_id": null,
        "recording_session_id": null, "uptime_secs": 1.0, "horizon_ms": 100.0, "ws_clients": 1, "frames": 10
    })
    .to_string()
}

#[test]
fn emulator_fault_switches_only_on_the_emulator_and_send_all_faults() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Lacing);
    fake.push(Incoming::Api {
        call: ApiCall::Status,
        result: ok(200, &status("devices:lab.toml")),
    });
    harness.run();
    assert!(
        harness
            .query_by_label("emulator: hold the feet off the ground")
            .is_none(),
        "real devices: no switches"
    );
    fake.push(Incoming::Api {
        call: ApiCall::Status,
        result: ok(200, &status("emulator")),
    });
    harness.run();
    harness.get_by_label("emulator: lacing preload").click();
    harness.run();
    harness
        .get_by_label("emulator: hold the feet off the ground")
        .click();
    harness.run();
    let sent: Vec<_> = fake
        .requests()
        .into_iter()
        .filter_map(|c| match c {
            ApiCall::Emulator(request) => request.faults,
            _ => None,
        })
        .collect();
    assert_eq!(sent.len(), 2, "{sent:?}");
    assert!(sent[0].preload && !sent[0].foot_off_ground);
    assert!(
        sent[1].preload && sent[1].foot_off_ground,
        "the second request keeps the first switch on"
    );
}

#[test]
fn live_view_shows_the_recognised_condition_and_expert_weights() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    assert!(harness.query_by_label("condition: stairs").is_none());
    fake.push_server(ServerMsg::Condition {
        v: WIRE_VERSION,
        condition: Some("stairs".into()),
        weights: vec![
            ("incline".into(), 0.06),
            ("level".into(), 0.04),
            ("stairs".into(), 0.9),
        ],
    });
    harness.run();
    harness.get_by_label("condition: stairs");
    harness.get_by_label("stairs 90 %");
    harness.get_by_label("level 4 %");
    // a single model again: the line goes away
    fake.push_server(ServerMsg::Condition {
        v: WIRE_VERSION,
        condition: None,
        weights: Vec::new(),
    });
    harness.run();
    assert!(harness.query_by_label("condition: stairs").is_none());
}
