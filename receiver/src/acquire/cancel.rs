//! Successive interference cancellation at acquisition: a found cell's known signals (PSS, SSS, CRS
//! and, with its MIB, the PBCH) are rebuilt in the central 6 RB and subtracted with a least-squares
//! gain per antenna port and subframe, so that cells hidden under it can be searched for again.

use super::demod::FracRamp;
use super::{kernels, CellReport};
use crate::lte::downlink::{CellConfig, DownlinkGenerator};
use crate::lte::numerology::Numerology;
use crate::lte::ofdm::OfdmModulator;
use crate::lte::pbch::{pbch_res, PbchEncoder};
use crate::lte::{Mib, ResourceGrid};
use crate::Complex32;

/// Subframes are fitted only where at least this fraction of them lies inside the capture: a sliver
/// at an edge carries too little known signal for a reliable gain.
const MIN_OVERLAP_FRACTION: f64 = 0.25;

/// Subtracts the known signals of `cell` (timing at 1.92 Msps: `frame_start_sample` in `y`'s samples,
/// carrier offset `cfo_hz`) from `y`, sampled at `fs`. The data REs stay: they are unknown.
pub fn cancel_cell(y: &mut [Complex32], fs: f64, cell: &CellReport) {
    let ports = cell.mib.as_ref().map_or(1, |m| m.ports);
    let num = Numerology::central_6rb(cell.cp);
    let gen_cfg = CellConfig {
        ports,
        cp: cell.cp,
        filler_load: 0.0,
        ..CellConfig::new(cell.pci, 6)
    };
    let Ok(mut generator) = DownlinkGenerator::new(&gen_cfg) else {
        return;
    };
    // The generator's own PBCH would carry a 6-RB MIB: replace it by the decoded one, or blank it.
    let mut pbch = PbchEncoder::new(&num, cell.pci, ports);
    let pbch_re = pbch_res(&num, cell.pci);
    let mut modulator = OfdmModulator::new(&num);
    let n_ports = usize::from(ports);
    let mut grids: Vec<ResourceGrid> = (0..n_ports).map(|_| ResourceGrid::new(&num)).collect();
    let sf_len = num.samples_per_subframe();
    let mut refs: Vec<Vec<Complex32>> = vec![vec![Complex32::default(); sf_len]; n_ports];
    let mut sym = vec![Complex32::default(); num.n_sc()];
    let mut ramp = FracRamp::default();
    let first = -((cell.frame_start_sample / sf_len as f64).ceil() as i64);
    let last = ((y.len() as f64 - cell.frame_start_sample) / sf_len as f64).ceil() as i64;
    let w = 2.0 * std::f64::consts::PI * cell.cfo_hz / fs;
    for s in first..=last {
        let start = cell.frame_start_sample + (s * sf_len as i64) as f64;
        let i0 = start.floor();
        let frac = start - i0;
        let lo = i0.max(0.0) as usize;
        let hi = ((i0 + sf_len as f64).min(y.len() as f64)).max(0.0) as usize;
        if hi <= lo || ((hi - lo) as f64) < MIN_OVERLAP_FRACTION * sf_len as f64 {
            continue;
        }
        let sf = s.rem_euclid(10) as u8;
        let sfn = cell.sfn.map_or(0, |f| {
            (i64::from(f) + s.div_euclid(10)).rem_euclid(1024) as u16
        });
        generator.subframe(sfn, sf, &mut grids);
        if sf == 0 {
            match &cell.mib {
                Some(m) => pbch.map(
                    &Mib {
                        n_rb: m.n_rb,
                        phich_duration: m.phich_duration,
                        phich_resource: m.phich_resource,
                        sfn,
                    },
                    &mut grids,
                ),
                None => {
                    for g in &mut grids {
                        for &(l, k) in &pbch_re {
                            g.set(k, l, Complex32::default());
                        }
                    }
                }
            }
        }
        for (g, r) in grids.iter().zip(refs.iter_mut()) {
            modulate_delayed(&mut modulator, &num, g, frac, &mut ramp, &mut sym, r);
            // The cell's carrier offset, phase-referenced to sample 0 of `y`.
            kernels::rotate(
                r,
                cell.cfo_hz,
                fs,
                (w * i0).rem_euclid(std::f64::consts::TAU),
            );
        }
        let off = (lo as f64 - i0) as usize;
        let seg = &mut y[lo..hi];
        let Some(gains) = fit_gains(seg, &refs, off) else {
            continue;
        };
        // Port by port: contiguous passes that vectorise, not a sum over ports per sample.
        for (r, &g) in refs.iter().zip(&gains) {
            kernels::sub_scaled(seg, &r[off..], g);
        }
    }
}

/// Modulates `grid` into `out` (samples_per_subframe) delayed by `frac` of a sample (0 <= frac < 1)
/// through the phase ramp of that delay on each symbol's subcarriers: a cyclic delay within each
/// symbol, which the cyclic prefix makes equal to the true delay except at the symbols' first sample.
fn modulate_delayed(
    modulator: &mut OfdmModulator,
    num: &Numerology,
    grid: &ResourceGrid,
    frac: f64,
    ramp: &mut FracRamp,
    sym: &mut [Complex32],
    out: &mut [Complex32],
) {
    out.fill(Complex32::default());
    let per_slot = num.cp.symbols_per_slot();
    let mut buf = Vec::new();
    // A delay of `frac` is the ramp that removes a timing fraction of -frac, exp(-j 2 pi f frac / N),
    // kept across subframes and ports while the fraction stays the same.
    let ramp = ramp.get(num, sym.len(), -frac);
    for l in 0..grid.n_sym() {
        // Without data, most symbols carry nothing known (no CRS, PSS, SSS or PBCH): their
        // modulation would add zeros.
        if grid.symbol(l).iter().all(|v| *v == Complex32::default()) {
            continue;
        }
        for ((o, &v), &r) in sym.iter_mut().zip(grid.symbol(l)).zip(ramp) {
            *o = v * r;
        }
        let len = num.cp_len(l % per_slot) + num.fft_size;
        buf.resize(len, Complex32::default());
        modulator.modulate_symbol(l, sym, &mut buf);
        let start = num.symbol_start(l);
        for (o, &v) in out[start..start + len].iter_mut().zip(&buf) {
            *o += v;
        }
    }
}

/// Least-squares gains g minimising |seg - sum_p g_p refs[p][off..]|^2, by the normal equations
/// (at most 4 ports) with partial pivoting. None if the references are (nearly) dependent or empty.
fn fit_gains(seg: &[Complex32], refs: &[Vec<Complex32>], off: usize) -> Option<Vec<Complex32>> {
    let p = refs.len();
    let mut a = vec![vec![Complex32::default(); p + 1]; p];
    for (i, ri) in refs.iter().enumerate() {
        let ri = &ri[off..off + seg.len()];
        for (j, rj) in refs.iter().enumerate() {
            a[i][j] = kernels::conj_dot(ri, &rj[off..off + seg.len()]);
        }
        a[i][p] = kernels::conj_dot(ri, seg);
    }
    let scale = (0..p).map(|i| a[i][i].norm()).fold(0.0f32, f32::max);
    if scale <= 0.0 {
        return None;
    }
    for c in 0..p {
        let piv = (c..p).max_by(|&i, &j| a[i][c].norm().total_cmp(&a[j][c].norm()))?;
        // A pivot this small against the largest self-energy means dependent references (e.g. a
        // port whose CRS falls outside the fitted segment).
        if a[piv][c].norm() < 1e-6 * scale {
            return None;
        }
        a.swap(c, piv);
        let pivot_row = a[c].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != c {
                let f = row[c] / pivot_row[c];
                for (x, &v) in row.iter_mut().zip(&pivot_row).skip(c) {
                    *x -= f * v;
                }
            }
        }
    }
    Some((0..p).map(|i| a[i][p] / a[i][i]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::acquire::{acquire, AcquireConfig};
    use crate::lte::ofdm::OfdmDemodulator;
    use crate::lte::pss::{pss_sequence, pss_symbol_in_slot, sync_subcarrier};
    use crate::synth::{generate, CellSpec, SynthConfig};

    /// |sum of the PSS REs times the conjugate PSS| over every PSS of the capture: the cell's PSS
    /// energy that a same-root search would see.
    fn pss_energy(y: &[Complex32], cell: &CellReport) -> f32 {
        let num = Numerology::central_6rb(cell.cp);
        let mut demod = OfdmDemodulator::new(&num);
        let p = pss_sequence(cell.n_id_2);
        let mut res = vec![Complex32::default(); num.n_sc()];
        let body = num.symbol_body_start(pss_symbol_in_slot(cell.cp)) as f64;
        let mut e = 0.0;
        let mut t = cell.frame_start_sample + body;
        while t + num.fft_size as f64 <= y.len() as f64 {
            let s = t.round() as usize;
            demod.demodulate_symbol(&y[s..s + num.fft_size], &mut res);
            let c: Complex32 = (0..p.len())
                .map(|n| res[sync_subcarrier(&num, n)] * p[n].conj())
                .sum();
            e += c.norm_sqr();
            t += 9600.0;
        }
        e
    }

    #[test]
    fn cancelling_a_found_cell_removes_its_known_signals() {
        let mut spec = CellSpec::new(77, 6);
        spec.cfo = 3_210.0;
        spec.delay = 0.37;
        spec.ports = 2;
        let cfg = SynthConfig {
            sample_rate: Some(1.92e6),
            duration_ms: 40.0,
            snr_db: None,
            seed: 3,
            center_frequency: Some(1.9e9),
            datetime: None,
            start_offset: 5_000,
            datatype: Default::default(),
            carrier_phase: false,
            cells: vec![spec],
        };
        let (mut y, _) = generate(&cfg, "cancel").expect("synthesis");
        let cells = acquire(&y, 1.92e6, &AcquireConfig::default()).expect("acquires");
        let cell = cells.iter().find(|c| c.pci == 77).expect("PCI 77 found");
        assert_eq!(cell.mib.as_ref().map(|m| m.ports), Some(2));
        let before = pss_energy(&y, cell);
        cancel_cell(&mut y, 1.92e6, cell);
        let after = pss_energy(&y, cell);
        // Timing within ~0.01 sample and carrier within ~1 Hz leave a residue > 30 dB down.
        assert!(after < before * 1e-3, "PSS energy {before} -> {after}");
    }
}
