//! Demodulation at a fractional timing: the FFT window starts at the nearest sample and the remaining
//! fraction is removed as a linear phase across subcarriers (a delay theorem, exact within a symbol).

use crate::lte::numerology::Numerology;
use crate::lte::ofdm::OfdmDemodulator;
use crate::lte::ResourceGrid;
use crate::Complex32;

/// Demodulates the symbol whose body starts at the fractional index `body` of `y` into `res` (n_sc).
/// False if the window does not fit in `y`.
pub fn demod_symbol_at(
    demod: &mut OfdmDemodulator,
    num: &Numerology,
    y: &[Complex32],
    body: f64,
    res: &mut [Complex32],
) -> bool {
    let start = body.round();
    if start < 0.0 {
        return false;
    }
    let s = start as usize;
    if s + num.fft_size > y.len() {
        return false;
    }
    demod.demodulate_symbol(&y[s..s + num.fft_size], res);
    // The window opened `frac` samples early, so the symbol sits `frac` late in it and subcarrier f
    // carries exp(-j 2 pi f frac / N); undo it.
    let frac = body - start;
    if frac != 0.0 {
        for (k, r) in res.iter_mut().enumerate() {
            let f = num.subcarrier_freq_index(k) as f64;
            let ph = 2.0 * std::f64::consts::PI * f * frac / num.fft_size as f64;
            *r *= Complex32::from_polar(1.0, ph as f32);
        }
    }
    true
}

/// Demodulates the subframe that starts at fractional index `start` of `y`. None if it does not fit.
pub fn demod_subframe_at(
    demod: &mut OfdmDemodulator,
    num: &Numerology,
    y: &[Complex32],
    start: f64,
) -> Option<ResourceGrid> {
    let mut grid = ResourceGrid::new(num);
    let mut res = vec![Complex32::default(); num.n_sc()];
    for l in 0..num.symbols_per_subframe() {
        let body = start + num.symbol_body_start(l) as f64;
        if !demod_symbol_at(demod, num, y, body, &mut res) {
            return None;
        }
        grid.symbol_mut(l).copy_from_slice(&res);
    }
    Some(grid)
}
