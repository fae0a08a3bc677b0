//! Runtime-dispatched AVX2 kernels for the receiver's hot complex loops (products, steering sums,
//! phasor ramps), each with a portable fallback that gives bit-identical results; and the receiver's
//! one SIMD dispatch idiom, [`dispatch!`], which every kernel (here, `acquire::kernels`,
//! `dsp::halfband`) goes through.
//!
//! The contract of every dispatched kernel: on x86-64 with AVX2 and FMA (detected at run time, once,
//! by [`has_avx2`]) its AVX2 build runs, elsewhere its portable build; the two give the same bits
//! unless the kernel's documentation states a tolerance, and a `simd_and_scalar_*` test holds them to
//! it. Bit-identical: this module's kernels and the half-band filter (the tracker's and the
//! channeliser's figures do not depend on the machine). Within a stated tolerance: `acquire::kernels`
//! (FMA and reassociated sums; relative 1e-5 for products and sums, 1e-4 for the 128-term matched
//! filter), where only ties between acquisition hypotheses could differ.
//!
//! Every kernel body is one plain loop, compiled twice: for the baseline target (SSE2 on x86-64) and
//! inside a `#[target_feature(enable = "avx2,fma")]` function, picked per call by CPU detection. The
//! bodies use no `mul_add`: Rust never contracts `a * b + c` by itself, so both builds perform the same
//! IEEE operations in the same order and agree to the bit (the AVX2 build is just twice as wide). That
//! keeps the tracker's figures identical on any machine.

// The only unsafe here: calling the AVX2 builds after the CPU was checked to have AVX2 and FMA.
#![allow(unsafe_code)]

use num_complex::{Complex32, Complex64};

/// Phasor lanes stepped side by side in the steering loops: four independent recurrences let the CPU
/// overlap their multiplies instead of waiting on one chain (and fill one AVX2 register of f64).
pub const LANES: usize = 4;

/// A phasor recurrence in [`LANES`] interleaved lanes: lane l holds a exp(j (phi0 + l dphi)) and every
/// lane steps by `step` = exp(j LANES dphi), so element m of a run uses lane m % LANES after m / LANES
/// steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lanes {
    pub re: [f64; LANES],
    pub im: [f64; LANES],
    pub step: Complex64,
}

impl Lanes {
    /// The lanes of a exp(j (phi0 + m dphi)), m = 0, 1, ...
    pub fn new(a: Complex64, phi0: f64, dphi: f64) -> Self {
        Self::from_phasors(
            a * Complex64::from_polar(1.0, phi0),
            Complex64::from_polar(1.0, dphi),
            Complex64::from_polar(1.0, dphi * LANES as f64),
        )
    }

    /// The lanes of `p0` s^m given s and s^LANES (both computed once by a caller that reuses them).
    pub fn from_phasors(p0: Complex64, s: Complex64, step: Complex64) -> Self {
        let mut p = p0;
        let (mut re, mut im) = ([0.0f64; LANES], [0.0f64; LANES]);
        for l in 0..LANES {
            re[l] = p.re;
            im[l] = p.im;
            p *= s;
        }
        Lanes { re, im, step }
    }

    /// Every lane's phasor times `step`.
    #[inline(always)]
    fn advance(&mut self) {
        let (cr, ci) = (self.step.re, self.step.im);
        for l in 0..LANES {
            let t = self.re[l] * cr - self.im[l] * ci;
            self.im[l] = self.re[l] * ci + self.im[l] * cr;
            self.re[l] = t;
        }
    }
}

/// Whether the AVX2 builds may run here (std caches the CPUID answer: a load and a test per call).
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// `dispatch!(avx2_call, portable_call)`, the tail of a kernel's dispatching function: returns
/// `avx2_call` (a call of a `#[target_feature(enable = "avx2,fma")]` function) where [`has_avx2`]
/// holds, else evaluates `portable_call`. The caller states, in a SAFETY comment above, why the
/// AVX2 build's memory accesses stay within its arguments; the CPU features are checked here.
macro_rules! dispatch {
    ($avx:expr, $portable:expr $(,)?) => {{
        #[cfg(target_arch = "x86_64")]
        if $crate::dsp::simd::has_avx2() {
            // SAFETY: the callee needs the CPU features AVX2 and FMA, detected just above; its
            // memory accesses are the caller's to vouch for (see there).
            #[allow(unsafe_code)]
            return unsafe { $avx };
        }
        $portable
    }};
}
pub(crate) use dispatch;

/// Defines `pub fn $name` (dispatching), its AVX2 build `$avx` and uses the portable `$body`.
macro_rules! kernel {
    ($(#[$m:meta])* $name:ident / $avx:ident = $body:ident ( $($a:ident : $t:ty),* ) $(-> $r:ty)?) => {
        $(#[$m])*
        pub fn $name($($a: $t),*) $(-> $r)? {
            // SAFETY: `$avx`'s body is safe code.
            dispatch!($avx($($a),*), $body($($a),*))
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $avx($($a: $t),*) $(-> $r)? {
            $body($($a),*)
        }
    };
    // The same with a hand-written `$avx` (intrinsics, in `avx2` below): only the dispatcher.
    (explicit $(#[$m:meta])* $name:ident / $avx:ident = $body:ident ( $($a:ident : $t:ty),* ) $(-> $r:ty)?) => {
        $(#[$m])*
        pub fn $name($($a: $t),*) $(-> $r)? {
            // SAFETY: `avx2::$avx`'s memory accesses stay within its slices (see there).
            dispatch!(avx2::$avx($($a),*), $body($($a),*))
        }
    };
}

kernel! {
    explicit
    /// out[i] = a[i] b[i] over the common length (an NCO table applied to a window).
    cmul / cmul_avx2 = cmul_body(out: &mut [Complex32], a: &[Complex32], b: &[Complex32])
}

#[inline(always)]
fn cmul_body(out: &mut [Complex32], a: &[Complex32], b: &[Complex32]) {
    // On the f32 parts: the plain form the compiler vectorises.
    let xs: &[f32] = bytemuck::cast_slice(a);
    let rs: &[f32] = bytemuck::cast_slice(b);
    let bs: &mut [f32] = bytemuck::cast_slice_mut(out);
    for ((o, v), r) in bs
        .chunks_exact_mut(2)
        .zip(xs.chunks_exact(2))
        .zip(rs.chunks_exact(2))
    {
        o[0] = v[0] * r[0] - v[1] * r[1];
        o[1] = v[0] * r[1] + v[1] * r[0];
    }
}

kernel! {
    explicit
    /// out[i] = (y[i] conj(v[i])) u[i] over the common length (received pilots times the conjugate
    /// reference times a phase ramp), products in that order.
    cmul_conj_mul / cmul_conj_mul_avx2 = cmul_conj_mul_body(
        out: &mut [Complex32], y: &[Complex32], v: &[Complex32], u: &[Complex32])
}

#[inline(always)]
fn cmul_conj_mul_body(out: &mut [Complex32], y: &[Complex32], v: &[Complex32], u: &[Complex32]) {
    for (((o, y), v), u) in out.iter_mut().zip(y).zip(v).zip(u) {
        let pr = y.re * v.re + y.im * v.im;
        let pi = y.im * v.re - y.re * v.im;
        *o = Complex32::new(pr * u.re - pi * u.im, pr * u.im + pi * u.re);
    }
}

kernel! {
    explicit
    /// acc[i] += x[i] a over the common length.
    caxpy / caxpy_avx2 = caxpy_body(acc: &mut [Complex32], x: &[Complex32], a: Complex32)
}

#[inline(always)]
fn caxpy_body(acc: &mut [Complex32], x: &[Complex32], a: Complex32) {
    for (o, x) in acc.iter_mut().zip(x) {
        o.re += x.re * a.re - x.im * a.im;
        o.im += x.re * a.im + x.im * a.re;
    }
}

kernel! {
    explicit
    /// sum_m z_m p_m with z_m = re[m] + j im[m] and p_m the phasors of `lanes` (a steering sum).
    steer_sum / steer_sum_avx2 = steer_sum_body(re: &[f64], im: &[f64], lanes: Lanes) -> Complex64
}

#[inline(always)]
fn steer_sum_body(re: &[f64], im: &[f64], mut lanes: Lanes) -> Complex64 {
    let len = re.len().min(im.len());
    let (re, im) = (&re[..len], &im[..len]);
    let (mut ar, mut ai) = ([0.0f64; LANES], [0.0f64; LANES]);
    let n = len / LANES * LANES;
    for (zr, zi) in re[..n].chunks_exact(LANES).zip(im[..n].chunks_exact(LANES)) {
        for l in 0..LANES {
            ar[l] += zr[l] * lanes.re[l] - zi[l] * lanes.im[l];
            ai[l] += zr[l] * lanes.im[l] + zi[l] * lanes.re[l];
        }
        lanes.advance();
    }
    for (l, (zr, zi)) in re[n..].iter().zip(&im[n..]).enumerate() {
        ar[l] += zr * lanes.re[l] - zi * lanes.im[l];
        ai[l] += zr * lanes.im[l] + zi * lanes.re[l];
    }
    Complex64::new(ar.iter().sum(), ai.iter().sum())
}

kernel! {
    /// z_m += p_m (z_m = re[m] + j im[m], p_m the phasors of `lanes`): a path added to pilots.
    steer_add / steer_add_avx2 = steer_add_body(re: &mut [f64], im: &mut [f64], lanes: Lanes)
}

#[inline(always)]
fn steer_add_body(re: &mut [f64], im: &mut [f64], mut lanes: Lanes) {
    let len = re.len().min(im.len());
    let (re, im) = (&mut re[..len], &mut im[..len]);
    let n = len / LANES * LANES;
    for (zr, zi) in re[..n]
        .chunks_exact_mut(LANES)
        .zip(im[..n].chunks_exact_mut(LANES))
    {
        for l in 0..LANES {
            zr[l] += lanes.re[l];
            zi[l] += lanes.im[l];
        }
        lanes.advance();
    }
    for (l, (zr, zi)) in re[n..].iter_mut().zip(im[n..].iter_mut()).enumerate() {
        *zr += lanes.re[l];
        *zi += lanes.im[l];
    }
}

kernel! {
    /// The phasors of `lanes` written out: re[m] + j im[m] = p_m (a steering vector kept as a table).
    phasor_table / phasor_table_avx2 = phasor_table_body(re: &mut [f64], im: &mut [f64], lanes: Lanes)
}

#[inline(always)]
fn phasor_table_body(re: &mut [f64], im: &mut [f64], mut lanes: Lanes) {
    let len = re.len().min(im.len());
    let (re, im) = (&mut re[..len], &mut im[..len]);
    let n = len / LANES * LANES;
    for (zr, zi) in re[..n]
        .chunks_exact_mut(LANES)
        .zip(im[..n].chunks_exact_mut(LANES))
    {
        zr.copy_from_slice(&lanes.re);
        zi.copy_from_slice(&lanes.im);
        lanes.advance();
    }
    for (l, (zr, zi)) in re[n..].iter_mut().zip(im[n..].iter_mut()).enumerate() {
        *zr = lanes.re[l];
        *zi = lanes.im[l];
    }
}

kernel! {
    explicit
    /// The phasors of `lanes` in f32 (a per-symbol phase ramp).
    phasors_f32 / phasors_f32_avx2 = phasors_f32_body(out: &mut [Complex32], lanes: Lanes)
}

#[inline(always)]
fn phasors_f32_body(out: &mut [Complex32], mut lanes: Lanes) {
    let n = out.len() / LANES * LANES;
    for o in out[..n].chunks_exact_mut(LANES) {
        for ((o, &re), &im) in o.iter_mut().zip(&lanes.re).zip(&lanes.im) {
            *o = Complex32::new(re as f32, im as f32);
        }
        lanes.advance();
    }
    for (l, o) in out[n..].iter_mut().enumerate() {
        *o = Complex32::new(lanes.re[l] as f32, lanes.im[l] as f32);
    }
}

kernel! {
    explicit
    /// sum_m z_m (pr[m] + j pi[m]) in f64 over f32 values z, accumulated in [`LANES`] lanes by m % LANES
    /// (the order [`steer_sum`] uses, so that a table from [`phasor_table`] gives its very sums).
    table_dot / table_dot_avx2 = table_dot_body(z: &[Complex32], pr: &[f64], pi: &[f64]) -> Complex64
}

#[inline(always)]
fn table_dot_body(z: &[Complex32], pr: &[f64], pi: &[f64]) -> Complex64 {
    let len = z.len().min(pr.len()).min(pi.len());
    let (z, pr, pi) = (&z[..len], &pr[..len], &pi[..len]);
    let (mut ar, mut ai) = ([0.0f64; LANES], [0.0f64; LANES]);
    let n = len / LANES * LANES;
    for ((z, pr), pi) in z[..n]
        .chunks_exact(LANES)
        .zip(pr[..n].chunks_exact(LANES))
        .zip(pi[..n].chunks_exact(LANES))
    {
        for l in 0..LANES {
            let (zr, zi) = (f64::from(z[l].re), f64::from(z[l].im));
            ar[l] += zr * pr[l] - zi * pi[l];
            ai[l] += zr * pi[l] + zi * pr[l];
        }
    }
    for (l, ((z, pr), pi)) in z[n..].iter().zip(&pr[n..]).zip(&pi[n..]).enumerate() {
        let (zr, zi) = (f64::from(z.re), f64::from(z.im));
        ar[l] += zr * pr - zi * pi;
        ai[l] += zr * pi + zi * pr;
    }
    Complex64::new(ar.iter().sum(), ai.iter().sum())
}

kernel! {
    /// acc[i] += t[i] b[i], the f32 values b widened to f64 (a profile's offset phasors applied).
    cmac_f32 / cmac_f32_avx2 = cmac_f32_body(acc: &mut [Complex64], t: &[Complex64], b: &[Complex32])
}

#[inline(always)]
fn cmac_f32_body(acc: &mut [Complex64], t: &[Complex64], b: &[Complex32]) {
    for ((a, t), b) in acc.iter_mut().zip(t).zip(b) {
        let (br, bi) = (f64::from(b.re), f64::from(b.im));
        a.re += t.re * br - t.im * bi;
        a.im += t.re * bi + t.im * br;
    }
}

kernel! {
    explicit
    /// sum_i x[i] conj(y[i]) in f32, accumulated in [`LANES`] partial sums by i % LANES (so that the
    /// loop vectorises; the order differs from a running sum by rounding only).
    cdot_conj / cdot_conj_avx2 = cdot_conj_body(x: &[Complex32], y: &[Complex32]) -> Complex32
}

#[inline(always)]
fn cdot_conj_body(x: &[Complex32], y: &[Complex32]) -> Complex32 {
    let len = x.len().min(y.len());
    let (x, y) = (&x[..len], &y[..len]);
    let (mut ar, mut ai) = ([0.0f32; LANES], [0.0f32; LANES]);
    let n = len / LANES * LANES;
    for (x, y) in x[..n].chunks_exact(LANES).zip(y[..n].chunks_exact(LANES)) {
        for l in 0..LANES {
            ar[l] += x[l].re * y[l].re + x[l].im * y[l].im;
            ai[l] += x[l].im * y[l].re - x[l].re * y[l].im;
        }
    }
    for (l, (x, y)) in x[n..].iter().zip(&y[n..]).enumerate() {
        ar[l] += x.re * y.re + x.im * y.im;
        ai[l] += x.im * y.re - x.re * y.im;
    }
    Complex32::new(ar.iter().sum(), ai.iter().sum())
}

/// Hand-written AVX2 builds of the f64 lane loops: the compiler's own vectorisation of them keeps one
/// complex number per 128-bit register; these hold the four lanes' real parts in one 256-bit register
/// and the imaginary parts in another, with the portable bodies' operations in the same order (so the
/// same bits). Tails (len % LANES) run the portable code on the lanes left by the vector loop.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Lanes, LANES};
    use num_complex::{Complex32, Complex64};
    use std::arch::x86_64::*;

    /// The lanes as registers: real parts, imaginary parts, the step's parts broadcast.
    struct Regs {
        pr: __m256d,
        pi: __m256d,
        cr: __m256d,
        ci: __m256d,
    }

    impl Regs {
        #[inline(always)]
        fn load(l: &Lanes) -> Self {
            // SAFETY: unaligned loads of exactly LANES = 4 f64 from [f64; 4] arrays; inlined only into
            // the AVX2 builds, which run with AVX2 enabled.
            unsafe {
                Regs {
                    pr: _mm256_loadu_pd(l.re.as_ptr()),
                    pi: _mm256_loadu_pd(l.im.as_ptr()),
                    cr: _mm256_set1_pd(l.step.re),
                    ci: _mm256_set1_pd(l.step.im),
                }
            }
        }

        /// t = pr cr - pi ci; pi = pr ci + pi cr; pr = t (as `Lanes::advance`).
        #[inline(always)]
        fn advance(&mut self) {
            // SAFETY: register-only AVX operations, inlined only into the AVX2 builds.
            unsafe {
                let t = _mm256_sub_pd(
                    _mm256_mul_pd(self.pr, self.cr),
                    _mm256_mul_pd(self.pi, self.ci),
                );
                self.pi = _mm256_add_pd(
                    _mm256_mul_pd(self.pr, self.ci),
                    _mm256_mul_pd(self.pi, self.cr),
                );
                self.pr = t;
            }
        }

        #[inline(always)]
        fn store(&self, l: &mut Lanes) {
            // SAFETY: unaligned stores of exactly 4 f64 into [f64; 4] arrays, inlined only into the
            // AVX2 builds.
            unsafe {
                _mm256_storeu_pd(l.re.as_mut_ptr(), self.pr);
                _mm256_storeu_pd(l.im.as_mut_ptr(), self.pi);
            }
        }
    }

    #[inline(always)]
    fn to_array(v: __m256d) -> [f64; LANES] {
        let mut a = [0.0f64; LANES];
        // SAFETY: a store of 4 f64 into a [f64; 4].
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        a
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn steer_sum_avx2(re: &[f64], im: &[f64], mut lanes: Lanes) -> Complex64 {
        let len = re.len().min(im.len());
        let n = len / LANES * LANES;
        let mut r = Regs::load(&lanes);
        let (mut ar, mut ai) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        for (zr, zi) in re[..n].chunks_exact(LANES).zip(im[..n].chunks_exact(LANES)) {
            // SAFETY: each chunk holds exactly 4 f64.
            let (zr, zi) = unsafe { (_mm256_loadu_pd(zr.as_ptr()), _mm256_loadu_pd(zi.as_ptr())) };
            ar = _mm256_add_pd(
                ar,
                _mm256_sub_pd(_mm256_mul_pd(zr, r.pr), _mm256_mul_pd(zi, r.pi)),
            );
            ai = _mm256_add_pd(
                ai,
                _mm256_add_pd(_mm256_mul_pd(zr, r.pi), _mm256_mul_pd(zi, r.pr)),
            );
            r.advance();
        }
        r.store(&mut lanes);
        let (mut ar, mut ai) = (to_array(ar), to_array(ai));
        for (l, (zr, zi)) in re[n..len].iter().zip(&im[n..len]).enumerate() {
            ar[l] += zr * lanes.re[l] - zi * lanes.im[l];
            ai[l] += zr * lanes.im[l] + zi * lanes.re[l];
        }
        Complex64::new(ar.iter().sum(), ai.iter().sum())
    }

    /// Four complex f32 (the first 4 of `z`) as f64 real and imaginary parts.
    #[inline(always)]
    fn load_split(z: &[Complex32]) -> (__m256d, __m256d) {
        debug_assert!(z.len() >= LANES);
        // SAFETY: `z` holds at least 4 Complex32 = 8 contiguous f32 (Complex32 is repr(C) of two
        // f32), read unaligned as two 128-bit halves.
        unsafe {
            let p = z.as_ptr().cast::<f32>();
            let lo = _mm_loadu_ps(p);
            let hi = _mm_loadu_ps(p.add(4));
            let re = _mm_shuffle_ps::<0b10_00_10_00>(lo, hi);
            let im = _mm_shuffle_ps::<0b11_01_11_01>(lo, hi);
            (_mm256_cvtps_pd(re), _mm256_cvtps_pd(im))
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn table_dot_avx2(z: &[Complex32], pr: &[f64], pi: &[f64]) -> Complex64 {
        let len = z.len().min(pr.len()).min(pi.len());
        let n = len / LANES * LANES;
        let (mut ar, mut ai) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        for ((z, pr), pi) in z[..n]
            .chunks_exact(LANES)
            .zip(pr[..n].chunks_exact(LANES))
            .zip(pi[..n].chunks_exact(LANES))
        {
            let (zr, zi) = load_split(z);
            // SAFETY: each chunk holds exactly 4 f64.
            let (pr, pi) = unsafe { (_mm256_loadu_pd(pr.as_ptr()), _mm256_loadu_pd(pi.as_ptr())) };
            ar = _mm256_add_pd(
                ar,
                _mm256_sub_pd(_mm256_mul_pd(zr, pr), _mm256_mul_pd(zi, pi)),
            );
            ai = _mm256_add_pd(
                ai,
                _mm256_add_pd(_mm256_mul_pd(zr, pi), _mm256_mul_pd(zi, pr)),
            );
        }
        let (mut ar, mut ai) = (to_array(ar), to_array(ai));
        for (l, ((z, pr), pi)) in z[n..len]
            .iter()
            .zip(&pr[n..len])
            .zip(&pi[n..len])
            .enumerate()
        {
            let (zr, zi) = (f64::from(z.re), f64::from(z.im));
            ar[l] += zr * pr - zi * pi;
            ai[l] += zr * pi + zi * pr;
        }
        Complex64::new(ar.iter().sum(), ai.iter().sum())
    }

    /// Four interleaved complex f32 from `z` (at least 4 elements).
    #[inline(always)]
    fn load_c4(z: &[Complex32]) -> __m256 {
        debug_assert!(z.len() >= LANES);
        // SAFETY: `z` holds at least 4 Complex32 = 8 contiguous f32 (repr(C) of two f32), read
        // unaligned.
        unsafe { _mm256_loadu_ps(z.as_ptr().cast::<f32>()) }
    }

    #[inline(always)]
    fn store_c4(z: &mut [Complex32], v: __m256) {
        debug_assert!(z.len() >= LANES);
        // SAFETY: as `load_c4`, written.
        unsafe { _mm256_storeu_ps(z.as_mut_ptr().cast::<f32>(), v) }
    }

    /// a b per complex element: (a.re b.re - a.im b.im, a.im b.re + a.re b.im), the portable
    /// bodies' products and sums (the imaginary part's two terms in the other order: exact).
    #[inline(always)]
    fn mul_c4(a: __m256, b: __m256) -> __m256 {
        // SAFETY: register-only AVX operations; the callers run with AVX2 enabled.
        unsafe {
            let t1 = _mm256_mul_ps(a, _mm256_moveldup_ps(b));
            let t2 = _mm256_mul_ps(_mm256_permute_ps::<0b10_11_00_01>(a), _mm256_movehdup_ps(b));
            _mm256_addsub_ps(t1, t2)
        }
    }

    /// a conj(b) per complex element: (a.re b.re + a.im b.im, a.im b.re - a.re b.im) (x - (-y) is
    /// x + y exactly, so the negation costs no rounding).
    #[inline(always)]
    fn mul_conj_c4(a: __m256, b: __m256) -> __m256 {
        // SAFETY: register-only AVX operations; the callers run with AVX2 enabled.
        unsafe {
            let t1 = _mm256_mul_ps(a, _mm256_moveldup_ps(b));
            let t2 = _mm256_mul_ps(_mm256_permute_ps::<0b10_11_00_01>(a), _mm256_movehdup_ps(b));
            _mm256_addsub_ps(t1, _mm256_xor_ps(t2, _mm256_set1_ps(-0.0)))
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn cmul_avx2(out: &mut [Complex32], a: &[Complex32], b: &[Complex32]) {
        let len = out.len().min(a.len()).min(b.len());
        let n = len / LANES * LANES;
        for ((o, a), b) in out[..n]
            .chunks_exact_mut(LANES)
            .zip(a[..n].chunks_exact(LANES))
            .zip(b[..n].chunks_exact(LANES))
        {
            store_c4(o, mul_c4(load_c4(a), load_c4(b)));
        }
        super::cmul_body(&mut out[n..len], &a[n..len], &b[n..len]);
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn cmul_conj_mul_avx2(
        out: &mut [Complex32],
        y: &[Complex32],
        v: &[Complex32],
        u: &[Complex32],
    ) {
        let len = out.len().min(y.len()).min(v.len()).min(u.len());
        let n = len / LANES * LANES;
        for (((o, y), v), u) in out[..n]
            .chunks_exact_mut(LANES)
            .zip(y[..n].chunks_exact(LANES))
            .zip(v[..n].chunks_exact(LANES))
            .zip(u[..n].chunks_exact(LANES))
        {
            let p = mul_conj_c4(load_c4(y), load_c4(v));
            store_c4(o, mul_c4(p, load_c4(u)));
        }
        super::cmul_conj_mul_body(&mut out[n..len], &y[n..len], &v[n..len], &u[n..len]);
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn caxpy_avx2(acc: &mut [Complex32], x: &[Complex32], a: Complex32) {
        let len = acc.len().min(x.len());
        let n = len / LANES * LANES;
        // a's parts repeated (re, im, re, im, ...): mul_c4 takes the multiplier's parts from it.
        let av = _mm256_setr_ps(a.re, a.im, a.re, a.im, a.re, a.im, a.re, a.im);
        for (o, x) in acc[..n]
            .chunks_exact_mut(LANES)
            .zip(x[..n].chunks_exact(LANES))
        {
            let v = _mm256_add_ps(load_c4(o), mul_c4(load_c4(x), av));
            store_c4(o, v);
        }
        super::caxpy_body(&mut acc[n..len], &x[n..len], a);
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn cdot_conj_avx2(x: &[Complex32], y: &[Complex32]) -> Complex32 {
        let len = x.len().min(y.len());
        let n = len / LANES * LANES;
        let mut acc = _mm256_setzero_ps();
        for (x, y) in x[..n].chunks_exact(LANES).zip(y[..n].chunks_exact(LANES)) {
            acc = _mm256_add_ps(acc, mul_conj_c4(load_c4(x), load_c4(y)));
        }
        let mut lanes = [0.0f32; 2 * LANES];
        // SAFETY: a store of 8 f32 into a [f32; 8].
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), acc) };
        let (mut ar, mut ai) = ([0.0f32; LANES], [0.0f32; LANES]);
        for l in 0..LANES {
            ar[l] = lanes[2 * l];
            ai[l] = lanes[2 * l + 1];
        }
        for (l, (x, y)) in x[n..len].iter().zip(&y[n..len]).enumerate() {
            ar[l] += x.re * y.re + x.im * y.im;
            ai[l] += x.im * y.re - x.re * y.im;
        }
        Complex32::new(ar.iter().sum(), ai.iter().sum())
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn phasors_f32_avx2(out: &mut [Complex32], mut lanes: Lanes) {
        let n = out.len() / LANES * LANES;
        let mut r = Regs::load(&lanes);
        for o in out[..n].chunks_exact_mut(LANES) {
            let re = _mm256_cvtpd_ps(r.pr);
            let im = _mm256_cvtpd_ps(r.pi);
            // SAFETY: the chunk holds exactly 4 Complex32 = 8 contiguous f32, written unaligned as
            // two 128-bit halves (re0 im0 re1 im1, re2 im2 re3 im3).
            unsafe {
                let p = o.as_mut_ptr().cast::<f32>();
                _mm_storeu_ps(p, _mm_unpacklo_ps(re, im));
                _mm_storeu_ps(p.add(4), _mm_unpackhi_ps(re, im));
            }
            r.advance();
        }
        r.store(&mut lanes);
        for (l, o) in out[n..].iter_mut().enumerate() {
            *o = Complex32::new(lanes.re[l] as f32, lanes.im[l] as f32);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn signal(n: usize, seed: u32) -> Vec<Complex32> {
        // A deterministic pseudo-random sequence (no RNG crate needed for this).
        let mut s = seed.wrapping_mul(2_654_435_761).max(1);
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s as f32 / u32::MAX as f32) * 2.0 - 1.0
        };
        (0..n).map(|_| Complex32::new(next(), next())).collect()
    }

    fn parts(z: &[Complex32]) -> (Vec<f64>, Vec<f64>) {
        z.iter().map(|c| (f64::from(c.re), f64::from(c.im))).unzip()
    }

    /// The AVX2 builds give the portable results to the bit, on lengths with and without a tail; and
    /// the portable results are the products and sums they claim (against plain complex arithmetic).
    #[test]
    fn avx2_and_portable_kernels_agree_bit_for_bit() {
        for n in [0usize, 1, 3, 4, 7, 200, 1201] {
            let (a, b, c) = (signal(n, 1), signal(n, 2), signal(n, 3));
            let lanes = Lanes::new(Complex64::new(0.7, -0.2), 0.3, -0.011);
            let (re, im) = parts(&a);

            let mut o1 = vec![Complex32::default(); n];
            cmul_body(&mut o1, &a, &b);
            for i in 0..n {
                assert!((o1[i] - a[i] * b[i]).norm() < 1e-6);
            }
            let mut o2 = vec![Complex32::default(); n];
            cmul_conj_mul_body(&mut o2, &a, &b, &c);
            for i in 0..n {
                assert!((o2[i] - a[i] * b[i].conj() * c[i]).norm() < 1e-5);
            }
            let mut o3 = b.clone();
            caxpy_body(&mut o3, &a, Complex32::new(0.3, 0.9));
            let s = steer_sum_body(&re, &im, lanes);
            let direct: Complex64 = (0..n)
                .map(|m| {
                    let p = Complex64::new(0.7, -0.2)
                        * Complex64::from_polar(1.0, 0.3 - 0.011 * m as f64);
                    Complex64::new(re[m], im[m]) * p
                })
                .sum();
            assert!(
                (s - direct).norm() < 1e-9 * (n as f64 + 1.0),
                "{s} vs {direct}"
            );
            let (mut ar, mut ai) = (re.clone(), im.clone());
            steer_add_body(&mut ar, &mut ai, lanes);
            let (mut tr, mut ti) = (vec![0.0; n], vec![0.0; n]);
            phasor_table_body(&mut tr, &mut ti, lanes);
            let mut ph = vec![Complex32::default(); n];
            phasors_f32_body(&mut ph, lanes);
            let d = table_dot_body(&a, &tr, &ti);
            assert_eq!(d, s, "a table gives the steering sum's very value");
            let t64: Vec<Complex64> = b
                .iter()
                .map(|z| Complex64::new(z.re.into(), z.im.into()))
                .collect();
            let mut m1 = vec![Complex64::new(0.5, -0.25); n];
            cmac_f32_body(&mut m1, &t64, &a);
            for i in 0..n {
                let want = Complex64::new(0.5, -0.25) + t64[i] * Complex64::new(re[i], im[i]);
                assert!((m1[i] - want).norm() < 1e-12);
            }
            let cd = cdot_conj_body(&a, &b);
            let cd_direct: Complex32 = a.iter().zip(&b).map(|(x, y)| x * y.conj()).sum();
            assert!(
                (cd - cd_direct).norm() < 1e-5 * (n as f32 + 1.0),
                "{cd} vs {cd_direct}"
            );

            #[cfg(target_arch = "x86_64")]
            if has_avx2() {
                // SAFETY: AVX2 and FMA detected just above.
                unsafe {
                    let mut v = vec![Complex32::default(); n];
                    avx2::cmul_avx2(&mut v, &a, &b);
                    assert_eq!(v, o1);
                    avx2::cmul_conj_mul_avx2(&mut v, &a, &b, &c);
                    assert_eq!(v, o2);
                    let mut v3 = b.clone();
                    avx2::caxpy_avx2(&mut v3, &a, Complex32::new(0.3, 0.9));
                    assert_eq!(v3, o3);
                    assert_eq!(avx2::steer_sum_avx2(&re, &im, lanes), s);
                    let (mut br, mut bi) = (re.clone(), im.clone());
                    steer_add_avx2(&mut br, &mut bi, lanes);
                    assert_eq!((br, bi), (ar.clone(), ai.clone()));
                    let (mut ur, mut ui) = (vec![0.0; n], vec![0.0; n]);
                    phasor_table_avx2(&mut ur, &mut ui, lanes);
                    assert_eq!((&ur, &ui), (&tr, &ti));
                    let mut ph2 = vec![Complex32::default(); n];
                    avx2::phasors_f32_avx2(&mut ph2, lanes);
                    assert_eq!(ph2, ph);
                    assert_eq!(avx2::table_dot_avx2(&a, &tr, &ti), d);
                    let mut m2 = vec![Complex64::new(0.5, -0.25); n];
                    cmac_f32_avx2(&mut m2, &t64, &a);
                    assert_eq!(m2, m1);
                    assert_eq!(avx2::cdot_conj_avx2(&a, &b), cd);
                }
            }
            // And the dispatching entry points give the same.
            let mut v = vec![Complex32::default(); n];
            cmul(&mut v, &a, &b);
            assert_eq!(v, o1);
            assert_eq!(steer_sum(&re, &im, lanes), s);
        }
    }
}
