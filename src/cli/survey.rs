//! `cellnav survey`: the LTE carriers in a wideband capture, each acquired, with per-cell EARFCN,
//! band, RSRP/RSRQ/SINR and the receiver's frequency error; a table on stdout, JSON with --out/--json.

use super::capture::CaptureArgs;
use anyhow::Context;
use receiver::acquire::AcquireConfig;
use receiver::survey::{band, SurveyConfig, SurveyReport, Surveyor, Wideband};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `cellnav survey`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  cellnav survey ../shared/vectors/real/f1815.3_s19.2_bw20_0.08s_hackrf.sigmf-meta\n  \
    cellnav survey wide.cf32 --format fc32 --rate 30.72e6 --freq 1.8425e9 --gain-db 38 --out survey.json"
)]
// The capture is optional here (a USRP source replaces it); "-" stands for "none given", as survey
// never reads stdin.
#[command(mut_arg("capture", |a| a.required(false).default_value(NO_CAPTURE).hide_default_value(true)))]
pub struct Args {
    #[command(flatten)]
    pub capture: CaptureArgs,
    /// A USRP instead of a capture: uhd:ARGS (UHD device arguments; feature `uhd`), tuned to each
    /// --earfcn in turn.
    #[arg(long)]
    pub source: Option<String>,
    /// Conversion gain of the receive chain, dB (dBFS minus dBm at the antenna port), for RSRP in
    /// dBm; overrides the capture's SigMF `core:gain`.
    #[arg(long, allow_negative_numbers = true)]
    pub gain_db: Option<f64>,
    /// Print the JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// At most this many milliseconds from the start of the capture are surveyed.
    #[arg(long, default_value_t = SurveyConfig::default().acquire.max_window_ms)]
    pub max_ms: f64,
    /// Carrier offsets searched around each channel centre: +- this many Hz (at most 100 kHz).
    #[arg(long, default_value_t = AcquireConfig::default().cfo_max_hz)]
    pub cfo_max: f64,
    /// At most this many channel centres are acquired.
    #[arg(long, default_value_t = SurveyConfig::default().max_acquisitions)]
    pub max_acquisitions: usize,
    /// With --source uhd:ARGS: the downlink EARFCNs to tune to in turn,
    /// comma-separated; each is captured for --max-ms at --rate (default 30.72 Msps) and surveyed.
    #[arg(long, value_delimiter = ',')]
    pub earfcn: Vec<u32>,
    /// With uhd:ARGS: the radio's receive gain, dB.
    #[arg(long)]
    pub uhd_gain: Option<f64>,
    /// With uhd:ARGS: the antenna port (e.g. RX2).
    #[arg(long)]
    pub antenna: Option<String>,
}

/// The capture argument's value when none is given.
const NO_CAPTURE: &str = "-";

/// Default rate of a USRP sweep, Hz: 30.72 Msps holds a 20 MHz carrier and its neighbours' edges.
#[cfg(feature = "uhd")]
const SWEEP_RATE_HZ: f64 = 30.72e6;

pub fn run(args: Args) -> anyhow::Result<()> {
    let name = args.capture.capture.display().to_string();
    super::capture::check_window_ms(args.max_ms)?;
    match (&args.source, name == NO_CAPTURE) {
        (Some(src), true) => match src.strip_prefix("uhd:") {
            Some(dev) => return sweep(&args, dev),
            None => anyhow::bail!("--source {src:?}: expected uhd:ARGS (a USRP); give a capture file without --source"),
        },
        (Some(_), false) => anyhow::bail!("--source and a CAPTURE: give one of them"),
        (None, true) => anyhow::bail!("no CAPTURE: give a capture file (not stdin), or --source uhd:ARGS with --earfcn"),
        (None, false) => {}
    }
    if !args.earfcn.is_empty() {
        anyhow::bail!(
            "--earfcn: only with a USRP (--source uhd:ARGS); a capture file has its own centre"
        );
    }
    let mut reader = args.capture.open()?;
    let info = args.capture.info(&reader)?;
    let Some(fc) = info.center_frequency else {
        anyhow::bail!(
            "{name}: no centre frequency (SigMF core:frequency, or --freq for raw files): a survey needs it"
        );
    };
    if info.sample_rate < 1.92e6 - 1e-6 {
        anyhow::bail!(
            "{name}: {} Hz sample rate is narrower than the 1.92 Msps of an LTE carrier's central 6 RB",
            info.sample_rate
        );
    }
    if band::nearest_raster(fc).and_then(band::earfcn_of).is_none() {
        tracing::warn!(
            "{name}: centre {:.1} MHz is outside every LTE band of the table; surveying anyway",
            fc / 1e6
        );
    }
    let cfg = survey_config(&args, info.gain_db);
    let mut surveyor = Surveyor::new(&cfg).with_context(|| name.clone())?;
    let want = ((args.max_ms * 1e-3 * info.sample_rate).ceil() as u64).min(info.samples);
    let x = super::capture::read_window(&mut reader, want, &name)?;
    let t0 = Instant::now();
    let report = surveyor
        .process(Wideband {
            samples: &x,
            sample_rate: info.sample_rate,
            center_frequency_hz: fc,
        })
        .with_context(|| name.clone())?;
    let elapsed = t0.elapsed().as_secs_f64();
    let duration = x.len() as f64 / info.sample_rate;
    if report.cells.is_empty() {
        tracing::warn!(
            "{name}: no LTE carrier found ({} occupied span(s), {} channel(s) acquired)",
            report.occupied.len(),
            report.acquisitions
        );
    }
    for f in &report.out_of_band_hz {
        tracing::warn!(
            "{name}: carrier at {:.1} MHz is outside every LTE band of the table (no EARFCN)",
            f / 1e6
        );
    }
    if report.truncated {
        tracing::warn!(
            "{name}: stopped after {} acquisitions (--max-acquisitions); some spans not searched",
            report.acquisitions
        );
    }
    let out = serde_json::json!({
        "capture": info.to_json(),
        "surveyed_s": duration,
        "gain_db": report.gain_db,
        "carriers": report.carriers,
        "cells": report.cells,
        "occupied": report.occupied,
        "out_of_band_hz": report.out_of_band_hz,
        "acquisitions": report.acquisitions,
        "truncated": report.truncated,
        "elapsed_s": elapsed,
    });
    let text = serde_json::to_string_pretty(&out)?;
    if let Some(path) = &args.out {
        std::fs::write(path, format!("{text}\n"))
            .with_context(|| format!("--out {}", path.display()))?;
    }
    if args.json {
        println!("{text}");
    } else {
        print_table(&report, duration, elapsed);
    }
    Ok(())
}

/// The survey's configuration from the command line (`gain_db`: the capture's own, if any).
fn survey_config(args: &Args, gain_db: Option<f64>) -> SurveyConfig {
    SurveyConfig {
        acquire: AcquireConfig {
            cfo_max_hz: args.cfo_max,
            max_window_ms: args.max_ms,
            ..SurveyConfig::default().acquire
        },
        max_acquisitions: args.max_acquisitions,
        gain_db: args.gain_db.or(gain_db),
    }
}

/// The EARFCN list, each with its downlink frequency; an EARFCN outside every band is an error.
fn sweep_plan(earfcns: &[u32]) -> anyhow::Result<Vec<(u32, f64)>> {
    if earfcns.is_empty() {
        anyhow::bail!("uhd: a USRP survey needs --earfcn LIST (downlink EARFCNs to tune to)");
    }
    earfcns
        .iter()
        .map(|&n| match band::frequency_of(n) {
            Some((_, f)) => Ok((n, f)),
            None => anyhow::bail!("--earfcn {n}: not a downlink EARFCN of any band in the table"),
        })
        .collect()
}

/// `survey --source uhd:ARGS --earfcn LIST`: each EARFCN tuned, captured and surveyed in turn; one JSON
/// document per EARFCN (an array), and the tables one after another.
#[cfg(feature = "uhd")]
fn sweep(args: &Args, dev: &str) -> anyhow::Result<()> {
    let plan = sweep_plan(&args.earfcn)?;
    let rate = args.capture.rate.unwrap_or(SWEEP_RATE_HZ);
    let mut radio = receiver::source::uhd_sweep::UhdSweep::open(
        dev,
        rate,
        args.uhd_gain,
        args.antenna.as_deref(),
    )?;
    let cfg = survey_config(args, None);
    let mut surveyor = Surveyor::new(&cfg)?;
    let mut docs = Vec::new();
    for (earfcn, f) in plan {
        let n = (args.max_ms * 1e-3 * rate).ceil() as usize;
        let cap = radio.capture(f, n)?;
        let t0 = Instant::now();
        let report = surveyor.process(Wideband {
            samples: &cap.samples,
            sample_rate: cap.sample_rate,
            center_frequency_hz: cap.center_frequency_hz,
        })?;
        let elapsed = t0.elapsed().as_secs_f64();
        let duration = cap.samples.len() as f64 / cap.sample_rate;
        if !args.json {
            println!(
                "EARFCN {earfcn} ({:.1} MHz, tuned {:.4} MHz, {:.2} Msps):",
                f / 1e6,
                cap.center_frequency_hz / 1e6,
                cap.sample_rate / 1e6
            );
            print_table(&report, duration, elapsed);
        }
        docs.push(serde_json::json!({
            "earfcn": earfcn,
            "tuned_hz": cap.center_frequency_hz,
            "sample_rate": cap.sample_rate,
            "surveyed_s": duration,
            "gain_db": report.gain_db,
            "carriers": report.carriers,
            "cells": report.cells,
            "occupied": report.occupied,
            "acquisitions": report.acquisitions,
            "truncated": report.truncated,
            "elapsed_s": elapsed,
        }));
    }
    let text = serde_json::to_string_pretty(&docs)?;
    if let Some(path) = &args.out {
        std::fs::write(path, format!("{text}\n"))
            .with_context(|| format!("--out {}", path.display()))?;
    }
    if args.json {
        println!("{text}");
    }
    Ok(())
}

#[cfg(not(feature = "uhd"))]
fn sweep(args: &Args, dev: &str) -> anyhow::Result<()> {
    sweep_plan(&args.earfcn)?;
    anyhow::bail!(
        "uhd:{dev}: this cellnav was built without USRP support (build with --features uhd)"
    )
}

fn opt<T: std::fmt::Display>(v: Option<T>, width: usize) -> String {
    v.map_or_else(|| format!("{:>width$}", "-"), |v| format!("{v:>width$}"))
}

fn opt_f(v: Option<f64>, width: usize, prec: usize) -> String {
    v.map_or_else(
        || format!("{:>width$}", "-"),
        |v| format!("{v:>width$.prec$}"),
    )
}

fn print_table(r: &SurveyReport, duration: f64, elapsed: f64) {
    println!(
        "{:>6} {:>4} {:>10} {:>4} {:>4} {:>5} {:>9} {:>8} {:>7} {:>7} {:>9} {:>7}",
        "EARFCN",
        "band",
        "freq_MHz",
        "PCI",
        "N_RB",
        "ports",
        "RSRP_dBFS",
        "RSRP_dBm",
        "RSRQ_dB",
        "SINR_dB",
        "CFO_Hz",
        "ppm"
    );
    for c in &r.cells {
        println!(
            "{} {} {:>10.1} {:>4} {} {} {} {} {} {} {:>9.1} {:>7.3}",
            opt(c.earfcn, 6),
            opt(c.band, 4),
            c.frequency_hz / 1e6,
            c.pci,
            opt(c.n_rb, 4),
            opt(c.ports, 5),
            opt_f(c.rsrp_dbfs, 9, 1),
            opt_f(c.rsrp_dbm, 8, 1),
            opt_f(c.rsrq_db, 7, 1),
            opt_f(c.sinr_db, 7, 1),
            c.cfo_hz,
            c.ppm
        );
    }
    println!(
        "{} cell(s) on {} carrier(s); {:.3} s of capture surveyed in {:.3} s ({} channel(s) acquired)",
        r.cells.len(),
        r.carriers,
        duration,
        elapsed,
        r.acquisitions
    );
}
