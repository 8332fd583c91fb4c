//! The 100 Hz frame assembler: one frame for both legs from four independently clocked
//! devices.
//!
//! Ticks sit on multiples of [`AssemblerConfig::period_ms`] of host time. Per device, tick
//! `T` takes the earliest not yet used sample whose synced host time lies within
//! `T +- tolerance_ms`; older samples are discarded. Taking samples in order keeps one sample
//! per tick while the device runs at the tick rate; a slower device leaves a tick empty (a
//! gap, `None`), a faster one loses a sample. Nothing is interpolated or repeated.
//!
//! A tick is emitted as soon as every device that is currently streaming (a sample arrived in
//! the last `expect_window_ms`) either has its sample for the tick or has already sent a later
//! one; at the latest `max_wait_ms` after the tick's window closed. So the frame leaves the
//! moment its last device sample arrives, and a dead device delays nothing for long.

use std::collections::VecDeque;

use crate::sample::{role_index, AssembledFrame, DeviceSample, SampleData};

/// Most samples held per device while waiting for their tick (2 s at 100 Hz).
pub const MAX_PENDING: usize = 200;

/// Assembler settings (ms of host time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssemblerConfig {
    pub period_ms: f64,
    pub tolerance_ms: f64,
    pub max_wait_ms: f64,
    pub expect_window_ms: f64,
}

impl Default for AssemblerConfig {
    fn default() -> Self {
        AssemblerConfig {
            period_ms: 10.0,
            tolerance_ms: 7.5,
            max_wait_ms: 50.0,
            expect_window_ms: 250.0,
        }
    }
}

/// Counters of the assembler.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssemblerStats {
    pub frames: u64,
    /// Device slots left empty (sum over devices).
    pub gaps: u64,
    /// Samples discarded: late (their tick was already out) or surplus.
    pub discarded: u64,
}

/// Assembles [`DeviceSample`]s into [`AssembledFrame`]s.
#[derive(Debug)]
pub struct FrameAssembler {
    cfg: AssemblerConfig,
    first_tick: Option<i64>,
    next_tick: i64,
    pending: [VecDeque<DeviceSample>; 4],
    latest_t: [Option<f64>; 4],
    last_arrival: [Option<f64>; 4],
    stats: AssemblerStats,
}

impl FrameAssembler {
    pub fn new(cfg: AssemblerConfig) -> Self {
        FrameAssembler {
            cfg,
            first_tick: None,
            next_tick: 0,
            pending: Default::default(),
            latest_t: [None; 4],
            last_arrival: [None; 4],
            stats: AssemblerStats::default(),
        }
    }

    pub fn stats(&self) -> AssemblerStats {
        self.stats
    }

    fn tick_ms(&self, tick: i64) -> f64 {
        tick as f64 * self.cfg.period_ms
    }

    /// Add a sample (samples of one device must come in time order).
    pub fn push(&mut self, s: DeviceSample) {
        let i = role_index(s.role);
        if self.first_tick.is_none() {
            let t = (s.t_host_ms / self.cfg.period_ms).round() as i64;
            self.first_tick = Some(t);
            self.next_tick = t;
        }
        // The device is streaming even when this sample comes too late for its tick: record
        // the arrival first. Otherwise a device whose samples happen to arrive just after the
        // other three would never count as streaming, every tick would leave without waiting
        // for it, and all its later samples would be discarded too (a gap that never heals).
        self.last_arrival[i] = Some(s.arrival_host_ms);
        if s.t_host_ms < self.tick_ms(self.next_tick) - self.cfg.tolerance_ms {
            self.stats.discarded += 1;
            return;
        }
        self.latest_t[i] = Some(self.latest_t[i].map_or(s.t_host_ms, |t| t.max(s.t_host_ms)));
        self.pending[i].push_back(s);
        // A device stamped far ahead of the others (bad clock) must not grow memory.
        while self.pending[i].len() > MAX_PENDING {
            self.pending[i].pop_front();
            self.stats.discarded += 1;
        }
    }

    /// Host time by which the next tick will be emitted even if devices are missing.
    pub fn next_deadline_ms(&self) -> Option<f64> {
        self.first_tick?;
        Some(self.tick_ms(self.next_tick) + self.cfg.tolerance_ms + self.cfg.max_wait_ms)
    }

    fn role_ready(&self, i: usize, tick_ms: f64, now_ms: f64) -> bool {
        let streaming =
            self.last_arrival[i].is_some_and(|a| now_ms - a <= self.cfg.expect_window_ms);
        if !streaming {
            return true;
        }
        let tol = self.cfg.tolerance_ms;
        let has_candidate = self.pending[i]
            .iter()
            .any(|s| (s.t_host_ms - tick_ms).abs() <= tol);
        let passed = self.latest_t[i].is_some_and(|t| t > tick_ms + tol);
        has_candidate || passed
    }

    /// Emit every tick that is complete or past its deadline at host time `now_ms`.
    pub fn poll(&mut self, now_ms: f64, mut emit: impl FnMut(AssembledFrame)) {
        let Some(first) = self.first_tick else { return };
        loop {
            let tick_ms = self.tick_ms(self.next_tick);
            let deadline = tick_ms + self.cfg.tolerance_ms + self.cfg.max_wait_ms;
            let all_ready = (0..4).all(|i| self.role_ready(i, tick_ms, now_ms));
            if !(all_ready || now_ms >= deadline) {
                return;
            }
            // Do not run ahead of time when nothing is streaming.
            if now_ms < tick_ms - self.cfg.tolerance_ms {
                return;
            }
            let frame = self.take_tick(self.next_tick, (self.next_tick - first) as u64);
            self.next_tick += 1;
            emit(frame);
        }
    }

    fn take_tick(&mut self, tick: i64, seq: u64) -> AssembledFrame {
        let tick_ms = self.tick_ms(tick);
        let tol = self.cfg.tolerance_ms;
        let mut slots: [Option<SampleData>; 4] = [None; 4];
        for (i, slot) in slots.iter_mut().enumerate() {
            let q = &mut self.pending[i];
            while q.front().is_some_and(|s| s.t_host_ms < tick_ms - tol) {
                q.pop_front();
                self.stats.discarded += 1;
            }
            if q.front().is_some_and(|s| s.t_host_ms <= tick_ms + tol) {
                *slot = q.pop_front().map(|s| s.data);
            }
            if slot.is_none() {
                self.stats.gaps += 1;
            }
        }
        self.stats.frames += 1;
        let imu = |d: Option<SampleData>| match d {
            Some(SampleData::Imu(s)) => Some(s),
            _ => None,
        };
        let shoe = |d: Option<SampleData>| match d {
            Some(SampleData::Shoe(s)) => Some(s),
            _ => None,
        };
        AssembledFrame {
            seq,
            t_host_ms: tick_ms,
            left_imu: imu(slots[0]),
            right_imu: imu(slots[1]),
            left_shoe: shoe(slots[2]),
            right_shoe: shoe(slots[3]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::{ImuSample, ShoeSample};
    use gaitcast_wire::DeviceRole;

    fn sample(role: DeviceRole, t: f64, value: f64) -> DeviceSample {
        let data = match role {
            DeviceRole::LeftImu | DeviceRole::RightImu => SampleData::Imu(ImuSample {
                euler_deg: [0.0, 0.0, value],
                ..Default::default()
            }),
            _ => SampleData::Shoe(ShoeSample { counts: [value; 4] }),
        };
        DeviceSample {
            role,
            t_host_ms: t,
            arrival_host_ms: t + 3.0,
            data,
        }
    }

    #[test]
    fn marks_gaps_and_never_repeats_a_sample() {
        let mut asm = FrameAssembler::new(AssemblerConfig::default());
        let mut frames = Vec::new();
        let t0 = 1_000_000.0;
        for k in 0..100 {
            let t = t0 + f64::from(k) * 10.0;
            for role in DeviceRole::ALL {
                // the right shoe loses ticks 40..=49; the left IMU has a +3 ms phase
                if role == DeviceRole::RightShoe && (40..50).contains(&k) {
                    continue;
                }
                let dt = if role == DeviceRole::LeftImu {
                    3.0
                } else {
                    0.0
                };
                asm.push(sample(role, t + dt, f64::from(k)));
            }
            asm.poll(t + 4.0, |f| frames.push(f));
        }
        asm.poll(t0 + 2000.0, |f| frames.push(f));
        assert!(frames.len() >= 100);
        for (i, f) in frames.iter().enumerate() {
            assert_eq!(f.seq, i as u64, "consecutive seq");
        }
        for f in &frames[..100] {
            let k = f.seq as f64;
            let pitch = f.left_imu.map(|s| s.euler_deg[2]);
            assert_eq!(pitch, Some(k), "frame {} took its own tick's sample", f.seq);
            let rs = f.right_shoe.map(|s| s.counts[0]);
            if (40..50).contains(&f.seq) {
                assert_eq!(rs, None, "gap at {}", f.seq);
            } else {
                assert_eq!(rs, Some(k));
            }
        }
        // after the streams end, frames keep coming but every slot is a gap
        assert!(frames[100..].iter().all(|f| f.present() == 0));
    }

    #[test]
    fn emits_as_soon_as_the_last_device_arrives() {
        let mut asm = FrameAssembler::new(AssemblerConfig::default());
        let t = 5_000.0;
        let mut out = Vec::new();
        // prime: all four devices streaming
        for role in DeviceRole::ALL {
            asm.push(sample(role, t, 1.0));
        }
        asm.poll(t + 1.0, |f| out.push(f));
        assert_eq!(out.len(), 1);
        for role in &DeviceRole::ALL[..3] {
            asm.push(sample(*role, t + 10.0, 2.0));
        }
        asm.poll(t + 11.0, |f| out.push(f));
        assert_eq!(out.len(), 1, "waits for the fourth streaming device");
        asm.push(sample(DeviceRole::RightShoe, t + 10.0, 2.0));
        asm.poll(t + 11.5, |f| out.push(f));
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].present(), 4);
    }

    #[test]
    fn a_slow_device_leaves_gaps_a_fast_one_loses_samples() {
        let mut asm = FrameAssembler::new(AssemblerConfig::default());
        let mut frames = Vec::new();
        // left IMU at 1 % slow (period 10.1 ms), right IMU 1 % fast, for 10 s
        for k in 0..1000 {
            asm.push(sample(
                DeviceRole::LeftImu,
                f64::from(k) * 10.1,
                f64::from(k),
            ));
            asm.push(sample(
                DeviceRole::RightImu,
                f64::from(k) * 9.9,
                f64::from(k),
            ));
            asm.poll(f64::from(k) * 9.9, |f| frames.push(f));
        }
        asm.poll(20_000.0, |f| frames.push(f));
        let left = frames.iter().filter(|f| f.left_imu.is_some()).count();
        let right = frames.iter().filter(|f| f.right_imu.is_some()).count();
        assert_eq!(left, 1000, "every slow sample is used once");
        let ticks_in_right_span = (999.0 * 9.9 / 10.0) as usize + 1;
        assert!(
            right <= ticks_in_right_span + 1 && right + 15 >= ticks_in_right_span,
            "{right}"
        );
        let mut seen = std::collections::HashSet::new();
        for f in &frames {
            if let Some(s) = f.left_imu {
                assert!(seen.insert(s.euler_deg[2] as i64), "sample used twice");
            }
        }
    }

    #[test]
    fn a_device_that_always_arrives_last_is_waited_for_from_the_start() {
        // Three devices stamped 6 ms after each tick arrive at once; the fourth is stamped just
        // after the tick but always arrives 9.6 ms later, after the other three. The assembler
        // must count it as streaming and wait for it, not leave it out of every frame.
        let mut asm = FrameAssembler::new(AssemblerConfig::default());
        let mut frames = Vec::new();
        for k in 0..300 {
            let tick = f64::from(k) * 10.0;
            for role in [
                DeviceRole::LeftImu,
                DeviceRole::RightImu,
                DeviceRole::LeftShoe,
            ] {
                asm.push(sample(role, tick + 6.0, f64::from(k)));
            }
            asm.poll(tick + 6.0, |f| frames.push(f));
            let mut late = sample(DeviceRole::RightShoe, tick + 0.4, f64::from(k));
            late.arrival_host_ms = tick + 9.6;
            asm.push(late);
            asm.poll(tick + 9.6, |f| frames.push(f));
        }
        let tail = &frames[frames.len() / 2..];
        let complete = tail.iter().filter(|f| f.present() == 4).count();
        assert!(
            complete * 10 >= tail.len() * 9,
            "{complete} of {} frames complete",
            tail.len()
        );
    }
}
