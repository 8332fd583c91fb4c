//! Session folder round trips, crash behaviour, malformed input, exports and import.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use gaitcast_recording::{
    columns, export_csv, export_mcap, export_zip, import, list_sessions, Cell, ImportMap,
    LiveSessions, Recording, RecordingError, SessionMeta, SessionStatus, SessionWriter,
};
use gaitcast_wire::{DeviceRole, Leg};

fn meta(id: &str) -> SessionMeta {
    let mut m = SessionMeta::new(id, 100.0, vec![Leg::Left], "test");
    m.labels.subject = "s01".into();
    m.labels.condition = "level".into();
    m
}

fn cols() -> Vec<String> {
    [
        "t_s",
        "seq",
        "left_tibia_angle_deg",
        "left_tibia_vel_dps",
        "left_heel_counts",
        "left_toe_counts",
        "condition",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// Values of row k of the test layout; heel has a gap every 7th row.
fn row_values(k: usize) -> (f64, f64, f64, Option<f64>, f64) {
    let t = k as f64 / 100.0;
    let angle = 20.0 * (t * 6.0).sin() + 1e-3 / 3.0;
    let gyro = 120.0 * (t * 6.0).cos();
    let heel = if k % 7 == 3 {
        None
    } else {
        Some(((k * 37) % 4096) as f64)
    };
    let toe = 0.1 * k as f64;
    (t, angle, gyro, heel, toe)
}

fn write_rows(w: &mut SessionWriter, n: usize) {
    for k in 0..n {
        let (t, a, g, h, toe) = row_values(k);
        let cond = if k % 2 == 0 {
            "level"
        } else {
            "say \"hi\", twice"
        };
        w.append_row(&[
            Cell::Num(t),
            Cell::Num(k as f64),
            Cell::Num(a),
            Cell::Num(g),
            Cell::from(h),
            Cell::Num(toe),
            Cell::Text(cond),
        ])
        .expect("append");
    }
}

#[test]
fn write_then_read_round_trips_every_value_and_gap() {
    let root = tempfile::tempdir().expect("tmp");
    let live = LiveSessions::new();
    let mut w =
        SessionWriter::create(root.path(), meta("rt1"), cols(), Some(&live)).expect("create");
    assert!(live.contains("rt1"));
    write_rows(&mut w, 250);
    w.append_raw_frame(1_765_737_000_000_123, DeviceRole::LeftShoe, &[1, 2, 3, 250])
        .expect("frame");
    w.append_raw_frame(7, DeviceRole::RightImu, &[])
        .expect("empty frame");
    // While live, a reader that knows the live set sees it recording.
    w.flush().expect("flush");
    let during =
        Recording::open_with_live(&root.path().join("rt1"), Some(&live)).expect("open live");
    assert_eq!(during.meta.status, SessionStatus::Recording);
    let done = w.finish().expect("finish");
    assert!(!live.contains("rt1"));
    assert_eq!(done.status, SessionStatus::Complete);
    assert!(done.stopped_ms.is_some_and(|s| s >= done.started_ms));

    let rec = Recording::open(&root.path().join("rt1")).expect("open");
    assert_eq!(rec.meta.status, SessionStatus::Complete);
    assert_eq!(rec.meta.labels.subject, "s01");
    assert_eq!(rec.len(), 250);
    assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
    let angle = rec.numeric("left_tibia_angle_deg").expect("angle");
    let heel = rec.numeric("left_heel_counts").expect("heel");
    for k in 0..250 {
        let (t, a, _, h, _) = row_values(k);
        assert_eq!(rec.numeric("t_s").expect("t")[k], t);
        assert_eq!(angle[k], a, "row {k}: floats must round-trip exactly");
        match h {
            None => assert!(heel[k].is_nan(), "row {k}: gap must read back as a gap"),
            Some(v) => assert_eq!(heel[k], v),
        }
    }
    let cond = rec.text("condition").expect("condition");
    assert_eq!(cond[1], "say \"hi\", twice");
    let frames = rec.raw_frames().expect("frames");
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[0].host_time_us, 1_765_737_000_000_123);
    assert_eq!(frames[0].role, 2);
    assert_eq!(frames[0].bytes, vec![1, 2, 3, 250]);
    assert_eq!(frames[1].role, 1);

    let listing = list_sessions(root.path(), None).expect("list");
    assert_eq!(listing.sessions.len(), 1);
    assert_eq!(listing.sessions[0].frames, 250);
    assert_eq!(listing.sessions[0].status, "complete");
    assert!((listing.sessions[0].duration_secs - 2.5).abs() < 1e-9);
}

#[test]
fn creating_over_an_existing_session_is_refused_and_keeps_it() {
    let root = tempfile::tempdir().expect("tmp");
    let mut w = SessionWriter::create(root.path(), meta("dup"), cols(), None).expect("create");
    write_rows(&mut w, 10);
    w.finish().expect("finish");
    let err =
        SessionWriter::create(root.path(), meta("dup"), cols(), None).expect_err("must refuse");
    assert!(matches!(err, RecordingError::Exists(_)), "{err}");
    assert_eq!(
        Recording::open(&root.path().join("dup"))
            .expect("still readable")
            .len(),
        10
    );
}

#[test]
fn bad_ids_and_bad_rows_are_rejected_by_the_writer() {
    let root = tempfile::tempdir().expect("tmp");
    for bad in ["../escape", "/abs", "a/b", ".."] {
        let err = SessionWriter::create(root.path(), meta(bad), cols(), None).expect_err("bad id");
        assert!(
            matches!(err, RecordingError::InvalidId { .. }),
            "{bad}: {err}"
        );
    }
    assert!(!root
        .path()
        .parent()
        .expect("parent")
        .join("escape")
        .exists());
    let no_time = vec!["seq".to_string()];
    assert!(matches!(
        SessionWriter::create(root.path(), meta("c1"), no_time, None),
        Err(RecordingError::Columns(_))
    ));
    let dup = vec!["t_s".to_string(), "t_s".to_string()];
    assert!(matches!(
        SessionWriter::create(root.path(), meta("c2"), dup, None),
        Err(RecordingError::Columns(_))
    ));
    let mut w = SessionWriter::create(root.path(), meta("rows"), cols(), None).expect("create");
    let err = w.append_values(&[Some(1.0)]).expect_err("short row");
    assert!(
        matches!(
            err,
            RecordingError::RowLength {
                expected: 7,
                got: 1
            }
        ),
        "{err}"
    );
    let big = vec![0u8; 70_000];
    assert!(matches!(
        w.append_raw_frame(0, DeviceRole::LeftImu, &big),
        Err(RecordingError::FrameTooLong { .. })
    ));
}

#[test]
fn a_writer_dropped_without_finish_leaves_a_readable_interrupted_session() {
    let root = tempfile::tempdir().expect("tmp");
    let live = LiveSessions::new();
    {
        let mut w =
            SessionWriter::create(root.path(), meta("crash"), cols(), Some(&live)).expect("create");
        write_rows(&mut w, 120);
        // no finish: the process "dies" here
    }
    assert!(!live.contains("crash"));
    let rec = Recording::open_with_live(&root.path().join("crash"), Some(&live)).expect("readable");
    assert_eq!(rec.meta.status, SessionStatus::Interrupted);
    assert_eq!(rec.len(), 120);
    assert!(rec.meta.stopped_ms.is_none());
    let listing = list_sessions(root.path(), Some(&live)).expect("list");
    assert_eq!(listing.sessions[0].status, "interrupted");
}

#[test]
fn a_real_crash_mid_row_keeps_every_complete_row() {
    // Simulate a kill during a write: flushed rows, then half a row without its newline.
    let root = tempfile::tempdir().expect("tmp");
    let mut w = SessionWriter::create(root.path(), meta("cut"), cols(), None).expect("create");
    write_rows(&mut w, 50);
    w.flush().expect("flush");
    std::mem::forget(w); // no drop, no flush, no finish: as after SIGKILL
    let samples = root.path().join("cut/samples.csv");
    let mut bytes = std::fs::read(&samples).expect("read");
    bytes.extend_from_slice(b"0.5,50,1.2");
    std::fs::write(&samples, &bytes).expect("write");
    let rec = Recording::open(&root.path().join("cut")).expect("readable");
    assert_eq!(rec.meta.status, SessionStatus::Interrupted);
    assert_eq!(rec.len(), 50);
    assert_eq!(rec.warnings.len(), 1, "{:?}", rec.warnings);
    assert!(rec.warnings[0].contains("line 52"), "{:?}", rec.warnings);
}

fn session_with_samples(root: &Path, id: &str, samples: &str, complete: bool) -> PathBuf {
    let mut w = SessionWriter::create(root, meta(id), vec!["t_s".into()], None).expect("create");
    w.flush().expect("flush");
    if complete {
        w.finish().expect("finish");
    } else {
        drop(w);
    }
    let dir = root.join(id);
    std::fs::write(dir.join("samples.csv"), samples).expect("write samples");
    dir
}

#[test]
fn malformed_samples_name_the_file_line_and_column() {
    let root = tempfile::tempdir().expect("tmp");
    let dir = session_with_samples(
        root.path(),
        "m1",
        "t_s,left_heel_counts\n0,1\n0.01,abc\n",
        true,
    );
    // A damaged row is left out and counted; the warning names file, line and column.
    let rec = Recording::open(&dir).expect("readable around the damage");
    assert_eq!((rec.len(), rec.damaged_rows), (1, 1));
    let msg = rec.warnings.join("\n");
    assert!(
        msg.contains("samples.csv")
            && msg.contains("line 3")
            && msg.contains("column 2 (left_heel_counts)")
            && msg.contains("abc"),
        "{msg}"
    );

    let dir = session_with_samples(root.path(), "m2", "seq,left_heel_counts\n0,1\n", true);
    let msg = Recording::open(&dir).expect_err("no t_s").to_string();
    assert!(msg.contains("line 1") && msg.contains("t_s"), "{msg}");

    let dir = session_with_samples(root.path(), "m3", "t_s,a_counts,a_counts\n", true);
    assert!(Recording::open(&dir)
        .expect_err("dup header")
        .to_string()
        .contains("duplicate"));

    // A complete session cut mid-row is damaged, not interrupted: the cut row is counted.
    let dir = session_with_samples(
        root.path(),
        "m4",
        "t_s,left_heel_counts\n0,1\n0.01,2\n0.02",
        true,
    );
    let rec = Recording::open(&dir).expect("readable up to the cut");
    assert_eq!((rec.len(), rec.damaged_rows), (2, 1));
    let msg = rec.warnings.join("\n");
    assert!(msg.contains("line 4") && msg.contains("cut off"), "{msg}");

    let dir = session_with_samples(root.path(), "m5", "", true);
    assert!(Recording::open(&dir)
        .expect_err("empty")
        .to_string()
        .contains("empty"));

    // Unknown text columns are kept and never rejected.
    let dir = session_with_samples(root.path(), "m6", "t_s,comment\n0,anything goes\n", true);
    assert_eq!(
        Recording::open(&dir)
            .expect("ok")
            .text("comment")
            .expect("kept")[0],
        "anything goes"
    );

    // Broken session.json is an error naming it, and list_sessions reports it without failing.
    std::fs::write(root.path().join("m6/session.json"), "{ not json").expect("write");
    let msg = Recording::open(&root.path().join("m6"))
        .expect_err("bad json")
        .to_string();
    assert!(msg.contains("session.json"), "{msg}");
    let listing = list_sessions(root.path(), None).expect("list");
    assert_eq!(listing.unreadable.len(), 1);
    assert_eq!(
        listing.sessions.len(),
        6,
        "the unreadable one is listed too"
    );
    let m6 = listing
        .sessions
        .iter()
        .find(|s| s.id == "m6")
        .expect("m6 listed");
    assert_eq!(m6.status, "unreadable");
    assert!(m6.error.as_deref().unwrap_or("").contains("session.json"));
}

fn two_leg_recording(root: &Path) -> Recording {
    let mut m = meta("exp");
    m.legs = vec![Leg::Left, Leg::Right];
    let cols = columns::live_both_legs();
    let mut w = SessionWriter::create(root, m, cols.clone(), None).expect("create");
    for k in 0..30 {
        // Every numeric cell holds k * 100 + its column index, except: t_s, a gap in column
        // 5, heel strikes on rows 0, 10, 20 (left), no toe-offs, and a user event on row 7.
        let cells: Vec<Cell<'_>> = cols
            .iter()
            .enumerate()
            .map(|(c, name)| match name.as_str() {
                "t_s" => Cell::Num(k as f64 / 100.0),
                "condition" => Cell::Text("level"),
                "event" if k == 7 => Cell::Text("stumble, left"),
                "event" => Cell::Gap,
                "left_heel_strike" => Cell::Num(if k % 10 == 0 { 1.0 } else { 0.0 }),
                n if n.ends_with("_heel_strike") || n.ends_with("_toe_off") => Cell::Num(0.0),
                _ if c == 5 => Cell::Gap,
                _ => Cell::Num((k * 100 + c) as f64),
            })
            .collect();
        w.append_row(&cells).expect("append");
    }
    w.append_raw_frame(5, DeviceRole::LeftImu, b"abc")
        .expect("frame");
    w.finish().expect("finish");
    Recording::open(&root.join("exp")).expect("open")
}

#[test]
fn mcap_export_reads_back_with_the_mcap_reader() {
    let root = tempfile::tempdir().expect("tmp");
    let rec = two_leg_recording(root.path());
    let mut buf = Cursor::new(Vec::new());
    export_mcap(&rec, &mut buf).expect("mcap");
    let bytes = buf.into_inner();
    let mut per_topic = std::collections::BTreeMap::<String, usize>::new();
    let mut first_left_force = None;
    let mut events = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).expect("stream") {
        let msg = msg.expect("message");
        assert_eq!(msg.channel.message_encoding, "json");
        let schema = msg.channel.schema.as_ref().expect("schema");
        assert_eq!(schema.encoding, "jsonschema");
        if msg.channel.topic == "/left/imu" {
            let schema: serde_json::Value =
                serde_json::from_slice(&schema.data).expect("schema json");
            assert_eq!(schema["properties"]["tibia_angle_deg"]["unit"], "deg");
            assert_eq!(schema["properties"]["tibia_vel_dps"]["unit"], "deg/s");
            assert_eq!(schema["properties"]["acc_z_ms2"]["unit"], "m/s^2");
        }
        if msg.channel.topic == "/events" {
            let v: serde_json::Value = serde_json::from_slice(&msg.data).expect("json");
            events.push((
                v["t_s"].as_f64(),
                v["kind"].clone(),
                v["leg"].clone(),
                v["label"].clone(),
            ));
        }
        *per_topic.entry(msg.channel.topic.clone()).or_default() += 1;
        if msg.channel.topic == "/left/force" && first_left_force.is_none() {
            first_left_force = Some((
                msg.log_time,
                serde_json::from_slice::<serde_json::Value>(&msg.data).expect("json"),
            ));
        }
    }
    let topics: Vec<&str> = per_topic.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        [
            "/events",
            "/frame",
            "/left/estimate",
            "/left/force",
            "/left/imu",
            "/right/estimate",
            "/right/force",
            "/right/imu"
        ]
    );
    assert!(
        per_topic
            .iter()
            .all(|(t, &n)| n == if t == "/events" { 4 } else { 30 }),
        "{per_topic:?}"
    );
    use serde_json::json;
    assert_eq!(
        events,
        [
            (Some(0.0), json!("heel_strike"), json!("left"), json!(null)),
            (
                Some(0.07),
                json!("user"),
                json!(null),
                json!("stumble, left")
            ),
            (Some(0.1), json!("heel_strike"), json!("left"), json!(null)),
            (Some(0.2), json!("heel_strike"), json!("left"), json!(null)),
        ]
    );
    let (log_time, v) = first_left_force.expect("a left force message");
    let heel_col = rec
        .column_names()
        .iter()
        .position(|c| *c == "left_heel_counts")
        .expect("heel col");
    assert_eq!(v["heel_counts"], serde_json::json!(heel_col as f64));
    assert_eq!(v["t_s"], serde_json::json!(0.0));
    assert_eq!(log_time, (rec.meta.started_ms * 1e6) as u64);
    // column 5 was a gap in every row
    let gap_name = rec.column_names()[5].to_string();
    let (topic, field) =
        gaitcast_recording::export::mcap_topic_of(&gap_name).expect("a topic column");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("has summary");
    assert!(summary.channels.values().any(|c| c.topic == topic));
    let mut saw_null = false;
    for msg in mcap::MessageStream::new(&bytes).expect("stream") {
        let msg = msg.expect("message");
        if msg.channel.topic == topic {
            let v: serde_json::Value = serde_json::from_slice(&msg.data).expect("json");
            assert!(v[&field].is_null(), "{v}");
            saw_null = true;
        }
    }
    assert!(saw_null);
}

#[test]
fn csv_and_zip_exports_hold_the_session() {
    let root = tempfile::tempdir().expect("tmp");
    let rec = two_leg_recording(root.path());
    let mut csv_out = Vec::new();
    export_csv(&rec, &mut csv_out).expect("csv");
    assert_eq!(
        csv_out,
        std::fs::read(root.path().join("exp/samples.csv")).expect("read")
    );

    let mut buf = Cursor::new(Vec::new());
    export_zip(&rec, &mut buf).expect("zip");
    let mut zip = zip::ZipArchive::new(Cursor::new(buf.into_inner())).expect("archive");
    let mut names: Vec<String> = (0..zip.len())
        .map(|i| zip.by_index(i).expect("entry").name().to_string())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "exp/exp.mcap",
            "exp/frames.bin",
            "exp/samples.csv",
            "exp/session.json"
        ]
    );
    let mut samples = Vec::new();
    zip.by_name("exp/samples.csv")
        .expect("samples")
        .read_to_end(&mut samples)
        .expect("read");
    assert_eq!(samples, csv_out);
    let mut mcap_bytes = Vec::new();
    zip.by_name("exp/exp.mcap")
        .expect("mcap")
        .read_to_end(&mut mcap_bytes)
        .expect("read");
    assert_eq!(
        mcap::MessageStream::new(&mcap_bytes)
            .expect("stream")
            .count(),
        30 * 7 + 4
    );
}

#[test]
fn trial_conversion_gives_observed_and_controlled_channels() {
    let root = tempfile::tempdir().expect("tmp");
    let mut w = SessionWriter::create(root.path(), meta("tr"), cols(), None).expect("create");
    write_rows(&mut w, 40);
    w.finish().expect("finish");
    let rec = Recording::open(&root.path().join("tr")).expect("open");
    let trial = rec.trial(Leg::Left).expect("trial");
    assert_eq!(trial.sample_rate_hz, 100.0);
    let obs: Vec<&str> = trial.observed.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(obs, ["shank_angle_deg", "shank_sag_gyro_dps"]);
    let ctl: Vec<&str> = trial.controlled.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(ctl, ["heel_counts", "toe_counts"]);
    assert_eq!(trial.heel_index, Some(0));
    assert_eq!(trial.len(), 40);
    assert!(trial.controlled.iter().all(|c| c.values.len() == 40));
    let err = rec.trial(Leg::Right).expect_err("no right leg");
    assert!(err.to_string().contains("right_tibia_vel_dps"), "{err}");
    assert_eq!(rec.legs_present(), vec![Leg::Left]);
}

const MAP: &str = r#"
time_column = "time"
sample_rate_hz = 100.0
[leg]
from_suffix = { "_R" = "right", "_L" = "left" }
[gyro]
x = "gx"
y = "gy"
z = "gz"
[acc]
x = "ax"
y = "ay"
z = "az"
[sagittal]
gyro_axis = "z"
gyro_sign = { right = 1, left = -1 }
acc_long_axis = "x"
acc_ap_axis = "y"
acc_ap_sign = { right = -1, left = 1 }
[forces]
heel = "heel_raw"
toe = "toe_raw"
"#;

fn synthetic_input(dir: &Path, name: &str, rows: usize) -> PathBuf {
    let mut s = String::from("time,gx,gy,gz,ax,ay,az,toe_raw,heel_raw,extra\n");
    for k in 0..rows {
        let t = k as f64 * 0.01;
        s.push_str(&format!(
            "{t},{},{},{},9.8,{},0.1,{},{},x\n",
            0.5,
            -0.2,
            100.0 * (t * 5.0).sin(),
            0.5 * (t * 5.0).cos(),
            k % 50,
            3000 - k % 50
        ));
    }
    let p = dir.join(name);
    std::fs::write(&p, s).expect("write input");
    p
}

#[test]
fn import_with_a_map_makes_one_leg_recording_per_file() {
    let tmp = tempfile::tempdir().expect("tmp");
    let map = ImportMap::from_toml(MAP, Path::new("test.toml")).expect("map");
    let input = synthetic_input(tmp.path(), "subj_3_L.csv", 300);
    let out = tmp.path().join("out");
    let dir = import(&map, &input, &out).expect("import");
    assert_eq!(dir, out.join("subj_3_L"));
    let rec = Recording::open(&dir).expect("open");
    assert_eq!(rec.meta.status, SessionStatus::Complete);
    assert_eq!(rec.meta.legs, vec![Leg::Left]);
    assert_eq!(rec.meta.labels.subject, "subj_3");
    assert_eq!(rec.len(), 300);
    let sag = rec.numeric("left_tibia_vel_dps").expect("sag");
    for (k, v) in sag.iter().enumerate() {
        let gz = 100.0 * (k as f64 * 0.01 * 5.0).sin();
        assert_eq!(*v, -gz, "left leg: sagittal = -gyro_z");
    }
    let names = rec.column_names();
    assert_eq!(
        names,
        [
            "t_s",
            "seq",
            "left_tibia_angle_deg",
            "left_tibia_vel_dps",
            "left_gyro_y_dps",
            "left_gyro_z_dps",
            "left_acc_x_ms2",
            "left_acc_y_ms2",
            "left_acc_z_ms2",
            "left_heel_counts",
            "left_toe_counts"
        ]
    );
    // The file's axes in the sensor frame (x sagittal, y anterior, z proximal): on the left
    // leg the map says sagittal = -gz, anterior = +ay, along the shank = ax.
    let col = |c: &str| rec.numeric(c).expect(c)[3];
    assert_eq!(col("left_gyro_y_dps"), -0.2);
    assert_eq!(col("left_gyro_z_dps"), 0.5);
    assert_eq!(col("left_acc_x_ms2"), -0.1);
    assert_eq!(col("left_acc_y_ms2"), 0.5 * (3.0f64 * 0.01 * 5.0).cos());
    assert_eq!(col("left_acc_z_ms2"), 9.8);
    assert_eq!(
        rec.numeric("left_heel_counts").expect("heel")[7],
        3000.0 - 7.0
    );
    let trial = rec.trial(Leg::Left).expect("trial");
    assert_eq!(
        trial.controlled[trial.heel_index.expect("heel")].name,
        "heel_counts"
    );
    let raw: Vec<&str> = trial.imu_raw.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        raw,
        [
            "gyro_x_dps",
            "gyro_y_dps",
            "gyro_z_dps",
            "acc_x_ms2",
            "acc_y_ms2",
            "acc_z_ms2"
        ]
    );
    assert_eq!(
        trial.imu_raw[0].values, sag,
        "gyro x is the sagittal velocity"
    );
    // Second import of the same file refuses to overwrite.
    assert!(matches!(
        import(&map, &input, &out),
        Err(RecordingError::Exists(_))
    ));
}

#[test]
fn import_errors_are_clear_and_write_nothing() {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("out");
    let map = ImportMap::from_toml(MAP, Path::new("test.toml")).expect("map");

    let wrong = MAP.replace("heel = \"heel_raw\"", "heel = \"fsr_heel\"");
    let wrong_map = ImportMap::from_toml(&wrong, Path::new("w.toml")).expect("parses");
    let input = synthetic_input(tmp.path(), "a_R.csv", 50);
    let msg = import(&wrong_map, &input, &out)
        .expect_err("missing column")
        .to_string();
    assert!(
        msg.contains("a_R.csv") && msg.contains("fsr_heel") && msg.contains("header"),
        "{msg}"
    );
    assert!(!out.join("a_R").exists(), "nothing written on error");

    let typo = MAP.replace("time_column", "time_colum");
    let msg = ImportMap::from_toml(&typo, Path::new("typo.toml"))
        .expect_err("typo")
        .to_string();
    assert!(
        msg.contains("typo.toml") && msg.contains("time_colum"),
        "{msg}"
    );
    let bad_axis = MAP.replace("gyro_axis = \"z\"", "gyro_axis = \"w\"");
    assert!(ImportMap::from_toml(&bad_axis, Path::new("m.toml"))
        .expect_err("axis")
        .to_string()
        .contains("gyro_axis"));
    let bad_sensor = MAP.replace("toe = \"toe_raw\"", "ball = \"toe_raw\"");
    assert!(ImportMap::from_toml(&bad_sensor, Path::new("m.toml"))
        .expect_err("sensor")
        .to_string()
        .contains("ball"));

    let p = tmp.path().join("b_R.csv");
    std::fs::write(
        &p,
        "time,gx,gy,gz,ax,ay,az,toe_raw,heel_raw\n0,1,1,1,9,0,0,1,1\n0.01,1,1,oops,9,0,0,1,1\n",
    )
    .expect("w");
    let msg = import(&map, &p, &out).expect_err("non-numeric").to_string();
    assert!(
        msg.contains("b_R.csv") && msg.contains("line 3") && msg.contains("column 4 (gz)"),
        "{msg}"
    );

    let p = tmp.path().join("c_R.csv");
    std::fs::write(
        &p,
        "time,gx,gy,gz,ax,ay,az,toe_raw,heel_raw\n0,1,1,1,9,0,0,1,1\n0.01,1,1",
    )
    .expect("w");
    let msg = import(&map, &p, &out).expect_err("truncated").to_string();
    assert!(msg.contains("line 3") && msg.contains("truncated"), "{msg}");

    let p = tmp.path().join("no_leg.csv");
    std::fs::write(&p, "time\n0\n").expect("w");
    assert!(import(&map, &p, &out)
        .expect_err("leg")
        .to_string()
        .contains("leg"));

    let p = tmp.path().join("slow_R.csv");
    std::fs::write(&p, "time,gx,gy,gz,ax,ay,az,toe_raw,heel_raw\n0,1,1,1,9,0,0,1,1\n0.02,1,1,1,9,0,0,1,1\n0.04,1,1,1,9,0,0,1,1\n").expect("w");
    assert!(import(&map, &p, &out)
        .expect_err("rate")
        .to_string()
        .contains("sample_rate_hz"));
    assert!(!out.exists() || std::fs::read_dir(&out).expect("dir").count() == 0);
}

/// The shipped map on the real dataset, read from ../shared (fails, naming the folder, when
/// the dataset is absent: CI has it beside the clone).
#[test]
fn import_of_a_real_walking_pipino_file() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let data = repo.join("../shared/datasets/walking-pipino/trials");
    let file = data.join("Marzia__20_R.csv");
    let file = if file.exists() {
        file
    } else {
        data.join("Young__20180518_1_R.csv")
    };
    assert!(
        file.exists(),
        "the walking-pipino dataset is absent: no Marzia__20_R.csv or Young__20180518_1_R.csv in {} \
         (this test needs ../shared beside the repository)",
        data.display()
    );
    let map = ImportMap::from_file(&repo.join("docs/import/walking-pipino.toml"))
        .expect("shipped map parses");
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = import(&map, &file, tmp.path()).expect("import");
    let rec = Recording::open(&dir).expect("open");
    let trial = rec.trial(Leg::Right).expect("trial");
    // The dataset's own sagittal column must equal what the map derives (+gyro_z, right leg).
    let text = std::fs::read_to_string(&file).expect("read");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let sag_col = header
        .iter()
        .position(|h| *h == "shank_sag_gyro_dps")
        .expect("sag column");
    let theirs: Vec<f64> = lines
        .map(|l| {
            l.split(',')
                .nth(sag_col)
                .expect("cell")
                .parse()
                .expect("num")
        })
        .collect();
    assert_eq!(theirs.len(), rec.len());
    let ours = &trial.observed[1].values;
    for (k, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        assert!((a - b).abs() < 1e-9, "row {k}: {a} vs {b}");
    }
    // The estimated angle swings through a walking range (tens of degrees), and turns the
    // same way as the gyro.
    let angle = &trial.observed[0].values;
    let (lo, hi) = angle
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    assert!(hi - lo > 30.0 && hi - lo < 150.0, "angle range {lo}..{hi}");
    let corr: f64 = (1..angle.len())
        .map(|k| (angle[k] - angle[k - 1]) * ours[k])
        .sum();
    assert!(corr > 0.0);
    assert_eq!(trial.controlled.len(), 2);
}

/// A slice of one walking-pipino walk (both legs: mirrored mounts) through the shipped map
/// and the real importer: the training trials carry the six raw IMU axes in the sensor frame
/// of the lab IMUs, so the accelerometer channels are offered to the cross-validation and
/// are in the default configuration. Needs ../shared (fails loudly without it).
#[test]
fn imported_walking_pipino_trials_offer_the_accelerometer_channels() {
    use gaitcast_method::orientation::{detect_shank_axes, ShankAxes, ACC_CHANNELS};
    use gaitcast_method::select::{default_grid, usable_grid, Setting};
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let data = repo.join("../shared/datasets/walking-pipino/trials");
    let map = ImportMap::from_file(&repo.join("docs/import/walking-pipino.toml"))
        .expect("shipped map parses");
    let tmp = tempfile::tempdir().expect("tmp");
    let out = tmp.path().join("out");
    let mut trials = Vec::new();
    for leg in ["L", "R"] {
        let name = format!("Young__20180518_1_{leg}.csv");
        let text = std::fs::read_to_string(data.join(&name)).unwrap_or_else(|e| {
            panic!(
                "the walking-pipino dataset is absent ({e}): no {name} in {} (this test \
                 needs ../shared beside the repository)",
                data.display()
            )
        });
        // The first 10 s (header + 1000 rows): several steps, a small file.
        let slice: String = text.lines().take(1001).map(|l| format!("{l}\n")).collect();
        let input = tmp.path().join(&name);
        std::fs::write(&input, slice).expect("write slice");
        let dir = import(&map, &input, &out).expect("import");
        trials.extend(
            Recording::open(&dir)
                .expect("open")
                .trials()
                .expect("trials"),
        );
    }
    assert_eq!(trials.len(), 2);
    for t in &trials {
        let raw: Vec<&str> = t.imu_raw.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            raw,
            [
                "gyro_x_dps",
                "gyro_y_dps",
                "gyro_z_dps",
                "acc_x_ms2",
                "acc_y_ms2",
                "acc_z_ms2"
            ],
            "{}",
            t.name
        );
        // The lab IMUs' axes: long = +z, posterior = -y (the live path's fixed frame).
        let axes = detect_shank_axes(t).expect("shank axes from the imported data");
        assert_eq!(
            axes,
            ShankAxes {
                long_axis: 2,
                long_sign: 1.0,
                ap_axis: 1,
                ap_sign: -1.0
            },
            "{}",
            t.name
        );
    }
    let cfg = gaitcast_method::TrainConfig::default_for(&trials);
    assert_eq!(cfg.extra_observed, ACC_CHANNELS, "default channels");
    let grid = usable_grid(&trials, &default_grid());
    let acc: Vec<Setting> = grid
        .iter()
        .flatten()
        .copied()
        .filter(|s| matches!(s, Setting::ObserveAcc(_)))
        .collect();
    assert_eq!(
        acc,
        [Setting::ObserveAcc(false), Setting::ObserveAcc(true)],
        "cross-validation candidates"
    );
}

#[test]
fn trial_estimates_the_angle_when_the_recording_has_none() {
    // A left leg with gyro and accelerometer but no angle column: the trial must carry an
    // estimated angle that follows the swing (its derivative agrees with the gyro).
    let root = tempfile::tempdir().expect("tmp");
    let cols: Vec<String> = [
        "t_s",
        "left_tibia_vel_dps",
        "left_acc_z_ms2",
        "left_acc_y_ms2",
        "left_heel_counts",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut w = SessionWriter::create(root.path(), meta("noangle"), cols, None).expect("create");
    for k in 0..2000 {
        let t = k as f64 / 100.0;
        let wr = std::f64::consts::TAU * 0.9;
        let th = 30f64 * (wr * t).sin();
        let gyro = 30.0 * wr * (wr * t).cos();
        // mirrored mount: antero-posterior axis reads the other way
        let (long, ap) = (9.81 * th.to_radians().cos(), -9.81 * th.to_radians().sin());
        w.append_values(&[Some(t), Some(gyro), Some(long), Some(ap), Some(0.0)])
            .expect("append");
    }
    w.finish().expect("finish");
    let rec = Recording::open(&root.path().join("noangle")).expect("open");
    let trial = rec.trial(Leg::Left).expect("trial");
    assert_eq!(trial.observed[0].name, "shank_angle_deg");
    let angle = &trial.observed[0].values;
    let truth: Vec<f64> = (0..2000)
        .map(|k| 30f64 * (std::f64::consts::TAU * 0.9 * k as f64 / 100.0).sin())
        .collect();
    let max_err = angle[500..]
        .iter()
        .zip(&truth[500..])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(max_err < 3.0, "estimated angle off by {max_err} deg");
}

/// The bundled format 1 session (written before the channel vocabulary) reads under the
/// vocabulary names, without the duplicate gyro x, and exports with them.
#[test]
fn format1_sample_reads_under_the_vocabulary_names() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recordings/sample");
    let rec = Recording::open(&dir).expect("the bundled recordings/sample");
    assert_eq!(rec.meta.format_version, 1);
    let raw = std::fs::read_to_string(dir.join("samples.csv")).expect("samples");
    let header: Vec<&str> = raw.lines().next().expect("header").split(',').collect();
    assert!(header.contains(&"left_shank_sag_gyro_dps") && header.contains(&"left_gyro_x_dps"));
    let sag_col = header
        .iter()
        .position(|h| *h == "right_shank_sag_gyro_dps")
        .expect("format 1 column");
    let first: f64 = raw
        .lines()
        .nth(1)
        .expect("row")
        .split(',')
        .nth(sag_col)
        .expect("cell")
        .parse()
        .expect("num");
    for leg in ["left", "right"] {
        assert!(
            rec.numeric(&format!("{leg}_tibia_angle_deg")).is_some(),
            "{leg}"
        );
        assert!(
            rec.numeric(&format!("{leg}_tibia_vel_dps")).is_some(),
            "{leg}"
        );
        assert!(
            rec.numeric(&format!("{leg}_gyro_x_dps")).is_none(),
            "duplicate kept"
        );
        assert!(
            rec.numeric(&format!("{leg}_shank_angle_deg")).is_none(),
            "old name kept"
        );
        assert!(rec.numeric(&format!("{leg}_gyro_y_dps")).is_some(), "{leg}");
    }
    assert_eq!(rec.numeric("right_tibia_vel_dps").expect("vel")[0], first);
    assert_eq!(rec.trials().expect("trials").len(), 2);
    let mut buf = Cursor::new(Vec::new());
    export_mcap(&rec, &mut buf).expect("mcap");
    let bytes = buf.into_inner();
    let mut imu = 0;
    for msg in mcap::MessageStream::new(&bytes).expect("stream") {
        let msg = msg.expect("message");
        if msg.channel.topic == "/right/imu" {
            let v: serde_json::Value = serde_json::from_slice(&msg.data).expect("json");
            assert!(
                v.get("tibia_vel_dps").is_some() && v.get("gyro_x_dps").is_none(),
                "{v}"
            );
            imu += 1;
        }
    }
    assert_eq!(imu, rec.len());
}

/// `session.mcap` written while recording holds every flushed row even when the writer never
/// finishes (a crash): the data section is read without a summary.
#[test]
fn live_mcap_keeps_every_flushed_row_without_finish() {
    let root = tempfile::tempdir().expect("tmp");
    let mut w = SessionWriter::create(root.path(), meta("crash"), cols(), None).expect("create");
    w.write_mcap_too().expect("mcap");
    write_rows(&mut w, 120);
    w.flush().expect("flush");
    // A crash: no finish, no drop.
    std::mem::forget(w);
    let bytes = std::fs::read(root.path().join("crash/session.mcap")).expect("mcap file");
    assert!(
        mcap::Summary::read(&bytes).ok().flatten().is_none(),
        "no summary yet"
    );
    let mut force_rows = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).expect("stream") {
        let Ok(msg) = msg else { break };
        if msg.channel.topic == "/left/force" {
            let v: serde_json::Value = serde_json::from_slice(&msg.data).expect("json");
            force_rows.push(v["toe_counts"].as_f64());
        }
    }
    assert_eq!(force_rows.len(), 120);
    for (k, v) in force_rows.iter().enumerate() {
        assert_eq!(*v, Some(row_values(k).4), "row {k}");
    }
    // The CSV copy has the same rows.
    let rec = Recording::open(&root.path().join("crash")).expect("open");
    assert_eq!(rec.meta.status, SessionStatus::Interrupted);
    assert_eq!(rec.len(), 120);
}
