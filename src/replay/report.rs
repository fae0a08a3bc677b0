//! The replay's files: report.json (SPEC section 6, with per-run values and both levels), report.md with
//! the paper's Table II next to ours, the map with both routes and the volumes (paper Fig. 6-7), the x/y
//! error plots with +-3 sigma (Fig. 8), the routes' waypoints and the effective scenario.

use super::{Outcome, Route, RouteOutcome, RouteRun};
use crate::error::{Error, Result};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path;

/// The paper's Table II: 2-D RMSE and maximum error (m) of the shortest and the prescribed trajectory.
pub const PAPER_RMSE_2D_M: [f64; 2] = [3.03, 2.10];
pub const PAPER_MAX_ERROR_2D_M: [f64; 2] = [8.92, 3.67];
/// The paper's reductions, percent (Table II).
pub const PAPER_REDUCTION_PCT: [f64; 2] = [30.69, 58.86];

/// Mean, sample standard deviation, minimum and maximum.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Spread {
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    pub fn of(v: &[f64]) -> Option<Spread> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = if v.len() > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Some(Spread {
            mean,
            std: var.sqrt(),
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// A level's figures for one route (means over its runs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelFigures {
    pub rmse_2d: Spread,
    pub max_error_2d: Spread,
    pub rmse_3d: Spread,
    pub within_3sigma: Spread,
}

/// The figures of `runs`; None without runs.
pub fn figures(runs: &[RouteRun]) -> Option<LevelFigures> {
    let col = |f: &dyn Fn(&RouteRun) -> f64| runs.iter().map(f).collect::<Vec<_>>();
    Some(LevelFigures {
        rmse_2d: Spread::of(&col(&|r| r.accuracy.rmse_2d_m))?,
        max_error_2d: Spread::of(&col(&|r| r.accuracy.max_error_2d_m))?,
        rmse_3d: Spread::of(&col(&|r| r.accuracy.rmse_3d_m))?,
        within_3sigma: Spread::of(&col(&|r| r.accuracy.within_3sigma_fraction))?,
    })
}

/// Percent reduction from `a` (shortest) to `b` (planned).
pub fn reduction_pct(a: f64, b: f64) -> f64 {
    if a > 0.0 {
        100.0 * (1.0 - b / a)
    } else {
        0.0
    }
}

fn route(o: &Outcome, r: Route) -> Option<&RouteOutcome> {
    o.routes.iter().find(|x| x.route == r)
}

/// Which level the headline uses: the signal level when it ran (SPEC section 7), else the measurement level.
pub fn headline_level(o: &Outcome) -> &'static str {
    if o.routes.iter().all(|r| !r.signal.is_empty()) {
        "signal"
    } else {
        "measurement"
    }
}

/// The level of the measurement-level runs under Table I's printed clock.
pub const TABLE_I_CLOCK: &str = "table_i_clock";

/// The level of the measurement-level runs through the first-order channel.
pub const FIRST_ORDER_CHANNEL: &str = "first_order_channel";

fn runs_of<'a>(r: &'a RouteOutcome, level: &str) -> &'a [RouteRun] {
    match level {
        "signal" => &r.signal,
        TABLE_I_CLOCK => &r.table_i_clock,
        FIRST_ORDER_CHANNEL => &r.first_order_channel,
        _ => &r.measurement,
    }
}

/// The headline (level, shortest, planned) figures.
pub fn headline(o: &Outcome) -> Option<(&'static str, LevelFigures, LevelFigures)> {
    let lv = headline_level(o);
    let s = figures(runs_of(route(o, Route::Shortest)?, lv))?;
    let p = figures(runs_of(route(o, Route::Planned)?, lv))?;
    Some((lv, s, p))
}

/// Reductions (rmse_2d, max_error_2d) in percent at `level`.
pub fn reductions(o: &Outcome, level: &str) -> Option<(f64, f64)> {
    let s = figures(runs_of(route(o, Route::Shortest)?, level))?;
    let p = figures(runs_of(route(o, Route::Planned)?, level))?;
    Some((
        reduction_pct(s.rmse_2d.mean, p.rmse_2d.mean),
        reduction_pct(s.max_error_2d.mean, p.max_error_2d.mean),
    ))
}

/// A route's figures: the means over the runs, the standard deviations next to them and the spread.
fn path_json(r: &RouteOutcome, f: &LevelFigures) -> Value {
    json!({
        "length_m": r.length_m,
        "rmse_2d_m": f.rmse_2d.mean,
        "max_error_2d_m": f.max_error_2d.mean,
        "rmse_3d_m": f.rmse_3d.mean,
        "within_3sigma_fraction": f.within_3sigma.mean,
        "rmse_2d_std_m": f.rmse_2d.std,
        "max_error_2d_std_m": f.max_error_2d.std,
        "spread": {
            "rmse_2d_m": f.rmse_2d,
            "max_error_2d_m": f.max_error_2d,
            "rmse_3d_m": f.rmse_3d,
            "within_3sigma_fraction": f.within_3sigma,
        },
    })
}

fn level_json(o: &Outcome, level: &str) -> Value {
    let mut paths = serde_json::Map::new();
    for r in &o.routes {
        let runs = runs_of(r, level);
        let Some(f) = figures(runs) else { continue };
        let mut v = path_json(r, &f);
        v["per_run"] = serde_json::to_value(runs).unwrap_or(Value::Null);
        paths.insert(r.route.name().into(), v);
    }
    let red = reductions(o, level).map(|(a, b)| json!({"rmse_2d": a, "max_error_2d": b}));
    let runs = o.routes.first().map_or(0, |r| runs_of(r, level).len());
    json!({"runs": runs, "paths": paths, "reduction_pct": red})
}

/// report.json as a value.
pub fn report_json(o: &Outcome) -> Value {
    let f = &o.scenario.file;
    let (shortest, planned) = (route(o, Route::Shortest), route(o, Route::Planned));
    let mut paths = serde_json::Map::new();
    let mut red = Value::Null;
    let mut level = Value::Null;
    let mut runs = 0;
    if let (Some((lv, fs, fp)), Some(s), Some(p)) = (headline(o), shortest, planned) {
        paths.insert("shortest".into(), path_json(s, &fs));
        paths.insert("planned".into(), path_json(p, &fp));
        red = json!({
            "rmse_2d": reduction_pct(fs.rmse_2d.mean, fp.rmse_2d.mean),
            "max_error_2d": reduction_pct(fs.max_error_2d.mean, fp.max_error_2d.mean),
        });
        level = json!(lv);
        runs = runs_of(s, lv).len();
    }
    let ratio = match (shortest, planned) {
        (Some(s), Some(p)) if s.length_m > 0.0 => json!(p.length_m / s.length_m),
        _ => Value::Null,
    };
    let channel: Vec<Value> = o
        .routes
        .iter()
        .map(|r| {
            json!({
                "route": r.route.name(),
                "epochs": r.epochs,
                "unseen_epochs_per_tower": f.towers.iter().zip(&r.unseen_epochs)
                    .map(|(t, n)| json!({"pci": t.pci, "epochs": n})).collect::<Vec<_>>(),
                "acquired_pcis": r.acquired,
                "gnss": r.gnss,
                "duration_s": r.duration_s,
                "waypoints": r.waypoints.len(),
            })
        })
        .collect();
    let mut v = json!({
        "scenario": f.name,
        "runs": runs,
        "headline_level": level,
        "paths": paths,
        "reduction_pct": red,
        "planned_over_shortest_length": ratio,
        "paper_table_ii": {
            "shortest": {"rmse_2d_m": PAPER_RMSE_2D_M[0], "max_error_2d_m": PAPER_MAX_ERROR_2D_M[0]},
            "planned": {"rmse_2d_m": PAPER_RMSE_2D_M[1], "max_error_2d_m": PAPER_MAX_ERROR_2D_M[1]},
            "reduction_pct": {"rmse_2d": PAPER_REDUCTION_PCT[0], "max_error_2d": PAPER_REDUCTION_PCT[1]},
        },
        "signal_level": level_json(o, "signal"),
        "measurement_level": level_json(o, "measurement"),
        "table_i_clock_measurement_level": level_json(o, TABLE_I_CLOCK),
        "first_order_channel_measurement_level": level_json(o, FIRST_ORDER_CHANNEL),
        "thresholds": o.thresholds,
        "planner": {
            "config": o.planner_config,
            "length_m": o.plan.length_m,
            "grid_shortest_length_m": o.plan.shortest_length_m,
            "grid_points": o.plan.table.free_points(),
            "feasible_points": o.plan.table.feasible_points(),
            "volumes": o.plan.table.stats,
        },
        "channel": channel,
        "timings_s": o.timings,
    });
    if let (Some(w), Some(obj)) = (world_json(o), v.as_object_mut()) {
        obj.insert("world".into(), w);
    }
    v
}

/// Where the scenario's map comes from: its file, or inline buildings.
fn map_source(o: &Outcome) -> String {
    let m = &o.scenario.file.map;
    match (&m.file, m.buildings.len()) {
        (Some(f), 0) => f.display().to_string(),
        (Some(f), n) => format!("{} and {n} inline buildings", f.display()),
        (None, n) => format!("{n} inline buildings"),
    }
}

/// report.json `world` when `[world]` is given: both maps, the perturbation, and how much of each route
/// runs inside the world's buildings.
fn world_json(o: &Outcome) -> Option<Value> {
    let w = o.scenario.world.as_ref()?;
    let src = map_source(o);
    let inside: serde_json::Map<String, Value> = o
        .routes
        .iter()
        .map(|r| {
            (
                r.route.name().to_string(),
                json!(super::map_error::length_inside_m(&w.map, &r.waypoints)),
            )
        })
        .collect();
    Some(json!({
        "planner_map": {
            "source": src,
            "buildings": o.scenario.map.buildings.len(),
            "note": "the scenario's map without the buildings listed in perturbation.missing, unperturbed",
        },
        "world_map": {
            "source": format!("{src}, perturbed by [world] seed {}", w.summary.seed),
            "buildings": w.map.buildings.len(),
            "vegetation_volumes": w.vegetation.len(),
        },
        "perturbation": w.summary,
        "route_inside_world_buildings_m": inside,
    }))
}

/// report.md's paragraph on the world when it is not the planner's map.
fn world_md(md: &mut String, o: &Outcome) {
    let Some(w) = o.scenario.world.as_ref() else {
        return;
    };
    let s = &w.summary;
    let src = map_source(o);
    let _ = writeln!(md, "## World and map\n");
    let _ = writeln!(
        md,
        "The planner planned on **{src}** ({} buildings{}); the UAVs flew through a **perturbed world** made from \
         it with `[world]` seed {}: {} buildings, height error sigma {:.2} m (drawn RMS {:.2} m, max {:.2} m), \
         footprint shift sigma {:.2} m per axis (drawn RMS {:.2} m, max {:.2} m), missing fraction {:.3}, \
         vegetation {}.\n",
        o.scenario.map.buildings.len(),
        if s.missing.is_empty() {
            String::new()
        } else {
            format!("; not on it: {}", s.missing.join(", "))
        },
        s.seed,
        s.world_buildings,
        s.height_sigma_m,
        s.height_error_rms_m,
        s.height_error_max_m,
        s.shift_sigma_m,
        s.shift_rms_m,
        s.shift_max_m,
        s.missing_fraction,
        match s.vegetation_model {
            Some(m) => format!("{} volumes ({m})", w.vegetation.len()),
            None if s.vegetation => "none in the map".to_string(),
            None => "off".to_string(),
        }
    );
    for r in &o.routes {
        let m = super::map_error::length_inside_m(&w.map, &r.waypoints);
        if m > 0.0 {
            let _ = writeln!(
                md,
                "The {} route runs {m:.1} m inside the world's buildings (planned on a map that lacks or misplaces them).\n",
                r.route.name()
            );
        }
    }
}

/// The sensitivity rows under Table II: the same flight and seeds at measurement level under Table I's
/// printed clock PSDs, and through the first-order channel (each row only when it ran).
fn sensitivity_md(md: &mut String, s: Option<&RouteOutcome>, p: Option<&RouteOutcome>) {
    let (Some(s), Some(p)) = (s, p) else { return };
    let rows = [
        (TABLE_I_CLOCK, "same flight, Table I's printed clock"),
        (
            FIRST_ORDER_CHANNEL,
            "same flight, the first-order channel (no ground, no diffraction)",
        ),
    ];
    let ran: Vec<_> = rows
        .iter()
        .filter_map(|&(level, name)| {
            let (a, b) = (runs_of(s, level), runs_of(p, level));
            Some((name, a.len(), figures(a)?, figures(b)?))
        })
        .collect();
    let Some(&(_, n, _, _)) = ran.first() else {
        return;
    };
    let _ = writeln!(
        md,
        "| measurement level, {n} runs | shortest RMSE [m] | planned RMSE [m] | RMSE reduction | shortest max [m] | \
         planned max [m] | max reduction |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for (name, _, fs, fp) in &ran {
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {:.2}% | {} | {} | {:.2}% |",
            pm(&fs.rmse_2d),
            pm(&fp.rmse_2d),
            reduction_pct(fs.rmse_2d.mean, fp.rmse_2d.mean),
            pm(&fs.max_error_2d),
            pm(&fp.max_error_2d),
            reduction_pct(fs.max_error_2d.mean, fp.max_error_2d.mean),
        );
    }
    let _ = writeln!(md);
    if !s.table_i_clock.is_empty() {
        let _ = writeln!(
            md,
            "Table I prints clock PSDs of S_wdt {:.0e} s and S_wdtdot {:.2e} 1/s, 10^4 times an OCXO's; under them the \
             clock state absorbs the one tower's pseudorange, multipath and all, so both routes follow GNSS (the row \
             above). The paper's receiver ran on a GPS-disciplined oscillator, so this scenario's filter and simulated \
             clock take the OCXO values instead (docs/replay.md, \"The clock PSDs of Table I\").\n",
            navigator::model::S_WDT_S,
            navigator::model::S_WDTDOT_PER_S
        );
    }
    if !s.first_order_channel.is_empty() {
        let _ = writeln!(
            md,
            "The first-order channel is the replay's world before the ground, second-order reflections and edge \
             diffraction were traced: there the hall's shadow receives only the library wall's biased echo, and \
             nothing adds the ground's short echo to every pseudorange (docs/replay_channel.md, \"The demo \
             under the richer channel\").\n"
        );
    }
}

fn pm(s: &Spread) -> String {
    format!("{:.2} ± {:.2}", s.mean, s.std)
}

/// report.md: the Table II comparison and what was run.
pub fn report_md(o: &Outcome) -> String {
    let f = &o.scenario.file;
    let mut md = String::new();
    let _ = writeln!(md, "# Replay: {}\n", f.name);
    if !f.description.is_empty() {
        let _ = writeln!(md, "{}\n", f.description.trim());
    }
    let (s, p) = (route(o, Route::Shortest), route(o, Route::Planned));
    if let (Some(s), Some(p)) = (s, p) {
        let _ = writeln!(
            md,
            "Routes: shortest {:.1} m, planned {:.1} m ({:.2}x). Thresholds: {} (tau_min {}, tau_max {:.1} m). \
             Towers: {}.\n",
            s.length_m,
            p.length_m,
            p.length_m / s.length_m.max(1e-9),
            o.thresholds.source,
            o.thresholds
                .tau_min_m
                .map_or("off".to_string(), |t| format!("{t:.1} m")),
            o.thresholds.tau_max_m,
            f.towers.len()
        );
    }
    world_md(&mut md, o);
    let _ = writeln!(md, "## Table II: navigation performance\n");
    let _ = writeln!(
        md,
        "| trajectory | paper 2-D RMSE [m] | paper max [m] | signal level RMSE [m] | signal level max [m] | \
         measurement level RMSE [m] (mean ± std) | measurement level max [m] |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let sig = [s, p].map(|r| r.and_then(|r| figures(&r.signal)));
    let mea = [s, p].map(|r| r.and_then(|r| figures(&r.measurement)));
    for (i, name) in ["Shortest", "Planned"].iter().enumerate() {
        let sg = sig[i].as_ref();
        let me = mea[i].as_ref();
        let _ = writeln!(
            md,
            "| {name} | {:.2} | {:.2} | {} | {} | {} | {} |",
            PAPER_RMSE_2D_M[i],
            PAPER_MAX_ERROR_2D_M[i],
            sg.map_or("-".into(), |x| pm(&x.rmse_2d)),
            sg.map_or("-".into(), |x| pm(&x.max_error_2d)),
            me.map_or("-".into(), |x| pm(&x.rmse_2d)),
            me.map_or("-".into(), |x| pm(&x.max_error_2d)),
        );
    }
    let rs = reductions(o, "signal");
    let rm = reductions(o, "measurement");
    let _ = writeln!(
        md,
        "| Reduction | {:.2}% | {:.2}% | {} | {} | {} | {} |\n",
        PAPER_REDUCTION_PCT[0],
        PAPER_REDUCTION_PCT[1],
        rs.map_or("-".into(), |r| format!("{:.2}%", r.0)),
        rs.map_or("-".into(), |r| format!("{:.2}%", r.1)),
        rm.map_or("-".into(), |r| format!("{:.2}%", r.0)),
        rm.map_or("-".into(), |r| format!("{:.2}%", r.1)),
    );
    let runs = |r: Option<&RouteOutcome>, level: &str| r.map_or(0, |r| runs_of(r, level).len());
    sensitivity_md(&mut md, s, p);
    let _ = writeln!(
        md,
        "Signal level: {} run(s), I/Q through acquisition and tracking. Measurement level: {} Monte-Carlo run(s) \
         (the receiver's bias model on the same ray-traced channel). Values are mean ± standard deviation over \
         the runs; reductions compare the means.\n",
        runs(s, "signal"),
        runs(s, "measurement")
    );
    let _ = writeln!(
        md,
        "## Differential pseudorange errors (the multipath the EKF saw)\n"
    );
    let _ = writeln!(md, "| route | level | mean [m] | RMS [m] | max abs [m] |");
    let _ = writeln!(md, "|---|---|---|---|---|");
    for r in [s, p].into_iter().flatten() {
        for (lv, runs) in [("signal", &r.signal), ("measurement", &r.measurement)] {
            if let Some(x) = runs.first() {
                let _ = writeln!(
                    md,
                    "| {} | {lv} (seed {}) | {:.2} | {:.2} | {:.2} |",
                    r.route.name(),
                    x.seed,
                    x.drho_error.mean_m,
                    x.drho_error.rms_m,
                    x.drho_error.max_abs_m
                );
            }
        }
    }
    let _ = writeln!(
        md,
        "\n## Figures\n\n- `top_view.png`: the map from above with the tower, the base, start and target; the shortest route \
         (dashed black edge) and the planned route (solid blue edge), each stretch coloured inside by what the receiver \
         meets from the tower there: green clean, orange multipath beyond b_max, red NLOS (paper Fig. 6c).\n\
         - `profiles.png`: each route's altitude along it over the buildings beneath it, in the same colours.\n\
         - `errors_shortest.png`, `errors_planned.png` (and `.svg`): x and y errors with +-3 sigma on the same scales, \
         shaded where the receiver met multipath or NLOS (paper Fig. 8), {} level, first run.\n\
         - `plan.png`: the planner's own table at one altitude slice ({:.0} m): its NLOS (salmon) and multipath \
         (yellow) regions at that height only.\n",
        headline_level(o),
        p.map_or(0.0, |p| p.waypoints.iter().map(|w| w[2]).sum::<f64>() / p.waypoints.len().max(1) as f64)
    );
    let t = &o.timings;
    let _ = writeln!(
        md,
        "## Timings\n\nthresholds {:.2} s, plan {:.2} s, channel tracks {:.2} s, measurement runs {:.2} s, signal runs \
         {:.2} s ({} samples, {:.2} Msps), total {:.2} s.",
        t.thresholds,
        t.plan,
        t.channel_tracks,
        t.measurement_runs,
        t.signal_runs,
        t.signal_samples,
        t.signal_samples_per_s / 1e6,
        t.total
    );
    md
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

fn waypoints_csv(r: &RouteOutcome) -> String {
    let mut s = "i,x_m,y_m,z_m\n".to_string();
    for (i, p) in r.waypoints.iter().enumerate() {
        let _ = writeln!(s, "{i},{:.3},{:.3},{:.3}", p[0], p[1], p[2]);
    }
    s
}

/// The channel along a route: per epoch the truth position and, per tower, the pseudorange bias over the
/// geometric range (empty when the tower is not received).
fn channel_csv(o: &Outcome, r: &RouteOutcome) -> String {
    let f = &o.scenario.file;
    let mut s = "t_s,x_m,y_m,z_m".to_string();
    for t in &f.towers {
        let _ = write!(s, ",bias_{}_m", t.pci);
    }
    s.push('\n');
    let traj = super::flight::Trajectory::new(&r.waypoints, f.flight.speed_mps)
        .with_hover(f.flight.hover_s)
        .with_accel(f.flight.accel_mps2);
    for (k, t) in r.track.t.iter().enumerate() {
        let p = traj.at(*t).0;
        let _ = write!(s, "{t:.2},{:.2},{:.2},{:.2}", p[0], p[1], p[2]);
        for seen in &r.track.seen[k] {
            match seen {
                Some(x) => {
                    let _ = write!(s, ",{:.3}", x.bias_m);
                }
                None => s.push(','),
            }
        }
        s.push('\n');
    }
    s
}

/// Writes every file of the replay into `dir` (created if missing).
pub fn write_all(o: &Outcome, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write(
        &dir.join("scenario.effective.toml"),
        &o.scenario.effective_toml(),
    )?;
    let v = report_json(o);
    let text = serde_json::to_string_pretty(&v)
        .map_err(|e| Error::Invalid(format!("report.json: {e}")))?;
    write(&dir.join("report.json"), &text)?;
    write(&dir.join("report.md"), &report_md(o))?;
    let lv = headline_level(o);
    for r in &o.routes {
        write(
            &dir.join(format!("waypoints_{}.csv", r.route.name())),
            &waypoints_csv(r),
        )?;
        write(
            &dir.join(format!("channel_{}.csv", r.route.name())),
            &channel_csv(o, r),
        )?;
        if let Some(run) = runs_of(r, lv).first() {
            write(
                &dir.join(format!("errors_{}.svg", r.route.name())),
                &navigator::plot::error_plot_svg(&run.errors),
            )?;
        }
    }
    if let (Some(s), Some(p)) = (route(o, Route::Shortest), route(o, Route::Planned)) {
        let alt = p.waypoints.iter().map(|w| w[2]).sum::<f64>() / p.waypoints.len().max(1) as f64;
        planner::render::write_png(
            &dir.join("plan.png"),
            &o.scenario.map,
            &o.plan.table,
            alt,
            &s.waypoints,
            &p.waypoints,
        )?;
    }
    super::figures::write_all(o, dir)?;
    Ok(())
}
