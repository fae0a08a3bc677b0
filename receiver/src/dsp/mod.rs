//! Small signal-processing building blocks shared by acquisition and tracking: resampling and frequency
//! shifting. Pure functions, no state across calls.

pub mod resample;
pub mod rotate;
