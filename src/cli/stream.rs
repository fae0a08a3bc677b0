//! `cellnav stream`: The live pipeline: the same stages on threads, from a file, stdin, TCP or a USRP.
//! (Being built.)

/// Arguments of `cellnav stream`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("stream: not built yet")
}
