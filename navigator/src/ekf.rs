//! The navigation EKF (paper section II.C, SPEC section 4): GNSS fixes and base-differenced pseudoranges,
//! Joseph-form scalar updates, per-measurement and whole-epoch chi-square gates, no allocation per epoch.
//!
//! Gating, in this order, on the innovations about the predicted state:
//! 1. per measurement: a tower's `y^2 / S` against chi-square(1 dof), a GNSS fix's `y^T S^-1 y` (3x3 block)
//!    against chi-square(3 dof), both at `gate_probability` (0.999: 10.83 and 16.27);
//! 2. whole epoch: the joint `y^T S^-1 y` of what passed (S with its off-diagonal terms: the towers share the
//!    position and clock) against chi-square(n dof) at `epoch_gate_probability`. While it fails, the
//!    measurement with the largest normalised residual `w_i = (S^-1 y)_i / sqrt((S^-1)_ii)` (Baarda's
//!    data-snooping statistic) is rejected and the test repeated.
//!
//! What passes is applied as sequential scalar updates, re-linearised after each; this equals the batch
//! update because R is diagonal.

use crate::error::{Error, Result};
use crate::model::{Cov, Model, State, CLK, DRIFT, MAX_MEAS, MAX_TOWERS, N};
use nalgebra::{SMatrix, SVector};

/// Inflation of the clock bias variance at its initialisation from the median residual of the first tower
/// epoch: 100 (10 sigma) makes the prior a hundredth of one measurement's information, so re-using that
/// epoch's measurements in the update counts them only ~1% twice.
const CLOCK_INIT_INFLATION: f64 = 100.0;
/// Smallest range to a tower the model linearises about, m: closer than this the line-of-sight unit vector
/// is meaningless (the UAV cannot be inside the antenna).
const MIN_TOWER_RANGE_M: f64 = 1.0;
/// Fewest towers in an epoch for a common clock step to be told from a position error or a single
/// faulty tower: with one tower a step and a bias look the same; with two, agreement of both is the
/// evidence (a position error moves them differently unless the geometry is degenerate).
const MIN_TOWERS_FOR_CLOCK_STEP: usize = 2;
/// Consecutive GNSS fixes rejected by the gates after which the filter takes itself as lost and restarts
/// from the fix: several towers received NLOS at once (a UAV low among buildings, replay scenario
/// `brussels`) can drag the state tens of metres away while they still pass their gates, and the gates
/// then refuse every fix that would bring it back (that run diverged to 100 m RMSE). GNSS is this
/// navigator's absolute reference; a healthy filter fails the 99.9% gate three fixes running with
/// probability ~1e-9.
pub const GNSS_REJECTIONS_BEFORE_RESET: u32 = 3;

/// A GNSS position fix in the local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    pub t_s: f64,
    pub pos_m: [f64; 3],
    /// Horizontal 1-sigma per axis, m.
    pub sigma_h_m: f64,
    /// Vertical 1-sigma, m.
    pub sigma_v_m: f64,
}

/// One differential pseudorange: UAV minus base, same PCI and SFN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TowerMeas {
    pub pci: u16,
    /// Tower position, ENU m.
    pub tower_m: [f64; 3],
    /// |r_base - r_m|, m (known: the base is surveyed).
    pub base_range_m: f64,
    /// c * dt_base, m (sent by the base; 0 for a GPS-disciplined base).
    pub base_clock_m: f64,
    /// rho_uav - rho_base, m.
    pub drho_m: f64,
    /// `sigma_uav^2 + sigma_base^2` as the two receivers reported it, m^2 (NaN: not reported); the
    /// filter's variance follows it per [`crate::model::NoiseSource`].
    pub receiver_var_m2: f64,
}

/// The differenced pseudorange that tower measurement `m` predicts at state `x` (m): range to the tower
/// minus the base's, plus the UAV's clock minus the base's. The EKF's measurement model, shared by its
/// update and by the table's consistency check (`navigate::consistent_flagged`).
pub fn predicted_drho(x: &State, m: &TowerMeas) -> f64 {
    tower_geometry(x, m).2
}

/// Tower-to-UAV vector at `x`, its length (at least MIN_TOWER_RANGE_M) and [`predicted_drho`].
fn tower_geometry(x: &State, m: &TowerMeas) -> ([f64; 3], f64, f64) {
    let d = [
        x[0] - m.tower_m[0],
        x[1] - m.tower_m[1],
        x[2] - m.tower_m[2],
    ];
    let range = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        .sqrt()
        .max(MIN_TOWER_RANGE_M);
    (d, range, range - m.base_range_m + x[CLK] - m.base_clock_m)
}

/// What the filter did with one epoch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpochReport {
    /// Towers applied.
    pub used: u32,
    /// Bit i set: tower i of the epoch's slice was applied.
    pub used_mask: u32,
    /// Towers rejected by a gate.
    pub rejected: u32,
    /// Bit i set: tower i of the epoch's slice was rejected.
    pub rejected_mask: u32,
    /// The GNSS fix was applied.
    pub gnss_used: bool,
    /// The GNSS fix was rejected by a gate.
    pub gnss_rejected: bool,
    /// Towers beyond MAX_TOWERS, ignored.
    pub overflow: u32,
    /// The joint normalised innovation of what was applied, and its degrees of freedom.
    pub epoch_nis: f64,
    pub epoch_dof: u32,
    /// The whole-epoch check failed at first and removed measurements.
    pub epoch_check_failed: bool,
    /// The filter was initialised (position from the GNSS fix, or clock from the towers) this epoch.
    pub initialised_position: bool,
    /// A clock step common to every tower was seen this epoch (its size, m, from the towers' median
    /// innovation); the clock was re-initialised and the epoch processed again.
    pub clock_step_m: Option<f64>,
    pub initialised_clock: bool,
    /// The GNSS fix was rejected for the [`GNSS_REJECTIONS_BEFORE_RESET`]th time running: position and
    /// velocity were re-initialised from it, the clock is re-initialised from the next towers.
    pub position_reset: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Row {
    Gnss(usize),
    Tower(usize),
}

/// One epoch's measurement rows about the prediction: kind, geometry row h, P h, innovation y and
/// measurement variance r, for the first `n`.
struct Rows<'a> {
    kind: [Row; MAX_MEAS],
    h: &'a [SVector<f64, N>; MAX_MEAS],
    ph: &'a [SVector<f64, N>; MAX_MEAS],
    y: [f64; MAX_MEAS],
    r: [f64; MAX_MEAS],
    n: usize,
}

impl Rows<'_> {
    /// Innovation covariance entry S_ab = h_a^T P h_b, plus r_a on the diagonal.
    fn s(&self, a: usize, b: usize) -> f64 {
        h_dot(&self.h[a], &self.ph[b]) + if a == b { self.r[a] } else { 0.0 }
    }

    /// The report's used/rejected counts and masks from the final `keep`.
    fn tally(&self, keep: &[bool; MAX_MEAS], rep: &mut EpochReport) {
        for (k, row) in self.kind.iter().enumerate().take(self.n) {
            match *row {
                Row::Gnss(_) => {
                    rep.gnss_used = keep[k];
                    rep.gnss_rejected = !keep[k];
                }
                Row::Tower(i) => {
                    if keep[k] {
                        rep.used += 1;
                        rep.used_mask |= 1 << i;
                    } else {
                        rep.rejected += 1;
                        rep.rejected_mask |= 1 << i;
                    }
                }
            }
        }
    }
}

/// The EKF. `predict_to` then `update` each epoch; nothing happens before the first GNSS fix.
#[derive(Debug, Clone)]
pub struct Ekf {
    model: Model,
    x: State,
    p: Cov,
    t_s: f64,
    position_ready: bool,
    clock_ready: bool,
    /// The last prediction and its transition, kept for the RTS smoother.
    x_pred: State,
    p_pred: Cov,
    f_last: SMatrix<f64, N, N>,
    /// Per-epoch work arrays, kept between epochs: zero-filling them each epoch was a fifth of the
    /// filter's instructions (callgrind). Taken out of `self` during `update` (None only then).
    scratch: Option<Box<Scratch>>,
    /// GNSS fixes rejected in a row.
    gnss_rejected_run: u32,
}

/// Work arrays of one `update`: measurement rows, `P h` per row, and the innovation covariance.
#[derive(Debug, Clone)]
struct Scratch {
    h: [SVector<f64, N>; MAX_MEAS],
    ph: [SVector<f64, N>; MAX_MEAS],
    sm: Sq,
}

impl Default for Scratch {
    fn default() -> Self {
        Scratch {
            h: [SVector::zeros(); MAX_MEAS],
            ph: [SVector::zeros(); MAX_MEAS],
            sm: [[0.0; MAX_MEAS]; MAX_MEAS],
        }
    }
}

impl Ekf {
    pub fn new(model: Model) -> Self {
        Ekf {
            model,
            x: State::zeros(),
            p: Cov::identity(),
            t_s: f64::NAN,
            position_ready: false,
            clock_ready: false,
            x_pred: State::zeros(),
            p_pred: Cov::identity(),
            f_last: SMatrix::identity(),
            scratch: Some(Box::default()),
            gnss_rejected_run: 0,
        }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
    pub fn state(&self) -> &State {
        &self.x
    }
    pub fn covariance(&self) -> &Cov {
        &self.p
    }
    pub fn time_s(&self) -> f64 {
        self.t_s
    }
    /// True once a GNSS fix has set the position.
    pub fn is_initialised(&self) -> bool {
        self.position_ready
    }
    /// True once a tower epoch has set the clock.
    pub fn clock_initialised(&self) -> bool {
        self.clock_ready
    }
    pub fn position(&self) -> [f64; 3] {
        [self.x[0], self.x[1], self.x[2]]
    }
    /// The prediction of the last `predict_to`, its covariance and transition (for RTS smoothing).
    pub fn prediction(&self) -> (&State, &Cov, &SMatrix<f64, N, N>) {
        (&self.x_pred, &self.p_pred, &self.f_last)
    }

    /// Propagates the state to `t_s` (no-op before initialisation). Time must not go backwards.
    pub fn predict_to(&mut self, t_s: f64) -> Result<()> {
        if !t_s.is_finite() {
            return Err(Error::invalid("epoch time", format!("{t_s}")));
        }
        if !self.position_ready {
            self.t_s = t_s;
            return Ok(());
        }
        let dt = t_s - self.t_s;
        if dt < 0.0 {
            return Err(Error::invalid(
                "epoch time",
                format!("{t_s} s is before the filter's time {} s", self.t_s),
            ));
        }
        propagate(&mut self.x, &mut self.p, dt);
        self.model.add_process_noise(&mut self.p, dt);
        symmetrise(&mut self.p);
        self.t_s = t_s;
        self.x_pred = self.x;
        self.p_pred = self.p;
        self.f_last = self.model.transition(dt);
        Ok(())
    }

    fn init_from_fix(&mut self, fix: &GnssFix) {
        self.x = State::zeros();
        self.p = Cov::zeros();
        for i in 0..3 {
            self.x[i] = fix.pos_m[i];
            self.p[(i + 3, i + 3)] = self.model.init_velocity_sigma_mps.powi(2);
        }
        self.p[(0, 0)] = fix.sigma_h_m * fix.sigma_h_m;
        self.p[(1, 1)] = fix.sigma_h_m * fix.sigma_h_m;
        self.p[(2, 2)] = fix.sigma_v_m * fix.sigma_v_m;
        // The clock states are unknown until a tower epoch: kept decoupled with unit variance meanwhile.
        self.p[(CLK, CLK)] = 1.0;
        self.p[(DRIFT, DRIFT)] = self.model.init_drift_sigma_mps.powi(2);
        self.t_s = fix.t_s;
        self.position_ready = true;
        self.x_pred = self.x;
        self.p_pred = self.p;
        self.f_last = SMatrix::identity();
    }

    /// Geometry row and predicted value of a tower measurement about the current state.
    fn tower_row(&self, m: &TowerMeas) -> (SVector<f64, N>, f64) {
        let (d, range, pred) = tower_geometry(&self.x, m);
        let mut h = SVector::<f64, N>::zeros();
        for i in 0..3 {
            h[i] = d[i] / range;
        }
        h[CLK] = 1.0;
        (h, pred)
    }

    fn init_clock(&mut self, towers: &[TowerMeas]) {
        let mut res = [0.0f64; MAX_TOWERS];
        let mut var_max = 0.0f64;
        let n = towers.len().min(MAX_TOWERS);
        for (r, m) in res.iter_mut().zip(&towers[..n]) {
            let (h, pred) = self.tower_row(m);
            // Residual with the clock term taken out of the prediction.
            *r = m.drho_m - (pred - self.x[CLK]);
            let mut v = 0.0;
            for i in 0..3 {
                for j in 0..3 {
                    v += h[i] * self.p[(i, j)] * h[j];
                }
            }
            var_max = var_max.max(v + self.model.tower_variance(m.receiver_var_m2));
        }
        let r = &mut res[..n];
        r.sort_unstable_by(f64::total_cmp);
        let median = if n % 2 == 1 {
            r[n / 2]
        } else {
            0.5 * (r[n / 2 - 1] + r[n / 2])
        };
        for i in 0..N {
            self.p[(CLK, i)] = 0.0;
            self.p[(i, CLK)] = 0.0;
        }
        self.x[CLK] = median;
        self.p[(CLK, CLK)] = CLOCK_INIT_INFLATION * var_max;
        self.clock_ready = true;
    }

    /// Applies one epoch of measurements (after `predict_to` the epoch's time). `towers` beyond MAX_TOWERS
    /// are ignored and counted. Before the first GNSS fix only a fix does anything (it initialises).
    pub fn update(&mut self, gnss: Option<&GnssFix>, towers: &[TowerMeas]) -> EpochReport {
        self.update_inner(gnss, towers, true)
    }

    /// `update`; `allow_clock_step`: whether this call may re-initialise the clock on a common step
    /// (the re-run after a step may not, so one epoch is processed at most twice).
    fn update_inner(
        &mut self,
        gnss: Option<&GnssFix>,
        towers: &[TowerMeas],
        allow_clock_step: bool,
    ) -> EpochReport {
        let mut rep = EpochReport {
            overflow: towers.len().saturating_sub(MAX_TOWERS) as u32,
            ..EpochReport::default()
        };
        let towers = &towers[..towers.len().min(MAX_TOWERS)];
        if !self.position_ready {
            if let Some(fix) = gnss {
                self.init_from_fix(fix);
                rep.initialised_position = true;
                rep.gnss_used = true;
            }
            return rep;
        }
        if !self.clock_ready && !towers.is_empty() {
            self.init_clock(towers);
            rep.initialised_clock = true;
        }

        let mut sc = self.scratch.take().unwrap_or_default();
        let Scratch { h, ph, sm } = &mut *sc;
        let (kind, y, r, n) = self.fill_rows(gnss, towers, h, ph);
        let e = Rows {
            kind,
            h,
            ph,
            y,
            r,
            n,
        };
        let mut keep = self.gate_each(&e);
        if allow_clock_step && self.clock_ready {
            if let Some(m) = self.common_clock_step(&e, &keep) {
                self.scratch = Some(sc);
                self.init_clock(towers);
                let mut again = self.update_inner(gnss, towers, false);
                again.overflow = rep.overflow;
                again.clock_step_m = Some(m);
                return again;
            }
        }
        self.snoop(&e, &mut keep, sm, &mut rep);
        self.apply(&e, &keep, gnss, towers);
        e.tally(&keep, &mut rep);
        self.scratch = Some(sc);
        if let Some(fix) = gnss {
            self.count_gnss_rejection(fix, &mut rep);
        }
        rep
    }

    /// The epoch's rows about the prediction: the fix's three axes first, then one per tower; writes
    /// h and P h, returns (kind, innovation, variance, count).
    #[allow(clippy::type_complexity)]
    fn fill_rows(
        &self,
        gnss: Option<&GnssFix>,
        towers: &[TowerMeas],
        h: &mut [SVector<f64, N>; MAX_MEAS],
        ph: &mut [SVector<f64, N>; MAX_MEAS],
    ) -> ([Row; MAX_MEAS], [f64; MAX_MEAS], [f64; MAX_MEAS], usize) {
        let mut rows = [Row::Gnss(0); MAX_MEAS];
        let mut y = [0.0f64; MAX_MEAS];
        let mut r = [0.0f64; MAX_MEAS];
        let mut n = 0usize;
        if let Some(fix) = gnss {
            let sig = [fix.sigma_h_m, fix.sigma_h_m, fix.sigma_v_m];
            for axis in 0..3 {
                rows[n] = Row::Gnss(axis);
                h[n] = SVector::zeros();
                h[n][axis] = 1.0;
                y[n] = fix.pos_m[axis] - self.x[axis];
                r[n] = sig[axis] * sig[axis];
                n += 1;
            }
        }
        for (i, m) in towers.iter().enumerate() {
            let (hi, pred) = self.tower_row(m);
            rows[n] = Row::Tower(i);
            h[n] = hi;
            y[n] = m.drho_m - pred;
            r[n] = self.model.tower_variance(m.receiver_var_m2);
            n += 1;
        }
        for k in 0..n {
            ph[k] = p_times_h(&self.p, &h[k]);
        }
        (rows, y, r, n)
    }

    /// Step 1, per-measurement gates: the fix as one 3-dof test, each tower on its own.
    fn gate_each(&self, e: &Rows) -> [bool; MAX_MEAS] {
        let mut keep = [false; MAX_MEAS];
        let mut k = 0;
        while k < e.n {
            match e.kind[k] {
                Row::Gnss(_) => {
                    let mut s3 = SMatrix::<f64, 3, 3>::zeros();
                    for a in 0..3 {
                        for b in 0..3 {
                            s3[(a, b)] = e.s(k + a, k + b);
                        }
                    }
                    let y3 = nalgebra::Vector3::new(e.y[k], e.y[k + 1], e.y[k + 2]);
                    let ok = s3
                        .cholesky()
                        .map(|c| y3.dot(&c.solve(&y3)) <= self.model.gate_3dof)
                        .unwrap_or(false);
                    keep[k..k + 3].fill(ok);
                    k += 3;
                }
                Row::Tower(_) => {
                    let nis = e.y[k] * e.y[k] / e.s(k, k);
                    keep[k] = nis.is_finite() && nis <= self.model.gate_1dof;
                    k += 1;
                }
            }
        }
        keep
    }

    /// Step 1b, a clock step common to every tower (an untagged sample slip of the UAV receiver, a base
    /// clock jump): every tower fails its gate by the same amount. Returns that step (the towers'
    /// median innovation) when seen so, for the caller to re-initialise the clock and process the
    /// epoch again, so no tower is excluded for what is a receiver fault.
    fn common_clock_step(&self, e: &Rows, keep: &[bool; MAX_MEAS]) -> Option<f64> {
        let tower_idx = || (0..e.n).filter(|&k| matches!(e.kind[k], Row::Tower(_)));
        let count = tower_idx().count();
        if count < MIN_TOWERS_FOR_CLOCK_STEP || tower_idx().any(|k| keep[k]) {
            return None;
        }
        let mut ys: Vec<f64> = tower_idx().map(|k| e.y[k]).collect();
        ys.sort_unstable_by(f64::total_cmp);
        let m = ys[count / 2];
        let common = m.is_finite()
            && tower_idx().all(|k| {
                let d = e.y[k] - m;
                d * d / e.s(k, k) <= self.model.gate_1dof
            })
            && m * m / self.p[(CLK, CLK)] > self.model.gate_1dof;
        common.then_some(m)
    }

    /// Step 2, the whole-epoch check with data snooping: while the kept rows' NIS exceeds its gate,
    /// drop the row with the largest normalised residual (the whole fix if it is a GNSS axis).
    fn snoop(&self, e: &Rows, keep: &mut [bool; MAX_MEAS], sm: &mut Sq, rep: &mut EpochReport) {
        let mut first_pass = true;
        loop {
            let idx = kept_indices(keep, e.n);
            let m = idx.len;
            if m == 0 {
                break;
            }
            for (row, &ia) in sm.iter_mut().zip(&idx.i[..m]) {
                for (v, &ib) in row.iter_mut().zip(&idx.i[..m]) {
                    *v = e.s(ia, ib);
                }
            }
            let mut ym = [0.0f64; MAX_MEAS];
            for (v, &i) in ym.iter_mut().zip(&idx.i[..m]) {
                *v = e.y[i];
            }
            if !cholesky_in_place(sm, m) {
                // S not positive definite: numerically lost; apply nothing this epoch.
                keep.fill(false);
                break;
            }
            let chol = &*sm;
            let alpha = chol_solve(chol, m, &ym);
            let nis: f64 = (0..m).map(|a| ym[a] * alpha[a]).sum();
            if nis <= self.model.epoch_gate[m] {
                rep.epoch_nis = nis;
                rep.epoch_dof = m as u32;
                break;
            }
            if first_pass {
                rep.epoch_check_failed = true;
                first_pass = false;
            }
            // Diagonal of S^-1 from the Cholesky factor: (S^-1)_aa = sum_j (L^-1)_ja^2.
            let linv = chol_inverse_lower(chol, m);
            let mut worst = (0usize, -1.0f64);
            for a in 0..m {
                let d: f64 = (a..m).map(|j| linv[j][a] * linv[j][a]).sum();
                let w = alpha[a].abs() / d.sqrt();
                if w > worst.1 {
                    worst = (a, w);
                }
            }
            let bad = idx.i[worst.0];
            match e.kind[bad] {
                Row::Gnss(_) => {
                    for (kk, row) in e.kind.iter().enumerate().take(e.n) {
                        if matches!(row, Row::Gnss(_)) {
                            keep[kk] = false;
                        }
                    }
                }
                Row::Tower(_) => keep[bad] = false,
            }
        }
    }

    /// Step 3, sequential Joseph-form scalar updates of the kept rows, re-linearised after each.
    fn apply(
        &mut self,
        e: &Rows,
        keep: &[bool; MAX_MEAS],
        gnss: Option<&GnssFix>,
        towers: &[TowerMeas],
    ) {
        for (k, &kept) in keep.iter().enumerate().take(e.n) {
            if !kept {
                continue;
            }
            let (hk, yk) = match e.kind[k] {
                Row::Gnss(axis) => {
                    let fix = gnss.map(|f| f.pos_m[axis]).unwrap_or(self.x[axis]);
                    (e.h[k], fix - self.x[axis])
                }
                Row::Tower(i) => {
                    let (hi, pred) = self.tower_row(&towers[i]);
                    (hi, towers[i].drho_m - pred)
                }
            };
            self.scalar_update(&hk, yk, e.r[k]);
        }
    }

    /// Fixes rejected GNSS_REJECTIONS_BEFORE_RESET times in a row mean the filter, not the fix, is
    /// lost: the position restarts from the fix and the clock from the next towers.
    fn count_gnss_rejection(&mut self, fix: &GnssFix, rep: &mut EpochReport) {
        self.gnss_rejected_run = if rep.gnss_rejected {
            self.gnss_rejected_run + 1
        } else {
            0
        };
        if self.gnss_rejected_run >= GNSS_REJECTIONS_BEFORE_RESET {
            let t = self.t_s;
            self.init_from_fix(fix);
            self.t_s = t;
            self.clock_ready = false;
            self.gnss_rejected_run = 0;
            rep.position_reset = true;
        }
    }

    /// Joseph form `P = (I - K h^T) P (I - K h^T)^T + K r K^T`. Expanded with `u = P h`, `s = h^T u + r`,
    /// it is `P - K u^T - u K^T + s K K^T` for any gain K: evaluated so (O(n^2), one pass, symmetric by
    /// construction) it keeps the Joseph form's first-order insensitivity to errors in K.
    fn scalar_update(&mut self, h: &SVector<f64, N>, y: f64, r: f64) {
        let u = p_times_h(&self.p, h);
        let s = h_dot(h, &u) + r;
        if !(s.is_finite() && s > 0.0) {
            return;
        }
        // One division, not eight (the divider's latency showed in the profile).
        let k = u * (1.0 / s);
        // p_ij - k_i u_j - u_i k_j + s k_i k_j, regrouped per column j as p_ij + k_i a_j - u_i k_j with
        // a_j = s k_j - u_j: the same Joseph terms at a third less arithmetic. The new diagonal is
        // checked first so the update can be done in place (each entry depends only on itself).
        let a = k * s - u;
        let (ks, us) = (k.as_slice(), u.as_slice());
        // Branch-free: every entry is looked at anyway.
        let diag_ok = (0..N).fold(true, |ok, i| {
            let d = self.p[(i, i)] + k[i] * a[i] - u[i] * k[i];
            ok & (d > 0.0) & d.is_finite()
        });
        if !diag_ok {
            return;
        }
        // Column-major storage: entry (i, j) at j * N + i. The upper triangle column by column over
        // contiguous slices (vectorisable), then mirrored, so P stays exactly symmetric.
        let pm = self.p.as_mut_slice();
        for j in 0..N {
            let (aj, kj) = (a[j], k[j]);
            let col = &mut pm[j * N..j * N + j + 1];
            for ((v, &ki), &ui) in col.iter_mut().zip(ks).zip(us) {
                *v += ki * aj - ui * kj;
            }
        }
        for j in 0..N {
            for i in 0..j {
                pm[i * N + j] = pm[j * N + i];
            }
        }
        self.x += k * y;
    }
}

/// The state entries a measurement row can touch: position and clock bias (GNSS rows are unit vectors on
/// the position, tower rows `[u^T, 0, 0, 0, 1, 0]`). Products with rows skip the other, always-zero entries.
const ROW_SUPPORT: [usize; 4] = [0, 1, 2, CLK];

/// `P h` for a measurement row h.
fn p_times_h(p: &Cov, h: &SVector<f64, N>) -> SVector<f64, N> {
    debug_assert!((0..N).all(|i| ROW_SUPPORT.contains(&i) || h[i] == 0.0));
    let mut u = SVector::<f64, N>::zeros();
    for &j in &ROW_SUPPORT {
        let hj = h[j];
        for i in 0..N {
            u[i] += p[(i, j)] * hj;
        }
    }
    u
}

/// `h . v` for a measurement row h.
fn h_dot(h: &SVector<f64, N>, v: &SVector<f64, N>) -> f64 {
    ROW_SUPPORT.iter().map(|&j| h[j] * v[j]).sum()
}

/// `x = F x`, `P = F P F^T` for the paper's F (identity plus T on the position-velocity and clock-drift
/// couplings), without the dense products.
fn propagate(x: &mut State, p: &mut Cov, t: f64) {
    const PAIRS: [(usize, usize); 4] = [(0, 3), (1, 4), (2, 5), (CLK, DRIFT)];
    for (a, b) in PAIRS {
        x[a] += t * x[b];
    }
    // F P: row a += T row b.
    for (a, b) in PAIRS {
        for j in 0..N {
            p[(a, j)] += t * p[(b, j)];
        }
    }
    // (F P) F^T: column a += T column b.
    for (a, b) in PAIRS {
        for i in 0..N {
            p[(i, a)] += t * p[(i, b)];
        }
    }
}

fn symmetrise(p: &mut Cov) {
    for i in 0..N {
        for j in (i + 1)..N {
            let v = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
}

struct Kept {
    i: [usize; MAX_MEAS],
    len: usize,
}

fn kept_indices(keep: &[bool; MAX_MEAS], n: usize) -> Kept {
    let mut out = Kept {
        i: [0; MAX_MEAS],
        len: 0,
    };
    for (k, &kk) in keep.iter().enumerate().take(n) {
        if kk {
            out.i[out.len] = k;
            out.len += 1;
        }
    }
    out
}

type Sq = [[f64; MAX_MEAS]; MAX_MEAS];

/// Lower Cholesky factor of the leading m x m block, in place (the upper triangle is left as it was);
/// false unless positive definite.
fn cholesky_in_place(a: &mut Sq, m: usize) -> bool {
    for i in 0..m {
        for j in 0..=i {
            let dot: f64 = a[i][..j].iter().zip(&a[j][..j]).map(|(x, y)| x * y).sum();
            let sum = a[i][j] - dot;
            if i == j {
                if !(sum > 0.0 && sum.is_finite()) {
                    return false;
                }
                a[i][i] = sum.sqrt();
            } else {
                a[i][j] = sum / a[j][j];
            }
        }
    }
    true
}

fn chol_solve(l: &Sq, m: usize, b: &[f64; MAX_MEAS]) -> [f64; MAX_MEAS] {
    let mut z = [0.0; MAX_MEAS];
    for i in 0..m {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * z[k];
        }
        z[i] = s / l[i][i];
    }
    let mut x = [0.0; MAX_MEAS];
    for i in (0..m).rev() {
        let mut s = z[i];
        for k in (i + 1)..m {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    x
}

/// L^-1 of a lower Cholesky factor (lower triangular).
fn chol_inverse_lower(l: &Sq, m: usize) -> Sq {
    let mut inv = [[0.0; MAX_MEAS]; MAX_MEAS];
    for j in 0..m {
        inv[j][j] = 1.0 / l[j][j];
        for i in (j + 1)..m {
            let mut s = 0.0;
            for k in j..i {
                s -= l[i][k] * inv[k][j];
            }
            inv[i][j] = s / l[i][i];
        }
    }
    inv
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use crate::model::FilterConfig;

    fn fix(t: f64, p: [f64; 3]) -> GnssFix {
        GnssFix {
            t_s: t,
            pos_m: p,
            sigma_h_m: 3.0,
            sigma_v_m: 5.0,
        }
    }

    #[test]
    fn initialises_from_first_fix_only() {
        let mut ekf = Ekf::new(FilterConfig::default().validate().unwrap());
        let rep = ekf.update(None, &[]);
        assert!(!ekf.is_initialised() && !rep.initialised_position);
        ekf.predict_to(10.0).unwrap();
        let rep = ekf.update(Some(&fix(10.0, [1.0, 2.0, 3.0])), &[]);
        assert!(rep.initialised_position && ekf.is_initialised());
        assert_eq!(ekf.position(), [1.0, 2.0, 3.0]);
        assert!((ekf.covariance()[(0, 0)] - 9.0).abs() < 1e-12);
        assert!(ekf.predict_to(9.0).is_err(), "time must not go backwards");
    }

    #[test]
    fn gnss_outlier_is_gated() {
        let mut ekf = Ekf::new(FilterConfig::default().validate().unwrap());
        ekf.update(Some(&fix(0.0, [0.0; 3])), &[]);
        ekf.predict_to(0.1).unwrap();
        let rep = ekf.update(Some(&fix(0.1, [500.0, 0.0, 0.0])), &[]);
        assert!(rep.gnss_rejected && !rep.gnss_used);
        assert!(ekf.position()[0].abs() < 1.0);
    }

    #[test]
    fn a_filter_dragged_off_by_biased_towers_restarts_from_gnss_after_three_rejected_fixes() {
        // Regression (replay scenario `brussels`): four NLOS towers, all +60 m, pull the estimate away
        // during a GNSS outage; afterwards every fix failed its gate and the filter never came back.
        let mut ekf = Ekf::new(FilterConfig::default().validate().unwrap());
        let towers_at = |p: [f64; 3], bias: f64| -> Vec<TowerMeas> {
            [
                [500.0, 0.0, 30.0],
                [0.0, 500.0, 30.0],
                [-500.0, 0.0, 30.0],
                [0.0, -500.0, 30.0],
            ]
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let d = |a: [f64; 3]| {
                    ((a[0] - t[0]).powi(2) + (a[1] - t[1]).powi(2) + (a[2] - t[2]).powi(2)).sqrt()
                };
                TowerMeas {
                    pci: i as u16,
                    tower_m: *t,
                    base_range_m: d([0.0, 0.0, 0.0]),
                    base_clock_m: 0.0,
                    drho_m: d(p) - d([0.0, 0.0, 0.0]) + bias * if i < 2 { 1.0 } else { -1.0 },
                    receiver_var_m2: f64::NAN,
                }
            })
            .collect()
        };
        let truth = [0.0, 0.0, 10.0];
        ekf.update(Some(&fix(0.0, truth)), &[]);
        let mut t = 0.0;
        let mut resets = 0;
        let mut rejected_fixes = 0;
        // 10 s with clean towers and fixes, 20 s of biased towers without GNSS, then GNSS is back.
        for k in 1..=600 {
            t = k as f64 * 0.1;
            ekf.predict_to(t).unwrap();
            let bias = if k > 100 {
                60.0 * ((k - 100) as f64 / 100.0).min(1.0)
            } else {
                0.0
            };
            let gnss = (k % 10 == 0 && !(101..=300).contains(&k)).then(|| fix(t, truth));
            let rep = ekf.update(gnss.as_ref(), &towers_at(truth, bias));
            resets += usize::from(rep.position_reset);
            rejected_fixes += usize::from(rep.gnss_rejected);
            if k == 300 {
                // The towers did drag the state off (the premise of the test).
                let p = ekf.position();
                assert!(p[0].hypot(p[1]) > 20.0, "not dragged: {p:?}");
            }
        }
        let p = ekf.position();
        assert!(resets >= 1, "no reset; {rejected_fixes} fixes rejected");
        assert!(p[0].hypot(p[1]) < 15.0, "still lost at t = {t}: {p:?}");
    }

    #[test]
    fn structured_prediction_equals_dense_f_p_ft() {
        let model = FilterConfig::default().validate().unwrap();
        let mut p = Cov::from_fn(|i, j| {
            if i == j {
                4.0 + i as f64
            } else {
                0.3 / (1.0 + (i + j) as f64)
            }
        });
        let mut x = State::from_fn(|i, _| i as f64 - 2.5);
        let f = model.transition(0.37);
        let (xd, pd) = (f * x, f * p * f.transpose());
        propagate(&mut x, &mut p, 0.37);
        assert!((x - xd).norm() < 1e-12 && (p - pd).norm() < 1e-12);
    }

    #[test]
    fn joseph_update_matches_the_textbook_form() {
        let model = FilterConfig::default().validate().unwrap();
        let mut ekf = Ekf::new(model);
        ekf.p = Cov::from_fn(|i, j| {
            if i == j {
                9.0 + i as f64
            } else {
                0.5 / (1.0 + (i + j) as f64)
            }
        });
        let p0 = ekf.p;
        let h = SVector::<f64, N>::from_fn(|i, _| [0.6, 0.8, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0][i]);
        ekf.scalar_update(&h, 1.5, 10.0);
        let k = p0 * h / (h.dot(&(p0 * h)) + 10.0);
        let ikh = Cov::identity() - k * h.transpose();
        let want = ikh * p0 * ikh.transpose() + k * k.transpose() * 10.0;
        assert!((ekf.p - want).norm() < 1e-10);
        assert!((ekf.x - k * 1.5).norm() < 1e-12);
    }

    #[test]
    fn cholesky_solves() {
        let mut a = [[0.0; MAX_MEAS]; MAX_MEAS];
        a[0][0] = 4.0;
        a[0][1] = 2.0;
        a[1][0] = 2.0;
        a[1][1] = 3.0;
        assert!(cholesky_in_place(&mut a, 2));
        let l = a;
        let mut b = [0.0; MAX_MEAS];
        b[0] = 2.0;
        b[1] = 1.0;
        let x = chol_solve(&l, 2, &b);
        assert!((4.0 * x[0] + 2.0 * x[1] - 2.0).abs() < 1e-12);
        assert!((2.0 * x[0] + 3.0 * x[1] - 1.0).abs() < 1e-12);
        let li = chol_inverse_lower(&l, 2);
        // (S^-1)_00 = 3/8.
        let d0 = li[0][0] * li[0][0] + li[1][0] * li[1][0];
        assert!((d0 - 0.375).abs() < 1e-12);
    }
}
