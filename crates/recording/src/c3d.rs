//! C3D export of a session, written by this module (the C3D format is small and documented:
//! 512-byte blocks of header, parameters and data; see docs/interop.md for why no crate).
//!
//! What goes where:
//! - one C3D frame per readable samples.csv row, at `sample_rate_hz` (`POINT:RATE`); no 3D
//!   points (`POINT:USED` = 0);
//! - every numeric column is an analog channel (`ANALOG:RATE` = the frame rate, one sample
//!   per frame), labelled with its samples.csv name (`t_s` and `seq`
//!   included, so lost frames stay visible), `ANALOG:UNITS` from the channel vocabulary
//!   (`counts` for forces, `deg`, `deg/s`, `m/s^2`, `cycles`, `Hz`, `s`), `ANALOG:SCALE` 1,
//!   `ANALOG:OFFSET` 0, `ANALOG:GEN_SCALE` 1: the stored value is the value in its unit (forces
//!   in ADC counts after tare; the shoes are not calibrated to newtons);
//! - data in the C3D floating-point form (`POINT:SCALE` = -1), Intel byte order; a gap is a
//!   NaN sample;
//! - heel strikes, toe-offs and user events are C3D events (`EVENT:LABELS` `Foot Strike`,
//!   `Foot Off` or the user's label; `EVENT:CONTEXTS` `Left`, `Right` or `General`;
//!   `EVENT:SUBJECTS` the subject; `EVENT:TIMES` (minutes, seconds) from frame 1 = 0 s, i.e.
//!   frame index / rate). A parameter dimension holds at most 255 entries: events past the
//!   255th continue in `LABELS2`, `CONTEXTS2`, `TIMES2`, ... (the convention the C3D manual
//!   gives for labels past 255). The whole parameter section holds at most 255 blocks of 512
//!   bytes, some 3,000 events (about 13 minutes of walking): past that, every user event is
//!   kept and the heel strikes and toe-offs after the last one that fits are left out and
//!   counted in `GAITCAST:EVENTS_LEFT_OUT` (`fit_events`); the per-leg 0/1 flag columns are
//!   analog channels too, so no event is lost to a reader of the channels;
//! - the subject in `SUBJECTS:NAMES`, the session's labels (condition, speed, grade, notes),
//!   id, model and forecast horizon in a `GAITCAST` group, the frame count in `POINT:FRAMES`
//!   and `TRIAL:ACTUAL_START_FIELD` / `ACTUAL_END_FIELD` (two 16-bit words, for more than
//!   65535 frames).
//!
//! The export streams: one pass over samples.csv collects the frame count and the events (the
//! parameters come before the data), a second writes the frames; memory holds the events only.

use std::io::Write;
use std::path::Path;

use gaitcast_wire::channels::{parse_column, split_leg, unit_of_column};

use crate::error::{io_at, RecordingError, Result};
use crate::meta::SessionMeta;
use crate::reader::{CellValue, SampleRows, SamplesReport};

/// C3D block size (bytes).
pub const BLOCK_BYTES: usize = 512;
/// Most entries in one dimension of a C3D parameter.
pub const MAX_DIM: usize = 255;
/// Most 512-byte blocks in the parameter section (one byte holds the count).
const MAX_PARAM_BLOCKS: usize = 255;
/// Intel (little-endian, IEEE float) processor type.
const PROCESSOR_INTEL: u8 = 84;

/// One C3D event, at a frame index (0-based).
#[derive(Debug, Clone, PartialEq)]
pub struct C3dEvent {
    pub frame: u64,
    /// `Left`, `Right` or `General`.
    pub context: &'static str,
    /// `Foot Strike`, `Foot Off` or the user's label.
    pub label: String,
}

/// An analog channel: a samples column.
#[derive(Debug, Clone)]
struct Analog {
    column: usize,
    label: String,
    unit: String,
    description: String,
}

/// What the first pass found.
struct Plan {
    names: Vec<String>,
    analog: Vec<Analog>,
    events: Vec<C3dEvent>,
    /// Heel strikes and toe-offs that did not fit the parameter section (`fit_events`).
    events_left_out: usize,
    frames: u64,
}

/// Writes `dir`'s session as C3D to `out` (see the module doc). Returns the row counts
/// (damaged rows are left out, as in every export).
pub fn export_c3d_stream<W: Write>(
    dir: &Path,
    meta: &SessionMeta,
    mut out: W,
) -> Result<SamplesReport> {
    if !(meta.sample_rate_hz.is_finite() && meta.sample_rate_hz > 0.0) {
        return Err(c3d_err(
            meta,
            format!(
                "sample_rate_hz is {}; a C3D frame rate must be positive",
                meta.sample_rate_hz
            ),
        ));
    }
    let mut plan = plan(dir, meta)?;
    let params = parameters(meta, &mut plan)?;
    let param_blocks = params.len() / BLOCK_BYTES;
    let data_block = 2 + param_blocks; // 1-based: header is block 1, parameters from 2
    let dest = format!("{} (C3D export)", meta.id);
    out.write_all(&header(meta, &plan, data_block)?)
        .map_err(io_at(&dest))?;
    out.write_all(&params).map_err(io_at(&dest))?;

    let mut rows = SampleRows::open(dir, meta.status)?;
    let mut frame = Vec::with_capacity(plan.analog.len() * 4);
    let mut written: u64 = 0;
    while written < plan.frames {
        let Some(values) = rows.next_row()? else {
            return Err(c3d_err(
                meta,
                format!(
                    "samples.csv had {} readable rows on the first pass but {written} on the second",
                    plan.frames
                ),
            ));
        };
        frame.clear();
        for a in &plan.analog {
            let v = match values.get(a.column) {
                Some(CellValue::Num(x)) => *x as f32,
                _ => f32::NAN,
            };
            frame.extend_from_slice(&v.to_le_bytes());
        }
        out.write_all(&frame).map_err(io_at(&dest))?;
        written += 1;
    }
    let data_bytes = plan.frames as usize * plan.analog.len() * 4;
    let pad = (BLOCK_BYTES - data_bytes % BLOCK_BYTES) % BLOCK_BYTES;
    out.write_all(&vec![0u8; pad]).map_err(io_at(&dest))?;
    out.flush().map_err(io_at(&dest))?;
    let mut report = rows.finish();
    report.rows = written;
    Ok(report)
}

fn c3d_err(meta: &SessionMeta, message: String) -> RecordingError {
    RecordingError::Channel {
        id: format!("{} (C3D export)", meta.id),
        message,
    }
}

/// `(context, label)` of an event flag column.
fn flag_event(column: &str) -> Option<(&'static str, &'static str)> {
    let (leg, rest) = split_leg(column)?;
    let context = match leg {
        gaitcast_wire::Leg::Left => "Left",
        gaitcast_wire::Leg::Right => "Right",
    };
    match rest {
        "heel_strike" => Some((context, "Foot Strike")),
        "toe_off" => Some((context, "Foot Off")),
        _ => None,
    }
}

fn plan(dir: &Path, meta: &SessionMeta) -> Result<Plan> {
    let mut rows = SampleRows::open(dir, meta.status)?;
    let names = rows.format2_names(meta.format_version);
    let numeric = rows.numeric().to_vec();
    let mut analog = Vec::new();
    let mut flags = Vec::new();
    let mut user_event = None;
    for (i, name) in names.iter().enumerate() {
        if name == "event" {
            user_event = Some(i);
        }
        if let Some(f) = flag_event(name) {
            flags.push((i, f));
        }
        if !numeric.get(i).copied().unwrap_or(false) {
            continue;
        }
        let (unit, description) = match parse_column(name) {
            Some((_, c)) => (c.unit.to_string(), c.description.to_string()),
            None => (
                unit_of_column(name).unwrap_or("").to_string(),
                match name.as_str() {
                    "t_s" => "time since session start".to_string(),
                    "seq" => "device frame sequence number".to_string(),
                    other => other.to_string(),
                },
            ),
        };
        let unit = if name == "t_s" { "s".to_string() } else { unit };
        analog.push(Analog {
            column: i,
            label: name.clone(),
            unit,
            description,
        });
    }
    if analog.is_empty() {
        return Err(c3d_err(
            meta,
            "samples.csv has no numeric column to write as a C3D analog channel".into(),
        ));
    }
    if analog.len() > MAX_DIM {
        return Err(c3d_err(
            meta,
            format!(
                "{} numeric columns; a C3D analog group as written here holds at most {MAX_DIM}",
                analog.len()
            ),
        ));
    }
    let mut events = Vec::new();
    let mut frames: u64 = 0;
    while let Some(values) = rows.next_row()? {
        for (i, (context, label)) in &flags {
            if matches!(values.get(*i), Some(CellValue::Num(v)) if *v > 0.5) {
                events.push(C3dEvent {
                    frame: frames,
                    context,
                    label: (*label).to_string(),
                });
            }
        }
        if let Some(i) = user_event {
            if let Some(CellValue::Text(label)) = values.get(i) {
                if !label.is_empty() {
                    events.push(C3dEvent {
                        frame: frames,
                        context: "General",
                        label: label.clone(),
                    });
                }
            }
        }
        frames += 1;
    }
    Ok(Plan {
        names,
        analog,
        events,
        events_left_out: 0,
        frames,
    })
}

fn put_u16(h: &mut [u8], word: usize, v: u16) {
    let at = 2 * (word - 1);
    h[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

fn put_f32(h: &mut [u8], word: usize, v: f32) {
    let at = 2 * (word - 1);
    h[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

/// The 512-byte header (words numbered from 1 as in the C3D manual).
fn header(meta: &SessionMeta, plan: &Plan, data_block: usize) -> Result<Vec<u8>> {
    let mut h = vec![0u8; BLOCK_BYTES];
    h[0] = 2; // first parameter block
    h[1] = 0x50; // C3D key
    let analog = u16::try_from(plan.analog.len())
        .map_err(|_| c3d_err(meta, "too many analog channels".into()))?;
    put_u16(&mut h, 2, 0); // 3D points per frame
    put_u16(&mut h, 3, analog); // analog samples per frame, all channels
    put_u16(&mut h, 4, 1); // first frame
    put_u16(&mut h, 5, u16::try_from(plan.frames).unwrap_or(u16::MAX)); // last frame
    put_u16(&mut h, 6, 0); // max interpolation gap
    put_f32(&mut h, 7, -1.0); // scale < 0: floating-point data
    let data_block = u16::try_from(data_block)
        .map_err(|_| c3d_err(meta, format!("data block {data_block} past 65535")))?;
    put_u16(&mut h, 9, data_block);
    put_u16(&mut h, 10, 1); // analog samples per frame and channel
    put_f32(&mut h, 11, meta.sample_rate_hz as f32);
    put_u16(&mut h, 150, 0x3039); // 4-character event labels supported
    put_u16(&mut h, 151, 0); // no header events (they are in the EVENT group)
    Ok(h)
}

/// One parameter: type (-1 char, 2 int16, 4 float), dimensions, data bytes.
struct Param {
    name: String,
    desc: String,
    kind: i8,
    dims: Vec<usize>,
    data: Vec<u8>,
}

impl Param {
    fn i16s(name: &str, desc: &str, values: &[i16], scalar: bool) -> Param {
        Param {
            name: name.into(),
            desc: desc.into(),
            kind: 2,
            dims: if scalar { vec![] } else { vec![values.len()] },
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
    fn i16(name: &str, desc: &str, v: i16) -> Param {
        Param::i16s(name, desc, &[v], true)
    }
    fn f32s(name: &str, desc: &str, values: &[f32], dims: Vec<usize>) -> Param {
        Param {
            name: name.into(),
            desc: desc.into(),
            kind: 4,
            dims,
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
    fn f32(name: &str, desc: &str, v: f32) -> Param {
        Param::f32s(name, desc, &[v], vec![])
    }
    /// A string (clipped to 255 bytes; an empty one is written as one space, as a zero
    /// dimension is not read alike by every reader).
    fn text(name: &str, desc: &str, s: &str) -> Param {
        let s = if s.is_empty() {
            " ".to_string()
        } else {
            clip(s, MAX_DIM)
        };
        Param {
            name: name.into(),
            desc: desc.into(),
            kind: -1,
            dims: vec![s.len()],
            data: s.into_bytes(),
        }
    }
    /// A 2-D character array: `[width, n]`, each entry padded with spaces.
    fn texts(name: &str, desc: &str, list: &[String]) -> Param {
        let width = list.iter().map(String::len).max().unwrap_or(0).max(1);
        let mut data = Vec::with_capacity(width * list.len());
        for s in list {
            data.extend_from_slice(s.as_bytes());
            data.extend(std::iter::repeat_n(b' ', width - s.len()));
        }
        Param {
            name: name.into(),
            desc: desc.into(),
            kind: -1,
            dims: vec![width, list.len()],
            data,
        }
    }
}

struct Group {
    name: &'static str,
    desc: &'static str,
    params: Vec<Param>,
}

/// A label no longer than the C3D parameter limits (`width` bytes, ASCII kept as is).
fn clip(s: &str, width: usize) -> String {
    let mut out = String::new();
    for ch in s.chars() {
        if out.len() + ch.len_utf8() > width {
            break;
        }
        out.push(ch);
    }
    out
}

/// The `GAITCAST` group: the session's id, labels, model and horizon.
fn gaitcast_params(meta: &SessionMeta, plan: &Plan) -> Vec<Param> {
    let l = &meta.labels;
    let mut gaitcast = vec![
        Param::text("SESSION_ID", "gaitcast session id", &meta.id),
        Param::text("CONDITION", "walking condition label", &l.condition),
        Param::text("NOTES", "session notes", &clip(&l.notes, 255)),
        Param::text("SOURCE", "where the frames came from", &meta.source),
        Param::text(
            "SOFTWARE",
            "gaitcast version that recorded",
            &meta.software_version,
        ),
        Param::text(
            "MODEL_ID",
            "model that made the predictions",
            meta.model_id.as_deref().unwrap_or(""),
        ),
        Param::text("STATUS", "session status", meta.status.as_str()),
        Param::f32(
            "SPEED_MPH",
            "walking speed (mph), NaN if not given",
            l.speed_mph.map_or(f32::NAN, |v| v as f32),
        ),
        Param::f32(
            "GRADE_PCT",
            "treadmill grade (%), NaN if not given",
            l.grade_pct.map_or(f32::NAN, |v| v as f32),
        ),
        Param::f32(
            "HORIZON_MS",
            "forecast horizon of the _ahead channels (ms), NaN if none",
            meta.forecast_horizon_ms.map_or(f32::NAN, |v| v as f32),
        ),
        Param::i16(
            "EVENTS",
            "events in the EVENT group (all of its LABELS, LABELS2, ...)",
            i16::try_from(plan.events.len()).unwrap_or(i16::MAX),
        ),
        Param::f32(
            "EVENTS_LEFT_OUT",
            "gait events past what the parameter section holds (still in the \
             _heel_strike and _toe_off analog channels)",
            plan.events_left_out as f32,
        ),
    ];
    let left_out = plan.names.len() - plan.analog.len();
    gaitcast.push(Param::i16(
        "COLUMNS_NOT_ANALOG",
        "samples.csv columns that are not analog channels (text and event columns)",
        i16::try_from(left_out).unwrap_or(i16::MAX),
    ));
    gaitcast
}

fn groups(meta: &SessionMeta, plan: &Plan) -> Vec<Group> {
    let rate = meta.sample_rate_hz as f32;
    let n = plan.analog.len();
    let frames16 = u16::try_from(plan.frames).unwrap_or(u16::MAX);
    let frames32 = u32::try_from(plan.frames).unwrap_or(u32::MAX);
    let words = |v: u32| [(v & 0xffff) as u16 as i16, (v >> 16) as u16 as i16];
    let labels: Vec<String> = plan.analog.iter().map(|a| a.label.clone()).collect();
    let descriptions: Vec<String> = plan
        .analog
        .iter()
        .map(|a| clip(&a.description, 127))
        .collect();
    let units: Vec<String> = plan.analog.iter().map(|a| a.unit.clone()).collect();
    let l = &meta.labels;
    let gaitcast = gaitcast_params(meta, plan);
    vec![
        Group {
            name: "POINT",
            desc: "3D point parameters (no points: analog only)",
            params: vec![
                Param::i16("USED", "number of 3D points", 0),
                Param::f32("SCALE", "negative: floating-point data", -1.0),
                Param::f32("RATE", "frame rate (Hz)", rate),
                Param::i16("DATA_START", "first block of the data section", 0),
                Param::i16("FRAMES", "number of frames (16 bits)", frames16 as i16),
                Param::text("UNITS", "point units", "mm"),
            ],
        },
        Group {
            name: "ANALOG",
            desc: "analog channels: the samples.csv columns",
            params: vec![
                Param::i16("USED", "number of analog channels", n as i16),
                Param::texts("LABELS", "samples.csv column names", &labels),
                Param::texts("DESCRIPTIONS", "channel descriptions", &descriptions),
                Param::texts("UNITS", "channel units", &units),
                Param::f32s(
                    "SCALE",
                    "value = stored x SCALE x GEN_SCALE",
                    &vec![1.0; n],
                    vec![n],
                ),
                Param::i16s("OFFSET", "stored offset", &vec![0; n], false),
                Param::f32("GEN_SCALE", "general scale", 1.0),
                Param::f32("RATE", "analog rate (Hz)", rate),
                Param::text("FORMAT", "integer format (unused: float data)", "SIGNED"),
            ],
        },
        Group {
            name: "TRIAL",
            desc: "trial frame range",
            params: vec![
                Param::i16s(
                    "ACTUAL_START_FIELD",
                    "first frame (two 16-bit words)",
                    &words(1),
                    false,
                ),
                Param::i16s(
                    "ACTUAL_END_FIELD",
                    "last frame (two 16-bit words)",
                    &words(frames32),
                    false,
                ),
                Param::f32("CAMERA_RATE", "frame rate (Hz)", rate),
            ],
        },
        Group {
            name: "EVENT",
            desc: "heel strikes, toe-offs and user events",
            params: event_params(meta, &plan.events),
        },
        Group {
            name: "SUBJECTS",
            desc: "subject",
            params: vec![
                Param::i16("USED", "number of subjects", 1),
                Param::texts("NAMES", "subject names", std::slice::from_ref(&l.subject)),
                Param::i16("IS_STATIC", "static trial", 0),
            ],
        },
        Group {
            name: "MANUFACTURER",
            desc: "software that wrote the file",
            params: vec![
                Param::text("COMPANY", "", "gaitcast"),
                Param::text("SOFTWARE", "", "gaitcast export"),
                Param::text("VERSION_LABEL", "", env!("CARGO_PKG_VERSION")),
            ],
        },
        Group {
            name: "GAITCAST",
            desc: "gaitcast session metadata",
            params: gaitcast,
        },
    ]
}

/// EVENT parameters, 255 events per parameter (`LABELS`, then `LABELS2`, ...).
fn event_params(meta: &SessionMeta, events: &[C3dEvent]) -> Vec<Param> {
    let mut params = vec![Param::i16(
        "USED",
        "events in LABELS/CONTEXTS/TIMES (the first 255; the rest in LABELS2, ...)",
        events.len().min(MAX_DIM) as i16,
    )];
    for (k, chunk) in events.chunks(MAX_DIM).enumerate() {
        let suffix = if k == 0 {
            String::new()
        } else {
            (k + 1).to_string()
        };
        let name = |base: &str| format!("{base}{suffix}");
        let labels: Vec<String> = chunk.iter().map(|e| clip(&e.label, 64)).collect();
        let contexts: Vec<String> = chunk.iter().map(|e| e.context.to_string()).collect();
        let subjects: Vec<String> = chunk
            .iter()
            .map(|_| clip(&meta.labels.subject, 64))
            .collect();
        let mut times = Vec::with_capacity(2 * chunk.len());
        for e in chunk {
            let t = e.frame as f64 / meta.sample_rate_hz;
            let minutes = (t / 60.0).floor();
            times.push(minutes as f32);
            times.push((t - 60.0 * minutes) as f32);
        }
        let icons: Vec<i16> = chunk
            .iter()
            .map(|e| match e.label.as_str() {
                "Foot Strike" if e.context != "General" => 1,
                "Foot Off" if e.context != "General" => 2,
                _ => 0,
            })
            .collect();
        params.push(Param::texts(&name("LABELS"), "event labels", &labels));
        params.push(Param::texts(
            &name("CONTEXTS"),
            "Left, Right or General",
            &contexts,
        ));
        params.push(Param::texts(&name("SUBJECTS"), "event subjects", &subjects));
        params.push(Param::f32s(
            &name("TIMES"),
            "(minutes, seconds) from frame 1",
            &times,
            vec![2, chunk.len()],
        ));
        params.push(Param::i16s(&name("ICON_IDS"), "icon ids", &icons, false));
        params.push(Param::i16s(
            &name("GENERIC_FLAGS"),
            "generic flags",
            &vec![0; chunk.len()],
            false,
        ));
    }
    params
}

/// The parameter section, padded to whole blocks.
fn parameters(meta: &SessionMeta, plan: &mut Plan) -> Result<Vec<u8>> {
    fit_events(meta, plan)?;
    let mut groups = groups(meta, plan);
    // DATA_START depends on the section's own size: encode once to learn it, then again.
    let first = encode_parameters(meta, &groups)?;
    let data_block = 2 + first.len() / BLOCK_BYTES;
    let data_start = i16::try_from(data_block).map_err(|_| {
        c3d_err(
            meta,
            format!("data block {data_block} does not fit POINT:DATA_START"),
        )
    })?;
    if let Some(p) = groups[0].params.iter_mut().find(|p| p.name == "DATA_START") {
        p.data = data_start.to_le_bytes().to_vec();
    }
    encode_parameters(meta, &groups)
}

/// Keeps the events the parameter section (at most 255 blocks of 512 bytes) can hold: every
/// user event, then heel strikes and toe-offs in time order, as many as fit (some 3,000, about
/// 13 minutes of walking; the rest are counted in `GAITCAST:EVENTS_LEFT_OUT` and stay in the
/// flag channels). A section that overflows without any gait event is an error.
fn fit_events(meta: &SessionMeta, plan: &mut Plan) -> Result<()> {
    if encode_parameters(meta, &groups(meta, plan)).is_ok() {
        return Ok(());
    }
    let all = std::mem::take(&mut plan.events);
    let gait_total = all.iter().filter(|e| e.context != "General").count();
    let keep = |plan: &mut Plan, k: usize| {
        let mut gait = 0usize;
        plan.events = all
            .iter()
            .filter(|e| {
                if e.context == "General" {
                    return true;
                }
                gait += 1;
                gait <= k
            })
            .cloned()
            .collect();
        plan.events_left_out = gait_total - k;
    };
    // The largest k that fits: k = lo fits, k = hi does not.
    keep(plan, 0);
    encode_parameters(meta, &groups(meta, plan))?;
    let (mut lo, mut hi) = (0usize, gait_total);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        keep(plan, mid);
        if encode_parameters(meta, &groups(meta, plan)).is_ok() {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    keep(plan, lo);
    Ok(())
}

fn encode_parameters(meta: &SessionMeta, groups: &[Group]) -> Result<Vec<u8>> {
    // Records: (name, group id as written, body after the offset field).
    let mut records: Vec<(String, i8, Vec<u8>)> = Vec::new();
    for (g, group) in groups.iter().enumerate() {
        let id = i8::try_from(g + 1).map_err(|_| c3d_err(meta, "too many groups".into()))?;
        let mut body = Vec::new();
        push_desc(&mut body, group.desc);
        records.push((group.name.to_string(), -id, body));
        for p in &group.params {
            let mut body = Vec::new();
            body.push(p.kind as u8);
            body.push(p.dims.len() as u8);
            for d in &p.dims {
                let d = u8::try_from(*d).map_err(|_| {
                    c3d_err(
                        meta,
                        format!(
                            "parameter {}:{} has a dimension of {d}; C3D allows at most {MAX_DIM}",
                            group.name, p.name
                        ),
                    )
                })?;
                body.push(d);
            }
            body.extend_from_slice(&p.data);
            push_desc(&mut body, &p.desc);
            records.push((p.name.clone(), id, body));
        }
    }
    let mut out = vec![1, 0x50, 0, PROCESSOR_INTEL];
    let last = records.len().saturating_sub(1);
    for (k, (name, id, body)) in records.iter().enumerate() {
        let name_len = i8::try_from(name.len())
            .map_err(|_| c3d_err(meta, format!("parameter name {name} is too long")))?;
        out.push(name_len as u8);
        out.push(*id as u8);
        out.extend_from_slice(name.as_bytes());
        // Offset from this field to the next record; 0 marks the last record.
        let offset = if k == last {
            0
        } else {
            i16::try_from(body.len() + 2).map_err(|_| {
                c3d_err(
                    meta,
                    format!(
                        "parameter {name} takes {} bytes; a C3D parameter holds at most 32765",
                        body.len()
                    ),
                )
            })?
        };
        out.extend_from_slice(&offset.to_le_bytes());
        out.extend_from_slice(body);
    }
    let blocks = out.len().div_ceil(BLOCK_BYTES);
    if blocks > MAX_PARAM_BLOCKS {
        return Err(c3d_err(
            meta,
            format!(
                "the parameters take {blocks} blocks of 512 bytes, more than the {MAX_PARAM_BLOCKS} \
                 a C3D file can hold (too many events? the session has long lists)"
            ),
        ));
    }
    out[2] = blocks as u8;
    out.resize(blocks * BLOCK_BYTES, 0);
    Ok(out)
}

/// A group's or parameter's description length is one signed byte (C3D User Guide, "The
/// parameter section"): readers such as ezc3d read 128-255 as negative and then refuse the
/// file, so descriptions are clipped to 127 bytes.
const MAX_DESC_BYTES: usize = 127;

fn push_desc(body: &mut Vec<u8>, desc: &str) {
    let d = clip(desc, MAX_DESC_BYTES);
    body.push(d.len() as u8);
    body.extend_from_slice(d.as_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Walks an encoded parameter section the way a strict reader does (ezc3d: each
    /// record's offset must land exactly where the record's description ends) and returns
    /// `(group or parameter name, description)` of every record.
    fn walk_strictly(section: &[u8]) -> Vec<(String, String)> {
        let mut records = Vec::new();
        let mut p = 4;
        loop {
            let name_len = section[p] as i8;
            if name_len == 0 {
                break;
            }
            let id = section[p + 1] as i8;
            let n = name_len.unsigned_abs() as usize;
            let name = String::from_utf8(section[p + 2..p + 2 + n].to_vec()).expect("name");
            let q = p + 2 + n;
            let offset = u16::from_le_bytes([section[q], section[q + 1]]) as usize;
            let desc_at = if id < 0 {
                q + 2
            } else {
                let kind = section[q + 2] as i8;
                let dims = section[q + 3] as usize;
                let count: usize = section[q + 4..q + 4 + dims]
                    .iter()
                    .map(|d| *d as usize)
                    .product();
                q + 4 + dims + kind.unsigned_abs() as usize * count
            };
            let desc_len = section[desc_at] as i8;
            assert!(
                desc_len >= 0,
                "{name}: description length {desc_len} (signed byte)"
            );
            let end = desc_at + 1 + desc_len as usize;
            let desc = String::from_utf8(section[desc_at + 1..end].to_vec()).expect("desc");
            records.push((name.clone(), desc));
            if offset == 0 {
                break;
            }
            assert_eq!(
                q + offset,
                end,
                "{name}: the offset does not point at the next record"
            );
            p = end;
        }
        records
    }

    #[test]
    fn every_record_reads_strictly_with_a_description_of_at_most_127_bytes() {
        let mut meta = SessionMeta::new("strict", 100.0, vec![gaitcast_wire::Leg::Left], "test");
        meta.labels.subject = "Ada L".into();
        meta.labels.notes = "n".repeat(400);
        let analog = vec![Analog {
            column: 0,
            label: "left_heel_counts".into(),
            unit: "counts".into(),
            description: "d".repeat(300),
        }];
        let mut plan = Plan {
            names: vec!["left_heel_counts".into(), "left_phase_text".into()],
            analog,
            events: vec![C3dEvent {
                frame: 10,
                context: "Left",
                label: "Foot Strike".into(),
            }],
            events_left_out: 3,
            frames: 100,
        };
        let params = parameters(&meta, &mut plan).expect("parameters");
        let records = walk_strictly(&params);
        let names: Vec<&str> = records.iter().map(|r| r.0.as_str()).collect();
        for want in [
            "POINT",
            "ANALOG",
            "DESCRIPTIONS",
            "EVENT",
            "GAITCAST",
            "EVENTS_LEFT_OUT",
        ] {
            assert!(names.contains(&want), "no {want} record in {names:?}");
        }
        assert!(records.iter().all(|r| r.1.len() <= 127));
        let left_out = records
            .iter()
            .find(|r| r.0 == "EVENTS_LEFT_OUT")
            .expect("record");
        assert!(left_out.1.starts_with("gait events past"), "{}", left_out.1);
    }

    #[test]
    fn events_past_the_parameter_section_are_left_out_and_counted() {
        let mut meta = SessionMeta::new("long", 100.0, vec![gaitcast_wire::Leg::Left], "test");
        meta.labels.subject = "Ada L".into();
        let analog = vec![Analog {
            column: 0,
            label: "t_s".into(),
            unit: "s".into(),
            description: "time since session start".into(),
        }];
        let gait_total = 20_000u64;
        let mut events = Vec::new();
        for k in 0..gait_total {
            if k % 1000 == 999 {
                events.push(C3dEvent {
                    frame: k * 10,
                    context: "General",
                    label: format!("mark {k}"),
                });
            }
            events.push(C3dEvent {
                frame: k * 10,
                context: if k % 2 == 0 { "Left" } else { "Right" },
                label: if k % 4 < 2 { "Foot Strike" } else { "Foot Off" }.into(),
            });
        }
        let mut plan = Plan {
            names: vec!["t_s".into()],
            analog,
            events,
            events_left_out: 0,
            frames: gait_total * 10,
        };
        let params = parameters(&meta, &mut plan).expect("fits by leaving gait events out");
        assert!(params.len() <= MAX_PARAM_BLOCKS * BLOCK_BYTES);
        let user: Vec<&C3dEvent> = plan
            .events
            .iter()
            .filter(|e| e.context == "General")
            .collect();
        assert_eq!(user.len(), 20, "every user event is kept");
        assert_eq!(user[19].label, "mark 19999");
        let gait: Vec<u64> = plan
            .events
            .iter()
            .filter(|e| e.context != "General")
            .map(|e| e.frame)
            .collect();
        assert!(gait.len() > 2000, "only {} gait events fit", gait.len());
        assert_eq!(gait.len() + plan.events_left_out, gait_total as usize);
        // The first ones in time are kept, and one more would not fit.
        assert!(gait.iter().enumerate().all(|(i, f)| *f == i as u64 * 10));
        let mut one_more = plan.events.clone();
        one_more.push(C3dEvent {
            frame: gait.len() as u64 * 10,
            context: "Left",
            label: "Foot Strike".into(),
        });
        plan.events = one_more;
        assert!(encode_parameters(&meta, &groups(&meta, &plan)).is_err());
    }
}
