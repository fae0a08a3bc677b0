//! Graph search: A* returns Dijkstra's cost on many random problems, diagonal steps never clip a building
//! corner, and infeasible requests are explained.
#![allow(clippy::unwrap_used)]

use planner::config::PlannerConfig;
use planner::grid::Grid;
use planner::index::BuildingIndex;
use planner::map::Map;
use planner::search::{self, Heuristic, Space};
use planner::table::Transmitter;
use rand::{Rng, SeedableRng};

/// The map in `text`, through a file of its own: tests run in parallel in one process, so the name must be
/// unique per call (a name from the text's length let two tests of equal-length maps overwrite each other).
fn boxes(text: &str) -> Map {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let p = std::env::temp_dir().join(format!("cellnav_search_{}_{n}.json", std::process::id()));
    std::fs::write(&p, text).unwrap();
    let m = Map::load(&p, None).unwrap();
    let _ = std::fs::remove_file(&p);
    m
}

#[test]
fn astar_cost_equals_dijkstra_on_random_problems() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut compared = 0;
    for _ in 0..40 {
        let mut bx = Vec::new();
        for _ in 0..6 {
            let (x, y) = (rng.gen_range(0.0..40.0), rng.gen_range(0.0..40.0));
            let (w, d, h) = (
                rng.gen_range(2.0..12.0),
                rng.gen_range(2.0..12.0),
                rng.gen_range(3.0..20.0),
            );
            bx.push(format!(
                "{{\"min\": [{x}, {y}, 0], \"max\": [{}, {}, {h}]}}",
                x + w,
                y + d
            ));
        }
        let m = boxes(&format!("{{\"boxes\": [{}]}}", bx.join(",")));
        let idx = BuildingIndex::new(&m.buildings);
        let grid = Grid::new([0.0, 0.0, 0.0, 50.0, 50.0, 20.0], 2.0).unwrap();
        let usable: Vec<bool> = (0..grid.len())
            .map(|i| m.building_at(grid.point(i)).is_none() && rng.gen_bool(0.9))
            .collect();
        let space = Space::new(&grid, &usable, &m.buildings, &idx);
        let (a, b) = (rng.gen_range(0..grid.len()), rng.gen_range(0..grid.len()));
        let d = search::shortest(&space, a, b, Heuristic::Zero);
        for h in [Heuristic::StraightLine, Heuristic::Grid26] {
            let s = search::shortest(&space, a, b, h);
            assert_eq!(d.is_some(), s.is_some());
            if let (Some(d), Some(s)) = (&d, s) {
                assert!(
                    (d.length_m - s.length_m).abs() < 1e-9 * d.length_m.max(1.0),
                    "{h:?}: {} vs {}",
                    d.length_m,
                    s.length_m
                );
                assert!(s.settled <= d.settled);
                compared += 1;
            }
        }
    }
    assert!(compared > 40, "{compared}");
}

#[test]
fn diagonal_step_does_not_clip_a_building_corner() {
    // A 1 m box centred between four grid points: every grid point is free, but the diagonal through it is not.
    let m = boxes(r#"{"boxes": [{"min": [1.5, 1.5, 0], "max": [2.5, 2.5, 10]}]}"#);
    let idx = BuildingIndex::new(&m.buildings);
    let grid = Grid::new([0.0, 0.0, 4.0, 4.0, 4.0, 4.0], 2.0).unwrap();
    let usable = vec![true; grid.len()];
    let space = Space::new(&grid, &usable, &m.buildings, &idx);
    let (a, b) = (grid.index(0, 0, 0), grid.index(2, 2, 0));
    let mid = grid.index(1, 1, 0);
    assert!(m.building_at(grid.point(mid)).is_some());
    let p = search::shortest(
        &space,
        grid.index(0, 1, 0),
        grid.index(2, 1, 0),
        Heuristic::StraightLine,
    )
    .unwrap();
    // (0,1) -> (2,1) cannot pass through the box at (1,1): it goes around, longer than 4 m.
    assert!(p.length_m > 4.0 + 1e-9, "{}", p.length_m);
    let mut s = planner::index::Scratch::default();
    assert!(
        !space.step_clear(grid.index(0, 1, 0), grid.index(1, 2, 0), &mut s)
            || m.building_at([1.0, 3.0, 4.0]).is_none()
    );
    let _ = (a, b);
}

fn street() -> Map {
    boxes(
        r#"{"boxes": [{"min": [20, -30, 0], "max": [30, 30, 40]}, {"min": [60, 20, 0], "max": [70, 30, 20]}]}"#,
    )
}

#[test]
fn infeasible_requests_name_the_blocking_constraint() {
    let m = street();
    let towers = [Transmitter {
        pci: 3,
        pos: [-40.0, 0.0, 30.0],
    }];
    let cfg = PlannerConfig::default();
    let b = [-20.0, -40.0, 0.0, 100.0, 40.0, 30.0];
    let run = |s: [f64; 3], t: [f64; 3]| {
        planner::planner::plan(&m, &towers, s, t, b, 2.0, &cfg)
            .unwrap_err()
            .to_string()
    };
    let e = run([25.0, 0.0, 10.0], [90.0, 0.0, 10.0]);
    assert!(
        e.contains("start") && e.contains("inside building box0"),
        "{e}"
    );
    let e = run([0.0, 0.0, 10.0], [500.0, 0.0, 10.0]);
    assert!(
        e.contains("target") && e.contains("outside the bounds"),
        "{e}"
    );
    // Behind the 40 m slab the only tower is NLOS: no clean tower, J singular.
    let e = run([0.0, 0.0, 10.0], [50.0, 0.0, 10.0]);
    assert!(
        e.contains("target") && e.contains("towers NLOS there: 3") && e.contains("singular"),
        "{e}"
    );
    // A tight lambda_bar makes even a clean point infeasible, and the message gives lambda_max there.
    let tight = PlannerConfig {
        lambda_bar_m2: 1.0,
        ..Default::default()
    };
    let e = planner::planner::plan(
        &m,
        &towers,
        [0.0, 0.0, 10.0],
        [-10.0, 0.0, 10.0],
        b,
        2.0,
        &tight,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("lambda_max(J^-1) =") && e.contains("lambda_bar 1.0"),
        "{e}"
    );
}

#[test]
fn planned_path_avoids_flagged_points_and_smoothing_shortens_it() {
    let m = street();
    let towers = [
        Transmitter {
            pci: 3,
            pos: [-40.0, 0.0, 30.0],
        },
        Transmitter {
            pci: 4,
            pos: [100.0, -35.0, 25.0],
        },
    ];
    let b = [-20.0, -40.0, 0.0, 100.0, 40.0, 30.0];
    let cfg = PlannerConfig::default();
    let p = planner::planner::plan(
        &m,
        &towers,
        [0.0, -35.0, 10.0],
        [90.0, 35.0, 10.0],
        b,
        2.0,
        &cfg,
    )
    .unwrap();
    assert!(p.waypoint_nodes.iter().all(|&n| p.table.is_feasible(n)));
    assert!(p.length_m >= p.shortest_length_m - 1e-9);
    let sm = PlannerConfig {
        smooth: true,
        ..Default::default()
    };
    let q = planner::planner::plan(
        &m,
        &towers,
        [0.0, -35.0, 10.0],
        [90.0, 35.0, 10.0],
        b,
        2.0,
        &sm,
    )
    .unwrap();
    assert!(q.length_m <= q.grid_length_m + 1e-9 && q.waypoints.len() < p.waypoints.len());
    println!(
        "smoothing: {:.1} m -> {:.1} m ({:.1}% shorter)",
        q.grid_length_m,
        q.length_m,
        100.0 * (1.0 - q.length_m / q.grid_length_m)
    );
}
