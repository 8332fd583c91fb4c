//! One reader per device, on its own named thread: open, read, decode, clock-sync, forward.
//!
//! - Reconnect with backoff (100 ms doubling to 2 s) after an open failure or a disconnect.
//! - `Ok(0)` from a read, EIO, hang-up and other I/O errors = Disconnected; the thread then
//!   sleeps its backoff, so an unplugged port never spins a core.
//! - Data watchdog: no good frame for [`WATCHDOG_MS`] while the port is open = Stalled.
//! - Samples go into a bounded channel with `try_send`: when it is full the sample is dropped
//!   and counted, and the reader never blocks.

use std::collections::VecDeque;
use std::io::Read;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use gaitcast_wire::{DeviceHealth, DeviceRole, LinkState};

use crate::clock::ClockSync;
use crate::config::{DeviceConfig, WireFormat};
use crate::emulator::pty::InProcessPorts;
use crate::events::DeviceEvents;
use crate::protocol::{standard_layout, DecodeEvent, DeviceKind, Payload, StreamDecoder};
use crate::sample::{DeviceSample, SampleData};
use crate::text::{TextEvent, TextLineDecoder};

/// No good frame for this long while connected = Stalled (ms).
pub const WATCHDOG_MS: u64 = 500;
/// Read timeout of a port (ms): how often the watchdog and the stop flag are checked.
pub const READ_TIMEOUT_MS: u64 = 50;
const BACKOFF_MIN_MS: u64 = 100;
const BACKOFF_MAX_MS: u64 = 2000;

/// Host clock: Unix epoch ms, advancing monotonically from one reading of the system clock.
#[derive(Debug, Clone, Copy)]
pub struct HostClock {
    epoch_ms: f64,
    start: Instant,
}

impl Default for HostClock {
    fn default() -> Self {
        Self::new()
    }
}

impl HostClock {
    pub fn new() -> Self {
        HostClock {
            epoch_ms: gaitcast_wire::now_ms(),
            start: Instant::now(),
        }
    }
    pub fn now_ms(&self) -> f64 {
        self.epoch_ms + self.start.elapsed().as_secs_f64() * 1000.0
    }
}

/// One device frame exactly as received (for `frames.bin`, docs/recording-format.md).
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame {
    pub host_time_us: u64,
    pub role: DeviceRole,
    /// COBS-encoded frame without its 0x00 delimiter, or a text line without its newline.
    pub bytes: Vec<u8>,
}

/// Opens a device's port (again, after a disconnect).
pub trait PortOpener: Send {
    fn open(&mut self) -> Result<Box<dyn Read + Send>, String>;
    /// Port name for health reports.
    fn port_name(&self) -> String;
}

/// A real serial port (or pty, or rfcomm device) by path.
#[derive(Debug, Clone)]
pub struct SerialOpener {
    pub path: String,
    pub baud: u32,
}

impl PortOpener for SerialOpener {
    fn open(&mut self) -> Result<Box<dyn Read + Send>, String> {
        let port = serialport::new(&self.path, self.baud)
            .timeout(Duration::from_millis(READ_TIMEOUT_MS))
            .open()
            .map_err(|e| format!("cannot open {}: {e}", self.path))?;
        // Drop whatever was buffered while nobody was reading.
        if let Err(e) = port.clear(serialport::ClearBuffer::Input) {
            tracing::debug!(error = %e, "could not clear the serial input buffer");
        }
        Ok(Box::new(port))
    }
    fn port_name(&self) -> String {
        self.path.clone()
    }
}

/// The reading end of an in-process emulated device.
#[derive(Debug, Clone)]
pub struct InProcessOpener {
    pub ports: InProcessPorts,
    pub role: DeviceRole,
}

struct ChannelReader {
    rx: Receiver<Vec<u8>>,
    chunk: Vec<u8>,
    pos: usize,
}

impl Read for ChannelReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.pos >= self.chunk.len() {
            match self.rx.recv_timeout(Duration::from_millis(READ_TIMEOUT_MS)) {
                Ok(c) => {
                    self.chunk = c;
                    self.pos = 0;
                }
                Err(RecvTimeoutError::Timeout) => return Err(std::io::ErrorKind::TimedOut.into()),
                Err(RecvTimeoutError::Disconnected) => return Ok(0),
            }
        }
        let n = buf.len().min(self.chunk.len() - self.pos);
        buf[..n].copy_from_slice(&self.chunk[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

impl PortOpener for InProcessOpener {
    fn open(&mut self) -> Result<Box<dyn Read + Send>, String> {
        match self.ports.open(self.role) {
            Some(rx) => Ok(Box::new(ChannelReader {
                rx,
                chunk: Vec::new(),
                pos: 0,
            })),
            None => Err(format!("emulated {} is unplugged", self.role.as_str())),
        }
    }
    fn port_name(&self) -> String {
        format!("emulator:{}", self.role.as_str())
    }
}

/// Shared, lock-protected health of one device.
#[derive(Debug)]
pub struct HealthCell {
    inner: Mutex<HealthInner>,
}

#[derive(Debug)]
struct HealthInner {
    health: DeviceHealth,
    recent: VecDeque<Instant>,
    last_good: Option<Instant>,
    dropped_full: u64,
}

impl HealthCell {
    fn new(role: DeviceRole, port: String) -> Self {
        HealthCell {
            inner: Mutex::new(HealthInner {
                health: DeviceHealth {
                    role,
                    port,
                    state: LinkState::Connecting,
                    firmware: None,
                    frames: 0,
                    crc_errors: 0,
                    framing_errors: 0,
                    seq_gaps: 0,
                    raw_copy_dropped: 0,
                    bytes: 0,
                    rate_hz: 0.0,
                    last_seen_ms_ago: None,
                    clock_offset_ms: None,
                    clock_drift_ppm: None,
                    last_error: None,
                },
                recent: VecDeque::new(),
                last_good: None,
                dropped_full: 0,
            }),
        }
    }

    fn with<R>(&self, f: impl FnOnce(&mut HealthInner) -> R) -> R {
        f(&mut gaitcast_wire::sync::lock(&self.inner, "device health"))
    }

    /// A snapshot for the API: rate over the last second, time since the last good frame.
    pub fn snapshot(&self) -> DeviceHealth {
        self.with(|h| {
            let now = Instant::now();
            while h
                .recent
                .front()
                .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
            {
                h.recent.pop_front();
            }
            let mut out = h.health.clone();
            out.rate_hz = h.recent.len() as f64;
            out.last_seen_ms_ago = h
                .last_good
                .map(|t| now.duration_since(t).as_secs_f64() * 1000.0);
            out
        })
    }

    /// Samples dropped because the acquisition's channel was full.
    pub fn dropped_samples(&self) -> u64 {
        self.with(|h| h.dropped_full)
    }
}

/// Everything a reader thread needs.
pub struct ReaderSetup {
    pub role: DeviceRole,
    pub format: WireFormat,
    pub text: Option<crate::text::TextFormat>,
    pub opener: Box<dyn PortOpener>,
    pub samples: SyncSender<DeviceSample>,
    pub raw: Option<SyncSender<RawFrame>>,
    pub clock: HostClock,
    pub stop: Arc<AtomicBool>,
}

impl ReaderSetup {
    /// Setup for a configured serial device.
    pub fn serial(
        cfg: &DeviceConfig,
        samples: SyncSender<DeviceSample>,
        raw: Option<SyncSender<RawFrame>>,
        clock: HostClock,
        stop: Arc<AtomicBool>,
    ) -> Self {
        ReaderSetup {
            role: cfg.role,
            format: cfg.format,
            text: cfg.text.clone(),
            opener: Box::new(SerialOpener {
                path: cfg.port.clone(),
                baud: cfg.baud,
            }),
            samples,
            raw,
            clock,
            stop,
        }
    }
}

enum Decoder {
    Binary(StreamDecoder),
    Text(TextLineDecoder),
}

enum Decoded {
    Sample {
        device_ms: Option<u32>,
        data: SampleData,
        wire: Vec<u8>,
    },
    Hello {
        firmware: String,
        layout_ok: bool,
    },
    Error(String),
}

impl Decoder {
    fn feed(&mut self, kind: DeviceKind, bytes: &[u8], out: &mut Vec<Decoded>) {
        match self {
            Decoder::Binary(d) => d.feed(bytes, |e| {
                out.push(match e {
                    DecodeEvent::Frame { frame, wire } if frame.kind != kind => {
                        let _ = wire;
                        Decoded::Error(format!(
                            "frame from a {:?} device on a {:?} port",
                            frame.kind, kind
                        ))
                    }
                    DecodeEvent::Frame { frame, wire } => match frame.payload {
                        Payload::Imu(raw) => Decoded::Sample {
                            device_ms: Some(frame.device_ms),
                            data: SampleData::Imu(raw.to_sample()),
                            wire,
                        },
                        Payload::Shoe(raw) => Decoded::Sample {
                            device_ms: Some(frame.device_ms),
                            data: SampleData::Shoe(raw.to_sample()),
                            wire,
                        },
                        Payload::Hello(h) => Decoded::Hello {
                            layout_ok: h.channels == standard_layout(kind),
                            firmware: h.firmware,
                        },
                    },
                    DecodeEvent::Error(err) => Decoded::Error(err.to_string()),
                })
            }),
            Decoder::Text(d) => d.feed(bytes, |e| match e {
                TextEvent::Sample {
                    device_ms,
                    data,
                    line,
                    ..
                } => out.push(Decoded::Sample {
                    device_ms,
                    data,
                    wire: line,
                }),
                TextEvent::Header(_) => {}
                TextEvent::Error(err) => out.push(Decoded::Error(err.to_string())),
            }),
        }
    }

    fn reset_stream(&mut self) {
        match self {
            Decoder::Binary(d) => d.reset_stream(),
            Decoder::Text(d) => d.reset_stream(),
        }
    }

    /// The decoder's counters, each kept apart (text lines have no CRC: every bad line is a
    /// framing error).
    fn counts(&self) -> LinkCounts {
        match self {
            Decoder::Binary(d) => {
                let s = d.stats();
                LinkCounts {
                    bytes: s.bytes,
                    frames: s.frames,
                    crc_errors: s.crc_errors,
                    framing_errors: s.framing_errors,
                    seq_gaps: s.seq_gaps,
                }
            }
            Decoder::Text(d) => {
                let s = d.stats();
                LinkCounts {
                    bytes: s.bytes,
                    frames: s.samples,
                    crc_errors: 0,
                    framing_errors: s.errors,
                    seq_gaps: s.seq_gaps,
                }
            }
        }
    }
}

/// Counters of one decoder, as [`DeviceHealth`] reports them.
#[derive(Debug, Clone, Copy)]
struct LinkCounts {
    bytes: u64,
    frames: u64,
    crc_errors: u64,
    framing_errors: u64,
    seq_gaps: u64,
}

/// Spawn the reader thread `gaitcast-dev-<role>`; returns its health cell.
pub fn spawn_reader(
    setup: ReaderSetup,
) -> std::io::Result<(Arc<HealthCell>, std::thread::JoinHandle<()>)> {
    let health = Arc::new(HealthCell::new(setup.role, setup.opener.port_name()));
    let h = health.clone();
    let handle = std::thread::Builder::new()
        .name(format!("gaitcast-dev-{}", setup.role.as_str()))
        .spawn(move || run_reader(setup, &h))?;
    Ok((health, handle))
}

fn sleep_unless_stopped(stop: &AtomicBool, total: Duration) {
    let until = Instant::now() + total;
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= until {
            return;
        }
        std::thread::sleep((until - now).min(Duration::from_millis(20)));
    }
}

fn run_reader(mut setup: ReaderSetup, health: &HealthCell) {
    let kind = DeviceKind::of_role(setup.role);
    let mut decoder = match setup.format {
        WireFormat::Binary => Decoder::Binary(StreamDecoder::new()),
        WireFormat::Text => {
            match TextLineDecoder::new(kind, &setup.text.clone().unwrap_or_default()) {
                Ok(d) => Decoder::Text(d),
                Err(e) => {
                    health.with(|h| {
                        h.health.state = LinkState::Disconnected;
                        h.health.last_error = Some(e.to_string());
                    });
                    return;
                }
            }
        }
    };
    let mut sync = ClockSync::new();
    let mut backoff_ms = BACKOFF_MIN_MS;
    let mut log = DeviceEvents::new(setup.role, setup.opener.port_name());
    while !setup.stop.load(Ordering::Relaxed) {
        health.with(|h| h.health.state = LinkState::Connecting);
        match setup.opener.open() {
            Ok(port) => {
                decoder.reset_stream();
                let mut conn = Connection {
                    decoder: &mut decoder,
                    sync: &mut sync,
                    health,
                    kind,
                    log: &mut log,
                };
                let got_data = read_until_disconnect(&mut setup, port, &mut conn);
                if got_data {
                    backoff_ms = BACKOFF_MIN_MS;
                }
            }
            Err(e) => health.with(|h| {
                h.health.state = LinkState::Disconnected;
                h.health.last_error = Some(e);
            }),
        }
        observe(&mut log, health);
        if setup.stop.load(Ordering::Relaxed) {
            break;
        }
        sleep_unless_stopped(&setup.stop, Duration::from_millis(backoff_ms));
        backoff_ms = (backoff_ms * 2).min(BACKOFF_MAX_MS);
    }
}

/// Logs what changed in `health` (crate::events: once per change, bad frames rate-limited).
fn observe(log: &mut DeviceEvents, health: &HealthCell) {
    let (state, bad, error) = health.with(|h| {
        (
            h.health.state,
            h.health.crc_errors + h.health.framing_errors,
            h.health.last_error.clone(),
        )
    });
    log.observe(Instant::now(), state, bad, error.as_deref());
}

/// Counters, clock and link state of `health` after a read.
fn update_link(
    health: &HealthCell,
    decoder: &Decoder,
    sync: &ClockSync,
    last_good: Option<Instant>,
    opened: Instant,
) {
    let counts = decoder.counts();
    let stalled = last_good.unwrap_or(opened).elapsed() > Duration::from_millis(WATCHDOG_MS);
    health.with(|h| {
        h.health.bytes = counts.bytes;
        h.health.frames = counts.frames;
        h.health.crc_errors = counts.crc_errors;
        h.health.framing_errors = counts.framing_errors;
        h.health.seq_gaps = counts.seq_gaps;
        h.health.clock_offset_ms = sync.offset_ms();
        h.health.clock_drift_ppm = sync.drift_ppm();
        h.health.state = if stalled {
            LinkState::Stalled
        } else if last_good.is_none() {
            LinkState::Connecting
        } else {
            LinkState::Streaming
        };
    });
}

/// What one connection's reading needs besides the setup.
struct Connection<'a> {
    decoder: &'a mut Decoder,
    sync: &'a mut ClockSync,
    health: &'a HealthCell,
    kind: DeviceKind,
    log: &'a mut DeviceEvents,
}

/// Read one connection until it drops or stop is set. Returns whether any good frame came.
fn read_until_disconnect(
    setup: &mut ReaderSetup,
    mut port: Box<dyn Read + Send>,
    conn: &mut Connection<'_>,
) -> bool {
    let Connection {
        decoder,
        sync,
        health,
        kind,
        log,
    } = conn;
    let (health, kind) = (*health, *kind);
    let mut buf = [0u8; 512];
    let mut events = Vec::with_capacity(16);
    let opened = Instant::now();
    let mut last_good: Option<Instant> = None;
    let mut got_data = false;
    health.with(|h| h.health.state = LinkState::Connecting);
    while !setup.stop.load(Ordering::Relaxed) {
        let n = match port.read(&mut buf) {
            Ok(0) => {
                health.with(|h| {
                    h.health.state = LinkState::Disconnected;
                    h.health.last_error = Some("read returned 0 bytes (port closed)".into());
                });
                return got_data;
            }
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                0
            }
            Err(e) => {
                health.with(|h| {
                    h.health.state = LinkState::Disconnected;
                    h.health.last_error = Some(format!("read error: {e}"));
                });
                return got_data;
            }
        };
        let arrival = setup.clock.now_ms();
        if n > 0 {
            events.clear();
            decoder.feed(kind, &buf[..n], &mut events);
            for ev in events.drain(..) {
                match ev {
                    Decoded::Sample {
                        device_ms,
                        data,
                        wire,
                    } => {
                        got_data = true;
                        last_good = Some(Instant::now());
                        let t_host_ms = match device_ms {
                            Some(d) => sync.observe(d, arrival),
                            None => arrival,
                        };
                        if let Some(raw) = &setup.raw {
                            // Full (or its writer gone): the raw copy (frames.bin) loses this
                            // frame, counted in `raw_copy_dropped`; the decoded sample below
                            // still reaches the pipeline.
                            if raw
                                .try_send(RawFrame {
                                    host_time_us: (arrival * 1000.0) as u64,
                                    role: setup.role,
                                    bytes: wire,
                                })
                                .is_err()
                            {
                                health.with(|h| h.health.raw_copy_dropped += 1);
                            }
                        }
                        let sample = DeviceSample {
                            role: setup.role,
                            t_host_ms,
                            arrival_host_ms: arrival,
                            data,
                        };
                        let full =
                            matches!(setup.samples.try_send(sample), Err(TrySendError::Full(_)));
                        health.with(|h| {
                            let now = Instant::now();
                            h.recent.push_back(now);
                            while h
                                .recent
                                .front()
                                .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
                            {
                                h.recent.pop_front();
                            }
                            h.last_good = last_good;
                            if full {
                                h.dropped_full += 1;
                            }
                        });
                    }
                    Decoded::Hello {
                        firmware,
                        layout_ok,
                    } => {
                        last_good = Some(Instant::now());
                        health.with(|h| {
                            if !layout_ok {
                                h.health.last_error = Some(format!("{firmware}: channel layout differs from the standard {kind:?} layout"));
                            }
                            h.health.firmware = Some(firmware);
                        });
                    }
                    Decoded::Error(msg) => health.with(|h| h.health.last_error = Some(msg)),
                }
            }
        }
        update_link(health, decoder, sync, last_good, opened);
        observe(log, health);
    }
    got_data
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;
    use std::sync::mpsc::sync_channel;

    /// A port that opens fine and then reads `Ok(0)` forever, like an unplugged USB serial
    /// adapter on Linux.
    struct ZeroOpener {
        opens: Arc<AtomicU64>,
    }

    struct ZeroReader;

    impl Read for ZeroReader {
        fn read(&mut self, _buf: &mut [u8]) -> std::io::Result<usize> {
            Ok(0)
        }
    }

    impl PortOpener for ZeroOpener {
        fn open(&mut self) -> Result<Box<dyn Read + Send>, String> {
            self.opens.fetch_add(1, Ordering::Relaxed);
            Ok(Box::new(ZeroReader))
        }
        fn port_name(&self) -> String {
            "zero".into()
        }
    }

    /// A port that delivers `bytes` once, then reads `Ok(0)` (unplugged).
    struct OnceOpener {
        bytes: Option<Vec<u8>>,
    }

    impl PortOpener for OnceOpener {
        fn open(&mut self) -> Result<Box<dyn Read + Send>, String> {
            let bytes = self.bytes.take().unwrap_or_default();
            Ok(Box::new(std::io::Cursor::new(bytes)))
        }
        fn port_name(&self) -> String {
            "once".into()
        }
    }

    fn shoe_stream(frames: u16, damage_every: u16) -> Vec<u8> {
        use crate::protocol::{encode_frame, Frame, ShoeRaw};
        let mut out = Vec::new();
        for seq in 0..frames {
            let mut wire = encode_frame(&Frame {
                kind: DeviceKind::Shoe,
                device_id: 1,
                seq,
                device_ms: u32::from(seq) * 10,
                payload: Payload::Shoe(ShoeRaw {
                    counts: [100, 200, 300, 400],
                }),
            });
            if damage_every > 0 && seq % damage_every == damage_every - 1 {
                // One flipped bit in the heel count (COBS byte 0 is the overhead byte, so
                // wire[11] is body[10], the low byte of 100): a CRC error, not a framing error.
                wire[11] ^= 0x01;
            }
            out.extend(wire);
        }
        out
    }

    #[test]
    fn raw_copy_drops_and_crc_errors_are_counted_apart() {
        let (tx, rx) = sync_channel(1000);
        // The raw copy's writer never reads: 5 frames fit, the rest must be counted as dropped.
        let (raw_tx, _raw_rx) = sync_channel(5);
        let stop = Arc::new(AtomicBool::new(false));
        let setup = ReaderSetup {
            role: DeviceRole::LeftShoe,
            format: WireFormat::Binary,
            text: None,
            opener: Box::new(OnceOpener {
                bytes: Some(shoe_stream(50, 10)),
            }),
            samples: tx,
            raw: Some(raw_tx),
            clock: HostClock::new(),
            stop: stop.clone(),
        };
        let (health, handle) = spawn_reader(setup).expect("thread");
        // The port reads 0 bytes once the stream is consumed: Disconnected means every byte
        // was decoded (the deadline only bounds a busy machine; reaching it fails the test).
        let deadline = Instant::now() + Duration::from_secs(10);
        while health.snapshot().state != LinkState::Disconnected && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        let h = health.snapshot();
        stop.store(true, Ordering::Relaxed);
        handle.join().expect("join");
        assert_eq!(
            h.state,
            LinkState::Disconnected,
            "the stream was not consumed: {h:?}"
        );
        let samples = rx.try_iter().count() as u64;
        assert_eq!(h.frames, 45, "{h:?}");
        assert_eq!(samples, 45, "every good frame reached the pipeline: {h:?}");
        assert_eq!(h.crc_errors, 5, "{h:?}");
        assert_eq!(h.framing_errors, 0, "{h:?}");
        assert_eq!(
            h.seq_gaps, 4,
            "the damaged frames between good ones are missing: {h:?}"
        );
        assert_eq!(
            h.raw_copy_dropped, 40,
            "45 good frames, 5 kept by the raw copy: {h:?}"
        );
    }

    #[test]
    fn read_of_zero_bytes_is_a_disconnect_with_backoff_not_a_spin() {
        let opens = Arc::new(AtomicU64::new(0));
        let (tx, _rx) = sync_channel(4);
        let stop = Arc::new(AtomicBool::new(false));
        let setup = ReaderSetup {
            role: DeviceRole::LeftImu,
            format: WireFormat::Binary,
            text: None,
            opener: Box::new(ZeroOpener {
                opens: opens.clone(),
            }),
            samples: tx,
            raw: None,
            clock: HostClock::new(),
            stop: stop.clone(),
        };
        let (health, handle) = spawn_reader(setup).expect("thread");
        std::thread::sleep(Duration::from_millis(1600));
        let h = health.snapshot();
        stop.store(true, Ordering::Relaxed);
        handle.join().expect("join");
        assert_eq!(h.state, LinkState::Disconnected, "{h:?}");
        assert!(
            h.last_error
                .as_deref()
                .is_some_and(|e| e.contains("0 bytes")),
            "{h:?}"
        );
        // backoff 100, 200, 400, 800 ms: about 4-5 opens in 1.6 s, not millions
        let n = opens.load(Ordering::Relaxed);
        assert!((2..=6).contains(&n), "{n} opens in 1.6 s");
    }
}
