//! `gaitcast eval`.

#[derive(clap::Args, Default)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`gaitcast eval` is not built yet")
}
