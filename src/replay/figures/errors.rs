//! The error plots (paper Fig. 8): per route the x and y position errors of the first headline run with
//! their +-3 sigma, on a background shaded by what the receiver met at that time; both routes on the
//! same scales.

use super::canvas::{round_step, Canvas, Dash, GREY_TEXT, INK, TEXT, TITLE};
use super::Outcome;
use crate::error::Result;
use crate::replay::link_state::LinkState;
use crate::replay::report::headline_level;
use crate::replay::{Route, RouteOutcome, RouteRun, T0_UNIX_S};

const W: usize = 1000;
const PANEL_H: usize = 250;
const TITLE_PX: usize = 64;
const LEGEND_PX: usize = 44;
const LEFT: f64 = 90.0;
const RIGHT: f64 = 20.0;
const PANEL_TOP: f64 = 30.0;
const PANEL_BOTTOM: f64 = 50.0;
/// The error axis spans the largest error times this.
const ERROR_HEADROOM: f64 = 1.25;
const SIGMA: [u8; 3] = [40, 90, 230];
const SIGMA_DASH: Dash = Dash { on: 8.0, off: 6.0 };
const SHADE_NLOS: [u8; 3] = [250, 205, 205];
const SHADE_MULTIPATH: [u8; 3] = [255, 228, 180];

fn shade(s: LinkState) -> Option<[u8; 3]> {
    match s {
        LinkState::Clean => None,
        LinkState::Multipath => Some(SHADE_MULTIPATH),
        LinkState::Nlos => Some(SHADE_NLOS),
    }
}

fn first_run<'a>(r: &'a RouteOutcome, level: &str) -> Option<&'a RouteRun> {
    if level == "signal" {
        r.signal.first()
    } else {
        r.measurement.first()
    }
}

/// One picture per route that has a headline run.
pub fn draw(o: &Outcome) -> Result<Vec<(Route, Canvas)>> {
    let level = headline_level(o);
    let hover = o.scenario.file.flight.hover_s;
    let t0 = T0_UNIX_S as f64 + hover;
    let runs: Vec<(&RouteOutcome, &RouteRun)> = [Route::Shortest, Route::Planned]
        .iter()
        .filter_map(|r| o.routes.iter().find(|x| x.route == *r))
        .filter_map(|r| first_run(r, level).map(|x| (r, x)))
        .collect();
    // Shared scales: the longest flight and the largest error of either route (the +-3 sigma lines are
    // clipped at the frame: between GNSS fixes they can grow far beyond the errors and flatten them).
    let t_max = runs
        .iter()
        .flat_map(|(_, x)| x.errors.iter().map(|e| e.t_s - t0))
        .fold(1.0, f64::max);
    let e_top = runs
        .iter()
        .flat_map(|(_, x)| x.errors.iter())
        .flat_map(|e| (0..2).map(move |k| e.err_m[k].abs()))
        .filter(|v| v.is_finite())
        .fold(1.0, f64::max)
        * ERROR_HEADROOM;
    let e_step = round_step(e_top, 3.0);
    let sc = Scales {
        hover,
        t0,
        t_max,
        e_max: (e_top / e_step).ceil() * e_step,
        e_step,
        t_step: round_step(t_max, 10.0),
    };
    let n_runs = |r: &RouteOutcome| {
        if level == "signal" {
            r.signal.len()
        } else {
            r.measurement.len()
        }
    };
    let mut out = Vec::new();
    for (r, run) in runs {
        let mut cv = Canvas::new(W, TITLE_PX + 2 * PANEL_H + LEGEND_PX);
        let name = match r.route {
            Route::Shortest => "SHORTEST ROUTE",
            Route::Planned => "PLANNED ROUTE",
        };
        cv.text(
            &format!("{name}: POSITION ERROR AND +-3 SIGMA"),
            12,
            10,
            TITLE,
            super::route_colour(r.route),
        );
        cv.text(
            &format!(
                "{} LEVEL, RUN 1 OF {} (SEED {}): 2-D RMSE {:.2} M, MAX {:.2} M",
                level.to_uppercase(),
                n_runs(r),
                run.seed,
                run.accuracy.rmse_2d_m,
                run.accuracy.max_error_2d_m
            ),
            12,
            42,
            TEXT,
            GREY_TEXT,
        );
        for (k, axis) in ["X (EAST) ERROR (M)", "Y (NORTH) ERROR (M)"]
            .iter()
            .enumerate()
        {
            panel(&mut cv, &sc, r, run, k, axis);
        }
        legend(&mut cv);
        out.push((r.route, cv));
    }
    Ok(out)
}

/// The scales both routes' pictures share: hover time and time origin, the time axis' end, the
/// error axis' half-height and the ticks' steps.
struct Scales {
    hover: f64,
    t0: f64,
    t_max: f64,
    e_max: f64,
    e_step: f64,
    t_step: f64,
}

/// Panel `k` (0: east, 1: north): the receiver's situation shaded behind the error and its +-3 sigma.
fn panel(cv: &mut Canvas, sc: &Scales, r: &RouteOutcome, run: &RouteRun, k: usize, axis: &str) {
    let Scales {
        hover,
        t0,
        t_max,
        e_max,
        e_step,
        t_step,
    } = *sc;
    let pw = W as f64 - LEFT - RIGHT;
    let top = (TITLE_PX + k * PANEL_H) as f64 + PANEL_TOP;
    let ph = PANEL_H as f64 - PANEL_TOP - PANEL_BOTTOM;
    let to_px = |t: f64, e: f64| {
        (
            LEFT + t.clamp(0.0, t_max) / t_max * pw,
            top + ph * 0.5 * (1.0 - e.clamp(-e_max, e_max) / e_max),
        )
    };
    // The receiver's situation in the background.
    for (tk, st) in r.track.t.iter().zip(&r.states) {
        if let Some(c) = shade(*st) {
            let (xa, ya) = to_px(tk - hover - 0.05, e_max);
            let (xb, yb) = to_px(tk - hover + 0.05, -e_max);
            if tk - hover >= -0.05 {
                cv.fill(xa as i64, ya as i64, xb as i64, yb as i64, c);
            }
        }
    }
    let (x0, ytop) = to_px(0.0, e_max);
    let (x1, ybot) = to_px(t_max, -e_max);
    let (_, yz) = to_px(0.0, 0.0);
    cv.fill(x0 as i64, yz as i64, x1 as i64, yz as i64, GREY_TEXT);
    cv.y_ticks(x0 as i64, (-e_max, e_max, e_step), |e| to_px(0.0, e).1);
    cv.x_ticks(ybot as i64, (0.0, t_max, t_step), |t| to_px(t, 0.0).0);
    cv.text_centred(
        "TIME SINCE THE HOVER ENDED (S)",
        (LEFT + 0.5 * pw) as i64,
        ybot as i64 + 30,
        TEXT,
        INK,
    );
    cv.text(axis, LEFT as i64, top as i64 - 22, TEXT, INK);
    let pts: Vec<_> = run
        .errors
        .iter()
        .filter(|e| e.err_m[k].is_finite() && e.sigma_m[k].is_finite())
        .map(|e| (e.t_s - t0, e.err_m[k], 3.0 * e.sigma_m[k]))
        .collect();
    for sign in [1.0, -1.0] {
        let mut phase = 0.0;
        for w in pts.windows(2) {
            phase = cv.line(
                to_px(w[0].0, sign * w[0].2),
                to_px(w[1].0, sign * w[1].2),
                2.0,
                SIGMA,
                Some(SIGMA_DASH),
                phase,
            );
        }
    }
    for w in pts.windows(2) {
        cv.line(
            to_px(w[0].0, w[0].1),
            to_px(w[1].0, w[1].1),
            2.0,
            INK,
            None,
            0.0,
        );
    }
    cv.frame(x0 as i64, ytop as i64, x1 as i64, ybot as i64, INK);
}

/// The legend under both panels.
fn legend(cv: &mut Canvas) {
    let ly = (TITLE_PX + 2 * PANEL_H + 8) as i64;
    cv.line(
        (14.0, ly as f64 + 7.0),
        (64.0, ly as f64 + 7.0),
        2.0,
        INK,
        None,
        0.0,
    );
    cv.text("ERROR", 72, ly, TEXT, INK);
    cv.line(
        (160.0, ly as f64 + 7.0),
        (210.0, ly as f64 + 7.0),
        2.0,
        SIGMA,
        Some(SIGMA_DASH),
        0.0,
    );
    cv.text("+-3 SIGMA (CLIPPED)", 218, ly, TEXT, INK);
    cv.fill(470, ly + 1, 500, ly + 13, SHADE_MULTIPATH);
    cv.text("MULTIPATH", 508, ly, TEXT, INK);
    cv.fill(640, ly + 1, 670, ly + 13, SHADE_NLOS);
    cv.text("NLOS (NO LINE OF SIGHT)", 678, ly, TEXT, INK);
}
