//! OpenSim storage (`.sto`) export of a session's per-leg forces: for each leg present and
//! each shoe sensor, the measured force (`{leg}_{sensor}_counts`), the prediction now
//! (`{leg}_{sensor}_pred_counts`) and its sd (`{leg}_{sensor}_pred_sd_counts`), in ADC counts
//! after tare (the shoes are not calibrated to newtons).
//!
//! The file follows the rules of OpenSim's storage reader (`STOFileAdapter`): a header of
//! `key=value` lines after a name line (`version=1`, `nRows`, `nColumns` counting the time
//! column, `inDegrees=no`, plus `units=counts` and `gaitcast_*` keys), ended by `endheader`;
//! then one tab-separated line of column labels starting with `time`, then one line per row
//! with the same number of tab-separated numbers. OpenSim's time series need a strictly
//! increasing time: rows whose `t_s` is missing or not after the previous row's are left
//! out and counted in `gaitcast_rows_left_out`. A gap is `NaN`.
//!
//! Two passes over samples.csv (the header counts the rows), constant memory.

use std::io::Write;
use std::path::Path;

use gaitcast_wire::channels::column_name;
use gaitcast_wire::{Leg, SHOE_SENSORS};

use crate::error::{io_at, RecordingError, Result};
use crate::meta::SessionMeta;
use crate::reader::{CellValue, SampleRows, SamplesReport};

/// The force columns an `.sto` export carries for `leg`, in order.
pub fn sto_force_columns(leg: Leg) -> Vec<String> {
    let mut out = Vec::new();
    for s in SHOE_SENSORS {
        for suffix in ["counts", "pred_counts", "pred_sd_counts"] {
            out.push(column_name(leg, &format!("{s}_{suffix}")));
        }
    }
    out
}

struct StoPlan {
    time: usize,
    /// (label, column index if present)
    columns: Vec<(String, Option<usize>)>,
    rows: u64,
    left_out: u64,
}

fn sto_err(meta: &SessionMeta, message: String) -> RecordingError {
    RecordingError::Channel {
        id: format!("{} (.sto export)", meta.id),
        message,
    }
}

/// Whether row time `t` follows `last` strictly (the OpenSim rule).
fn keeps(t: Option<f64>, last: Option<f64>) -> bool {
    match (t, last) {
        (Some(t), _) if !t.is_finite() => false,
        (Some(t), Some(l)) => t > l,
        (Some(_), None) => true,
        (None, _) => false,
    }
}

fn row_time(values: &[CellValue], time: usize) -> Option<f64> {
    match values.get(time) {
        Some(CellValue::Num(t)) if t.is_finite() => Some(*t),
        _ => None,
    }
}

fn plan(dir: &Path, meta: &SessionMeta) -> Result<StoPlan> {
    let mut rows = SampleRows::open(dir, meta.status)?;
    let names = rows.format2_names(meta.format_version);
    let time = names
        .iter()
        .position(|n| n == "t_s")
        .ok_or_else(|| sto_err(meta, "samples.csv has no t_s column for the time".into()))?;
    let mut columns = Vec::new();
    for leg in Leg::BOTH {
        let wanted = sto_force_columns(leg);
        let measured_present = names.contains(&wanted[0]);
        if !measured_present && !meta.legs.contains(&leg) {
            continue;
        }
        for c in wanted {
            let at = names.iter().position(|n| *n == c);
            columns.push((c, at));
        }
    }
    if columns.iter().all(|(_, at)| at.is_none()) {
        return Err(sto_err(
            meta,
            "samples.csv has no force column ({leg}_{sensor}_counts) to export".into(),
        ));
    }
    let (mut kept, mut left_out, mut last) = (0u64, 0u64, None);
    while let Some(values) = rows.next_row()? {
        let t = row_time(values, time);
        if keeps(t, last) {
            kept += 1;
            last = t;
        } else {
            left_out += 1;
        }
    }
    Ok(StoPlan {
        time,
        columns,
        rows: kept,
        left_out,
    })
}

/// Writes `dir`'s per-leg forces as an OpenSim `.sto` to `out` (see the module doc).
pub fn export_sto_stream<W: Write>(
    dir: &Path,
    meta: &SessionMeta,
    mut out: W,
) -> Result<SamplesReport> {
    let plan = plan(dir, meta)?;
    let dest = format!("{} (.sto export)", meta.id);
    let mut head = String::new();
    head.push_str(&format!("{}\n", meta.id));
    head.push_str("version=1\n");
    head.push_str(&format!("nRows={}\n", plan.rows));
    head.push_str(&format!("nColumns={}\n", plan.columns.len() + 1));
    head.push_str("inDegrees=no\n");
    head.push_str("units=counts\n");
    head.push_str(&format!(
        "gaitcast_subject={}\n",
        one_line(&meta.labels.subject)
    ));
    head.push_str(&format!(
        "gaitcast_condition={}\n",
        one_line(&meta.labels.condition)
    ));
    head.push_str(&format!(
        "gaitcast_sample_rate_hz={}\n",
        meta.sample_rate_hz
    ));
    head.push_str(&format!("gaitcast_rows_left_out={}\n", plan.left_out));
    head.push_str("endheader\n");
    head.push_str("time");
    for (label, _) in &plan.columns {
        head.push('\t');
        head.push_str(label);
    }
    head.push('\n');
    out.write_all(head.as_bytes()).map_err(io_at(&dest))?;

    let mut rows = SampleRows::open(dir, meta.status)?;
    let (mut written, mut last) = (0u64, None);
    let mut line = String::with_capacity(16 * (plan.columns.len() + 1));
    while written < plan.rows {
        let Some(values) = rows.next_row()? else {
            return Err(sto_err(
                meta,
                format!(
                    "samples.csv had {} usable rows on the first pass but {written} on the second",
                    plan.rows
                ),
            ));
        };
        let t = row_time(values, plan.time);
        if !keeps(t, last) {
            continue;
        }
        last = t;
        line.clear();
        line.push_str(&t.map_or_else(|| "NaN".to_string(), |t| format!("{t:.6}")));
        for (_, at) in &plan.columns {
            line.push('\t');
            match at.and_then(|i| values.get(i)) {
                Some(CellValue::Num(v)) if v.is_finite() => line.push_str(&v.to_string()),
                _ => line.push_str("NaN"),
            }
        }
        line.push('\n');
        out.write_all(line.as_bytes()).map_err(io_at(&dest))?;
        written += 1;
    }
    out.flush().map_err(io_at(&dest))?;
    let mut report = rows.finish();
    report.rows = written;
    Ok(report)
}

/// A header value on one line (newlines and `=` would break the key=value header).
fn one_line(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c == '\n' || c == '\r' || c == '=' {
                ' '
            } else {
                c
            }
        })
        .collect()
}
