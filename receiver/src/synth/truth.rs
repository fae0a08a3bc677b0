//! The `NAME.truth.json` of a capture: the same fields as the shared srsRAN vectors' truth files, plus
//! per-cell extras (CFO, Doppler, taps) that only a synthetic capture knows.

use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The SNR definition string of the shared vectors (../shared/vectors/README.md).
pub const SNR_DEFINITION: &str = "per resource element of the strongest cell: mean |X_k|^2 over its occupied subcarriers / noise power per subcarrier";
/// The frame-start note string of the shared vectors.
pub const FRAME_START_NOTE: &str = "index of the first sample of a subframe 0 (of the frame whose SFN is given), may be fractional for delayed cells";

/// Truth of one capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    pub name: String,
    pub sample_rate: f64,
    /// N_RB of the widest cell.
    pub n_rb: u16,
    pub samples: u64,
    pub duration_ms: f64,
    /// Frequency offset of the strongest cell, Hz (per-cell values in `cells[].cfo_hz`).
    pub cfo_hz: f64,
    /// Per-RE SNR of the strongest cell, dB; null for a clean capture.
    pub snr_re_db: Option<f64>,
    pub snr_definition: String,
    pub frame_start_note: String,
    pub cells: Vec<TruthCell>,
}

/// Truth of one cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthCell {
    pub pci: u16,
    pub n_id_1: u16,
    pub n_id_2: u16,
    pub ports: u8,
    pub n_rb: u16,
    pub rel_power_db: f64,
    /// Bulk delay at the capture's start, samples.
    pub delay_samples: f64,
    /// Index of the first sample of the earliest subframe 0 at index >= 0 (fractional when delayed).
    pub frame_start_sample: f64,
    /// SFN of that frame.
    pub sfn_at_frame_start: u16,
    /// This cell's carrier offset, Hz (synthetic captures only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cfo_hz: Option<f64>,
    /// This cell's Doppler, Hz (synthetic captures only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub doppler_hz: Option<f64>,
    /// Multipath taps relative to the bulk path (synthetic captures only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub taps: Vec<TruthTap>,
}

/// A multipath tap in the truth file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthTap {
    pub delay_ns: f64,
    pub gain_db: f64,
    pub phase_deg: f64,
}

impl Truth {
    /// Reads and parses a truth file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::format(path, format!("truth JSON: {e}")))
    }

    /// Writes the truth file (pretty JSON).
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::format(path, format!("truth JSON: {e}")))?;
        std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
    }
}

/// The first subframe 0 at capture index >= 0 of a cell whose frame `sfn0` starts (transmitted) at
/// capture index `-start_offset`, received with delay `delay_at(t)` samples for transmit time t (s):
/// returns (frame_start_sample, sfn).
pub fn first_frame_start(
    frame_len: f64,
    start_offset: f64,
    sfn0: u16,
    sample_rate: f64,
    delay_at: &mut dyn FnMut(f64) -> f64,
) -> (f64, u16) {
    let mut k = ((start_offset - delay_at(-start_offset / sample_rate)) / frame_len).ceil() as i64;
    let mut start = |k: i64| {
        let tx = k as f64 * frame_len - start_offset;
        tx + delay_at(tx / sample_rate)
    };
    while start(k) < 0.0 {
        k += 1;
    }
    while start(k - 1) >= 0.0 {
        k -= 1;
    }
    let sfn = (i64::from(sfn0) + k).rem_euclid(1024);
    // rem_euclid(1024) keeps it in 0..1024, which fits u16.
    (start(k), sfn as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_start_of_an_offset_capture_matches_the_shared_vector_convention() {
        // srsran_pci0_n6_snr0: 1.92 Msps, cut 3000 samples into frame 0 -> first frame start 16200, SFN 1.
        let (s, sfn) = first_frame_start(19200.0, 3000.0, 0, 1.92e6, &mut |_| 0.0);
        assert_eq!((s, sfn), (16200.0, 1));
        // A delayed cell with no offset: its frame 0 arrives at the delay.
        let (s, sfn) = first_frame_start(76800.0, 0.0, 5, 7.68e6, &mut |_| 555.25);
        assert_eq!((s, sfn), (555.25, 5));
        // A delay longer than a frame: the previous frame (SFN wraps) lands at >= 0.
        let (s, sfn) = first_frame_start(19200.0, 0.0, 0, 1.92e6, &mut |_| 20000.0);
        assert_eq!((s, sfn), (800.0, 1023));
    }
}
