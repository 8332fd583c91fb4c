//! `gaitcast export`: a recorded session folder to a file in one of the download formats
//! (the same code as `GET /api/sessions/{id}/download?format=...`).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::Context;
use gaitcast_recording::{read_checked_meta, SamplesReport};

use gaitcast::download::Format;

/// Write a session folder as CSV, MCAP, C3D, OpenSim .sto or zip.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output format.
    #[arg(long, value_enum)]
    pub format: Format,
    /// Output file (default: `<session id>.<format>` in the current folder).
    #[arg(long, short, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// The session folder (holding session.json and samples.csv).
    #[arg(value_name = "SESSION_DIR")]
    pub session: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let dir = &args.session;
    let meta = read_checked_meta(dir, None)
        .with_context(|| format!("{} is not a readable session folder", dir.display()))?;
    let out_path = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("{}.{}", meta.id, args.format.ext())));
    let file =
        File::create(&out_path).with_context(|| format!("cannot create {}", out_path.display()))?;
    let report = match write(args.format, dir, &meta, file) {
        Ok(r) => r,
        Err(e) => {
            // Leave no half-written file that looks like an export.
            if let Err(rm) = std::fs::remove_file(&out_path) {
                eprintln!("gaitcast: could not remove {}: {rm}", out_path.display());
            }
            return Err(e.context(format!("export of {} as {}", meta.id, args.format.ext())));
        }
    };
    eprintln!(
        "exported {} -> {} ({} rows{})",
        meta.id,
        out_path.display(),
        report.rows,
        if report.damaged_rows > 0 {
            format!(", {} damaged rows left out", report.damaged_rows)
        } else {
            String::new()
        }
    );
    Ok(())
}

fn write(
    format: Format,
    dir: &std::path::Path,
    meta: &gaitcast_recording::SessionMeta,
    file: File,
) -> anyhow::Result<SamplesReport> {
    let mut out = BufWriter::new(file);
    let report = format.write_to(dir, meta, &mut out)?;
    out.flush().context("flush the output file")?;
    let file = out.into_inner().map_err(|e| e.into_error())?;
    file.sync_all().context("sync the output file")?;
    Ok(report)
}
