//! The calibration plot (like the paper's Fig. 4 as a delay axis): each sample's bias against its relative
//! delay, harmful red and harmless blue, the +-b_max band and the chosen [tau_min, tau_max]. SVG or PNG.
//!
//! The PNG is drawn by our own rasteriser (no fonts): the SVG carries the axis labels, the PNG only the
//! marks, with 10 m ticks on the delay axis and a tick per b_max on the bias axis.

use super::Calibration;
use crate::{Error, Result};
use std::fmt::Write as _;
use std::path::Path;

const W: f64 = 900.0;
const H: f64 = 520.0;
/// Plot margins, pixels: left, right, top, bottom (room for the SVG's labels).
const MARGIN: [f64; 4] = [70.0, 20.0, 40.0, 50.0];
/// The bias axis spans +-this many b_max at most (a few samples far out would squash the band).
const Y_SPAN_B_MAX: f64 = 6.0;

const RED: [u8; 3] = [220, 60, 40];
const BLUE: [u8; 3] = [40, 90, 200];
const GREEN: [u8; 3] = [0, 150, 0];
const GREY: [u8; 3] = [150, 150, 150];
const BLACK: [u8; 3] = [0, 0, 0];

/// Maps (tau, bias) to pixels; biases beyond the axis are pinned to its edge.
struct Axes {
    x_max: f64,
    y_max: f64,
}

impl Axes {
    fn new(cal: &Calibration) -> Axes {
        let worst = cal
            .points
            .iter()
            .map(|p| p.bias_m.abs())
            .filter(|b| b.is_finite())
            .fold(0.0, f64::max);
        let y_max = worst.clamp(1.5 * cal.b_max_m, Y_SPAN_B_MAX * cal.b_max_m);
        Axes {
            x_max: super::TAU_RANGE_M,
            y_max,
        }
    }
    fn px(&self, tau: f64, bias: f64) -> (f64, f64) {
        let b = if bias.is_finite() {
            bias.clamp(-self.y_max, self.y_max)
        } else {
            self.y_max
        };
        let x = MARGIN[0] + (W - MARGIN[0] - MARGIN[1]) * tau / self.x_max;
        let y = MARGIN[2] + (H - MARGIN[2] - MARGIN[3]) * (0.5 - 0.5 * b / self.y_max);
        (x, y)
    }
}

fn rgb(c: [u8; 3]) -> String {
    format!("rgb({},{},{})", c[0], c[1], c[2])
}

/// The plot as an SVG document.
pub fn svg(cal: &Calibration) -> String {
    let ax = Axes::new(cal);
    let mut s = String::new();
    // Writing into a String cannot fail: the fmt::Result of write! is always Ok here.
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
    let (x0, y0) = ax.px(cal.tau_min_m, ax.y_max);
    let (x1, y1) = ax.px(cal.tau_max_m, -ax.y_max);
    let _ = writeln!(
        s,
        r#"<rect x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{:.1}" fill="rgb(250,225,210)"/>"#,
        x1 - x0,
        y1 - y0
    );
    for b in [cal.b_max_m, -cal.b_max_m] {
        let (a, y) = ax.px(0.0, b);
        let (e, _) = ax.px(ax.x_max, b);
        let _ = writeln!(
            s,
            r#"<line x1="{a:.1}" y1="{y:.1}" x2="{e:.1}" y2="{y:.1}" stroke="{}" stroke-dasharray="4 3"/>"#,
            rgb(GREY)
        );
    }
    for p in &cal.points {
        let (x, y) = ax.px(p.tau_m, p.bias_m);
        let c = if p.harmful { RED } else { BLUE };
        let _ = writeln!(
            s,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="1.6" fill="{}"/>"#,
            rgb(c)
        );
    }
    for t in [cal.tau_min_m, cal.tau_max_m] {
        let (x, ya) = ax.px(t, ax.y_max);
        let (_, yb) = ax.px(t, -ax.y_max);
        let _ = writeln!(
            s,
            r#"<line x1="{x:.1}" y1="{ya:.1}" x2="{x:.1}" y2="{yb:.1}" stroke="{}" stroke-width="2"/>"#,
            rgb(GREEN)
        );
    }
    // Axes, ticks, labels.
    let (ox, oy) = ax.px(0.0, -ax.y_max);
    let (ex, ty) = ax.px(ax.x_max, ax.y_max);
    let _ = writeln!(
        s,
        r#"<rect x="{ox:.1}" y="{ty:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="black"/>"#,
        ex - ox,
        oy - ty
    );
    let mut tau = 0.0;
    while tau <= ax.x_max + 1e-9 {
        let (x, _) = ax.px(tau, 0.0);
        let _ = writeln!(
            s,
            r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{tau:.0}</text>"#,
            oy + 16.0
        );
        tau += 10.0;
    }
    for k in [-2.0, -1.0, 0.0, 1.0, 2.0] {
        let b = k * ax.y_max / 2.0;
        let (_, y) = ax.px(0.0, b);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{b:.1}</text>"#,
            ox - 6.0,
            y + 4.0
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">relative path delay tau (m)</text>"#,
        0.5 * (ox + ex),
        H - 12.0
    );
    let _ = writeln!(
        s,
        r#"<text x="18" y="{:.1}" transform="rotate(-90 18 {:.1})" text-anchor="middle">pseudorange bias (m)</text>"#,
        0.5 * (oy + ty),
        0.5 * (oy + ty)
    );
    let _ = writeln!(
        s,
        r#"<text x="{ox:.1}" y="24">{} PRB, {:?}, b_max {} m: tau in [{}, {}] m, precision {:.2}%, recall {:.2}% ({} samples; red |b| &gt; b_max)</text>"#,
        cal.n_rb,
        cal.material,
        cal.b_max_m,
        cal.tau_min_m,
        cal.tau_max_m,
        100.0 * cal.precision,
        100.0 * cal.recall,
        cal.samples
    );
    s.push_str("</svg>\n");
    s
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[u8; 3]>,
}

impl Canvas {
    fn rect(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let (xa, xb) = (
            a.0.min(b.0).max(0.0) as usize,
            a.0.max(b.0).max(0.0) as usize,
        );
        let (ya, yb) = (
            a.1.min(b.1).max(0.0) as usize,
            a.1.max(b.1).max(0.0) as usize,
        );
        for y in ya..=yb.min(self.h - 1) {
            for x in xa..=xb.min(self.w - 1) {
                self.px[y * self.w + x] = c;
            }
        }
    }
}

/// The plot as PNG pixels (no text).
fn png_pixels(cal: &Calibration) -> Canvas {
    let ax = Axes::new(cal);
    let mut cv = Canvas {
        w: W as usize,
        h: H as usize,
        px: vec![[255, 255, 255]; W as usize * H as usize],
    };
    cv.rect(
        ax.px(cal.tau_min_m, ax.y_max),
        ax.px(cal.tau_max_m, -ax.y_max),
        [250, 225, 210],
    );
    for b in [cal.b_max_m, -cal.b_max_m] {
        let (a, y) = ax.px(0.0, b);
        let (e, _) = ax.px(ax.x_max, b);
        let mut x = a;
        while x <= e {
            cv.rect((x, y), (x + 3.0, y), GREY);
            x += 7.0;
        }
    }
    for p in &cal.points {
        let (x, y) = ax.px(p.tau_m, p.bias_m);
        cv.rect(
            (x - 1.0, y - 1.0),
            (x + 1.0, y + 1.0),
            if p.harmful { RED } else { BLUE },
        );
    }
    for t in [cal.tau_min_m, cal.tau_max_m] {
        cv.rect(ax.px(t, ax.y_max), ax.px(t, -ax.y_max), GREEN);
    }
    let (ox, oy) = ax.px(0.0, -ax.y_max);
    let (ex, ty) = ax.px(ax.x_max, ax.y_max);
    cv.rect((ox, oy), (ex, oy), BLACK);
    cv.rect((ox, ty), (ex, ty), BLACK);
    cv.rect((ox, ty), (ox, oy), BLACK);
    cv.rect((ex, ty), (ex, oy), BLACK);
    let mut tau = 0.0;
    while tau <= ax.x_max + 1e-9 {
        let (x, _) = ax.px(tau, 0.0);
        cv.rect((x, oy), (x, oy + 6.0), BLACK);
        tau += 10.0;
    }
    let mut k = -(ax.y_max / cal.b_max_m).floor();
    while k * cal.b_max_m <= ax.y_max {
        let (_, y) = ax.px(0.0, k * cal.b_max_m);
        cv.rect((ox - 6.0, y), (ox, y), BLACK);
        k += 1.0;
    }
    cv
}

/// Writes the plot to `path`: SVG for `.svg`, PNG for `.png` (other extensions are refused).
pub fn write(cal: &Calibration, path: &Path) -> Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("svg") => std::fs::write(path, svg(cal)).map_err(|e| Error::io(path, e)),
        Some("png") => {
            let cv = png_pixels(cal);
            let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
            let mut enc =
                png::Encoder::new(std::io::BufWriter::new(file), cv.w as u32, cv.h as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let bad = |e: png::EncodingError| {
                Error::Invalid(format!("{}: writing PNG: {e}", path.display()))
            };
            let mut wr = enc.write_header().map_err(bad)?;
            let data: Vec<u8> = cv.px.iter().flatten().copied().collect();
            wr.write_image_data(&data).map_err(bad)
        }
        _ => Err(Error::Invalid(format!(
            "--plot {}: the plot is written as .svg or .png",
            path.display()
        ))),
    }
}
