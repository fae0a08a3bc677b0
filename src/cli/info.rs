//! `cellnav info`: describes an I/Q capture (SigMF, raw or WAV) as one JSON object on stdout.
//! Float captures are scanned whole to count NaN/Inf samples unless `--no-scan` is given.

use anyhow::Context;
use receiver::iq::{self, Datatype, RawOptions};
use std::path::PathBuf;

/// Arguments of `cellnav info`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  cellnav info capture.sigmf-meta\n  \
    cellnav info usrp.dat --format sc16 --rate 7.68e6 --freq 1.955e9")]
pub struct Args {
    /// The capture: NAME.sigmf-meta, NAME.sigmf-data, NAME (with NAME.sigmf-meta beside it), FILE.wav,
    /// or a raw file with --format and --rate.
    pub capture: PathBuf,
    /// Raw files only: sample format (sc16, fc32, fc64, sc8, cu8).
    #[arg(long)]
    pub format: Option<String>,
    /// Raw files only: sample rate, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Raw files only: centre frequency, Hz.
    #[arg(long)]
    pub freq: Option<f64>,
    /// Do not read the samples to count NaN/Inf ones (`non_finite` is then null for float captures).
    #[arg(long)]
    pub no_scan: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let name = args.capture.display().to_string();
    let raw = match (&args.format, args.rate) {
        (Some(f), Some(rate)) => Some(RawOptions {
            format: Datatype::parse_raw(f).with_context(|| name.clone())?,
            sample_rate: rate,
            center_frequency: args.freq,
        }),
        (None, None) if args.freq.is_none() => None,
        (Some(_), None) => anyhow::bail!("{name}: --format needs --rate HZ"),
        (None, _) => anyhow::bail!("{name}: --rate/--freq need --format (raw files only)"),
    };
    if name == "-" {
        anyhow::bail!("info reads files, not stdin ('-'): give the capture's path");
    }
    let mut reader = iq::open(&args.capture, raw.as_ref())?;
    if !args.no_scan {
        let bad = reader.scan_non_finite()?;
        if bad > 0 {
            tracing::warn!("{name}: {bad} NaN/Inf samples (delivered as 0)");
        }
    }
    let text = serde_json::to_string_pretty(&reader.info().to_json())?;
    println!("{text}");
    Ok(())
}
