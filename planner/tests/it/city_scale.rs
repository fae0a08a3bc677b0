//! City scale: the generated LoD2 city against its own closed form (no free point inside a building, little
//! free space given away, NLOS as an independent ray caster finds it), and the lazy plan against the eager one.

use planner::city_gen::{self, City, CityParams};
use planner::config::{Algorithm, PlannerConfig};
use planner::grid::Grid;
use planner::index::BuildingIndex;
use planner::lazy;
use planner::map::{Frame, Map, SkipCounts};
use planner::planner::plan;
use planner::table::{self, GridTable};

fn city(size_m: f64, buildings: usize, towers: usize, seed: u64) -> City {
    city_gen::generate(&CityParams {
        size_m,
        buildings,
        towers,
        seed,
    })
    .expect("city")
}

fn map_of(c: &City) -> Map {
    Map {
        buildings: c.buildings.clone(),
        frame: Frame::Local,
        skipped: SkipCounts::default(),
    }
}

#[test]
fn generated_city_table_agrees_with_the_closed_form() {
    let c = city(300.0, 225, 10, 5);
    let grid = Grid::new([-150.0, -150.0, 0.0, 150.0, 150.0, 70.0], 2.0).expect("grid");
    let index = BuildingIndex::new(&c.buildings);
    let t = table::build(
        &c.buildings,
        &index,
        grid,
        &c.towers,
        &PlannerConfig::default(),
    )
    .expect("table");
    let (mut free, mut free_inside, mut given_away) = (0usize, 0usize, 0usize);
    let (mut checked, mut agree, mut nlos) = (0usize, 0usize, 0usize);
    let mut near = Vec::new();
    for idx in 0..grid.len() {
        let p = grid.point(idx);
        // Only lots whose box holds the point can contain it (the index only narrows the loop).
        index.candidates([p[0], p[1], p[0], p[1]], &mut near);
        // Strictly inside (1 mm clear of every face): boundary points may go either way.
        let inside = near.iter().any(|&l| c.lots[l].contains(p, 1e-3));
        if t.is_free(idx) {
            free += 1;
            free_inside += usize::from(inside);
        } else if !near.iter().any(|&l| c.lots[l].contains(p, -1e-3)) {
            // Called inside, but outside every solid (with the same 1 mm of slack).
            given_away += 1;
        }
        if idx % 53 != 0 || !t.is_free(idx) {
            continue;
        }
        for (m, tw) in c.towers.iter().enumerate() {
            let hit = c.lots.iter().any(|l| l.segment_hits(p, tw.pos));
            checked += 1;
            nlos += usize::from(hit);
            agree += usize::from(hit == ((t.nlos(idx) >> m) & 1 == 1));
        }
    }
    let rate = agree as f64 / checked as f64;
    eprintln!(
        "generated 300 m: free {free}, free inside {free_inside}, given away {given_away} ({:.4} % of free); \
         NLOS agreement {agree}/{checked} = {rate:.5} ({nlos} NLOS)",
        100.0 * given_away as f64 / free as f64
    );
    assert_eq!(free_inside, 0, "free points inside a building");
    assert!(given_away as f64 <= 0.02 * free as f64, "{given_away}");
    assert!(rate >= 0.98, "{rate}");
    // Not degenerate: both LOS and NLOS occur, some points are inside, some feasible.
    assert!(
        nlos > checked / 20 && nlos < checked - checked / 20,
        "{nlos}/{checked}"
    );
    assert!(free < grid.len() && t.feasible_points() > 0);
}

/// A feasible node near `corner` (x = y), walking the diagonal towards the centre, low heights first.
fn feasible_near(t: &GridTable, corner: f64) -> Option<[f64; 3]> {
    for step in 0..60 {
        let xy = corner * (1.0 - step as f64 / 100.0);
        for z in [8.0, 16.0, 30.0, 50.0] {
            let n = t.grid.nearest([xy, xy, z])?;
            if t.is_feasible(n) {
                return Some(t.grid.point(n));
            }
        }
    }
    None
}

#[test]
fn lazy_plan_equals_eager_plan_on_small_generated_cities() {
    for (seed, algorithm) in [
        (1, Algorithm::AstarGrid),
        (2, Algorithm::Astar),
        (3, Algorithm::Dijkstra),
    ] {
        let c = city(240.0, 144, 5, seed);
        let m = map_of(&c);
        let bounds = [-120.0, -120.0, 0.0, 120.0, 120.0, 60.0];
        let cfg = PlannerConfig {
            algorithm,
            ..Default::default()
        };
        let index = BuildingIndex::new(&m.buildings);
        let full = table::build(
            &m.buildings,
            &index,
            Grid::new(bounds, 2.0).expect("grid"),
            &c.towers,
            &cfg,
        )
        .expect("table");
        let (Some(a), Some(b)) = (feasible_near(&full, -110.0), feasible_near(&full, 110.0)) else {
            panic!("seed {seed}: no feasible ends");
        };
        let eager = plan(&m, &c.towers, a, b, bounds, 2.0, &cfg).expect("eager plan");
        let mut lz =
            lazy::plan_lazy(&m, &index, &c.towers, a, b, bounds, 2.0, &cfg).expect("lazy plan");
        assert_eq!(lz.length_m, eager.length_m, "seed {seed}");
        assert_eq!(lz.waypoint_nodes, eager.waypoint_nodes, "seed {seed}");
        assert_eq!(lz.shortest_length_m, eager.shortest_length_m, "seed {seed}");
        assert_eq!(lz.settled, eager.settled, "seed {seed}");
        // Every label the lazy table made equals the eager table's.
        let mut compared = 0;
        for idx in 0..full.grid.len() {
            if let Some((fl, st)) = lz.table.labelled(idx) {
                assert_eq!(fl, full.flags[idx], "seed {seed} node {idx} flags");
                assert_eq!(st, full.state[idx], "seed {seed} node {idx} state");
                compared += 1;
            }
        }
        // Asking for more labels keeps them equal (a tile labelled after the search).
        let far = full.grid.len() - 1;
        assert_eq!(lz.table.labels(far), (full.flags[far], full.state[far]));
        let cols = lz.table.labelled_columns();
        eprintln!(
            "seed {seed} {algorithm:?}: {:.1} m, {} settled, {compared} labels compared, {cols} of {} columns",
            lz.length_m,
            lz.settled,
            full.grid.columns()
        );
        assert!(compared > 1000);
        // The informed searches label only part of the grid.
        if algorithm != Algorithm::Dijkstra {
            assert!(cols < full.grid.columns(), "{cols}");
        }
    }
}

#[test]
fn lazy_plan_refuses_smoothing_and_names_bad_ends() {
    let c = city(120.0, 36, 3, 9);
    let m = map_of(&c);
    let index = BuildingIndex::new(&m.buildings);
    let bounds = [-60.0, -60.0, 0.0, 60.0, 60.0, 40.0];
    let cfg = PlannerConfig {
        smooth: true,
        ..Default::default()
    };
    let e = lazy::plan_lazy(&m, &index, &c.towers, [0.0; 3], [1.0; 3], bounds, 2.0, &cfg)
        .expect_err("smoothing");
    assert!(e.to_string().contains("--smooth"), "{e}");
    let e = lazy::plan_lazy(
        &m,
        &index,
        &c.towers,
        [500.0, 0.0, 10.0],
        [0.0, 0.0, 10.0],
        bounds,
        2.0,
        &PlannerConfig::default(),
    )
    .expect_err("outside");
    assert!(e.to_string().contains("start"), "{e}");
}

/// The table's multipath bits equal a brute-force pass over every volume's hull (no binning), so binning the
/// hulls by their outline loses none of the columns they meet.
#[test]
fn multipath_bits_equal_every_hull_tested_directly() {
    let c = city(200.0, 100, 5, 11);
    let grid = Grid::new([-100.0, -100.0, 0.0, 100.0, 100.0, 60.0], 2.0).expect("grid");
    let index = BuildingIndex::new(&c.buildings);
    let cfg = PlannerConfig::default();
    let t = table::build(&c.buildings, &index, grid, &c.towers, &cfg).expect("table");
    let faces = table::faces(&c.buildings);
    let (vols, _) = table::volumes(
        &c.buildings,
        &index,
        &faces,
        &c.towers,
        &grid,
        cfg.tau_max_m,
    );
    let (mut checked, mut differ, mut set) = (0usize, 0usize, 0usize);
    for idx in (0..grid.len()).step_by(5) {
        if !t.is_free(idx) {
            continue;
        }
        let p = grid.point(idx);
        let mut want = 0u32;
        for v in &vols {
            if want & (1 << v.tower) == 0 && v.hull.contains(p, 1e-9) {
                want |= 1 << v.tower;
            }
        }
        checked += 1;
        set += usize::from(want != 0);
        differ += usize::from(want != t.multipath(idx));
    }
    eprintln!("multipath: {differ} of {checked} points differ from the direct hull tests ({set} in a hull)");
    assert!(set > checked / 20 && set < checked, "{set}/{checked}");
    // Points on a hull's surface may round either way; nothing more.
    assert!(differ as f64 <= 1e-4 * checked as f64, "{differ}");
}
