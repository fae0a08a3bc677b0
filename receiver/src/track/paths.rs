//! First-arriving-path delay from CRS channel estimates over the full bandwidth: the channel frequency
//! response of every CRS symbol, paths found one by one (CLEAN) on the power delay profile and refined
//! jointly, and the earliest significant path taken: not the strongest, which multipath may be.

use crate::Complex32;

/// At most this many paths are fitted: the LOS and the two strongest echoes capture the bias that
/// matters at LTE bandwidths (the paper's Section III.B reasons with the first reflection only).
pub const MAX_PATHS: usize = 3;
/// A path counts as the first arriving one only if its power is at least this fraction of the
/// strongest's (-12 dB): weaker early "paths" are mostly sidelobes or noise.
pub const FIRST_PATH_MIN_REL: f64 = 0.063;
/// Coordinate-descent sweeps of the joint path refinement.
const REFINE_SWEEPS: usize = 4;
/// Golden-section iterations of each one-dimensional delay refinement (window / 1.6^n).
const GOLDEN_ITERS: usize = 24;

/// The CRS least-squares estimates of one OFDM symbol: (frequency index in subcarrier spacings,
/// received * conj(pilot)).
pub type Cfr = Vec<(f64, Complex32)>;

/// One fitted path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathEstimate {
    /// Delay relative to the FFT window start, samples at the FFT's rate.
    pub delay: f64,
    /// Mean power per pilot over the symbols.
    pub power: f64,
}

/// The outcome of the delay estimation.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayEstimate {
    /// The first arriving path's delay, samples.
    pub first_path: f64,
    /// The strongest path's delay, samples.
    pub strongest: f64,
    /// All fitted paths, earliest first.
    pub paths: Vec<PathEstimate>,
    /// Noise variance per pilot after removing the fitted paths.
    pub noise_var: f64,
    /// Pilot SNR summed over all pilots of all symbols (linear): the delay estimate's information.
    pub total_snr: f64,
    /// RMS frequency spread of the pilots, in subcarrier spacings (for the Cramer-Rao bound).
    pub rms_freq: f64,
}

/// Per-symbol complex amplitude of a path at `delay` (samples, N-point FFT), from residual `cfr`.
fn amplitude(cfr: &Cfr, n_fft: f64, delay: f64) -> Complex32 {
    let w = 2.0 * std::f64::consts::PI * delay / n_fft;
    let s: Complex32 = cfr
        .iter()
        .map(|&(f, z)| z * Complex32::from_polar(1.0, (w * f) as f32))
        .sum();
    s / cfr.len().max(1) as f32
}

fn energy(symbols: &[Cfr], n_fft: f64, delay: f64) -> f64 {
    symbols
        .iter()
        .map(|s| f64::from(amplitude(s, n_fft, delay).norm_sqr()))
        .sum()
}

fn subtract(symbols: &mut [Cfr], n_fft: f64, delay: f64, amps: &[Complex32], sign: f32) {
    let w = 2.0 * std::f64::consts::PI * delay / n_fft;
    for (s, &a) in symbols.iter_mut().zip(amps) {
        for (f, z) in s.iter_mut() {
            *z -= a * Complex32::from_polar(sign, -(w * *f) as f32);
        }
    }
}

/// Maximises the energy over [lo, hi] by a grid of `grid` points and golden-section refinement.
fn argmax(symbols: &[Cfr], n_fft: f64, lo: f64, hi: f64, grid: usize) -> f64 {
    let step = (hi - lo) / grid.max(1) as f64;
    let mut best = lo;
    let mut best_e = f64::MIN;
    for i in 0..=grid {
        let t = lo + i as f64 * step;
        let e = energy(symbols, n_fft, t);
        if e > best_e {
            best_e = e;
            best = t;
        }
    }
    let (mut a, mut b) = ((best - step).max(lo), (best + step).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut ec, mut ed) = (energy(symbols, n_fft, c), energy(symbols, n_fft, d));
    for _ in 0..GOLDEN_ITERS {
        if ec > ed {
            b = d;
            d = c;
            ed = ec;
            c = b - g * (b - a);
            ec = energy(symbols, n_fft, c);
        } else {
            a = c;
            c = d;
            ec = ed;
            d = a + g * (b - a);
            ed = energy(symbols, n_fft, d);
        }
    }
    0.5 * (a + b)
}

/// Estimates the paths in `symbols` (the CFRs of several OFDM symbols of one cell, all with the same
/// FFT window timing) over delays `[lo, hi]` samples of an `n_fft`-point FFT. Paths are coherent within
/// a symbol and combined in power across symbols (each symbol keeps its own carrier phase).
/// `min_snr`: a path is accepted only if its summed pilot SNR exceeds this.
pub fn estimate_paths(
    symbols: &[Cfr],
    n_fft: f64,
    lo: f64,
    hi: f64,
    min_snr: f64,
) -> Option<DelayEstimate> {
    let n_pilots: usize = symbols.iter().map(Vec::len).sum();
    if n_pilots == 0 || hi <= lo {
        return None;
    }
    let rms_freq = {
        let all: Vec<f64> = symbols.iter().flatten().map(|p| p.0).collect();
        let mean = all.iter().sum::<f64>() / all.len() as f64;
        (all.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / all.len() as f64).sqrt()
    };
    // The delay resolution is about N / (pilot span); a grid 4x finer than that is dense enough for
    // the golden-section step to land on the right lobe.
    let span = 2.0 * rms_freq * 3f64.sqrt();
    let grid = (((hi - lo) * span / n_fft) * 4.0).ceil().max(8.0) as usize;
    let mut resid: Vec<Cfr> = symbols.to_vec();
    let mut delays: Vec<f64> = Vec::new();
    let mut amps: Vec<Vec<Complex32>> = Vec::new();
    let total_e: f64 = symbols
        .iter()
        .flatten()
        .map(|p| f64::from(p.1.norm_sqr()))
        .sum::<f64>();
    for _ in 0..MAX_PATHS {
        let t = argmax(&resid, n_fft, lo, hi, grid);
        let a: Vec<Complex32> = resid.iter().map(|s| amplitude(s, n_fft, t)).collect();
        let p_energy: f64 = a.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>()
            * (n_pilots as f64 / symbols.len() as f64);
        // Stop once a new "path" holds under 1% of the energy (noise or sidelobe residue).
        if !delays.is_empty() && p_energy < 0.01 * total_e {
            break;
        }
        subtract(&mut resid, n_fft, t, &a, 1.0);
        delays.push(t);
        amps.push(a);
    }
    // Joint refinement: each path re-fitted with the others removed.
    for _ in 0..REFINE_SWEEPS {
        for i in 0..delays.len() {
            subtract(&mut resid, n_fft, delays[i], &amps[i], -1.0);
            let w = (n_fft / span).max(0.25);
            let t = argmax(
                &resid,
                n_fft,
                (delays[i] - w).max(lo),
                (delays[i] + w).min(hi),
                16,
            );
            let a: Vec<Complex32> = resid.iter().map(|s| amplitude(s, n_fft, t)).collect();
            subtract(&mut resid, n_fft, t, &a, 1.0);
            delays[i] = t;
            amps[i] = a;
        }
    }
    let noise_var = resid
        .iter()
        .flatten()
        .map(|p| f64::from(p.1.norm_sqr()))
        .sum::<f64>()
        / (n_pilots.saturating_sub(delays.len() * symbols.len())).max(1) as f64;
    let mut paths: Vec<PathEstimate> = delays
        .iter()
        .zip(&amps)
        .map(|(&d, a)| PathEstimate {
            delay: d,
            power: a.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / a.len().max(1) as f64,
        })
        .collect();
    paths.sort_by(|a, b| a.delay.total_cmp(&b.delay));
    let strongest = paths
        .iter()
        .max_by(|a, b| a.power.total_cmp(&b.power))
        .copied()?;
    let total_snr = strongest.power * n_pilots as f64 / noise_var.max(1e-30);
    if total_snr < min_snr {
        return None;
    }
    // The earliest path that is strong against both the strongest one and the noise.
    let first = paths
        .iter()
        .find(|p| {
            p.power >= FIRST_PATH_MIN_REL * strongest.power
                && p.power * n_pilots as f64 / noise_var.max(1e-30) >= min_snr
        })
        .copied()
        .unwrap_or(strongest);
    Some(DelayEstimate {
        first_path: first.delay,
        strongest: strongest.delay,
        paths,
        noise_var,
        total_snr,
        rms_freq,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfr(paths: &[(f64, f32, f32)], n_fft: f64, n_rb: i64) -> Cfr {
        let half = 6 * n_rb;
        (-half..=half)
            .step_by(3)
            .filter(|&f| f != 0)
            .map(|f| {
                let z: Complex32 = paths
                    .iter()
                    .map(|&(d, g, ph)| {
                        let w = -2.0 * std::f64::consts::PI * f as f64 * d / n_fft;
                        Complex32::from_polar(g, ph + w as f32)
                    })
                    .sum();
                (f as f64, z)
            })
            .collect()
    }

    #[test]
    fn single_path_delay_is_exact() {
        let s = cfr(&[(3.3, 1.0, 0.2)], 512.0, 25);
        let e = estimate_paths(&[s], 512.0, -8.0, 8.0, 10.0).expect("found");
        assert!((e.first_path - 3.3).abs() < 1e-3, "{e:?}");
    }

    #[test]
    fn first_path_not_the_strongest() {
        // 100 PRB at 30.72 Msps: an echo 0.8x as strong? No: echo stronger than the LOS, 5 samples later.
        let s = cfr(&[(1.0, 0.6, 0.0), (6.0, 1.0, 1.0)], 2048.0, 100);
        let e = estimate_paths(&[s], 2048.0, -10.0, 20.0, 10.0).expect("found");
        assert!((e.first_path - 1.0).abs() < 0.05, "{e:?}");
        assert!((e.strongest - 6.0).abs() < 0.05, "{e:?}");
    }
}
