//! First-arriving-path delay from CRS channel estimates over the full bandwidth: the channel frequency
//! response of every CRS symbol, paths found one by one (CLEAN) on the power delay profile and refined
//! jointly, and the earliest significant path taken: not the strongest, which multipath may be.

use crate::Complex32;
use num_complex::Complex64;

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

/// exp(-j 2 pi f d / N) over the pilot frequencies f of a symbol, in order: a recurrence across
/// uniformly spaced pilots (one complex multiply each instead of a sin/cos, the path fit's hot loop),
/// restarted exactly wherever the spacing changes (the DC gap). f64 keeps the drift over a symbol's
/// few hundred pilots under 1e-12.
struct Steer {
    w: f64,
    last: f64,
    df: f64,
    step: Complex64,
    ph: Complex64,
}

impl Steer {
    fn new(n_fft: f64, delay: f64) -> Self {
        Steer {
            w: -2.0 * std::f64::consts::PI * delay / n_fft,
            last: f64::NAN,
            df: f64::NAN,
            step: Complex64::new(1.0, 0.0),
            ph: Complex64::new(1.0, 0.0),
        }
    }

    /// The phasor at pilot frequency `f` (called with the symbol's pilots in order).
    #[inline]
    fn at(&mut self, f: f64) -> Complex64 {
        let df = f - self.last;
        if (df - self.df).abs() < 1e-9 {
            self.ph *= self.step;
        } else {
            if df.is_finite() {
                self.df = df;
                self.step = Complex64::from_polar(1.0, self.w * df);
            }
            self.ph = Complex64::from_polar(1.0, self.w * f);
        }
        self.last = f;
        self.ph
    }
}

#[inline]
fn c64(z: Complex32) -> Complex64 {
    Complex64::new(f64::from(z.re), f64::from(z.im))
}

/// The Gram matrix A^H A (p x p, row-major) of the steering vectors of `delays` over the pilots of
/// `cfr`: it depends on the pilot frequencies only, so symbols sharing a pilot pattern share it.
fn gram(cfr: &Cfr, n_fft: f64, delays: &[f64]) -> Vec<Complex64> {
    let p = delays.len();
    let mut g = vec![Complex64::new(0.0, 0.0); p * p];
    let mut col = vec![Complex64::new(0.0, 0.0); p];
    let mut steer: Vec<Steer> = delays.iter().map(|&d| Steer::new(n_fft, d)).collect();
    for &(f, _) in cfr {
        for (c, st) in col.iter_mut().zip(steer.iter_mut()) {
            *c = st.at(f);
        }
        for r in 0..p {
            for c in r..p {
                g[r * p + c] += col[r].conj() * col[c];
            }
        }
    }
    for r in 0..p {
        for c in 0..r {
            g[r * p + c] = g[c * p + r].conj();
        }
    }
    g
}

/// A^H y for the steering vectors of `delays`, and ||y||^2.
fn rhs(cfr: &Cfr, n_fft: f64, delays: &[f64]) -> (Vec<Complex64>, f64) {
    let mut b = vec![Complex64::new(0.0, 0.0); delays.len()];
    let mut steer: Vec<Steer> = delays.iter().map(|&d| Steer::new(n_fft, d)).collect();
    let mut yy = 0.0;
    for &(f, z) in cfr {
        let z = c64(z);
        yy += z.norm_sqr();
        for (br, st) in b.iter_mut().zip(steer.iter_mut()) {
            *br += st.at(f).conj() * z;
        }
    }
    (b, yy)
}

/// Solves (G + reg I) x = b by Gaussian elimination with partial pivoting; the light regularisation
/// keeps coinciding delays from making G singular.
fn solve(mut g: Vec<Complex64>, mut b: Vec<Complex64>, n_pilots: usize) -> Vec<Complex64> {
    let p = b.len();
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
    let mut x = vec![Complex64::new(0.0, 0.0); p];
    for r in (0..p).rev() {
        let mut acc = b[r];
        for k in r + 1..p {
            acc -= g[r * p + k] * x[k];
        }
        x[r] = acc / g[r * p + r];
    }
    x
}

/// Least-squares complex amplitudes of paths at `delays` in one symbol, and the residual energy
/// ||y||^2 - Re(b^H x) of the fit (the normal equations (A^H A) x = A^H y).
fn ls_fit(cfr: &Cfr, n_fft: f64, delays: &[f64]) -> (Vec<Complex64>, f64) {
    let g = gram(cfr, n_fft, delays);
    let (b, yy) = rhs(cfr, n_fft, delays);
    let x = solve(g, b.clone(), cfr.len());
    let explained: f64 = b.iter().zip(&x).map(|(b, x)| (b.conj() * x).re).sum();
    (x, (yy - explained).max(0.0))
}

/// Least-squares complex amplitudes of paths at `delays` in one symbol.
fn ls_amplitudes(cfr: &Cfr, n_fft: f64, delays: &[f64]) -> Vec<Complex32> {
    ls_fit(cfr, n_fft, delays)
        .0
        .iter()
        .map(|v| Complex32::new(v.re as f32, v.im as f32))
        .collect()
}

/// Residual energy after the least-squares fit of paths at `delays` in every symbol.
fn projection_cost(symbols: &[Cfr], n_fft: f64, delays: &[f64]) -> f64 {
    // Symbols of the same pilot pattern (first frequency and count) share one Gram matrix.
    let mut grams: Vec<(Option<f64>, usize, Vec<Complex64>)> = Vec::new();
    let mut cost = 0.0;
    for s in symbols {
        let key = (s.first().map(|p| p.0), s.len());
        let g = match grams.iter().find(|g| (g.0, g.1) == key) {
            Some(g) => g.2.clone(),
            None => {
                let g = gram(s, n_fft, delays);
                grams.push((key.0, key.1, g.clone()));
                g
            }
        };
        let (b, yy) = rhs(s, n_fft, delays);
        let x = solve(g, b.clone(), s.len());
        let explained: f64 = b.iter().zip(&x).map(|(b, x)| (b.conj() * x).re).sum();
        cost += (yy - explained).max(0.0);
    }
    cost
}

/// Minimises `f` on [a, b] by golden-section search.
fn golden_min(mut a: f64, mut b: f64, f: impl Fn(f64) -> f64) -> f64 {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..GOLDEN_ITERS {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    0.5 * (a + b)
}

/// Per-symbol complex amplitude of a path at `delay` (samples, N-point FFT), from residual `cfr`.
fn amplitude(cfr: &Cfr, n_fft: f64, delay: f64) -> Complex32 {
    let mut st = Steer::new(n_fft, delay);
    let s: Complex64 = cfr.iter().map(|&(f, z)| c64(z) * st.at(f).conj()).sum();
    let a = s / cfr.len().max(1) as f64;
    Complex32::new(a.re as f32, a.im as f32)
}

fn energy(symbols: &[Cfr], n_fft: f64, delay: f64) -> f64 {
    symbols
        .iter()
        .map(|s| f64::from(amplitude(s, n_fft, delay).norm_sqr()))
        .sum()
}

fn subtract(symbols: &mut [Cfr], n_fft: f64, delay: f64, amps: &[Complex32], sign: f32) {
    for (s, &a) in symbols.iter_mut().zip(amps) {
        let mut st = Steer::new(n_fft, delay);
        let a = c64(a) * f64::from(sign);
        for (f, z) in s.iter_mut() {
            let m = a * st.at(*f);
            *z -= Complex32::new(m.re as f32, m.im as f32);
        }
    }
}

/// The best delay of the energy on a grid at least as fine as `grid` points over [lo, hi], and the
/// grid's step: the whole delay profile of each symbol by one inverse FFT over its (integer) pilot
/// frequencies, zero-padded so that the FFT's delay spacing N / P is that fine, instead of a
/// correlation per grid point (the fit's costliest loop at 20 MHz: ~700 points x 800 pilots).
/// None if the pilot frequencies are not whole subcarrier indices.
fn grid_argmax_fft(
    symbols: &[Cfr],
    n_fft: f64,
    lo: f64,
    hi: f64,
    grid: usize,
) -> Option<(f64, f64)> {
    let fmin = symbols
        .iter()
        .flatten()
        .map(|p| p.0)
        .fold(f64::INFINITY, f64::min);
    let fmax = symbols
        .iter()
        .flatten()
        .map(|p| p.0)
        .fold(f64::NEG_INFINITY, f64::max);
    if !(fmin.is_finite() && fmax.is_finite())
        || symbols.iter().flatten().any(|p| p.0.fract() != 0.0)
        || hi - lo >= n_fft
    {
        return None;
    }
    let want = (grid.max(1) as f64 * n_fft / (hi - lo)).ceil() as usize;
    let p = want.max((fmax - fmin) as usize + 1).next_power_of_two();
    let fft = rustfft::FftPlanner::<f32>::new().plan_fft_inverse(p);
    let mut buf = vec![Complex32::default(); p];
    let mut scratch = vec![Complex32::default(); fft.get_inplace_scratch_len()];
    let step = n_fft / p as f64;
    let i_lo = (lo / step).ceil() as i64;
    let i_hi = (hi / step).floor() as i64;
    let mut power = vec![0.0f64; usize::try_from(i_hi - i_lo + 1).ok()?];
    for s in symbols {
        buf.fill(Complex32::default());
        for &(f, z) in s {
            buf[(f - fmin) as usize] += z;
        }
        fft.process_with_scratch(&mut buf, &mut scratch);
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

/// Maximises the energy over [lo, hi] by a grid of `grid` points and golden-section refinement.
fn argmax(symbols: &[Cfr], n_fft: f64, lo: f64, hi: f64, grid: usize) -> f64 {
    let (best, step) = match grid_argmax_fft(symbols, n_fft, lo, hi, grid) {
        Some(b) => b,
        None => {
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
            (best, step)
        }
    };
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
    let mut peak = None;
    for _ in 0..MAX_PATHS {
        let t = argmax(&resid, n_fft, lo, hi, grid);
        // The single-path peak of the whole profile: the answer when the fit cannot resolve paths.
        peak.get_or_insert(t);
        let a: Vec<Complex32> = resid.iter().map(|s| amplitude(s, n_fft, t)).collect();
        let p_energy: f64 = a.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>()
            * (n_pilots as f64 / symbols.len() as f64);
        // Stop once a new "path" holds under 1% of the energy (noise or sidelobe residue), or sits
        // unresolvably close to one already found.
        let res = n_fft / span;
        if !delays.is_empty()
            && (p_energy < 0.01 * total_e
                || delays
                    .iter()
                    .any(|d: &f64| (d - t).abs() < MIN_SEPARATION * res))
        {
            break;
        }
        subtract(&mut resid, n_fft, t, &a, 1.0);
        delays.push(t);
        amps.push(a);
    }
    // Joint refinement by variable projection: each delay in turn is searched while the amplitudes of
    // all paths are re-solved by least squares at every trial, which converges even for paths closer
    // than the resolution (where fitting one path with the others frozen crawls).
    let w = (n_fft / span).max(0.25);
    for _ in 0..REFINE_SWEEPS {
        let before = delays.clone();
        for i in 0..delays.len() {
            let (mut a, mut b) = ((delays[i] - w).max(lo), (delays[i] + w).min(hi));
            // Keep the separation from the neighbours on each side.
            let sep = MIN_SEPARATION * n_fft / span;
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
            delays[i] = golden_min(a, b, |t| {
                let mut d = delays.clone();
                d[i] = t;
                projection_cost(symbols, n_fft, &d)
            });
        }
        // Converged (or a lone path, which one sweep places): further sweeps would not move it.
        let moved = before
            .iter()
            .zip(&delays)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, f64::max);
        if delays.len() == 1 || moved < REFINE_TOL * w {
            break;
        }
    }
    resid = symbols.to_vec();
    for s in resid.iter_mut() {
        let a = ls_amplitudes(s, n_fft, &delays);
        for (p, &d) in delays.iter().enumerate() {
            let mut st = Steer::new(n_fft, d);
            for (f, z) in s.iter_mut() {
                let m = c64(a[p]) * st.at(*f);
                *z -= Complex32::new(m.re as f32, m.im as f32);
            }
        }
    }
    amps = symbols
        .iter()
        .map(|s| ls_amplitudes(s, n_fft, &delays))
        .collect::<Vec<_>>();
    // amps is per symbol; turn it into per path for the power figures below.
    let amps: Vec<Vec<Complex32>> = (0..delays.len())
        .map(|p| amps.iter().map(|a| a[p]).collect())
        .collect();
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
    // An earlier component closer to the strongest than the resolution is one lobe split in two by
    // the fit (narrow bands: 110 m at 3 MHz), as likely early as late: not a path to trust. Then the
    // lobe's single-path peak is the estimate, the strongest-path rule of a plain DLL.
    let res = n_fft / span;
    let unresolved = paths
        .iter()
        .any(|p| p.delay != first.delay && (p.delay - first.delay).abs() < MIN_RESOLVED * res);
    let first_delay = if first.delay < strongest.delay && unresolved {
        peak.unwrap_or(strongest.delay)
    } else {
        first.delay
    };
    Some(DelayEstimate {
        first_path: first_delay,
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
