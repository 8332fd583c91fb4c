//! `gaitcast serve`.

#[derive(clap::Args, Default)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`gaitcast serve` is not built yet")
}
