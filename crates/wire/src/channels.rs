//! The channel vocabulary: every per-leg signal gaitcast records, streams or exports, with
//! its one name, its unit and its order, defined here once.
//!
//! - samples.csv names a leg's channel `{leg}_{name}` ([`column_name`]), in [`leg_channels`]
//!   order, after the session columns `t_s`, `seq` and followed by `condition`, `event`
//!   ([`SESSION_COLUMNS_FIRST`], [`SESSION_COLUMNS_LAST`]);
//! - the websocket's [`crate::LegFrame`] carries the channels it has under the same names
//!   (`tibia_angle_deg` is the field `tibia_angle_deg`; `heel_pred_counts` is
//!   `predicted_now[0].mean`, see [`crate::LegFrame::value`]);
//! - MCAP, Foxglove and LSL group them by [`Group`] into one message per leg and group, fields
//!   named as here, with [`LegChannel::unit`] in their schemas;
//! - the importer writes them and the dashboard's replay reads them back by these names.
//!
//! Channels of one leg, in order: IMU (sagittal angle and angular velocity, frontal tilt, the
//! raw axes that are not the sagittal one), forces (tared and raw), estimates (phase, rate,
//! prediction now, forecast made now for `horizon_ms` ahead, forecast aligned to the time it
//! is for) and events (heel strike, toe-off).

use std::sync::LazyLock;

use crate::{Estimate, Leg, LegFrame, SHOE_SENSORS};

/// Which message a channel travels in (MCAP topic `/{leg}/{group}`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Group {
    Imu,
    Force,
    Estimate,
    Event,
}

impl Group {
    pub const ALL: [Group; 4] = [Group::Imu, Group::Force, Group::Estimate, Group::Event];
    pub fn as_str(self) -> &'static str {
        match self {
            Group::Imu => "imu",
            Group::Force => "force",
            Group::Estimate => "estimate",
            Group::Event => "events",
        }
    }
}

/// What a channel holds; `usize` fields index [`SHOE_SENSORS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Quantity {
    /// Sagittal tibia angle (deg), + = distal shank forward.
    TibiaAngle,
    /// Sagittal angular velocity (deg/s) = sensor gyro x under the mounting convention.
    TibiaVel,
    /// Frontal-plane tilt (deg).
    TiltFrontal,
    /// Raw gyro about sensor y (anterior) and z (proximal) (deg/s).
    GyroY,
    GyroZ,
    /// Raw accelerometer, sensor axes, gravity included (m/s^2).
    AccX,
    AccY,
    AccZ,
    /// Force after tare (counts).
    Force(usize),
    /// Force before tare (counts).
    ForceRaw(usize),
    /// Gait phase in [0, 1) (cycles).
    Phase,
    /// Phase rate (cycles/s).
    PhaseRate,
    /// Prediction now: mean and sd (counts).
    Pred(usize),
    PredSd(usize),
    /// Forecast made at this frame for `horizon_ms` later: mean and sd (counts).
    Ahead(usize),
    AheadSd(usize),
    /// Forecast for this frame, made `horizon_ms` earlier: mean and sd (counts).
    AheadAligned(usize),
    AheadAlignedSd(usize),
    /// 1 on the frame of an IMU-detected heel strike, else 0.
    HeelStrike,
    /// 1 on the frame where the foot leaves the ground (all tared sensors fall below the
    /// off-ground threshold), else 0.
    ToeOff,
}

/// One per-leg channel.
#[derive(Debug, Clone, PartialEq)]
pub struct LegChannel {
    /// Name without the leg prefix, unit suffix included (`tibia_angle_deg`).
    pub name: String,
    /// Unit as text: `deg`, `deg/s`, `m/s^2`, `counts`, `cycles`, `Hz`, `flag`.
    pub unit: &'static str,
    pub group: Group,
    pub quantity: Quantity,
    /// One line for humans and schemas.
    pub description: String,
    /// The method library's name for this channel when it is a model input (a
    /// `gaitcast_method::Trial` observed channel), e.g. `shank_angle_deg`.
    pub trial_name: Option<&'static str>,
}

/// Session-wide columns before the legs' channels: time since start (s) and frame number.
pub const SESSION_COLUMNS_FIRST: [&str; 2] = ["t_s", "seq"];
/// Session-wide text columns after the legs' channels: recognised condition, user event label.
pub const SESSION_COLUMNS_LAST: [&str; 2] = ["condition", "event"];

/// Method-library channel name of the sagittal angle (observed input 0 of a model).
pub const TRIAL_ANGLE: &str = "shank_angle_deg";
/// Method-library channel name of the sagittal angular velocity (observed input 1).
pub const TRIAL_VEL: &str = "shank_sag_gyro_dps";

/// The name a channel had in format 1 recordings (samples.csv before the vocabulary), where
/// it differed: `tibia_angle_deg` was `shank_angle_deg`, `tibia_vel_dps` was
/// `shank_sag_gyro_dps`.
pub fn format1_name(name: &str) -> Option<&'static str> {
    match name {
        "tibia_angle_deg" => Some("shank_angle_deg"),
        "tibia_vel_dps" => Some("shank_sag_gyro_dps"),
        _ => None,
    }
}

/// One raw IMU axis: the name it has among a method trial's raw axes
/// (`gaitcast_method::Trial::imu_raw`) and the vocabulary channel that carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawAxis {
    /// Name among the trial's raw axes, e.g. `gyro_x_dps`.
    pub trial_name: &'static str,
    /// The [`leg_channels`] name that holds it, e.g. `tibia_vel_dps`.
    pub channel: &'static str,
}

/// The IMU's six raw axes in the sensor frame of docs/protocol.md (x to the subject's right,
/// y anterior, z proximal along the tibia): gyro x, y, z (deg/s), then accelerometer x, y, z
/// (m/s^2, gravity included). Gyro x is the sagittal angular velocity under that frame, so it
/// is the channel `tibia_vel_dps` itself (never stored twice); the others are
/// `gyro_{y,z}_dps` and `acc_{x,y,z}_ms2`. This is the one definition of which columns are
/// the raw axes: the recorder writes them, the importer maps a file's axes into this frame,
/// and a recording's training trial reads them back as its raw axes.
pub const RAW_IMU_AXES: [RawAxis; 6] = [
    RawAxis {
        trial_name: "gyro_x_dps",
        channel: "tibia_vel_dps",
    },
    RawAxis {
        trial_name: "gyro_y_dps",
        channel: "gyro_y_dps",
    },
    RawAxis {
        trial_name: "gyro_z_dps",
        channel: "gyro_z_dps",
    },
    RawAxis {
        trial_name: "acc_x_ms2",
        channel: "acc_x_ms2",
    },
    RawAxis {
        trial_name: "acc_y_ms2",
        channel: "acc_y_ms2",
    },
    RawAxis {
        trial_name: "acc_z_ms2",
        channel: "acc_z_ms2",
    },
];

static LEG_CHANNELS: LazyLock<Vec<LegChannel>> = LazyLock::new(build_leg_channels);

fn build_leg_channels() -> Vec<LegChannel> {
    let mut v = Vec::with_capacity(48);
    imu_channels(&mut v);
    force_channels(&mut v);
    estimate_channels(&mut v);
    event_channels(&mut v);
    v
}

/// Appends one channel.
fn push(
    v: &mut Vec<LegChannel>,
    name: String,
    unit: &'static str,
    group: Group,
    quantity: Quantity,
    description: String,
    trial_name: Option<&'static str>,
) {
    v.push(LegChannel {
        name,
        unit,
        group,
        quantity,
        description,
        trial_name,
    });
}

fn imu_channels(v: &mut Vec<LegChannel>) {
    use Group as G;
    use Quantity as Q;
    let imu: [(&str, &'static str, Quantity, &str, Option<&'static str>); 8] = [
        (
            "tibia_angle_deg",
            "deg",
            Q::TibiaAngle,
            "sagittal tibia angle, + = distal shank forward",
            Some(TRIAL_ANGLE),
        ),
        (
            "tibia_vel_dps",
            "deg/s",
            Q::TibiaVel,
            "sagittal angular velocity (sensor gyro x), + = distal shank swinging forward",
            Some(TRIAL_VEL),
        ),
        (
            "tilt_frontal_deg",
            "deg",
            Q::TiltFrontal,
            "frontal-plane tilt of the IMU",
            None,
        ),
        (
            "gyro_y_dps",
            "deg/s",
            Q::GyroY,
            "raw gyro about sensor y (anterior)",
            None,
        ),
        (
            "gyro_z_dps",
            "deg/s",
            Q::GyroZ,
            "raw gyro about sensor z (proximal)",
            None,
        ),
        (
            "acc_x_ms2",
            "m/s^2",
            Q::AccX,
            "raw accelerometer, sensor x, gravity included",
            None,
        ),
        (
            "acc_y_ms2",
            "m/s^2",
            Q::AccY,
            "raw accelerometer, sensor y, gravity included",
            None,
        ),
        (
            "acc_z_ms2",
            "m/s^2",
            Q::AccZ,
            "raw accelerometer, sensor z, gravity included",
            None,
        ),
    ];
    for (name, unit, q, d, trial) in imu {
        push(v, name.into(), unit, G::Imu, q, d.into(), trial);
    }
}

fn force_channels(v: &mut Vec<LegChannel>) {
    use Group as G;
    use Quantity as Q;
    for (i, s) in SHOE_SENSORS.iter().enumerate() {
        push(
            v,
            format!("{s}_counts"),
            "counts",
            G::Force,
            Q::Force(i),
            format!("{s} force after tare (12-bit ADC counts)"),
            None,
        );
    }
    for (i, s) in SHOE_SENSORS.iter().enumerate() {
        push(
            v,
            format!("{s}_raw_counts"),
            "counts",
            G::Force,
            Q::ForceRaw(i),
            format!("{s} force before tare (12-bit ADC counts)"),
            None,
        );
    }
}

fn estimate_channels(v: &mut Vec<LegChannel>) {
    use Group as G;
    use Quantity as Q;
    push(
        v,
        "phase".into(),
        "cycles",
        G::Estimate,
        Q::Phase,
        "estimated gait phase in [0, 1), 0 = heel strike".into(),
        None,
    );
    push(
        v,
        "phase_rate_hz".into(),
        "Hz",
        G::Estimate,
        Q::PhaseRate,
        "estimated phase rate (cycles per second)".into(),
        None,
    );
    for (i, s) in SHOE_SENSORS.iter().enumerate() {
        let est: [(String, Quantity, String); 6] = [
            (
                format!("{s}_pred_counts"),
                Q::Pred(i),
                format!("{s} force predicted for this frame from the IMU (mean)"),
            ),
            (
                format!("{s}_pred_sd_counts"),
                Q::PredSd(i),
                format!("{s} force predicted for this frame (sd)"),
            ),
            (
                format!("{s}_ahead_counts"),
                Q::Ahead(i),
                format!("{s} force forecast made at this frame for horizon_ms later (mean)"),
            ),
            (
                format!("{s}_ahead_sd_counts"),
                Q::AheadSd(i),
                format!("{s} force forecast made at this frame for horizon_ms later (sd)"),
            ),
            (
                format!("{s}_ahead_aligned_counts"),
                Q::AheadAligned(i),
                format!("{s} force forecast for this frame, made horizon_ms earlier (mean)"),
            ),
            (
                format!("{s}_ahead_aligned_sd_counts"),
                Q::AheadAlignedSd(i),
                format!("{s} force forecast for this frame, made horizon_ms earlier (sd)"),
            ),
        ];
        for (name, q, d) in est {
            push(v, name, "counts", G::Estimate, q, d, None);
        }
    }
}

fn event_channels(v: &mut Vec<LegChannel>) {
    use Group as G;
    use Quantity as Q;
    push(
        v,
        "heel_strike".into(),
        "flag",
        G::Event,
        Q::HeelStrike,
        "1 on the frame of an IMU-detected heel strike".into(),
        None,
    );
    push(
        v,
        "toe_off".into(),
        "flag",
        G::Event,
        Q::ToeOff,
        "1 on the frame where the foot leaves the ground (all tared forces below threshold)".into(),
        None,
    );
}

/// Every per-leg channel, in column order.
pub fn leg_channels() -> &'static [LegChannel] {
    &LEG_CHANNELS
}

/// The channel called `name` (without leg prefix).
pub fn leg_channel(name: &str) -> Option<&'static LegChannel> {
    LEG_CHANNELS.iter().find(|c| c.name == name)
}

/// The column name of a leg's channel: `{leg}_{name}`.
pub fn column_name(leg: Leg, name: &str) -> String {
    format!("{}_{name}", leg.as_str())
}

/// Splits `{leg}_{name}` into the leg and the name after the prefix (any name).
pub fn split_leg(column: &str) -> Option<(Leg, &str)> {
    Leg::BOTH.into_iter().find_map(|leg| {
        column
            .strip_prefix(leg.as_str())
            .and_then(|r| r.strip_prefix('_'))
            .map(|rest| (leg, rest))
    })
}

/// The leg and vocabulary channel of a column, if it is one.
pub fn parse_column(column: &str) -> Option<(Leg, &'static LegChannel)> {
    let (leg, rest) = split_leg(column)?;
    leg_channel(rest).map(|c| (leg, c))
}

/// The unit of any samples column: from the vocabulary, else from the name's unit suffix
/// (`_s` s, `_ms` ms, `_hz` Hz, ...), else `None` (text or unitless).
pub fn unit_of_column(column: &str) -> Option<&'static str> {
    if let Some((_, c)) = parse_column(column) {
        return Some(c.unit);
    }
    const SUFFIX_UNITS: [(&str, &str); 11] = [
        ("_deg", "deg"),
        ("_dps", "deg/s"),
        ("_ms2", "m/s^2"),
        ("_counts", "counts"),
        ("_s", "s"),
        ("_hz", "Hz"),
        ("_ms", "ms"),
        ("_us", "us"),
        ("_mph", "mph"),
        ("_pct", "%"),
        ("_cm", "cm"),
    ];
    SUFFIX_UNITS
        .iter()
        .find(|(s, _)| column.ends_with(s))
        .map(|(_, u)| *u)
}

/// Every live samples column: `t_s`, `seq`, each leg's [`leg_channels`], `condition`,
/// `event`.
pub fn live_columns() -> Vec<String> {
    let mut v: Vec<String> = SESSION_COLUMNS_FIRST
        .iter()
        .map(|s| s.to_string())
        .collect();
    for leg in Leg::BOTH {
        v.extend(leg_channels().iter().map(|c| column_name(leg, &c.name)));
    }
    v.extend(SESSION_COLUMNS_LAST.iter().map(|s| s.to_string()));
    v
}

impl LegFrame {
    /// The value of a channel this frame carries; `None` for a gap and for the channels the
    /// websocket frame does not carry (raw IMU axes, aligned forecast, toe-off).
    pub fn value(&self, q: Quantity) -> Option<f64> {
        let mean =
            |e: &[Option<Estimate>; 4], i: usize| e.get(i).copied().flatten().map(|e| e.mean);
        let sd = |e: &[Option<Estimate>; 4], i: usize| e.get(i).copied().flatten().map(|e| e.sd);
        match q {
            Quantity::TibiaAngle => self.tibia_angle_deg,
            Quantity::TibiaVel => self.tibia_vel_dps,
            Quantity::TiltFrontal => self.tilt_frontal_deg,
            Quantity::Force(i) => self.force_counts.get(i).copied().flatten(),
            Quantity::ForceRaw(i) => self.force_raw_counts.get(i).copied().flatten(),
            Quantity::Phase => self.phase,
            Quantity::PhaseRate => self.phase_rate_hz,
            Quantity::Pred(i) => mean(&self.predicted_now, i),
            Quantity::PredSd(i) => sd(&self.predicted_now, i),
            Quantity::Ahead(i) => mean(&self.predicted_ahead, i),
            Quantity::AheadSd(i) => sd(&self.predicted_ahead, i),
            Quantity::HeelStrike => Some(if self.heel_strike { 1.0 } else { 0.0 }),
            Quantity::GyroY
            | Quantity::GyroZ
            | Quantity::AccX
            | Quantity::AccY
            | Quantity::AccZ
            | Quantity::AheadAligned(_)
            | Quantity::AheadAlignedSd(_)
            | Quantity::ToeOff => None,
        }
    }

    /// Sets a channel this frame carries (the dashboard's replay builds frames from
    /// samples.csv this way). A mean without its sd (or the reverse) leaves the estimate
    /// unset; other channels are ignored.
    pub fn set_value(&mut self, q: Quantity, v: Option<f64>) {
        fn set_part(slot: &mut Option<Estimate>, v: Option<f64>, is_mean: bool) {
            match v {
                None => *slot = None,
                Some(x) => {
                    let e = slot.get_or_insert(Estimate {
                        mean: f64::NAN,
                        sd: f64::NAN,
                    });
                    if is_mean {
                        e.mean = x;
                    } else {
                        e.sd = x;
                    }
                }
            }
        }
        match q {
            Quantity::TibiaAngle => self.tibia_angle_deg = v,
            Quantity::TibiaVel => self.tibia_vel_dps = v,
            Quantity::TiltFrontal => self.tilt_frontal_deg = v,
            Quantity::Force(i) if i < 4 => self.force_counts[i] = v,
            Quantity::ForceRaw(i) if i < 4 => self.force_raw_counts[i] = v,
            Quantity::Phase => self.phase = v,
            Quantity::PhaseRate => self.phase_rate_hz = v,
            Quantity::Pred(i) if i < 4 => set_part(&mut self.predicted_now[i], v, true),
            Quantity::PredSd(i) if i < 4 => set_part(&mut self.predicted_now[i], v, false),
            Quantity::Ahead(i) if i < 4 => set_part(&mut self.predicted_ahead[i], v, true),
            Quantity::AheadSd(i) if i < 4 => set_part(&mut self.predicted_ahead[i], v, false),
            Quantity::HeelStrike => self.heel_strike = v.is_some_and(|x| x > 0.5),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_carry_their_unit() {
        let ch = leg_channels();
        for (i, c) in ch.iter().enumerate() {
            assert!(ch[..i].iter().all(|o| o.name != c.name), "{} twice", c.name);
            let suffix_ok = match c.unit {
                "deg" => c.name.ends_with("_deg"),
                "deg/s" => c.name.ends_with("_dps"),
                "m/s^2" => c.name.ends_with("_ms2"),
                "counts" => c.name.ends_with("_counts"),
                "Hz" => c.name.ends_with("_hz"),
                "cycles" | "flag" => true,
                other => panic!("unexpected unit {other}"),
            };
            assert!(suffix_ok, "{} does not end in its unit {}", c.name, c.unit);
        }
        let cols = live_columns();
        assert_eq!(cols.len(), 2 + 2 * ch.len() + 2);
        assert!(
            !cols.iter().any(|c| c.ends_with("gyro_x_dps")),
            "gyro x is tibia_vel_dps"
        );
        for a in RAW_IMU_AXES {
            let c = leg_channel(a.channel).expect("a raw axis is a vocabulary channel");
            assert_eq!(c.group, Group::Imu, "{}", a.channel);
            assert_eq!(
                &a.trial_name[a.trial_name.len() - 4..],
                &c.name[c.name.len() - 4..]
            );
        }
    }

    #[test]
    fn websocket_fields_have_the_vocabulary_names() {
        // The LegFrame fields that are channels serialise under the channel's name.
        let leg = LegFrame {
            tibia_angle_deg: Some(1.0),
            tibia_vel_dps: Some(2.0),
            tilt_frontal_deg: Some(3.0),
            phase: Some(0.5),
            phase_rate_hz: Some(0.9),
            ..Default::default()
        };
        let json = serde_json::to_value(&leg).expect("serialise");
        for c in leg_channels() {
            if matches!(
                c.quantity,
                Quantity::TibiaAngle
                    | Quantity::TibiaVel
                    | Quantity::TiltFrontal
                    | Quantity::Phase
                    | Quantity::PhaseRate
            ) {
                assert_eq!(
                    json.get(&c.name).and_then(|v| v.as_f64()),
                    leg.value(c.quantity),
                    "{}",
                    c.name
                );
            }
        }
    }

    #[test]
    fn set_value_round_trips_what_value_reads() {
        let mut leg = LegFrame::default();
        for (k, c) in leg_channels().iter().enumerate() {
            leg.set_value(c.quantity, Some(k as f64));
        }
        for (k, c) in leg_channels().iter().enumerate() {
            if let Some(v) = leg.value(c.quantity) {
                let expected = if c.quantity == Quantity::HeelStrike {
                    1.0
                } else {
                    k as f64
                };
                assert_eq!(v, expected, "{}", c.name);
            }
        }
        assert_eq!(
            parse_column("right_heel_ahead_aligned_counts").map(|(l, c)| (l, c.quantity)),
            Some((Leg::Right, Quantity::AheadAligned(0)))
        );
        assert_eq!(unit_of_column("left_toe_pred_sd_counts"), Some("counts"));
        assert_eq!(unit_of_column("t_s"), Some("s"));
    }
}
