//! The physical broadcast channel (TS 36.211 section 6.6): scrambling over 4 frames, QPSK, layer mapping
//! and precoding for 1, 2 (SFBC) and 4 ports, mapping around the CRS; and the matching soft decoder.
//!
//! Power: with one port every PBCH RE has |y| = 1; with 2 or 4 ports the transmit-diversity precoder
//! (TS 36.211 6.3.4.3) scales by 1/sqrt(2), so each RE carries total power 1 over the ports.

use super::bch::{bch_encode, BchSoft, BCH_E_EXTENDED, BCH_E_NORMAL};
use super::crs::crs_offset;
use super::gold::gold_bits;
use super::grid::ResourceGrid;
pub use super::mib::{Mib, PhichDuration, PhichResource, MIB_BITS};
use super::numerology::{CyclicPrefix, Numerology};
use crate::Complex32;

/// PBCH bandwidth: the central 72 subcarriers (TS 36.211 6.6.4).
pub const PBCH_SUBCARRIERS: usize = 72;
/// OFDM symbols 0..3 of slot 1 of subframe 0 carry the PBCH.
pub const PBCH_SYMBOLS: usize = 4;
/// Frames over which one BCH block is spread (TS 36.211 6.6.1: 40 ms TTI).
pub const PBCH_FRAMES: usize = 4;

/// M_bit: the PBCH bits over 4 frames for this CP.
pub fn pbch_bits(cp: CyclicPrefix) -> usize {
    match cp {
        CyclicPrefix::Normal => BCH_E_NORMAL,
        CyclicPrefix::Extended => BCH_E_EXTENDED,
    }
}

/// PBCH QPSK symbols (per port) in one frame: 240 normal CP, 216 extended.
pub fn pbch_symbols_per_frame(cp: CyclicPrefix) -> usize {
    pbch_bits(cp) / 2 / PBCH_FRAMES
}

/// The PBCH resource elements of subframe 0 as (symbol within the subframe, subcarrier), in mapping
/// order (k first, then l). REs of CRS ports 0..3 are skipped whatever the cell's port count.
pub fn pbch_res(num: &Numerology, pci: u16) -> Vec<(usize, usize)> {
    let per_slot = num.cp.symbols_per_slot();
    let k0 = num.n_sc() / 2 - PBCH_SUBCARRIERS / 2;
    let mut out = Vec::with_capacity(pbch_symbols_per_frame(num.cp));
    for l in 0..PBCH_SYMBOLS {
        let crs_ports: &[u8] = match (l, num.cp) {
            (0, _) | (4, CyclicPrefix::Normal) | (3, CyclicPrefix::Extended) => &[0, 1],
            (1, _) => &[2, 3],
            _ => &[],
        };
        for k in k0..k0 + PBCH_SUBCARRIERS {
            let is_crs = crs_ports.iter().any(|&p| k % 6 == crs_offset(pci, p, l, 1));
            if !is_crs {
                out.push((per_slot + l, k));
            }
        }
    }
    out
}

/// QPSK of TS 36.211 7.1.2: (b0, b1) -> ((1 - 2 b0) + j (1 - 2 b1)) / sqrt(2).
fn qpsk(b0: u8, b1: u8) -> Complex32 {
    let a = std::f32::consts::FRAC_1_SQRT_2;
    Complex32::new(
        a * (1.0 - 2.0 * f32::from(b0)),
        a * (1.0 - 2.0 * f32::from(b1)),
    )
}

/// The transmit-diversity port pair of RE pair `j` (TS 36.211 6.3.4.3): ports 0/1 for 2 ports; for 4
/// ports 0/2 on even pairs and 1/3 on odd ones.
fn sfbc_pair(ports: u8, j: usize) -> (usize, usize) {
    if ports == 4 {
        if j.is_multiple_of(2) {
            (0, 2)
        } else {
            (1, 3)
        }
    } else {
        (0, 1)
    }
}

/// Layer mapping and precoding of `d` for `ports` (1, 2, 4): one output per port, same length as `d`.
pub fn precode(d: &[Complex32], ports: u8) -> Vec<Vec<Complex32>> {
    let zero = Complex32::new(0.0, 0.0);
    if ports < 2 {
        return vec![d.to_vec()];
    }
    let np = usize::from(ports);
    let mut y = vec![vec![zero; d.len()]; np];
    let s = std::f32::consts::FRAC_1_SQRT_2;
    for (j, pair) in d.chunks_exact(2).enumerate() {
        let (a, b) = (pair[0], pair[1]);
        let (pa, pb) = sfbc_pair(ports, j);
        y[pa][2 * j] = a * s;
        y[pa][2 * j + 1] = b * s;
        y[pb][2 * j] = -b.conj() * s;
        y[pb][2 * j + 1] = a.conj() * s;
    }
    y
}

/// Encodes and maps the PBCH of one cell; caches the 40 ms block, which changes only with SFN / 4.
#[derive(Debug, Clone)]
pub struct PbchEncoder {
    pci: u16,
    ports: u8,
    cp: CyclicPrefix,
    res: Vec<(usize, usize)>,
    scrambling: Vec<u8>,
    cache: Option<(Mib, Vec<Vec<Complex32>>)>,
}

impl PbchEncoder {
    /// For cell `pci` with `ports` (1, 2 or 4) on a carrier of `num`.
    pub fn new(num: &Numerology, pci: u16, ports: u8) -> Self {
        PbchEncoder {
            pci,
            ports,
            cp: num.cp,
            res: pbch_res(num, pci),
            scrambling: gold_bits(u32::from(pci), pbch_bits(num.cp)),
            cache: None,
        }
    }

    /// The PBCH REs in mapping order.
    pub fn res(&self) -> &[(usize, usize)] {
        &self.res
    }

    /// The precoded symbols of the frame with `mib.sfn` (its SFN mod 4 picks the segment), per port.
    pub fn frame_symbols(&mut self, mib: &Mib) -> Vec<&[Complex32]> {
        let block = Mib {
            sfn: mib.sfn & !3,
            ..*mib
        };
        if self.cache.as_ref().map(|(m, _)| *m) != Some(block) {
            let e = pbch_bits(self.cp);
            let bits = bch_encode(&block.to_bits(), self.ports, e);
            let d: Vec<Complex32> = bits
                .chunks_exact(2)
                .zip(self.scrambling.chunks_exact(2))
                .map(|(b, c)| qpsk(b[0] ^ c[0], b[1] ^ c[1]))
                .collect();
            self.cache = Some((block, precode(&d, self.ports)));
        }
        let n = pbch_symbols_per_frame(self.cp);
        let seg = usize::from(mib.sfn % 4);
        match &self.cache {
            Some((_, y)) => y.iter().map(|p| &p[seg * n..(seg + 1) * n]).collect(),
            None => Vec::new(),
        }
    }

    /// Writes the PBCH of frame `mib.sfn` into the subframe-0 grids (one per port).
    pub fn map(&mut self, mib: &Mib, grids: &mut [ResourceGrid]) {
        let res = self.res.clone();
        let y = self.frame_symbols(mib);
        for (g, sym) in grids.iter_mut().zip(y) {
            for (&(l, k), &v) in res.iter().zip(sym) {
                g.set(k, l, v);
            }
        }
    }

    /// The cell this encoder is for.
    pub fn pci(&self) -> u16 {
        self.pci
    }
}

/// A decoded PBCH: the MIB (full SFN), the port count from the CRC mask, and the 10 ms segment (SFN mod 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PbchDecoded {
    pub mib: Mib,
    pub ports: u8,
    pub segment: u8,
}

/// Soft PBCH decoder of one cell.
#[derive(Debug, Clone)]
pub struct PbchDecoder {
    cp: CyclicPrefix,
    res: Vec<(usize, usize)>,
    /// 1 - 2 c(i): the descrambling signs.
    signs: Vec<f32>,
}

impl PbchDecoder {
    /// For cell `pci` on a carrier of `num` (any bandwidth: the PBCH is in the central 72 subcarriers).
    pub fn new(num: &Numerology, pci: u16) -> Self {
        PbchDecoder {
            cp: num.cp,
            res: pbch_res(num, pci),
            signs: gold_bits(u32::from(pci), pbch_bits(num.cp))
                .iter()
                .map(|&c| 1.0 - 2.0 * f32::from(c))
                .collect(),
        }
    }

    /// The PBCH REs in mapping order.
    pub fn res(&self) -> &[(usize, usize)] {
        &self.res
    }

    /// The received PBCH REs of a subframe-0 grid, in mapping order.
    pub fn extract(&self, grid: &ResourceGrid) -> Vec<Complex32> {
        self.res.iter().map(|&(l, k)| grid.get(k, l)).collect()
    }

    /// Equalises and soft-demaps the PBCH for a port hypothesis. `y` are the received REs, `h[p]` the
    /// channel of port p on the same REs (at least `ports` of them), `noise_var` the noise power per
    /// RE. Returns one LLR per bit (positive = 0), scrambled.
    pub fn llr(
        &self,
        y: &[Complex32],
        h: &[Vec<Complex32>],
        ports: u8,
        noise_var: f32,
    ) -> Vec<f32> {
        let nv = noise_var.max(1e-12);
        let mut out = Vec::with_capacity(2 * y.len());
        if ports < 2 || h.len() < 2 {
            let Some(h0) = h.first() else {
                return vec![0.0; 2 * y.len()];
            };
            let g = 2.0 * std::f32::consts::SQRT_2 / nv;
            for (r, hh) in y.iter().zip(h0) {
                let z = hh.conj() * r * g;
                out.push(z.re);
                out.push(z.im);
            }
            return out;
        }
        let np = if ports == 4 && h.len() >= 4 { 4 } else { 2 };
        for (j, r) in y.chunks_exact(2).enumerate() {
            let (pa, pb) = sfbc_pair(np, j);
            let (a0, b0) = (h[pa][2 * j], h[pb][2 * j]);
            let (a1, b1) = (h[pa][2 * j + 1], h[pb][2 * j + 1]);
            // Alamouti combining (see `precode`): a conj(h) weighted sum that undoes the conjugation.
            let x0 = a0.conj() * r[0] + b1 * r[1].conj();
            let x1 = a1.conj() * r[1] - b0 * r[0].conj();
            let g = 2.0 / nv;
            out.extend([x0.re * g, x0.im * g, x1.re * g, x1.im * g]);
        }
        out
    }

    /// Decodes the MIB from one frame's PBCH: tries the port hypotheses 1, 2, 4 (as far as `h` has
    /// channels) and the 4 segment offsets; the first whose CRC passes with the mask of the same port
    /// count wins. None if nothing decodes (not an error: a weak or absent cell).
    pub fn decode(
        &self,
        y: &[Complex32],
        h: &[Vec<Complex32>],
        noise_var: f32,
    ) -> Option<PbchDecoded> {
        let e = pbch_bits(self.cp);
        let q = e / PBCH_FRAMES;
        for ports in [1u8, 2, 4] {
            if h.len() < usize::from(ports) {
                break;
            }
            let llr = self.llr(y, h, ports, noise_var);
            for seg in 0..PBCH_FRAMES {
                let d: Vec<f32> = llr
                    .iter()
                    .zip(&self.signs[seg * q..(seg + 1) * q])
                    .map(|(l, s)| l * s)
                    .collect();
                let mut soft = BchSoft::new(e);
                soft.add(&d, seg * q);
                // A CRC pass with another port count's mask, or with a reserved bandwidth, is a false
                // alarm of this hypothesis: keep searching.
                let Some(b) = soft.decode().filter(|b| b.ports == ports) else {
                    continue;
                };
                if let Some(mib) = Mib::from_bits(&b.payload, seg as u8) {
                    return Some(PbchDecoded {
                        mib,
                        ports,
                        segment: seg as u8,
                    });
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pbch_has_240_res_and_avoids_every_crs_port() {
        for pci in [0u16, 1, 2, 150, 301] {
            let num = Numerology::new(50, CyclicPrefix::Normal).expect("standard");
            let res = pbch_res(&num, pci);
            assert_eq!(res.len(), 240);
            for &(l, k) in &res {
                assert!((7..11).contains(&l));
                assert!((264..336).contains(&k));
                if l == 7 || l == 8 {
                    assert_ne!(k % 3, usize::from(pci) % 3, "pci {pci} l {l} k {k}");
                }
            }
            let ext = Numerology::new(6, CyclicPrefix::Extended).expect("standard");
            assert_eq!(pbch_res(&ext, pci).len(), 216);
        }
    }

    /// The whole PBCH chain (BCH coding, scrambling, QPSK, precoding, mapping, and back) for every MIB
    /// field value, every port count and all four segments, at 0 dB per-RE SNR on a known channel.
    #[test]
    fn mib_round_trip_all_values_and_ports_with_noise() {
        use rand::{Rng, SeedableRng};
        use rand_distr::StandardNormal;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let num = Numerology::new(6, CyclicPrefix::Normal).expect("standard");
        let noise_var = 1.0f32;
        let sd = (noise_var / 2.0).sqrt();
        let dec = PbchDecoder::new(&num, 301);
        let mut decoded = 0;
        let mut tried = 0;
        for ports in [1u8, 2, 4] {
            let mut enc = PbchEncoder::new(&num, 301, ports);
            for n_rb in super::super::mib::MIB_N_RB {
                for dur in [PhichDuration::Normal, PhichDuration::Extended] {
                    for r in 0..4 {
                        // SFN sweeps all 8 MSB values over the loop nest and all 2-bit segments.
                        let sfn = ((tried * 37) % 1024) as u16;
                        let mib = Mib {
                            n_rb,
                            phich_duration: dur,
                            phich_resource: PhichResource::from_index(r),
                            sfn,
                        };
                        let y = enc.frame_symbols(&mib);
                        let rx: Vec<Complex32> = (0..y[0].len())
                            .map(|i| {
                                let s: Complex32 = y.iter().map(|p| p[i]).sum();
                                let n = Complex32::new(
                                    sd * rng.sample::<f32, _>(StandardNormal),
                                    sd * rng.sample::<f32, _>(StandardNormal),
                                );
                                s + n
                            })
                            .collect();
                        let h: Vec<Vec<Complex32>> = (0..ports)
                            .map(|_| vec![Complex32::new(1.0, 0.0); rx.len()])
                            .collect();
                        tried += 1;
                        if let Some(d) = dec.decode(&rx, &h, noise_var) {
                            assert_eq!(d.mib, mib);
                            assert_eq!(d.ports, ports);
                            decoded += 1;
                        }
                    }
                }
            }
        }
        // One frame at 0 dB per RE is about 3 dB Eb/N0 after the 1/12 code: nearly always decodable.
        assert!(
            decoded as f32 >= 0.97 * tried as f32,
            "{decoded} of {tried}"
        );
    }

    #[test]
    fn encode_map_extract_decode_for_all_ports_and_both_cps() {
        for cp in [CyclicPrefix::Normal, CyclicPrefix::Extended] {
            encode_map_extract_decode(&Numerology::new(25, cp).expect("standard"));
        }
    }

    fn encode_map_extract_decode(num: &Numerology) {
        let num = num.clone();
        for ports in [1u8, 2, 4] {
            for sfn in [0u16, 5, 514, 1023] {
                let mib = Mib {
                    n_rb: 25,
                    phich_duration: PhichDuration::Extended,
                    phich_resource: PhichResource::Half,
                    sfn,
                };
                let mut enc = PbchEncoder::new(&num, 123, ports);
                let mut grids = vec![ResourceGrid::new(&num); usize::from(ports)];
                enc.map(&mib, &mut grids);
                // Channel: port p arrives with gain w_p; the receiver knows the gains.
                let w: Vec<Complex32> = (0..ports)
                    .map(|p| Complex32::from_polar(1.0 - 0.2 * f32::from(p), 1.1 * f32::from(p)))
                    .collect();
                let mut rx = ResourceGrid::new(&num);
                for (g, &wp) in grids.iter().zip(&w) {
                    for l in 0..rx.n_sym() {
                        for k in 0..rx.n_sc() {
                            rx.add(k, l, g.get(k, l) * wp);
                        }
                    }
                }
                let dec = PbchDecoder::new(&num, 123);
                let y = dec.extract(&rx);
                let h: Vec<Vec<Complex32>> = w.iter().map(|&wp| vec![wp; y.len()]).collect();
                let got = dec.decode(&y, &h, 0.1).expect("decodes");
                assert_eq!(got.mib, mib, "ports {ports} sfn {sfn}");
                assert_eq!(got.ports, ports);
                assert_eq!(got.segment, (sfn % 4) as u8);
            }
        }
    }
}
