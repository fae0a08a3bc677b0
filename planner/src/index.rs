//! A uniform 2-D cell index over buildings, and the exact segment queries built on it: "does this 3-D segment
//! cross a building" and, for a vertical column of points, "which heights are shadowed from a tower" (closed
//! forms for prisms, the mesh's own exact queries for meshes).

use crate::building::{Building, Shape, V3};

/// Cell size of the index, metres: about one small building, so that a cell lists a handful of footprints
/// and a 600 m ray visits ~100 cells.
pub const CELL_M: f64 = 8.0;

/// Per-thread scratch for the queries (no allocation in the hot loop).
#[derive(Debug, Default)]
pub struct Scratch {
    stamp: Vec<u32>,
    gen: u32,
    intervals: Vec<[f64; 2]>,
    crossings: Vec<f64>,
    mesh_iv: Vec<[f64; 2]>,
}

impl Scratch {
    fn next_gen(&mut self, n: usize) {
        if self.stamp.len() != n {
            self.stamp = vec![0; n];
            self.gen = 0;
        }
        self.gen = self.gen.wrapping_add(1);
        if self.gen == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.gen = 1;
        }
    }
}

/// The parameter range `[s0, s1]` of `a + s (b - a)`, `s` in [0, 1], inside the box `[x0, y0, x1, y1]`
/// (closed), if the segment meets it.
fn clip_to_box(a: [f64; 2], b: [f64; 2], bb: [f64; 4]) -> Option<(f64, f64)> {
    let (mut s0, mut s1) = (0.0f64, 1.0f64);
    for k in 0..2 {
        let d = b[k] - a[k];
        if d == 0.0 {
            if a[k] < bb[k] || a[k] > bb[k + 2] {
                return None;
            }
            continue;
        }
        let (mut u, mut v) = ((bb[k] - a[k]) / d, (bb[k + 2] - a[k]) / d);
        if u > v {
            std::mem::swap(&mut u, &mut v);
        }
        s0 = s0.max(u);
        s1 = s1.min(v);
        if s0 > s1 {
            return None;
        }
    }
    Some((s0, s1))
}

/// The index.
#[derive(Debug, Clone)]
pub struct BuildingIndex {
    origin: [f64; 2],
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
    /// Highest roof in each cell (NEG_INFINITY when empty): rays above it skip the cell.
    cell_top: Vec<f64>,
    n_buildings: usize,
}

impl BuildingIndex {
    pub fn new(buildings: &[Building]) -> BuildingIndex {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for b in buildings {
            let bb = b.bbox2();
            lo = [lo[0].min(bb[0]), lo[1].min(bb[1])];
            hi = [hi[0].max(bb[2]), hi[1].max(bb[3])];
        }
        if buildings.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let nx = (((hi[0] - lo[0]) / CELL_M).floor() as usize) + 1;
        let ny = (((hi[1] - lo[1]) / CELL_M).floor() as usize) + 1;
        let mut cells = vec![Vec::new(); nx * ny];
        let mut cell_top = vec![f64::NEG_INFINITY; nx * ny];
        for (bi, b) in buildings.iter().enumerate() {
            let bb = b.bbox2();
            let (i0, j0) = (
                ((bb[0] - lo[0]) / CELL_M) as usize,
                ((bb[1] - lo[1]) / CELL_M) as usize,
            );
            let (i1, j1) = (
                ((bb[2] - lo[0]) / CELL_M) as usize,
                ((bb[3] - lo[1]) / CELL_M) as usize,
            );
            for i in i0..=i1.min(nx - 1) {
                for j in j0..=j1.min(ny - 1) {
                    cells[i * ny + j].push(bi as u32);
                    cell_top[i * ny + j] = cell_top[i * ny + j].max(b.z_max);
                }
            }
        }
        BuildingIndex {
            origin: lo,
            nx,
            ny,
            cells,
            cell_top,
            n_buildings: buildings.len(),
        }
    }

    fn cell_of(&self, x: f64, y: f64) -> (i64, i64) {
        (
            ((x - self.origin[0]) / CELL_M).floor() as i64,
            ((y - self.origin[1]) / CELL_M).floor() as i64,
        )
    }

    /// Calls `f(cell)` for every index cell the 2-D segment a->b passes through (Amanatides-Woo traversal),
    /// with the segment parameter range `[s_in, s_out]` inside the cell. Stops early when `f` returns true.
    fn traverse(
        &self,
        a: [f64; 2],
        b: [f64; 2],
        mut f: impl FnMut(usize, f64, f64) -> bool,
    ) -> bool {
        let d = [b[0] - a[0], b[1] - a[1]];
        // Clip to the index extent first.
        let ext = [
            self.origin[0],
            self.origin[1],
            self.origin[0] + self.nx as f64 * CELL_M,
            self.origin[1] + self.ny as f64 * CELL_M,
        ];
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for k in 0..2 {
            if d[k] == 0.0 {
                if a[k] < ext[k] || a[k] > ext[k + 2] {
                    return false;
                }
            } else {
                let (mut u, mut v) = ((ext[k] - a[k]) / d[k], (ext[k + 2] - a[k]) / d[k]);
                if u > v {
                    std::mem::swap(&mut u, &mut v);
                }
                t0 = t0.max(u);
                t1 = t1.min(v);
            }
        }
        if t0 > t1 {
            return false;
        }
        let start = [a[0] + t0 * d[0], a[1] + t0 * d[1]];
        let (ci, cj) = self.cell_of(start[0], start[1]);
        let mut c = [
            ci.clamp(0, self.nx as i64 - 1),
            cj.clamp(0, self.ny as i64 - 1),
        ];
        let n = [self.nx as i64, self.ny as i64];
        let mut step = [0i64; 2];
        let mut t_max = [f64::INFINITY; 2];
        let mut t_delta = [f64::INFINITY; 2];
        for k in 0..2 {
            if d[k] > 0.0 {
                step[k] = 1;
                t_max[k] = (self.origin[k] + (c[k] + 1) as f64 * CELL_M - a[k]) / d[k];
                t_delta[k] = CELL_M / d[k];
            } else if d[k] < 0.0 {
                step[k] = -1;
                t_max[k] = (self.origin[k] + c[k] as f64 * CELL_M - a[k]) / d[k];
                t_delta[k] = -CELL_M / d[k];
            }
        }
        let mut t_in = t0;
        loop {
            let t_out = t_max[0].min(t_max[1]).min(t1);
            if f((c[0] * n[1] + c[1]) as usize, t_in, t_out) {
                return true;
            }
            if t_out >= t1 {
                return false;
            }
            let k = if t_max[0] < t_max[1] { 0 } else { 1 };
            c[k] += step[k];
            if c[k] < 0 || c[k] >= n[k] {
                return false;
            }
            t_in = t_max[k];
            t_max[k] += t_delta[k];
        }
    }

    /// True if the open segment a->b passes through the interior of any building.
    pub fn segment_blocked(&self, buildings: &[Building], a: V3, b: V3, s: &mut Scratch) -> bool {
        s.next_gen(self.n_buildings);
        let dz = b[2] - a[2];
        let Scratch {
            stamp,
            gen,
            intervals,
            crossings,
            ..
        } = s;
        let gen = *gen;
        self.traverse([a[0], a[1]], [b[0], b[1]], |cell, t_in, t_out| {
            // Skip the cell if the segment is above every roof in it.
            let zlow = a[2] + dz * if dz < 0.0 { t_out } else { t_in };
            if zlow > self.cell_top[cell] {
                return false;
            }
            for &bi in &self.cells[cell] {
                let bi = bi as usize;
                if stamp[bi] == gen {
                    continue;
                }
                stamp[bi] = gen;
                let bl = &buildings[bi];
                // A segment wholly above the roof or below the base cannot enter the prism.
                if a[2].min(b[2]) >= bl.z_max || a[2].max(b[2]) <= bl.z_min {
                    continue;
                }
                if let Shape::Mesh(m) = &bl.shape {
                    if m.segment_hits(a, b) {
                        return true;
                    }
                    continue;
                }
                bl.footprint
                    .segment_inside([a[0], a[1]], [b[0], b[1]], intervals, crossings);
                for iv in intervals.iter() {
                    // z(s) over [s0, s1] overlaps [z_min, z_max] (open: grazing a roof does not block).
                    let (z0, z1) = (a[2] + dz * iv[0], a[2] + dz * iv[1]);
                    let (lo, hi) = (z0.min(z1), z0.max(z1));
                    if lo < bl.z_max && hi > bl.z_min && iv[1] > iv[0] {
                        return true;
                    }
                }
            }
            false
        })
    }

    /// For the vertical column at `xy` and a tower at `t`, calls `f(z_lo, z_hi)` for every height interval of
    /// the column whose segment to the tower crosses a building (exact for prisms: over a footprint crossing
    /// `[s0, s1]` the blocked base heights are `[min L(s), max U(s)]` with `L(s) = (z_min - s z_t)/(1 - s)`,
    /// `U(s) = (z_max - s z_t)/(1 - s)`, both monotone in `s`, so their extremes sit at `s0` or `s1`). Only base
    /// heights >= `z_floor` are asked for, which lets cells under the lowest ray be skipped.
    pub fn column_shadow(
        &self,
        buildings: &[Building],
        xy: [f64; 2],
        z_floor: f64,
        t: V3,
        s: &mut Scratch,
        mut f: impl FnMut(f64, f64),
    ) {
        s.next_gen(self.n_buildings);
        let Scratch {
            stamp,
            gen,
            intervals,
            crossings,
            mesh_iv,
        } = s;
        let gen = *gen;
        let tz = t[2];
        self.traverse(xy, [t[0], t[1]], |cell, t_in, t_out| {
            // The lowest ray of the column (from z_floor) is above every roof of this cell: no shadow here.
            let low =
                (z_floor * (1.0 - t_in) + t_in * tz).min(z_floor * (1.0 - t_out) + t_out * tz);
            if low > self.cell_top[cell] {
                return false;
            }
            for &bi in &self.cells[cell] {
                let bi = bi as usize;
                if stamp[bi] == gen {
                    continue;
                }
                stamp[bi] = gen;
                let bl = &buildings[bi];
                // The lowest ray is above this building's top over the whole stretch where the 2-D segment
                // crosses its box (or never crosses it): every shadow it casts is below z_floor.
                match clip_to_box(xy, [t[0], t[1]], bl.bbox2()) {
                    None => continue,
                    Some((s0, s1)) => {
                        let low =
                            (z_floor * (1.0 - s0) + s0 * tz).min(z_floor * (1.0 - s1) + s1 * tz);
                        if low > bl.z_max {
                            continue;
                        }
                    }
                }
                if let Shape::Mesh(m) = &bl.shape {
                    mesh_iv.clear();
                    m.column_shadow(xy, t, mesh_iv);
                    for iv in mesh_iv.iter() {
                        f(iv[0], iv[1]);
                    }
                    continue;
                }
                bl.footprint
                    .segment_inside(xy, [t[0], t[1]], intervals, crossings);
                for iv in intervals.iter() {
                    if iv[1] <= iv[0] {
                        continue;
                    }
                    // s = 1 is the tower itself (a rooftop tower): stay just short of it.
                    let s1 = iv[1].min(1.0 - 1e-9);
                    let l = |s: f64| (bl.z_min - s * tz) / (1.0 - s);
                    let u = |s: f64| (bl.z_max - s * tz) / (1.0 - s);
                    f(l(iv[0]).min(l(s1)), u(iv[0]).max(u(s1)));
                }
            }
            false
        });
    }

    /// Buildings whose bounding box overlaps `[x0, y0, x1, y1]`, each once, into `out`.
    pub fn candidates(&self, bbox: [f64; 4], out: &mut Vec<usize>) {
        out.clear();
        let (i0, j0) = self.cell_of(bbox[0], bbox[1]);
        let (i1, j1) = self.cell_of(bbox[2], bbox[3]);
        let (i0, i1) = (i0.max(0), i1.min(self.nx as i64 - 1));
        let (j0, j1) = (j0.max(0), j1.min(self.ny as i64 - 1));
        for i in i0..=i1 {
            for j in j0..=j1 {
                out.extend(
                    self.cells[(i as usize) * self.ny + j as usize]
                        .iter()
                        .map(|&b| b as usize),
                );
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}
