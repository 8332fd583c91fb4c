//! `gaitcast bench`.

#[derive(clap::Args, Default)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`gaitcast bench` is not built yet")
}
