//! The navigator fed one row at a time, for the live pipeline: UAV and base pseudoranges and GNSS fixes
//! arrive as they come, and epochs are released as soon as no later input can change them.
//!
//! Each input stream carries a watermark (`advance_*`: "no more rows of this stream before t"). A UAV row
//! is paired once the base watermark has passed it (or it waited [`OnlineNavigator::base_wait_s`] of UAV
//! time, when it counts as missing); an epoch starting at t0 is filtered once every stream is past
//! `t0 + EPOCH_GROUP_S`. With every input pushed and [`OnlineNavigator::finish`] called, the epochs equal
//! those of the batch [`crate::navigate::navigate`] (same grouping, same table exclusion, same counters),
//! which the tests check. Differences: a UAV row duplicated later than its pairing is not detected (batch
//! skips both copies), and base rows older than one SFN half-period behind the UAV are forgotten (bounded
//! memory), so a very late UAV row counts as missing rather than stale.

use crate::ekf::{Ekf, GnssFix, TowerMeas};
use crate::error::Result;
use crate::evidence::Evidence;
use crate::model::{Model, MAX_TOWERS};
use crate::navigate::{
    dist, filter_epoch, Counters, NavEpoch, Rejection, TowerPosition, EPOCH_GROUP_S,
};
use crate::pairing::receiver_variance;
use crate::table::RowTable;
use crate::track::{wrap_range_m, TrackRow, WRAP_HALF_S};
use std::collections::{HashMap, VecDeque};

/// Default time a UAV row waits for its base row, in UAV data time, s: a base link that lags more than
/// this (5 s: ten times a slow acquisition) is treated as having lost those rows, so a dead base link
/// never holds the filter forever.
pub const BASE_WAIT_S: f64 = 5.0;

/// Most rejections kept for the summary (all are counted in `Counters`); bounds memory on long runs.
const MAX_REJECTIONS_KEPT: usize = 10_000;

#[derive(Debug, Clone, Copy)]
enum Item {
    Fix(GnssFix),
    Meas(TowerMeas),
}

impl Item {
    /// Sort rank at equal time: fixes before measurements, as the batch merge orders them.
    fn rank(&self) -> u8 {
        match self {
            Item::Fix(_) => 0,
            Item::Meas(_) => 1,
        }
    }
}

/// A base row kept for pairing: time, pseudorange and the receiver's sigma.
type BaseRow = (f64, f64, f64);

/// The incremental navigator: pairing, epoch grouping, table exclusion and the EKF.
#[derive(Debug)]
pub struct OnlineNavigator {
    towers: Vec<TowerPosition>,
    base_m: [f64; 3],
    base_clock_m: f64,
    table: Option<RowTable>,
    model: Model,
    ekf: Ekf,
    /// Base rows by (PCI, SFN).
    base_rows: HashMap<(u16, u16), Vec<BaseRow>>,
    /// UAV rows waiting for the base, in arrival order.
    pending: VecDeque<TrackRow>,
    /// Recently paired UAV rows (PCI, SFN, time), to skip repeats.
    recent_uav: VecDeque<(u16, u16, f64)>,
    /// Merged fixes and measurements waiting to be grouped: (time, rank, sequence, item), sorted.
    items: Vec<(f64, u8, u64, Item)>,
    seq: u64,
    uav_wm: f64,
    base_wm: f64,
    gnss_wm: f64,
    /// UAV data time a row waits for its base row before counting as missing, s.
    pub base_wait_s: f64,
    counters: Counters,
    /// The re-admission evidence of the region rule.
    evidence: Evidence,
    rejections: Vec<Rejection>,
}

impl OnlineNavigator {
    /// A navigator over `towers`, with the base surveyed at `base_m` (clock `base_clock_m`, metres).
    pub fn new(
        model: Model,
        towers: Vec<TowerPosition>,
        base_m: [f64; 3],
        base_clock_m: f64,
        table: Option<RowTable>,
    ) -> Self {
        OnlineNavigator {
            towers,
            base_m,
            base_clock_m,
            table,
            ekf: Ekf::new(model.clone()),
            model,
            base_rows: HashMap::new(),
            pending: VecDeque::new(),
            recent_uav: VecDeque::new(),
            items: Vec::new(),
            seq: 0,
            uav_wm: f64::NEG_INFINITY,
            base_wm: f64::NEG_INFINITY,
            gnss_wm: f64::NEG_INFINITY,
            base_wait_s: BASE_WAIT_S,
            counters: Counters::default(),
            evidence: Evidence::default(),
            rejections: Vec::new(),
        }
    }

    /// What the run did so far (the batch run's counters).
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The rejected measurements so far (at most the first 10 000).
    pub fn rejections(&self) -> &[Rejection] {
        &self.rejections
    }

    /// Sets the base's surveyed position, ENU m (a base link sends it in its hello).
    pub fn set_base_position(&mut self, base_m: [f64; 3]) {
        self.base_m = base_m;
    }

    /// Sets the base's clock offset c*dt_base, m (a base link sends it with its pseudoranges).
    pub fn set_base_clock_m(&mut self, c: f64) {
        self.base_clock_m = c;
    }

    /// A GNSS fix. Fixes must come in time order (each one advances the GNSS watermark to its time).
    pub fn push_gnss(&mut self, fix: GnssFix) {
        self.gnss_wm = self.gnss_wm.max(fix.t_s);
        self.insert(fix.t_s, Item::Fix(fix));
    }

    /// A UAV pseudorange row (any order within the UAV watermark).
    pub fn push_uav(&mut self, row: TrackRow) {
        if !row.locked {
            self.counters.pairing.unlocked_uav += 1;
            return;
        }
        self.pending.push_back(row);
    }

    /// A base pseudorange row.
    pub fn push_base(&mut self, row: TrackRow) {
        if !row.locked {
            self.counters.pairing.unlocked_base += 1;
            return;
        }
        self.base_rows.entry((row.pci, row.sfn)).or_default().push((
            row.t_s,
            row.pseudorange_m,
            row.sigma_m,
        ));
    }

    /// No more UAV rows before `t_s` will come.
    pub fn advance_uav(&mut self, t_s: f64) {
        self.uav_wm = self.uav_wm.max(t_s);
    }
    /// No more base rows before `t_s` will come.
    pub fn advance_base(&mut self, t_s: f64) {
        self.base_wm = self.base_wm.max(t_s);
    }
    /// No more GNSS fixes before `t_s` will come.
    pub fn advance_gnss(&mut self, t_s: f64) {
        self.gnss_wm = self.gnss_wm.max(t_s);
    }

    /// Every input has ended: all streams' watermarks move to +infinity.
    pub fn finish(&mut self) {
        self.uav_wm = f64::INFINITY;
        self.base_wm = f64::INFINITY;
        self.gnss_wm = f64::INFINITY;
    }

    /// Pairs what can be paired and filters every epoch that no later input can change, appending them
    /// to `out` in time order. Errors only on time going backwards inside the filter.
    pub fn poll(&mut self, out: &mut Vec<NavEpoch>) -> Result<()> {
        self.pair_ready();
        let pair_wm = self
            .pending
            .iter()
            .map(|r| r.t_s)
            .fold(self.uav_wm, f64::min);
        let wm = pair_wm.min(self.gnss_wm);
        while let Some(&(t0, ..)) = self.items.first() {
            // All items of the epoch [t0, t0 + EPOCH_GROUP_S) must be in: nothing earlier than wm comes.
            // (t0 is finite: item times come from rows and fixes the readers checked.)
            if t0 + EPOCH_GROUP_S > wm {
                break;
            }
            self.epoch(out)?;
        }
        self.prune_base();
        Ok(())
    }

    fn insert(&mut self, t: f64, item: Item) {
        let key = (t, item.rank(), self.seq);
        self.seq += 1;
        let at = self
            .items
            .partition_point(|e| e.0.total_cmp(&key.0).then(e.1.cmp(&key.1)).is_le());
        self.items.insert(at, (key.0, key.1, key.2, item));
    }

    /// Resolves the pending UAV rows whose base rows are all in (or that waited too long), in order.
    fn pair_ready(&mut self) {
        let mut keep = VecDeque::with_capacity(self.pending.len());
        while let Some(u) = self.pending.pop_front() {
            let base_done = self.base_wm > u.t_s + EPOCH_GROUP_S;
            let waited_out = self.uav_wm > u.t_s + self.base_wait_s;
            if !(base_done || waited_out) {
                keep.push_back(u);
                continue;
            }
            self.resolve(&u);
        }
        self.pending = keep;
    }

    fn resolve(&mut self, u: &TrackRow) {
        let st = &mut self.counters.pairing;
        let same = |t: f64| (t - u.t_s).abs() < WRAP_HALF_S;
        if self
            .recent_uav
            .iter()
            .any(|&(p, s, t)| p == u.pci && s == u.sfn && same(t))
        {
            st.duplicate_uav += 1;
            return;
        }
        self.recent_uav.push_back((u.pci, u.sfn, u.t_s));
        while self
            .recent_uav
            .front()
            .is_some_and(|r| r.2 < u.t_s - WRAP_HALF_S)
        {
            self.recent_uav.pop_front();
        }
        let Some(cands) = self.base_rows.get(&(u.pci, u.sfn)) else {
            st.missing_base += 1;
            return;
        };
        let mut hit = None;
        let mut n = 0;
        for &(_, rho, sigma) in cands.iter().filter(|c| same(c.0)) {
            hit = Some((rho, sigma));
            n += 1;
        }
        let (b_rho, b_sigma) = match (n, hit) {
            (1, Some(b)) => b,
            (0, _) => {
                st.stale_base += 1;
                return;
            }
            _ => {
                st.duplicate_base += 1;
                return;
            }
        };
        st.paired += 1;
        let drho = wrap_range_m(u.pseudorange_m - b_rho);
        let Some(t) = self.towers.iter().find(|t| t.pci == u.pci).copied() else {
            self.counters.unknown_tower_rows += 1;
            if !self.counters.unknown_towers.contains(&u.pci) {
                self.counters.unknown_towers.push(u.pci);
            }
            return;
        };
        let meas = TowerMeas {
            pci: u.pci,
            tower_m: t.pos_m,
            base_range_m: dist(self.base_m, t.pos_m),
            base_clock_m: self.base_clock_m,
            drho_m: drho,
            receiver_var_m2: receiver_variance(u.sigma_m, b_sigma),
        };
        self.insert(u.t_s, Item::Meas(meas));
    }

    /// Forgets base rows no future UAV row can pair with (bounded memory).
    fn prune_base(&mut self) {
        let oldest_needed = self
            .pending
            .iter()
            .map(|r| r.t_s)
            .fold(self.uav_wm, f64::min)
            - WRAP_HALF_S;
        if !oldest_needed.is_finite() {
            return;
        }
        self.base_rows.retain(|_, v| {
            v.retain(|c| c.0 >= oldest_needed);
            !v.is_empty()
        });
    }

    /// Groups and filters the epoch starting at the first item (the batch run's per-epoch step).
    fn epoch(&mut self, out: &mut Vec<NavEpoch>) -> Result<()> {
        let t0 = self.items[0].0;
        let mut fix: Option<GnssFix> = None;
        let mut towers: Vec<TowerMeas> = Vec::with_capacity(MAX_TOWERS * 2);
        let mut k = 0;
        while k < self.items.len() && self.items[k].0 - t0 < EPOCH_GROUP_S {
            match self.items[k].3 {
                Item::Fix(f) if fix.is_none() => fix = Some(f),
                // A second fix inside one epoch starts the next epoch.
                Item::Fix(_) => break,
                Item::Meas(m) => {
                    // The same PCI again: the next frame, which starts the next epoch.
                    if towers.iter().any(|x| x.pci == m.pci) {
                        break;
                    }
                    towers.push(m);
                }
            }
            k += 1;
        }
        self.items.drain(..k);
        let rejections = &mut self.rejections;
        let epoch = filter_epoch(
            &mut self.ekf,
            &self.model,
            self.table.as_ref(),
            &mut self.counters,
            &mut self.evidence,
            t0,
            fix.as_ref(),
            &mut towers,
            |r| {
                if rejections.len() < MAX_REJECTIONS_KEPT {
                    rejections.push(r);
                }
            },
        )?;
        out.extend(epoch);
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use crate::model::FilterConfig;
    use crate::navigate::{navigate, Inputs};

    const TOWERS: [(u16, [f64; 3]); 3] = [
        (1, [500.0, 0.0, 30.0]),
        (2, [0.0, 800.0, 30.0]),
        (3, [-600.0, -400.0, 40.0]),
    ];

    fn range(a: [f64; 3], b: [f64; 3]) -> f64 {
        dist(a, b)
    }

    /// A UAV moving east at 10 m/s, a base at the origin, 3 towers, frames every 10 ms with small
    /// per-cell offsets, GNSS at 10 Hz; deterministic pseudo-noise.
    fn scenario(
        frames: usize,
    ) -> (
        Vec<GnssFix>,
        Vec<TrackRow>,
        Vec<TrackRow>,
        Vec<TowerPosition>,
    ) {
        let t0 = 1_796_126_400.0;
        let base = [0.0, 0.0, 10.0];
        let towers: Vec<TowerPosition> = TOWERS
            .iter()
            .map(|&(pci, pos_m)| TowerPosition { pci, pos_m })
            .collect();
        let mut uav = Vec::new();
        let mut bas = Vec::new();
        let mut gnss = Vec::new();
        let mut noise = 0.37_f64;
        let mut next = || {
            noise = (noise * 9301.0 + 49297.0) % 233280.0 / 233280.0;
            noise - 0.5
        };
        for f in 0..frames {
            let t = t0 + 0.01 * f as f64;
            let p = [100.0 + 10.0 * (t - t0), 50.0, 40.0];
            if f % 10 == 0 {
                gnss.push(GnssFix {
                    t_s: t - 0.002,
                    pos_m: [
                        p[0] + 3.0 * next(),
                        p[1] + 3.0 * next(),
                        p[2] + 5.0 * next(),
                    ],
                    sigma_h_m: 3.0,
                    sigma_v_m: 5.0,
                });
            }
            for (i, tw) in towers.iter().enumerate() {
                let off = 1e-6 * i as f64;
                let row = |t_s: f64, rho: f64| TrackRow {
                    t_s,
                    pci: tw.pci,
                    sfn: (f % 1024) as u16,
                    frame_start_sample: 0.0,
                    pseudorange_m: rho,
                    doppler_hz: 0.0,
                    cn0_dbhz: 45.0,
                    locked: true,
                    sigma_m: 2.0,
                };
                uav.push(row(t + off, range(p, tw.pos_m) + 7.0 + 2.0 * next()));
                // The base misses one frame of tower 2 (a missing pair must be counted alike).
                if !(f == 17 && tw.pci == 2) {
                    bas.push(row(t + off + 1e-7, range(base, tw.pos_m) + 2.0 * next()));
                }
            }
        }
        (gnss, uav, bas, towers)
    }

    fn model() -> Model {
        FilterConfig::default().validate().unwrap()
    }

    #[test]
    fn all_at_once_equals_the_batch_run() {
        let (gnss, uav, base, towers) = scenario(120);
        let batch = navigate(
            &Inputs {
                gnss: &gnss,
                uav: &uav,
                base: &base,
                towers: &towers,
                base_m: [0.0, 0.0, 10.0],
                base_clock_m: 0.0,
                table: None,
            },
            &model(),
            false,
        )
        .unwrap();
        let mut nav = OnlineNavigator::new(model(), towers, [0.0, 0.0, 10.0], 0.0, None);
        gnss.iter().for_each(|g| nav.push_gnss(*g));
        uav.iter().for_each(|r| nav.push_uav(*r));
        base.iter().for_each(|r| nav.push_base(*r));
        nav.finish();
        let mut out = Vec::new();
        nav.poll(&mut out).unwrap();
        assert!(batch.epochs.len() > 100);
        assert_eq!(out, batch.epochs);
        assert_eq!(nav.counters(), &batch.counters);
    }

    #[test]
    fn row_by_row_with_watermarks_equals_the_batch_run() {
        let (gnss, uav, base, towers) = scenario(150);
        let batch = navigate(
            &Inputs {
                gnss: &gnss,
                uav: &uav,
                base: &base,
                towers: &towers,
                base_m: [0.0, 0.0, 10.0],
                base_clock_m: 0.0,
                table: None,
            },
            &model(),
            false,
        )
        .unwrap();
        let mut nav = OnlineNavigator::new(model(), towers, [0.0, 0.0, 10.0], 0.0, None);
        // GNSS comes from a file: all known up front.
        gnss.iter().for_each(|g| nav.push_gnss(*g));
        nav.advance_gnss(f64::INFINITY);
        let mut out = Vec::new();
        // Three rows (one frame) at a time; the base lags the UAV by 5 frames; cells arrive in
        // reverse order within a frame (as the per-cell threads may deliver them).
        let lag = 15;
        for k in (0..uav.len()).step_by(3) {
            for r in uav[k..k + 3].iter().rev() {
                nav.push_uav(*r);
            }
            nav.advance_uav(uav[k].t_s);
            if k >= lag {
                // Base rows up to the UAV's time minus the lag (the base lacks one row: index by time).
                let t_hi = uav[k - lag].t_s;
                for r in base
                    .iter()
                    .filter(|r| r.t_s < t_hi + 0.009 && r.t_s >= t_hi - 0.001)
                {
                    nav.push_base(*r);
                }
                nav.advance_base(t_hi - 0.001);
            }
            nav.poll(&mut out).unwrap();
            // Nothing is released that the batch run would not have.
            assert_eq!(out[..], batch.epochs[..out.len()]);
        }
        let released_live = out.len();
        let t_last = uav[uav.len() - 1 - lag].t_s;
        for r in base.iter().filter(|r| r.t_s >= t_last + 0.009) {
            nav.push_base(*r);
        }
        nav.finish();
        nav.poll(&mut out).unwrap();
        assert!(
            released_live > batch.epochs.len() - 20,
            "{released_live} epochs before the end"
        );
        assert_eq!(out, batch.epochs);
        assert_eq!(nav.counters().pairing, batch.counters.pairing);
    }

    #[test]
    fn a_dead_base_link_does_not_hold_the_filter() {
        let (gnss, uav, _base, towers) = scenario(100);
        let mut nav = OnlineNavigator::new(model(), towers, [0.0, 0.0, 10.0], 0.0, None);
        nav.base_wait_s = 0.2;
        gnss.iter().for_each(|g| nav.push_gnss(*g));
        nav.advance_gnss(f64::INFINITY);
        uav.iter().for_each(|r| nav.push_uav(*r));
        let t_end = uav[uav.len() - 1].t_s;
        nav.advance_uav(t_end);
        let mut out = Vec::new();
        nav.poll(&mut out).unwrap();
        // GNSS-only epochs up to ~0.2 s before the UAV's watermark come out without any base row.
        let last = out.last().map_or(f64::NAN, |e| e.t_s);
        assert!(last > t_end - 0.35, "last epoch {last}, UAV at {t_end}");
        assert!(nav.counters().pairing.missing_base > 0);
        assert!(out.iter().all(|e| e.used == 0));
    }
}
