//! The culled tracer against the exhaustive one, path for path: on the default campus (five brick boxes,
//! the tower on its 45 m mast) and on the Munich LoD2 tile, reflections to order 2, diffraction, the ground.

#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use channel::{
    Face, ItuMaterial, Polarimetry, RayOptions, RayPath, RayTracer, Scene, SceneMaterial,
    TxPolarisation, DEFAULT_GROUND_MATERIAL,
};
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;

const CARRIER_HZ: f64 = 1.955e9;

/// Relative tolerance on lengths and gains between the two tracers: they must run the same arithmetic on
/// the same candidates, so anything above rounding is a path found or lost by the culling.
const REL_TOL: f64 = 1e-9;

fn material(name: &str) -> SceneMaterial {
    let m = ItuMaterial::by_name(name).unwrap();
    SceneMaterial {
        name: m.name.into(),
        permittivity: m.permittivity(CARRIER_HZ),
    }
}

/// The six faces of an axis-aligned box (outward normals).
fn box_faces(min: [f64; 3], max: [f64; 3], building: u32, out: &mut Vec<Face>) {
    let [x0, y0, z0] = min;
    let [x1, y1, z1] = max;
    let quads: [([f64; 3], [[f64; 3]; 4]); 6] = [
        (
            [0.0, -1.0, 0.0],
            [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
        ),
        (
            [1.0, 0.0, 0.0],
            [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
        ),
        (
            [0.0, 1.0, 0.0],
            [[x1, y1, z0], [x0, y1, z0], [x0, y1, z1], [x1, y1, z1]],
        ),
        (
            [-1.0, 0.0, 0.0],
            [[x0, y1, z0], [x0, y0, z0], [x0, y0, z1], [x0, y1, z1]],
        ),
        (
            [0.0, 0.0, 1.0],
            [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
        ),
        (
            [0.0, 0.0, -1.0],
            [[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]],
        ),
    ];
    for (normal, ring) in quads {
        out.push(Face {
            rings: vec![ring.to_vec()],
            normal,
            material: 0,
            building,
        });
    }
}

/// scenarios/default.toml's buildings (the lab is a box on its footprint).
fn campus() -> Scene {
    let mut faces = Vec::new();
    let boxes = [
        ([-25.0, -40.0, 0.0], [25.0, -15.0, 24.0]),
        ([-70.0, 20.0, 0.0], [70.0, 45.0, 25.0]),
        ([-95.0, -35.0, 0.0], [-65.0, -5.0, 18.0]),
        ([65.0, -35.0, 0.0], [95.0, -5.0, 18.0]),
        ([-40.0, 60.0, 0.0], [40.0, 85.0, 15.0]),
    ];
    for (i, (a, b)) in boxes.iter().enumerate() {
        box_faces(*a, *b, i as u32, &mut faces);
    }
    let ground = channel::Ground {
        z_m: 0.0,
        material: 1,
    };
    Scene::new(
        faces,
        vec![material("brick"), material(DEFAULT_GROUND_MATERIAL)],
        Some(ground),
    )
    .unwrap()
}

/// The Munich tile as the replay builds it (every face concrete here: the test compares two tracers on
/// the same scene), the ground at the map's lowest point.
fn munich() -> Option<Scene> {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/maps/munich_lod2.city.json");
    if !p.is_file() {
        println!("skipped: ../shared not found");
        return None;
    }
    let m = planner::map::Map::load(&p, None).unwrap();
    let mut faces = Vec::new();
    for (bi, b) in m.buildings.iter().enumerate() {
        for f in b.faces(bi) {
            let rings = match f.kind {
                planner::building::FaceKind::Roof => b
                    .footprint
                    .rings
                    .iter()
                    .map(|r| r.iter().map(|p| [p[0], p[1], b.z_max]).collect())
                    .collect(),
                planner::building::FaceKind::Wall { .. } => vec![f.corners.clone()],
                planner::building::FaceKind::Surface { .. } => std::iter::once(f.corners.clone())
                    .chain(f.holes.iter().cloned())
                    .collect(),
            };
            faces.push(Face {
                rings,
                normal: f.normal,
                material: 0,
                building: bi as u32,
            });
        }
    }
    let z = m.extent()[2];
    let ground = channel::Ground {
        z_m: z,
        material: 1,
    };
    Some(
        Scene::new(
            faces,
            vec![material("concrete"), material(DEFAULT_GROUND_MATERIAL)],
            Some(ground),
        )
        .unwrap(),
    )
}

/// Receivers on an n x n lattice over the scene's extent (plus a margin) at a few heights, outside buildings.
fn receivers(scene: &Scene, n: usize, margin: f64, heights: &[f64]) -> Vec<[f64; 3]> {
    let e = scene.extent();
    let mut out = Vec::new();
    for i in 0..n {
        for j in 0..n {
            for &h in heights {
                let q = [
                    e[0] - margin + (e[3] - e[0] + 2.0 * margin) * (i as f64 + 0.37) / n as f64,
                    e[1] - margin + (e[4] - e[1] + 2.0 * margin) * (j as f64 + 0.61) / n as f64,
                    e[2] + h,
                ];
                if !scene.inside(q) {
                    out.push(q);
                }
            }
        }
    }
    out
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= REL_TOL * a.abs().max(b.abs()).max(1e-300)
}

fn same(a: &RayPath, b: &RayPath) -> bool {
    a.kind == b.kind
        && a.order == b.order
        && a.elements() == b.elements()
        && close(a.length_m, b.length_m)
        && close(a.gain.re, b.gain.re)
        && close(a.gain.im, b.gain.im)
}

/// Traces every receiver both ways, appends the paths to the dump named by `CHANNEL_TRACE_DUMP` (if set),
/// and returns the number of paths and the receivers where the two disagree.
fn compare(
    name: &str,
    rt: &RayTracer,
    towers: &[[f64; 3]],
    rxs: &[[f64; 3]],
) -> (usize, Vec<String>) {
    let mut dump = std::env::var_os("CHANNEL_TRACE_DUMP").map(|p| {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(p)
            .unwrap()
    });
    let (mut fast, mut slow) = (Vec::new(), Vec::new());
    let mut bad = Vec::new();
    let mut n = 0;
    for (ti, &tx) in towers.iter().enumerate() {
        for (ri, &rx) in rxs.iter().enumerate() {
            rt.trace(tx, rx, &mut fast);
            rt.trace_exhaustive(tx, rx, &mut slow);
            n += slow.len();
            if let Some(f) = dump.as_mut() {
                for p in &fast {
                    writeln!(
                        f,
                        "{name},{ti},{ri},{},{},{:?},{:.12e},{:.12e},{:.12e}",
                        p.label(),
                        p.order,
                        p.elements(),
                        p.length_m,
                        p.gain.norm(),
                        p.gain.arg()
                    )
                    .unwrap();
                }
            }
            if fast.len() != slow.len() || fast.iter().zip(&slow).any(|(a, b)| !same(a, b)) {
                bad.push(format!(
                    "{name} tower {ti} rx {ri} {rx:?}: culled {:?} exhaustive {:?}",
                    fast.iter()
                        .map(|p| (p.label(), p.elements().to_vec(), p.length_m))
                        .collect::<Vec<_>>(),
                    slow.iter()
                        .map(|p| (p.label(), p.elements().to_vec(), p.length_m))
                        .collect::<Vec<_>>()
                ));
            }
        }
    }
    (n, bad)
}

fn options() -> RayOptions {
    RayOptions {
        max_order: 2,
        diffraction: true,
        polarimetry: Polarimetry::Field(TxPolarisation::Vertical),
        ..RayOptions::new(CARRIER_HZ)
    }
}

#[test]
fn culled_tracer_finds_the_exhaustive_paths_on_the_campus() {
    let scene = Arc::new(campus());
    let rxs = receivers(&scene, 14, 40.0, &[1.5, 20.0, 35.0]);
    let towers = [
        [0.0, -180.0, 45.0],
        [70.0, -150.0, 10.0],
        [-120.0, 100.0, 30.0],
    ];
    let rt = RayTracer::new(scene, options());
    // The lattice must exercise every kind of path, or agreement proves nothing.
    assert_same_paths("campus", &rt, &towers, &rxs, 10);
}

#[test]
fn culled_tracer_finds_the_exhaustive_paths_on_munich() {
    let Some(scene) = munich() else {
        return;
    };
    let scene = Arc::new(scene);
    let rxs = receivers(&scene, 7, 0.0, &[5.0, 20.0, 40.0]);
    let e = scene.extent();
    let towers = [
        [e[0] - 50.0, e[1] + 0.5 * (e[4] - e[1]), e[2] + 35.0],
        [e[3] + 30.0, e[4] + 30.0, e[2] + 30.0],
    ];
    let rt = RayTracer::new(scene, options());
    assert_same_paths("munich", &rt, &towers, &rxs, 3);
}

/// Asserts that the culled and exhaustive tracers agree on every (tower, receiver), over at least
/// `min_per_rx` paths per receiver in all.
fn assert_same_paths(
    name: &str,
    rt: &RayTracer,
    towers: &[[f64; 3]],
    rxs: &[[f64; 3]],
    min_per_rx: usize,
) {
    let (n, bad) = compare(name, rt, towers, rxs);
    assert!(
        n > min_per_rx * rxs.len(),
        "{n} paths over {} receivers",
        rxs.len()
    );
    assert!(
        bad.is_empty(),
        "{} of {} disagree:\n{}",
        bad.len(),
        rxs.len() * towers.len(),
        bad.join("\n")
    );
}
