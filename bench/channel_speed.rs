//! Speed of the richer channel: receiver points per second per tower on the Munich LoD2 tile (111 buildings
//! as prisms), reflections to order 2, UTD diffraction and the ground, field vectors, ITU materials, on
//! rayon's pool (2 threads on the reference machine). Target: >= 20,000 points/s/tower. Prints the rate and
//! the one-off cost of each tower's image tree, and beside it the rate of the same tracer without culling
//! (`trace_exhaustive`, every image node and edge tried). Run: `cargo bench --bench channel_speed`.

#[path = "../tests/common/mod.rs"]
mod common;

use cellnav::replay::world::{scene_from_map, Permittivity};
use channel::vec3::V3;
use channel::{
    ItuMaterial, Polarimetry, RayOptions, RayTracer, SceneMaterial, TxPolarisation,
    DEFAULT_GROUND_MATERIAL,
};
use planner::map::Map;
use rayon::prelude::*;
use std::hint::black_box;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

const CARRIER_HZ: f64 = 1.955e9;

fn main() {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/maps/munich_lod2.city.json");
    if !p.is_file() {
        println!("skipped: ../shared not found");
        return;
    }
    let Ok(m) = Map::load(&p, None) else {
        println!("munich: map does not load");
        return;
    };
    let e = m.extent();
    let Ok(g) = ItuMaterial::by_name(DEFAULT_GROUND_MATERIAL) else {
        return;
    };
    let ground = SceneMaterial {
        name: g.name.into(),
        permittivity: g.permittivity(CARRIER_HZ),
    };
    let Ok(scene) = scene_from_map(
        &m,
        Permittivity::Itu {
            carrier_hz: CARRIER_HZ,
        },
        Some((e[2], ground)),
    ) else {
        println!("munich: scene does not build");
        return;
    };
    let scene = Arc::new(scene);
    let mut pts = Vec::new();
    for i in 0..60 {
        for j in 0..60 {
            for dz in [5.0, 20.0, 40.0] {
                let q = [
                    e[0] + (e[3] - e[0]) * (i as f64 + 0.5) / 60.0,
                    e[1] + (e[4] - e[1]) * (j as f64 + 0.5) / 60.0,
                    e[2] + dz,
                ];
                if !scene.inside(q) {
                    pts.push(q);
                }
            }
        }
    }
    let towers = [
        [e[0] - 50.0, e[1] + 0.5 * (e[4] - e[1]), e[2] + 35.0],
        [0.5 * (e[0] + e[3]), e[1] - 80.0, e[2] + 45.0],
        [e[3] + 30.0, e[4] + 30.0, e[2] + 30.0],
    ];
    println!(
        "channel speed, munich: {} faces, {} edges, {} receiver points, {} threads",
        scene.faces.len(),
        scene.edges.len(),
        pts.len(),
        rayon::current_num_threads()
    );
    // `CHANNEL_SPEED_ONLY=2d` runs only order 2 with diffraction, without the exhaustive baseline (for
    // profiling the culled tracer alone).
    let only_2d = std::env::var("CHANNEL_SPEED_ONLY").is_ok_and(|v| v == "2d");
    for (order, diffraction) in [(1u8, false), (2, false), (2, true)] {
        if only_2d && !(order == 2 && diffraction) {
            continue;
        }
        let opts = RayOptions {
            max_order: order,
            diffraction,
            polarimetry: Polarimetry::Field(TxPolarisation::Vertical),
            ..RayOptions::new(CARRIER_HZ)
        };
        let rt = RayTracer::new(scene.clone(), opts);
        let mut rates = Vec::new();
        let mut trees = Vec::new();
        let mut paths = 0usize;
        for &tx in &towers {
            let t0 = Instant::now();
            let mut out = Vec::new();
            rt.trace(tx, pts[0], &mut out);
            trees.push(t0.elapsed().as_secs_f64());
            let t1 = Instant::now();
            let n: usize = pts
                .par_iter()
                .map_init(Vec::new, |out, &q| {
                    rt.trace(tx, q, out);
                    out.len()
                })
                .sum();
            paths += n;
            rates.push(pts.len() as f64 / t1.elapsed().as_secs_f64());
        }
        // The same tracer trying every candidate (what `trace` did before culling), on every 10th point.
        let sub: Vec<V3> = pts.iter().step_by(10).copied().collect();
        let mut before = Vec::new();
        for &tx in towers.iter().filter(|_| !only_2d) {
            let t1 = Instant::now();
            let n: usize = sub
                .par_iter()
                .map_init(Vec::new, |out, &q| {
                    rt.trace_exhaustive(tx, q, out);
                    out.len()
                })
                .sum();
            black_box(n);
            before.push(sub.len() as f64 / t1.elapsed().as_secs_f64());
        }
        before.sort_by(f64::total_cmp);
        rates.sort_by(f64::total_cmp);
        println!(
            "order {order}, diffraction {diffraction}: {:.0} points/s/tower (median of {}; min {:.0}, max {:.0}), \
             {:.1} paths per point, image tree {:.3} s per tower (target >= 20000 points/s/tower at order 2 with diffraction)",
            rates[rates.len() / 2],
            rates.len(),
            rates[0],
            rates[rates.len() - 1],
            paths as f64 / (pts.len() * towers.len()) as f64,
            trees.iter().sum::<f64>() / trees.len() as f64
        );
        if before.is_empty() {
            println!("  exhaustive baseline skipped (CHANNEL_SPEED_ONLY=2d)");
        } else {
            println!(
                "  exhaustive (no culling, every 10th point): {:.0} points/s/tower (median of {}); culled / exhaustive {:.1}",
                before[before.len() / 2],
                before.len(),
                rates[rates.len() / 2] / before[before.len() / 2]
            );
        }
    }
}
