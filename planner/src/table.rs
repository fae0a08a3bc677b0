//! The paper's Algorithm 1 table over the grid: per point the `nlos[m]` and `multipath[m]` flags, whether
//! it is inside a building, and whether it is feasible; built column by column in parallel (rayon).

use crate::building::{dot, norm, sub, Building, Face, V3};
use crate::config::{MultipathMode, PlannerConfig};
use crate::error::{Error, Result};
use crate::feasibility;
use crate::grid::Grid;
use crate::index::{BuildingIndex, Scratch};
use crate::multipath::{self, NoVolume, Volume};
use rayon::prelude::*;

/// Most towers a table holds (two 32-bit halves of a u64 per point).
pub const MAX_TOWERS: usize = 32;
/// Point state bit: inside a building (not a grid point of the configuration space).
pub const INSIDE: u8 = 1;
/// Point state bit: feasible (free and meets the uncertainty constraint).
pub const FEASIBLE: u8 = 2;
/// Width of the hull bins, in grid columns: ~8 m at 2 m resolution. 16 m bins left each Munich column
/// testing many hulls that miss it (the hull tests were ~23 % of the labelling, perf); 4 m bins were within
/// the noise of 8 m on Munich (+0-4 %) and added 135 MiB and ~0.7 s of binning to the 2 x 2 km lazy plan
/// (`cargo bench --bench planner_city`, 2026-12-24).
const BIN_COLS: usize = 4;
/// Hull test tolerance, metres: points on a hull's surface count as inside.
const HULL_TOL_M: f64 = 1e-9;

/// A cell tower as the table sees it: the transmitter (PCI, position in the map's local frame) its
/// shadow and multipath volumes are cast from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transmitter {
    pub pci: u16,
    pub pos: V3,
}

/// Counts that describe how the volumes came out.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct VolumeStats {
    pub faces: usize,
    pub volumes: usize,
    pub back_facing: usize,
    pub hidden: usize,
    pub degenerate: usize,
    pub clipped_corners: usize,
}

/// The populated table on the planner's grid: per grid point, the NLOS and multipath flags of every
/// transmitter (the navigator reads the same table as rows: `navigator::table::RowTable`).
#[derive(Debug, Clone)]
pub struct GridTable {
    pub grid: Grid,
    pub towers: Vec<Transmitter>,
    /// Bit m: NLOS for tower m; bit 32 + m: multipath for tower m.
    pub flags: Vec<u64>,
    pub state: Vec<u8>,
    pub stats: VolumeStats,
}

impl GridTable {
    pub fn nlos(&self, idx: usize) -> u32 {
        self.flags[idx] as u32
    }
    pub fn multipath(&self, idx: usize) -> u32 {
        (self.flags[idx] >> 32) as u32
    }
    pub fn clean(&self, idx: usize) -> u32 {
        let all = if self.towers.len() == 32 {
            u32::MAX
        } else {
            (1u32 << self.towers.len()) - 1
        };
        !(self.nlos(idx) | self.multipath(idx)) & all
    }
    pub fn is_free(&self, idx: usize) -> bool {
        self.state[idx] & INSIDE == 0
    }
    pub fn is_feasible(&self, idx: usize) -> bool {
        self.state[idx] & FEASIBLE != 0
    }
    pub fn free_points(&self) -> usize {
        self.state.iter().filter(|s| **s & INSIDE == 0).count()
    }
    pub fn feasible_points(&self) -> usize {
        self.state.iter().filter(|s| **s & FEASIBLE != 0).count()
    }
}

/// Checks the towers: finite, at most [`MAX_TOWERS`], none inside a building.
pub fn check_towers(towers: &[Transmitter], buildings: &[Building]) -> Result<()> {
    if towers.is_empty() || towers.len() > MAX_TOWERS {
        return Err(Error::invalid(
            "--towers",
            format!("{} towers; need 1 to {MAX_TOWERS}", towers.len()),
        ));
    }
    for t in towers {
        if t.pos.iter().any(|c| !c.is_finite()) {
            return Err(Error::invalid(
                "--towers",
                format!("tower {} has a non-finite position", t.pci),
            ));
        }
        if let Some(b) = buildings.iter().find(|b| b.contains(t.pos)) {
            return Err(Error::invalid(
                "--towers",
                format!(
                    "tower {} at ({:.1}, {:.1}, {:.1}) is inside building {}",
                    t.pci, t.pos[0], t.pos[1], t.pos[2], b.id
                ),
            ));
        }
    }
    Ok(())
}

/// All reflecting faces of the map.
pub fn faces(buildings: &[Building]) -> Vec<Face> {
    buildings
        .iter()
        .enumerate()
        .flat_map(|(i, b)| b.faces(i))
        .collect()
}

/// Builds every (tower, face) multipath volume.
pub fn volumes(
    buildings: &[Building],
    index: &BuildingIndex,
    faces: &[Face],
    towers: &[Transmitter],
    grid: &Grid,
    tau_max: f64,
) -> (Vec<Volume>, VolumeStats) {
    let bounds = (grid.min, grid.max());
    let pairs: Vec<(usize, usize)> = (0..towers.len())
        .flat_map(|t| (0..faces.len()).map(move |f| (t, f)))
        .collect();
    let results: Vec<std::result::Result<Volume, NoVolume>> = pairs
        .par_iter()
        .map_init(Scratch::default, |s, &(t, f)| {
            multipath::volume(
                faces,
                f,
                t,
                towers[t].pos,
                tau_max,
                bounds,
                buildings,
                index,
                s,
            )
        })
        .collect();
    let mut stats = VolumeStats {
        faces: faces.len(),
        ..Default::default()
    };
    let mut vols = Vec::new();
    for r in results {
        match r {
            Ok(v) => {
                stats.clipped_corners += v.clipped;
                vols.push(v);
            }
            Err(NoVolume::BackFacing) => stats.back_facing += 1,
            Err(NoVolume::Hidden) => stats.hidden += 1,
            Err(NoVolume::Degenerate) => stats.degenerate += 1,
        }
    }
    stats.volumes = vols.len();
    (vols, stats)
}

/// The per-point refinements applied inside a hull (all off = the paper).
#[allow(clippy::too_many_arguments)]
fn keep_in_hull(
    cfg: &PlannerConfig,
    v: &Volume,
    face: &Face,
    building: &Building,
    t: V3,
    p: V3,
    buildings: &[Building],
    index: &BuildingIndex,
    s: &mut Scratch,
) -> bool {
    if let Some(tmin) = cfg.tau_min_m {
        let tau = norm(sub(v.image, p)) - norm(sub(t, p));
        if tau < tmin {
            return false;
        }
    }
    if cfg.multipath == MultipathMode::HullExact || cfg.blocked_reflections {
        let tau_max = if cfg.multipath == MultipathMode::HullExact {
            cfg.tau_max_m
        } else {
            f64::INFINITY
        };
        let check = cfg.blocked_reflections.then_some((buildings, index, s));
        if cfg.multipath == MultipathMode::HullExact {
            return multipath::exact_reflection(face, building, t, p, 0.0, tau_max, check);
        }
        // Blocked-reflection check alone: the legs through the plane point, without requiring it on the face.
        if let Some((bs, idx, s)) = check {
            let (img, a) = multipath::image(face, t);
            let hp = dot(face.normal, sub(p, face.origin));
            if hp > 0.0 && a > 0.0 {
                let q = crate::building::add(p, crate::building::scale(sub(img, p), hp / (hp + a)));
                let q = crate::building::add(
                    q,
                    crate::building::scale(face.normal, multipath::FACE_PROBE_M),
                );
                if idx.segment_blocked(bs, t, q, s) || idx.segment_blocked(bs, q, p, s) {
                    return false;
                }
            }
        }
    }
    true
}

/// The convex outline (counter-clockwise, Andrew's monotone chain) of the points' ground projection, into
/// `out`: one point, a segment there and back, or a polygon.
fn convex_outline(pts: &[V3], out: &mut Vec<[f64; 2]>) {
    let mut p: Vec<[f64; 2]> = pts.iter().map(|q| [q[0], q[1]]).collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    out.clear();
    if p.len() < 3 {
        out.extend(p);
        return;
    }
    let turn = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    for pass in 0..2 {
        let start = out.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while out.len() >= start + 2 && turn(out[out.len() - 2], out[out.len() - 1], q) <= 0.0 {
                out.pop();
            }
            out.push(q);
        }
        // The last point of each chain is the first of the next.
        out.pop();
    }
}

/// The x extent of the convex outline within the strip `y_lo <= y <= y_hi`, if they meet.
fn strip_extent(outline: &[[f64; 2]], y_lo: f64, y_hi: f64) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let n = outline.len();
    for i in 0..n {
        let (a, b) = (outline[i], outline[(i + 1) % n]);
        if (y_lo..=y_hi).contains(&a[1]) {
            lo = lo.min(a[0]);
            hi = hi.max(a[0]);
        }
        for y in [y_lo, y_hi] {
            if (a[1] - y) * (b[1] - y) < 0.0 {
                let x = a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// Per-thread scratch for [`Labeller::label_column`].
#[derive(Debug, Default)]
pub struct ColumnScratch {
    s: Scratch,
    cand: Vec<usize>,
    cross: Vec<(u16, f64)>,
    inside: Vec<[f64; 2]>,
}

/// Everything the labelling of one column needs, prepared once for the whole grid: the faces, the (tower,
/// face) volumes binned by grid column, the towers. The eager [`build`] and the lazy table both label
/// columns through it, so their labels are the same by construction.
#[derive(Debug)]
pub struct Labeller<'a> {
    buildings: &'a [Building],
    index: &'a BuildingIndex,
    pub grid: Grid,
    pub towers: Vec<Transmitter>,
    tower_pos: Vec<V3>,
    cfg: PlannerConfig,
    faces: Vec<Face>,
    vols: Vec<Volume>,
    bins: Vec<Vec<u32>>,
    /// Bins along y (bins are `BIN_COLS` x `BIN_COLS` columns).
    by: usize,
    refined: bool,
    pub stats: VolumeStats,
}

impl<'a> Labeller<'a> {
    /// Validates the configuration and towers, builds every volume and bins the hulls by column.
    pub fn new(
        buildings: &'a [Building],
        index: &'a BuildingIndex,
        grid: Grid,
        towers: &[Transmitter],
        cfg: &PlannerConfig,
    ) -> Result<Labeller<'a>> {
        cfg.validate()?;
        check_towers(towers, buildings)?;
        let faces = faces(buildings);
        let (vols, stats) = volumes(buildings, index, &faces, towers, &grid, cfg.tau_max_m);
        // Bin the hulls by grid column.
        let (bx, by) = (grid.n[0].div_ceil(BIN_COLS), grid.n[1].div_ceil(BIN_COLS));
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bx * by];
        let col_of = |x: f64, k: usize| {
            ((x - grid.min[k]) / grid.res)
                .floor()
                .clamp(0.0, (grid.n[k] - 1) as f64) as usize
        };
        let mut outline = Vec::new();
        for (vi, v) in vols.iter().enumerate() {
            let (h0, h1) = (v.hull.bbox_min, v.hull.bbox_max);
            if h1[0] < grid.min[0]
                || h1[1] < grid.min[1]
                || h0[0] > grid.max()[0] + grid.res
                || h0[1] > grid.max()[1] + grid.res
            {
                continue;
            }
            let (j0, j1) = (
                col_of(h0[1], 1) / BIN_COLS,
                (col_of(h1[1], 1) + 1).min(grid.n[1] - 1) / BIN_COLS,
            );
            convex_outline(&v.hull.points, &mut outline);
            for bj in j0..=j1 {
                // The bin's y strip, one grid step wider on each side than its columns, and the outline's x
                // extent within it (also widened by a step): a superset of the columns the hull can meet.
                let y_lo = grid.min[1] + grid.res * ((bj * BIN_COLS) as f64 - 1.0);
                let y_hi = grid.min[1] + grid.res * ((bj * BIN_COLS + BIN_COLS - 1) as f64 + 1.0);
                let Some((x_lo, x_hi)) = strip_extent(&outline, y_lo, y_hi) else {
                    continue;
                };
                let i0 = col_of(x_lo - grid.res, 0) / BIN_COLS;
                let i1 = (col_of(x_hi + grid.res, 0) + 1).min(grid.n[0] - 1) / BIN_COLS;
                for bi in i0..=i1 {
                    bins[bi * by + bj].push(vi as u32);
                }
            }
        }
        let refined = cfg.tau_min_m.is_some()
            || cfg.multipath == MultipathMode::HullExact
            || cfg.blocked_reflections;
        Ok(Labeller {
            buildings,
            index,
            grid,
            towers: towers.to_vec(),
            tower_pos: towers.iter().map(|t| t.pos).collect(),
            cfg: cfg.clone(),
            faces,
            vols,
            bins,
            by,
            refined,
            stats,
        })
    }

    /// Labels column `col` into its `nz` flags and states (both zeroed by the caller): inside-building
    /// points, NLOS (exact), multipath (hulls + refinements), feasibility.
    pub fn label_column(&self, col: usize, fl: &mut [u64], st: &mut [u8], cs: &mut ColumnScratch) {
        let grid = &self.grid;
        let (buildings, index, towers, cfg) = (self.buildings, self.index, &self.towers, &self.cfg);
        let nz = grid.n[2];
        let ColumnScratch {
            s,
            cand,
            cross,
            inside,
        } = cs;
        let xy = grid.column_xy(col);
        // Inside buildings.
        index.candidates([xy[0], xy[1], xy[0], xy[1]], cand);
        for &b in cand.iter() {
            buildings[b].column_inside(xy, cross, inside);
            for iv in inside.iter() {
                for k in grid.k_range(iv[0], iv[1]) {
                    st[k] |= INSIDE;
                }
            }
        }
        // Obstructed LOS, exact.
        for (m, t) in towers.iter().enumerate() {
            index.column_shadow(buildings, xy, grid.min[2], t.pos, s, |lo, hi| {
                for k in grid.k_range(lo, hi) {
                    fl[k] |= 1u64 << m;
                }
            });
        }
        // Multipath volumes.
        let (i, j) = (col / grid.n[1], col % grid.n[1]);
        let (z_lo, z_hi) = (grid.min[2] - grid.res, grid.min[2] + grid.res * nz as f64);
        // A tower whose multipath bit is already set over the whole column needs no more hulls.
        let mut full = 0u32;
        for &vi in &self.bins[(i / BIN_COLS) * self.by + j / BIN_COLS] {
            let v = &self.vols[vi as usize];
            if full & (1 << v.tower) != 0 {
                continue;
            }
            let Some((lo, hi)) = v
                .hull
                .z_interval_within(xy[0], xy[1], HULL_TOL_M, z_lo, z_hi)
            else {
                continue;
            };
            if !self.refined && grid.k_range(lo, hi) == (0..nz) {
                full |= 1 << v.tower;
            }
            let face = &self.faces[v.face];
            let t = towers[v.tower].pos;
            let bit = 1u64 << (32 + v.tower);
            for k in grid.k_range(lo, hi) {
                if fl[k] & bit != 0 || st[k] & INSIDE != 0 {
                    continue;
                }
                let p = [xy[0], xy[1], grid.min[2] + grid.res * k as f64];
                if keep_in_hull(
                    cfg,
                    v,
                    face,
                    &buildings[face.building],
                    t,
                    p,
                    buildings,
                    index,
                    s,
                ) {
                    fl[k] |= bit;
                }
            }
        }
        // Feasibility.
        let all = if towers.len() == 32 {
            u32::MAX
        } else {
            (1u32 << towers.len()) - 1
        };
        for k in 0..nz {
            if st[k] & INSIDE != 0 {
                continue;
            }
            let clean = !((fl[k] as u32) | ((fl[k] >> 32) as u32)) & all;
            if clean == 0 {
                continue;
            }
            let p = [xy[0], xy[1], grid.min[2] + grid.res * k as f64];
            let j = feasibility::information(
                p,
                &self.tower_pos,
                clean,
                cfg.gnss_sigma_h_m,
                cfg.gnss_sigma_v_m,
                cfg.sigma_cell2_m2,
            );
            if feasibility::feasible(&j, cfg.lambda_bar_m2) {
                st[k] |= FEASIBLE;
            }
        }
    }
}

/// Populates the whole table: every column labelled, in parallel.
pub fn build(
    buildings: &[Building],
    index: &BuildingIndex,
    grid: Grid,
    towers: &[Transmitter],
    cfg: &PlannerConfig,
) -> Result<GridTable> {
    let lab = Labeller::new(buildings, index, grid, towers, cfg)?;
    let nz = grid.n[2];
    let mut flags = vec![0u64; grid.len()];
    let mut state = vec![0u8; grid.len()];
    flags
        .par_chunks_mut(nz)
        .zip(state.par_chunks_mut(nz))
        .enumerate()
        .for_each_init(ColumnScratch::default, |cs, (col, (fl, st))| {
            lab.label_column(col, fl, st, cs)
        });
    Ok(GridTable {
        grid,
        towers: towers.to_vec(),
        flags,
        state,
        stats: lab.stats,
    })
}
