//! Per-frame CPU times of the dashboard, kept for the last [`FRAME_STATS_WINDOW`] frames so a
//! browser test or benchmark reads their distribution from the test hook instead of sampling
//! one value now and then.
//!
//! Two times per frame, both in ms: eframe's `cpu_usage` and the dashboard's own UI code
//! (`Dashboard::ui`, measured around the call); and per frame the stream frames the Live
//! history took in (`intake`: 0 while paused), so a benchmark can split the frame cost into a
//! fixed part and a part per sample taken in (BENCHMARKS.md, "Live frame CPU").
//!
//! What `cpu_usage` is (eframe 0.37, `web/events.rs` `paint_if_needed`): a stopwatch on
//! `performance.now()` (coarsened by the browser, 0.1 ms in Chromium) around
//! `AppRunner::logic` and `AppRunner::paint` of one repaint. `logic`: input, the whole egui pass
//! (the app's `logic` and `ui`, so also the test hook published from there), platform output,
//! tessellation. `paint`: texture and vertex/index buffer uploads, the render pass and
//! `Queue::submit` (on WebGL2 that is where wgpu issues the GL calls), present. Not in it: the
//! websocket message handlers (frame decoding runs outside the repaint), the browser's own
//! rasterising (the GPU process, SwiftShader without a GPU), compositing, garbage collection.
//! It is wall time, so on a loaded machine it includes time the main thread waited for a core.
//! The app reads it from `Frame::info` one repaint late (the previous repaint's value).

use std::collections::VecDeque;

/// Frames kept.
pub const FRAME_STATS_WINDOW: usize = 240;

/// Ring of per-frame times.
#[derive(Debug, Clone, Default)]
pub struct FrameStats {
    cpu_ms: VecDeque<f64>,
    ui_ms: VecDeque<f64>,
    intake: VecDeque<f64>,
}

/// Distribution of one time over the window (ms).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Summary {
    pub n: usize,
    pub median_ms: f64,
    pub p90_ms: f64,
    pub max_ms: f64,
}

fn push(ring: &mut VecDeque<f64>, value: f64) {
    if !value.is_finite() {
        return;
    }
    if ring.len() >= FRAME_STATS_WINDOW {
        ring.pop_front();
    }
    ring.push_back(value);
}

/// Nearest-rank quantile `q` (0..1) of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn summary(ring: &VecDeque<f64>) -> Option<Summary> {
    let mut sorted: Vec<f64> = ring.iter().copied().collect();
    if sorted.is_empty() {
        return None;
    }
    sorted.sort_by(f64::total_cmp);
    Some(Summary {
        n: sorted.len(),
        median_ms: quantile(&sorted, 0.5),
        p90_ms: quantile(&sorted, 0.9),
        max_ms: sorted[sorted.len() - 1],
    })
}

impl FrameStats {
    /// eframe's CPU time of a frame (ms).
    pub fn push_cpu_ms(&mut self, ms: f64) {
        push(&mut self.cpu_ms, ms);
    }

    /// The dashboard's UI code of a frame (ms).
    pub fn push_ui_ms(&mut self, ms: f64) {
        push(&mut self.ui_ms, ms);
    }

    /// Stream frames (each one sample per leg) the Live history took in during a frame.
    pub fn push_intake(&mut self, frames: u64) {
        push(&mut self.intake, frames as f64);
    }

    pub fn cpu(&self) -> Option<Summary> {
        summary(&self.cpu_ms)
    }

    pub fn ui(&self) -> Option<Summary> {
        summary(&self.ui_ms)
    }

    /// Distribution of [`FrameStats::push_intake`] (in frames, not ms: the `_ms` fields of the
    /// summary are counts here).
    pub fn intake(&self) -> Option<Summary> {
        summary(&self.intake)
    }

    /// Forgets every frame (e.g. after a view or size change, to measure only the new one).
    pub fn clear(&mut self) {
        self.cpu_ms.clear();
        self.ui_ms.clear();
        self.intake.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_the_last_frames_only() {
        let mut stats = FrameStats::default();
        assert_eq!(stats.cpu(), None);
        for i in 0..FRAME_STATS_WINDOW + 10 {
            stats.push_cpu_ms(if i < 10 {
                1000.0
            } else {
                (i % 10) as f64 + 1.0
            });
        }
        stats.push_cpu_ms(f64::NAN);
        let s = stats.cpu().expect("frames");
        assert_eq!(s.n, FRAME_STATS_WINDOW);
        assert_eq!(s.max_ms, 10.0, "the old slow frames left the window");
        assert_eq!(s.median_ms, 5.0);
        assert_eq!(s.p90_ms, 9.0);
        for frames in [0, 2, 2, 250] {
            stats.push_intake(frames);
        }
        let intake = stats.intake().expect("intake");
        assert_eq!((intake.n, intake.median_ms, intake.max_ms), (4, 2.0, 250.0));
        stats.clear();
        assert_eq!(stats.cpu(), None);
        assert_eq!(stats.intake(), None);
    }
}
