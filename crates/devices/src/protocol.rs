//! The gaitcast binary device protocol (docs/protocol.md, byte for byte).
//!
//! On the wire every frame is `COBS(body) 0x00`. The body is
//! `[magic_version u8][msg_type u8][device_type u8][device_id u8][seq u16 LE][device_ms u32 LE]
//! [payload ...][crc u16 LE]` where the CRC is CRC-16/IBM-3740 (a.k.a. CCITT-FALSE: poly 0x1021,
//! init 0xFFFF, no reflection, no xorout) over every body byte before it.
//!
//! [`StreamDecoder`] is a streaming state machine over arbitrary byte chunks: garbage, lost
//! bytes, truncated frames and flipped bits are counted in [`DecoderStats`] and the decoder
//! resynchronises at the next 0x00; it never panics on any input.

/// High nibble 0xA = gaitcast magic, low nibble = protocol version 1.
pub const MAGIC_VERSION: u8 = 0xA1;
/// `msg_type` of a sample frame.
pub const MSG_SAMPLE: u8 = 0x01;
/// `msg_type` of a hello frame (firmware version and channel layout).
pub const MSG_HELLO: u8 = 0x02;
/// `device_type` of a BNO055 tibia IMU.
pub const DEVICE_IMU: u8 = 0x01;
/// `device_type` of a four-sensor pressure shoe.
pub const DEVICE_SHOE: u8 = 0x02;
/// Bytes of the body header before the payload.
pub const HEADER_LEN: usize = 10;
/// Bytes of the CRC trailer.
pub const CRC_LEN: usize = 2;
/// IMU sample payload: 16 x i16.
pub const IMU_PAYLOAD_LEN: usize = 32;
/// Shoe sample payload: 4 x u16.
pub const SHOE_PAYLOAD_LEN: usize = 8;
/// Largest body the decoder accepts (a hello frame with a long layout fits easily).
pub const MAX_BODY_LEN: usize = 1024;
pub use gaitcast_gait::registers::{
    ImuRaw, ShoeRaw, ACC_LSB_PER_MS2, EULER_LSB_PER_DEG, GYRO_LSB_PER_DPS, QUAT_LSB_PER_UNIT,
    SHOE_MAX_COUNTS,
};

const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// CRC-16/IBM-3740 of `bytes` (check value of "123456789" is 0x29B1).
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

/// The kind of device that sent a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceKind {
    Imu,
    Shoe,
}

impl DeviceKind {
    pub fn code(self) -> u8 {
        match self {
            DeviceKind::Imu => DEVICE_IMU,
            DeviceKind::Shoe => DEVICE_SHOE,
        }
    }
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            DEVICE_IMU => Some(DeviceKind::Imu),
            DEVICE_SHOE => Some(DeviceKind::Shoe),
            _ => None,
        }
    }
    /// The kind of device a role expects.
    pub fn of_role(role: gaitcast_wire::DeviceRole) -> Self {
        use gaitcast_wire::DeviceRole::*;
        match role {
            LeftImu | RightImu => DeviceKind::Imu,
            LeftShoe | RightShoe => DeviceKind::Shoe,
        }
    }
}

/// Appends the IMU payload: the 16 registers in [`IMU_CHANNELS`] order, i16 little endian.
fn write_imu(raw: &ImuRaw, out: &mut Vec<u8>) {
    let all = raw
        .euler
        .iter()
        .chain(&raw.quat)
        .chain(&raw.gyro)
        .chain(&raw.acc)
        .chain(&raw.lin_acc);
    for v in all {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Reads an IMU payload of exactly [`IMU_PAYLOAD_LEN`] bytes.
fn read_imu(payload: &[u8]) -> Option<ImuRaw> {
    if payload.len() != IMU_PAYLOAD_LEN {
        return None;
    }
    let mut v = [0i16; 16];
    for (i, chunk) in payload.chunks_exact(2).enumerate() {
        v[i] = i16::from_le_bytes([chunk[0], chunk[1]]);
    }
    Some(ImuRaw {
        euler: [v[0], v[1], v[2]],
        quat: [v[3], v[4], v[5], v[6]],
        gyro: [v[7], v[8], v[9]],
        acc: [v[10], v[11], v[12]],
        lin_acc: [v[13], v[14], v[15]],
    })
}

/// Appends the shoe payload: heel, toe, met_inner, met_outer as u16 little endian.
fn write_shoe(raw: &ShoeRaw, out: &mut Vec<u8>) {
    for c in raw.counts {
        out.extend_from_slice(&c.to_le_bytes());
    }
}

/// Reads a shoe payload of exactly [`SHOE_PAYLOAD_LEN`] bytes.
fn read_shoe(payload: &[u8]) -> Option<ShoeRaw> {
    if payload.len() != SHOE_PAYLOAD_LEN {
        return None;
    }
    let mut counts = [0u16; 4];
    for (i, chunk) in payload.chunks_exact(2).enumerate() {
        counts[i] = u16::from_le_bytes([chunk[0], chunk[1]]);
    }
    Some(ShoeRaw { counts })
}

/// One channel of a hello frame's layout.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelDesc {
    /// Name with unit, e.g. `euler_pitch_deg`.
    pub name: String,
    /// Wire type: 1 = i16 LE, 2 = u16 LE.
    pub wire_type: u8,
    /// Physical units per LSB (e.g. 0.0625 deg for Euler).
    pub unit_per_lsb: f32,
}

/// A hello frame's content.
#[derive(Debug, Clone, PartialEq)]
pub struct Hello {
    pub firmware: String,
    pub channels: Vec<ChannelDesc>,
}

/// Names of the IMU sample channels, in payload order.
pub const IMU_CHANNELS: [&str; 16] = [
    "euler_heading_deg",
    "euler_roll_deg",
    "euler_pitch_deg",
    "quat_w",
    "quat_x",
    "quat_y",
    "quat_z",
    "gyro_x_dps",
    "gyro_y_dps",
    "gyro_z_dps",
    "acc_x_ms2",
    "acc_y_ms2",
    "acc_z_ms2",
    "lin_acc_x_ms2",
    "lin_acc_y_ms2",
    "lin_acc_z_ms2",
];

/// Names of the shoe sample channels, in payload order (12-bit counts).
pub const SHOE_CHANNELS: [&str; 4] = ["heel", "toe", "met_inner", "met_outer"];

/// The standard channel layout of a device kind, as its hello frame announces it.
pub fn standard_layout(kind: DeviceKind) -> Vec<ChannelDesc> {
    match kind {
        DeviceKind::Imu => IMU_CHANNELS
            .iter()
            .enumerate()
            .map(|(i, name)| ChannelDesc {
                name: (*name).to_string(),
                wire_type: 1,
                unit_per_lsb: match i {
                    0..=2 => (1.0 / EULER_LSB_PER_DEG) as f32,
                    3..=6 => (1.0 / QUAT_LSB_PER_UNIT) as f32,
                    7..=9 => (1.0 / GYRO_LSB_PER_DPS) as f32,
                    _ => (1.0 / ACC_LSB_PER_MS2) as f32,
                },
            })
            .collect(),
        DeviceKind::Shoe => SHOE_CHANNELS
            .iter()
            .map(|name| ChannelDesc {
                name: (*name).to_string(),
                wire_type: 2,
                unit_per_lsb: 1.0,
            })
            .collect(),
    }
}

impl Hello {
    fn write(&self, out: &mut Vec<u8>) {
        let fw = truncate_bytes(self.firmware.as_bytes(), 255);
        out.push(fw.len() as u8);
        out.extend_from_slice(fw);
        let n = self.channels.len().min(255);
        out.push(n as u8);
        for ch in &self.channels[..n] {
            let name = truncate_bytes(ch.name.as_bytes(), 255);
            out.push(name.len() as u8);
            out.extend_from_slice(name);
            out.push(ch.wire_type);
            out.extend_from_slice(&ch.unit_per_lsb.to_le_bytes());
        }
    }
    fn read(payload: &[u8]) -> Option<Self> {
        let mut cur = Cursor {
            bytes: payload,
            pos: 0,
        };
        let fw_len = usize::from(cur.u8()?);
        let firmware = String::from_utf8(cur.take(fw_len)?.to_vec()).ok()?;
        let n = usize::from(cur.u8()?);
        let mut channels = Vec::with_capacity(n);
        for _ in 0..n {
            let name_len = usize::from(cur.u8()?);
            let name = String::from_utf8(cur.take(name_len)?.to_vec()).ok()?;
            let wire_type = cur.u8()?;
            let b = cur.take(4)?;
            let unit_per_lsb = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            channels.push(ChannelDesc {
                name,
                wire_type,
                unit_per_lsb,
            });
        }
        if cur.pos != payload.len() {
            return None;
        }
        Some(Hello { firmware, channels })
    }
}

fn truncate_bytes(b: &[u8], max: usize) -> &[u8] {
    &b[..b.len().min(max)]
}

struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn u8(&mut self) -> Option<u8> {
        let b = *self.bytes.get(self.pos)?;
        self.pos += 1;
        Some(b)
    }
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let s = self.bytes.get(self.pos..end)?;
        self.pos = end;
        Some(s)
    }
}

/// The payload of a decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Payload {
    Imu(ImuRaw),
    Shoe(ShoeRaw),
    Hello(Hello),
}

/// One decoded, CRC-checked frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub kind: DeviceKind,
    pub device_id: u8,
    pub seq: u16,
    /// Device clock in ms since the device booted (wraps after 49.7 days).
    pub device_ms: u32,
    pub payload: Payload,
}

/// Encode a frame body (header, payload, CRC) without COBS.
pub fn encode_body(frame: &Frame) -> Vec<u8> {
    let mut body = Vec::with_capacity(HEADER_LEN + IMU_PAYLOAD_LEN + CRC_LEN);
    let msg_type = match frame.payload {
        Payload::Hello(_) => MSG_HELLO,
        _ => MSG_SAMPLE,
    };
    body.push(MAGIC_VERSION);
    body.push(msg_type);
    body.push(frame.kind.code());
    body.push(frame.device_id);
    body.extend_from_slice(&frame.seq.to_le_bytes());
    body.extend_from_slice(&frame.device_ms.to_le_bytes());
    match &frame.payload {
        Payload::Imu(raw) => write_imu(raw, &mut body),
        Payload::Shoe(raw) => write_shoe(raw, &mut body),
        Payload::Hello(h) => h.write(&mut body),
    }
    let crc = crc16(&body);
    body.extend_from_slice(&crc.to_le_bytes());
    body
}

/// Encode a frame for the wire: `COBS(body)` followed by the 0x00 delimiter.
pub fn encode_frame(frame: &Frame) -> Vec<u8> {
    let body = encode_body(frame);
    let mut out = Vec::with_capacity(body.len() + body.len() / 254 + 2);
    cobs_encode(&body, &mut out);
    out.push(0);
    out
}

/// Bytes on the wire of one IMU sample frame (COBS overhead and delimiter included).
pub const IMU_FRAME_WIRE_LEN: usize = HEADER_LEN + IMU_PAYLOAD_LEN + CRC_LEN + 2;
/// Bytes on the wire of one shoe sample frame.
pub const SHOE_FRAME_WIRE_LEN: usize = HEADER_LEN + SHOE_PAYLOAD_LEN + CRC_LEN + 2;

/// COBS-encode `data` (Cheshire and Baker 1999) appending to `out`; no delimiter is added.
/// The output holds no 0x00 byte and is at most `len + len/254 + 1` bytes.
pub fn cobs_encode(data: &[u8], out: &mut Vec<u8>) {
    let mut code_pos = out.len();
    out.push(0);
    let mut code: u8 = 1;
    for (i, &b) in data.iter().enumerate() {
        if b == 0 {
            out[code_pos] = code;
            code_pos = out.len();
            out.push(0);
            code = 1;
            continue;
        }
        out.push(b);
        code += 1;
        // A full block of 254 data bytes ends without an implied zero; a new block starts
        // only if more data follows (canonical COBS).
        if code == 0xFF && i + 1 < data.len() {
            out[code_pos] = code;
            code_pos = out.len();
            out.push(0);
            code = 1;
        }
    }
    out[code_pos] = code;
}

/// COBS-decode one frame (without its delimiter) into `out`. `None` if the bytes are not a
/// valid COBS encoding (a zero byte inside, or a code that runs past the end).
pub fn cobs_decode(data: &[u8], out: &mut Vec<u8>) -> Option<()> {
    out.clear();
    let mut i = 0;
    while i < data.len() {
        let code = data[i];
        if code == 0 {
            return None;
        }
        let end = i + usize::from(code);
        if end > data.len() {
            return None;
        }
        let block = &data[i + 1..end];
        if block.contains(&0) {
            return None;
        }
        out.extend_from_slice(block);
        i = end;
        if code != 0xFF && i < data.len() {
            out.push(0);
        }
    }
    Some(())
}

/// Why a frame was rejected. Every variant is counted; none stops the decoder.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("invalid COBS encoding in a {len}-byte frame ending at stream byte {end_offset}")]
    Cobs { len: usize, end_offset: u64 },
    #[error(
        "frame of {len} bytes ending at stream byte {end_offset} is too short for header and CRC"
    )]
    TooShort { len: usize, end_offset: u64 },
    #[error("frame longer than {MAX_BODY_LEN} bytes ending at stream byte {end_offset} dropped")]
    TooLong { end_offset: u64 },
    #[error("CRC mismatch (got {got:#06x}, computed {computed:#06x}) in frame ending at stream byte {end_offset}")]
    Crc {
        got: u16,
        computed: u16,
        end_offset: u64,
    },
    #[error("unknown magic/version byte {byte:#04x} in frame ending at stream byte {end_offset}")]
    Magic { byte: u8, end_offset: u64 },
    #[error("bad header or payload (msg type {msg_type:#04x}, device type {device_type:#04x}, {payload_len} payload bytes) in frame ending at stream byte {end_offset}")]
    Payload {
        msg_type: u8,
        device_type: u8,
        payload_len: usize,
        end_offset: u64,
    },
}

/// Counters of a [`StreamDecoder`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Bytes fed in.
    pub bytes: u64,
    /// Good frames (sample and hello).
    pub frames: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Frames rejected for framing, length, magic or payload errors.
    pub framing_errors: u64,
    /// Sample frames missing according to the sequence numbers.
    pub seq_gaps: u64,
}

/// Streaming decoder: feed it any chunks of bytes, get frames and errors.
#[derive(Debug)]
pub struct StreamDecoder {
    buf: Vec<u8>,
    body: Vec<u8>,
    overflow: bool,
    offset: u64,
    last_seq: Option<u16>,
    stats: DecoderStats,
}

impl Default for StreamDecoder {
    fn default() -> Self {
        Self::new()
    }
}

/// Output of [`StreamDecoder::feed`]: a good frame or a counted error.
#[derive(Debug, Clone, PartialEq)]
pub enum DecodeEvent {
    /// A good frame, with its wire bytes (COBS encoded, without the 0x00).
    Frame {
        frame: Frame,
        wire: Vec<u8>,
    },
    Error(FrameError),
}

impl StreamDecoder {
    pub fn new() -> Self {
        StreamDecoder {
            buf: Vec::with_capacity(128),
            body: Vec::with_capacity(128),
            overflow: false,
            offset: 0,
            last_seq: None,
            stats: DecoderStats::default(),
        }
    }

    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Forget a partial frame and the sequence history (after a reconnect). Counters stay.
    pub fn reset_stream(&mut self) {
        self.buf.clear();
        self.overflow = false;
        self.last_seq = None;
    }

    /// Feed bytes; `on_event` is called once per complete frame or error, in stream order.
    pub fn feed(&mut self, bytes: &[u8], mut on_event: impl FnMut(DecodeEvent)) {
        for &b in bytes {
            self.offset += 1;
            self.stats.bytes += 1;
            if b != 0 {
                if self.buf.len() < MAX_BODY_LEN + MAX_BODY_LEN / 254 + 2 {
                    self.buf.push(b);
                } else {
                    self.overflow = true;
                }
                continue;
            }
            if self.overflow {
                self.overflow = false;
                self.buf.clear();
                self.stats.framing_errors += 1;
                on_event(DecodeEvent::Error(FrameError::TooLong {
                    end_offset: self.offset,
                }));
                continue;
            }
            if self.buf.is_empty() {
                continue; // back-to-back delimiters carry nothing
            }
            let event = self.finish_frame();
            self.buf.clear();
            on_event(event);
        }
    }

    fn finish_frame(&mut self) -> DecodeEvent {
        let end_offset = self.offset;
        match self.parse_buf(end_offset) {
            Ok(frame) => {
                self.stats.frames += 1;
                if !matches!(frame.payload, Payload::Hello(_)) {
                    self.track_seq(frame.seq);
                }
                DecodeEvent::Frame {
                    frame,
                    wire: self.buf.clone(),
                }
            }
            Err(err) => {
                match err {
                    FrameError::Crc { .. } => self.stats.crc_errors += 1,
                    _ => self.stats.framing_errors += 1,
                }
                DecodeEvent::Error(err)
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

    fn parse_buf(&mut self, end_offset: u64) -> Result<Frame, FrameError> {
        let len = self.buf.len();
        if cobs_decode(&self.buf, &mut self.body).is_none() {
            return Err(FrameError::Cobs { len, end_offset });
        }
        parse_body(&self.body, end_offset)
    }
}

/// Parse and check one decoded body (header, payload, CRC).
pub fn parse_body(body: &[u8], end_offset: u64) -> Result<Frame, FrameError> {
    if body.len() < HEADER_LEN + CRC_LEN {
        return Err(FrameError::TooShort {
            len: body.len(),
            end_offset,
        });
    }
    if body.len() > MAX_BODY_LEN {
        return Err(FrameError::TooLong { end_offset });
    }
    let (content, crc_bytes) = body.split_at(body.len() - CRC_LEN);
    let got = u16::from_le_bytes([crc_bytes[0], crc_bytes[1]]);
    let computed = crc16(content);
    if got != computed {
        return Err(FrameError::Crc {
            got,
            computed,
            end_offset,
        });
    }
    if content[0] != MAGIC_VERSION {
        return Err(FrameError::Magic {
            byte: content[0],
            end_offset,
        });
    }
    let msg_type = content[1];
    let device_type = content[2];
    let device_id = content[3];
    let seq = u16::from_le_bytes([content[4], content[5]]);
    let device_ms = u32::from_le_bytes([content[6], content[7], content[8], content[9]]);
    let payload_bytes = &content[HEADER_LEN..];
    let bad = || FrameError::Payload {
        msg_type,
        device_type,
        payload_len: payload_bytes.len(),
        end_offset,
    };
    let kind = DeviceKind::from_code(device_type).ok_or_else(bad)?;
    let payload = match (msg_type, kind) {
        (MSG_SAMPLE, DeviceKind::Imu) => Payload::Imu(read_imu(payload_bytes).ok_or_else(bad)?),
        (MSG_SAMPLE, DeviceKind::Shoe) => {
            let raw = read_shoe(payload_bytes).ok_or_else(bad)?;
            if raw.counts.iter().any(|&c| c > SHOE_MAX_COUNTS) {
                return Err(bad());
            }
            Payload::Shoe(raw)
        }
        (MSG_HELLO, _) => Payload::Hello(Hello::read(payload_bytes).ok_or_else(bad)?),
        _ => return Err(bad()),
    };
    Ok(Frame {
        kind,
        device_id,
        seq,
        device_ms,
        payload,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::ImuSample;
    use rand::{Rng, SeedableRng};

    fn imu_frame(seq: u16, device_ms: u32) -> Frame {
        let raw = ImuRaw {
            euler: [100, -200, 300],
            quat: [16384, 0, -5, 7],
            gyro: [-1600, 32, 0],
            acc: [981, -12, 0],
            lin_acc: [0, 0, -300],
        };
        Frame {
            kind: DeviceKind::Imu,
            device_id: 3,
            seq,
            device_ms,
            payload: Payload::Imu(raw),
        }
    }

    fn shoe_frame(seq: u16) -> Frame {
        Frame {
            kind: DeviceKind::Shoe,
            device_id: 9,
            seq,
            device_ms: 1000 + u32::from(seq) * 10,
            payload: Payload::Shoe(ShoeRaw {
                counts: [0, 4095, 256, 1],
            }),
        }
    }

    fn decode_all(dec: &mut StreamDecoder, bytes: &[u8]) -> (Vec<Frame>, Vec<FrameError>) {
        let mut frames = Vec::new();
        let mut errors = Vec::new();
        dec.feed(bytes, |e| match e {
            DecodeEvent::Frame { frame, .. } => frames.push(frame),
            DecodeEvent::Error(err) => errors.push(err),
        });
        (frames, errors)
    }

    /// The worked example of docs/protocol.md (computed there with an independent script).
    #[test]
    fn decodes_the_documented_example_frame() {
        let wire: [u8; 22] = [
            0x0a, 0xa1, 0x01, 0x02, 0x02, 0x02, 0x01, 0x45, 0x23, 0x01, 0x04, 0xe8, 0x03, 0x14,
            0x03, 0xff, 0x0f, 0x01, 0x03, 0x5b, 0xaa, 0x00,
        ];
        let mut dec = StreamDecoder::new();
        let (frames, errors) = decode_all(&mut dec, &wire);
        assert!(errors.is_empty(), "{errors:?}");
        let expected = Frame {
            kind: DeviceKind::Shoe,
            device_id: 2,
            seq: 0x0102,
            device_ms: 74_565,
            payload: Payload::Shoe(ShoeRaw {
                counts: [1000, 20, 4095, 0],
            }),
        };
        assert_eq!(frames, vec![expected.clone()]);
        assert_eq!(encode_frame(&expected), wire.to_vec());
    }

    #[test]
    fn crc_check_value_matches_the_catalogue() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    #[test]
    fn cobs_matches_published_examples() {
        // Examples from the COBS description (Cheshire and Baker; Wikipedia's table).
        let cases: Vec<(Vec<u8>, Vec<u8>)> = vec![
            (vec![0x00], vec![0x01, 0x01]),
            (vec![0x00, 0x00], vec![0x01, 0x01, 0x01]),
            (vec![0x00, 0x11, 0x00], vec![0x01, 0x02, 0x11, 0x01]),
            (
                vec![0x11, 0x22, 0x00, 0x33],
                vec![0x03, 0x11, 0x22, 0x02, 0x33],
            ),
            (
                vec![0x11, 0x22, 0x33, 0x44],
                vec![0x05, 0x11, 0x22, 0x33, 0x44],
            ),
            (
                vec![0x11, 0x00, 0x00, 0x00],
                vec![0x02, 0x11, 0x01, 0x01, 0x01],
            ),
        ];
        for (raw, enc) in cases {
            let mut out = Vec::new();
            cobs_encode(&raw, &mut out);
            assert_eq!(out, enc, "encode {raw:02x?}");
            let mut back = Vec::new();
            assert!(cobs_decode(&enc, &mut back).is_some());
            assert_eq!(back, raw, "decode {enc:02x?}");
        }
        // 254 non-zero bytes: a single 0xFF block; 255 bytes: 0xFF block then `02 FF`.
        let raw: Vec<u8> = (1..=254u8).collect();
        let mut out = Vec::new();
        cobs_encode(&raw, &mut out);
        let mut expected = vec![0xFF];
        expected.extend(1..=254u8);
        assert_eq!(out, expected);
        let raw255: Vec<u8> = (1..=255u8).collect();
        let mut out255 = Vec::new();
        cobs_encode(&raw255, &mut out255);
        let mut expected255 = vec![0xFF];
        expected255.extend(1..=254u8);
        expected255.extend([0x02, 0xFF]);
        assert_eq!(out255, expected255);
        for (enc, raw) in [(out, raw), (out255, raw255)] {
            let mut back = Vec::new();
            assert!(cobs_decode(&enc, &mut back).is_some());
            assert_eq!(back, raw);
        }
    }

    #[test]
    fn cobs_round_trips_random_data() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(1);
        for _ in 0..500 {
            let n = rng.random_range(0..700);
            let raw: Vec<u8> = (0..n)
                .map(|_| {
                    if rng.random_bool(0.2) {
                        0
                    } else {
                        rng.random()
                    }
                })
                .collect();
            let mut enc = Vec::new();
            cobs_encode(&raw, &mut enc);
            assert!(!enc.contains(&0));
            let mut back = Vec::new();
            assert!(cobs_decode(&enc, &mut back).is_some());
            assert_eq!(back, raw);
        }
    }

    #[test]
    fn frames_round_trip_and_have_the_documented_sizes() {
        let imu = encode_frame(&imu_frame(7, 123_456));
        assert_eq!(imu.len(), IMU_FRAME_WIRE_LEN);
        assert_eq!(IMU_FRAME_WIRE_LEN, 46);
        let shoe = encode_frame(&shoe_frame(8));
        assert_eq!(shoe.len(), SHOE_FRAME_WIRE_LEN);
        assert_eq!(SHOE_FRAME_WIRE_LEN, 22);
        let hello = Frame {
            kind: DeviceKind::Imu,
            device_id: 1,
            seq: 0,
            device_ms: 5,
            payload: Payload::Hello(Hello {
                firmware: "gaitcast-imu 1.0.0".into(),
                channels: standard_layout(DeviceKind::Imu),
            }),
        };
        // docs/protocol.md bandwidth table: the emulator's IMU hello is 300 bytes on the wire
        assert_eq!(
            encode_frame(&hello).len(),
            300 - (22 - "gaitcast-imu 1.0.0".len())
        );
        let mut stream = imu.clone();
        stream.extend(encode_frame(&hello));
        stream.extend(&shoe);
        let mut dec = StreamDecoder::new();
        let (frames, errors) = decode_all(&mut dec, &stream);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(frames, vec![imu_frame(7, 123_456), hello, shoe_frame(8)]);
        assert_eq!(dec.stats().bytes, stream.len() as u64);
    }

    #[test]
    fn byte_by_byte_feeding_equals_one_chunk() {
        let mut stream = Vec::new();
        for s in 0..20 {
            stream.extend(encode_frame(&imu_frame(s, u32::from(s) * 10)));
        }
        let mut a = StreamDecoder::new();
        let (fa, _) = decode_all(&mut a, &stream);
        let mut b = StreamDecoder::new();
        let mut fb = Vec::new();
        for byte in &stream {
            fb.extend(decode_all(&mut b, std::slice::from_ref(byte)).0);
        }
        assert_eq!(fa.len(), 20);
        assert_eq!(fa, fb);
    }

    #[test]
    fn flipped_bits_are_crc_errors_and_the_next_frame_decodes() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(2);
        let mut dec = StreamDecoder::new();
        let mut good = 0;
        let mut corrupted = 0;
        for s in 0..400u16 {
            let mut f = encode_frame(&imu_frame(s, u32::from(s)));
            if s % 3 == 0 {
                // flip one bit of a non-delimiter byte so framing stays intact
                let i = rng.random_range(0..f.len() - 1);
                let bit = 1u8 << rng.random_range(0..8);
                if f[i] ^ bit != 0 {
                    f[i] ^= bit;
                    corrupted += 1;
                }
            }
            let (frames, _) = decode_all(&mut dec, &f);
            good += frames.len();
        }
        let st = dec.stats();
        assert_eq!(good as u64 + st.crc_errors + st.framing_errors, 400);
        assert_eq!(good, 400 - corrupted);
        // A single bit flip in the body is always caught by CRC-16; one in a COBS code byte
        // may also show as a framing error.
        assert!(st.crc_errors > 0);
        assert_eq!(st.crc_errors + st.framing_errors, corrupted as u64);
    }

    #[test]
    fn random_garbage_truncation_and_drops_never_lose_sync() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(3);
        let mut dec = StreamDecoder::new();
        let mut sent_intact = 0u64;
        let mut got = Vec::new();
        for s in 0..2000u16 {
            let mut f = encode_frame(&shoe_frame(s));
            let roll: f64 = rng.random();
            let intact = if roll < 0.1 {
                // truncated: drop a tail but keep the delimiter
                let cut = rng.random_range(1..f.len() - 1);
                f.drain(cut..f.len() - 1);
                false
            } else if roll < 0.15 {
                // dropped entirely
                f.clear();
                false
            } else {
                true
            };
            if intact {
                sent_intact += 1;
            }
            let mut chunk = Vec::new();
            if rng.random_bool(0.1) {
                let n = rng.random_range(1..60);
                chunk.extend((0..n).map(|_| rng.random::<u8>()));
                chunk.push(0); // garbage always ends at some delimiter before the next frame
            }
            chunk.extend(f);
            // feed in random chunk sizes
            let mut i = 0;
            while i < chunk.len() {
                let n = rng.random_range(1..=17).min(chunk.len() - i);
                got.extend(decode_all(&mut dec, &chunk[i..i + n]).0);
                i += n;
            }
        }
        // Every intact frame decodes (garbage that happens to be a valid frame is vanishingly
        // unlikely with a 16-bit CRC and a magic byte, and would show as a count above).
        assert_eq!(got.len() as u64, sent_intact);
        let st = dec.stats();
        assert!(st.seq_gaps > 0, "dropped frames show as sequence gaps");
        assert!(st.crc_errors + st.framing_errors > 0);
    }

    #[test]
    fn pure_noise_never_panics_and_counts_errors() {
        let mut rng = rand::rngs::SmallRng::seed_from_u64(4);
        let mut dec = StreamDecoder::new();
        let noise: Vec<u8> = (0..200_000).map(|_| rng.random()).collect();
        let (frames, _) = decode_all(&mut dec, &noise);
        assert!(frames.is_empty());
        assert!(dec.stats().crc_errors + dec.stats().framing_errors > 100);
        // A long run without a delimiter is dropped as too long, then sync comes back.
        let mut long = vec![0x55u8; 5000];
        long.push(0);
        long.extend(encode_frame(&imu_frame(1, 1)));
        let (frames, errors) = decode_all(&mut dec, &long);
        assert_eq!(frames.len(), 1);
        assert!(errors
            .iter()
            .any(|e| matches!(e, FrameError::TooLong { .. })));
    }

    #[test]
    fn shoe_counts_above_12_bits_are_rejected() {
        let mut body = encode_body(&shoe_frame(1));
        // overwrite heel with 4096 and fix the CRC so only the range check can reject it
        body[HEADER_LEN] = 0x00;
        body[HEADER_LEN + 1] = 0x10;
        let n = body.len();
        let crc = crc16(&body[..n - 2]);
        body[n - 2..].copy_from_slice(&crc.to_le_bytes());
        assert!(matches!(
            parse_body(&body, 0),
            Err(FrameError::Payload { .. })
        ));
    }

    #[test]
    fn quantisation_uses_bno055_scales() {
        let s = ImuSample {
            euler_deg: [359.9, -12.34, 45.0],
            quat: [1.0, -0.5, 0.25, 0.0],
            gyro_dps: [-250.0, 0.03, 1.0],
            acc_ms2: [9.81, 0.0, -19.6],
            lin_acc_ms2: [0.004, 0.006, 400.0],
        };
        let raw = ImuRaw::from_sample(&s);
        assert_eq!(raw.euler, [5758, -197, 720]);
        assert_eq!(raw.quat, [16384, -8192, 4096, 0]);
        assert_eq!(raw.gyro, [-4000, 0, 16]);
        assert_eq!(raw.acc, [981, 0, -1960]);
        assert_eq!(raw.lin_acc, [0, 1, 32767], "saturates at i16");
        let back = raw.to_sample();
        assert!((back.euler_deg[1] - -12.3125).abs() < 1e-12);
    }
}
