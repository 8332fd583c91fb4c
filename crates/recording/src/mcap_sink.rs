//! Samples rows to MCAP with JSON channels, used both while recording (`session.mcap`, the
//! crash-safe copy) and by the export of a finished session.
//!
//! Topics: `/{leg}/imu`, `/{leg}/force`, `/{leg}/estimate` (the vocabulary's groups,
//! [`gaitcast_wire::channels::Group`]) and `/frame` (`seq`, `condition`, other columns), one
//! message per row and topic with the fields of that topic's columns (leg prefix stripped)
//! plus `t_s`; gaps as `null`. Events are sparse messages on `/events`: one per heel strike,
//! toe-off (`{leg}_heel_strike`, `{leg}_toe_off` = 1) and user event (`event` non-empty).
//! Every field's JSON schema carries its `unit`. Log time = `started_ms` + `t_s` (ns since the
//! Unix epoch). Chunks have CRCs; [`McapSink::flush`] closes the current chunk, so a process
//! killed after it leaves every flushed message readable (the MCAP format's recovery).

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use gaitcast_wire::channels::{parse_column, split_leg, unit_of_column, Group};
use gaitcast_wire::Leg;
use serde_json::{json, Map, Value};

use crate::error::{RecordingError, Result};
use crate::meta::SessionMeta;
use crate::reader::is_numeric_column;
use crate::writer::Cell;

/// The MCAP file a live session writes next to samples.csv.
pub const MCAP_FILE: &str = "session.mcap";
/// Name of the MCAP metadata record holding session.json.
pub const MCAP_SESSION_METADATA: &str = "gaitcast.session";

/// The topic of a samples column, and the field name inside its messages; `None` for the
/// event columns (they go to `/events`) and `t_s` (in every message).
pub fn mcap_topic_of(column: &str) -> Option<(String, String)> {
    if column == "t_s" || column == "event" || event_kind(column).is_some() {
        return None;
    }
    if let Some((leg, c)) = parse_column(column) {
        return Some((
            format!("/{}/{}", leg.as_str(), c.group.as_str()),
            c.name.clone(),
        ));
    }
    if let Some((leg, rest)) = split_leg(column) {
        // Not in the vocabulary (an older or imported recording): grouped by its name.
        let group = if rest.contains("phase") || rest.contains("_pred") || rest.contains("_ahead") {
            Group::Estimate
        } else if rest.ends_with("_counts") {
            Group::Force
        } else {
            Group::Imu
        };
        return Some((
            format!("/{}/{}", leg.as_str(), group.as_str()),
            rest.to_string(),
        ));
    }
    Some(("/frame".to_string(), column.to_string()))
}

/// `(leg, kind)` of an event column.
fn event_kind(column: &str) -> Option<(Leg, &'static str)> {
    let (leg, rest) = split_leg(column)?;
    match rest {
        "heel_strike" => Some((leg, "heel_strike")),
        "toe_off" => Some((leg, "toe_off")),
        _ => None,
    }
}

struct Topic {
    name: String,
    /// (column index, field name)
    fields: Vec<(usize, String)>,
    channel_id: u16,
}

/// Writes samples rows as MCAP messages to `W`.
pub struct McapSink<W: Write + Seek> {
    writer: mcap::Writer<W>,
    columns: Vec<String>,
    topics: Vec<Topic>,
    /// (column index, leg, kind) of `{leg}_heel_strike` / `{leg}_toe_off`.
    flag_events: Vec<(usize, Leg, &'static str)>,
    user_event: Option<usize>,
    events_channel: u16,
    t_col: Option<usize>,
    start_ns: f64,
    period_s: f64,
    rows: u64,
    events: u64,
    id: String,
}

impl<W: Write + Seek> std::fmt::Debug for McapSink<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapSink")
            .field("session", &self.id)
            .field("rows", &self.rows)
            .field("events", &self.events)
            .finish_non_exhaustive()
    }
}

impl<W: Write + Seek> McapSink<W> {
    /// Starts an MCAP file for rows of `columns` (the samples.csv header), writing its schemas,
    /// channels and `meta` as the metadata record [`MCAP_SESSION_METADATA`].
    pub fn new(out: W, columns: &[String], meta: &SessionMeta) -> Result<Self> {
        Self::with_seeking(out, columns, meta, true)
    }

    /// As [`McapSink::new`] for a writer that cannot seek back (a download stream wrapped in
    /// `mcap::write::NoSeek`): each chunk is built in memory, one at a time, then written.
    pub fn new_streaming(out: W, columns: &[String], meta: &SessionMeta) -> Result<Self> {
        Self::with_seeking(out, columns, meta, false)
    }

    fn with_seeking(out: W, columns: &[String], meta: &SessionMeta, seek: bool) -> Result<Self> {
        let options = mcap::WriteOptions::new()
            .disable_seeking(!seek)
            .library(concat!("gaitcast ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            // Compress on the writer's own thread (no unnamed worker threads).
            .compression_threads(0);
        let mut writer = options.create(out)?;
        let id = meta.id.clone();
        let mut topics: Vec<Topic> = Vec::new();
        let mut flag_events = Vec::new();
        let mut user_event = None;
        for (i, c) in columns.iter().enumerate() {
            if c == "event" {
                user_event = Some(i);
            }
            if let Some((leg, kind)) = event_kind(c) {
                flag_events.push((i, leg, kind));
            }
            let Some((topic, field)) = mcap_topic_of(c) else {
                continue;
            };
            match topics.iter_mut().find(|t| t.name == topic) {
                Some(t) => t.fields.push((i, field)),
                None => topics.push(Topic {
                    name: topic,
                    fields: vec![(i, field)],
                    channel_id: 0,
                }),
            }
        }
        let channel_err = |message: String| RecordingError::Channel {
            id: id.clone(),
            message,
        };
        for t in &mut topics {
            let schema = serde_json::to_vec(&topic_schema(columns, &t.fields))
                .map_err(|e| channel_err(format!("schema for {}: {e}", t.name)))?;
            let schema_name = format!("gaitcast{}", t.name.replace('/', "."));
            let schema_id = writer.add_schema(&schema_name, "jsonschema", &schema)?;
            t.channel_id = writer.add_channel(schema_id, &t.name, "json", &BTreeMap::new())?;
        }
        let events_schema = serde_json::to_vec(&events_schema())
            .map_err(|e| channel_err(format!("schema for /events: {e}")))?;
        let sid = writer.add_schema("gaitcast.events", "jsonschema", &events_schema)?;
        let events_channel = writer.add_channel(sid, "/events", "json", &BTreeMap::new())?;
        let rate = if meta.sample_rate_hz > 0.0 {
            meta.sample_rate_hz
        } else {
            gaitcast_wire::FRAME_RATE_HZ
        };
        let mut sink = McapSink {
            writer,
            columns: columns.to_vec(),
            topics,
            flag_events,
            user_event,
            events_channel,
            t_col: columns.iter().position(|c| c == "t_s"),
            start_ns: meta.started_ms.max(0.0) * 1e6,
            period_s: 1.0 / rate,
            rows: 0,
            events: 0,
            id,
        };
        sink.write_meta(meta)?;
        Ok(sink)
    }

    /// Messages per row written so far (rows).
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Event messages written so far.
    pub fn events(&self) -> u64 {
        self.events
    }

    fn write_meta(&mut self, meta: &SessionMeta) -> Result<()> {
        let text = serde_json::to_string(meta).map_err(|e| RecordingError::Channel {
            id: self.id.clone(),
            message: format!("session metadata: {e}"),
        })?;
        let mut md = BTreeMap::new();
        md.insert("session.json".to_string(), text);
        self.writer.write_metadata(&mcap::records::Metadata {
            name: MCAP_SESSION_METADATA.into(),
            metadata: md,
        })?;
        Ok(())
    }

    /// Writes a metadata record `name` holding `entries`.
    pub fn write_metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        self.writer.write_metadata(&mcap::records::Metadata {
            name: name.into(),
            metadata: entries,
        })?;
        Ok(())
    }

    /// Writes one row (cells in the column order given at creation).
    pub fn write_row(&mut self, cells: &[Cell<'_>]) -> Result<()> {
        if cells.len() != self.columns.len() {
            return Err(RecordingError::RowLength {
                expected: self.columns.len(),
                got: cells.len(),
            });
        }
        let t = self
            .t_col
            .and_then(|i| match cells[i] {
                Cell::Num(v) if v.is_finite() => Some(v),
                _ => None,
            })
            .unwrap_or(self.rows as f64 * self.period_s);
        let log_time = (self.start_ns + t * 1e9).max(0.0) as u64;
        let sequence = u32::try_from(self.rows).unwrap_or(u32::MAX);
        let mut buf = Vec::with_capacity(512);
        for k in 0..self.topics.len() {
            let mut msg = Map::new();
            msg.insert("t_s".into(), json!(t));
            for (i, field) in &self.topics[k].fields {
                msg.insert(field.clone(), cell_json(&cells[*i]));
            }
            buf.clear();
            serde_json::to_writer(&mut buf, &Value::Object(msg)).map_err(|e| {
                RecordingError::Channel {
                    id: self.id.clone(),
                    message: format!("row {}: {e}", self.rows),
                }
            })?;
            let header = mcap::records::MessageHeader {
                channel_id: self.topics[k].channel_id,
                sequence,
                log_time,
                publish_time: log_time,
            };
            self.writer.write_to_known_channel(&header, &buf)?;
        }
        let mut events: Vec<Value> = Vec::new();
        for (i, leg, kind) in &self.flag_events {
            if matches!(cells[*i], Cell::Num(v) if v > 0.5) {
                events.push(json!({"t_s": t, "leg": leg.as_str(), "kind": kind, "label": null}));
            }
        }
        if let Some(i) = self.user_event {
            if let Cell::Text(label) = cells[i] {
                if !label.is_empty() {
                    events.push(json!({"t_s": t, "leg": null, "kind": "user", "label": label}));
                }
            }
        }
        for e in events {
            let data = serde_json::to_vec(&e).map_err(|err| RecordingError::Channel {
                id: self.id.clone(),
                message: format!("event at row {}: {err}", self.rows),
            })?;
            let header = mcap::records::MessageHeader {
                channel_id: self.events_channel,
                sequence: u32::try_from(self.events).unwrap_or(u32::MAX),
                log_time,
                publish_time: log_time,
            };
            self.writer.write_to_known_channel(&header, &data)?;
            self.events += 1;
        }
        self.rows += 1;
        Ok(())
    }

    /// Closes the current chunk and flushes it to `W`: everything written so far is readable
    /// even if the process dies before [`McapSink::finish`].
    pub fn flush(&mut self) -> Result<()> {
        self.writer.flush()?;
        Ok(())
    }

    /// Writes the final metadata (if given) and the summary section, and returns `W`.
    pub fn finish(mut self, final_meta: Option<&SessionMeta>) -> Result<W> {
        if let Some(m) = final_meta {
            self.write_meta(m)?;
        }
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

fn cell_json(cell: &Cell<'_>) -> Value {
    match cell {
        Cell::Num(v) if v.is_finite() => json!(v),
        Cell::Text(s) if !s.is_empty() => json!(s),
        _ => Value::Null,
    }
}

/// JSON Schema of one topic's messages: `t_s` plus one nullable field per column, each with
/// its `unit` (and a description from the channel vocabulary when it is one).
fn topic_schema(columns: &[String], fields: &[(usize, String)]) -> Value {
    let mut props = Map::new();
    props.insert(
        "t_s".into(),
        json!({"type": "number", "unit": "s", "description": "time since session start (s)"}),
    );
    for (i, f) in fields {
        let name = &columns[*i];
        let mut p = Map::new();
        let ty = if is_numeric_column(name) {
            json!(["number", "null"])
        } else {
            json!(["string", "null"])
        };
        p.insert("type".into(), ty);
        let unit = unit_of_column(name);
        if let Some(u) = unit {
            p.insert("unit".into(), json!(u));
        }
        let description = match parse_column(name) {
            Some((_, c)) => format!("{} ({})", c.description, c.unit),
            None => match unit {
                Some(u) => format!("{name} ({u})"),
                None => name.clone(),
            },
        };
        p.insert("description".into(), json!(description));
        props.insert(f.clone(), Value::Object(p));
    }
    json!({"type": "object", "properties": props})
}

fn events_schema() -> Value {
    json!({
        "type": "object",
        "properties": {
            "t_s": {"type": "number", "unit": "s", "description": "time since session start (s)"},
            "leg": {"type": ["string", "null"], "description": "left, right, or null for a user event"},
            "kind": {"type": "string", "enum": ["heel_strike", "toe_off", "user"]},
            "label": {"type": ["string", "null"], "description": "user event label"}
        }
    })
}
