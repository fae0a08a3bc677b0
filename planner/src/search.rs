//! Shortest paths over the grid's feasible points with implicit 26-neighbours (no edge list): Dijkstra as in
//! the paper and A* with the straight-line heuristic (consistent, so it returns the same cost).

use crate::building::{norm, sub, Building};
use crate::grid::Grid;
use crate::index::{BuildingIndex, Scratch};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// The result of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pub nodes: Vec<usize>,
    pub length_m: f64,
    /// Nodes settled (popped for the first time).
    pub settled: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    f: f64,
    g: f64,
    node: u32,
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on f; ties to the larger g (deeper) first, which settles fewer nodes in A*.
        o.f.total_cmp(&self.f).then(self.g.total_cmp(&o.g))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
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
        let mut cand = Vec::new();
        let near_top = (0..grid.columns())
            .map(|c| {
                let xy = grid.column_xy(c);
                let r = grid.res;
                index.candidates([xy[0] - r, xy[1] - r, xy[0] + r, xy[1] + r], &mut cand);
                // Only buildings whose box reaches the square a step from this column can sweep through.
                cand.iter()
                    .filter(|&&b| {
                        let bb = buildings[b].footprint.bbox;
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
        let ca = a / self.grid.n[2];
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

/// Dijkstra (`Heuristic::Zero`) or A* from `start` to `goal` over usable nodes.
pub fn shortest(space: &Space, start: usize, goal: usize, heuristic: Heuristic) -> Option<Path> {
    let g = space.grid;
    let n = g.len();
    if start >= n || goal >= n || !space.usable[start] || !space.usable[goal] {
        return None;
    }
    let mut dist = vec![f64::INFINITY; n];
    let mut parent = vec![u32::MAX; n];
    let mut done = vec![false; n];
    let mut heap = BinaryHeap::new();
    let goal_p = g.point(goal);
    let h = |i: usize| match heuristic {
        Heuristic::Zero => 0.0,
        Heuristic::StraightLine => norm(sub(g.point(i), goal_p)),
        Heuristic::Grid26 => {
            let p = g.point(i);
            let mut d = [
                (p[0] - goal_p[0]).abs(),
                (p[1] - goal_p[1]).abs(),
                (p[2] - goal_p[2]).abs(),
            ];
            d.sort_by(f64::total_cmp);
            // Slightly below exact so rounding never makes it exceed the true grid distance.
            (d[0] * 3f64.sqrt() + (d[1] - d[0]) * 2f64.sqrt() + (d[2] - d[1])) * (1.0 - 1e-12)
        }
    };
    let mut s = Scratch::default();
    dist[start] = 0.0;
    heap.push(Entry {
        f: h(start),
        g: 0.0,
        node: start as u32,
    });
    let mut settled = 0;
    while let Some(Entry { g: gu, node, .. }) = heap.pop() {
        let u = node as usize;
        if done[u] || gu > dist[u] {
            continue;
        }
        done[u] = true;
        settled += 1;
        if u == goal {
            break;
        }
        for (v, len) in g.neighbours(u) {
            if !space.usable[v] || done[v] {
                continue;
            }
            let nd = gu + len;
            if nd < dist[v] && space.step_clear(u, v, &mut s) {
                dist[v] = nd;
                parent[v] = u as u32;
                heap.push(Entry {
                    f: nd + h(v),
                    g: nd,
                    node: v as u32,
                });
            }
        }
    }
    if !done[goal] {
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
    let g = space.grid;
    let mut seen = vec![false; g.len()];
    let mut stack = vec![start];
    seen[start] = true;
    let mut s = Scratch::default();
    let mut count = 0;
    while let Some(u) = stack.pop() {
        count += 1;
        for (v, _) in g.neighbours(u) {
            if !seen[v] && space.usable[v] && space.step_clear(u, v, &mut s) {
                seen[v] = true;
                stack.push(v);
            }
        }
    }
    count
}
