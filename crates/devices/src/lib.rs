//! Device protocol, serial readers, clock sync, the 100 Hz frame assembler and the gait
//! emulator.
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
    frontal_tilt_deg, sagittal_angle_deg, sagittal_gyro_dps, AssembledFrame, DeviceSample,
    ImuSample, SampleData, ShoeSample,
};
pub mod emulator;
pub mod events;
pub mod hub;
pub mod probe;
pub mod reader;

pub use emulator::{generate_frames, EmulatorControl, EmulatorState, GaitCondition};
pub use hub::{spawn_devices, DeviceHub, DeviceSource, HubConfig};
