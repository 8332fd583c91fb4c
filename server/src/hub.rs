//! Fan-out of pipeline frames to websocket clients.
//!
//! Each client owns a bounded queue ([`ClientQueue`]). [`Hub::publish`] never blocks: when a
//! client's queue is full its OLDEST frame is dropped and counted, so a slow or dead client
//! loses frames but never stalls the pipeline or the other clients. Low-rate messages (health,
//! training progress, recording state) go through a bounded broadcast channel; a client that
//! lags behind it skips the messages it missed.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};

use gaitcast_wire::{Frame, ServerMsg};
use tokio::sync::{broadcast, Notify};

/// Capacity of the low-rate event channel (messages).
const EVENT_CAPACITY: usize = 256;

/// One client's bounded frame queue.
pub struct ClientQueue {
    frames: Mutex<VecDeque<Arc<Frame>>>,
    capacity_frames: usize,
    /// Frames dropped since the last [`ClientQueue::drain`].
    dropped: AtomicU64,
    /// Frames dropped since the client connected.
    dropped_total: AtomicU64,
    notify: Notify,
}

impl ClientQueue {
    fn new(capacity_frames: usize) -> Self {
        Self {
            frames: Mutex::new(VecDeque::with_capacity(capacity_frames)),
            capacity_frames: capacity_frames.max(1),
            dropped: AtomicU64::new(0),
            dropped_total: AtomicU64::new(0),
            notify: Notify::new(),
        }
    }

    /// Appends a frame, dropping the oldest when full. Never blocks for longer than the
    /// queue's short critical section.
    fn push(&self, frame: Arc<Frame>) {
        let mut dropped_now = 0;
        {
            let mut frames = gaitcast_wire::sync::lock(&self.frames, "client queue");
            while frames.len() >= self.capacity_frames {
                frames.pop_front();
                dropped_now += 1;
            }
            frames.push_back(frame);
        }
        if dropped_now > 0 {
            self.dropped.fetch_add(dropped_now, Ordering::Relaxed);
            self.dropped_total.fetch_add(dropped_now, Ordering::Relaxed);
        }
        self.notify.notify_one();
    }

    /// Takes every queued frame and the count dropped since the previous drain.
    pub fn drain(&self) -> (Vec<Arc<Frame>>, u64) {
        let frames = gaitcast_wire::sync::lock(&self.frames, "client queue")
            .drain(..)
            .collect();
        (frames, self.dropped.swap(0, Ordering::Relaxed))
    }

    /// Waits until a frame was pushed since the last wait (a push while nobody waits is kept).
    pub async fn wait(&self) {
        self.notify.notified().await;
    }

    pub fn dropped_total(&self) -> u64 {
        self.dropped_total.load(Ordering::Relaxed)
    }
}

/// The hub: registry of client queues plus the event broadcast.
pub struct Hub {
    clients: Mutex<Vec<Weak<ClientQueue>>>,
    events: broadcast::Sender<Arc<ServerMsg>>,
    client_capacity_frames: usize,
    published: AtomicU64,
}

impl Hub {
    /// `client_capacity_frames`: per-client queue length (100 = 1 s of frames).
    pub fn new(client_capacity_frames: usize) -> Self {
        let (events, _) = broadcast::channel(EVENT_CAPACITY);
        Self {
            clients: Mutex::new(Vec::new()),
            events,
            client_capacity_frames,
            published: AtomicU64::new(0),
        }
    }

    /// Registers a client; it is unregistered when the returned queue is dropped.
    pub fn subscribe(&self) -> (Arc<ClientQueue>, broadcast::Receiver<Arc<ServerMsg>>) {
        let queue = Arc::new(ClientQueue::new(self.client_capacity_frames));
        gaitcast_wire::sync::lock(&self.clients, "websocket clients").push(Arc::downgrade(&queue));
        (queue, self.events.subscribe())
    }

    /// Offers a frame to every client. Never blocks on a client.
    pub fn publish(&self, frame: Arc<Frame>) {
        self.published.fetch_add(1, Ordering::Relaxed);
        let live: Vec<Arc<ClientQueue>> = {
            let mut clients = gaitcast_wire::sync::lock(&self.clients, "websocket clients");
            clients.retain(|w| w.strong_count() > 0);
            clients.iter().filter_map(Weak::upgrade).collect()
        };
        for client in live {
            client.push(Arc::clone(&frame));
        }
    }

    /// Sends a low-rate message to every client (ignored when nobody listens).
    pub fn event(&self, msg: ServerMsg) {
        let _no_listener_is_fine = self.events.send(Arc::new(msg));
    }

    /// Connected clients.
    pub fn client_count(&self) -> usize {
        gaitcast_wire::sync::lock(&self.clients, "websocket clients")
            .iter()
            .filter(|w| w.strong_count() > 0)
            .count()
    }

    /// Frames published since start.
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }
}

/// Keeps at most `max_rate_hz` frames per second of a client's stream (by frame time), for
/// `ClientMsg::Subscribe`. Decimated frames are not counted as dropped.
#[derive(Debug, Clone)]
pub struct Decimator {
    min_interval_ms: f64,
    last_kept_ms: Option<f64>,
}

impl Decimator {
    /// Frame period of the pipeline (ms); a rate at or above the frame rate keeps every frame.
    const FRAME_PERIOD_MS: f64 = gaitcast_wire::FRAME_PERIOD_MS;

    pub fn new(max_rate_hz: f64) -> Self {
        let mut d = Self {
            min_interval_ms: 0.0,
            last_kept_ms: None,
        };
        d.set_rate(max_rate_hz);
        d
    }

    /// Keeps every k-th frame, k = ceil(100 Hz / rate), so the rate sent is at most the rate
    /// asked. Non-finite or non-positive rates mean "everything".
    pub fn set_rate(&mut self, max_rate_hz: f64) {
        self.min_interval_ms = if max_rate_hz.is_finite() && max_rate_hz > 0.0 {
            let every_k = (1000.0 / Self::FRAME_PERIOD_MS / max_rate_hz - 1e-9)
                .ceil()
                .max(1.0);
            // Half a frame period of slack absorbs jitter in the frame times.
            (every_k - 0.5) * Self::FRAME_PERIOD_MS
        } else {
            0.0
        };
        self.last_kept_ms = None;
    }

    /// Whether to send the frame at time `t_ms`.
    pub fn keep(&mut self, t_ms: f64) -> bool {
        match self.last_kept_ms {
            Some(last) if t_ms - last < self.min_interval_ms => false,
            _ => {
                self.last_kept_ms = Some(t_ms);
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u64) -> Arc<Frame> {
        Arc::new(Frame {
            seq,
            t_ms: seq as f64 * 10.0,
            ..Default::default()
        })
    }

    #[test]
    fn full_queue_drops_oldest_and_counts() {
        let hub = Hub::new(5);
        let (q, _events) = hub.subscribe();
        for seq in 0..12 {
            hub.publish(frame(seq));
        }
        let (frames, dropped) = q.drain();
        let seqs: Vec<u64> = frames.iter().map(|f| f.seq).collect();
        assert_eq!(seqs, vec![7, 8, 9, 10, 11]);
        assert_eq!(dropped, 7);
        let (frames, dropped) = q.drain();
        assert!(frames.is_empty());
        assert_eq!(dropped, 0, "dropped count resets on drain");
        assert_eq!(q.dropped_total(), 7);
    }

    #[test]
    fn a_stuck_client_does_not_affect_another() {
        let hub = Hub::new(3);
        let (stuck, _e1) = hub.subscribe();
        let (reader, _e2) = hub.subscribe();
        let mut got = Vec::new();
        for seq in 0..100 {
            hub.publish(frame(seq));
            got.extend(reader.drain().0.iter().map(|f| f.seq));
        }
        assert_eq!(got, (0..100).collect::<Vec<_>>());
        assert_eq!(stuck.drain().1, 97);
    }

    #[test]
    fn dropped_clients_are_unregistered() {
        let hub = Hub::new(3);
        let (a, _ea) = hub.subscribe();
        {
            let (_b, _eb) = hub.subscribe();
            assert_eq!(hub.client_count(), 2);
        }
        hub.publish(frame(0));
        assert_eq!(hub.client_count(), 1);
        assert_eq!(a.drain().0.len(), 1);
    }

    #[test]
    fn decimator_keeps_the_asked_rate() {
        for (rate_hz, expected) in [
            (100.0, 100),
            (50.0, 50),
            (25.0, 25),
            (10.0, 10),
            (30.0, 25),
            (0.5, 1),
            (1000.0, 100),
        ] {
            let mut d = Decimator::new(rate_hz);
            let kept = (0..100).filter(|i| d.keep(*i as f64 * 10.0)).count();
            assert_eq!(kept, expected, "rate {rate_hz}");
        }
        let mut all = Decimator::new(0.0);
        assert!((0..10).all(|i| all.keep(i as f64 * 10.0)));
    }
}
