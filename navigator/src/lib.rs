//! The cellnav navigator: an EKF over GNSS fixes and base-differenced LTE pseudoranges (the paper's
//! section II), with gating, tower exclusion from the planner's table, and navigation outputs.

pub mod accuracy;
pub mod ekf;
pub mod error;
pub mod evidence;
pub mod export;
pub mod io;
pub mod model;
pub mod navigate;
pub mod nmea;
pub mod online;
pub mod pairing;
pub mod plot;
#[cfg(feature = "sim")]
pub mod sim;
pub mod smoother;
pub mod table;
pub mod track;

pub use error::{Error, Result};
