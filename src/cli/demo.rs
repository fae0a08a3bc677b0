//! `cellnav demo`: the replay of the built-in default scenario (the paper's experiment: one 15 PRB tower at
//! 1955 MHz over a brick campus block), both routes 20 times at signal level (the headline) and 20 times at
//! measurement level, plus the measurement level under Table I's printed clock.

use cellnav::replay::{scenario::Scenario, Options};
use std::path::PathBuf;

/// Arguments of `cellnav demo`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav demo --out out/demo\n  cellnav demo --quick\n\nWrites the files of `cellnav replay` \
    (report.json, report.md, top_view.png, profiles.png, errors_*.png/svg) for the built-in default scenario\n\
    (scenarios/default.toml): 20 signal-level runs (about two minutes on two cores) and 20\n\
    measurement-level runs. --quick: the measurement level only."
)]
pub struct Args {
    /// Output directory (created if missing).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Measurement-level Monte-Carlo runs (default: the scenario's 20; 1 to 1000).
    #[arg(long)]
    pub runs: Option<usize>,
    /// Signal-level runs (default: the scenario's 20; 0 to 100).
    #[arg(long, conflicts_with = "quick")]
    pub signal_runs: Option<usize>,
    /// First seed of the runs (overrides runs.seed): measurement level seed, seed + 1, ...; signal level
    /// seed + 1000000, ...
    #[arg(long)]
    pub seed: Option<u64>,
    /// Measurement level only (no I/Q): seconds instead of a minute and a half.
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
            signal: if a.quick { Some(0) } else { a.signal_runs },
            table_i_clock: true,
            first_order_channel: true,
            seed: a.seed,
        },
    )
}
