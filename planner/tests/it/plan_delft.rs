//! The refinements measured against the paper's method on Delft: each one only removes multipath labels
//! (a subset of the hull's), so the feasible set grows and the planned route can only get shorter; and
//! any-angle smoothing shortens the grid route. Figures are printed.

#![allow(clippy::unwrap_used)]

use crate::common;

use planner::config::{MultipathMode, PlannerConfig};
use planner::index::BuildingIndex;
use planner::map::Map;
use planner::table::{self, Transmitter};

#[test]
fn delft_refinements_remove_labels_and_never_lengthen_the_route() {
    let Some(s) = common::shared() else { return };
    let m = Map::load(&s.join("maps/delft.city.json"), None).unwrap();
    let towers: Vec<Transmitter> = [
        [-150.0, -110.0, 30.0],
        [150.0, -110.0, 28.0],
        [0.0, 130.0, 30.0],
    ]
    .iter()
    .enumerate()
    .map(|(i, p)| Transmitter {
        pci: 20 + i as u16,
        pos: *p,
    })
    .collect();
    let bounds = [-130.0, -100.0, 0.0, 130.0, 100.0, 24.0];
    let (start, target) = ([-110.0, -80.0, 6.0], [110.0, 80.0, 8.0]);
    let base = PlannerConfig::default();
    let variants = [
        ("paper", base.clone()),
        (
            "tau_min 6 m",
            PlannerConfig {
                tau_min_m: Some(6.0),
                ..base.clone()
            },
        ),
        (
            "exact tau",
            PlannerConfig {
                multipath: MultipathMode::HullExact,
                ..base.clone()
            },
        ),
        (
            "blocked reflections",
            PlannerConfig {
                blocked_reflections: true,
                ..base.clone()
            },
        ),
    ];
    let idx = BuildingIndex::new(&m.buildings);
    let grid = planner::grid::Grid::new(bounds, 2.0).unwrap();
    let paper = table::build(&m.buildings, &idx, grid, &towers, &base).unwrap();
    let paper_plan =
        planner::planner::plan(&m, &towers, start, target, bounds, 2.0, &base).unwrap();
    let mut report = String::new();
    for (name, cfg) in &variants {
        let t = table::build(&m.buildings, &idx, grid, &towers, cfg).unwrap();
        let labels: usize = t
            .flags
            .iter()
            .map(|f| (f >> 32).count_ones() as usize)
            .sum();
        let subset = t
            .flags
            .iter()
            .zip(&paper.flags)
            .all(|(a, b)| (a >> 32) & !(b >> 32) == 0);
        assert!(subset, "{name}: labels outside the paper's hulls");
        assert!(t.feasible_points() >= paper.feasible_points(), "{name}");
        let p = planner::planner::plan(&m, &towers, start, target, bounds, 2.0, cfg).unwrap();
        assert!(
            p.length_m <= paper_plan.length_m + 1e-6,
            "{name}: {} > {}",
            p.length_m,
            paper_plan.length_m
        );
        report += &format!(
            "{name}: {labels} multipath labels, {} feasible, route {:.1} m (shortest {:.1} m); ",
            t.feasible_points(),
            p.length_m,
            p.shortest_length_m
        );
    }
    let sm = PlannerConfig {
        smooth: true,
        ..base
    };
    let q = planner::planner::plan(&m, &towers, start, target, bounds, 2.0, &sm).unwrap();
    assert!(
        q.length_m < q.grid_length_m,
        "smoothing must shorten a staircase grid route"
    );
    report += &format!("smoothing: {:.1} m -> {:.1} m", q.grid_length_m, q.length_m);
    println!("{report}");
}
