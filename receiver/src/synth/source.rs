//! What fills a cell's resource grids, subframe by subframe: the LTE downlink generator in the product,
//! a fully loaded random QPSK grid for channel and noise measurements.

use crate::lte::{Numerology, ResourceGrid};
use crate::Complex32;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// A cell's transmitter: fills one resource grid per antenna port for a given subframe.
pub trait GridSource: Send {
    /// The cell's numerology at its standard rate (N_RB, CP).
    fn numerology(&self) -> &Numerology;
    /// Number of antenna ports, i.e. grids that [`GridSource::subframe`] fills.
    fn ports(&self) -> usize;
    /// Fills `grids` (one per port, each of this numerology) with subframe `subframe` of frame `sfn`.
    fn subframe(&mut self, sfn: u16, subframe: u8, grids: &mut [ResourceGrid]);
}

/// Unit-power QPSK on every resource element of every port, a pure function of (seed, sfn, subframe,
/// port): the reference signal for channel-response and SNR measurements, where a known and fully
/// loaded grid makes the estimate exact.
#[derive(Debug, Clone)]
pub struct RandomQpskSource {
    num: Numerology,
    ports: usize,
    seed: u64,
}

impl RandomQpskSource {
    /// A source of `ports` ports with this numerology and seed.
    pub fn new(num: Numerology, ports: usize, seed: u64) -> Self {
        RandomQpskSource { num, ports, seed }
    }
}

impl GridSource for RandomQpskSource {
    fn numerology(&self) -> &Numerology {
        &self.num
    }

    fn ports(&self) -> usize {
        self.ports
    }

    fn subframe(&mut self, sfn: u16, subframe: u8, grids: &mut [ResourceGrid]) {
        let a = std::f32::consts::FRAC_1_SQRT_2;
        for (p, g) in grids.iter_mut().enumerate() {
            // One stream per (sfn, subframe, port) so that any subframe can be regenerated on its own.
            let key = (u64::from(sfn) << 16) | (u64::from(subframe) << 8) | p as u64;
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(
                self.seed ^ key.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            for l in 0..g.n_sym() {
                for x in g.symbol_mut(l) {
                    let bits: u8 = rng.gen();
                    let re = if bits & 1 == 0 { a } else { -a };
                    let im = if bits & 2 == 0 { a } else { -a };
                    *x = Complex32::new(re, im);
                }
            }
        }
    }
}

impl GridSource for crate::lte::DownlinkGenerator {
    fn numerology(&self) -> &Numerology {
        crate::lte::DownlinkGenerator::numerology(self)
    }

    fn ports(&self) -> usize {
        usize::from(self.config().ports)
    }

    fn subframe(&mut self, sfn: u16, subframe: u8, grids: &mut [ResourceGrid]) {
        crate::lte::DownlinkGenerator::subframe(self, sfn, subframe, grids);
    }
}

/// The product's source: the LTE downlink generator of a cell spec (PSS, SSS, CRS, PBCH/MIB, filler),
/// its filler seeded with `seed`.
pub fn lte_source(spec: &super::config::CellSpec, seed: u64) -> crate::Result<Box<dyn GridSource>> {
    let mut cfg = crate::lte::CellConfig::new(spec.pci, spec.n_rb);
    cfg.ports = spec.ports;
    cfg.cp = spec.cp;
    cfg.seed = seed;
    Ok(Box::new(crate::lte::DownlinkGenerator::new(&cfg)?))
}
