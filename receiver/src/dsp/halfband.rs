//! Decimation by a power of two through a cascade of half-band FIR filters: a few multiplies per
//! input sample instead of a whole-capture FFT, for the standard LTE rates (2^k x 1.92 Msps).
//! Zero-phase (symmetric taps, centred): output sample m is at input time m * 2^k exactly.

use crate::dsp::simd::dispatch;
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

/// One half-band stage fed block by block: out[m] = x[2m] / 2 + sum_j h_j (x[2m - n_j] + x[2m + n_j]),
/// n_j = 2j + 1, with zeros outside the input. Each output is computed once all its inputs have
/// arrived, so a capture passes through the whole cascade block by block while the blocks are in
/// cache (a stage over the whole capture at a time reads and writes capture-sized buffers, larger
/// than the caches, and that bounded the channeliser).
#[derive(Debug, Clone)]
struct Stage {
    taps: Vec<f32>,
    /// The inputs from x[2m - reach] on, m the next output (zeros before the first input).
    buf: Vec<Complex32>,
    /// Gathered odd-offset inputs of one block of outputs (see `filter`).
    odd: Vec<Complex32>,
    /// Inputs received and outputs written so far.
    fed: usize,
    emitted: usize,
}

impl Stage {
    fn new(taps: Vec<f32>) -> Self {
        let reach = 2 * taps.len() - 1;
        Stage {
            taps,
            buf: vec![Complex32::default(); reach],
            odd: Vec::new(),
            fed: 0,
            emitted: 0,
        }
    }

    /// Farthest input from an output's centre that a tap reaches: n_j for the last j.
    fn reach(&self) -> usize {
        2 * self.taps.len() - 1
    }

    /// Appends to `out` every output (at most `limit`) whose inputs are all in `buf`.
    fn run(&mut self, out: &mut Vec<Complex32>, limit: usize) {
        let d = self.reach();
        let Some(ready) = self.buf.len().checked_sub(2 * d + 1) else {
            return;
        };
        let count = (ready / 2 + 1).min(limit);
        for b0 in (0..count).step_by(TAP_BLOCK) {
            let n = TAP_BLOCK.min(count - b0);
            filter(&self.buf[2 * b0..], n, &self.taps, &mut self.odd, out);
        }
        self.buf.drain(..2 * count);
        self.emitted += count;
    }

    /// After the last input: the outputs still owed, with zeros after the input.
    fn finish(&mut self, out: &mut Vec<Complex32>) {
        let owed = self.fed.div_ceil(2) - self.emitted;
        let pad = 2 * self.reach() + 1;
        self.buf.resize(self.buf.len() + pad, Complex32::default());
        self.run(out, owed);
    }
}

/// Appends `n` outputs of a stage with `taps` to `out`, `s[0]` being the input 2m - reach of the
/// first (m its index). Only odd offsets from a centre meet the taps: those inputs, s[0], s[2], ...,
/// are gathered into `odd` (small, it stays in the first-level cache), and each tap becomes one pass
/// over contiguous slices of it, which vectorises.
fn filter(
    s: &[Complex32],
    n: usize,
    taps: &[f32],
    odd: &mut Vec<Complex32>,
    out: &mut Vec<Complex32>,
) {
    let t = taps.len();
    let d = 2 * t - 1;
    let at = out.len();
    // odd[i] = x[2 (m + i - t) + 1] for the first output m: x[2m - n_j] = odd[i - j - 1 + t] and
    // x[2m + n_j] = odd[i + j + t] for output m + i. Pairs, not a stepped iterator: they vectorise.
    let (centres, _) = s[d..d + 2 * n].as_chunks::<2>();
    out.extend(centres.iter().map(|p| p[0] * 0.5));
    let (pairs, _) = s[..2 * (n + d - 1)].as_chunks::<2>();
    odd.clear();
    odd.extend(pairs.iter().map(|p| p[0]));
    odd.push(s[2 * (n + d - 1)]);
    apply_taps(
        bytemuck::cast_slice_mut(&mut out[at..]),
        bytemuck::cast_slice(odd),
        taps,
    );
}

/// One half-band stage over a whole input (the same values as `Stage` fed block by block): out[m] =
/// x[2m] / 2 + sum_j h_j (x[2m - n_j] + x[2m + n_j]), n_j = 2j + 1, with zeros outside the input.
/// Only odd-indexed inputs meet the taps, so they are gathered (zero-padded) block by block into a
/// small buffer that stays in cache, and each tap becomes one pass over contiguous slices of it,
/// which vectorises. No copy of the input is made (a `Stage` copies what it is fed).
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

/// Outputs per block of `filter`: the block of `out` and its gathered inputs (2 x 16 KiB) stay in
/// the first-level cache while all taps pass over them.
const TAP_BLOCK: usize = 2048;

/// out[i] += h_j (odd[i + 2 (t - j - 1)] + odd[i + 2 (t + j)]) for every tap j, on the interleaved
/// floats of complex values (a real tap scales both parts alike).
fn apply_taps(out: &mut [f32], odd: &[f32], taps: &[f32]) {
    // SAFETY: `apply_taps_avx2`'s body is safe code.
    dispatch!(
        apply_taps_avx2(out, odd, taps),
        apply_taps_body(out, odd, taps)
    )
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

/// Decimation by 2^k through the half-band cascade, fed block by block (`push`, `push_with`), with
/// +-passband kept flat (ripple 0.003 dB) and everything that would alias into it attenuated by
/// 70 dB. The output, zero-phase, is the same whatever the blocks: output m is at input time m 2^k.
#[derive(Debug, Clone)]
pub struct HalfbandDecimator {
    stages: Vec<Stage>,
    out: Vec<Complex32>,
}

impl HalfbandDecimator {
    /// The cascade from `fs_in` down by 2^`stages`, keeping +-`passband_hz` (stages = 0: a copy).
    pub fn new(fs_in: f64, stages: u32, passband_hz: f64) -> Result<Self> {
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
                format!(
                    "passband {passband_hz} Hz must lie within half the output rate {fs_out} Hz"
                ),
            ));
        }
        // Everything above fs/2 - passband at a stage's input would fold into the passband.
        let stages = (0..stages)
            .map(|k| Stage::new(halfband_taps(passband_hz / (fs_in / f64::from(1u32 << k)))))
            .collect();
        Ok(HalfbandDecimator {
            stages,
            out: Vec::new(),
        })
    }

    /// Makes room for the outputs of `n_in` inputs in all: one allocation of the final size (an
    /// output grown by doubling reallocates, and each new block of memory is page-faulted in).
    pub fn reserve(&mut self, n_in: usize) {
        let want = n_in >> self.stages.len();
        self.out.reserve(want.saturating_sub(self.out.len()));
    }

    /// Feeds the next `x.len()` input samples.
    pub fn push(&mut self, x: &[Complex32]) {
        self.push_with(x, |_| {});
    }

    /// Feeds the next `x.len()` input samples as `turn` changes them in place once copied (so that
    /// a caller mixing the capture does so in the first stage's buffer, while it is in cache).
    pub fn push_with(&mut self, x: &[Complex32], turn: impl FnOnce(&mut [Complex32])) {
        let Some(first) = self.stages.first_mut() else {
            let at = self.out.len();
            self.out.extend_from_slice(x);
            turn(&mut self.out[at..]);
            return;
        };
        let at = first.buf.len();
        first.buf.extend_from_slice(x);
        turn(&mut first.buf[at..]);
        first.fed += x.len();
        self.flow(false);
    }

    /// The outputs after the last input: floor(n / 2^k) of them for n inputs.
    pub fn finish(mut self) -> Vec<Complex32> {
        self.flow(true);
        let n_in = self.stages.first().map_or(self.out.len(), |s| s.fed);
        self.out.truncate(n_in >> self.stages.len());
        self.out
    }

    /// Runs every stage on what it holds, each feeding the next; `last`: flushes them in order.
    fn flow(&mut self, last: bool) {
        for k in 0..self.stages.len() {
            let (head, tail) = self.stages.split_at_mut(k + 1);
            let stage = &mut head[k];
            let (dst, fed) = match tail.first_mut() {
                Some(next) => (&mut next.buf, Some(&mut next.fed)),
                None => (&mut self.out, None),
            };
            let before = dst.len();
            if last {
                stage.finish(dst);
            } else {
                stage.run(dst, usize::MAX);
            }
            if let Some(fed) = fed {
                *fed += dst.len() - before;
            }
        }
    }
}

/// Decimates `x` by 2^`stages` (the values of `HalfbandDecimator`), each stage over the whole
/// input at once: for inputs that fit the last-level cache (the acquisition's 40 ms at 7.68 Msps is
/// 2.4 MB) this reads no more memory than the block-by-block cascade and copies nothing. Its
/// capture-sized outputs also keep glibc's allocator from returning memory to the system between
/// the acquisition's capture-sized temporaries (its dynamic mmap threshold follows the largest
/// block freed): fed block by block, the 7.68 Msps acquisition took ~540 page faults per run, 1.2 ms
/// of its 5.4 (measured with `perf stat -e page-faults`, acquire_speed), against 5 this way.
/// The output has floor(len / 2^stages) samples.
pub fn decimate_pow2(
    x: &[Complex32],
    fs_in: f64,
    stages: u32,
    passband_hz: f64,
) -> Result<Vec<Complex32>> {
    let d = HalfbandDecimator::new(fs_in, stages, passband_hz)?;
    let Some((first, rest)) = d.stages.split_first() else {
        return Ok(x.to_vec());
    };
    let mut y = decimate_once(x, &first.taps);
    for s in rest {
        y = decimate_once(&y, &s.taps);
    }
    y.truncate(x.len() >> stages);
    Ok(y)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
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

    fn signal(n: usize) -> Vec<Complex32> {
        (0..n)
            .map(|i| {
                let t = i as f32 * 0.377;
                Complex32::new(t.sin() + 0.1 * (3.1 * t).cos(), (1.3 * t).cos())
            })
            .collect()
    }

    /// The blocked, vectorised stage (AVX2 where the CPU has it), fed in blocks shorter and longer
    /// than its reach and than TAP_BLOCK, against the defining sum evaluated directly, with an odd
    /// input length: ceil(n / 2) outputs.
    #[test]
    fn streamed_stage_matches_the_direct_sum() {
        let taps = halfband_taps(640e3 / 3.84e6);
        let n = 2 * TAP_BLOCK + 1_001;
        let x = signal(n);
        let mut stage = Stage::new(taps.clone());
        let mut y = Vec::new();
        let mut fed = 0;
        for len in [1, 3, 2, 7, 100, 3 * TAP_BLOCK].into_iter().cycle() {
            let chunk = &x[fed..(fed + len).min(n)];
            stage.buf.extend_from_slice(chunk);
            stage.fed += chunk.len();
            fed += chunk.len();
            stage.run(&mut y, usize::MAX);
            if fed == n {
                break;
            }
        }
        stage.finish(&mut y);
        assert_eq!(y.len(), n.div_ceil(2));
        for (m, v) in y.iter().enumerate() {
            let want = direct_sum(&x, &taps, m);
            assert!((v - want).norm() < 1e-5, "m {m}: {v} vs {want}");
        }
    }

    /// Output m of a stage with `taps` on `x` by its definition, zeros outside the input.
    fn direct_sum(x: &[Complex32], taps: &[f32], m: usize) -> Complex32 {
        let at = |k: i64| usize::try_from(k).ok().and_then(|k| x.get(k)).copied();
        let mut want = x[2 * m] * 0.5;
        for (j, &h) in taps.iter().enumerate() {
            let d = 2 * j as i64 + 1;
            let a = at(2 * m as i64 - d).unwrap_or_default();
            let b = at(2 * m as i64 + d).unwrap_or_default();
            want += (a + b) * h;
        }
        want
    }

    /// The blocked, vectorised stage (AVX2 where the CPU has it) against the defining sum evaluated
    /// directly, across block boundaries and with an odd input length.
    #[test]
    fn blocked_stage_matches_the_direct_sum() {
        let taps = halfband_taps(640e3 / 3.84e6);
        let n = 2 * TAP_BLOCK + 1_001;
        let x = signal(n);
        let y = decimate_once(&x, &taps);
        assert_eq!(y.len(), n.div_ceil(2));
        for (m, v) in y.iter().enumerate() {
            let want = direct_sum(&x, &taps, m);
            assert!((v - want).norm() < 1e-5, "m {m}: {v} vs {want}");
        }
    }

    /// The cascade's output does not depend on how its input is split into blocks: irregular blocks
    /// through `push_with` give exactly the values of `decimate_pow2` (each stage over the whole
    /// input), floor(n / 16) of them.
    #[test]
    fn cascade_output_is_independent_of_the_blocks() {
        let n = 100_000 + 12_345;
        let x = signal(n);
        let whole = decimate_pow2(&x, 30.72e6, 4, 640e3).unwrap();
        assert_eq!(whole.len(), n / 16);
        let mut d = HalfbandDecimator::new(30.72e6, 4, 640e3).unwrap();
        let mut fed = 0;
        for len in [5, 1, 40_000, 17, 999].into_iter().cycle() {
            let chunk = &x[fed..(fed + len).min(n)];
            d.push_with(chunk, |_| {});
            fed += chunk.len();
            if fed == n {
                break;
            }
        }
        assert_eq!(d.finish(), whole);
        let copy = decimate_pow2(&x[..1_000], 1.92e6, 0, 640e3).unwrap();
        assert_eq!(copy, x[..1_000]);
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
