//! Re-acquisition of a lost cell by a PSS search: the cell's known N_ID_2 correlated over one
//! half-frame of timings (FFT correlation), both PSS of a frame combined in power, the peak kept.

use crate::lte::numerology::Numerology;
use crate::lte::ofdm::OfdmModulator;
use crate::lte::pss::{pss_sequence, pss_symbol_in_slot, sync_subcarrier, SYNC_LEN};
use crate::Complex32;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Peak over mean of the folded correlation power below which a search finds nothing. Noise alone
/// gives a chi-square of 4 degrees of freedom per timing (two PSS in power): P(> 10x the mean) =
/// e^-20 * 21 = 4e-8 per timing, ~2e-3 per search over a half-frame of 1.92 Msps timings (the
/// oversampled timings are correlated, so fewer are independent). A PSS at 0 dB per RE gives ~62
/// (18 dB, the coherent gain of its 62 subcarriers). The CRS measurement that follows confirms the
/// cell, so a false alarm costs one search interval, not a false lock.
pub const PSS_MIN_PEAK_TO_MEAN: f64 = 10.0;

/// A PSS found by a search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PssHit {
    /// Start of the PSS symbol's body (after its CP), samples from the searched segment's start, in
    /// [0, half-frame): the other PSS of the frame is one half-frame later.
    pub body_offset: f64,
    /// Peak power over the mean power of the folded correlation.
    pub peak_to_mean: f64,
}

/// A PSS correlator for one N_ID_2 at one capture numerology, its FFTs planned once.
pub struct PssSearcher {
    half_frame: usize,
    fft_len: usize,
    /// FFT of the conjugated, time-reversed-by-convention replica (correlation = IFFT(X * R*)).
    replica_fft: Vec<Complex32>,
    fwd: Arc<dyn Fft<f32>>,
    inv: Arc<dyn Fft<f32>>,
    work: Vec<Complex32>,
    scratch: Vec<Complex32>,
    n_fft: usize,
}

impl std::fmt::Debug for PssSearcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PssSearcher")
            .field("half_frame", &self.half_frame)
            .field("fft_len", &self.fft_len)
            .finish()
    }
}

impl PssSearcher {
    /// A searcher for the PSS of `n_id_2` in a capture of numerology `num` (its FFT size is the
    /// capture's: fs / 15 kHz).
    pub fn new(num: &Numerology, n_id_2: u8) -> Self {
        let n = num.fft_size;
        let half_frame = num.samples_per_frame() / 2;
        let mut res = vec![Complex32::default(); num.n_sc()];
        for (i, d) in pss_sequence(n_id_2).iter().enumerate().take(SYNC_LEN) {
            res[sync_subcarrier(num, i)] = *d;
        }
        let l = pss_symbol_in_slot(num.cp);
        let cp = num.cp_len(l);
        let mut sym = vec![Complex32::default(); cp + n];
        OfdmModulator::new(num).modulate_symbol(l, &res, &mut sym);
        let fft_len = (2 * half_frame + n).next_power_of_two();
        let mut planner = FftPlanner::new();
        let fwd = planner.plan_fft_forward(fft_len);
        let inv = planner.plan_fft_inverse(fft_len);
        let mut replica_fft = vec![Complex32::default(); fft_len];
        replica_fft[..n].copy_from_slice(&sym[cp..]);
        let mut scratch = vec![
            Complex32::default();
            fwd.get_inplace_scratch_len()
                .max(inv.get_inplace_scratch_len())
        ];
        fwd.process_with_scratch(&mut replica_fft, &mut scratch);
        for v in replica_fft.iter_mut() {
            *v = v.conj();
        }
        PssSearcher {
            half_frame,
            fft_len,
            replica_fft,
            fwd,
            inv,
            work: vec![Complex32::default(); fft_len],
            scratch,
            n_fft: n,
        }
    }

    /// Samples a search reads: two half-frames of timings plus one symbol.
    pub fn span(&self) -> usize {
        2 * self.half_frame + self.n_fft
    }

    /// Searches `x` (at least `span()` samples) with the carrier `cycles_per_sample` removed
    /// (phase 0 at `x[0]`): the strongest PSS timing, or None if under [`PSS_MIN_PEAK_TO_MEAN`].
    pub fn search(&mut self, x: &[Complex32], cycles_per_sample: f64) -> Option<PssHit> {
        if x.len() < self.span() {
            return None;
        }
        let step =
            num_complex::Complex64::from_polar(1.0, -std::f64::consts::TAU * cycles_per_sample);
        let mut ph = num_complex::Complex64::new(1.0, 0.0);
        let span = self.span();
        for (i, w) in self.work.iter_mut().enumerate() {
            *w = if i < span {
                let v = x[i] * Complex32::new(ph.re as f32, ph.im as f32);
                ph *= step;
                // Renormalise now and then: the recurrence drifts in modulus over 10^5 steps.
                if i % 4096 == 0 {
                    ph /= ph.norm();
                }
                v
            } else {
                Complex32::default()
            };
        }
        self.fwd
            .process_with_scratch(&mut self.work, &mut self.scratch);
        for (w, r) in self.work.iter_mut().zip(&self.replica_fft) {
            *w *= r;
        }
        self.inv
            .process_with_scratch(&mut self.work, &mut self.scratch);
        // Fold the two PSS of a frame (one half-frame apart) in power.
        let h = self.half_frame;
        let folded: Vec<f64> = (0..h)
            .map(|p| f64::from(self.work[p].norm_sqr()) + f64::from(self.work[p + h].norm_sqr()))
            .collect();
        let mean = folded.iter().sum::<f64>() / h as f64;
        let (best, peak) =
            folded
                .iter()
                .copied()
                .enumerate()
                .fold(
                    (0usize, f64::MIN),
                    |b, (i, v)| if v > b.1 { (i, v) } else { b },
                );
        if mean.is_nan() || mean <= 0.0 || peak / mean < PSS_MIN_PEAK_TO_MEAN {
            return None;
        }
        // Parabolic interpolation of the peak between its neighbours (circular over the half-frame).
        let (l, r) = (folded[(best + h - 1) % h], folded[(best + 1) % h]);
        let den = l - 2.0 * peak + r;
        let frac = if den < 0.0 { 0.5 * (l - r) / den } else { 0.0 };
        Some(PssHit {
            body_offset: best as f64 + frac.clamp(-0.5, 0.5),
            peak_to_mean: peak / mean,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lte::numerology::CyclicPrefix;

    #[test]
    fn finds_a_lone_pss_at_its_timing() {
        let num = Numerology::new(6, CyclicPrefix::Normal).expect("standard");
        let mut s = PssSearcher::new(&num, 1);
        let mut x = vec![Complex32::default(); s.span()];
        let mut res = vec![Complex32::default(); num.n_sc()];
        for (i, d) in pss_sequence(1).iter().enumerate() {
            res[sync_subcarrier(&num, i)] = *d;
        }
        let l = pss_symbol_in_slot(num.cp);
        let cp = num.cp_len(l);
        let mut sym = vec![Complex32::default(); cp + num.fft_size];
        OfdmModulator::new(&num).modulate_symbol(l, &res, &mut sym);
        let at = 3_000;
        for (i, v) in sym.iter().enumerate() {
            x[at - cp + i] += *v;
        }
        let hit = s.search(&x, 0.0).expect("found");
        assert!((hit.body_offset - at as f64).abs() < 0.5, "{hit:?}");
        // Another root does not correlate.
        let mut other = PssSearcher::new(&num, 2);
        let o = other.search(&x, 0.0);
        assert!(
            o.is_none_or(|h| h.peak_to_mean < hit.peak_to_mean / 4.0),
            "{o:?}"
        );
    }
}
