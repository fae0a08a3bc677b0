//! `cellnav demo`.

/// Arguments of `cellnav demo`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("demo: not built yet")
}
