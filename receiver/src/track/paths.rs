//! First-arriving-path delay from CRS channel estimates over the full bandwidth: the channel frequency
//! response of every CRS symbol, paths found one by one (CLEAN) on the power delay profile and refined
//! jointly, and the earliest significant path taken: not the strongest, which multipath may be.

use crate::dsp::simd::{self, Lanes, LANES};
use crate::Complex32;
use num_complex::Complex64;
use rustfft::FftPlanner;
use std::cell::RefCell;
use std::f64::consts::TAU;

/// At most this many paths are fitted: the LOS and the two strongest echoes capture the bias that
/// matters at LTE bandwidths (the paper's Section III.B reasons with the first reflection only).
pub const MAX_PATHS: usize = 3;
/// A path counts as the first arriving one only if its power is at least this fraction of the
/// strongest's (-12 dB): weaker early "paths" are mostly sidelobes or noise.
pub const FIRST_PATH_MIN_REL: f64 = 0.063;
/// Fitted paths stay at least this fraction of the delay resolution (N / pilot span) apart: closer
/// paths are not identifiable, and letting the fit split one lobe into two makes spurious early paths.
const MIN_SEPARATION: f64 = 0.5;
/// Coordinate-descent sweeps of the joint path refinement.
const REFINE_SWEEPS: usize = 4;
/// An earlier component counts as the first path only if it is at least this many resolution cells
/// (N / pilot span) before the strongest: closer, the two are not resolved (Rayleigh: one cell), and
/// the split of one lobe into two is an artefact of the fit's freedom, not a path.
const MIN_RESOLVED: f64 = 1.0;
/// Joint refinement stops once no delay moved by more than this fraction of the resolution in a
/// sweep (1e-4 of a resolution cell: under 1 cm at 20 MHz, 10 cm at 1.4 MHz).
const REFINE_TOL: f64 = 1e-4;
/// Each one-dimensional delay search ends once the minimum is bracketed to this fraction of its
/// starting interval (about what the 24 golden-section steps of earlier versions reached, 1e-5:
/// under 0.1 mm at 20 MHz, 2 mm at 1.4 MHz).
const BRENT_TOL: f64 = 2.5e-6;
/// Evaluations after which a delay search stops regardless (Brent needs ~10 on these costs; this
/// bounds the rare non-smooth case).
const BRENT_MAX_EVALS: usize = 60;

/// `grid_comb` phasor tables kept at most (a tracker needs one per run of each pilot pattern at its
/// locked and its unlocked window: 2 patterns x 2 runs x 2 windows; more means a changing grid, and
/// the cache starts afresh).
const COMB_TABLES: usize = 16;
/// Two pilots belong to one uniform run if their spacing equals the run's within this (subcarrier
/// spacings; pilot frequencies are whole subcarrier indices, so any real change of spacing is >= 1).
const RUN_TOL: f64 = 1e-9;
/// |sin x| under which sin(M x) / sin(x) is taken by its limit M cos(M x) / cos(x) (x within 1e-9
/// of a multiple of pi: the limit's error, O((M dx)^2), is below 1e-12 for M < 1000).
const DIRICHLET_LIMIT: f64 = 1e-9;

/// The CRS least-squares estimates of one OFDM symbol: (frequency index in subcarrier spacings,
/// received * conj(pilot)).
pub type Cfr = Vec<(f64, Complex32)>;

/// The pilots of one symbol as slices side by side: frequency indices (subcarrier spacings) and
/// received * conj(pilot). The tracker's form (no per-symbol allocation); [`Cfr`] is the other.
#[derive(Debug, Clone, Copy)]
pub struct Pilots<'a> {
    pub freqs: &'a [f64],
    pub values: &'a [Complex32],
}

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

/// Pilots `start..start + len` at frequencies `f0 + df * m`, m < len: an LTE symbol's pilots are two
/// such runs (either side of the unused DC subcarrier). Over a run the steering phasors step by
/// recurrence and the Gram entries have a closed form (a Dirichlet kernel).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Run {
    f0: f64,
    /// 0 for a lone pilot.
    df: f64,
    start: usize,
    len: usize,
}

fn runs_of(freqs: &[f64]) -> Vec<Run> {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < freqs.len() {
        let df = freqs.get(i + 1).map_or(0.0, |f| f - freqs[i]);
        let mut len = 1;
        while i + len < freqs.len() && ((freqs[i + len] - freqs[i + len - 1]) - df).abs() < RUN_TOL
        {
            len += 1;
        }
        runs.push(Run {
            f0: freqs[i],
            df: if len > 1 { df } else { 0.0 },
            start: i,
            len,
        });
        i += len;
    }
    runs
}

/// A pilot layout shared by symbols (same frequencies): they share its Gram matrices.
#[derive(Debug, Clone, PartialEq)]
struct Pattern {
    runs: Vec<Run>,
    count: usize,
    /// Index of the first run's steering lanes in [`steering`]'s output (the patterns' runs back to
    /// back, in order).
    lane0: usize,
}

impl Pattern {
    /// sum exp(j phi f) over the pattern's frequencies, in closed form per run: the Gram entry
    /// A^H A (r, c) of steering vectors at delays d_r, d_c is this at phi = 2 pi (d_r - d_c) / N.
    fn kernel(&self, phi: f64) -> Complex64 {
        self.runs
            .iter()
            .map(|r| {
                if r.len == 1 {
                    return Complex64::from_polar(1.0, phi * r.f0);
                }
                let m = r.len as f64;
                let x = 0.5 * phi * r.df;
                let s = x.sin();
                let ratio = if s.abs() < DIRICHLET_LIMIT {
                    m * (m * x).cos() / x.cos()
                } else {
                    (m * x).sin() / s
                };
                Complex64::from_polar(1.0, phi * (r.f0 + 0.5 * r.df * (m - 1.0))) * ratio
            })
            .sum()
    }

    /// The frequencies, in order.
    fn freqs(&self) -> impl Iterator<Item = f64> + '_ {
        self.runs
            .iter()
            .flat_map(|r| (0..r.len).map(move |m| r.f0 + r.df * m as f64))
    }
}

/// One symbol's pilots in f64, real and imaginary parts apart (the loops' layout).
#[derive(Debug, Clone)]
struct Sym {
    re: Vec<f64>,
    im: Vec<f64>,
    pattern: usize,
}

/// The steering lanes exp(j theta (f0 + df m)) of every run of every pattern at one delay (theta =
/// 2 pi d / N), the patterns' runs back to back: computed once per delay and shared by every symbol
/// of a pattern, with one sincos pair per distinct spacing (all runs of an LTE comb share it) instead
/// of three per run and symbol. The same phasors as each symbol's own would be, to the bit.
fn steering(patterns: &[Pattern], theta: f64, lanes: &mut Vec<Lanes>) {
    lanes.clear();
    let mut step: Option<(f64, Complex64, Complex64)> = None;
    for r in patterns.iter().flat_map(|p| p.runs.iter()) {
        let (s, s4) = match step {
            Some((df, s, s4)) if df == r.df => (s, s4),
            _ => {
                let s = Complex64::from_polar(1.0, theta * r.df);
                let s4 = Complex64::from_polar(1.0, theta * r.df * LANES as f64);
                step = Some((r.df, s, s4));
                (s, s4)
            }
        };
        lanes.push(Lanes::from_phasors(
            Complex64::from_polar(1.0, theta * r.f0),
            s,
            s4,
        ));
    }
}

/// z_m += a exp(j theta (f0 + df m)) over one run.
fn run_axpy(re: &mut [f64], im: &mut [f64], f0: f64, df: f64, theta: f64, a: Complex64) {
    simd::steer_add(re, im, Lanes::new(a, theta * f0, theta * df));
}

impl Sym {
    /// A^H y for a steering vector at delay d: sum z exp(j theta f), theta = 2 pi d / N, with the
    /// lanes [`steering`] gave for that theta.
    fn dtft(&self, pat: &Pattern, lanes: &[Lanes]) -> Complex64 {
        pat.runs
            .iter()
            .zip(&lanes[pat.lane0..])
            .map(|(r, &l)| {
                let e = r.start + r.len;
                simd::steer_sum(&self.re[r.start..e], &self.im[r.start..e], l)
            })
            .sum()
    }

    /// Adds the path a exp(-j theta f) (a path at delay d: theta = 2 pi d / N).
    fn add_path(&mut self, pat: &Pattern, theta: f64, a: Complex64) {
        for r in &pat.runs {
            let e = r.start + r.len;
            run_axpy(
                &mut self.re[r.start..e],
                &mut self.im[r.start..e],
                r.f0,
                r.df,
                -theta,
                a,
            );
        }
    }

    fn energy(&self) -> f64 {
        self.re
            .iter()
            .zip(&self.im)
            .map(|(a, b)| a * a + b * b)
            .sum()
    }
}

/// Solves (G + reg I) x = b (p <= MAX_PATHS, G row-major p x p) by Gaussian elimination with partial
/// pivoting; the light regularisation keeps coinciding delays from making G singular.
fn solve(g_in: &[Complex64], b_in: &[Complex64], n_pilots: usize) -> [Complex64; MAX_PATHS] {
    let p = b_in.len().min(MAX_PATHS);
    let zero = Complex64::new(0.0, 0.0);
    let mut g = [zero; MAX_PATHS * MAX_PATHS];
    let mut b = [zero; MAX_PATHS];
    for r in 0..p {
        b[r] = b_in[r];
        for c in 0..p {
            g[r * p + c] = g_in[r * p + c];
        }
    }
    let reg = 1e-9 * n_pilots as f64;
    for r in 0..p {
        g[r * p + r] += reg;
    }
    for c in 0..p {
        let piv = (c..p)
            .max_by(|&x, &y| g[x * p + c].norm().total_cmp(&g[y * p + c].norm()))
            .unwrap_or(c);
        if piv != c {
            for k in 0..p {
                g.swap(c * p + k, piv * p + k);
            }
            b.swap(c, piv);
        }
        let d = g[c * p + c];
        for r in c + 1..p {
            let m = g[r * p + c] / d;
            for k in c..p {
                let v = g[c * p + k];
                g[r * p + k] -= m * v;
            }
            let v = b[c];
            b[r] -= m * v;
        }
    }
    let mut x = [zero; MAX_PATHS];
    for r in (0..p).rev() {
        let mut acc = b[r];
        for k in r + 1..p {
            acc -= g[r * p + k] * x[k];
        }
        x[r] = acc / g[r * p + r];
    }
    x
}

/// The Gram matrix A^H A (p x p, row-major) of the steering vectors of `delays` over `pat`.
fn gram(pat: &Pattern, n_fft: f64, delays: &[f64]) -> Vec<Complex64> {
    let p = delays.len();
    let mut g = vec![Complex64::new(pat.count as f64, 0.0); p * p];
    for r in 0..p {
        for c in r + 1..p {
            let v = pat.kernel(TAU * (delays[r] - delays[c]) / n_fft);
            g[r * p + c] = v;
            g[c * p + r] = v.conj();
        }
    }
    g
}

/// Minimises `f` on [a, b] by Brent's method: parabolic steps through the three best points while
/// they behave, golden-section steps otherwise. The costs here are smooth near their minima, so it
/// needs ~10 evaluations where golden section needs 26 for the same final interval.
fn brent_min(mut a: f64, mut b: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
    const CGOLD: f64 = 0.381_966_011_250_105_1;
    let tol = BRENT_TOL * (b - a);
    let mut x = a + CGOLD * (b - a);
    let (mut w, mut v) = (x, x);
    let mut fx = f(x);
    let (mut fw, mut fv) = (fx, fx);
    // d: the last step; e: the step before it (a parabolic step must beat half of it).
    let (mut d, mut e) = (0.0f64, 0.0f64);
    for _ in 0..BRENT_MAX_EVALS {
        let xm = 0.5 * (a + b);
        if (x - xm).abs() <= 2.0 * tol - 0.5 * (b - a) {
            break;
        }
        let mut parabolic = false;
        if e.abs() > tol {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let e_prev = e;
            e = d;
            if p.abs() < (0.5 * q * e_prev).abs() && p > q * (a - x) && p < q * (b - x) {
                d = p / q;
                let u = x + d;
                if u - a < 2.0 * tol || b - u < 2.0 * tol {
                    d = tol.copysign(xm - x);
                }
                parabolic = true;
            }
        }
        if !parabolic {
            e = if x >= xm { a - x } else { b - x };
            d = CGOLD * e;
        }
        let u = if d.abs() >= tol {
            x + d
        } else {
            x + tol.copysign(d)
        };
        let fu = f(u);
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv) = (w, fw);
            (w, fw) = (x, fx);
            (x, fx) = (u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv) = (w, fw);
                (w, fw) = (u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    x
}

/// The path estimator with its FFT plans and buffers, kept between calls (a tracker owns one; the
/// free [`estimate_paths`] uses one per thread).
pub struct PathFitter {
    planner: FftPlanner<f32>,
    buf: Vec<Complex32>,
    scratch: Vec<Complex32>,
    /// `grid_comb`'s offset phasor tables, keyed by (phase step's bits, first grid index, points).
    comb: Vec<((u64, i64, usize), Vec<Complex64>)>,
}

impl std::fmt::Debug for PathFitter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PathFitter").finish_non_exhaustive()
    }
}

impl Default for PathFitter {
    fn default() -> Self {
        PathFitter {
            planner: FftPlanner::new(),
            buf: Vec::new(),
            scratch: Vec::new(),
            comb: Vec::new(),
        }
    }
}

thread_local! {
    static FITTER: RefCell<PathFitter> = RefCell::new(PathFitter::default());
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
    let split: Vec<(Vec<f64>, Vec<Complex32>)> =
        symbols.iter().map(|s| s.iter().copied().unzip()).collect();
    let pilots: Vec<Pilots<'_>> = split
        .iter()
        .map(|(f, v)| Pilots {
            freqs: f,
            values: v,
        })
        .collect();
    FITTER.with(|f| f.borrow_mut().estimate(&pilots, n_fft, lo, hi, min_snr))
}

impl PathFitter {
    /// [`estimate_paths`] on pilots given as slices.
    pub fn estimate(
        &mut self,
        symbols: &[Pilots<'_>],
        n_fft: f64,
        lo: f64,
        hi: f64,
        min_snr: f64,
    ) -> Option<DelayEstimate> {
        let (patterns, syms) = group_patterns(symbols);
        let n_pilots: usize = syms.iter().map(|s| s.re.len()).sum();
        if n_pilots == 0 || hi <= lo {
            return None;
        }
        let rms_freq = {
            let all = || syms.iter().flat_map(|s| patterns[s.pattern].freqs());
            let mean = all().sum::<f64>() / n_pilots as f64;
            (all().map(|f| (f - mean).powi(2)).sum::<f64>() / n_pilots as f64).sqrt()
        };
        // The delay resolution is about N / (pilot span).
        let span = 2.0 * rms_freq * 3f64.sqrt();
        let mut lanes = Vec::new();
        let fit = Fit {
            syms: &syms,
            patterns: &patterns,
            n_fft,
            lo,
            hi,
            span,
            n_pilots,
        };
        let (mut delays, peak) = self.detect(&fit, &mut lanes);
        fit.refine(&mut delays, &mut lanes);
        let (power, noise_e) = fit.amplitudes(&delays, &mut lanes);
        let noise_var =
            noise_e / (n_pilots.saturating_sub(delays.len() * syms.len())).max(1) as f64;
        let mut paths: Vec<PathEstimate> = delays
            .iter()
            .zip(&power)
            .map(|(&d, &pw)| PathEstimate {
                delay: d,
                power: pw / syms.len().max(1) as f64,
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
        let first_delay = first_path_delay(
            &paths,
            strongest,
            (n_pilots as f64, noise_var.max(1e-30)),
            min_snr,
            n_fft / span,
            peak,
        );
        Some(DelayEstimate {
            first_path: first_delay,
            strongest: strongest.delay,
            paths,
            noise_var,
            total_snr,
            rms_freq,
        })
    }

    /// Greedy detection: the strongest delay of the residual, removed, again, until a new path holds
    /// under 1% of the energy or sits unresolvably close to one found. Returns the delays and the
    /// single-path peak of the whole profile (the first one found).
    fn detect(&mut self, fit: &Fit, lanes: &mut Vec<Lanes>) -> (Vec<f64>, Option<f64>) {
        let Fit {
            syms,
            patterns,
            n_fft,
            lo,
            hi,
            span,
            n_pilots,
        } = *fit;
        // A grid 4x finer than the resolution is dense enough for the golden-section step to land
        // on the right lobe.
        let grid = (((hi - lo) * span / n_fft) * 4.0).ceil().max(8.0) as usize;
        let total_e: f64 = syms.iter().map(Sym::energy).sum();
        let mut resid = syms.to_vec();
        let mut delays: Vec<f64> = Vec::new();
        let mut peak = None;
        let res = n_fft / span;
        for _ in 0..MAX_PATHS {
            let t = self.argmax(&resid, patterns, n_fft, lo, hi, grid, lanes);
            // The single-path peak of the whole profile: the answer when the fit cannot resolve paths.
            peak.get_or_insert(t);
            let theta = TAU * t / n_fft;
            steering(patterns, theta, lanes);
            let a: Vec<Complex64> = resid
                .iter()
                .map(|s| s.dtft(&patterns[s.pattern], lanes) / s.re.len().max(1) as f64)
                .collect();
            let p_energy: f64 = a.iter().map(Complex64::norm_sqr).sum::<f64>()
                * (n_pilots as f64 / syms.len() as f64);
            // Stop once a new "path" holds under 1% of the energy (noise or sidelobe residue), or
            // sits unresolvably close to one already found.
            if !delays.is_empty()
                && (p_energy < 0.01 * total_e
                    || delays
                        .iter()
                        .any(|d: &f64| (d - t).abs() < MIN_SEPARATION * res))
            {
                break;
            }
            for (s, a) in resid.iter_mut().zip(&a) {
                s.add_path(&patterns[s.pattern], theta, -a);
            }
            delays.push(t);
        }
        (delays, peak)
    }
}

/// The symbols as real/imaginary lanes, each pointing at its pilot pattern (symbols with the same
/// subcarrier runs share one).
fn group_patterns(symbols: &[Pilots<'_>]) -> (Vec<Pattern>, Vec<Sym>) {
    let mut patterns: Vec<Pattern> = Vec::new();
    let syms: Vec<Sym> = symbols
        .iter()
        .map(|s| {
            let n = s.freqs.len().min(s.values.len());
            let runs = runs_of(&s.freqs[..n]);
            let pattern = match patterns.iter().position(|p| p.runs == runs) {
                Some(i) => i,
                None => {
                    let lane0 = patterns.iter().map(|p| p.runs.len()).sum();
                    patterns.push(Pattern {
                        runs,
                        count: n,
                        lane0,
                    });
                    patterns.len() - 1
                }
            };
            Sym {
                re: s.values[..n].iter().map(|z| f64::from(z.re)).collect(),
                im: s.values[..n].iter().map(|z| f64::from(z.im)).collect(),
                pattern,
            }
        })
        .collect();
    (patterns, syms)
}

/// The earliest path strong against both the strongest one and the noise (`pilots_noise`: the pilot
/// count and the noise variance). An earlier component closer to the strongest than the resolution `res` is
/// one lobe split in two by the fit (narrow bands: 110 m at 3 MHz), as likely early as late: not a
/// path to trust; then the lobe's single-path `peak` is the estimate, the strongest-path rule of a
/// plain DLL.
fn first_path_delay(
    paths: &[PathEstimate],
    strongest: PathEstimate,
    (n_pilots, noise_var): (f64, f64),
    min_snr: f64,
    res: f64,
    peak: Option<f64>,
) -> f64 {
    let first = paths
        .iter()
        .find(|p| {
            p.power >= FIRST_PATH_MIN_REL * strongest.power
                && p.power * n_pilots / noise_var >= min_snr
        })
        .copied()
        .unwrap_or(strongest);
    let unresolved = paths
        .iter()
        .any(|p| p.delay != first.delay && (p.delay - first.delay).abs() < MIN_RESOLVED * res);
    if first.delay < strongest.delay && unresolved {
        peak.unwrap_or(strongest.delay)
    } else {
        first.delay
    }
}

/// One fit's data and search window: the symbols, their patterns, the FFT size, the delay window
/// [lo, hi] in samples, the pilots' rms-equivalent span and their count.
#[derive(Clone, Copy)]
struct Fit<'a> {
    syms: &'a [Sym],
    patterns: &'a [Pattern],
    n_fft: f64,
    lo: f64,
    hi: f64,
    span: f64,
    n_pilots: usize,
}

impl Fit<'_> {
    /// Joint refinement by variable projection: each delay in turn is searched while the amplitudes
    /// of all paths are re-solved by least squares at every trial, which converges even for paths
    /// closer than the resolution (where fitting one path with the others frozen crawls).
    fn refine(&self, delays: &mut [f64], lanes: &mut Vec<Lanes>) {
        let (n_fft, lo, hi, span) = (self.n_fft, self.lo, self.hi, self.span);
        let w = (n_fft / span).max(0.25);
        let sep = MIN_SEPARATION * n_fft / span;
        for _ in 0..REFINE_SWEEPS {
            let before = delays.to_vec();
            for i in 0..delays.len() {
                let (mut a, mut b) = ((delays[i] - w).max(lo), (delays[i] + w).min(hi));
                // Keep the separation from the neighbours on each side.
                for (j, &dj) in delays.iter().enumerate() {
                    if j == i {
                        continue;
                    }
                    if dj < delays[i] {
                        a = a.max(dj + sep);
                    } else {
                        b = b.min(dj - sep);
                    }
                }
                if a >= b {
                    continue;
                }
                delays[i] = refine_one(self.syms, self.patterns, n_fft, delays, i, (a, b), lanes);
            }
            // Converged (or a lone path, which one sweep places): further sweeps would not move it.
            let moved = before
                .iter()
                .zip(delays.iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f64, f64::max);
            if delays.len() == 1 || moved < REFINE_TOL * w {
                break;
            }
        }
    }

    /// Least-squares amplitudes at the final delays: the power summed over symbols per delay, and the
    /// energy of the residual they leave.
    fn amplitudes(&self, delays: &[f64], lanes: &mut Vec<Lanes>) -> (Vec<f64>, f64) {
        let (syms, patterns) = (self.syms, self.patterns);
        let grams: Vec<Vec<Complex64>> = patterns
            .iter()
            .map(|p| gram(p, self.n_fft, delays))
            .collect();
        let thetas: Vec<f64> = delays.iter().map(|d| TAU * d / self.n_fft).collect();
        let mut noise_e = 0.0;
        let mut power = vec![0.0f64; delays.len()];
        // A^H y per symbol (rows) and delay (columns), the steering of each delay computed once.
        let mut bs = vec![Complex64::new(0.0, 0.0); syms.len() * thetas.len()];
        for (p, &th) in thetas.iter().enumerate() {
            steering(patterns, th, lanes);
            for (k, s) in syms.iter().enumerate() {
                bs[k * thetas.len() + p] = s.dtft(&patterns[s.pattern], lanes);
            }
        }
        for (k, s) in syms.iter().enumerate() {
            let pat = &patterns[s.pattern];
            let b = &bs[k * thetas.len()..(k + 1) * thetas.len()];
            let x = solve(&grams[s.pattern], b, pat.count);
            let mut r = s.clone();
            for (p, &th) in thetas.iter().enumerate() {
                r.add_path(pat, th, -x[p]);
                power[p] += x[p].norm_sqr();
            }
            noise_e += r.energy();
        }
        (power, noise_e)
    }
}

impl PathFitter {
    /// Maximises the energy of `syms` over [lo, hi] by a grid of at least `grid` points and
    /// a one-dimensional search about the grid's best point (`lanes`: a buffer for [`steering`]).
    #[allow(clippy::too_many_arguments)]
    fn argmax(
        &mut self,
        syms: &[Sym],
        patterns: &[Pattern],
        n_fft: f64,
        lo: f64,
        hi: f64,
        grid: usize,
        lanes: &mut Vec<Lanes>,
    ) -> f64 {
        let mut energy = |t: f64| -> f64 {
            steering(patterns, TAU * t / n_fft, lanes);
            syms.iter()
                .map(|s| {
                    let n = s.re.len().max(1) as f64;
                    (s.dtft(&patterns[s.pattern], lanes) / n).norm_sqr()
                })
                .sum()
        };
        let found = match self.grid_comb(syms, patterns, n_fft, lo, hi, grid) {
            Some(b) => Some(b),
            None => self.grid_fft(syms, patterns, n_fft, lo, hi, grid),
        };
        let (best, step) = match found {
            Some(b) => b,
            None => {
                let step = (hi - lo) / grid.max(1) as f64;
                let mut best = lo;
                let mut best_e = f64::MIN;
                for i in 0..=grid {
                    let t = lo + i as f64 * step;
                    let e = energy(t);
                    if e > best_e {
                        best_e = e;
                        best = t;
                    }
                }
                (best, step)
            }
        };
        let (a, b) = ((best - step).max(lo), (best + step).min(hi));
        brent_min(a, b, |t| -energy(t))
    }

    /// The grid maximum of the summed power delay profile over [lo, hi], and the grid step, when every
    /// run of pilots is a comb of one whole spacing df (an LTE symbol: 3 or 6 subcarriers) and
    /// [lo, hi] is shorter than the profile's period N / df: per run, one inverse FFT over the comb
    /// index (zero-padded so that its delay step N / (df P) is at least as fine as `grid` points),
    /// the runs' profiles summed with their exact offsets exp(j 2 pi f0 t / N). At 20 MHz that is a
    /// 1024-point FFT per run instead of 8192 points over the whole band.
    fn grid_comb(
        &mut self,
        syms: &[Sym],
        patterns: &[Pattern],
        n_fft: f64,
        lo: f64,
        hi: f64,
        grid: usize,
    ) -> Option<(f64, f64)> {
        let runs = || patterns.iter().flat_map(|p| p.runs.iter());
        let df = runs().find(|r| r.len > 1)?.df;
        let whole = |v: f64| (v - v.round()).abs() < RUN_TOL;
        if !(df >= 1.0 && whole(df))
            || runs().any(|r| (r.len > 1 && (r.df - df).abs() > RUN_TOL) || !whole(r.f0))
            || (hi - lo) * df >= n_fft
        {
            return None;
        }
        let max_len = runs().map(|r| r.len).max()?;
        let want = (grid.max(1) as f64 * n_fft / ((hi - lo) * df)).ceil() as usize;
        let p = want.max(max_len).next_power_of_two();
        let step = n_fft / (df * p as f64);
        let i_lo = (lo / step).ceil() as i64;
        let i_hi = (hi / step).floor() as i64;
        let cnt = usize::try_from(i_hi - i_lo + 1).ok().filter(|&c| c > 0)?;
        let fft = self.planner.plan_fft_inverse(p);
        self.buf.resize(p, Complex32::default());
        self.scratch
            .resize(fft.get_inplace_scratch_len(), Complex32::default());
        let mut power = vec![0.0f64; cnt];
        let mut acc = vec![Complex64::new(0.0, 0.0); cnt];
        for s in syms {
            acc.fill(Complex64::new(0.0, 0.0));
            for r in &patterns[s.pattern].runs {
                let buf = &mut self.buf[..p];
                // The run's pilots, then zeros (only the padding needs clearing: p >= r.len).
                let (re, im) = (
                    &s.re[r.start..r.start + r.len],
                    &s.im[r.start..r.start + r.len],
                );
                for ((b, &x), &y) in buf[..r.len].iter_mut().zip(re).zip(im) {
                    *b = Complex32::new(x as f32, y as f32);
                }
                buf[r.len..].fill(Complex32::default());
                fft.process_with_scratch(buf, &mut self.scratch);
                // The run's offset f0 at t = k * step: exp(j 2 pi k f0 / (df P)), by recurrence, as
                // a table kept between calls (it depends on the run and the grid only: the same for
                // every symbol of the pattern, every CLEAN pass and, while locked, every frame).
                let w = TAU * r.f0 / (df * p as f64);
                let key = (w.to_bits(), i_lo, cnt);
                let ti = match self.comb.iter().position(|t| t.0 == key) {
                    Some(ti) => ti,
                    None => {
                        if self.comb.len() >= COMB_TABLES {
                            self.comb.clear();
                        }
                        let mut ph = Complex64::from_polar(1.0, w * i_lo as f64);
                        let st = Complex64::from_polar(1.0, w);
                        let table = (0..cnt)
                            .map(|_| {
                                let v = ph;
                                ph *= st;
                                v
                            })
                            .collect();
                        self.comb.push((key, table));
                        self.comb.len() - 1
                    }
                };
                // Grid point j reads bin (i_lo + j) mod P: at most one wrap, as cnt <= P.
                let k0 = i_lo.rem_euclid(p as i64) as usize;
                let (head, tail) = acc.split_at_mut((p - k0).min(cnt));
                let (th, tt) = self.comb[ti].1.split_at(head.len());
                simd::cmac_f32(head, th, &buf[k0..]);
                simd::cmac_f32(tail, tt, buf);
            }
            for (pw, a) in power.iter_mut().zip(&acc) {
                *pw += a.norm_sqr();
            }
        }
        let j = power
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(j, _)| j)?;
        Some(((i_lo + j as i64) as f64 * step, step))
    }

    /// The same for pilots at any whole subcarrier indices: the whole delay profile of each symbol by
    /// one inverse FFT over its frequencies, zero-padded so that the delay spacing N / P is that
    /// fine. None if the pilot frequencies are not whole subcarrier indices.
    fn grid_fft(
        &mut self,
        syms: &[Sym],
        patterns: &[Pattern],
        n_fft: f64,
        lo: f64,
        hi: f64,
        grid: usize,
    ) -> Option<(f64, f64)> {
        let all = || patterns.iter().flat_map(Pattern::freqs);
        let fmin = all().fold(f64::INFINITY, f64::min);
        let fmax = all().fold(f64::NEG_INFINITY, f64::max);
        if !(fmin.is_finite() && fmax.is_finite())
            || all().any(|f| f.fract() != 0.0)
            || hi - lo >= n_fft
        {
            return None;
        }
        let want = (grid.max(1) as f64 * n_fft / (hi - lo)).ceil() as usize;
        let p = want.max((fmax - fmin) as usize + 1).next_power_of_two();
        let fft = self.planner.plan_fft_inverse(p);
        self.buf.resize(p, Complex32::default());
        self.scratch
            .resize(fft.get_inplace_scratch_len(), Complex32::default());
        let step = n_fft / p as f64;
        let i_lo = (lo / step).ceil() as i64;
        let i_hi = (hi / step).floor() as i64;
        let mut power = vec![0.0f64; usize::try_from(i_hi - i_lo + 1).ok()?];
        for s in syms {
            let buf = &mut self.buf[..p];
            buf.fill(Complex32::default());
            for (m, f) in patterns[s.pattern].freqs().enumerate() {
                buf[(f - fmin) as usize] += Complex32::new(s.re[m] as f32, s.im[m] as f32);
            }
            fft.process_with_scratch(buf, &mut self.scratch);
            for (j, pw) in power.iter_mut().enumerate() {
                let i = (i_lo + j as i64).rem_euclid(p as i64) as usize;
                *pw += f64::from(buf[i].norm_sqr());
            }
        }
        let j = power
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(j, _)| j)?;
        Some(((i_lo + j as i64) as f64 * step, step))
    }
}

/// The delay of path `i` in [a, b] that leaves the least residual energy after the least-squares fit
/// of all paths (the others at `delays`) in every symbol: a search on the explained
/// energy sum b^H G^-1 b (Brent's method). Only path i's column changes between trials, so the others' A^H y and
/// Gram entries are computed once, and the Gram entries are closed forms (no pass over the pilots).
fn refine_one(
    syms: &[Sym],
    patterns: &[Pattern],
    n_fft: f64,
    delays: &[f64],
    i: usize,
    (a, b): (f64, f64),
    lanes: &mut Vec<Lanes>,
) -> f64 {
    let p = delays.len();
    let mut grams: Vec<Vec<Complex64>> =
        patterns.iter().map(|pt| gram(pt, n_fft, delays)).collect();
    let mut rhs: Vec<Vec<Complex64>> = vec![vec![Complex64::new(0.0, 0.0); p]; syms.len()];
    for (j, d) in delays.iter().enumerate() {
        steering(patterns, TAU * d / n_fft, lanes);
        for (s, bv) in syms.iter().zip(rhs.iter_mut()) {
            bv[j] = s.dtft(&patterns[s.pattern], lanes);
        }
    }
    let cost = |t: f64| -> f64 {
        for (pt, g) in patterns.iter().zip(grams.iter_mut()) {
            for (j, &dj) in delays.iter().enumerate() {
                if j != i {
                    let v = pt.kernel(TAU * (t - dj) / n_fft);
                    g[i * p + j] = v;
                    g[j * p + i] = v.conj();
                }
            }
        }
        steering(patterns, TAU * t / n_fft, lanes);
        let mut explained = 0.0;
        for (s, bv) in syms.iter().zip(rhs.iter_mut()) {
            let pt = &patterns[s.pattern];
            bv[i] = s.dtft(pt, lanes);
            let x = solve(&grams[s.pattern], bv, pt.count);
            explained += bv
                .iter()
                .zip(&x)
                .map(|(b, x)| (b.conj() * x).re)
                .sum::<f64>();
        }
        -explained
    };
    brent_min(a, b, cost)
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

    /// The closed-form Gram entries (Dirichlet kernel per run) equal the sum over the pilots, also
    /// where sin(x) vanishes (the limit branch), and runs split at the DC gap.
    #[test]
    fn closed_form_kernel_matches_the_direct_sum() {
        let freqs: Vec<f64> = (-300..300)
            .step_by(6)
            .map(|f| if f >= 0 { f as f64 + 1.0 } else { f as f64 })
            .collect();
        let runs = runs_of(&freqs);
        assert_eq!(runs.len(), 2, "{runs:?}");
        let pat = Pattern {
            runs,
            count: freqs.len(),
            lane0: 0,
        };
        for phi in [0.0, 1e-7, 0.013, -0.4, TAU / 6.0, TAU / 3.0 + 1e-12, 2.9] {
            let direct: Complex64 = freqs
                .iter()
                .map(|&f| Complex64::from_polar(1.0, phi * f))
                .sum();
            let closed = pat.kernel(phi);
            assert!(
                (closed - direct).norm() < 1e-8,
                "phi {phi}: {closed} vs {direct}"
            );
        }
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
