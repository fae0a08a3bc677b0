//! The planner's thresholds and switches, with their defaults (the paper's Table I where it gives one).

use serde::{Deserialize, Serialize};

/// Paper Table I: tau_max = 25 m for 3 MHz LTE and brick (from its binary classification at b_max = 4 m).
pub const TAU_MAX_M: f64 = 25.0;
/// Paper Table I: sigma_cell^2 = 5 m^2.
pub const SIGMA_CELL2_M2: f64 = 5.0;
/// GNSS horizontal 1-sigma, metres: a consumer receiver in a city (the paper gives none); vertical below.
pub const GNSS_SIGMA_H_M: f64 = 3.0;
/// GNSS vertical 1-sigma, metres: vertical is about 1.5-2x horizontal for GNSS geometry.
pub const GNSS_SIGMA_V_M: f64 = 5.0;
/// lambda_bar, m^2 (the paper gives none). J^-1 is singular without a clean tower; with the GNSS defaults
/// one clean tower near the UAV's height gives lambda_max(J^-1) of about 36 m^2 (the clock state: 2 sigma_cell^2
/// plus the GNSS variance along h, and their coupling), two or more well-spread towers bring it under ~20 m^2.
/// 50 m^2 (7 m 1-sigma) accepts a single clean tower, as in the paper's one-tower experiment.
pub const LAMBDA_BAR_M2: f64 = 50.0;

/// Which search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    Dijkstra,
    /// A* with the straight-line heuristic (SPEC 5).
    Astar,
    /// A* with the free-space 26-neighbour grid distance (tighter, same cost).
    AstarGrid,
}

/// How points are put in a multipath volume.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MultipathMode {
    /// The paper: inside the convex hull of the face corners and boundary corners.
    Hull,
    /// Inside the hull and the exact first-order test holds (reflection point on the face, tau in range).
    HullExact,
}

/// Planner configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    pub tau_max_m: f64,
    /// The paper's tau_min (it uses only tau_max "for simplicity"); None = off.
    pub tau_min_m: Option<f64>,
    pub multipath: MultipathMode,
    /// Drop reflections whose own path (tower -> face -> point) is blocked by a building.
    pub blocked_reflections: bool,
    pub lambda_bar_m2: f64,
    pub gnss_sigma_h_m: f64,
    pub gnss_sigma_v_m: f64,
    pub sigma_cell2_m2: f64,
    pub algorithm: Algorithm,
    /// Any-angle smoothing of the grid path, every segment checked for feasibility.
    pub smooth: bool,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            tau_max_m: TAU_MAX_M,
            tau_min_m: None,
            multipath: MultipathMode::Hull,
            blocked_reflections: false,
            lambda_bar_m2: LAMBDA_BAR_M2,
            gnss_sigma_h_m: GNSS_SIGMA_H_M,
            gnss_sigma_v_m: GNSS_SIGMA_V_M,
            sigma_cell2_m2: SIGMA_CELL2_M2,
            algorithm: Algorithm::Astar,
            smooth: false,
        }
    }
}

impl PlannerConfig {
    /// Checks every threshold; the error names the flag.
    pub fn validate(&self) -> crate::Result<()> {
        let pos = |v: f64, name: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(crate::Error::invalid(
                    name,
                    format!("{v} must be a positive finite number"),
                ))
            }
        };
        pos(self.tau_max_m, "--tau-max")?;
        pos(self.lambda_bar_m2, "--lambda-max")?;
        pos(self.gnss_sigma_h_m, "--gnss-sigma")?;
        pos(self.gnss_sigma_v_m, "--gnss-sigma")?;
        pos(self.sigma_cell2_m2, "--sigma-cell2")?;
        if let Some(t) = self.tau_min_m {
            if !(t.is_finite() && t >= 0.0 && t < self.tau_max_m) {
                return Err(crate::Error::invalid(
                    "--tau-min",
                    format!("{t} must be in [0, tau_max)"),
                ));
            }
        }
        Ok(())
    }
}
