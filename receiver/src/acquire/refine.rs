//! Fine carrier offset and timing of an identified cell from its CRS in the central 6 RB: phase
//! progression between CRS symbols over growing baselines, and the phase slope across CRS subcarriers.

use super::delay::{ml_delay, PilotSymbol};
use super::demod::{demod_symbol_at, demod_symbol_with, FracRamp};
use super::pss_search::SEARCH_RATE_HZ;
use super::threshold::normalised_threshold;
use crate::lte::crs::{crs_symbols_in_slot, CrsTable};
use crate::lte::numerology::{CyclicPrefix, Numerology};
use crate::lte::ofdm::OfdmDemodulator;
use crate::lte::pss::sync_subcarrier;
use crate::lte::sss::{sss_sequence, sss_symbol_in_slot};
use crate::Complex32;

/// The SSS stage leaves the timing within a fraction of a sample; search +-1 sample (1.92 Msps).
const CRS_DELAY_RANGE: f64 = 1.0;
/// Grid step of the CRS delay search before parabolic refinement (1.92 Msps samples).
const CRS_DELAY_STEP: f64 = 0.05;

/// A baseline is used only if the previous stage's 1-sigma uncertainty is below this fraction of its
/// unambiguous range (+-fs/(2*delta)): 1/5 keeps the wrong-unwrap probability below ~1e-6 (5 sigma).
const UNWRAP_MARGIN: f64 = 0.2;

/// Adjacent port-0 CRS of one symbol summed coherently in the presence statistic: 6 of the 12 in the
/// central 6 RB, 540 kHz, so that a channel with ~1 us of delay spread stays coherent over a group.
const CRS_GROUP: usize = 6;

/// One CRS symbol's flat channel estimate.
#[derive(Debug, Clone, Copy)]
struct Pilot {
    /// Body start in samples (1.92 Msps).
    t: f64,
    /// Symbol index within the slot.
    l: usize,
    /// Slot number since the frame start of the capture's first frame (may be negative).
    slot: i64,
    h: Complex32,
}

/// Which pilot pairs form one baseline stage.
type PairRule<'a> = dyn Fn(&Pilot, &Pilot) -> bool + 'a;

/// Result of the refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refined {
    /// Carrier-offset correction to add, Hz.
    pub dcfo_hz: f64,
    /// Timing correction to add to the frame start, samples at 1.92 Msps.
    pub dtau: f64,
    /// Estimated 1-sigma of the final carrier offset, Hz.
    pub cfo_sigma_hz: f64,
    /// CRS presence: the port-0 pilots' energy after the ML phase ramp, coherent over groups of
    /// CRS_GROUP adjacent pilots, over its noise-only expectation. Without the cell's CRS it follows
    /// Gamma(K, 1)/K for K = `crs_groups` (as the PSS statistic); with it, about 1 + 6 x per-RE SNR.
    pub crs_presence: f64,
    /// The number of pilot groups behind `crs_presence` (its Gamma law's K).
    pub crs_groups: u32,
    /// The same statistic with every port-0 pilot of a slot in one group, after the refined carrier
    /// offset: about 1 + 24 x per-RE SNR with the cell's CRS, four times `crs_presence`'s gain, for a
    /// channel that stays flat over the central 6 RB and one slot (a weak cell: -16 dB per RE gives
    /// 1.35 here and 1.12 there, against thresholds of 1.14 and 1.10 over 200 ms).
    pub crs_slot_presence: f64,
    /// The number of slots behind `crs_slot_presence`.
    pub crs_slots: u32,
}

impl Refined {
    /// Whether the cell's CRS is present: one of the two statistics above its threshold, each at
    /// half the false-alarm probability `pfa`.
    pub fn crs_present(&self, pfa: f64) -> bool {
        self.crs_presence >= normalised_threshold(self.crs_groups, 0.5 * pfa)
            || self.crs_slot_presence >= normalised_threshold(self.crs_slots, 0.5 * pfa)
    }
}

/// Refines carrier offset and timing of cell `pci` in `y` (1.92 Msps, coarse offset removed), whose
/// subframe 0 starts at `frame_start` (1.92 Msps samples).
pub fn refine(y: &[Complex32], pci: u16, cp: CyclicPrefix, frame_start: f64) -> Refined {
    let num = Numerology::central_6rb(cp);
    let crs = CrsTable::new(pci, &num);
    let mut demod = OfdmDemodulator::new(&num);
    let mut ramp = FracRamp::default();
    let mut res = vec![Complex32::default(); num.n_sc()];
    let slot_len = (num.samples_per_subframe() / 2) as f64;
    // Slots from the first that fits to the last.
    let first_slot = -((frame_start / slot_len).floor() as i64) - 1;
    let last_slot = ((y.len() as f64 - frame_start) / slot_len).ceil() as i64 + 1;
    let mut pilots = Vec::new();
    let mut ls_symbols: Vec<PilotSymbol> = Vec::new();
    for slot in first_slot..=last_slot {
        let ns = slot.rem_euclid(20) as usize;
        let slot_start = frame_start + slot as f64 * slot_len;
        for &l in crs_symbols_in_slot(0, cp) {
            let body = slot_start + num.symbol_body_start(l) as f64;
            if !demod_symbol_with(&mut demod, &mut ramp, &num, y, body, &mut res) {
                continue;
            }
            let Some(c) = crs.symbol(0, ns, l) else {
                continue;
            };
            let ls: PilotSymbol = c
                .iter()
                .map(|(k, v)| (num.subcarrier_freq_index(k) as f64, res[k] * v.conj()))
                .collect();
            let h = ls.iter().map(|x| x.1).sum::<Complex32>() / ls.len().max(1) as f32;
            ls_symbols.push(ls);
            pilots.push(Pilot {
                t: body,
                l,
                slot,
                h,
            });
        }
    }
    let dtau = ml_delay(
        &ls_symbols,
        num.fft_size as f64,
        CRS_DELAY_RANGE,
        CRS_DELAY_STEP,
    );
    let (crs_presence, crs_groups) = presence(&ls_symbols, num.fft_size as f64, dtau);
    let mut dcfo = 0.0f64;
    let mut sigma = f64::INFINITY;
    let syms = crs_symbols_in_slot(0, cp);
    let (la, lb) = (syms[0], syms[syms.len() - 1]);
    // Stage 1: first to last CRS symbol of a slot; stage 2: slot to slot; then half-frame and frame.
    let stages: [&PairRule<'_>; 4] = [
        &|a, b| a.slot == b.slot && a.l == la && b.l == lb,
        &|a, b| b.slot == a.slot + 1 && a.l == b.l,
        &|a, b| b.slot == a.slot + 10 && a.l == b.l,
        &|a, b| b.slot == a.slot + 20 && a.l == b.l,
    ];
    for pred in stages {
        let mut r = Complex32::default();
        let mut deltas = Vec::new();
        let mut angles = Vec::new();
        for (i, a) in pilots.iter().enumerate() {
            for b in pilots[i + 1..].iter().take(64) {
                if pred(a, b) {
                    let rot = -2.0 * std::f64::consts::PI * dcfo * (b.t - a.t) / SEARCH_RATE_HZ;
                    let z = b.h * a.h.conj() * Complex32::from_polar(1.0, rot as f32);
                    r += z;
                    deltas.push(b.t - a.t);
                    angles.push(z);
                }
            }
        }
        if deltas.is_empty() {
            break;
        }
        let delta = deltas.iter().sum::<f64>() / deltas.len() as f64;
        let range = SEARCH_RATE_HZ / (2.0 * delta);
        if sigma.is_finite() && sigma > UNWRAP_MARGIN * range {
            break;
        }
        let mean = f64::from(r.arg());
        dcfo += mean * SEARCH_RATE_HZ / (2.0 * std::f64::consts::PI * delta);
        // Spread of the pair angles about their mean: the uncertainty of this stage.
        let var = angles
            .iter()
            .map(|z| {
                let d = (f64::from(z.arg()) - mean + std::f64::consts::PI)
                    .rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                d * d
            })
            .sum::<f64>()
            / angles.len() as f64;
        sigma = (var / angles.len() as f64).sqrt() * SEARCH_RATE_HZ
            / (2.0 * std::f64::consts::PI * delta);
    }
    let (crs_slot_presence, crs_slots) =
        slot_presence(&pilots, &ls_symbols, num.fft_size as f64, dtau, dcfo);
    // The timing again, now coherent over the symbols of a group (their phases aligned by the
    // refined carrier offset), where that offset is good enough to keep a group coherent.
    let span = timing_group_slots(sigma);
    let dtau_fine = if span > 0 {
        let grouped = coherent_groups(&pilots, &ls_symbols, dcfo, span);
        ml_delay(
            &grouped,
            num.fft_size as f64,
            CRS_DELAY_RANGE,
            CRS_DELAY_STEP,
        )
    } else {
        dtau
    };
    Refined {
        dcfo_hz: dcfo,
        dtau: dtau_fine,
        cfo_sigma_hz: sigma,
        crs_presence,
        crs_groups,
        crs_slot_presence,
        crs_slots,
    }
}

/// The carrier offset of cell `pci` in `y` (1.92 Msps, subframe 0 at `frame_start`) from the phase
/// of its own SSS against its own port-0 CRS in the symbol before it (one symbol apart: unambiguous
/// within +-7 kHz), summed over every half-frame; None if no pair fits. For a cell that shares its
/// PSS with another (the PSS phase is then their sum's); a lone cell's PSS-to-SSS phase is better
/// (62 pilots instead of 12).
pub fn sss_crs_cfo(y: &[Complex32], pci: u16, cp: CyclicPrefix, frame_start: f64) -> Option<f64> {
    let num = Numerology::central_6rb(cp);
    let crs = CrsTable::new(pci, &num);
    let mut demod = OfdmDemodulator::new(&num);
    let mut res = vec![Complex32::default(); num.n_sc()];
    let (n_id_1, n_id_2) = (pci / 3, (pci % 3) as u8);
    let l_sss = sss_symbol_in_slot(cp);
    let l_crs = *crs_symbols_in_slot(0, cp).iter().rfind(|&&l| l < l_sss)?;
    let dt = (num.symbol_body_start(l_sss) - num.symbol_body_start(l_crs)) as f64;
    let half = (num.samples_per_subframe() * 5) as f64;
    let mut z = Complex32::default();
    let first = -((frame_start / half).floor() as i64) - 1;
    let last = ((y.len() as f64 - frame_start) / half).ceil() as i64;
    for h in first..=last {
        let ns = if h.rem_euclid(2) == 0 { 0 } else { 10 };
        let slot_start = frame_start + h as f64 * half;
        if !demod_symbol_at(
            &mut demod,
            &num,
            y,
            slot_start + num.symbol_body_start(l_crs) as f64,
            &mut res,
        ) {
            continue;
        }
        let Some(c) = crs.symbol(0, ns, l_crs) else {
            continue;
        };
        let h_crs: Complex32 = c.iter().map(|(k, v)| res[k] * v.conj()).sum();
        if !demod_symbol_at(
            &mut demod,
            &num,
            y,
            slot_start + num.symbol_body_start(l_sss) as f64,
            &mut res,
        ) {
            continue;
        }
        let s = sss_sequence(n_id_1, n_id_2, if ns == 0 { 0 } else { 5 });
        let h_sss: Complex32 = s
            .iter()
            .enumerate()
            .map(|(n, v)| res[sync_subcarrier(&num, n)] * v.conj())
            .sum();
        z += h_sss * h_crs.conj();
    }
    (z.norm() > 0.0)
        .then(|| f64::from(z.arg()) * SEARCH_RATE_HZ / (2.0 * std::f64::consts::PI * dt))
}

/// Slots of CRS symbols combined coherently for the final timing estimate, given the refined carrier
/// offset's 1-sigma `sigma_hz` (0: none, keep the per-symbol estimate). A group stays coherent while
/// the offset's error turns its phase by at most TIMING_PHASE_TURNS over the group.
fn timing_group_slots(sigma_hz: f64) -> i64 {
    let slot_s = 0.5e-3;
    let mut span = 0;
    for s in [1i64, 2, 4, 10] {
        if sigma_hz.is_finite() && sigma_hz * s as f64 * slot_s <= TIMING_PHASE_TURNS {
            span = s;
        }
    }
    span
}

/// Largest phase turn, in cycles, the carrier offset's 1-sigma error may cause across one timing
/// group: 0.05 cycles (18 degrees) costs under 1.5% of the group's coherent energy.
const TIMING_PHASE_TURNS: f64 = 0.05;

/// The pilots of `symbols` (with their `pilots`, in time order) merged into groups of `span` slots,
/// each symbol turned back by the carrier offset `dcfo_hz` to the group's first symbol: one
/// "symbol" per group for `ml_delay`, which then combines a group's pilots coherently.
fn coherent_groups(
    pilots: &[Pilot],
    symbols: &[PilotSymbol],
    dcfo_hz: f64,
    span: i64,
) -> Vec<PilotSymbol> {
    let mut out: Vec<PilotSymbol> = Vec::new();
    let mut i = 0;
    while i < pilots.len() {
        let group = pilots[i].slot.div_euclid(span);
        let t0 = pilots[i].t;
        let mut g: PilotSymbol = Vec::new();
        while i < pilots.len() && pilots[i].slot.div_euclid(span) == group {
            let turn = -2.0 * std::f64::consts::PI * dcfo_hz * (pilots[i].t - t0) / SEARCH_RATE_HZ;
            let r = Complex32::from_polar(1.0, turn as f32);
            g.extend(symbols[i].iter().map(|&(f, z)| (f, z * r)));
            i += 1;
        }
        out.push(g);
    }
    out
}

/// The slot-wise CRS presence statistic of `symbols` (with their `pilots`, in time order), at the
/// delay `tau` and after the carrier offset `dcfo_hz`, and its number of slots.
fn slot_presence(
    pilots: &[Pilot],
    symbols: &[PilotSymbol],
    n_fft: f64,
    tau: f64,
    dcfo_hz: f64,
) -> (f64, u32) {
    let w = 2.0 * std::f64::consts::PI * tau / n_fft;
    let (mut coherent, mut power, mut slots) = (0.0f64, 0.0f64, 0u32);
    let mut i = 0;
    while i < pilots.len() {
        let slot = pilots[i].slot;
        let t0 = pilots[i].t;
        let mut c = Complex32::default();
        while i < pilots.len() && pilots[i].slot == slot {
            let turn = -2.0 * std::f64::consts::PI * dcfo_hz * (pilots[i].t - t0) / SEARCH_RATE_HZ;
            let mut cs = Complex32::default();
            for &(f, z) in &symbols[i] {
                cs += z * Complex32::from_polar(1.0, (w * f) as f32);
                power += f64::from(z.norm_sqr());
            }
            c += cs * Complex32::from_polar(1.0, turn as f32);
            i += 1;
        }
        coherent += f64::from(c.norm_sqr());
        slots += 1;
    }
    if power > 0.0 && power.is_finite() {
        (coherent / power, slots)
    } else {
        (0.0, slots)
    }
}

/// The CRS presence statistic of `symbols` (pilots in frequency order) at the delay `tau` (samples at
/// N = `n_fft`, the sign of `ml_delay`), and its number of groups.
fn presence(symbols: &[PilotSymbol], n_fft: f64, tau: f64) -> (f64, u32) {
    let w = 2.0 * std::f64::consts::PI * tau / n_fft;
    let (mut coherent, mut power, mut groups) = (0.0f64, 0.0f64, 0u32);
    for s in symbols {
        for g in s.chunks(CRS_GROUP) {
            let c: Complex32 = g
                .iter()
                .map(|&(f, z)| z * Complex32::from_polar(1.0, (w * f) as f32))
                .sum();
            coherent += f64::from(c.norm_sqr());
            power += g.iter().map(|&(_, z)| f64::from(z.norm_sqr())).sum::<f64>();
            groups += 1;
        }
    }
    if power > 0.0 && power.is_finite() {
        (coherent / power, groups)
    } else {
        (0.0, groups)
    }
}
