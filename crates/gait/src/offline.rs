//! Assembled frames of emulated walking computed offline (no devices, no clocks, no
//! threads), faster than real time.

use gaitcast_wire::{Leg, FRAME_PERIOD_MS, FRAME_RATE_HZ};
use rand::SeedableRng;

use crate::registers::{ImuRaw, ShoeRaw};
use crate::sample::AssembledFrame;
use crate::synth::{GaitCondition, GaitSynth};

/// Assembled frames (one per tick of [`FRAME_RATE_HZ`]) of emulated walking, computed offline (no devices, no clocks):
/// each frame's samples are taken at the tick time and quantised exactly as the devices would
/// (16-bit BNO055 registers, 12-bit shoe counts). `t_host_ms` starts at 0. The same
/// `(condition, seed)` always gives the same frames.
pub fn generate_frames(
    condition: GaitCondition,
    minutes: f64,
    seed: u64,
) -> impl Iterator<Item = AssembledFrame> {
    FrameGenerator::new(condition, seed)
        .take((minutes.max(0.0) * 60.0 * FRAME_RATE_HZ).round() as usize)
}

/// Offline frame source behind [`generate_frames`]; its synthesizer can be changed mid-stream
/// (condition changes, faults).
#[derive(Debug)]
pub struct FrameGenerator {
    synth: GaitSynth,
    rngs: [rand::rngs::SmallRng; 4],
    seq: u64,
}

impl FrameGenerator {
    pub fn new(condition: GaitCondition, seed: u64) -> Self {
        FrameGenerator {
            synth: GaitSynth::new(condition, seed),
            rngs: std::array::from_fn(|i| {
                rand::rngs::SmallRng::seed_from_u64(seed ^ (0x5EED_0000 + i as u64))
            }),
            seq: 0,
        }
    }

    pub fn synth_mut(&mut self) -> &mut GaitSynth {
        &mut self.synth
    }
}

impl Iterator for FrameGenerator {
    type Item = AssembledFrame;

    fn next(&mut self) -> Option<AssembledFrame> {
        let t_s = self.seq as f64 / FRAME_RATE_HZ;
        let [r0, r1, r2, r3] = &mut self.rngs;
        let left_imu = ImuRaw::from_sample(&self.synth.imu(Leg::Left, t_s, r0)).to_sample();
        let right_imu = ImuRaw::from_sample(&self.synth.imu(Leg::Right, t_s, r1)).to_sample();
        let left_shoe = ShoeRaw::from_sample(&self.synth.shoe(Leg::Left, t_s, r2)).to_sample();
        let right_shoe = ShoeRaw::from_sample(&self.synth.shoe(Leg::Right, t_s, r3)).to_sample();
        let frame = AssembledFrame {
            seq: self.seq,
            t_host_ms: self.seq as f64 * FRAME_PERIOD_MS,
            left_imu: Some(left_imu),
            right_imu: Some(right_imu),
            left_shoe: Some(left_shoe),
            right_shoe: Some(right_shoe),
        };
        self.seq += 1;
        Some(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_deterministic_per_seed_on_the_register_grid_and_counted_by_duration() {
        let a: Vec<AssembledFrame> = generate_frames(GaitCondition::default(), 0.1, 7).collect();
        let b: Vec<AssembledFrame> = generate_frames(GaitCondition::default(), 0.1, 7).collect();
        let c: Vec<AssembledFrame> = generate_frames(GaitCondition::default(), 0.1, 8).collect();
        assert_eq!(a.len(), 600, "6 s at the frame rate");
        assert_eq!(a, b, "same seed, same frames");
        assert_ne!(a, c, "another seed, other frames");
        for (k, f) in a.iter().enumerate() {
            assert_eq!(f.seq, k as u64);
            assert_eq!(f.present(), 4);
            let imu = f.left_imu.expect("left imu");
            let shoe = f.right_shoe.expect("right shoe");
            // 1/16 deg and whole 12-bit counts: what the devices send.
            for e in imu.euler_deg {
                assert_eq!((e * 16.0).fract(), 0.0, "euler {e} off the 1/16 deg grid");
            }
            for n in shoe.counts {
                assert!(n.fract() == 0.0 && (0.0..=4095.0).contains(&n), "count {n}");
            }
        }
        assert!((a[599].t_host_ms - 5990.0).abs() < 1e-9);
    }
}
