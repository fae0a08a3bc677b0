//! The capture arguments that every command reading I/Q shares: the path and, for raw files, the
//! sample format, rate, centre frequency and the time of the first sample.

use anyhow::Context;
use receiver::iq::{self, CaptureInfo, CaptureReader, Datatype, RawOptions};
use receiver::time::Timestamp;
use std::path::PathBuf;

/// A capture on the command line.
#[derive(clap::Args, Debug, Clone)]
pub struct CaptureArgs {
    /// The capture: NAME.sigmf-meta, NAME.sigmf-data, NAME (with NAME.sigmf-meta beside it), FILE.wav,
    /// or a raw file with --format and --rate.
    pub capture: PathBuf,
    /// Raw files only: sample format (sc16, fc32, fc64, sc8, cu8).
    #[arg(long)]
    pub format: Option<String>,
    /// Raw files only: sample rate, Hz.
    #[arg(long, allow_negative_numbers = true)]
    pub rate: Option<f64>,
    /// Raw files only: centre frequency, Hz.
    #[arg(long, allow_negative_numbers = true)]
    pub freq: Option<f64>,
    /// Time of the first sample, RFC 3339 (e.g. 2026-12-01T12:00:00Z): raw files carry none, and without
    /// it times count from 1970-01-01 (a warning says so). Given for a SigMF/WAV capture, it overrides the
    /// file's own datetime.
    #[arg(long)]
    pub start_time: Option<String>,
}

impl CaptureArgs {
    /// The raw-file options, validated: --format and --rate go together, and only with raw files.
    pub fn raw_options(&self) -> anyhow::Result<Option<RawOptions>> {
        let name = self.capture.display().to_string();
        match (&self.format, self.rate) {
            (Some(f), Some(rate)) => Ok(Some(RawOptions {
                format: Datatype::parse_raw(f).with_context(|| name.clone())?,
                sample_rate: rate,
                center_frequency: self.freq,
            })),
            (None, None) if self.freq.is_none() => Ok(None),
            (Some(_), None) => anyhow::bail!("{name}: --format needs --rate HZ"),
            (None, _) => anyhow::bail!("{name}: --rate/--freq need --format (raw files only)"),
        }
    }

    /// `--start-time`, parsed.
    pub fn start_time(&self) -> anyhow::Result<Option<Timestamp>> {
        self.start_time
            .as_deref()
            .map(|s| {
                Timestamp::parse_rfc3339(s).ok_or_else(|| {
                    anyhow::anyhow!(
                        "--start-time {s:?}: expected RFC 3339, e.g. 2026-12-01T12:00:00Z"
                    )
                })
            })
            .transpose()
    }

    /// The capture's info with `--start-time` as its datetime where given.
    pub fn info(&self, reader: &CaptureReader) -> anyhow::Result<CaptureInfo> {
        let mut info = reader.info().clone();
        if let Some(t) = self.start_time()? {
            if info.datetime.is_some_and(|d| d != t) {
                tracing::warn!(
                    "{}: --start-time overrides the capture's own datetime",
                    self.capture.display()
                );
            }
            info.datetime = Some(t);
        }
        Ok(info)
    }

    /// Opens the capture for chunked reading.
    pub fn open(&self) -> anyhow::Result<CaptureReader> {
        let raw = self.raw_options()?;
        if self.capture.as_os_str() == "-" {
            anyhow::bail!("reads files, not stdin ('-'): give the capture's path");
        }
        Ok(iq::open(&self.capture, raw.as_ref())?)
    }
}

/// Reads the first `want` samples of `reader` (fewer if the capture is shorter) into one buffer;
/// NaN/Inf samples, read as 0, are counted and named in one warning.
pub fn read_window(
    reader: &mut CaptureReader,
    want: u64,
    name: &str,
) -> anyhow::Result<Vec<receiver::Complex32>> {
    let mut x = Vec::with_capacity(usize::try_from(want).unwrap_or(0));
    let mut non_finite = 0u64;
    while (x.len() as u64) < want {
        let left = usize::try_from(want - x.len() as u64).unwrap_or(usize::MAX);
        let Some(chunk) = reader.next_chunk(left.min(1 << 20))? else {
            break;
        };
        non_finite += chunk.non_finite;
        x.extend_from_slice(&chunk.samples);
    }
    if non_finite > 0 {
        tracing::warn!("{name}: {non_finite} NaN/Inf samples (read as 0)");
    }
    Ok(x)
}

/// `--max-ms`, the window searched: at least one half-frame (5 ms), the PSS period.
pub fn check_window_ms(ms: f64) -> anyhow::Result<()> {
    if !(ms.is_finite() && ms >= 5.0) {
        anyhow::bail!("--max-ms {ms}: must be at least 5 (one half-frame)");
    }
    Ok(())
}
