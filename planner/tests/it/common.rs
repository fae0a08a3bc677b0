//! The test data and fixtures of the planner's tests: the same files the root's tests and the benches
//! use (tests/common/), so the workspace root, `../shared` and the Delft towers have one definition.

#[path = "../../../tests/common/data.rs"]
mod data;
#[path = "../../../tests/common/delft.rs"]
mod delft;

pub use data::shared;
pub use delft::delft_towers;
