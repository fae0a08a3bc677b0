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
pub struct Args {
    #[command(flatten)]
    pub capture: CaptureArgs,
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
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let name = args.capture.capture.display().to_string();
    super::capture::check_window_ms(args.max_ms)?;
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
    let cfg = SurveyConfig {
        acquire: AcquireConfig {
            cfo_max_hz: args.cfo_max,
            max_window_ms: args.max_ms,
            ..SurveyConfig::default().acquire
        },
        max_acquisitions: args.max_acquisitions,
        gain_db: args.gain_db.or(info.gain_db),
    };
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
