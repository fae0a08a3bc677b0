//! The plan as a PNG top view at the flight altitude (like the paper's Fig. 6): buildings, NLOS and
//! multipath regions of the grid slice, towers, the shortest and the planned path. Own rasteriser, no fonts.
//!
//! Colours: white free and clean; salmon NLOS for some tower; yellow in a multipath volume; orange both;
//! dark grey buildings reaching the slice, light grey lower buildings; blue squares towers; black the
//! shortest path; green the planned path; magenta start, cyan target. A legend strip under the map
//! names them, with the slice's altitude and a scale bar; each tower is labelled with its PCI.

use crate::building::V3;
use crate::error::{Error, Result};
use crate::font;
use crate::map::Map;
use crate::table::GridTable;
use std::path::Path;

/// Pixels per metre are chosen so the image is about this wide.
const TARGET_WIDTH_PX: f64 = 1000.0;
/// Image pixels per font pixel of the labels.
const TEXT_SCALE: i64 = 2;
/// Height of one legend row, pixels.
const LEGEND_ROW_PX: usize = 24;

const BUILDING_AT: [u8; 3] = [90, 90, 90];
const BUILDING_LOWER: [u8; 3] = [190, 190, 190];
const NLOS_AND_MP: [u8; 3] = [245, 150, 60];
const NLOS: [u8; 3] = [250, 170, 150];
const MULTIPATH: [u8; 3] = [250, 230, 110];
const CLEAN: [u8; 3] = [255, 255, 255];
const SHORTEST: [u8; 3] = [0, 0, 0];
const PLANNED: [u8; 3] = [0, 160, 0];
const TOWER: [u8; 3] = [30, 60, 220];
const START: [u8; 3] = [220, 0, 220];
const TARGET: [u8; 3] = [0, 200, 220];
const INK: [u8; 3] = [0, 0, 0];

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[u8; 3]>,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            self.px[y as usize * self.w + x as usize] = c;
        }
    }
    fn dot(&mut self, x: i64, y: i64, r: i64, c: [u8; 3]) {
        for dx in -r..=r {
            for dy in -r..=r {
                self.set(x + dx, y + dy, c);
            }
        }
    }
    fn text(&mut self, t: &str, x: i64, y: i64, c: [u8; 3]) {
        font::draw_text(t, x, y, TEXT_SCALE, |px, py| self.set(px, py, c));
    }
    fn line(&mut self, a: (f64, f64), b: (f64, f64), r: i64, c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let f = i as f64 / n as f64;
            self.dot(
                (a.0 + f * (b.0 - a.0)) as i64,
                (a.1 + f * (b.1 - a.1)) as i64,
                r,
                c,
            );
        }
    }
}

/// Writes the PNG of the table's slice nearest to `altitude`.
pub fn write_png(
    path: &Path,
    map: &Map,
    table: &GridTable,
    altitude: f64,
    shortest: &[V3],
    planned: &[V3],
) -> Result<()> {
    let g = &table.grid;
    let (x0, y0) = (g.min[0], g.min[1]);
    let (wm, hm) = (g.res * (g.n[0] as f64), g.res * (g.n[1] as f64));
    let ppm = (TARGET_WIDTH_PX / wm).clamp(0.5, 20.0);
    let (w, h) = ((wm * ppm).ceil() as usize, (hm * ppm).ceil() as usize);
    let legend = legend_items();
    let item_w = legend
        .iter()
        .map(|(t, _)| font::text_width(t) * TEXT_SCALE as usize + 40)
        .max()
        .unwrap_or(0);
    let per_row = (w / item_w.max(1)).max(1);
    let legend_rows = legend.len().div_ceil(per_row) + 1;
    let total_h = h + legend_rows * LEGEND_ROW_PX + 8;
    let mut cv = Canvas {
        w,
        h: total_h,
        px: vec![[255, 255, 255]; w * total_h],
    };
    let k = (((altitude - g.min[2]) / g.res).round().max(0.0) as usize).min(g.n[2] - 1);
    let to_px = |p: V3| {
        (
            (p[0] - x0 + 0.5 * g.res) * ppm,
            (h as f64) - (p[1] - y0 + 0.5 * g.res) * ppm,
        )
    };
    for py in 0..h {
        for px in 0..w {
            let x = x0 - 0.5 * g.res + (px as f64 + 0.5) / ppm;
            let y = y0 - 0.5 * g.res + ((h - 1 - py) as f64 + 0.5) / ppm;
            let i = ((x - x0) / g.res).round().clamp(0.0, (g.n[0] - 1) as f64) as usize;
            let j = ((y - y0) / g.res).round().clamp(0.0, (g.n[1] - 1) as f64) as usize;
            let idx = g.index(i, j, k);
            let z = g.min[2] + g.res * k as f64;
            let bld = map.buildings.iter().find(|b| b.footprint.contains([x, y]));
            let c = match bld {
                Some(b) if b.z_max >= z && b.z_min <= z => BUILDING_AT,
                Some(_) => BUILDING_LOWER,
                None => match (table.nlos(idx) != 0, table.multipath(idx) != 0) {
                    (true, true) => NLOS_AND_MP,
                    (true, false) => NLOS,
                    (false, true) => MULTIPATH,
                    (false, false) => CLEAN,
                },
            };
            cv.px[py * w + px] = c;
        }
    }
    for pair in shortest.windows(2) {
        cv.line(to_px(pair[0]), to_px(pair[1]), 1, SHORTEST);
    }
    for pair in planned.windows(2) {
        cv.line(to_px(pair[0]), to_px(pair[1]), 2, PLANNED);
    }
    for t in &table.towers {
        let (x, y) = to_px(t.pos);
        cv.dot(x as i64, y as i64, 6, TOWER);
        cv.text(&format!("PCI {}", t.pci), x as i64 + 9, y as i64 - 7, TOWER);
    }
    if let (Some(s), Some(e)) = (planned.first(), planned.last()) {
        let (sx, sy) = to_px(*s);
        let (ex, ey) = to_px(*e);
        cv.dot(sx as i64, sy as i64, 5, START);
        cv.dot(ex as i64, ey as i64, 5, TARGET);
    }
    let z = g.min[2] + g.res * k as f64;
    draw_legend(
        &mut cv,
        &legend,
        (h, per_row, item_w, legend_rows),
        z,
        scale_bar_m(wm),
        ppm,
    );
    encode(path, &cv)
}

/// Legend: a separator under the map (`h` pixels high), the items (`per_row` of `item_w` pixels a row,
/// `rows` rows with the last for the slice), then the slice's altitude and a scale bar of `bar_m`.
fn draw_legend(
    cv: &mut Canvas,
    legend: &[(&str, [u8; 3])],
    (h, per_row, item_w, legend_rows): (usize, usize, usize, usize),
    z: f64,
    bar_m: f64,
    ppm: f64,
) {
    let w = cv.w;
    for x in 0..w {
        cv.set(x as i64, h as i64, INK);
    }
    for (n, (label, colour)) in legend.iter().enumerate() {
        let x = ((n % per_row) * item_w) as i64 + 6;
        let y = (h + 8 + (n / per_row) * LEGEND_ROW_PX) as i64;
        for dy in 0..14 {
            for dx in 0..24 {
                cv.set(x + dx, y + dy, *colour);
            }
        }
        // A frame, so white ("clean") shows as a swatch.
        for d in 0..24 {
            cv.set(x + d, y, INK);
            cv.set(x + d, y + 13, INK);
        }
        for d in 0..14 {
            cv.set(x, y + d, INK);
            cv.set(x + 23, y + d, INK);
        }
        cv.text(label, x + 30, y, INK);
    }
    let y = (h + 8 + (legend_rows - 1) * LEGEND_ROW_PX) as i64;
    let bar_px = (bar_m * ppm) as i64;
    cv.text(&format!("SLICE AT {z:.0} M"), 6, y, INK);
    let bx = (font::text_width("SLICE AT 0000 M") as i64) * TEXT_SCALE + 30;
    cv.line(
        (bx as f64, (y + 7) as f64),
        ((bx + bar_px) as f64, (y + 7) as f64),
        1,
        INK,
    );
    cv.text(&format!("{bar_m:.0} M"), bx + bar_px + 8, y, INK);
}

/// The canvas as an 8-bit RGB PNG at `path`.
fn encode(path: &Path, cv: &Canvas) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), cv.w as u32, cv.h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc
        .write_header()
        .map_err(|e| Error::format(path, e.to_string()))?;
    let data: Vec<u8> = cv.px.iter().flatten().copied().collect();
    wr.write_image_data(&data)
        .map_err(|e| Error::format(path, e.to_string()))?;
    Ok(())
}

/// The legend's items: label and colour.
fn legend_items() -> Vec<(&'static str, [u8; 3])> {
    vec![
        ("CLEAN", CLEAN),
        ("NLOS", NLOS),
        ("MULTIPATH", MULTIPATH),
        ("NLOS + MULTIPATH", NLOS_AND_MP),
        ("BUILDING AT SLICE", BUILDING_AT),
        ("LOWER BUILDING", BUILDING_LOWER),
        ("SHORTEST PATH", SHORTEST),
        ("PLANNED PATH", PLANNED),
        ("TOWER", TOWER),
        ("START", START),
        ("TARGET", TARGET),
    ]
}

/// A round scale-bar length, about a fifth of the map's width `wm` metres.
fn scale_bar_m(wm: f64) -> f64 {
    let target = (wm / 5.0).max(1.0);
    let p = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0]
        .iter()
        .map(|m| m * p)
        .find(|&v| v <= target)
        .unwrap_or(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_bar_is_round_and_near_a_fifth() {
        assert_eq!(scale_bar_m(524.0), 100.0);
        assert_eq!(scale_bar_m(300.0), 50.0);
        assert_eq!(scale_bar_m(60.0), 10.0);
        assert_eq!(scale_bar_m(1.0), 1.0);
    }
}
