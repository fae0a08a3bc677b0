//! The receiver's integration tests, one binary with a module per feature (acquisition, tracking,
//! synthesis, IQ files, the shared vectors): `cargo test -p receiver` runs them all.

#[path = "../../../tests/common/data.rs"]
mod common;
mod track_common;

mod acquire_cfo;
mod acquire_phantoms;
mod acquire_sic;
mod acquire_vectors;
mod conformance_srsran;
mod iq_io;
mod synth_engine;
mod track_bias;
mod track_dynamics;
mod track_fade;
mod track_noise;
mod track_vectors;
mod weak_cell_timing;
