//! Resampling of a whole (bounded) capture window by FFT: exact band-limiting, zero delay, any rational
//! ratio. Used by acquisition to bring any capture rate to the 1.92 Msps of the central 6 resource blocks.

use crate::{Complex32, Error, Result};
use rustfft::FftPlanner;

/// Largest numerator/denominator accepted for the rate ratio: rates are whole Hz, and real radios give
/// ratios like 1/16 (30.72 Msps), 1/10 (19.2 Msps) or 4/5 (2.4 Msps).
const MAX_RATIO_TERM: u64 = 1_000_000;

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// The ratio fs_out / fs_in as (p, q) in lowest terms.
pub fn rate_ratio(fs_in: f64, fs_out: f64) -> Result<(u64, u64)> {
    if !(fs_in.is_finite() && fs_out.is_finite() && fs_in >= 1.0 && fs_out >= 1.0) {
        return Err(Error::invalid(
            "sample rate",
            format!("cannot resample {fs_in} Hz to {fs_out} Hz"),
        ));
    }
    let (a, b) = (fs_out.round() as u64, fs_in.round() as u64);
    if (a as f64 - fs_out).abs() > 1e-6 || (b as f64 - fs_in).abs() > 1e-6 {
        return Err(Error::invalid(
            "sample rate",
            format!("rates must be whole Hz to resample ({fs_in} -> {fs_out})"),
        ));
    }
    let g = gcd(a, b);
    let (p, q) = (a / g, b / g);
    if p > MAX_RATIO_TERM || q > MAX_RATIO_TERM {
        return Err(Error::invalid(
            "sample rate",
            format!("ratio {fs_out}/{fs_in} reduces to {p}/{q}, too fine to resample exactly"),
        ));
    }
    Ok((p, q))
}

/// Resamples `x` from `fs_in` to `fs_out` by FFT. The input is truncated to a multiple of q samples (at
/// most q - 1 samples dropped at the end). Output sample m is at input time m * fs_in / fs_out exactly.
/// When downsampling, everything outside +-fs_out/2 is removed (an ideal brick-wall filter).
pub fn resample_fft(x: &[Complex32], fs_in: f64, fs_out: f64) -> Result<Vec<Complex32>> {
    let (p, q) = rate_ratio(fs_in, fs_out)?;
    if p == q {
        return Ok(x.to_vec());
    }
    let q_us = usize::try_from(q).map_err(|_| Error::invalid("sample rate", "ratio too large"))?;
    let p_us = usize::try_from(p).map_err(|_| Error::invalid("sample rate", "ratio too large"))?;
    let n_in = x.len() / q_us * q_us;
    if n_in == 0 {
        return Ok(Vec::new());
    }
    let n_out = n_in / q_us * p_us;
    let mut planner = FftPlanner::<f32>::new();
    let mut buf = x[..n_in].to_vec();
    planner.plan_fft_forward(n_in).process(&mut buf);
    let mut out = vec![Complex32::default(); n_out];
    // Bins strictly below the smaller Nyquist frequency are kept; an even-length Nyquist bin, which
    // belongs to both +fs/2 and -fs/2, is dropped (LTE never occupies it).
    let keep = n_in.min(n_out);
    let half = (keep - 1) / 2;
    out[..=half].copy_from_slice(&buf[..=half]);
    for k in 1..=half {
        out[n_out - k] = buf[n_in - k];
    }
    planner.plan_fft_inverse(n_out).process(&mut out);
    // Forward FFT (unscaled) then inverse (unscaled) of length n_out: scale by 1/n_in keeps amplitude.
    let scale = 1.0 / n_in as f32;
    for v in &mut out {
        *v *= scale;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::dsp::test_tone as tone;

    #[test]
    fn downsampling_keeps_in_band_tone_and_timing() {
        for (fs_in, f) in [
            (7.68e6, 300e3),
            (19.2e6, -450e3),
            (2.4e6, 100e3),
            (30.72e6, 900e3),
        ] {
            // A whole number of tone periods avoids spectral leakage in the check.
            let n = (fs_in * 0.01) as usize;
            let x = tone(n, f, fs_in);
            let y = resample_fft(&x, fs_in, 1.92e6).expect("resamples");
            let want = tone(y.len(), f, 1.92e6);
            let err = y
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0f32, f32::max);
            assert!(err < 1e-3, "fs {fs_in}: max error {err}");
        }
    }

    #[test]
    fn downsampling_removes_out_of_band_tone() {
        let fs_in = 7.68e6;
        let x = tone(76_800, 2.0e6, fs_in);
        let y = resample_fft(&x, fs_in, 1.92e6).expect("resamples");
        let p: f32 = y.iter().map(|v| v.norm_sqr()).sum::<f32>() / y.len() as f32;
        assert!(p < 1e-6, "residual power {p}");
    }

    #[test]
    fn rejects_bad_rates() {
        assert!(rate_ratio(0.0, 1.92e6).is_err());
        assert!(rate_ratio(f64::NAN, 1.92e6).is_err());
        assert!(rate_ratio(1.5e6 + 0.5, 1.92e6).is_err());
    }
}
