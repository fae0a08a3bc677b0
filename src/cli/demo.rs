//! `cellnav demo`: until the scenario replay exists, synthesises a built-in two-cell example, runs the
//! receiver on it (acquire -> track) and compares with the truth, saying plainly that the replay is not
//! built yet.

use receiver::iq;
use receiver::synth::config::OutputDatatype;
use receiver::synth::{CellSpec, SynthConfig, TapSpec};
use std::path::PathBuf;

/// Arguments of `cellnav demo`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav demo --out /tmp/demo\n\nWrites DIR/demo.sigmf-data, DIR/demo.sigmf-meta, DIR/demo.truth.json and prints the capture's info JSON."
)]
pub struct Args {
    /// Output directory (created if missing).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
}

/// The built-in example: two 25 PRB cells at 7.68 Msps, the second 3 dB weaker and delayed, a
/// multipath tap on the first, carrier offsets, 10 dB per-RE SNR, 40 ms.
pub fn example_config() -> SynthConfig {
    SynthConfig {
        sample_rate: None,
        duration_ms: 40.0,
        snr_db: Some(10.0),
        seed: 2026,
        center_frequency: Some(1.955e9),
        datetime: Some("2026-12-01T12:00:00Z".to_string()),
        start_offset: 3000,
        datatype: OutputDatatype::Ci16,
        carrier_phase: false,
        cells: vec![
            CellSpec {
                ports: 2,
                cfo: 1500.0,
                sfn: 100,
                taps: vec![TapSpec {
                    delay_ns: 300.0,
                    gain_db: -6.0,
                    phase_deg: 90.0,
                }],
                ..CellSpec::new(17, 25)
            },
            CellSpec {
                power_db: -3.0,
                delay: 555.25,
                cfo: 1500.0,
                sfn: 100,
                ..CellSpec::new(250, 25)
            },
        ],
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.out.as_os_str() == "-" {
        anyhow::bail!("--out -: demo writes files, give a directory");
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| anyhow::anyhow!("--out {}: {e}", args.out.display()))?;
    eprintln!(
        "demo: the scenario replay is not built yet; this demo synthesises a built-in two-cell LTE \
         capture and runs the receiver on it (synth -> info -> acquire -> track, against the truth)."
    );
    let cfg = example_config();
    let base = args.out.join("demo");
    let w = super::synth::synthesize(&cfg, &base)?;
    let reader = iq::open(&w.meta, None)?;
    let receiver_report = run_receiver(&w.meta, &cfg)?;
    let out = serde_json::json!({
        "note": "replay not built yet: synth -> info -> acquire -> track on the built-in example",
        "capture": reader.info().to_json(),
        "truth": w.truth_value,
        "receiver": receiver_report,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

/// Acquires and tracks the demo capture and compares with what the generator put in it: every cell's
/// PCI, timing and carrier offset, and the pseudorange difference of the two cells per frame.
fn run_receiver(meta: &std::path::Path, cfg: &SynthConfig) -> anyhow::Result<serde_json::Value> {
    use receiver::acquire::{acquire, AcquireConfig};
    use receiver::track::{track_in_memory, TrackConfig};
    let (info, x) = iq::read_capture(meta)?;
    let cells = acquire(&x, info.sample_rate, &AcquireConfig::default())?;
    let t0 = info.datetime.unwrap_or_default();
    let epochs = track_in_memory(
        &x,
        info.sample_rate,
        info.center_frequency,
        t0,
        &cells,
        &TrackConfig::default(),
    )?;
    // The truth of the pseudorange difference: the second cell's extra delay, in metres.
    let fs = info.sample_rate;
    let extra = cfg.cells[1].delay - cfg.cells[0].delay;
    let truth_m = extra * receiver::track::pseudorange::SPEED_OF_LIGHT / fs;
    let (a, b) = (cfg.cells[0].pci, cfg.cells[1].pci);
    let diffs: Vec<f64> = epochs
        .iter()
        .filter(|e| e.pci == a)
        .filter_map(|ea| {
            epochs
                .iter()
                .find(|eb| eb.pci == b && eb.sfn == ea.sfn)
                .map(|eb| eb.pseudorange_m - ea.pseudorange_m)
        })
        .collect();
    eprintln!(
        "demo: found {} cell(s); rho({b}) - rho({a}) per frame minus truth ({truth_m:.2} m): {}",
        cells.len(),
        diffs
            .iter()
            .map(|d| format!("{:+.2} m", d - truth_m))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(serde_json::json!({
        "cells": cells,
        "pseudorange_difference_m": {"pcis": [b, a], "truth": truth_m, "measured": diffs},
    }))
}
