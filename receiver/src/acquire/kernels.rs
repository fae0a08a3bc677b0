//! The inner loops of acquisition (PSS spectrum products, |.|^2 sums, dot products, rotation, argmax):
//! AVX2/FMA versions chosen at run time on x86_64 through `dsp::simd::dispatch!`, portable ones
//! elsewhere. Contract (the one of `dsp::simd`, with a tolerance): products, sums and rotations agree
//! to a relative 1e-5, the 128-term matched filter to 1e-4; the argmax and the stored norms exactly.
#![allow(unsafe_code)]

use crate::dsp::simd::dispatch;
use crate::Complex32;

/// out[i] = a[i] * b[i] (complex), over the shortest of the three.
pub fn mul_into(out: &mut [Complex32], a: &[Complex32], b: &[Complex32]) {
    let n = out.len().min(a.len()).min(b.len());
    let (out, a, b) = (&mut out[..n], &a[..n], &b[..n]);
    // SAFETY: the slices have equal lengths.
    dispatch!(x86::mul_into(out, a, b), mul_into_scalar(out, a, b))
}

fn mul_into_scalar(out: &mut [Complex32], a: &[Complex32], b: &[Complex32]) {
    for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
        *o = x * y;
    }
}

/// acc[i] += |c[i]|^2, over the shorter of the two.
pub fn accumulate_norm_sqr(acc: &mut [f32], c: &[Complex32]) {
    let n = acc.len().min(c.len());
    let (acc, c) = (&mut acc[..n], &c[..n]);
    // SAFETY: the slices have equal lengths.
    dispatch!(
        x86::accumulate_norm_sqr::<true>(acc, c),
        accumulate_norm_sqr_scalar(acc, c)
    )
}

/// out[i] = |c[i]|^2, over the shorter of the two: `accumulate_norm_sqr` onto zeros (the same
/// values) without reading them, for the first of a series of sums.
pub fn norm_sqr_into(out: &mut [f32], c: &[Complex32]) {
    let n = out.len().min(c.len());
    let (out, c) = (&mut out[..n], &c[..n]);
    // SAFETY: the slices have equal lengths.
    dispatch!(x86::accumulate_norm_sqr::<false>(out, c), {
        for (o, v) in out.iter_mut().zip(c) {
            *o = 0.0 + v.norm_sqr();
        }
    })
}

fn accumulate_norm_sqr_scalar(acc: &mut [f32], c: &[Complex32]) {
    for (a, v) in acc.iter_mut().zip(c) {
        *a += v.norm_sqr();
    }
}

/// sum_i conj(a[i]) b[i], over the shorter of the two.
pub fn conj_dot(a: &[Complex32], b: &[Complex32]) -> Complex32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    // SAFETY: the slices have equal lengths.
    dispatch!(
        x86::conj_dot(a, b),
        a.iter().zip(b).map(|(x, y)| x.conj() * y).sum()
    )
}

/// y[i] -= r[i] g, over the shorter of the two.
pub fn sub_scaled(y: &mut [Complex32], r: &[Complex32], g: Complex32) {
    let n = y.len().min(r.len());
    let (y, r) = (&mut y[..n], &r[..n]);
    // SAFETY: the slices have equal lengths.
    dispatch!(x86::sub_scaled(y, r, g), {
        for (v, x) in y.iter_mut().zip(r) {
            *v -= x * g;
        }
    })
}

/// For every i < best.len(): the largest of rows[k * stride + i] over k < n_rows that exceeds 0 into
/// best[i], and the first k that has it into best_k[i] (0 and 0 if none exceeds 0): the best carrier
/// offset of each lag.
pub fn argmax_rows(
    rows: &[f32],
    stride: usize,
    n_rows: usize,
    best: &mut [f32],
    best_k: &mut [u32],
) {
    let width = best.len().min(best_k.len()).min(stride);
    let n_rows = n_rows.min(rows.len().checked_div(stride).unwrap_or(0));
    let (best, best_k) = (&mut best[..width], &mut best_k[..width]);
    // SAFETY: every row k < n_rows has `width` <= stride values within `rows`.
    dispatch!(
        x86::argmax_rows(rows, stride, n_rows, best, best_k),
        argmax_rows_scalar(rows, stride, n_rows, best, best_k)
    )
}

fn argmax_rows_scalar(
    rows: &[f32],
    stride: usize,
    n_rows: usize,
    best: &mut [f32],
    best_k: &mut [u32],
) {
    best.fill(0.0);
    best_k.fill(0);
    for (k, row) in rows.chunks_exact(stride).take(n_rows).enumerate() {
        for ((b, bk), &v) in best.iter_mut().zip(best_k.iter_mut()).zip(row) {
            if v > *b {
                *b = v;
                *bk = k as u32;
            }
        }
    }
}

/// Samples per exactly computed phasor in `rotate`: as in `dsp::rotate`, the recurrence restarts
/// from exact phasors every block, so its f32 error (~1e-7 per step) cannot build up.
const ROTATE_BLOCK: usize = 1024;

/// Multiplies x[n] by exp(j (phase0 + 2 pi f n / fs)) in place: `dsp::rotate::rotate_in_place`,
/// four samples per step on AVX2.
pub fn rotate(x: &mut [Complex32], freq_hz: f64, fs: f64, phase0: f64) {
    // SAFETY: nothing beyond the CPU features.
    dispatch!(x86::rotate(x, 0, freq_hz, fs, phase0), {
        // The end phase the portable rotation returns is not needed here.
        let _ = crate::dsp::rotate::rotate_in_place(x, freq_hz, fs, phase0);
    })
}

/// `x` turned as `rotate` turns it, into a new vector in one pass: each block is copied and turned
/// while in cache (a copy of the whole capture, then a rotation pass over it, read it twice). The
/// same values as copying then rotating: every block restarts from the same exact phase.
pub fn rotated(x: &[Complex32], freq_hz: f64, fs: f64, phase0: f64) -> Vec<Complex32> {
    let mut out = Vec::with_capacity(x.len());
    for block in x.chunks(ROTATE_BLOCK) {
        let at = out.len();
        out.extend_from_slice(block);
        rotate_from(&mut out[at..], at, freq_hz, fs, phase0);
    }
    out
}

/// Samples `first..first + x.len()` of a sequence, turned in place as `rotate` turns the whole
/// sequence: for `first` a multiple of ROTATE_BLOCK (`ROTATE_ALIGN`), exactly the values of
/// `rotated`, so that a caller may turn a capture block by block (the phase restarts at the same
/// samples from the same exact values).
pub fn rotate_from(x: &mut [Complex32], first: usize, freq_hz: f64, fs: f64, phase0: f64) {
    // SAFETY: nothing beyond the CPU features.
    dispatch!(x86::rotate(x, first, freq_hz, fs, phase0), {
        let w = 2.0 * std::f64::consts::PI * freq_hz / fs;
        for (bi, block) in x.chunks_mut(ROTATE_BLOCK).enumerate() {
            rotate(
                block,
                freq_hz,
                fs,
                phase0 + w * (first + bi * ROTATE_BLOCK) as f64,
            );
        }
    })
}

/// The alignment of block starts at which `rotate_from` gives exactly the values of `rotated`.
pub const ROTATE_ALIGN: usize = ROTATE_BLOCK;

/// Length of the templates `dot_norm_sqr` takes: one PSS symbol body at 1.92 Msps.
pub const DOT_LEN: usize = 128;

/// |sum_m y[m] t[m]|^2 (t already conjugated): the matched-filter output of one lag.
pub fn dot_norm_sqr(y: &[Complex32; DOT_LEN], t: &[Complex32; DOT_LEN]) -> f32 {
    // SAFETY: nothing beyond the CPU features.
    dispatch!(x86::dot_norm_sqr(y, t), dot_norm_sqr_scalar(y, t))
}

fn dot_norm_sqr_scalar(y: &[Complex32; DOT_LEN], t: &[Complex32; DOT_LEN]) -> f32 {
    y.iter()
        .zip(t)
        .map(|(a, b)| a * b)
        .sum::<Complex32>()
        .norm_sqr()
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{DOT_LEN, ROTATE_BLOCK};
    use crate::Complex32;
    use std::arch::x86_64::*;

    /// Complex products four at a time: (ar br - ai bi, ai br + ar bi) by one multiply of the
    /// swapped a with the duplicated b.im and one fused multiply-add/subtract with the duplicated b.re.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn mul_into(out: &mut [Complex32], a: &[Complex32], b: &[Complex32]) {
        let n = out.len().min(a.len()).min(b.len());
        let quads = n / 4;
        let (pa, pb, po) = (
            a.as_ptr().cast::<f32>(),
            b.as_ptr().cast::<f32>(),
            out.as_mut_ptr().cast::<f32>(),
        );
        for q in 0..quads {
            // SAFETY: 4 q + 4 <= n complex values, i.e. 8 floats from 8 q, lie within each slice
            // (Complex32 is two f32, repr(C)); unaligned loads and stores.
            unsafe {
                let va = _mm256_loadu_ps(pa.add(8 * q));
                let vb = _mm256_loadu_ps(pb.add(8 * q));
                let br = _mm256_moveldup_ps(vb);
                let bi = _mm256_movehdup_ps(vb);
                let swapped = _mm256_permute_ps(va, 0b10_11_00_01);
                let r = _mm256_fmaddsub_ps(va, br, _mm256_mul_ps(swapped, bi));
                _mm256_storeu_ps(po.add(8 * q), r);
            }
        }
        for i in 4 * quads..n {
            out[i] = a[i] * b[i];
        }
    }

    /// |c|^2 of eight values per step: squares, pairwise horizontal sums (which interleave the two
    /// 128-bit lanes), and a 64-bit permutation back to the natural order.
    /// With ADD false the sums are stored instead of added (what adding them to zeros gives).
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn accumulate_norm_sqr<const ADD: bool>(acc: &mut [f32], c: &[Complex32]) {
        let n = acc.len().min(c.len());
        let octs = n / 8;
        let (pc, pa) = (c.as_ptr().cast::<f32>(), acc.as_mut_ptr());
        for o in 0..octs {
            // SAFETY: 8 o + 8 <= n: 16 floats of c from 16 o and 8 floats of acc from 8 o are in
            // bounds; unaligned loads and stores.
            unsafe {
                let v0 = _mm256_loadu_ps(pc.add(16 * o));
                let v1 = _mm256_loadu_ps(pc.add(16 * o + 8));
                let h = _mm256_hadd_ps(_mm256_mul_ps(v0, v0), _mm256_mul_ps(v1, v1));
                let ordered =
                    _mm256_castpd_ps(_mm256_permute4x64_pd(_mm256_castps_pd(h), 0b11_01_10_00));
                let s = if ADD {
                    _mm256_add_ps(_mm256_loadu_ps(pa.add(8 * o)), ordered)
                } else {
                    ordered
                };
                _mm256_storeu_ps(pa.add(8 * o), s);
            }
        }
        for i in 8 * octs..n {
            acc[i] = if ADD { acc[i] } else { 0.0 } + c[i].norm_sqr();
        }
    }

    /// Complex products of four values by four phasors. Four such phasor vectors (16 consecutive
    /// samples) advance side by side by sixteen samples' turn: one chain of dependent products
    /// would bound the loop by their latency (~3x slower, measured), not by its throughput. The
    /// recurrence restarts every ROTATE_BLOCK samples of `x` from the exact phase of that sample in
    /// the whole sequence (`x` being its samples from `first` on).
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn rotate(x: &mut [Complex32], first: usize, freq_hz: f64, fs: f64, phase0: f64) {
        let w = 2.0 * std::f64::consts::PI * freq_hz / fs;
        let (s4, c4) = ((4.0 * w) as f32).sin_cos();
        let (s16, c16) = ((16.0 * w) as f32).sin_cos();
        let step4 = [c4, s4, c4, s4, c4, s4, c4, s4];
        let step16 = [c16, s16, c16, s16, c16, s16, c16, s16];
        for (bi, block) in x.chunks_mut(ROTATE_BLOCK).enumerate() {
            let start = phase0 + w * (first + bi * ROTATE_BLOCK) as f64;
            let mut ph = [0.0f32; 8];
            for k in 0..4 {
                let (s, c) =
                    ((start + w * k as f64).rem_euclid(std::f64::consts::TAU) as f32).sin_cos();
                ph[2 * k] = c;
                ph[2 * k + 1] = s;
            }
            let quads = block.len() / 4;
            let groups = quads / 4;
            let px = block.as_mut_ptr().cast::<f32>();
            // SAFETY: `ph`, `step4` and `step16` hold 8 floats each; the quads 4 g .. 4 g + 3 of a
            // group (g < groups) and the remaining quads (< quads) hold 8 floats each from 8 q, with
            // 4 q + 4 <= block.len() complex values; unaligned loads and stores.
            unsafe {
                let mul = |v: __m256, p: __m256| {
                    let (pr, pi) = (_mm256_moveldup_ps(p), _mm256_movehdup_ps(p));
                    _mm256_fmaddsub_ps(
                        v,
                        pr,
                        _mm256_mul_ps(_mm256_permute_ps(v, 0b10_11_00_01), pi),
                    )
                };
                let v4 = _mm256_loadu_ps(step4.as_ptr());
                let v16 = _mm256_loadu_ps(step16.as_ptr());
                let mut p = [_mm256_loadu_ps(ph.as_ptr()); 4];
                for j in 1..4 {
                    p[j] = mul(p[j - 1], v4);
                }
                for g in 0..groups {
                    for (j, pj) in p.iter_mut().enumerate() {
                        let at = px.add(8 * (4 * g + j));
                        _mm256_storeu_ps(at, mul(_mm256_loadu_ps(at), *pj));
                        *pj = mul(*pj, v16);
                    }
                }
                // Fewer than four quads left: the chains hold the phasors of the next quads.
                let rem = quads - 4 * groups;
                for (j, pj) in p.iter().enumerate().take(rem) {
                    let at = px.add(8 * (4 * groups + j));
                    _mm256_storeu_ps(at, mul(_mm256_loadu_ps(at), *pj));
                }
                _mm256_storeu_ps(ph.as_mut_ptr(), p[rem]);
            }
            // The tail (fewer than four samples) with the phasors reached.
            for (k, v) in block[4 * quads..].iter_mut().enumerate() {
                *v *= Complex32::new(ph[2 * k], ph[2 * k + 1]);
            }
        }
    }

    /// Lanes of a b (even: ar br, odd: ai bi) and of a swapped(b) (even: ar bi, odd: ai br),
    /// summed at the end into re = sum of both and im = even - odd of the second.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn conj_dot(a: &[Complex32], b: &[Complex32]) -> Complex32 {
        let n = a.len().min(b.len());
        let quads = n / 4;
        let (pa, pb) = (a.as_ptr().cast::<f32>(), b.as_ptr().cast::<f32>());
        let mut lanes = [[0.0f32; 8]; 2];
        // SAFETY: 4 q + 4 <= n complex values, i.e. 8 floats from 8 q, lie within both slices;
        // unaligned loads; the stores fill two [f32; 8].
        unsafe {
            let (mut p1, mut p2) = (_mm256_setzero_ps(), _mm256_setzero_ps());
            for q in 0..quads {
                let va = _mm256_loadu_ps(pa.add(8 * q));
                let vb = _mm256_loadu_ps(pb.add(8 * q));
                p1 = _mm256_fmadd_ps(va, vb, p1);
                p2 = _mm256_fmadd_ps(va, _mm256_permute_ps(vb, 0b10_11_00_01), p2);
            }
            _mm256_storeu_ps(lanes[0].as_mut_ptr(), p1);
            _mm256_storeu_ps(lanes[1].as_mut_ptr(), p2);
        }
        let re: f32 = lanes[0].iter().sum();
        let im: f32 = lanes[1].chunks_exact(2).map(|w| w[0] - w[1]).sum();
        let tail: Complex32 = a[4 * quads..n]
            .iter()
            .zip(&b[4 * quads..n])
            .map(|(x, y)| x.conj() * y)
            .sum();
        Complex32::new(re, im) + tail
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn sub_scaled(y: &mut [Complex32], r: &[Complex32], g: Complex32) {
        let n = y.len().min(r.len());
        let quads = n / 4;
        let (py, pr) = (y.as_mut_ptr().cast::<f32>(), r.as_ptr().cast::<f32>());
        // SAFETY: 4 q + 4 <= n complex values, i.e. 8 floats from 8 q, lie within both slices;
        // unaligned loads and stores.
        unsafe {
            let (gr, gi) = (_mm256_set1_ps(g.re), _mm256_set1_ps(g.im));
            for q in 0..quads {
                let vr = _mm256_loadu_ps(pr.add(8 * q));
                let prod = _mm256_fmaddsub_ps(
                    vr,
                    gr,
                    _mm256_mul_ps(_mm256_permute_ps(vr, 0b10_11_00_01), gi),
                );
                let vy = _mm256_loadu_ps(py.add(8 * q));
                _mm256_storeu_ps(py.add(8 * q), _mm256_sub_ps(vy, prod));
            }
        }
        for i in 4 * quads..n {
            y[i] -= r[i] * g;
        }
    }

    /// Eight lags at a time: a greater-than mask per row blends the value and the row index in.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn argmax_rows(
        rows: &[f32],
        stride: usize,
        n_rows: usize,
        best: &mut [f32],
        best_k: &mut [u32],
    ) {
        let width = best.len().min(best_k.len());
        let octs = width / 8;
        let pr = rows.as_ptr();
        for o in 0..octs {
            // SAFETY: 8 o + 8 <= width <= stride, so the 8 floats from k stride + 8 o lie within
            // row k of `rows` (k < n_rows, checked by the caller), and the 8 values from 8 o within
            // `best` and `best_k`; unaligned loads and stores.
            unsafe {
                let mut b = _mm256_setzero_ps();
                let mut bk = _mm256_setzero_si256();
                for k in 0..n_rows {
                    let v = _mm256_loadu_ps(pr.add(k * stride + 8 * o));
                    let gt = _mm256_cmp_ps::<_CMP_GT_OQ>(v, b);
                    b = _mm256_blendv_ps(b, v, gt);
                    bk = _mm256_castps_si256(_mm256_blendv_ps(
                        _mm256_castsi256_ps(bk),
                        _mm256_castsi256_ps(_mm256_set1_epi32(k as i32)),
                        gt,
                    ));
                }
                _mm256_storeu_ps(best.as_mut_ptr().add(8 * o), b);
                _mm256_storeu_si256(best_k.as_mut_ptr().add(8 * o).cast::<__m256i>(), bk);
            }
        }
        for i in 8 * octs..width {
            let (mut b, mut bk) = (0.0f32, 0u32);
            for k in 0..n_rows {
                let v = rows[k * stride + i];
                if v > b {
                    b = v;
                    bk = k as u32;
                }
            }
            best[i] = b;
            best_k[i] = bk;
        }
    }

    /// Lanes of y t (even: yr tr, odd: yi ti) and of y swapped(t) (even: yr ti, odd: yi tr), two
    /// accumulators each; at the end re = even - odd of the first, im = all of the second.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn dot_norm_sqr(y: &[Complex32; DOT_LEN], t: &[Complex32; DOT_LEN]) -> f32 {
        let (py, pt) = (y.as_ptr().cast::<f32>(), t.as_ptr().cast::<f32>());
        let mut lanes = [[0.0f32; 8]; 2];
        // SAFETY: each array holds 2 DOT_LEN = 32 x 8 floats; the loads read 8 floats from 16 c and
        // 16 c + 8 for c < DOT_LEN / 8; the stores fill two [f32; 8].
        unsafe {
            let z = _mm256_setzero_ps();
            let (mut a1, mut a2, mut b1, mut b2) = (z, z, z, z);
            for c in 0..DOT_LEN / 8 {
                let (y0, t0) = (
                    _mm256_loadu_ps(py.add(16 * c)),
                    _mm256_loadu_ps(pt.add(16 * c)),
                );
                let (y1, t1) = (
                    _mm256_loadu_ps(py.add(16 * c + 8)),
                    _mm256_loadu_ps(pt.add(16 * c + 8)),
                );
                a1 = _mm256_fmadd_ps(y0, t0, a1);
                b1 = _mm256_fmadd_ps(y0, _mm256_permute_ps(t0, 0b10_11_00_01), b1);
                a2 = _mm256_fmadd_ps(y1, t1, a2);
                b2 = _mm256_fmadd_ps(y1, _mm256_permute_ps(t1, 0b10_11_00_01), b2);
            }
            _mm256_storeu_ps(lanes[0].as_mut_ptr(), _mm256_add_ps(a1, a2));
            _mm256_storeu_ps(lanes[1].as_mut_ptr(), _mm256_add_ps(b1, b2));
        }
        let re: f32 = lanes[0].chunks_exact(2).map(|w| w[0] - w[1]).sum();
        let im: f32 = lanes[1].iter().sum();
        re * re + im * im
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal(n: usize, seed: u32) -> Vec<Complex32> {
        // A deterministic spread of magnitudes and phases (no generator needed).
        (0..n)
            .map(|i| {
                let t = (i as f32 + 0.37 * seed as f32) * 0.731;
                Complex32::new(t.sin() * (1.0 + 0.1 * i as f32), (1.7 * t).cos() - 0.2)
            })
            .collect()
    }

    #[test]
    fn simd_and_scalar_products_agree() {
        // 37 is not a multiple of the vector width: the tail path runs too.
        for n in [0, 3, 8, 37, 550] {
            let (a, b) = (signal(n, 1), signal(n, 2));
            let mut fast = vec![Complex32::default(); n];
            let mut slow = vec![Complex32::default(); n];
            mul_into(&mut fast, &a, &b);
            mul_into_scalar(&mut slow, &a, &b);
            for (f, s) in fast.iter().zip(&slow) {
                assert!((f - s).norm() <= 1e-5 * (1.0 + s.norm()), "{f} vs {s}");
            }
        }
    }

    #[test]
    fn simd_and_scalar_norm_accumulations_agree() {
        for n in [0, 5, 16, 45, 800] {
            let c = signal(n, 3);
            let mut fast: Vec<f32> = (0..n).map(|i| i as f32).collect();
            let mut slow = fast.clone();
            accumulate_norm_sqr(&mut fast, &c);
            accumulate_norm_sqr_scalar(&mut slow, &c);
            for (f, s) in fast.iter().zip(&slow) {
                assert!((f - s).abs() <= 1e-5 * (1.0 + s.abs()), "{f} vs {s}");
            }
        }
    }

    /// Storing the first sums gives exactly what accumulating them onto zeros gives.
    #[test]
    fn stored_norms_equal_norms_added_to_zeros() {
        for n in [0, 5, 16, 45, 800] {
            let c = signal(n, 4);
            let mut added = vec![0.0f32; n];
            accumulate_norm_sqr(&mut added, &c);
            let mut stored = vec![f32::NAN; n];
            norm_sqr_into(&mut stored, &c);
            assert_eq!(stored, added, "{n} values");
        }
    }

    #[test]
    fn simd_and_scalar_rotations_agree() {
        // 2051 samples: two whole blocks and a tail that is not a multiple of four; 1024 + 13 and
        // 1024 + 60: a last block with one and with three quads after its groups of four.
        for (n, f, phase0) in [
            (2_051, 4_321.0, 0.3),
            (2_051, -97_500.0, 5.9),
            (2_051, 0.0, 0.0),
            (1_037, 12_345.0, 1.0),
            (1_084, -3_000.0, 2.0),
        ] {
            let x = signal(n, 6);
            let mut fast = x.clone();
            let mut slow = x.clone();
            rotate(&mut fast, f, 1.92e6, phase0);
            crate::dsp::rotate::rotate_in_place(&mut slow, f, 1.92e6, phase0);
            for (n, (a, b)) in fast.iter().zip(&slow).enumerate() {
                assert!(
                    (a - b).norm() <= 1e-4 * (1.0 + b.norm()),
                    "{f} Hz, n {n}: {a} vs {b}"
                );
            }
        }
    }

    /// The one-pass rotated copy holds exactly the values of a copy rotated in place.
    #[test]
    fn rotated_copy_equals_rotation_in_place() {
        for (n, f, phase0) in [
            (3_001, 4_321.0, 0.3),
            (1_024, -55_000.0, 6.0),
            (5, 10.0, 0.0),
        ] {
            let x = signal(n, 9);
            let mut want = x.clone();
            rotate(&mut want, f, 1.92e6, phase0);
            assert_eq!(rotated(&x, f, 1.92e6, phase0), want, "{n} samples, {f} Hz");
        }
    }

    /// Turning a capture block by block from aligned starts gives exactly `rotated`'s values.
    #[test]
    fn blockwise_rotation_equals_rotated() {
        let x = signal(5 * ROTATE_ALIGN + 77, 4);
        let want = rotated(&x, -1_234_567.0, 30.72e6, 0.0);
        let mut got = Vec::new();
        for block in x.chunks(3 * ROTATE_ALIGN) {
            let at = got.len();
            got.extend_from_slice(block);
            rotate_from(&mut got[at..], at, -1_234_567.0, 30.72e6, 0.0);
        }
        assert_eq!(got, want);
    }

    #[test]
    fn simd_and_scalar_conjugate_dots_and_subtractions_agree() {
        for n in [0, 3, 8, 41, 1_920] {
            let (a, b) = (signal(n, 7), signal(n, 8));
            let slow: Complex32 = a.iter().zip(&b).map(|(x, y)| x.conj() * y).sum();
            let fast = conj_dot(&a, &b);
            let scale: f32 = a.iter().zip(&b).map(|(x, y)| x.norm() * y.norm()).sum();
            assert!(
                (fast - slow).norm() <= 1e-5 * (1.0 + scale),
                "{fast} vs {slow}"
            );
            let g = Complex32::new(0.3, -1.2);
            let mut fast_y = b.clone();
            sub_scaled(&mut fast_y, &a, g);
            for ((f, y), x) in fast_y.iter().zip(&b).zip(&a) {
                let want = y - x * g;
                assert!(
                    (f - want).norm() <= 1e-5 * (1.0 + want.norm()),
                    "{f} vs {want}"
                );
            }
        }
    }

    #[test]
    fn simd_and_scalar_argmax_agree() {
        // 9 rows of 45 values (not a multiple of 8), stride 50, with ties and non-positive values.
        let (stride, n_rows, width) = (50, 9, 45);
        let rows: Vec<f32> = (0..stride * n_rows)
            .map(|i| ((i * 37 % 11) as f32 - 3.0).max(-1.0))
            .collect();
        let (mut b1, mut k1) = (vec![0.0f32; width], vec![0u32; width]);
        let (mut b2, mut k2) = (vec![7.0f32; width], vec![7u32; width]);
        argmax_rows(&rows, stride, n_rows, &mut b1, &mut k1);
        argmax_rows_scalar(&rows, stride, n_rows, &mut b2, &mut k2);
        assert_eq!(b1, b2);
        assert_eq!(k1, k2);
        // The first of equal maxima wins, as in a scan per lag.
        for i in 0..width {
            let col: Vec<f32> = (0..n_rows).map(|k| rows[k * stride + i]).collect();
            let m = col.iter().copied().fold(0.0f32, f32::max);
            assert_eq!(b1[i], m);
            if m > 0.0 {
                assert_eq!(col.iter().position(|&v| v == m), Some(k1[i] as usize));
            }
        }
    }

    #[test]
    fn simd_and_scalar_dot_products_agree() {
        let mut y = [Complex32::default(); DOT_LEN];
        let mut t = [Complex32::default(); DOT_LEN];
        y.copy_from_slice(&signal(DOT_LEN, 4));
        t.copy_from_slice(&signal(DOT_LEN, 5));
        // In f64: the reference for both.
        let (mut re, mut im) = (0.0f64, 0.0f64);
        for (a, b) in y.iter().zip(&t) {
            re += f64::from(a.re) * f64::from(b.re) - f64::from(a.im) * f64::from(b.im);
            im += f64::from(a.re) * f64::from(b.im) + f64::from(a.im) * f64::from(b.re);
        }
        let direct = (re * re + im * im) as f32;
        let fast = dot_norm_sqr(&y, &t);
        let slow = dot_norm_sqr_scalar(&y, &t);
        assert!((fast - slow).abs() <= 1e-4 * slow, "{fast} vs {slow}");
        assert!((fast - direct).abs() <= 1e-4 * direct, "{fast} vs {direct}");
    }
}
