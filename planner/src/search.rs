//! Shortest paths over the grid's feasible points with implicit 26-neighbours (no edge list): Dijkstra as in
//! the paper and A* with the straight-line heuristic (consistent, so it returns the same cost).

use crate::building::{norm, sub, Building, V3};
use crate::grid::Grid;
use crate::heap::IndexedHeap;
use crate::index::{BuildingIndex, Scratch};
use rayon::prelude::*;

/// The result of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pub nodes: Vec<usize>,
    pub length_m: f64,
    /// Nodes settled (popped for the first time).
    pub settled: usize,
}

/// The search space: which nodes may be used, and the building test for steps.
#[derive(Debug)]
pub struct Space<'a> {
    pub grid: &'a Grid,
    /// Usable nodes.
    pub usable: &'a [bool],
    pub buildings: &'a [Building],
    pub index: &'a BuildingIndex,
    /// Per column: highest roof within one cell around it; steps entirely above it need no building test.
    pub near_top: Vec<f64>,
}

impl<'a> Space<'a> {
    pub fn new(
        grid: &'a Grid,
        usable: &'a [bool],
        buildings: &'a [Building],
        index: &'a BuildingIndex,
    ) -> Space<'a> {
        // In parallel: one index query per column, a million of them over 2 x 2 km at 2 m.
        let near_top = (0..grid.columns())
            .into_par_iter()
            .map_init(Vec::new, |cand, c| {
                let xy = grid.column_xy(c);
                let r = grid.res;
                index.candidates([xy[0] - r, xy[1] - r, xy[0] + r, xy[1] + r], cand);
                // Only buildings whose box reaches the square a step from this column can sweep through.
                cand.iter()
                    .filter(|&&b| {
                        let bb = buildings[b].bbox2();
                        bb[0] <= xy[0] + r
                            && bb[2] >= xy[0] - r
                            && bb[1] <= xy[1] + r
                            && bb[3] >= xy[1] - r
                    })
                    .map(|&b| buildings[b].z_max)
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .collect();
        Space {
            grid,
            usable,
            buildings,
            index,
            near_top,
        }
    }

    /// True if the straight step a -> b stays outside every building (diagonals must not clip corners).
    pub fn step_clear(&self, a: usize, b: usize, s: &mut Scratch) -> bool {
        let (pa, pb) = (self.grid.point(a), self.grid.point(b));
        self.step_clear_at(a / self.grid.n[2], pa, pb, s)
    }

    /// `step_clear` with the step's end points and the column `ca` of its start already known.
    pub(crate) fn step_clear_at(&self, ca: usize, pa: V3, pb: V3, s: &mut Scratch) -> bool {
        if pa[2].min(pb[2]) > self.near_top[ca] {
            return true;
        }
        !self.index.segment_blocked(self.buildings, pa, pb, s)
    }
}

/// The A* heuristic (both consistent, so A* returns Dijkstra's cost).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heuristic {
    /// None: Dijkstra.
    Zero,
    /// Straight-line distance (SPEC 5).
    StraightLine,
    /// Free-space 26-neighbour grid distance: sqrt(3) d3 + sqrt(2) (d2 - d3) + (d1 - d2) with the axis
    /// distances sorted d1 >= d2 >= d3. Exact without obstacles, so A* settles far fewer nodes.
    Grid26,
}

impl Heuristic {
    /// The estimate from `p` to `goal` in metres.
    pub fn estimate(self, p: V3, goal: V3) -> f64 {
        match self {
            Heuristic::Zero => 0.0,
            Heuristic::StraightLine => norm(sub(p, goal)),
            Heuristic::Grid26 => {
                let mut d = [
                    (p[0] - goal[0]).abs(),
                    (p[1] - goal[1]).abs(),
                    (p[2] - goal[2]).abs(),
                ];
                d.sort_by(f64::total_cmp);
                // Slightly below exact so rounding never makes it exceed the true grid distance.
                (d[0] * 3f64.sqrt() + (d[1] - d[0]) * 2f64.sqrt() + (d[2] - d[1])) * (1.0 - 1e-12)
            }
        }
    }
}

/// Node state in a search: not asked yet (lazy labelling), usable and not settled, settled or unusable.
const UNKNOWN: u8 = 0;
const OPEN: u8 = 1;
const CLOSED: u8 = 2;

/// Dijkstra (`Heuristic::Zero`) or A* from `start` to `goal` over usable nodes.
pub fn shortest(space: &Space, start: usize, goal: usize, heuristic: Heuristic) -> Option<Path> {
    let open = space
        .usable
        .iter()
        .map(|&u| if u { OPEN } else { CLOSED })
        .collect();
    // Every node's state is known up front, so the oracle is never asked.
    search(space, start, goal, heuristic, open, |v| space.usable[v])
}

/// As [`shortest`], with `usable(node)` asked the first time the search reaches a node instead of
/// `space.usable` (which is ignored): the lazy table labels only what is reached. Same answers, same order of
/// expansion, hence the same path as [`shortest`] over the same usable set.
pub fn shortest_lazy(
    space: &Space,
    start: usize,
    goal: usize,
    heuristic: Heuristic,
    usable: impl FnMut(usize) -> bool,
) -> Option<Path> {
    search(
        space,
        start,
        goal,
        heuristic,
        vec![UNKNOWN; space.grid.len()],
        usable,
    )
}

fn search(
    space: &Space,
    start: usize,
    goal: usize,
    heuristic: Heuristic,
    mut open: Vec<u8>,
    mut usable: impl FnMut(usize) -> bool,
) -> Option<Path> {
    let g = space.grid;
    let n = g.len();
    if start >= n || goal >= n || !usable(start) || !usable(goal) {
        return None;
    }
    let mut dist = vec![f64::INFINITY; n];
    let mut parent = vec![u32::MAX; n];
    let mut heap = IndexedHeap::new(n);
    let goal_p = g.point(goal);
    let h = |p: V3| heuristic.estimate(p, goal_p);
    let mut s = Scratch::default();
    dist[start] = 0.0;
    heap.push_or_decrease(start, h(g.point(start)), 0.0);
    let mut settled = 0;
    // The 26 steps as index offsets, lengths and displacements in metres, computed once.
    let (s1, s0) = (g.n[2] as isize, (g.n[1] * g.n[2]) as isize);
    let steps: Vec<(isize, f64, V3, [isize; 3])> = crate::grid::NEIGHBOUR_STEPS
        .iter()
        .map(|&(di, dj, dk, len)| {
            let d = [di as f64 * g.res, dj as f64 * g.res, dk as f64 * g.res];
            (di * s0 + dj * s1 + dk, len * g.res, d, [di, dj, dk])
        })
        .collect();
    let mut settled_goal = false;
    while let Some((u, _, gu)) = heap.pop() {
        open[u] = CLOSED;
        settled += 1;
        if u == goal {
            settled_goal = true;
            break;
        }
        let ijk = g.ijk(u);
        let pu = g.point_ijk(ijk[0], ijk[1], ijk[2]);
        let cu = u / g.n[2];
        let interior = (0..3).all(|a| ijk[a] >= 1 && ijk[a] + 1 < g.n[a]);
        for &(off, len, d, di) in &steps {
            if !interior
                && !(0..3).all(|a| ijk[a].checked_add_signed(di[a]).is_some_and(|c| c < g.n[a]))
            {
                continue;
            }
            // In range: interior, or checked just above.
            let v = u.wrapping_add_signed(off);
            if open[v] == UNKNOWN {
                open[v] = if usable(v) { OPEN } else { CLOSED };
            }
            if open[v] != OPEN {
                continue;
            }
            let nd = gu + len;
            if nd >= dist[v] {
                continue;
            }
            let pv = [pu[0] + d[0], pu[1] + d[1], pu[2] + d[2]];
            if space.step_clear_at(cu, pu, pv, &mut s) {
                dist[v] = nd;
                parent[v] = u as u32;
                heap.push_or_decrease(v, nd + h(pv), nd);
            }
        }
    }
    if !settled_goal {
        return None;
    }
    let mut nodes = vec![goal];
    let mut c = goal;
    while c != start {
        c = parent[c] as usize;
        nodes.push(c);
    }
    nodes.reverse();
    Some(Path {
        nodes,
        length_m: dist[goal],
        settled,
    })
}

/// Nodes reachable from `start` (for the "unreachable" explanation).
pub fn reachable_count(space: &Space, start: usize) -> usize {
    reachable_count_by(space, start, |v| space.usable[v])
}

/// As [`reachable_count`], asking `usable(node)` instead of reading `space.usable` (lazy labelling).
pub fn reachable_count_by(
    space: &Space,
    start: usize,
    mut usable: impl FnMut(usize) -> bool,
) -> usize {
    let g = space.grid;
    let mut seen = vec![false; g.len()];
    let mut stack = vec![start];
    seen[start] = true;
    let mut s = Scratch::default();
    let mut count = 0;
    while let Some(u) = stack.pop() {
        count += 1;
        for (v, _) in g.neighbours(u) {
            if !seen[v] && usable(v) && space.step_clear(u, v, &mut s) {
                seen[v] = true;
                stack.push(v);
            }
        }
    }
    count
}
