//! Per-device clock sync: offset and drift of the device clock against host time.
//!
//! Model: a sample stamped `d` (device ms) arrives at host time
//! `h = d + offset + drift * (d - d0) + latency`, with `latency >= 0` and random (Bluetooth
//! buffering, OS scheduling). The lower envelope of `h - d` is the clock relation plus the
//! smallest transport latency. We take the minimum of `h - d` in each block of
//! [`ClockSync::BLOCK_MS`] device milliseconds (a running min-filter), and fit a line through
//! the last [`ClockSync::MAX_BLOCKS`] block minima by least squares (slope = drift). A sample is
//! then placed at `d + fitted_offset(d)`, never later than its own arrival. This is the
//! convex-envelope idea of NTP/PTP-style software clock sync, simplified to a min-per-block
//! regression.
//!
//! A device clock that jumps backwards (reboot) or more than [`ClockSync::RESET_JUMP_MS`]
//! forward resets the estimate.

use std::collections::VecDeque;

/// Offset and drift estimator for one device.
#[derive(Debug, Clone, Default)]
pub struct ClockSync {
    last_raw: Option<u32>,
    /// Unwrapped device time of the last sample (ms).
    dev_ms: f64,
    /// Reference for the regression: first host-minus-device difference seen (ms).
    y0: Option<f64>,
    /// Closed blocks: (device ms at the block's minimum, min(h - d) - y0).
    blocks: VecDeque<(f64, f64)>,
    /// Block in progress: (block start device ms, device ms at min, min(h - d) - y0).
    current: Option<(f64, f64, f64)>,
    /// Fitted line: (x_mean, y_mean, slope) in (device ms, ms).
    fit: Option<(f64, f64, f64)>,
}

impl ClockSync {
    /// Device ms per min-filter block.
    pub const BLOCK_MS: f64 = 1000.0;
    /// Blocks in the regression window (one minute).
    pub const MAX_BLOCKS: usize = 60;
    /// Closed blocks needed before a slope (drift) is fitted and reported.
    pub const MIN_BLOCKS_FOR_DRIFT: usize = 8;
    /// A forward jump of the device clock larger than this resets the estimate (ms).
    pub const RESET_JUMP_MS: f64 = 60_000.0;

    pub fn new() -> Self {
        Self::default()
    }

    /// Forget everything (device rebooted or replaced).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Record a sample stamped `device_ms` that arrived at `host_ms` and return its estimated
    /// host time (ms, same epoch as `host_ms`).
    pub fn observe(&mut self, device_ms: u32, host_ms: f64) -> f64 {
        if let Some(last) = self.last_raw {
            let delta = device_ms.wrapping_sub(last);
            // u32 ms wraps after 49.7 days; a "delta" over half the range is a backward step.
            if delta >= 0x8000_0000 || f64::from(delta) > Self::RESET_JUMP_MS {
                self.reset();
            }
        }
        match self.last_raw {
            None => self.dev_ms = f64::from(device_ms),
            Some(last) => self.dev_ms += f64::from(device_ms.wrapping_sub(last)),
        }
        self.last_raw = Some(device_ms);
        let d = self.dev_ms;
        let y0 = *self.y0.get_or_insert(host_ms - d);
        let y = host_ms - d - y0;
        self.add_to_block(d, y);
        let offset = self.offset_rel(d).unwrap_or(y);
        (d + y0 + offset).min(host_ms)
    }

    fn add_to_block(&mut self, d: f64, y: f64) {
        match self.current {
            Some((start, _, _)) if d - start >= Self::BLOCK_MS => {
                if let Some((_, dm, ym)) = self.current.take() {
                    self.blocks.push_back((dm, ym));
                    if self.blocks.len() > Self::MAX_BLOCKS {
                        self.blocks.pop_front();
                    }
                    self.refit();
                }
                self.current = Some((d, d, y));
            }
            Some((start, _, ym)) if y < ym => self.current = Some((start, d, y)),
            Some(_) => {}
            None => self.current = Some((d, d, y)),
        }
    }

    fn refit(&mut self) {
        let n = self.blocks.len() as f64;
        if self.blocks.is_empty() {
            self.fit = None;
            return;
        }
        let xm = self.blocks.iter().map(|b| b.0).sum::<f64>() / n;
        let ym = self.blocks.iter().map(|b| b.1).sum::<f64>() / n;
        let sxx: f64 = self.blocks.iter().map(|b| (b.0 - xm).powi(2)).sum();
        let sxy: f64 = self.blocks.iter().map(|b| (b.0 - xm) * (b.1 - ym)).sum();
        if self.blocks.len() < Self::MIN_BLOCKS_FOR_DRIFT || sxx <= 0.0 {
            // Too short a baseline for a slope: a plain min-filter over the blocks so far.
            let (dm, ymin) =
                self.blocks
                    .iter()
                    .fold((0.0, f64::MAX), |a, b| if b.1 < a.1 { *b } else { a });
            self.fit = Some((dm, ymin, 0.0));
            return;
        }
        self.fit = Some((xm, ym, sxy / sxx));
    }

    /// Offset relative to y0 at device time `d`: the fitted line, lowered to the current
    /// block's minimum if that is below it (a new lower envelope point).
    fn offset_rel(&self, d: f64) -> Option<f64> {
        let fitted = self.fit.map(|(xm, ym, slope)| ym + slope * (d - xm));
        let cur = self.current.map(|c| c.2);
        match (fitted, cur) {
            (Some(f), Some(c)) => Some(f.min(c)),
            (Some(f), None) => Some(f),
            (None, c) => c,
        }
    }

    /// Current estimate of host minus device clock (ms) at the last sample.
    pub fn offset_ms(&self) -> Option<f64> {
        let y0 = self.y0?;
        Some(y0 + self.offset_rel(self.dev_ms)?)
    }

    /// Estimated drift of the device clock against host (ppm; + = device clock slow, so host
    /// minus device grows). Needs [`Self::MIN_BLOCKS_FOR_DRIFT`] closed blocks.
    pub fn drift_ppm(&self) -> Option<f64> {
        if self.blocks.len() < Self::MIN_BLOCKS_FOR_DRIFT {
            return None;
        }
        self.fit.map(|(_, _, slope)| slope * 1e6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Exp};

    /// A device whose clock starts at `boot_ms` and runs `drift_ppm` slow against the host;
    /// samples every 10 device ms; transport latency = 2 ms + exponential(mean 8 ms).
    #[test]
    fn recovers_a_known_offset_and_drift_through_jitter() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(11);
        let jitter = Exp::new(1.0 / 8.0).expect("rate");
        let host0 = 1.765e12;
        let boot_ms = 3_000_000.0;
        let drift_ppm = 80.0;
        let min_latency = 2.0;
        let mut sync = ClockSync::new();
        let mut worst_late = 0.0f64;
        for k in 0..6000u32 {
            let dev = boot_ms + f64::from(k) * 10.0;
            // true host time at which the device took the sample
            let host_true = host0 + (dev - boot_ms) * (1.0 + drift_ppm * 1e-6);
            let arrival = host_true
                + min_latency
                + jitter.sample(&mut rng)
                + if rng.random_bool(0.02) { 60.0 } else { 0.0 };
            let est = sync.observe(dev.floor() as u32, arrival);
            if k > 1000 {
                // placed at true time + minimal latency, within the 1 ms clock resolution
                let err = est - (host_true + min_latency);
                worst_late = worst_late.max(err.abs());
            }
        }
        let drift = sync.drift_ppm().expect("drift after a minute");
        assert!((drift - drift_ppm).abs() < 5.0, "drift {drift} ppm");
        assert!(worst_late < 1.5, "placement error {worst_late} ms");
        let off = sync.offset_ms().expect("offset");
        let expected = host0 - boot_ms + 6000.0 * 10.0 * drift_ppm * 1e-6 + min_latency;
        assert!((off - expected).abs() < 1.5, "offset {off} vs {expected}");
    }

    #[test]
    fn device_reboot_resets_the_estimate() {
        let mut sync = ClockSync::new();
        for k in 0..1500u32 {
            sync.observe(100_000 + k * 10, 1e12 + f64::from(k) * 10.0);
        }
        assert!(sync.drift_ppm().is_some());
        // device rebooted: its clock starts near zero again
        let est = sync.observe(5, 1e12 + 16000.0);
        assert!((est - (1e12 + 16000.0)).abs() < 1e-6);
        assert!(sync.drift_ppm().is_none());
    }

    /// Samples taken every 10 ms, delivered 0-20 ms late (uniform): once two blocks are
    /// closed, each placement is within 1 ms of the moment the sample was taken, while the
    /// arrival times scatter over 20 ms. (Returning the arrival time would fail this; the
    /// `min(arrival)` clamp alone cannot make it pass.)
    #[test]
    fn placement_removes_the_transport_jitter() {
        let mut sync = ClockSync::new();
        let mut rng = rand::rngs::SmallRng::seed_from_u64(5);
        let mut worst_ms = 0.0f64;
        let mut arrival_late_sum_ms = 0.0;
        let mut n = 0.0;
        for k in 0..3000u32 {
            let taken = 5e11 + f64::from(k) * 10.0;
            let arrival = taken + rng.random_range(0.0..20.0);
            let est = sync.observe(k * 10, arrival);
            if k >= 200 {
                worst_ms = worst_ms.max((est - taken).abs());
                arrival_late_sum_ms += arrival - taken;
                n += 1.0;
            }
        }
        assert!(
            worst_ms < 1.0,
            "placement {worst_ms} ms from the sampling time"
        );
        let mean_late_ms = arrival_late_sum_ms / n;
        assert!(
            (mean_late_ms - 10.0).abs() < 1.0,
            "the arrivals were jittered by {mean_late_ms} ms on average"
        );
    }
}
