//! `cellnav serve`: Play a capture as a raw sample stream over TCP: the test double for a radio.
//! (Being built.)

/// Arguments of `cellnav serve`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("serve: not built yet")
}
