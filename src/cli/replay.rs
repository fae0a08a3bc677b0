//! `cellnav replay`: Plan, simulate both routes at signal level, run the receiver and the EKF, compare.
//! (Being built.)

/// Arguments of `cellnav replay`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("replay: not built yet")
}
