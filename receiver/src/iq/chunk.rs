//! A chunk of complex baseband samples with its place in the stream: first sample index, time, and any
//! gap before it. A gap is flagged here, never silently closed.

use crate::time::Timestamp;
use crate::Complex32;

/// Samples known to be missing just before a chunk (dropped by a live source, or an overflow reported by
/// the radio). The chunk's `first_sample` already counts them, so indices stay on the capture's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gap {
    /// How many samples are missing.
    pub samples: u64,
}

/// A run of consecutive samples.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleChunk {
    /// Index of `samples[0]` in the capture (or stream) from its start.
    pub first_sample: u64,
    /// Time of `samples[0]`: capture datetime + first_sample / fs.
    pub time: Timestamp,
    /// Samples missing between the previous chunk and this one, if any.
    pub gap_before: Option<Gap>,
    /// Samples in this chunk that were NaN or infinite in the source; they are delivered as zero.
    pub non_finite: u64,
    /// The samples, normalised to full scale 1.0 for integer formats.
    pub samples: Vec<Complex32>,
}

impl SampleChunk {
    /// Index one past the last sample of this chunk.
    pub fn end_sample(&self) -> u64 {
        self.first_sample + self.samples.len() as u64
    }
}
