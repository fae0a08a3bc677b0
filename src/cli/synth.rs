//! `cellnav synth`.

/// Arguments of `cellnav synth`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("synth: not built yet")
}
