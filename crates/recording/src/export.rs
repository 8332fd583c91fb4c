//! Exports of a session: the samples CSV as is, MCAP with JSON channels (Foxglove,
//! PlotJuggler), and a zip of the whole folder plus the MCAP. All write to a caller's writer so
//! the server can stream them.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, Cursor, Seek, Write};

use serde_json::{json, Map, Value};

use crate::error::{io_at, RecordingError, Result};
use crate::meta::{FRAMES_FILE, META_FILE, SAMPLES_FILE};
use crate::reader::{ColumnData, Recording};

/// Copy samples.csv to `out` byte for byte. Returns the number of bytes written.
pub fn export_csv(rec: &Recording, out: &mut impl Write) -> Result<u64> {
    let path = rec.dir.join(SAMPLES_FILE);
    let mut f = File::open(&path).map_err(io_at(&path))?;
    io::copy(&mut f, out).map_err(io_at(&path))
}

/// The MCAP topic a samples column belongs to: `/{leg}/imu`, `/{leg}/force`,
/// `/{leg}/estimate`, or `/frame` for everything else (time, seq, condition, unknown).
/// Returns the topic and the field name inside its messages (leg prefix stripped).
pub fn mcap_topic_of(column: &str) -> (String, String) {
    for leg in ["left", "right"] {
        if let Some(rest) = column.strip_prefix(leg).and_then(|r| r.strip_prefix('_')) {
            let group = if rest == "phase" || rest.contains("_pred") || rest.contains("_ahead") {
                "estimate"
            } else if rest.ends_with("_counts") {
                "force"
            } else {
                "imu"
            };
            return (format!("/{leg}/{group}"), rest.to_string());
        }
    }
    ("/frame".to_string(), column.to_string())
}

struct Topic {
    name: String,
    /// (column index, field name)
    fields: Vec<(usize, String)>,
    channel_id: u16,
}

/// JSON Schema of one topic's messages: `t_s` plus one nullable field per column.
fn topic_schema(rec: &Recording, fields: &[(usize, String)]) -> Value {
    let mut props = Map::new();
    props.insert(
        "t_s".into(),
        json!({"type": "number", "description": "time since session start (s)"}),
    );
    for (i, f) in fields {
        let ty = match rec.columns[*i].data {
            ColumnData::Numeric(_) => json!(["number", "null"]),
            ColumnData::Text(_) => json!(["string", "null"]),
        };
        props.insert(f.clone(), json!({"type": ty}));
    }
    json!({"type": "object", "properties": props})
}

/// Write the recording as MCAP: one JSON channel per leg and signal group (see
/// [`mcap_topic_of`]), one message per row and topic with log time = session start + `t_s`
/// (ns since the Unix epoch), gaps as `null`, and session.json as a metadata record named
/// `gaitcast.session`.
pub fn export_mcap<W: Write + Seek>(rec: &Recording, out: &mut W) -> Result<()> {
    let mut writer = mcap::WriteOptions::new()
        .library(concat!("gaitcast ", env!("CARGO_PKG_VERSION")))
        .create(out)?;
    let mut topics: Vec<Topic> = Vec::new();
    for (i, c) in rec.columns.iter().enumerate() {
        if c.name == "t_s" {
            continue;
        }
        let (topic, field) = mcap_topic_of(&c.name);
        match topics.iter_mut().find(|t| t.name == topic) {
            Some(t) => t.fields.push((i, field)),
            None => topics.push(Topic {
                name: topic,
                fields: vec![(i, field)],
                channel_id: 0,
            }),
        }
    }
    for t in &mut topics {
        let schema = serde_json::to_vec(&topic_schema(rec, &t.fields)).map_err(|e| {
            RecordingError::Channel {
                id: rec.id().to_string(),
                message: format!("schema for {}: {e}", t.name),
            }
        })?;
        let schema_name = format!("gaitcast{}", t.name.replace('/', "."));
        let schema_id = writer.add_schema(&schema_name, "jsonschema", &schema)?;
        t.channel_id = writer.add_channel(schema_id, &t.name, "json", &BTreeMap::new())?;
    }
    let t_s = rec.numeric("t_s");
    let start_ns = rec.meta.started_ms.max(0.0) * 1e6;
    let fs = if rec.meta.sample_rate_hz > 0.0 {
        rec.meta.sample_rate_hz
    } else {
        100.0
    };
    for row in 0..rec.len() {
        let t = t_s
            .and_then(|v| v.get(row).copied())
            .filter(|v| v.is_finite())
            .unwrap_or(row as f64 / fs);
        let log_time = (start_ns + t * 1e9).max(0.0) as u64;
        for topic in &topics {
            let mut msg = Map::new();
            msg.insert("t_s".into(), json!(t));
            for (i, field) in &topic.fields {
                let v = match &rec.columns[*i].data {
                    ColumnData::Numeric(v) => v
                        .get(row)
                        .copied()
                        .filter(|x| x.is_finite())
                        .map_or(Value::Null, |x| json!(x)),
                    ColumnData::Text(v) => v
                        .get(row)
                        .filter(|s| !s.is_empty())
                        .map_or(Value::Null, |s| json!(s)),
                };
                msg.insert(field.clone(), v);
            }
            let data =
                serde_json::to_vec(&Value::Object(msg)).map_err(|e| RecordingError::Channel {
                    id: rec.id().to_string(),
                    message: format!("row {row}: {e}"),
                })?;
            let header = mcap::records::MessageHeader {
                channel_id: topic.channel_id,
                sequence: u32::try_from(row).unwrap_or(u32::MAX),
                log_time,
                publish_time: log_time,
            };
            writer.write_to_known_channel(&header, &data)?;
        }
    }
    let meta_json = serde_json::to_string(&rec.meta).map_err(|e| RecordingError::Channel {
        id: rec.id().to_string(),
        message: format!("session metadata: {e}"),
    })?;
    let mut md = BTreeMap::new();
    md.insert("session.json".to_string(), meta_json);
    writer.write_metadata(&mcap::records::Metadata {
        name: "gaitcast.session".into(),
        metadata: md,
    })?;
    writer.finish()?;
    Ok(())
}

/// Write a zip holding session.json, samples.csv, frames.bin (if present) and
/// `<id>.mcap`, all under a folder named after the id.
pub fn export_zip<W: Write + Seek>(rec: &Recording, out: &mut W) -> Result<()> {
    let mut zip = zip::ZipWriter::new(out);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let id = rec.id().to_string();
    for name in [META_FILE, SAMPLES_FILE, FRAMES_FILE] {
        let path = rec.dir.join(name);
        if name == FRAMES_FILE && !path.exists() {
            continue;
        }
        let mut f = File::open(&path).map_err(io_at(&path))?;
        zip.start_file(format!("{id}/{name}"), opts)?;
        io::copy(&mut f, &mut zip).map_err(io_at(&path))?;
    }
    let mut mcap_buf = Cursor::new(Vec::new());
    export_mcap(rec, &mut mcap_buf)?;
    zip.start_file(format!("{id}/{id}.mcap"), opts)?;
    zip.write_all(mcap_buf.get_ref())
        .map_err(io_at(format!("{id}.mcap (in zip)")))?;
    zip.finish()?;
    Ok(())
}
