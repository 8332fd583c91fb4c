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
    CalibrationOverride, CalibrationState, ChannelEval, ClientMsg, DeviceHealth, DeviceRole,
    Estimate, Frame, ImuAxesCheck, Leg, LegCalibration, LegFrame, LinkState, ModelEval,
    ModelSummary, MountReference, ServerMsg, SessionLabels, SessionSummary, SubjectMount,
    TrainProgress, WIRE_VERSION,
};

/// The dashboard plus a browser clock the test controls.
struct App {
    dash: Dashboard,
    now_ms: f64,
}

fn harness() -> (Harness<'static, App>, FakeTransport) {
    harness_at(egui::Vec2::new(1280.0, 720.0))
}

/// The dashboard on a fake transport in a window of `size` (points).
fn harness_at(size: egui::Vec2) -> (Harness<'static, App>, FakeTransport) {
    harness_themed(size, egui::Theme::Dark)
}

/// The dashboard on a fake transport in a window of `size` (points), in egui's `theme`.
fn harness_themed(size: egui::Vec2, theme: egui::Theme) -> (Harness<'static, App>, FakeTransport) {
    let fake = FakeTransport::new();
    let app = App {
        dash: Dashboard::new(Box::new(fake.clone())),
        now_ms: 1_000_000.0,
    };
    let harness = Harness::builder()
        .with_size(size)
        .with_theme(theme)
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
                prior_steps_learned: None,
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

/// `n` frames of a still shank (|velocity| 3 deg/s) with the given raw shoe readings, 10 ms
/// apart, ending at `end_ms`: standing (heel loaded) or a lifted foot (heel unloaded).
fn still_frames(seq0: u64, n: u64, end_ms: f64, raw_counts: [f64; 4], tilt_deg: f64) -> Vec<Frame> {
    (0..n)
        .map(|k| {
            let leg = LegFrame {
                tibia_angle_deg: Some(1.0),
                tibia_vel_dps: Some(if k % 2 == 0 { 3.0 } else { -3.0 }),
                tilt_frontal_deg: Some(tilt_deg),
                force_counts: raw_counts.map(Some),
                force_raw_counts: raw_counts.map(Some),
                ..Default::default()
            };
            Frame {
                seq: seq0 + k,
                t_ms: end_ms - (n - 1 - k) as f64 * 10.0,
                left: leg.clone(),
                right: leg,
                horizon_ms: 100.0,
                sent_ms: end_ms - 20.0,
            }
        })
        .collect()
}

/// Connected, a model active and 10 s of frames (1000) taken in: the Live view with a full
/// history.
fn live_with_full_history(harness: &mut Harness<'static, App>, fake: &FakeTransport) {
    connect(harness, fake);
    fake.push_server(hello(Some("m1")));
    let now = harness.state().now_ms;
    push_frames(fake, frames(0, 1000, now, 0.0));
    harness.run();
    harness.run();
}

/// Every shape of a frame's output with its clip rectangle, `Shape::Vec`s opened.
fn flat_shapes(output: &egui::FullOutput) -> Vec<(egui::Rect, egui::Shape)> {
    let mut flat = Vec::new();
    let mut stack: Vec<(egui::Rect, egui::Shape)> = output
        .shapes
        .iter()
        .map(|c| (c.clip_rect, c.shape.clone()))
        .collect();
    while let Some((clip, shape)) = stack.pop() {
        match shape {
            egui::Shape::Vec(shapes) => stack.extend(shapes.into_iter().map(|s| (clip, s))),
            shape => flat.push((clip, shape)),
        }
    }
    flat
}

fn push_frames(fake: &FakeTransport, frames: Vec<Frame>) {
    fake.push_server(ServerMsg::Frames {
        v: WIRE_VERSION,
        frames,
        dropped: 0,
    });
}

/// A lifted foot with laces preloading the metatarsals (raw counts).
const LIFTED_PRELOADED: [f64; 4] = [58.0, 78.0, 368.0, 318.0];
/// A lifted foot, laces in the target band.
const LIFTED: [f64; 4] = [58.0, 60.0, 90.0, 80.0];
/// Standing: heel loaded.
const STANDING: [f64; 4] = [900.0, 300.0, 500.0, 450.0];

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

/// The status line's frame count is remade at most every 250 ms of browser time (a new text
/// each frame is a new galley to lay out), and at once when the connection comes or goes.
#[test]
fn status_numbers_refresh_four_times_a_second() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    let t0 = harness.state().now_ms;
    push_frames(&fake, frames(0, 100, t0, 0.0));
    harness.state_mut().now_ms = t0 + 300.0;
    harness.run();
    let counted = "frames 100 · gaps 0 · dropped for this client 0";
    harness.get_by_label(counted);
    push_frames(&fake, frames(100, 2, t0 + 20.0, 0.0));
    harness.state_mut().now_ms = t0 + 400.0;
    harness.run();
    assert_eq!(harness.state().dash.live.frames_received, 102);
    harness.get_by_label(counted);
    harness.state_mut().now_ms = t0 + 600.0;
    harness.run();
    harness.get_by_label("frames 102 · gaps 0 · dropped for this client 0");
    harness.get_by_label_contains("latency ");
    fake.push(Incoming::Disconnected {
        reason: "test".into(),
    });
    harness.state_mut().now_ms = t0 + 610.0;
    harness.run();
    harness.get_by_label("latency –");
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
    let now = harness.state().now_ms;
    push_frames(&fake, still_frames(0, 150, now, LIFTED, 0.0));
    harness.run();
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
    let tare_left = ApiCall::Tare {
        leg: Leg::Left,
        override_guard: false,
    };
    assert!(
        fake.requests().contains(&tare_left),
        "{:?}",
        fake.requests()
    );
    assert_eq!(tare_calls(&fake), vec![(Leg::Left, false)]);
    let tared = CalibrationState {
        left: LegCalibration {
            tare_counts: [31.0, 29.0, 30.0, 28.0],
            tare_taken_ms: Some(5.0),
            mount: None,
            imu_axes: None,
        },
        ..Default::default()
    };
    fake.push(Incoming::Api {
        call: tare_left,
        result: ok(200, &serde_json::to_string(&tared).unwrap()),
    });
    harness.run();
    assert!(matches!(
        &harness.state().dash.lacing.result[0],
        Some(Ok(_))
    ));
    harness.get_by_label("offsets 31 / 29 / 30 / 28");
    // The bars show the tared value next to the raw one: heel 58 raw - 31 = 27.
    assert_eq!(harness.get_all_by_label("raw 58").count(), 2);
    harness.get_by_label("tared 27");
    fake.push(Incoming::Api {
        call: ApiCall::Tare {
            leg: Leg::Right,
            override_guard: false,
        },
        result: ok(409, r#"{"error":"right shoe not streaming"}"#),
    });
    harness.run();
    harness.get_by_label_contains("tare failed: HTTP 409: right shoe not streaming");
    assert_eq!(harness.state().dash.error_count, 1);
}

fn tare_calls(fake: &FakeTransport) -> Vec<(Leg, bool)> {
    fake.requests()
        .into_iter()
        .filter_map(|c| match c {
            ApiCall::Tare {
                leg,
                override_guard,
            } => Some((leg, override_guard)),
            _ => None,
        })
        .collect()
}

#[test]
fn lacing_status_is_one_verdict_and_tare_needs_the_foot_off_the_ground() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Lacing);
    let now = harness.state().now_ms;
    // Walking: moving, preload not judged, tare disabled.
    push_frames(&fake, frames(0, 150, now, 0.0));
    harness.run();
    assert_eq!(
        harness
            .get_all_by_label("leg moving: lift the foot and hold it still to lace")
            .count(),
        2
    );
    assert!(harness.query_by_label_contains("pre-loaded").is_none());
    assert!(harness
        .query_by_label("foot off the ground: lace now")
        .is_none());
    harness.get_by_label("Tare left").click();
    harness.run();
    assert!(tare_calls(&fake).is_empty(), "disabled while walking");
    // Standing (heel loaded) with laces tight: "on the ground", never "pre-loaded" with it.
    push_frames(&fake, still_frames(150, 150, now + 1_500.0, STANDING, 0.0));
    harness.run();
    assert_eq!(
        harness
            .get_all_by_label("foot on the ground (heel 900 counts): lift it to lace")
            .count(),
        2
    );
    assert!(harness.query_by_label_contains("pre-loaded").is_none());
    assert_eq!(
        harness
            .get_all_by_label("preload is judged with the foot off the ground")
            .count(),
        2
    );
    // The logged override enables the tare anyway.
    harness
        .get_by_label("tare left although not off the ground (logged)")
        .click();
    harness.run();
    harness.get_by_label("Tare left").click();
    harness.run();
    assert_eq!(tare_calls(&fake), vec![(Leg::Left, true)]);
    // Feet lifted, laces preloading the metatarsals: off the ground AND pre-loaded.
    push_frames(
        &fake,
        still_frames(300, 150, now + 3_000.0, LIFTED_PRELOADED, 0.0),
    );
    harness.run();
    assert_eq!(
        harness
            .get_all_by_label("foot off the ground: lace now")
            .count(),
        2
    );
    assert!(harness
        .query_by_label_contains("foot on the ground")
        .is_none());
    assert_eq!(
        harness
            .get_all_by_label("pre-loaded: inner met., outer met. (loosen the laces)")
            .count(),
        2
    );
    harness.get_by_label("Tare right").click();
    harness.run();
    assert_eq!(
        tare_calls(&fake),
        vec![(Leg::Left, true), (Leg::Right, false)],
        "off the ground: no override needed"
    );
    // Laces loosened: in band.
    push_frames(&fake, still_frames(450, 150, now + 4_500.0, LIFTED, 0.0));
    harness.run();
    assert_eq!(
        harness
            .get_all_by_label("all sensors in the target band")
            .count(),
        2
    );
    // The bars have a scale.
    assert_eq!(harness.get_all_by_label("raw counts").count(), 2);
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
    push_frames(&fake, still_frames(0, 200, now, STANDING, 7.0));
    harness.run();
    harness.get_by_label_contains("SENSOR SHIFTED OR SLIPPED: tilt differs by +6.5°");
    assert!(harness.query_by_label("Save left reference").is_some());
    harness.get_by_label("Save left reference").click();
    harness.run();
    assert!(
        mount_calls(&fake).is_empty(),
        "disabled without subject and distance"
    );
    harness
        .get_all_by_label_contains("to save: enter the subject; enter the measured distance")
        .next()
        .expect("reason");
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
        override_guard: false,
    };
    assert!(fake.requests().contains(&mount), "{:?}", fake.requests());
}

#[test]
fn fitting_shows_the_servers_imu_axes_check_and_refreshes_it() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.key_press(egui::Key::Num2);
    harness.run();
    assert_eq!(
        harness
            .get_all_by_label_contains("IMU axes: not checked yet")
            .count(),
        2,
        "one per leg"
    );
    let polls = |fake: &FakeTransport| {
        fake.requests()
            .iter()
            .filter(|c| matches!(c, ApiCall::Calibration(_)))
            .count()
    };
    let before = polls(&fake);
    harness.state_mut().now_ms += 2500.0;
    harness.run();
    assert_eq!(polls(&fake), before + 1, "{:?}", fake.requests());
    let state = CalibrationState {
        right: LegCalibration {
            imu_axes: Some(ImuAxesCheck {
                matches_lab: false,
                message: "the IMU is upside down: gravity reads -9.8 m/s^2 on z".into(),
                window_secs: 8.0,
                checked_ms: 5.0,
            }),
            ..Default::default()
        },
        left: LegCalibration {
            imu_axes: Some(ImuAxesCheck {
                matches_lab: true,
                message: "as the lab convention".into(),
                window_secs: 8.0,
                checked_ms: 5.0,
            }),
            ..Default::default()
        },
        ..Default::default()
    };
    fake.push(Incoming::Api {
        call: ApiCall::Calibration(None),
        result: ok(200, &serde_json::to_string(&state).unwrap()),
    });
    harness.run();
    harness.get_by_label("IMU axes: as the lab convention");
    harness.get_by_label_contains("IMU AXES WRONG: the IMU is upside down");
}

fn mount_calls(fake: &FakeTransport) -> Vec<(Leg, bool)> {
    fake.requests()
        .into_iter()
        .filter_map(|c| match c {
            ApiCall::Mount {
                leg,
                override_guard,
                ..
            } => Some((leg, override_guard)),
            _ => None,
        })
        .collect()
}

#[test]
fn fitting_saves_only_standing_still_unless_overridden_and_clears_a_mount() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Fitting);
    {
        let fitting = &mut harness.state_mut().dash.fitting;
        fitting.subject = "s03".into();
        fitting.distance_above_ankle_cm = [12.0, 12.0];
    }
    let now = harness.state().now_ms;
    push_frames(&fake, frames(0, 200, now, 0.0));
    harness.run();
    // Walking: the save button is disabled and says why.
    assert_eq!(
        harness
            .get_all_by_label_contains("to save: have the subject stand still")
            .count(),
        2
    );
    harness.get_by_label("Save left reference").click();
    harness.run();
    assert!(mount_calls(&fake).is_empty(), "not while walking");
    // The logged override saves anyway, and says so.
    harness
        .get_by_label("save left although not still (logged)")
        .click();
    harness.run();
    harness.get_by_label("Save left reference").click();
    harness.run();
    assert_eq!(mount_calls(&fake), vec![(Leg::Left, true)]);
    assert!(!harness.state().dash.fitting.override_still[1], "per leg");
    let reference = MountReference {
        angle_offset_deg: -25.0,
        tilt_reference_deg: 0.0,
        distance_above_ankle_cm: Some(12.0),
        taken_ms: 77.0,
    };
    let saved = CalibrationState {
        left: LegCalibration {
            mount: Some(reference),
            ..Default::default()
        },
        overrides: vec![CalibrationOverride {
            action: "mount".into(),
            leg: Leg::Left,
            condition: "shank not still: |angular velocity| up to 120 deg/s".into(),
            taken_ms: 77.0,
        }],
        ..Default::default()
    };
    fake.push(Incoming::Api {
        call: ApiCall::Mount {
            leg: Leg::Left,
            distance_above_ankle_cm: 12.0,
            subject: "s03".into(),
            override_guard: true,
        },
        result: ok(200, &serde_json::to_string(&saved).unwrap()),
    });
    harness.run();
    harness.get_by_label("reference saved for s03 by override (logged)");
    harness.get_by_label_contains("this reference was saved by override (shank not still");
    assert!(
        !harness.state().dash.fitting.override_still[0],
        "the override is one-shot"
    );
    // Clear it: session and subject.
    harness.get_by_label("Clear left mount").click();
    harness.run();
    assert!(
        fake.requests().contains(&ApiCall::ClearMount {
            leg: Leg::Left,
            subject: Some("s03".into())
        }),
        "{:?}",
        fake.requests()
    );
    harness.get_by_label("Clear right mount").click();
    harness.run();
    assert!(
        !fake.requests().iter().any(|c| matches!(
            c,
            ApiCall::ClearMount {
                leg: Leg::Right,
                ..
            }
        )),
        "nothing to clear on the right"
    );
    // Standing still: saved without override.
    push_frames(&fake, still_frames(200, 150, now + 1_500.0, STANDING, 0.0));
    harness.run();
    harness.get_by_label("Save right reference").click();
    harness.run();
    assert_eq!(
        mount_calls(&fake),
        vec![(Leg::Left, true), (Leg::Right, false)]
    );
}

#[test]
fn the_fitting_subject_carries_over_to_the_session_form() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Fitting);
    harness.state_mut().dash.fitting.subject = "s09".into();
    harness.run();
    assert_eq!(harness.state().dash.sessions.labels.subject, "s09");
    harness.state_mut().dash.fitting.subject = "s10".into();
    harness.run();
    assert_eq!(
        harness.state().dash.sessions.labels.subject,
        "s10",
        "follows while untouched"
    );
    harness.state_mut().dash.sessions.labels.subject = "other".into();
    harness.state_mut().dash.fitting.subject = "s11".into();
    harness.run();
    assert_eq!(
        harness.state().dash.sessions.labels.subject,
        "other",
        "a subject typed in Sessions is kept"
    );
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

fn held_out_eval() -> ModelEval {
    let heel = ChannelEval {
        nrmse: Some(0.0812),
        rmse_counts: Some(97.4),
        coverage_2sigma: Some(0.931),
        nrmse_ahead: Some(0.105),
        rmse_ahead_counts: Some(126.0),
        coverage_2sigma_ahead: Some(0.9),
        n: 1200,
    };
    ModelEval {
        held_out: "last 20 % of each of 2 trials (24 s), not used in training".into(),
        holdout_fraction: 0.2,
        warmup_secs: 3.0,
        horizon_ms: 100.0,
        test_trials: 2,
        test_secs: 24.0,
        channels: [("heel_counts".to_string(), heel.clone())].into(),
        mean: heel,
        method: "cip-trees".into(),
    }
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
            sessions: Vec::new(),
            active: true,
            eval: Some(serde_json::json!({"cip": {"nrmse_now": 0.0812}})),
            trained_on: "emulated level walking, 1 min (no recordings)".into(),
            error: None,
        },
        ModelSummary {
            id: "m-new".into(),
            created_ms: 2.0,
            sessions: vec!["walk1".into()],
            active: false,
            eval: Some(serde_json::to_value(held_out_eval()).unwrap()),
            trained_on: "1 recorded session(s): walk1".into(),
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
    // The first model says what it was trained on (not "0 sessions").
    harness.get_by_label("trained on emulated level walking, 1 min (no recordings)");
    // Older evaluation shapes are still shown, flattened.
    harness.get_by_label("cip.nrmse_now");
    // Held-out figures per channel: NRMSE, RMSE in counts, +-2 sigma coverage.
    harness
        .get_by_label_contains("held-out evaluation of cip-trees: last 20 % of each of 2 trials");
    harness.get_by_label("RMSE (counts)");
    harness.get_by_label("heel_counts");
    assert_eq!(
        harness.get_all_by_label("0.081").count(),
        2,
        "heel and mean"
    );
    assert_eq!(harness.get_all_by_label("97").count(), 2);
    assert_eq!(harness.get_all_by_label("93 %").count(), 2);
    harness.get_by_label_contains("walk1 (s01, level").click();
    harness.run();
    harness.get_by_label("Train model").click();
    harness.run();
    let train = ApiCall::Train {
        sessions: vec!["walk1".into()],
        library: false,
    };
    assert!(fake.requests().contains(&train), "{:?}", fake.requests());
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
    // The activation answer updates the footer at once.
    let mut activated: Vec<ModelSummary> = serde_json::from_str(&models).unwrap();
    activated[1].active = true;
    fake.push(Incoming::Api {
        call: ApiCall::ActivateModel("m-new".into()),
        result: ok(200, &serde_json::to_string(&activated[1]).unwrap()),
    });
    harness.run();
    harness.get_by_label("model m-new");
    assert!(harness.query_by_label("model m-old").is_none());
}

#[test]
fn library_training_from_the_ui_and_refresh_after_training_and_reconnect() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Models);
    let mut stairs = session("stairs1", "complete");
    stairs.labels.condition = "stairs".into();
    let mut unlabelled = session("x1", "complete");
    unlabelled.labels.condition = String::new();
    let sessions =
        serde_json::to_string(&vec![session("walk1", "complete"), stairs, unlabelled]).unwrap();
    fake.push(Incoming::Api {
        call: ApiCall::ListSessions,
        result: ok(200, &sessions),
    });
    harness.run();
    harness
        .get_by_label("model library: one expert per condition label")
        .click();
    harness.run();
    harness.get_by_label_contains("walk1 (s01, level").click();
    harness
        .get_by_label_contains("stairs1 (s01, stairs")
        .click();
    harness.run();
    harness.get_by_label("Train library").click();
    harness.run();
    let train = ApiCall::Train {
        sessions: vec!["stairs1".into(), "walk1".into()],
        library: true,
    };
    assert!(fake.requests().contains(&train), "{:?}", fake.requests());
    // An unlabelled session cannot go into a library.
    harness.get_by_label_contains("x1 (s01").click();
    harness.run();
    harness.get_by_label("a library needs a condition label on every chosen session");
    // Training done: the list and the status (footer) are fetched again.
    let before = fake.requests().len();
    fake.push_server(ServerMsg::Train {
        v: WIRE_VERSION,
        progress: TrainProgress {
            job_id: "j2".into(),
            fraction: 1.0,
            stage: "done".into(),
            model_id: Some("lib-1".into()),
            error: None,
        },
    });
    harness.run();
    let after: Vec<ApiCall> = fake.requests()[before..].to_vec();
    assert!(
        after.contains(&ApiCall::ListModels) && after.contains(&ApiCall::Status),
        "{after:?}"
    );
    // A model list naming the live model updates the footer too.
    let list = serde_json::to_string(&vec![ModelSummary {
        id: "lib-1".into(),
        created_ms: 3.0,
        sessions: vec!["stairs1".into(), "walk1".into()],
        active: true,
        eval: None,
        error: None,
        trained_on: String::new(),
    }])
    .unwrap();
    fake.push(Incoming::Api {
        call: ApiCall::ListModels,
        result: ok(200, &list),
    });
    harness.run();
    harness.get_by_label("model lib-1");
    // Reconnect: every view's data is fetched again.
    fake.push(Incoming::Disconnected {
        reason: "restart".into(),
    });
    harness.run();
    let before = fake.requests().len();
    connect(&mut harness, &fake);
    let after: Vec<ApiCall> = fake.requests()[before..].to_vec();
    for call in [ApiCall::Status, ApiCall::ListSessions, ApiCall::ListModels] {
        assert!(after.contains(&call), "{call:?} not refetched: {after:?}");
    }
    assert!(
        after.iter().any(|c| matches!(c, ApiCall::Calibration(_))),
        "{after:?}"
    );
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

#[test]
fn sessions_show_notes_and_labels_are_kept_or_reset_per_session() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    harness.state_mut().dash.set_view(View::Sessions);
    let mut noted = session("s-notes", "complete");
    noted.labels.notes = "left shoe re-laced after 2 min\nsecond line".into();
    fake.push(Incoming::Api {
        call: ApiCall::ListSessions,
        result: ok(200, &serde_json::to_string(&vec![noted]).unwrap()),
    });
    {
        let sessions = &mut harness.state_mut().dash.sessions;
        sessions.labels.subject = "s05".into();
        sessions.labels.condition = "stairs".into();
        sessions.labels.notes = "first".into();
    }
    harness.run();
    harness.get_by_label("left shoe re-laced after 2 min…");
    // A recording runs and stops: its labels stay but must be confirmed.
    fake.push_server(ServerMsg::Recording {
        v: WIRE_VERSION,
        session_id: Some("rec-a".into()),
        frames_written: 10,
    });
    harness.run();
    fake.push_server(ServerMsg::Recording {
        v: WIRE_VERSION,
        session_id: None,
        frames_written: 0,
    });
    harness.run();
    harness.get_by_label_contains("the labels above are those of rec-a");
    harness.get_by_label("Start recording").click();
    harness.run();
    let starts = |fake: &FakeTransport| {
        fake.requests()
            .into_iter()
            .filter_map(|c| match c {
                ApiCall::StartSession(labels) => Some(labels),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    assert!(
        starts(&fake).is_empty(),
        "not before the labels are confirmed"
    );
    harness.get_by_label("Reset labels").click();
    harness.run();
    harness.get_by_label("Start recording").click();
    harness.run();
    let sent = starts(&fake);
    assert_eq!(sent.len(), 1);
    assert_eq!(sent[0].subject, "s05", "the subject stays");
    assert_eq!(
        (sent[0].condition.as_str(), sent[0].notes.as_str()),
        ("", "")
    );
    // Keep: the same labels go into the next session.
    fake.push_server(ServerMsg::Recording {
        v: WIRE_VERSION,
        session_id: Some("rec-b".into()),
        frames_written: 10,
    });
    harness.run();
    harness.state_mut().dash.sessions.labels.condition = "level".into();
    fake.push_server(ServerMsg::Recording {
        v: WIRE_VERSION,
        session_id: None,
        frames_written: 0,
    });
    harness.run();
    harness.get_by_label("Keep labels").click();
    harness.run();
    harness.get_by_label("Start recording").click();
    harness.run();
    let sent = starts(&fake);
    assert_eq!(sent.len(), 2);
    assert_eq!(sent[1].condition, "level");
}

fn replay_csv(seconds: u64) -> String {
    let mut csv = String::from("t_s,seq,left_phase,left_heel_counts\n");
    for i in 0..seconds * 100 {
        csv.push_str(&format!(
            "{:.2},{i},{:.2},{}\n",
            i as f64 / 100.0,
            (i % 100) as f64 / 100.0,
            i
        ));
    }
    csv
}

#[test]
fn replay_pauses_scrubs_changes_speed_and_says_when_it_ends() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    fake.push(Incoming::Api {
        call: ApiCall::FetchReplayCsv("s1".into()),
        result: ok(200, &replay_csv(20)),
    });
    harness.run();
    assert_eq!(harness.state().dash.view, View::Live);
    harness.get_by_label_contains("REPLAY of s1: recorded data");
    assert!(
        harness.query_by_label_contains("left_imu:").is_none(),
        "no live device badges"
    );
    harness.state_mut().now_ms += 1_000.0;
    harness.run();
    assert_eq!(harness.state().dash.live.left.len(), 101);
    // Space pauses the replay clock AND the plots.
    harness.key_press(egui::Key::Space);
    harness.run();
    assert!(harness.state().dash.live.paused);
    harness.state_mut().now_ms += 5_000.0;
    harness.run();
    assert_eq!(
        harness.state().dash.live.left.len(),
        101,
        "paused: nothing more plays"
    );
    let hook = harness.state().dash.hook_summary();
    assert_eq!(hook["replay_paused"], true);
    assert_eq!(hook["replay_position_secs"], 1.0);
    harness.get_by_label("Play").click();
    harness.run();
    assert!(!harness.state().dash.live.paused);
    // 4x speed: 500 ms of browser time plays 2 s of session.
    harness.get_by_label("4x").click();
    harness.run();
    harness.state_mut().now_ms += 500.0;
    harness.run();
    assert_eq!(
        harness.state().dash.hook_summary()["replay_position_secs"],
        3.0
    );
    // Scrub to 15 s: the history is refilled up to there.
    harness
        .state_mut()
        .dash
        .control_replay(gaitcast_web::app::ReplayControl::Seek {
            position_secs: 15.0,
        });
    harness.run();
    let last_phase = harness.state().dash.hook_summary()["last_phase"]["left"].clone();
    assert_eq!(last_phase, 0.0, "the frame at 15.00 s");
    assert_eq!(
        harness.state().dash.live.left.len(),
        1000,
        "10 s of history before it"
    );
    // The end is announced.
    harness.state_mut().now_ms += 2_000.0;
    harness.run();
    assert!(harness.state().dash.replay.is_none());
    harness.get_by_label_contains("replay of s1 ended (20.0 s played)");
    assert!(harness.state().dash.hook_summary()["replay_notice"]
        .as_str()
        .is_some_and(|n| n.contains("ended")));
    harness.get_by_label("Dismiss").click();
    harness.run();
    assert!(harness.state().dash.replay_notice.is_none());
}

#[test]
fn live_plots_have_a_legend_units_a_cursor_readout_events_and_png_export() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    let now = harness.state().now_ms;
    push_frames(&fake, frames(0, 600, now, 0.0));
    harness.run();
    harness.run();
    for entry in [
        "measured (sensor colour)",
        "predicted now",
        "±2σ",
        "heel strike",
        "marked event",
    ] {
        harness.get_by_label(entry);
    }
    harness.get_by_label("forecast (+100 ms, with ±2σ)");
    assert_eq!(
        harness.get_all_by_label("time relative to now (s)").count(),
        2
    );
    // Cursor readout: hover the left heel plot.
    let rect = {
        let hook = harness.state().dash.hook_summary();
        let r = hook["targets"]["plot left heel"].clone();
        egui::Rect::from_min_size(
            egui::pos2(r[0].as_f64().unwrap() as f32, r[1].as_f64().unwrap() as f32),
            egui::vec2(r[2].as_f64().unwrap() as f32, r[3].as_f64().unwrap() as f32),
        )
    };
    harness
        .input_mut()
        .events
        .push(egui::Event::PointerMoved(rect.center()));
    harness.run();
    harness.run();
    let readout = harness
        .state()
        .dash
        .live_view
        .readout
        .clone()
        .expect("a readout while hovering");
    for part in [
        "t -",
        "phase",
        "heel",
        "toe",
        "inner met.",
        "outer met.",
        "pred",
    ] {
        assert!(readout.contains(part), "{part} missing in {readout}");
    }
    harness.get_by_label(&readout);
    // Mark event (key M): drawn, and sent only while recording.
    harness.key_press(egui::Key::M);
    harness.run();
    assert_eq!(harness.state().dash.event_marks_ms, vec![now]);
    assert!(!fake
        .requests()
        .iter()
        .any(|c| matches!(c, ApiCall::MarkEvent { .. })));
    harness.get_by_label("event marked on the plots (not recording: not saved)");
    fake.push_server(ServerMsg::Recording {
        v: WIRE_VERSION,
        session_id: Some("rec-e".into()),
        frames_written: 5,
    });
    harness.run();
    harness.get_by_label("Mark event").click();
    harness.run();
    let mark = ApiCall::MarkEvent {
        label: "mark".into(),
    };
    assert!(fake.requests().contains(&mark), "{:?}", fake.requests());
    fake.push(Incoming::Api {
        call: mark,
        result: ok(200, r#"{"session_id":"rec-e","label":"mark"}"#),
    });
    harness.run();
    harness.get_by_label("event \"mark\" recorded in rec-e");
    // PNG export: the screenshot egui hands back is encoded and offered as a download.
    let image = egui::ColorImage::filled([4, 3], egui::Color32::from_rgb(1, 2, 3));
    harness.state_mut().dash.export_png(&image);
    let saved = fake.log.borrow().saved.clone();
    assert_eq!(saved.len(), 1);
    assert_eq!(saved[0].0, "gaitcast-live-599.png");
    assert_eq!(saved[0].1, "image/png");
    assert_eq!(&saved[0].2[..4], b"\x89PNG");
}

#[test]
fn paused_plots_zoom_and_pan_and_return_to_now_on_resume() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    let now = harness.state().now_ms;
    push_frames(&fake, frames(0, 600, now, 0.0));
    harness.run();
    harness.get_by_label("Pause").click();
    harness.run();
    harness.get_by_label_contains("paused: drag to pan, scroll to zoom");
    harness.get_by_label("Reset zoom");
    harness.get_by_label("Resume").click();
    harness.run();
    assert!(harness.query_by_label("Reset zoom").is_none());
    assert!(!harness.state().dash.live.paused);
}

/// `frames` with every leg's fit statistic set and its prediction moved by `offset_counts`.
fn frames_fitting(n: u64, end_ms: f64, fit_nis: f32, offset_counts: f64) -> Vec<Frame> {
    let mut out = frames(0, n, end_ms, 0.0);
    for frame in &mut out {
        for leg in [&mut frame.left, &mut frame.right] {
            leg.fit_nis = Some(fit_nis);
            for e in leg.predicted_now.iter_mut().flatten() {
                e.mean += offset_counts;
            }
        }
    }
    out
}

fn hello(active_model_id: Option<&str>) -> ServerMsg {
    ServerMsg::Hello {
        v: WIRE_VERSION,
        server_version: "test".into(),
        frame_rate_hz: 100.0,
        active_model_id: active_model_id.map(str::to_string),
        force_channels: Vec::new(),
    }
}

#[test]
fn live_quality_badge_is_green_when_the_model_fits_and_red_with_the_reason_when_not() {
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    fake.push_server(hello(Some("m1")));
    let now = harness.state().now_ms;
    push_frames(&fake, frames_fitting(400, now, 1.0, 0.0));
    harness.run();
    assert_eq!(harness.get_all_by_label("prediction good").count(), 2);
    assert_eq!(
        harness
            .get_all_by_label_contains("model fits (NIS 1.0; NRMSE 0.00")
            .count(),
        2
    );
    let hook = harness.state().dash.hook_summary();
    assert_eq!(hook["quality"]["left"]["level"], "Green", "{hook}");

    // The IMU data far from the model (a slipped mount): red, saying what to check.
    let now = now + 4000.0;
    push_frames(&fake, frames_fitting(400, now, 7.5, 0.0));
    harness.run();
    assert_eq!(harness.get_all_by_label("prediction poor").count(), 2);
    assert!(harness.query_by_label("prediction good").is_none());
    let reasons = harness
        .query_all_by(|n| {
            n.role() == egui::accesskit::Role::Label
                && n.value().is_some_and(|l| {
                    l.starts_with("observations far from the model (NIS 7.5")
                        && l.ends_with("): check the mount or the model's condition")
                })
        })
        .count();
    assert_eq!(
        reasons, 2,
        "one reason per leg (a Label's text is its accesskit value)"
    );

    // Between the thresholds: amber ("doubtful").
    let now = now + 4000.0;
    push_frames(&fake, frames_fitting(400, now, 3.0, 0.0));
    harness.run();
    assert_eq!(harness.get_all_by_label("prediction doubtful").count(), 2);
    assert_eq!(
        harness
            .get_all_by_label_contains("observations drifting from the model (NIS 3.0")
            .count(),
        2
    );
}

/// `gaitcast serve --adapt`: each leg's header says how many steps its prior has learned
/// (from the newest frame), on the leg's own side; nothing is said while the prior does not
/// adapt, and the longer header keeps clear of the other texts at the smallest window.
#[test]
fn live_says_per_leg_how_many_steps_the_adapting_prior_has_learned() {
    let (mut harness, fake) = harness_at(egui::Vec2::new(1024.0, 700.0));
    connect(&mut harness, &fake);
    fake.push_server(hello(Some("m1")));
    let now = harness.state().now_ms;
    push_frames(&fake, frames(0, 300, now, 0.0));
    harness.run();
    assert!(
        harness.query_by_label_contains("prior adapting").is_none(),
        "the prior does not adapt: nothing to say"
    );

    let adapting = |mut frames: Vec<Frame>, left: u32, right: Option<u32>| {
        for f in &mut frames {
            f.left.prior_steps_learned = Some(left);
            f.right.prior_steps_learned = right;
        }
        frames
    };
    let now = now + 3000.0;
    push_frames(&fake, adapting(frames(300, 300, now, 0.0), 7, None));
    harness.run();
    let left = harness.get_by_label("prior adapting: 7 steps learned");
    assert!(
        left.rect().center().x < 512.0,
        "the left leg's count in the right column: {:?}",
        left.rect()
    );
    assert_eq!(
        harness
            .query_all_by_label_contains("prior adapting")
            .count(),
        1,
        "the right leg does not adapt"
    );

    let now = now + 3000.0;
    push_frames(&fake, adapting(frames(600, 300, now, 0.0), 12, Some(1)));
    harness.run();
    assert!(harness
        .query_by_label("prior adapting: 7 steps learned")
        .is_none());
    assert!(harness
        .query_by_label("prior adapting: 12 steps learned")
        .is_some());
    let right = harness.get_by_label("prior adapting: 1 step learned");
    assert!(right.rect().center().x > 512.0, "{:?}", right.rect());
    assert_no_text_overlaps(&harness, "Live, both priors adapting, 1024x700");
}

#[test]
fn live_quality_turns_red_when_predictions_miss_the_measured_forces_and_is_unknown_without_a_model()
{
    let (mut harness, fake) = harness();
    connect(&mut harness, &fake);
    // No model live and no predictions: no verdict, and it says why.
    let now = harness.state().now_ms;
    let mut bare = frames(0, 300, now, 0.0);
    for frame in &mut bare {
        for leg in [&mut frame.left, &mut frame.right] {
            leg.predicted_now = [None; 4];
            leg.predicted_ahead = [None; 4];
            leg.fit_nis = None;
        }
    }
    push_frames(&fake, bare);
    harness.run();
    assert_eq!(harness.get_all_by_label("prediction unknown").count(), 2);
    assert_eq!(
        harness
            .get_all_by_label_contains("no model is live")
            .count(),
        2
    );

    // A model whose IMU fit looks fine but whose forces are 300 counts off (a level model
    // on stairs): red from the rolling error, naming it.
    fake.push_server(hello(Some("m-level")));
    let now = now + 4000.0;
    push_frames(&fake, frames_fitting(400, now, 1.1, 300.0));
    harness.run();
    assert_eq!(harness.get_all_by_label("prediction poor").count(), 2);
    let hook = harness.state().dash.hook_summary();
    assert_eq!(hook["quality"]["right"]["level"], "Red", "{hook}");
    assert_eq!(
        harness
            .get_all_by_label_contains(
                "predictions far from the measured forces (NIS 1.1; NRMSE 0.3"
            )
            .count(),
        2
    );
    assert_eq!(
        harness
            .get_all_by_label_contains("RMSE 300 counts): the model may not fit this walking")
            .count(),
        2
    );
    let nrmse = hook["quality"]["right"]["nrmse"].as_f64().expect("nrmse");
    assert!(
        (0.35..0.40).contains(&nrmse),
        "300 counts over an 800-count range: {nrmse}"
    );
}

fn hook_rect(hook: &serde_json::Value, target: &str) -> egui::Rect {
    let r = &hook["targets"][target];
    let v = |i: usize| r[i].as_f64().unwrap_or_else(|| panic!("{target}: {r}")) as f32;
    egui::Rect::from_min_size(egui::pos2(v(0), v(1)), egui::vec2(v(2), v(3)))
}

/// Every piece of text painted in the last frame, with the part of it that is visible (its
/// rotated bounds within its clip rectangle).
fn painted_texts(harness: &Harness<'static, App>) -> Vec<(String, egui::Rect)> {
    fn walk(shape: &egui::Shape, clip: egui::Rect, out: &mut Vec<(String, egui::Rect)>) {
        match shape {
            egui::Shape::Text(text) => {
                let visible = text.visual_bounding_rect().intersect(clip);
                let words = text.galley.text().trim();
                if !words.is_empty() && visible.is_positive() {
                    out.push((words.to_string(), visible));
                }
            }
            egui::Shape::Vec(shapes) => shapes.iter().for_each(|s| walk(s, clip, out)),
            _ => {}
        }
    }
    let mut out = Vec::new();
    for clipped in &harness.output().shapes {
        walk(&clipped.shape, clipped.clip_rect, &mut out);
    }
    out
}

/// Fails when two painted texts overlap by more than a pixel each way (e.g. an axis title
/// running into tick labels or into the next plot's title).
fn assert_no_text_overlaps(harness: &Harness<'static, App>, what: &str) {
    let texts = painted_texts(harness);
    assert!(
        texts.len() > 10,
        "{what}: only {} texts painted",
        texts.len()
    );
    let mut overlaps = Vec::new();
    for (i, (a, ra)) in texts.iter().enumerate() {
        for (b, rb) in &texts[i + 1..] {
            let common = ra.intersect(*rb);
            if common.width() > 1.0 && common.height() > 1.0 {
                overlaps.push(format!("{a:?} at {ra:?} and {b:?} at {rb:?}"));
            }
        }
    }
    assert!(
        overlaps.is_empty(),
        "{what}: {} overlapping texts:\n{}",
        overlaps.len(),
        overlaps.join("\n")
    );
}

/// The Live view from the smallest to the largest supported window: the device strip is one
/// row of badges none of which wraps inside itself, the four force plots of each leg are
/// stacked without overlap, the time-axis title and the readout stay above the status line,
/// and no painted text runs into another.
#[test]
fn live_layout_holds_from_1024x700_to_1920x1080() {
    for size in [
        egui::vec2(1024.0, 700.0),
        egui::vec2(1440.0, 900.0),
        egui::vec2(1920.0, 1080.0),
    ] {
        let (mut harness, fake) = harness_at(size);
        connect(&mut harness, &fake);
        fake.push_server(hello(Some("m1")));
        fake.push_server(ServerMsg::Health {
            v: WIRE_VERSION,
            devices: DeviceRole::ALL
                .iter()
                .map(|r| health(*r, LinkState::Streaming, 5.0))
                .collect(),
        });
        let now = harness.state().now_ms;
        push_frames(&fake, frames(0, 1000, now, 0.0));
        harness.run();
        harness.run();

        let badges: Vec<egui::Rect> = DeviceRole::ALL
            .iter()
            .map(|r| {
                harness
                    .get_by_label_contains(&format!("{}: ", r.as_str()))
                    .rect()
            })
            .collect();
        for b in &badges {
            assert!(
                (b.top() - badges[0].top()).abs() < 1.0,
                "{size:?}: the badges are not on one row: {badges:?}"
            );
            assert!(
                (b.height() - badges[0].height()).abs() < 1.0 && b.height() < 24.0,
                "{size:?}: a badge wraps inside itself: {badges:?}"
            );
            assert!(
                b.right() <= size.x,
                "{size:?}: a badge is off screen: {b:?}"
            );
        }

        let status_top = harness.get_by_label_contains(" · gaps ").rect().top();
        let hook = harness.state().dash.hook_summary();
        for leg in ["left", "right"] {
            let plots: Vec<egui::Rect> = ["heel", "toe", "inner met.", "outer met."]
                .iter()
                .map(|n| hook_rect(&hook, &format!("plot {leg} {n}")))
                .collect();
            for pair in plots.windows(2) {
                assert!(
                    pair[0].bottom() <= pair[1].top() + 0.5,
                    "{size:?}: {leg} plots overlap: {plots:?}"
                );
            }
            assert!(
                plots.iter().all(|p| p.height() >= 50.0),
                "{size:?}: {leg} plots too short: {plots:?}"
            );
        }
        for text in [
            "time relative to now (s)",
            "hover a plot for the values at the pointer",
        ] {
            let labels: Vec<egui::Rect> =
                harness.get_all_by_label(text).map(|n| n.rect()).collect();
            assert_eq!(labels.len(), 2, "{size:?}: {text}");
            for r in labels {
                assert!(
                    r.bottom() <= status_top + 0.5,
                    "{size:?}: {text:?} at {r:?} runs into the status line at y {status_top}"
                );
            }
        }
        assert_no_text_overlaps(&harness, &format!("Live at {size:?}"));
    }
}

/// Every view at the smallest supported window (1024x700), with data in it: no painted text
/// runs into another, and every published control lies on screen.
#[test]
fn every_view_keeps_its_texts_apart_at_1024x700() {
    let size = egui::vec2(1024.0, 700.0);
    let (mut harness, fake) = harness_at(size);
    connect(&mut harness, &fake);
    fake.push_server(hello(Some("m-new")));
    fake.push_server(ServerMsg::Health {
        v: WIRE_VERSION,
        devices: DeviceRole::ALL
            .iter()
            .map(|r| health(*r, LinkState::Streaming, 5.0))
            .collect(),
    });
    let sessions = serde_json::to_string(&vec![
        session("2026-12-17T03-25-55_e2e01", "complete"),
        session("2026-12-17T03-40-10_s02", "complete"),
    ])
    .unwrap();
    let models = serde_json::to_string(&vec![ModelSummary {
        id: "cip-526054c8365087ec".into(),
        created_ms: 2.0,
        sessions: vec!["2026-12-17T03-25-55_e2e01".into()],
        active: true,
        eval: Some(serde_json::to_value(held_out_eval()).unwrap()),
        trained_on: "1 recorded session(s): 2026-12-17T03-25-55_e2e01".into(),
        error: None,
    }])
    .unwrap();
    fake.push(Incoming::Api {
        call: ApiCall::ListSessions,
        result: ok(200, &sessions),
    });
    fake.push(Incoming::Api {
        call: ApiCall::ListModels,
        result: ok(200, &models),
    });
    let now = harness.state().now_ms;
    push_frames(&fake, frames(0, 1000, now, 1.5));
    harness.run();
    for view in View::ALL {
        harness.state_mut().dash.set_view(view);
        harness.run();
        harness.run();
        assert_no_text_overlaps(&harness, &format!("{view:?} at 1024x700"));
        let hook = harness.state().dash.hook_summary();
        let targets = hook["targets"].as_object().cloned().unwrap_or_default();
        assert!(!targets.is_empty(), "{view:?}: no click targets published");
        for name in targets.keys() {
            let r = hook_rect(&hook, name);
            assert!(
                r.min.x >= 0.0
                    && r.min.y >= 0.0
                    && r.max.x <= size.x + 0.5
                    && r.max.y <= size.y + 0.5,
                "{view:?} at 1024x700: {name:?} at {r:?} is off screen"
            );
        }
    }
}

/// A colour painted in the last frame: what kind of shape, its colour, its bounds.
#[derive(Debug, Clone, Copy)]
struct PaintedColour {
    kind: &'static str,
    colour: egui::Color32,
    rect: egui::Rect,
}

/// Stroke colours of lines and paths (and of lines egui_plot turned into bands), fill colours
/// of dots, rectangles and every vertex colour of a mesh painted in the last frame.
fn painted_colours(harness: &Harness<'static, App>) -> Vec<PaintedColour> {
    fn walk(shape: &egui::Shape, out: &mut Vec<PaintedColour>) {
        let rect = shape.visual_bounding_rect();
        let mut push = |kind, colour| out.push(PaintedColour { kind, colour, rect });
        match shape {
            egui::Shape::Path(path) => {
                if let egui::epaint::ColorMode::Solid(c) = path.stroke.color {
                    push("line", c);
                }
            }
            egui::Shape::LineSegment { stroke, .. } => push("line", stroke.color),
            // egui_plot paints a line denser than a pixel as a band of its min-max per pixel.
            egui::Shape::Band(band) => push("line", band.fill),
            egui::Shape::Circle(circle) => push("dot", circle.fill),
            egui::Shape::Rect(r) => push("rect", r.fill),
            egui::Shape::Mesh(mesh) => {
                let mut seen: Vec<egui::Color32> = Vec::new();
                for v in &mesh.vertices {
                    if !seen.contains(&v.color) {
                        seen.push(v.color);
                        push("mesh", v.color);
                    }
                }
            }
            egui::Shape::Vec(shapes) => shapes.iter().for_each(|s| walk(s, out)),
            _ => {}
        }
    }
    let mut out = Vec::new();
    for clipped in &harness.output().shapes {
        walk(&clipped.shape, &mut out);
    }
    out
}

/// The Live view's series on egui's dark AND light theme (the browser's light theme is what
/// headless Chromium shows): every line (measured per sensor, predicted, forecast) contrasts by
/// at least 3:1 (WCAG 2.x, graphical objects) with the plot background of that theme's egui
/// Visuals and with the band it is drawn over, each band stands out from the background
/// (>= 1.25:1: a tint, not a line), and those are the colours the force plots and the legend
/// actually paint.
#[test]
fn live_series_colours_stand_out_on_the_dark_and_the_light_theme() {
    use gaitcast_web::widgets::colors::{composite, contrast_ratio, SeriesColors, SENSOR_NAMES};
    for theme in [egui::Theme::Dark, egui::Theme::Light] {
        let (mut harness, fake) = harness_themed(egui::vec2(1440.0, 900.0), theme);
        connect(&mut harness, &fake);
        fake.push_server(hello(Some("m1")));
        let now = harness.state().now_ms;
        push_frames(&fake, frames(0, 600, now, 0.0));
        harness.run();
        harness.run();

        let visuals = harness.ctx.global_style().visuals.clone();
        assert_eq!(visuals.dark_mode, theme == egui::Theme::Dark, "{theme:?}");
        // egui_plot paints a plot's background with `extreme_bg_color`.
        let background = visuals.extreme_bg_color;
        let palette = SeriesColors::for_visuals(&visuals);
        let mut weak = Vec::new();
        let mut need = |what: String, a: egui::Color32, b: egui::Color32, min: f64| {
            let ratio = contrast_ratio(a, b);
            if ratio < min {
                weak.push(format!("{what}: {a:?} on {b:?} is {ratio:.2}:1 < {min}:1"));
            }
        };
        need(
            "predicted on the background".into(),
            palette.predicted,
            background,
            3.0,
        );
        need(
            "forecast on the background".into(),
            palette.forecast,
            background,
            3.0,
        );
        let forecast_band = composite(palette.forecast_band(), background);
        need(
            "forecast on its band".into(),
            palette.forecast,
            forecast_band,
            3.0,
        );
        need(
            "forecast band on the background".into(),
            forecast_band,
            background,
            1.25,
        );
        for (sensor, name) in SENSOR_NAMES.iter().enumerate() {
            let measured = palette.measured[sensor];
            let band = composite(palette.band(sensor), background);
            need(
                format!("{name} measured on the background"),
                measured,
                background,
                3.0,
            );
            need(format!("{name} measured on its band"), measured, band, 3.0);
            need(
                format!("predicted on the {name} band"),
                palette.predicted,
                band,
                3.0,
            );
            need(
                format!("{name} band on the background"),
                band,
                background,
                1.25,
            );
        }
        assert!(weak.is_empty(), "{theme:?} theme:\n{}", weak.join("\n"));

        let painted = painted_colours(&harness);
        let hook = harness.state().dash.hook_summary();
        for leg in ["left", "right"] {
            for (sensor, name) in SENSOR_NAMES.iter().enumerate() {
                let plot = hook_rect(&hook, &format!("plot {leg} {name}"));
                let inside: Vec<&PaintedColour> = painted
                    .iter()
                    .filter(|p| plot.expand(1.0).contains_rect(p.rect) && p.rect.width() > 0.0)
                    .collect();
                let has = |kind: &str, colour: egui::Color32| {
                    inside.iter().any(|p| p.kind == kind && p.colour == colour)
                };
                for (what, kind, colour) in [
                    ("measured", "line", palette.measured[sensor]),
                    ("predicted", "line", palette.predicted),
                    ("±2σ band", "mesh", palette.band(sensor)),
                    ("forecast", "dot", palette.forecast),
                    ("forecast band", "mesh", palette.forecast_band()),
                ] {
                    assert!(
                        has(kind, colour),
                        "{theme:?}: the {leg} {name} plot paints no {what} {kind} in {colour:?}; \
                         it paints {:?}",
                        inside
                            .iter()
                            .map(|p| (p.kind, p.colour))
                            .collect::<Vec<_>>()
                    );
                }
            }
        }
        // The legend (above the plots) shows the same colours.
        let first_plot = hook_rect(&hook, "plot left heel");
        let legend: Vec<&PaintedColour> = painted
            .iter()
            .filter(|p| p.rect.bottom() < first_plot.top() && p.rect.width() <= 30.0)
            .collect();
        for (what, kind, colour) in [
            ("measured", "line", palette.measured[0]),
            ("predicted", "line", palette.predicted),
            ("±2σ", "rect", palette.band(0)),
            ("forecast", "dot", palette.forecast),
        ] {
            assert!(
                legend.iter().any(|p| p.kind == kind && p.colour == colour),
                "{theme:?}: the legend has no {what} swatch ({kind} in {colour:?})"
            );
        }
    }
}

/// What the Live view paints per force plot at 1440x900 with 10 s of 100 Hz history (1000
/// samples per series): every line at most 2 points per horizontal pixel of its plot (egui_plot
/// turns a line denser than a pixel into a band shape: its samples count then), the +-2 sigma
/// bands of a plot (prediction and forecast) in ONE mesh of at most 2 vertices per pixel
/// column, and the whole frame below a vertex and shape budget (before: 29,396 vertices in
/// 978 shapes).
#[test]
fn live_plots_paint_at_most_two_points_per_pixel_and_one_band_mesh() {
    let (mut harness, fake) = harness_themed(egui::vec2(1440.0, 900.0), egui::Theme::Light);
    live_with_full_history(&mut harness, &fake);
    let hook = harness.state().dash.hook_summary();
    assert_eq!(hook["history_len"], 1000, "{hook}");
    let output = harness.output().clone();
    let flat: Vec<egui::Shape> = flat_shapes(&output).into_iter().map(|(_, s)| s).collect();
    for leg in ["left", "right"] {
        for name in ["heel", "toe", "inner met.", "outer met."] {
            let plot = hook_rect(&hook, &format!("plot {leg} {name}"));
            let inside =
                |s: &&egui::Shape| plot.expand(1.0).contains_rect(s.visual_bounding_rect());
            let width = plot.width() as usize;
            for shape in flat.iter().filter(inside) {
                let points = match shape {
                    egui::Shape::Path(p) => p.points.len(),
                    egui::Shape::Band(b) => b.points.len(),
                    _ => 0,
                };
                assert!(
                    points <= 2 * width,
                    "{leg} {name}: a line of {points} points in a plot {width} px wide"
                );
            }
            let meshes: Vec<&egui::Mesh> = flat
                .iter()
                .filter(inside)
                .filter_map(|s| match s {
                    egui::Shape::Mesh(m) => Some(&**m),
                    _ => None,
                })
                .collect();
            assert_eq!(meshes.len(), 1, "{leg} {name}: the bands in one mesh");
            assert!(
                meshes[0].vertices.len() <= 2 * width,
                "{leg} {name}: {} band vertices in {width} px",
                meshes[0].vertices.len()
            );
        }
    }
    let primitives = harness.ctx.tessellate(output.shapes.clone(), 1.0);
    let vertices: usize = primitives
        .iter()
        .map(|p| match &p.primitive {
            egui::epaint::Primitive::Mesh(m) => m.vertices.len(),
            egui::epaint::Primitive::Callback(_) => 0,
        })
        .sum();
    println!("Live 1440x900: {} shapes, {vertices} vertices", flat.len());
    assert!(
        vertices < 26_000 && flat.len() < 800,
        "Live at 1440x900 paints {vertices} vertices in {} shapes",
        flat.len()
    );
}

/// The Live view's plots cost two draw calls (clipped primitives) each: epaint merges only
/// neighbouring shapes of one clip rectangle, and egui_plot painted its background under the
/// plot's clip, then the axis labels under the surrounding one, then the grid and items under
/// the plot's again (three). The view paints the background itself, under the surrounding
/// clip, so it joins the labels: 40 primitives per Live frame at 1440x900 here before, 28 after
/// (the browser's frame has one fewer: no background rectangle, `paint_background` is off).
#[test]
fn live_plots_cost_two_draw_calls_each() {
    let (mut harness, fake) = harness_at(egui::vec2(1440.0, 900.0));
    live_with_full_history(&mut harness, &fake);
    let hook = harness.state().dash.hook_summary();
    let output = harness.output().clone();
    let flat = flat_shapes(&output);
    let visuals = harness.ctx.global_style().visuals.clone();
    let primitives = harness.ctx.tessellate(output.shapes.clone(), 1.0);
    for leg in ["left", "right"] {
        for name in ["heel", "toe", "inner met.", "outer met."] {
            let plot = hook_rect(&hook, &format!("plot {leg} {name}"));
            let backgrounds: Vec<egui::Rect> = flat
                .iter()
                .filter_map(|(clip, s)| match s {
                    egui::Shape::Rect(r)
                        if r.rect == plot && r.fill == visuals.extreme_bg_color =>
                    {
                        Some(*clip)
                    }
                    _ => None,
                })
                .collect();
            assert_eq!(backgrounds.len(), 1, "{leg} {name}: one background");
            assert!(
                backgrounds[0].contains_rect(plot) && backgrounds[0] != plot,
                "{leg} {name}: the background is painted under the surrounding clip"
            );
            let own = primitives.iter().filter(|p| p.clip_rect == plot).count();
            assert_eq!(own, 1, "{leg} {name}: one draw under the plot's clip");
        }
    }
    assert!(
        primitives.len() <= 28,
        "Live at 1440x900 tessellates into {} clipped primitives",
        primitives.len()
    );
}

/// Pixels a tessellated frame fills, in screens (sum of its triangles' areas, each triangle
/// clamped to its clip rectangle, over the screen area). Software WebGL (SwiftShader) spends
/// about 80 ms per full-window fill at 1440x900, so this sets the frame rate there.
fn screens_filled(primitives: &[egui::ClippedPrimitive], screen: egui::Vec2) -> f64 {
    let mut area = 0.0;
    for p in primitives {
        let egui::epaint::Primitive::Mesh(mesh) = &p.primitive else {
            continue;
        };
        let clip = p.clip_rect;
        let at = |i: u32| clip.clamp(mesh.vertices[i as usize].pos);
        for tri in mesh.indices.chunks(3) {
            let (a, b, c) = (at(tri[0]), at(tri[1]), at(tri[2]));
            area += f64::from(((b - a).x * (c - a).y - (b - a).y * (c - a).x).abs()) / 2.0;
        }
    }
    area / f64::from(screen.x * screen.y)
}

/// The Live view at 1440x900 as the browser draws it (the canvas cleared with the panel
/// colour, `paint_background` off) fills about one screen: no shape paints the window
/// background (before: a full-window rectangle, and the panels over it, 2.9
/// screens in all), only the plots' backgrounds, bands, lines and texts. Drawn without the
/// kittest harness, whose own frame would fill the window once more.
#[test]
fn live_frame_fills_about_one_screen() {
    let size = egui::vec2(1440.0, 900.0);
    let screens_of = |paint_background: bool| {
        let mut dash = Dashboard::new(Box::new(FakeTransport::new()));
        dash.paint_background = paint_background;
        let now = 10_000.0;
        dash.live.ingest(&frames(0, 1000, now, 0.0), 0, now);
        let ctx = egui::Context::default();
        let input = || egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, size)),
            ..Default::default()
        };
        let mut run = || {
            let mut output = ctx.run_ui(input(), |ui| dash.ui(ui, now));
            output.textures_delta.clear(); // no renderer: the font atlas is not uploaded
            output
        };
        let output = (0..3).map(|_| run()).last().expect("3 frames");
        assert_eq!(dash.hook_summary()["history_len"], 1000);
        let primitives = ctx.tessellate(output.shapes, 1.0);
        screens_filled(&primitives, size)
    };
    let (web, native) = (screens_of(false), screens_of(true));
    println!("Live 1440x900 fills {web:.2} screens (browser), {native:.2} (own background)");
    assert!(web < 1.2, "Live at 1440x900 fills {web:.2} screens");
    assert!(
        (native - web - 1.0).abs() < 0.01,
        "the background is one screen: {native:.2} vs {web:.2}"
    );
}
