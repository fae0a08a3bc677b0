//! Frequency shifting by a complex phasor recurrence, renormalised so that its magnitude cannot drift.

use crate::Complex32;

/// Renormalise the phasor every this many samples: f32 recurrence error grows ~1e-7 per step, so 1024
/// steps keep the magnitude within ~1e-4 of unity.
const RENORM_INTERVAL: usize = 1024;

/// Multiplies `x[n]` by `exp(j*(phase0 + 2*pi*f*n/fs))` in place and returns the phase (radians, wrapped)
/// at the sample after the last, so that consecutive blocks continue seamlessly.
pub fn rotate_in_place(x: &mut [Complex32], freq_hz: f64, fs: f64, phase0: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * freq_hz / fs;
    for (bi, block) in x.chunks_mut(RENORM_INTERVAL).enumerate() {
        // Restart the recurrence from an exact phasor at each block: no accumulated error.
        let start = phase0 + w * (bi * RENORM_INTERVAL) as f64;
        let mut p = Complex32::from_polar(1.0, start.rem_euclid(std::f64::consts::TAU) as f32);
        let step = Complex32::from_polar(1.0, w as f32);
        for v in block.iter_mut() {
            *v *= p;
            p *= step;
        }
    }
    (phase0 + w * x.len() as f64).rem_euclid(std::f64::consts::TAU)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_matches_direct_evaluation() {
        let mut x = vec![Complex32::new(1.0, 0.0); 10_000];
        let end = rotate_in_place(&mut x, 1234.5, 1.92e6, 0.3);
        for (n, v) in x.iter().enumerate() {
            let ph = 0.3 + 2.0 * std::f64::consts::PI * 1234.5 * n as f64 / 1.92e6;
            let want = Complex32::from_polar(1.0, ph as f32);
            assert!((v - want).norm() < 1e-3, "n {n}");
        }
        let want_end = (0.3 + 2.0 * std::f64::consts::PI * 1234.5 * 10_000.0 / 1.92e6)
            .rem_euclid(std::f64::consts::TAU);
        assert!((end - want_end).abs() < 1e-9);
    }
}
