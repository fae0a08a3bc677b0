//! Cell-specific reference signals (TS 36.211 section 6.10.1): their QPSK Gold values and their
//! resource elements per antenna port, precomputed per cell so that tracking can use them every subframe.
//!
//! Positions: port p sends in slot ns, symbol l (within the slot) on subcarriers k = 6 m + offset,
//! m = 0 .. 2 N_RB - 1, with `offset = (v + v_shift) mod 6` ([`crs_offset`]); ports 0/1 use l = 0 and
//! N_symb - 3, ports 2/3 use l = 1. Values: r_{l,ns}(m + 110 - N_RB), unit modulus.

use super::gold::Gold;
use super::numerology::{CyclicPrefix, Numerology};
use crate::Complex32;

/// N_RB^max,DL of TS 36.211: the CRS sequence is defined for the widest carrier and cut to the centre.
pub const N_RB_MAX: usize = 110;
/// Slots per radio frame.
pub const SLOTS_PER_FRAME: usize = 20;
/// CRS subcarrier spacing in the grid: one RE in six per port and symbol.
pub const CRS_STEP: usize = 6;

/// The symbols within a slot in which `port` (0..=3) sends CRS.
pub fn crs_symbols_in_slot(port: u8, cp: CyclicPrefix) -> &'static [usize] {
    match (port, cp) {
        (0 | 1, CyclicPrefix::Normal) => &[0, 4],
        (0 | 1, CyclicPrefix::Extended) => &[0, 3],
        _ => &[1],
    }
}

/// Whether `port` sends CRS in symbol `l` (within the slot).
pub fn is_crs_symbol(port: u8, l: usize, cp: CyclicPrefix) -> bool {
    crs_symbols_in_slot(port, cp).contains(&l)
}

/// The frequency offset (v + v_shift) mod 6 of the CRS of `port` in symbol `l` of slot `ns`
/// (TS 36.211 6.10.1.2: v_shift = N_ID_cell mod 6).
pub fn crs_offset(pci: u16, port: u8, l: usize, ns: usize) -> usize {
    let v = match port {
        0 => {
            if l == 0 {
                0
            } else {
                3
            }
        }
        1 => {
            if l == 0 {
                3
            } else {
                0
            }
        }
        2 => 3 * (ns % 2),
        _ => 3 + 3 * (ns % 2),
    };
    (v + usize::from(pci) % 6) % 6
}

/// c_init of the CRS of slot `ns`, symbol `l` (TS 36.211 6.10.1.1).
pub fn crs_c_init(pci: u16, ns: usize, l: usize, cp: CyclicPrefix) -> u32 {
    let n_cp = match cp {
        CyclicPrefix::Normal => 1,
        CyclicPrefix::Extended => 0,
    };
    let id = u32::from(pci);
    let ns = ns as u32;
    let l = l as u32;
    (1 << 10) * (7 * (ns + 1) + l + 1) * (2 * id + 1) + 2 * id + n_cp
}

/// Writes r(m' = m + 110 - N_RB) for m = 0 .. 2 N_RB into `out` (length 2 N_RB).
pub fn crs_sequence_into(pci: u16, ns: usize, l: usize, cp: CyclicPrefix, out: &mut [Complex32]) {
    let n_rb = out.len() / 2;
    let mut g = Gold::new(crs_c_init(pci, ns, l, cp));
    g.skip(2 * (N_RB_MAX - n_rb));
    let a = std::f32::consts::FRAC_1_SQRT_2;
    for pair in out.chunks_mut(14) {
        let w = g.next_bits(2 * pair.len() as u32);
        for (i, v) in pair.iter_mut().enumerate() {
            let re = 1.0 - 2.0 * ((w >> (2 * i)) & 1) as f32;
            let im = 1.0 - 2.0 * ((w >> (2 * i + 1)) & 1) as f32;
            *v = Complex32::new(a * re, a * im);
        }
    }
}

/// The CRS of one cell for all 20 slots, computed once.
#[derive(Debug, Clone)]
pub struct CrsTable {
    pci: u16,
    cp: CyclicPrefix,
    n_rb: usize,
    /// Symbols within a slot that carry CRS of some port: [0, 1, N_symb - 3].
    syms: [usize; 3],
    /// values[(ns * 3 + i) * 2 N_RB + m] for syms[i].
    values: Vec<Complex32>,
}

/// The CRS of one port in one OFDM symbol: value `values[m]` on subcarrier `offset + 6 m`.
#[derive(Debug, Clone, Copy)]
pub struct CrsSymbol<'a> {
    pub offset: usize,
    pub values: &'a [Complex32],
}

impl CrsSymbol<'_> {
    /// (subcarrier, value) pairs.
    pub fn iter(&self) -> impl Iterator<Item = (usize, Complex32)> + '_ {
        let o = self.offset;
        self.values
            .iter()
            .enumerate()
            .map(move |(m, &v)| (o + CRS_STEP * m, v))
    }
}

impl CrsTable {
    /// Precomputes the CRS of cell `pci` on a carrier of `num`.
    pub fn new(pci: u16, num: &Numerology) -> Self {
        let n_rb = usize::from(num.n_rb);
        let syms = [0, 1, num.cp.symbols_per_slot() - 3];
        let per = 2 * n_rb;
        let mut values = vec![Complex32::new(0.0, 0.0); SLOTS_PER_FRAME * 3 * per];
        for ns in 0..SLOTS_PER_FRAME {
            for (i, &l) in syms.iter().enumerate() {
                let at = (ns * 3 + i) * per;
                crs_sequence_into(pci, ns, l, num.cp, &mut values[at..at + per]);
            }
        }
        CrsTable {
            pci,
            cp: num.cp,
            n_rb,
            syms,
            values,
        }
    }

    /// The cell this table is for.
    pub fn pci(&self) -> u16 {
        self.pci
    }

    /// The CRS of `port` in symbol `l` (within the slot) of slot `ns` (taken mod 20), or None where
    /// that port sends none.
    pub fn symbol(&self, port: u8, ns: usize, l: usize) -> Option<CrsSymbol<'_>> {
        if port > 3 || !is_crs_symbol(port, l, self.cp) {
            return None;
        }
        let ns = ns % SLOTS_PER_FRAME;
        let i = self.syms.iter().position(|&s| s == l)?;
        let per = 2 * self.n_rb;
        let at = (ns * 3 + i) * per;
        Some(CrsSymbol {
            offset: crs_offset(self.pci, port, l, ns),
            values: &self.values[at..at + per],
        })
    }

    /// The CRS of `port` in symbol `l_sf` (within the subframe) of subframe `sf`.
    pub fn in_subframe(&self, port: u8, sf: usize, l_sf: usize) -> Option<CrsSymbol<'_>> {
        let per_slot = self.cp.symbols_per_slot();
        self.symbol(port, 2 * sf + l_sf / per_slot, l_sf % per_slot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_per_port_follow_v_shift() {
        let num = Numerology::new(25, CyclicPrefix::Normal).expect("standard");
        for pci in [0u16, 1, 5, 123, 503] {
            let t = CrsTable::new(pci, &num);
            let vs = usize::from(pci) % 6;
            let s = t.symbol(0, 0, 0).expect("port 0 in l=0");
            assert_eq!(s.offset, vs);
            assert_eq!(s.values.len(), 50);
            assert_eq!(t.symbol(0, 0, 4).expect("l=4").offset, (3 + vs) % 6);
            assert_eq!(t.symbol(1, 0, 0).expect("l=0").offset, (3 + vs) % 6);
            assert_eq!(t.symbol(1, 0, 4).expect("l=4").offset, vs);
            assert_eq!(t.symbol(2, 0, 1).expect("l=1").offset, vs);
            assert_eq!(t.symbol(2, 1, 1).expect("l=1").offset, (3 + vs) % 6);
            assert_eq!(t.symbol(3, 0, 1).expect("l=1").offset, (3 + vs) % 6);
            assert_eq!(t.symbol(3, 1, 1).expect("l=1").offset, vs);
            assert!(t.symbol(0, 0, 1).is_none());
            assert!(t.symbol(2, 0, 0).is_none());
            // Ports 0 and 1 never collide; nor 2 and 3.
            for ns in 0..20 {
                for l in [0, 4] {
                    assert_ne!(crs_offset(pci, 0, l, ns), crs_offset(pci, 1, l, ns));
                }
                assert_ne!(crs_offset(pci, 2, 1, ns), crs_offset(pci, 3, 1, ns));
            }
        }
        let ext = Numerology::new(6, CyclicPrefix::Extended).expect("standard");
        let t = CrsTable::new(7, &ext);
        assert!(t.symbol(0, 3, 3).is_some());
        assert!(t.symbol(0, 3, 4).is_none());
    }

    #[test]
    fn narrow_carrier_is_the_centre_of_the_widest() {
        // m' = m + 110 - N_RB: the 6-PRB CRS must equal the central part of the 100-PRB one.
        let wide = Numerology::new(100, CyclicPrefix::Normal).expect("standard");
        let narrow = Numerology::new(6, CyclicPrefix::Normal).expect("standard");
        let tw = CrsTable::new(77, &wide);
        let tn = CrsTable::new(77, &narrow);
        for ns in [0, 7, 19] {
            let w = tw.symbol(0, ns, 4).expect("crs").values;
            let n = tn.symbol(0, ns, 4).expect("crs").values;
            assert_eq!(&w[94..106], n);
        }
    }

    #[test]
    fn values_are_unit_qpsk_and_differ_between_slots() {
        let num = Numerology::new(50, CyclicPrefix::Normal).expect("standard");
        let t = CrsTable::new(301, &num);
        let a = t.symbol(0, 0, 0).expect("crs").values;
        let b = t.symbol(0, 1, 0).expect("crs").values;
        assert!(a.iter().all(|v| (v.norm() - 1.0).abs() < 1e-6));
        let c: Complex32 = a.iter().zip(b).map(|(x, y)| x * y.conj()).sum();
        assert!(c.norm() < 0.3 * a.len() as f32);
    }
}
