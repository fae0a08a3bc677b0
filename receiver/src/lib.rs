//! The cellnav LTE receiver: I/Q capture formats and sources, the LTE downlink physical layer, a
//! standards-conformant signal generator, and (later) acquisition, tracking and pseudoranges.
//!
//! Everything here is pure signal math and file I/O: no threads. The staged-thread wiring lives in the
//! `cellnav` binary's pipeline module.

pub mod acquire;
pub mod dsp;
pub mod error;
pub mod iq;
pub mod lte;
pub mod source;
pub mod survey;
pub mod synth;
pub mod time;
pub mod track;

pub use error::{Error, Result};
pub use num_complex::Complex32;
