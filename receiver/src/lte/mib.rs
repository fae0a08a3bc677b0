//! The master information block (TS 36.331 MasterInformationBlock): bandwidth, PHICH configuration and
//! SFN, packed into the 24 BCH payload bits as unaligned PER lays them out.

use serde::{Deserialize, Serialize};

/// Length of the BCH transport block (TS 36.212 5.3.1: A = 24).
pub const MIB_BITS: usize = 24;
/// dl-Bandwidth enumeration n6..n100 (TS 36.331), index = field value.
pub const MIB_N_RB: [u16; 6] = [6, 15, 25, 50, 75, 100];

/// PHICH duration (TS 36.331 PHICH-Config phich-Duration).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PhichDuration {
    #[default]
    Normal,
    Extended,
}

/// PHICH resource N_g (TS 36.331 PHICH-Config phich-Resource).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PhichResource {
    OneSixth,
    Half,
    #[default]
    One,
    Two,
}

impl PhichResource {
    /// The field value (0..=3).
    pub fn index(self) -> u8 {
        match self {
            PhichResource::OneSixth => 0,
            PhichResource::Half => 1,
            PhichResource::One => 2,
            PhichResource::Two => 3,
        }
    }
    /// From the field value (only its two low bits count).
    pub fn from_index(i: u8) -> Self {
        match i & 3 {
            0 => PhichResource::OneSixth,
            1 => PhichResource::Half,
            2 => PhichResource::One,
            _ => PhichResource::Two,
        }
    }
}

/// The master information block. `sfn` is the full 10-bit system frame number: the MIB carries its 8
/// MSBs, the PBCH segment its 2 LSBs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Mib {
    pub n_rb: u16,
    pub phich_duration: PhichDuration,
    pub phich_resource: PhichResource,
    pub sfn: u16,
}

impl Mib {
    /// The 24 payload bits, first transmitted first: dl-Bandwidth (3), phich-Duration (1),
    /// phich-Resource (2), systemFrameNumber 8 MSBs (8), spare (10, zero). An `n_rb` that is not a
    /// standard bandwidth is coded as the nearest larger one (callers validate first).
    pub fn to_bits(&self) -> [u8; MIB_BITS] {
        let bw = MIB_N_RB
            .iter()
            .position(|&n| n >= self.n_rb)
            .unwrap_or(MIB_N_RB.len() - 1) as u32;
        let dur = u32::from(self.phich_duration == PhichDuration::Extended);
        let res = u32::from(self.phich_resource.index());
        let sfn8 = u32::from((self.sfn >> 2) & 0xFF);
        let word = (bw << 21) | (dur << 20) | (res << 18) | (sfn8 << 10);
        let mut b = [0u8; MIB_BITS];
        for (i, v) in b.iter_mut().enumerate() {
            *v = ((word >> (MIB_BITS - 1 - i)) & 1) as u8;
        }
        b
    }

    /// Parses 24 payload bits; `sfn_lsb` (0..=3) is the PBCH segment the block was decoded from.
    /// Returns None for the reserved dl-Bandwidth values 6 and 7 (a corrupted or non-LTE block).
    pub fn from_bits(bits: &[u8; MIB_BITS], sfn_lsb: u8) -> Option<Mib> {
        let word = bits
            .iter()
            .fold(0u32, |acc, &b| (acc << 1) | u32::from(b & 1));
        let bw = (word >> 21) as usize;
        let n_rb = *MIB_N_RB.get(bw)?;
        Some(Mib {
            n_rb,
            phich_duration: if (word >> 20) & 1 == 1 {
                PhichDuration::Extended
            } else {
                PhichDuration::Normal
            },
            phich_resource: PhichResource::from_index(((word >> 18) & 3) as u8),
            sfn: (((word >> 10) & 0xFF) as u16) << 2 | u16::from(sfn_lsb & 3),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_payload_of_the_srsran_test_capture() {
        // srsRAN pbch_file_test: 50 PRB, PHICH normal, Ng = 1, SFN/4 = 7.
        let want = "011010000001110000000000";
        let bits: [u8; 24] = std::array::from_fn(|i| want.as_bytes()[i] - b'0');
        let m = Mib::from_bits(&bits, 0).expect("valid");
        assert_eq!(m.n_rb, 50);
        assert_eq!(m.phich_duration, PhichDuration::Normal);
        assert_eq!(m.phich_resource, PhichResource::One);
        assert_eq!(m.sfn, 28);
        assert_eq!(m.to_bits(), bits);
    }

    #[test]
    fn every_field_value_round_trips() {
        for n_rb in MIB_N_RB {
            for phich_duration in [PhichDuration::Normal, PhichDuration::Extended] {
                for r in 0..4 {
                    for sfn in 0..1024u16 {
                        let m = Mib {
                            n_rb,
                            phich_duration,
                            phich_resource: PhichResource::from_index(r),
                            sfn,
                        };
                        let b = m.to_bits();
                        // The 10 spare bits are zero.
                        assert!(b[14..].iter().all(|&x| x == 0));
                        assert_eq!(Mib::from_bits(&b, (sfn % 4) as u8), Some(m));
                    }
                }
            }
        }
    }

    #[test]
    fn reserved_bandwidth_is_rejected() {
        let mut bits = [0u8; 24];
        bits[0] = 1;
        bits[1] = 1;
        assert!(Mib::from_bits(&bits, 0).is_none());
    }
}
