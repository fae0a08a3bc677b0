//! `cellnav acquire`: blind search for every LTE FDD cell in a capture, with its MIB.
//! Prints the JSON of SPEC section 6 with --json, else one line per cell.

use super::capture::CaptureArgs;
use anyhow::Context;
use receiver::acquire::{acquire, AcquireConfig};
use std::time::Instant;

/// Arguments of `cellnav acquire`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  cellnav acquire ../shared/vectors/lte/srsran_twocell_n25.sigmf-meta --json\n  \
    cellnav acquire rtl.cu8 --format cu8 --rate 1.92e6 --cfo-max 150e3"
)]
pub struct Args {
    #[command(flatten)]
    pub capture: CaptureArgs,
    /// Print the result as JSON (SPEC section 6).
    #[arg(long)]
    pub json: bool,
    /// Carrier offsets searched: +- this many Hz.
    #[arg(long, default_value_t = AcquireConfig::default().cfo_max_hz)]
    pub cfo_max: f64,
    /// At most this many milliseconds from the start of the capture are searched.
    #[arg(long, default_value_t = AcquireConfig::default().max_window_ms)]
    pub max_ms: f64,
    /// At most this many cells are reported.
    #[arg(long, default_value_t = AcquireConfig::default().max_cells)]
    pub max_cells: usize,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let name = args.capture.capture.display().to_string();
    super::capture::check_window_ms(args.max_ms)?;
    let cfg = AcquireConfig {
        cfo_max_hz: args.cfo_max,
        max_cells: args.max_cells,
        max_window_ms: args.max_ms,
        ..AcquireConfig::default()
    };
    tracing::info!(?cfg, "acquire: effective configuration");
    let mut reader = args.capture.open()?;
    let info = args.capture.info(&reader)?;
    let want = ((cfg.max_window_ms * 1e-3 * info.sample_rate).ceil() as u64).min(info.samples);
    let x = super::capture::read_window(&mut reader, want, &name)?;
    let t0 = Instant::now();
    let cells = acquire(&x, info.sample_rate, &cfg).with_context(|| name.clone())?;
    let elapsed = t0.elapsed().as_secs_f64();
    if cells.is_empty() {
        tracing::warn!("{name}: no cell found");
    }
    if args.json {
        let out = serde_json::json!({
            "capture": info.to_json(),
            "cells": cells,
            "elapsed_s": elapsed,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for c in &cells {
            let mib = c.mib.as_ref().map_or("no MIB".to_string(), |m| {
                format!("MIB {} PRB, {} port(s), SFN {}", m.n_rb, m.ports, m.sfn)
            });
            println!(
                "PCI {:3}  frame start {:12.3}  CFO {:9.1} Hz  PSR {:7.1}  SNR {:6.1} dB  {:?} CP  {}",
                c.pci, c.frame_start_sample, c.cfo_hz, c.psr, c.snr_db, c.cp, mib
            );
        }
        println!("{} cell(s) in {:.3} s", cells.len(), elapsed);
    }
    Ok(())
}
