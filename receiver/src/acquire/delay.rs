//! Maximum-likelihood fractional delay from pilots: the delay tau that best explains the linear phase
//! across subcarriers, maximising sum over symbols of |sum_k z_k exp(j 2 pi f_k tau / N)|^2.

use crate::Complex32;

/// One symbol's de-modulated pilots: (frequency index in subcarrier spacings, received * conj(pilot)).
pub type PilotSymbol = Vec<(f64, Complex32)>;

fn score(symbols: &[PilotSymbol], n_fft: f64, tau: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * tau / n_fft;
    symbols
        .iter()
        .map(|s| {
            let c: Complex32 = s
                .iter()
                .map(|&(f, z)| z * Complex32::from_polar(1.0, (w * f) as f32))
                .sum();
            f64::from(c.norm_sqr())
        })
        .sum()
}

/// `score` for pilots on whole subcarriers, given as (index - lo, z): one phasor per
/// subcarrier from a table, not one sin/cos per pilot.
fn score_indexed(
    symbols: &[Vec<(usize, Complex32)>],
    lo: i64,
    span: usize,
    n_fft: f64,
    tau: f64,
    table: &mut Vec<Complex32>,
) -> f64 {
    let w = 2.0 * std::f64::consts::PI * tau / n_fft;
    // The phasors by a recurrence in f64 from two exact ones: over a few hundred steps its error
    // (~1e-16 per step) stays far below f32 resolution, at a multiply instead of a sin/cos each.
    let (s0, c0) = (w * lo as f64).sin_cos();
    let (s1, c1) = w.sin_cos();
    let (mut re, mut im) = (c0, s0);
    table.clear();
    table.extend((0..span).map(|_| {
        let v = Complex32::new(re as f32, im as f32);
        (re, im) = (re * c1 - im * s1, re * s1 + im * c1);
        v
    }));
    symbols
        .iter()
        .map(|s| {
            let c: Complex32 = s.iter().map(|&(i, z)| z * table[i]).sum();
            f64::from(c.norm_sqr())
        })
        .sum()
}

/// The smallest and largest frequency index when every pilot is on a whole subcarrier within a
/// span a table covers cheaply (LTE: at most 1200 subcarriers), else None.
fn integer_span(symbols: &[PilotSymbol]) -> Option<(i64, i64)> {
    const MAX_SPAN: i64 = 4096;
    let mut lo = i64::MAX;
    let mut hi = i64::MIN;
    for &(f, _) in symbols.iter().flatten() {
        if f.fract() != 0.0 || !f.is_finite() || f.abs() > MAX_SPAN as f64 {
            return None;
        }
        lo = lo.min(f as i64);
        hi = hi.max(f as i64);
    }
    (lo <= hi).then_some((lo, hi))
}

/// Grid step of the first, coarse pass of `ml_delay`, samples: the score's main lobe is about
/// N / (pilot span) wide (2 samples for the 62 PSS subcarriers at N = 128), so a quarter sample puts
/// a grid point within its top and the fine pass only searches about that point.
const COARSE_STEP: f64 = 0.25;

/// The delay (samples at the FFT's rate, N = `n_fft`) in [-range, range] that maximises the pilot
/// energy after phase-ramp removal: a grid of `step` refined by a parabola through the best three.
/// Coherent within a symbol, non-coherent across symbols (their common phases may differ). The
/// grid is searched coarse to fine: every COARSE_STEP first, then every `step` within one coarse
/// step of the best coarse point (where the whole grid's maximum lies unless the score has two
/// near-equal peaks, i.e. at noise level).
pub fn ml_delay(symbols: &[PilotSymbol], n_fft: f64, range: f64, step: f64) -> f64 {
    let n = (range / step).ceil() as i64;
    let mut table = Vec::new();
    // The span and the pilots' table indices are found once, not at every trial delay.
    let indexed = integer_span(symbols).map(|(lo, hi)| {
        let idx: Vec<Vec<(usize, Complex32)>> = symbols
            .iter()
            .map(|s| {
                s.iter()
                    .map(|&(f, z)| ((f as i64 - lo) as usize, z))
                    .collect()
            })
            .collect();
        (idx, lo, (hi - lo + 1) as usize)
    });
    let mut eval = |i: i64| -> f64 {
        let t = i as f64 * step;
        match &indexed {
            Some((idx, lo, span)) => score_indexed(idx, *lo, *span, n_fft, t, &mut table),
            None => score(symbols, n_fft, t),
        }
    };
    // Grid indices -n..=n; the coarse pass visits every `stride`-th of them.
    let stride = ((COARSE_STEP / step).round() as i64).max(1);
    let mut scores: Vec<Option<f64>> = vec![None; (2 * n + 1) as usize];
    let mut at = |i: i64, eval: &mut dyn FnMut(i64) -> f64| -> f64 {
        let slot = &mut scores[(i + n) as usize];
        *slot.get_or_insert_with(|| eval(i))
    };
    let mut coarse_best = (-n, f64::NEG_INFINITY);
    let mut i = -n;
    loop {
        let v = at(i, &mut eval);
        if v > coarse_best.1 {
            coarse_best = (i, v);
        }
        if i == n {
            break;
        }
        i = (i + stride).min(n);
    }
    let (lo, hi) = (
        (coarse_best.0 - stride).max(-n),
        (coarse_best.0 + stride).min(n),
    );
    let mut best = coarse_best;
    for i in lo..=hi {
        let v = at(i, &mut eval);
        if v > best.1 {
            best = (i, v);
        }
    }
    let bi = best.0;
    if bi == -n || bi == n {
        return bi as f64 * step;
    }
    let (a, b, c) = (at(bi - 1, &mut eval), best.1, at(bi + 1, &mut eval));
    let den = a - 2.0 * b + c;
    let off = if den.abs() > 0.0 {
        0.5 * (a - c) / den
    } else {
        0.0
    };
    bi as f64 * step + off.clamp(-1.0, 1.0) * step
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_fractional_delay() {
        let tau = 0.37;
        let sym: PilotSymbol = (-31..=31)
            .filter(|&f| f != 0)
            .map(|f| {
                let ph = -2.0 * std::f64::consts::PI * f as f64 * tau / 128.0;
                (f as f64, Complex32::from_polar(2.0, ph as f32 + 0.4))
            })
            .collect();
        let est = ml_delay(&[sym], 128.0, 2.0, 0.05);
        assert!((est - tau).abs() < 0.01, "{est}");
    }
}
