//! A small SVG line chart for the benches' figures in docs/figures: axes with grid and tick labels,
//! several named series (solid, dashed or points), a legend. Included by the benches with `#[path]`.

use std::fmt::Write as _;

/// One curve: its name in the legend, colour, and whether it is dashed or drawn as points only.
pub struct Series {
    pub name: String,
    pub color: &'static str,
    pub dashed: bool,
    pub points_only: bool,
    pub xy: Vec<(f64, f64)>,
}

/// A chart: title, axis labels, axis ranges and tick steps.
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x: (f64, f64, f64),
    pub y: (f64, f64, f64),
}

/// A tick's label with as many decimals as its step needs (0.2 -> "0.6", not "0.6000000001").
fn label(v: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{v:.decimals$}")
}

fn ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let n = ((hi - lo) / step).round() as i64;
    (0..=n).map(|i| lo + i as f64 * step).collect()
}

/// The chart as an SVG document.
pub fn svg(c: &Chart, series: &[Series]) -> String {
    let (w, h) = (760.0, 460.0);
    let (px, py, pw, ph) = (70.0, 40.0, 460.0, 360.0);
    let sx = |x: f64| px + (x - c.x.0) / (c.x.1 - c.x.0) * pw;
    let sy = |y: f64| py + ph - (y - c.y.0) / (c.y.1 - c.y.0) * ph;
    let mut s = String::new();
    let _ = write!(
        s,
        "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='12'>\
         <rect width='{w}' height='{h}' fill='white'/>\
         <text x='{px}' y='22' font-size='13'>{}</text>",
        c.title
    );
    for x in ticks(c.x.0, c.x.1, c.x.2) {
        let _ = write!(
            s,
            "<line x1='{0:.1}' y1='{py}' x2='{0:.1}' y2='{1}' stroke='#e4e4e4'/>\
             <text x='{0:.1}' y='{2}' text-anchor='middle'>{3}</text>",
            sx(x),
            py + ph,
            py + ph + 16.0,
            label(x, c.x.2)
        );
    }
    for y in ticks(c.y.0, c.y.1, c.y.2) {
        let _ = write!(
            s,
            "<line x1='{px}' y1='{0:.1}' x2='{1}' y2='{0:.1}' stroke='#e4e4e4'/>\
             <text x='{2}' y='{3:.1}' text-anchor='end'>{4}</text>",
            sy(y),
            px + pw,
            px - 6.0,
            sy(y) + 4.0,
            label(y, c.y.2)
        );
    }
    let _ = write!(
        s,
        "<rect x='{px}' y='{py}' width='{pw}' height='{ph}' fill='none' stroke='black'/>\
         <text x='{0}' y='{1}' text-anchor='middle'>{2}</text>\
         <text x='18' y='{3}' text-anchor='middle' transform='rotate(-90 18 {3})'>{4}</text>",
        px + pw / 2.0,
        py + ph + 36.0,
        c.x_label,
        py + ph / 2.0,
        c.y_label
    );
    for (k, v) in series.iter().enumerate() {
        let pts: Vec<String> =
            v.xy.iter()
                .map(|&(x, y)| format!("{:.1},{:.1}", sx(x), sy(y)))
                .collect();
        let dash = if v.dashed {
            " stroke-dasharray='6,4'"
        } else {
            ""
        };
        if !v.points_only {
            let _ = write!(
                s,
                "<polyline fill='none' stroke='{}' stroke-width='2'{dash} points='{}'/>",
                v.color,
                pts.join(" ")
            );
        }
        for &(x, y) in &v.xy {
            let _ = write!(
                s,
                "<circle cx='{:.1}' cy='{:.1}' r='3.5' fill='{}'/>",
                sx(x),
                sy(y),
                v.color
            );
        }
        let ly = py + 14.0 + 20.0 * k as f64;
        let lx = px + pw + 14.0;
        if v.points_only {
            let _ = write!(
                s,
                "<circle cx='{:.1}' cy='{:.1}' r='3.5' fill='{}'/>",
                lx + 12.0,
                ly - 4.0,
                v.color
            );
        } else {
            let _ = write!(
                s,
                "<line x1='{lx}' y1='{0}' x2='{1}' y2='{0}' stroke='{2}' stroke-width='2'{dash}/>",
                ly - 4.0,
                lx + 24.0,
                v.color
            );
        }
        let _ = write!(s, "<text x='{}' y='{ly}'>{}</text>", lx + 30.0, v.name);
    }
    s.push_str("</svg>");
    s
}
