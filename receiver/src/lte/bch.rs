//! The BCH transport channel (TS 36.212 5.3.1): CRC-16 masked by the port count, tail-biting
//! convolutional coding and rate matching to E bits; and the soft decoder that returns payload and ports.

use super::convcode;
use super::crc16::{crc16, port_mask, ports_from_mask};
use super::mib::MIB_BITS;
use super::ratematch::{derate_match_into, rate_match};

/// Code block length: payload + CRC (K = 40).
pub const BCH_K: usize = MIB_BITS + 16;
/// Rate-matched length E over the 4 PBCH frames, normal CP (TS 36.211 6.6.1, M_bit = 1920).
pub const BCH_E_NORMAL: usize = 1920;
/// Rate-matched length E, extended CP (M_bit = 1728).
pub const BCH_E_EXTENDED: usize = 1728;

/// Encodes the 24 payload bits for `ports` (1, 2 or 4; any other count is coded as 1) into `e` bits.
pub fn bch_encode(payload: &[u8; MIB_BITS], ports: u8, e: usize) -> Vec<u8> {
    let mask = port_mask(ports).unwrap_or(0);
    let p = crc16(payload) ^ mask;
    let mut c = payload.to_vec();
    c.extend((0..16).map(|i| ((p >> (15 - i)) & 1) as u8));
    rate_match(&convcode::encode(&c), e)
}

/// A decoded BCH block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BchBlock {
    pub payload: [u8; MIB_BITS],
    pub ports: u8,
}

/// An accumulator of soft code bits: received segments are added into it, then decoded.
#[derive(Debug, Clone)]
pub struct BchSoft {
    acc: [Vec<f32>; 3],
    e: usize,
}

impl BchSoft {
    /// Empty accumulator for a rate-matched length `e`.
    pub fn new(e: usize) -> Self {
        BchSoft {
            acc: std::array::from_fn(|_| vec![0.0; BCH_K]),
            e,
        }
    }

    /// Adds LLRs (positive = bit 0) of the rate-matched bits `first .. first + llr.len()`.
    pub fn add(&mut self, llr: &[f32], first: usize) {
        derate_match_into(llr, first, self.e, &mut self.acc);
    }

    /// Viterbi-decodes and checks the CRC against the three port masks. None if no mask fits.
    pub fn decode(&self) -> Option<BchBlock> {
        let (bits, _) = convcode::decode_tail_biting(&self.acc);
        let mut payload = [0u8; MIB_BITS];
        payload.copy_from_slice(&bits[..MIB_BITS]);
        let rx = bits[MIB_BITS..]
            .iter()
            .fold(0u16, |a, &b| (a << 1) | u16::from(b));
        let ports = ports_from_mask(crc16(&payload), rx)?;
        Some(BchBlock { payload, ports })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    #[test]
    fn encode_decode_round_trip_all_ports_with_noise() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        for trial in 0..60 {
            let payload: [u8; MIB_BITS] = std::array::from_fn(|_| rng.gen_range(0..2));
            let ports = [1u8, 2, 4][trial % 3];
            let e = if trial.is_multiple_of(2) {
                BCH_E_NORMAL
            } else {
                BCH_E_EXTENDED
            };
            let bits = bch_encode(&payload, ports, e);
            // One 10 ms segment (a quarter) at 0 dB per bit: 4x repetition plus the code recovers it.
            let q = e / 4;
            let seg = (trial / 3) % 4;
            let llr: Vec<f32> = bits[seg * q..(seg + 1) * q]
                .iter()
                .map(|&b| {
                    let n: f32 = rng.sample(StandardNormal);
                    (1.0 - 2.0 * f32::from(b)) + n
                })
                .collect();
            let mut soft = BchSoft::new(e);
            soft.add(&llr, seg * q);
            let got = soft.decode().expect("crc passes");
            assert_eq!(got.payload, payload, "trial {trial}");
            assert_eq!(got.ports, ports, "trial {trial}");
        }
    }

    #[test]
    fn pure_noise_rarely_passes_the_crc() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
        let mut passes = 0;
        for _ in 0..200 {
            let llr: Vec<f32> = (0..480).map(|_| rng.sample(StandardNormal)).collect();
            let mut soft = BchSoft::new(BCH_E_NORMAL);
            soft.add(&llr, 0);
            passes += usize::from(soft.decode().is_some());
        }
        // Three masks: false-alarm probability about 3 / 65536 per try.
        assert!(passes <= 1, "{passes} false CRC passes in 200");
    }
}
