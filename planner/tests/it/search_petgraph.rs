//! petgraph's A*/Dijkstra over the implicit grid graph answers as the flat search does: the same cost
//! (paths may differ among ties) and the same reachability, on random box cities and on the Delft map.
#![allow(clippy::unwrap_used)]

use planner::config::PlannerConfig;
use planner::grid::Grid;
use planner::index::{BuildingIndex, Scratch};
use planner::map::Map;
use planner::search::{self, Heuristic, Path, Space};
use planner::search_petgraph;
use planner::table::{self, Transmitter};
use rand::{Rng, SeedableRng};

const HEURISTICS: [Heuristic; 3] = [Heuristic::Zero, Heuristic::StraightLine, Heuristic::Grid26];

fn boxes(text: &str, tag: usize) -> Map {
    // Unique per call: tests run in parallel in one process and may pass the same tag.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let p = std::env::temp_dir().join(format!(
        "cellnav_search_petgraph_{}_{tag}_{n}.json",
        std::process::id()
    ));
    std::fs::write(&p, text).unwrap();
    let m = Map::load(&p, None).unwrap();
    let _ = std::fs::remove_file(&p);
    m
}

/// A path is a chain of usable nodes joined by clear steps whose lengths add up to its cost.
fn check_path(space: &Space, p: &Path, a: usize, b: usize) {
    assert_eq!((p.nodes[0], *p.nodes.last().unwrap()), (a, b));
    let mut s = Scratch::default();
    let mut len = 0.0;
    for w in p.nodes.windows(2) {
        assert!(space.usable[w[0]] && space.usable[w[1]]);
        let step = space
            .grid
            .neighbours(w[0])
            .find(|&(v, _)| v == w[1])
            .expect("consecutive nodes are neighbours");
        assert!(space.step_clear(w[0], w[1], &mut s));
        len += step.1;
    }
    assert!((len - p.length_m).abs() <= 1e-9 * len.max(1.0));
}

/// Compares both petgraph variants with the flat search for every heuristic; true if `b` is reachable.
fn compare(space: &Space, a: usize, b: usize) -> bool {
    let flat = search::shortest(space, a, b, Heuristic::Zero);
    for h in HEURISTICS {
        let f = search::shortest(space, a, b, h);
        assert_eq!(f.is_some(), flat.is_some());
        for prune in [true, false] {
            let p = search_petgraph::shortest(space, a, b, h, prune);
            assert_eq!(
                p.is_some(),
                f.is_some(),
                "{h:?} prune {prune}: reachability"
            );
            if let (Some(f), Some(p)) = (&f, &p) {
                assert!(
                    (f.length_m - p.length_m).abs() <= 1e-9 * f.length_m.max(1.0),
                    "{h:?} prune {prune}: flat {} vs petgraph {}",
                    f.length_m,
                    p.length_m
                );
                check_path(space, p, a, b);
            }
        }
    }
    flat.is_some()
}

#[test]
fn petgraph_matches_flat_search_on_random_box_cities() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(27);
    let (mut reached, mut unreached) = (0, 0);
    for t in 0..30 {
        let bx: Vec<String> = (0..6)
            .map(|_| {
                let (x, y) = (rng.gen_range(0.0..40.0), rng.gen_range(0.0..40.0));
                let (w, d, h) = (
                    rng.gen_range(2.0..12.0),
                    rng.gen_range(2.0..12.0),
                    rng.gen_range(3.0..20.0),
                );
                format!(
                    "{{\"min\": [{x}, {y}, 0], \"max\": [{}, {}, {h}]}}",
                    x + w,
                    y + d
                )
            })
            .collect();
        let m = boxes(&format!("{{\"boxes\": [{}]}}", bx.join(",")), t);
        let idx = BuildingIndex::new(&m.buildings);
        let grid = Grid::new([0.0, 0.0, 0.0, 50.0, 50.0, 20.0], 2.0).unwrap();
        let keep = rng.gen_range(0.3..0.95);
        let mut usable: Vec<bool> = (0..grid.len())
            .map(|i| m.building_at(grid.point(i)).is_none() && rng.gen_bool(keep))
            .collect();
        let pick = |rng: &mut rand::rngs::StdRng, usable: &[bool]| loop {
            let i = rng.gen_range(0..grid.len());
            if usable[i] {
                break i;
            }
        };
        let queries: Vec<(usize, usize)> = (0..2)
            .map(|_| (pick(&mut rng, &usable), pick(&mut rng, &usable)))
            .collect();
        for &(a, b) in &queries {
            let space = Space::new(&grid, &usable, &m.buildings, &idx);
            if compare(&space, a, b) {
                reached += 1;
            } else {
                unreached += 1;
            }
        }
        // A target walled in by unusable neighbours: both searches must exhaust the start's region.
        let (a, b) = queries[0];
        let ring: Vec<usize> = grid.neighbours(b).map(|(v, _)| v).collect();
        if !ring.contains(&a) && a != b {
            for v in ring {
                usable[v] = false;
            }
            let space = Space::new(&grid, &usable, &m.buildings, &idx);
            assert!(!compare(&space, a, b));
            unreached += 1;
        }
    }
    assert!(
        reached > 20 && unreached > 3,
        "{reached} reached, {unreached} not"
    );
}

#[test]
fn petgraph_matches_flat_search_on_delft() {
    let Some(shared) = crate::common::shared() else {
        return;
    };
    let p = shared.join("maps").join("delft.city.json");
    let m = Map::load(&p, None).unwrap();
    let idx = BuildingIndex::new(&m.buildings);
    // The Delft towers of the Delft tests; a central 240 x 160 m block at 2 m over 0..30 m.
    let towers: Vec<Transmitter> = crate::common::delft_towers();
    let grid = Grid::new([-120.0, -80.0, 0.0, 120.0, 80.0, 30.0], 2.0).unwrap();
    let t = table::build(&m.buildings, &idx, grid, &towers, &PlannerConfig::default()).unwrap();
    let free: Vec<bool> = t.state.iter().map(|s| s & table::INSIDE == 0).collect();
    let feasible: Vec<bool> = t.state.iter().map(|s| s & table::FEASIBLE != 0).collect();
    let mut rng = rand::rngs::StdRng::seed_from_u64(6);
    let mut reached = 0;
    for usable in [&free, &feasible] {
        let space = Space::new(&grid, usable, &m.buildings, &idx);
        let cands: Vec<usize> = (0..grid.len()).filter(|&i| usable[i]).collect();
        for _ in 0..4 {
            let a = cands[rng.gen_range(0..cands.len())];
            let b = cands[rng.gen_range(0..cands.len())];
            reached += compare(&space, a, b) as usize;
        }
    }
    assert!(reached >= 4, "{reached}");
}
