//! Labelling on demand: the table's columns are labelled in tiles the first time the search reaches one of
//! their nodes (memoised), so a city-scale grid costs what the search visits, not what the grid holds.

use crate::building::V3;
use crate::config::{Algorithm, PlannerConfig};
use crate::error::{Error, Result};
use crate::grid::Grid;
use crate::index::BuildingIndex;
use crate::map::Map;
use crate::planner::{explain_flags, locate, request_warnings};
use crate::search::{self, Heuristic, Space};
use crate::table::{ColumnScratch, Labeller, Transmitter, VolumeStats, FEASIBLE, INSIDE};
use rayon::prelude::*;
use std::time::Instant;

/// Side of a labelling tile, in grid columns: 4 x 4 columns (8 m at 2 m) give each of two cores 8 columns
/// per batch, while the search's frontier, a few cells wide, wastes little beyond what it reaches.
pub const TILE_COLS: usize = 4;
/// One column to label: its index and its flags and states in the tile's block.
type ColumnJob<'b> = (usize, &'b mut [u64], &'b mut [u8]);
/// No tile slot yet.
const NONE: u32 = u32::MAX;

/// The table, labelled tile by tile on demand. Labels equal [`crate::table::build`]'s (same labeller).
#[derive(Debug)]
pub struct LazyTable<'a> {
    lab: Labeller<'a>,
    /// Tiles along x and y.
    tiles: [usize; 2],
    /// Per tile: its slot in the arenas, or NONE.
    slot: Vec<u32>,
    flags: Vec<u64>,
    state: Vec<u8>,
    /// One scratch per worker thread, kept across tiles (the stamp arrays are one entry per building).
    scratch: Vec<ColumnScratch>,
    labelled_columns: usize,
}

impl<'a> LazyTable<'a> {
    /// Prepares the labeller (volumes, bins); labels nothing yet.
    pub fn new(
        buildings: &'a [crate::building::Building],
        index: &'a BuildingIndex,
        grid: Grid,
        towers: &[Transmitter],
        cfg: &PlannerConfig,
    ) -> Result<LazyTable<'a>> {
        let lab = Labeller::new(buildings, index, grid, towers, cfg)?;
        let tiles = [grid.n[0].div_ceil(TILE_COLS), grid.n[1].div_ceil(TILE_COLS)];
        let workers = rayon::current_num_threads().max(1);
        Ok(LazyTable {
            lab,
            tiles,
            slot: vec![NONE; tiles[0] * tiles[1]],
            flags: Vec::new(),
            state: Vec::new(),
            scratch: (0..workers).map(|_| ColumnScratch::default()).collect(),
            labelled_columns: 0,
        })
    }

    pub fn grid(&self) -> &Grid {
        &self.lab.grid
    }
    pub fn towers(&self) -> &[Transmitter] {
        &self.lab.towers
    }
    pub fn stats(&self) -> &VolumeStats {
        &self.lab.stats
    }
    /// Columns labelled so far (whole tiles, clipped at the grid's edges).
    pub fn labelled_columns(&self) -> usize {
        self.labelled_columns
    }

    /// Where node `idx` lives: (tile, offset of its label inside the tile's block).
    fn locate_node(&self, idx: usize) -> (usize, usize) {
        let g = &self.lab.grid;
        let nz = g.n[2];
        let (col, k) = (idx / nz, idx % nz);
        let (i, j) = (col / g.n[1], col % g.n[1]);
        let tile = (i / TILE_COLS) * self.tiles[1] + j / TILE_COLS;
        let local = (i % TILE_COLS) * TILE_COLS + j % TILE_COLS;
        (tile, local * nz + k)
    }

    /// Labels the tile if it is not yet, its columns split between the worker threads; returns its slot.
    fn ensure(&mut self, tile: usize) -> usize {
        if self.slot[tile] != NONE {
            return self.slot[tile] as usize;
        }
        let g = self.lab.grid;
        let nz = g.n[2];
        let (ti, tj) = (tile / self.tiles[1], tile % self.tiles[1]);
        let block = TILE_COLS * TILE_COLS * nz;
        let slot = self.flags.len() / block;
        let base = slot * block;
        self.flags.resize(base + block, 0);
        self.state.resize(base + block, 0);
        let inside = |local: usize| {
            let (i, j) = (
                ti * TILE_COLS + local / TILE_COLS,
                tj * TILE_COLS + local % TILE_COLS,
            );
            (i < g.n[0] && j < g.n[1]).then_some(i * g.n[1] + j)
        };
        let count = (0..TILE_COLS * TILE_COLS).filter_map(inside).count();
        let workers = self.scratch.len();
        let per = count.div_ceil(workers).max(1);
        let lab = &self.lab;
        // Each worker gets a run of the tile's columns (disjoint slices of the block).
        let mut jobs: Vec<Vec<ColumnJob>> = (0..workers).map(|_| Vec::new()).collect();
        let mut n = 0;
        let cols = self.flags[base..]
            .chunks_mut(nz)
            .zip(self.state[base..].chunks_mut(nz))
            .enumerate();
        for (local, (f, s)) in cols {
            if let Some(c) = inside(local) {
                jobs[(n / per).min(workers - 1)].push((c, f, s));
                n += 1;
            }
        }
        self.scratch
            .par_iter_mut()
            .zip(jobs.into_par_iter())
            .for_each(|(cs, job)| {
                for (c, f, s) in job {
                    lab.label_column(c, f, s, cs);
                }
            });
        self.labelled_columns += count;
        self.slot[tile] = slot as u32;
        slot
    }

    /// The node's flags (bit m NLOS for tower m, bit 32 + m multipath) and state bits, labelling its tile
    /// if needed.
    pub fn labels(&mut self, idx: usize) -> (u64, u8) {
        let (tile, off) = self.locate_node(idx);
        let slot = self.ensure(tile);
        let block = TILE_COLS * TILE_COLS * self.lab.grid.n[2];
        (
            self.flags[slot * block + off],
            self.state[slot * block + off],
        )
    }

    /// The labels if the node's tile has been labelled, without labelling it.
    pub fn labelled(&self, idx: usize) -> Option<(u64, u8)> {
        let (tile, off) = self.locate_node(idx);
        let slot = *self.slot.get(tile)?;
        if slot == NONE {
            return None;
        }
        let block = TILE_COLS * TILE_COLS * self.lab.grid.n[2];
        let i = slot as usize * block + off;
        Some((self.flags[i], self.state[i]))
    }

    pub fn is_free(&mut self, idx: usize) -> bool {
        self.labels(idx).1 & INSIDE == 0
    }
    pub fn is_feasible(&mut self, idx: usize) -> bool {
        self.labels(idx).1 & FEASIBLE != 0
    }
}

/// The result of [`plan_lazy`]: the route and the table as far as the searches labelled it.
#[derive(Debug)]
pub struct LazyPlan<'a> {
    pub table: LazyTable<'a>,
    pub waypoints: Vec<V3>,
    pub waypoint_nodes: Vec<usize>,
    pub length_m: f64,
    pub shortest: Vec<V3>,
    pub shortest_length_m: f64,
    /// Nodes settled by the constrained search.
    pub settled: usize,
    pub timings_s: Vec<(String, f64)>,
    pub warnings: Vec<String>,
}

/// [`crate::planner::plan`] with lazy labelling: the same searches (free-space grid-26 A*, then the
/// configured constrained search) asking each node's labels when they first reach it. Same route, same cost;
/// no smoothing (it needs labels along arbitrary segments: use the eager plan).
#[allow(clippy::too_many_arguments)]
pub fn plan_lazy<'a>(
    map: &'a Map,
    index: &'a BuildingIndex,
    towers: &[Transmitter],
    start: V3,
    target: V3,
    bounds: [f64; 6],
    res: f64,
    cfg: &PlannerConfig,
) -> Result<LazyPlan<'a>> {
    refuse_smoothing(cfg)?;
    let mut timings = Vec::new();
    let t0 = Instant::now();
    let warnings = request_warnings(map, towers, &[("start", start), ("target", target)], bounds);
    let grid = Grid::new(bounds, res)?;
    locate("start", start, &grid, map)?;
    locate("target", target, &grid, map)?;
    let table = LazyTable::new(&map.buildings, index, grid, towers, cfg)?;
    timings.push(("volumes".to_string(), t0.elapsed().as_secs_f64()));
    let mut p = plan_on(table, map, index, start, target, cfg)?;
    timings.append(&mut p.timings_s);
    p.timings_s = timings;
    p.warnings = warnings;
    Ok(p)
}

/// Smoothing needs labels along arbitrary segments, so the whole table: refused with lazy labelling.
fn refuse_smoothing(cfg: &PlannerConfig) -> Result<()> {
    if cfg.smooth {
        return Err(Error::invalid(
            "--smooth",
            "smoothing needs the whole table; not available with lazy labelling",
        ));
    }
    Ok(())
}

/// The searches of [`plan_lazy`] over a lazy table already made (its grid, towers and configuration; `cfg`
/// gives the algorithm). Labels already made are reused.
pub fn plan_on<'a>(
    mut table: LazyTable<'a>,
    map: &'a Map,
    index: &'a BuildingIndex,
    start: V3,
    target: V3,
    cfg: &PlannerConfig,
) -> Result<LazyPlan<'a>> {
    refuse_smoothing(cfg)?;
    let mut timings = Vec::new();
    let grid = *table.grid();
    let si = locate("start", start, &grid, map)?;
    let ti = locate("target", target, &grid, map)?;
    let t0 = Instant::now();
    let space = Space::new(&grid, &[], &map.buildings, index);
    timings.push(("space".to_string(), t0.elapsed().as_secs_f64()));
    for (name, idx) in [("start", si), ("target", ti)] {
        let (fl, st) = table.labels(idx);
        if st & INSIDE != 0 {
            return Err(Error::Infeasible(format!(
                "{name}'s nearest grid point {} is inside a building",
                crate::planner::describe(grid.point(idx))
            )));
        }
        if st & FEASIBLE == 0 {
            return Err(Error::Infeasible(format!(
                "{name} {} is infeasible: {}",
                crate::planner::describe(grid.point(idx)),
                explain_flags(grid.point(idx), table.towers(), fl, cfg)
            )));
        }
    }
    let t1 = Instant::now();
    let shortest = search::shortest_lazy(&space, si, ti, Heuristic::Grid26, |v| table.is_free(v))
        .ok_or_else(|| {
        Error::Infeasible("start and target are not connected even ignoring the constraints".into())
    })?;
    timings.push(("shortest".to_string(), t1.elapsed().as_secs_f64()));
    let t2 = Instant::now();
    let heuristic = match cfg.algorithm {
        Algorithm::Dijkstra => Heuristic::Zero,
        Algorithm::Astar => Heuristic::StraightLine,
        Algorithm::AstarGrid => Heuristic::Grid26,
    };
    let path = search::shortest_lazy(&space, si, ti, heuristic, |v| table.is_feasible(v));
    timings.push((
        format!("{:?}", cfg.algorithm).to_lowercase(),
        t2.elapsed().as_secs_f64(),
    ));
    let Some(path) = path else {
        let reach = search::reachable_count_by(&space, si, |v| table.is_feasible(v));
        return Err(Error::Infeasible(format!(
            "target is unreachable: the feasible region around start holds {reach} feasible points and does not \
             reach the target (lambda_bar {} m^2, tau_max {} m; try a larger --lambda-max or wider --bounds)",
            cfg.lambda_bar_m2, cfg.tau_max_m
        )));
    };
    Ok(LazyPlan {
        waypoints: path.nodes.iter().map(|&n| grid.point(n)).collect(),
        waypoint_nodes: path.nodes.clone(),
        length_m: path.length_m,
        shortest: shortest.nodes.iter().map(|&n| grid.point(n)).collect(),
        shortest_length_m: shortest.length_m,
        settled: path.settled,
        table,
        timings_s: timings,
        warnings: Vec::new(),
    })
}
