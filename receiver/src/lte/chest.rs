//! A simple CRS channel estimator for decoding within one subframe (the PBCH at acquisition): least
//! squares on the CRS, smoothed over neighbouring pilots, interpolated linearly in frequency and time.

use super::crs::{crs_symbols_in_slot, CrsTable};
use super::grid::ResourceGrid;
use super::numerology::Numerology;
use crate::Complex32;

/// The channel of `port` at the REs `res` (symbol within the subframe, subcarrier) of subframe `sf`,
/// from the CRS of that subframe. `half_window` pilots on each side are averaged (0 = none): wider
/// suits flat channels and low SNR, narrower frequency-selective ones.
pub fn estimate_at(
    rx: &ResourceGrid,
    num: &Numerology,
    crs: &CrsTable,
    sf: usize,
    port: u8,
    res: &[(usize, usize)],
    half_window: usize,
) -> Vec<Complex32> {
    let per_slot = num.cp.symbols_per_slot();
    // Per CRS symbol: its index in the subframe and the smoothed estimate on every subcarrier.
    let mut rows: Vec<(usize, Vec<Complex32>)> = Vec::new();
    for slot in 0..2 {
        for &l in crs_symbols_in_slot(port, num.cp) {
            let Some(c) = crs.symbol(port, 2 * sf + slot, l) else {
                continue;
            };
            let l_sf = slot * per_slot + l;
            let ls: Vec<(usize, Complex32)> = c
                .iter()
                .map(|(k, v)| (k, rx.get(k, l_sf) * v.conj()))
                .collect();
            let n = ls.len();
            let smooth: Vec<(usize, Complex32)> = (0..n)
                .map(|i| {
                    let a = i.saturating_sub(half_window);
                    let b = (i + half_window + 1).min(n);
                    let s: Complex32 = ls[a..b].iter().map(|x| x.1).sum();
                    (ls[i].0, s / (b - a) as f32)
                })
                .collect();
            rows.push((l_sf, interpolate_frequency(&smooth, num.n_sc())));
        }
    }
    res.iter()
        .map(|&(l, k)| interpolate_time(&rows, l, k))
        .collect()
}

/// Linear interpolation of pilot estimates (subcarrier, value) onto every subcarrier, held at the edges.
fn interpolate_frequency(p: &[(usize, Complex32)], n_sc: usize) -> Vec<Complex32> {
    let mut out = vec![Complex32::new(0.0, 0.0); n_sc];
    if p.is_empty() {
        return out;
    }
    let mut j = 0;
    for (k, o) in out.iter_mut().enumerate() {
        while j + 1 < p.len() && p[j + 1].0 <= k {
            j += 1;
        }
        *o = if k <= p[0].0 {
            p[0].1
        } else if j + 1 >= p.len() {
            p[j].1
        } else {
            let (k0, v0) = p[j];
            let (k1, v1) = p[j + 1];
            let t = (k - k0) as f32 / (k1 - k0) as f32;
            v0 * (1.0 - t) + v1 * t
        };
    }
    out
}

/// Linear interpolation in time between the CRS symbols around `l` (held beyond the first and last).
fn interpolate_time(rows: &[(usize, Vec<Complex32>)], l: usize, k: usize) -> Complex32 {
    match rows.len() {
        0 => Complex32::new(0.0, 0.0),
        1 => rows[0].1[k],
        _ => {
            let i = rows
                .windows(2)
                .position(|w| l < w[1].0)
                .unwrap_or(rows.len() - 2);
            let (l0, a) = (&rows[i].0, &rows[i].1);
            let (l1, b) = (&rows[i + 1].0, &rows[i + 1].1);
            let t = (l as f32 - *l0 as f32) / (*l1 as f32 - *l0 as f32);
            let t = t.clamp(0.0, 1.0);
            a[k] * (1.0 - t) + b[k] * t
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lte::downlink::{CellConfig, DownlinkGenerator};

    #[test]
    fn recovers_a_flat_channel_exactly() {
        let cfg = CellConfig {
            ports: 2,
            ..CellConfig::new(150, 6)
        };
        let mut g = DownlinkGenerator::new(&cfg).expect("valid");
        let mut grids = vec![ResourceGrid::new(g.numerology()); 2];
        g.subframe(0, 0, &mut grids);
        let h = [
            Complex32::from_polar(0.7, 0.3),
            Complex32::from_polar(0.4, -2.0),
        ];
        let mut rx = ResourceGrid::new(g.numerology());
        for l in 0..rx.n_sym() {
            for k in 0..rx.n_sc() {
                rx.set(k, l, grids[0].get(k, l) * h[0] + grids[1].get(k, l) * h[1]);
            }
        }
        let res = [(7, 10), (9, 40), (3, 0), (13, 71)];
        for p in 0..2u8 {
            let e = estimate_at(&rx, g.numerology(), g.crs(), 0, p, &res, 2);
            for v in e {
                assert!((v - h[usize::from(p)]).norm() < 1e-5);
            }
        }
    }
}
