//! The filter's model (paper section II.B, SPEC section 4): state layout, the transition F, the process
//! noise Q with the clock block in metres, and the validated configuration with the paper's Table I defaults.

use crate::error::{Error, Result};
use nalgebra::{SMatrix, SVector};
use numerics::chi2::chi2_quantile;
use numerics::SPEED_OF_LIGHT_M_S as C;
use serde::{Deserialize, Serialize};

/// State dimension: r (3), v (3), c*dt, c*dt_dot.
pub const N: usize = 8;
/// Index of the clock bias c*dt (m) in the state.
pub const CLK: usize = 6;
/// Index of the clock drift c*dt_dot (m/s) in the state.
pub const DRIFT: usize = 7;

pub type State = SVector<f64, N>;
pub type Cov = SMatrix<f64, N, N>;

/// Paper Table I: cellular measurement noise variance sigma_cell^2, m^2 (one receiver; the differenced
/// measurement has twice this).
pub const SIGMA_CELL2_M2: f64 = 5.0;
/// Paper Table I: white-noise acceleration spectral density on each axis, m^2/s^3.
pub const Q_ACCEL_M2PS3: f64 = 20.0;
/// Paper Table I: clock bias process noise spectral density S_wdt, s.
pub const S_WDT_S: f64 = 4e-16;
/// Paper Table I: clock drift process noise spectral density S_wdtdot, 1/s.
pub const S_WDTDOT_PER_S: f64 = 7.89e-18;
/// Default per-measurement gate probability. 0.999 keeps the false-rejection rate at 1 in 1000 consistent
/// measurements (chi-square with 1 dof: 10.83; with 3 dof for a GNSS fix: 16.27; NIST e-Handbook 1.3.6.7.4).
pub const GATE_PROBABILITY: f64 = 0.999;
/// Default whole-epoch gate probability on the joint normalised innovation (chi-square with n dof).
pub const EPOCH_GATE_PROBABILITY: f64 = 0.999;
/// Default distance from the estimated position to the nearest table row beyond which the position is
/// "off the table", m. Twice a typical planner resolution of 5 m: within it the nearest row is the cell the
/// UAV is in or its neighbour.
pub const TABLE_RADIUS_M: f64 = 10.0;
/// Default initial 1-sigma velocity uncertainty at initialisation from the first GNSS fix, m/s (a UAV
/// starting in flight at up to ~20 m/s; at rest this is merely conservative).
pub const INIT_VELOCITY_SIGMA_MPS: f64 = 20.0;
/// Default initial 1-sigma clock drift uncertainty, m/s (1e-7 s/s: a GPS-disciplined oscillator in holdover
/// is far better; a free TCXO at ~1 ppm = 300 m/s needs this raised).
pub const INIT_DRIFT_SIGMA_MPS: f64 = 30.0;
/// The largest number of towers per epoch the filter handles without allocating (more are dropped, counted).
pub const MAX_TOWERS: usize = 16;
/// Measurements per epoch: a GNSS fix (3) plus the towers.
pub const MAX_MEAS: usize = MAX_TOWERS + 3;

/// What the filter does with towers when the position is farther than `table_radius_m` from every row of
/// the planner's table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum OffTablePolicy {
    /// Use every tower, protected by the gates only (the table says nothing about this place).
    #[default]
    UseAll,
    /// Use no tower: coast on GNSS (and dynamics) until the UAV is back over the table.
    ExcludeAll,
}

/// Where the variance R of a differential pseudorange comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseSource {
    /// The paper's fixed value: `2 sigma_cell^2` for every tower (Table I: 10 m^2).
    Fixed,
    /// The receivers' own: `sigma_uav^2 + sigma_base^2` from the rows' `sigma_m` (the fixed value where a
    /// row does not give one).
    Receiver,
    /// The larger of the two: the receivers' where they report more noise than the paper assumes (a
    /// weak cell), never less (a tracker's sigma comes from its loop statistics and misses multipath).
    #[default]
    Larger,
}

/// The filter configuration as read from a file or flags; validated into [`Model`] by [`FilterConfig::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// White-noise acceleration spectral densities qx, qy, qz, m^2/s^3.
    pub q_accel_m2ps3: [f64; 3],
    /// Clock bias process noise spectral density, s.
    pub s_wdt_s: f64,
    /// Clock drift process noise spectral density, 1/s.
    pub s_wdtdot_per_s: f64,
    /// One receiver's cellular pseudorange noise variance, m^2 (the differenced one has twice this).
    pub sigma_cell2_m2: f64,
    /// Where each tower measurement's variance comes from.
    pub r_source: NoiseSource,
    /// Per-measurement gate probability in (0, 1).
    pub gate_probability: f64,
    /// Whole-epoch gate probability in (0, 1).
    pub epoch_gate_probability: f64,
    /// Off-table distance, m.
    pub table_radius_m: f64,
    /// Off-table policy.
    pub off_table: OffTablePolicy,
    /// The table's region rule: k > 0 (default `table::REGION_SIGMA` = 3) drops a tower when a row within
    /// k sigma of the estimate horizontally flags it (`RowTable::lookup_region`), unless the evidence of
    /// its innovations (averaged, `navigator::evidence`) says it agrees with the towers not flagged at
    /// the likely position; 0 drops only the towers flagged with probability >= 0.5 over the rows
    /// weighted by the position's density (`RowTable::lookup_uncertain`), re-admitting one on one epoch's
    /// agreement (the rule before 2026-12-24; docs/decisions.md).
    pub table_region_sigma: f64,
    /// Sigmas of the position error's share taken off b_max when re-admitting a flagged tower (>= 0;
    /// 0 default; `navigate::READMIT_SIGMA` = 2 is stricter at a stretch's edge and costs the real-map
    /// replays: docs/decisions.md).
    pub readmit_sigma: f64,
    /// Initial velocity 1-sigma, m/s.
    pub init_velocity_sigma_mps: f64,
    /// Initial clock drift 1-sigma, m/s.
    pub init_drift_sigma_mps: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            q_accel_m2ps3: [Q_ACCEL_M2PS3; 3],
            s_wdt_s: S_WDT_S,
            s_wdtdot_per_s: S_WDTDOT_PER_S,
            sigma_cell2_m2: SIGMA_CELL2_M2,
            r_source: NoiseSource::default(),
            gate_probability: GATE_PROBABILITY,
            epoch_gate_probability: EPOCH_GATE_PROBABILITY,
            table_radius_m: TABLE_RADIUS_M,
            off_table: OffTablePolicy::UseAll,
            table_region_sigma: crate::table::REGION_SIGMA,
            readmit_sigma: 0.0,
            init_velocity_sigma_mps: INIT_VELOCITY_SIGMA_MPS,
            init_drift_sigma_mps: INIT_DRIFT_SIGMA_MPS,
        }
    }
}

/// A validated filter model: every number finite and in range, gate thresholds precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub q_accel: [f64; 3],
    /// Clock block spectral densities in metres: c^2 * S_wdt (m^2/s) and c^2 * S_wdtdot (m^2/s^3).
    pub s_clk_m2ps: f64,
    pub s_drift_m2ps3: f64,
    /// Variance of one differential pseudorange, m^2 (2 sigma_cell^2).
    pub r_diff_m2: f64,
    /// Where a tower measurement's variance comes from ([`Model::tower_variance`]).
    pub r_source: NoiseSource,
    /// Per-measurement gate on a scalar normalised innovation: chi-square 1 dof at gate_probability.
    pub gate_1dof: f64,
    /// Per-measurement gate on a GNSS fix: chi-square 3 dof at gate_probability.
    pub gate_3dof: f64,
    /// Whole-epoch gates: index n = chi-square n dof at epoch_gate_probability (index 0 unused).
    pub epoch_gate: [f64; MAX_MEAS + 1],
    pub table_radius_m: f64,
    pub off_table: OffTablePolicy,
    pub table_region_sigma: f64,
    pub readmit_sigma: f64,
    pub init_velocity_sigma_mps: f64,
    pub init_drift_sigma_mps: f64,
}

fn positive(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::invalid(
            what,
            format!("{v} (must be finite and > 0)"),
        ))
    }
}

fn non_negative(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(Error::invalid(
            what,
            format!("{v} (must be finite and >= 0)"),
        ))
    }
}

fn probability(what: &str, p: f64) -> Result<f64> {
    if p > 0.0 && p < 1.0 {
        Ok(p)
    } else {
        Err(Error::invalid(what, format!("{p} (must be in (0, 1))")))
    }
}

impl FilterConfig {
    /// Checks every field and precomputes the gates.
    pub fn validate(&self) -> Result<Model> {
        let mut q = [0.0; 3];
        for (qi, v) in q.iter_mut().zip(self.q_accel_m2ps3) {
            *qi = positive("q_accel_m2ps3", v)?;
        }
        let p = probability("gate_probability", self.gate_probability)?;
        let pe = probability("epoch_gate_probability", self.epoch_gate_probability)?;
        let mut epoch_gate = [f64::INFINITY; MAX_MEAS + 1];
        for (n, g) in epoch_gate.iter_mut().enumerate().skip(1) {
            *g = chi2_quantile(pe, n as f64);
        }
        Ok(Model {
            q_accel: q,
            s_clk_m2ps: C * C * positive("s_wdt_s", self.s_wdt_s)?,
            s_drift_m2ps3: C * C * positive("s_wdtdot_per_s", self.s_wdtdot_per_s)?,
            r_diff_m2: 2.0 * positive("sigma_cell2_m2", self.sigma_cell2_m2)?,
            r_source: self.r_source,
            gate_1dof: chi2_quantile(p, 1.0),
            gate_3dof: chi2_quantile(p, 3.0),
            epoch_gate,
            table_radius_m: positive("table_radius_m", self.table_radius_m)?,
            off_table: self.off_table,
            table_region_sigma: non_negative("table_region_sigma", self.table_region_sigma)?,
            readmit_sigma: non_negative("readmit_sigma", self.readmit_sigma)?,
            init_velocity_sigma_mps: positive(
                "init_velocity_sigma_mps",
                self.init_velocity_sigma_mps,
            )?,
            init_drift_sigma_mps: positive("init_drift_sigma_mps", self.init_drift_sigma_mps)?,
        })
    }
}

impl Model {
    /// The variance of a differential pseudorange whose receivers reported `receiver_var_m2`
    /// (`sigma_uav^2 + sigma_base^2`; NaN or non-positive: not reported), m^2, per [`NoiseSource`].
    pub fn tower_variance(&self, receiver_var_m2: f64) -> f64 {
        let reported = receiver_var_m2.is_finite() && receiver_var_m2 > 0.0;
        match (self.r_source, reported) {
            (NoiseSource::Fixed, _) | (_, false) => self.r_diff_m2,
            (NoiseSource::Receiver, true) => receiver_var_m2,
            (NoiseSource::Larger, true) => receiver_var_m2.max(self.r_diff_m2),
        }
    }

    /// The paper's F for a step of `t` seconds.
    pub fn transition(&self, t: f64) -> SMatrix<f64, N, N> {
        let mut f = SMatrix::<f64, N, N>::identity();
        for i in 0..3 {
            f[(i, i + 3)] = t;
        }
        f[(CLK, DRIFT)] = t;
        f
    }

    /// The paper's Q for a step of `t` seconds, the clock block multiplied by c^2 (state in metres).
    pub fn process_noise(&self, t: f64) -> Cov {
        let mut q = Cov::zeros();
        self.add_process_noise(&mut q, t);
        q
    }

    /// `p += Q(t)`, touching only Q's non-zero entries.
    pub fn add_process_noise(&self, q: &mut Cov, t: f64) {
        let (t2, t3) = (t * t, t * t * t);
        for i in 0..3 {
            let qi = self.q_accel[i];
            q[(i, i)] += qi * t3 / 3.0;
            q[(i, i + 3)] += qi * t2 / 2.0;
            q[(i + 3, i)] += qi * t2 / 2.0;
            q[(i + 3, i + 3)] += qi * t;
        }
        q[(CLK, CLK)] += self.s_clk_m2ps * t + self.s_drift_m2ps3 * t3 / 3.0;
        q[(CLK, DRIFT)] += self.s_drift_m2ps3 * t2 / 2.0;
        q[(DRIFT, CLK)] += self.s_drift_m2ps3 * t2 / 2.0;
        q[(DRIFT, DRIFT)] += self.s_drift_m2ps3 * t;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn defaults_are_table_i_and_validate() {
        let m = FilterConfig::default().validate().unwrap();
        assert_eq!(m.r_diff_m2, 10.0);
        assert!((m.gate_1dof - 10.828).abs() < 1e-3);
        // c^2 * 4e-16 s = 35.95 m^2/s.
        assert!((m.s_clk_m2ps - 35.95).abs() < 0.01, "{}", m.s_clk_m2ps);
        let q = m.process_noise(0.1);
        assert!((q[(0, 0)] - 20.0 * 1e-3 / 3.0).abs() < 1e-12);
        assert!((q[(3, 0)] - 20.0 * 0.01 / 2.0).abs() < 1e-12);
        assert!(q.cholesky().is_some(), "Q must be positive definite");
    }

    #[test]
    fn config_rejects_nan_and_unknown_fields() {
        let c = FilterConfig {
            sigma_cell2_m2: f64::NAN,
            ..FilterConfig::default()
        };
        assert!(c.validate().is_err());
        let bad: std::result::Result<FilterConfig, _> =
            serde_json::from_str(r#"{"sigma_cell2": 5.0}"#);
        assert!(bad.is_err());
        let ok: FilterConfig = serde_json::from_str(r#"{"off_table": "exclude-all"}"#).unwrap();
        assert_eq!(ok.off_table, OffTablePolicy::ExcludeAll);
    }
}
