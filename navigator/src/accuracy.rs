//! Accuracy against a truth track: 2-D and 3-D RMSE, maximum 2-D error and the fraction of epochs whose
//! x and y errors both lie inside +-3 sigma; the per-epoch errors for plotting (paper Fig. 8, Table II).

use crate::io::interpolate;
use crate::navigate::NavEpoch;
use serde::Serialize;

/// One epoch's error against the truth and its 1-sigma bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochError {
    pub t_s: f64,
    pub err_m: [f64; 3],
    pub sigma_m: [f64; 3],
}

/// Summary figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Accuracy {
    pub epochs: usize,
    pub rmse_2d_m: f64,
    pub rmse_3d_m: f64,
    pub max_error_2d_m: f64,
    /// Epochs whose x and y errors both lie inside +-3 sigma (the paper's Fig. 8 shows x and y).
    pub within_3sigma_fraction: f64,
}

/// Errors of the epochs that fall inside the truth's time span.
pub fn epoch_errors(epochs: &[NavEpoch], truth: &[(f64, [f64; 3])]) -> Vec<EpochError> {
    epochs
        .iter()
        .filter_map(|e| {
            let tr = interpolate(truth, e.t_s)?;
            Some(EpochError {
                t_s: e.t_s,
                err_m: [e.x[0] - tr[0], e.x[1] - tr[1], e.x[2] - tr[2]],
                sigma_m: e.sigma_m(),
            })
        })
        .collect()
}

/// The summary figures; None without any epoch.
pub fn accuracy(errors: &[EpochError]) -> Option<Accuracy> {
    if errors.is_empty() {
        return None;
    }
    let (mut s2, mut s3, mut max2, mut inside) = (0.0, 0.0, 0.0f64, 0usize);
    for e in errors {
        let h2 = e.err_m[0].powi(2) + e.err_m[1].powi(2);
        s2 += h2;
        s3 += h2 + e.err_m[2].powi(2);
        max2 = max2.max(h2.sqrt());
        if (0..2).all(|i| e.err_m[i].abs() <= 3.0 * e.sigma_m[i]) {
            inside += 1;
        }
    }
    let n = errors.len() as f64;
    Some(Accuracy {
        epochs: errors.len(),
        rmse_2d_m: (s2 / n).sqrt(),
        rmse_3d_m: (s3 / n).sqrt(),
        max_error_2d_m: max2,
        within_3sigma_fraction: inside as f64 / n,
    })
}
