//! `gaitcast simulate`: emulated devices on pty pairs (docs/emulator.md), or with `--record`
//! an emulated recording written straight to a session folder, faster than real time.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use gaitcast_devices::emulator::pty::start_pty;
use gaitcast_devices::emulator::{
    EmulatorControl, EmulatorState, FrameGenerator, GaitCondition, IMU_FIRMWARE, SHOE_FIRMWARE,
};
use gaitcast_devices::{
    frontal_tilt_deg, fused_sagittal_angle_deg, sagittal_gyro_dps, AssembledFrame,
};
use gaitcast_recording::meta::write_meta_atomic;
use gaitcast_recording::{Cell, DeviceInfo, SessionMeta, SessionWriter};
use gaitcast_wire::{DeviceRole, EmulatorFaults, EmulatorRequest, Leg, SessionLabels};

/// Start time written into simulated recordings (ms since the Unix epoch), fixed so that the
/// same seed gives a byte-identical session folder.
pub const SIM_EPOCH_MS: f64 = 1_765_000_000_000.0;

#[derive(clap::Args)]
pub struct Args {
    /// Write a recording to this session folder (its name is the session id) instead of
    /// running pty devices.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// level | incline | stairs
    #[arg(long, default_value = "level")]
    pub condition: String,
    /// Treadmill speed (mph, 1.8-3.0; default 3.0).
    #[arg(long)]
    pub speed_mph: Option<f64>,
    /// Treadmill grade (%, -3..6; default 0 level, 6 incline).
    #[arg(long)]
    pub grade_pct: Option<f64>,
    /// Length of the recording (minutes).
    #[arg(long, default_value_t = 5.0)]
    pub minutes: f64,
    /// Instead of one condition: segments `name[@speed_mph][/grade_pct]:minutes`, comma
    /// separated, e.g. `level@3.0:2,incline@3.0/6:2,stairs:1`.
    #[arg(long)]
    pub schedule: Option<String>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Subject label of the recording.
    #[arg(long, default_value = "emulated")]
    pub subject: String,
    /// Pty mode: folder for the device symlinks and devices.toml.
    #[arg(long, default_value = "/tmp/gaitcast-sim")]
    pub dir: PathBuf,
    /// Pty mode: stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Pty mode: faults to switch on, comma separated (garbage, dropout, unplug, slip,
    /// preload, foot_off_ground).
    #[arg(long)]
    pub faults: Option<String>,
    /// Pty mode: the device the faults apply to (default all).
    #[arg(long)]
    pub fault_device: Option<String>,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            record: None,
            condition: "level".into(),
            speed_mph: None,
            grade_pct: None,
            minutes: 5.0,
            schedule: None,
            seed: 1,
            subject: "emulated".into(),
            dir: PathBuf::from("/tmp/gaitcast-sim"),
            seconds: None,
            faults: None,
            fault_device: None,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match &args.record {
        Some(dir) => {
            let segments = segments(&args)?;
            let meta = record(dir, &segments, args.seed, &args.subject)?;
            println!(
                "wrote {} ({} frames, {:.1} min)",
                dir.display(),
                frames_of(&segments),
                minutes_of(&segments)
            );
            println!("{}", serde_json::to_string(&meta.labels)?);
            Ok(())
        }
        None => run_ptys(&args),
    }
}

/// One stretch of walking in a schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub condition: GaitCondition,
    pub minutes: f64,
}

fn minutes_of(s: &[Segment]) -> f64 {
    s.iter().map(|x| x.minutes).sum()
}

fn frames_of(s: &[Segment]) -> u64 {
    s.iter().map(|x| (x.minutes * 6000.0).round() as u64).sum()
}

fn segments(args: &Args) -> anyhow::Result<Vec<Segment>> {
    match &args.schedule {
        None => {
            let condition =
                GaitCondition::from_parts(&args.condition, args.speed_mph, args.grade_pct)?;
            if !(args.minutes > 0.0 && args.minutes <= 600.0) {
                bail!("--minutes {} must be in (0, 600]", args.minutes);
            }
            Ok(vec![Segment {
                condition,
                minutes: args.minutes,
            }])
        }
        Some(s) => parse_schedule(s),
    }
}

/// Parse `name[@speed][/grade]:minutes,...`.
pub fn parse_schedule(text: &str) -> anyhow::Result<Vec<Segment>> {
    let mut out = Vec::new();
    for (i, part) in text.split(',').map(str::trim).enumerate() {
        let at = || format!("--schedule segment {} ({part:?})", i + 1);
        let (cond, minutes) = part
            .rsplit_once(':')
            .with_context(|| format!("{}: expected name:minutes", at()))?;
        let minutes: f64 = minutes
            .trim()
            .parse()
            .with_context(|| format!("{}: minutes is not a number", at()))?;
        if !(minutes > 0.0 && minutes <= 600.0) {
            bail!("{}: minutes must be in (0, 600]", at());
        }
        let (rest, grade) = match cond.split_once('/') {
            Some((r, g)) => (
                r,
                Some(
                    g.trim()
                        .parse::<f64>()
                        .with_context(|| format!("{}: grade is not a number", at()))?,
                ),
            ),
            None => (cond, None),
        };
        let (name, speed) = match rest.split_once('@') {
            Some((n, v)) => (
                n,
                Some(
                    v.trim()
                        .parse::<f64>()
                        .with_context(|| format!("{}: speed is not a number", at()))?,
                ),
            ),
            None => (rest, None),
        };
        let condition = GaitCondition::from_parts(name, speed, grade).with_context(at)?;
        out.push(Segment { condition, minutes });
    }
    if out.is_empty() {
        bail!("--schedule is empty");
    }
    Ok(out)
}

fn columns() -> Vec<String> {
    let mut c = vec!["t_s".to_string(), "seq".to_string()];
    for leg in Leg::BOTH {
        c.extend(gaitcast_recording::columns::measured(leg));
    }
    c.push("condition".to_string());
    c
}

/// One leg's measured cells, in the order of `gaitcast_recording::columns::measured`.
fn leg_cells(f: &AssembledFrame, leg: Leg, out: &mut Vec<Cell<'static>>) {
    use gaitcast_wire::channels::{leg_channels, Group, Quantity};
    let imu = f.imu(leg);
    let shoe = f.shoe(leg);
    let num = |v: Option<f64>| v.map_or(Cell::Gap, Cell::Num);
    for c in leg_channels() {
        let v = match c.quantity {
            Quantity::TibiaAngle => imu.map(fused_sagittal_angle_deg),
            Quantity::TibiaVel => imu.map(sagittal_gyro_dps),
            Quantity::TiltFrontal => imu.map(frontal_tilt_deg),
            Quantity::GyroY => imu.map(|s| s.gyro_dps[1]),
            Quantity::GyroZ => imu.map(|s| s.gyro_dps[2]),
            Quantity::AccX => imu.map(|s| s.acc_ms2[0]),
            Quantity::AccY => imu.map(|s| s.acc_ms2[1]),
            Quantity::AccZ => imu.map(|s| s.acc_ms2[2]),
            Quantity::Force(k) => shoe.map(|s| s.counts[k]),
            _ if c.group == Group::Imu => None,
            _ => continue,
        };
        out.push(num(v));
    }
}

/// Write an emulated recording to the session folder `dir` (its name is the id).
pub fn record(
    dir: &Path,
    segments: &[Segment],
    seed: u64,
    subject: &str,
) -> anyhow::Result<SessionMeta> {
    let id = dir.file_name().and_then(|n| n.to_str()).with_context(|| {
        format!(
            "--record {}: the folder needs a name (the session id)",
            dir.display()
        )
    })?;
    let root = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let first = segments.first().context("no segments")?;
    let mut meta = SessionMeta::new(
        id,
        gaitcast_wire::FRAME_RATE_HZ,
        Leg::BOTH.to_vec(),
        "simulate",
    );
    meta.started_ms = SIM_EPOCH_MS;
    let single = segments.len() == 1;
    meta.labels = SessionLabels {
        subject: subject.to_string(),
        condition: if single {
            first.condition.name().to_string()
        } else {
            "mixed".to_string()
        },
        speed_mph: (single && first.condition.name() != "stairs")
            .then_some(first.condition.speed_mph),
        grade_pct: (single && first.condition.name() != "stairs")
            .then_some(first.condition.grade_pct),
        notes: format!(
            "gaitcast simulate, seed {seed}, schedule {}",
            describe_schedule(segments)
        ),
    };
    meta.devices = DeviceRole::ALL
        .iter()
        .map(|&role| DeviceInfo {
            role,
            port: format!("emulator:{}", role.as_str()),
            firmware: Some(match role {
                DeviceRole::LeftImu | DeviceRole::RightImu => IMU_FIRMWARE.to_string(),
                _ => SHOE_FIRMWARE.to_string(),
            }),
        })
        .collect();
    meta.calibration =
        serde_json::json!({"tare_counts": {"left": [0, 0, 0, 0], "right": [0, 0, 0, 0]}});
    let mut writer = SessionWriter::create(root, meta, columns(), None)
        .with_context(|| format!("cannot create recording {}", dir.display()))?;
    let mut gen = FrameGenerator::new(first.condition, seed);
    let mut row: Vec<Cell<'static>> = Vec::with_capacity(40);
    for seg in segments {
        gen.synth_mut().set_condition(seg.condition);
        let n = (seg.minutes * 6000.0).round() as u64;
        let label = seg.condition.name();
        for _ in 0..n {
            let Some(f) = gen.next() else { break };
            row.clear();
            row.push(Cell::Num(f.t_host_ms / 1000.0));
            row.push(Cell::Num(f.seq as f64));
            for leg in Leg::BOTH {
                leg_cells(&f, leg, &mut row);
            }
            let mut cells: Vec<Cell<'_>> = row.clone();
            cells.push(Cell::Text(label));
            writer.append_row(&cells)?;
            writer.flush_if_due()?;
        }
    }
    let mut meta = writer.finish()?;
    // A deterministic stop time: start + recorded duration.
    meta.stopped_ms = Some(SIM_EPOCH_MS + minutes_of(segments) * 60_000.0);
    write_meta_atomic(dir, &meta)?;
    Ok(meta)
}

fn describe_schedule(segments: &[Segment]) -> String {
    segments
        .iter()
        .map(|s| match s.condition.name() {
            "stairs" => format!("stairs:{}", s.minutes),
            n => format!(
                "{n}@{}/{}:{}",
                s.condition.speed_mph, s.condition.grade_pct, s.minutes
            ),
        })
        .collect::<Vec<_>>()
        .join(",")
}

fn parse_faults(list: &str) -> anyhow::Result<EmulatorFaults> {
    let mut f = EmulatorFaults::default();
    for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match name {
            "garbage" => f.garbage = true,
            "dropout" => f.dropout = true,
            "unplug" => f.unplug = true,
            "slip" => f.slip = true,
            "preload" => f.preload = true,
            "foot_off_ground" => f.foot_off_ground = true,
            other => bail!("unknown fault {other:?} (garbage, dropout, unplug, slip, preload, foot_off_ground)"),
        }
    }
    Ok(f)
}

fn parse_role(name: &str) -> anyhow::Result<DeviceRole> {
    DeviceRole::ALL
        .into_iter()
        .find(|r| r.as_str() == name)
        .with_context(|| {
            format!("unknown device {name:?} (left_imu, right_imu, left_shoe, right_shoe)")
        })
}

fn run_ptys(args: &Args) -> anyhow::Result<()> {
    let condition = GaitCondition::from_parts(&args.condition, args.speed_mph, args.grade_pct)?;
    let control = EmulatorControl::new(EmulatorState {
        condition,
        ..Default::default()
    });
    if let Some(list) = &args.faults {
        let device = args.fault_device.as_deref().map(parse_role).transpose()?;
        control.apply(&EmulatorRequest {
            faults: Some(parse_faults(list)?),
            device,
            ..Default::default()
        })?;
    }
    let emu = start_pty(&args.dir, &DeviceRole::ALL, control, args.seed)?;
    let cfg = emu.devices_config().context("pty emulator has no ports")?;
    let devices_file = args.dir.join("devices.toml");
    std::fs::write(&devices_file, cfg.to_toml()?)
        .with_context(|| format!("cannot write {}", devices_file.display()))?;
    for d in &cfg.device {
        let target = std::fs::read_link(&d.port)
            .map(|t| t.display().to_string())
            .unwrap_or_else(|_| "unplugged".into());
        println!("{:<10} {} -> {target}", d.role.as_str(), d.port);
    }
    println!("devices file: {}", devices_file.display());
    println!(
        "serve with:   gaitcast serve --devices {}",
        devices_file.display()
    );
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        match args.seconds {
            Some(s) if s.is_finite() && s >= 0.0 => {
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_secs_f64(s)) => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
            }
            _ => {
                if let Err(e) = tokio::signal::ctrl_c().await {
                    tracing::warn!(error = %e, "could not wait for Ctrl-C: stopping now");
                }
            }
        }
    });
    let started = Instant::now();
    drop(emu);
    tracing::debug!("emulator stopped in {:?}", started.elapsed());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_parse_and_bad_ones_say_where() {
        let s = parse_schedule("level@2.5:1, incline@3/6:0.5,stairs:2").expect("valid");
        assert_eq!(s.len(), 3);
        assert_eq!(s[0].condition, GaitCondition::level(2.5));
        assert_eq!(s[1].condition, GaitCondition::incline(3.0, 6.0));
        assert_eq!(s[2].minutes, 2.0);
        let e = parse_schedule("level:1,incline@9:1").expect_err("speed out of range");
        assert!(format!("{e:#}").contains("segment 2"), "{e:#}");
        assert!(parse_schedule("level").is_err());
    }

    #[test]
    fn same_seed_gives_a_byte_identical_recording() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let segs = parse_schedule("level:0.2,stairs:0.1").expect("schedule");
        let a = tmp.path().join("sim-a");
        let b = tmp.path().join("sim-b");
        let c = tmp.path().join("sim-c");
        record(&a, &segs, 7, "s").expect("a");
        record(&b, &segs, 7, "s").expect("b");
        record(&c, &segs, 8, "s").expect("c");
        let read = |d: &Path, f: &str| std::fs::read(d.join(f)).expect("file");
        assert_eq!(read(&a, "samples.csv"), read(&b, "samples.csv"));
        assert_ne!(read(&a, "samples.csv"), read(&c, "samples.csv"));
        let ja = String::from_utf8(read(&a, "session.json"))
            .expect("utf8")
            .replace("sim-a", "X");
        let jb = String::from_utf8(read(&b, "session.json"))
            .expect("utf8")
            .replace("sim-b", "X");
        assert_eq!(ja, jb);
        let text = String::from_utf8(read(&a, "samples.csv")).expect("utf8");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 1 + 1800);
        assert!(lines[0].starts_with("t_s,seq,left_tibia_angle_deg,left_tibia_vel_dps"));
        let header: Vec<&str> = lines[0].split(',').collect();
        let mut expected = vec!["t_s", "seq"];
        let measured: Vec<String> = Leg::BOTH
            .into_iter()
            .flat_map(gaitcast_recording::columns::measured)
            .collect();
        expected.extend(measured.iter().map(String::as_str));
        expected.push("condition");
        assert_eq!(header, expected);
        assert_eq!(lines[1].split(',').count(), header.len());
        assert!(lines[1].ends_with(",level") && lines[1800].ends_with(",stairs"));
        assert!(gaitcast_recording::Recording::open(&a).is_ok());
    }
}
