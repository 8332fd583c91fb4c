//! Device events for the log: each link change logged once, bad-frame bursts rate-limited.
//!
//! One [`DeviceEvents`] per reader thread turns the reader's observations into at most:
//! - one line when the link goes down (disconnected or stalled), with the reason, however
//!   many reconnect attempts fail after it;
//! - one line when data flows again, saying how long it was down;
//! - one line per [`ERROR_LOG_INTERVAL`] while bad frames (CRC or framing errors) keep
//!   arriving, with the count since the last such line and the total.
//!
//! [`DeviceEvents::observe`] returns the events (for tests) and logs them with `tracing`.

use std::time::{Duration, Instant};

use gaitcast_wire::{DeviceRole, LinkState};

/// Least time between two bad-frame lines of one device.
pub const ERROR_LOG_INTERVAL: Duration = Duration::from_secs(10);

/// A loggable device event.
#[derive(Debug, Clone, PartialEq)]
pub enum DeviceEvent {
    /// The link went down: disconnected (port gone, read error, open failed) or stalled.
    Down { state: LinkState, reason: String },
    /// Data flows again after `down_for`.
    Up { down_for: Duration },
    /// `new` bad frames since the last report (`total` since the start).
    BadFrames { new: u64, total: u64 },
}

/// Per-device event state.
#[derive(Debug)]
pub struct DeviceEvents {
    role: DeviceRole,
    port: String,
    /// Whether the link was streaming at the last observation (None = never yet).
    up: Option<bool>,
    down_since: Option<Instant>,
    bad_reported: u64,
    last_bad_log: Option<Instant>,
}

impl DeviceEvents {
    pub fn new(role: DeviceRole, port: String) -> Self {
        Self {
            role,
            port,
            up: None,
            down_since: None,
            bad_reported: 0,
            last_bad_log: None,
        }
    }

    /// One observation: the link state, the total of bad frames so far, and the last error.
    pub fn observe(
        &mut self,
        now: Instant,
        state: LinkState,
        bad_total: u64,
        last_error: Option<&str>,
    ) -> Vec<DeviceEvent> {
        let mut out = Vec::new();
        match state {
            LinkState::Streaming => {
                if self.up != Some(true) {
                    if let Some(since) = self.down_since.take() {
                        out.push(DeviceEvent::Up {
                            down_for: now.saturating_duration_since(since),
                        });
                    }
                    self.up = Some(true);
                }
            }
            LinkState::Disconnected | LinkState::Stalled => {
                // Once per outage: retries that fail again stay quiet.
                if self.up != Some(false) && self.down_since.is_none() {
                    out.push(DeviceEvent::Down {
                        state,
                        reason: last_error.map_or_else(|| "no data".to_string(), str::to_string),
                    });
                    self.down_since = Some(now);
                    self.up = Some(false);
                }
            }
            LinkState::Connecting => {}
        }
        // A new connection restarts the decoder's counters.
        if bad_total < self.bad_reported {
            self.bad_reported = 0;
        }
        let due = self
            .last_bad_log
            .is_none_or(|t| now.saturating_duration_since(t) >= ERROR_LOG_INTERVAL);
        if bad_total > self.bad_reported && due {
            out.push(DeviceEvent::BadFrames {
                new: bad_total - self.bad_reported,
                total: bad_total,
            });
            self.bad_reported = bad_total;
            self.last_bad_log = Some(now);
        }
        for e in &out {
            self.log(e);
        }
        out
    }

    fn log(&self, event: &DeviceEvent) {
        let (role, port) = (self.role.as_str(), self.port.as_str());
        match event {
            DeviceEvent::Down { state, reason } => {
                tracing::warn!(device = role, %port, state = ?state, %reason, "device link down")
            }
            DeviceEvent::Up { down_for } => tracing::info!(
                device = role,
                %port,
                down_secs = down_for.as_secs_f64(),
                "device streaming again"
            ),
            DeviceEvent::BadFrames { new, total } => tracing::warn!(
                device = role,
                %port,
                bad_frames = new,
                bad_frames_total = total,
                "device sent damaged frames (CRC or framing errors; dropped)"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outage_is_logged_once_and_its_end_once() {
        let t0 = Instant::now();
        let mut ev = DeviceEvents::new(DeviceRole::LeftShoe, "pty".into());
        assert!(ev.observe(t0, LinkState::Connecting, 0, None).is_empty());
        assert!(
            ev.observe(t0, LinkState::Streaming, 0, None).is_empty(),
            "first start is not a reconnect"
        );
        let down = ev.observe(t0, LinkState::Disconnected, 0, Some("port closed"));
        assert_eq!(
            down,
            vec![DeviceEvent::Down {
                state: LinkState::Disconnected,
                reason: "port closed".into()
            }]
        );
        // 100 failing reopen attempts: silent.
        for i in 0..100 {
            let t = t0 + Duration::from_millis(100 * i);
            assert!(ev.observe(t, LinkState::Connecting, 0, None).is_empty());
            assert!(ev
                .observe(t, LinkState::Disconnected, 0, Some("no such port"))
                .is_empty());
        }
        let up = ev.observe(t0 + Duration::from_secs(12), LinkState::Streaming, 0, None);
        assert_eq!(
            up,
            vec![DeviceEvent::Up {
                down_for: Duration::from_secs(12)
            }]
        );
        assert!(ev
            .observe(t0 + Duration::from_secs(13), LinkState::Streaming, 0, None)
            .is_empty());
    }

    #[test]
    fn bad_frame_bursts_are_rate_limited() {
        let t0 = Instant::now();
        let mut ev = DeviceEvents::new(DeviceRole::RightImu, "pty".into());
        let mut lines = 0;
        // 3,356 bad frames spread over 30 s of streaming: one line per 10 s at most.
        for i in 0..3000u64 {
            let t = t0 + Duration::from_millis(10 * i);
            let bad = i * 3356 / 3000;
            lines += ev
                .observe(t, LinkState::Streaming, bad, None)
                .iter()
                .filter(|e| matches!(e, DeviceEvent::BadFrames { .. }))
                .count();
        }
        assert!((2..=3).contains(&lines), "{lines} bad-frame lines in 30 s");
        // The counts add up: what was reported plus what is pending equals the total.
        let later = ev.observe(
            t0 + Duration::from_secs(60),
            LinkState::Streaming,
            3356,
            None,
        );
        match later.as_slice() {
            [DeviceEvent::BadFrames { total, .. }] => assert_eq!(*total, 3356),
            other => panic!("expected one bad-frame line, got {other:?}"),
        }
    }
}
