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
    let Some(frac) = demod_window(demod, num, y, body, res) else {
        return false;
    };
    if frac != 0.0 {
        for (k, r) in res.iter_mut().enumerate() {
            *r *= fraction_phasor(num, k, frac);
        }
    }
    true
}

/// `demod_symbol_at` with the fraction's ramp kept in `ramp` between calls (the same values).
pub fn demod_symbol_with(
    demod: &mut OfdmDemodulator,
    ramp: &mut FracRamp,
    num: &Numerology,
    y: &[Complex32],
    body: f64,
    res: &mut [Complex32],
) -> bool {
    let Some(frac) = demod_window(demod, num, y, body, res) else {
        return false;
    };
    if frac != 0.0 {
        let n = res.len();
        for (r, &p) in res.iter_mut().zip(ramp.get(num, n, frac)) {
            *r *= p;
        }
    }
    true
}

/// The FFT window at the sample nearest `body` demodulated into `res`, and the fraction of a sample
/// it opened early; None if it does not fit in `y`.
fn demod_window(
    demod: &mut OfdmDemodulator,
    num: &Numerology,
    y: &[Complex32],
    body: f64,
    res: &mut [Complex32],
) -> Option<f64> {
    let start = body.round();
    if start < 0.0 {
        return None;
    }
    let s = start as usize;
    if s + num.fft_size > y.len() {
        return None;
    }
    demod.demodulate_symbol(&y[s..s + num.fft_size], res);
    Some(body - start)
}

/// The window opened `frac` samples early, so the symbol sits `frac` late in it and subcarrier f
/// carries exp(-j 2 pi f frac / N): the phasor exp(j 2 pi f frac / N) of subcarrier `k` undoes it.
fn fraction_phasor(num: &Numerology, k: usize, frac: f64) -> Complex32 {
    let f = num.subcarrier_freq_index(k) as f64;
    let ph = 2.0 * std::f64::consts::PI * f * frac / num.fft_size as f64;
    Complex32::from_polar(1.0, ph as f32)
}

/// The phase ramp that removes a timing fraction, kept for the next symbol: one sin/cos per
/// subcarrier and symbol was ~1.2 % of the acquisition's CPU. A cell's symbols start at the same
/// fraction of a sample up to the rounding of their start (an integer added to the frame start keeps
/// the fraction's bits within a binade), so the ramp is keyed by the fraction's bits and recomputed
/// when they change: the same values as one ramp per symbol. The cancellation modulator keeps its delay
/// ramp here too (a delay of `frac` is the ramp of -frac; it was ~0.7 % of the CPU per subframe and port).
#[derive(Debug, Default)]
pub struct FracRamp {
    frac_bits: Option<u64>,
    ramp: Vec<Complex32>,
}

impl FracRamp {
    /// `fraction_phasor` of the `n_sc` subcarriers of `num` for `frac`.
    pub(crate) fn get(&mut self, num: &Numerology, n_sc: usize, frac: f64) -> &[Complex32] {
        if self.frac_bits != Some(frac.to_bits()) || self.ramp.len() != n_sc {
            self.ramp.clear();
            self.ramp
                .extend((0..n_sc).map(|k| fraction_phasor(num, k, frac)));
            self.frac_bits = Some(frac.to_bits());
        }
        &self.ramp
    }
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
    let mut ramp = FracRamp::default();
    for l in 0..num.symbols_per_subframe() {
        let body = start + num.symbol_body_start(l) as f64;
        if !demod_symbol_with(demod, &mut ramp, num, y, body, &mut res) {
            return None;
        }
        grid.symbol_mut(l).copy_from_slice(&res);
    }
    Some(grid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lte::numerology::CyclicPrefix;

    /// A ramp kept across symbols gives exactly the values of one computed per symbol, whether the
    /// next symbol's fraction is the same (reused), different (recomputed) or zero (none applied).
    #[test]
    fn kept_ramp_matches_one_per_symbol() {
        let num = Numerology::central_6rb(CyclicPrefix::Normal);
        let y: Vec<Complex32> = (0..4_000)
            .map(|i| {
                let t = i as f32 * 0.37;
                Complex32::new(t.sin(), (1.3 * t).cos())
            })
            .collect();
        let mut demod = OfdmDemodulator::new(&num);
        let mut ramp = FracRamp::default();
        let mut want = vec![Complex32::default(); num.n_sc()];
        let mut got = vec![Complex32::default(); num.n_sc()];
        for body in [
            100.3, 1_060.3, 2_020.3, 500.0, 700.75, 701.75, 3_000.3, 100.3,
        ] {
            assert!(demod_symbol_at(&mut demod, &num, &y, body, &mut want));
            assert!(demod_symbol_with(
                &mut demod, &mut ramp, &num, &y, body, &mut got
            ));
            assert_eq!(got, want, "body {body}");
        }
    }
}
