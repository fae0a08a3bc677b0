//! Raw (headerless) I/Q files as UHD's `rx_samples_to_file` writes them: interleaved I/Q of one datatype,
//! with the format, rate and frequency given by the user because the file cannot say.

use super::capture_info::{CaptureFormat, CaptureInfo, Segment};
use super::Datatype;
use crate::{Error, Result};
use std::path::Path;

/// What the user says about a raw file (`--format sc16|fc32|fc64|sc8|cu8 --rate HZ [--freq HZ]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawOptions {
    pub format: Datatype,
    /// Samples per second (> 0).
    pub sample_rate: f64,
    /// Centre frequency, Hz.
    pub center_frequency: Option<f64>,
}

/// Builds the info of a raw file: its length must be a whole number of samples.
pub(crate) fn open_raw(path: &Path, opts: &RawOptions) -> Result<CaptureInfo> {
    if !(opts.sample_rate.is_finite() && opts.sample_rate > 0.0) {
        return Err(Error::invalid(
            format!("sample rate for {}", path.display()),
            format!("{} must be > 0", opts.sample_rate),
        ));
    }
    if let Some(f) = opts.center_frequency {
        if !f.is_finite() {
            return Err(Error::invalid(
                format!("center frequency for {}", path.display()),
                format!("{f} is not finite"),
            ));
        }
    }
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(Error::format(path, "not a regular file"));
    }
    let len = meta.len();
    let bps = opts.format.bytes_per_sample() as u64;
    if len % bps != 0 {
        return Err(Error::format(
            path,
            format!(
                "truncated: {len} bytes is not a whole number of {bps}-byte {} samples ({} left over)",
                opts.format,
                len % bps
            ),
        ));
    }
    let samples = len / bps;
    Ok(CaptureInfo {
        path: path.to_path_buf(),
        data_path: path.to_path_buf(),
        format: CaptureFormat::Raw,
        datatype: opts.format,
        sample_rate: opts.sample_rate,
        center_frequency: opts.center_frequency,
        samples,
        datetime: None,
        segments: vec![Segment {
            sample_start: 0,
            samples,
            center_frequency: opts.center_frequency,
            datetime: None,
            byte_offset: 0,
        }],
        non_finite: if opts.format.is_float() {
            None
        } else {
            Some(0)
        },
        description: None,
        gain_db: None,
    })
}
