//! An RGB raster with the few primitives the replay's figures need (thick and dashed lines, boxes,
//! markers, the 5x7 label font) and its PNG encoding.

use crate::error::{Error, Result};
use planner::font;
use std::path::Path;

pub type Rgb = [u8; 3];

pub const WHITE: Rgb = [255, 255, 255];
pub const INK: Rgb = [0, 0, 0];
pub const GREY_TEXT: Rgb = [90, 90, 90];

/// Image pixels per font pixel of ordinary labels, and of titles.
pub const TEXT: i64 = 2;
pub const TITLE: i64 = 3;

/// A dash pattern: `on` pixels drawn, `off` pixels skipped, along the line.
#[derive(Debug, Clone, Copy)]
pub struct Dash {
    pub on: f64,
    pub off: f64,
}

#[derive(Debug)]
pub struct Canvas {
    pub w: usize,
    pub h: usize,
    px: Vec<Rgb>,
}

impl Canvas {
    pub fn new(w: usize, h: usize) -> Canvas {
        Canvas {
            w,
            h,
            px: vec![WHITE; w * h],
        }
    }

    pub fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            self.px[y as usize * self.w + x as usize] = c;
        }
    }

    pub fn get(&self, x: i64, y: i64) -> Option<Rgb> {
        (x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h)
            .then(|| self.px[y as usize * self.w + x as usize])
    }

    /// A filled axis-aligned box from (x0, y0) to (x1, y1) inclusive, any corner order.
    pub fn fill(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb) {
        for y in y0.min(y1)..=y0.max(y1) {
            for x in x0.min(x1)..=x0.max(x1) {
                self.set(x, y, c);
            }
        }
    }

    /// The outline of a box, one pixel wide.
    pub fn frame(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb) {
        for x in x0.min(x1)..=x0.max(x1) {
            self.set(x, y0, c);
            self.set(x, y1, c);
        }
        for y in y0.min(y1)..=y0.max(y1) {
            self.set(x0, y, c);
            self.set(x1, y, c);
        }
    }

    /// A filled disc of radius `r` pixels.
    pub fn disc(&mut self, x: f64, y: f64, r: f64, c: Rgb) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if (dx * dx + dy * dy) as f64 <= r * r {
                    self.set(x.round() as i64 + dx, y.round() as i64 + dy, c);
                }
            }
        }
    }

    /// A line `width` pixels wide (round caps), dashed when `dash` is given; the dash phase starts at
    /// `phase` pixels and the phase at the end is returned, so a polyline's dashes run on.
    pub fn line(
        &mut self,
        a: (f64, f64),
        b: (f64, f64),
        width: f64,
        c: Rgb,
        dash: Option<Dash>,
        phase: f64,
    ) -> f64 {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let n = (len.ceil() as usize).max(1);
        let r = 0.5 * width;
        for i in 0..=n {
            let f = i as f64 / n as f64;
            let s = phase + f * len;
            if let Some(d) = dash {
                if s.rem_euclid(d.on + d.off) >= d.on {
                    continue;
                }
            }
            self.disc(a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1), r, c);
        }
        phase + len
    }

    /// `text` with its top left at (x, y), `scale` image pixels per font pixel.
    pub fn text(&mut self, t: &str, x: i64, y: i64, scale: i64, c: Rgb) {
        font::draw_text(t, x, y, scale, |px, py| self.set(px, py, c));
    }

    /// `text` on a white box (readable over anything).
    pub fn label(&mut self, t: &str, x: i64, y: i64, scale: i64, c: Rgb) {
        let (w, h) = text_size(t, scale);
        self.fill(x - 3, y - 3, x + w + 2, y + h + 2, WHITE);
        self.text(t, x, y, scale, c);
    }

    /// `text` centred on x.
    /// Ticks and their labels left of a vertical axis at column `x0`: values `lo`, `lo + step`, ... up
    /// to `hi`, each at row `y(v)`.
    pub fn y_ticks(&mut self, x0: i64, (lo, hi, step): (f64, f64, f64), y: impl Fn(f64) -> f64) {
        let mut v = lo;
        while v <= hi + 1e-9 {
            let py = y(v) as i64;
            self.fill(x0 - 6, py, x0, py, INK);
            let t = tick_label(v, step);
            let (tw, _) = text_size(&t, TEXT);
            self.text(&t, x0 - 10 - tw, py - 7, TEXT, INK);
            v += step;
        }
    }

    /// Ticks and their labels under a horizontal axis at row `y0`: values `lo`, `lo + step`, ... up to
    /// `hi`, each at column `x(v)`.
    pub fn x_ticks(&mut self, y0: i64, (lo, hi, step): (f64, f64, f64), x: impl Fn(f64) -> f64) {
        let mut v = lo;
        while v <= hi + 1e-9 {
            let px = x(v) as i64;
            self.fill(px, y0, px, y0 + 6, INK);
            self.text_centred(&tick_label(v, step), px, y0 + 10, TEXT, INK);
            v += step;
        }
    }

    pub fn text_centred(&mut self, t: &str, x: i64, y: i64, scale: i64, c: Rgb) {
        let (w, _) = text_size(t, scale);
        self.text(t, x - w / 2, y, scale, c);
    }

    /// `text` read bottom to top (an axis title), its centre at (x, y).
    pub fn text_vertical(&mut self, t: &str, x: i64, y: i64, scale: i64, c: Rgb) {
        let (w, h) = text_size(t, scale);
        let (x0, y0) = (x - h / 2, y + w / 2);
        font::draw_text(t, 0, 0, scale, |px, py| self.set(x0 + py, y0 - px, c));
        let _ = h;
    }

    /// Writes the image as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
        let mut enc =
            png::Encoder::new(std::io::BufWriter::new(file), self.w as u32, self.h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc
            .write_header()
            .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
        let data: Vec<u8> = self.px.iter().flatten().copied().collect();
        wr.write_image_data(&data)
            .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
        Ok(())
    }
}

/// Width and height in image pixels of `t` at `scale`.
pub fn text_size(t: &str, scale: i64) -> (i64, i64) {
    (
        font::text_width(t) as i64 * scale - scale,
        font::GLYPH_H as i64 * scale,
    )
}

/// A round step for axis ticks or a scale bar: 1, 2 or 5 times a power of ten, the largest not above
/// `span / n`.
pub fn round_step(span: f64, n: f64) -> f64 {
    let target = (span / n).max(1e-9);
    let p = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0]
        .iter()
        .map(|m| m * p)
        .find(|&v| v <= target)
        .unwrap_or(p)
}

/// A number for an axis label: no decimals for whole steps.
pub fn tick_label(v: f64, step: f64) -> String {
    if step >= 1.0 {
        format!("{v:.0}")
    } else if step >= 0.1 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_steps() {
        assert_eq!(round_step(524.0, 5.0), 100.0);
        assert_eq!(round_step(300.0, 5.0), 50.0);
        assert_eq!(round_step(60.0, 6.0), 10.0);
        assert_eq!(round_step(8.0, 4.0), 2.0);
    }

    #[test]
    fn dashes_leave_gaps() {
        let mut c = Canvas::new(100, 5);
        c.line(
            (0.0, 2.0),
            (99.0, 2.0),
            1.0,
            INK,
            Some(Dash {
                on: 10.0,
                off: 10.0,
            }),
            0.0,
        );
        assert_eq!(c.get(5, 2), Some(INK));
        assert_eq!(c.get(15, 2), Some(WHITE));
        assert_eq!(c.get(25, 2), Some(INK));
    }
}
