//! Carrier detection on the 100 kHz raster: which raster points of a wideband capture carry an LTE
//! carrier's central 6 RB, from the capture's averaged spectrum (a spectral occupancy test).
//!
//! Each raster point inside the capture is scored by the mean power spectral density over the
//! +-540 kHz its central 6 RB would occupy, against the capture's noise floor; runs of occupied
//! points are the spans where carriers are. Which point of a run is the carrier's centre is left to
//! the PSS (the survey acquires from a run's middle outwards): occupancy is cheap (one FFT pass over
//! the capture) and narrows the PSS searches to the occupied spans.

use super::band::RASTER_HZ;
use crate::Complex32;
use rustfft::FftPlanner;

/// Resolution the spectrum aims at, Hz: one subcarrier (TS 36.211 6.12), so that the 1.08 MHz of a
/// carrier's central 6 RB span ~72 bins.
const TARGET_BIN_HZ: f64 = 15e3;
/// Half the width over which a raster point is scored, Hz: the central 6 RB (36 subcarriers of
/// 15 kHz each side) always carry PSS, SSS, PBCH and CRS, whatever the cell's load.
const CENTRAL_HALF_WIDTH_HZ: f64 = 540e3;
/// Share of the capture's band trusted, each side: front-end anti-alias filters roll off over the
/// outer ~5% of the Nyquist band (HackRF, USRP, RTL-SDR), where a falling floor would look empty.
const USABLE_FRACTION: f64 = 0.95;
/// The noise floor is this quantile of the raster points' scores: at least a tenth of a surveyed
/// capture is between carriers (guard bands are 10% of a channel, TS 36.101 5.6) or outside them.
const FLOOR_QUANTILE: f64 = 0.1;
/// A raster point is occupied when its score is this many dB above the floor: an LTE carrier's
/// central 6 RB at 0 dB SNR per RE stand 3 dB over the floor; 1.5 dB is 5 standard deviations of a
/// score averaged over 40 ms (72 bins x 600 segments at 30.72 Msps: relative deviation 0.5%) plus
/// the front-end's ripple, and a false run costs only a PSS search.
const OCCUPIED_DB: f64 = 1.5;

/// The averaged power spectrum of a capture.
#[derive(Debug, Clone)]
pub struct Spectrum {
    /// Sample rate, Hz.
    pub sample_rate: f64,
    /// Power per bin, bin 0 at -fs/2 (shifted), linear (|x|^2 units per bin).
    pub psd: Vec<f64>,
}

impl Spectrum {
    /// Welch estimate of `x`: Hann-windowed, non-overlapping segments of a power-of-two length
    /// giving about 15 kHz bins, averaged. None if `x` holds less than one segment.
    pub fn estimate(x: &[Complex32], fs: f64) -> Option<Self> {
        let n = ((fs / TARGET_BIN_HZ).round() as usize)
            .next_power_of_two()
            .max(64);
        if x.len() < n {
            return None;
        }
        let window: Vec<f32> = (0..n)
            .map(|i| (0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos()) as f32)
            .collect();
        let fft = FftPlanner::<f32>::new().plan_fft_forward(n);
        let mut acc = vec![0.0f64; n];
        let mut buf = vec![Complex32::default(); n];
        // One scratch for every segment: `process` would allocate and zero a new one each time.
        let mut scratch = vec![Complex32::default(); fft.get_inplace_scratch_len()];
        let segments = x.len() / n;
        for seg in x.chunks_exact(n) {
            for ((b, &v), &w) in buf.iter_mut().zip(seg).zip(&window) {
                *b = v * w;
            }
            fft.process_with_scratch(&mut buf, &mut scratch);
            for (a, b) in acc.iter_mut().zip(&buf) {
                *a += f64::from(b.norm_sqr());
            }
        }
        let mut psd = vec![0.0; n];
        for (k, a) in acc.iter().enumerate() {
            psd[(k + n / 2) % n] = a / segments as f64;
        }
        Some(Spectrum {
            sample_rate: fs,
            psd,
        })
    }

    /// The bin of baseband frequency `f` (Hz), clamped to the spectrum.
    fn bin(&self, f: f64) -> usize {
        let n = self.psd.len();
        let b = (f / self.sample_rate * n as f64 + (n / 2) as f64).round();
        b.clamp(0.0, (n - 1) as f64) as usize
    }

    /// Mean PSD over baseband frequencies [lo, hi] Hz.
    fn mean_over(&self, lo: f64, hi: f64) -> f64 {
        let (a, b) = (self.bin(lo), self.bin(hi));
        let s = &self.psd[a..=b.max(a)];
        s.iter().sum::<f64>() / s.len() as f64
    }
}

/// A span of occupied raster points, in units of 100 kHz (absolute frequency / 100 kHz), both ends
/// included.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    pub first: u32,
    pub last: u32,
}

/// The raster points whose central 6 RB lie inside the usable band of a capture centred at
/// `center_hz` with rate `fs`: (first, last) in 100 kHz units, None if there is none.
pub fn raster_span(center_hz: f64, fs: f64) -> Option<(u32, u32)> {
    let half = USABLE_FRACTION * 0.5 * fs - CENTRAL_HALF_WIDTH_HZ;
    let lo = ((center_hz - half) / RASTER_HZ).ceil();
    let hi = ((center_hz + half) / RASTER_HZ).floor();
    (half >= 0.0 && lo >= 1.0 && hi >= lo && hi <= f64::from(u32::MAX))
        .then_some((lo as u32, hi as u32))
}

/// The runs of occupied raster points of `spec` (a capture centred at `center_hz`). When the floor
/// cannot be told (every point within OCCUPIED_DB of it, as in a capture filled by one carrier),
/// the whole span is one run: the PSS decides.
pub fn occupied_runs(spec: &Spectrum, center_hz: f64) -> Vec<Run> {
    let Some((first, last)) = raster_span(center_hz, spec.sample_rate) else {
        return Vec::new();
    };
    let scores: Vec<f64> = (first..=last)
        .map(|r| {
            let f = f64::from(r) * RASTER_HZ - center_hz;
            spec.mean_over(f - CENTRAL_HALF_WIDTH_HZ, f + CENTRAL_HALF_WIDTH_HZ)
        })
        .collect();
    let mut sorted = scores.clone();
    sorted.sort_by(f64::total_cmp);
    let floor = sorted[((sorted.len() - 1) as f64 * FLOOR_QUANTILE) as usize];
    let theta = floor * 10f64.powf(OCCUPIED_DB / 10.0);
    let mut runs = Vec::new();
    let mut start: Option<u32> = None;
    for (i, &s) in scores.iter().enumerate() {
        let r = first + i as u32;
        match (s > theta, start) {
            (true, None) => start = Some(r),
            (false, Some(a)) => {
                runs.push(Run {
                    first: a,
                    last: r - 1,
                });
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        runs.push(Run { first: a, last });
    }
    if runs.is_empty() && sorted[sorted.len() - 1] > 0.0 {
        runs.push(Run { first, last });
    }
    runs
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    /// Noise plus a 1.08 MHz wide block of tones (a carrier's central 6 RB, 5 dB over the noise
    /// per bin) at +3.0 MHz: one run, centred within 100 kHz of it, and nothing elsewhere.
    #[test]
    fn finds_an_occupied_block_and_nothing_else() {
        let fs = 15.36e6;
        let center = 1_800.05e6;
        let n = (fs * 0.02) as usize;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let f0 = 1_803.1e6 - center;
        let tones: Vec<f64> = (-36..=36)
            .filter(|&k| k != 0)
            .map(|k| f0 + 15e3 * f64::from(k))
            .collect();
        // Per-bin noise power n_bins * sigma^2 / n...; set the tone power so each tone's bin is
        // ~5 dB above the noise in it: noise power per 15 kHz bin is 15e3 / fs of the total.
        let noise_per_bin = 15e3 / fs;
        let amp = (noise_per_bin * 10f64.powf(0.5)).sqrt();
        let x: Vec<Complex32> = (0..n)
            .map(|k| {
                let t = k as f64 / fs;
                let mut v = Complex32::new(
                    rng.sample::<f32, _>(StandardNormal) * std::f32::consts::FRAC_1_SQRT_2,
                    rng.sample::<f32, _>(StandardNormal) * std::f32::consts::FRAC_1_SQRT_2,
                );
                for (i, &f) in tones.iter().enumerate() {
                    let ph = 2.0 * std::f64::consts::PI * f * t + i as f64;
                    v += Complex32::from_polar(amp as f32, ph as f32);
                }
                v
            })
            .collect();
        let spec = Spectrum::estimate(&x, fs).unwrap();
        let runs = occupied_runs(&spec, center);
        assert_eq!(runs.len(), 1, "{runs:?}");
        let mid = f64::from(runs[0].first + runs[0].last) / 2.0 * RASTER_HZ;
        assert!((mid - 1_803.1e6).abs() <= 100e3, "run {:?}", runs[0]);
    }

    #[test]
    fn span_needs_room_for_the_central_6rb() {
        assert_eq!(raster_span(1815.3e6, 1.0e6), None);
        let (a, b) = raster_span(1815.3e6, 1.92e6).unwrap();
        assert!(a <= 18153 && b >= 18153, "{a}..{b}");
    }
}
