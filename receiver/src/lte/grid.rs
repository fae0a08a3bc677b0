//! One subframe of the downlink resource grid of one antenna port: resource elements indexed by OFDM
//! symbol l (0-based within the subframe) and subcarrier k (0 = lowest occupied, TS 36.211 section 6.2.2).

use super::numerology::Numerology;
use crate::Complex32;

/// A subframe's resource elements, stored symbol-major: `data[l * n_sc + k]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ResourceGrid {
    n_sc: usize,
    n_sym: usize,
    data: Vec<Complex32>,
}

impl ResourceGrid {
    /// An all-zero grid for one subframe of this numerology.
    pub fn new(num: &Numerology) -> Self {
        let n_sc = num.n_sc();
        let n_sym = num.symbols_per_subframe();
        ResourceGrid {
            n_sc,
            n_sym,
            data: vec![Complex32::new(0.0, 0.0); n_sc * n_sym],
        }
    }

    /// Number of subcarriers (12 * N_RB).
    pub fn n_sc(&self) -> usize {
        self.n_sc
    }

    /// Number of OFDM symbols (14 normal CP, 12 extended).
    pub fn n_sym(&self) -> usize {
        self.n_sym
    }

    /// Resource element (k, l).
    pub fn get(&self, k: usize, l: usize) -> Complex32 {
        self.data[l * self.n_sc + k]
    }

    /// Sets resource element (k, l).
    pub fn set(&mut self, k: usize, l: usize, v: Complex32) {
        self.data[l * self.n_sc + k] = v;
    }

    /// Adds to resource element (k, l).
    pub fn add(&mut self, k: usize, l: usize, v: Complex32) {
        self.data[l * self.n_sc + k] += v;
    }

    /// The subcarriers of symbol `l`.
    pub fn symbol(&self, l: usize) -> &[Complex32] {
        &self.data[l * self.n_sc..(l + 1) * self.n_sc]
    }

    /// The subcarriers of symbol `l`, mutable.
    pub fn symbol_mut(&mut self, l: usize) -> &mut [Complex32] {
        &mut self.data[l * self.n_sc..(l + 1) * self.n_sc]
    }

    /// Sets every resource element to zero.
    pub fn clear(&mut self) {
        self.data.fill(Complex32::new(0.0, 0.0));
    }
}
