//! The plan as a PNG top view at the flight altitude (like the paper's Fig. 6): buildings, NLOS and
//! multipath regions of the grid slice, towers, the shortest and the planned path. Own rasteriser, no fonts.
//!
//! Colours: white free and clean; salmon NLOS for some tower; yellow in a multipath volume; orange both;
//! dark grey buildings reaching the slice, light grey lower buildings; blue squares towers; black the
//! shortest path; green the planned path; magenta start, cyan target.

use crate::building::V3;
use crate::error::{Error, Result};
use crate::map::Map;
use crate::table::Table;
use std::path::Path;

/// Pixels per metre are chosen so the image is about this wide.
const TARGET_WIDTH_PX: f64 = 1000.0;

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
    table: &Table,
    altitude: f64,
    shortest: &[V3],
    planned: &[V3],
) -> Result<()> {
    let g = &table.grid;
    let (x0, y0) = (g.min[0], g.min[1]);
    let (wm, hm) = (g.res * (g.n[0] as f64), g.res * (g.n[1] as f64));
    let ppm = (TARGET_WIDTH_PX / wm).clamp(0.5, 20.0);
    let (w, h) = ((wm * ppm).ceil() as usize, (hm * ppm).ceil() as usize);
    let mut cv = Canvas {
        w,
        h,
        px: vec![[255, 255, 255]; w * h],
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
                Some(b) if b.z_max >= z && b.z_min <= z => [90, 90, 90],
                Some(_) => [190, 190, 190],
                None => match (table.nlos(idx) != 0, table.multipath(idx) != 0) {
                    (true, true) => [245, 150, 60],
                    (true, false) => [250, 170, 150],
                    (false, true) => [250, 230, 110],
                    (false, false) => [255, 255, 255],
                },
            };
            cv.px[py * w + px] = c;
        }
    }
    for pair in shortest.windows(2) {
        cv.line(to_px(pair[0]), to_px(pair[1]), 1, [0, 0, 0]);
    }
    for pair in planned.windows(2) {
        cv.line(to_px(pair[0]), to_px(pair[1]), 2, [0, 160, 0]);
    }
    for t in &table.towers {
        let (x, y) = to_px(t.pos);
        cv.dot(x as i64, y as i64, 6, [30, 60, 220]);
    }
    if let (Some(s), Some(e)) = (planned.first(), planned.last()) {
        let (sx, sy) = to_px(*s);
        let (ex, ey) = to_px(*e);
        cv.dot(sx as i64, sy as i64, 5, [220, 0, 220]);
        cv.dot(ex as i64, ey as i64, 5, [0, 200, 220]);
    }
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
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
