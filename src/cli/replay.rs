//! `cellnav replay`: plans a scenario, flies the shortest and the planned route through the ray-traced city
//! (signal level: I/Q through the receiver; measurement level: Monte-Carlo), compares them, writes the report.

use anyhow::Context;
use cellnav::replay::{self, scenario::Scenario, Options};
use std::path::{Path, PathBuf};

/// Arguments of `cellnav replay`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  cellnav replay scenarios/default.toml --out out/replay\n  \
    cellnav replay scenarios/delft.toml --out out/delft --runs 20 --signal-runs 0\n\n\
    Writes DIR/report.json (SPEC section 6), DIR/report.md (Table II and the row under Table I's printed clock),\n\
    DIR/top_view.png, DIR/profiles.png, DIR/errors_{shortest,planned}.png/.svg, DIR/plan.png,\n\
    DIR/waypoints_{shortest,planned}.csv and DIR/scenario.effective.toml. Without SCENARIO: the built-in default."
)]
pub struct Args {
    /// Scenario TOML (default: the built-in default scenario, scenarios/default.toml).
    pub scenario: Option<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Measurement-level Monte-Carlo runs, 1 to 1000 (overrides runs.monte_carlo).
    #[arg(long)]
    pub runs: Option<usize>,
    /// Signal-level runs, 0 to 100 (overrides runs.signal).
    #[arg(long)]
    pub signal_runs: Option<usize>,
    /// First seed of the runs (overrides runs.seed): measurement level seed, seed + 1, ...; signal level
    /// seed + 1000000, ...
    #[arg(long)]
    pub seed: Option<u64>,
}

/// One progress bar over the runs of every level on a terminal; elsewhere (a log, a pipe) a plain line
/// at each stage and at every tenth of the runs.
struct RunsProgress {
    bar: Option<indicatif::ProgressBar>,
    started: std::time::Instant,
    /// The last (stage, tenth of the runs) printed as a plain line.
    last: std::sync::Mutex<(String, usize)>,
}

impl RunsProgress {
    fn new() -> RunsProgress {
        use std::io::IsTerminal;
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::with_draw_target(
                Some(1),
                indicatif::ProgressDrawTarget::stderr(),
            );
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:40}] {pos}/{len} runs  {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b
        });
        RunsProgress {
            bar,
            started: std::time::Instant::now(),
            last: std::sync::Mutex::new((String::new(), usize::MAX)),
        }
    }

    fn update(&self, stage: &str, done: usize, total: usize) {
        if let Some(b) = &self.bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
            b.set_message(stage.to_string());
            return;
        }
        let tenth = (done * 10) / total.max(1);
        let Ok(mut last) = self.last.lock() else {
            return;
        };
        if last.0 != stage || last.1 != tenth {
            *last = (stage.to_string(), tenth);
            eprintln!(
                "replay: {done}/{total} runs, {stage} ({:.0} s)",
                self.started.elapsed().as_secs_f64()
            );
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Runs a scenario and writes its report; prints the headline JSON to stdout.
pub fn execute(s: Scenario, out: &Path, opts: &Options) -> anyhow::Result<()> {
    if out.as_os_str() == "-" {
        anyhow::bail!("--out -: replay writes several files, give a directory");
    }
    std::fs::create_dir_all(out).with_context(|| format!("--out {}", out.display()))?;
    tracing::debug!("replay: effective scenario:\n{}", s.effective_toml());
    let progress = RunsProgress::new();
    let outcome = replay::run(s, opts, &|stage, done, total| {
        progress.update(stage, done, total)
    })?;
    progress.finish();
    replay::report::write_all(&outcome, out)?;
    // The planned route as a mission for the ground station and the vehicle (as `plan` writes it).
    if let Some(r) = outcome
        .routes
        .iter()
        .find(|r| r.route == cellnav::replay::Route::Planned)
    {
        let wrote = cellnav::flight::mission::write_files(
            out,
            &outcome.scenario.map.frame,
            &r.waypoints,
            outcome.scenario.file.flight.speed_mps,
            cellnav::flight::mission::AltFrame::RelativeToHome,
        )?;
        if !wrote {
            tracing::info!("no mission files: the scenario's map has no lat/lon frame");
        }
    }
    let v = replay::report::report_json(&outcome);
    let headline = serde_json::json!({
        "scenario": v["scenario"],
        "headline_level": v["headline_level"],
        "runs": v["runs"],
        "paths": v["paths"],
        "reduction_pct": v["reduction_pct"],
        "measurement_level_reduction_pct": v["measurement_level"]["reduction_pct"],
        "planned_over_shortest_length": v["planned_over_shortest_length"],
        "total_s": outcome.timings.total,
        "report": out.join("report.json"),
    });
    println!("{}", serde_json::to_string_pretty(&headline)?);
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let s = match &a.scenario {
        Some(p) => Scenario::load(p)?,
        None => Scenario::builtin_default()?,
    };
    execute(
        s,
        &a.out,
        &Options {
            monte_carlo: a.runs,
            signal: a.signal_runs,
            table_i_clock: true,
            first_order_channel: true,
            seed: a.seed,
        },
    )
}
