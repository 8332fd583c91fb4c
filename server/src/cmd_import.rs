//! `gaitcast import`: third-party CSV recordings to gaitcast session folders, through a TOML
//! map (see docs/import/walking-pipino.toml and docs/recording-format.md).

use std::path::PathBuf;

use anyhow::Context;
use gaitcast_recording::{ImportMap, Recording, RecordingError};

/// Turn third-party CSV recordings into gaitcast recordings, one per input file, named after
/// the file's stem (e.g. `Marzia__12_R.csv` -> `<out>/Marzia__12_R/`).
#[derive(clap::Args, Default, Debug)]
pub struct Args {
    /// Import map (TOML) naming the input's time, gyro, accelerometer, sagittal axis and
    /// sign, force and heel columns. Example: docs/import/walking-pipino.toml.
    #[arg(long, value_name = "FILE")]
    pub map: PathBuf,
    /// Recordings folder to create the sessions in (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Skip inputs whose recording already exists in DIR instead of reporting an error.
    #[arg(long)]
    pub skip_existing: bool,
    /// Input CSV or C3D files (a shell glob works; a name ending .c3d is read as C3D analog
    /// channels, see docs/interop.md).
    #[arg(required = true, value_name = "CSV")]
    pub inputs: Vec<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let map =
        ImportMap::from_file(&args.map).with_context(|| "cannot use the import map".to_string())?;
    let (mut ok, mut skipped, mut failed) = (0usize, 0usize, Vec::new());
    for input in &args.inputs {
        match gaitcast_recording::import(&map, input, &args.out) {
            Ok(dir) => {
                let rows = Recording::open(&dir).map(|r| r.len()).unwrap_or(0);
                eprintln!(
                    "imported {} -> {} ({rows} samples)",
                    input.display(),
                    dir.display()
                );
                ok += 1;
            }
            Err(RecordingError::Exists(dir)) if args.skip_existing => {
                eprintln!(
                    "skipped {}: {} already exists",
                    input.display(),
                    dir.display()
                );
                skipped += 1;
            }
            Err(e) => {
                eprintln!("gaitcast: error: {e}");
                failed.push(input.display().to_string());
            }
        }
    }
    eprintln!("{ok} imported, {skipped} skipped, {} failed", failed.len());
    if !failed.is_empty() {
        anyhow::bail!(
            "{} of {} inputs could not be imported: {}",
            failed.len(),
            args.inputs.len(),
            failed.join(", ")
        );
    }
    Ok(())
}
