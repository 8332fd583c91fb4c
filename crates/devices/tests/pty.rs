//! Device tests over real pty pairs (serialport::TTYPort::pair): the reader cannot tell them
//! from hardware.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples unwrap"
)]

use std::io::Write;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::sync_channel;
use std::sync::Arc;
use std::time::{Duration, Instant};

use gaitcast_devices::acquisition::{spawn_devices, AcquisitionConfig, DeviceSource};
use gaitcast_devices::config::{DeviceConfig, DevicesConfig, WireFormat};
use gaitcast_devices::emulator::pty::start_pty;
use gaitcast_devices::emulator::{EmulatorControl, EmulatorState};
use gaitcast_devices::protocol::{encode_frame, DeviceKind, Frame, Payload, ShoeRaw};
use gaitcast_devices::reader::{spawn_reader, HostClock, ReaderSetup};
use gaitcast_wire::{DeviceHealth, DeviceRole, EmulatorFaults, EmulatorRequest, LinkState};
use serialport::{SerialPort, TTYPort};

/// The pty tests each run four devices in real time; on a 2-core machine they disturb each
/// other's timing when run in parallel, so they take turns.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

fn wait_for(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    cond()
}

fn health_of(h: &[DeviceHealth], role: DeviceRole) -> DeviceHealth {
    h.iter()
        .find(|d| d.role == role)
        .cloned()
        .expect("role present")
}

/// CPU seconds used by this process so far (utime + stime from /proc/self/stat).
fn process_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0) // USER_HZ is 100 on Linux
}

#[test]
fn emulated_pty_devices_stream_frames_with_health() {
    let _turn = serial();
    let dir = tempfile::tempdir().expect("tempdir");
    let mut acquisition = spawn_devices(AcquisitionConfig::new(DeviceSource::EmulatedPty {
        dir: dir.path().to_path_buf(),
        state: EmulatorState::default(),
        seed: 1,
    }))
    .expect("acquisition");
    let frames = acquisition.take_frames().expect("frames");
    let start = Instant::now();
    let mut got = Vec::new();
    while start.elapsed() < Duration::from_millis(2500) {
        if let Ok(f) = frames.recv_timeout(Duration::from_millis(100)) {
            got.push(f);
        }
    }
    assert!(got.len() > 200, "frames at ~100 Hz: {}", got.len());
    for w in got.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "no frame numbers skipped");
        assert!((w[1].t_host_ms - w[0].t_host_ms - 10.0).abs() < 1e-6);
    }
    let late = &got[got.len() / 2..];
    let complete = late.iter().filter(|f| f.present() == 4).count();
    assert!(
        complete as f64 > 0.85 * late.len() as f64,
        "{complete} of {} frames complete",
        late.len()
    );
    let health = acquisition.health();
    for h in &health {
        assert_eq!(h.state, LinkState::Streaming, "{h:?}");
        assert!(
            h.firmware
                .as_deref()
                .is_some_and(|f| f.starts_with("gaitcast-emu")),
            "{h:?}"
        );
        assert!((80.0..=120.0).contains(&h.rate_hz), "{h:?}");
        assert_eq!(h.crc_errors, 0);
        assert!(
            h.port.ends_with(h.role.as_str()),
            "configured path, not /dev/pts: {}",
            h.port
        );
    }
    // devices file of the emulated ports round-trips
    let cfg = acquisition.emulator_devices().expect("pty devices");
    let text = cfg.to_toml().expect("toml");
    assert_eq!(DevicesConfig::parse(&text, "emulated").expect("parse"), cfg);
}

#[test]
fn garbage_and_dropouts_resync_and_are_counted_then_unplug_and_replug() {
    let _turn = serial();
    let dir = tempfile::tempdir().expect("tempdir");
    let mut acquisition = spawn_devices(AcquisitionConfig::new(DeviceSource::EmulatedPty {
        dir: dir.path().to_path_buf(),
        state: EmulatorState::default(),
        seed: 2,
    }))
    .expect("acquisition");
    let frames = acquisition.take_frames().expect("frames");
    let drain = std::thread::Builder::new()
        .name("test-drain".into())
        .spawn(move || while frames.recv_timeout(Duration::from_secs(3)).is_ok() {})
        .expect("spawn drain");
    let ctl = acquisition.emulator().expect("control");
    assert!(wait_for(Duration::from_secs(2), || health_of(
        &acquisition.health(),
        DeviceRole::LeftShoe
    )
    .state
        == LinkState::Streaming));
    ctl.apply(&EmulatorRequest {
        faults: Some(EmulatorFaults {
            garbage: true,
            dropout: true,
            ..Default::default()
        }),
        device: Some(DeviceRole::LeftShoe),
        ..Default::default()
    })
    .expect("faults");
    std::thread::sleep(Duration::from_millis(1500));
    let h = health_of(&acquisition.health(), DeviceRole::LeftShoe);
    assert!(
        h.crc_errors + h.framing_errors > 0,
        "garbage counted: {h:?}"
    );
    assert!(h.seq_gaps > 20, "dropouts counted as sequence gaps: {h:?}");
    assert!(h.rate_hz > 40.0, "still decoding between the faults: {h:?}");
    let other = health_of(&acquisition.health(), DeviceRole::RightShoe);
    assert_eq!(
        (other.crc_errors, other.framing_errors),
        (0, 0),
        "other devices unaffected"
    );

    // Unplug: the pty closes, the reader sees it and backs off without spinning.
    ctl.apply(&EmulatorRequest {
        faults: Some(EmulatorFaults {
            unplug: true,
            ..Default::default()
        }),
        device: Some(DeviceRole::LeftShoe),
        ..Default::default()
    })
    .expect("unplug");
    assert!(
        wait_for(Duration::from_secs(2), || health_of(
            &acquisition.health(),
            DeviceRole::LeftShoe
        )
        .state
            == LinkState::Disconnected),
        "{:?}",
        health_of(&acquisition.health(), DeviceRole::LeftShoe)
    );
    let cpu0 = process_cpu_secs();
    std::thread::sleep(Duration::from_millis(1500));
    if let (Some(a), Some(b)) = (cpu0, process_cpu_secs()) {
        // four readers, the emulator and the assembler together, at 100 Hz
        assert!(
            b - a < 0.6,
            "no busy loop while unplugged: {} CPU s in 1.5 s",
            b - a
        );
    }
    assert_ne!(
        health_of(&acquisition.health(), DeviceRole::LeftShoe).state,
        LinkState::Streaming
    );
    assert_eq!(
        health_of(&acquisition.health(), DeviceRole::RightShoe).state,
        LinkState::Streaming,
        "one unplugged device never stops the others"
    );

    // Replug: a new pty behind the same configured path; the reader reconnects.
    let frames_before = health_of(&acquisition.health(), DeviceRole::LeftShoe).frames;
    ctl.apply(&EmulatorRequest {
        faults: Some(EmulatorFaults::default()),
        device: Some(DeviceRole::LeftShoe),
        ..Default::default()
    })
    .expect("replug");
    assert!(
        wait_for(Duration::from_secs(5), || {
            let h = health_of(&acquisition.health(), DeviceRole::LeftShoe);
            h.state == LinkState::Streaming && h.frames > frames_before + 50
        }),
        "{:?}",
        health_of(&acquisition.health(), DeviceRole::LeftShoe)
    );
    acquisition.stop();
    drain.join().expect("drain thread");
}

#[test]
fn watchdog_reports_stalled_after_500_ms_of_silence() {
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    let path = slave.name().expect("slave name");
    let (tx, rx) = sync_channel(256);
    let stop = Arc::new(AtomicBool::new(false));
    let cfg = DeviceConfig {
        role: DeviceRole::RightShoe,
        port: path,
        baud: 115_200,
        format: WireFormat::Binary,
        text: None,
    };
    let (health, handle) = spawn_reader(ReaderSetup::serial(
        &cfg,
        tx,
        None,
        HostClock::new(),
        stop.clone(),
    ))
    .expect("reader");
    std::thread::sleep(Duration::from_millis(300)); // let the reader open the port
    for seq in 0..30u16 {
        let f = Frame {
            kind: DeviceKind::Shoe,
            device_id: 1,
            seq,
            device_ms: 1000 + u32::from(seq) * 10,
            payload: Payload::Shoe(ShoeRaw {
                counts: [1, 2, 3, 4],
            }),
        };
        master.write_all(&encode_frame(&f)).expect("write");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        wait_for(Duration::from_secs(1), || health.snapshot().state
            == LinkState::Streaming),
        "{:?}",
        health.snapshot()
    );
    let silent_from = Instant::now();
    assert!(
        wait_for(Duration::from_secs(2), || health.snapshot().state
            == LinkState::Stalled),
        "{:?}",
        health.snapshot()
    );
    let after = silent_from.elapsed();
    assert!(
        after >= Duration::from_millis(400),
        "not before the watchdog time: {after:?}"
    );
    assert!(rx.try_iter().count() >= 25, "samples were forwarded");
    let h = health.snapshot();
    assert!(h.last_seen_ms_ago.is_some_and(|ms| ms >= 500.0));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    handle.join().expect("reader thread");
    drop(slave);
}

#[test]
fn a_dead_device_does_not_stop_a_live_one() {
    let _turn = serial();
    let dir = tempfile::tempdir().expect("tempdir");
    let emu = start_pty(
        dir.path(),
        &[DeviceRole::LeftImu],
        EmulatorControl::new(EmulatorState::default()),
        3,
    )
    .expect("emulator");
    let live = emu
        .port_path(DeviceRole::LeftImu)
        .expect("path")
        .display()
        .to_string();
    let cfg = DevicesConfig {
        device: vec![
            DeviceConfig {
                role: DeviceRole::LeftImu,
                port: live,
                baud: 115_200,
                format: WireFormat::Binary,
                text: None,
            },
            DeviceConfig {
                role: DeviceRole::RightImu,
                port: dir.path().join("nothing-here").display().to_string(),
                baud: 115_200,
                format: WireFormat::Binary,
                text: None,
            },
        ],
    };
    let mut acquisition =
        spawn_devices(AcquisitionConfig::new(DeviceSource::Devices(cfg))).expect("acquisition");
    let frames = acquisition.take_frames().expect("frames");
    let mut with_left = 0;
    let mut with_right = 0;
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(1500) {
        if let Ok(f) = frames.recv_timeout(Duration::from_millis(100)) {
            with_left += usize::from(f.left_imu.is_some());
            with_right += usize::from(f.right_imu.is_some());
        }
    }
    assert!(with_left > 80, "{with_left}");
    assert_eq!(with_right, 0, "the missing device is a gap, never invented");
    let dead = health_of(&acquisition.health(), DeviceRole::RightImu);
    assert_eq!(dead.state, LinkState::Disconnected);
    assert!(
        dead.last_error
            .as_deref()
            .is_some_and(|e| e.contains("nothing-here")),
        "{dead:?}"
    );
    acquisition.stop();
    drop(emu);
}

#[test]
fn in_process_emulator_feeds_the_hub_on_host_time() {
    let _turn = serial();
    let mut config = AcquisitionConfig::new(DeviceSource::emulated_in_process(4));
    config.raw_capacity = Some(8192);
    let mut acquisition = spawn_devices(config).expect("acquisition");
    let frames = acquisition.take_frames().expect("frames");
    let raw = acquisition.take_raw_frames().expect("raw frames");
    let start = Instant::now();
    let mut got = Vec::new();
    while start.elapsed() < Duration::from_millis(2500) {
        if let Ok(f) = frames.recv_timeout(Duration::from_millis(100)) {
            got.push(f);
        }
    }
    assert!(got.len() > 200, "{} frames", got.len());
    // After the first second (clock sync settling on a loaded machine), frames are complete.
    let late = &got[got.len() / 2..];
    let complete = late.iter().filter(|f| f.present() == 4).count();
    assert!(
        complete as f64 > 0.85 * late.len() as f64,
        "{complete} of {} complete",
        late.len()
    );
    let now = acquisition.now_ms();
    let last = got.last().map_or(0.0, |f| f.t_host_ms);
    assert!(
        (now - last).abs() < 200.0,
        "frames are on host time: last {last}, now {now}"
    );
    for h in acquisition.health() {
        assert_eq!(h.state, LinkState::Streaming, "{h:?}");
        assert!(h.clock_offset_ms.is_some(), "{h:?}");
    }
    // Raw frames (for frames.bin) are the wire bytes without the delimiter and decode again.
    let raws: Vec<_> = raw.try_iter().collect();
    assert!(raws.len() > 4 * 200, "{} raw frames", raws.len());
    let mut body = Vec::new();
    for r in &raws {
        assert!(!r.bytes.contains(&0));
        assert!(gaitcast_devices::protocol::cobs_decode(&r.bytes, &mut body).is_some());
        let f = gaitcast_devices::protocol::parse_body(&body, 0).expect("raw frame parses");
        assert_eq!(f.kind, DeviceKind::of_role(r.role));
    }
}

#[test]
fn text_line_device_over_a_pty_decodes_and_counts_bad_lines() {
    let _turn = serial();
    use gaitcast_devices::text::TextFormat;
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    let path = slave.name().expect("slave name");
    let (tx, rx) = sync_channel(256);
    let stop = Arc::new(AtomicBool::new(false));
    let cfg = DeviceConfig {
        role: DeviceRole::LeftShoe,
        port: path,
        baud: 115_200,
        format: WireFormat::Text,
        text: Some(TextFormat::default()),
    };
    let (health, handle) = spawn_reader(ReaderSetup::serial(
        &cfg,
        tx,
        None,
        HostClock::new(),
        stop.clone(),
    ))
    .expect("reader");
    std::thread::sleep(Duration::from_millis(300));
    master
        .write_all(b"millis,seq,heel,toe,met_inner,met_outer\r\n")
        .expect("header");
    for k in 0..40u32 {
        let line = if k == 10 {
            "garbage line\r\n".to_string()
        } else if k == 20 {
            format!("{},{k},1,2,3\r\n", k * 10)
        } else {
            format!("{},{k},{},2,3,4\r\n", k * 10, 100 + k)
        };
        master.write_all(line.as_bytes()).expect("line");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        wait_for(Duration::from_secs(1), || health.snapshot().frames >= 38),
        "{:?}",
        health.snapshot()
    );
    let h = health.snapshot();
    assert_eq!(h.framing_errors, 2, "two bad lines counted: {h:?}");
    assert_eq!(h.crc_errors, 0, "text lines carry no CRC: {h:?}");
    assert_eq!(
        h.seq_gaps, 2,
        "the two bad lines are missing samples: {h:?}"
    );
    let heel: Vec<f64> = rx
        .try_iter()
        .filter_map(|s| match s.data {
            gaitcast_devices::SampleData::Shoe(x) => Some(x.counts[0]),
            _ => None,
        })
        .collect();
    assert_eq!(heel.len(), 38);
    assert_eq!(heel[0], 100.0);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    handle.join().expect("reader thread");
    drop(slave);
}
