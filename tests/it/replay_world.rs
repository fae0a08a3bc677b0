//! The replay's world when it is not the planner's map (`[world]`): perturbations deterministic per seed,
//! zero perturbation is the map exactly, a building the map lacks still blocks in the world, vegetation
//! attenuates by Weissberger's amount, meshes perturb like the prisms they stand for, bad values refused.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use crate::common;

use ::channel::{Foliage, RayOptions, RayTracer, Vegetation};
use cellnav::replay::map_error::perturb_building;
use cellnav::replay::scenario::{parse, Scenario, DEFAULT_SCENARIO_TOML};
use cellnav::replay::{run, world, Options};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;

fn quiet(_: &str, _: usize, _: usize) {}

fn with_world(table: &str) -> String {
    format!("{DEFAULT_SCENARIO_TOML}\n[world]\n{table}\n")
}

fn scenario(text: &str) -> Scenario {
    Scenario::from_file(parse(text, "test").unwrap(), Path::new(".")).unwrap()
}

#[test]
fn world_draws_are_deterministic_per_seed() {
    let t = "height_sigma_m = 1.0\nshift_sigma_m = 0.5\nmissing_fraction = 0.3\nseed = 5";
    let a = scenario(&with_world(t));
    let b = scenario(&with_world(t));
    let (wa, wb) = (a.world.as_ref().unwrap(), b.world.as_ref().unwrap());
    assert_eq!(wa.map.buildings, wb.map.buildings);
    assert_eq!(wa.summary, wb.summary);
    assert_eq!(a.map.buildings, b.map.buildings);
    // Another seed moves the buildings elsewhere.
    let c = scenario(&with_world(&t.replace("seed = 5", "seed = 6")));
    assert_ne!(wa.map.buildings, c.world.as_ref().unwrap().map.buildings);
    // The world moved every building off the map's.
    let base = Scenario::builtin_default().unwrap();
    for (w, m) in wa.map.buildings.iter().zip(&base.map.buildings) {
        assert_eq!(w.id, m.id);
        assert_ne!(w.footprint, m.footprint, "{}", w.id);
        assert_ne!(w.z_max, m.z_max, "{}", w.id);
        assert_eq!(w.z_min, m.z_min, "{}", w.id);
    }
    assert!(wa.summary.shift_rms_m > 0.0 && wa.summary.height_error_rms_m > 0.0);
}

#[test]
fn zero_perturbation_is_the_map_and_flies_the_same() {
    let z = scenario(&with_world(
        "height_sigma_m = 0.0\nshift_sigma_m = 0.0\nmissing_fraction = 0.0\nseed = 9",
    ));
    let base = Scenario::builtin_default().unwrap();
    let w = z.world.as_ref().unwrap();
    assert_eq!(w.map.buildings, base.map.buildings);
    assert_eq!(z.map.buildings, base.map.buildings);
    assert!(w.summary.missing.is_empty());
    let opts = Options {
        monte_carlo: Some(2),
        signal: Some(0),
        ..Default::default()
    };
    let a = run(base, &opts, &quiet).unwrap();
    let b = run(z, &opts, &quiet).unwrap();
    for (ra, rb) in a.routes.iter().zip(&b.routes) {
        assert_eq!(ra.waypoints, rb.waypoints);
        assert_eq!(ra.unseen_epochs, rb.unseen_epochs);
        for (x, y) in ra.measurement.iter().zip(&rb.measurement) {
            assert_eq!(x.accuracy, y.accuracy);
            assert_eq!(x.drho_error, y.drho_error);
        }
    }
    // The report names the world only when there is one.
    let ja = cellnav::replay::report::report_json(&a);
    let jb = cellnav::replay::report::report_json(&b);
    assert!(ja.get("world").is_none());
    assert_eq!(jb["world"]["perturbation"]["seed"], 9);
}

#[test]
fn a_building_missing_from_the_map_still_blocks_in_the_world() {
    // The first world seed that leaves exactly the hall out of the planner's map.
    let s = (1..500u64)
        .map(|seed| {
            scenario(&with_world(&format!(
                "missing_fraction = 0.3\nseed = {seed}"
            )))
        })
        .find(|s| s.world.as_ref().unwrap().summary.missing == ["hall"])
        .expect("a seed leaves out only the hall");
    let w = s.world.as_ref().unwrap();
    assert!(s.map.buildings.iter().all(|b| b.id != "hall"));
    assert!(w.map.buildings.iter().any(|b| b.id == "hall"));
    assert_eq!(w.map.buildings.len(), s.map.buildings.len() + 1);
    // Behind the hall from the tower: NLOS in the world's channel, clear in the planner's map.
    let ch = &s.file.channel;
    let tower = s.file.towers[0].position;
    let behind = [0.0, 0.0, 5.0];
    let truth = RayTracer::new(
        Arc::new(world::scene_for_replay(&w.map, ch).unwrap()),
        RayOptions::new(ch.carrier_hz),
    );
    let planner_view = RayTracer::new(
        Arc::new(world::scene_for_replay(&s.map, ch).unwrap()),
        RayOptions::new(ch.carrier_hz),
    );
    assert!(truth.segment_blocked(tower, behind));
    assert!(!planner_view.segment_blocked(tower, behind));
    let mut paths = Vec::new();
    truth.trace(tower, behind, &mut paths);
    assert!(paths.iter().all(|p| p.order > 0), "no LOS in the world");
    planner_view.trace(tower, behind, &mut paths);
    assert!(paths.iter().any(|p| p.order == 0), "LOS on the map");
}

#[test]
fn vegetation_attenuates_a_path_by_the_models_amount() {
    let s = Scenario::builtin_default().unwrap();
    let ch = &s.file.channel;
    let scene = world::scene_for_replay(&s.map, ch).unwrap();
    // A 12 m deep block of trees across the LOS from the base to a point west of it, clear of buildings.
    let (tx, rx) = ([70.0, -150.0, 10.0], [-40.0, -150.0, 10.0]);
    let trees = Foliage::cuboid([0.0, -160.0, 0.0], [12.0, -140.0, 15.0]).unwrap();
    let opts = RayOptions::new(ch.carrier_hz);
    let bare = RayTracer::new(Arc::new(scene.clone()), opts);
    let leafy = RayTracer::new(
        Arc::new(scene.with_vegetation(Vegetation::new(vec![trees]))),
        opts,
    );
    let (mut a, mut b) = (Vec::new(), Vec::new());
    bare.trace(tx, rx, &mut a);
    leafy.trace(tx, rx, &mut b);
    assert_eq!(a.len(), b.len());
    let (la, lb) = (&a[0], &b[0]);
    assert_eq!((la.order, lb.order), (0, 0), "LOS stays LOS through trees");
    let loss_db = 20.0 * (la.gain.norm() / lb.gain.norm()).log10();
    let want = ::channel::weissberger_loss_db(ch.carrier_hz, 12.0);
    // 0.45 f^0.284 d at 1.955 GHz: 0.544 dB/m.
    assert!((want / 12.0 - 0.544).abs() < 0.005, "{want}");
    assert!((loss_db - want).abs() < 1e-9, "{loss_db} vs {want}");
}

#[test]
fn mesh_buildings_are_perturbed_like_the_prisms_they_stand_for() {
    let s = Scenario::builtin_default().unwrap();
    let prism = s.map.buildings[0].clone();
    let mesh = prism.to_mesh();
    assert!(mesh.mesh().is_some());
    let (dx, dy, dh) = (0.7, -0.4, 1.3);
    let p2 = perturb_building(&prism, dx, dy, dh).unwrap();
    let m2 = perturb_building(&mesh, dx, dy, dh).unwrap();
    assert!(m2.mesh().is_some());
    assert!((p2.z_max - (prism.z_max + dh)).abs() < 1e-9);
    assert!((m2.z_max - p2.z_max).abs() < 1e-9);
    assert_eq!(m2.z_min, prism.z_min);
    // Same solid: probe a grid around the building (off its faces by construction: odd offsets).
    let bb = p2.bbox2();
    let mut inside = 0;
    for i in 0..23 {
        for j in 0..17 {
            for k in 0..11 {
                let p = [
                    bb[0] - 1.03 + (bb[2] - bb[0] + 2.0) * i as f64 / 22.0,
                    bb[1] - 1.07 + (bb[3] - bb[1] + 2.0) * j as f64 / 16.0,
                    prism.z_min + 0.11 + (p2.z_max + 1.0) * k as f64 / 10.0,
                ];
                assert_eq!(p2.contains(p), m2.contains(p), "{p:?}");
                inside += p2.contains(p) as usize;
            }
        }
    }
    assert!(inside > 100, "{inside}");
    // A big negative error leaves a 1 m building, not an inverted one.
    let flat = perturb_building(&mesh, 0.0, 0.0, -1000.0).unwrap();
    assert!((flat.z_max - flat.z_min - 1.0).abs() < 1e-9);
}

fn replay_error(table: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.toml");
    std::fs::write(&p, with_world(table)).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(["replay", p.to_str().unwrap(), "--out"])
        .arg(dir.path().join("out"))
        .args(["--signal-runs", "0", "--runs", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    lines[0].to_string()
}

#[test]
fn bad_world_values_are_refused() {
    let e = replay_error("height_sigma_m = -1.0");
    assert!(e.contains("world.height_sigma_m"), "{e}");
    let e = replay_error("shift_sigma_m = 1e300");
    assert!(e.contains("world.shift_sigma_m"), "{e}");
    let e = replay_error("shift_sigma_m = nan");
    assert!(e.contains("world.shift_sigma_m"), "{e}");
    let e = replay_error("missing_fraction = 1.0");
    assert!(e.contains("world.missing_fraction"), "{e}");
    let e = replay_error("missing_fraction = -0.1");
    assert!(e.contains("world.missing_fraction"), "{e}");
    let e = replay_error("height_sigma = 1.0");
    assert!(e.contains("height_sigma"), "{e}");
}

#[test]
fn delft_vegetation_becomes_lossy_volumes() {
    let Some(shared) = common::shared() else {
        return;
    };
    let path = shared.join("maps").join("delft.city.json");
    let map = planner::map::Map::load(&path, None).unwrap();
    let (objects, read) = planner::map_vegetation::read_vegetation(&path, &map.frame).unwrap();
    // The file's 126 PlantCover objects, each with canopy surfaces above its ground.
    assert_eq!(read.objects, 126, "{read:?}");
    let foliage = world::foliage(&objects);
    assert_eq!(foliage.len(), 126);
    let tall = foliage
        .iter()
        .filter(|f| f.bbox[5] - f.floor_m > 5.0)
        .count();
    assert!(tall > 10, "{tall}");
    // They lie within the map's extent.
    let e = map.extent();
    for f in &foliage {
        assert!(
            f.bbox[0] > e[0] - 200.0 && f.bbox[3] < e[3] + 200.0,
            "{:?}",
            f.bbox
        );
    }
}
