//! City-scale planner benchmark (prints, no criterion): point-tower labels per second of the eager table on
//! Munich and on the generated LoD2 city, and the lazy plan's time and peak RSS across the generated city for
//! 0.25 / 1 / 4 km^2 and 1 / 5 / 10 towers, each case in a child process so that every peak is its own.
//! `CELLNAV_BENCH_AREAS=0.25,1` and `CELLNAV_BENCH_TOWERS=1,5` choose the plan cases (`CELLNAV_BENCH_AREAS=,`
//! none), `CELLNAV_BENCH_LABELS=munich` the label-rate cases, `CELLNAV_BENCH_REPEAT=20` how often each
//! label-rate table is built (median and best wall rate).

use planner::building::V3;
use planner::city_gen::{self, CityParams};
use planner::config::PlannerConfig;
use planner::grid::Grid;
use planner::index::BuildingIndex;
use planner::lazy::{self, LazyTable};
use planner::map::{Frame, Map, SkipCounts};
use planner::table::{self, Transmitter};
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

/// Buildings per km^2 of the generated city: the 10 000 buildings over 2 x 2 km.
const BUILDINGS_PER_KM2: f64 = 2500.0;
/// Grid resolution and altitude band of the city plans (the 2 m, 0-100 m).
const RES_M: f64 = 2.0;
const TOP_M: f64 = 100.0;
/// Seed of the generated city (any fixed value: the bench must be repeatable).
const SEED: u64 = 17;
/// Heights tried for the route's ends, metres, lowest first: street level between the buildings, so the
/// route has to climb over or thread through the city instead of flying a straight line above it.
const END_HEIGHTS_M: [f64; 7] = [10.0, 20.0, 30.0, 50.0, 70.0, 90.0, 98.0];
/// How many times each label-rate case is built (`CELLNAV_BENCH_REPEAT`, default 1).
const REPEAT_ENV: &str = "CELLNAV_BENCH_REPEAT";
/// Child-process switch: `km2,towers`.
const CASE_ENV: &str = "CELLNAV_CITY_CASE";

#[path = "proc_usage.rs"]
mod proc_usage;
use proc_usage::{cpu_s, peak_mib};

fn city_map(km2: f64, towers: usize) -> (Map, Vec<Transmitter>, f64) {
    let side = (km2 * 1e6_f64).sqrt();
    let city = city_gen::generate(&CityParams {
        size_m: side,
        buildings: (km2 * BUILDINGS_PER_KM2).round() as usize,
        towers,
        seed: SEED,
    })
    .expect("generated city");
    let map = Map {
        buildings: city.buildings,
        frame: Frame::Local,
        skipped: SkipCounts::default(),
    };
    (map, city.towers, side)
}

/// Eager table labels per second (wall and CPU) over `grid`, from `CELLNAV_BENCH_REPEAT` builds (default 1):
/// the median and best wall rates, and the CPU rate over all of them (one build of Munich takes a few
/// /proc clock ticks, too coarse alone).
fn labels_rate(name: &str, map: &Map, towers: &[Transmitter], grid: Grid) {
    let idx = BuildingIndex::new(&map.buildings);
    let cfg = PlannerConfig::default();
    let repeat: usize = std::env::var(REPEAT_ENV)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
        .max(1);
    let mut walls = Vec::with_capacity(repeat);
    let c0 = cpu_s();
    let (mut volumes, mut hash) = (0, 0);
    for _ in 0..repeat {
        let w0 = Instant::now();
        let Ok(t) = table::build(&map.buildings, &idx, grid, towers, &cfg) else {
            println!("{name}: table failed");
            return;
        };
        walls.push(w0.elapsed().as_secs_f64());
        volumes = t.stats.volumes;
        hash = labels_hash(&t);
    }
    let dc = cpu_s() - c0;
    walls.sort_by(f64::total_cmp);
    let dw = walls[walls.len() / 2];
    let labels = (grid.len() * towers.len()) as f64;
    println!(
        "labels | {name} | {} buildings | {} towers | {} points | {dw:.3} s wall (median of {repeat}) | \
         {:.3} s CPU per build | {:.1} M labels/s wall (best {:.1}) | {:.1} M labels/CPU-s | {volumes} volumes | \
         {:.0} MiB | labels hash {hash:016x}",
        map.buildings.len(),
        towers.len(),
        grid.len(),
        dc / repeat as f64,
        labels / dw / 1e6,
        labels / walls[0] / 1e6,
        labels * repeat as f64 / dc.max(1e-9) / 1e6,
        peak_mib()
    );
}

/// FNV-1a over every point's flags and state: equal hashes from two builds mean the same labels.
fn labels_hash(t: &table::GridTable) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (f, s) in t.flags.iter().zip(&t.state) {
        for b in f.to_le_bytes().into_iter().chain([*s]) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// A feasible free grid point near `corner`, found along the diagonal towards the centre, as low as
/// [`END_HEIGHTS_M`] allows.
fn feasible_end(
    table: &mut LazyTable,
    map: &Map,
    corner: [f64; 2],
    towards: [f64; 2],
) -> Option<V3> {
    let g = *table.grid();
    for step in 0..100 {
        let f = step as f64 * 0.01;
        let xy = [
            corner[0] + f * (towards[0] - corner[0]),
            corner[1] + f * (towards[1] - corner[1]),
        ];
        for z in END_HEIGHTS_M {
            let p = [xy[0], xy[1], z];
            if map.building_at(p).is_some() {
                continue;
            }
            let n = g.nearest(p)?;
            if table.is_feasible(n) {
                return Some(g.point(n));
            }
        }
    }
    None
}

/// One plan case (in the child process): prints a `plan |` row.
fn plan_case(km2: f64, k: usize) {
    let (w0, c0) = (Instant::now(), cpu_s());
    let (map, towers, side) = city_map(km2, k);
    let h = side / 2.0;
    let idx = BuildingIndex::new(&map.buildings);
    let cfg = PlannerConfig::default();
    let grid = Grid::new([-h, -h, 0.0, h, h, TOP_M], RES_M).expect("grid");
    let mut t = LazyTable::new(&map.buildings, &idx, grid, &towers, &cfg).expect("table");
    let volumes = t.stats().volumes;
    let tv = w0.elapsed().as_secs_f64();
    let m = h - 10.0;
    let (Some(a), Some(b)) = (
        feasible_end(&mut t, &map, [-m, -m], [0.0, 0.0]),
        feasible_end(&mut t, &map, [m, m], [0.0, 0.0]),
    ) else {
        let c = g_corner(&grid, [-m, -m, END_HEIGHTS_M[5]]);
        let (fl, _) = t.labels(c);
        println!(
            "plan | {km2} km^2 | {k} towers | no feasible end point on the diagonals; at the corner {}",
            planner::planner::explain_flags(grid.point(c), &towers, fl, &cfg)
        );
        return;
    };
    match lazy::plan_on(t, &map, &idx, a, b, &cfg) {
        Ok(p) => {
            let (dw, dc) = (w0.elapsed().as_secs_f64(), cpu_s() - c0);
            let cols = p.table.labelled_columns();
            println!(
                "plan | {km2} km^2 | {} buildings | {k} towers | {} points | {dw:.2} s wall | {dc:.2} s CPU | \
                 {:.0} MiB | {:.0} m (straight {:.0} m) | {} settled | {cols} of {} columns labelled ({:.1} %) | \
                 {volumes} volumes in {tv:.2} s",
                map.buildings.len(),
                grid.len(),
                peak_mib(),
                p.length_m,
                ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt(),
                p.settled,
                grid.columns(),
                100.0 * cols as f64 / grid.columns() as f64,
            );
        }
        Err(e) => println!(
            "plan | {km2} km^2 | {} buildings | {k} towers | {} points | {:.2} s wall | {:.2} s CPU | {:.0} MiB | \
             no route: {e} | {volumes} volumes in {tv:.2} s",
            map.buildings.len(),
            grid.len(),
            w0.elapsed().as_secs_f64(),
            cpu_s() - c0,
            peak_mib()
        ),
    }
}

fn g_corner(g: &Grid, p: V3) -> usize {
    g.nearest(p).unwrap_or(0)
}

fn list(var: &str, default: &str) -> Vec<String> {
    std::env::var(var)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

fn main() {
    if let Ok(case) = std::env::var(CASE_ENV) {
        let v: Vec<&str> = case.split(',').collect();
        let km2 = v.first().and_then(|s| s.parse().ok()).unwrap_or(0.25);
        let k = v.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
        plan_case(km2, k);
        return;
    }
    println!("threads: {}", rayon::current_num_threads());
    let rates = list("CELLNAV_BENCH_LABELS", "munich,generated");
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/maps");
    match Map::load(&shared.join("munich_lod2.city.json"), None) {
        _ if !rates.iter().any(|r| r == "munich") => {}
        Ok(m) => {
            let g = m.ground_m();
            let e = m.extent();
            let grid = Grid::new([e[0], e[1], g, e[3], e[4], g + 40.0], 2.0).expect("grid");
            let c = [(e[0] + e[3]) / 2.0, (e[1] + e[4]) / 2.0];
            for k in [2, 6] {
                let tw: Vec<Transmitter> = (0..k)
                    .map(|i| {
                        let a = std::f64::consts::TAU * i as f64 / k as f64 + 0.3;
                        Transmitter {
                            pci: i as u16 + 1,
                            pos: [c[0] + 250.0 * a.cos(), c[1] + 250.0 * a.sin(), g + 45.0],
                        }
                    })
                    .collect();
                labels_rate("munich lod2, 0..40 m", &m, &tw, grid);
            }
        }
        Err(_) => println!("skipped: ../shared not found"),
    }
    // The generated city's labels per second: a 0.25 km^2 piece with the full density and 10 towers.
    if rates.iter().any(|r| r == "generated") {
        let (map, towers, side) = city_map(0.25, 10);
        let h = side / 2.0;
        let grid = Grid::new([-h, -h, 0.0, h, h, TOP_M], RES_M).expect("grid");
        labels_rate("generated 0.25 km^2, 0..100 m", &map, &towers, grid);
    }
    let exe = std::env::current_exe().expect("own path");
    for km2 in list("CELLNAV_BENCH_AREAS", "0.25,1,4") {
        for k in list("CELLNAV_BENCH_TOWERS", "1,5,10") {
            match Command::new(&exe)
                .env(CASE_ENV, format!("{km2},{k}"))
                .output()
            {
                Ok(o) => print!("{}", String::from_utf8_lossy(&o.stdout)),
                Err(e) => println!("plan | {km2} km^2 | {k} towers | child failed: {e}"),
            }
        }
    }
}
