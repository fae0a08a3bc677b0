//! The top view (paper Fig. 6c): the buildings shaded by height, the tower, the base, start and target,
//! both routes in their own colour and line style with each stretch coloured by what the receiver meets
//! there, a scale bar and north.

use super::canvas::{round_step, text_size, Canvas, Dash, GREY_TEXT, INK, TEXT, TITLE, WHITE};
use super::{legend_route, legend_state, samples, Outcome};
use crate::error::{Error, Result};
use crate::replay::link_state::LinkState;
use crate::replay::scenario::ScenarioFile;
use crate::replay::{Route, RouteOutcome};
use planner::building::{Building, V3};

/// The map is drawn about this many pixels along its longer side.
const MAP_PX: f64 = 1000.0;
/// Space around everything drawn, m.
const MARGIN_M: f64 = 15.0;
/// Title band above the map and legend band below it, pixels.
const TITLE_PX: usize = 70;
const LEGEND_PX: usize = 176;
/// Building labels only when there are few buildings (a city map would be a blur of text).
const MAX_LABELLED_BUILDINGS: usize = 30;
const TOWER: [u8; 3] = [120, 40, 160];
const BASE: [u8; 3] = [0, 125, 125];

/// Each route is drawn this far to its own side of its track, pixels (the planned one to the left of the
/// direction of flight, the shortest to the right), so that where they run together both show.
const SIDE_PX: f64 = 6.0;
/// The planner's map where the world flown differs from it (`[world]`): dashed, in a blue-green no
/// route, state or marker uses.
const PLANNER_MAP: [u8; 3] = [0, 150, 190];
const PLANNER_MAP_DASH: Dash = Dash { on: 7.0, off: 5.0 };
/// The legend's extra line for a world that differs from the planner's map, pixels.
const WORLD_LEGEND_PX: usize = 56;

/// `pts` moved `by` pixels to the left of the direction of travel (negative: to the right).
fn offset(pts: &[((f64, f64), LinkState)], by: f64) -> Vec<((f64, f64), LinkState)> {
    let n = pts.len();
    let mut normal = (0.0, 0.0);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let a = pts[i.saturating_sub(3)].0;
        let b = pts[(i + 3).min(n - 1)].0;
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let l = dx.hypot(dy);
        if l > 1e-6 {
            // Screen y grows downwards: the left of (dx, dy) is (dy, -dx).
            normal = (dy / l, -dx / l);
        }
        let p = pts[i].0;
        out.push(((p.0 + by * normal.0, p.1 + by * normal.1), pts[i].1));
    }
    out
}

/// A building's grey: lighter for low, darker for tall ones (black text stays readable on all).
fn building_grey(z_max: f64, tallest: f64) -> [u8; 3] {
    let f = (z_max / tallest.max(1.0)).clamp(0.0, 1.0);
    let g = (225.0 - 90.0 * f) as u8;
    [g, g, g]
}

pub fn draw(o: &Outcome) -> Result<Canvas> {
    let s = &o.scenario;
    let f = &s.file;
    let routes: Vec<_> = [Route::Shortest, Route::Planned]
        .iter()
        .filter_map(|r| o.routes.iter().find(|x| x.route == *r))
        .collect();
    let v = View::new(o, &routes)?;
    let extra = if s.world.is_some() {
        WORLD_LEGEND_PX
    } else {
        0
    };
    let mut cv = Canvas::new(v.w, TITLE_PX + v.mh + LEGEND_PX + extra);
    // The world flown is filled; where it differs from the planner's map, that map is outlined.
    let buildings = super::profile::flown(o);
    let tallest = buildings.iter().map(|b| b.z_max).fold(0.0, f64::max);
    draw_buildings(&mut cv, &v, buildings, tallest);
    if s.world.is_some() {
        draw_outlines(
            &mut cv,
            &v,
            &s.map.buildings,
            PLANNER_MAP,
            Some(PLANNER_MAP_DASH),
        );
    }
    draw_routes(&mut cv, &v, o, &routes);
    draw_markers(&mut cv, &v, f);
    draw_north_and_scale(&mut cv, &v);
    draw_legend(&mut cv, &v, f, &routes, tallest);
    if let Some(w) = &s.world {
        let ly = (TITLE_PX + v.mh + LEGEND_PX) as i64 - 8;
        cv.line(
            (14.0, ly as f64 + 7.0),
            (74.0, ly as f64 + 7.0),
            2.0,
            PLANNER_MAP,
            Some(PLANNER_MAP_DASH),
            0.0,
        );
        let ws = &w.summary;
        cv.text(
            "DASHED: THE PLANNER'S MAP. FILLED: THE WORLD FLOWN, WHICH DIFFERS FROM IT:",
            84,
            ly,
            TEXT,
            INK,
        );
        cv.text(
            &format!(
                "HEIGHT SIGMA {:.1} M, SHIFT SIGMA {:.1} M, {} OF {} BUILDINGS MISSING FROM THE MAP",
                ws.height_sigma_m,
                ws.shift_sigma_m,
                ws.missing.len(),
                ws.world_buildings
            ),
            84,
            ly + 26,
            TEXT,
            INK,
        );
    }
    Ok(cv)
}

/// The map's place on the canvas: metres to pixels, the map's pixel size and offsets.
struct View {
    /// The south-west corner drawn, metres.
    x0: f64,
    y0: f64,
    /// The extent drawn, metres.
    wm: f64,
    hm: f64,
    /// Pixels per metre.
    ppm: f64,
    /// The map's size in pixels, the canvas width and the map's left edge.
    mw: usize,
    mh: usize,
    w: usize,
    ox: f64,
    top: f64,
}

impl View {
    /// The extent of every building, tower, the base and both routes, with a margin.
    fn new(o: &Outcome, routes: &[&RouteOutcome]) -> Result<View> {
        let s = &o.scenario;
        let f = &s.file;
        let mut pts: Vec<[f64; 2]> = Vec::new();
        for b in s.map.buildings.iter().chain(super::profile::flown(o)) {
            let bb = b.footprint.bbox;
            pts.push([bb[0], bb[1]]);
            pts.push([bb[2], bb[3]]);
        }
        for t in &f.towers {
            pts.push([t.position[0], t.position[1]]);
        }
        pts.push([f.base.position[0], f.base.position[1]]);
        for r in routes {
            pts.extend(r.waypoints.iter().map(|p| [p[0], p[1]]));
        }
        let lo = pts
            .iter()
            .fold([f64::INFINITY; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
        let hi = pts.iter().fold([f64::NEG_INFINITY; 2], |a, p| {
            [a[0].max(p[0]), a[1].max(p[1])]
        });
        let (x0, y0) = (lo[0] - MARGIN_M, lo[1] - MARGIN_M);
        let (wm, hm) = (
            hi[0] - lo[0] + 2.0 * MARGIN_M,
            hi[1] - lo[1] + 2.0 * MARGIN_M,
        );
        if !(wm.is_finite() && hm.is_finite()) {
            return Err(Error::Invalid("top view: nothing to draw".into()));
        }
        let ppm = MAP_PX / wm.max(hm);
        let (mw, mh) = ((wm * ppm).ceil() as usize, (hm * ppm).ceil() as usize);
        let w = mw.max(1000);
        let ox = ((w - mw) / 2) as f64;
        Ok(View {
            x0,
            y0,
            wm,
            hm,
            ppm,
            mw,
            mh,
            w,
            ox,
            top: TITLE_PX as f64,
        })
    }

    fn to_px(&self, p: V3) -> (f64, f64) {
        (
            self.ox + (p[0] - self.x0) * self.ppm,
            self.top + (self.hm - (p[1] - self.y0)) * self.ppm,
        )
    }
}

/// Buildings: filled by height, outlined, labelled with id and height (on maps small enough).
fn draw_buildings(cv: &mut Canvas, v: &View, buildings: &[Building], tallest: f64) {
    let View {
        x0,
        y0,
        hm,
        ppm,
        ox,
        top,
        ..
    } = *v;
    for b in buildings {
        let bb = b.footprint.bbox;
        let (px0, py1) = v.to_px([bb[0], bb[1], 0.0]);
        let (px1, py0) = v.to_px([bb[2], bb[3], 0.0]);
        let grey = building_grey(b.z_max, tallest);
        for py in py0.floor() as i64..=py1.ceil() as i64 {
            for px in px0.floor() as i64..=px1.ceil() as i64 {
                let x = x0 + (px as f64 + 0.5 - ox) / ppm;
                let y = y0 + hm - (py as f64 + 0.5 - top) / ppm;
                if b.footprint.contains([x, y]) {
                    cv.set(px, py, grey);
                }
            }
        }
    }
    draw_outlines(cv, v, buildings, GREY_TEXT, None);
    if buildings.len() <= MAX_LABELLED_BUILDINGS {
        for b in buildings {
            let bb = b.footprint.bbox;
            let (cx, cy) = v.to_px([0.5 * (bb[0] + bb[2]), 0.5 * (bb[1] + bb[3]), 0.0]);
            // Name and height, else the height alone where the name does not fit.
            let width = (bb[2] - bb[0]) * ppm - 6.0;
            let fits = [
                format!("{} {:.0} M", b.id, b.z_max),
                format!("{:.0} M", b.z_max),
            ]
            .into_iter()
            .find(|t| (text_size(t, TEXT).0 as f64) < width);
            if let Some(t) = fits {
                let (tw, th) = text_size(&t, TEXT);
                cv.text(&t, cx as i64 - tw / 2, cy as i64 - th / 2, TEXT, INK);
            }
        }
    }
}

/// Routes: the shortest first, the planned on top; where they overlap the planned one shows.
fn draw_routes(cv: &mut Canvas, v: &View, o: &Outcome, routes: &[&RouteOutcome]) {
    for r in routes {
        let pts: Vec<_> = samples(o, r)
            .into_iter()
            .map(|(p, st)| (v.to_px(p), st))
            .collect();
        let side = match r.route {
            Route::Shortest => -SIDE_PX,
            Route::Planned => SIDE_PX,
        };
        let pts = offset(&pts, side);
        super::draw_route(cv, r.route, &pts);
        // The route's name beside it, a quarter of the way along, on its own side.
        if let Some(((x, y), _)) = pts.get(pts.len() / 4) {
            let (tw, th) = text_size("SHORTEST", TEXT);
            let k = pts.len() / 4;
            let a = pts[k.saturating_sub(3)].0;
            let b = pts[(k + 3).min(pts.len() - 1)].0;
            let l = (b.0 - a.0).hypot(b.1 - a.1).max(1e-9);
            let nrm = (
                (b.1 - a.1) / l * side.signum(),
                -(b.0 - a.0) / l * side.signum(),
            );
            let (lx, ly) = (x + nrm.0 * 26.0, y + nrm.1 * 26.0);
            let name = match r.route {
                Route::Shortest => "SHORTEST",
                Route::Planned => "PLANNED",
            };
            cv.label(
                name,
                lx as i64 - tw / 2,
                ly as i64 - th / 2,
                TEXT,
                super::route_colour(r.route),
            );
        }
    }
}

/// Tower(s), base, start and target, labelled.
fn draw_markers(cv: &mut Canvas, v: &View, f: &ScenarioFile) {
    for t in &f.towers {
        let (x, y) = v.to_px(t.position);
        for dy in -9i64..=9 {
            let half = (dy + 9) / 2;
            for dx in -half..=half {
                cv.set(x as i64 + dx, y as i64 + dy, TOWER);
            }
        }
        cv.label(
            &format!("TOWER PCI {} ({:.0} M HIGH)", t.pci, t.position[2]),
            x as i64 + 14,
            y as i64 - 7,
            TEXT,
            TOWER,
        );
    }
    let (bx, by) = v.to_px(f.base.position);
    cv.fill(
        bx as i64 - 7,
        by as i64 - 7,
        bx as i64 + 7,
        by as i64 + 7,
        BASE,
    );
    cv.label("BASE", bx as i64 + 12, by as i64 - 7, TEXT, BASE);
    for (p, name, dx) in [
        (f.flight.start, "START", -70i64),
        (f.flight.target, "TARGET", 14),
    ] {
        let (x, y) = v.to_px(p);
        cv.disc(x, y, 9.0, INK);
        cv.disc(x, y, 6.0, WHITE);
        cv.label(name, x as i64 + dx, y as i64 - 26, TEXT, INK);
    }
}

/// The footprints' outlines in `colour` (dashed: continued dash phase along each ring).
fn draw_outlines(
    cv: &mut Canvas,
    v: &View,
    buildings: &[Building],
    colour: [u8; 3],
    dash: Option<Dash>,
) {
    for b in buildings {
        for ring in &b.footprint.rings {
            let mut phase = 0.0;
            for (k, a) in ring.iter().enumerate() {
                let c = ring[(k + 1) % ring.len()];
                phase = cv.line(
                    v.to_px([a[0], a[1], 0.0]),
                    v.to_px([c[0], c[1], 0.0]),
                    if dash.is_some() { 2.0 } else { 1.0 },
                    colour,
                    dash,
                    phase,
                );
            }
        }
    }
}

/// North arrow (top right of the map), scale bar (bottom left) and the map's frame.
fn draw_north_and_scale(cv: &mut Canvas, v: &View) {
    let View {
        wm,
        ppm,
        mw,
        mh,
        ox,
        ..
    } = *v;
    let (nx, ny) = (ox as i64 + mw as i64 - 40, TITLE_PX as i64 + 20);
    cv.line(
        (nx as f64, ny as f64 + 50.0),
        (nx as f64, ny as f64 + 12.0),
        3.0,
        INK,
        None,
        0.0,
    );
    for k in 0..10i64 {
        cv.fill(nx - k, ny + k + 2, nx + k, ny + k + 2, INK);
    }
    cv.label("N", nx - 5, ny + 56, TEXT, INK);
    let bar_m = round_step(wm, 5.0);
    let bar_px = (bar_m * ppm) as i64;
    let (sx, sy) = (ox as i64 + 20, TITLE_PX as i64 + mh as i64 - 30);
    cv.fill(sx - 6, sy - 8, sx + bar_px + 90, sy + 22, WHITE);
    cv.fill(sx, sy, sx + bar_px, sy + 5, INK);
    cv.fill(sx, sy - 5, sx + 2, sy + 10, INK);
    cv.fill(sx + bar_px - 2, sy - 5, sx + bar_px, sy + 10, INK);
    cv.text(
        &format!("{bar_m:.0} M"),
        sx + bar_px + 10,
        sy - 3,
        TEXT,
        INK,
    );
    cv.frame(
        ox as i64,
        TITLE_PX as i64,
        ox as i64 + mw as i64 - 1,
        TITLE_PX as i64 + mh as i64 - 1,
        INK,
    );
}

/// Title and legend.
fn draw_legend(
    cv: &mut Canvas,
    v: &View,
    f: &ScenarioFile,
    routes: &[&RouteOutcome],
    tallest: f64,
) {
    let (mh, ppm) = (v.mh, v.ppm);
    cv.text(
        "TOP VIEW: THE SHORTEST AND THE PLANNED ROUTE",
        12,
        10,
        TITLE,
        INK,
    );
    let alt = |r: Route| {
        routes
            .iter()
            .find(|x| x.route == r)
            .map(|x| {
                let z = x.waypoints.iter().map(|p| p[2]);
                (
                    z.clone().fold(f64::INFINITY, f64::min),
                    z.fold(f64::NEG_INFINITY, f64::max),
                )
            })
            .unwrap_or((0.0, 0.0))
    };
    let (s_lo, s_hi) = alt(Route::Shortest);
    let (p_lo, p_hi) = alt(Route::Planned);
    cv.text(
        &format!(
            "ALTITUDES DIFFER: SHORTEST {s_lo:.0}-{s_hi:.0} M, PLANNED {p_lo:.0}-{p_hi:.0} M (SEE PROFILES.PNG)"
        ),
        12,
        44,
        TEXT,
        GREY_TEXT,
    );
    let ly = (TITLE_PX + mh + 14) as i64;
    let len = |r: Route| {
        routes
            .iter()
            .find(|x| x.route == r)
            .map_or(0.0, |x| x.length_m)
    };
    let x = legend_route(
        cv,
        Route::Shortest,
        14,
        ly,
        &format!("SHORTEST ROUTE ({:.0} M)", len(Route::Shortest)),
    );
    legend_route(
        cv,
        Route::Planned,
        x,
        ly,
        &format!("PLANNED ROUTE ({:.0} M)", len(Route::Planned)),
    );
    let many = if f.towers.len() > 1 { "S (WORST)" } else { "" };
    cv.text(
        &format!("INSIDE EACH ROUTE: WHAT THE RECEIVER GETS FROM THE TOWER{many} AT THAT POINT"),
        14,
        ly + 32,
        TEXT,
        INK,
    );
    let b_max = f.planner.b_max_m;
    let x = legend_state(cv, LinkState::Clean, 14, ly + 56, "CLEAN LINE OF SIGHT");
    let x = legend_state(
        cv,
        LinkState::Multipath,
        x,
        ly + 56,
        &format!("MULTIPATH BIAS > {b_max:.0} M"),
    );
    legend_state(
        cv,
        LinkState::Nlos,
        x,
        ly + 56,
        "NLOS: LINE OF SIGHT BLOCKED",
    );
    cv.fill(
        14,
        ly + 92,
        44,
        ly + 102,
        building_grey(0.3 * tallest, tallest),
    );
    cv.fill(44, ly + 92, 74, ly + 102, building_grey(tallest, tallest));
    cv.text(
        "BUILDINGS, DARKER IS TALLER (NAME AND ROOF HEIGHT ABOVE GROUND)",
        84,
        ly + 90,
        TEXT,
        INK,
    );
    cv.text(
        &format!(
            "EACH ROUTE IS DRAWN {:.1} M TO ITS OWN SIDE, SO BOTH SHOW WHERE THEY RUN TOGETHER",
            SIDE_PX / ppm
        ),
        14,
        ly + 124,
        TEXT,
        GREY_TEXT,
    );
}
