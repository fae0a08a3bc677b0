//! `cellnav demo`: the replay of the built-in default scenario (the paper's experiment: one 15 PRB tower at
//! 1955 MHz over a brick campus block), both routes at signal level once and at measurement level 20 times.

use cellnav::replay::{scenario::Scenario, Options};
use std::path::PathBuf;

/// Arguments of `cellnav demo`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav demo --out out/demo\n  cellnav demo --quick\n\nWrites the files of `cellnav replay` \
    (report.json, report.md, plan.png, errors_*.svg) for the built-in default scenario (scenarios/default.toml)."
)]
pub struct Args {
    /// Output directory (created if missing).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Measurement-level Monte-Carlo runs (default: the scenario's 20).
    #[arg(long)]
    pub runs: Option<usize>,
    /// Measurement level only (no I/Q): seconds instead of a minute.
    #[arg(long)]
    pub quick: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let s = Scenario::builtin_default()?;
    super::replay::execute(
        s,
        &a.out,
        &Options {
            monte_carlo: a.runs,
            signal: a.quick.then_some(0),
        },
    )
}
