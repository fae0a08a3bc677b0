//! `cellnav plan`: reads a map and towers, plans the constrained route, writes the files of SPEC section 6.

use anyhow::Context;
use planner::config::{Algorithm, MultipathMode, PlannerConfig};
use planner::map::Map;
use planner::table::{GridTable, Transmitter};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `cellnav plan`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  cellnav plan --map delft.city.json --towers towers.csv --start -100,-70,20 \\\n    --target 100,70,30 --resolution 2 --out plan/"
)]
pub struct Args {
    /// Building map: GeoJSON, CityJSON 1.1/2.0, or a box list ({"boxes": [...]}).
    #[arg(long)]
    map: PathBuf,
    /// Towers CSV: pci,x_m,y_m,z_m (local frame) or pci,lat_deg,lon_deg,alt_m.
    #[arg(long)]
    towers: PathBuf,
    /// Start x,y,z in the local frame, metres.
    #[arg(long, allow_hyphen_values = true)]
    start: String,
    /// Target x,y,z in the local frame, metres.
    #[arg(long, allow_hyphen_values = true)]
    target: String,
    /// Grid resolution, metres.
    #[arg(long, default_value_t = 2.0)]
    resolution: f64,
    /// ENU origin lat,lon,alt for WGS-84 maps (default: the map's centroid at height 0).
    #[arg(long, allow_hyphen_values = true)]
    origin: Option<String>,
    /// Bounds x0,y0,z0,x1,y1,z1 (default: the map's extent, from its ground (lowest building base) to 60 m
    /// above it).
    #[arg(long, allow_hyphen_values = true)]
    bounds: Option<String>,
    /// CityJSON LoD to use ("1", "2", "2.2"; default: each building's highest).
    #[arg(long)]
    lod: Option<String>,
    /// tau_max, metres (paper Table I: 25).
    #[arg(long, default_value_t = planner::config::TAU_MAX_M)]
    tau_max: f64,
    /// tau_min, metres (refinement; off by default like the paper).
    #[arg(long)]
    tau_min: Option<f64>,
    /// lambda_bar: bound on lambda_max(J^-1), m^2.
    #[arg(long, default_value_t = planner::config::LAMBDA_BAR_M2)]
    lambda_max: f64,
    /// GNSS 1-sigma horizontal,vertical, metres.
    #[arg(long, default_value = "3,5")]
    gnss_sigma: String,
    /// sigma_cell^2, m^2 (paper Table I: 5).
    #[arg(long, default_value_t = planner::config::SIGMA_CELL2_M2)]
    sigma_cell2: f64,
    /// Search algorithm.
    #[arg(long, value_enum, default_value = "astar")]
    algorithm: AlgArg,
    /// Refinement: exact per-point tau test inside each hull.
    #[arg(long)]
    exact_tau: bool,
    /// Refinement: drop reflections whose own path is blocked.
    #[arg(long)]
    blocked_reflections: bool,
    /// Refinement: any-angle smoothing of the grid path (segments checked for feasibility).
    #[arg(long)]
    smooth: bool,
    /// Also write every grid point's table row (table.csv form) to this file.
    #[arg(long)]
    dump_grid: Option<PathBuf>,
    /// Label only the grid nodes the searches reach (city-scale grids: a 2 x 2 km x 100 m grid at 2 m in
    /// seconds): the same route; no plan.png, --dump-grid or --smooth, and summary.json's grid_points and
    /// feasible_points are null (labelled_columns says how much was labelled).
    #[arg(long)]
    lazy: bool,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Mission heights (DIR/mission.plan, DIR/mission.waypoints): relative to home, or amsl (EGM2008).
    #[arg(long, default_value = "relative")]
    mission_alt: String,
    /// Mission cruise speed, m/s.
    #[arg(long, default_value_t = 5.0)]
    mission_speed: f64,
}

/// The frame's origin for `summary.json` (what `navigate --frame` and `stream --frame` read):
/// lat/lon, ellipsoidal height and the mean-sea-level height of the origin. Only ENU frames have one.
pub fn origin_json(frame: &planner::map::Frame) -> serde_json::Value {
    match frame {
        planner::map::Frame::Enu(f) => {
            let o = f.origin();
            serde_json::json!({
                "lat_deg": o.lat_deg,
                "lon_deg": o.lon_deg,
                "h_ellipsoid_m": o.alt_m,
                "vertical_datum": "WGS-84 ellipsoid",
                "h_msl_m": geodesy::geoid::msl_from_ellipsoidal(o.lat_deg, o.lon_deg, o.alt_m),
                "msl_datum": geodesy::geoid::VERTICAL_DATUM,
            })
        }
        _ => serde_json::Value::Null,
    }
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum AlgArg {
    Dijkstra,
    Astar,
    AstarGrid,
}

/// Height of the default grid above the map's ground, metres (SPEC 6: 60 m, a UAV's usual ceiling band).
const DEFAULT_GRID_HEIGHT_M: f64 = 60.0;

fn header(towers: &[Transmitter]) -> String {
    let mut h = "i,x_m,y_m,z_m".to_string();
    for tw in towers {
        let _ = write!(h, ",nlos_{}", tw.pci);
    }
    for tw in towers {
        let _ = write!(h, ",multipath_{}", tw.pci);
    }
    h.push('\n');
    h
}

/// One table.csv row from a node's flags (bit m NLOS for tower m, bit 32 + m multipath).
fn row(out: &mut String, i: usize, p: [f64; 3], towers: usize, flags: u64) {
    let _ = write!(out, "{i},{:.3},{:.3},{:.3}", p[0], p[1], p[2]);
    for m in 0..towers {
        let _ = write!(out, ",{}", (flags >> m) & 1);
    }
    for m in 0..towers {
        let _ = write!(out, ",{}", (flags >> (32 + m)) & 1);
    }
    out.push('\n');
}

/// What the outputs need from either plan (eager with its whole table, or lazy).
struct Outcome<'t> {
    waypoints: Vec<[f64; 3]>,
    /// Each waypoint's flags.
    flags: Vec<u64>,
    shortest: Vec<[f64; 3]>,
    length_m: f64,
    grid_length_m: f64,
    shortest_length_m: f64,
    settled: usize,
    timings_s: Vec<(String, f64)>,
    warnings: Vec<String>,
    volumes: planner::table::VolumeStats,
    /// The whole table (eager plans only).
    table: Option<&'t GridTable>,
    labelled_columns: Option<usize>,
}

fn write(path: &Path, s: &str) -> anyhow::Result<()> {
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

fn line_feature(map: &Map, name: &str, pts: &[[f64; 3]]) -> serde_json::Value {
    let coords: Vec<[f64; 3]> = pts.iter().map(|p| map.frame.to_world(*p)).collect();
    serde_json::json!({"type": "Feature", "properties": {"name": name},
        "geometry": {"type": "LineString", "coordinates": coords}})
}

/// The planner's configuration from the flags.
fn planner_config(a: &Args, gnss_sigma_h_m: f64, gnss_sigma_v_m: f64) -> PlannerConfig {
    PlannerConfig {
        tau_max_m: a.tau_max,
        tau_min_m: a.tau_min,
        multipath: if a.exact_tau {
            MultipathMode::HullExact
        } else {
            MultipathMode::Hull
        },
        blocked_reflections: a.blocked_reflections,
        lambda_bar_m2: a.lambda_max,
        gnss_sigma_h_m,
        gnss_sigma_v_m,
        sigma_cell2_m2: a.sigma_cell2,
        algorithm: match a.algorithm {
            AlgArg::Dijkstra => Algorithm::Dijkstra,
            AlgArg::Astar => Algorithm::Astar,
            AlgArg::AstarGrid => Algorithm::AstarGrid,
        },
        smooth: a.smooth,
    }
}

/// A plan whose table is labelled only where the search goes (`--lazy`): no whole table to dump or draw.
#[allow(clippy::too_many_arguments)]
fn plan_lazy(
    map: &Map,
    towers: &[Transmitter],
    start: [f64; 3],
    target: [f64; 3],
    bounds: [f64; 6],
    resolution: f64,
    cfg: &PlannerConfig,
) -> anyhow::Result<Outcome<'static>> {
    let index = planner::index::BuildingIndex::new(&map.buildings);
    let mut p =
        planner::lazy::plan_lazy(map, &index, towers, start, target, bounds, resolution, cfg)?;
    let flags = p
        .waypoint_nodes
        .iter()
        .map(|&n| p.table.labels(n).0)
        .collect();
    Ok(Outcome {
        flags,
        shortest: p.shortest,
        length_m: p.length_m,
        grid_length_m: p.length_m,
        shortest_length_m: p.shortest_length_m,
        settled: p.settled,
        timings_s: p.timings_s,
        warnings: p.warnings,
        volumes: p.table.stats().clone(),
        table: None,
        labelled_columns: Some(p.table.labelled_columns()),
        waypoints: p.waypoints,
    })
}

/// `waypoints.csv`, `table.csv` (the waypoints' flags) and, with `--dump-grid`, every free grid point's flags.
fn write_tables(a: &Args, towers: &[Transmitter], o: &Outcome) -> anyhow::Result<()> {
    let mut wp = "i,x_m,y_m,z_m\n".to_string();
    let mut tb = header(towers);
    for (i, (p, &f)) in o.waypoints.iter().zip(&o.flags).enumerate() {
        let _ = writeln!(wp, "{i},{:.3},{:.3},{:.3}", p[0], p[1], p[2]);
        row(&mut tb, i, *p, towers.len(), f);
    }
    write(&a.out.join("waypoints.csv"), &wp)?;
    write(&a.out.join("table.csv"), &tb)?;
    if let (Some(d), Some(t)) = (&a.dump_grid, o.table) {
        let mut s = header(&t.towers);
        let mut i = 0;
        for idx in 0..t.grid.len() {
            if t.is_free(idx) {
                row(&mut s, i, t.grid.point(idx), t.towers.len(), t.flags[idx]);
                i += 1;
            }
        }
        write(d, &s)?;
    }
    Ok(())
}

/// `plan.geojson`: the planned and the shortest route and the towers, in the map's world CRS.
fn plan_geojson(map: &Map, towers: &[Transmitter], o: &Outcome) -> serde_json::Value {
    let mut feats = vec![
        line_feature(map, "planned", &o.waypoints),
        line_feature(map, "shortest", &o.shortest),
    ];
    for tw in towers {
        feats.push(
            serde_json::json!({"type": "Feature", "properties": {"name": "tower", "pci": tw.pci},
            "geometry": {"type": "Point", "coordinates": map.frame.to_world(tw.pos)}}),
        );
    }
    let mut gj = serde_json::json!({"type": "FeatureCollection", "features": feats});
    if map.frame.world_crs() != planner::map::LON_LAT_CRS {
        // Maps in a projected CRS other than RD New keep it (GeoJSON 2008 "crs" member): no conversion.
        gj["crs"] =
            serde_json::json!({"type": "name", "properties": {"name": map.frame.world_crs()}});
    }
    gj
}

/// `plan.png` at the waypoints' mean altitude (eager plans) and the closing log line.
fn finish(a: &Args, map: &Map, o: &Outcome) -> anyhow::Result<()> {
    let alt = o.waypoints.iter().map(|p| p[2]).sum::<f64>() / o.waypoints.len() as f64;
    match o.table {
        Some(t) => {
            planner::render::write_png(
                &a.out.join("plan.png"),
                map,
                t,
                alt,
                &o.shortest,
                &o.waypoints,
            )?;
            tracing::info!(
                "planned {:.1} m ({} waypoints; shortest {:.1} m) over {} feasible of {} points",
                o.length_m,
                o.waypoints.len(),
                o.shortest_length_m,
                t.feasible_points(),
                t.free_points()
            );
        }
        None => tracing::info!(
            "planned {:.1} m ({} waypoints; shortest {:.1} m), {} columns labelled (no plan.png with --lazy)",
            o.length_m,
            o.waypoints.len(),
            o.shortest_length_m,
            o.labelled_columns.unwrap_or(0)
        ),
    }
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let origin = super::numbers::origin(a.origin.as_deref())?;
    let mission_alt = cellnav::flight::mission::AltFrame::parse(&a.mission_alt)
        .ok_or_else(|| anyhow::anyhow!("--mission-alt {:?}: relative or amsl", a.mission_alt))?;
    if !(a.mission_speed.is_finite() && a.mission_speed > 0.0) {
        anyhow::bail!("--mission-speed {}: must be > 0 m/s", a.mission_speed);
    }
    let map = Map::load_with(
        &a.map,
        &planner::map::LoadOptions {
            origin,
            lod: a.lod.clone(),
        },
    )?;
    let towers = planner::towers::read(&a.towers, &map.frame)?;
    let start = super::numbers::floats::<3>(&a.start, "--start")?;
    let target = super::numbers::floats::<3>(&a.target, "--target")?;
    let [gh, gv] = super::numbers::floats::<2>(&a.gnss_sigma, "--gnss-sigma")?;
    let bounds = match &a.bounds {
        Some(s) => super::numbers::floats::<6>(s, "--bounds")?,
        None => {
            let e = map.extent();
            let g = map.ground_m();
            [e[0], e[1], g, e[3], e[4], g + DEFAULT_GRID_HEIGHT_M]
        }
    };
    let cfg = planner_config(&a, gh, gv);
    cfg.validate()?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    // A spinner on stderr while the table and the search run (seconds on city maps at fine grids);
    // indicatif hides it when stderr is not a terminal.
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.set_message(format!(
        "planning: table of {} buildings x {} towers at {} m, then the search",
        map.buildings.len(),
        towers.len(),
        a.resolution
    ));
    spinner.enable_steady_tick(std::time::Duration::from_millis(120));
    let eager;
    let o = if a.lazy {
        if a.dump_grid.is_some() {
            spinner.finish_and_clear();
            anyhow::bail!("--dump-grid needs the whole table; not available with --lazy");
        }
        let p = plan_lazy(&map, &towers, start, target, bounds, a.resolution, &cfg);
        spinner.finish_and_clear();
        p?
    } else {
        let plan = planner::planner::plan(&map, &towers, start, target, bounds, a.resolution, &cfg);
        spinner.finish_and_clear();
        eager = plan?;
        let t = &eager.table;
        Outcome {
            waypoints: eager.waypoints.clone(),
            flags: eager.waypoint_nodes.iter().map(|&n| t.flags[n]).collect(),
            shortest: eager.shortest.clone(),
            length_m: eager.length_m,
            grid_length_m: eager.grid_length_m,
            shortest_length_m: eager.shortest_length_m,
            settled: eager.settled,
            timings_s: eager.timings_s.clone(),
            warnings: eager.warnings.clone(),
            volumes: t.stats.clone(),
            table: Some(t),
            labelled_columns: None,
        }
    };
    for w in &o.warnings {
        eprintln!("warning: {w}");
    }
    write_tables(&a, &towers, &o)?;
    let timings: serde_json::Map<String, serde_json::Value> = o
        .timings_s
        .iter()
        .map(|(k, v)| (k.clone(), serde_json::json!(v)))
        .collect();
    let summary = serde_json::json!({
        "length_m": o.length_m,
        "grid_length_m": o.grid_length_m,
        "waypoints": o.waypoints.len(),
        "grid_points": o.table.map(|t| t.free_points()),
        "feasible_points": o.table.map(|t| t.feasible_points()),
        "labelled_columns": o.labelled_columns,
        "shortest_length_m": o.shortest_length_m,
        "algorithm": serde_json::to_value(cfg.algorithm)?,
        "settled_nodes": o.settled,
        "timings_s": timings,
        "config": cfg,
        "volumes": o.volumes,
        "map_skipped": map.skipped,
        "frame": map.frame.world_crs(),
        "vertical_reference": map.vertical_reference(),
        "ground_m": map.ground_m(),
        "bounds": bounds,
        "warnings": o.warnings,
        "origin": origin_json(&map.frame),
    });
    write(
        &a.out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    write(
        &a.out.join("plan.geojson"),
        &serde_json::to_string(&plan_geojson(&map, &towers, &o))?,
    )?;
    let wrote = cellnav::flight::mission::write_files(
        &a.out,
        &map.frame,
        &o.waypoints,
        a.mission_speed,
        mission_alt,
    )?;
    if !wrote {
        tracing::warn!(
            "no mission files: the map's frame ({}) has no lat/lon (give --origin for a local map)",
            map.frame.world_crs()
        );
    }
    finish(&a, &map, &o)
}
