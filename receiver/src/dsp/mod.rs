//! Small signal-processing building blocks shared by acquisition and tracking: resampling, half-band
//! decimation, frequency shifting and SIMD kernels. Pure math; only the streaming half-band decimator
//! keeps state, between the blocks of one input.

pub mod halfband;
pub mod resample;
pub mod rotate;
pub(crate) mod simd;

/// A unit complex tone of frequency `f` at rate `fs`, for the resampler and decimator tests.
#[cfg(test)]
pub(crate) fn test_tone(n: usize, f: f64, fs: f64) -> Vec<crate::Complex32> {
    (0..n)
        .map(|i| {
            let ph = 2.0 * std::f64::consts::PI * f * i as f64 / fs;
            crate::Complex32::new(ph.cos() as f32, ph.sin() as f32)
        })
        .collect()
}
