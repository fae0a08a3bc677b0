//! The cellnav navigator: an EKF over GNSS fixes and base-differenced LTE pseudoranges (the paper's
//! section II), with gating, tower exclusion from the planner's table, and navigation outputs.

pub mod geodesy;
