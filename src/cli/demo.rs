//! `cellnav demo`: until the scenario replay exists, synthesises a built-in two-cell example and
//! describes it as `info` does, saying plainly that the replay is not built yet.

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
                sfn: 512,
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
         capture and describes it (synth -> info)."
    );
    let cfg = example_config();
    let base = args.out.join("demo");
    let w = super::synth::synthesize(&cfg, &base)?;
    let reader = iq::open(&w.meta, None)?;
    let out = serde_json::json!({
        "note": "replay not built yet: synth -> info on the built-in example",
        "capture": reader.info().to_json(),
        "truth": w.truth_value,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
