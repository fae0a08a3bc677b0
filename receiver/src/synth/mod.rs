//! The LTE downlink signal generator: cells with known truth through a multipath channel plus noise.
//! It streams a capture subframe by subframe in constant memory, so the replay can drive it for long flights.
//!
//! The pieces, one concept per file: [`source`] (who fills each cell's resource grids), [`channel`]
//! (the paths of a cell at a time t and their frequency response), [`rotator`] (carrier offset and
//! Doppler per sample), [`noise`] (white Gaussian noise), [`engine`] (OFDM synthesis, placement and
//! summation), [`config`] (what the user asks for, validated once), [`truth`] (the `NAME.truth.json`
//! file) and [`build`] (config -> engine + truth).

pub mod build;
pub mod channel;
pub mod config;
pub mod engine;
pub mod noise;
pub mod rotator;
pub mod source;
pub mod truth;

pub use build::{build, capture_fft_size, BuiltSynth};
pub use channel::{Channel, Path, StaticChannel};
pub use config::{CellSpec, SynthConfig, TapSpec};
pub use engine::{SynthCell, Synthesizer};
pub use noise::Awgn;
pub use rotator::Rotator;
pub use source::{lte_source, GridSource, RandomQpskSource};
pub use truth::{Truth, TruthCell, TruthTap};

/// Synthesises a whole capture in memory (for tests and benchmarks of short captures): the samples
/// and the truth, from the same engine that `cellnav synth` streams to disk.
pub fn generate(cfg: &SynthConfig, name: &str) -> crate::Result<(Vec<crate::Complex32>, Truth)> {
    let mut built = build(cfg, name, &mut |spec, seed| lte_source(spec, seed))?;
    let mut out = Vec::with_capacity(usize::try_from(built.synth.total_samples()).unwrap_or(0));
    let mut block = Vec::new();
    while built.synth.next_block(&mut block)? {
        out.extend_from_slice(&block);
    }
    Ok((out, built.truth))
}
