//! What is known about a capture before reading its samples: format, datatype, rate, segments, length.
//! `CaptureInfo::to_json` is the `cellnav info` object of SPEC section 6.

use super::Datatype;
use crate::time::Timestamp;
use serde_json::{json, Value};
use std::path::PathBuf;

/// The container a capture came in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaptureFormat {
    /// A SigMF recording (`.sigmf-meta` + `.sigmf-data`).
    Sigmf,
    /// A headerless file of interleaved samples (UHD `rx_samples_to_file` style).
    Raw,
    /// A stereo WAV file, I left and Q right.
    Wav,
}

impl CaptureFormat {
    pub fn name(&self) -> &'static str {
        match self {
            CaptureFormat::Sigmf => "sigmf",
            CaptureFormat::Raw => "raw",
            CaptureFormat::Wav => "wav",
        }
    }
}

/// One capture segment (SigMF `captures[i]`): a run of samples with one centre frequency and one clock
/// reference. Raw and WAV files have exactly one.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Index of the segment's first sample in the capture.
    pub sample_start: u64,
    /// Samples in the segment (up to the next segment or the end of the data).
    pub samples: u64,
    /// Centre frequency, Hz.
    pub center_frequency: Option<f64>,
    /// Time of the segment's first sample as the metadata states it.
    pub datetime: Option<Timestamp>,
    /// Byte offset of the segment's first sample in the data file (after any `core:header_bytes`).
    pub byte_offset: u64,
}

impl Segment {
    /// Index one past the segment's last sample.
    pub fn end_sample(&self) -> u64 {
        self.sample_start + self.samples
    }
}

/// Everything `open` learns about a capture without reading its samples.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureInfo {
    /// The path the user gave.
    pub path: PathBuf,
    /// The file holding the samples (the `.sigmf-data` for SigMF, else `path`).
    pub data_path: PathBuf,
    pub format: CaptureFormat,
    pub datatype: Datatype,
    /// Samples per second (> 0).
    pub sample_rate: f64,
    /// Centre frequency of the first segment, Hz.
    pub center_frequency: Option<f64>,
    /// Total complex samples in the capture.
    pub samples: u64,
    /// Time of sample 0 (the first segment's `core:datetime`, or the WAV `auxi` start time).
    pub datetime: Option<Timestamp>,
    /// The capture segments, sorted, covering `0..samples` without gaps.
    pub segments: Vec<Segment>,
    /// Non-finite samples, if the whole capture has been scanned (see `CaptureReader::scan_non_finite`).
    pub non_finite: Option<u64>,
    /// SigMF `core:description`, if any.
    pub description: Option<String>,
    /// The receive chain's conversion gain, dB (dBFS minus dBm at the antenna port): a `core:gain`
    /// number in the SigMF global object or first capture segment (not a SigMF core field; some
    /// recorders write it), if any.
    pub gain_db: Option<f64>,
}

impl CaptureInfo {
    /// Length of the capture in seconds.
    pub fn duration_s(&self) -> f64 {
        self.samples as f64 / self.sample_rate
    }

    /// The segment holding sample `k` (the last segment for `k >= samples`).
    pub fn segment_index(&self, k: u64) -> usize {
        // Segments are sorted by sample_start and the first starts at 0 (checked when opened).
        self.segments
            .partition_point(|s| s.sample_start <= k)
            .saturating_sub(1)
    }

    /// The JSON object `cellnav info` prints: SPEC section 6 fields (datatype, sample_rate,
    /// center_frequency, samples, duration_s, datetime as RFC 3339) plus path, format, non_finite and the
    /// segments when there is more than one.
    pub fn to_json(&self) -> Value {
        let mut v = json!({
            "path": self.path.display().to_string(),
            "format": self.format.name(),
            "datatype": self.datatype.sigmf_name(),
            "sample_rate": self.sample_rate,
            "center_frequency": self.center_frequency,
            "samples": self.samples,
            "duration_s": self.duration_s(),
            "datetime": self.datetime.map(|t| t.to_rfc3339()),
            "non_finite": self.non_finite,
        });
        if let Some(d) = &self.description {
            v["description"] = json!(d);
        }
        if self.segments.len() > 1 {
            v["segments"] = Value::Array(
                self.segments
                    .iter()
                    .map(|s| {
                        json!({
                            "sample_start": s.sample_start,
                            "samples": s.samples,
                            "center_frequency": s.center_frequency,
                            "datetime": s.datetime.map(|t| t.to_rfc3339()),
                        })
                    })
                    .collect(),
            );
        }
        v
    }
}
