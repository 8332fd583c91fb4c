//! The live stream as the views see it: per-leg history rings, device health, counters.
//!
//! Fed by [`gaitcast_wire::ServerMsg::Frames`] batches (or by a session replay); it knows
//! nothing about the transport.

use gaitcast_wire::{DeviceHealth, DeviceRole, Estimate, Frame, Leg, LegFrame, LinkState};

use crate::ring::Ring;

/// Nominal stream rate (frames per second) until the server's hello says otherwise.
pub const DEFAULT_FRAME_RATE_HZ: f64 = gaitcast_wire::FRAME_RATE_HZ;
/// History lengths the user can choose (seconds).
pub const HISTORY_RANGE_SECS: std::ops::RangeInclusive<f64> = 5.0..=60.0;
/// A device with no good frame for longer than this is shown as stalled (the server's
/// watchdog uses the same 500 ms).
pub const STALL_AFTER_MS: f64 = 500.0;
/// Health records older than this (ms of browser time) are treated as unknown.
pub const HEALTH_STALE_AFTER_MS: f64 = 3000.0;

/// One leg in one frame, flattened for plotting.
#[derive(Debug, Clone, PartialEq)]
pub struct LegSample {
    pub seq: u64,
    /// Host time of the frame (ms since the Unix epoch).
    pub t_ms: f64,
    pub leg: LegFrame,
    /// Forecast horizon (ms) of `leg.predicted_ahead`.
    pub horizon_ms: f64,
}

/// The history of both legs plus what the header and device strip show.
#[derive(Debug, Clone)]
pub struct LiveState {
    pub frame_rate_hz: f64,
    pub history_secs: f64,
    pub left: Ring<LegSample>,
    pub right: Ring<LegSample>,
    pub paused: bool,
    /// Frames received since the app started (paused or not).
    pub frames_received: u64,
    /// Frames the server dropped for this client (sum of `dropped`).
    pub frames_dropped_by_server: u64,
    /// Frames missing from the `seq` sequence.
    pub seq_gaps: u64,
    last_seq: Option<u64>,
    /// Smoothed stream latency: browser now minus server `sent_ms` (ms).
    pub latency_ms: Option<f64>,
    pub devices: Vec<DeviceHealth>,
    /// Browser time (ms) of the last health message.
    pub health_received_ms: Option<f64>,
    pub active_model_id: Option<String>,
    pub force_channels: Vec<String>,
    /// Walking condition recognised by the model library; `None` with a single model.
    pub condition: Option<String>,
    /// Each expert's weight (condition, 0..1), library order.
    pub condition_weights: Vec<(String, f64)>,
}

impl Default for LiveState {
    fn default() -> Self {
        Self::new(10.0)
    }
}

impl LiveState {
    pub fn new(history_secs: f64) -> Self {
        let history_secs = clamp_history(history_secs);
        let capacity = ring_capacity(history_secs, DEFAULT_FRAME_RATE_HZ);
        Self {
            frame_rate_hz: DEFAULT_FRAME_RATE_HZ,
            history_secs,
            left: Ring::with_capacity(capacity),
            right: Ring::with_capacity(capacity),
            paused: false,
            frames_received: 0,
            frames_dropped_by_server: 0,
            seq_gaps: 0,
            last_seq: None,
            latency_ms: None,
            devices: Vec::new(),
            health_received_ms: None,
            active_model_id: None,
            force_channels: Vec::new(),
            condition: None,
            condition_weights: Vec::new(),
        }
    }

    /// Sets the history length (clamped to [`HISTORY_RANGE_SECS`]) and resizes the rings.
    pub fn set_history_secs(&mut self, history_secs: f64) {
        self.history_secs = clamp_history(history_secs);
        self.resize_rings();
    }

    pub fn set_frame_rate_hz(&mut self, frame_rate_hz: f64) {
        if frame_rate_hz.is_finite() && frame_rate_hz > 0.0 {
            self.frame_rate_hz = frame_rate_hz;
            self.resize_rings();
        }
    }

    fn resize_rings(&mut self) {
        let capacity = ring_capacity(self.history_secs, self.frame_rate_hz);
        self.left.set_capacity(capacity);
        self.right.set_capacity(capacity);
    }

    pub fn leg(&self, leg: Leg) -> &Ring<LegSample> {
        match leg {
            Leg::Left => &self.left,
            Leg::Right => &self.right,
        }
    }

    /// Takes a batch of frames; `now_ms` is browser time for the latency estimate.
    pub fn ingest(&mut self, frames: &[Frame], dropped: u64, now_ms: f64) {
        self.frames_dropped_by_server += dropped;
        for frame in frames {
            self.count_seq(frame.seq);
            self.frames_received += 1;
            if !self.paused {
                self.push_frame(frame);
            }
        }
        if let Some(last) = frames.last() {
            if last.sent_ms > 0.0 {
                self.update_latency(now_ms - last.sent_ms);
            }
        }
    }

    /// Appends a frame to the history without touching counters (used by replay too).
    pub fn push_frame(&mut self, frame: &Frame) {
        for (leg, ring) in [
            (&frame.left, &mut self.left),
            (&frame.right, &mut self.right),
        ] {
            ring.push(LegSample {
                seq: frame.seq,
                t_ms: frame.t_ms,
                leg: leg.clone(),
                horizon_ms: frame.horizon_ms,
            });
        }
    }

    fn count_seq(&mut self, seq: u64) {
        if let Some(prev) = self.last_seq {
            if seq > prev + 1 {
                self.seq_gaps += seq - prev - 1;
            }
        }
        self.last_seq = Some(seq);
    }

    fn update_latency(&mut self, sample_ms: f64) {
        const SMOOTHING: f64 = 0.1;
        self.latency_ms = Some(match self.latency_ms {
            Some(prev) => prev + SMOOTHING * (sample_ms - prev),
            None => sample_ms,
        });
    }

    pub fn set_health(&mut self, devices: Vec<DeviceHealth>, now_ms: f64) {
        self.devices = devices;
        self.health_received_ms = Some(now_ms);
    }

    /// Clears the history (e.g. when a replay starts or ends); counters are kept.
    pub fn clear_history(&mut self) {
        self.left.clear();
        self.right.clear();
    }

    /// The latest sample of `leg`, if any.
    pub fn latest(&self, leg: Leg) -> Option<&LegSample> {
        self.leg(leg).last()
    }

    /// How the device strip should show `role` at browser time `now_ms`.
    pub fn device_status(&self, role: DeviceRole, now_ms: f64) -> DeviceStatus {
        let fresh = self
            .health_received_ms
            .is_some_and(|t| now_ms - t <= HEALTH_STALE_AFTER_MS);
        if !fresh {
            return DeviceStatus::Unknown;
        }
        match self.devices.iter().find(|d| d.role == role) {
            None => DeviceStatus::Unknown,
            Some(device) => classify_device(device),
        }
    }
}

/// Traffic-light state of one device in the strip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceStatus {
    /// Streaming and seen recently.
    Ok,
    /// Still connecting.
    Connecting,
    /// Stalled, disconnected, or silent for longer than [`STALL_AFTER_MS`]: shown red.
    Alarm,
    /// No (fresh) health record.
    Unknown,
}

/// Classifies a health record: red when the link is stalled/disconnected or silent too long.
pub fn classify_device(device: &DeviceHealth) -> DeviceStatus {
    let silent = device
        .last_seen_ms_ago
        .is_some_and(|ms| ms > STALL_AFTER_MS);
    match device.state {
        LinkState::Stalled | LinkState::Disconnected => DeviceStatus::Alarm,
        LinkState::Streaming if silent => DeviceStatus::Alarm,
        LinkState::Streaming => DeviceStatus::Ok,
        LinkState::Connecting => DeviceStatus::Connecting,
    }
}

fn clamp_history(history_secs: f64) -> f64 {
    if history_secs.is_finite() {
        history_secs.clamp(*HISTORY_RANGE_SECS.start(), *HISTORY_RANGE_SECS.end())
    } else {
        10.0
    }
}

/// Ring capacity (frames) for `history_secs` at `frame_rate_hz`.
pub fn ring_capacity(history_secs: f64, frame_rate_hz: f64) -> usize {
    (history_secs * frame_rate_hz).ceil().max(1.0) as usize
}

/// Mean and sd of an optional estimate, as `(mean, sd)` (NaN when absent).
pub fn estimate_or_nan(estimate: Option<Estimate>) -> (f64, f64) {
    estimate.map_or((f64::NAN, f64::NAN), |e| (e.mean, e.sd))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u64) -> Frame {
        Frame {
            seq,
            t_ms: seq as f64 * 10.0,
            sent_ms: 0.0,
            ..Default::default()
        }
    }

    #[test]
    fn history_length_sets_ring_capacity() {
        let mut live = LiveState::new(10.0);
        assert_eq!(live.left.capacity(), 1000);
        live.set_history_secs(60.0);
        assert_eq!(live.left.capacity(), 6000);
        live.set_history_secs(1.0);
        assert_eq!(live.history_secs, 5.0, "clamped to the 5 s minimum");
        assert_eq!(live.right.capacity(), 500);
    }

    #[test]
    fn ingest_counts_gaps_and_respects_pause() {
        let mut live = LiveState::new(5.0);
        live.ingest(&[frame(1), frame(2), frame(5)], 3, 0.0);
        assert_eq!(live.frames_received, 3);
        assert_eq!(live.seq_gaps, 2);
        assert_eq!(live.frames_dropped_by_server, 3);
        assert_eq!(live.left.len(), 3);
        live.paused = true;
        live.ingest(&[frame(6)], 0, 0.0);
        assert_eq!(live.frames_received, 4);
        assert_eq!(live.left.len(), 3, "paused history does not move");
    }

    #[test]
    fn latency_is_now_minus_sent() {
        let mut live = LiveState::new(5.0);
        let mut f = frame(1);
        f.sent_ms = 1_000.0;
        live.ingest(&[f], 0, 1_025.0);
        assert_eq!(live.latency_ms, Some(25.0));
    }
}
