//! Running the emulator in real time: over pty pairs (what `gaitcast simulate` and the
//! benchmarks use; the reader cannot tell them from hardware) or over in-process byte channels.
//!
//! Over ptys each device gets a stable path `DIR/<role>` (a symlink to the pty's slave, e.g.
//! `/dev/pts/7`). Unplug closes the pty (the reader sees EIO/hang-up) and removes the symlink;
//! replug opens a new pty and points the symlink at it, so a reader reconnecting to the same
//! configured path finds the new device, as with a Bluetooth rfcomm port that comes back.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gaitcast_wire::DeviceRole;
use serialport::{SerialPort, TTYPort};

use super::{EmulatorControl, EmulatorEngine};
use crate::config::{DeviceConfig, DevicesConfig, WireFormat, DEFAULT_BAUD};
use crate::sample::role_index;

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    #[error("cannot create emulator directory {path}: {source}")]
    Dir {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot open a pty pair for {role}: {message}")]
    Pty { role: &'static str, message: String },
    #[error("cannot link {link} to {target}: {source}")]
    Link {
        link: String,
        target: String,
        source: std::io::Error,
    },
    #[error("cannot start the emulator thread: {0}")]
    Thread(std::io::Error),
}

/// Where emulated bytes go: one sink per plugged-in device.
trait ByteSink: Send {
    /// Write what fits without blocking; returns the bytes written.
    fn send(&mut self, bytes: &[u8]) -> usize;
}

/// Creates and removes the device ends.
trait PortFactory: Send {
    fn plug(&mut self, role: DeviceRole) -> Result<Box<dyn ByteSink>, EmulatorError>;
    fn unplug(&mut self, role: DeviceRole);
}

/// Counters of a running emulator.
#[derive(Debug, Default)]
pub struct EmulatorCounters {
    pub bytes_written: AtomicU64,
    /// Bytes the port would not take (nobody reading and its buffer full).
    pub bytes_overflowed: AtomicU64,
    pub plugs: AtomicU64,
    pub plug_failures: AtomicU64,
}

/// A running real-time emulator (pty or in-process). Stops on drop.
#[derive(Debug)]
pub struct RunningEmulator {
    control: EmulatorControl,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    counters: Arc<EmulatorCounters>,
    dir: Option<PathBuf>,
    roles: Vec<DeviceRole>,
}

impl RunningEmulator {
    pub fn control(&self) -> &EmulatorControl {
        &self.control
    }

    pub fn counters(&self) -> &EmulatorCounters {
        &self.counters
    }

    /// Stable port path of a role (pty mode only): `DIR/<role>`.
    pub fn port_path(&self, role: DeviceRole) -> Option<PathBuf> {
        self.dir.as_ref().map(|d| d.join(role.as_str()))
    }

    /// A devices file pointing at the emulated ports (pty mode only).
    pub fn devices_config(&self) -> Option<DevicesConfig> {
        let device = self
            .roles
            .iter()
            .map(|&role| {
                Some(DeviceConfig {
                    role,
                    port: self.port_path(role)?.display().to_string(),
                    baud: DEFAULT_BAUD,
                    format: WireFormat::Binary,
                    text: None,
                })
            })
            .collect::<Option<Vec<_>>>()?;
        Some(DevicesConfig { device })
    }

    /// Stop the emulator thread and close its ports.
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            // A panic is logged by the join with the thread's name and message.
            let _logged_if_panicked = gaitcast_wire::sync::join(t);
        }
    }
}

impl Drop for RunningEmulator {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Start emulated devices for `roles` on pty pairs with symlinks in `dir`.
pub fn start_pty(
    dir: &Path,
    roles: &[DeviceRole],
    control: EmulatorControl,
    seed: u64,
) -> Result<RunningEmulator, EmulatorError> {
    std::fs::create_dir_all(dir).map_err(|source| EmulatorError::Dir {
        path: dir.display().to_string(),
        source,
    })?;
    let mut factory = PtyFactory {
        dir: dir.to_path_buf(),
        open: Default::default(),
    };
    // Plug every device now so the paths exist when this returns (unless unplugged).
    let mut initial = Vec::new();
    let state = control.state();
    for &role in roles {
        if state.faults(role).unplug {
            initial.push(None);
        } else {
            initial.push(Some(factory.plug(role)?));
        }
    }
    spawn_runner(
        Box::new(factory),
        initial,
        roles,
        control,
        seed,
        Some(dir.to_path_buf()),
    )
}

/// The reading end of one in-process port: chunks of bytes as the device wrote them.
pub type PortEnd = Receiver<Vec<u8>>;

/// In-process ports: the reader side of each emulated device.
#[derive(Debug, Clone, Default)]
pub struct InProcessPorts {
    slots: Arc<Mutex<[Option<PortEnd>; 4]>>,
}

impl InProcessPorts {
    /// Take the receiving end of a plugged-in device (as opening its port would); `None` while
    /// it is unplugged or already open.
    pub fn open(&self, role: DeviceRole) -> Option<Receiver<Vec<u8>>> {
        gaitcast_wire::sync::lock(&self.slots, "emulated ports")[role_index(role)].take()
    }
}

/// Start emulated devices for `roles` feeding in-process channels (no ptys).
pub fn start_in_process(
    roles: &[DeviceRole],
    control: EmulatorControl,
    seed: u64,
) -> Result<(RunningEmulator, InProcessPorts), EmulatorError> {
    let ports = InProcessPorts::default();
    let mut factory = ChannelFactory {
        ports: ports.clone(),
    };
    let state = control.state();
    let mut initial = Vec::new();
    for &role in roles {
        initial.push(if state.faults(role).unplug {
            None
        } else {
            Some(factory.plug(role)?)
        });
    }
    let emu = spawn_runner(Box::new(factory), initial, roles, control, seed, None)?;
    Ok((emu, ports))
}

fn spawn_runner(
    factory: Box<dyn PortFactory>,
    initial: Vec<Option<Box<dyn ByteSink>>>,
    roles: &[DeviceRole],
    control: EmulatorControl,
    seed: u64,
    dir: Option<PathBuf>,
) -> Result<RunningEmulator, EmulatorError> {
    let stop = Arc::new(AtomicBool::new(false));
    let counters = Arc::new(EmulatorCounters::default());
    let engine = EmulatorEngine::new(roles, control.clone(), seed);
    let mut runner = Runner {
        engine,
        factory,
        sinks: initial,
        roles: roles.to_vec(),
        counters: counters.clone(),
        stop: stop.clone(),
    };
    let thread = std::thread::Builder::new()
        .name("gaitcast-emulator".into())
        .spawn(move || runner.run())
        .map_err(EmulatorError::Thread)?;
    Ok(RunningEmulator {
        control,
        stop,
        thread: Some(thread),
        counters,
        dir,
        roles: roles.to_vec(),
    })
}

struct Runner {
    engine: EmulatorEngine,
    factory: Box<dyn PortFactory>,
    sinks: Vec<Option<Box<dyn ByteSink>>>,
    roles: Vec<DeviceRole>,
    counters: Arc<EmulatorCounters>,
    stop: Arc<AtomicBool>,
}

impl Runner {
    fn run(&mut self) {
        let start = Instant::now();
        let mut last_replug_try = [None::<Instant>; 4];
        while !self.stop.load(Ordering::Relaxed) {
            let Some(next_s) = self.engine.next_time_s() else {
                return;
            };
            let due = start + Duration::from_secs_f64(next_s.max(0.0));
            let now = Instant::now();
            if due > now {
                // sleep in short slices so stop is honoured promptly
                std::thread::sleep((due - now).min(Duration::from_millis(20)));
                continue;
            }
            let Some(out) = self.engine.step() else {
                return;
            };
            let Some(i) = self.roles.iter().position(|&r| r == out.role) else {
                continue;
            };
            if out.unplugged {
                if self.sinks[i].take().is_some() {
                    self.factory.unplug(out.role);
                }
                continue;
            }
            if self.sinks[i].is_none() {
                let ri = role_index(out.role);
                let recently = last_replug_try[ri]
                    .is_some_and(|t: Instant| t.elapsed() < Duration::from_millis(200));
                if recently {
                    continue;
                }
                last_replug_try[ri] = Some(Instant::now());
                match self.factory.plug(out.role) {
                    Ok(s) => {
                        self.counters.plugs.fetch_add(1, Ordering::Relaxed);
                        self.sinks[i] = Some(s);
                    }
                    Err(e) => {
                        self.counters.plug_failures.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!("emulator: {e}");
                        continue;
                    }
                }
            }
            if let Some(sink) = self.sinks[i].as_mut() {
                let n = sink.send(&out.bytes);
                self.counters
                    .bytes_written
                    .fetch_add(n as u64, Ordering::Relaxed);
                self.counters
                    .bytes_overflowed
                    .fetch_add((out.bytes.len() - n) as u64, Ordering::Relaxed);
            }
        }
        for (i, s) in self.sinks.iter_mut().enumerate() {
            if s.take().is_some() {
                self.factory.unplug(self.roles[i]);
            }
        }
    }
}

struct PtySink {
    master: TTYPort,
    // Held open so the pty stays up while no reader has the slave open.
    _slave: TTYPort,
}

impl ByteSink for PtySink {
    fn send(&mut self, bytes: &[u8]) -> usize {
        let mut written = 0;
        while written < bytes.len() {
            match self.master.write(&bytes[written..]) {
                Ok(0) => break,
                Ok(n) => written += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(_) => break, // full (nobody reading) or gone: the rest is lost, as on a radio link
            }
        }
        written
    }
}

struct PtyFactory {
    dir: PathBuf,
    open: [bool; 4],
}

impl PortFactory for PtyFactory {
    fn plug(&mut self, role: DeviceRole) -> Result<Box<dyn ByteSink>, EmulatorError> {
        let (mut master, slave) = TTYPort::pair().map_err(|e| EmulatorError::Pty {
            role: role.as_str(),
            message: e.to_string(),
        })?;
        if let Err(e) = master.set_timeout(Duration::from_millis(0)) {
            tracing::warn!(error = %e, "pty master: could not set a zero timeout");
        }
        let target = slave.name().ok_or_else(|| EmulatorError::Pty {
            role: role.as_str(),
            message: "pty slave has no name".into(),
        })?;
        let link = self.dir.join(role.as_str());
        let tmp = self.dir.join(format!(".{}.tmp", role.as_str()));
        remove_if_present(&tmp);
        let link_err = |source| EmulatorError::Link {
            link: link.display().to_string(),
            target: target.clone(),
            source,
        };
        std::os::unix::fs::symlink(&target, &tmp).map_err(link_err)?;
        std::fs::rename(&tmp, &link).map_err(|source| EmulatorError::Link {
            link: link.display().to_string(),
            target: target.clone(),
            source,
        })?;
        self.open[role_index(role)] = true;
        Ok(Box::new(PtySink {
            master,
            _slave: slave,
        }))
    }

    fn unplug(&mut self, role: DeviceRole) {
        remove_if_present(&self.dir.join(role.as_str()));
        self.open[role_index(role)] = false;
    }
}

/// Capacity of an in-process port (chunks): about 2.5 s of one device.
const CHANNEL_CHUNKS: usize = 256;

struct ChannelSink {
    tx: SyncSender<Vec<u8>>,
}

impl ByteSink for ChannelSink {
    fn send(&mut self, bytes: &[u8]) -> usize {
        if bytes.is_empty() {
            return 0;
        }
        match self.tx.try_send(bytes.to_vec()) {
            Ok(()) => bytes.len(),
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => 0,
        }
    }
}

struct ChannelFactory {
    ports: InProcessPorts,
}

impl PortFactory for ChannelFactory {
    fn plug(&mut self, role: DeviceRole) -> Result<Box<dyn ByteSink>, EmulatorError> {
        let (tx, rx) = sync_channel(CHANNEL_CHUNKS);
        gaitcast_wire::sync::lock(&self.ports.slots, "emulated ports")[role_index(role)] = Some(rx);
        Ok(Box::new(ChannelSink { tx }))
    }

    fn unplug(&mut self, role: DeviceRole) {
        // Dropping the sink (done by the runner) disconnects an open reader; a receiver not
        // yet taken is removed here.
        gaitcast_wire::sync::lock(&self.ports.slots, "emulated ports")[role_index(role)] = None;
    }
}

/// Removes a file that may not exist; any other failure is logged (the caller goes on).
fn remove_if_present(path: &std::path::Path) {
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => tracing::warn!(path = %path.display(), error = %e, "could not remove"),
    }
}
