//! `cellnav track`: tracks the cells of a capture and writes one pseudorange row per cell per frame
//! (CSV of SPEC section 6). Cells come from `--cells` (the JSON of `acquire --json`) or a fresh search.

use super::capture::CaptureArgs;
use anyhow::Context;
use receiver::acquire::CellReport;
use receiver::track::{offline, Epoch};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `cellnav track`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  cellnav track ../shared/vectors/lte/srsran_twocell_n25.sigmf-meta --out pr.csv\n  \
    cellnav acquire cap.sigmf-meta --json > cells.json && cellnav track cap.sigmf-meta --cells cells.json --out pr.csv"
)]
pub struct Args {
    #[command(flatten)]
    pub capture: CaptureArgs,
    /// Cells to track: the JSON written by `acquire --json` (default: search the capture first).
    #[arg(long)]
    pub cells: Option<PathBuf>,
    /// Output CSV (`-` for stdout).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(serde::Deserialize)]
struct AcquireFile {
    cells: Vec<CellReport>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let name = args.capture.capture.display().to_string();
    let mut reader = args.capture.open()?;
    let reports: Option<Vec<CellReport>> = match &args.cells {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            let f: AcquireFile = serde_json::from_str(&text)
                .with_context(|| format!("{}: not the JSON of `acquire --json`", p.display()))?;
            Some(f.cells)
        }
        None => None,
    };
    let mut out: Box<dyn Write> = if args.out.as_os_str() == "-" {
        Box::new(std::io::stdout().lock())
    } else {
        let f =
            std::fs::File::create(&args.out).with_context(|| format!("{}", args.out.display()))?;
        Box::new(std::io::BufWriter::new(f))
    };
    // The same header and row format as the live pipeline's sink (one definition of the CSV).
    writeln!(out, "{}", cellnav::pipeline::sink::PR_HEADER)?;
    let start = args.capture.start_time()?;
    let rows = offline::track_capture(
        &name,
        &mut reader,
        reports,
        start,
        &mut |e| -> anyhow::Result<()> {
            writeln!(out, "{}", cellnav::pipeline::sink::pr_line(e))?;
            Ok(())
        },
    )?;
    out.flush()?;
    tracing::info!("{name}: {rows} pseudorange rows");
    Ok(())
}

/// Whether `path` names a capture the receiver reads (SigMF or WAV) rather than a pseudorange CSV.
pub fn is_capture(path: &Path) -> bool {
    let s = path.to_string_lossy();
    s.ends_with(".sigmf-meta")
        || s.ends_with(".sigmf-data")
        || s.ends_with(".wav")
        || PathBuf::from(format!("{s}.sigmf-meta")).is_file()
}

/// Acquires (first 200 ms) and tracks every cell of the capture at `path`: its epochs in time order.
pub fn track_capture(path: &Path) -> anyhow::Result<Vec<Epoch>> {
    let name = path.display().to_string();
    let mut reader = receiver::iq::open(path, None)?;
    let mut epochs = Vec::new();
    offline::track_capture(&name, &mut reader, None, None, &mut |e| -> anyhow::Result<
        (),
    > {
        epochs.push(e.clone());
        Ok(())
    })?;
    Ok(epochs)
}
