//! Frame sources from the devices crate (gaitcast-devices): the in-process emulator and
//! hardware from a devices file, adapted to [`crate::source::FrameSource`].

use std::path::Path;

use gaitcast_method::Trial;

use crate::source::StartedSource;

/// Starts emulated devices in-process.
pub fn start_emulated(seed: u64) -> anyhow::Result<StartedSource> {
    anyhow::bail!("emulated devices (seed {seed}) need the gaitcast-devices emulator, which this build does not have yet")
}

/// Starts the hardware devices named in `path`.
pub fn start_hardware(path: &Path) -> anyhow::Result<StartedSource> {
    anyhow::bail!("hardware devices from {} need the gaitcast-devices readers, which this build does not have yet", path.display())
}

/// Trials (one per leg) of emulated level walking, for a first model.
pub fn emulated_trials(minutes: f64, seed: u64) -> anyhow::Result<Vec<Trial>> {
    anyhow::bail!("emulated walking ({minutes} min, seed {seed}) needs the gaitcast-devices emulator, which this build does not have yet")
}
