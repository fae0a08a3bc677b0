//! Complex white Gaussian noise for the capture, seeded and reproducible: the hot loop of synthesis.
//! Box-Muller over [`LANES`] independent xoshiro128++ streams with branch-free f32 ln/sincos that LLVM vectorises.
//!
//! Why not a ziggurat: its rejection branch keeps it scalar, and it was a quarter of the replay's CPU.
//! Box-Muller is exact for exact uniforms; what it loses here is bounded and far below any test's reach:
//! - the radius comes from a 31-bit uniform u1 in (0, 1], so it stops at sqrt(-2 ln 2^-32) = 6.66 sigma
//!   (probability 2^-32 per complex sample of a larger one);
//! - the phase takes 2^27 equally spaced values per turn (24 bits within an octant, 3 bits for the octant);
//! - [`ln_poly`] and [`sincos_poly`] are within a few f32 ulp of the exact functions (see their docs and
//!   the tests that bound them against f64).

use crate::dsp::simd::dispatch;
use crate::Complex32;

/// Independent generator lanes: two SSE2 registers of 4 x u32 / f32, so the loops vectorise and the two
/// halves overlap in the pipeline.
pub const LANES: usize = 8;

/// Samples generated per batch (a multiple of [`LANES`]); leftovers are kept for the next call, so the
/// noise stream does not depend on how the capture is cut into blocks.
const BATCH: usize = 64;

/// sqrt(2): the log's mantissa is folded into [sqrt(1/2), sqrt(2)) around 1, where its series converges fastest.
const SQRT_2: f32 = std::f32::consts::SQRT_2;

/// Circular complex Gaussian noise of a given total variance E|n|^2.
#[derive(Debug, Clone)]
pub struct Awgn {
    /// xoshiro128++ state, struct of arrays: word w of lane i is `s[w][i]`.
    s: [[u32; LANES]; 4],
    /// Standard deviation of each of I and Q: sqrt(variance / 2).
    sigma_iq: f32,
    /// The current batch of unit-variance-per-component samples, and how many of it are used.
    re: [f32; BATCH],
    im: [f32; BATCH],
    used: usize,
}

/// SplitMix64 (Steele, Lea, Flood 2014): spreads one 64-bit seed over the lanes' states.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Awgn {
    /// Noise of total complex variance `variance` (= noise power per subcarrier after a unitary FFT).
    pub fn new(variance: f64, seed: u64) -> Self {
        let mut sm = seed;
        let mut s = [[0u32; LANES]; 4];
        for lane in 0..LANES {
            let a = splitmix64(&mut sm);
            let b = splitmix64(&mut sm);
            // Truncations intended: each u64 gives two state words.
            s[0][lane] = a as u32;
            s[1][lane] = (a >> 32) as u32;
            s[2][lane] = b as u32;
            s[3][lane] = (b >> 32) as u32;
            // xoshiro's one forbidden state is all zero.
            if s.iter().all(|w| w[lane] == 0) {
                s[0][lane] = 1;
            }
        }
        Awgn {
            s,
            sigma_iq: (variance / 2.0).sqrt() as f32,
            re: [0.0; BATCH],
            im: [0.0; BATCH],
            used: BATCH,
        }
    }

    /// The total complex variance.
    pub fn variance(&self) -> f64 {
        2.0 * f64::from(self.sigma_iq).powi(2)
    }

    /// Adds noise to every sample of `x`.
    pub fn add_to(&mut self, x: &mut [Complex32]) {
        let s = self.sigma_iq;
        let mut rest = x;
        while !rest.is_empty() {
            if self.used == BATCH {
                self.refill();
            }
            let n = (BATCH - self.used).min(rest.len());
            let (head, tail) = rest.split_at_mut(n);
            let re = &self.re[self.used..self.used + n];
            let im = &self.im[self.used..self.used + n];
            for ((v, &a), &b) in head.iter_mut().zip(re).zip(im) {
                v.re += s * a;
                v.im += s * b;
            }
            self.used += n;
            rest = tail;
        }
    }

    fn refill(&mut self) {
        fill_batch(&mut self.s, &mut self.re, &mut self.im);
        self.used = 0;
    }
}

/// Words of one lane-step of the generators, and of a batch.
type Words = [[u32; LANES]; BATCH / LANES];

/// A batch of samples from the lanes' states: through the receiver's SIMD dispatch (`dsp::simd`), the
/// same loops built for AVX2 where the CPU has it. Bit-identical either way: integer operations and
/// IEEE f32 +, *, /, sqrt in the same order (no FMA contraction in Rust).
fn fill_batch(s: &mut [[u32; LANES]; 4], re: &mut [f32; BATCH], im: &mut [f32; BATCH]) {
    // SAFETY: `fill_batch_avx2`'s body is safe code.
    dispatch!(fill_batch_avx2(s, re, im), fill_batch_body(s, re, im))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn fill_batch_avx2(s: &mut [[u32; LANES]; 4], re: &mut [f32; BATCH], im: &mut [f32; BATCH]) {
    fill_batch_body(s, re, im);
}

#[inline(always)]
fn fill_batch_body(s: &mut [[u32; LANES]; 4], re: &mut [f32; BATCH], im: &mut [f32; BATCH]) {
    // Random words for the whole batch first, from local copies of the state (registers, not memory),
    // then the Box-Muller transform over the batch: two loops that each vectorise.
    let mut a: Words = [[0; LANES]; BATCH / LANES];
    let mut b: Words = [[0; LANES]; BATCH / LANES];
    let [mut s0, mut s1, mut s2, mut s3] = *s;
    for (wa, wb) in a.iter_mut().zip(b.iter_mut()) {
        xoshiro128pp_step(&mut s0, &mut s1, &mut s2, &mut s3, wa);
        xoshiro128pp_step(&mut s0, &mut s1, &mut s2, &mut s3, wb);
    }
    *s = [s0, s1, s2, s3];
    for (c, (wa, wb)) in a.iter().zip(&b).enumerate() {
        let (r, i) = box_muller(wa, wb);
        re[c * LANES..(c + 1) * LANES].copy_from_slice(&r);
        im[c * LANES..(c + 1) * LANES].copy_from_slice(&i);
    }
}

/// One xoshiro128++ step of every lane (Blackman, Vigna 2018), its outputs into `out`.
#[inline(always)]
fn xoshiro128pp_step(
    s0: &mut [u32; LANES],
    s1: &mut [u32; LANES],
    s2: &mut [u32; LANES],
    s3: &mut [u32; LANES],
    out: &mut [u32; LANES],
) {
    for i in 0..LANES {
        out[i] = s0[i].wrapping_add(s3[i]).rotate_left(7).wrapping_add(s0[i]);
        let t = s1[i] << 9;
        s2[i] ^= s0[i];
        s3[i] ^= s1[i];
        s1[i] ^= s2[i];
        s0[i] ^= s3[i];
        s2[i] ^= t;
        s3[i] = s3[i].rotate_left(11);
    }
}

/// Two independent unit-variance Gaussians per pair of random words: `a` gives the radius (its top 31
/// bits), `b` the phase (its top 24 bits within an octant, its low 3 bits the octant).
#[inline(always)]
fn box_muller(a: &[u32; LANES], b: &[u32; LANES]) -> ([f32; LANES], [f32; LANES]) {
    let mut re = [0f32; LANES];
    let mut im = [0f32; LANES];
    for i in 0..LANES {
        // u1 in (0, 1]: the midpoints of 2^31 equal cells (signed conversion: vectorises on SSE2).
        let u1 = ((a[i] >> 1) as i32) as f32 * (1.0 / 2_147_483_648.0) + (1.0 / 4_294_967_296.0);
        let r = (-2.0 * ln_poly(u1)).max(0.0).sqrt();
        // Phase within the first octant, midpoints of 2^24 cells of [0, pi/4).
        let t = ((b[i] >> 8) as i32) as f32 * (1.0 / 16_777_216.0) + (1.0 / 33_554_432.0);
        let (sn, cs) = sincos_poly(t * std::f32::consts::FRAC_PI_4);
        // The octant: a swap of cos and sin and two sign flips map the first octant onto all eight.
        let swap = b[i] & 1 != 0;
        let (x, y) = if swap { (sn, cs) } else { (cs, sn) };
        let sx = (b[i] & 2) << 30;
        let sy = (b[i] & 4) << 29;
        re[i] = f32::from_bits((r * x).to_bits() ^ sx);
        im[i] = f32::from_bits((r * y).to_bits() ^ sy);
    }
    (re, im)
}

/// Natural log of a positive normal f32, branch-free: x = m 2^e with m in [sqrt(1/2), sqrt(2)), and
/// ln m = 2 atanh(s) = 2 (s + s^3/3 + ... + s^9/9) with s = (m - 1)/(m + 1), |s| <= 0.1716. The series'
/// truncation is below 2 s^11/11 / (1 - s^2) = 7e-10 absolute, so the error is f32 rounding: within
/// 2e-7 relative of ln x away from x = 1, and a few ulp of (x - 1) near it (tested against f64).
#[inline(always)]
pub fn ln_poly(x: f32) -> f32 {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m >= SQRT_2;
    let m = if big { m * 0.5 } else { m };
    let e = if big { e + 1 } else { e };
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let p = 1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0)));
    let ln_m = 2.0 * s + 2.0 * s * s2 * p;
    e as f32 * std::f32::consts::LN_2 + ln_m
}

/// (sin a, cos a) for a in [0, pi/4], branch-free Taylor polynomials to a^9 and a^10. The first
/// omitted terms are a^11/11! = 1.7e-9 and a^12/12! = 1.1e-10 at pi/4, so the error is f32 rounding:
/// within 3e-7 absolute (tested against f64).
#[inline(always)]
pub fn sincos_poly(a: f32) -> (f32, f32) {
    let a2 = a * a;
    let sin = a
        * (1.0
            + a2 * (-1.0 / 6.0
                + a2 * (1.0 / 120.0 + a2 * (-1.0 / 5040.0 + a2 * (1.0 / 362_880.0)))));
    let cos = 1.0
        + a2 * (-0.5
            + a2 * (1.0 / 24.0
                + a2 * (-1.0 / 720.0 + a2 * (1.0 / 40_320.0 + a2 * (-1.0 / 3_628_800.0)))));
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draw(seed: u64, n: usize) -> Vec<Complex32> {
        let mut g = Awgn::new(2.0, seed);
        let mut x = vec![Complex32::default(); n];
        g.add_to(&mut x);
        x
    }

    /// Standard normal upper tail Q(k) = erfc(k / sqrt 2) / 2 for k = 1..4 (Abramowitz & Stegun 26.2).
    const NORMAL_TAIL: [f64; 4] = [
        0.158_655_253_931_457_05,
        0.022_750_131_948_179_21,
        0.001_349_898_031_630_094_6,
        3.167_124_183_311_992e-5,
    ];

    #[test]
    fn variance_is_as_configured() {
        let mut n = Awgn::new(0.25, 7);
        let mut x = vec![Complex32::default(); 200_000];
        n.add_to(&mut x);
        let p: f64 = x.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / x.len() as f64;
        // Sampling std of the mean of |n|^2 (exponential): 1/sqrt(N) = 0.0022; 0.02 is ~9 sigma.
        assert!((p / 0.25 - 1.0).abs() < 0.02, "power {p}");
        assert!((n.variance() / 0.25 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn components_are_standard_normal_in_moments_and_tails() {
        // variance 2: each of I and Q has unit variance.
        let n = 4_000_000;
        let x = draw(11, n);
        let vals: Vec<f64> = x
            .iter()
            .flat_map(|v| [f64::from(v.re), f64::from(v.im)])
            .collect();
        let m = vals.len() as f64;
        let mean = vals.iter().sum::<f64>() / m;
        let var = vals.iter().map(|v| v * v).sum::<f64>() / m;
        let m4 = vals.iter().map(|v| v.powi(4)).sum::<f64>() / m;
        // Sampling std: mean 1/sqrt(m) = 3.5e-4, variance sqrt(2/m) = 5e-4, 4th moment sqrt(96/m) = 3.5e-3.
        // Bounds at 5 sigma.
        assert!(mean.abs() < 5.0 * (1.0 / m).sqrt(), "mean {mean}");
        assert!((var - 1.0).abs() < 5.0 * (2.0 / m).sqrt(), "variance {var}");
        assert!(
            (m4 - 3.0).abs() < 5.0 * (96.0 / m).sqrt(),
            "4th moment {m4}"
        );
        for (k, &q) in NORMAL_TAIL.iter().enumerate() {
            let lim = (k + 1) as f64;
            let frac = vals.iter().filter(|v| v.abs() > lim).count() as f64 / m;
            let p = 2.0 * q;
            let sd = (p * (1.0 - p) / m).sqrt();
            assert!(
                (frac - p).abs() < 5.0 * sd,
                "beyond {lim} sigma: {frac} vs {p} (sd {sd})"
            );
        }
    }

    #[test]
    fn i_and_q_are_uncorrelated_and_samples_independent() {
        let n = 2_000_000;
        let x = draw(3, n);
        let m = n as f64;
        let iq = x
            .iter()
            .map(|v| f64::from(v.re) * f64::from(v.im))
            .sum::<f64>()
            / m;
        // Neighbours (same lane a batch apart and different lanes): lag 1 and lag LANES.
        let lag = |l: usize| {
            x.iter()
                .zip(&x[l..])
                .map(|(a, b)| f64::from(a.re) * f64::from(b.re) + f64::from(a.im) * f64::from(b.im))
                .sum::<f64>()
                / (2.0 * (n - l) as f64)
        };
        // Each product has unit variance: the mean's sampling std is 1/sqrt(n) = 7e-4; 5 sigma.
        let tol = 5.0 / m.sqrt();
        assert!(iq.abs() < tol, "I/Q correlation {iq}");
        for l in [1, LANES, BATCH] {
            let r = lag(l);
            assert!(r.abs() < tol, "lag {l} correlation {r}");
        }
    }

    #[test]
    fn reproducible_by_seed_and_independent_of_block_cuts() {
        let whole = draw(42, 1000);
        assert_eq!(whole, draw(42, 1000));
        assert_ne!(whole, draw(43, 1000));
        let mut g = Awgn::new(2.0, 42);
        let mut pieces = vec![Complex32::default(); 1000];
        let (a, rest) = pieces.split_at_mut(7);
        g.add_to(a);
        let (b, c) = rest.split_at_mut(100);
        g.add_to(b);
        g.add_to(c);
        assert_eq!(whole, pieces);
    }

    #[test]
    fn simd_and_scalar_batches_agree_to_the_bit() {
        let g = Awgn::new(1.0, 5);
        let (mut s1, mut s2) = (g.s, g.s);
        let (mut re1, mut im1) = ([0f32; BATCH], [0f32; BATCH]);
        let (mut re2, mut im2) = ([0f32; BATCH], [0f32; BATCH]);
        for _ in 0..100 {
            fill_batch(&mut s1, &mut re1, &mut im1);
            fill_batch_body(&mut s2, &mut re2, &mut im2);
            assert_eq!(s1, s2);
            assert_eq!(re1.map(f32::to_bits), re2.map(f32::to_bits));
            assert_eq!(im1.map(f32::to_bits), im2.map(f32::to_bits));
        }
    }

    #[test]
    fn ln_poly_is_within_f32_rounding_of_ln() {
        let mut worst_rel = 0.0f64;
        let mut worst_near_one = 0.0f64;
        // Every 97th f32 bit pattern in [2^-33, 1].
        let lo = (2.0f32).powi(-33).to_bits();
        let hi = 1.0f32.to_bits();
        for b in (lo..=hi).step_by(97) {
            let x = f32::from_bits(b);
            let got = f64::from(ln_poly(x));
            let want = f64::from(x).ln();
            if want.abs() > 0.3 {
                worst_rel = worst_rel.max(((got - want) / want).abs());
            } else {
                // Near x = 1, relative to the exact value itself (the radius is sqrt(-2 ln x)).
                worst_near_one = worst_near_one.max(((got - want) / want.abs().max(1e-30)).abs());
            }
        }
        assert!(worst_rel < 3e-7, "relative error {worst_rel}");
        assert!(
            worst_near_one < 1e-6,
            "relative error near 1: {worst_near_one}"
        );
        assert_eq!(ln_poly(1.0), 0.0);
    }

    #[test]
    fn sincos_poly_is_within_f32_rounding() {
        let mut worst = 0.0f64;
        for k in 0..=100_000 {
            let a = std::f32::consts::FRAC_PI_4 * k as f32 / 100_000.0;
            let (s, c) = sincos_poly(a);
            let a64 = f64::from(a);
            worst = worst
                .max((f64::from(s) - a64.sin()).abs())
                .max((f64::from(c) - a64.cos()).abs());
        }
        assert!(worst < 3e-7, "error {worst}");
    }
}
