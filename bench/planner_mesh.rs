//! Mesh geometry benchmark (prints, no criterion): the table on Delft through the prism fast path and through
//! the same buildings as meshes; the Munich LoD2 tile; a generated LoD2 city of gable houses (20 m lattice)
//! for 0.25 / 1 / 4 km^2 and 1 / 5 / 10 towers. Prints wall and CPU time, labels/s and peak RSS.
//! `CELLNAV_BENCH_AREAS=0.25,1` and `CELLNAV_BENCH_RES=2` choose the generated cases.

use planner::building::{Building, Shape};
use planner::config::PlannerConfig;
use planner::grid::Grid;
use planner::index::BuildingIndex;
use planner::map::Map;
use planner::mesh::{Mesh, RawPolygon};
use planner::polygon::Footprint;
use planner::table::{self, Transmitter};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

#[path = "proc_usage.rs"]
mod proc_usage;
use proc_usage::{cpu_s, peak_mib};

fn run(name: &str, bs: &[Building], towers: &[Transmitter], grid: Grid) {
    let idx = BuildingIndex::new(bs);
    let cfg = PlannerConfig::default();
    let (w0, c0) = (Instant::now(), cpu_s());
    let Ok(t) = table::build(bs, &idx, grid, towers, &cfg) else {
        println!("{name}: table failed");
        return;
    };
    let (dw, dc) = (w0.elapsed().as_secs_f64(), cpu_s() - c0);
    let labels = (t.free_points() * towers.len()) as f64;
    println!(
        "{name}: {} buildings, {} towers, {} points: table {dw:.2} s wall, {dc:.2} s CPU, {:.2} M labels/s wall, \
         {} volumes; peak RSS {:.0} MiB",
        bs.len(),
        towers.len(),
        grid.len(),
        labels / dw / 1e6,
        t.stats.volumes,
        peak_mib()
    );
}

/// A gable house 10 x 8 m at (x, y): walls to `h`, ridge 3 m higher along x.
fn house(x: f64, y: f64, h: f64, i: usize) -> Option<Building> {
    let c = |a: f64, b: f64, z: f64| [x + a, y + b, z];
    let poly = |r: Vec<[f64; 3]>| RawPolygon {
        rings: vec![r],
        shell: 0,
    };
    let r = h + 3.0;
    let polys = vec![
        poly(vec![
            c(0., 0., 0.),
            c(10., 0., 0.),
            c(10., 8., 0.),
            c(0., 8., 0.),
        ]),
        poly(vec![
            c(0., 0., 0.),
            c(10., 0., 0.),
            c(10., 0., h),
            c(0., 0., h),
        ]),
        poly(vec![
            c(0., 8., 0.),
            c(10., 8., 0.),
            c(10., 8., h),
            c(0., 8., h),
        ]),
        poly(vec![
            c(0., 0., 0.),
            c(0., 8., 0.),
            c(0., 8., h),
            c(0., 4., r),
            c(0., 0., h),
        ]),
        poly(vec![
            c(10., 0., 0.),
            c(10., 8., 0.),
            c(10., 8., h),
            c(10., 4., r),
            c(10., 0., h),
        ]),
        poly(vec![
            c(0., 0., h),
            c(10., 0., h),
            c(10., 4., r),
            c(0., 4., r),
        ]),
        poly(vec![
            c(0., 8., h),
            c(10., 8., h),
            c(10., 4., r),
            c(0., 4., r),
        ]),
    ];
    let m = Mesh::new(polys).0?;
    let fp = Footprint::new(vec![vec![
        [x, y],
        [x + 10.0, y],
        [x + 10.0, y + 8.0],
        [x, y + 8.0],
    ]])
    .ok()?;
    Some(Building {
        id: format!("h{i}"),
        footprint: fp,
        z_min: 0.0,
        z_max: r,
        material: Default::default(),
        shape: Shape::Mesh(Arc::new(m)),
    })
}

/// `side` x `side` metres of houses on a 20 m lattice centred on 0, heights 6-18 m (deterministic).
fn city(side: f64) -> Vec<Building> {
    let n = (side / 20.0) as usize;
    let mut out = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let h = 6.0 + ((i * 7 + j * 13) % 13) as f64;
            let (x, y) = (
                -side / 2.0 + 20.0 * i as f64 + 5.0,
                -side / 2.0 + 20.0 * j as f64 + 6.0,
            );
            if let Some(b) = house(x, y, h, out.len()) {
                out.push(b);
            }
        }
    }
    out
}

fn towers_around(k: usize, r: f64, z: f64) -> Vec<Transmitter> {
    (0..k)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / k as f64 + 0.3;
            Transmitter {
                pci: i as u16 + 1,
                pos: [r * a.cos(), r * a.sin(), z],
            }
        })
        .collect()
}

fn main() {
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/maps");
    if let Ok(m) = Map::load(&shared.join("delft.city.json"), None) {
        let grid = Grid::new([-262.0, -164.0, 0.0, 262.0, 164.0, 40.0], 2.0).expect("grid");
        let tw = towers_around(6, 300.0, 35.0);
        run("delft prisms", &m.buildings, &tw, grid);
        let meshes: Vec<Building> = m.buildings.iter().map(Building::to_mesh).collect();
        run("delft as meshes", &meshes, &tw, grid);
    } else {
        println!("skipped: ../shared not found");
    }
    if let Ok(m) = Map::load(&shared.join("munich_lod2.city.json"), None) {
        let g = m.ground_m();
        let e = m.extent();
        let grid = Grid::new([e[0], e[1], g, e[3], e[4], g + 40.0], 2.0).expect("grid");
        for k in [2, 6] {
            run(
                "munich lod2",
                &m.buildings,
                &towers_around(k, 250.0, g + 45.0),
                grid,
            );
        }
    }
    let areas: Vec<f64> = std::env::var("CELLNAV_BENCH_AREAS")
        .unwrap_or_else(|_| "0.25,1".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let res: f64 = std::env::var("CELLNAV_BENCH_RES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2.0);
    for km2 in areas {
        let side = (km2 * 1e6_f64).sqrt();
        let bs = city(side);
        let h = side / 2.0;
        for k in [1, 5, 10] {
            let grid = match Grid::new([-h, -h, 0.0, h, h, 100.0], res) {
                Ok(g) => g,
                Err(e) => {
                    println!("generated {km2} km^2 at {res} m: {e}");
                    continue;
                }
            };
            run(
                &format!("generated {km2} km^2 at {res} m, 0..100 m"),
                &bs,
                &towers_around(k, h + 100.0, 60.0),
                grid,
            );
        }
    }
}
