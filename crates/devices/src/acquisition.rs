//! The device acquisition: spawns the readers (real ports or emulated devices), the frame assembler,
//! and hands out a bounded stream of [`AssembledFrame`]s plus health snapshots.
//!
//! ```no_run
//! use gaitcast_devices::acquisition::{spawn_devices, DeviceSource, AcquisitionConfig};
//! let mut acquisition = spawn_devices(AcquisitionConfig::new(DeviceSource::emulated_in_process(7))).unwrap();
//! let frames = acquisition.take_frames().unwrap();
//! for frame in frames.iter().take(100) { println!("{} {:?}", frame.seq, frame.left_shoe); }
//! ```

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use gaitcast_wire::{DeviceHealth, DeviceRole};

use crate::assembler::{AssemblerConfig, AssemblerStats, FrameAssembler};
use crate::config::DevicesConfig;
use crate::emulator::pty::{start_in_process, start_pty, EmulatorError, RunningEmulator};
use crate::emulator::{EmulatorControl, EmulatorState};
use crate::reader::{spawn_reader, HealthCell, HostClock, InProcessOpener, RawFrame, ReaderSetup};
use crate::sample::{AssembledFrame, DeviceSample};

/// Where the samples come from.
#[derive(Debug, Clone)]
pub enum DeviceSource {
    /// Real ports from a devices file.
    Devices(DevicesConfig),
    /// Emulated devices feeding the readers through in-process channels.
    EmulatedInProcess { state: EmulatorState, seed: u64 },
    /// Emulated devices on pty pairs with symlinks in `dir`, read like real ports.
    EmulatedPty {
        dir: PathBuf,
        state: EmulatorState,
        seed: u64,
    },
}

impl DeviceSource {
    /// Four emulated devices, level walking at 3.0 mph, in-process.
    pub fn emulated_in_process(seed: u64) -> Self {
        DeviceSource::EmulatedInProcess {
            state: EmulatorState::default(),
            seed,
        }
    }
}

/// Hub settings.
#[derive(Debug, Clone)]
pub struct AcquisitionConfig {
    pub source: DeviceSource,
    /// Capacity of the frame channel (frames); when full, new frames are dropped and counted.
    pub frame_capacity: usize,
    /// Capacity of the raw-frame channel; `None` = no raw frames.
    pub raw_capacity: Option<usize>,
    pub assembler: AssemblerConfig,
}

impl AcquisitionConfig {
    pub fn new(source: DeviceSource) -> Self {
        AcquisitionConfig {
            source,
            frame_capacity: 1024,
            raw_capacity: None,
            assembler: AssemblerConfig::default(),
        }
    }
}

/// Why the acquisition could not start.
#[derive(Debug, thiserror::Error)]
pub enum AcquisitionError {
    #[error(transparent)]
    Emulator(#[from] EmulatorError),
    #[error("cannot start thread {name}: {source}")]
    Thread {
        name: String,
        source: std::io::Error,
    },
    #[error("the devices file configures no device")]
    NoDevices,
}

/// Counters of the acquisition.
#[derive(Debug, Default)]
pub struct HubCounters {
    pub frames_out: AtomicU64,
    /// Frames dropped because the consumer did not keep up.
    pub frames_dropped: AtomicU64,
    pub device_gaps: AtomicU64,
}

/// Running devices. Dropping it stops every thread.
pub struct Acquisition {
    frames: Option<Receiver<AssembledFrame>>,
    raw: Option<Receiver<RawFrame>>,
    health: Vec<Arc<HealthCell>>,
    emulator: Option<RunningEmulator>,
    control: Option<EmulatorControl>,
    counters: Arc<HubCounters>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    clock: HostClock,
}

/// Start readers and the assembler for `config`.
pub fn spawn_devices(config: AcquisitionConfig) -> Result<Acquisition, AcquisitionError> {
    let stop = Arc::new(AtomicBool::new(false));
    let clock = HostClock::new();
    let (sample_tx, sample_rx) = sync_channel::<DeviceSample>(1024);
    let (raw_tx, raw_rx) = match config.raw_capacity {
        Some(n) => {
            let (t, r) = sync_channel(n);
            (Some(t), Some(r))
        }
        None => (None, None),
    };
    let mut setups = Vec::new();
    let mut emulator = None;
    let mut control = None;
    match &config.source {
        DeviceSource::Devices(cfg) => {
            if cfg.device.is_empty() {
                return Err(AcquisitionError::NoDevices);
            }
            for d in &cfg.device {
                setups.push(ReaderSetup::serial(
                    d,
                    sample_tx.clone(),
                    raw_tx.clone(),
                    clock,
                    stop.clone(),
                ));
            }
        }
        DeviceSource::EmulatedInProcess { state, seed } => {
            let ctl = EmulatorControl::new(state.clone());
            let (emu, ports) = start_in_process(&DeviceRole::ALL, ctl.clone(), *seed)?;
            for role in DeviceRole::ALL {
                setups.push(ReaderSetup {
                    role,
                    format: crate::config::WireFormat::Binary,
                    text: None,
                    opener: Box::new(InProcessOpener {
                        ports: ports.clone(),
                        role,
                    }),
                    samples: sample_tx.clone(),
                    raw: raw_tx.clone(),
                    clock,
                    stop: stop.clone(),
                });
            }
            emulator = Some(emu);
            control = Some(ctl);
        }
        DeviceSource::EmulatedPty { dir, state, seed } => {
            let ctl = EmulatorControl::new(state.clone());
            let emu = start_pty(dir, &DeviceRole::ALL, ctl.clone(), *seed)?;
            let devices = emu.devices_config().unwrap_or_default();
            for d in &devices.device {
                setups.push(ReaderSetup::serial(
                    d,
                    sample_tx.clone(),
                    raw_tx.clone(),
                    clock,
                    stop.clone(),
                ));
            }
            emulator = Some(emu);
            control = Some(ctl);
        }
    }
    drop(sample_tx);
    drop(raw_tx);
    let mut threads = Vec::new();
    let mut health = Vec::new();
    for s in setups {
        let name = format!("gaitcast-dev-{}", s.role.as_str());
        let (cell, handle) =
            spawn_reader(s).map_err(|source| AcquisitionError::Thread { name, source })?;
        health.push(cell);
        threads.push(handle);
    }
    let (frame_tx, frame_rx) = sync_channel(config.frame_capacity.max(1));
    let counters = Arc::new(HubCounters::default());
    let asm = AssemblerThread {
        rx: sample_rx,
        tx: frame_tx,
        asm: FrameAssembler::new(config.assembler),
        clock,
        stop: stop.clone(),
        counters: counters.clone(),
    };
    let handle = std::thread::Builder::new()
        .name("gaitcast-assembler".into())
        .spawn(move || asm.run())
        .map_err(|source| AcquisitionError::Thread {
            name: "gaitcast-assembler".into(),
            source,
        })?;
    threads.push(handle);
    Ok(Acquisition {
        frames: Some(frame_rx),
        raw: raw_rx,
        health,
        emulator,
        control,
        counters,
        stop,
        threads,
        clock,
    })
}

struct AssemblerThread {
    rx: Receiver<DeviceSample>,
    tx: SyncSender<AssembledFrame>,
    asm: FrameAssembler,
    clock: HostClock,
    stop: Arc<AtomicBool>,
    counters: Arc<HubCounters>,
}

impl AssemblerThread {
    fn run(mut self) {
        let mut last_gaps = 0;
        while !self.stop.load(Ordering::Relaxed) {
            let now = self.clock.now_ms();
            let wait_ms = self
                .asm
                .next_deadline_ms()
                .map_or(20.0, |d| (d - now).clamp(0.5, 20.0));
            match self
                .rx
                .recv_timeout(Duration::from_secs_f64(wait_ms / 1000.0))
            {
                Ok(s) => {
                    self.asm.push(s);
                    while let Ok(s) = self.rx.try_recv() {
                        self.asm.push(s);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
            let now = self.clock.now_ms();
            let tx = &self.tx;
            let counters = &self.counters;
            let mut gone = false;
            self.asm.poll(now, |f| match tx.try_send(f) {
                Ok(()) => {
                    counters.frames_out.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Full(_)) => {
                    counters.frames_dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Disconnected(_)) => gone = true,
            });
            let AssemblerStats { gaps, .. } = self.asm.stats();
            self.counters
                .device_gaps
                .fetch_add(gaps - last_gaps, Ordering::Relaxed);
            last_gaps = gaps;
            if gone {
                return;
            }
        }
    }
}

impl Acquisition {
    /// The frame stream (once). Frames are dropped and counted when it is not drained.
    pub fn take_frames(&mut self) -> Option<Receiver<AssembledFrame>> {
        self.frames.take()
    }

    /// Raw received frames (once), if `raw_capacity` was set. Dropped when full.
    pub fn take_raw_frames(&mut self) -> Option<Receiver<RawFrame>> {
        self.raw.take()
    }

    /// Health of every device.
    pub fn health(&self) -> Vec<DeviceHealth> {
        self.health.iter().map(|h| h.snapshot()).collect()
    }

    /// The emulator's control handle (emulated sources only).
    pub fn emulator(&self) -> Option<EmulatorControl> {
        self.control.clone()
    }

    /// Pty paths and devices file of an emulated pty source.
    pub fn emulator_devices(&self) -> Option<DevicesConfig> {
        self.emulator.as_ref().and_then(|e| e.devices_config())
    }

    pub fn counters(&self) -> &HubCounters {
        &self.counters
    }

    /// Samples dropped by readers because the assembler's input was full.
    pub fn dropped_samples(&self) -> u64 {
        self.health.iter().map(|h| h.dropped_samples()).sum()
    }

    /// The host clock frames are stamped with (ms since the Unix epoch).
    pub fn now_ms(&self) -> f64 {
        self.clock.now_ms()
    }

    /// Stop all threads and the emulator.
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(mut e) = self.emulator.take() {
            e.stop();
        }
        for t in self.threads.drain(..) {
            // A panic is logged by the join with the thread's name and message.
            let _logged_if_panicked = gaitcast_wire::sync::join(t);
        }
    }
}

impl Drop for Acquisition {
    fn drop(&mut self) {
        self.stop();
    }
}
