//! The side profiles: per route, altitude against distance along it, with the buildings beneath it
//! and each stretch coloured by what the receiver meets there (the same colours as the top view).

use super::canvas::{round_step, text_size, Canvas, GREY_TEXT, INK, TEXT, TITLE};
use super::{legend_route, legend_state, samples, Outcome};
use crate::error::Result;
use crate::replay::flight::dist;
use crate::replay::link_state::{self, LinkState};
use crate::replay::{Route, RouteOutcome};
use planner::building::{Building, V3};

const W: usize = 1000;
const PANEL_H: usize = 290;
const TITLE_PX: usize = 56;
const LEGEND_PX: usize = 100;
const LEFT: f64 = 90.0;
const RIGHT: f64 = 20.0;
const PANEL_TOP: f64 = 34.0;
const PANEL_BOTTOM: f64 = 60.0;
/// Spacing of the ground samples that find the buildings under a route, m.
const GROUND_STEP_M: f64 = 0.25;
const BUILDING: [u8; 3] = [160, 160, 160];
/// Cells of the state field above a route's track (distance along it, altitude), m.
const FIELD_STEP_M: f64 = 1.0;
const FIELD_NLOS: [u8; 3] = [250, 205, 205];
const FIELD_MULTIPATH: [u8; 3] = [255, 228, 180];

/// What the receiver would meet at every altitude from `z_min` (the ground) to `z_max` above the route's
/// track: (distance, altitude, state) cells outside buildings.
fn field(
    o: &Outcome,
    r: &RouteOutcome,
    z_min: f64,
    z_max: f64,
) -> Result<Vec<(f64, f64, LinkState)>> {
    let w = crate::replay::world(&o.scenario)?;
    let b_max = o.scenario.file.planner.b_max_m;
    let nd = (r.length_m / FIELD_STEP_M).ceil() as usize;
    let nz = ((z_max - z_min) / FIELD_STEP_M).ceil() as usize;
    let cells: Vec<(f64, f64)> = (0..nd)
        .flat_map(|i| {
            (0..nz).map(move |k| {
                (
                    (i as f64 + 0.5) * FIELD_STEP_M,
                    z_min + (k as f64 + 0.5) * FIELD_STEP_M,
                )
            })
        })
        .collect();
    use rayon::prelude::*;
    cells
        .par_iter()
        .filter_map(|&(d, z)| {
            let p = at_distance(&r.waypoints, d);
            let rx = [p[0], p[1], z];
            if o.scenario.map.building_at(rx).is_some() {
                return None;
            }
            Some(link_state::at(&w.tracer, &w.towers, &w.link, rx, b_max).map(|s| (d, z, s)))
        })
        .collect()
}

/// The point at distance `d` along the polyline `w`, m.
fn at_distance(w: &[V3], d: f64) -> V3 {
    let mut left = d;
    for p in w.windows(2) {
        let l = dist(p[0], p[1]);
        if left <= l && l > 0.0 {
            let f = left / l;
            return [0, 1, 2].map(|k| p[0][k] + f * (p[1][k] - p[0][k]));
        }
        left -= l;
    }
    w.last().copied().unwrap_or([0.0; 3])
}

/// A point beneath a route: distance along it, roof height (the ground's height: none), building index.
type Ground = (f64, f64, Option<usize>);

/// The height of the world's ground: its lowest building base (where the tracer puts the ground plane),
/// 0 for a map without buildings.
fn ground_z(o: &Outcome) -> f64 {
    let z = flown(o)
        .iter()
        .map(|b| b.z_min)
        .fold(f64::INFINITY, f64::min);
    if z.is_finite() {
        z
    } else {
        0.0
    }
}

/// The buildings of the world flown: the scenario's map, or the world that differs from the planner's
/// map under `[world]`.
pub(super) fn flown(o: &Outcome) -> &[Building] {
    o.scenario
        .world
        .as_ref()
        .map_or(&o.scenario.map.buildings, |w| &w.map.buildings)
}

/// The buildings of the world flown beneath the route every GROUND_STEP_M.
fn ground(o: &Outcome, r: &RouteOutcome) -> Vec<Ground> {
    let n = (r.length_m / GROUND_STEP_M).ceil() as usize;
    let z0 = ground_z(o);
    (0..=n)
        .map(|k| {
            let d = k as f64 * GROUND_STEP_M;
            let p = at_distance(&r.waypoints, d);
            let under = flown(o)
                .iter()
                .enumerate()
                .filter(|(_, b)| b.footprint.contains([p[0], p[1]]))
                .max_by(|a, b| a.1.z_max.total_cmp(&b.1.z_max));
            (d, under.map_or(z0, |(_, b)| b.z_max), under.map(|(i, _)| i))
        })
        .collect()
}

pub fn draw(o: &Outcome) -> Result<Canvas> {
    let routes: Vec<&RouteOutcome> = [Route::Shortest, Route::Planned]
        .iter()
        .filter_map(|r| o.routes.iter().find(|x| x.route == *r))
        .collect();
    let grounds: Vec<_> = routes.iter().map(|r| ground(o, r)).collect();
    // One scale for both panels, so they compare at a glance.
    let d_max = routes.iter().map(|r| r.length_m).fold(1.0, f64::max);
    // Altitudes from the ground, not from 0: LoD2 maps give heights above sea level.
    let z0 = ground_z(o);
    let z_top = routes
        .iter()
        .flat_map(|r| r.waypoints.iter().map(|p| p[2]))
        .chain(grounds.iter().flatten().map(|g| g.1))
        .fold(z0 + 1.0, f64::max)
        + 8.0;
    let z_step = round_step(z_top - z0, 4.0);
    let z_min = (z0 / z_step).floor() * z_step;
    let mut cv = Canvas::new(W, TITLE_PX + routes.len() * PANEL_H + LEGEND_PX);
    cv.text(
        "SIDE PROFILES: ALTITUDE ALONG EACH ROUTE",
        12,
        10,
        TITLE,
        INK,
    );
    cv.text(
        "BACKGROUND: THE TOWER'S SIGNAL AT EVERY HEIGHT OVER THE ROUTE'S TRACK",
        12,
        38,
        TEXT,
        GREY_TEXT,
    );
    for (n, r) in routes.iter().enumerate() {
        let top = (TITLE_PX + n * PANEL_H) as f64 + PANEL_TOP;
        let p = Panel {
            top,
            ph: PANEL_H as f64 - PANEL_TOP - PANEL_BOTTOM,
            pw: W as f64 - LEFT - RIGHT,
            d_max,
            z_ground: z0,
            z_min,
            z_max: (z_top / z_step).ceil() * z_step,
            d_step: round_step(d_max, 8.0),
            z_step,
        };
        let name = match r.route {
            Route::Shortest => "SHORTEST ROUTE",
            Route::Planned => "PLANNED ROUTE",
        };
        cv.text(
            &format!("{name}, {:.0} M", r.length_m),
            LEFT as i64,
            top as i64 - 24,
            TEXT,
            super::route_colour(r.route),
        );
        let g = &grounds[n];
        p.background(&mut cv, o, r, g)?;
        p.building_labels(&mut cv, o, g);
        p.axes(&mut cv);
        p.route(&mut cv, o, r);
    }
    let ly = (TITLE_PX + routes.len() * PANEL_H + 10) as i64;
    let beneath = grounds.iter().flatten().any(|g| g.2.is_some());
    legend(&mut cv, o, ly, beneath);
    Ok(cv)
}

/// One route's panel: its place on the canvas and the scales both panels share.
struct Panel {
    top: f64,
    ph: f64,
    pw: f64,
    d_max: f64,
    /// The world's ground ([`ground_z`]), where the state field starts.
    z_ground: f64,
    /// The axis' lowest altitude: the ground's, rounded down to a tick.
    z_min: f64,
    z_max: f64,
    d_step: f64,
    z_step: f64,
}

impl Panel {
    /// Distance along the route and altitude to pixels.
    fn to_px(&self, d: f64, z: f64) -> (f64, f64) {
        (
            LEFT + d / self.d_max * self.pw,
            self.top + self.ph * (1.0 - (z - self.z_min) / (self.z_max - self.z_min)),
        )
    }

    /// The state field, then the buildings beneath.
    fn background(
        &self,
        cv: &mut Canvas,
        o: &Outcome,
        r: &RouteOutcome,
        g: &[Ground],
    ) -> Result<()> {
        // The state field, then the buildings beneath with their names over their stretch.
        for (d, z, st) in field(o, r, self.z_ground, self.z_max)? {
            let c = match st {
                LinkState::Clean => continue,
                LinkState::Multipath => FIELD_MULTIPATH,
                LinkState::Nlos => FIELD_NLOS,
            };
            let h = 0.5 * FIELD_STEP_M;
            let (xa, ya) = self.to_px((d - h).max(0.0), z + h);
            let (xb, yb) = self.to_px(d + h, z - h);
            cv.fill(xa as i64, ya as i64, xb as i64, yb as i64, c);
        }
        for w in g.windows(2) {
            if w[0].2.is_some() {
                let (xa, ya) = self.to_px(w[0].0, w[0].1);
                let (xb, yb) = self.to_px(w[1].0, self.z_min);
                cv.fill(xa as i64, ya as i64, xb as i64, yb as i64, BUILDING);
            }
        }
        Ok(())
    }

    /// The names of the buildings beneath, over their stretch where they fit.
    fn building_labels(&self, cv: &mut Canvas, o: &Outcome, g: &[Ground]) {
        let mut k = 0;
        while k < g.len() {
            let Some(b) = g[k].2 else {
                k += 1;
                continue;
            };
            let mut e = k;
            while e + 1 < g.len() && g[e + 1].2 == Some(b) {
                e += 1;
            }
            let bld = &flown(o)[b];
            let t = format!("{} {:.0} M", bld.id, bld.z_max);
            let (tw, _) = text_size(&t, TEXT);
            let (xa, _) = self.to_px(g[k].0, self.z_min);
            let (xb, yb) = self.to_px(g[e].0, bld.z_max);
            if ((xb - xa) as i64) > tw + 6 {
                cv.text(
                    &t,
                    ((xa + xb) / 2.0) as i64 - tw / 2,
                    yb as i64 + 8,
                    TEXT,
                    INK,
                );
            }
            k = e + 1;
        }
    }

    /// Frame, ticks and axis titles.
    fn axes(&self, cv: &mut Canvas) {
        let Panel {
            top,
            ph,
            pw,
            d_max,
            z_min,
            z_max,
            d_step,
            z_step,
            ..
        } = *self;
        let (x0, y0) = self.to_px(0.0, z_min);
        let (x1, y1) = self.to_px(d_max, z_max);
        cv.frame(x0 as i64, y1 as i64, x1 as i64, y0 as i64, INK);
        cv.y_ticks(x0 as i64, (z_min, z_max, z_step), |z| self.to_px(0.0, z).1);
        cv.x_ticks(y0 as i64, (0.0, d_max, d_step), |d| self.to_px(d, z_min).0);
        cv.text_centred(
            "DISTANCE ALONG THE ROUTE FROM START (M)",
            (LEFT + 0.5 * pw) as i64,
            y0 as i64 + 32,
            TEXT,
            INK,
        );
        cv.text_vertical("ALTITUDE (M)", 18, (top + 0.5 * ph) as i64, TEXT, INK);
    }

    /// The route: distance flown against altitude.
    fn route(&self, cv: &mut Canvas, o: &Outcome, r: &RouteOutcome) {
        let mut pts = Vec::new();
        let mut along = 0.0;
        let mut prev: Option<V3> = None;
        for (p, st) in samples(o, r) {
            if let Some(q) = prev {
                along += dist(p, q);
            }
            prev = Some(p);
            pts.push((self.to_px(along.min(r.length_m), p[2]), st));
        }
        super::draw_route(cv, r.route, &pts);
    }
}

/// The legend: routes, link states, the background and (where any is drawn) the buildings.
fn legend(cv: &mut Canvas, o: &Outcome, ly: i64, buildings_beneath: bool) {
    let x = legend_route(cv, Route::Shortest, 14, ly, "SHORTEST");
    legend_route(cv, Route::Planned, x, ly, "PLANNED");
    let b_max = o.scenario.file.planner.b_max_m;
    let x = legend_state(cv, LinkState::Clean, 14, ly + 32, "CLEAN LINE OF SIGHT");
    let x = legend_state(
        cv,
        LinkState::Multipath,
        x,
        ly + 32,
        &format!("MULTIPATH BIAS > {b_max:.0} M"),
    );
    legend_state(
        cv,
        LinkState::Nlos,
        x,
        ly + 32,
        "NLOS: LINE OF SIGHT BLOCKED",
    );
    let y = ly + 64;
    cv.fill(14, y + 2, 44, y + 12, FIELD_MULTIPATH);
    cv.fill(44, y + 2, 74, y + 12, FIELD_NLOS);
    cv.text("BACKGROUND: MULTIPATH / NLOS THERE", 84, y, TEXT, INK);
    // A swatch for buildings beneath a route only where one is: a legend entry for nothing drawn
    // sends a reader looking for it.
    if buildings_beneath {
        cv.fill(560, y + 2, 590, y + 12, BUILDING);
        cv.text("BUILDING BENEATH THE ROUTE", 598, y, TEXT, INK);
    }
}
