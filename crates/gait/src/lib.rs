//! The pure gait generator shared by the devices' emulator, the offline experiments and the
//! tests, without serial ports or threads (no I/O; deterministic for a seed).
//!
//! - [`sample`]: the physical sample types (BNO055 IMU, four-sensor shoe), the assembled
//!   frame of both legs, and the mounting convention that turns an IMU sample into the
//!   sagittal angle, sagittal rate and frontal tilt.
//! - [`synth`]: [`GaitSynth`] synthesises both legs' signals for a [`GaitCondition`]
//!   (docs/emulator.md gives the shapes, the numbers and their sources).
//! - [`registers`]: quantisation to the devices' registers (16-bit BNO055, 12-bit shoe).
//! - [`offline`]: [`generate_frames`], assembled frames at [`gaitcast_wire::FRAME_RATE_HZ`]
//!   computed faster than real time.

pub mod offline;
pub mod registers;
pub mod sample;
pub mod synth;

pub use offline::{generate_frames, FrameGenerator};
pub use registers::{ImuRaw, ShoeRaw};
pub use sample::{
    frontal_tilt_deg, fused_sagittal_angle_deg, sagittal_gyro_dps, AssembledFrame, ImuSample,
    ShoeSample,
};
pub use synth::{ConditionError, ConditionKind, GaitCondition, GaitSynth, LegFaults};
