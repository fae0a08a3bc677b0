//! The planner's table as the filter uses it: for a position, the towers to drop (nearest row's NLOS and
//! multipath flags), or "off the table" when no row lies within the set radius.

use std::collections::HashMap;

/// Edge of the hash-grid cells that index the rows, m. A few planner resolutions: a lookup with the
/// default 10 m radius visits 27 cells of a handful of rows each, also for grid dumps of millions of rows.
const INDEX_CELL_M: f64 = 10.0;

/// One table row: a point and the PCIs it flags (NLOS or multipath).
#[derive(Debug, Clone, PartialEq)]
pub struct TableRow {
    pub pos_m: [f64; 3],
    pub flagged: Vec<u16>,
}

/// The table: rows, the PCIs it has columns for, and a spatial index.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    rows: Vec<TableRow>,
    pcis: Vec<u16>,
    index: HashMap<[i64; 3], Vec<usize>>,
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

impl Table {
    pub fn new(rows: Vec<TableRow>, pcis: Vec<u16>) -> Self {
        let mut index: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
        for (i, r) in rows.iter().enumerate() {
            index.entry(cell(r.pos_m)).or_default().push(i);
        }
        Table { rows, pcis, index }
    }

    pub fn rows(&self) -> &[TableRow] {
        &self.rows
    }

    pub fn pcis(&self) -> &[u16] {
        &self.pcis
    }

    /// The nearest row within `radius_m` of `p`, else `Off`.
    pub fn lookup(&self, p: [f64; 3], radius_m: f64) -> Lookup<'_> {
        if !(radius_m.is_finite() && p.iter().all(|v| v.is_finite())) {
            return Lookup::Off;
        }
        let reach = (radius_m / INDEX_CELL_M).ceil() as i64;
        let c = cell(p);
        let mut best: Option<(usize, f64)> = None;
        let consider = |best: &mut Option<(usize, f64)>, i: usize| {
            let q = self.rows[i].pos_m;
            let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
            if best.is_none_or(|(_, b)| d2 < b) {
                *best = Some((i, d2));
            }
        };
        if (2 * reach + 1).pow(3) as usize > self.index.len() {
            // A radius spanning more cells than the table has: scanning the rows is cheaper.
            for i in 0..self.rows.len() {
                consider(&mut best, i);
            }
        } else {
            for dx in -reach..=reach {
                for dy in -reach..=reach {
                    for dz in -reach..=reach {
                        let Some(ids) = self.index.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                            continue;
                        };
                        for &i in ids {
                            consider(&mut best, i);
                        }
                    }
                }
            }
        }
        match best {
            Some((i, d2)) if d2.sqrt() <= radius_m => Lookup::On {
                flagged: &self.rows[i].flagged,
                distance_m: d2.sqrt(),
            },
            _ => Lookup::Off,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn nearest_row_within_radius_else_off() {
        let t = Table::new(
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
}
