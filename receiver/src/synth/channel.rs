//! A cell's propagation channel as a function of time: the paths at transmit time t (delay, complex
//! gain), and their frequency response on the subcarriers of one OFDM symbol.
//!
//! Approximation (documented for the replay): the channel is constant over one OFDM symbol, evaluated at
//! the symbol's transmit time; within a symbol only the carrier rotation (CFO + Doppler) varies per
//! sample. A path's delay acts as a cyclic shift of the symbol, which is exact inside the receiver's FFT
//! window while the path's delay beyond the symbol's placement stays within the cyclic prefix; the engine
//! gives longer paths their own placement (see `engine`).

use crate::dsp::simd::dispatch;
use num_complex::Complex64;

/// One propagation path of a cell at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Path {
    /// Propagation delay from the transmitter to the capture's time scale, seconds (bulk delay included).
    pub delay_s: f64,
    /// Complex amplitude gain of the path (linear; 1 = the cell's reference power).
    pub gain: Complex64,
}

/// A channel: the paths of one cell as a function of the transmit time t (seconds on the capture's time
/// scale, 0 = the capture's first sample). Implementations may be expensive (ray tracing in the replay):
/// the engine calls `paths_at` once per OFDM symbol.
pub trait Channel: Send {
    /// Replaces `out` with the paths at time `t`. The earliest path comes first.
    fn paths_at(&mut self, t: f64, out: &mut Vec<Path>);
}

/// A fixed set of paths whose delays drift together at `delay_rate` (code Doppler: -v/c for a radial
/// speed v). The first path is the bulk (line-of-sight) path of unit gain; taps are relative to it.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticChannel {
    /// Bulk delay at t = 0, seconds.
    pub delay0_s: f64,
    /// Rate of change of every path's delay, s/s (dimensionless); -v/c, or -f_doppler/f_carrier.
    pub delay_rate: f64,
    /// Extra paths: (delay relative to the bulk path in seconds, >= 0; complex gain).
    pub taps: Vec<(f64, Complex64)>,
    /// When set, each path's gain carries its RF carrier phase exp(-j 2 pi f_c tau) at the carrier
    /// frequency f_c (Hz) for the static part of its delay; the drifting part is the Doppler that the
    /// cell's per-sample rotator applies, so it is not counted twice.
    pub carrier_hz: Option<f64>,
}

impl StaticChannel {
    /// A single path of unit gain at `delay0_s`.
    pub fn los(delay0_s: f64) -> Self {
        StaticChannel {
            delay0_s,
            delay_rate: 0.0,
            taps: Vec::new(),
            carrier_hz: None,
        }
    }
}

/// exp(-j 2 pi f tau), the phase a path of delay `tau` imposes at frequency `f`.
pub fn delay_phasor(f_hz: f64, tau_s: f64) -> Complex64 {
    // Reduce f*tau to its fractional part first: f_c * tau is ~1e4 cycles for a 2 km path at 2 GHz.
    let cycles = (f_hz * tau_s).rem_euclid(1.0);
    Complex64::from_polar(1.0, -std::f64::consts::TAU * cycles)
}

impl Channel for StaticChannel {
    fn paths_at(&mut self, t: f64, out: &mut Vec<Path>) {
        out.clear();
        let drift = self.delay_rate * t;
        let carrier = |tau: f64| match self.carrier_hz {
            Some(fc) => delay_phasor(fc, tau),
            None => Complex64::new(1.0, 0.0),
        };
        out.push(Path {
            delay_s: self.delay0_s + drift,
            gain: carrier(self.delay0_s),
        });
        for &(d, g) in &self.taps {
            out.push(Path {
                delay_s: self.delay0_s + d + drift,
                gain: g * carrier(self.delay0_s + d),
            });
        }
    }
}

/// Subcarriers per block of [`add_frequency_response`]: each path's phasor is exact (f64) at a block's
/// first subcarrier and reaches the rest of the block through a table of z^i, i < 16 (one f32 rounding
/// each, no error growth along the symbol). 16 keeps the per-path table (16 f64 steps) below the ~180
/// subcarriers of a 15 PRB symbol it serves.
const RESPONSE_BLOCK: usize = 16;

/// Adds the frequency response of paths with residual delays `terms` = [(delay in samples, gain)] to
/// `h` on the subcarrier frequency indices `freq_index` (in subcarrier spacings, from
/// `Numerology::subcarrier_freq_index`) of an FFT of size `fft_size`:
/// `H_k += sum g * exp(-j 2 pi f_k tau)` with f_k tau = freq_index * delay / fft_size.
///
/// Per path and contiguous run of subcarriers, the phasor g z^f (z = exp(-j 2 pi tau / N)) is stepped in
/// f64 by z^16 from block to block, and within a block multiplied in f32 by a table of z^i: a loop of
/// independent f32 multiply-adds that vectorises. Error per path: a few f32 ulp of |g| (< 1e-6 relative).
/// One sin/cos per path: a run that starts within 16 indices of where the previous one's stepping ended
/// (the two sides of DC) continues from there through the same table.
///
/// Through the receiver's SIMD dispatch (`dsp::simd`): the same loop built for AVX2 where the CPU has
/// it, the same values either way (no FMA contraction in Rust).
pub fn add_frequency_response(
    terms: &[(f64, Complex64)],
    freq_index: &[i64],
    fft_size: usize,
    h: &mut [num_complex::Complex32],
) {
    // SAFETY: `add_frequency_response_avx2`'s body is safe code.
    dispatch!(
        add_frequency_response_avx2(terms, freq_index, fft_size, h),
        add_frequency_response_body(terms, freq_index, fft_size, h)
    )
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn add_frequency_response_avx2(
    terms: &[(f64, Complex64)],
    freq_index: &[i64],
    fft_size: usize,
    h: &mut [num_complex::Complex32],
) {
    add_frequency_response_body(terms, freq_index, fft_size, h);
}

#[inline(always)]
fn add_frequency_response_body(
    terms: &[(f64, Complex64)],
    freq_index: &[i64],
    fft_size: usize,
    h: &mut [num_complex::Complex32],
) {
    debug_assert_eq!(freq_index.len(), h.len());
    let n = fft_size as f64;
    // The table as interleaved f32 pairs, twice: (re, im) of z^i and (-im, re), so that
    // g z^f z^i = Re(p) * A + Im(p) * B on interleaved (re, im) floats without shuffles.
    let mut ta = [0f32; 2 * RESPONSE_BLOCK];
    let mut tb = [0f32; 2 * RESPONSE_BLOCK];
    // The same powers in f64, for the hops between runs.
    let mut pow = [Complex64::new(1.0, 0.0); RESPONSE_BLOCK];
    let runs = contiguous_runs(freq_index);
    let flat: &mut [f32] = bytemuck::cast_slice_mut(h);
    for &(d, g) in terms {
        let z = Complex64::from_polar(1.0, -std::f64::consts::TAU * d / n);
        let mut w = Complex64::new(1.0, 0.0);
        for i in 0..RESPONSE_BLOCK {
            pow[i] = w;
            ta[2 * i] = w.re as f32;
            ta[2 * i + 1] = w.im as f32;
            tb[2 * i] = -w.im as f32;
            tb[2 * i + 1] = w.re as f32;
            w *= z;
        }
        let z_block = w;
        // Where the stepping stands: frequency index and g z^f there.
        let mut at: Option<(i64, Complex64)> = None;
        for run in runs.iter() {
            let hop = at.map(|(f, p)| (run.first_index - f, p));
            let mut ph = match hop {
                Some((dk, p)) if dk.unsigned_abs() < RESPONSE_BLOCK as u64 => {
                    // |dk| < 16 was just checked: the cast is exact.
                    let zk = pow[dk.unsigned_abs() as usize];
                    p * if dk < 0 { zk.conj() } else { zk }
                }
                _ => {
                    g * Complex64::from_polar(
                        1.0,
                        -std::f64::consts::TAU * (run.first_index as f64) * d / n,
                    )
                }
            };
            let span = &mut flat[2 * run.start..2 * (run.start + run.len)];
            let mut blocks = 0i64;
            for chunk in span.chunks_mut(2 * RESPONSE_BLOCK) {
                let (pr, pi) = (ph.re as f32, ph.im as f32);
                for ((x, &a), &b) in chunk.iter_mut().zip(&ta).zip(&tb) {
                    *x += pr * a + pi * b;
                }
                ph *= z_block;
                blocks += 1;
            }
            at = Some((run.first_index + blocks * RESPONSE_BLOCK as i64, ph));
        }
    }
}

/// A run of consecutive frequency indices: positions `start..start + len` of `freq_index`, the first
/// of them at frequency index `first_index`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Run {
    start: usize,
    len: usize,
    first_index: i64,
}

/// The runs of consecutive indices of `freq_index` (two for an LTE grid: below and above DC).
fn contiguous_runs(freq_index: &[i64]) -> Vec<Run> {
    let mut runs = Vec::with_capacity(2);
    let mut k = 0;
    while k < freq_index.len() {
        let mut end = k + 1;
        while end < freq_index.len() && freq_index[end] == freq_index[end - 1] + 1 {
            end += 1;
        }
        runs.push(Run {
            start: k,
            len: end - k,
            first_index: freq_index[k],
        });
        k = end;
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lte::{CyclicPrefix, Numerology};
    use num_complex::Complex32;

    #[test]
    fn stepped_response_matches_direct_evaluation() {
        let num = Numerology::new(25, CyclicPrefix::Normal).expect("standard");
        let fi: Vec<i64> = (0..num.n_sc())
            .map(|k| num.subcarrier_freq_index(k))
            .collect();
        let terms = [
            (0.25, Complex64::new(1.0, 0.0)),
            (9.7, Complex64::from_polar(0.5, 1.0)),
        ];
        let mut h = vec![Complex32::default(); fi.len()];
        add_frequency_response(&terms, &fi, num.fft_size, &mut h);
        for (k, &f) in fi.iter().enumerate() {
            let mut want = Complex64::default();
            for &(d, g) in &terms {
                want += g * Complex64::from_polar(
                    1.0,
                    -std::f64::consts::TAU * f as f64 * d / num.fft_size as f64,
                );
            }
            let got = Complex64::new(f64::from(h[k].re), f64::from(h[k].im));
            assert!((got - want).norm() < 1e-5, "k {k}: {got} vs {want}");
        }
    }

    #[test]
    fn forty_paths_match_direct_evaluation_to_1e_6_of_their_gains() {
        let num = Numerology::new(100, CyclicPrefix::Normal).expect("standard");
        let fi: Vec<i64> = (0..num.n_sc())
            .map(|k| num.subcarrier_freq_index(k))
            .collect();
        // Residual delays spread over the CP (0..144 samples at 2048), gains over 30 dB.
        let terms: Vec<(f64, Complex64)> = (0..40)
            .map(|i| {
                let d = (i as f64 * 3.617).rem_euclid(144.0);
                let g =
                    Complex64::from_polar(10f64.powf(-(i as f64) * 0.75 / 20.0), i as f64 * 2.3);
                (d, g)
            })
            .collect();
        let sum_gain: f64 = terms.iter().map(|t| t.1.norm()).sum();
        let mut h = vec![Complex32::default(); fi.len()];
        add_frequency_response(&terms, &fi, num.fft_size, &mut h);
        let mut worst = 0.0f64;
        for (k, &f) in fi.iter().enumerate() {
            let mut want = Complex64::default();
            for &(d, g) in &terms {
                let cycles = (f as f64 * d / num.fft_size as f64).rem_euclid(1.0);
                want += g * Complex64::from_polar(1.0, -std::f64::consts::TAU * cycles);
            }
            let got = Complex64::new(f64::from(h[k].re), f64::from(h[k].im));
            worst = worst.max((got - want).norm() / sum_gain);
        }
        assert!(worst < 1e-6, "worst error {worst} of the summed gains");
    }

    #[test]
    fn response_adds_to_what_is_there_and_handles_any_runs() {
        // Three runs, one of a single index, and a run longer than a block.
        let fi: Vec<i64> = (-40..-3).chain([7]).chain(20..45).collect();
        let terms = [
            (3.3, Complex64::new(0.0, 2.0)),
            (0.01, Complex64::new(-0.5, 0.1)),
        ];
        let mut h = vec![Complex32::new(1.0, -1.0); fi.len()];
        add_frequency_response(&terms, &fi, 128, &mut h);
        for (k, &f) in fi.iter().enumerate() {
            let mut want = Complex64::new(1.0, -1.0);
            for &(d, g) in &terms {
                want +=
                    g * Complex64::from_polar(1.0, -std::f64::consts::TAU * f as f64 * d / 128.0);
            }
            let got = Complex64::new(f64::from(h[k].re), f64::from(h[k].im));
            assert!((got - want).norm() < 1e-6, "k {k}: {got} vs {want}");
        }
    }

    #[test]
    fn static_channel_drifts_all_paths_and_keeps_static_carrier_phase() {
        let mut ch = StaticChannel {
            delay0_s: 1e-6,
            delay_rate: -1e-7,
            taps: vec![(300e-9, Complex64::new(0.5, 0.0))],
            carrier_hz: Some(1.955e9),
        };
        let mut p = Vec::new();
        ch.paths_at(2.0, &mut p);
        assert_eq!(p.len(), 2);
        assert!((p[0].delay_s - (1e-6 - 2e-7)).abs() < 1e-15);
        assert!((p[1].delay_s - (1.3e-6 - 2e-7)).abs() < 1e-15);
        let want = delay_phasor(1.955e9, 1.3e-6) * 0.5;
        assert!((p[1].gain - want).norm() < 1e-9);
    }
}
