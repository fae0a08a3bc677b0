//! The position-uncertainty constraint (paper eq. 1 with SPEC 5's stacking): J = H^T R^-1 H over GNSS rows
//! [I3 0] and clean-tower rows [h_m^T 1]; a point is feasible iff J is invertible and lambda_max(J^-1) <= lambda_bar.

use crate::building::{norm, sub, V3};
use nalgebra::{Matrix4, SymmetricEigen};

/// The 4x4 information matrix at `p` with the towers whose bit is set in `clean`.
pub fn information(
    p: V3,
    towers: &[V3],
    clean: u32,
    sigma_h: f64,
    sigma_v: f64,
    sigma_cell2: f64,
) -> Matrix4<f64> {
    let mut j = Matrix4::zeros();
    j[(0, 0)] = 1.0 / (sigma_h * sigma_h);
    j[(1, 1)] = 1.0 / (sigma_h * sigma_h);
    j[(2, 2)] = 1.0 / (sigma_v * sigma_v);
    let w = 1.0 / (2.0 * sigma_cell2);
    for (m, t) in towers.iter().enumerate() {
        if clean & (1 << m) == 0 {
            continue;
        }
        let d = sub(p, *t);
        let r = norm(d);
        if r == 0.0 {
            continue;
        }
        let h = [d[0] / r, d[1] / r, d[2] / r, 1.0];
        for a in 0..4 {
            for b in 0..4 {
                j[(a, b)] += w * h[a] * h[b];
            }
        }
    }
    j
}

/// Smallest eigenvalue of J counted as invertible, 1/m^2: 1e-12 is ~1e-10 of the weakest real row's
/// information (1 / (2 * 5 m^2) = 0.1), i.e. a variance of 1e12 m^2, which no constraint accepts.
const SINGULAR_EIG: f64 = 1e-12;

/// lambda_max(J^-1), or None if J is singular.
pub fn lambda_max(j: &Matrix4<f64>) -> Option<f64> {
    let e = SymmetricEigen::new(*j);
    let min = e.eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
    (min > SINGULAR_EIG).then(|| 1.0 / min)
}

/// Fast feasibility: lambda_max(J^-1) <= lambda_bar iff lambda_min(J) >= 1/lambda_bar iff J - I/lambda_bar is
/// positive semi-definite; Cholesky of it decides (strictly: a boundary point counts as infeasible).
pub fn feasible(j: &Matrix4<f64>, lambda_bar: f64) -> bool {
    let mu = (1.0 / lambda_bar).max(SINGULAR_EIG);
    let m = j - Matrix4::identity() * mu;
    m.cholesky().is_some()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn no_tower_is_singular_one_tower_meets_the_default_bound() {
        let towers = [[300.0, 0.0, 30.0]];
        let p = [0.0, 0.0, 20.0];
        let j0 = information(p, &towers, 0, 3.0, 5.0, 5.0);
        assert!(lambda_max(&j0).is_none());
        assert!(!feasible(&j0, 1e9));
        let j1 = information(p, &towers, 1, 3.0, 5.0, 5.0);
        let l = lambda_max(&j1).unwrap();
        // Clock variance ~ 2 sigma_cell^2 + GNSS variance along h (mostly horizontal here: 9 m^2).
        assert!(l > 10.0 && l < 30.0, "{l}");
        assert!(feasible(&j1, l * 1.01));
        assert!(!feasible(&j1, l * 0.99));
    }
}
