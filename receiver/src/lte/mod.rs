//! The LTE FDD downlink physical layer (3GPP TS 36.211, 36.212): numerology, resource grid, OFDM,
//! and the signals a navigation receiver uses (PSS, SSS, CRS, PBCH/MIB).

pub mod grid;
pub mod numerology;
pub mod ofdm;

pub use grid::ResourceGrid;
pub use numerology::{CyclicPrefix, Numerology};
pub use ofdm::{OfdmDemodulator, OfdmModulator};
