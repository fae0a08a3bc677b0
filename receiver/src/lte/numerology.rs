//! LTE numerology (TS 36.211 section 6.2 and 6.12): bandwidths, FFT sizes, sample rates, CP lengths and
//! where each OFDM symbol starts inside a subframe.

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// Subcarrier spacing, Hz (TS 36.211 table 6.12-1, delta_f = 15 kHz).
pub const SUBCARRIER_SPACING_HZ: f64 = 15_000.0;
/// Subcarriers per resource block (TS 36.211 table 6.2.3-1).
pub const SUBCARRIERS_PER_RB: usize = 12;
/// Subframes per radio frame.
pub const SUBFRAMES_PER_FRAME: usize = 10;
/// The transmission bandwidths LTE defines (TS 36.101 table 5.6-1), in resource blocks.
pub const STANDARD_N_RB: [u16; 6] = [6, 15, 25, 50, 75, 100];

/// Cyclic prefix type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "lowercase")]
pub enum CyclicPrefix {
    Normal,
    Extended,
}

impl CyclicPrefix {
    /// OFDM symbols per slot (7 normal, 6 extended).
    pub fn symbols_per_slot(self) -> usize {
        match self {
            CyclicPrefix::Normal => 7,
            CyclicPrefix::Extended => 6,
        }
    }
    /// OFDM symbols per subframe.
    pub fn symbols_per_subframe(self) -> usize {
        2 * self.symbols_per_slot()
    }
}

/// The numerology of one LTE carrier at its standard sample rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Numerology {
    /// Downlink resource blocks, N_RB^DL.
    pub n_rb: u16,
    /// Cyclic prefix type.
    pub cp: CyclicPrefix,
    /// FFT size N (128 .. 2048).
    pub fft_size: usize,
}

impl Numerology {
    /// The numerology of a standard bandwidth. `n_rb` must be one of 6, 15, 25, 50, 75, 100.
    pub fn new(n_rb: u16, cp: CyclicPrefix) -> Result<Self> {
        let fft_size = match n_rb {
            6 => 128,
            15 => 256,
            25 => 512,
            50 => 1024,
            75 => 1536,
            100 => 2048,
            _ => {
                return Err(Error::invalid(
                    "n_rb",
                    format!(
                        "{n_rb} is not a standard LTE bandwidth (6, 15, 25, 50, 75 or 100 PRB)"
                    ),
                ))
            }
        };
        Ok(Numerology { n_rb, cp, fft_size })
    }

    /// The smallest standard numerology (6 PRB, 128-point FFT, 1.92 Msps) with this CP: what the
    /// synchronisation signals and the PBCH need, whatever the cell's bandwidth.
    pub fn central_6rb(cp: CyclicPrefix) -> Self {
        Numerology {
            n_rb: 6,
            cp,
            fft_size: 128,
        }
    }

    /// Standard sample rate, Hz (fft_size * 15 kHz).
    pub fn sample_rate_hz(&self) -> f64 {
        self.fft_size as f64 * SUBCARRIER_SPACING_HZ
    }

    /// Number of occupied subcarriers, N_RB * 12.
    pub fn n_sc(&self) -> usize {
        usize::from(self.n_rb) * SUBCARRIERS_PER_RB
    }

    /// OFDM symbols per subframe.
    pub fn symbols_per_subframe(&self) -> usize {
        self.cp.symbols_per_subframe()
    }

    /// Samples per subframe (1 ms).
    pub fn samples_per_subframe(&self) -> usize {
        self.fft_size * 15
    }

    /// Samples per radio frame (10 ms).
    pub fn samples_per_frame(&self) -> usize {
        self.samples_per_subframe() * SUBFRAMES_PER_FRAME
    }

    /// Cyclic prefix length in samples of symbol `l` within a slot (TS 36.211 table 6.12-1:
    /// 160/144 Ts normal, 512 Ts extended, at Ts = 1/30.72 MHz; scaled by fft_size / 2048).
    pub fn cp_len(&self, l_in_slot: usize) -> usize {
        let scale = self.fft_size;
        match self.cp {
            CyclicPrefix::Normal => {
                if l_in_slot == 0 {
                    160 * scale / 2048
                } else {
                    144 * scale / 2048
                }
            }
            CyclicPrefix::Extended => 512 * scale / 2048,
        }
    }

    /// Offset in samples of the first CP sample of symbol `l` (0-based within the subframe) from the
    /// start of the subframe.
    pub fn symbol_start(&self, l_in_subframe: usize) -> usize {
        let per_slot = self.cp.symbols_per_slot();
        let slot = l_in_subframe / per_slot;
        let l = l_in_subframe % per_slot;
        let mut off = slot * self.samples_per_subframe() / 2;
        for i in 0..l {
            off += self.cp_len(i) + self.fft_size;
        }
        off
    }

    /// Offset of the first useful (post-CP) sample of symbol `l` within the subframe.
    pub fn symbol_body_start(&self, l_in_subframe: usize) -> usize {
        let per_slot = self.cp.symbols_per_slot();
        self.symbol_start(l_in_subframe) + self.cp_len(l_in_subframe % per_slot)
    }

    /// The FFT bin of subcarrier `k` (0 = lowest occupied subcarrier, TS 36.211 section 6.12: the DC
    /// subcarrier is not used; the lower half maps to negative frequencies).
    pub fn bin_of_subcarrier(&self, k: usize) -> usize {
        let half = self.n_sc() / 2;
        if k < half {
            self.fft_size - half + k
        } else {
            k - half + 1
        }
    }

    /// Frequency offset from the carrier, in subcarrier spacings, of subcarrier `k` (never 0).
    pub fn subcarrier_freq_index(&self, k: usize) -> i64 {
        let half = (self.n_sc() / 2) as i64;
        let k = k as i64;
        if k < half {
            k - half
        } else {
            k - half + 1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subframe_is_one_millisecond_for_every_bandwidth_and_cp() {
        for n_rb in STANDARD_N_RB {
            for cp in [CyclicPrefix::Normal, CyclicPrefix::Extended] {
                let n = Numerology::new(n_rb, cp).expect("standard");
                let per_slot = cp.symbols_per_slot();
                let slot: usize = (0..per_slot).map(|l| n.cp_len(l) + n.fft_size).sum();
                assert_eq!(2 * slot, n.samples_per_subframe(), "n_rb {n_rb} {cp:?}");
                assert_eq!(n.samples_per_subframe() as f64, n.sample_rate_hz() * 1e-3);
            }
        }
    }

    #[test]
    fn symbol_starts_at_1p92_msps() {
        let n = Numerology::new(6, CyclicPrefix::Normal).expect("standard");
        assert_eq!(n.symbol_start(0), 0);
        assert_eq!(n.symbol_start(1), 138);
        assert_eq!(n.symbol_start(6), 138 + 5 * 137);
        assert_eq!(n.symbol_start(7), 960);
        assert_eq!(n.symbol_body_start(7), 970);
    }

    #[test]
    fn dc_is_skipped() {
        let n = Numerology::new(6, CyclicPrefix::Normal).expect("standard");
        assert_eq!(n.bin_of_subcarrier(35), 127);
        assert_eq!(n.bin_of_subcarrier(36), 1);
        assert_eq!(n.bin_of_subcarrier(0), 128 - 36);
        assert_eq!(n.subcarrier_freq_index(35), -1);
        assert_eq!(n.subcarrier_freq_index(36), 1);
    }

    #[test]
    fn rejects_non_standard_bandwidth() {
        assert!(Numerology::new(7, CyclicPrefix::Normal).is_err());
    }
}
