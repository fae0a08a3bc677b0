//! One run's grading: the UAV and base pseudoranges and the GNSS fixes through the navigator's EKF, its
//! estimates against the flight's truth (2-D/3-D RMSE, maximum 2-D error, the +-3 sigma fraction).

use super::flight::{Trajectory, FRAME_S};
use crate::error::{Error, Result};
use navigator::accuracy::{accuracy, epoch_errors, Accuracy, EpochError};
use navigator::ekf::GnssFix;
use navigator::model::Model;
use navigator::navigate::{navigate, Counters, Inputs, TowerPosition};
use navigator::table::RowTable;
use navigator::track::TrackRow;

/// A graded run.
#[derive(Debug, Clone)]
pub struct RunScore {
    pub accuracy: Accuracy,
    pub errors: Vec<EpochError>,
    pub counters: Counters,
}

/// What a run navigates on.
#[derive(Debug, Clone, Copy)]
pub struct RunInputs<'a> {
    pub gnss: &'a [GnssFix],
    pub uav: &'a [TrackRow],
    pub base: &'a [TrackRow],
    pub towers: &'a [TowerPosition],
    pub base_m: [f64; 3],
    pub base_clock_m: f64,
    pub table: Option<&'a RowTable>,
}

/// The truth track at every frame, UNIX time `t0_s` + flight time.
pub fn truth_track(traj: &Trajectory, t0_s: f64) -> Vec<(f64, [f64; 3])> {
    let n = (traj.duration_s() / FRAME_S).ceil() as usize;
    (0..=n)
        .map(|k| {
            let t = k as f64 * FRAME_S;
            (t0_s + t, traj.at(t).0)
        })
        .collect()
}

/// Runs the EKF and grades it against `truth`.
pub fn score(inp: &RunInputs<'_>, model: &Model, truth: &[(f64, [f64; 3])]) -> Result<RunScore> {
    let run = navigate(
        &Inputs {
            gnss: inp.gnss,
            uav: inp.uav,
            base: inp.base,
            towers: inp.towers,
            base_m: inp.base_m,
            base_clock_m: inp.base_clock_m,
            table: inp.table,
        },
        model,
        false,
    )?;
    let errors = epoch_errors(&run.epochs, truth);
    let acc = accuracy(&errors).ok_or_else(|| {
        Error::Invalid("replay: the navigator produced no epoch inside the flight".into())
    })?;
    Ok(RunScore {
        accuracy: acc,
        errors,
        counters: run.counters,
    })
}
