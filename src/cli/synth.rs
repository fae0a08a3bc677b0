//! `cellnav synth`: generates an LTE downlink capture (SigMF pair) with known truth (`NAME.truth.json`)
//! from a JSON config and/or flags, streaming subframe by subframe.

use anyhow::Context;
use receiver::iq::{Datatype, SigmfWriter, SigmfWriterOptions};
use receiver::synth::config::{parse_tap_kv, OutputDatatype};
use receiver::synth::{build, lte_source, CellSpec, SynthConfig, Truth};
use receiver::time::Timestamp;
use std::path::{Path, PathBuf};

/// RMS amplitude of the ci16 capture relative to full scale: -20 dBFS leaves 20 dB for the OFDM
/// peak-to-average ratio (clipping probability < 1e-6 per sample for a Gaussian-like OFDM signal).
const CI16_RMS_FULL_SCALE: f64 = 0.1;
/// Default capture length when neither a config nor `--duration-ms` gives one, ms (two frames).
const DEFAULT_DURATION_MS: f64 = 20.0;

/// Arguments of `cellnav synth`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav synth --out /tmp/two \\\n    --cell pci=17,n_rb=25,ports=2,cfo=1500 \\\n    --cell pci=250,n_rb=25,power_db=-3,delay=555.25,sfn=100 \\\n    --tap cell=17,delay_ns=300,gain_db=-6,phase_deg=90 --snr-db 10 --duration-ms 40 --seed 1\n\nWrites /tmp/two.sigmf-data, /tmp/two.sigmf-meta and /tmp/two.truth.json.\nSNR is per resource element of the strongest cell (see ../shared/vectors/README.md)."
)]
pub struct Args {
    /// Output name: writes NAME.sigmf-data, NAME.sigmf-meta and NAME.truth.json.
    #[arg(long, value_name = "NAME")]
    pub out: PathBuf,
    /// JSON config (fields of receiver::synth::SynthConfig); flags given as well override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A cell: pci=P[,n_rb=N][,ports=1|2|4][,power_db=DB][,delay=SAMPLES][,cfo=HZ][,sfn=S][,doppler=HZ][,cp=normal|extended]. Repeatable; replaces the config's cells.
    #[arg(long = "cell", value_name = "SPEC")]
    pub cells: Vec<String>,
    /// A multipath tap of a cell: cell=PCI,delay_ns=NS,gain_db=DB[,phase_deg=DEG]. Repeatable.
    #[arg(long = "tap", value_name = "SPEC")]
    pub taps: Vec<String>,
    /// Per-RE SNR of the strongest cell, dB (default: no noise).
    #[arg(long, allow_negative_numbers = true)]
    pub snr_db: Option<f64>,
    /// Capture length, ms (default 20).
    #[arg(long, allow_negative_numbers = true)]
    pub duration_ms: Option<f64>,
    /// Sample rate, Hz: a multiple of 1.92 MHz (default: the widest cell's standard rate).
    #[arg(long, allow_negative_numbers = true)]
    pub rate: Option<f64>,
    /// Sample format: ci16 (default) or cf32.
    #[arg(long, value_parser = ["ci16", "cf32"])]
    pub datatype: Option<String>,
    /// Seed of the filler and the noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// RF centre frequency, Hz (needed for Doppler and --carrier-phase).
    #[arg(long, allow_negative_numbers = true)]
    pub freq: Option<f64>,
    /// Capture start time, RFC 3339 (e.g. 2026-12-01T12:00:00Z).
    #[arg(long)]
    pub datetime: Option<String>,
    /// Samples from the start of every cell's frame `sfn` to the capture's first sample.
    #[arg(long)]
    pub start_offset: Option<u64>,
    /// Give each path the RF carrier phase of its delay (needs --freq).
    #[arg(long)]
    pub carrier_phase: bool,
}

/// The effective configuration: the config file (if any) overridden by the flags.
pub fn effective_config(args: &Args) -> anyhow::Result<SynthConfig> {
    let mut cfg = match &args.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("--config {}", p.display()))?;
            serde_json::from_str::<SynthConfig>(&text)
                .with_context(|| format!("--config {}: not a valid synth config", p.display()))?
        }
        None => SynthConfig {
            sample_rate: None,
            duration_ms: DEFAULT_DURATION_MS,
            snr_db: None,
            seed: 0,
            center_frequency: None,
            datetime: None,
            start_offset: 0,
            datatype: OutputDatatype::Ci16,
            carrier_phase: false,
            cells: Vec::new(),
        },
    };
    if !args.cells.is_empty() {
        cfg.cells = args
            .cells
            .iter()
            .map(|s| CellSpec::parse_kv(s))
            .collect::<Result<_, _>>()?;
    }
    for t in &args.taps {
        let (pci, tap) = parse_tap_kv(t)?;
        let cell = cfg
            .cells
            .iter_mut()
            .find(|c| c.pci == pci)
            .ok_or_else(|| anyhow::anyhow!("--tap {t}: no cell with PCI {pci}"))?;
        cell.taps.push(tap);
    }
    if cfg.cells.is_empty() {
        anyhow::bail!("no cell given: use --cell pci=P,... or --config FILE");
    }
    if let Some(v) = args.snr_db {
        cfg.snr_db = Some(v);
    }
    if let Some(v) = args.duration_ms {
        cfg.duration_ms = v;
    }
    if let Some(v) = args.rate {
        cfg.sample_rate = Some(v);
    }
    if let Some(v) = &args.datatype {
        cfg.datatype = if v == "cf32" {
            OutputDatatype::Cf32
        } else {
            OutputDatatype::Ci16
        };
    }
    if let Some(v) = args.seed {
        cfg.seed = v;
    }
    if let Some(v) = args.freq {
        cfg.center_frequency = Some(v);
    }
    if let Some(v) = &args.datetime {
        cfg.datetime = Some(v.clone());
    }
    if let Some(v) = args.start_offset {
        cfg.start_offset = v;
    }
    if args.carrier_phase {
        cfg.carrier_phase = true;
    }
    cfg.validate()?;
    Ok(cfg)
}

/// Where a synthesised capture went.
#[derive(Debug)]
pub struct Written {
    pub data: PathBuf,
    pub meta: PathBuf,
    pub truth: PathBuf,
    pub truth_value: Truth,
}

/// Generates the capture `out` (NAME) for a validated config.
pub fn synthesize(cfg: &SynthConfig, out: &Path) -> anyhow::Result<Written> {
    if out.as_os_str() == "-" {
        anyhow::bail!(
            "--out -: synth writes a SigMF pair and a truth file, give a NAME, not stdout"
        );
    }
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|n| !n.is_empty())
        .ok_or_else(|| anyhow::anyhow!("--out {}: not a file name", out.display()))?;
    tracing::info!(config = %serde_json::to_string(cfg).unwrap_or_default(), "synth: effective config");
    let mut built = build(cfg, &name, &mut |c, seed| lte_source(c, seed))?;
    let datatype = match cfg.datatype {
        OutputDatatype::Ci16 => Datatype::Ci16Le,
        OutputDatatype::Cf32 => Datatype::Cf32Le,
    };
    let mut opts = SigmfWriterOptions::new(datatype, built.truth.sample_rate);
    opts.center_frequency = cfg.center_frequency;
    opts.datetime = cfg.datetime.as_deref().and_then(Timestamp::parse_rfc3339);
    opts.description = Some(format!(
        "LTE FDD downlink synthesised by cellnav synth: {} cell(s), PCI {}",
        cfg.cells.len(),
        cfg.cells
            .iter()
            .map(|c| c.pci.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    if built.mean_sample_power > 0.0 {
        opts.scale = (CI16_RMS_FULL_SCALE / built.mean_sample_power.sqrt()) as f32;
    }
    let mut writer = SigmfWriter::create(out, opts)?;
    let data = writer.data_path().to_path_buf();
    let meta = writer.meta_path().to_path_buf();
    let mut block = Vec::with_capacity(built.synth.block_len());
    let total = built.synth.total_samples();
    let mut done = 0u64;
    let mut next_report = total / 10;
    let t0 = std::time::Instant::now();
    while built.synth.next_block(&mut block)? {
        writer.write(&block)?;
        done += block.len() as u64;
        if done >= next_report && t0.elapsed().as_secs_f64() > 2.0 {
            tracing::info!(
                "synth: {:.0}% ({done} of {total} samples)",
                100.0 * done as f64 / total as f64
            );
            next_report += total / 10;
        }
    }
    let stats = writer.finish()?;
    if stats.clipped > 0 {
        tracing::warn!("synth: {} samples clipped in ci16", stats.clipped);
    }
    let truth = PathBuf::from(format!("{}.truth.json", out.display()));
    built.truth.write(&truth)?;
    tracing::info!(
        "synth: wrote {} samples ({:.1} ms) to {} in {:.2} s",
        stats.samples,
        built.truth.duration_ms,
        data.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(Written {
        data,
        meta,
        truth,
        truth_value: built.truth,
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = effective_config(&args)?;
    let w = synthesize(&cfg, &args.out)?;
    println!(
        "{}",
        serde_json::json!({
            "data": w.data, "meta": w.meta, "truth": w.truth,
            "samples": w.truth_value.samples, "sample_rate": w.truth_value.sample_rate,
        })
    );
    Ok(())
}
