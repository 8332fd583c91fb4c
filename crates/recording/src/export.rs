//! Exports of a session: the samples CSV, MCAP with JSON channels (Foxglove, PlotJuggler),
//! and a zip of the whole folder plus the MCAP. All read samples.csv row by row
//! ([`SampleRows`]) and write to a caller's writer, so memory does not grow with the session:
//! the CSV and MCAP writers need no `Seek` (the server streams them as they are produced);
//! the zip needs `Seek` (the server writes it to an unlinked temporary file first).
//!
//! Damaged rows of samples.csv are left out of every export and counted in the returned
//! [`SamplesReport`]; the MCAP carries the count in a `gaitcast.damage` metadata record and
//! the zip a `DAMAGED.txt` note, when there are any.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, Seek, Write};
use std::path::Path;

use serde_json::{json, Map, Value};

use crate::error::{io_at, RecordingError, Result};
use crate::meta::{SessionMeta, FRAMES_FILE, META_FILE, SAMPLES_FILE};
use crate::reader::{CellValue, Recording, SampleRows, SamplesReport};

/// Name of the note on damaged rows inside a zip export.
pub const DAMAGE_NOTE_FILE: &str = "DAMAGED.txt";

/// Reads samples.csv through once and says how many rows are readable and damaged (the
/// count an export will report), without keeping any.
pub fn scan_samples(dir: &Path, meta: &SessionMeta) -> Result<SamplesReport> {
    let mut rows = SampleRows::open(dir, meta.status)?;
    while rows.next_row()?.is_some() {}
    Ok(rows.finish())
}

/// Copy samples.csv to `out`. Returns the number of bytes written.
pub fn export_csv(rec: &Recording, out: &mut impl Write) -> Result<u64> {
    let mut counting = CountingWriter { inner: out, n: 0 };
    export_csv_stream(&rec.dir, &rec.meta, &mut counting)?;
    Ok(counting.n)
}

struct CountingWriter<'a, W: Write> {
    inner: &'a mut W,
    n: u64,
}

impl<W: Write> Write for CountingWriter<'_, W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.n += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Writes the header and every readable row of `dir`'s samples.csv to `out` (damaged rows
/// left out; a session without damage comes out byte for byte as written).
pub fn export_csv_stream(
    dir: &Path,
    meta: &SessionMeta,
    out: &mut impl Write,
) -> Result<SamplesReport> {
    let mut rows = SampleRows::open(dir, meta.status)?;
    let dest = format!("{} (CSV export)", meta.id);
    let mut writer = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .flexible(true)
        .from_writer(out);
    writer
        .write_record(rows.names())
        .map_err(|e| csv_write_err(&dest, e))?;
    while rows.next_row()?.is_some() {
        writer
            .write_byte_record(rows.record())
            .map_err(|e| csv_write_err(&dest, e))?;
    }
    writer.flush().map_err(io_at(&dest))?;
    Ok(rows.finish())
}

fn csv_write_err(dest: &str, e: csv::Error) -> RecordingError {
    match e.into_kind() {
        csv::ErrorKind::Io(source) => RecordingError::Io {
            path: dest.into(),
            source,
        },
        other => RecordingError::Channel {
            id: dest.to_string(),
            message: format!("{other:?}"),
        },
    }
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
fn topic_schema(numeric: &[bool], fields: &[(usize, String)]) -> Value {
    let mut props = Map::new();
    props.insert(
        "t_s".into(),
        json!({"type": "number", "description": "time since session start (s)"}),
    );
    for (i, f) in fields {
        let ty = if numeric[*i] {
            json!(["number", "null"])
        } else {
            json!(["string", "null"])
        };
        props.insert(f.clone(), json!({"type": ty}));
    }
    json!({"type": "object", "properties": props})
}

/// Write the recording as MCAP (see [`export_mcap_stream`]) to a seekable writer.
pub fn export_mcap<W: Write + Seek>(rec: &Recording, out: &mut W) -> Result<()> {
    export_mcap_stream(&rec.dir, &rec.meta, out).map(|_| ())
}

/// Write `dir`'s session as MCAP: one JSON channel per leg and signal group (see
/// [`mcap_topic_of`]), one message per readable row and topic with log time = session start
/// plus `t_s` (ns since the Unix epoch), gaps as `null`, session.json as a metadata record named
/// `gaitcast.session`, and, when rows were damaged, a `gaitcast.damage` record with the count
/// and the first damaged lines. `out` need not seek (chunks are built in memory, one at a
/// time, so memory stays bounded).
pub fn export_mcap_stream<W: Write>(
    dir: &Path,
    meta: &SessionMeta,
    out: W,
) -> Result<SamplesReport> {
    let mut rows = SampleRows::open(dir, meta.status)?;
    let numeric = rows.numeric().to_vec();
    let mut writer = mcap::WriteOptions::new()
        .library(concat!("gaitcast ", env!("CARGO_PKG_VERSION")))
        .disable_seeking(true)
        .create(mcap::write::NoSeek::new(out))?;
    let mut topics: Vec<Topic> = Vec::new();
    let mut t_col = None;
    for (i, name) in rows.names().iter().enumerate() {
        if name == "t_s" {
            t_col = Some(i);
            continue;
        }
        let (topic, field) = mcap_topic_of(name);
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
        id: meta.id.clone(),
        message,
    };
    for t in &mut topics {
        let schema = serde_json::to_vec(&topic_schema(&numeric, &t.fields))
            .map_err(|e| channel_err(format!("schema for {}: {e}", t.name)))?;
        let schema_name = format!("gaitcast{}", t.name.replace('/', "."));
        let schema_id = writer.add_schema(&schema_name, "jsonschema", &schema)?;
        t.channel_id = writer.add_channel(schema_id, &t.name, "json", &BTreeMap::new())?;
    }
    let start_ns = meta.started_ms.max(0.0) * 1e6;
    let fs = if meta.sample_rate_hz > 0.0 {
        meta.sample_rate_hz
    } else {
        gaitcast_wire::FRAME_RATE_HZ
    };
    let mut row_index: u64 = 0;
    let mut data = Vec::with_capacity(1024);
    while let Some(cells) = rows.next_row()? {
        let t = t_col
            .and_then(|i| match cells.get(i) {
                Some(CellValue::Num(v)) if v.is_finite() => Some(*v),
                _ => None,
            })
            .unwrap_or(row_index as f64 / fs);
        let log_time = (start_ns + t * 1e9).max(0.0) as u64;
        for topic in &topics {
            let mut msg = Map::new();
            msg.insert("t_s".into(), json!(t));
            for (i, field) in &topic.fields {
                let v = match cells.get(*i) {
                    Some(CellValue::Num(x)) if x.is_finite() => json!(x),
                    Some(CellValue::Text(s)) if !s.is_empty() => json!(s),
                    _ => Value::Null,
                };
                msg.insert(field.clone(), v);
            }
            data.clear();
            serde_json::to_writer(&mut data, &Value::Object(msg))
                .map_err(|e| channel_err(format!("row {row_index}: {e}")))?;
            let header = mcap::records::MessageHeader {
                channel_id: topic.channel_id,
                sequence: u32::try_from(row_index).unwrap_or(u32::MAX),
                log_time,
                publish_time: log_time,
            };
            writer.write_to_known_channel(&header, &data)?;
        }
        row_index += 1;
    }
    let report = rows.finish();
    let meta_json =
        serde_json::to_string(meta).map_err(|e| channel_err(format!("session metadata: {e}")))?;
    let mut md = BTreeMap::new();
    md.insert("session.json".to_string(), meta_json);
    writer.write_metadata(&mcap::records::Metadata {
        name: "gaitcast.session".into(),
        metadata: md,
    })?;
    if report.damaged_rows > 0 {
        let mut md = BTreeMap::new();
        md.insert("damaged_rows".to_string(), report.damaged_rows.to_string());
        md.insert("rows".to_string(), report.rows.to_string());
        md.insert("note".to_string(), report.note());
        writer.write_metadata(&mcap::records::Metadata {
            name: "gaitcast.damage".into(),
            metadata: md,
        })?;
    }
    writer.finish()?;
    Ok(report)
}

/// Write a zip holding session.json, samples.csv, frames.bin (if present) and
/// `<id>.mcap`, all under a folder named after the id.
pub fn export_zip<W: Write + Seek>(rec: &Recording, out: &mut W) -> Result<()> {
    export_zip_to(&rec.dir, &rec.meta, out).map(|_| ())
}

/// Write a zip of `dir`: `<id>/session.json`, `<id>/samples.csv` and `<id>/frames.bin` (if
/// present) as they are on disk, `<id>/<id>.mcap` (readable rows, see
/// [`export_mcap_stream`]), and `<id>/DAMAGED.txt` saying how many rows were damaged when
/// any were.
pub fn export_zip_to<W: Write + Seek>(
    dir: &Path,
    meta: &SessionMeta,
    out: W,
) -> Result<SamplesReport> {
    let mut zip = zip::ZipWriter::new(out);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .large_file(true);
    let id = meta.id.clone();
    for name in [META_FILE, SAMPLES_FILE, FRAMES_FILE] {
        let path = dir.join(name);
        if name == FRAMES_FILE && !path.exists() {
            continue;
        }
        let mut f = File::open(&path).map_err(io_at(&path))?;
        zip.start_file(format!("{id}/{name}"), opts)?;
        io::copy(&mut f, &mut zip).map_err(io_at(&path))?;
    }
    zip.start_file(format!("{id}/{id}.mcap"), opts)?;
    let report = export_mcap_stream(dir, meta, &mut zip)?;
    if report.damaged_rows > 0 {
        zip.start_file(format!("{id}/{DAMAGE_NOTE_FILE}"), opts)?;
        zip.write_all(report.note().as_bytes())
            .map_err(io_at(format!("{id}/{DAMAGE_NOTE_FILE} (in zip)")))?;
    }
    zip.finish()?;
    Ok(report)
}
