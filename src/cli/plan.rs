//! `cellnav plan`.

/// Arguments of `cellnav plan`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("plan: not built yet")
}
