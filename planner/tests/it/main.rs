//! The planner's integration tests, one binary with a module per feature (maps, search, volumes, the
//! Delft and city-scale checks): `cargo test -p planner` runs them all.

mod common;

mod city_scale;
mod plan_delft;
mod plan_maps;
mod plan_search;
mod plan_volumes;
mod search_petgraph;
