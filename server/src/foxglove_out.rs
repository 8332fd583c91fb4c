//! `gaitcast serve --foxglove-port PORT`: a Foxglove WebSocket server (protocol
//! `foxglove.websocket.v1`, the `foxglove` SDK crate) so Foxglove (or any client of that
//! protocol) plots the live frames.
//!
//! Channels, JSON encoded, each with a JSON Schema whose fields carry their `unit` (from the
//! channel vocabulary, `gaitcast_wire::channels`, as in session.mcap):
//! - `/{leg}/imu`, `/{leg}/force`, `/{leg}/estimate` for `leg` = `left`, `right`: one
//!   message per 100 Hz frame with `t_s`, `seq` and that group's channels of the samples row
//!   (IMU; forces tared and raw; phase, phase rate, prediction now and forecast ahead with
//!   their sd, forecast aligned to the time it is for); gaps are `null`;
//! - `/frame`: `t_s`, `seq` and the recognised `condition` (text, `null` without a model
//!   library), one message per frame;
//! - `/events`: one message per heel strike and toe-off (`leg`, `kind`);
//! - `/health`: the devices' health, once a second, one object per device role.
//!
//! `t_s` is the time since the first frame this server published (s); the log time of a
//! message is the frame's host time (ns since the Unix epoch, device clocks synchronised).
//!
//! Threads and queues: the SDK's tasks run on the server's tokio runtime; the messages are
//! built on one named thread (`gaitcast-foxglove`) fed by a [`crate::live_out`] queue (drop
//! newest when full, counted and logged once a second). A topic nobody subscribed to costs
//! nothing beyond the queue. The SDK queues up to 1024 messages per connected client and
//! drops that client's OLDEST messages when it lags. The server is read-only: it advertises
//! no client publishing, parameters or services.

use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use gaitcast_recording::mcap_sink::mcap_topic_of;
use gaitcast_recording::RowBuilder;
use gaitcast_wire::channels::{parse_column, unit_of_column};
use gaitcast_wire::{DeviceHealth, Leg};
use serde_json::{json, Map, Value};

use crate::live_out::{live_queue, log_dropped, LiveFeed, LiveFrame, LiveTap};
use crate::source::FrameSource;

/// Where the Foxglove WebSocket server listens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FoxgloveSpec {
    /// Loopback unless `--foxglove-bind` says otherwise.
    pub bind: IpAddr,
    /// 0 = any free port.
    pub port: u16,
}

/// The running Foxglove output. [`FoxgloveOutput::stop`] (or drop) ends it.
pub struct FoxgloveOutput {
    pub addr: SocketAddr,
    server: Option<foxglove::WebSocketServerHandle>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Starts the server on the current tokio runtime and its publishing thread; returns it and
/// the queue the pipeline feeds.
pub async fn start(
    spec: FoxgloveSpec,
    source: Arc<dyn FrameSource>,
    horizon_ms: f64,
) -> anyhow::Result<(FoxgloveOutput, LiveTap)> {
    let ctx = Context::new();
    let host = match spec.bind {
        IpAddr::V4(a) => a.to_string(),
        IpAddr::V6(a) => format!("[{a}]"),
    };
    let server = WebSocketServer::new()
        .name(concat!("gaitcast ", env!("CARGO_PKG_VERSION")))
        .bind(host, spec.port)
        .context(&ctx)
        .start()
        .await
        .with_context(|| {
            format!(
                "could not start the Foxglove WebSocket server on {}",
                SocketAddr::new(spec.bind, spec.port)
            )
        })?;
    let addr = SocketAddr::new(spec.bind, server.port());
    let channels = Channels::new(&ctx, horizon_ms)?;
    let (tap, feed) = live_queue("foxglove");
    let stop = Arc::new(AtomicBool::new(false));
    let thread = {
        let stop = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("gaitcast-foxglove".into())
            .spawn(move || publish_loop(&feed, channels, &*source, &stop))
            .context("could not start the Foxglove publishing thread")?
    };
    tracing::info!(%addr, "Foxglove WebSocket server listening");
    Ok((
        FoxgloveOutput {
            addr,
            server: Some(server),
            stop,
            thread: Some(thread),
        },
        tap,
    ))
}

impl FoxgloveOutput {
    /// Ends the publishing thread and the server, waiting at most 2 s for its clients.
    pub async fn stop(mut self) {
        self.stop_thread();
        if let Some(server) = self.server.take() {
            let done = server.stop();
            if tokio::time::timeout(Duration::from_secs(2), done.wait())
                .await
                .is_err()
            {
                tracing::warn!("Foxglove clients still connected after 2 s; closing anyway");
            }
        }
    }

    fn stop_thread(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _logged_if_panicked = gaitcast_wire::sync::join(t);
        }
    }
}

impl Drop for FoxgloveOutput {
    fn drop(&mut self) {
        self.stop_thread();
        if let Some(server) = self.server.take() {
            // Not awaited here: dropping the shutdown handle aborts the client tasks.
            drop(server.stop());
        }
    }
}

/// One message topic built from samples columns.
struct Topic {
    channel: Arc<RawChannel>,
    /// `(index into the row's numeric cells, JSON key with its colon)`.
    fields: Vec<(usize, String)>,
    /// Whether the message carries the frame's `condition` (`/frame`).
    condition: bool,
}

/// Every channel of the server, and the state that builds their messages.
struct Channels {
    /// The SDK context the channels and the server belong to; the server only holds it
    /// weakly, so it lives here as long as the channels.
    _context: Arc<Context>,
    topics: Vec<Topic>,
    /// `(index of the flag cell, leg, kind)` of the heel-strike and toe-off channels.
    events: Vec<(usize, Leg, &'static str)>,
    events_channel: Arc<RawChannel>,
    health_channel: Arc<RawChannel>,
    rows: RowBuilder,
    values: Vec<Option<f64>>,
    buf: Vec<u8>,
    first_ms: Option<f64>,
}

impl Channels {
    fn new(ctx: &Arc<Context>, horizon_ms: f64) -> anyhow::Result<Self> {
        let columns = crate::recorder::live_columns();
        let mut grouped: Vec<(String, Vec<(usize, String)>)> = Vec::new();
        let mut events = Vec::new();
        for (i, column) in columns.iter().enumerate() {
            if let Some((leg, c)) = parse_column(column) {
                if c.group == gaitcast_wire::channels::Group::Event {
                    let kind = if c.name == "heel_strike" {
                        "heel_strike"
                    } else {
                        "toe_off"
                    };
                    events.push((i, leg, kind));
                }
            }
            let Some((topic, field)) = mcap_topic_of(column) else {
                continue;
            };
            match grouped.iter_mut().find(|(t, _)| *t == topic) {
                Some((_, fields)) => fields.push((i, field)),
                None => grouped.push((topic, vec![(i, field)])),
            }
        }
        let mut topics = Vec::with_capacity(grouped.len());
        for (topic, fields) in grouped {
            let schema = topic_schema(&topic, &columns, &fields, horizon_ms);
            let channel = json_channel(ctx, &topic, &schema)?;
            let condition = fields.iter().any(|(_, f)| f == "condition");
            let numeric = fields
                .into_iter()
                .filter(|(_, f)| f != "condition" && f != "seq")
                .map(|(i, f)| (i, json_key(&f)))
                .collect();
            topics.push(Topic {
                channel,
                fields: numeric,
                condition,
            });
        }
        Ok(Self {
            _context: Arc::clone(ctx),
            topics,
            events,
            events_channel: json_channel(ctx, "/events", &events_schema())?,
            health_channel: json_channel(ctx, "/health", &health_schema())?,
            rows: RowBuilder::new(horizon_ms, gaitcast_wire::FRAME_RATE_HZ),
            values: Vec::with_capacity(columns.len()),
            buf: Vec::with_capacity(2048),
            first_ms: None,
        })
    }

    /// Publishes one frame on every subscribed topic.
    fn publish(&mut self, live: &LiveFrame) {
        let frame = &live.frame;
        let first_ms = *self.first_ms.get_or_insert(frame.t_ms);
        let row = crate::recorder::RecordRow {
            frame: Arc::clone(frame),
            imu: live.imu,
            raw: Vec::new(),
            condition: None,
        };
        // The aligned forecast and toe-off need every frame, subscribed or not.
        crate::recorder::row_values(&mut self.rows, &row, first_ms, &mut self.values);
        let t_s = crate::live_out::t_s(frame, first_ms);
        let meta = PartialMetadata {
            log_time: Some(log_time_ns(frame.t_ms)),
        };
        for topic in &self.topics {
            if !topic.channel.has_sinks() {
                continue;
            }
            self.buf.clear();
            write_head(&mut self.buf, t_s, frame.seq);
            for (i, key) in &topic.fields {
                self.buf.push(b',');
                self.buf.extend_from_slice(key.as_bytes());
                write_number(&mut self.buf, self.values.get(*i).copied().flatten());
            }
            if topic.condition {
                self.buf.extend_from_slice(br#","condition":"#);
                let text = live.condition.as_deref().map_or(Value::Null, |c| json!(c));
                write_value(&mut self.buf, &text);
            }
            self.buf.push(b'}');
            topic.channel.log_with_meta(&self.buf, meta);
        }
        if self.events_channel.has_sinks() {
            for (i, leg, kind) in &self.events {
                if self
                    .values
                    .get(*i)
                    .copied()
                    .flatten()
                    .is_some_and(|v| v > 0.5)
                {
                    let msg = json!({"t_s": t_s, "seq": frame.seq, "leg": leg.as_str(),
                        "kind": kind, "label": null});
                    self.events_channel
                        .log_with_meta(msg.to_string().as_bytes(), meta);
                }
            }
        }
    }

    /// Publishes the devices' health (once a second).
    fn publish_health(&mut self, devices: &[DeviceHealth]) {
        if !self.health_channel.has_sinks() {
            return;
        }
        let now_ms = gaitcast_wire::now_ms();
        let mut msg = Map::new();
        let t_s = self.first_ms.map_or(0.0, |f| (now_ms - f) / 1000.0);
        msg.insert("t_s".into(), json!(t_s));
        for d in devices {
            match serde_json::to_value(d) {
                Ok(v) => {
                    msg.insert(d.role.as_str().into(), v);
                }
                Err(e) => tracing::warn!(error = %e, "device health not serialisable"),
            }
        }
        let meta = PartialMetadata {
            log_time: Some(log_time_ns(now_ms)),
        };
        self.health_channel
            .log_with_meta(Value::Object(msg).to_string().as_bytes(), meta);
    }
}

fn publish_loop(
    feed: &LiveFeed,
    mut channels: Channels,
    source: &dyn FrameSource,
    stop: &AtomicBool,
) {
    let mut last_health = Instant::now();
    let mut reported_drops = 0;
    while !stop.load(Ordering::Relaxed) {
        match feed.frames.recv_timeout(Duration::from_millis(100)) {
            Ok(frame) => channels.publish(&frame),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if last_health.elapsed() >= Duration::from_secs(1) {
            last_health = Instant::now();
            channels.publish_health(&source.health());
            log_dropped("foxglove", feed, &mut reported_drops);
        }
    }
    tracing::debug!("Foxglove publishing thread ends");
}

/// A JSON channel with a JSON Schema.
fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema: &Value,
) -> anyhow::Result<Arc<RawChannel>> {
    let name = format!("gaitcast{}", topic.replace('/', "."));
    let data = serde_json::to_vec(schema).with_context(|| format!("schema of {topic}"))?;
    ChannelBuilder::new(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", data))
        .context(ctx)
        .build_raw()
        .with_context(|| format!("could not create the Foxglove channel {topic}"))
}

/// Nanoseconds since the Unix epoch of a host time in ms (0 before the epoch).
fn log_time_ns(t_ms: f64) -> u64 {
    let ns = (t_ms * 1e6).round();
    if ns.is_finite() && ns > 0.0 {
        ns as u64
    } else {
        0
    }
}

/// `"name":`, JSON-escaped.
fn json_key(name: &str) -> String {
    format!("{}:", Value::String(name.to_string()))
}

fn write_head(buf: &mut Vec<u8>, t_s: f64, seq: u64) {
    buf.extend_from_slice(br#"{"t_s":"#);
    write_number(buf, Some(t_s));
    buf.extend_from_slice(br#","seq":"#);
    buf.extend_from_slice(seq.to_string().as_bytes());
}

/// A number, or `null` for a gap or a non-finite value.
fn write_number(buf: &mut Vec<u8>, v: Option<f64>) {
    match v {
        Some(x) if x.is_finite() => write_value(buf, &json!(x)),
        _ => buf.extend_from_slice(b"null"),
    }
}

fn write_value(buf: &mut Vec<u8>, v: &Value) {
    if serde_json::to_writer(&mut *buf, v).is_err() {
        // Writing a Value to a Vec cannot fail; keep the message valid JSON regardless.
        buf.extend_from_slice(b"null");
    }
}

/// JSON Schema of one topic: `t_s`, `seq`, then its fields with their unit and description
/// from the channel vocabulary.
fn topic_schema(
    topic: &str,
    columns: &[String],
    fields: &[(usize, String)],
    horizon_ms: f64,
) -> Value {
    let mut props = Map::new();
    props.insert(
        "t_s".into(),
        json!({"type": "number", "unit": "s", "description": "time since the first live frame (s)"}),
    );
    props.insert(
        "seq".into(),
        json!({"type": "integer", "unit": "frames", "description": "frame number since the server started (100 per second); gaps are lost frames"}),
    );
    for (i, field) in fields {
        let column = &columns[*i];
        if field == "seq" {
            continue;
        }
        if field == "condition" {
            props.insert(
                field.clone(),
                json!({"type": ["string", "null"], "description": "walking condition recognised by the model library (null without one)"}),
            );
            continue;
        }
        let mut p = Map::new();
        p.insert("type".into(), json!(["number", "null"]));
        let unit = unit_of_column(column);
        if let Some(u) = unit {
            p.insert("unit".into(), json!(u));
        }
        let description = match parse_column(column) {
            Some((_, c)) => format!("{} ({})", c.description, c.unit),
            None => column.clone(),
        };
        p.insert("description".into(), json!(description));
        props.insert(field.clone(), Value::Object(p));
    }
    json!({
        "title": format!("gaitcast {topic}"),
        "description": format!("gaitcast live frames, 100 Hz; forecasts are {horizon_ms} ms ahead"),
        "type": "object",
        "properties": props,
    })
}

fn events_schema() -> Value {
    json!({
        "title": "gaitcast /events",
        "type": "object",
        "properties": {
            "t_s": {"type": "number", "unit": "s", "description": "time since the first live frame (s)"},
            "seq": {"type": "integer", "unit": "frames", "description": "frame number"},
            "leg": {"type": "string", "enum": ["left", "right"]},
            "kind": {"type": "string", "enum": ["heel_strike", "toe_off"]},
            "label": {"type": "null", "description": "user event label (none live)"}
        }
    })
}

/// The fields of [`DeviceHealth`] with their JSON type and unit (checked against the
/// serialised struct by a test).
const HEALTH_FIELDS: [(&str, &str, Option<&str>, &str); 15] = [
    (
        "role",
        "string",
        None,
        "left_imu, right_imu, left_shoe or right_shoe",
    ),
    ("port", "string", None, "serial port, or emulator:<role>"),
    (
        "state",
        "string",
        None,
        "connecting, streaming, stalled or disconnected",
    ),
    (
        "firmware",
        "string",
        None,
        "firmware version from the device's hello",
    ),
    ("frames", "integer", Some("frames"), "good frames decoded"),
    (
        "crc_errors",
        "integer",
        Some("frames"),
        "frames whose CRC-16 did not match",
    ),
    (
        "framing_errors",
        "integer",
        Some("frames"),
        "frames that could not be delimited or parsed",
    ),
    (
        "seq_gaps",
        "integer",
        Some("frames"),
        "frames lost before they reached the host",
    ),
    (
        "raw_copy_dropped",
        "integer",
        Some("frames"),
        "frames left out of the raw copy",
    ),
    ("bytes", "integer", Some("bytes"), "bytes received"),
    (
        "rate_hz",
        "number",
        Some("Hz"),
        "measured frame rate over the last second",
    ),
    (
        "last_seen_ms_ago",
        "number",
        Some("ms"),
        "time since the last good frame",
    ),
    (
        "clock_offset_ms",
        "number",
        Some("ms"),
        "device clock offset against host time",
    ),
    (
        "clock_drift_ppm",
        "number",
        Some("ppm"),
        "device clock drift against host time",
    ),
    ("last_error", "string", None, "last error, in words"),
];

fn health_schema() -> Value {
    let mut device = Map::new();
    for (name, ty, unit, description) in HEALTH_FIELDS {
        let mut p = Map::new();
        p.insert("type".into(), json!([ty, "null"]));
        if let Some(u) = unit {
            p.insert("unit".into(), json!(u));
        }
        p.insert("description".into(), json!(description));
        device.insert(name.into(), Value::Object(p));
    }
    let mut props = Map::new();
    props.insert(
        "t_s".into(),
        json!({"type": "number", "unit": "s", "description": "time since the first live frame (s)"}),
    );
    for role in gaitcast_wire::DeviceRole::ALL {
        props.insert(
            role.as_str().into(),
            json!({"type": "object", "properties": device.clone()}),
        );
    }
    json!({"title": "gaitcast /health", "type": "object", "properties": props})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn health_schema_lists_every_field_of_device_health() {
        let d = DeviceHealth {
            role: gaitcast_wire::DeviceRole::LeftImu,
            port: "emulator:left_imu".into(),
            state: gaitcast_wire::LinkState::Streaming,
            firmware: None,
            frames: 1,
            crc_errors: 0,
            framing_errors: 0,
            seq_gaps: 0,
            raw_copy_dropped: 0,
            bytes: 10,
            rate_hz: 100.0,
            last_seen_ms_ago: None,
            clock_offset_ms: None,
            clock_drift_ppm: None,
            last_error: None,
        };
        let v = serde_json::to_value(&d).expect("serialise");
        let mut keys: Vec<&str> = v
            .as_object()
            .expect("object")
            .keys()
            .map(|k| k.as_str())
            .collect();
        let mut listed: Vec<&str> = HEALTH_FIELDS.iter().map(|f| f.0).collect();
        keys.sort_unstable();
        listed.sort_unstable();
        assert_eq!(keys, listed);
    }

    #[test]
    fn numbers_and_gaps_are_valid_json() {
        let mut buf = Vec::new();
        write_head(&mut buf, 0.25, 7);
        buf.push(b',');
        buf.extend_from_slice(json_key("a_deg").as_bytes());
        write_number(&mut buf, Some(1.5));
        buf.push(b',');
        buf.extend_from_slice(json_key("b_deg").as_bytes());
        write_number(&mut buf, Some(f64::NAN));
        buf.push(b',');
        buf.extend_from_slice(json_key("c_deg").as_bytes());
        write_number(&mut buf, None);
        buf.push(b'}');
        let v: Value = serde_json::from_slice(&buf).expect("valid JSON");
        assert_eq!(
            v,
            json!({"t_s": 0.25, "seq": 7, "a_deg": 1.5, "b_deg": null, "c_deg": null})
        );
        assert_eq!(log_time_ns(1.5), 1_500_000);
        assert_eq!(log_time_ns(f64::NAN), 0);
    }
}
