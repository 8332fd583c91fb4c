//! Import of third-party CSV recordings, or the analog channels of C3D files
//! ([`crate::c3d_read`]), through a TOML map (docs/import/*.toml).
//!
//! A C3D file (name ending `.c3d`) is read as a table whose columns are its analog channel
//! labels, in real units, plus the time column [`crate::c3d_read::TIME_COLUMN`]; the map names
//! them as it names CSV header columns. One input file becomes one session folder named after the file stem. The whole input is
//! read and checked before anything is written, so a bad file leaves no half recording.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use gaitcast_wire::channels::{column_name, leg_channels, Quantity, RAW_IMU_AXES};
use gaitcast_wire::{Leg, SessionLabels, SHOE_SENSORS};
use serde::Deserialize;

use crate::error::{io_at, RecordingError, Result};
use crate::meta::{sanitize_id, session_dir, SessionMeta};
use crate::orientation_fallback::{shank_angle_deg, TAU_SECS};
use crate::writer::{Cell, SessionWriter};

/// Three sensor-axis columns and a scale to the gaitcast unit.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AxesMap {
    pub x: String,
    pub y: String,
    pub z: String,
    /// Multiply the file's values by this to get deg/s (gyro) or m/s^2 (accelerometer).
    #[serde(default = "one")]
    pub scale: f64,
}

/// A value per leg (e.g. an axis sign that flips between mirrored mounts).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PerLeg {
    pub left: f64,
    pub right: f64,
}

impl PerLeg {
    pub fn get(&self, leg: Leg) -> f64 {
        match leg {
            Leg::Left => self.left,
            Leg::Right => self.right,
        }
    }
}

/// The sagittal plane in sensor axes.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SagittalMap {
    /// Gyro axis of sagittal rotation: "x", "y" or "z".
    pub gyro_axis: String,
    /// Sign that makes + = distal shank swinging forward.
    pub gyro_sign: PerLeg,
    /// Accelerometer axis along the shank (reads +g standing).
    pub acc_long_axis: String,
    /// Accelerometer antero-posterior axis.
    pub acc_ap_axis: String,
    /// Sign of the antero-posterior axis so the inclination grows with + gyro.
    pub acc_ap_sign: PerLeg,
}

/// How the leg of a file is found.
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct LegMap {
    /// File-stem suffix to leg, e.g. `{ "_R" = "right", "_L" = "left" }`.
    #[serde(default)]
    pub from_suffix: BTreeMap<String, Leg>,
    /// Leg of every file when no suffix matches.
    #[serde(default)]
    pub fixed: Option<Leg>,
}

/// A TOML import map: which input columns are time, gyro, accelerometer and forces.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImportMap {
    /// Free text shown in the session's notes.
    #[serde(default)]
    pub description: String,
    /// Time column and its scale to seconds.
    pub time_column: String,
    #[serde(default = "one")]
    pub time_scale_s: f64,
    /// Expected sample rate (Hz); the time column must agree within 1 %.
    pub sample_rate_hz: f64,
    #[serde(default)]
    pub leg: LegMap,
    pub gyro: AxesMap,
    pub acc: AxesMap,
    pub sagittal: SagittalMap,
    /// gaitcast sensor name (`heel`, `toe`, `met_inner`, `met_outer`) to input column.
    /// `heel` is the one used to cut steps when training.
    pub forces: BTreeMap<String, String>,
    /// Labels given to every imported session (subject defaults to the file stem without
    /// its leg suffix).
    #[serde(default)]
    pub condition: String,
    #[serde(default)]
    pub speed_mph: Option<f64>,
    #[serde(default)]
    pub grade_pct: Option<f64>,
}

fn one() -> f64 {
    1.0
}

impl ImportMap {
    /// Parse and check a map file.
    pub fn from_file(path: &Path) -> Result<ImportMap> {
        let text = fs::read_to_string(path).map_err(io_at(path))?;
        Self::from_toml(&text, path)
    }

    /// Parse and check map text; `path` is only used in error messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<ImportMap> {
        let err = |message: String| RecordingError::Map {
            path: path.to_path_buf(),
            message,
        };
        let map: ImportMap = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        for (what, axis) in [
            ("sagittal.gyro_axis", &map.sagittal.gyro_axis),
            ("sagittal.acc_long_axis", &map.sagittal.acc_long_axis),
            ("sagittal.acc_ap_axis", &map.sagittal.acc_ap_axis),
        ] {
            if !matches!(axis.as_str(), "x" | "y" | "z") {
                return Err(err(format!(
                    "{what} = {axis:?}: must be \"x\", \"y\" or \"z\""
                )));
            }
        }
        let sg = &map.sagittal;
        if sg.acc_long_axis == sg.acc_ap_axis
            || sg.gyro_axis == sg.acc_long_axis
            || sg.gyro_axis == sg.acc_ap_axis
        {
            return Err(err(format!(
                "sagittal.gyro_axis ({:?}), acc_long_axis ({:?}) and acc_ap_axis ({:?}) must be \
                 three different axes: the sagittal rotation is about the axis that is neither \
                 along the shank nor antero-posterior",
                sg.gyro_axis, sg.acc_long_axis, sg.acc_ap_axis
            )));
        }
        for s in [map.sagittal.gyro_sign, map.sagittal.acc_ap_sign] {
            for v in [s.left, s.right] {
                if v != 1.0 && v != -1.0 {
                    return Err(err(format!("signs must be 1 or -1, found {v}")));
                }
            }
        }
        if map.forces.is_empty() {
            return Err(err("[forces] names no force column".into()));
        }
        for k in map.forces.keys() {
            if !SHOE_SENSORS.contains(&k.as_str()) {
                return Err(err(format!(
                    "[forces] key {k:?} is not one of {}",
                    SHOE_SENSORS.join(", ")
                )));
            }
        }
        if !(map.sample_rate_hz > 0.0 && map.sample_rate_hz.is_finite()) {
            return Err(err(format!(
                "sample_rate_hz = {} must be positive",
                map.sample_rate_hz
            )));
        }
        if map.leg.from_suffix.is_empty() && map.leg.fixed.is_none() {
            return Err(err("[leg] must give from_suffix or fixed".into()));
        }
        Ok(map)
    }

    /// The leg of an input file from its stem.
    pub fn leg_of(&self, stem: &str) -> Option<Leg> {
        self.leg
            .from_suffix
            .iter()
            .filter(|(suffix, _)| stem.ends_with(suffix.as_str()))
            .max_by_key(|(suffix, _)| suffix.len())
            .map(|(_, leg)| *leg)
            .or(self.leg.fixed)
    }

    fn strip_leg_suffix<'a>(&self, stem: &'a str) -> &'a str {
        self.leg
            .from_suffix
            .keys()
            .find_map(|s| stem.strip_suffix(s.as_str()))
            .unwrap_or(stem)
    }
}

/// A parsed input table: header and numeric columns (NaN = empty cell).
struct Table {
    header: Vec<String>,
    cols: Vec<Vec<f64>>,
}

impl Table {
    fn col(&self, name: &str, role: &str, path: &Path) -> Result<&[f64]> {
        self.header
            .iter()
            .position(|h| h == name)
            .map(|i| self.cols[i].as_slice())
            .ok_or_else(|| RecordingError::Import {
                path: path.to_path_buf(),
                message: format!(
                    "the map's {role} column {name:?} is not in the header (header: {})",
                    self.header.join(",")
                ),
            })
    }
}

/// A CSV table, or a C3D file's analog channels and their time column.
fn read_input(path: &Path, needed: &[&str]) -> Result<Table> {
    let is_c3d = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("c3d"));
    if !is_c3d {
        return read_table(path, needed);
    }
    let analog = crate::c3d_read::read_c3d_analog(path, &|label| needed.contains(&label))?;
    let time = if needed.contains(&crate::c3d_read::TIME_COLUMN) {
        analog.times_s()
    } else {
        Vec::new()
    };
    let mut header = analog.labels;
    header.push(crate::c3d_read::TIME_COLUMN.to_string());
    let mut cols = analog.values;
    cols.push(time);
    Ok(Table { header, cols })
}

fn read_table(path: &Path, needed: &[&str]) -> Result<Table> {
    let bytes = fs::read(path).map_err(io_at(path))?;
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(bytes.as_slice());
    let mut recs = rdr.records();
    let header: Vec<String> = match recs.next() {
        None => {
            return Err(RecordingError::Csv {
                path: path.to_path_buf(),
                line: 1,
                column: None,
                message: "empty file".into(),
            })
        }
        Some(r) => r
            .map_err(|e| RecordingError::Csv {
                path: path.to_path_buf(),
                line: 1,
                column: None,
                message: e.to_string(),
            })?
            .iter()
            .map(|s| s.trim().to_string())
            .collect(),
    };
    let used: Vec<bool> = header
        .iter()
        .map(|h| needed.contains(&h.as_str()))
        .collect();
    let mut cols = vec![Vec::new(); header.len()];
    for rec in recs {
        let rec = rec.map_err(|e| RecordingError::Csv {
            path: path.to_path_buf(),
            line: e.position().map_or(0, |p| p.line()),
            column: None,
            message: e.to_string(),
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() == 1 && rec.get(0).is_some_and(|s| s.trim().is_empty()) {
            continue;
        }
        if rec.len() != header.len() {
            return Err(RecordingError::Csv {
                path: path.to_path_buf(),
                line,
                column: None,
                message: format!(
                    "{} cells, but the header has {} columns (truncated file?)",
                    rec.len(),
                    header.len()
                ),
            });
        }
        for (i, cell) in rec.iter().enumerate() {
            if !used[i] {
                continue;
            }
            let t = cell.trim();
            let v = if t.is_empty() || t.eq_ignore_ascii_case("nan") {
                f64::NAN
            } else {
                t.parse::<f64>().map_err(|_| RecordingError::Csv {
                    path: path.to_path_buf(),
                    line,
                    column: Some(format!("{} ({})", i + 1, header[i])),
                    message: format!("{t:?} is not a number"),
                })?
            };
            cols[i].push(v);
        }
    }
    Ok(Table { header, cols })
}

/// Import one CSV file with `map` into a new session folder under `out_root`, named after the
/// file stem. Returns the folder. Writes `t_s`, `seq`, `{leg}_tibia_angle_deg` (estimated from
/// gyro and accelerometer by the method library's complementary filter, see
/// [`crate::orientation_fallback`]), the six raw axes in the vocabulary's sensor frame
/// (`sensor_frame`: `{leg}_tibia_vel_dps` = the map's sagittal gyro axis and sign,
/// `{leg}_gyro_{y,z}_dps`, `{leg}_acc_{x,y,z}_ms2`) and `{leg}_{sensor}_counts`.
#[allow(
    clippy::too_many_lines,
    reason = "one linear scenario or table; to be split"
)]
pub fn import(map: &ImportMap, csv_path: &Path, out_root: &Path) -> Result<PathBuf> {
    let ierr = |message: String| RecordingError::Import {
        path: csv_path.to_path_buf(),
        message,
    };
    let stem = csv_path
        .file_stem()
        .and_then(|s| s.to_str())
        .ok_or_else(|| ierr("file name is not valid UTF-8".into()))?;
    let id = sanitize_id(stem)?;
    let leg = map.leg_of(stem).ok_or_else(|| {
        ierr(format!(
            "cannot tell the leg: the name does not end with any of {:?} and the map has no [leg] fixed",
            map.leg.from_suffix.keys().collect::<Vec<_>>()
        ))
    })?;
    let dir = session_dir(out_root, &id)?;
    if dir.exists() {
        return Err(RecordingError::Exists(dir));
    }
    let mut needed: Vec<&str> = vec![
        &map.time_column,
        &map.gyro.x,
        &map.gyro.y,
        &map.gyro.z,
        &map.acc.x,
        &map.acc.y,
        &map.acc.z,
    ];
    needed.extend(map.forces.values().map(String::as_str));
    let table = read_input(csv_path, &needed)?;

    let time = table.col(&map.time_column, "time", csv_path)?;
    let n = time.len();
    if n < 2 {
        return Err(ierr(format!("only {n} data rows")));
    }
    let t_s: Vec<f64> = time.iter().map(|t| t * map.time_scale_s).collect();
    check_rate(&t_s, map.sample_rate_hz).map_err(ierr)?;
    let t0 = t_s[0];

    let gyro: Vec<Vec<f64>> = [&map.gyro.x, &map.gyro.y, &map.gyro.z]
        .iter()
        .map(|c| {
            table
                .col(c, "gyro", csv_path)
                .map(|v| v.iter().map(|x| x * map.gyro.scale).collect())
        })
        .collect::<Result<_>>()?;
    let acc: Vec<Vec<f64>> = [&map.acc.x, &map.acc.y, &map.acc.z]
        .iter()
        .map(|c| {
            table
                .col(c, "accelerometer", csv_path)
                .map(|v| v.iter().map(|x| x * map.acc.scale).collect())
        })
        .collect::<Result<_>>()?;
    let raw = sensor_frame(&map.sagittal, leg, &gyro, &acc);
    // In the sensor frame the inclination is atan2(acc_y, acc_z) and grows with +gyro_x.
    let angle = shank_angle_deg(&raw[0], &raw[5], &raw[4], 1.0, map.sample_rate_hz);

    let mut forces: Vec<(&str, &[f64])> = Vec::new();
    for sensor in SHOE_SENSORS {
        if let Some(col) = map.forces.get(sensor) {
            forces.push((
                sensor,
                table.col(col, &format!("force `{sensor}`"), csv_path)?,
            ));
        }
    }

    // Columns in vocabulary order (gaitcast_wire::channels): angle, the six raw axes in the
    // sensor frame (gyro x is the sagittal velocity, RAW_IMU_AXES), then the mapped forces.
    let mut series: Vec<(String, &[f64])> = Vec::new();
    for c in leg_channels() {
        let axis = RAW_IMU_AXES.iter().position(|a| a.channel == c.name);
        let values: Option<&[f64]> = match (axis, c.quantity) {
            (Some(i), _) => Some(&raw[i]),
            (None, Quantity::TibiaAngle) => Some(&angle),
            (None, Quantity::Force(i)) => forces
                .iter()
                .find(|(s, _)| *s == SHOE_SENSORS[i])
                .map(|(_, f)| *f),
            _ => None,
        };
        if let Some(v) = values {
            series.push((column_name(leg, &c.name), v));
        }
    }
    let mut columns = vec!["t_s".to_string(), "seq".to_string()];
    columns.extend(series.iter().map(|(n, _)| n.clone()));

    let mut meta = SessionMeta::new(
        id,
        map.sample_rate_hz,
        vec![leg],
        format!("import:{}", csv_path.display()),
    );
    meta.labels = SessionLabels {
        subject: map.strip_leg_suffix(stem).to_string(),
        condition: map.condition.clone(),
        speed_mph: map.speed_mph,
        grade_pct: map.grade_pct,
        notes: format!(
            "imported from {}{}; shank angle estimated (complementary filter, tau {TAU_SECS} s)",
            csv_path.display(),
            if map.description.is_empty() {
                String::new()
            } else {
                format!(" ({})", map.description)
            }
        ),
    };
    let mut w = SessionWriter::create(out_root, meta, columns, None)?;
    let mut row: Vec<Cell<'_>> = Vec::with_capacity(w.columns().len());
    for k in 0..n {
        row.clear();
        row.push(Cell::Num(t_s[k] - t0));
        row.push(Cell::Num(k as f64));
        row.extend(series.iter().map(|(_, v)| Cell::Num(v[k])));
        w.append_row(&row)?;
    }
    let dir = w.dir().to_path_buf();
    w.finish()?;
    Ok(dir)
}

/// A file's gyro and accelerometer axes (`[x, y, z]` as the map names them, deg/s and m/s^2)
/// in the sensor frame of the channel vocabulary
/// ([`gaitcast_wire::channels::RAW_IMU_AXES`]: x medio-lateral, + = the sagittal rotation
/// that swings the distal shank forward; y anterior; z proximal), in `RAW_IMU_AXES` order
/// (gyro x, y, z, acc x, y, z). Per vector `v`: `x = gyro_sign * v[gyro_axis]`,
/// `y = acc_ap_sign * v[acc_ap_axis]`, `z = v[acc_long_axis]`, the same permutation and signs
/// for both sensors. The map's signs are the ones that make the inclination
/// `atan2(acc_ap_sign * a_ap, a_long)` grow with `+gyro_sign * gyro`, so for a consistent map
/// this is a rotation, and a file mounted like the lab IMUs comes out in their axes.
fn sensor_frame(sg: &SagittalMap, leg: Leg, gyro: &[Vec<f64>], acc: &[Vec<f64>]) -> [Vec<f64>; 6] {
    let index = |a: &str| match a {
        "x" => 0,
        "y" => 1,
        _ => 2,
    };
    let signed = |v: &[f64], s: f64| v.iter().map(|x| s * x).collect::<Vec<f64>>();
    let (x, y, z) = (
        index(&sg.gyro_axis),
        index(&sg.acc_ap_axis),
        index(&sg.acc_long_axis),
    );
    let (sx, sy) = (sg.gyro_sign.get(leg), sg.acc_ap_sign.get(leg));
    [
        signed(&gyro[x], sx),
        signed(&gyro[y], sy),
        signed(&gyro[z], 1.0),
        signed(&acc[x], sx),
        signed(&acc[y], sy),
        signed(&acc[z], 1.0),
    ]
}

/// The median sample interval must match `rate_hz` within 1 %, and time must increase.
fn check_rate(t_s: &[f64], rate_hz: f64) -> std::result::Result<(), String> {
    let mut dts: Vec<f64> = t_s.windows(2).map(|w| w[1] - w[0]).collect();
    if let Some(i) = dts.iter().position(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(format!(
            "time does not increase between data rows {} and {} ({} -> {} s)",
            i + 1,
            i + 2,
            t_s[i],
            t_s[i + 1]
        ));
    }
    dts.sort_by(f64::total_cmp);
    let median = dts[dts.len() / 2];
    let expected = 1.0 / rate_hz;
    if ((median - expected) / expected).abs() > 0.01 {
        return Err(format!("median sample interval {median} s does not match the map's sample_rate_hz {rate_hz} (check time_scale_s)"));
    }
    Ok(())
}
