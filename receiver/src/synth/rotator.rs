//! The carrier rotation of one cell in the capture: receiver frequency offset plus Doppler, applied per
//! sample after the IFFT, exact in phase at every sample index of the capture.

use crate::Complex32;
use num_complex::Complex64;

/// exp(j 2 pi f n / fs) for capture sample index n: the phasor at a block's first sample is computed
/// exactly in f64, the rest of the block from a table of exp(j 2 pi f i / fs) (one f32 rounding per
/// sample, no error growth along the block, and a loop the compiler vectorises).
#[derive(Debug, Clone, PartialEq)]
pub struct Rotator {
    freq_hz: f64,
    sample_rate: f64,
    table: Vec<Complex32>,
}

impl Rotator {
    /// A rotator at `freq_hz` for a capture sampled at `sample_rate`, for blocks of up to `max_len`
    /// samples (longer blocks are processed in pieces).
    pub fn new(freq_hz: f64, sample_rate: f64, max_len: usize) -> Self {
        let table = (0..max_len.max(1))
            .map(|i| {
                let ph = std::f64::consts::TAU * (freq_hz * i as f64 / sample_rate).rem_euclid(1.0);
                Complex32::new(ph.cos() as f32, ph.sin() as f32)
            })
            .collect();
        Rotator {
            freq_hz,
            sample_rate,
            table,
        }
    }

    /// The rotation frequency, Hz.
    pub fn freq_hz(&self) -> f64 {
        self.freq_hz
    }

    /// The phasor at capture sample index `n` (computed directly: exact for any capture length).
    pub fn phasor_at(&self, n: i64) -> Complex64 {
        // Integer part of the cycles first, so that f*n/fs keeps its fraction for very long captures.
        let fs = self.sample_rate;
        let whole = (n as f64 / fs).floor();
        let rem = n as f64 - whole * fs;
        let cycles = (self.freq_hz * whole).rem_euclid(1.0) + self.freq_hz * rem / fs;
        Complex64::from_polar(1.0, std::f64::consts::TAU * cycles.rem_euclid(1.0))
    }

    /// Adds `src[i] * exp(j 2 pi f (n0 + i) / fs)` to `dst[i]`.
    pub fn rotate_add(&self, n0: i64, src: &[Complex32], dst: &mut [Complex32]) {
        debug_assert_eq!(src.len(), dst.len());
        if self.freq_hz == 0.0 {
            for (d, s) in dst.iter_mut().zip(src) {
                *d += *s;
            }
            return;
        }
        let step = self.table.len();
        for (piece, (dchunk, schunk)) in dst.chunks_mut(step).zip(src.chunks(step)).enumerate() {
            let p0 = self.phasor_at(n0 + (piece * step) as i64);
            let p0 = Complex32::new(p0.re as f32, p0.im as f32);
            for ((d, s), t) in dchunk.iter_mut().zip(schunk).zip(&self.table) {
                *d += *s * (p0 * *t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_is_continuous_across_calls() {
        let r = Rotator::new(1234.5, 1.92e6, 300);
        let src = vec![Complex32::new(1.0, 0.0); 1000];
        let mut a = vec![Complex32::default(); 1000];
        r.rotate_add(500, &src, &mut a);
        let direct = r.phasor_at(500 + 999);
        assert!((f64::from(a[999].re) - direct.re).abs() < 1e-6);
        assert!((f64::from(a[999].im) - direct.im).abs() < 1e-6);
    }

    #[test]
    fn phasor_exact_after_an_hour() {
        let fs = 30.72e6;
        let r = Rotator::new(1500.0, fs, 16);
        // 1500 Hz * 3600 s is an integer number of cycles: the phase must be back at 0.
        let n = (3600.0 * fs) as i64;
        let p = r.phasor_at(n);
        assert!((p.re - 1.0).abs() < 1e-9 && p.im.abs() < 1e-6, "{p}");
    }
}
