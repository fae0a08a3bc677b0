//! Planner benchmark on Delft: 6 towers, 2 m grid over a 40 m altitude band. Prints table population in
//! (point, tower) labels per second, A* time, and the speedup over a brute-force per-point image labeller.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use planner::config::PlannerConfig;
use planner::grid::Grid;
use planner::index::{BuildingIndex, Scratch};
use planner::map::Map;
use planner::search::{self, Space};
use planner::table::{self, Transmitter};
use std::path::PathBuf;
use std::time::Instant;

fn setup() -> Option<(Map, Vec<Transmitter>, Grid)> {
    let s = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/maps/delft.city.json");
    if !s.is_file() {
        println!("skipped: ../shared not found");
        return None;
    }
    let m = Map::load(&s, None).ok()?;
    let towers = common::delft_towers();
    // The whole file's extent (~524 x 328 m) at 2 m over 0..40 m: ~0.9 M points.
    let grid = Grid::new([-262.0, -164.0, 0.0, 262.0, 164.0, 40.0], 2.0).ok()?;
    Some((m, towers, grid))
}

fn bench(c: &mut Criterion) {
    let Some((m, towers, grid)) = setup() else {
        return;
    };
    let idx = BuildingIndex::new(&m.buildings);
    let cfg = PlannerConfig::default();
    let t0 = Instant::now();
    let t = table::build(&m.buildings, &idx, grid, &towers, &cfg).expect("table");
    let dt = t0.elapsed().as_secs_f64();
    let labels = (t.free_points() * towers.len()) as f64;
    println!(
        "table: {} points, {:.0} labels in {:.3} s = {:.1} M labels/s",
        grid.len(),
        labels,
        dt,
        labels / dt / 1e6
    );
    // Brute-force per-point image-method labeller on a sample.
    let faces = table::faces(&m.buildings);
    let mut s = Scratch::default();
    let sample: Vec<usize> = (0..grid.len())
        .step_by(499)
        .filter(|&i| t.is_free(i))
        .collect();
    let t1 = Instant::now();
    for &i in &sample {
        for tw in &towers {
            std::hint::black_box(planner::exact::label(
                &m.buildings,
                &faces,
                &idx,
                tw.pos,
                grid.point(i),
                0.0,
                cfg.tau_max_m,
                false,
                &mut s,
            ));
        }
    }
    let bf = (sample.len() * towers.len()) as f64 / t1.elapsed().as_secs_f64();
    println!(
        "brute force: {:.3} M labels/s (one thread), table speedup {:.0}x",
        bf / 1e6,
        labels / dt / bf
    );
    let usable: Vec<bool> = t.state.iter().map(|s| s & table::FEASIBLE != 0).collect();
    let space = Space::new(&grid, &usable, &m.buildings, &idx);
    let (a, b) = (
        grid.nearest([-240.0, -150.0, 10.0]).expect("a"),
        grid.nearest([240.0, 150.0, 30.0]).expect("b"),
    );
    let t2 = Instant::now();
    let astar = search::shortest(&space, a, b, search::Heuristic::StraightLine);
    let ta = t2.elapsed().as_secs_f64();
    let t4 = Instant::now();
    let grid26 = search::shortest(&space, a, b, search::Heuristic::Grid26);
    let tg = t4.elapsed().as_secs_f64();
    let t3 = Instant::now();
    let dij = search::shortest(&space, a, b, search::Heuristic::Zero);
    let td = t3.elapsed().as_secs_f64();
    if let (Some(x), Some(y)) = (&astar, &dij) {
        println!(
            "A*: {:.1} m, {} settled, {:.3} s; Dijkstra: {:.1} m, {} settled, {:.3} s ({:.2} M nodes/s)",
            x.length_m, x.settled, ta, y.length_m, y.settled, td, y.settled as f64 / td / 1e6
        );
    }
    if let Some(x) = &grid26 {
        println!(
            "A* grid-26 heuristic: {:.1} m, {} settled, {:.3} s",
            x.length_m, x.settled, tg
        );
    } else {
        println!("no path between the benchmark's start and target");
    }
    let mut g = c.benchmark_group("planner");
    g.sample_size(10);
    g.bench_function("astar_delft", |bch| {
        bch.iter(|| search::shortest(&space, a, b, search::Heuristic::StraightLine))
    });
    g.bench_function("astar_grid26_delft", |bch| {
        bch.iter(|| search::shortest(&space, a, b, search::Heuristic::Grid26))
    });
    g.bench_function("dijkstra_delft", |bch| {
        bch.iter(|| search::shortest(&space, a, b, search::Heuristic::Zero))
    });
    g.bench_function("table_delft", |bch| {
        bch.iter(|| table::build(&m.buildings, &idx, grid, &towers, &cfg))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
