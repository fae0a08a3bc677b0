//! The navigation run: pairs UAV and base pseudoranges, groups them with GNSS fixes into epochs, drops the
//! towers the table flags (unless consistent with the others within its b_max), runs the EKF in time order.
//!
//! The table's verdict has two tiers under the region rule (`table_region_sigma` = k > 0, the default):
//! a tower flagged where the estimate most likely is comes back only on evidence that it agrees with the
//! unflagged towers (averaged over its run of flagged epochs, [`crate::evidence`]); a tower flagged only
//! elsewhere in the k-sigma region stays unless the evidence shows it disagrees. Off the table (no row within `table_radius_m`) the configured [`OffTablePolicy`] applies. Towers in the
//! pseudoranges but not in the tower list are skipped and listed once each in [`Counters::unknown_towers`].

use crate::ekf::{predicted_drho, Ekf, GnssFix, TowerMeas};
use crate::error::Result;
use crate::evidence::Evidence;
use crate::model::{Cov, Model, OffTablePolicy, State, MAX_TOWERS, N};
use crate::pairing::{pair, PairStats, Paired};
use crate::table::{Region, RowTable, REGION_SIGMA};
use crate::track::TrackRow;
use nalgebra::SMatrix;

/// Measurements closer in time than this form one epoch, s: half an LTE frame, so one frame's rows of all
/// cells (their frame starts differ by the towers' clock offsets and ranges, microseconds) fall together
/// and consecutive 10 ms frames never do.
pub const EPOCH_GROUP_S: f64 = 0.005;

/// Fewest unflagged towers that make the reference of the table's consistency check
/// ([`consistent_flagged`]). Two, when they agree with each other to within b_max (one alone cannot show
/// that it is clean itself); three or more give their median, which one biased tower the table missed
/// cannot move. Found on the Delft replay: the table flagged up to four of six towers at once, none of
/// them biased beyond 2.2 m (b_max 4 m), and dropping them cost 9.6% of the 2-D RMSE (docs/replay.md).
pub const MIN_REFERENCE_TOWERS: usize = 2;

/// Off the table (no row within `table_radius_m`), the rows within this many sigma of the estimate
/// ([`RowTable::lookup_region`]) speak for the place before the off-table policy does: 3, as the region
/// rule's [`REGION_SIGMA`].
pub const OFF_TABLE_SIGMA: f64 = REGION_SIGMA;

/// A tower whose position the navigator knows: PCI and ENU position, the reference of its pseudoranges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TowerPosition {
    pub pci: u16,
    pub pos_m: [f64; 3],
}

/// Everything a run needs.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    pub gnss: &'a [GnssFix],
    pub uav: &'a [TrackRow],
    pub base: &'a [TrackRow],
    pub towers: &'a [TowerPosition],
    pub base_m: [f64; 3],
    pub base_clock_m: f64,
    pub table: Option<&'a RowTable>,
}

/// The filter's output at one epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct NavEpoch {
    pub t_s: f64,
    pub x: State,
    pub p: Cov,
    /// Towers applied, dropped by the table, rejected by a gate.
    pub used: u32,
    pub excluded: u32,
    pub rejected: u32,
    pub gnss_used: bool,
    pub gnss_rejected: bool,
    pub off_table: bool,
    /// The filter (re)initialised a part of its state here: RTS smoothing does not cross this epoch.
    pub reset: bool,
}

impl NavEpoch {
    /// 1-sigma of x, y, z, m.
    pub fn sigma_m(&self) -> [f64; 3] {
        [
            self.p[(0, 0)].sqrt(),
            self.p[(1, 1)].sqrt(),
            self.p[(2, 2)].sqrt(),
        ]
    }
}

/// One rejected measurement (a tower, or the GNSS fix when `pci` is None).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Rejection {
    pub t_s: f64,
    pub pci: Option<u16>,
}

/// What the run did, for the summary.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Counters {
    pub pairing: PairStats,
    pub unknown_towers: Vec<u16>,
    pub unknown_tower_rows: usize,
    pub epochs: usize,
    pub epochs_before_init: usize,
    pub tower_used: usize,
    pub tower_excluded: usize,
    /// Towers the table flagged that were used all the same: they agreed with the unflagged towers to
    /// within the table's b_max ([`consistent_flagged`]).
    pub tower_reinstated: usize,
    /// Of `tower_excluded`, the towers flagged only elsewhere in the position's k-sigma region (the
    /// region rule, `table_region_sigma`) whose evidence showed them disagreeing.
    pub tower_excluded_edge: usize,
    pub tower_rejected: usize,
    pub tower_overflow: usize,
    pub gnss_used: usize,
    pub gnss_rejected: usize,
    pub epoch_check_failures: usize,
    /// Epochs where a clock step common to every tower was seen and the clock re-initialised.
    pub clock_steps: usize,
    /// GNSS fixes rejected [`crate::ekf::GNSS_REJECTIONS_BEFORE_RESET`] times running: the filter
    /// restarted from the fix.
    pub position_resets: usize,
    /// Epochs farther than `table_radius_m` from every row.
    pub off_table_epochs: usize,
    /// Towers dropped off the table (by the flags of rows within the position's k-sigma region, or by
    /// `exclude-all` where no row is that near).
    pub off_table_excluded: usize,
    /// Epochs with towers applied and no GNSS fix (coasting through an outage on cellular alone).
    pub cellular_only_epochs: usize,
}

/// The prediction before an epoch's update, for the RTS smoother.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub x: State,
    pub p: Cov,
    pub f: SMatrix<f64, N, N>,
}

/// A run's result.
#[derive(Debug, Clone, Default)]
pub struct NavRun {
    pub epochs: Vec<NavEpoch>,
    /// One per epoch when smoothing was asked for, else empty.
    pub predictions: Vec<Prediction>,
    pub rejections: Vec<Rejection>,
    pub counters: Counters,
}

enum Item {
    Fix(usize),
    Meas(usize),
}

/// Runs the filter over the inputs. Errors only on time going backwards inside the filter (the readers
/// reject unsorted files first).
pub fn navigate(inputs: &Inputs<'_>, model: &Model, keep_predictions: bool) -> Result<NavRun> {
    let (mut paired, pstats) = pair(inputs.uav, inputs.base);
    let mut run = NavRun {
        counters: Counters {
            pairing: pstats,
            ..Counters::default()
        },
        ..NavRun::default()
    };
    let c = &mut run.counters;
    // Resolve towers once; unknown PCIs are dropped and listed once.
    let mut known: Vec<(Paired, TowerPosition)> = Vec::with_capacity(paired.len());
    paired.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    for p in &paired {
        match inputs.towers.iter().find(|t| t.pci == p.pci) {
            Some(t) => known.push((*p, *t)),
            None => {
                c.unknown_tower_rows += 1;
                if !c.unknown_towers.contains(&p.pci) {
                    c.unknown_towers.push(p.pci);
                }
            }
        }
    }
    // Merge fixes and measurements in time order, then group.
    let mut items: Vec<(f64, Item)> = inputs
        .gnss
        .iter()
        .enumerate()
        .map(|(i, g)| (g.t_s, Item::Fix(i)))
        .chain(
            known
                .iter()
                .enumerate()
                .map(|(i, (p, _))| (p.t_s, Item::Meas(i))),
        )
        .collect();
    items.sort_by(|a, b| a.0.total_cmp(&b.0));

    let mut ekf = Ekf::new(model.clone());
    let mut evidence = Evidence::default();
    let mut towers: Vec<TowerMeas> = Vec::with_capacity(MAX_TOWERS * 2);
    let mut k = 0;
    while k < items.len() {
        let t0 = items[k].0;
        let mut fix: Option<&GnssFix> = None;
        towers.clear();
        while k < items.len() && items[k].0 - t0 < EPOCH_GROUP_S {
            match items[k].1 {
                Item::Fix(i) if fix.is_none() => fix = Some(&inputs.gnss[i]),
                // A second fix inside one epoch starts the next epoch.
                Item::Fix(_) => break,
                Item::Meas(i) => {
                    let (p, t) = &known[i];
                    // The same PCI again: the next frame, which starts the next epoch.
                    if towers.iter().any(|m| m.pci == p.pci) {
                        break;
                    }
                    let base_range = dist(inputs.base_m, t.pos_m);
                    towers.push(TowerMeas {
                        pci: p.pci,
                        tower_m: t.pos_m,
                        base_range_m: base_range,
                        base_clock_m: inputs.base_clock_m,
                        drho_m: p.drho_m,
                        receiver_var_m2: p.receiver_var_m2,
                    });
                }
            }
            k += 1;
        }
        let rejections = &mut run.rejections;
        let Some(epoch) = filter_epoch(
            &mut ekf,
            model,
            inputs.table,
            c,
            &mut evidence,
            t0,
            fix,
            &mut towers,
            |r| rejections.push(r),
        )?
        else {
            continue;
        };
        if keep_predictions {
            let (x, p, f) = ekf.prediction();
            run.predictions.push(Prediction {
                x: *x,
                p: *p,
                f: *f,
            });
        }
        run.epochs.push(epoch);
    }
    Ok(run)
}

/// The flagged towers (`flagged`) of an epoch whose innovations about the prediction `x` agree with the
/// unflagged towers' to within `b_max_m`: the table says such a tower *may* carry a bias beyond b_max
/// here; its measurement says that, now, it does not (by more than b_max) against a consistent reference.
/// The difference of two towers' innovations is free of the receiver clock (common to every tower), so
/// the clock's uncertainty, metres per epoch under the paper's Table I, does not enter; what is left is
/// the bias difference, the geometry's share of the position error and the noise. The reference is the
/// unflagged towers' median ([`MIN_REFERENCE_TOWERS`]); without one, nothing is re-admitted.
///
/// The difference also carries the position error's share, `(u_ref - u_m) . dr` with `u` the unit
/// vectors to the towers, which persists from epoch to epoch (noise does not): the evidence supports
/// "within b_max" only where the difference stays inside b_max by [`READMIT_SIGMA`] times that share's
/// sigma under the position covariance `p` (a tight position: nearly the whole b_max; several metres of
/// uncertainty at a stretch's edge: nothing).
///
/// This is one epoch's test: the rule with `table_region_sigma` = 0, and under the region rule the
/// test of a tower's first flagged epochs, before its average speaks ([`crate::evidence`]).
pub fn consistent_flagged(
    x: &State,
    p: &Cov,
    towers: &[TowerMeas],
    flagged: &[u16],
    b_max_m: f64,
    readmit_sigma: f64,
) -> Vec<u16> {
    let Some(r) = Reference::of(x, towers, |pci| flagged.contains(&pci), b_max_m) else {
        return Vec::new();
    };
    towers
        .iter()
        .filter(|m| flagged.contains(&m.pci))
        .filter(|m| {
            let margin = readmit_sigma * r.share_sigma_m(x, p, m);
            r.difference_m(x, m).abs() <= b_max_m - margin
        })
        .map(|m| m.pci)
        .collect()
}

/// The reference of the consistency check: the median innovation of the reference towers and the
/// matching unit vector (the mean of the two middle ones' for an even count).
#[derive(Debug, Clone, Copy)]
struct Reference {
    innovation_m: f64,
    u: [f64; 3],
}

impl Reference {
    /// The reference from the towers `excluded` does not name: None with fewer than
    /// [`MIN_REFERENCE_TOWERS`], with two that disagree by more than `b_max_m`, or without a b_max.
    fn of(
        x: &State,
        towers: &[TowerMeas],
        excluded: impl Fn(u16) -> bool,
        b_max_m: f64,
    ) -> Option<Reference> {
        let mut refs: Vec<(f64, [f64; 3])> = towers
            .iter()
            .filter(|m| !excluded(m.pci))
            .map(|m| (innovation(x, m), unit_to(x, m)))
            .filter(|(y, _)| y.is_finite())
            .collect();
        if refs.len() < MIN_REFERENCE_TOWERS || !b_max_m.is_finite() {
            return None;
        }
        refs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let n = refs.len();
        // Two references must vouch for each other; three or more outvote one biased reference.
        if n == 2 && (refs[1].0 - refs[0].0).abs() > b_max_m {
            return None;
        }
        let (innovation_m, u) = if n % 2 == 1 {
            refs[n / 2]
        } else {
            let (a, b) = (refs[n / 2 - 1], refs[n / 2]);
            (
                0.5 * (a.0 + b.0),
                [0, 1, 2].map(|i| 0.5 * (a.1[i] + b.1[i])),
            )
        };
        Some(Reference { innovation_m, u })
    }

    /// Tower `m`'s innovation less the reference's, m: its bias against the reference's, plus the
    /// geometry's share of the position error and the noise.
    fn difference_m(&self, x: &State, m: &TowerMeas) -> f64 {
        innovation(x, m) - self.innovation_m
    }

    /// The 1-sigma of the position error's share in [`Reference::difference_m`] under the position
    /// covariance `p`, m: `sqrt(g^T P g)` with `g = u_ref - u_m`.
    fn share_sigma_m(&self, x: &State, p: &Cov, m: &TowerMeas) -> f64 {
        let u = unit_to(x, m);
        let g = [0, 1, 2].map(|i| self.u[i] - u[i]);
        let var: f64 = (0..3)
            .map(|a| (0..3).map(|b| g[a] * p[(a, b)] * g[b]).sum::<f64>())
            .sum();
        var.max(0.0).sqrt()
    }
}

fn innovation(x: &State, m: &TowerMeas) -> f64 {
    m.drho_m - predicted_drho(x, m)
}

/// What the evidence says of tower `m`, which the table flags at the likely position or elsewhere in
/// its region: its innovation difference against the towers not flagged at the likely position
/// (`likely`), itself left out, now and on average over its run of flagged epochs, this epoch's
/// difference first recorded in `evidence`. None when those towers make no reference
/// ([`Reference::of`]).
#[allow(clippy::too_many_arguments)]
fn agreement(
    x: &State,
    p: &Cov,
    model: &Model,
    towers: &[TowerMeas],
    m: &TowerMeas,
    likely: &[u16],
    b_max_m: f64,
    evidence: &mut Evidence,
    t_s: f64,
) -> Option<Agreement> {
    let excluded = |pci: u16| pci == m.pci || likely.contains(&pci);
    let r = Reference::of(x, towers, excluded, b_max_m)?;
    let now_m = r.difference_m(x, m);
    evidence.observe(m.pci, t_s, now_m);
    Some(Agreement {
        now_m,
        history: evidence.mean_m(m.pci, t_s),
        // The difference's noise: the tower's and (about) the reference's, one R each.
        noise_m: (2.0 * model.tower_variance(m.receiver_var_m2)).sqrt(),
        share_m: model.readmit_sigma * r.share_sigma_m(x, p, m),
    })
}

/// One flagged tower's evidence ([`agreement`]), m.
#[derive(Debug, Clone, Copy)]
struct Agreement {
    now_m: f64,
    /// The average over the tower's current run of flagged epochs and its standard error, once it
    /// has [`crate::evidence::MIN_EVIDENCE_WEIGHT`].
    history: Option<(f64, f64)>,
    noise_m: f64,
    /// `readmit_sigma` times the position error's share in the difference.
    share_m: f64,
}

impl Agreement {
    /// Within b_max + [`EDGE_NOISE_SIGMA`] sigmas of one epoch's noise now: a step such as a +25 m
    /// NLOS bias is seen at once.
    fn plausible_now(&self, b_max_m: f64) -> bool {
        self.now_m.abs() <= b_max_m + EDGE_NOISE_SIGMA * self.noise_m
    }

    /// A tower flagged where the estimate most likely is comes back only on evidence that it agrees:
    /// plausible now and its average within b_max by [`EVIDENCE_SIGMA`] standard errors and the
    /// position's share (a persistent bias of a few metres is seen through the noise, which one
    /// epoch's test lets through one time in four at 2 b_max). Before the average speaks, one epoch's
    /// difference within b_max less the share ([`consistent_flagged`]'s test).
    fn readmits(&self, b_max_m: f64) -> bool {
        match self.history {
            Some((mean, se)) => {
                self.plausible_now(b_max_m)
                    && mean.abs() <= b_max_m - self.share_m - EVIDENCE_SIGMA * se
            }
            None => self.now_m.abs() <= b_max_m - self.share_m,
        }
    }

    /// A tower flagged only elsewhere in the region (the likely verdict: clean) stays unless the
    /// evidence shows it disagrees: implausible now, or its average beyond b_max by more than
    /// [`EVIDENCE_SIGMA`] standard errors and the position's share (at a flagged stretch's end the
    /// tower's average still holds the stretch's bias).
    fn keeps(&self, b_max_m: f64) -> bool {
        self.plausible_now(b_max_m)
            && self
                .history
                .is_none_or(|(mean, se)| mean.abs() <= b_max_m + self.share_m + EVIDENCE_SIGMA * se)
    }
}

/// Standard errors of the averaged difference taken off b_max ([`agreement`]): 2, so the noise left
/// in a second's average (about 1 m under the paper's R at 10 Hz) cannot make a bias beyond b_max look
/// within it more than 2.5% of the time.
pub const EVIDENCE_SIGMA: f64 = 2.0;

/// Sigmas of an epoch's noise beyond b_max that an edge tower's innovation difference may reach while
/// its average agrees ([`agreement`]): 3, so a clean tower fails 0.3% of epochs on noise alone,
/// while a bias of b_max + 3 sigma (17 m under the paper's R) is refused in its first epoch.
pub const EDGE_NOISE_SIGMA: f64 = 3.0;

/// Sigmas of the position error's share in a flagged tower's innovation difference that
/// [`consistent_flagged`] takes off b_max: 2, so that a position error the covariance allows (95% of
/// the time) cannot make a tower biased beyond b_max look within it.
pub const READMIT_SIGMA: f64 = 2.0;

/// The unit vector from the estimated position to tower `m` (zero when on top of it).
fn unit_to(x: &State, m: &TowerMeas) -> [f64; 3] {
    let d = [0, 1, 2].map(|i| m.tower_m[i] - x[i]);
    let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if r > 0.0 {
        d.map(|v| v / r)
    } else {
        [0.0; 3]
    }
}

/// One epoch of the filter, shared by the batch run and the online navigator so both give the same
/// numbers: predicts to `t0`, drops the towers the table flags at the predicted position given its
/// covariance ([`RowTable::lookup_uncertain`]) unless the table knows its b_max and they agree with the
/// unflagged towers to within it ([`consistent_flagged`], or under the region rule the averaged
/// evidence kept in `evidence`), and the towers flagged only elsewhere in the region whose evidence
/// shows them disagreeing (or all of them off the table under `ExcludeAll`), updates, counts into `c`
/// and hands each rejected measurement to `reject`. None while the filter is not initialised (before
/// the first GNSS fix).
#[allow(clippy::too_many_arguments)]
pub(crate) fn filter_epoch(
    ekf: &mut Ekf,
    model: &Model,
    table: Option<&RowTable>,
    c: &mut Counters,
    evidence: &mut Evidence,
    t0: f64,
    fix: Option<&GnssFix>,
    towers: &mut Vec<TowerMeas>,
    mut reject: impl FnMut(Rejection),
) -> Result<Option<NavEpoch>> {
    c.epochs += 1;
    ekf.predict_to(t0)?;
    let was_init = ekf.is_initialised();
    // The table's exclusion at the predicted position.
    let mut excluded = 0u32;
    let mut reinstated = 0usize;
    let mut edge_excluded = 0usize;
    let mut off_table = false;
    if let (true, Some(table)) = (was_init, table) {
        let pos = ekf.position();
        let p = ekf.covariance();
        let cov = [
            [p[(0, 0)], p[(0, 1)], p[(0, 2)]],
            [p[(1, 0)], p[(1, 1)], p[(1, 2)]],
            [p[(2, 0)], p[(2, 1)], p[(2, 2)]],
        ];
        // The towers flagged where the estimate most likely is, and (region rule) those flagged only
        // elsewhere in its k-sigma region: the edge of a flagged stretch the estimate may be on the wrong
        // side of.
        let (region, edge) = match table.lookup_uncertain(pos, &cov, model.table_radius_m) {
            Some(flagged) => {
                let edge = if model.table_region_sigma > 0.0 {
                    table
                        .lookup_region(pos, &cov, model.table_radius_m, model.table_region_sigma)
                        .flagged
                        .into_iter()
                        .filter(|pci| !flagged.contains(pci))
                        .collect()
                } else {
                    Vec::new()
                };
                let region = Region {
                    on_table: true,
                    any_row: true,
                    flagged,
                };
                (region, edge)
            }
            // Off the table: the rows within a few sigma still speak.
            None => {
                let k = model.table_region_sigma.max(OFF_TABLE_SIGMA);
                let region = table.lookup_region(pos, &cov, model.table_radius_m, k);
                (region, Vec::new())
            }
        };
        off_table = !region.on_table;
        if region.any_row {
            let flagged = region.flagged;
            let keep = match table.bias_bound_m() {
                // The region rule: the evidence, now and over the last second, decides for every
                // tower the region flags; where it cannot speak (no reference), the likely verdict.
                Some(b) if model.table_region_sigma > 0.0 => {
                    let suspect = |pci: u16| flagged.contains(&pci) || edge.contains(&pci);
                    // What a tower showed while the table did not flag it must not vouch for it
                    // when it is flagged again (at a flagged stretch's start the bias begins with
                    // the flag).
                    for m in towers.iter().filter(|m| !suspect(m.pci)) {
                        evidence.forget(m.pci);
                    }
                    towers
                        .iter()
                        .filter(|m| suspect(m.pci))
                        .filter(|m| {
                            let edge_only = edge.contains(&m.pci);
                            match agreement(
                                ekf.state(),
                                ekf.covariance(),
                                model,
                                towers,
                                m,
                                &flagged,
                                b,
                                evidence,
                                t0,
                            ) {
                                Some(a) if edge_only => a.keeps(b),
                                Some(a) => a.readmits(b),
                                None => edge_only,
                            }
                        })
                        .map(|m| m.pci)
                        .collect()
                }
                Some(b) if !flagged.is_empty() => consistent_flagged(
                    ekf.state(),
                    ekf.covariance(),
                    towers,
                    &flagged,
                    b,
                    model.readmit_sigma,
                ),
                _ => Vec::new(),
            };
            reinstated = keep.iter().filter(|pci| flagged.contains(pci)).count();
            let before = towers.len();
            let dropped = |m: &TowerMeas| {
                (flagged.contains(&m.pci) || edge.contains(&m.pci)) && !keep.contains(&m.pci)
            };
            edge_excluded = towers
                .iter()
                .filter(|m| dropped(m) && edge.contains(&m.pci))
                .count();
            towers.retain(|m| !dropped(m));
            excluded = (before - towers.len()) as u32;
        } else if model.off_table == OffTablePolicy::ExcludeAll {
            excluded = towers.len() as u32;
            towers.clear();
        }
    }
    let rep = ekf.update(fix, towers);
    if !ekf.is_initialised() {
        c.epochs_before_init += 1;
        return Ok(None);
    }
    if rep.initialised_position {
        // The epoch that initialised: its towers are not applied (the clock comes with the next one).
        excluded = 0;
        reinstated = 0;
        edge_excluded = 0;
    }
    if off_table {
        c.off_table_epochs += 1;
        c.off_table_excluded += excluded as usize;
    }
    c.tower_used += rep.used as usize;
    c.tower_excluded += excluded as usize;
    c.tower_reinstated += reinstated;
    c.tower_excluded_edge += edge_excluded;
    c.tower_rejected += rep.rejected as usize;
    c.tower_overflow += rep.overflow as usize;
    c.gnss_used += usize::from(rep.gnss_used);
    c.gnss_rejected += usize::from(rep.gnss_rejected);
    c.epoch_check_failures += usize::from(rep.epoch_check_failed);
    c.clock_steps += usize::from(rep.clock_step_m.is_some());
    c.position_resets += usize::from(rep.position_reset);
    if fix.is_none() && rep.used > 0 {
        c.cellular_only_epochs += 1;
    }
    if rep.gnss_rejected {
        reject(Rejection { t_s: t0, pci: None });
    }
    for (i, m) in towers.iter().enumerate() {
        if rep.rejected_mask & (1 << i) != 0 {
            reject(Rejection {
                t_s: t0,
                pci: Some(m.pci),
            });
        }
    }
    Ok(Some(NavEpoch {
        t_s: t0,
        x: *ekf.state(),
        p: *ekf.covariance(),
        used: rep.used,
        excluded,
        rejected: rep.rejected,
        gnss_used: rep.gnss_used,
        gnss_rejected: rep.gnss_rejected,
        off_table,
        reset: rep.initialised_position
            || rep.initialised_clock
            || rep.clock_step_m.is_some()
            || rep.position_reset,
    }))
}

pub(crate) fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use crate::model::CLK;

    /// Six towers around a UAV at `uav` whose state is exact but for a clock error `clk_err_m`, each
    /// measurement carrying `bias[i]` on top of the truth.
    fn epoch(bias: [f64; 6], clk_err_m: f64) -> (State, Vec<TowerMeas>) {
        let uav = [10.0, -5.0, 7.0];
        let base = [-140.0, -100.0, 12.0];
        let pos = [
            [-150.0, -110.0, 30.0],
            [150.0, -110.0, 28.0],
            [150.0, 110.0, 32.0],
            [-150.0, 110.0, 26.0],
            [0.0, -130.0, 35.0],
            [0.0, 130.0, 30.0],
        ];
        let clock = 1234.5;
        let mut x = State::zeros();
        x[0] = uav[0];
        x[1] = uav[1];
        x[2] = uav[2];
        x[CLK] = clock + clk_err_m;
        let towers = pos
            .iter()
            .zip(bias)
            .enumerate()
            .map(|(i, (p, b))| TowerMeas {
                pci: 10 + i as u16,
                tower_m: *p,
                base_range_m: dist(base, *p),
                base_clock_m: 0.0,
                drho_m: dist(uav, *p) - dist(base, *p) + clock + b,
                receiver_var_m2: f64::NAN,
            })
            .collect();
        (x, towers)
    }

    #[test]
    fn a_flagged_tower_that_agrees_with_the_others_is_readmitted_a_biased_one_is_not() {
        // What broke (Delft replay): flags at low rows, where the filter's altitude wandered, dropped
        // towers whose true bias was < 0.6 m. A 9 m clock error is common to all and must not matter.
        let (x, towers) = epoch([0.2, -0.1, 0.0, 0.5, 1.5, 12.0], 9.0);
        let keep = consistent_flagged(
            &x,
            &Cov::zeros(),
            &towers,
            &[13, 14, 15],
            4.0,
            READMIT_SIGMA,
        );
        assert_eq!(keep, vec![13, 14]);
        // A bias just beyond b_max against a clean reference: dropped.
        let (x, towers) = epoch([0.0, 0.0, 0.0, 0.0, 4.5, 0.0], 0.0);
        assert!(
            consistent_flagged(&x, &Cov::zeros(), &towers, &[14], 4.0, READMIT_SIGMA).is_empty()
        );
    }

    #[test]
    fn the_reference_must_be_consistent_itself() {
        // One unflagged tower cannot vouch for itself: nothing re-admitted.
        let (x, towers) = epoch([0.0; 6], 0.0);
        assert!(consistent_flagged(
            &x,
            &Cov::zeros(),
            &towers,
            &[10, 11, 12, 13, 14],
            4.0,
            READMIT_SIGMA
        )
        .is_empty());
        // Two that disagree by more than b_max: no reference.
        let (x, towers) = epoch([0.0, 0.0, 0.0, 0.0, 0.0, 20.0], 0.0);
        assert!(consistent_flagged(
            &x,
            &Cov::zeros(),
            &towers,
            &[10, 11, 12, 13],
            4.0,
            READMIT_SIGMA
        )
        .is_empty());
        // Two that agree: a reference.
        let (x, towers) = epoch([0.0, 0.0, 0.0, 0.0, 1.0, 0.5], 0.0);
        assert_eq!(
            consistent_flagged(
                &x,
                &Cov::zeros(),
                &towers,
                &[10, 11, 12, 13],
                4.0,
                READMIT_SIGMA
            ),
            vec![10, 11, 12, 13]
        );
        // Three, one of them biased by 30 m the table missed: the median holds, the flagged tower with
        // the same 30 m bias is not re-admitted and the clean flagged one is.
        let (x, towers) = epoch([0.0, 30.0, 0.3, 30.0, 0.0, 0.0], 0.0);
        assert_eq!(
            consistent_flagged(
                &x,
                &Cov::zeros(),
                &towers,
                &[11, 13, 14],
                4.0,
                READMIT_SIGMA
            ),
            vec![14]
        );
    }

    #[test]
    fn the_burden_of_proof_follows_the_tables_likely_verdict() {
        // b_max 4 m, one epoch's noise 4.5 m (the paper's R), no position share.
        let b = 4.0;
        let a = |now_m: f64, history: Option<(f64, f64)>| Agreement {
            now_m,
            history,
            noise_m: 4.5,
            share_m: 0.0,
        };
        // One noisy epoch 6 m off, nothing averaged yet: a tower flagged only at the region's edge
        // stays (the likely verdict is clean), one flagged where the estimate likely is stays out.
        assert!(a(6.0, None).keeps(b));
        assert!(!a(6.0, None).readmits(b));
        // A second's average at 1 m (standard error 0.5 m): evidence for agreement; both are used.
        assert!(a(6.0, Some((1.0, 0.5))).keeps(b));
        assert!(a(6.0, Some((1.0, 0.5))).readmits(b));
        // An average at 6 m: evidence of a bias beyond b_max; neither is used, though this epoch
        // alone would agree.
        assert!(!a(0.5, Some((6.0, 0.5))).keeps(b));
        assert!(!a(0.5, Some((6.0, 0.5))).readmits(b));
        // An average at 3.5 m, within b_max but not by two standard errors: the likely-flagged tower
        // is not shown clean, the edge tower is not shown biased.
        assert!(a(3.0, Some((3.5, 0.5))).keeps(b));
        assert!(!a(3.0, Some((3.5, 0.5))).readmits(b));
        // A +25 m step is refused in its first epoch, whatever the history.
        assert!(!a(25.0, Some((0.0, 0.5))).keeps(b));
        assert!(!a(25.0, Some((0.0, 0.5))).readmits(b));
        assert!(!a(f64::NAN, None).keeps(b));
    }
}
