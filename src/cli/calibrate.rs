//! `cellnav calibrate`: tau_min/tau_max by binary classification of the receiver's own multipath bias.
//! (Being built.)

/// Arguments of `cellnav calibrate`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("calibrate: not built yet")
}
