//! The error plot of the paper's Fig. 8 as a hand-written SVG: x and y errors against time with their
//! +-3 sigma bounds, one panel each. No fonts or system libraries needed.

use crate::accuracy::EpochError;
use std::fmt::Write;

const W: f64 = 900.0;
const PANEL_H: f64 = 260.0;
const MARGIN_L: f64 = 70.0;
const MARGIN_R: f64 = 20.0;
const MARGIN_T: f64 = 30.0;
/// Plotted points per curve at most: a 100 Hz hour would otherwise make a 100 MB SVG.
const MAX_POINTS: usize = 4000;

fn polyline(out: &mut String, pts: &[(f64, f64)], color: &str, dash: bool) {
    let _ = write!(
        out,
        r#"<polyline fill="none" stroke="{color}" stroke-width="1.2"{} points=""#,
        if dash {
            r#" stroke-dasharray="5,3""#
        } else {
            ""
        }
    );
    for (x, y) in pts {
        let _ = write!(out, "{x:.1},{y:.1} ");
    }
    out.push_str("\"/>\n");
}

/// The SVG text of the x/y error plot (relative seconds on the time axis).
pub fn error_plot_svg(errors: &[EpochError]) -> String {
    let mut out = String::new();
    let h = MARGIN_T + 2.0 * (PANEL_H + 50.0);
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{h}" viewBox="0 0 {W} {h}" font-family="sans-serif" font-size="12">"#
    );
    out.push_str("<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n");
    if errors.is_empty() {
        out.push_str(
            "<text x=\"20\" y=\"40\">no epochs inside the truth's time span</text>\n</svg>\n",
        );
        return out;
    }
    let step = errors.len().div_ceil(MAX_POINTS).max(1);
    let t0 = errors[0].t_s;
    let t1 = errors[errors.len() - 1].t_s.max(t0 + 1e-9);
    for (panel, (axis, name)) in [(0usize, "x"), (1usize, "y")].iter().enumerate() {
        let top = MARGIN_T + panel as f64 * (PANEL_H + 50.0);
        let lim = errors
            .iter()
            .map(|e| e.err_m[*axis].abs().max(3.0 * e.sigma_m[*axis]))
            .fold(1e-3f64, f64::max)
            * 1.1;
        let px = |t: f64| MARGIN_L + (t - t0) / (t1 - t0) * (W - MARGIN_L - MARGIN_R);
        let py = |v: f64| top + PANEL_H / 2.0 - v / lim * PANEL_H / 2.0;
        let _ = writeln!(
            out,
            r##"<rect x="{MARGIN_L}" y="{top}" width="{}" height="{PANEL_H}" fill="none" stroke="#444"/>"##,
            W - MARGIN_L - MARGIN_R
        );
        let _ = writeln!(
            out,
            r##"<line x1="{MARGIN_L}" y1="{y0:.1}" x2="{}" y2="{y0:.1}" stroke="#bbb"/>"##,
            W - MARGIN_R,
            y0 = py(0.0)
        );
        let _ = writeln!(
            out,
            r#"<text x="{MARGIN_L}" y="{}">{name} error (m) and +-3 sigma; time (s) from start, span {:.1} s</text>"#,
            top - 8.0,
            t1 - t0
        );
        for v in [lim / 1.1, -lim / 1.1] {
            let _ = writeln!(out, r#"<text x="5" y="{:.1}">{v:.2}</text>"#, py(v) + 4.0);
        }
        let pts = |f: &dyn Fn(&EpochError) -> f64| -> Vec<(f64, f64)> {
            errors
                .iter()
                .step_by(step)
                .map(|e| (px(e.t_s), py(f(e))))
                .collect()
        };
        let a = *axis;
        polyline(&mut out, &pts(&|e| e.err_m[a]), "#1f4fb4", false);
        polyline(&mut out, &pts(&|e| 3.0 * e.sigma_m[a]), "#c03030", true);
        polyline(&mut out, &pts(&|e| -3.0 * e.sigma_m[a]), "#c03030", true);
    }
    out.push_str("</svg>\n");
    out
}
