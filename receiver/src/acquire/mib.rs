//! MIB decoding at acquisition: the PBCH of every frame in the capture, decoded alone first and then
//! soft-combined over the frames of one 40 ms BCH period for each port and SFN-mod-4 hypothesis.

use super::demod::demod_subframe_at;
use crate::lte::bch::BchSoft;
use crate::lte::chest::estimate_at;
use crate::lte::crs::CrsTable;
use crate::lte::gold::gold_bits;
use crate::lte::numerology::{CyclicPrefix, Numerology};
use crate::lte::ofdm::OfdmDemodulator;
use crate::lte::pbch::{pbch_bits, PbchDecoder};
use crate::lte::Mib;
use crate::Complex32;

/// CRS pilots averaged on each side for the PBCH channel estimate: the central 6 RB span 1.08 MHz, over
/// which an urban channel (delay spread ~1 us, coherence ~300 kHz+) changes little across 3 pilots.
const PBCH_CHEST_HALF_WINDOW: usize = 1;
/// BCH transmission time interval in frames (TS 36.212 5.3.1: the MIB repeats over 40 ms).
const BCH_PERIOD_FRAMES: usize = 4;

/// A decoded MIB with what it tells about the capture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MibResult {
    pub mib: Mib,
    pub ports: u8,
    /// SFN of the frame that starts at the frame_start given to `decode_mib`.
    pub sfn_first: u16,
    /// Frames combined for the successful decode.
    pub frames_used: usize,
}

struct FrameObs {
    /// Frame index from the first frame start.
    index: usize,
    y: Vec<Complex32>,
    h: Vec<Vec<Complex32>>,
    noise_var: f32,
}

/// Decodes the MIB of cell `pci` in `y` (1.92 Msps, carrier offset removed) whose first subframe 0 at
/// index >= 0 starts at `frame_start` (fractional samples). None if no CRC passes.
pub fn decode_mib(
    y: &[Complex32],
    pci: u16,
    cp: CyclicPrefix,
    frame_start: f64,
) -> Option<MibResult> {
    let num = Numerology::central_6rb(cp);
    let crs = CrsTable::new(pci, &num);
    let mut demod = OfdmDemodulator::new(&num);
    let dec = PbchDecoder::new(&num, pci);
    let frame_len = num.samples_per_frame() as f64;
    let mut frames = Vec::new();
    let mut index = 0usize;
    loop {
        let start = frame_start + index as f64 * frame_len;
        if start + (num.samples_per_subframe() as f64) > y.len() as f64 {
            break;
        }
        if let Some(grid) = demod_subframe_at(&mut demod, &num, y, start) {
            let rx = dec.extract(&grid);
            let h: Vec<Vec<Complex32>> = (0..4u8)
                .map(|p| estimate_at(&grid, &num, &crs, 0, p, dec.res(), PBCH_CHEST_HALF_WINDOW))
                .collect();
            let noise_var = crs_noise_var(&grid, &num, &crs);
            frames.push(FrameObs {
                index,
                y: rx,
                h,
                noise_var,
            });
        }
        index += 1;
    }
    // One frame alone first: most captures decode that way, with no SFN hypothesis to make.
    for f in &frames {
        if let Some(d) = dec.decode(&f.y, &f.h, f.noise_var) {
            let sfn_here = d.mib.sfn;
            return Some(MibResult {
                mib: d.mib,
                ports: d.ports,
                sfn_first: ((i32::from(sfn_here) - f.index as i32).rem_euclid(1024)) as u16,
                frames_used: 1,
            });
        }
    }
    if frames.len() < 2 {
        return None;
    }
    // Soft combining within a 40 ms period: frame i has segment (s0 + i) mod 4 for the unknown s0.
    let e = pbch_bits(cp);
    let q = e / BCH_PERIOD_FRAMES;
    let signs: Vec<f32> = gold_bits(u32::from(pci), e)
        .iter()
        .map(|&c| 1.0 - 2.0 * f32::from(c))
        .collect();
    for ports in [1u8, 2, 4] {
        let llrs: Vec<Vec<f32>> = frames
            .iter()
            .map(|f| dec.llr(&f.y, &f.h, ports, f.noise_var))
            .collect();
        for s0 in 0..BCH_PERIOD_FRAMES {
            // Group frames by their 40 ms period under this hypothesis.
            let mut periods: Vec<(usize, BchSoft, usize)> = Vec::new();
            for (f, llr) in frames.iter().zip(&llrs) {
                let pos = s0 + f.index;
                let period = pos / BCH_PERIOD_FRAMES;
                let seg = pos % BCH_PERIOD_FRAMES;
                let d: Vec<f32> = llr
                    .iter()
                    .zip(&signs[seg * q..(seg + 1) * q])
                    .map(|(l, s)| l * s)
                    .collect();
                match periods.iter_mut().find(|p| p.0 == period) {
                    Some(p) => {
                        p.1.add(&d, seg * q);
                        p.2 += 1;
                    }
                    None => {
                        let mut soft = BchSoft::new(e);
                        soft.add(&d, seg * q);
                        periods.push((period, soft, 1));
                    }
                }
            }
            for (period, soft, used) in &periods {
                if *used < 2 {
                    continue;
                }
                let Some(b) = soft.decode() else { continue };
                if b.ports != ports {
                    continue;
                }
                // The frame at position period*4 has SFN mod 4 = 0.
                let Some(mib) = Mib::from_bits(&b.payload, 0) else {
                    continue;
                };
                let first_pos = period * BCH_PERIOD_FRAMES;
                // Frame index 0 sits at position s0: SFN(index 0) = SFN(first_pos) - (first_pos - s0).
                let sfn0 = (i64::from(mib.sfn) - (first_pos as i64 - s0 as i64)).rem_euclid(1024);
                return Some(MibResult {
                    mib,
                    ports,
                    sfn_first: sfn0 as u16,
                    frames_used: *used,
                });
            }
        }
    }
    None
}

/// Noise power per RE from the port-0 CRS of subframe 0: the spread of adjacent least-squares
/// estimates (a flat channel over 6 subcarriers leaves only noise in their difference).
fn crs_noise_var(grid: &crate::lte::ResourceGrid, num: &Numerology, crs: &CrsTable) -> f32 {
    let mut acc = 0.0f32;
    let mut n = 0usize;
    for l in 0..num.symbols_per_subframe() {
        let Some(c) = crs.in_subframe(0, 0, l) else {
            continue;
        };
        let ls: Vec<Complex32> = c.iter().map(|(k, v)| grid.get(k, l) * v.conj()).collect();
        for w in ls.windows(2) {
            acc += (w[1] - w[0]).norm_sqr();
            n += 1;
        }
    }
    // The difference of two independent noisy estimates has twice the noise variance.
    (acc / (2.0 * n.max(1) as f32)).max(1e-9)
}
