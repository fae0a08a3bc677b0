//! The tracer's world: planar polygonal faces (outer ring and holes, outward normal, material, building),
//! the convex building edges that diffract, and an optional flat ground plane. Independent of any map
//! format: the caller converts its buildings into faces.

use crate::bvh::Bvh;
use crate::error::{Error, Result};
use crate::vec3::{cross, dot, norm, scale, sub, unit, V3};
use crate::vegetation::Vegetation;
use num_complex::Complex64;
use std::collections::HashMap;

/// Largest distance of a vertex from its face's plane accepted as planar, metres (map vertices are
/// quantised to mm; LoD2 roof polygons are planar to a few mm).
pub const PLANARITY_TOLERANCE_M: f64 = 0.05;

/// Vertex positions closer than this are one vertex when faces are joined into edges, metres.
const WELD_M: f64 = 1e-3;

/// Edges whose exterior angle is within this of pi (coplanar faces, e.g. a triangulated roof) or below
/// it (concave corners) do not diffract, radians.
const FLAT_EDGE_RAD: f64 = 1e-3;

/// How far into a wedge face its edge is probed for a face of another solid covering it, metres: past the
/// 1 mm weld, and well inside any face of a map (the faces of city models are decimetres across or more).
const COVER_PROBE_M: f64 = 0.01;

/// A face covers a wedge face when it lies in that face's plane within this, metres: the party walls of two
/// touching buildings coincide to the maps' mm quantisation (and within the planarity tolerance).
const COVER_PLANE_M: f64 = 0.01;

/// ... and faces the other way: the cosine between their normals below `COVER_ANTIPARALLEL - 1` (within
/// about 2.6 degrees of opposite), dimensionless.
const COVER_ANTIPARALLEL: f64 = 1e-3;

/// Uncovered pieces of an edge shorter than this are dropped, metres (the weld).
const MIN_EDGE_M: f64 = WELD_M;

/// A material: its name (for exports) and complex relative permittivity `eps' - j eps''` at the carrier.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneMaterial {
    pub name: String,
    pub permittivity: Complex64,
}

/// One planar face as given by the caller.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    /// Outer ring first, holes after; each ring's vertices in order (either orientation), not closed.
    pub rings: Vec<Vec<V3>>,
    /// Outward unit normal (pointing away from the solid).
    pub normal: V3,
    /// Index into [`Scene::materials`].
    pub material: u32,
    /// Which building the face belongs to (penetration counts buildings, not faces).
    pub building: u32,
}

/// A convex edge shared by two faces, where diffraction happens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    pub a: V3,
    pub b: V3,
    /// The 0-face and the n-face of the wedge (indices into [`Scene::faces`]).
    pub faces: [u32; 2],
    /// Unit vector along the edge, a -> b.
    pub dir: V3,
    pub len: f64,
    /// Unit vector in the 0-face, perpendicular to the edge, pointing into the face.
    pub t0: V3,
    /// Outward normal of the 0-face.
    pub n0: V3,
    /// Outward normal of the n-face.
    pub nn: V3,
    /// Exterior angle over pi (UTD's n: 1.5 for a right-angled corner).
    pub n: f64,
}

/// The flat ground: the plane z = `z_m`, reflecting wherever no building stands on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    pub z_m: f64,
    /// Index into [`Scene::materials`].
    pub material: u32,
}

/// A face prepared for intersection: plane, in-plane axes and 2-D rings.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    pub origin: V3,
    pub normal: V3,
    /// Axes of the projection used for point-in-polygon (the two axes other than the normal's largest).
    pub ax: (usize, usize),
    pub rings2: Vec<Vec<[f64; 2]>>,
    pub bbox: [f64; 6],
}

/// Faces, edges, materials and the ground, with a bounding volume hierarchy over the faces.
#[derive(Debug, Clone)]
pub struct Scene {
    pub faces: Vec<Face>,
    pub materials: Vec<SceneMaterial>,
    pub edges: Vec<Edge>,
    pub ground: Option<Ground>,
    /// Lossy volumes that attenuate the paths crossing them (none unless [`Scene::with_vegetation`]).
    pub vegetation: Vegetation,
    pub(crate) prepared: Vec<Prepared>,
    pub(crate) bvh: Bvh,
}

fn bbox_of(rings: &[Vec<V3>]) -> [f64; 6] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::INFINITY,
        -f64::INFINITY,
        -f64::INFINITY,
        -f64::INFINITY,
    ];
    for r in rings {
        for p in r {
            for k in 0..3 {
                b[k] = b[k].min(p[k]);
                b[k + 3] = b[k + 3].max(p[k]);
            }
        }
    }
    b
}

fn prepare(i: usize, f: &Face) -> Result<Prepared> {
    let bad = |reason: String| Error::BadFace { index: i, reason };
    if f.rings.is_empty() || f.rings[0].len() < 3 {
        return Err(bad("fewer than 3 vertices".into()));
    }
    if f.rings
        .iter()
        .flatten()
        .any(|p| p.iter().any(|v| !v.is_finite()))
    {
        return Err(bad("non-finite vertex".into()));
    }
    let n = unit(f.normal).ok_or_else(|| bad("zero or non-finite normal".into()))?;
    let origin = f.rings[0][0];
    for p in f.rings.iter().flatten() {
        let d = dot(sub(*p, origin), n);
        if d.abs() > PLANARITY_TOLERANCE_M {
            return Err(bad(format!(
                "vertex {p:?} is {d:.3} m off the face's plane"
            )));
        }
    }
    let big = (0..3)
        .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
        .unwrap_or(2);
    let ax = match big {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    };
    let rings2: Vec<Vec<[f64; 2]>> = f
        .rings
        .iter()
        .map(|r| r.iter().map(|p| [p[ax.0], p[ax.1]]).collect())
        .collect();
    let area: f64 = {
        let r = &rings2[0];
        (0..r.len())
            .map(|k| {
                let (p, q) = (r[k], r[(k + 1) % r.len()]);
                p[0] * q[1] - q[0] * p[1]
            })
            .sum::<f64>()
            * 0.5
    };
    if area.abs() < 1e-9 {
        return Err(bad("zero area".into()));
    }
    Ok(Prepared {
        origin,
        normal: n,
        ax,
        rings2,
        bbox: bbox_of(&f.rings),
    })
}

/// Even-odd point-in-polygon over every ring (holes therefore excluded).
pub(crate) fn in_rings(rings: &[Vec<[f64; 2]>], x: f64, y: f64) -> bool {
    let mut inside = false;
    for r in rings {
        let n = r.len();
        let mut j = n - 1;
        for i in 0..n {
            let (pi, pj) = (r[i], r[j]);
            if (pi[1] > y) != (pj[1] > y) {
                let xc = pj[0] + (y - pj[1]) * (pi[0] - pj[0]) / (pi[1] - pj[1]);
                if x < xc {
                    inside = !inside;
                }
            }
            j = i;
        }
    }
    inside
}

impl Prepared {
    /// Whether `p` (on the plane) lies within the face.
    #[inline]
    pub fn contains(&self, p: V3) -> bool {
        in_rings(&self.rings2, p[self.ax.0], p[self.ax.1])
    }
}

fn key(p: V3) -> [i64; 3] {
    [
        (p[0] / WELD_M).round() as i64,
        (p[1] / WELD_M).round() as i64,
        (p[2] / WELD_M).round() as i64,
    ]
}

impl Scene {
    /// Validates and indexes `faces`; edges are found where two faces share a boundary segment (vertices
    /// welded at 1 mm) and kept when the wedge they form is convex.
    pub fn new(
        faces: Vec<Face>,
        materials: Vec<SceneMaterial>,
        ground: Option<Ground>,
    ) -> Result<Scene> {
        for (i, f) in faces.iter().enumerate() {
            if f.material as usize >= materials.len() {
                return Err(Error::BadFace {
                    index: i,
                    reason: format!("material {} of {}", f.material, materials.len()),
                });
            }
        }
        if let Some(g) = ground {
            if !g.z_m.is_finite() || g.material as usize >= materials.len() {
                return Err(Error::invalid(
                    "ground",
                    "non-finite height or unknown material",
                ));
            }
        }
        for m in &materials {
            if !(m.permittivity.re.is_finite() && m.permittivity.im.is_finite()) {
                return Err(Error::invalid(
                    format!("material {}", m.name),
                    "non-finite permittivity",
                ));
            }
        }
        let prepared = faces
            .iter()
            .enumerate()
            .map(|(i, f)| prepare(i, f))
            .collect::<Result<Vec<_>>>()?;
        let bvh = Bvh::new(prepared.iter().map(|p| p.bbox).collect());
        let edges = find_edges(&faces, &prepared);
        Ok(Scene {
            faces,
            materials,
            edges,
            ground,
            vegetation: Vegetation::default(),
            prepared,
            bvh,
        })
    }

    /// The scene with `vegetation` as its lossy volumes.
    pub fn with_vegetation(mut self, vegetation: Vegetation) -> Scene {
        self.vegetation = vegetation;
        self
    }

    /// The permittivity of face `f`.
    pub fn face_permittivity(&self, f: usize) -> Complex64 {
        self.materials[self.faces[f].material as usize].permittivity
    }

    /// Whether the open segment a->b crosses any face other than `exclude` (ends trimmed by `margin_m`).
    pub fn segment_blocked(&self, a: V3, b: V3, exclude: &[u32]) -> bool {
        self.bvh
            .segment_any(&self.prepared, a, b, exclude, crate::bvh::LEG_MARGIN_M)
    }

    /// Distinct buildings whose faces the open segment a->b crosses.
    pub fn buildings_crossed(&self, a: V3, b: V3, exclude: &[u32]) -> u32 {
        let mut hits = Vec::new();
        self.bvh.segment_all(
            &self.prepared,
            a,
            b,
            exclude,
            crate::bvh::LEG_MARGIN_M,
            &mut hits,
        );
        let mut ids: Vec<u32> = hits
            .iter()
            .map(|&f| self.faces[f as usize].building)
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids.len() as u32
    }

    /// Whether `p` is inside a building: the first face a horizontal ray from `p` meets is seen from its
    /// back (walls are vertical or closed: any horizontal direction gives the same answer away from edges).
    pub fn inside(&self, p: V3) -> bool {
        // Slightly off the axes so a ray along a grid of walls does not run inside a face's plane.
        let d = [0.999_847_695, 0.017_452_406, 0.0];
        self.first_hit_from_back(p, d)
    }

    /// Whether a building stands on the ground at `p` (p just above the ground): the first face straight
    /// up is seen from its back (a roof or floor from inside).
    pub fn under_building(&self, p: V3) -> bool {
        self.first_hit_from_back(p, [0.0, 0.0, 1.0])
    }

    fn first_hit_from_back(&self, p: V3, d: V3) -> bool {
        let far = 1e5;
        let b = [p[0] + d[0] * far, p[1] + d[1] * far, p[2] + d[2] * far];
        match self.bvh.first_hit(&self.prepared, p, b) {
            Some((f, _)) => dot(self.prepared[f as usize].normal, d) > 0.0,
            None => false,
        }
    }

    /// Axis-aligned bounds of every face: [xmin, ymin, zmin, xmax, ymax, zmax].
    pub fn extent(&self) -> [f64; 6] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::INFINITY,
            -f64::INFINITY,
            -f64::INFINITY,
            -f64::INFINITY,
        ];
        for p in &self.prepared {
            for k in 0..3 {
                b[k] = b[k].min(p.bbox[k]);
                b[k + 3] = b[k + 3].max(p.bbox[k + 3]);
            }
        }
        b
    }
}

/// Convex wedges from boundary segments that exactly two faces share. A segment shared by more faces (the
/// party wall of two terraced buildings, where facades continue flush) is no wedge of one solid: skipped;
/// so are the parts of a wedge where a touching building's face covers one of its faces ([`uncovered`]).
fn find_edges(faces: &[Face], prepared: &[Prepared]) -> Vec<Edge> {
    type Key = ([i64; 3], [i64; 3]);
    let mut seen: HashMap<Key, Vec<(u32, V3, V3)>> = HashMap::new();
    let mut order: Vec<Key> = Vec::new();
    for (fi, f) in faces.iter().enumerate() {
        for r in &f.rings {
            let n = r.len();
            for k in 0..n {
                let (a, b) = (r[k], r[(k + 1) % n]);
                let (ka, kb) = (key(a), key(b));
                if ka == kb {
                    continue;
                }
                let k2 = if ka < kb { (ka, kb) } else { (kb, ka) };
                let v = seen.entry(k2).or_default();
                if v.is_empty() {
                    order.push(k2);
                }
                if !v.iter().any(|&(g, _, _)| g as usize == fi) {
                    v.push((fi as u32, a, b));
                }
            }
        }
    }
    let mut out = Vec::new();
    for k in order {
        if let Some(v) = seen.get(&k) {
            if let [(f0, a0, b0), (f1, _, _)] = v.as_slice() {
                if let Some(e) = wedge(prepared, *f0, *f1, *a0, *b0) {
                    out.extend(uncovered(e, prepared));
                }
            }
        }
    }
    out
}

/// The pieces of `e` where neither of its faces is covered by a coincident face turned the other way: the
/// party wall of a touching building (a different height, or footprints offset along the wall, so that the
/// segments differ and `find_edges` pairs each building's faces alone). Where it is covered the wedge is not
/// an edge of the block but a flat facade or an interior corner, and nothing diffracts there.
fn uncovered(e: Edge, prepared: &[Prepared]) -> Vec<Edge> {
    let ang = e.n * std::f64::consts::PI;
    let tn = crate::vec3::add(scale(e.t0, ang.cos()), scale(e.n0, ang.sin()));
    let mut covered: Vec<(f64, f64)> = Vec::new();
    for (f, t) in [(e.faces[0], e.t0), (e.faces[1], tn)] {
        let nf = prepared[f as usize].normal;
        let p0 = crate::vec3::add(e.a, scale(t, COVER_PROBE_M));
        let p1 = crate::vec3::add(e.b, scale(t, COVER_PROBE_M));
        for (g, pg) in prepared.iter().enumerate() {
            if e.faces.contains(&(g as u32))
                || dot(pg.normal, nf) > COVER_ANTIPARALLEL - 1.0
                || dot(sub(p0, pg.origin), pg.normal).abs() > COVER_PLANE_M
                || (0..3).any(|k| {
                    p0[k].max(p1[k]) < pg.bbox[k] - COVER_PLANE_M
                        || p0[k].min(p1[k]) > pg.bbox[k + 3] + COVER_PLANE_M
                })
            {
                continue;
            }
            covered.extend(covered_spans(pg, p0, p1, e.len));
        }
    }
    if covered.is_empty() {
        return vec![e];
    }
    covered.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut out = Vec::new();
    let mut from = 0.0;
    let piece = |s0: f64, s1: f64, out: &mut Vec<Edge>| {
        if s1 - s0 >= MIN_EDGE_M {
            out.push(Edge {
                a: crate::vec3::add(e.a, scale(e.dir, s0)),
                b: crate::vec3::add(e.a, scale(e.dir, s1)),
                len: s1 - s0,
                ..e
            });
        }
    };
    for (c0, c1) in covered {
        if c0 > from {
            piece(from, c0, &mut out);
        }
        from = from.max(c1);
    }
    if from < e.len {
        piece(from, e.len, &mut out);
    }
    out
}

/// The spans (distances from `p0`) of the segment p0 -> p1, of length `len` and in the plane of `g`, that lie
/// inside `g`: the segment cut where it crosses the face's rings, each piece tested at its middle.
fn covered_spans(g: &Prepared, p0: V3, p1: V3, len: f64) -> Vec<(f64, f64)> {
    let (u0, u1) = ([p0[g.ax.0], p0[g.ax.1]], [p1[g.ax.0], p1[g.ax.1]]);
    let d = [u1[0] - u0[0], u1[1] - u0[1]];
    let mut cuts = vec![0.0, 1.0];
    for r in &g.rings2 {
        for k in 0..r.len() {
            let (a, b) = (r[k], r[(k + 1) % r.len()]);
            let w = [b[0] - a[0], b[1] - a[1]];
            let den = d[0] * w[1] - d[1] * w[0];
            if den.abs() < 1e-15 {
                continue;
            }
            let ap = [a[0] - u0[0], a[1] - u0[1]];
            let s = (ap[0] * w[1] - ap[1] * w[0]) / den;
            let t = (ap[0] * d[1] - ap[1] * d[0]) / den;
            if s > 0.0 && s < 1.0 && (0.0..=1.0).contains(&t) {
                cuts.push(s);
            }
        }
    }
    cuts.sort_by(f64::total_cmp);
    cuts.windows(2)
        .filter(|c| {
            c[1] > c[0]
                && g.contains(crate::vec3::add(
                    p0,
                    scale(sub(p1, p0), 0.5 * (c[0] + c[1])),
                ))
        })
        .map(|c| (c[0] * len, c[1] * len))
        .collect()
}

fn wedge(prepared: &[Prepared], f0: u32, fnn: u32, a: V3, b: V3) -> Option<Edge> {
    let d = sub(b, a);
    let len = norm(d);
    let dir = unit(d)?;
    let (p0, pn) = (&prepared[f0 as usize], &prepared[fnn as usize]);
    // The in-face directions need the faces themselves; approximate the centre by the bbox centre.
    let centre = |p: &Prepared| {
        [
            (p.bbox[0] + p.bbox[3]) * 0.5,
            (p.bbox[1] + p.bbox[4]) * 0.5,
            (p.bbox[2] + p.bbox[5]) * 0.5,
        ]
    };
    let into = |p: &Prepared| -> Option<V3> {
        let t = unit(cross(p.normal, dir))?;
        // Pick the side of the edge where the face lies: test a point a short way in each direction.
        let mid = scale(crate::vec3::add(a, b), 0.5);
        let probe = 1e-3_f64.max(1e-4 * len);
        let plus = crate::vec3::add(mid, scale(t, probe));
        if p.contains(plus) {
            return Some(t);
        }
        let minus = sub(mid, scale(t, probe));
        if p.contains(minus) {
            return Some(scale(t, -1.0));
        }
        let c = centre(p);
        Some(if dot(sub(c, a), t) >= 0.0 {
            t
        } else {
            scale(t, -1.0)
        })
    };
    let t0 = into(p0)?;
    let tn = into(pn)?;
    let n0 = p0.normal;
    // Angle of the n-face measured from the 0-face around the edge, through the exterior (the n0 side).
    let mut ang = dot(tn, n0).atan2(dot(tn, t0));
    if ang < 0.0 {
        ang += std::f64::consts::TAU;
    }
    // ang is the exterior angle when the faces' normals point outward: the n-face's normal then points
    // back toward the 0-face's side.
    if ang <= std::f64::consts::PI + FLAT_EDGE_RAD {
        return None;
    }
    Some(Edge {
        a,
        b,
        faces: [f0, fnn],
        dir,
        len,
        t0,
        n0,
        nn: pn.normal,
        n: ang / std::f64::consts::PI,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
    use super::*;

    /// The four walls and the roof of an axis-aligned box (outward normals), as the maps' prisms give them.
    fn prism(min: V3, max: V3, building: u32, out: &mut Vec<Face>) {
        let [x0, y0, z0] = min;
        let [x1, y1, z1] = max;
        let quads: [(V3, [V3; 4]); 5] = [
            (
                [0.0, -1.0, 0.0],
                [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
            ),
            (
                [1.0, 0.0, 0.0],
                [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
            ),
            (
                [0.0, 1.0, 0.0],
                [[x1, y1, z0], [x0, y1, z0], [x0, y1, z1], [x1, y1, z1]],
            ),
            (
                [-1.0, 0.0, 0.0],
                [[x0, y1, z0], [x0, y0, z0], [x0, y0, z1], [x0, y1, z1]],
            ),
            (
                [0.0, 0.0, 1.0],
                [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
            ),
        ];
        for (normal, ring) in quads {
            out.push(Face {
                rings: vec![ring.to_vec()],
                normal,
                material: 0,
                building,
            });
        }
    }

    fn brick() -> Vec<SceneMaterial> {
        vec![SceneMaterial {
            name: "brick".into(),
            permittivity: Complex64::new(3.9, -0.1),
        }]
    }

    #[test]
    fn touching_buildings_of_different_heights_diffract_only_where_their_party_wall_is_exposed() {
        // A (10 m) against B (15 m) along the wall x = 10, their facades y = 0 and y = 10 flush.
        let mut faces = Vec::new();
        prism([0.0, 0.0, 0.0], [10.0, 10.0, 10.0], 0, &mut faces);
        prism([10.0, 0.0, 0.0], [20.0, 10.0, 15.0], 1, &mut faces);
        let s = Scene::new(faces, brick(), None).unwrap();
        let on_wall = |e: &Edge| (e.a[0] - 10.0).abs() < 1e-9 && (e.b[0] - 10.0).abs() < 1e-9;
        // A's roof edge on the wall meets B's wall (an interior corner) and A's and B's vertical corners on it
        // are a flat facade below 10 m: none diffracts. B's corners there are edges above A's roof only, and
        // B's roof edge over the wall (exposed above A) stays whole.
        let along: Vec<&Edge> = s.edges.iter().filter(|e| on_wall(e)).collect();
        assert_eq!(along.len(), 3, "{along:?}");
        let vertical: Vec<&&Edge> = along.iter().filter(|e| e.dir[2].abs() > 0.5).collect();
        assert_eq!(vertical.len(), 2, "{along:?}");
        for e in vertical {
            let (z0, z1) = (e.a[2].min(e.b[2]), e.a[2].max(e.b[2]));
            assert!(
                (z0 - 10.0).abs() < 1e-9 && (z1 - 15.0).abs() < 1e-9,
                "{e:?}"
            );
        }
        assert!(along.iter().any(|e| e.dir[2].abs() < 0.5
            && (e.a[2] - 15.0).abs() < 1e-9
            && (e.len - 10.0).abs() < 1e-9));
        // Elsewhere each box keeps its own: A's three other roof edges and two far corners, B's the same.
        assert_eq!(s.edges.len(), 3 + 5 + 5, "{:?}", s.edges);
        // Apart, the same boxes keep all 16 of their edges whole: the cut needs the touching face.
        let mut apart = Vec::new();
        prism([0.0, 0.0, 0.0], [10.0, 10.0, 10.0], 0, &mut apart);
        prism([10.5, 0.0, 0.0], [20.0, 10.0, 15.0], 1, &mut apart);
        let s = Scene::new(apart, brick(), None).unwrap();
        assert_eq!(s.edges.len(), 16, "{:?}", s.edges);
    }
}
