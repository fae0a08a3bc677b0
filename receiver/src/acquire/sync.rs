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
/// Two cells of one N_ID_2 share a PSS peak up to a few samples apart (the peak's exclusion zone),
/// and the PSS timing lies between them: each cell's SSS is sought at delays up to this many steps
/// of PAIR_DELAY_STEP either side of it (+-2.5 samples at 1.92 Msps, +-1.3 us).
const PAIR_DELAY_STEPS: i32 = 5;
/// The step of that delay search, samples at 1.92 Msps: a quarter sample off costs 2% of the
/// amplitude of an SSS correlation (62 subcarriers at N = 128).
const PAIR_DELAY_STEP: f64 = 0.5;
/// Occurrences (half-frames) the pair search uses at most: 80 ms find cells strong enough to be
/// confused with each other, and bound its cost on long captures.
const PAIR_MAX_OCCURRENCES: usize = 16;
/// N_ID_1 of most SSS energy whose pairs the pair test fits: the two cells, the composites of their
/// m-sequences, and room for one more.
const PAIR_CANDIDATES: usize = 5;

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
    /// This N_ID_1's SSS metric over the strongest one not returned (>= 1): the confidence of the
    /// N_ID_1 decision.
    pub sss_ratio: f64,
    /// Per-RE SNR estimated on the PSS, dB.
    pub snr_db: f64,
    /// Half-frames used.
    pub occurrences: usize,
    /// Decided with another cell of the same PSS peak (`detect_sss`): the PSS is their sum, so
    /// `cfo_residual_hz` (measured against it) is biased by their relative phase.
    pub shared_peak: bool,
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

/// Two cells of one N_ID_2 at about the same timing share a PSS peak, and its channel estimate
/// (their sum) leaves no N_ID_1 standing out: the SSS of a third N_ID_1 that shares an m-sequence
/// with each of them (TS 36.211 6.11.2.1) matches the sum about as well as either. Decided without
/// a channel reference instead: the PAIR_CANDIDATES N_ID_1 of most SSS energy (`noncoherent_sss`,
/// each at its own parity and delay), and of their pairs the one whose joint least-squares fit per
/// occurrence explains most. A composite N_ID_1 adds little once one real cell is fitted (a quarter
/// of the other's energy at most), a second real cell all of its own, so each member of the pair
/// must add `pair_ratio`^2 times the energy the best other candidate would add in its place.
/// Returns the pair (N_ID_1, parity, delay, that ratio as an amplitude), the stronger first.
fn pair_decision(
    num: &Numerology,
    occ: &[Occurrence],
    table: &[[[f32; SYNC_LEN]; 2]],
    pair_ratio: f32,
) -> Option<[(usize, usize, f64, f32); 2]> {
    let occ = &occ[..occ.len().min(PAIR_MAX_OCCURRENCES)];
    let nc = noncoherent_sss(num, occ, table);
    let mut order: Vec<usize> = (0..nc.len()).collect();
    order.sort_by(|&a, &b| nc[b].0.total_cmp(&nc[a].0));
    order.truncate(PAIR_CANDIDATES);
    if order.len() < 3 {
        return None;
    }
    // Each candidate's model per occurrence: its SSS of that subframe, delayed.
    let models: Vec<Vec<[Complex32; SYNC_LEN]>> = order
        .iter()
        .map(|&id| {
            let (_, parity, d) = nc[id];
            (0..occ.len())
                .map(|j| {
                    let s = &table[id][(j + parity) % 2];
                    std::array::from_fn(|n| {
                        let ph = -2.0 * std::f64::consts::PI * sync_freq(num, n) * d
                            / num.fft_size as f64;
                        Complex32::from_polar(s[n], ph as f32)
                    })
                })
                .collect()
        })
        .collect();
    let dot = |a: &[Complex32; SYNC_LEN], b: &[Complex32; SYNC_LEN]| -> Complex32 {
        a.iter().zip(b).map(|(x, y)| x.conj() * y).sum()
    };
    let k = order.len();
    // c[i][j]: candidate i's correlation with occurrence j.
    let c: Vec<Vec<Complex32>> = models
        .iter()
        .map(|m| m.iter().zip(occ).map(|(t, o)| dot(t, &o.sss)).collect())
        .collect();
    let single: Vec<f64> = c
        .iter()
        .map(|ci| ci.iter().map(|v| f64::from(v.norm_sqr())).sum::<f64>() / SYNC_LEN as f64)
        .collect();
    let mut joint = vec![vec![0.0f64; k]; k];
    for a in 0..k {
        for b in a + 1..k {
            let mut e = 0.0f64;
            for j in 0..occ.len() {
                let g = dot(&models[a][j], &models[b][j]);
                let (g11, g22) = (SYNC_LEN as f64, SYNC_LEN as f64);
                let det = g11 * g22 - f64::from(g.norm_sqr());
                if det <= 1e-9 * g11 * g22 {
                    e = f64::NAN;
                    break;
                }
                let (ca, cb) = (c[a][j], c[b][j]);
                let cross = f64::from((g * ca.conj() * cb).re);
                e += (g22 * f64::from(ca.norm_sqr()) + g11 * f64::from(cb.norm_sqr())
                    - 2.0 * cross)
                    / det;
            }
            joint[a][b] = e;
            joint[b][a] = e;
        }
    }
    let (mut pa, mut pb) = (0, 1);
    for a in 0..k {
        for b in a + 1..k {
            if joint[a][b] > joint[pa][pb] {
                (pa, pb) = (a, b);
            }
        }
    }
    if !joint[pa][pb].is_finite() {
        return None;
    }
    // The energy `x` adds to a fit of `with`, against the best other candidate's.
    let stands_out = |x: usize, with: usize| -> f32 {
        let gain = |y: usize| joint[with][y] - single[with];
        let alt = (0..k)
            .filter(|&y| y != x && y != with)
            .map(gain)
            .filter(|g| g.is_finite())
            .fold(0.0f64, f64::max);
        (gain(x).max(0.0) / alt.max(1e-30)).sqrt() as f32
    };
    let (ra, rb) = (stands_out(pa, pb), stands_out(pb, pa));
    tracing::debug!(
        ids = ?order,
        single = ?single,
        pair = ?(order[pa], order[pb]),
        ra,
        rb,
        "sss pair test"
    );
    if ra < pair_ratio || rb < pair_ratio {
        return None;
    }
    let entry = |i: usize, r: f32| {
        let id = order[i];
        (id, nc[id].1, nc[id].2, r)
    };
    Some(if single[pa] >= single[pb] {
        [entry(pa, ra), entry(pb, rb)]
    } else {
        [entry(pb, rb), entry(pa, ra)]
    })
}

/// The indices of the three largest values of `v` (at least three), largest first.
fn top3(v: &[f32]) -> Option<[usize; 3]> {
    if v.len() < 3 {
        return None;
    }
    let mut best = [0usize, 1, 2];
    best.sort_by(|&a, &b| v[b].total_cmp(&v[a]));
    for i in 3..v.len() {
        if v[i] > v[best[2]] {
            best[2] = i;
            if v[i] > v[best[1]] {
                best.swap(1, 2);
                if v[i] > v[best[0]] {
                    best.swap(0, 1);
                }
            }
        }
    }
    Some(best)
}

/// Per N_ID_1, the SSS energy summed over the occurrences without a
/// channel reference, at its better parity and delay (PAIR_DELAYS about the PSS timing already
/// removed from the occurrences): (sum_j |sum_n Y_sss,j[n] S[n] e^(j w_n d)|^2, parity, d).
fn noncoherent_sss(
    num: &Numerology,
    occ: &[Occurrence],
    table: &[[[f32; SYNC_LEN]; 2]],
) -> Vec<(f32, usize, f64)> {
    let mut best = vec![(0.0f32, 0usize, 0.0f64); table.len()];
    // The pair search runs these dot products 168 x 2 x 16 x 11 times per PSS peak it examines:
    // eight N_ID_1 side by side, one per f32 lane (their sequences transposed), so that each
    // received value multiplies eight sequences in one instruction and no lane sums are needed.
    let mut weights = vec![[[[0.0f32; ID_LANES]; SYNC_LEN]; 2]; table.len().div_ceil(ID_LANES)];
    for (id, pair) in table.iter().enumerate() {
        for (w, s) in weights[id / ID_LANES].iter_mut().zip(pair) {
            for (wn, &v) in w.iter_mut().zip(s) {
                wn[id % ID_LANES] = v;
            }
        }
    }
    let mut turned = vec![([0.0f32; SYNC_LEN], [0.0f32; SYNC_LEN]); occ.len()];
    for i in -PAIR_DELAY_STEPS..=PAIR_DELAY_STEPS {
        let d = f64::from(i) * PAIR_DELAY_STEP;
        for ((re, im), o) in turned.iter_mut().zip(occ) {
            for (n, &y) in o.sss.iter().enumerate() {
                let ph = 2.0 * std::f64::consts::PI * sync_freq(num, n) * d / num.fft_size as f64;
                let v = y * Complex32::from_polar(1.0, ph as f32);
                re[n] = v.re;
                im[n] = v.im;
            }
        }
        for (g, w) in weights.iter().enumerate() {
            let e = group_energy(w, &turned);
            for (k, b) in best
                .iter_mut()
                .skip(g * ID_LANES)
                .take(ID_LANES)
                .enumerate()
            {
                for (parity, ep) in e.iter().enumerate() {
                    if ep[k] > b.0 {
                        *b = (ep[k], parity, d);
                    }
                }
            }
        }
    }
    best
}

/// N_ID_1 per group of `noncoherent_sss`: the eight f32 lanes of an AVX register.
const ID_LANES: usize = 8;

/// The received SSS of one occurrence, real and imaginary parts apart.
type SplitSss = ([f32; SYNC_LEN], [f32; SYNC_LEN]);

/// Per parity p and lane k: sum_j |sum_n w[(j + p) % 2][n][k] y_j[n]|^2 over the occurrences y_j.
fn group_energy(w: &[[[f32; ID_LANES]; SYNC_LEN]; 2], turned: &[SplitSss]) -> [[f32; ID_LANES]; 2] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        #[allow(unsafe_code)]
        return unsafe { group_energy_avx2(w, turned) };
    }
    group_energy_body(w, turned)
}

/// The portable loop compiled with AVX2 and FMA enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn group_energy_avx2(
    w: &[[[f32; ID_LANES]; SYNC_LEN]; 2],
    turned: &[SplitSss],
) -> [[f32; ID_LANES]; 2] {
    group_energy_body(w, turned)
}

#[inline(always)]
fn group_energy_body(
    w: &[[[f32; ID_LANES]; SYNC_LEN]; 2],
    turned: &[SplitSss],
) -> [[f32; ID_LANES]; 2] {
    let mut e = [[0.0f32; ID_LANES]; 2];
    for (j, (re, im)) in turned.iter().enumerate() {
        // acc[sf][part][k]: real parts of even and odd n, then imaginary parts of even and odd n;
        // eight independent chains of additions, so that the loop is bound by the multiply-adds'
        // throughput rather than by one chain's latency.
        let mut acc = [[[0.0f32; ID_LANES]; 4]; 2];
        for n in (0..SYNC_LEN).step_by(2) {
            for (a, ws) in acc.iter_mut().zip(w) {
                for h in 0..2 {
                    let (r, i) = (re[n + h], im[n + h]);
                    for (k, &wk) in ws[n + h].iter().enumerate() {
                        a[h][k] += wk * r;
                        a[2 + h][k] += wk * i;
                    }
                }
            }
        }
        for (sf, a) in acc.iter().enumerate() {
            let ep = &mut e[(sf + j) % 2];
            for (k, v) in ep.iter_mut().enumerate() {
                let cr = a[0][k] + a[1][k];
                let ci = a[2][k] + a[3][k];
                *v += cr * cr + ci * ci;
            }
        }
    }
    e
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
/// (1.92 Msps, carrier offset already removed up to the grid step): the best N_ID_1, and the
/// two strongest when no N_ID_1 stands out against the PSS channel but two stand out without it (two
/// cells sharing the peak), strongest first, each with its ratio to the strongest N_ID_1 not
/// returned. Empty if no half-frame fits.
pub fn detect_sss(y: &[Complex32], n_id_2: u8, lag: usize, pair_ratio: f32) -> Vec<SyncResult> {
    // The CP is decided on the single-cell metric first, so that the pair search (the costly part)
    // runs only for the CP that wins, never for the other hypothesis, whose SSS never stands out.
    let mut best: Option<CpHypothesis> = None;
    for cp in [CyclicPrefix::Normal, CyclicPrefix::Extended] {
        if let Some(h) = sss_hypothesis(y, n_id_2, lag, cp) {
            if h.metric > best.as_ref().map_or(0.0, |b| b.metric) {
                best = Some(h);
            }
        }
    }
    best.map(|h| h.decide(n_id_2, pair_ratio))
        .unwrap_or_default()
}

/// One CP hypothesis of a PSS peak: its half-frames after the fractional timing, the per-N_ID_1
/// coherent SSS metrics, and its score for the CP decision.
struct CpHypothesis {
    num: Numerology,
    cp: CyclicPrefix,
    occ: Vec<Occurrence>,
    back: usize,
    tau: f64,
    snr: f64,
    /// Per N_ID_1: the larger parity's magnitude and both parities' metrics.
    per_id: Vec<(f32, [Complex32; 2])>,
    /// The best N_ID_1's metric over the channel energy: the CP decision's score.
    metric: f64,
}

fn sss_hypothesis(
    y: &[Complex32],
    n_id_2: u8,
    lag: usize,
    cp: CyclicPrefix,
) -> Option<CpHypothesis> {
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
    // Per N_ID_1: the metric of each parity (0: the even occurrences are subframe 0; 1: they are
    // subframe 5) and the larger's magnitude.
    let per_id: Vec<(f32, [Complex32; 2])> = table
        .iter()
        .map(|[s0, s5]| {
            let dot = |s: &[f32; SYNC_LEN], a: &[Complex32; SYNC_LEN]| -> Complex32 {
                s.iter().zip(a).map(|(&w, &v)| v * w).sum()
            };
            let m = [
                dot(s0, &folded[0]) + dot(s5, &folded[1]),
                dot(s5, &folded[0]) + dot(s0, &folded[1]),
            ];
            (m[0].norm().max(m[1].norm()), m)
        })
        .collect();
    let coherent: Vec<f32> = per_id.iter().map(|p| p.0).collect();
    let [c0, _, _] = top3(&coherent)?;
    // Normalise the metric by the channel energy so that the two CP hypotheses compare fairly.
    let energy: f32 = occ.iter().map(|o| o.h.norm()).sum::<f32>().max(1e-30);
    let metric = f64::from(coherent[c0] / energy);
    Some(CpHypothesis {
        num,
        cp,
        occ,
        back,
        tau,
        snr,
        per_id,
        metric,
    })
}

impl CpHypothesis {
    /// The best N_ID_1, and the two strongest when no N_ID_1 stands out against the PSS channel but
    /// two stand out without it (see [`detect_sss`]).
    fn decide(self, n_id_2: u8, pair_ratio: f32) -> Vec<SyncResult> {
        let CpHypothesis {
            num,
            cp,
            occ,
            back,
            tau,
            snr,
            per_id,
            ..
        } = self;
        let table = sss_table(n_id_2);
        let coherent: Vec<f32> = per_id.iter().map(|p| p.0).collect();
        // A runner-up is always a different N_ID_1: the same one at the other parity is the same cell
        // seen with a swapped subframe hypothesis.
        let Some([c0, c1, _]) = top3(&coherent) else {
            return Vec::new();
        };
        let dt = back as f64 / SEARCH_RATE_HZ;
        let frame_len = (2 * HALF_FRAME) as f64;
        let result = |i: usize, parity: usize, delay: f64, ratio: f32, shared_peak: bool| {
            let c = per_id[i].1[parity];
            let cfo_residual_hz = -f64::from(c.arg()) / (2.0 * std::f64::consts::PI * dt);
            // Occurrence j is subframe 0 when (j + parity) is even: with parity 1 the first occurrence
            // is subframe 5 and subframe 0's PSS lay one half-frame earlier.
            let pss_body0 = occ[0].pss_body as f64 - (parity * HALF_FRAME) as f64 + tau + delay;
            let frame_start = (pss_body0 - num.symbol_body_start(pss_symbol_in_slot(cp)) as f64)
                .rem_euclid(frame_len);
            SyncResult {
                n_id_1: i as u16,
                n_id_2,
                cp,
                frame_start,
                cfo_residual_hz,
                sss_ratio: f64::from(ratio),
                snr_db: 10.0 * snr.log10(),
                occurrences: occ.len(),
                shared_peak,
            }
        };
        let better_parity = |i: usize| usize::from(per_id[i].1[1].norm() > per_id[i].1[0].norm());
        let ratio = |a: f32, b: f32| a / b.max(1e-30);
        let mut found = Vec::with_capacity(2);
        let single = || {
            result(
                c0,
                better_parity(c0),
                0.0,
                ratio(coherent[c0], coherent[c1]),
                false,
            )
        };
        if ratio(coherent[c0], coherent[c1]) >= pair_ratio {
            found.push(single());
        } else {
            // No N_ID_1 stands out against the PSS's channel: perhaps two cells of this N_ID_2 share
            // the PSS peak (`pair_decision`).
            match pair_decision(&num, &occ, table, pair_ratio) {
                Some(pair) => {
                    for (id, parity, delay, r) in pair {
                        found.push(result(id, parity, delay, r, true));
                    }
                }
                None => found.push(single()),
            }
        }
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lane-parallel energies (AVX2 where the CPU has it) against the defining sum evaluated
    /// one N_ID_1 at a time, for every N_ID_1 of a root and both parities, over five occurrences.
    #[test]
    fn grouped_energies_match_the_direct_sum() {
        let table = sss_table(1);
        let turned: Vec<SplitSss> = (0..5)
            .map(|j| {
                let f = |n: usize, a: f32| ((n * 7 + j * 13) as f32 * a).sin();
                (
                    std::array::from_fn(|n| f(n, 0.37)),
                    std::array::from_fn(|n| f(n, 0.71)),
                )
            })
            .collect();
        let mut w = vec![[[[0.0f32; ID_LANES]; SYNC_LEN]; 2]; table.len().div_ceil(ID_LANES)];
        for (id, pair) in table.iter().enumerate() {
            for (sf, s) in pair.iter().enumerate() {
                for (n, &v) in s.iter().enumerate() {
                    w[id / ID_LANES][sf][n][id % ID_LANES] = v;
                }
            }
        }
        for (id, pair) in table.iter().enumerate() {
            let e = group_energy(&w[id / ID_LANES], &turned);
            for parity in 0..2 {
                let want: f64 = turned
                    .iter()
                    .enumerate()
                    .map(|(j, (re, im))| {
                        let s = &pair[(j + parity) % 2];
                        let cr: f64 = (0..SYNC_LEN).map(|n| f64::from(s[n] * re[n])).sum();
                        let ci: f64 = (0..SYNC_LEN).map(|n| f64::from(s[n] * im[n])).sum();
                        cr * cr + ci * ci
                    })
                    .sum();
                let got = f64::from(e[parity][id % ID_LANES]);
                assert!(
                    (got - want).abs() <= 1e-4 * (1.0 + want),
                    "N_ID_1 {id} parity {parity}: {got} vs {want}"
                );
            }
        }
    }
}
