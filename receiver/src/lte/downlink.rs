//! The downlink generator: per subframe, the resource grids of every antenna port of one cell with PSS,
//! SSS, CRS, PBCH and a random-QPSK filler for the control and data regions, as a real eNodeB fills them.
//!
//! Powers: PSS, SSS, CRS and filler REs have |X| = 1 on the port that sends them (PSS/SSS on port 0
//! only); PBCH and filler with 2 or 4 ports are scaled by the transmit-diversity 1/sqrt(2) (filler: 1/2
//! per port with 4 ports), so the summed power per RE stays 1. A port's grid is zero where another port
//! sends CRS, and on the reserved REs around the PSS/SSS and the CRS-reserved REs of the PBCH block.

use super::crs::{crs_symbols_in_slot, CrsTable};
use super::grid::ResourceGrid;
use super::numerology::{CyclicPrefix, Numerology};
use super::pbch::{PbchEncoder, PBCH_SUBCARRIERS, PBCH_SYMBOLS};
use super::pss::{pss_sequence, pss_symbol_in_slot, sync_subcarrier, SYNC_GUARD, SYNC_LEN};
use super::sss::{sss_sequence, sss_symbol_in_slot, N_ID_1_MAX};
use super::{Mib, PhichDuration, PhichResource};
use crate::{Complex32, Error, Result};
use rand::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// Largest physical cell identity (TS 36.211 6.11: 3 * 167 + 2).
pub const PCI_MAX: u16 = 3 * N_ID_1_MAX + 2;
/// Default filler load: a busy cell, as in the srsRAN vectors (fully loaded PDSCH).
pub const DEFAULT_FILLER_LOAD: f32 = 1.0;

/// One cell's downlink configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellConfig {
    /// Physical cell identity 0..=503.
    pub pci: u16,
    /// Downlink resource blocks (6, 15, 25, 50, 75, 100).
    pub n_rb: u16,
    /// Cell-specific antenna ports: 1, 2 or 4.
    pub ports: u8,
    pub cp: CyclicPrefix,
    pub phich_duration: PhichDuration,
    pub phich_resource: PhichResource,
    /// OFDM symbols of the control region, 1..=3 (the CFI).
    pub cfi: u8,
    /// Fraction 0..=1 of the free REs that carry random QPSK.
    pub filler_load: f32,
    /// Seed of the filler's random numbers.
    pub seed: u64,
}

impl Default for CellConfig {
    fn default() -> Self {
        CellConfig::new(0, 25)
    }
}

impl CellConfig {
    /// One port, normal CP, PHICH normal with N_g = 1, CFI 2, fully loaded filler, seed = pci.
    pub fn new(pci: u16, n_rb: u16) -> Self {
        CellConfig {
            pci,
            n_rb,
            ports: 1,
            cp: CyclicPrefix::Normal,
            phich_duration: PhichDuration::Normal,
            phich_resource: PhichResource::One,
            cfi: 2,
            filler_load: DEFAULT_FILLER_LOAD,
            seed: u64::from(pci),
        }
    }

    /// Checks every field; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<()> {
        if self.pci > PCI_MAX {
            return Err(Error::invalid(
                "pci",
                format!("{} is outside 0..={PCI_MAX}", self.pci),
            ));
        }
        Numerology::new(self.n_rb, self.cp)?;
        if ![1, 2, 4].contains(&self.ports) {
            return Err(Error::invalid(
                "ports",
                format!("{} is not 1, 2 or 4", self.ports),
            ));
        }
        if !(1..=3).contains(&self.cfi) {
            return Err(Error::invalid(
                "cfi",
                format!("{} is outside 1..=3", self.cfi),
            ));
        }
        if !(0.0..=1.0).contains(&self.filler_load) {
            return Err(Error::invalid(
                "filler_load",
                format!("{} is outside 0..=1", self.filler_load),
            ));
        }
        Ok(())
    }

    /// N_ID_1 (0..=167).
    pub fn n_id_1(&self) -> u16 {
        self.pci / 3
    }

    /// N_ID_2 (0..=2).
    pub fn n_id_2(&self) -> u8 {
        (self.pci % 3) as u8
    }
}

/// What occupies a resource element of a subframe (all ports together).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ReUse {
    Free,
    /// Taken by a signal (CRS, PSS/SSS, PBCH) or reserved: the filler leaves it alone.
    Taken,
}

/// Generates the resource grids of one cell, subframe by subframe.
#[derive(Debug)]
pub struct DownlinkGenerator {
    cfg: CellConfig,
    num: Numerology,
    crs: CrsTable,
    pss: [Complex32; SYNC_LEN],
    sss: [[Complex32; SYNC_LEN]; 2],
    pbch: PbchEncoder,
    rng: Xoshiro256PlusPlus,
    /// Occupancy of subframe 0, of 5 and of the others (symbol-major like the grid).
    usage: [Vec<ReUse>; 3],
}

impl DownlinkGenerator {
    /// A generator for a validated configuration.
    pub fn new(cfg: &CellConfig) -> Result<Self> {
        cfg.validate()?;
        let num = Numerology::new(cfg.n_rb, cfg.cp)?;
        let mut g = DownlinkGenerator {
            cfg: cfg.clone(),
            crs: CrsTable::new(cfg.pci, &num),
            pss: pss_sequence(cfg.n_id_2()),
            sss: [
                sss_sequence(cfg.n_id_1(), cfg.n_id_2(), 0),
                sss_sequence(cfg.n_id_1(), cfg.n_id_2(), 5),
            ],
            pbch: PbchEncoder::new(&num, cfg.pci, cfg.ports),
            rng: Xoshiro256PlusPlus::seed_from_u64(cfg.seed),
            usage: [Vec::new(), Vec::new(), Vec::new()],
            num,
        };
        g.usage = [g.occupancy(0), g.occupancy(5), g.occupancy(1)];
        Ok(g)
    }

    /// The carrier's numerology.
    pub fn numerology(&self) -> &Numerology {
        &self.num
    }

    /// The configuration.
    pub fn config(&self) -> &CellConfig {
        &self.cfg
    }

    /// The cell's CRS.
    pub fn crs(&self) -> &CrsTable {
        &self.crs
    }

    /// The MIB this cell broadcasts in frame `sfn`.
    pub fn mib(&self, sfn: u16) -> Mib {
        Mib {
            n_rb: self.cfg.n_rb,
            phich_duration: self.cfg.phich_duration,
            phich_resource: self.cfg.phich_resource,
            sfn: sfn % 1024,
        }
    }

    /// Which REs of a subframe of this kind (0, 5 or other) the signals take, in the grid's layout.
    /// Subframes other than 0 and 5 differ only in the CRS slot numbers, which do not move the CRS.
    fn occupancy(&self, sf: u8) -> Vec<ReUse> {
        let n_sc = self.num.n_sc();
        let per_slot = self.num.cp.symbols_per_slot();
        let mut u = vec![ReUse::Free; n_sc * self.num.symbols_per_subframe()];
        for port in 0..self.cfg.ports {
            for slot in 0..2 {
                let ns = 2 * usize::from(sf) + slot;
                for &l in crs_symbols_in_slot(port, self.num.cp) {
                    if let Some(c) = self.crs.symbol(port, ns, l) {
                        for (k, _) in c.iter() {
                            u[(slot * per_slot + l) * n_sc + k] = ReUse::Taken;
                        }
                    }
                }
            }
        }
        if sf == 0 || sf == 5 {
            let lo = sync_subcarrier(&self.num, 0) - SYNC_GUARD;
            let hi = sync_subcarrier(&self.num, SYNC_LEN - 1) + SYNC_GUARD;
            for l in [
                sss_symbol_in_slot(self.num.cp),
                pss_symbol_in_slot(self.num.cp),
            ] {
                for k in lo..=hi {
                    u[l * n_sc + k] = ReUse::Taken;
                }
            }
        }
        if sf == 0 {
            let k0 = n_sc / 2 - PBCH_SUBCARRIERS / 2;
            for l in per_slot..per_slot + PBCH_SYMBOLS {
                for k in k0..k0 + PBCH_SUBCARRIERS {
                    u[l * n_sc + k] = ReUse::Taken;
                }
            }
        }
        u
    }

    /// Fills `grids` (one per port; a grid of the wrong shape is replaced by a fresh one) with subframe
    /// `subframe` (0..=9) of frame `sfn`: cleared, then CRS, PSS/SSS, PBCH and filler. Grids beyond the
    /// port count are cleared and left empty.
    pub fn subframe(&mut self, sfn: u16, subframe: u8, grids: &mut [ResourceGrid]) {
        let sf = subframe % 10;
        for g in grids.iter_mut() {
            if g.n_sc() != self.num.n_sc() || g.n_sym() != self.num.symbols_per_subframe() {
                *g = ResourceGrid::new(&self.num);
            } else {
                g.clear();
            }
        }
        let ports = usize::from(self.cfg.ports).min(grids.len());
        let per_slot = self.num.cp.symbols_per_slot();
        for (port, g) in grids.iter_mut().enumerate().take(ports) {
            for slot in 0..2 {
                let ns = 2 * usize::from(sf) + slot;
                for &l in crs_symbols_in_slot(port as u8, self.num.cp) {
                    if let Some(c) = self.crs.symbol(port as u8, ns, l) {
                        let sym = g.symbol_mut(slot * per_slot + l);
                        for (k, v) in c.iter() {
                            sym[k] = v;
                        }
                    }
                }
            }
        }
        if sf == 0 || sf == 5 {
            if let Some(g) = grids.first_mut() {
                let sss = &self.sss[usize::from(sf == 5)];
                let (ls, lp) = (
                    sss_symbol_in_slot(self.num.cp),
                    pss_symbol_in_slot(self.num.cp),
                );
                for (n, (&s, &p)) in sss.iter().zip(&self.pss).enumerate() {
                    let k = sync_subcarrier(&self.num, n);
                    g.set(k, ls, s);
                    g.set(k, lp, p);
                }
            }
        }
        if sf == 0 {
            let mib = self.mib(sfn);
            self.pbch.map(&mib, &mut grids[..ports]);
        }
        self.fill(sf, &mut grids[..ports]);
    }

    /// Random QPSK on a `filler_load` fraction of the free REs, independently per port.
    fn fill(&mut self, sf: u8, grids: &mut [ResourceGrid]) {
        let load = self.cfg.filler_load;
        if load <= 0.0 || grids.is_empty() {
            return;
        }
        let kind = match sf {
            0 => 0,
            5 => 1,
            _ => 2,
        };
        let amp = match grids.len() {
            1 => 1.0,
            2 => std::f32::consts::FRAC_1_SQRT_2,
            _ => 0.5,
        } * std::f32::consts::FRAC_1_SQRT_2;
        let amp_bits = amp.to_bits();
        // Load threshold on a 32-bit uniform draw.
        let thr = (f64::from(load) * f64::from(u32::MAX)) as u64;
        let n_sc = self.num.n_sc();
        let usage = &self.usage[kind];
        // The generator in a local (registers, not a store per draw through `self`); the same draws in
        // the same order as one RE at a time.
        let mut rng = self.rng.clone();
        for (l, use_l) in usage
            .chunks_exact(n_sc)
            .take(self.num.symbols_per_subframe())
            .enumerate()
        {
            for (k, &u) in use_l.iter().enumerate() {
                if u != ReUse::Free {
                    continue;
                }
                let r = rng.next_u64();
                if (r & 0xFFFF_FFFF) > thr {
                    continue;
                }
                for (p, g) in grids.iter_mut().enumerate() {
                    // Random signs straight into the float sign bits: no data-dependent branches.
                    let b = (r >> (32 + 2 * p)) as u32;
                    let re = f32::from_bits(amp_bits | ((b & 1) << 31));
                    let im = f32::from_bits(amp_bits | ((b & 2) << 30));
                    g.set(k, l, Complex32::new(re, im));
                }
            }
        }
        self.rng = rng;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_defaults_and_validation() {
        let c: CellConfig =
            serde_json::from_str(r#"{"pci": 301, "n_rb": 15, "ports": 2}"#).expect("parses");
        assert_eq!(c.cfi, 2);
        assert!(c.validate().is_ok());
        assert!(serde_json::from_str::<CellConfig>(r#"{"pci": 1, "bogus": 2}"#).is_err());
        for bad in [
            CellConfig {
                pci: 504,
                ..CellConfig::new(0, 25)
            },
            CellConfig {
                n_rb: 7,
                ..CellConfig::new(0, 25)
            },
            CellConfig {
                ports: 3,
                ..CellConfig::new(0, 25)
            },
            CellConfig {
                cfi: 0,
                ..CellConfig::new(0, 25)
            },
            CellConfig {
                filler_load: f32::NAN,
                ..CellConfig::new(0, 25)
            },
        ] {
            assert!(DownlinkGenerator::new(&bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn ports_are_silent_where_another_port_sends_crs() {
        let cfg = CellConfig {
            ports: 4,
            ..CellConfig::new(17, 6)
        };
        let mut g = DownlinkGenerator::new(&cfg).expect("valid");
        let mut grids = vec![ResourceGrid::new(g.numerology()); 4];
        for sf in 0..10 {
            g.subframe(3, sf, &mut grids);
            for p in 0..4u8 {
                for q in 0..4u8 {
                    for ns in [2 * usize::from(sf), 2 * usize::from(sf) + 1] {
                        for l in 0..7 {
                            let Some(c) = g.crs().symbol(q, ns, l) else {
                                continue;
                            };
                            let l_sf = (ns % 2) * 7 + l;
                            for (k, v) in c.iter() {
                                let x = grids[usize::from(p)].get(k, l_sf);
                                if p == q {
                                    assert_eq!(x, v);
                                } else {
                                    assert_eq!(
                                        x,
                                        Complex32::new(0.0, 0.0),
                                        "p{p} q{q} sf{sf} k{k}"
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn full_load_fills_every_free_re_and_zero_load_none() {
        let mut full = DownlinkGenerator::new(&CellConfig::new(5, 15)).expect("valid");
        let mut empty = DownlinkGenerator::new(&CellConfig {
            filler_load: 0.0,
            ..CellConfig::new(5, 15)
        })
        .expect("valid");
        let mut a = vec![ResourceGrid::new(full.numerology())];
        let mut b = vec![ResourceGrid::new(full.numerology())];
        full.subframe(0, 3, &mut a);
        empty.subframe(0, 3, &mut b);
        let nz = |g: &ResourceGrid| {
            (0..g.n_sym())
                .flat_map(|l| g.symbol(l).to_vec())
                .filter(|v| v.norm() > 0.0)
                .count()
        };
        assert_eq!(nz(&a[0]), 180 * 14);
        // Unit-power QPSK with balanced random signs.
        let all: Vec<Complex32> = (0..14).flat_map(|l| a[0].symbol(l).to_vec()).collect();
        assert!(all.iter().all(|v| (v.norm() - 1.0).abs() < 1e-6));
        let mean: Complex32 = all.iter().sum::<Complex32>() / all.len() as f32;
        assert!(mean.norm() < 0.05, "filler mean {mean}");
        // Empty: CRS only, 4 symbols x 2 per RB x 15 RB.
        assert_eq!(nz(&b[0]), 4 * 30);
        // Subframe 0 with full load: all but the PSS/SSS guards (2 x 10) and the PBCH REs reserved for
        // CRS ports 1 (12 in symbol 7) and 2/3 (24 in symbol 8), which this 1-port cell leaves empty.
        full.subframe(0, 0, &mut a);
        assert_eq!(nz(&a[0]), 180 * 14 - 2 * 10 - 36);
    }

    #[test]
    fn pss_and_sss_sit_in_the_last_two_symbols_of_slots_0_and_10() {
        for cp in [CyclicPrefix::Normal, CyclicPrefix::Extended] {
            let cfg = CellConfig {
                cp,
                filler_load: 0.0,
                ..CellConfig::new(123, 25)
            };
            let mut g = DownlinkGenerator::new(&cfg).expect("valid");
            let mut grids = vec![ResourceGrid::new(g.numerology())];
            let ps = cp.symbols_per_slot();
            for sf in [0u8, 5] {
                g.subframe(0, sf, &mut grids);
                let pss = pss_sequence(0);
                let sss = sss_sequence(41, 0, sf);
                for n in 0..62 {
                    assert_eq!(grids[0].get(119 + n, ps - 1), pss[n]);
                    assert_eq!(grids[0].get(119 + n, ps - 2), sss[n]);
                }
            }
        }
    }
}
