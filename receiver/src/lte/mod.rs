//! The LTE FDD downlink physical layer (TS 36.211, 36.212): numerology, resource grid, OFDM,
//! and the signals a navigation receiver uses (PSS, SSS, CRS, PBCH/MIB), with a downlink generator.

pub mod bch;
pub mod chest;
pub mod convcode;
pub mod crc16;
pub mod crs;
pub mod downlink;
pub mod gold;
pub mod grid;
pub mod mib;
pub mod numerology;
pub mod ofdm;
pub mod pbch;
pub mod pss;
pub mod ratematch;
pub mod sss;

pub use downlink::{CellConfig, DownlinkGenerator};
pub use grid::ResourceGrid;
pub use mib::{Mib, PhichDuration, PhichResource};
pub use numerology::{CyclicPrefix, Numerology};
pub use ofdm::{OfdmDemodulator, OfdmModulator};
