//! Rauch-Tung-Striebel fixed-interval smoother over a finished run, for post-processing.
//! The backward pass does not cross an epoch where the filter (re)initialised part of its state.

use crate::model::{Cov, State};
use crate::navigate::NavRun;

/// Smoothed state and covariance per epoch of `run` (which must have been made with predictions kept).
/// Returns None when the run has no predictions.
pub fn rts(run: &NavRun) -> Option<Vec<(State, Cov)>> {
    let n = run.epochs.len();
    if run.predictions.len() != n || n == 0 {
        return None;
    }
    let mut out: Vec<(State, Cov)> = run.epochs.iter().map(|e| (e.x, e.p)).collect();
    for k in (0..n - 1).rev() {
        let next = &run.epochs[k + 1];
        if next.reset {
            continue;
        }
        let pred = &run.predictions[k + 1];
        let Some(pinv) = pred.p.cholesky().map(|c| c.inverse()) else {
            continue;
        };
        let e = &run.epochs[k];
        let gain = e.p * pred.f.transpose() * pinv;
        let (xs1, ps1) = out[k + 1];
        let xs = e.x + gain * (xs1 - pred.x);
        let mut ps = e.p + gain * (ps1 - pred.p) * gain.transpose();
        ps = 0.5 * (ps + ps.transpose());
        out[k] = (xs, ps);
    }
    Some(out)
}
