//! The survey's channeliser: one carrier of a wideband capture mixed to 0 Hz, low-passed and brought
//! to 1.92 Msps (its central 6 RB, where PSS, SSS, PBCH and the measured CRS are), amplitude kept.

use crate::acquire::kernels;
use crate::acquire::pss_search::SEARCH_RATE_HZ;
use crate::dsp::halfband::{bessel_i0, HalfbandDecimator};
use crate::dsp::resample::resample_fft;
use crate::{Complex32, Error, Result};

/// Stopband attenuation of the integer-ratio FIR, dB: as the half-band cascade's (70 dB), so that a
/// neighbouring carrier 30 dB stronger still folds in 40 dB under the wanted one.
const FIR_STOPBAND_DB: f64 = 70.0;
/// Longest FIR accepted (taps): bounds the work per output sample on very wide captures.
const FIR_MAX_TAPS: usize = 4095;
/// Input samples mixed per block on the half-band path: 128 KiB, so that the block and the
/// cascade's buffers after it stay in the second-level cache; a multiple of `kernels::ROTATE_ALIGN`
/// (the mixed values are then exactly `kernels::rotated`'s).
const MIX_BLOCK: usize = 16 * kernels::ROTATE_ALIGN;

/// The ratio fs / 1.92 Msps as 2^k, if it is a power of two (k >= 1).
fn pow2_stages(ratio: f64) -> Option<u32> {
    let r = ratio.round();
    ((ratio - r).abs() < 1e-9 && (2.0..=64.0).contains(&r) && (r as u32).is_power_of_two())
        .then(|| (r as u32).trailing_zeros())
}

/// The carrier at `offset_hz` from the centre of `x` (sampled at `fs`), turned to 0 Hz and resampled
/// to 1.92 Msps, with +-`pass_hz` kept flat and everything that would fold into it attenuated.
/// Standard rates (2^k x 1.92 Msps) use the half-band cascade, other integer multiples of 1.92 Msps
/// (e.g. 19.2 Msps) a Kaiser FIR decimator, any other rate the FFT resampler (exact, but a
/// capture-length FFT per carrier).
pub fn channelise(
    x: &[Complex32],
    fs: f64,
    offset_hz: f64,
    pass_hz: f64,
) -> Result<Vec<Complex32>> {
    if !(fs.is_finite() && fs >= SEARCH_RATE_HZ - 1e-6) {
        return Err(Error::invalid(
            "sample rate",
            format!("{fs} Hz is below the 1.92 Msps of an LTE carrier's central 6 RB"),
        ));
    }
    if !(pass_hz > 0.0 && pass_hz < 0.5 * SEARCH_RATE_HZ) {
        return Err(Error::invalid(
            "channeliser passband",
            format!("{pass_hz} Hz must lie within +-0.96 MHz"),
        ));
    }
    if offset_hz.abs() + pass_hz > 0.5 * fs {
        return Err(Error::invalid(
            "carrier",
            format!(
                "{offset_hz} Hz from the centre: its central 6 RB do not fit in the capture's +-{} Hz",
                0.5 * fs
            ),
        ));
    }
    let ratio = fs / SEARCH_RATE_HZ;
    if let Some(stages) = pow2_stages(ratio) {
        // Mixed block by block into the cascade's first buffer: the capture is read once, and
        // neither a mixed copy of it nor the stages' outputs at the higher rates are ever written
        // out whole (those passes, memory-bound, were most of the channeliser's time).
        let mut dec = HalfbandDecimator::new(fs, stages, pass_hz)?;
        dec.reserve(x.len());
        for (bi, block) in x.chunks(MIX_BLOCK).enumerate() {
            dec.push_with(block, |dst| {
                kernels::rotate_from(dst, bi * MIX_BLOCK, -offset_hz, fs, 0.0)
            });
        }
        return Ok(dec.finish());
    }
    let turned = kernels::rotated(x, -offset_hz, fs, 0.0);
    if (ratio - 1.0).abs() < 1e-9 {
        return Ok(turned);
    }
    let d = ratio.round();
    if (ratio - d).abs() < 1e-9 {
        // An integer multiple of 1.92 Msps: everything above 1.92 Msps - pass at the input folds
        // into the passband at the output rate.
        let taps = lowpass(pass_hz / fs, (SEARCH_RATE_HZ - pass_hz) / fs)?;
        Ok(decimate_fir(&turned, &taps, d as usize))
    } else {
        resample_fft(&turned, fs, SEARCH_RATE_HZ)
    }
}

/// A Kaiser-windowed low-pass (odd length, symmetric, unit DC gain) with its passband edge at `pass`
/// and stopband edge at `stop`, both as fractions of the input rate.
fn lowpass(pass: f64, stop: f64) -> Result<Vec<f32>> {
    let trans = stop - pass;
    if !(trans > 0.0 && stop <= 0.5) {
        return Err(Error::invalid(
            "channeliser",
            format!("no room for a transition band ({pass} to {stop} of the rate)"),
        ));
    }
    // Kaiser's formulas (Oppenheim & Schafer 7.6): beta for the attenuation, length for the width.
    let beta = 0.1102 * (FIR_STOPBAND_DB - 8.7);
    let n =
        ((FIR_STOPBAND_DB - 8.0) / (2.285 * 2.0 * std::f64::consts::PI * trans)).ceil() as usize;
    let n = (n | 1).min(FIR_MAX_TAPS);
    let half = (n / 2) as f64;
    let fc = 0.5 * (pass + stop);
    let i0b = bessel_i0(beta);
    let h: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 - half;
            let sinc = if t == 0.0 {
                2.0 * fc
            } else {
                (2.0 * std::f64::consts::PI * fc * t).sin() / (std::f64::consts::PI * t)
            };
            let r = t / (half + 1.0);
            sinc * bessel_i0(beta * (1.0 - r * r).max(0.0).sqrt()) / i0b
        })
        .collect();
    let dc: f64 = h.iter().sum();
    Ok(h.iter().map(|&v| (v / dc) as f32).collect())
}

/// Zero-phase FIR filtering and decimation by `d`: out[m] = sum_j h[j] x[m d + j - (L - 1) / 2],
/// zeros outside `x`; only the kept outputs are computed.
fn decimate_fir(x: &[Complex32], taps: &[f32], d: usize) -> Vec<Complex32> {
    let half = taps.len() / 2;
    let n_out = x.len() / d;
    let mut padded = vec![Complex32::default(); x.len() + 2 * half];
    padded[half..half + x.len()].copy_from_slice(x);
    let floats: &[f32] = bytemuck::cast_slice(&padded);
    (0..n_out)
        .map(|m| {
            // Window of `padded` starting at m d: the input centred at m d.
            let w = &floats[2 * m * d..2 * (m * d + taps.len())];
            let (mut re, mut im) = (0.0f32, 0.0f32);
            for (p, &h) in w.chunks_exact(2).zip(taps) {
                re += p[0] * h;
                im += p[1] * h;
            }
            Complex32::new(re, im)
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn tone(n: usize, f: f64, fs: f64) -> Vec<Complex32> {
        (0..n)
            .map(|k| {
                let ph = 2.0 * std::f64::consts::PI * f * k as f64 / fs;
                Complex32::new(ph.cos() as f32, ph.sin() as f32)
            })
            .collect()
    }

    fn power(y: &[Complex32]) -> f64 {
        // Skip the filter's start-up at both ends.
        let body = &y[y.len() / 8..y.len() * 7 / 8];
        body.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / body.len() as f64
    }

    /// At 19.2 (FIR), 30.72 (half-band) and 25 Msps (FFT resampler): a tone 300 kHz from the
    /// carrier comes out at 300 kHz with its amplitude, and a tone 1.5 MHz away (a neighbour's
    /// subcarrier) is attenuated by more than 60 dB.
    #[test]
    fn keeps_the_carrier_and_rejects_the_neighbour() {
        for fs in [19.2e6, 30.72e6, 25e6] {
            let n = (fs * 0.004) as usize;
            let carrier = 3.1e6;
            let x = tone(n, carrier + 300e3, fs);
            let y = channelise(&x, fs, carrier, 640e3).unwrap();
            assert!((power(&y) - 1.0).abs() < 0.01, "{fs}: power {}", power(&y));
            // The frequency: phase advance per output sample.
            let k = y.len() / 2;
            let dph = (y[k + 1] * y[k].conj()).arg() as f64;
            let f = dph * SEARCH_RATE_HZ / (2.0 * std::f64::consts::PI);
            assert!((f - 300e3).abs() < 100.0, "{fs}: {f} Hz");
            let far = tone(n, carrier + 1.5e6, fs);
            let z = channelise(&far, fs, carrier, 640e3).unwrap();
            assert!(
                power(&z) < 1e-6,
                "{fs}: neighbour at {} dB",
                10.0 * power(&z).log10()
            );
        }
    }

    #[test]
    fn refuses_a_carrier_outside_the_capture_and_a_narrow_capture() {
        let x = tone(10_000, 0.0, 7.68e6);
        assert!(channelise(&x, 7.68e6, 3.5e6, 640e3).is_err());
        assert!(channelise(&x, 1.0e6, 0.0, 640e3).is_err());
    }
}
