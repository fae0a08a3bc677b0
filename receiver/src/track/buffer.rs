//! A sliding window over a sample stream: chunks are appended with their first index, slices are taken
//! by absolute sample index, and samples no tracker needs any more are dropped (constant memory).

use crate::iq::SampleChunk;
use crate::Complex32;

/// Samples `[start, start + data.len())` of the stream, contiguous.
#[derive(Debug, Default, Clone)]
pub struct SampleWindow {
    start: u64,
    data: Vec<Complex32>,
    /// Samples reported missing so far (gaps in the stream are filled with zeros to keep indices).
    pub gap_samples: u64,
}

impl SampleWindow {
    pub fn new() -> Self {
        Self::default()
    }

    /// Index of the first sample held.
    pub fn start(&self) -> u64 {
        self.start
    }

    /// Index one past the last sample held.
    pub fn end(&self) -> u64 {
        self.start + self.data.len() as u64
    }

    /// Appends a chunk. A gap (flagged, or seen in the indices) is filled with zeros, so that sample
    /// indices stay on the capture's clock; the count is kept in `gap_samples`.
    pub fn push(&mut self, chunk: &SampleChunk) {
        if self.data.is_empty() && self.gap_samples == 0 && self.start == 0 {
            self.start = chunk.first_sample;
        }
        let end = self.end();
        if chunk.first_sample > end {
            let gap = chunk.first_sample - end;
            self.gap_samples += gap;
            self.data.resize(
                self.data.len() + usize::try_from(gap).unwrap_or(0),
                Complex32::default(),
            );
        }
        let skip =
            usize::try_from(self.end().saturating_sub(chunk.first_sample)).unwrap_or(usize::MAX);
        if skip < chunk.samples.len() {
            self.data.extend_from_slice(&chunk.samples[skip..]);
        }
    }

    /// Samples `[a, b)` if held.
    pub fn slice(&self, a: u64, b: u64) -> Option<&[Complex32]> {
        if a < self.start || b > self.end() || b < a {
            return None;
        }
        let i = usize::try_from(a - self.start).ok()?;
        let j = usize::try_from(b - self.start).ok()?;
        Some(&self.data[i..j])
    }

    /// Drops every sample before index `idx`.
    pub fn discard_before(&mut self, idx: u64) {
        if idx <= self.start {
            return;
        }
        let n = usize::try_from(idx - self.start)
            .unwrap_or(usize::MAX)
            .min(self.data.len());
        self.data.drain(..n);
        self.start += n as u64;
    }
}
