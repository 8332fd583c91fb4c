//! Live outputs besides the dashboard (the Foxglove WebSocket server, [`crate::foxglove_out`],
//! and the Lab Streaming Layer outlet, `crate::lsl_out`): what the pipeline hands them and
//! how, without ever waiting for them.
//!
//! The pipeline thread [`LiveTap::offer`]s every frame to each output's bounded queue of
//! [`LIVE_QUEUE_FRAMES`]. Drop policy: when an output's queue is full (its thread fell more
//! than 2 s behind) the NEW frame is dropped and counted ([`LiveTap::dropped`]); the output's
//! thread logs the count. The pipeline never blocks on an output: `offer` is one `try_send`.
//!
//! Each output runs on its own named thread that turns a [`LiveFrame`] into the recording's
//! samples row ([`crate::recorder::row_values`]: the same channels, names and units as
//! samples.csv and session.mcap, `gaitcast_wire::channels`) and sends it on.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::Arc;

use gaitcast_wire::Frame;

use crate::source::ImuInput;

/// Frames queued between the pipeline and one live output (2 s at 100 Hz).
pub const LIVE_QUEUE_FRAMES: usize = 200;

/// One pipeline frame for a live output: the wire frame plus what it does not carry.
#[derive(Debug, Clone)]
pub struct LiveFrame {
    pub frame: Arc<Frame>,
    /// Raw IMU axes, `[left, right]` (`None` = gap).
    pub imu: [Option<ImuInput>; 2],
    /// Condition recognised by a model library, if one is live.
    pub condition: Option<Arc<str>>,
}

/// The pipeline's end of one live output's queue.
#[derive(Debug)]
pub struct LiveTap {
    name: &'static str,
    tx: SyncSender<LiveFrame>,
    dropped: Arc<AtomicU64>,
}

/// The output thread's end: frames, and the count of frames the pipeline dropped.
#[derive(Debug)]
pub struct LiveFeed {
    pub frames: Receiver<LiveFrame>,
    pub dropped: Arc<AtomicU64>,
}

/// A bounded queue of [`LIVE_QUEUE_FRAMES`] for the output called `name`.
pub fn live_queue(name: &'static str) -> (LiveTap, LiveFeed) {
    let (tx, frames) = std::sync::mpsc::sync_channel(LIVE_QUEUE_FRAMES);
    let dropped = Arc::new(AtomicU64::new(0));
    (
        LiveTap {
            name,
            tx,
            dropped: Arc::clone(&dropped),
        },
        LiveFeed { frames, dropped },
    )
}

impl LiveTap {
    /// Queues `frame` for the output; never blocks. A full queue drops `frame` (counted); a
    /// stopped output is ignored.
    pub fn offer(&self, frame: LiveFrame) {
        match self.tx.try_send(frame) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// The output's name (`foxglove`, `lsl`).
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Frames dropped because the output's queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Logs newly dropped frames of an output (at most once per call; callers call it about once
/// a second). `reported` is the count already logged.
pub fn log_dropped(name: &str, feed: &LiveFeed, reported: &mut u64) {
    let now = feed.dropped.load(Ordering::Relaxed);
    if now > *reported {
        tracing::warn!(
            output = name,
            dropped_frames = now - *reported,
            total_dropped_frames = now,
            "a live output fell behind: frames dropped"
        );
        *reported = now;
    }
}

/// Time of `frame` since `first_ms` (s), the `t_s` of the live outputs.
pub fn t_s(frame: &Frame, first_ms: f64) -> f64 {
    (frame.t_ms - first_ms) / 1000.0
}

/// The live outputs a server runs (`--foxglove-port`, `--lsl`).
#[derive(Default)]
pub struct LiveOutputs {
    pub foxglove: Option<crate::foxglove_out::FoxgloveOutput>,
    #[cfg(feature = "lsl")]
    pub lsl: Option<crate::lsl_out::LslOutput>,
}

impl LiveOutputs {
    /// Starts the outputs `config` asks for (on the current tokio runtime); returns them and
    /// the queues the pipeline feeds.
    pub async fn start(
        config: &crate::ServeConfig,
        source: &Arc<dyn crate::source::FrameSource>,
    ) -> anyhow::Result<(Self, Vec<LiveTap>)> {
        let mut outputs = Self::default();
        let mut taps = Vec::new();
        if let Some(spec) = config.foxglove {
            let (fox, tap) =
                crate::foxglove_out::start(spec, Arc::clone(source), config.horizon_ms).await?;
            outputs.foxglove = Some(fox);
            taps.push(tap);
        }
        #[cfg(feature = "lsl")]
        if config.lsl {
            let (lsl, tap) = crate::lsl_out::start(config.horizon_ms)?;
            outputs.lsl = Some(lsl);
            taps.push(tap);
        }
        Ok((outputs, taps))
    }

    /// Where the Foxglove server listens, if it runs.
    pub fn foxglove_addr(&self) -> Option<std::net::SocketAddr> {
        self.foxglove.as_ref().map(|f| f.addr)
    }

    /// The LSL streams published (`name (type, channels, rate)`), if any.
    pub fn lsl_streams(&self) -> Vec<String> {
        #[cfg(feature = "lsl")]
        if let Some(l) = &self.lsl {
            return l.describe();
        }
        Vec::new()
    }

    /// Stops every output (after the pipeline stopped feeding them).
    pub async fn stop(self) {
        if let Some(f) = self.foxglove {
            f.stop().await;
        }
        #[cfg(feature = "lsl")]
        if let Some(l) = self.lsl {
            l.stop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u64) -> LiveFrame {
        LiveFrame {
            frame: Arc::new(Frame {
                seq,
                ..Default::default()
            }),
            imu: [None, None],
            condition: None,
        }
    }

    #[test]
    fn a_full_queue_drops_the_new_frame_and_counts_it() {
        let (tap, feed) = live_queue("test");
        for seq in 0..(LIVE_QUEUE_FRAMES as u64 + 7) {
            tap.offer(frame(seq));
        }
        assert_eq!(tap.dropped(), 7);
        let got: Vec<u64> = feed.frames.try_iter().map(|f| f.frame.seq).collect();
        assert_eq!(got, (0..LIVE_QUEUE_FRAMES as u64).collect::<Vec<_>>());
        let mut reported = 0;
        log_dropped("test", &feed, &mut reported);
        assert_eq!(reported, 7);
        drop(feed);
        tap.offer(frame(1000)); // a stopped output: ignored, not counted
        assert_eq!(tap.dropped(), 7);
    }
}
