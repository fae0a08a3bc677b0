//! From a PSS peak to a cell identity and frame timing: the PSS and SSS symbols of every half-frame are
//! demodulated, the fractional timing taken from the PSS phase slope, and N_ID_1, the subframe parity
//! and the CP type decided by the SSS, combined coherently over all occurrences.

use super::delay::{ml_delay, PilotSymbol};
use super::pss_search::{HALF_FRAME, SEARCH_RATE_HZ, TEMPLATE_LEN};
use crate::lte::numerology::{CyclicPrefix, Numerology};
use crate::lte::ofdm::OfdmDemodulator;
use crate::lte::pss::{pss_sequence, pss_symbol_in_slot, sync_subcarrier, SYNC_LEN};
use crate::lte::sss::{sss_sequence, N_ID_1_MAX};
use crate::Complex32;
use std::sync::OnceLock;

/// The PSS peak is at the best integer lag, so the true start lies within +-0.5 sample of it; search
/// +-1.5 to tolerate a peak shifted by noise (1.92 Msps samples).
const PSS_DELAY_RANGE: f64 = 1.5;
/// Grid step of the delay search before parabolic refinement (1.92 Msps samples).
const PSS_DELAY_STEP: f64 = 0.05;

/// The 62 PSS and SSS subcarriers of one half-frame, after fractional-timing correction.
#[derive(Debug, Clone)]
struct Occurrence {
    /// Index (in the 1.92 Msps signal) of the PSS body start used for the FFT.
    pss_body: usize,
    pss: [Complex32; SYNC_LEN],
    sss: [Complex32; SYNC_LEN],
    /// Channel estimate from the PSS (flat over the 62 subcarriers).
    h: Complex32,
}

/// What the SSS decided.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncResult {
    pub n_id_1: u16,
    pub n_id_2: u8,
    pub cp: CyclicPrefix,
    /// First sample of a subframe 0 at 1.92 Msps (fractional), the earliest at index >= 0.
    pub frame_start: f64,
    /// Residual carrier offset measured between the SSS and PSS symbols, Hz.
    pub cfo_residual_hz: f64,
    /// Best SSS metric over the runner-up (>= 1): the confidence of the N_ID_1 decision.
    pub sss_ratio: f64,
    /// Per-RE SNR estimated on the PSS, dB.
    pub snr_db: f64,
    /// Half-frames used.
    pub occurrences: usize,
}

/// The SSS of every N_ID_1 for one N_ID_2, subframes 0 and 5, as real +-1 values: built once per
/// process (168 x 2 sequences per root), since every PSS candidate tests all of them.
fn sss_table(n_id_2: u8) -> &'static [[[f32; SYNC_LEN]; 2]] {
    static TABLES: [OnceLock<Vec<[[f32; SYNC_LEN]; 2]>>; 3] =
        [OnceLock::new(), OnceLock::new(), OnceLock::new()];
    TABLES[usize::from(n_id_2 % 3)].get_or_init(|| {
        (0..=N_ID_1_MAX)
            .map(|n1| [0u8, 5].map(|sf| sss_sequence(n1, n_id_2 % 3, sf).map(|v| v.re)))
            .collect()
    })
}

/// The frequency index (in subcarrier spacings, DC excluded) of PSS/SSS element n.
fn sync_freq(num: &Numerology, n: usize) -> f64 {
    num.subcarrier_freq_index(sync_subcarrier(num, n)) as f64
}

fn demod_sync(
    demod: &mut OfdmDemodulator,
    num: &Numerology,
    y: &[Complex32],
    body: usize,
    out: &mut [Complex32; SYNC_LEN],
) {
    let mut res = vec![Complex32::default(); num.n_sc()];
    demod.demodulate_symbol(&y[body..body + num.fft_size], &mut res);
    for (n, o) in out.iter_mut().enumerate() {
        *o = res[sync_subcarrier(num, n)];
    }
}

/// Samples from the start of the SSS body to the start of the PSS body at 1.92 Msps.
fn sss_to_pss(cp: CyclicPrefix) -> usize {
    let num = Numerology::central_6rb(cp);
    num.cp_len(pss_symbol_in_slot(cp)) + num.fft_size
}

/// Decides N_ID_1, parity and CP for a PSS peak of root `n_id_2` at `lag` (mod HALF_FRAME) in `y`
/// (1.92 Msps, carrier offset already removed up to the grid step). None if no half-frame fits.
pub fn detect_sss(y: &[Complex32], n_id_2: u8, lag: usize) -> Option<SyncResult> {
    let mut best: Option<SyncResult> = None;
    let mut best_metric = 0.0;
    for cp in [CyclicPrefix::Normal, CyclicPrefix::Extended] {
        if let Some((r, m)) = detect_sss_cp(y, n_id_2, lag, cp) {
            if m > best_metric {
                best_metric = m;
                best = Some(r);
            }
        }
    }
    best
}

fn detect_sss_cp(
    y: &[Complex32],
    n_id_2: u8,
    lag: usize,
    cp: CyclicPrefix,
) -> Option<(SyncResult, f64)> {
    let num = Numerology::central_6rb(cp);
    let mut demod = OfdmDemodulator::new(&num);
    let p = pss_sequence(n_id_2);
    let back = sss_to_pss(cp);
    let mut occ = Vec::new();
    let mut pb = lag;
    while pb + TEMPLATE_LEN <= y.len() {
        if pb >= back {
            let mut o = Occurrence {
                pss_body: pb,
                pss: [Complex32::default(); SYNC_LEN],
                sss: [Complex32::default(); SYNC_LEN],
                h: Complex32::default(),
            };
            demod_sync(&mut demod, &num, y, pb, &mut o.pss);
            demod_sync(&mut demod, &num, y, pb - back, &mut o.sss);
            occ.push(o);
        }
        pb += HALF_FRAME;
    }
    if occ.is_empty() {
        return None;
    }
    // Fractional timing: the ML delay of the PSS over all occurrences (both symbols share it).
    let pilots: Vec<PilotSymbol> = occ
        .iter()
        .map(|o| {
            (0..SYNC_LEN)
                .map(|n| (sync_freq(&num, n), o.pss[n] * p[n].conj()))
                .collect()
        })
        .collect();
    let tau = ml_delay(
        &pilots,
        num.fft_size as f64,
        PSS_DELAY_RANGE,
        PSS_DELAY_STEP,
    );
    let mut sig = 0.0f64;
    let mut noise = 0.0f64;
    for o in &mut occ {
        for n in 0..SYNC_LEN {
            let ph = 2.0 * std::f64::consts::PI * sync_freq(&num, n) * tau / num.fft_size as f64;
            let rot = Complex32::from_polar(1.0, ph as f32);
            o.pss[n] *= rot;
            o.sss[n] *= rot;
        }
        let h: Complex32 = o
            .pss
            .iter()
            .zip(&p)
            .map(|(a, b)| a * b.conj())
            .sum::<Complex32>()
            / SYNC_LEN as f32;
        o.h = h;
        sig += f64::from(h.norm_sqr());
        noise += o
            .pss
            .iter()
            .zip(&p)
            .map(|(a, b)| f64::from((a - h * b).norm_sqr()))
            .sum::<f64>()
            / (SYNC_LEN - 1) as f64;
    }
    let snr = (sig / noise.max(1e-30)).max(1e-6);
    // SSS: m_j = sum_n Y_sss conj(S) conj(h_j) for the subframe hypothesis of occurrence j; the
    // residual carrier offset turns every m_j by the same angle, so |sum_j m_j| combines coherently.
    // The SSS values are real (+-1), so the occurrences of each subframe hypothesis fold into one
    // channel-weighted sum first: a[j % 2][n] = sum over those j of Y_sss,j[n] conj(h_j).
    let mut folded = [[Complex32::default(); SYNC_LEN]; 2];
    for (j, o) in occ.iter().enumerate() {
        let hc = o.h.conj();
        for (f, &v) in folded[j % 2].iter_mut().zip(&o.sss) {
            *f += v * hc;
        }
    }
    let table = sss_table(n_id_2);
    // The best hypothesis and, per N_ID_1, its better parity: one pass, no sort.
    let mut best: Option<(f32, Complex32, u16, usize)> = None;
    let mut per_id = Vec::with_capacity(usize::from(N_ID_1_MAX) + 1);
    for (n_id_1, [s0, s5]) in (0..=N_ID_1_MAX).zip(table.iter()) {
        let dot = |s: &[f32; SYNC_LEN], a: &[Complex32; SYNC_LEN]| -> Complex32 {
            s.iter().zip(a).map(|(&w, &v)| v * w).sum()
        };
        let (e0, e5, o0, o5) = (
            dot(s0, &folded[0]),
            dot(s5, &folded[0]),
            dot(s0, &folded[1]),
            dot(s5, &folded[1]),
        );
        // Parity 0: the even occurrences are subframe 0; parity 1: they are subframe 5.
        let mut id_best = 0.0f32;
        for (parity, m) in [(0usize, e0 + o5), (1usize, e5 + o0)] {
            let a = m.norm();
            id_best = id_best.max(a);
            if best.is_none_or(|b| a > b.0) {
                best = Some((a, m, n_id_1, parity));
            }
        }
        per_id.push(id_best);
    }
    let (best_m, best_c, n_id_1, parity) = best?;
    // The runner-up must be a different N_ID_1 (the same one at the other parity is the same cell
    // seen with a swapped subframe hypothesis).
    let second = per_id
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != usize::from(n_id_1))
        .map(|(_, &m)| m)
        .fold(0.0f32, f32::max);
    let second = if second > 0.0 { second } else { 1e-30 };
    let dt = back as f64 / SEARCH_RATE_HZ;
    let cfo_residual_hz = -f64::from(best_c.arg()) / (2.0 * std::f64::consts::PI * dt);
    // Occurrence j is subframe 0 when (j + parity) is even: with parity 1 the first occurrence is
    // subframe 5 and subframe 0's PSS lay one half-frame earlier.
    let pss_body0 = occ[0].pss_body as f64 - (parity * HALF_FRAME) as f64 + tau;
    let frame_len = (2 * HALF_FRAME) as f64;
    let frame_start =
        (pss_body0 - num.symbol_body_start(pss_symbol_in_slot(cp)) as f64).rem_euclid(frame_len);
    let sync = SyncResult {
        n_id_1,
        n_id_2,
        cp,
        frame_start,
        cfo_residual_hz,
        sss_ratio: f64::from(best_m) / f64::from(second),
        snr_db: 10.0 * snr.log10(),
        occurrences: occ.len(),
    };
    // Normalise the metric by the channel energy so that the two CP hypotheses compare fairly.
    let energy: f32 = occ.iter().map(|o| o.h.norm()).sum::<f32>().max(1e-30);
    Some((sync, f64::from(best_m / energy)))
}
