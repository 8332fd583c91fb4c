//! `gaitcast serve --lsl` (cargo feature `lsl`): one Lab Streaming Layer outlet per leg, so
//! LabRecorder records gaitcast on one clock with EMG, EEG, motion capture and force plates.
//!
//! Streams `gaitcast_left` and `gaitcast_right`, type `Gait`, nominal rate 100 Hz, `double64`
//! samples. Channel 0 is `seq` (the frame number; a gap in it is a lost frame), then every
//! per-leg channel of the samples row in vocabulary order ([`gaitcast_wire::channels`]:
//! IMU, forces tared and raw, phase and rate, prediction now and forecast ahead with their
//! sd, aligned forecast, heel strike and toe-off), gaps as NaN. The stream's XML description
//! holds `<channels><channel><label/><unit/><type/></channel>...</channels>` with the
//! samples.csv column names (`left_tibia_angle_deg`) and the vocabulary's units, plus the
//! forecast horizon.
//!
//! Timestamps: a frame's host time (ms since the Unix epoch) is already the device clocks
//! synchronised to the host (crates/devices `ClockSync`); it is mapped to the LSL clock
//! (`lsl::local_clock`, a monotonic clock in s) by the offset between the two clocks read
//! when the sample is pushed: `stamp = t_ms / 1000 + (local_clock() - unix_now_s)`.
//!
//! liblsl objects are not `Send`: the outlets live on their own named thread
//! (`gaitcast-lsl`), fed by a [`crate::live_out`] queue (drop newest when full, counted and
//! logged once a second). liblsl runs its own (unnamed, C++) network threads.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use gaitcast_recording::RowBuilder;
use gaitcast_wire::channels::{column_name, leg_channels, Group};
use gaitcast_wire::Leg;
use lsl::ExPushable as _;

use crate::live_out::{live_queue, log_dropped, LiveFeed, LiveFrame, LiveTap};

/// Stream type of the outlets.
pub const STREAM_TYPE: &str = "Gait";

/// LSL stream name of a leg's outlet.
pub fn stream_name(leg: Leg) -> String {
    format!("gaitcast_{}", leg.as_str())
}

/// Channel labels and units of a leg's stream, in sample order: `seq`, then the leg's
/// samples columns.
pub fn stream_channels(leg: Leg) -> Vec<(String, &'static str, &'static str)> {
    let mut v = vec![("seq".to_string(), "frames", "Index")];
    for c in leg_channels() {
        let kind = match c.group {
            Group::Imu => "IMU",
            Group::Force => "Force",
            Group::Estimate => "Estimate",
            Group::Event => "Event",
        };
        v.push((column_name(leg, &c.name), c.unit, kind));
    }
    v
}

/// The running outlets. [`LslOutput::stop`] (or drop) ends them.
pub struct LslOutput {
    streams: Vec<String>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Starts the outlets on their thread; returns once they exist (or why they could not).
pub fn start(horizon_ms: f64) -> anyhow::Result<(LslOutput, LiveTap)> {
    let (tap, feed) = live_queue("lsl");
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<Vec<String>, String>>();
    let thread = {
        let stop = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("gaitcast-lsl".into())
            .spawn(move || {
                let outlets = match Outlets::new(horizon_ms) {
                    Ok(o) => o,
                    Err(e) => {
                        let _caller_waits = ready_tx.send(Err(format!("{e:#}")));
                        return;
                    }
                };
                if ready_tx.send(Ok(outlets.describe())).is_err() {
                    return; // the caller gave up
                }
                push_loop(&feed, outlets, &stop);
            })
            .context("could not start the LSL thread")?
    };
    let streams = ready_rx
        .recv()
        .context("the LSL thread ended before creating its outlets")?
        .map_err(|e| anyhow::anyhow!("could not create the LSL outlets: {e}"))?;
    for s in &streams {
        tracing::info!(stream = %s, "LSL outlet published");
    }
    Ok((
        LslOutput {
            streams,
            stop,
            thread: Some(thread),
        },
        tap,
    ))
}

impl LslOutput {
    /// The streams, described in words.
    pub fn describe(&self) -> Vec<String> {
        self.streams.clone()
    }

    /// Ends the thread (and with it the outlets).
    pub fn stop(mut self) {
        self.stop_thread();
    }

    fn stop_thread(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _logged_if_panicked = gaitcast_wire::sync::join(t);
        }
    }
}

impl Drop for LslOutput {
    fn drop(&mut self) {
        self.stop_thread();
    }
}

struct Outlets {
    /// `[left, right]`.
    outlets: [lsl::StreamOutlet; 2],
    names: [String; 2],
    rows: RowBuilder,
    values: Vec<Option<f64>>,
    samples: [Vec<f64>; 2],
    channels_per_leg: usize,
}

impl Outlets {
    fn new(horizon_ms: f64) -> anyhow::Result<Self> {
        let [left, right] = Leg::BOTH.map(|leg| outlet(leg, horizon_ms));
        let channels_per_leg = leg_channels().len();
        Ok(Self {
            outlets: [left?, right?],
            names: Leg::BOTH.map(stream_name),
            rows: RowBuilder::new(horizon_ms, gaitcast_wire::FRAME_RATE_HZ),
            values: Vec::new(),
            samples: [
                Vec::with_capacity(channels_per_leg + 1),
                Vec::with_capacity(channels_per_leg + 1),
            ],
            channels_per_leg,
        })
    }

    fn describe(&self) -> Vec<String> {
        self.names
            .iter()
            .map(|n| {
                format!(
                    "{n} (type {STREAM_TYPE}, {} channels, {} Hz)",
                    self.channels_per_leg + 1,
                    gaitcast_wire::FRAME_RATE_HZ
                )
            })
            .collect()
    }

    fn push(&mut self, live: &LiveFrame) -> Result<(), lsl::Error> {
        let row = crate::recorder::RecordRow {
            frame: Arc::clone(&live.frame),
            imu: live.imu,
            raw: Vec::new(),
            condition: None,
        };
        // t_s (cell 0) is not sent: the LSL timestamp carries the time.
        crate::recorder::row_values(&mut self.rows, &row, live.frame.t_ms, &mut self.values);
        let stamp = live.frame.t_ms / 1000.0 + lsl_minus_unix_s();
        // Cells: t_s, seq, then each leg's channels.
        let legs = self.values.get(2..).unwrap_or(&[]);
        for (k, sample) in self.samples.iter_mut().enumerate() {
            sample.clear();
            sample.push(live.frame.seq as f64);
            let start = k * self.channels_per_leg;
            let cells = legs
                .get(start..start + self.channels_per_leg)
                .unwrap_or(&[]);
            sample.extend(cells.iter().map(|v| v.unwrap_or(f64::NAN)));
            self.outlets[k].push_sample_ex(&*sample, stamp, true)?;
        }
        Ok(())
    }
}

/// One leg's outlet with its channel description.
fn outlet(leg: Leg, horizon_ms: f64) -> anyhow::Result<lsl::StreamOutlet> {
    let channels = stream_channels(leg);
    let name = stream_name(leg);
    let count = u32::try_from(channels.len()).context("channel count")?;
    let mut info = lsl::StreamInfo::new(
        &name,
        STREAM_TYPE,
        count,
        gaitcast_wire::FRAME_RATE_HZ,
        lsl::ChannelFormat::Double64,
        &format!("gaitcast-{}", leg.as_str()),
    )
    .map_err(|e| anyhow::anyhow!("stream info of {name}: {e:?}"))?;
    let mut desc = info.desc();
    desc.append_child_value("manufacturer", "gaitcast");
    desc.append_child_value("leg", leg.as_str());
    desc.append_child_value("forecast_horizon_ms", &horizon_ms.to_string());
    let mut xml_channels = desc.append_child("channels");
    for (label, unit, kind) in &channels {
        let mut ch = xml_channels.append_child("channel");
        ch.append_child_value("label", label);
        ch.append_child_value("unit", unit);
        ch.append_child_value("type", kind);
    }
    lsl::StreamOutlet::new(&info, 0, 360).map_err(|e| anyhow::anyhow!("outlet {name}: {e:?}"))
}

/// The LSL clock minus the Unix time now (s).
fn lsl_minus_unix_s() -> f64 {
    lsl::local_clock() - gaitcast_wire::now_ms() / 1000.0
}

fn push_loop(feed: &LiveFeed, mut outlets: Outlets, stop: &AtomicBool) {
    let mut last_check = Instant::now();
    let mut reported_drops = 0;
    let mut push_errors = 0u64;
    while !stop.load(Ordering::Relaxed) {
        match feed.frames.recv_timeout(Duration::from_millis(100)) {
            Ok(frame) => {
                if let Err(e) = outlets.push(&frame) {
                    push_errors += 1;
                    if push_errors == 1 {
                        tracing::warn!(error = ?e, "LSL push failed");
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if last_check.elapsed() >= Duration::from_secs(1) {
            last_check = Instant::now();
            log_dropped("lsl", feed, &mut reported_drops);
        }
    }
    if push_errors > 0 {
        tracing::warn!(push_errors, "LSL pushes failed");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_are_seq_then_the_legs_columns_with_units() {
        let ch = stream_channels(Leg::Right);
        assert_eq!(ch.len(), leg_channels().len() + 1);
        assert_eq!(ch[0].0, "seq");
        assert_eq!(ch[1], ("right_tibia_angle_deg".to_string(), "deg", "IMU"));
        assert!(ch
            .iter()
            .any(|c| c.0 == "right_heel_pred_sd_counts" && c.1 == "counts"));
    }
}
