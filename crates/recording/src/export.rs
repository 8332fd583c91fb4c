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

use crate::error::{io_at, RecordingError, Result};
use crate::mcap_sink::McapSink;
use crate::meta::{SessionMeta, FRAMES_FILE, META_FILE, SAMPLES_FILE};
use crate::reader::{CellValue, Recording, SampleRows, SamplesReport};
use crate::writer::Cell;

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

pub use crate::mcap_sink::mcap_topic_of;

/// Write the recording as MCAP (see [`export_mcap_stream`]) to a seekable writer.
pub fn export_mcap<W: Write + Seek>(rec: &Recording, out: &mut W) -> Result<()> {
    export_mcap_stream(&rec.dir, &rec.meta, out).map(|_| ())
}

/// Write `dir`'s session as MCAP through [`McapSink`] (see [`crate::mcap_sink`] for the
/// topics, the `/events` channel and the schemas with units): one message per readable row
/// and topic, session.json as the metadata record `gaitcast.session`, and, when rows were
/// damaged, a `gaitcast.damage` record with the count and the first damaged lines. A format 1
/// session's columns go out under the format 2 names. `out` need not seek (chunks are built
/// in memory, one at a time, so memory stays bounded).
pub fn export_mcap_stream<W: Write>(
    dir: &Path,
    meta: &SessionMeta,
    out: W,
) -> Result<SamplesReport> {
    let mut rows = SampleRows::open(dir, meta.status)?;
    let names = rows.format2_names(meta.format_version);
    let drop = if meta.format_version < 2 {
        format1_duplicates(dir, meta, &names)?
    } else {
        Vec::new()
    };
    let kept: Vec<String> = names
        .iter()
        .enumerate()
        .filter(|(i, _)| !drop.contains(i))
        .map(|(_, n)| n.clone())
        .collect();
    let mut sink = McapSink::new_streaming(mcap::write::NoSeek::new(out), &kept, meta)?;
    while let Some(values) = rows.next_row()? {
        let cells: Vec<Cell<'_>> = values
            .iter()
            .enumerate()
            .filter(|(i, _)| !drop.contains(i))
            .map(|(_, v)| match v {
                CellValue::Num(x) => Cell::Num(*x),
                CellValue::Text(t) if t.is_empty() => Cell::Gap,
                CellValue::Text(t) => Cell::Text(t),
            })
            .collect();
        sink.write_row(&cells)?;
    }
    let report = rows.finish();
    if report.damaged_rows > 0 {
        let mut md = BTreeMap::new();
        md.insert("damaged_rows".to_string(), report.damaged_rows.to_string());
        md.insert("rows".to_string(), report.rows.to_string());
        md.insert("note".to_string(), report.note());
        sink.write_metadata("gaitcast.damage", md)?;
    }
    sink.finish(None)?;
    Ok(report)
}

/// Columns of a format 1 session (indices into `names`, already under format 2 names) that
/// the reader drops: `{leg}_gyro_x_dps` where it equals `{leg}_tibia_vel_dps` sample for
/// sample (see [`Recording::open`]). One extra streaming pass over samples.csv.
fn format1_duplicates(dir: &Path, meta: &SessionMeta, names: &[String]) -> Result<Vec<usize>> {
    let pos = |n: &str| names.iter().position(|c| c == n);
    let mut pairs: Vec<(usize, usize)> = gaitcast_wire::Leg::BOTH
        .into_iter()
        .filter_map(|leg| {
            let vel = pos(&gaitcast_wire::channels::column_name(leg, "tibia_vel_dps"))?;
            let gx = pos(&gaitcast_wire::channels::column_name(leg, "gyro_x_dps"))?;
            Some((vel, gx))
        })
        .collect();
    if pairs.is_empty() {
        return Ok(Vec::new());
    }
    let mut rows = SampleRows::open(dir, meta.status)?;
    while let Some(values) = rows.next_row()? {
        pairs.retain(|(vel, gx)| match (values.get(*vel), values.get(*gx)) {
            (Some(CellValue::Num(a)), Some(CellValue::Num(b))) => {
                a == b || (a.is_nan() && b.is_nan())
            }
            _ => false,
        });
        if pairs.is_empty() {
            break;
        }
    }
    Ok(pairs.into_iter().map(|(_, gx)| gx).collect())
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
