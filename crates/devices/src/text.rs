//! The configured text-line format (docs/protocol.md, "Text lines"): one sample per line,
//! named CSV columns, for labs whose Arduino firmware prints CSV.
//!
//! Columns come from the devices file (`columns = [...]`) or, if none are configured, from a
//! header line the device prints (a line whose first field is a known column name). A bad line
//! is a counted error, never a crash; the decoder resyncs at the next newline.

use crate::protocol::{DeviceKind, IMU_CHANNELS, SHOE_CHANNELS, SHOE_MAX_COUNTS};
use crate::sample::{ImuSample, SampleData, ShoeSample};

/// Longest accepted line (bytes, without the newline).
pub const MAX_LINE_LEN: usize = 1024;

/// Column names accepted for the device clock (ms) and the sequence number.
pub const CLOCK_COLUMNS: [&str; 3] = ["device_ms", "t_ms", "millis"];
pub const SEQ_COLUMN: &str = "seq";

/// Text format settings from the devices file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextFormat {
    /// Column names in line order. Empty: read them from the device's header line.
    #[serde(default)]
    pub columns: Vec<String>,
    /// Field separator (default ',').
    #[serde(default = "default_delimiter")]
    pub delimiter: char,
}

impl Default for TextFormat {
    fn default() -> Self {
        TextFormat {
            columns: Vec::new(),
            delimiter: default_delimiter(),
        }
    }
}

fn default_delimiter() -> char {
    ','
}

/// Why a text line was rejected, with its position in the stream.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TextError {
    #[error("line {line}: longer than {MAX_LINE_LEN} bytes")]
    TooLong { line: u64 },
    #[error("line {line}: not UTF-8")]
    NotUtf8 { line: u64 },
    #[error("line {line}: {got} fields, the layout has {expected}")]
    FieldCount {
        line: u64,
        got: usize,
        expected: usize,
    },
    #[error("line {line}, column {column} ({name}): cannot read {text:?} as a number")]
    Number {
        line: u64,
        column: usize,
        name: String,
        text: String,
    },
    #[error("line {line}, column {column} ({name}): {value} outside {min}..={max}")]
    Range {
        line: u64,
        column: usize,
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("line {line}: sample before any header line (no columns configured)")]
    NoLayout { line: u64 },
    #[error("layout is missing required column {name:?} for a {kind:?} device")]
    MissingColumn { name: String, kind: DeviceKind },
}

/// Where each known quantity sits in the line.
#[derive(Debug, Clone, PartialEq)]
struct Layout {
    n_fields: usize,
    names: Vec<String>,
    clock: Option<usize>,
    seq: Option<usize>,
    /// For IMU: index per IMU_CHANNELS entry; for shoes per SHOE_CHANNELS entry.
    channels: Vec<Option<usize>>,
}

/// IMU channels a text IMU line must have: Euler (3) and gyro (3). Quaternion and
/// accelerations are optional and NaN when absent.
const IMU_REQUIRED: [usize; 6] = [0, 1, 2, 7, 8, 9];

impl Layout {
    fn new(kind: DeviceKind, names: &[String]) -> Result<Self, TextError> {
        let find = |n: &str| names.iter().position(|c| c.trim() == n);
        let clock = CLOCK_COLUMNS.iter().find_map(|n| find(n));
        let seq = find(SEQ_COLUMN);
        let wanted: &[&str] = match kind {
            DeviceKind::Imu => &IMU_CHANNELS,
            DeviceKind::Shoe => &SHOE_CHANNELS,
        };
        let channels: Vec<Option<usize>> = wanted.iter().map(|n| find(n)).collect();
        let required: Vec<usize> = match kind {
            DeviceKind::Imu => IMU_REQUIRED.to_vec(),
            DeviceKind::Shoe => (0..4).collect(),
        };
        for i in required {
            if channels[i].is_none() {
                return Err(TextError::MissingColumn {
                    name: wanted[i].to_string(),
                    kind,
                });
            }
        }
        Ok(Layout {
            n_fields: names.len(),
            names: names.iter().map(|n| n.trim().to_string()).collect(),
            clock,
            seq,
            channels,
        })
    }
}

/// A decoded text line.
#[derive(Debug, Clone, PartialEq)]
pub enum TextEvent {
    Sample {
        seq: Option<u16>,
        device_ms: Option<u32>,
        data: SampleData,
        line: Vec<u8>,
    },
    /// A header line set (or reset) the column layout.
    Header(Vec<String>),
    Error(TextError),
}

/// Counters of a [`TextLineDecoder`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TextStats {
    pub bytes: u64,
    pub lines: u64,
    pub samples: u64,
    pub errors: u64,
    pub seq_gaps: u64,
}

/// Streaming line decoder for one device.
#[derive(Debug)]
pub struct TextLineDecoder {
    kind: DeviceKind,
    delimiter: char,
    layout: Option<Layout>,
    buf: Vec<u8>,
    too_long: bool,
    line_no: u64,
    last_seq: Option<u16>,
    stats: TextStats,
}

impl TextLineDecoder {
    /// A decoder for a device of `kind`. Fails if configured columns lack a required one.
    pub fn new(kind: DeviceKind, format: &TextFormat) -> Result<Self, TextError> {
        let layout = if format.columns.is_empty() {
            None
        } else {
            Some(Layout::new(kind, &format.columns)?)
        };
        Ok(TextLineDecoder {
            kind,
            delimiter: format.delimiter,
            layout,
            buf: Vec::with_capacity(256),
            too_long: false,
            line_no: 0,
            last_seq: None,
            stats: TextStats::default(),
        })
    }

    pub fn stats(&self) -> TextStats {
        self.stats
    }

    /// Forget a partial line and the sequence history (after a reconnect).
    pub fn reset_stream(&mut self) {
        self.buf.clear();
        self.too_long = false;
        self.last_seq = None;
    }

    /// Feed bytes; `on_event` is called per complete line (`\n`, optional `\r`).
    pub fn feed(&mut self, bytes: &[u8], mut on_event: impl FnMut(TextEvent)) {
        for &b in bytes {
            self.stats.bytes += 1;
            if b != b'\n' {
                if self.buf.len() < MAX_LINE_LEN {
                    self.buf.push(b);
                } else {
                    self.too_long = true;
                }
                continue;
            }
            self.line_no += 1;
            self.stats.lines += 1;
            let line = std::mem::take(&mut self.buf);
            let event = if self.too_long {
                self.too_long = false;
                Some(TextEvent::Error(TextError::TooLong { line: self.line_no }))
            } else {
                self.parse_line(line)
            };
            match &event {
                Some(TextEvent::Error(_)) => self.stats.errors += 1,
                Some(TextEvent::Sample { seq, .. }) => {
                    self.stats.samples += 1;
                    if let Some(s) = seq {
                        self.track_seq(*s);
                    }
                }
                _ => {}
            }
            if let Some(e) = event {
                on_event(e);
            }
        }
    }

    fn track_seq(&mut self, seq: u16) {
        if let Some(last) = self.last_seq {
            let delta = seq.wrapping_sub(last);
            if delta > 1 && delta < 0x8000 {
                self.stats.seq_gaps += u64::from(delta - 1);
            }
        }
        self.last_seq = Some(seq);
    }

    fn parse_line(&mut self, line: Vec<u8>) -> Option<TextEvent> {
        let line_no = self.line_no;
        let Ok(text) = std::str::from_utf8(&line) else {
            return Some(TextEvent::Error(TextError::NotUtf8 { line: line_no }));
        };
        let text = text.trim_end_matches('\r').trim();
        if text.is_empty() || text.starts_with('#') {
            return None;
        }
        let fields: Vec<&str> = text.split(self.delimiter).map(str::trim).collect();
        if is_header(&fields) {
            let names: Vec<String> = fields.iter().map(|s| s.to_string()).collect();
            return Some(match Layout::new(self.kind, &names) {
                Ok(layout) => {
                    self.layout = Some(layout);
                    self.last_seq = None;
                    TextEvent::Header(names)
                }
                Err(e) => TextEvent::Error(e),
            });
        }
        let Some(layout) = &self.layout else {
            return Some(TextEvent::Error(TextError::NoLayout { line: line_no }));
        };
        Some(match parse_fields(self.kind, layout, &fields, line_no) {
            Ok((seq, device_ms, data)) => TextEvent::Sample {
                seq,
                device_ms,
                data,
                line,
            },
            Err(e) => TextEvent::Error(e),
        })
    }
}

fn is_header(fields: &[&str]) -> bool {
    let known = |f: &str| {
        CLOCK_COLUMNS.contains(&f)
            || f == SEQ_COLUMN
            || IMU_CHANNELS.contains(&f)
            || SHOE_CHANNELS.contains(&f)
    };
    fields
        .first()
        .is_some_and(|f| f.parse::<f64>().is_err() && known(f))
}

type Parsed = (Option<u16>, Option<u32>, SampleData);

fn parse_fields(
    kind: DeviceKind,
    layout: &Layout,
    fields: &[&str],
    line: u64,
) -> Result<Parsed, TextError> {
    if fields.len() != layout.n_fields {
        return Err(TextError::FieldCount {
            line,
            got: fields.len(),
            expected: layout.n_fields,
        });
    }
    let num = |col: usize| -> Result<f64, TextError> {
        let text = fields[col];
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(TextError::Number {
                line,
                column: col + 1,
                name: layout.names[col].clone(),
                text: text.to_string(),
            }),
        }
    };
    let ranged = |col: usize, min: f64, max: f64| -> Result<f64, TextError> {
        let v = num(col)?;
        if v < min || v > max {
            return Err(TextError::Range {
                line,
                column: col + 1,
                name: layout.names[col].clone(),
                value: v,
                min,
                max,
            });
        }
        Ok(v)
    };
    let seq = layout
        .seq
        .map(|c| ranged(c, 0.0, f64::from(u16::MAX)))
        .transpose()?
        .map(|v| v as u16);
    let device_ms = layout
        .clock
        .map(|c| ranged(c, 0.0, f64::from(u32::MAX)))
        .transpose()?
        .map(|v| v as u32);
    let get = |i: usize| -> Result<f64, TextError> {
        match layout.channels[i] {
            Some(c) => num(c),
            None => Ok(f64::NAN),
        }
    };
    let data = match kind {
        DeviceKind::Imu => {
            let mut v = [0.0f64; 16];
            for (i, slot) in v.iter_mut().enumerate() {
                *slot = get(i)?;
            }
            SampleData::Imu(ImuSample {
                euler_deg: [v[0], v[1], v[2]],
                quat: [v[3], v[4], v[5], v[6]],
                gyro_dps: [v[7], v[8], v[9]],
                acc_ms2: [v[10], v[11], v[12]],
                lin_acc_ms2: [v[13], v[14], v[15]],
            })
        }
        DeviceKind::Shoe => {
            let mut counts = [0.0f64; 4];
            for (i, slot) in counts.iter_mut().enumerate() {
                let col = layout.channels[i].ok_or(TextError::MissingColumn {
                    name: SHOE_CHANNELS[i].to_string(),
                    kind,
                })?;
                *slot = ranged(col, 0.0, f64::from(SHOE_MAX_COUNTS))?;
            }
            SampleData::Shoe(ShoeSample { counts })
        }
    };
    Ok((seq, device_ms, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(dec: &mut TextLineDecoder, bytes: &[u8]) -> Vec<TextEvent> {
        let mut out = Vec::new();
        dec.feed(bytes, |e| out.push(e));
        out
    }

    #[test]
    fn header_sets_the_column_order_and_samples_decode() {
        let mut dec =
            TextLineDecoder::new(DeviceKind::Shoe, &TextFormat::default()).expect("format");
        let ev = collect(
            &mut dec,
            b"toe,millis,heel,met_outer,met_inner,extra\r\n1,100,2,3,4,x\n",
        );
        assert!(matches!(ev[0], TextEvent::Header(_)), "{ev:?}");
        match &ev[1] {
            TextEvent::Sample {
                device_ms,
                data: SampleData::Shoe(s),
                seq,
                ..
            } => {
                assert_eq!(*device_ms, Some(100));
                assert_eq!(*seq, None);
                assert_eq!(s.counts, [2.0, 1.0, 4.0, 3.0]);
            }
            other => panic!("expected a sample, got {other:?}"),
        }
    }

    #[test]
    fn bad_lines_are_counted_and_the_next_good_line_decodes() {
        let fmt = TextFormat {
            columns: ["seq", "heel", "toe", "met_inner", "met_outer"]
                .map(String::from)
                .to_vec(),
            delimiter: ',',
        };
        let mut dec = TextLineDecoder::new(DeviceKind::Shoe, &fmt).expect("format");
        let mut input = Vec::new();
        input.extend_from_slice(b"1,10,20,30,40\n");
        input.extend_from_slice(b"2,10,20,30\n"); // missing field
        input.extend_from_slice(b"3,10,abc,30,40\n"); // not a number
        input.extend_from_slice(b"4,10,5000,30,40\n"); // over 12 bits
        input.extend_from_slice(&[0xFF, 0xFE, b'\n']); // not UTF-8
        input.extend(std::iter::repeat_n(b'1', 3000));
        input.push(b'\n'); // too long
        input.extend_from_slice(b"9,1,2,3,4\n"); // good, after a gap of 4..8
        let ev = collect(&mut dec, &input);
        let samples = ev
            .iter()
            .filter(|e| matches!(e, TextEvent::Sample { .. }))
            .count();
        assert_eq!(samples, 2);
        let st = dec.stats();
        assert_eq!(st.errors, 5);
        assert_eq!(st.seq_gaps, 7);
        let msgs: Vec<String> = ev
            .iter()
            .filter_map(|e| match e {
                TextEvent::Error(e) => Some(e.to_string()),
                _ => None,
            })
            .collect();
        assert!(msgs[1].contains("line 3, column 3 (toe)"), "{msgs:?}");
        assert!(msgs[2].contains("outside 0..=4095"), "{msgs:?}");
    }

    #[test]
    fn configured_imu_layout_needs_euler_and_gyro() {
        let fmt = TextFormat {
            columns: vec!["euler_pitch_deg".into()],
            delimiter: ',',
        };
        assert!(matches!(
            TextLineDecoder::new(DeviceKind::Imu, &fmt),
            Err(TextError::MissingColumn { .. })
        ));
        let cols = [
            "t_ms",
            "euler_heading_deg",
            "euler_roll_deg",
            "euler_pitch_deg",
            "gyro_x_dps",
            "gyro_y_dps",
            "gyro_z_dps",
        ];
        let fmt = TextFormat {
            columns: cols.map(String::from).to_vec(),
            delimiter: ';',
        };
        let mut dec = TextLineDecoder::new(DeviceKind::Imu, &fmt).expect("format");
        let ev = collect(&mut dec, b"10;1.5;2;-3;4;5;6\n");
        match &ev[0] {
            TextEvent::Sample {
                data: SampleData::Imu(s),
                device_ms,
                ..
            } => {
                assert_eq!(*device_ms, Some(10));
                assert_eq!(s.euler_deg, [1.5, 2.0, -3.0]);
                assert_eq!(s.gyro_dps, [4.0, 5.0, 6.0]);
                assert!(
                    s.quat.iter().all(|q| q.is_nan()),
                    "absent columns are NaN, not invented"
                );
            }
            other => panic!("expected a sample, got {other:?}"),
        }
    }

    #[test]
    fn sample_before_header_is_an_error_not_a_guess() {
        let mut dec =
            TextLineDecoder::new(DeviceKind::Shoe, &TextFormat::default()).expect("format");
        let ev = collect(
            &mut dec,
            b"1,2,3,4\nheel,toe,met_inner,met_outer\n1,2,3,4\n",
        );
        assert!(matches!(
            ev[0],
            TextEvent::Error(TextError::NoLayout { line: 1 })
        ));
        assert!(matches!(ev[2], TextEvent::Sample { .. }));
    }
}
