//! `cellnav info`.

/// Arguments of `cellnav info`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("info: not built yet")
}
