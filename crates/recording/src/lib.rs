//! Session folders (see docs/recording-format.md): a crash-safe append-only
//! [`SessionWriter`], a validating [`Recording`] reader with conversion to method
//! [`gaitcast_method::Trial`]s, [`list_sessions`], id validation, exports (CSV, MCAP with JSON
//! channels, zip) and the import of third-party CSV files through a TOML map ([`mod@import`]).

pub mod c3d;
pub mod c3d_read;
pub mod error;
pub mod export;
pub mod import;
pub mod live;
pub mod mcap_sink;
pub mod meta;
pub mod orientation_fallback;
pub mod reader;
pub mod sto;
pub mod writer;

pub use c3d::export_c3d_stream;
pub use error::{RecordingError, Result};
pub use export::{
    export_csv, export_csv_stream, export_mcap, export_mcap_stream, export_zip, export_zip_to,
    DAMAGE_NOTE_FILE,
};
pub use import::{import, ImportMap};
pub use live::{ImuAxes, RowBuilder};
pub use mcap_sink::{McapSink, MCAP_FILE, MCAP_SESSION_METADATA};
pub use meta::{
    sanitize_id, session_dir, validate_id, DeviceInfo, LiveSessions, PriorAdaptation,
    PriorStepsLearned, SessionMeta, SessionStatus, FORMAT_VERSION, FRAMES_FILE, META_FILE,
    SAMPLES_FILE,
};
pub use reader::{
    estimate_rows, list_sessions, read_checked_meta, CellValue, Column, ColumnData,
    FramesBinRecord, Recording, SampleRows, SamplesReport, SessionListing,
};
pub use sto::export_sto_stream;
pub use writer::{Cell, SessionWriter, FLUSH_INTERVAL};

/// Standard samples column names (docs/recording-format.md), from the channel vocabulary
/// [`gaitcast_wire::channels`].
pub mod columns {
    use gaitcast_wire::channels::{column_name, leg_channels, Group, Quantity};
    use gaitcast_wire::Leg;

    /// The measured channels of one leg: the IMU group, then the four tared forces.
    pub fn measured(leg: Leg) -> Vec<String> {
        leg_channels()
            .iter()
            .filter(|c| c.group == Group::Imu || matches!(c.quantity, Quantity::Force(_)))
            .map(|c| column_name(leg, &c.name))
            .collect()
    }

    /// The full live column list: `t_s`, `seq`, both legs' channels, `condition`, `event`.
    pub fn live_both_legs() -> Vec<String> {
        gaitcast_wire::channels::live_columns()
    }
}
