//! A deterministic synthetic LoD2 city for benchmarks and tests at scale: plots on a lattice with street gaps,
//! gabled, hipped and flat roofs (so sloped faces exist), heights 5-60 m, and towers on masts in the streets.

use crate::building::{Building, Shape, V3};
use crate::error::{Error, Result};
use crate::mesh::{Mesh, RawPolygon};
use crate::polygon::Footprint;
use crate::table::{Transmitter, MAX_TOWERS};
use std::sync::Arc;

/// Lowest building top, metres (the 5-60 m range; a one-storey shed).
pub const MIN_HEIGHT_M: f64 = 5.0;
/// Highest building top, metres (the 5-60 m range; a 17-storey block).
pub const MAX_HEIGHT_M: f64 = 60.0;
/// Half the narrowest street between two plots' buildings, metres: a 4 m lane at least (a residential
/// access road is 4-6 m wide).
const STREET_HALF_M: f64 = 2.0;
/// Height exponent: top = min + (max - min) u^k, so most buildings are low-rise and a few are tall, as in
/// European city centres (median ~14 m for k = 2.5).
const HEIGHT_SKEW: f64 = 2.5;
/// Buildings above this top height get flat roofs (blocks and towers), metres; below it roofs are gabled,
/// hipped or flat.
const SLOPED_ROOF_MAX_M: f64 = 30.0;
/// Roof pitch range, as rise over half-span: ~27 to 45 degrees (common tiled roofs).
const ROOF_SLOPE: [f64; 2] = [0.5, 1.0];
/// Lowest eaves height of a sloped roof, metres (one storey).
const MIN_EAVES_M: f64 = 3.0;
/// Largest footprint rotation off the lattice, radians (15 degrees): some walls are not axis-aligned.
const MAX_ROTATION_RAD: f64 = 0.26;
/// Footprint half-sizes as a share of the plot pitch (before fitting the rotated footprint into the plot).
const HALF_SIZE_SHARE: [f64; 2] = [0.22, 0.42];
/// Mast heights above ground, metres: macro-cell masts and rooftop sites in a city stand 40-70 m.
const MAST_HEIGHT_M: [f64; 2] = [40.0, 70.0];

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct CityParams {
    /// Side of the square area, metres (centred on the origin).
    pub size_m: f64,
    pub buildings: usize,
    pub towers: usize,
    pub seed: u64,
}

/// Roof shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Roof {
    Flat,
    Gabled,
    Hipped,
}

/// One generated building in closed form: a rotated rectangle with its roof. Every roof shape here is a convex
/// solid, the intersection of half-spaces, which gives the tests a ray caster and an inside test that share
/// no code with the meshes and prisms built from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lot {
    pub centre: [f64; 2],
    /// Half-sizes along the building's own x (the ridge) and y axes, metres.
    pub half: [f64; 2],
    /// Rotation of the building's x axis from east, radians.
    pub angle_rad: f64,
    pub eaves_m: f64,
    pub top_m: f64,
    pub roof: Roof,
}

impl Lot {
    fn local(&self, p: V3) -> V3 {
        let (c, s) = (self.angle_rad.cos(), self.angle_rad.sin());
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        [c * dx + s * dy, -s * dx + c * dy, p[2]]
    }

    /// The solid's half-spaces `n . q <= d` in the building's own frame.
    fn planes(&self) -> Vec<(V3, f64)> {
        let [a, b] = self.half;
        let mut out = vec![
            ([0.0, 0.0, -1.0], 0.0),
            ([1.0, 0.0, 0.0], a),
            ([-1.0, 0.0, 0.0], a),
            ([0.0, 1.0, 0.0], b),
            ([0.0, -1.0, 0.0], b),
        ];
        let rise = self.top_m - self.eaves_m;
        let k = rise / b;
        match self.roof {
            Roof::Flat => out.push(([0.0, 0.0, 1.0], self.top_m)),
            Roof::Gabled | Roof::Hipped => {
                out.push(([0.0, k, 1.0], self.eaves_m + rise));
                out.push(([0.0, -k, 1.0], self.eaves_m + rise));
                if self.roof == Roof::Hipped {
                    out.push(([k, 0.0, 1.0], self.eaves_m + k * a));
                    out.push(([-k, 0.0, 1.0], self.eaves_m + k * a));
                }
            }
        }
        out
    }

    /// True if `p` is inside the solid by more than `margin_m` from every face.
    pub fn contains(&self, p: V3, margin_m: f64) -> bool {
        let q = self.local(p);
        self.planes().iter().all(|(n, d)| {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            n[0] * q[0] + n[1] * q[1] + n[2] * q[2] < d - margin_m * len
        })
    }

    /// True if the segment a -> b passes through the solid's interior (clipped against every half-space:
    /// a part of positive length remains); grazing a face or an edge does not count.
    pub fn segment_hits(&self, a: V3, b: V3) -> bool {
        let (qa, qb) = (self.local(a), self.local(b));
        let d = [qb[0] - qa[0], qb[1] - qa[1], qb[2] - qa[2]];
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (n, off) in self.planes() {
            let na = n[0] * qa[0] + n[1] * qa[1] + n[2] * qa[2] - off;
            let nd = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
            if nd == 0.0 {
                if na >= 0.0 {
                    return false;
                }
                continue;
            }
            let t = -na / nd;
            if nd > 0.0 {
                t1 = t1.min(t);
            } else {
                t0 = t0.max(t);
            }
            if t0 >= t1 {
                return false;
            }
        }
        // A part of positive length: more than a micrometre of the segment.
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        (t1 - t0) * len > 1e-6
    }
}

/// The generated city: buildings (flat roofs as prisms, sloped roofs as meshes), each one's closed form, and
/// the towers.
#[derive(Debug, Clone)]
pub struct City {
    pub buildings: Vec<Building>,
    pub lots: Vec<Lot>,
    pub roofs: Vec<Roof>,
    pub towers: Vec<Transmitter>,
}

/// SplitMix64 (Steele, Lea and Flood 2014): a tiny, well-mixed deterministic generator, so the city depends
/// on the seed alone and not on a crate's version.
#[derive(Debug)]
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, r: [f64; 2]) -> f64 {
        r[0] + (r[1] - r[0]) * self.unit()
    }
}

/// Generates the city; fails (naming the parameter) on a non-positive size, no buildings, plots too small for
/// a building and a street, or a tower count outside 1..=32.
pub fn generate(p: &CityParams) -> Result<City> {
    if !(p.size_m.is_finite() && p.size_m > 0.0) {
        return Err(Error::invalid(
            "--size-km",
            format!("{} m is not a positive size", p.size_m),
        ));
    }
    if p.buildings == 0 {
        return Err(Error::invalid("--buildings", "need at least one building"));
    }
    if p.towers == 0 || p.towers > MAX_TOWERS {
        return Err(Error::invalid(
            "--towers",
            format!("{} towers; need 1 to {MAX_TOWERS}", p.towers),
        ));
    }
    let n = (p.buildings as f64).sqrt().ceil() as usize;
    let pitch = p.size_m / n as f64;
    // The smallest building (HALF_SIZE_SHARE[0]) must leave a street and be at least 2 m wide.
    if pitch * HALF_SIZE_SHARE[0] < 1.0 || pitch / 2.0 - STREET_HALF_M < 1.0 {
        return Err(Error::invalid(
            "--buildings",
            format!(
                "{} buildings on {:.0} m leave {pitch:.1} m plots, too small for a building and a street",
                p.buildings, p.size_m
            ),
        ));
    }
    let mut rng = Rng(p.seed);
    let origin = -p.size_m / 2.0;
    let mut buildings = Vec::with_capacity(p.buildings);
    let mut roofs = Vec::with_capacity(p.buildings);
    let mut lots = Vec::with_capacity(p.buildings);
    for i in 0..p.buildings {
        let (pi, pj) = (i / n, i % n);
        let centre = [
            origin + pitch * (pi as f64 + 0.5),
            origin + pitch * (pj as f64 + 0.5),
        ];
        let (b, lot) = building(&mut rng, centre, pitch, i)?;
        buildings.push(b);
        roofs.push(lot.roof);
        lots.push(lot);
    }
    let towers = towers(&mut rng, p, n, pitch);
    Ok(City {
        buildings,
        lots,
        roofs,
        towers,
    })
}

/// Towers at street crossings (plot corners, outside every footprint), one per cell of a near-square layout
/// of the area, jittered to a random crossing inside the cell.
fn towers(rng: &mut Rng, p: &CityParams, n: usize, pitch: f64) -> Vec<Transmitter> {
    let cols = (p.towers as f64).sqrt().ceil() as usize;
    let rows = p.towers.div_ceil(cols);
    let origin = -p.size_m / 2.0;
    (0..p.towers)
        .map(|m| {
            let (ci, cj) = (m % cols, m / cols);
            let pick = |c: usize, cells: usize, r: &mut Rng| {
                // Crossings 1..n-1 (inner ones), spread over the cell.
                let lo = (c * n) / cells;
                let hi = ((c + 1) * n) / cells;
                let k = lo + ((hi - lo).max(1) as f64 * r.unit()) as usize;
                k.clamp(1, n.saturating_sub(1).max(1))
            };
            let (ki, kj) = (pick(ci, cols, rng), pick(cj, rows, rng));
            let z = rng.range(MAST_HEIGHT_M);
            Transmitter {
                pci: (m + 1) as u16,
                pos: [origin + pitch * ki as f64, origin + pitch * kj as f64, z],
            }
        })
        .collect()
}

/// The faces of a building with a sloped roof over the plan [-a, a] x [-b, b] (ridge along x): floor,
/// walls to the eaves at `e`, and the gabled or hipped roof to the ridge at `top`; `w` takes plan
/// coordinates and a height to the world.
fn sloped_polys(
    roof: Roof,
    [a, b]: [f64; 2],
    e: f64,
    top: f64,
    w: &dyn Fn(f64, f64, f64) -> V3,
) -> Vec<RawPolygon> {
    let poly = |r: Vec<V3>| RawPolygon {
        rings: vec![r],
        shell: 0,
    };
    let mut polys = vec![poly(vec![
        w(-a, -b, 0.0),
        w(a, -b, 0.0),
        w(a, b, 0.0),
        w(-a, b, 0.0),
    ])];
    // Long walls to the eaves.
    polys.push(poly(vec![
        w(-a, -b, 0.0),
        w(a, -b, 0.0),
        w(a, -b, e),
        w(-a, -b, e),
    ]));
    polys.push(poly(vec![
        w(-a, b, 0.0),
        w(a, b, 0.0),
        w(a, b, e),
        w(-a, b, e),
    ]));
    match roof {
        Roof::Gabled => {
            for x in [-a, a] {
                polys.push(poly(vec![
                    w(x, -b, 0.0),
                    w(x, b, 0.0),
                    w(x, b, e),
                    w(x, 0.0, top),
                    w(x, -b, e),
                ]));
            }
            for y in [-b, b] {
                polys.push(poly(vec![
                    w(-a, y, e),
                    w(a, y, e),
                    w(a, 0.0, top),
                    w(-a, 0.0, top),
                ]));
            }
        }
        _ => {
            // Hipped: end walls to the eaves, ridge shortened by the half-span at each end (45 degrees in plan).
            let r = a - b;
            for x in [-a, a] {
                polys.push(poly(vec![
                    w(x, -b, 0.0),
                    w(x, b, 0.0),
                    w(x, b, e),
                    w(x, -b, e),
                ]));
            }
            for y in [-b, b] {
                polys.push(poly(vec![
                    w(-a, y, e),
                    w(a, y, e),
                    w(r, 0.0, top),
                    w(-r, 0.0, top),
                ]));
            }
            for x in [-a, a] {
                let rx = if x < 0.0 { -r } else { r };
                polys.push(poly(vec![w(x, -b, e), w(x, b, e), w(rx, 0.0, top)]));
            }
        }
    }
    polys
}

fn building(rng: &mut Rng, c: [f64; 2], pitch: f64, i: usize) -> Result<(Building, Lot)> {
    let theta = rng.range([-MAX_ROTATION_RAD, MAX_ROTATION_RAD]);
    let mut a = pitch * rng.range(HALF_SIZE_SHARE);
    let mut b = pitch * rng.range(HALF_SIZE_SHARE);
    // Ridge along the local x axis: make x the long side.
    if b > a {
        std::mem::swap(&mut a, &mut b);
    }
    let (cs, sn) = (theta.cos(), theta.sin());
    let room = pitch / 2.0 - STREET_HALF_M;
    let need = (a * cs.abs() + b * sn.abs()).max(a * sn.abs() + b * cs.abs());
    if need > room {
        let f = room / need;
        a *= f;
        b *= f;
    }
    let top = MIN_HEIGHT_M + (MAX_HEIGHT_M - MIN_HEIGHT_M) * rng.unit().powf(HEIGHT_SKEW);
    let pick = rng.unit();
    let slope = rng.range(ROOF_SLOPE);
    let rise = slope * b;
    let roof = if top > SLOPED_ROOF_MAX_M || top - rise < MIN_EAVES_M || pick < 0.3 {
        Roof::Flat
    } else if pick < 0.65 || a < 1.2 * b {
        // A hip needs a ridge: a near-square plan gets a gable instead of a pyramid.
        Roof::Gabled
    } else {
        Roof::Hipped
    };
    let to_world =
        |x: f64, y: f64, z: f64| -> V3 { [c[0] + cs * x - sn * y, c[1] + sn * x + cs * y, z] };
    let corners2 = [[-a, -b], [a, -b], [a, b], [-a, b]];
    let ring2: Vec<[f64; 2]> = corners2
        .iter()
        .map(|q| {
            let w = to_world(q[0], q[1], 0.0);
            [w[0], w[1]]
        })
        .collect();
    let footprint = Footprint::new(vec![ring2]).map_err(|e| {
        Error::invalid(
            "generated city",
            format!("building {i}: footprint rejected ({e:?})"),
        )
    })?;
    let id = format!("gen{i}");
    let e = if roof == Roof::Flat { top } else { top - rise };
    let lot = Lot {
        centre: c,
        half: [a, b],
        angle_rad: theta,
        eaves_m: e,
        top_m: top,
        roof,
    };
    if roof == Roof::Flat {
        return Ok((
            Building::prism(id, footprint, 0.0, top, Default::default()),
            lot,
        ));
    }
    let polys = sloped_polys(roof, [a, b], e, top, &to_world);
    let mesh = Mesh::new(polys).0.ok_or_else(|| {
        Error::invalid(
            "generated city",
            format!("building {i}: the mesh has no faces"),
        )
    })?;
    Ok((
        Building {
            id,
            footprint,
            z_min: 0.0,
            z_max: top,
            material: Default::default(),
            shape: Shape::Mesh(Arc::new(mesh)),
        },
        lot,
    ))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn params(seed: u64) -> CityParams {
        CityParams {
            size_m: 400.0,
            buildings: 400,
            towers: 10,
            seed,
        }
    }

    #[test]
    fn same_seed_same_city_other_seed_other_city() {
        let (a, b, c) = (
            generate(&params(7)).unwrap(),
            generate(&params(7)).unwrap(),
            generate(&params(8)).unwrap(),
        );
        assert_eq!(a.buildings, b.buildings);
        assert_eq!(a.towers, b.towers);
        assert_ne!(a.buildings, c.buildings);
    }

    #[test]
    fn heights_roofs_streets_and_towers_are_as_specified() {
        let city = generate(&params(3)).unwrap();
        assert_eq!(city.buildings.len(), 400);
        for b in &city.buildings {
            assert!(
                b.z_max >= MIN_HEIGHT_M && b.z_max <= MAX_HEIGHT_M,
                "{}",
                b.z_max
            );
        }
        for r in [Roof::Flat, Roof::Gabled, Roof::Hipped] {
            assert!(city.roofs.contains(&r), "no {r:?} roof");
        }
        // Sloped faces exist: a roof face neither horizontal nor vertical.
        let sloped = city
            .buildings
            .iter()
            .enumerate()
            .flat_map(|(i, b)| b.faces(i))
            .filter(|f| f.normal[2].abs() > 0.2 && f.normal[2].abs() < 0.98)
            .count();
        assert!(sloped > 100, "{sloped} sloped faces");
        // Street gaps: no two footprints' boxes closer than a lane (neighbours on the lattice).
        let idx = crate::index::BuildingIndex::new(&city.buildings);
        let mut cand = Vec::new();
        for (i, b) in city.buildings.iter().enumerate() {
            let bb = b.bbox2();
            let g = 2.0 * STREET_HALF_M - 1e-6;
            idx.candidates([bb[0] - g, bb[1] - g, bb[2] + g, bb[3] + g], &mut cand);
            for &j in &cand {
                if j == i {
                    continue;
                }
                let o = city.buildings[j].bbox2();
                let overlap =
                    o[0] < bb[2] + g && o[2] > bb[0] - g && o[1] < bb[3] + g && o[3] > bb[1] - g;
                assert!(!overlap, "buildings {i} and {j} closer than a street");
            }
        }
        assert_eq!(city.towers.len(), 10);
        crate::table::check_towers(&city.towers, &city.buildings).unwrap();
        for t in &city.towers {
            assert!(t.pos[2] >= MAST_HEIGHT_M[0] && t.pos[2] <= MAST_HEIGHT_M[1]);
            assert!(t.pos[0].abs() < 200.0 && t.pos[1].abs() < 200.0);
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut p = params(1);
        p.buildings = 0;
        assert!(generate(&p)
            .unwrap_err()
            .to_string()
            .contains("--buildings"));
        let mut p = params(1);
        p.towers = 33;
        assert!(generate(&p).unwrap_err().to_string().contains("--towers"));
        let mut p = params(1);
        p.size_m = -1.0;
        assert!(generate(&p).unwrap_err().to_string().contains("--size-km"));
        let mut p = params(1);
        p.buildings = 100_000;
        assert!(generate(&p)
            .unwrap_err()
            .to_string()
            .contains("--buildings"));
    }
}
