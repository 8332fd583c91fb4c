//! The gait emulator (docs/emulator.md): four emulated devices that speak the real protocol.
//!
//! - [`GaitSynth`] (from the pure `gaitcast_gait` crate) synthesises both legs' signals for a
//!   [`GaitCondition`].
//! - [`EmulatorEngine`] turns them into the bytes four devices would send (each with its own
//!   clock offset and drift, sequence numbers, hello frames, 16/12-bit quantisation) and
//!   applies link faults (garbage, dropout, unplug). Deterministic for a seed.
//! - [`EmulatorControl`] is the shared handle the server's `POST /api/emulator` drives.
//! - [`pty`] runs the engine in real time over pty pairs; [`generate_frames`] (re-exported from
//!   `gaitcast_gait`) produces assembled frames offline, faster than real time.

pub mod pty;

use std::sync::{Arc, Mutex};

use gaitcast_wire::{DeviceRole, EmulatorFaults, EmulatorRequest, Leg};
use rand::{Rng, SeedableRng};

use crate::protocol::{
    encode_frame, standard_layout, DeviceKind, Frame, Hello, ImuRaw, Payload, ShoeRaw,
};
use crate::sample::{role_index, role_leg};
pub use gaitcast_gait::synth::{
    ConditionError, ConditionKind, GaitCondition, GaitSynth, LegFaults, PRELOAD_COUNTS, SLIP_DEG,
};
pub use gaitcast_gait::{generate_frames, FrameGenerator};

/// Sample period of every emulated device, in its own clock (ms).
pub const SAMPLE_PERIOD_MS: u32 = gaitcast_wire::FRAME_PERIOD_MS as u32;
/// Hello frame interval (device ms).
pub const HELLO_PERIOD_MS: u32 = 1000;
/// Firmware strings the emulated devices announce.
pub const IMU_FIRMWARE: &str = "gaitcast-emu-imu 1.0.0";
pub const SHOE_FIRMWARE: &str = "gaitcast-emu-shoe 1.0.0";

/// Fraction of frames lost while the dropout fault is on.
pub const DROPOUT_FRACTION: f64 = 0.3;
/// Probability per frame of a garbage burst while the garbage fault is on, and burst length.
pub const GARBAGE_PROBABILITY: f64 = 0.1;
pub const GARBAGE_MAX_BYTES: usize = 40;

/// The emulator's settings: condition and per-device faults.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct EmulatorState {
    pub condition: GaitCondition,
    /// Faults per device, in [`DeviceRole::ALL`] order.
    pub faults: [EmulatorFaults; 4],
}

impl EmulatorState {
    pub fn faults(&self, role: DeviceRole) -> &EmulatorFaults {
        &self.faults[role_index(role)]
    }

    /// Physical faults of a leg, from its IMU's and shoe's fault flags.
    pub fn leg_faults(&self, leg: Leg) -> LegFaults {
        let (imu, shoe) = match leg {
            Leg::Left => (DeviceRole::LeftImu, DeviceRole::LeftShoe),
            Leg::Right => (DeviceRole::RightImu, DeviceRole::RightShoe),
        };
        let fi = self.faults(imu);
        let fs = self.faults(shoe);
        LegFaults {
            slip_deg: if fi.slip { SLIP_DEG } else { 0.0 },
            preload_counts: if fs.preload { PRELOAD_COUNTS } else { [0.0; 4] },
            foot_off_ground: fi.foot_off_ground || fs.foot_off_ground,
        }
    }

    /// Apply a `POST /api/emulator` request: absent fields stay; `faults` replaces the faults
    /// of `device` (or of every device when `device` is absent).
    pub fn apply(&mut self, req: &EmulatorRequest) -> Result<(), ConditionError> {
        if req.condition.is_some() || req.speed_mph.is_some() || req.grade_pct.is_some() {
            let name = req
                .condition
                .clone()
                .unwrap_or_else(|| self.condition.name().to_string());
            let cur = self.condition;
            let treadmill = cur.kind != ConditionKind::Stairs;
            // Keep the treadmill speed across level/incline; keep the grade within a condition.
            let speed = req.speed_mph.or(treadmill.then_some(cur.speed_mph));
            let same = name.trim().eq_ignore_ascii_case(cur.name());
            let grade = req
                .grade_pct
                .or((treadmill && same).then_some(cur.grade_pct));
            self.condition = GaitCondition::from_parts(&name, speed, grade)?;
        }
        if let Some(f) = &req.faults {
            match req.device {
                Some(role) => self.faults[role_index(role)] = f.clone(),
                None => self.faults = std::array::from_fn(|_| f.clone()),
            }
        }
        Ok(())
    }
}

/// Shared handle to a running emulator's settings (cheap to clone).
#[derive(Debug, Clone, Default)]
pub struct EmulatorControl {
    inner: Arc<Mutex<(u64, EmulatorState)>>,
}

impl EmulatorControl {
    pub fn new(state: EmulatorState) -> Self {
        EmulatorControl {
            inner: Arc::new(Mutex::new((0, state))),
        }
    }

    /// Current settings.
    pub fn state(&self) -> EmulatorState {
        gaitcast_wire::sync::lock(&self.inner, "emulator settings")
            .1
            .clone()
    }

    /// Apply a request atomically; returns the new settings, or why it was refused (nothing
    /// changes then).
    pub fn apply(&self, req: &EmulatorRequest) -> Result<EmulatorState, ConditionError> {
        let mut g = gaitcast_wire::sync::lock(&self.inner, "emulator settings");
        let mut next = g.1.clone();
        next.apply(req)?;
        g.0 += 1;
        g.1 = next.clone();
        Ok(next)
    }

    /// Replace the settings.
    pub fn set(&self, state: EmulatorState) {
        let mut g = gaitcast_wire::sync::lock(&self.inner, "emulator settings");
        g.0 += 1;
        g.1 = state;
    }

    /// (version, settings): the version changes on every update.
    pub fn versioned(&self) -> (u64, EmulatorState) {
        gaitcast_wire::sync::lock(&self.inner, "emulator settings").clone()
    }
}

/// One emulated device's clock and counters.
#[derive(Debug, Clone)]
struct EmulatedDevice {
    role: DeviceRole,
    kind: DeviceKind,
    device_id: u8,
    /// Device clock at engine time 0 (ms since its boot).
    boot_ms: u32,
    /// + = device clock slow against true time (ppm).
    drift_ppm: f64,
    /// Next sample number (device ticks every SAMPLE_PERIOD_MS of its own clock).
    k: u64,
    seq: u16,
    next_hello_ms: u32,
    rng: rand::rngs::SmallRng,
}

impl EmulatedDevice {
    fn new(role: DeviceRole, seed: u64) -> Self {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(
            seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (role_index(role) as u64 + 1),
        );
        let boot_ms = rng.random_range(2_000..600_000);
        let drift_ppm = rng.random_range(-60.0..60.0);
        EmulatedDevice {
            role,
            kind: DeviceKind::of_role(role),
            device_id: role_index(role) as u8,
            boot_ms,
            drift_ppm,
            k: 0,
            seq: rng.random(),
            next_hello_ms: boot_ms,
            rng,
        }
    }

    fn device_ms(&self) -> u32 {
        self.boot_ms
            .wrapping_add((self.k * u64::from(SAMPLE_PERIOD_MS)) as u32)
    }

    /// True time (s since engine start) of the next sample: the device's 10 ms ticks last
    /// 10 * (1 + drift) true ms when its clock runs slow.
    fn next_time_s(&self) -> f64 {
        let phase_s = f64::from(self.device_id) * 0.0007; // devices are not phase-locked
        phase_s + self.k as f64 * f64::from(SAMPLE_PERIOD_MS) * 1e-3 * (1.0 + self.drift_ppm * 1e-6)
    }
}

/// Bytes one device sends at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceBytes {
    pub role: DeviceRole,
    /// True time of the sample (s since engine start).
    pub t_s: f64,
    pub bytes: Vec<u8>,
    /// Whether this device is unplugged now (the bytes are then empty).
    pub unplugged: bool,
}

/// Deterministic producer of the four devices' byte streams.
#[derive(Debug)]
pub struct EmulatorEngine {
    synth: GaitSynth,
    devices: Vec<EmulatedDevice>,
    control: EmulatorControl,
    seen_version: Option<u64>,
    state: EmulatorState,
}

impl EmulatorEngine {
    /// An engine for `roles` driven by `control`, with everything random drawn from `seed`.
    pub fn new(roles: &[DeviceRole], control: EmulatorControl, seed: u64) -> Self {
        let state = control.state();
        let synth = GaitSynth::new(state.condition, seed);
        let devices = roles
            .iter()
            .map(|&r| EmulatedDevice::new(r, seed))
            .collect();
        let mut engine = EmulatorEngine {
            synth,
            devices,
            control,
            seen_version: None,
            state,
        };
        engine.sync_control();
        engine
    }

    pub fn control(&self) -> &EmulatorControl {
        &self.control
    }

    /// Device clock offset (device ms at time 0) and drift (ppm) of a role, for tests.
    pub fn device_clock(&self, role: DeviceRole) -> Option<(u32, f64)> {
        self.devices
            .iter()
            .find(|d| d.role == role)
            .map(|d| (d.boot_ms, d.drift_ppm))
    }

    fn sync_control(&mut self) {
        let (version, state) = self.control.versioned();
        if self.seen_version == Some(version) {
            return;
        }
        self.seen_version = Some(version);
        self.synth.set_condition(state.condition);
        for leg in Leg::BOTH {
            self.synth.set_faults(leg, state.leg_faults(leg));
        }
        self.state = state;
    }

    /// True time (s) of the next sample of any device.
    pub fn next_time_s(&self) -> Option<f64> {
        self.devices
            .iter()
            .map(EmulatedDevice::next_time_s)
            .min_by(f64::total_cmp)
    }

    /// Produce the next device's bytes (the device whose sample is due first).
    pub fn step(&mut self) -> Option<DeviceBytes> {
        self.sync_control();
        let i = (0..self.devices.len()).min_by(|&a, &b| {
            self.devices[a]
                .next_time_s()
                .total_cmp(&self.devices[b].next_time_s())
        })?;
        let t_s = self.devices[i].next_time_s();
        let role = self.devices[i].role;
        let faults = self.state.faults(role).clone();
        let leg = role_leg(role);
        let data = {
            let dev = &mut self.devices[i];
            match dev.kind {
                DeviceKind::Imu => {
                    Payload::Imu(ImuRaw::from_sample(&self.synth.imu(leg, t_s, &mut dev.rng)))
                }
                DeviceKind::Shoe => Payload::Shoe(ShoeRaw::from_sample(&self.synth.shoe(
                    leg,
                    t_s,
                    &mut dev.rng,
                ))),
            }
        };
        let dev = &mut self.devices[i];
        let device_ms = dev.device_ms();
        let mut bytes = Vec::with_capacity(64);
        if faults.unplug {
            dev.k += 1;
            dev.seq = dev.seq.wrapping_add(1);
            return Some(DeviceBytes {
                role,
                t_s,
                bytes,
                unplugged: true,
            });
        }
        if device_ms.wrapping_sub(dev.next_hello_ms) < 0x8000_0000 {
            let firmware = match dev.kind {
                DeviceKind::Imu => IMU_FIRMWARE,
                DeviceKind::Shoe => SHOE_FIRMWARE,
            };
            let hello = Frame {
                kind: dev.kind,
                device_id: dev.device_id,
                seq: dev.seq,
                device_ms,
                payload: Payload::Hello(Hello {
                    firmware: firmware.to_string(),
                    channels: standard_layout(dev.kind),
                }),
            };
            bytes.extend(encode_frame(&hello));
            dev.next_hello_ms = device_ms.wrapping_add(HELLO_PERIOD_MS);
        }
        let frame = Frame {
            kind: dev.kind,
            device_id: dev.device_id,
            seq: dev.seq,
            device_ms,
            payload: data,
        };
        let dropped = faults.dropout && dev.rng.random_bool(DROPOUT_FRACTION);
        if faults.garbage && dev.rng.random_bool(GARBAGE_PROBABILITY) {
            let n = dev.rng.random_range(1..=GARBAGE_MAX_BYTES);
            bytes.extend((0..n).map(|_| dev.rng.random::<u8>()));
        }
        if !dropped {
            bytes.extend(encode_frame(&frame));
        }
        dev.k += 1;
        dev.seq = dev.seq.wrapping_add(1);
        Some(DeviceBytes {
            role,
            t_s,
            bytes,
            unplugged: false,
        })
    }
}

#[cfg(test)]
mod tests;
