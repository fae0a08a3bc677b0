//! Per-cell signal quality from the CRS of antenna port 0 in the central 6 RB: RSRP, RSSI, RSRQ
//! (TS 36.214 5.1.1-5.1.3) and a per-RE SINR, in the capture's own units (dBFS).
//!
//! Units: a resource element's power is that of its subcarrier's tone in the time domain at the
//! capture's rate, relative to a full-scale complex sample (|x| = 1 is 0 dBFS). The channeliser keeps
//! amplitudes, and with the demodulator's 1/sqrt(N) scaling a tone of power A^2 gives |Y|^2 = N A^2.

use crate::acquire::demod::demod_symbol_at;
use crate::lte::crs::{crs_symbols_in_slot, CrsTable};
use crate::lte::numerology::{CyclicPrefix, Numerology};
use crate::lte::ofdm::OfdmDemodulator;
use crate::Complex32;
use serde::Serialize;

/// Resource blocks measured: the central 6 RB that the 1.92 Msps channel holds (TS 36.214 lets the
/// UE choose its measurement bandwidth; scanners commonly use the central 6 RB).
pub const MEASURED_RB: u16 = 6;
/// Samples per slot at 1.92 Msps (0.5 ms).
const SLOT_SAMPLES: f64 = 960.0;
/// Slots per frame.
const SLOTS_PER_FRAME: usize = 20;
/// Smallest signal power kept, as a share of the measured |H|^2: when the noise estimate exceeds the
/// total (a cell far under the noise) RSRP is floored here rather than going negative.
const MIN_SIGNAL_SHARE: f64 = 1e-3;

/// What one cell measures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Measurement {
    /// Reference signal received power: mean power of a port-0 CRS RE, noise removed, dBFS.
    pub rsrp_dbfs: f64,
    /// Received power over the measured 6 RB in the CRS symbols (signal, neighbours, noise), dBFS.
    pub rssi_dbfs: f64,
    /// RSRQ = N_RB RSRP / RSSI over the measured 6 RB, dB (TS 36.214 5.1.3).
    pub rsrq_db: f64,
    /// Per-RE SINR on the CRS: RSRP over the noise-plus-interference power per RE, dB.
    pub sinr_db: f64,
    /// CRS REs averaged.
    pub crs_res: usize,
}

/// Measures cell `pci` in `y` (1.92 Msps, the cell turned to 0 Hz) whose frame 0 starts at the
/// fractional index `frame_start`. Noise is estimated from the change of the channel estimate on
/// the same subcarrier between consecutive slots (0.5 ms: the channel holds still, noise does not).
/// None if no two consecutive slots fit.
pub fn measure(
    y: &[Complex32],
    pci: u16,
    cp: CyclicPrefix,
    frame_start: f64,
) -> Option<Measurement> {
    let num = Numerology::central_6rb(cp);
    let table = CrsTable::new(pci, &num);
    let mut demod = OfdmDemodulator::new(&num);
    let mut res = vec![Complex32::default(); num.n_sc()];
    let per_slot = cp.symbols_per_slot();
    let n = num.fft_size as f64;
    // The slots before frame_start that lie in y count too: start from the earliest whole one.
    let first = -(frame_start / SLOT_SAMPLES).floor() as i64;
    let (mut sum_h, mut sum_diff, mut n_h, mut n_diff) = (0.0f64, 0.0f64, 0usize, 0usize);
    let (mut sum_rssi, mut n_sym) = (0.0f64, 0usize);
    let mut prev: Vec<Option<Vec<Complex32>>> = vec![None; per_slot];
    for s in first.. {
        let slot_start = frame_start + s as f64 * SLOT_SAMPLES;
        if slot_start + SLOT_SAMPLES > y.len() as f64 {
            break;
        }
        let ns = s.rem_euclid(SLOTS_PER_FRAME as i64) as usize;
        let sf_start = frame_start + (s - s.rem_euclid(2)) as f64 * SLOT_SAMPLES;
        for &l in crs_symbols_in_slot(0, cp) {
            let l_sf = (ns % 2) * per_slot + l;
            let body = sf_start + num.symbol_body_start(l_sf) as f64;
            let Some(crs) = table.symbol(0, ns, l) else {
                continue;
            };
            if !demod_symbol_at(&mut demod, &num, y, body, &mut res) {
                prev[l] = None;
                continue;
            }
            sum_rssi += res.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>();
            n_sym += 1;
            let h: Vec<Complex32> = crs.iter().map(|(k, r)| res[k] * r.conj()).collect();
            sum_h += h.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>();
            n_h += h.len();
            if let Some(p) = &prev[l] {
                sum_diff += p
                    .iter()
                    .zip(&h)
                    .map(|(a, b)| f64::from((a - b).norm_sqr()))
                    .sum::<f64>();
                n_diff += h.len();
            }
            prev[l] = Some(h);
        }
    }
    if n_diff == 0 || n_h == 0 {
        return None;
    }
    let total = sum_h / n_h as f64 / n;
    let noise = 0.5 * sum_diff / n_diff as f64 / n;
    let signal = (total - noise).max(MIN_SIGNAL_SHARE * total);
    let rssi = sum_rssi / n_sym as f64 / n;
    let db = |v: f64| 10.0 * v.log10();
    Some(Measurement {
        rsrp_dbfs: db(signal),
        rssi_dbfs: db(rssi),
        rsrq_db: db(f64::from(MEASURED_RB) * signal / rssi),
        sinr_db: db(signal / noise.max(f64::MIN_POSITIVE)),
        crs_res: n_h,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::lte::crs::crs_symbols_in_slot;
    use crate::lte::ofdm::OfdmModulator;
    use crate::lte::ResourceGrid;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    /// A frame carrying only port-0 CRS of amplitude a (and nothing else) plus white noise: RSRP is
    /// a^2 per RE in tone power, the SINR is a^2 over the noise per RE, and RSRQ is what the
    /// definition gives for that RSSI.
    #[test]
    fn crs_only_frame_gives_its_power_and_sinr() {
        let cp = CyclicPrefix::Normal;
        let num = Numerology::central_6rb(cp);
        let pci = 101;
        let table = CrsTable::new(pci, &num);
        let mut modu = OfdmModulator::new(&num);
        let n = num.fft_size as f64;
        // RE value amplitude at the modulator's input, and the tone power it makes.
        let amp = 0.05f32;
        let mut y = Vec::new();
        for sf in 0..20 {
            let mut grid = ResourceGrid::new(&num);
            for slot in 0..2 {
                let ns = (2 * sf + slot) % 20;
                for &l in crs_symbols_in_slot(0, cp) {
                    let crs = table.symbol(0, ns, l).unwrap();
                    let sym = grid.symbol_mut(slot * cp.symbols_per_slot() + l);
                    for (k, r) in crs.iter() {
                        sym[k] = r * amp;
                    }
                }
            }
            let mut out = vec![Complex32::default(); num.samples_per_subframe()];
            modu.modulate_subframe(&grid, &mut out);
            y.extend_from_slice(&out);
        }
        // The tone power of one RE after the modulator (its scaling is the inverse of the
        // demodulator's): measured on the noiseless signal.
        let clean = measure(&y, pci, cp, 0.0).unwrap();
        let re_power = clean.rsrp_dbfs;
        // White noise of power s2 per sample puts s2 / N into each subcarrier in tone-power units.
        let snr_db = 10.0;
        let re_lin = 10f64.powf(re_power / 10.0);
        let s2 = re_lin * n / 10f64.powf(snr_db / 10.0);
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        let sd = (s2 / 2.0).sqrt() as f32;
        let noisy: Vec<Complex32> = y
            .iter()
            .map(|v| {
                v + Complex32::new(
                    rng.sample::<f32, _>(StandardNormal) * sd,
                    rng.sample::<f32, _>(StandardNormal) * sd,
                )
            })
            .collect();
        let m = measure(&noisy, pci, cp, 0.0).unwrap();
        assert!((m.rsrp_dbfs - re_power).abs() < 0.3, "{m:?} vs {re_power}");
        assert!((m.sinr_db - snr_db).abs() < 0.5, "{m:?}");
        // RSSI over 72 REs: 12 CRS REs at re_lin plus 72 noise REs at re_lin / 10.
        let rssi = 12.0 * re_lin + 72.0 * re_lin / 10.0;
        assert!((m.rssi_dbfs - 10.0 * rssi.log10()).abs() < 0.3, "{m:?}");
        let rsrq = 10.0 * (6.0 * re_lin / rssi).log10();
        assert!((m.rsrq_db - rsrq).abs() < 0.3, "{m:?} vs {rsrq}");
        // The unit: the modulator turns an RE of amplitude a into a time-domain tone of power a^2 / N.
        let expect = 10.0 * (f64::from(amp * amp) / n).log10();
        assert!((re_power - expect).abs() < 0.05, "{re_power} vs {expect}");
        assert!(clean.sinr_db > 40.0, "{clean:?}");
    }
}
