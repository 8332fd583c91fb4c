//! Reading the analog channels of a C3D file, for `gaitcast import` (a lab's insole,
//! force-plate or IMU channels recorded by Vicon Nexus, Qualisys, Motive, ...).
//!
//! What is read (the C3D manual's layout; processor type Intel only, the type nearly every
//! C3D writer uses today; DEC and MIPS files are refused with a message naming the type):
//! - the header (parameter block, point and analog counts, first and last frame, scale, data
//!   block, frame rate) and the parameter section;
//! - `ANALOG:USED`, `ANALOG:RATE`, `ANALOG:LABELS` (then `LABELS2`, ... past 255 channels;
//!   a channel without a label is named `ANALOG<n>`, 1-based), `ANALOG:SCALE`,
//!   `ANALOG:OFFSET`, `ANALOG:GEN_SCALE`, `ANALOG:FORMAT` (`UNSIGNED` integers);
//!   `POINT:USED`, `POINT:RATE`, `POINT:SCALE` (negative: floating-point data), the frame count
//!   from `TRIAL:ACTUAL_START_FIELD`/`ACTUAL_END_FIELD` when present (files past 65535
//!   frames), else `POINT:LONG_FRAMES`, else the header;
//! - every analog sample, as `(stored - OFFSET) x SCALE x GEN_SCALE` (the manual's rule, for
//!   integer and floating-point files alike), at `ANALOG:RATE` (several samples per frame when
//!   the analog rate is a multiple of the frame rate). Point data is skipped.
//!
//! The channels come with a time column [`TIME_COLUMN`]: `(first frame - 1) / POINT:RATE +
//! k / ANALOG:RATE` seconds for analog sample `k`.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use crate::c3d::BLOCK_BYTES;
use crate::error::{io_at, RecordingError, Result};

/// The name of the time column a C3D file is given for the import map's `time_column`
/// (a channel of the file with this label comes first and wins).
pub const TIME_COLUMN: &str = "c3d_time_s";

/// Intel processor type (little-endian integers, IEEE floats).
const PROCESSOR_INTEL: u8 = 84;

/// The analog channels of a C3D file, in real units (see the module doc).
#[derive(Debug, Clone)]
pub struct C3dAnalog {
    /// Channel labels (trimmed), one per analog channel, in file order.
    pub labels: Vec<String>,
    /// `ANALOG:UNITS`, trimmed (empty where the file gives none).
    pub units: Vec<String>,
    /// Analog samples per second per channel.
    pub rate_hz: f64,
    /// Frames per second (`POINT:RATE`).
    pub frame_rate_hz: f64,
    /// Number of the first frame (1 in most files).
    pub first_frame: u32,
    /// Frames in the data section.
    pub frames: u64,
    /// Samples per channel and frame.
    pub samples_per_frame: usize,
    /// `values[i]` holds channel `i`'s samples when `keep(label)` was true, else is empty.
    pub values: Vec<Vec<f64>>,
}

impl C3dAnalog {
    /// Seconds of each analog sample: `(first_frame - 1) / frame rate + k / analog rate`.
    pub fn times_s(&self) -> Vec<f64> {
        let n = self.frames as usize * self.samples_per_frame;
        let t0 = f64::from(self.first_frame.saturating_sub(1)) / self.frame_rate_hz;
        (0..n).map(|k| t0 + k as f64 / self.rate_hz).collect()
    }
}

/// One parameter: type (-1 char, 1 byte, 2 int16, 4 float), dimensions, data.
#[derive(Debug, Clone)]
struct Param {
    kind: i8,
    dims: Vec<usize>,
    data: Vec<u8>,
}

impl Param {
    fn count(&self) -> usize {
        self.dims.iter().product::<usize>().max(1)
    }
    fn u16s(&self) -> Vec<u16> {
        match self.kind {
            2 => self
                .data
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]]))
                .collect(),
            1 => self.data.iter().map(|b| u16::from(*b)).collect(),
            4 => self.f32s().iter().map(|v| v.max(0.0) as u16).collect(),
            _ => Vec::new(),
        }
    }
    fn i16s(&self) -> Vec<i16> {
        self.u16s().into_iter().map(|v| v as i16).collect()
    }
    fn f32s(&self) -> Vec<f32> {
        match self.kind {
            4 => self
                .data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
            2 => self.i16s().into_iter().map(f32::from).collect(),
            1 => self.data.iter().map(|b| f32::from(*b)).collect(),
            _ => Vec::new(),
        }
    }
    /// Character data as strings: `[width, n]` gives n strings, `[width]` or `[]` one.
    fn strings(&self) -> Vec<String> {
        if self.kind != -1 {
            return Vec::new();
        }
        let width = self.dims.first().copied().unwrap_or(1).max(1);
        self.data
            .chunks(width)
            .take(self.count() / width.max(1))
            .map(|c| String::from_utf8_lossy(c).trim().to_string())
            .collect()
    }
}

struct Params {
    by_name: HashMap<String, Param>,
}

impl Params {
    fn get(&self, group: &str, name: &str) -> Option<&Param> {
        self.by_name.get(&format!("{group}:{name}"))
    }
    fn u16(&self, group: &str, name: &str) -> Option<u16> {
        self.get(group, name)
            .and_then(|p| p.u16s().first().copied())
    }
    fn f32(&self, group: &str, name: &str) -> Option<f32> {
        self.get(group, name)
            .and_then(|p| p.f32s().first().copied())
    }
    fn text(&self, group: &str, name: &str) -> Option<String> {
        self.get(group, name)
            .map(|p| String::from_utf8_lossy(&p.data).trim().to_ascii_uppercase())
    }
    /// `NAME`, `NAME2`, `NAME3`, ... concatenated (the manual's convention past 255).
    fn strings_continued(&self, group: &str, name: &str) -> Vec<String> {
        let mut out = Vec::new();
        let mut k = 1;
        while let Some(p) = self.get(
            group,
            &if k == 1 {
                name.to_string()
            } else {
                format!("{name}{k}")
            },
        ) {
            out.extend(p.strings());
            k += 1;
        }
        out
    }
}

fn bad(path: &Path, message: String) -> RecordingError {
    RecordingError::Import {
        path: path.to_path_buf(),
        message: format!("C3D: {message}"),
    }
}

/// The fixed-size header fields used here (words numbered from 1 as in the manual).
struct Header {
    param_block: u8,
    point_count: u16,
    analog_total: u16,
    first_frame: u16,
    last_frame: u16,
    scale: f32,
    data_block: u16,
    frame_rate_hz: f32,
}

fn header(path: &Path, h: &[u8]) -> Result<Header> {
    if h.len() < BLOCK_BYTES {
        return Err(bad(
            path,
            format!("{} bytes, shorter than a header", h.len()),
        ));
    }
    if h[1] != 0x50 {
        return Err(bad(
            path,
            format!(
                "byte 2 is {:#04x}, not the C3D key 0x50: not a C3D file",
                h[1]
            ),
        ));
    }
    let w = |word: usize| u16::from_le_bytes([h[2 * (word - 1)], h[2 * (word - 1) + 1]]);
    let f = |word: usize| {
        let at = 2 * (word - 1);
        f32::from_le_bytes([h[at], h[at + 1], h[at + 2], h[at + 3]])
    };
    Ok(Header {
        param_block: h[0],
        point_count: w(2),
        analog_total: w(3),
        first_frame: w(4),
        last_frame: w(5),
        scale: f(7),
        data_block: w(9),
        frame_rate_hz: f(11),
    })
}

/// Parses the parameter section (`section` starts at its first block).
fn parameters(path: &Path, section: &[u8]) -> Result<Params> {
    if section.len() < 4 {
        return Err(bad(path, "the parameter section is cut".into()));
    }
    if section[3] != PROCESSOR_INTEL {
        let kind = match section[3] {
            85 => "DEC",
            86 => "MIPS (big-endian)",
            _ => "unknown",
        };
        return Err(bad(
            path,
            format!(
                "processor type {} ({kind}); only Intel (84) files are read: re-save the file \
                 as Intel/PC in the lab software",
                section[3]
            ),
        ));
    }
    let blocks = usize::from(section[2]).max(1);
    let end = (blocks * BLOCK_BYTES).min(section.len());
    let byte = |at: usize| {
        section
            .get(at)
            .copied()
            .filter(|_| at < end)
            .ok_or_else(|| {
                bad(
                    path,
                    format!("parameter record past the section end (byte {at})"),
                )
            })
    };
    let mut groups: HashMap<u8, String> = HashMap::new();
    let mut raw: Vec<(u8, String, Param)> = Vec::new();
    let mut p = 4usize;
    loop {
        let name_len = byte(p)? as i8;
        if name_len == 0 {
            break;
        }
        let len = usize::from(name_len.unsigned_abs());
        let id = byte(p + 1)? as i8;
        let name_end = p + 2 + len;
        if name_end + 2 > end {
            return Err(bad(path, format!("parameter record at byte {p} is cut")));
        }
        let name = String::from_utf8_lossy(&section[p + 2..name_end]).to_ascii_uppercase();
        let q = name_end;
        let offset = usize::from(u16::from_le_bytes([section[q], section[q + 1]]));
        if id < 0 {
            groups.insert(id.unsigned_abs(), name);
        } else if id > 0 {
            let kind = byte(q + 2)? as i8;
            let ndims = usize::from(byte(q + 3)?);
            let mut dims = Vec::with_capacity(ndims);
            for d in 0..ndims {
                dims.push(usize::from(byte(q + 4 + d)?));
            }
            let elem = usize::from(kind.unsigned_abs());
            let n = dims.iter().product::<usize>().max(1) * elem;
            let start = q + 4 + ndims;
            if !matches!(kind, -1 | 1 | 2 | 4) || start + n > end {
                return Err(bad(
                    path,
                    format!("parameter {name}: type {kind} with {n} bytes does not fit"),
                ));
            }
            let data = section[start..start + n].to_vec();
            raw.push((id.unsigned_abs(), name, Param { kind, dims, data }));
        }
        if offset == 0 {
            break;
        }
        p = q + offset;
    }
    let mut by_name = HashMap::new();
    for (gid, name, param) in raw {
        if let Some(g) = groups.get(&gid) {
            by_name.insert(format!("{g}:{name}"), param);
        }
    }
    Ok(Params { by_name })
}

/// What the data section holds, from the header and the parameters.
struct Layout {
    point_used: usize,
    analog_used: usize,
    samples_per_frame: usize,
    float: bool,
    unsigned: bool,
    data_offset_bytes: u64,
    frames: u64,
    first_frame: u32,
    frame_rate_hz: f64,
    rate_hz: f64,
}

fn layout(path: &Path, h: &Header, p: &Params) -> Result<Layout> {
    let point_used = usize::from(p.u16("POINT", "USED").unwrap_or(h.point_count));
    let analog_used = usize::from(p.u16("ANALOG", "USED").unwrap_or(0));
    if analog_used == 0 {
        return Err(bad(
            path,
            "no analog channels (ANALOG:USED is 0 or absent)".into(),
        ));
    }
    let frame_rate_hz = f64::from(p.f32("POINT", "RATE").unwrap_or(h.frame_rate_hz));
    let rate_hz = f64::from(p.f32("ANALOG", "RATE").unwrap_or(0.0));
    if !(frame_rate_hz.is_finite() && frame_rate_hz > 0.0 && rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(bad(
            path,
            format!("frame rate {frame_rate_hz} Hz and analog rate {rate_hz} Hz must be positive"),
        ));
    }
    let samples_per_frame = if h.analog_total > 0 {
        usize::from(h.analog_total) / analog_used
    } else {
        (rate_hz / frame_rate_hz).round() as usize
    };
    let expected = samples_per_frame as f64 * frame_rate_hz;
    if samples_per_frame == 0 || ((expected - rate_hz) / rate_hz).abs() > 0.01 {
        return Err(bad(
            path,
            format!(
                "{} analog values per frame for {analog_used} channels do not match ANALOG:RATE \
                 {rate_hz} Hz at POINT:RATE {frame_rate_hz} Hz",
                h.analog_total
            ),
        ));
    }
    let scale = p.f32("POINT", "SCALE").unwrap_or(h.scale);
    let data_block = if h.data_block > 0 {
        h.data_block
    } else {
        p.u16("POINT", "DATA_START").unwrap_or(0)
    };
    if data_block == 0 {
        return Err(bad(
            path,
            "no data block in the header or POINT:DATA_START".into(),
        ));
    }
    let words = |name: &str| {
        p.get("TRIAL", name).and_then(|q| {
            let w = q.u16s();
            (w.len() >= 2).then(|| u32::from(w[0]) | (u32::from(w[1]) << 16))
        })
    };
    let (first_frame, frames) = match (words("ACTUAL_START_FIELD"), words("ACTUAL_END_FIELD")) {
        (Some(s), Some(e)) if e >= s && s > 0 => (s, u64::from(e - s) + 1),
        _ => {
            let first = u32::from(h.first_frame.max(1));
            let header_frames = u64::from(h.last_frame.saturating_sub(h.first_frame)) + 1;
            let long = p
                .f32("POINT", "LONG_FRAMES")
                .filter(|v| v.is_finite() && *v >= 65535.0)
                .map(|v| v as u64);
            (first, long.unwrap_or(header_frames))
        }
    };
    Ok(Layout {
        point_used,
        analog_used,
        samples_per_frame,
        float: scale < 0.0,
        unsigned: p.text("ANALOG", "FORMAT").as_deref() == Some("UNSIGNED"),
        data_offset_bytes: (u64::from(data_block) - 1) * BLOCK_BYTES as u64,
        frames,
        first_frame,
        frame_rate_hz,
        rate_hz,
    })
}

/// Reads `path`'s analog channels; only channels for which `keep(label)` is true get values
/// (the others stay empty, so a file with many channels costs the memory of the used ones).
pub fn read_c3d_analog(path: &Path, keep: &dyn Fn(&str) -> bool) -> Result<C3dAnalog> {
    let file = File::open(path).map_err(io_at(path))?;
    let mut r = BufReader::new(file);
    let mut head = vec![0u8; BLOCK_BYTES];
    r.read_exact(&mut head).map_err(io_at(path))?;
    let h = header(path, &head)?;
    let param_at = (u64::from(h.param_block.max(1)) - 1) * BLOCK_BYTES as u64;
    r.seek(SeekFrom::Start(param_at)).map_err(io_at(path))?;
    let mut first = vec![0u8; BLOCK_BYTES];
    r.read_exact(&mut first).map_err(io_at(path))?;
    let blocks = usize::from(first[2]).max(1);
    let mut section = first;
    section.resize(blocks * BLOCK_BYTES, 0);
    r.read_exact(&mut section[BLOCK_BYTES..])
        .map_err(io_at(path))?;
    let params = parameters(path, &section)?;
    let l = layout(path, &h, &params)?;

    let n = l.analog_used;
    let mut labels = params.strings_continued("ANALOG", "LABELS");
    labels.truncate(n);
    while labels.len() < n {
        labels.push(format!("ANALOG{}", labels.len() + 1));
    }
    for (i, label) in labels.iter_mut().enumerate() {
        if label.is_empty() {
            *label = format!("ANALOG{}", i + 1);
        }
    }
    let mut units = params.strings_continued("ANALOG", "UNITS");
    units.resize(n, String::new());
    let per = |name: &str, default: f64| -> Vec<f64> {
        let mut v: Vec<f64> = match params.get("ANALOG", name) {
            Some(p) if name == "OFFSET" && l.unsigned => {
                p.u16s().into_iter().map(f64::from).collect()
            }
            Some(p) if name == "OFFSET" => p.i16s().into_iter().map(f64::from).collect(),
            Some(p) => p.f32s().into_iter().map(f64::from).collect(),
            None => Vec::new(),
        };
        v.resize(n, default);
        v
    };
    let scales = per("SCALE", 1.0);
    let offsets = per("OFFSET", 0.0);
    let gen_scale = f64::from(params.f32("ANALOG", "GEN_SCALE").unwrap_or(1.0));
    let kept: Vec<bool> = labels.iter().map(|s| keep(s)).collect();
    let values = read_samples(path, &mut r, &l, &kept, |i, stored| {
        (stored - offsets[i]) * scales[i] * gen_scale
    })?;
    Ok(C3dAnalog {
        labels,
        units,
        rate_hz: l.rate_hz,
        frame_rate_hz: l.frame_rate_hz,
        first_frame: l.first_frame,
        frames: l.frames,
        samples_per_frame: l.samples_per_frame,
        values,
    })
}

/// Reads the data section frame by frame; `real(channel, stored)` gives the value.
fn read_samples<R: Read + Seek>(
    path: &Path,
    r: &mut R,
    l: &Layout,
    kept: &[bool],
    real: impl Fn(usize, f64) -> f64,
) -> Result<Vec<Vec<f64>>> {
    let width = if l.float { 4 } else { 2 };
    let point_bytes = l.point_used * 4 * width;
    let analog_values = l.samples_per_frame * l.analog_used;
    let frame_bytes = point_bytes + analog_values * width;
    let total = l.frames as usize * l.samples_per_frame;
    let mut values: Vec<Vec<f64>> = kept
        .iter()
        .map(|k| {
            if *k {
                Vec::with_capacity(total)
            } else {
                Vec::new()
            }
        })
        .collect();
    r.seek(SeekFrom::Start(l.data_offset_bytes))
        .map_err(io_at(path))?;
    let mut frame = vec![0u8; frame_bytes];
    for f in 0..l.frames {
        r.read_exact(&mut frame).map_err(|e| {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                bad(
                    path,
                    format!(
                        "the data section ends in frame {} of {} (file cut?)",
                        f + 1,
                        l.frames
                    ),
                )
            } else {
                io_at(path)(e)
            }
        })?;
        let analog = &frame[point_bytes..];
        for k in 0..analog_values {
            let ch = k % l.analog_used;
            if !kept[ch] {
                continue;
            }
            let b = &analog[k * width..(k + 1) * width];
            let stored = match (l.float, l.unsigned) {
                (true, _) => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                (false, true) => f64::from(u16::from_le_bytes([b[0], b[1]])),
                (false, false) => f64::from(i16::from_le_bytes([b[0], b[1]])),
            };
            values[ch].push(real(ch, stored));
        }
    }
    Ok(values)
}
