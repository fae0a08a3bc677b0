//! Decimation by a power of two through a cascade of half-band FIR filters: a few multiplies per
//! input sample instead of a whole-capture FFT, for the standard LTE rates (2^k x 1.92 Msps).
//! Zero-phase (symmetric taps, centred): output sample m is at input time m * 2^k exactly.

use crate::{Complex32, Error, Result};

/// Stopband attenuation of every stage, dB: aliases 70 dB down are far under the -20 dB SNR at
/// which any LTE signal is still detectable.
const STOPBAND_DB: f64 = 70.0;
/// Largest decimation accepted: 2^6 = 64 (122.88 Msps to 1.92 Msps).
const MAX_STAGES: u32 = 6;

/// The odd-indexed taps h[1], h[3], ... of a Kaiser-windowed half-band low-pass (h[0] = 1/2, the even
/// taps are zero) whose passband edge is `pass` of the input rate (0 < pass < 0.25).
fn halfband_taps(pass: f64) -> Vec<f32> {
    let trans = 1.0 - 4.0 * pass; // (stop - pass) / (fs / 2) with stop = 1/2 - pass
                                  // Kaiser's formulas (Oppenheim & Schafer 7.6): beta for the attenuation, length for the width.
    let beta = 0.1102 * (STOPBAND_DB - 8.7);
    let width = 2.0 * std::f64::consts::PI * trans * 0.5;
    let n_taps = ((STOPBAND_DB - 8.0) / (2.285 * width)).ceil() as usize + 1;
    // Half-band lengths are 4j + 3 (the outermost taps odd-indexed and non-zero).
    let half = (n_taps / 2).max(1);
    let half = if half.is_multiple_of(2) {
        half + 1
    } else {
        half
    };
    let i0b = bessel_i0(beta);
    (0..=half / 2)
        .map(|j| {
            let n = (2 * j + 1) as f64;
            let sinc = (std::f64::consts::FRAC_PI_2 * n).sin() / (std::f64::consts::PI * n);
            let r = n / (half as f64 + 1.0);
            let w = bessel_i0(beta * (1.0 - r * r).max(0.0).sqrt()) / i0b;
            (sinc * w) as f32
        })
        .collect()
}

/// Modified Bessel function of the first kind, order 0, by its power series (converges for all x).
pub(crate) fn bessel_i0(x: f64) -> f64 {
    let mut sum = 1.0;
    let mut term = 1.0;
    let q = x * x / 4.0;
    for k in 1..200 {
        term *= q / (k * k) as f64;
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

/// One half-band stage: out[m] = x[2m] / 2 + sum_j h_j (x[2m - n_j] + x[2m + n_j]), n_j = 2j + 1,
/// with zeros outside the input. Only odd-indexed inputs meet the taps, so they are gathered (zero-
/// padded) block by block into a small buffer that stays in cache, and each tap becomes one pass over
/// contiguous slices of it, which vectorises; no capture-sized temporary is needed.
fn decimate_once(x: &[Complex32], taps: &[f32]) -> Vec<Complex32> {
    let n_out = x.len().div_ceil(2);
    let t = taps.len();
    let (pairs, rest) = x.as_chunks::<2>();
    let mut out: Vec<Complex32> = Vec::with_capacity(n_out);
    // odd[i] = x[2 (m0 + i - t) + 1] for the block of outputs m0..m1: x[2m - n_j] = odd[m - m0 - j - 1
    // + t] and x[2m + n_j] = odd[m - m0 + j + t].
    let mut odd: Vec<Complex32> = Vec::with_capacity(TAP_BLOCK + 2 * t);
    for m0 in (0..n_out).step_by(TAP_BLOCK) {
        let m1 = (m0 + TAP_BLOCK).min(n_out);
        // The centre tap's inputs block by block, with the odd ones below: the input is read
        // from memory once, not in one pass for each (the capture is larger than the caches).
        out.extend(pairs[m0..m1.min(pairs.len())].iter().map(|p| p[0] * 0.5));
        if m1 > pairs.len() {
            out.extend(rest.iter().map(|&v| v * 0.5));
        }
        // Zeros before the first and after the last input, the odd inputs between.
        let len = m1 - m0 + 2 * t;
        let lead = t.saturating_sub(m0).min(len);
        let first = (m0 + lead).saturating_sub(t).min(pairs.len());
        let avail = (pairs.len() - first).min(len - lead);
        odd.clear();
        odd.resize(lead, Complex32::default());
        odd.extend(pairs[first..first + avail].iter().map(|p| p[1]));
        odd.resize(len, Complex32::default());
        apply_taps(
            bytemuck::cast_slice_mut(&mut out[m0..m1]),
            bytemuck::cast_slice(&odd),
            taps,
        );
    }
    out
}

/// Outputs per block of `decimate_once`: the block of `out` and its gathered inputs (2 x 16 KiB)
/// stay in the first-level cache while all taps pass over them.
const TAP_BLOCK: usize = 2048;

/// out[i] += h_j (odd[i + 2 (t - j - 1)] + odd[i + 2 (t + j)]) for every tap j, on the interleaved
/// floats of complex values (a real tap scales both parts alike).
fn apply_taps(out: &mut [f32], odd: &[f32], taps: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        #[allow(unsafe_code)]
        unsafe {
            apply_taps_avx2(out, odd, taps)
        };
        return;
    }
    apply_taps_body(out, odd, taps);
}

/// The portable loop compiled with AVX2 and FMA enabled (the same operations in the same order, so
/// the same values as the portable version).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn apply_taps_avx2(out: &mut [f32], odd: &[f32], taps: &[f32]) {
    apply_taps_body(out, odd, taps);
}

/// Floats of `out` per tile of `apply_taps_body`: four AVX registers, held there while every tap
/// passes over them (a pass per tap over the whole block loads and stores each output once per
/// tap, and that bounded the loop).
const TILE: usize = 32;

#[inline(always)]
fn apply_taps_body(out: &mut [f32], odd: &[f32], taps: &[f32]) {
    let t = taps.len();
    let n = out.len();
    let (tiles, rest) = out.as_chunks_mut::<TILE>();
    for (ti, tile) in tiles.iter_mut().enumerate() {
        let i0 = ti * TILE;
        let mut acc = *tile;
        // Per output the same operations in the same order as one pass per tap: the same values.
        for (j, &h) in taps.iter().enumerate() {
            let b0 = 2 * (t - j - 1) + i0;
            let a0 = 2 * (t + j) + i0;
            let (Some(before), Some(after)) = (
                odd.get(b0..b0 + TILE)
                    .and_then(|s| <&[f32; TILE]>::try_from(s).ok()),
                odd.get(a0..a0 + TILE)
                    .and_then(|s| <&[f32; TILE]>::try_from(s).ok()),
            ) else {
                continue;
            };
            for ((v, &a), &b) in acc.iter_mut().zip(before).zip(after) {
                *v += (a + b) * h;
            }
        }
        *tile = acc;
    }
    let i0 = n - rest.len();
    for (j, &h) in taps.iter().enumerate() {
        let before = &odd[2 * (t - j - 1) + i0..2 * (t - j - 1) + n];
        let after = &odd[2 * (t + j) + i0..2 * (t + j) + n];
        for ((v, &a), &b) in rest.iter_mut().zip(before).zip(after) {
            *v += (a + b) * h;
        }
    }
}

/// Decimates `x` by 2^`stages`, keeping +-`passband_hz` flat (ripple 0.003 dB) and attenuating
/// everything that would alias into it by 70 dB. The output has floor(len / 2^stages) samples.
pub fn decimate_pow2(
    x: &[Complex32],
    fs_in: f64,
    stages: u32,
    passband_hz: f64,
) -> Result<Vec<Complex32>> {
    if stages > MAX_STAGES {
        return Err(Error::invalid(
            "decimation",
            format!("2^{stages} exceeds the largest supported factor 2^{MAX_STAGES}"),
        ));
    }
    let fs_out = fs_in / f64::from(1u32 << stages);
    if !(passband_hz.is_finite() && passband_hz > 0.0 && passband_hz < 0.5 * fs_out) {
        return Err(Error::invalid(
            "decimation",
            format!("passband {passband_hz} Hz must lie within half the output rate {fs_out} Hz"),
        ));
    }
    if stages == 0 {
        return Ok(x.to_vec());
    }
    let n_out = x.len() >> stages;
    // Everything above fs/2 - passband at a stage's input would fold into the passband.
    let mut y = decimate_once(x, &halfband_taps(passband_hz / fs_in));
    let mut fs = fs_in / 2.0;
    for _ in 1..stages {
        y = decimate_once(&y, &halfband_taps(passband_hz / fs));
        fs /= 2.0;
    }
    y.truncate(n_out);
    Ok(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::dsp::test_tone as tone;

    #[test]
    fn keeps_in_band_tones_with_their_timing() {
        for (fs_in, stages, f) in [
            (7.68e6, 2u32, 600e3),
            (30.72e6, 4, -640e3),
            (15.36e6, 3, 100e3),
        ] {
            let x = tone(200_000, f, fs_in);
            let y = decimate_pow2(&x, fs_in, stages, 640e3).expect("decimates");
            let fs_out = fs_in / f64::from(1u32 << stages);
            let want = tone(y.len(), f, fs_out);
            // Away from the zero-padded edges, amplitude and phase match the ideal tone.
            let err = y[100..y.len() - 100]
                .iter()
                .zip(&want[100..])
                .map(|(a, b)| (a - b).norm())
                .fold(0.0f32, f32::max);
            assert!(err < 5e-3, "fs {fs_in}: max error {err}");
        }
    }

    /// The blocked, vectorised stage (AVX2 where the CPU has it) against the defining sum evaluated
    /// directly, across block boundaries and with an odd input length.
    #[test]
    fn blocked_stage_matches_the_direct_sum() {
        let taps = halfband_taps(640e3 / 3.84e6);
        let n = 2 * TAP_BLOCK + 1_001;
        let x: Vec<Complex32> = (0..n)
            .map(|i| {
                let t = i as f32 * 0.377;
                Complex32::new(t.sin() + 0.1 * (3.1 * t).cos(), (1.3 * t).cos())
            })
            .collect();
        let at = |k: i64| usize::try_from(k).ok().and_then(|k| x.get(k)).copied();
        let y = decimate_once(&x, &taps);
        assert_eq!(y.len(), n.div_ceil(2));
        for (m, v) in y.iter().enumerate() {
            let mut want = x[2 * m] * 0.5;
            for (j, &h) in taps.iter().enumerate() {
                let d = 2 * j as i64 + 1;
                let a = at(2 * m as i64 - d).unwrap_or_default();
                let b = at(2 * m as i64 + d).unwrap_or_default();
                want += (a + b) * h;
            }
            assert!((v - want).norm() < 1e-5, "m {m}: {v} vs {want}");
        }
    }

    #[test]
    fn rejects_what_would_alias_into_the_band() {
        let fs_in = 7.68e6;
        // Each of these would fold into +-640 kHz at 1.92 Msps (2.22 MHz onto +0.3 MHz, -1.5 MHz onto
        // +0.42 MHz, 3.3 MHz onto -0.54 MHz at 3.84 Msps) unless a stage removes it first.
        for f in [2.22e6, -1.5e6, 3.3e6] {
            let y = decimate_pow2(&tone(100_000, f, fs_in), fs_in, 2, 640e3).expect("decimates");
            let p: f32 = y[50..y.len() - 50]
                .iter()
                .map(|v| v.norm_sqr())
                .sum::<f32>()
                / (y.len() - 100) as f32;
            assert!(p < 1e-6, "tone {f}: residual power {p}");
        }
    }

    #[test]
    fn rejects_bad_requests() {
        let x = vec![Complex32::default(); 64];
        assert!(decimate_pow2(&x, 7.68e6, 7, 640e3).is_err());
        assert!(decimate_pow2(&x, 7.68e6, 2, 1.0e6).is_err());
        assert!(decimate_pow2(&x, 7.68e6, 2, f64::NAN).is_err());
    }
}
