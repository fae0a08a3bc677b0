//! NLOS and multipath volumes: the fast table against brute-force per-point labels, the paper's boundary
//! corner formula, degenerate volumes; and on Delft the precision/recall of the hull labels.

#![allow(clippy::unwrap_used)]

use crate::common;

use planner::building::{norm, sub};
use planner::config::{MultipathMode, PlannerConfig};
use planner::exact;
use planner::grid::Grid;
use planner::index::{BuildingIndex, Scratch};
use planner::map::Map;
use planner::table::{self, Transmitter};

/// The map in `text`, through a file of its own: tests run in parallel in one process, so the name must be
/// unique per call (a name from the text's length let two tests of equal-length maps overwrite each other).
fn boxes(text: &str) -> Map {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let p = std::env::temp_dir().join(format!("cellnav_vol_{}_{n}.json", std::process::id()));
    std::fs::write(&p, text).unwrap();
    let m = Map::load(&p, None).unwrap();
    let _ = std::fs::remove_file(&p);
    m
}

fn city() -> Map {
    boxes(
        r#"{"boxes": [{"min": [0, 0, 0], "max": [20, 30, 25]}, {"min": [40, 10, 0], "max": [55, 20, 12]},
        {"min": [-30, 40, 0], "max": [-10, 50, 18]}, {"min": [10, 60, 0], "max": [30, 61, 30]}]}"#,
    )
}

#[test]
fn nlos_table_equals_brute_force_segment_test_on_every_point() {
    let m = city();
    let idx = BuildingIndex::new(&m.buildings);
    // Offset from the box faces so that no grid point sits on a building's boundary (either label is right there).
    let grid = Grid::new([-50.3, -20.7, 0.3, 80.0, 90.0, 40.0], 2.5).unwrap();
    let towers = [
        Transmitter {
            pci: 1,
            pos: [90.0, -30.0, 35.0],
        },
        Transmitter {
            pci: 2,
            pos: [-60.0, 70.0, 20.0],
        },
    ];
    let t = table::build(&m.buildings, &idx, grid, &towers, &PlannerConfig::default()).unwrap();
    let (mut iv, mut sc) = (Vec::new(), Vec::new());
    let (mut n_nlos, mut wrong) = (0, 0);
    for i in 0..grid.len() {
        if !t.is_free(i) {
            continue;
        }
        let p = grid.point(i);
        for (mi, tw) in towers.iter().enumerate() {
            let want = m
                .buildings
                .iter()
                .any(|b| exact::segment_hits(b, p, tw.pos, &mut iv, &mut sc));
            let got = t.nlos(i) >> mi & 1 == 1;
            n_nlos += want as usize;
            if want != got && wrong < 5 {
                println!(
                    "differs at {p:?} tower {}: brute {want} table {got}",
                    tw.pci
                );
            }
            wrong += (want != got) as usize;
        }
    }
    assert!(n_nlos > 1000, "scene must shadow something: {n_nlos}");
    assert_eq!(wrong, 0, "{wrong} of {} labels differ", 2 * t.free_points());
    // Inside-building points are exactly the box interiors.
    let inside = (0..grid.len()).filter(|&i| !t.is_free(i)).count();
    let want = (0..grid.len())
        .filter(|&i| m.building_at(grid.point(i)).is_some())
        .count();
    assert_eq!(inside, want);
}

#[test]
fn boundary_corners_sit_on_tau_max_and_clipped_rays_reach_the_bounds() {
    // A wall at x = 0 facing -x, tower 50 m in front: a = 50.
    let m = boxes(r#"{"boxes": [{"min": [0, -10, 0], "max": [10, 10, 20]}]}"#);
    let idx = BuildingIndex::new(&m.buildings);
    let faces = table::faces(&m.buildings);
    let fi = faces
        .iter()
        .position(|f| f.normal == [-1.0, 0.0, 0.0])
        .unwrap();
    let t = [-50.0, 0.0, 10.0];
    let bounds = ([-200.0, -200.0, 0.0], [200.0, 200.0, 100.0]);
    let tau = 25.0;
    let v = planner::multipath::volume(
        &faces,
        fi,
        0,
        t,
        tau,
        bounds,
        &m.buildings,
        &idx,
        &mut Scratch::default(),
    )
    .unwrap();
    assert_eq!(v.image, [50.0, 0.0, 10.0]);
    assert_eq!(v.clipped, 0);
    // The hull contains a point just in front of the face centre, whose tau = 2 * 1 m = 2 < 25 ...
    assert!(v.hull.contains([-1.0, 0.0, 10.0], 1e-9));
    // The boundary corners lie on the hyperboloid tau = tau_max (for this face at x = -13.33 m, d =
    // 65.81 m along each corner ray); the hull's outer face is the flat plane through them, so it takes in
    // the point on the normal at 13 m (tau = 26 > 25: the hull's over-approximation, which the exact
    // per-point test removes) but not one at 13.5 m.
    assert!(v.hull.contains([-13.0, 0.0, 10.0], 1e-9));
    assert!(!v.hull.contains([-13.5, 0.0, 10.0], 1e-9));
    // Regression (corners on the grid's boundary collapsed): the wall's foot is at z = 0, the bottom of
    // the bounds; a point 1 m up and 10 m out (tau = 19.7 m, reflected at z = 2.5 m on the wall) is in.
    assert!(v.hull.contains([-10.0, 0.0, 1.0], 1e-9));
    // The boundary corner on the normal (cos(phi) = 1: d = a + tau_max / 2) has tau = tau_max exactly.
    let p = [-12.5, 0.0, 10.0];
    assert!((norm(sub(v.image, p)) - norm(sub(t, p)) - tau).abs() < 1e-9);
    // tau_max above 2a: every ray's denominator <= 0, all boundary corners clipped at the bounds.
    let v = planner::multipath::volume(
        &faces,
        fi,
        0,
        t,
        150.0,
        bounds,
        &m.buildings,
        &idx,
        &mut Scratch::default(),
    )
    .unwrap();
    assert_eq!(v.clipped, 4);
    assert!(v.hull.bbox_min[0] <= -199.0, "{:?}", v.hull.bbox_min);
}

/// Regression (the replay's campus with the tower on a 45 m mast): a wall whose centre lies in another
/// building's shadow but whose upper part the tower sees was called hidden, so it got no multipath volume,
/// and the planned route flew 8 m off it through 6-16 m of real bias. A wholly shadowed wall stays hidden.
#[test]
fn a_wall_half_in_a_shadow_still_gets_its_volume() {
    // The reflecting wall: x = 0, facing -x, 0-20 m tall. A screen at x = -32..-30, 14 m tall, between
    // it and the tower at 14 m: the ray to the wall's centre (z = 10) passes the screen at z = 12.4-12.6,
    // under its top; the ray to the wall's top (z = 20) at z = 16.2-16.4, over it.
    let m = boxes(
        r#"{"boxes": [{"min": [0, -10, 0], "max": [10, 10, 20]}, {"min": [-32, -40, 0], "max": [-30, 40, 14]}]}"#,
    );
    let idx = BuildingIndex::new(&m.buildings);
    let faces = table::faces(&m.buildings);
    let fi = faces
        .iter()
        .position(|f| f.normal == [-1.0, 0.0, 0.0] && f.corners.iter().all(|c| c[0] == 0.0))
        .unwrap();
    let bounds = ([-200.0, -200.0, 0.0], [200.0, 200.0, 100.0]);
    let vol = |t: [f64; 3]| {
        planner::multipath::volume(
            &faces,
            fi,
            0,
            t,
            25.0,
            bounds,
            &m.buildings,
            &idx,
            &mut Scratch::default(),
        )
    };
    let v = vol([-50.0, 0.0, 14.0]).unwrap();
    assert!(v.hull.contains([-5.0, 0.0, 18.0], 1e-9));
    // Tower at 8 m: the ray to the wall's top passes the screen at z = 12.1-12.8 < 14: none of it is seen.
    assert!(matches!(
        vol([-50.0, 0.0, 8.0]),
        Err(planner::multipath::NoVolume::Hidden)
    ));
}

#[test]
fn tiny_tau_max_and_grazing_towers_do_not_panic() {
    let m = city();
    let idx = BuildingIndex::new(&m.buildings);
    let grid = Grid::new([-50.0, -20.0, 0.0, 80.0, 90.0, 40.0], 5.0).unwrap();
    for (tau, tpos) in [
        (1e-9, [90.0, -30.0, 35.0]),
        (25.0, [20.0, -40.0, 12.5]),
        (25.0, [70.0, 15.0, 0.0]),
    ] {
        let cfg = PlannerConfig {
            tau_max_m: tau,
            ..Default::default()
        };
        let t = table::build(
            &m.buildings,
            &idx,
            grid,
            &[Transmitter { pci: 7, pos: tpos }],
            &cfg,
        )
        .unwrap();
        assert_eq!(
            t.stats.faces,
            t.stats.volumes + t.stats.back_facing + t.stats.hidden + t.stats.degenerate
        );
    }
}

#[test]
fn tower_inside_building_is_refused_by_name() {
    let m = city();
    let idx = BuildingIndex::new(&m.buildings);
    let grid = Grid::new([-50.0, -20.0, 0.0, 80.0, 90.0, 40.0], 5.0).unwrap();
    let e = table::build(
        &m.buildings,
        &idx,
        grid,
        &[Transmitter {
            pci: 9,
            pos: [5.0, 5.0, 5.0],
        }],
        &PlannerConfig::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("tower 9") && e.contains("inside building"),
        "{e}"
    );
    let e = Grid::new([0.0, 0.0, 0.0, 1e5, 1e5, 1e3], 0.1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("MiB"), "{e}");
}

#[test]
fn delft_hull_labels_against_exact_first_order_labels() {
    let Some(s) = common::shared() else { return };
    let m = Map::load(&s.join("maps/delft.city.json"), None).unwrap();
    let idx = BuildingIndex::new(&m.buildings);
    let grid = Grid::new([-130.0, -100.0, 0.0, 130.0, 100.0, 40.0], 2.0).unwrap();
    let towers = common::delft_towers();
    let faces = table::faces(&m.buildings);
    let mut report = String::new();
    for (mode, blocked_reflections) in [
        (MultipathMode::Hull, false),
        (MultipathMode::HullExact, true),
    ] {
        let cfg = PlannerConfig {
            multipath: mode,
            blocked_reflections,
            ..Default::default()
        };
        let t = table::build(&m.buildings, &idx, grid, &towers, &cfg).unwrap();
        // Sample every 97th free point: ~7 k points x 6 towers of brute force.
        let (mut tp, mut fp, mut fneg) = (0usize, 0usize, 0usize);
        let mut sc = Scratch::default();
        for i in (0..grid.len()).step_by(97).filter(|&i| t.is_free(i)) {
            let p = grid.point(i);
            for (mi, tw) in towers.iter().enumerate() {
                let (_, want) = exact::label(
                    &m.buildings,
                    &faces,
                    &idx,
                    tw.pos,
                    p,
                    0.0,
                    cfg.tau_max_m,
                    true,
                    &mut sc,
                );
                let got = t.multipath(i) >> mi & 1 == 1;
                match (got, want) {
                    (true, true) => tp += 1,
                    (true, false) => fp += 1,
                    (false, true) => fneg += 1,
                    _ => {}
                }
            }
        }
        let precision = tp as f64 / (tp + fp).max(1) as f64;
        let recall = tp as f64 / (tp + fneg).max(1) as f64;
        report += &format!(
            "{mode:?}: precision {:.1}% recall {:.1}% (tp {tp} fp {fp} fn {fneg}); ",
            100.0 * precision,
            100.0 * recall
        );
        assert!(tp > 100, "{report}");
        if mode == MultipathMode::HullExact {
            // Inside the hull the exact test is the truth, so no false positive remains; the misses are
            // points the paper's hull leaves out.
            assert!(precision > 0.95, "{report}");
        } else {
            assert!(precision > 0.3 && recall > 0.3, "{report}");
        }
    }
    println!("{report}");
}
