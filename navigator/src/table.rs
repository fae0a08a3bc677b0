//! The planner's table as the filter uses it: for an estimated position and its covariance, the towers
//! its rows most likely flag, or those flagged anywhere in its k-sigma region, whether it is on the table
//! (a row within the set radius), and optionally the bias bound b_max the flags were computed for.

use std::collections::HashMap;

/// Edge of the hash-grid cells that index the rows, m. A few planner resolutions: a lookup with the
/// default 10 m radius visits 27 cells of a handful of rows each, also for grid dumps of millions of rows.
const INDEX_CELL_M: f64 = 10.0;

/// A tower is dropped when the rows around the estimated position flag it with at least this probability
/// (weights: the position's Gaussian density at each row). One half is the Bayes decision for equal costs of
/// using a biased tower and of dropping a clean one; measured on the Delft replay, where a 5 m vertical sigma
/// made the nearest-row rule drop 11% of clean measurements (docs/replay.md).
pub const DROP_PROBABILITY: f64 = 0.5;
/// Mahalanobis radius k of the position's region in which a table flag makes a tower suspect
/// ([`RowTable::lookup_region`]): the rows within k = 3 sigma of the estimate (the ellipsoid that holds 97%
/// of a Gaussian, 99.7% along each axis), the filter's default (`FilterConfig::table_region_sigma`), and
/// off the table always. At a flagged stretch's edge the estimate may sit on the wrong side of the
/// boundary by its error (navigator/tests/it/navigate_edges.rs: the tower returned early, a few metres
/// off); a tower flagged within 3 sigma stays out unless its innovations show it agrees
/// (`navigate::consistent_flagged`, the evidence in `crate::evidence`; docs/decisions.md).
pub const REGION_SIGMA: f64 = 3.0;
/// Farthest a row may lie from the estimate and still count in its region, m: a lost filter's covariance
/// (hundreds of metres) must not make every lookup scan the table.
const MAX_REGION_REACH_M: f64 = 50.0;

/// Variance added to each axis of the position covariance in [`RowTable::lookup_uncertain`], m^2: a row stands
/// for its grid cell (a 2 m grid's uniform quantisation variance is 0.33 m^2), and a filter that reports a
/// near-zero covariance must still see its neighbouring rows.
const ROW_VARIANCE_M2: f64 = 1.0;

/// One table row: a point and the PCIs it flags (NLOS or multipath).
#[derive(Debug, Clone, PartialEq)]
pub struct TableRow {
    pub pos_m: [f64; 3],
    pub flagged: Vec<u16>,
}

/// The planner's table as rows (its CSV): the rows, the PCIs it has columns for, a spatial index, and the
/// planner's b_max if known (the planner's own form is the grid, `planner::table::GridTable`).
#[derive(Debug, Clone, PartialEq)]
pub struct RowTable {
    rows: Vec<TableRow>,
    pcis: Vec<u16>,
    index: HashMap<[i64; 3], Vec<usize>>,
    bias_bound_m: Option<f64>,
}

/// The table's verdict over a position's k-sigma region ([`RowTable::lookup_region`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Region {
    /// Some row lies within the lookup radius of the estimate.
    pub on_table: bool,
    /// Some row lies in the region or within the radius: the table speaks for this place.
    pub any_row: bool,
    /// The towers flagged at some row of the region (or at the nearest row within the radius).
    pub flagged: Vec<u16>,
}

/// The table's verdict at a position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lookup<'a> {
    /// The nearest row, at `distance_m`: its flagged PCIs must not be used.
    On { flagged: &'a [u16], distance_m: f64 },
    /// No row within the radius.
    Off,
}

fn cell(p: [f64; 3]) -> [i64; 3] {
    p.map(|v| (v / INDEX_CELL_M).floor() as i64)
}

impl RowTable {
    pub fn new(rows: Vec<TableRow>, pcis: Vec<u16>) -> Self {
        let mut index: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
        for (i, r) in rows.iter().enumerate() {
            index.entry(cell(r.pos_m)).or_default().push(i);
        }
        RowTable {
            rows,
            pcis,
            index,
            bias_bound_m: None,
        }
    }

    /// The table with the pseudorange bias bound b_max (m) its flags stand for: a flag says "the bias
    /// may exceed b_max here". Known, it lets the filter re-admit a flagged tower that agrees with the
    /// unflagged ones to within b_max (navigate's consistency check); a non-finite or non-positive
    /// value leaves the bound unknown.
    pub fn with_bias_bound(mut self, b_max_m: f64) -> Self {
        self.bias_bound_m = (b_max_m.is_finite() && b_max_m > 0.0).then_some(b_max_m);
        self
    }

    /// The bias bound b_max of the flags, m, when the table's maker gave it.
    pub fn bias_bound_m(&self) -> Option<f64> {
        self.bias_bound_m
    }

    pub fn rows(&self) -> &[TableRow] {
        &self.rows
    }

    pub fn pcis(&self) -> &[u16] {
        &self.pcis
    }

    /// Calls `f` with every row index in the index cells within `radius_m` of `p` (a superset of the rows
    /// within the radius; callers check the distance).
    fn for_rows_near(&self, p: [f64; 3], radius_m: f64, mut f: impl FnMut(usize)) {
        let reach = (radius_m / INDEX_CELL_M).ceil() as i64;
        if (2 * reach + 1).pow(3) as usize > self.index.len() {
            // A radius spanning more cells than the table has: scanning the rows is cheaper.
            (0..self.rows.len()).for_each(f);
            return;
        }
        let c = cell(p);
        for dx in -reach..=reach {
            for dy in -reach..=reach {
                for dz in -reach..=reach {
                    if let Some(ids) = self.index.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                        ids.iter().for_each(|&i| f(i));
                    }
                }
            }
        }
    }

    /// The probability that each tower of [`RowTable::pcis`] is flagged at an estimated position `p` with
    /// position covariance `cov` (m^2), over the rows within `radius_m` of `p`, each row weighted by the
    /// Gaussian density of `p`'s error at it. `None` = off the table (no row within the radius). A singular
    /// covariance, or one so tight that every row is far out in its own terms, gives the nearest row's
    /// verdict (probabilities 0 or 1).
    pub fn flag_probabilities(
        &self,
        p: [f64; 3],
        cov: &[[f64; 3]; 3],
        radius_m: f64,
    ) -> Option<Vec<f64>> {
        if !(radius_m.is_finite() && p.iter().all(|v| v.is_finite())) {
            return None;
        }
        let mut c = *cov;
        for (i, row) in c.iter_mut().enumerate() {
            row[i] += ROW_VARIANCE_M2;
        }
        let inv = invert3(&c);
        let r2 = radius_m * radius_m;
        // One pass over the rows: the nearest (off the table without one, and the verdict when the
        // covariance cannot weigh) and the weights.
        let mut nearest: Option<(usize, f64)> = None;
        let mut total = 0.0;
        let mut per_pci = vec![0.0; self.pcis.len()];
        self.for_rows_near(p, radius_m, |i| {
            let q = self.rows[i].pos_m;
            let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            if d2 > r2 {
                return;
            }
            if nearest.is_none_or(|(_, b)| d2 < b) {
                nearest = Some((i, d2));
            }
            let Some(inv) = &inv else { return };
            let m: f64 = (0..3)
                .map(|a| (0..3).map(|b| d[a] * inv[a][b] * d[b]).sum::<f64>())
                .sum();
            let w = (-0.5 * m).exp();
            total += w;
            for pci in &self.rows[i].flagged {
                if let Some(k) = self.pcis.iter().position(|x| x == pci) {
                    per_pci[k] += w;
                }
            }
        });
        let (i, _) = nearest?;
        if inv.is_none() || total.is_nan() || total <= 1e-300 {
            // A singular covariance, or every row far out in the covariance's own terms (a tiny covariance
            // between rows): the nearest decides.
            let f = &self.rows[i].flagged;
            return Some(
                self.pcis
                    .iter()
                    .map(|pci| if f.contains(pci) { 1.0 } else { 0.0 })
                    .collect(),
            );
        }
        Some(per_pci.iter().map(|w| w / total).collect())
    }

    /// The towers to drop at an estimated position `p` with position covariance `cov` (m^2): those flagged
    /// with probability >= [`DROP_PROBABILITY`] ([`RowTable::flag_probabilities`]). `None` = off the table, as
    /// [`RowTable::lookup`]. Where the covariance is small against the grid this is the nearest row's verdict;
    /// where it is not (a GNSS altitude 5 m off), it stops one wrong-altitude row from dropping a clean tower.
    pub fn lookup_uncertain(
        &self,
        p: [f64; 3],
        cov: &[[f64; 3]; 3],
        radius_m: f64,
    ) -> Option<Vec<u16>> {
        let prob = self.flag_probabilities(p, cov, radius_m)?;
        Some(
            self.pcis
                .iter()
                .zip(&prob)
                .filter(|(_, &w)| w >= DROP_PROBABILITY)
                .map(|(&pci, _)| pci)
                .collect(),
        )
    }

    /// The towers flagged anywhere in the `k_sigma`-sigma region ([`REGION_SIGMA`] by default) of an estimated position `p` with
    /// position covariance `cov` (m^2, plus `ROW_VARIANCE_M2` per axis for the rows' own cells), and the
    /// nearest row's flags when it lies within `radius_m`. Off the table (no row within `radius_m`) the
    /// rows of the region still speak: `on_table` false, `any_row` true. A non-finite or singular
    /// covariance has no region: the nearest row within the radius decides alone.
    pub fn lookup_region(
        &self,
        p: [f64; 3],
        cov: &[[f64; 3]; 3],
        radius_m: f64,
        k_sigma: f64,
    ) -> Region {
        let mut out = Region::default();
        if !(radius_m.is_finite() && p.iter().all(|v| v.is_finite())) {
            return out;
        }
        // The region spans the horizontal uncertainty only: vertically the rows at the estimate's
        // height (within k times the row's own sigma) speak. A GNSS altitude sigma of 5 m spans most of a
        // low flight's height range, and a union over it drops every tower the ground rows see blocked
        // (Delft replay: planned 2-D RMSE 0.76 -> 3.13 m with the full 3-D region).
        let mut c = *cov;
        c[0][2] = 0.0;
        c[1][2] = 0.0;
        c[2][0] = 0.0;
        c[2][1] = 0.0;
        c[2][2] = 0.0;
        for (i, row) in c.iter_mut().enumerate() {
            row[i] += ROW_VARIANCE_M2;
        }
        let inv = invert3(&c);
        // The region's reach: k times the largest sigma, bounded by the trace.
        let trace = c[0][0] + c[1][1] + c[2][2];
        let reach = match inv {
            Some(_) if trace.is_finite() => (k_sigma * trace.sqrt()).min(MAX_REGION_REACH_M),
            _ => 0.0,
        };
        let (r2, k2) = (radius_m * radius_m, k_sigma * k_sigma);
        let mut nearest: Option<(usize, f64)> = None;
        let flags = |f: &[u16], out: &mut Region| {
            for pci in f {
                if !out.flagged.contains(pci) {
                    out.flagged.push(*pci);
                }
            }
        };
        self.for_rows_near(p, radius_m.max(reach), |i| {
            let q = self.rows[i].pos_m;
            let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            if d2 <= r2 && nearest.is_none_or(|(_, b)| d2 < b) {
                nearest = Some((i, d2));
            }
            let Some(inv) = &inv else { return };
            let m: f64 = (0..3)
                .map(|a| (0..3).map(|b| d[a] * inv[a][b] * d[b]).sum::<f64>())
                .sum();
            if m <= k2 && d2 <= reach * reach {
                out.any_row = true;
                flags(&self.rows[i].flagged, &mut out);
            }
        });
        if let Some((i, _)) = nearest {
            out.on_table = true;
            out.any_row = true;
            flags(&self.rows[i].flagged, &mut out);
        }
        // The table's column order, whatever order the rows were met in.
        out.flagged
            .sort_by_key(|pci| self.pcis.iter().position(|x| x == pci));
        out
    }

    /// The nearest row within `radius_m` of `p`, else `Off`.
    pub fn lookup(&self, p: [f64; 3], radius_m: f64) -> Lookup<'_> {
        if !(radius_m.is_finite() && p.iter().all(|v| v.is_finite())) {
            return Lookup::Off;
        }
        let mut best: Option<(usize, f64)> = None;
        self.for_rows_near(p, radius_m, |i| {
            let q = self.rows[i].pos_m;
            let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
            if best.is_none_or(|(_, b)| d2 < b) {
                best = Some((i, d2));
            }
        });
        match best {
            Some((i, d2)) if d2.sqrt() <= radius_m => Lookup::On {
                flagged: &self.rows[i].flagged,
                distance_m: d2.sqrt(),
            },
            _ => Lookup::Off,
        }
    }
}

/// Inverse of a symmetric 3x3 matrix by cofactors; None when (near) singular or not finite.
fn invert3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c =
        |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let cof = [
        [c(1, 2, 1, 2), -c(1, 2, 0, 2), c(1, 2, 0, 1)],
        [-c(0, 2, 1, 2), c(0, 2, 0, 2), -c(0, 2, 0, 1)],
        [c(0, 1, 1, 2), -c(0, 1, 0, 2), c(0, 1, 0, 1)],
    ];
    let det = m[0][0] * cof[0][0] + m[0][1] * cof[0][1] + m[0][2] * cof[0][2];
    let scale = m[0][0].abs() * m[1][1].abs() * m[2][2].abs();
    if !det.is_finite() || det.abs() <= 1e-12 * scale || det == 0.0 {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            // The inverse is the transposed cofactor matrix over the determinant.
            *v = cof[j][i] / det;
        }
    }
    Some(inv)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn nearest_row_within_radius_else_off() {
        let t = RowTable::new(
            vec![
                TableRow {
                    pos_m: [0.0, 0.0, 0.0],
                    flagged: vec![1],
                },
                TableRow {
                    pos_m: [10.0, 0.0, 0.0],
                    flagged: vec![2],
                },
                TableRow {
                    pos_m: [-35.0, 0.0, 0.0],
                    flagged: vec![3],
                },
            ],
            vec![1, 2, 3],
        );
        assert!(matches!(
            t.lookup([6.0, 0.0, 0.0], 5.0),
            Lookup::On { flagged: [2], .. }
        ));
        assert!(matches!(
            t.lookup([4.0, 0.0, 0.0], 5.0),
            Lookup::On { flagged: [1], .. }
        ));
        assert_eq!(t.lookup([4.0, 30.0, 0.0], 5.0), Lookup::Off);
        // Across several index cells: a radius of 30 m reaches the row 29 m away.
        assert!(matches!(
            t.lookup([-6.0, 0.0, 0.0], 30.0),
            Lookup::On { flagged: [1], .. }
        ));
        assert!(matches!(
            t.lookup([-29.0, 0.0, 0.0], 30.0),
            Lookup::On { flagged: [3], .. }
        ));
        assert_eq!(t.lookup([f64::NAN, 0.0, 0.0], 30.0), Lookup::Off);
    }

    /// A column of rows 2 m apart in height: flagged for PCI 7 only at and below 4 m.
    fn column() -> RowTable {
        let rows = (0..16)
            .map(|k| TableRow {
                pos_m: [0.0, 0.0, 2.0 * k as f64],
                flagged: if k <= 2 { vec![7] } else { vec![] },
            })
            .collect();
        RowTable::new(rows, vec![7, 8])
    }

    #[test]
    fn a_precise_position_takes_the_nearest_rows_verdict() {
        let t = column();
        let tight = [[0.0; 3]; 3];
        assert_eq!(
            t.lookup_region([0.0, 0.0, 2.2], &tight, 10.0, REGION_SIGMA)
                .flagged,
            vec![7]
        );
        // 9.8 m: the nearest row (10 m) and the 1 m row variance's 3 sigma (8 m .. 12 m) are clean.
        let r = t.lookup_region([0.0, 0.0, 9.8], &tight, 10.0, REGION_SIGMA);
        assert!(r.on_table && r.flagged.is_empty(), "{r:?}");
        let far = t.lookup_region([50.0, 0.0, 9.8], &tight, 10.0, REGION_SIGMA);
        assert!(!far.on_table && !far.any_row);
    }

    /// A line of rows 2 m apart along x: flagged for PCI 7 only at and below x = 4 m.
    fn stretch() -> RowTable {
        let rows = (0..16)
            .map(|k| TableRow {
                pos_m: [2.0 * k as f64, 0.0, 10.0],
                flagged: if k <= 2 { vec![7] } else { vec![] },
            })
            .collect();
        RowTable::new(rows, vec![7, 8])
    }

    #[test]
    fn a_flag_anywhere_in_the_3_sigma_region_drops_the_tower() {
        // An estimate at x = 7 m with a 1 m sigma along x: the nearest row (6 m) is clean, but the UAV
        // may well be at 4 m (3 sigma with the row's own variance: 4.2 m), where the tower is flagged.
        let t = stretch();
        let cov = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 25.0]];
        assert!(matches!(
            t.lookup([7.0, 0.0, 10.0], 10.0),
            Lookup::On { flagged: [], .. }
        ));
        let r = t.lookup_region([7.0, 0.0, 10.0], &cov, 10.0, REGION_SIGMA);
        assert_eq!(r.flagged, vec![7]);
        // Farther on: the region holds no flagged row.
        let r = t.lookup_region([12.0, 0.0, 10.0], &cov, 10.0, REGION_SIGMA);
        assert!(r.flagged.is_empty());
        // k = 0: the nearest row alone.
        let r = t.lookup_region([7.0, 0.0, 10.0], &cov, 10.0, 0.0);
        assert!(r.flagged.is_empty());
        // A NaN covariance has no region: the nearest row decides.
        let nan = [[f64::NAN; 3]; 3];
        assert!(t
            .lookup_region([7.0, 0.0, 10.0], &nan, 10.0, REGION_SIGMA)
            .flagged
            .is_empty());
        assert_eq!(
            t.lookup_region([4.9, 0.0, 10.0], &nan, 10.0, REGION_SIGMA)
                .flagged,
            vec![7]
        );
    }

    #[test]
    fn a_vertically_uncertain_position_is_not_dropped_on_the_ground_rows() {
        // What broke (Delft replay): the filter's altitude sigma of 5 m reached rows near the ground
        // that flag the tower, while the UAV flew at 10 m, where nothing does. The region spans the
        // horizontal uncertainty; vertically the rows at the estimate's height speak.
        let t = column();
        let loose = [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 25.0]];
        assert!(t
            .lookup_region([0.0, 0.0, 9.9], &loose, 10.0, REGION_SIGMA)
            .flagged
            .is_empty());
        assert_eq!(
            t.lookup_region([0.0, 0.0, 3.0], &loose, 10.0, REGION_SIGMA)
                .flagged,
            vec![7]
        );
    }

    #[test]
    fn off_the_table_rows_within_a_few_sigma_still_speak() {
        // 20 m beside the column (off the table at a 10 m radius) with a 10 m horizontal sigma: the
        // column lies inside the region, and its flags apply.
        let t = column();
        let loose = [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 4.0]];
        let r = t.lookup_region([20.0, 0.0, 2.0], &loose, 10.0, REGION_SIGMA);
        assert!(!r.on_table && r.any_row, "{r:?}");
        assert_eq!(r.flagged, vec![7]);
        // With a 2 m sigma the column is 10 sigma away: nothing speaks.
        let tight = [[4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 0.0, 4.0]];
        let r = t.lookup_region([20.0, 0.0, 2.0], &tight, 10.0, REGION_SIGMA);
        assert!(!r.on_table && !r.any_row && r.flagged.is_empty(), "{r:?}");
    }

    #[test]
    fn the_bias_bound_is_kept_only_when_it_is_a_length() {
        assert_eq!(column().bias_bound_m(), None);
        assert_eq!(column().with_bias_bound(4.0).bias_bound_m(), Some(4.0));
        assert_eq!(column().with_bias_bound(0.0).bias_bound_m(), None);
        assert_eq!(column().with_bias_bound(f64::NAN).bias_bound_m(), None);
    }
}
