//! Session folders (see docs/recording-format.md): a crash-safe append-only
//! [`SessionWriter`], a validating [`Recording`] reader with conversion to method
//! [`gaitcast_method::Trial`]s, [`list_sessions`], id validation, exports (CSV, MCAP with JSON
//! channels, zip) and the import of third-party CSV files through a TOML map ([`mod@import`]).

pub mod error;
pub mod export;
pub mod import;
pub mod meta;
pub mod orientation_fallback;
pub mod reader;
pub mod writer;

pub use error::{RecordingError, Result};
pub use export::{
    export_csv, export_csv_stream, export_mcap, export_mcap_stream, export_zip, export_zip_to,
    DAMAGE_NOTE_FILE,
};
pub use import::{import, ImportMap};
pub use meta::{
    sanitize_id, session_dir, validate_id, DeviceInfo, LiveSessions, SessionMeta, SessionStatus,
    FORMAT_VERSION, FRAMES_FILE, META_FILE, SAMPLES_FILE,
};
pub use reader::{
    estimate_rows, list_sessions, read_checked_meta, CellValue, Column, ColumnData, RawFrame,
    Recording, SampleRows, SamplesReport, SessionListing,
};
pub use writer::{Cell, SessionWriter, FLUSH_INTERVAL};

/// Standard samples column names for one leg (docs/recording-format.md).
pub mod columns {
    use gaitcast_wire::{Leg, SHOE_SENSORS};

    /// `{leg}_shank_angle_deg`, `{leg}_shank_sag_gyro_dps`, `{leg}_tilt_frontal_deg`, raw gyro
    /// and accelerometer, then the four tared forces.
    pub fn measured(leg: Leg) -> Vec<String> {
        let l = leg.as_str();
        let mut v = vec![
            format!("{l}_shank_angle_deg"),
            format!("{l}_shank_sag_gyro_dps"),
            format!("{l}_tilt_frontal_deg"),
        ];
        for a in ["x", "y", "z"] {
            v.push(format!("{l}_gyro_{a}_dps"));
        }
        for a in ["x", "y", "z"] {
            v.push(format!("{l}_acc_{a}_ms2"));
        }
        v.extend(SHOE_SENSORS.iter().map(|s| format!("{l}_{s}_counts")));
        v
    }

    /// Live-only columns: raw forces, phase, prediction now and ahead with their sd.
    pub fn live_extra(leg: Leg) -> Vec<String> {
        let l = leg.as_str();
        let mut v: Vec<String> = SHOE_SENSORS
            .iter()
            .map(|s| format!("{l}_{s}_raw_counts"))
            .collect();
        v.push(format!("{l}_phase"));
        for s in SHOE_SENSORS {
            for kind in ["pred", "pred_sd", "ahead", "ahead_sd"] {
                v.push(format!("{l}_{s}_{kind}_counts"));
            }
        }
        v
    }

    /// The full live column list: `t_s`, `seq`, both legs measured + live extras.
    pub fn live_both_legs() -> Vec<String> {
        let mut v = vec!["t_s".to_string(), "seq".to_string()];
        for leg in Leg::BOTH {
            v.extend(measured(leg));
            v.extend(live_extra(leg));
        }
        v
    }
}
