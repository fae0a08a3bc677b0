//! The planning request end to end: grid, table, constrained and unconstrained search, optional smoothing,
//! and explanations for requests that cannot be met (which constraint blocks, where).

use crate::building::{norm, sub, V3};
use crate::config::{Algorithm, PlannerConfig};
use crate::error::{Error, Result};
use crate::feasibility;
use crate::grid::Grid;
use crate::index::{BuildingIndex, Scratch};
use crate::map::Map;
use crate::search::{self, Space};
use crate::table::{self, GridTable, Transmitter};
use std::time::Instant;

/// Smoothing samples per grid spacing along a shortcut: every grid cell the segment passes has a sample.
const SMOOTH_SAMPLES_PER_CELL: f64 = 2.0;

/// The result of [`plan`].
#[derive(Debug, Clone)]
pub struct Plan {
    pub table: GridTable,
    /// Planned waypoints (grid points, or smoothed corners) in the local frame.
    pub waypoints: Vec<V3>,
    /// Grid index nearest to each waypoint (for its table row).
    pub waypoint_nodes: Vec<usize>,
    pub length_m: f64,
    /// The unsmoothed grid path's length (equals `length_m` without smoothing).
    pub grid_length_m: f64,
    pub shortest: Vec<V3>,
    pub shortest_length_m: f64,
    pub settled: usize,
    pub timings_s: Vec<(String, f64)>,
    /// Things about the request the user should know (a grid that meets no building, a tower or an end
    /// point below the map's ground), each with its numbers; also logged.
    pub warnings: Vec<String>,
}

/// Warnings about a request that is valid but probably not what was meant: a grid that meets no building
/// (heights in the wrong datum: a 0..60 m grid under a map whose ground is at 310 m), towers, start or
/// target below the map's ground.
pub fn request_warnings(
    map: &Map,
    towers: &[Transmitter],
    ends: &[(&str, V3)],
    bounds: [f64; 6],
) -> Vec<String> {
    let mut out = Vec::new();
    if map.buildings.is_empty() {
        return out;
    }
    let ground = map.ground_m();
    let top = map
        .buildings
        .iter()
        .map(|b| b.z_max)
        .fold(f64::NEG_INFINITY, f64::max);
    let meets = map.buildings.iter().any(|b| {
        let bb = b.bbox2();
        bb[0] <= bounds[3]
            && bb[2] >= bounds[0]
            && bb[1] <= bounds[4]
            && bb[3] >= bounds[1]
            && b.z_min <= bounds[5]
            && b.z_max >= bounds[2]
    });
    if !meets {
        let e = map.extent();
        out.push(format!(
            "the grid ({:.1}..{:.1}, {:.1}..{:.1}, z {:.1}..{:.1} m) meets no building (buildings span {:.1}..{:.1}, {:.1}..{:.1}, z {ground:.1}..{top:.1} m; heights: {})",
            bounds[0],
            bounds[3],
            bounds[1],
            bounds[4],
            bounds[2],
            bounds[5],
            e[0],
            e[3],
            e[1],
            e[4],
            map.vertical_reference()
        ));
    }
    for t in towers {
        if t.pos[2] < ground {
            out.push(format!(
                "tower {} at z = {:.1} m is below the map's ground ({ground:.1} m, its lowest building base)",
                t.pci, t.pos[2]
            ));
        }
    }
    for (name, p) in ends {
        if p[2] < ground {
            out.push(format!(
                "{name} at z = {:.1} m is below the map's ground ({ground:.1} m, its lowest building base)",
                p[2]
            ));
        }
    }
    for w in &out {
        tracing::warn!("{w}");
    }
    out
}

pub(crate) fn describe(p: V3) -> String {
    format!("({:.1}, {:.1}, {:.1})", p[0], p[1], p[2])
}

fn pcis(towers: &[Transmitter], mask: u32) -> String {
    let v: Vec<String> = (0..towers.len())
        .filter(|m| mask & (1 << m) != 0)
        .map(|m| towers[m].pci.to_string())
        .collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(",")
    }
}

/// Why a point cannot be used: names the flagged towers and lambda_max there.
pub fn explain_point(t: &GridTable, idx: usize, cfg: &PlannerConfig) -> String {
    explain_flags(t.grid.point(idx), &t.towers, t.flags[idx], cfg)
}

/// [`explain_point`] from a point's position and flags (bit m NLOS, bit 32 + m multipath).
pub fn explain_flags(p: V3, towers: &[Transmitter], flags: u64, cfg: &PlannerConfig) -> String {
    let all = if towers.len() == 32 {
        u32::MAX
    } else {
        (1u32 << towers.len()) - 1
    };
    let (nlos, multipath) = (flags as u32, (flags >> 32) as u32);
    let clean = !(nlos | multipath) & all;
    let pos: Vec<V3> = towers.iter().map(|x| x.pos).collect();
    let j = feasibility::information(
        p,
        &pos,
        clean,
        cfg.gnss_sigma_h_m,
        cfg.gnss_sigma_v_m,
        cfg.sigma_cell2_m2,
    );
    let lam = match feasibility::lambda_max(&j) {
        Some(l) => format!(
            "lambda_max(J^-1) = {l:.1} m^2 vs lambda_bar {:.1} m^2",
            cfg.lambda_bar_m2
        ),
        None => "no clean tower, so J is singular".into(),
    };
    format!(
        "towers NLOS there: {}; towers in a multipath volume there: {}; clean: {}; {lam}",
        pcis(towers, nlos),
        pcis(towers, multipath),
        pcis(towers, clean)
    )
}

pub(crate) fn locate(name: &str, p: V3, grid: &Grid, map: &Map) -> Result<usize> {
    if let Some(b) = map.building_at(p) {
        return Err(Error::Infeasible(format!(
            "{name} {} is inside building {}",
            describe(p),
            map.buildings[b].id
        )));
    }
    grid.nearest(p).ok_or_else(|| {
        Error::Infeasible(format!(
            "{name} {} is outside the bounds {} .. {}",
            describe(p),
            describe(grid.min),
            describe(grid.max())
        ))
    })
}

/// Plans from `start` to `target` over `bounds` at `res` metres.
pub fn plan(
    map: &Map,
    towers: &[Transmitter],
    start: V3,
    target: V3,
    bounds: [f64; 6],
    res: f64,
    cfg: &PlannerConfig,
) -> Result<Plan> {
    let mut timings = Vec::new();
    let t0 = Instant::now();
    let warnings = request_warnings(map, towers, &[("start", start), ("target", target)], bounds);
    let grid = Grid::new(bounds, res)?;
    let index = BuildingIndex::new(&map.buildings);
    let si = locate("start", start, &grid, map)?;
    let ti = locate("target", target, &grid, map)?;
    let table = table::build(&map.buildings, &index, grid, towers, cfg)?;
    timings.push(("table".to_string(), t0.elapsed().as_secs_f64()));
    for (name, idx) in [("start", si), ("target", ti)] {
        if !table.is_free(idx) {
            return Err(Error::Infeasible(format!(
                "{name}'s nearest grid point {} is inside a building",
                describe(grid.point(idx))
            )));
        }
        if !table.is_feasible(idx) {
            return Err(Error::Infeasible(format!(
                "{name} {} is infeasible: {}",
                describe(grid.point(idx)),
                explain_point(&table, idx, cfg)
            )));
        }
    }
    let t1 = Instant::now();
    let free: Vec<bool> = table.state.iter().map(|s| s & table::INSIDE == 0).collect();
    let free_space = Space::new(&grid, &free, &map.buildings, &index);
    let shortest =
        search::shortest(&free_space, si, ti, search::Heuristic::Grid26).ok_or_else(|| {
            Error::Infeasible(
                "start and target are not connected even ignoring the constraints".into(),
            )
        })?;
    timings.push(("shortest".to_string(), t1.elapsed().as_secs_f64()));
    let t2 = Instant::now();
    let usable: Vec<bool> = table
        .state
        .iter()
        .map(|s| s & table::FEASIBLE != 0)
        .collect();
    let space = Space::new(&grid, &usable, &map.buildings, &index);
    let heuristic = match cfg.algorithm {
        Algorithm::Dijkstra => search::Heuristic::Zero,
        Algorithm::Astar => search::Heuristic::StraightLine,
        Algorithm::AstarGrid => search::Heuristic::Grid26,
    };
    let path = search::shortest(&space, si, ti, heuristic);
    timings.push((
        format!("{:?}", cfg.algorithm).to_lowercase(),
        t2.elapsed().as_secs_f64(),
    ));
    let Some(path) = path else {
        let reach = search::reachable_count(&space, si);
        return Err(Error::Infeasible(format!(
            "target is unreachable: the feasible region around start holds {reach} of {} feasible points and does not \
             reach the target (lambda_bar {} m^2, tau_max {} m; try a larger --lambda-max or wider --bounds)",
            table.feasible_points(),
            cfg.lambda_bar_m2,
            cfg.tau_max_m
        )));
    };
    let grid_pts: Vec<V3> = path.nodes.iter().map(|&n| grid.point(n)).collect();
    let (waypoints, waypoint_nodes) = if cfg.smooth {
        let t3 = Instant::now();
        let w = smooth(&grid_pts, &table, &usable, map, &index);
        timings.push(("smooth".to_string(), t3.elapsed().as_secs_f64()));
        let nodes = w.iter().filter_map(|p| grid.nearest(*p)).collect();
        (w, nodes)
    } else {
        (grid_pts.clone(), path.nodes.clone())
    };
    let length = |w: &[V3]| w.windows(2).map(|s| norm(sub(s[1], s[0]))).sum::<f64>();
    Ok(Plan {
        length_m: length(&waypoints),
        grid_length_m: path.length_m,
        waypoints,
        waypoint_nodes,
        shortest: shortest.nodes.iter().map(|&n| grid.point(n)).collect(),
        shortest_length_m: shortest.length_m,
        settled: path.settled,
        table,
        timings_s: timings,
        warnings,
    })
}

/// True if the straight segment a -> b is clear of buildings and every grid point nearest to a sample on it is
/// feasible.
pub fn segment_feasible(
    a: V3,
    b: V3,
    table: &GridTable,
    usable: &[bool],
    map: &Map,
    index: &BuildingIndex,
    s: &mut Scratch,
) -> bool {
    if index.segment_blocked(&map.buildings, a, b, s) {
        return false;
    }
    let len = norm(sub(b, a));
    let n = ((len / table.grid.res) * SMOOTH_SAMPLES_PER_CELL)
        .ceil()
        .max(1.0) as usize;
    (0..=n).all(|i| {
        let f = i as f64 / n as f64;
        let p = [
            a[0] + f * (b[0] - a[0]),
            a[1] + f * (b[1] - a[1]),
            a[2] + f * (b[2] - a[2]),
        ];
        table.grid.nearest(p).is_some_and(|k| usable[k])
    })
}

/// Any-angle smoothing (greedy string pulling): from each kept waypoint jump to the farthest later waypoint
/// whose straight segment is feasible.
pub fn smooth(
    path: &[V3],
    table: &GridTable,
    usable: &[bool],
    map: &Map,
    index: &BuildingIndex,
) -> Vec<V3> {
    let mut s = Scratch::default();
    let mut out = vec![path[0]];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 && !segment_feasible(path[i], path[j], table, usable, map, index, &mut s) {
            j -= 1;
        }
        out.push(path[j]);
        i = j;
    }
    out
}
