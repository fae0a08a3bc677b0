//! The configuration-space grid: points `bounds_min + resolution * (i, j, k)` inside the bounds, stored as a
//! flat array with k fastest (a vertical column is contiguous), and its memory estimate made before allocating.

use crate::building::V3;
use crate::error::{Error, Result};

/// Bytes the planner holds per grid point: table flags (8), state (1), search distance (8), parent (4), and
/// the heap's share (~16 for an entry of cost + index with growth slack).
pub const BYTES_PER_POINT: u64 = 8 + 1 + 8 + 4 + 16;
/// Memory budget when /proc/meminfo cannot be read, MiB.
const FALLBACK_LIMIT_MIB: u64 = 2048;
/// Share of the available memory the grid may take: leaves room for the map, hulls and the rest of the machine.
const MEMORY_SHARE: f64 = 0.7;

/// The grid geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub min: V3,
    pub res: f64,
    pub n: [usize; 3],
}

fn available_mib() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map(|kb| kb / 1024)
        .unwrap_or(FALLBACK_LIMIT_MIB)
}

/// The 26 grid steps (di, dj, dk) and their length in grid units (1, sqrt 2 or sqrt 3).
pub const NEIGHBOUR_STEPS: [(isize, isize, isize, f64); 26] = {
    let mut out = [(0, 0, 0, 0.0); 26];
    let mut n = 0;
    let mut d = 0;
    while d < 27 {
        if d != 13 {
            let (di, dj, dk) = (
                (d / 9) as isize - 1,
                ((d / 3) % 3) as isize - 1,
                (d % 3) as isize - 1,
            );
            let taxi = (di != 0) as usize + (dj != 0) as usize + (dk != 0) as usize;
            let len = match taxi {
                1 => 1.0,
                2 => std::f64::consts::SQRT_2,
                _ => 1.732_050_807_568_877_2,
            };
            out[n] = (di, dj, dk, len);
            n += 1;
        }
        d += 1;
    }
    out
};

impl Grid {
    /// A grid over `bounds = [x0, y0, z0, x1, y1, z1]`; fails if the bounds are empty or non-finite, the
    /// resolution is not positive, or the grid would not fit in memory.
    pub fn new(bounds: [f64; 6], res: f64) -> Result<Grid> {
        if !(res.is_finite() && res > 0.0) {
            return Err(Error::invalid(
                "--resolution",
                format!("{res} is not a positive number of metres"),
            ));
        }
        if bounds.iter().any(|b| !b.is_finite()) || (0..3).any(|k| bounds[k + 3] < bounds[k]) {
            return Err(Error::invalid(
                "--bounds",
                format!("{bounds:?}: need finite x0<=x1, y0<=y1, z0<=z1"),
            ));
        }
        let counts: Vec<f64> = (0..3)
            .map(|k| ((bounds[k + 3] - bounds[k]) / res).floor() + 1.0)
            .collect();
        let points = counts.iter().product::<f64>();
        let limit = (available_mib() as f64 * MEMORY_SHARE) as u64;
        let need = points * BYTES_PER_POINT as f64 / (1024.0 * 1024.0);
        if points.is_nan() || points >= u32::MAX as f64 || need > limit as f64 {
            return Err(Error::TooLarge {
                points: points.min(u64::MAX as f64) as u64,
                need_mib: need.min(u64::MAX as f64) as u64,
                limit_mib: limit,
            });
        }
        Ok(Grid {
            min: [bounds[0], bounds[1], bounds[2]],
            res,
            n: [counts[0] as usize, counts[1] as usize, counts[2] as usize],
        })
    }

    pub fn len(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn columns(&self) -> usize {
        self.n[0] * self.n[1]
    }
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (i * self.n[1] + j) * self.n[2] + k
    }
    pub fn ijk(&self, idx: usize) -> [usize; 3] {
        let k = idx % self.n[2];
        let c = idx / self.n[2];
        [c / self.n[1], c % self.n[1], k]
    }
    /// The 26-neighbours of node `idx` inside the grid, with the length of the step to each, metres.
    /// Neighbours are implicit: no edge list is ever stored. Hot path of the searches: interior nodes
    /// (the vast majority) skip the bounds tests.
    pub fn neighbours(&self, idx: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.neighbour_steps(idx).map(|(v, len, _)| (v, len))
    }

    /// As `neighbours`, with each step's (di, dj, dk), so a search can move a point by a step instead
    /// of recomputing it from the index (two integer divisions per neighbour).
    pub fn neighbour_steps(
        &self,
        idx: usize,
    ) -> impl Iterator<Item = (usize, f64, [isize; 3])> + '_ {
        let [i, j, k] = self.ijk(idx);
        let interior = (1..self.n[0].saturating_sub(1)).contains(&i)
            && (1..self.n[1].saturating_sub(1)).contains(&j)
            && (1..self.n[2].saturating_sub(1)).contains(&k);
        let (s1, s0) = (self.n[2] as isize, (self.n[1] * self.n[2]) as isize);
        NEIGHBOUR_STEPS
            .iter()
            .filter_map(move |&(di, dj, dk, len)| {
                if !interior {
                    let inside = |c: usize, d: isize, n: usize| {
                        c.checked_add_signed(d).is_some_and(|x| x < n)
                    };
                    if !(inside(i, di, self.n[0])
                        && inside(j, dj, self.n[1])
                        && inside(k, dk, self.n[2]))
                    {
                        return None;
                    }
                }
                let off = di * s0 + dj * s1 + dk;
                Some((idx.checked_add_signed(off)?, self.res * len, [di, dj, dk]))
            })
    }

    pub fn point(&self, idx: usize) -> V3 {
        let [i, j, k] = self.ijk(idx);
        self.point_ijk(i, j, k)
    }
    pub fn point_ijk(&self, i: usize, j: usize, k: usize) -> V3 {
        [
            self.min[0] + self.res * i as f64,
            self.min[1] + self.res * j as f64,
            self.min[2] + self.res * k as f64,
        ]
    }
    /// Column (i, j) position.
    pub fn column_xy(&self, col: usize) -> [f64; 2] {
        let (i, j) = (col / self.n[1], col % self.n[1]);
        [
            self.min[0] + self.res * i as f64,
            self.min[1] + self.res * j as f64,
        ]
    }
    /// The grid point nearest to `p`, if `p` is inside the bounds (half a cell of slack).
    pub fn nearest(&self, p: V3) -> Option<usize> {
        let mut ijk = [0usize; 3];
        for k in 0..3 {
            let f = ((p[k] - self.min[k]) / self.res).round();
            if !(f >= 0.0 && f < self.n[k] as f64) {
                return None;
            }
            ijk[k] = f as usize;
        }
        Some(self.index(ijk[0], ijk[1], ijk[2]))
    }
    /// Bounds max corner of the grid points.
    pub fn max(&self) -> V3 {
        self.point_ijk(self.n[0] - 1, self.n[1] - 1, self.n[2] - 1)
    }
    /// The k range of grid heights within `[z_lo, z_hi]`.
    pub fn k_range(&self, z_lo: f64, z_hi: f64) -> std::ops::Range<usize> {
        let lo = ((z_lo - self.min[2]) / self.res).ceil().max(0.0);
        let hi = ((z_hi - self.min[2]) / self.res).floor() + 1.0;
        let hi = hi.min(self.n[2] as f64);
        if hi <= lo || hi.is_nan() || lo.is_nan() {
            return 0..0;
        }
        lo as usize..hi as usize
    }
}
