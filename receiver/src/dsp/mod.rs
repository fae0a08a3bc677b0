//! Small signal-processing building blocks shared by acquisition and tracking: resampling, half-band
//! decimation and frequency shifting. Pure functions, no state across calls.

pub mod halfband;
pub mod resample;
pub mod rotate;
