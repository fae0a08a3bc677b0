//! `cellnav navigate`.

/// Arguments of `cellnav navigate`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("navigate: not built yet")
}
