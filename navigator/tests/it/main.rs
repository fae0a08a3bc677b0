//! The navigator's integration tests, one binary with a module per feature (the filter, the table's
//! edges, reliability) over the measurement-level simulator: `cargo test -p navigator` runs them all.

mod sim_flight;

mod navigate_edges;
mod navigate_filter;
mod reliability_navigator;
mod reliability_pairing;
