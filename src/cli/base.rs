//! `cellnav base`: The base station: its pseudoranges as JSON lines over TCP.
//! (Being built.)

/// Arguments of `cellnav base`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("base: not built yet")
}
