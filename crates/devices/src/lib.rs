//! Device protocol, serial readers, clock sync, the frame assembler and the emulated devices
//! (the gait signals themselves come from the pure `gaitcast_gait` crate).
//!
//! - [`protocol`]: the COBS + CRC-16 binary protocol (docs/protocol.md) and its streaming
//!   decoder; [`text`]: the configured CSV text-line format.
//! - [`config`]: the devices TOML file.
//! - [`clock`]: per-device clock offset/drift estimation; [`assembler`]: one 100 Hz frame for
//!   both legs with gaps marked.
//! - [`sample`]: the physical sample types and the mounting convention.

pub mod assembler;
pub mod clock;
pub mod config;
pub mod protocol;
pub mod sample;
pub mod text;

pub use assembler::{AssemblerConfig, FrameAssembler};
pub use clock::ClockSync;
pub use config::{DeviceConfig, DevicesConfig, WireFormat};
pub use sample::{
    frontal_tilt_deg, fused_sagittal_angle_deg, sagittal_gyro_dps, AssembledFrame, DeviceSample,
    ImuSample, SampleData, ShoeSample,
};
pub mod acquisition;
pub mod emulator;
pub mod events;
pub mod probe;
pub mod reader;

pub use acquisition::{spawn_devices, Acquisition, AcquisitionConfig, DeviceSource};
pub use emulator::{generate_frames, EmulatorControl, EmulatorState, GaitCondition};
