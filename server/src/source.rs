//! Where frames come from: the small internal interface between the device layer and the
//! pipeline, so the pipeline, hub and recorder do not depend on how frames are produced
//! (in-process emulator, hardware from a devices file, or a test source).

use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::time::Duration;

use gaitcast_wire::{DeviceHealth, EmulatorRequest};

/// Frames queued between the source and the pipeline thread (2.5 s at 100 Hz). A source
/// whose queue is full drops the frame and counts it (it never blocks its readers).
pub const SOURCE_QUEUE_FRAMES: usize = 256;

/// One tibia IMU reading, already reduced to what the pipeline uses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuInput {
    /// Sagittal tibia angle (deg), + = distal shank forward.
    pub angle_deg: f64,
    /// Sagittal angular velocity (deg/s).
    pub sag_gyro_dps: f64,
    /// Frontal-plane tilt (deg).
    pub tilt_frontal_deg: f64,
    /// Raw gyro, sensor axes (deg/s).
    pub gyro_dps: [f64; 3],
    /// Raw accelerometer, sensor axes, gravity included (m/s^2).
    pub acc_ms2: [f64; 3],
}

/// One leg's inputs in one frame; `None` = gap (device gave nothing for this frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegInput {
    pub imu: Option<ImuInput>,
    /// Shoe readings before tare, [`gaitcast_wire::SHOE_SENSORS`] order (12-bit counts).
    pub shoe_raw_counts: Option<[f64; 4]>,
}

/// One device frame exactly as it came off the wire (for frames.bin): the devices crate's
/// type, used as is.
pub use gaitcast_devices::reader::RawFrame;

/// One 100 Hz frame for both legs, from the source.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SourceFrame {
    /// Sequence number since source start (gaps are lost frames).
    pub seq: u64,
    /// Host time of the frame (ms since the Unix epoch).
    pub t_host_ms: f64,
    /// `[left, right]`.
    pub legs: [LegInput; 2],
    /// Raw device frames received for this frame, when the source exposes them.
    pub raw: Vec<RawFrame>,
}

/// Why a source request failed.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("this frame source ({0}) is not an emulator: emulator controls do not apply")]
    NotEmulated(String),
    #[error("emulator request refused: {0}")]
    Refused(String),
}

/// A running frame source. Frames arrive on the receiver returned next to it.
pub trait FrameSource: Send + Sync {
    /// `emulator`, `devices:<file>`, ...
    fn describe(&self) -> String;
    /// Health of each device.
    fn health(&self) -> Vec<DeviceHealth>;
    /// Applies emulator settings (condition, speed, grade, faults).
    fn control(&self, request: &EmulatorRequest) -> Result<(), SourceError>;
    /// Stops producing frames (readers end; the frame receiver then disconnects).
    fn stop(&self);
}

/// The pipeline's end of a source: it pulls frames on the pipeline thread, so a source can
/// convert its own frames there without an extra thread hop.
pub trait FrameReceiver: Send {
    /// The next frame, waiting at most `timeout`.
    fn recv_timeout(&mut self, timeout: Duration) -> Result<SourceFrame, RecvTimeoutError>;
}

impl FrameReceiver for Receiver<SourceFrame> {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<SourceFrame, RecvTimeoutError> {
        Receiver::recv_timeout(self, timeout)
    }
}

/// A started source: its handle and the bounded frame queue it fills.
pub struct StartedSource {
    pub handle: Arc<dyn FrameSource>,
    pub frames: Box<dyn FrameReceiver>,
}

/// Starts a custom source given the sending half of the bounded frame queue.
pub type SourceFactory =
    Arc<dyn Fn(SyncSender<SourceFrame>) -> anyhow::Result<Arc<dyn FrameSource>> + Send + Sync>;

/// Starts `factory` on a new bounded queue of [`SOURCE_QUEUE_FRAMES`].
pub fn start_custom(factory: &SourceFactory) -> anyhow::Result<StartedSource> {
    let (tx, frames) = std::sync::mpsc::sync_channel(SOURCE_QUEUE_FRAMES);
    let handle = factory(tx)?;
    Ok(StartedSource {
        handle,
        frames: Box::new(frames),
    })
}
