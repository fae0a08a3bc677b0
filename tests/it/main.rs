//! The root crate's integration tests, one binary with a module per area: the `cellnav` CLI, the
//! pipeline, streaming, replay, flight links. Tests of one library crate live in that crate's tests/it/.

#[path = "../common/mod.rs"]
mod common;
// The receiver's tracking fixtures, for the pipeline fade test (one definition, in the receiver's tests).
#[path = "../../receiver/tests/it/track_common.rs"]
mod track_common;

mod base_link_security;
mod calibrate_cli;
mod calibrate_traced;
mod flight_gnss_live;
mod flight_mavlink;
mod iq_cli;
mod navigate_captures;
mod navigate_cli;
mod peers;
mod pipeline_fade;
mod pipeline_faults;
mod plan_cli;
mod plan_mesh;
mod raytrace;
mod reliability_drops;
mod reliability_listeners;
mod reliability_stall;
mod replay_cli;
mod replay_default;
mod replay_maps;
mod replay_world;
mod stream_bad_input;
mod stream_tcp;
mod survey;
mod synth_cli;
mod trace_cli;
mod track_cli;
