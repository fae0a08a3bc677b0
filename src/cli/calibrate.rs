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
    /// Random seed (the result is deterministic for a seed).
    #[arg(long, default_value_t = 1)]
    seed: u64,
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

pub fn run(args: Args) -> anyhow::Result<()> {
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
    let criterion = match args.criterion.as_str() {
        "f1" => Criterion::F1,
        "min-errors" | "min_errors" => Criterion::MinErrors,
        other => anyhow::bail!("--criterion {other}: unknown criterion (f1, min-errors)"),
    };
    let cfg = CalibrateConfig {
        n_rb,
        material,
        b_max_m: args.b_max,
        samples: args.samples,
        seed: args.seed,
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
    let json = serde_json::to_string_pretty(&cal)?;
    match &args.out {
        Some(p) if p.as_os_str() != "-" => std::fs::write(p, json + "\n")
            .with_context(|| format!("--out {}: cannot write", p.display()))?,
        _ => {
            let mut o = std::io::stdout().lock();
            writeln!(o, "{json}")?;
        }
    }
    if let Some(p) = &args.plot {
        calibrate::plot::write(&cal, p).map_err(|e| anyhow::anyhow!("--plot: {e}"))?;
    }
    Ok(())
}
