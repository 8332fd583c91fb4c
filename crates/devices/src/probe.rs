//! Identify what answers on a serial port (`gaitcast devices`): listen for a short time and
//! decode whatever comes, binary hello/sample frames or CSV text lines.

use std::io::Read;
use std::time::{Duration, Instant};

use crate::protocol::{DecodeEvent, DeviceKind, Payload, StreamDecoder};

/// What was heard on a port.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ProbeReport {
    pub bytes: u64,
    /// Firmware string, device kind and id from a hello frame.
    pub firmware: Option<String>,
    pub kind: Option<DeviceKind>,
    pub device_id: Option<u8>,
    /// Good binary sample frames, and their rate over the listening time (Hz).
    pub sample_frames: u64,
    pub rate_hz: f64,
    pub bad_frames: u64,
    /// Complete text lines, and the first line that looks like a CSV header.
    pub text_lines: u64,
    pub text_header: Option<String>,
    /// The port could not be opened or read: why.
    pub error: Option<String>,
}

impl ProbeReport {
    /// One line for a terminal.
    pub fn describe(&self) -> String {
        let heard = self.heard();
        match (&self.error, heard) {
            (Some(e), None) => format!("error: {e}"),
            (Some(e), Some(h)) => format!("{h}; then {e}"),
            (None, Some(h)) => h,
            (None, None) => "no answer".to_string(),
        }
    }

    fn heard(&self) -> Option<String> {
        if self.sample_frames > 0 || self.firmware.is_some() {
            let kind = self.kind.map_or("unknown device".to_string(), |k| {
                format!("{k:?}").to_lowercase()
            });
            return Some(format!(
                "gaitcast binary {kind} (id {}), firmware {}, {:.0} Hz, {} bad frames",
                self.device_id.map_or("?".to_string(), |i| i.to_string()),
                self.firmware.as_deref().unwrap_or("not announced yet"),
                self.rate_hz,
                self.bad_frames
            ));
        }
        if self.text_lines > 0 {
            return Some(format!(
                "text lines ({} in the window){}",
                self.text_lines,
                self.text_header
                    .as_ref()
                    .map_or(String::new(), |h| format!(", header: {h}"))
            ));
        }
        (self.bytes > 0).then(|| format!("{} bytes, not recognised", self.bytes))
    }
}

/// Open `path` at `baud` and listen for `listen`.
pub fn probe_port(path: &str, baud: u32, listen: Duration) -> ProbeReport {
    match serialport::new(path, baud)
        .timeout(Duration::from_millis(50))
        .open()
    {
        Ok(mut port) => {
            if let Err(e) = port.clear(serialport::ClearBuffer::Input) {
                tracing::debug!(error = %e, "probe: could not clear the input buffer");
            }
            probe_stream(&mut port, listen)
        }
        Err(e) => ProbeReport {
            error: Some(format!("cannot open {path}: {e}")),
            ..Default::default()
        },
    }
}

/// Listen on any reader (timeouts count as silence) for `listen`.
pub fn probe_stream(port: &mut dyn Read, listen: Duration) -> ProbeReport {
    let mut report = ProbeReport::default();
    let mut dec = StreamDecoder::new();
    let mut line = Vec::new();
    let mut buf = [0u8; 512];
    let start = Instant::now();
    while start.elapsed() < listen {
        let n = match port.read(&mut buf) {
            Ok(0) => {
                report.error = Some("port closed (read returned 0)".into());
                break;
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
                continue
            }
            Err(e) => {
                report.error = Some(format!("read error: {e}"));
                break;
            }
        };
        report.bytes += n as u64;
        dec.feed(&buf[..n], |ev| match ev {
            DecodeEvent::Frame { frame, .. } => {
                report.kind = Some(frame.kind);
                report.device_id = Some(frame.device_id);
                match frame.payload {
                    Payload::Hello(h) => report.firmware = Some(h.firmware),
                    _ => report.sample_frames += 1,
                }
            }
            DecodeEvent::Error(_) => report.bad_frames += 1,
        });
        for &b in &buf[..n] {
            if b == b'\n' {
                report.text_lines += 1;
                if let Ok(s) = std::str::from_utf8(&line) {
                    let s = s.trim();
                    let first = s.split([',', ';', '\t']).next().unwrap_or("");
                    if report.text_header.is_none()
                        && !first.is_empty()
                        && first.parse::<f64>().is_err()
                        && s.is_ascii()
                    {
                        report.text_header = Some(s.to_string());
                    }
                }
                line.clear();
            } else if line.len() < 1024 {
                line.push(b);
            }
        }
    }
    let secs = start.elapsed().as_secs_f64().max(1e-3);
    report.rate_hz = report.sample_frames as f64 / secs;
    if report.sample_frames > 0 {
        // binary frames contain stray 0x0A bytes; they are not text lines
        report.text_lines = 0;
        report.text_header = None;
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emulator::{EmulatorControl, EmulatorEngine};
    use gaitcast_wire::DeviceRole;

    #[test]
    fn identifies_an_emulated_binary_device_and_a_csv_device() {
        let mut e = EmulatorEngine::new(&[DeviceRole::LeftShoe], EmulatorControl::default(), 1);
        let mut bytes = Vec::new();
        for _ in 0..150 {
            bytes.extend(e.step().map(|b| b.bytes).unwrap_or_default());
        }
        let r = probe_stream(&mut std::io::Cursor::new(bytes), Duration::from_millis(50));
        assert_eq!(r.kind, Some(DeviceKind::Shoe));
        assert_eq!(r.firmware.as_deref(), Some(crate::emulator::SHOE_FIRMWARE));
        assert!(r.sample_frames >= 149);
        assert!(r.describe().contains("shoe"), "{}", r.describe());
        let csv = b"millis,heel,toe,met_inner,met_outer\n1,2,3,4,5\n2,2,3,4,5\n".to_vec();
        let r = probe_stream(&mut std::io::Cursor::new(csv), Duration::from_millis(50));
        assert_eq!(r.text_lines, 3);
        assert_eq!(
            r.text_header.as_deref(),
            Some("millis,heel,toe,met_inner,met_outer")
        );
    }
}
