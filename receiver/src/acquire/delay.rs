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
    table.clear();
    table.extend((0..span).map(|i| {
        let (s, c) = (w * (lo + i as i64) as f64).sin_cos();
        Complex32::new(c as f32, s as f32)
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

/// The delay (samples at the FFT's rate, N = `n_fft`) in [-range, range] that maximises the pilot
/// energy after phase-ramp removal: a grid of `step` refined by a parabola through the best three.
/// Coherent within a symbol, non-coherent across symbols (their common phases may differ).
pub fn ml_delay(symbols: &[PilotSymbol], n_fft: f64, range: f64, step: f64) -> f64 {
    let n = (range / step).ceil() as i64;
    let taus: Vec<f64> = (-n..=n).map(|i| i as f64 * step).collect();
    let mut table = Vec::new();
    // The span and the pilots' table indices are found once, not at every trial delay.
    let scores: Vec<f64> = match integer_span(symbols) {
        Some((lo, hi)) => {
            let indexed: Vec<Vec<(usize, Complex32)>> = symbols
                .iter()
                .map(|s| {
                    s.iter()
                        .map(|&(f, z)| ((f as i64 - lo) as usize, z))
                        .collect()
                })
                .collect();
            let span = (hi - lo + 1) as usize;
            taus.iter()
                .map(|&t| score_indexed(&indexed, lo, span, n_fft, t, &mut table))
                .collect()
        }
        None => taus.iter().map(|&t| score(symbols, n_fft, t)).collect(),
    };
    let Some((bi, _)) = scores.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else {
        return 0.0;
    };
    if bi == 0 || bi + 1 == scores.len() {
        return taus[bi];
    }
    let (a, b, c) = (scores[bi - 1], scores[bi], scores[bi + 1]);
    let den = a - 2.0 * b + c;
    let off = if den.abs() > 0.0 {
        0.5 * (a - c) / den
    } else {
        0.0
    };
    taus[bi] + off.clamp(-1.0, 1.0) * step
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
