//! `cellnav calibrate`: tau_min/tau_max by binary classification of the receiver's own multipath bias
//! (paper section III.B, Fig. 3-4); prints or writes the JSON and draws the bias-vs-delay plot.

use anyhow::Context;
use cellnav::replay::calibrate::{self, CalibrateConfig, Criterion};
use planner::building::Material;
use std::io::Write as _;
use std::path::PathBuf;

/// Arguments of `cellnav calibrate`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav calibrate --n-rb 100 --material concrete --b-max 1 --out cal.json --plot cal.svg\n\n\
                  JSON: {\"n_rb\", \"material\", \"b_max_m\", \"tau_min_m\", \"tau_max_m\", \"precision\", \"recall\",\n\
                  \"harmful_precision\", \"harmful_recall\", \"accuracy\", \"samples\", \"harmful\", ...}.\n\
                  precision/recall are the paper's: of the harmless class (|bias| <= b_max) against tau outside\n\
                  [tau_min, tau_max]."
)]
pub struct Args {
    /// Cell bandwidth in resource blocks: 6, 15, 25, 50, 75 or 100 [default: 15, the paper's 3 MHz].
    #[arg(long, conflicts_with = "bandwidth_mhz")]
    n_rb: Option<u16>,
    /// Cell bandwidth in MHz: 1.4, 3, 5, 10, 15 or 20 (instead of --n-rb).
    #[arg(long)]
    bandwidth_mhz: Option<f64>,
    /// Reflecting material: brick, concrete, glass, wood or metal.
    #[arg(long, default_value = "brick")]
    material: String,
    /// Largest tolerated |pseudorange bias|, metres (paper Table I: 4).
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    b_max: f64,
    /// Number of random reflections.
    #[arg(long, default_value_t = CalibrateConfig::default().samples)]
    samples: usize,
    /// Random seed (the result is deterministic for a seed) [default: 1, or the scenario's runs.seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Calibrate under this scenario's own traced channel (its map, towers, `[channel]`, altitudes and
    /// b_max) instead of random single reflections: what `[planner] thresholds = "calibrated_traced"` runs.
    #[arg(long, conflicts_with_all = ["n_rb", "bandwidth_mhz", "material", "b_max", "samples", "plot"])]
    scenario: Option<PathBuf>,
    /// With --scenario: (point, tower) pairs in line of sight to classify.
    #[arg(long, requires = "scenario", default_value_t = calibrate::traced::DEFAULT_PAIRS)]
    pairs: usize,
    /// How the interval is chosen: f1 (the harmful class's F1) or min-errors (the paper's fewest
    /// misclassified samples).
    #[arg(long, default_value = "f1")]
    criterion: String,
    /// Write the JSON here (`-` or absent: stdout).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw the bias-vs-tau plot: FILE.svg (labelled) or FILE.png.
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// N_RB of an LTE channel bandwidth (TS 36.104 Table 5.6-1).
fn n_rb_of_mhz(mhz: f64) -> anyhow::Result<u16> {
    const TABLE: [(f64, u16); 6] = [
        (1.4, 6),
        (3.0, 15),
        (5.0, 25),
        (10.0, 50),
        (15.0, 75),
        (20.0, 100),
    ];
    TABLE
        .iter()
        .find(|(m, _)| (m - mhz).abs() < 1e-6)
        .map(|&(_, n)| n)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--bandwidth-mhz {mhz}: not an LTE bandwidth (one of 1.4, 3, 5, 10, 15, 20)"
            )
        })
}

/// `--scenario`: the traced calibration, and beside it the synthetic one the scenario's `"calibrated"`
/// would use, scored on the same traced pairs.
fn run_traced(args: &Args, path: &std::path::Path, criterion: Criterion) -> anyhow::Result<String> {
    use cellnav::replay::{calibrate::traced, scenario::Scenario, synthetic_config};
    let s =
        Scenario::load(path).map_err(|e| anyhow::anyhow!("--scenario {}: {e}", path.display()))?;
    let cfg = traced::TracedConfig {
        pairs: args.pairs,
        seed: args.seed.unwrap_or(s.file.runs.seed),
        criterion,
    };
    cfg.validate()
        .map_err(|e| anyhow::anyhow!("calibrate --pairs: {e}"))?;
    let cal = traced::calibrate_traced(&s, &cfg)
        .map_err(|e| anyhow::anyhow!("calibrate --scenario {}: {e}", path.display()))?;
    let syn = calibrate::calibrate(&CalibrateConfig {
        seed: cfg.seed,
        criterion,
        ..synthetic_config(&s)
    })
    .map_err(|e| anyhow::anyhow!("calibrate: {e}"))?;
    let [p, r, hp, hr, acc] = cal.scores_of(syn.tau_min_m, syn.tau_max_m);
    let v = serde_json::json!({
        "traced": cal,
        "synthetic": {
            "n_rb": syn.n_rb,
            "material": syn.material,
            "tau_min_m": syn.tau_min_m,
            "tau_max_m": syn.tau_max_m,
            "samples": syn.samples,
            "on_its_draws": {"precision": syn.precision, "recall": syn.recall,
                "harmful_precision": syn.harmful_precision, "harmful_recall": syn.harmful_recall,
                "accuracy": syn.accuracy},
            "on_the_traced_pairs": {"precision": p, "recall": r, "harmful_precision": hp,
                "harmful_recall": hr, "accuracy": acc},
            "elapsed_s": syn.elapsed_s,
        },
    });
    Ok(serde_json::to_string_pretty(&v)?)
}

fn write_out(args: &Args, json: String) -> anyhow::Result<()> {
    match &args.out {
        Some(p) if p.as_os_str() != "-" => std::fs::write(p, json + "\n")
            .with_context(|| format!("--out {}: cannot write", p.display()))?,
        _ => {
            let mut o = std::io::stdout().lock();
            writeln!(o, "{json}")?;
        }
    }
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let criterion = match args.criterion.as_str() {
        "f1" => Criterion::F1,
        "min-errors" | "min_errors" => Criterion::MinErrors,
        other => anyhow::bail!("--criterion {other}: unknown criterion (f1, min-errors)"),
    };
    if let Some(path) = args.scenario.clone() {
        let json = run_traced(&args, &path, criterion)?;
        return write_out(&args, json);
    }
    let n_rb = match (args.n_rb, args.bandwidth_mhz) {
        (Some(n), _) => n,
        (None, Some(mhz)) => n_rb_of_mhz(mhz)?,
        (None, None) => CalibrateConfig::default().n_rb,
    };
    let material = Material::parse(&args.material).ok_or_else(|| {
        anyhow::anyhow!(
            "--material {}: unknown material (brick, concrete, glass, wood, metal)",
            args.material
        )
    })?;
    let cfg = CalibrateConfig {
        n_rb,
        material,
        b_max_m: args.b_max,
        samples: args.samples,
        seed: args.seed.unwrap_or(1),
        criterion,
    };
    cfg.validate()
        .map_err(|e| anyhow::anyhow!("calibrate: {e}"))?;
    if let Some(p) = &args.plot {
        // Refuse a bad plot name before the (long) computation.
        let ext = p
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        if !matches!(ext.as_deref(), Some("svg" | "png")) {
            anyhow::bail!(
                "--plot {}: the plot is written as .svg or .png",
                p.display()
            );
        }
    }
    let cal = calibrate::calibrate(&cfg).map_err(|e| anyhow::anyhow!("calibrate: {e}"))?;
    write_out(&args, serde_json::to_string_pretty(&cal)?)?;
    if let Some(p) = &args.plot {
        calibrate::plot::write(&cal, p).map_err(|e| anyhow::anyhow!("--plot: {e}"))?;
    }
    Ok(())
}
