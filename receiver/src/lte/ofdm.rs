//! OFDM modulation and demodulation of LTE downlink symbols (TS 36.211 section 6.12).
//! Scaling is unitary: a grid of unit-power resource elements modulates to time-domain power n_sc/N,
//! and demodulating the modulated symbol returns the grid exactly.

use super::grid::ResourceGrid;
use super::numerology::Numerology;
use crate::Complex32;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Turns resource grids into time-domain samples with cyclic prefixes.
pub struct OfdmModulator {
    num: Numerology,
    ifft: Arc<dyn Fft<f32>>,
    buf: Vec<Complex32>,
    scratch: Vec<Complex32>,
    scale: f32,
}

impl std::fmt::Debug for OfdmModulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OfdmModulator")
            .field("num", &self.num)
            .finish()
    }
}

impl OfdmModulator {
    pub fn new(num: &Numerology) -> Self {
        let mut planner = FftPlanner::new();
        let ifft = planner.plan_fft_inverse(num.fft_size);
        let scratch = vec![Complex32::default(); ifft.get_inplace_scratch_len()];
        OfdmModulator {
            num: num.clone(),
            ifft,
            buf: vec![Complex32::default(); num.fft_size],
            scratch,
            scale: 1.0 / (num.fft_size as f32).sqrt(),
        }
    }

    /// The numerology this modulator was built for.
    pub fn numerology(&self) -> &Numerology {
        &self.num
    }

    /// Modulates the subcarriers `res` (length n_sc) of symbol `l` (within the subframe) into `out`,
    /// which must hold cp_len + fft_size samples: CP first, then the useful part.
    pub fn modulate_symbol(
        &mut self,
        l_in_subframe: usize,
        res: &[Complex32],
        out: &mut [Complex32],
    ) {
        let n = self.num.fft_size;
        let cp = self
            .num
            .cp_len(l_in_subframe % self.num.cp.symbols_per_slot());
        debug_assert_eq!(res.len(), self.num.n_sc());
        debug_assert_eq!(out.len(), cp + n);
        self.buf.fill(Complex32::default());
        for (k, &x) in res.iter().enumerate() {
            self.buf[self.num.bin_of_subcarrier(k)] = x * self.scale;
        }
        self.ifft
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        out[cp..].copy_from_slice(&self.buf);
        out[..cp].copy_from_slice(&self.buf[n - cp..]);
    }

    /// Modulates a whole subframe grid into `out` (length samples_per_subframe).
    pub fn modulate_subframe(&mut self, grid: &ResourceGrid, out: &mut [Complex32]) {
        debug_assert_eq!(out.len(), self.num.samples_per_subframe());
        for l in 0..grid.n_sym() {
            let start = self.num.symbol_start(l);
            let len = self.num.cp_len(l % self.num.cp.symbols_per_slot()) + self.num.fft_size;
            self.modulate_symbol(l, grid.symbol(l), &mut out[start..start + len]);
        }
    }
}

/// Turns time-domain samples back into resource elements.
pub struct OfdmDemodulator {
    num: Numerology,
    fft: Arc<dyn Fft<f32>>,
    buf: Vec<Complex32>,
    scratch: Vec<Complex32>,
    scale: f32,
}

impl std::fmt::Debug for OfdmDemodulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OfdmDemodulator")
            .field("num", &self.num)
            .finish()
    }
}

impl OfdmDemodulator {
    pub fn new(num: &Numerology) -> Self {
        let mut planner = FftPlanner::new();
        let fft = planner.plan_fft_forward(num.fft_size);
        let scratch = vec![Complex32::default(); fft.get_inplace_scratch_len()];
        OfdmDemodulator {
            num: num.clone(),
            fft,
            buf: vec![Complex32::default(); num.fft_size],
            scratch,
            scale: 1.0 / (num.fft_size as f32).sqrt(),
        }
    }

    /// The numerology this demodulator was built for.
    pub fn numerology(&self) -> &Numerology {
        &self.num
    }

    /// Demodulates the useful part `body` (fft_size samples, CP already removed) into `res` (n_sc).
    pub fn demodulate_symbol(&mut self, body: &[Complex32], res: &mut [Complex32]) {
        debug_assert_eq!(body.len(), self.num.fft_size);
        self.buf.copy_from_slice(body);
        self.fft
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        for (k, r) in res.iter_mut().enumerate() {
            *r = self.buf[self.num.bin_of_subcarrier(k)] * self.scale;
        }
    }

    /// Demodulates the subframe that starts at `subframe[0]` into `grid`.
    pub fn demodulate_subframe(&mut self, subframe: &[Complex32], grid: &mut ResourceGrid) {
        debug_assert!(subframe.len() >= self.num.samples_per_subframe());
        for l in 0..grid.n_sym() {
            let b = self.num.symbol_body_start(l);
            let n = self.num.fft_size;
            // Borrow juggling: copy the body into buf inside demodulate_symbol.
            let mut res = vec![Complex32::default(); grid.n_sc()];
            self.demodulate_symbol(&subframe[b..b + n], &mut res);
            grid.symbol_mut(l).copy_from_slice(&res);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lte::numerology::{CyclicPrefix, STANDARD_N_RB};

    #[test]
    fn modulate_then_demodulate_is_identity() {
        for n_rb in STANDARD_N_RB {
            for cp in [CyclicPrefix::Normal, CyclicPrefix::Extended] {
                let num = Numerology::new(n_rb, cp).expect("standard");
                let mut g = ResourceGrid::new(&num);
                for l in 0..g.n_sym() {
                    for k in 0..g.n_sc() {
                        let ph = (k * 7 + l * 13) as f32 * 0.37;
                        g.set(k, l, Complex32::from_polar(1.0, ph));
                    }
                }
                let mut m = OfdmModulator::new(&num);
                let mut d = OfdmDemodulator::new(&num);
                let mut td = vec![Complex32::default(); num.samples_per_subframe()];
                m.modulate_subframe(&g, &mut td);
                let mut g2 = ResourceGrid::new(&num);
                d.demodulate_subframe(&td, &mut g2);
                for l in 0..g.n_sym() {
                    for k in 0..g.n_sc() {
                        assert!((g.get(k, l) - g2.get(k, l)).norm() < 1e-4);
                    }
                }
                // CP is a copy of the tail of the symbol.
                let cp0 = num.cp_len(0);
                for i in 0..cp0 {
                    assert!((td[i] - td[num.fft_size + i]).norm() < 1e-6);
                }
            }
        }
    }
}
