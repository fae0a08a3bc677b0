//! A building as a triangle mesh that keeps its planar faces (outer ring, holes, outward normal, class), with
//! the exact queries the planner needs on any shape: column crossings, point containment, segment tests
//! (parry3d's TriMesh and BVH) and the heights of a column shadowed from a tower.

use crate::building::{add, cross, dot, norm, scale, sub, V3};
use parry3d_f64::math::{Point, Vector};
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::TriMesh;

/// A face whose vertices lie farther than this from its best-fit plane is not planar, metres: well above the
/// 1 mm quantisation of CityJSON transforms and survey noise on a roof plane, well below a storey.
pub const PLANAR_TOL_M: f64 = 0.05;
/// Faces whose unit normal has |n_z| below this are walls (within ~6 degrees of vertical); above it a face
/// facing up is a roof (flat or sloped) and one facing down an underside (ground surface, overhang).
pub const WALL_NZ: f64 = 0.1;
/// Smallest triangle area kept, m^2: slivers below a square millimetre reflect and block nothing.
pub const MIN_TRIANGLE_AREA_M2: f64 = 1e-6;
/// How far off a face the orientation probe is put, metres: clears the face, stays inside thin parts.
const ORIENT_PROBE_M: f64 = 1e-3;
/// Shadow parameter limit: `s = 1` is the tower itself (a rooftop tower); stay just short of it.
const S_MAX: f64 = 1.0 - 1e-9;

/// What a face is, from its outward normal (never from semantic labels).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SurfaceClass {
    Wall,
    /// Facing up: flat or sloped roofs.
    Roof,
    /// Facing down: the ground surface or the bottom of an overhang.
    Underside,
}

/// A planar face of a mesh: outer ring and holes (3-D points on the plane), outward unit normal.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshFace {
    pub outer: Vec<V3>,
    pub holes: Vec<Vec<V3>>,
    pub normal: V3,
    pub class: SurfaceClass,
    /// Which closed shell (solid, building part) of the building the face bounds.
    pub shell: u16,
}

/// A polygon as read from a map, before cleaning and triangulation.
#[derive(Debug, Clone, PartialEq)]
pub struct RawPolygon {
    pub rings: Vec<Vec<V3>>,
    pub shell: u16,
}

/// What [`Mesh::new`] repaired or dropped.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct MeshRepairs {
    /// Faces off their plane by more than [`PLANAR_TOL_M`], split into their triangles.
    pub non_planar_split: usize,
    /// Faces with no area (fewer than 3 distinct points, collinear) or triangles below the minimum area.
    pub degenerate: usize,
    /// Faces given twice (same vertices), kept once.
    pub duplicate: usize,
    /// Faces whose triangulation failed (self-intersecting rings), dropped.
    pub untriangulable: usize,
}

#[derive(Debug, Clone)]
struct Tri {
    v: [V3; 3],
    /// 2-D bounding box [xmin, ymin, xmax, ymax].
    bb: [f64; 4],
    shell: u16,
    /// Projected area is non-zero (the triangle is not vertical): it can cross a vertical line.
    flat_ok: bool,
}

/// The mesh.
#[derive(Debug, Clone)]
pub struct Mesh {
    pub faces: Vec<MeshFace>,
    tris: Vec<Tri>,
    shell_z: Vec<[f64; 2]>,
    /// [xmin, ymin, zmin, xmax, ymax, zmax].
    pub bbox: [f64; 6],
    trimesh: TriMesh,
}

impl PartialEq for Mesh {
    fn eq(&self, other: &Mesh) -> bool {
        self.faces == other.faces
    }
}

/// Newell's normal of a ring (not normalised; its length is twice the ring's area).
pub(crate) fn newell(ring: &[V3]) -> V3 {
    let mut n = [0.0; 3];
    for i in 0..ring.len() {
        let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
        n[0] += (a[1] - b[1]) * (a[2] + b[2]);
        n[1] += (a[2] - b[2]) * (a[0] + b[0]);
        n[2] += (a[0] - b[0]) * (a[1] + b[1]);
    }
    n
}

fn clean(ring: &[V3]) -> Vec<V3> {
    let mut out: Vec<V3> = Vec::with_capacity(ring.len());
    for &p in ring {
        if out.last().is_none_or(|q| norm(sub(p, *q)) > 1e-9) {
            out.push(p);
        }
    }
    while out.len() > 1 && norm(sub(out[0], out[out.len() - 1])) <= 1e-9 {
        out.pop();
    }
    out
}

/// Two axes spanning the plane of normal `n` (unit), for 2-D work on a face.
fn plane_axes(n: V3) -> (V3, V3) {
    let helper = if n[2].abs() < 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let u = cross(helper, n);
    let u = scale(u, 1.0 / norm(u));
    (u, cross(n, u))
}

/// Triangles of a planar polygon with holes (ear clipping, holes bridged in), as indices into the
/// concatenated rings; None if it fails.
fn triangulate(rings: &[Vec<V3>], n: V3) -> Option<Vec<[usize; 3]>> {
    let (u, w) = plane_axes(n);
    let mut flat: Vec<f64> = Vec::new();
    let mut holes = Vec::new();
    for (i, r) in rings.iter().enumerate() {
        if i > 0 {
            holes.push(flat.len() / 2);
        }
        for p in r {
            flat.push(dot(*p, u));
            flat.push(dot(*p, w));
        }
    }
    let idx = earcutr::earcut(&flat, &holes, 2).ok()?;
    Some(idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// Faces as they are collected: each face, its triangles (face index, corners), and the keys of the
/// outer rings seen (to drop duplicated faces).
#[derive(Default)]
struct Faces {
    faces: Vec<MeshFace>,
    tri_faces: Vec<(usize, [V3; 3])>,
    seen: std::collections::HashSet<Vec<[i64; 3]>>,
}

impl Faces {
    /// One polygon: cleaned, checked, triangulated; a planar one is one face, a non-planar one a
    /// face per triangle. What is dropped is counted in `rep`.
    fn add(&mut self, poly: RawPolygon, rep: &mut MeshRepairs) {
        let rings: Vec<Vec<V3>> = poly
            .rings
            .iter()
            .map(|r| clean(r))
            .filter(|r| r.len() >= 3)
            .collect();
        if rings.is_empty()
            || rings[0].len() < 3
            || rings.iter().flatten().flatten().any(|c| !c.is_finite())
        {
            rep.degenerate += 1;
            return;
        }
        let mut key: Vec<[i64; 3]> = rings[0]
            .iter()
            .map(|p| p.map(|c| (c * 1000.0).round() as i64))
            .collect();
        key.sort_unstable();
        if !self.seen.insert(key) {
            rep.duplicate += 1;
            return;
        }
        let n = newell(&rings[0]);
        let ln = norm(n);
        if ln <= 2.0 * MIN_TRIANGLE_AREA_M2 {
            rep.degenerate += 1;
            return;
        }
        let n = scale(n, 1.0 / ln);
        let c = rings[0].iter().fold([0.0; 3], |a, p| add(a, *p));
        let c = scale(c, 1.0 / rings[0].len() as f64);
        let off = rings
            .iter()
            .flatten()
            .map(|p| dot(n, sub(*p, c)).abs())
            .fold(0.0, f64::max);
        let Some(tris) = triangulate(&rings, n) else {
            rep.untriangulable += 1;
            return;
        };
        let all: Vec<V3> = rings.iter().flatten().copied().collect();
        let tris: Vec<[V3; 3]> = tris
            .iter()
            .map(|t| [all[t[0]], all[t[1]], all[t[2]]])
            .filter(|t| {
                let a = 0.5 * norm(cross(sub(t[1], t[0]), sub(t[2], t[0])));
                a >= MIN_TRIANGLE_AREA_M2
            })
            .collect();
        if tris.is_empty() {
            rep.degenerate += 1;
            return;
        }
        if off > PLANAR_TOL_M {
            rep.non_planar_split += 1;
            for t in tris {
                let tn = cross(sub(t[1], t[0]), sub(t[2], t[0]));
                let tn = scale(tn, 1.0 / norm(tn));
                self.faces.push(MeshFace {
                    outer: t.to_vec(),
                    holes: Vec::new(),
                    normal: tn,
                    class: SurfaceClass::Wall,
                    shell: poly.shell,
                });
                self.tri_faces.push((self.faces.len() - 1, t));
            }
        } else {
            self.faces.push(MeshFace {
                outer: rings[0].clone(),
                holes: rings[1..].to_vec(),
                normal: n,
                class: SurfaceClass::Wall,
                shell: poly.shell,
            });
            for t in tris {
                self.tri_faces.push((self.faces.len() - 1, t));
            }
        }
    }
}

impl Mesh {
    /// Builds a mesh from polygons: cleans them, splits non-planar ones into triangles, drops degenerate
    /// and duplicated faces, triangulates (holes kept), and orients every face's normal outwards by probing
    /// which side is inside. None if nothing with area remains.
    pub fn new(polys: Vec<RawPolygon>) -> (Option<Mesh>, MeshRepairs) {
        let mut rep = MeshRepairs::default();
        let mut faces = Faces::default();
        for poly in polys {
            faces.add(poly, &mut rep);
        }
        let Faces {
            faces, tri_faces, ..
        } = faces;
        if tri_faces.is_empty() {
            return (None, rep);
        }
        let n_shells = faces
            .iter()
            .map(|f| f.shell as usize + 1)
            .max()
            .unwrap_or(1);
        let mut shell_z = vec![[f64::INFINITY, f64::NEG_INFINITY]; n_shells];
        let mut bbox = [
            f64::INFINITY,
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut tris = Vec::with_capacity(tri_faces.len());
        let mut verts = Vec::with_capacity(3 * tri_faces.len());
        let mut idx = Vec::with_capacity(tri_faces.len());
        for (f, v) in &tri_faces {
            let shell = faces[*f].shell;
            let mut bb = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            for p in v {
                bb = [
                    bb[0].min(p[0]),
                    bb[1].min(p[1]),
                    bb[2].max(p[0]),
                    bb[3].max(p[1]),
                ];
                for k in 0..3 {
                    bbox[k] = bbox[k].min(p[k]);
                    bbox[k + 3] = bbox[k + 3].max(p[k]);
                }
                let z = &mut shell_z[shell as usize];
                *z = [z[0].min(p[2]), z[1].max(p[2])];
                verts.push(Point::new(p[0], p[1], p[2]));
            }
            let area2 = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1])
                - (v[1][1] - v[0][1]) * (v[2][0] - v[0][0]);
            tris.push(Tri {
                v: *v,
                bb,
                shell,
                flat_ok: area2.abs() > 2.0 * MIN_TRIANGLE_AREA_M2,
            });
            let b = (verts.len() - 3) as u32;
            idx.push([b, b + 1, b + 2]);
        }
        let Ok(trimesh) = TriMesh::new(verts, idx) else {
            rep.degenerate += faces.len();
            return (None, rep);
        };
        let mut mesh = Mesh {
            faces,
            tris,
            shell_z,
            bbox,
            trimesh,
        };
        mesh.orient(&tri_faces);
        (Some(mesh), rep)
    }

    /// Outward normals: the side of each face that is not inside its shell (probed on the face's
    /// largest triangle, which lies on the face whatever its shape), and the class that follows.
    fn orient(&mut self, tri_faces: &[(usize, [V3; 3])]) {
        let mut probe: Vec<Option<(f64, V3)>> = vec![None; self.faces.len()];
        for (f, v) in tri_faces {
            let a = norm(cross(sub(v[1], v[0]), sub(v[2], v[0])));
            if probe[*f].is_none_or(|(b, _)| a > b) {
                let c = scale(add(add(v[0], v[1]), v[2]), 1.0 / 3.0);
                probe[*f] = Some((a, c));
            }
        }
        for (fi, p) in probe.iter().enumerate() {
            let Some((_, c)) = p else { continue };
            let f = &self.faces[fi];
            let q = add(*c, scale(f.normal, ORIENT_PROBE_M));
            let inside = self.shell_contains(f.shell, q);
            let n = if inside {
                scale(f.normal, -1.0)
            } else {
                f.normal
            };
            let class = if n[2].abs() < WALL_NZ {
                SurfaceClass::Wall
            } else if n[2] > 0.0 {
                SurfaceClass::Roof
            } else {
                SurfaceClass::Underside
            };
            let f = &mut self.faces[fi];
            f.normal = n;
            f.class = class;
        }
    }

    /// The prism `rings` (outer + holes, 2-D) extruded from `z0` to `z1`, as a mesh.
    pub fn extrude(rings: &[Vec<[f64; 2]>], z0: f64, z1: f64) -> Option<Mesh> {
        let mut polys = Vec::new();
        for r in rings {
            let n = r.len();
            for e in 0..n {
                let (p, q) = (r[e], r[(e + 1) % n]);
                polys.push(RawPolygon {
                    rings: vec![vec![
                        [p[0], p[1], z0],
                        [q[0], q[1], z0],
                        [q[0], q[1], z1],
                        [p[0], p[1], z1],
                    ]],
                    shell: 0,
                });
            }
        }
        for z in [z0, z1] {
            polys.push(RawPolygon {
                rings: rings
                    .iter()
                    .map(|r| r.iter().map(|p| [p[0], p[1], z]).collect())
                    .collect(),
                shell: 0,
            });
        }
        Mesh::new(polys).0
    }

    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// Heights where the vertical line at `xy` crosses the mesh's non-vertical triangles, per shell, into
    /// `out` as (shell, z). A point on an edge shared by two triangles belongs to exactly one of them (the
    /// point is perturbed by (eps, eps^2)), so a closed shell is crossed an even number of times.
    fn column_crossings(&self, xy: [f64; 2], out: &mut Vec<(u16, f64)>) {
        out.clear();
        for t in &self.tris {
            if !t.flat_ok
                || xy[0] < t.bb[0]
                || xy[0] > t.bb[2]
                || xy[1] < t.bb[1]
                || xy[1] > t.bb[3]
            {
                continue;
            }
            let [a, b, c] = t.v;
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            let (b, c) = if area < 0.0 { (c, b) } else { (b, c) };
            let inside_edge = |p: V3, q: V3| {
                // Evaluated from the edge's lexicographically smaller end, so that the two triangles sharing
                // it get exactly opposite values and a column on it (rounding included) falls in exactly one.
                // From each triangle's own start vertex, a column through a generated city's ridge and floor
                // diagonal fell in neither, and a point inside the building came out free.
                let (a, b, sign) = if (p[0], p[1]) <= (q[0], q[1]) {
                    (p, q, 1.0)
                } else {
                    (q, p, -1.0)
                };
                let e = sign * ((b[0] - a[0]) * (xy[1] - a[1]) - (b[1] - a[1]) * (xy[0] - a[0]));
                let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
                e > 0.0 || (e == 0.0 && (dy < 0.0 || (dy == 0.0 && dx > 0.0)))
            };
            if inside_edge(a, b) && inside_edge(b, c) && inside_edge(c, a) {
                // Height of the triangle's plane at xy.
                let n = cross(sub(b, a), sub(c, a));
                let z = a[2] - (n[0] * (xy[0] - a[0]) + n[1] * (xy[1] - a[1])) / n[2];
                out.push((t.shell, z));
            }
        }
    }

    /// The height intervals of the vertical line at `xy` inside the mesh (each shell by the even-odd rule
    /// from above; a shell crossed an odd number of times, open at the bottom, is closed at its lowest
    /// vertex), appended to `out`.
    pub fn column_inside(
        &self,
        xy: [f64; 2],
        scratch: &mut Vec<(u16, f64)>,
        out: &mut Vec<[f64; 2]>,
    ) {
        if xy[0] < self.bbox[0]
            || xy[0] > self.bbox[3]
            || xy[1] < self.bbox[1]
            || xy[1] > self.bbox[4]
        {
            return;
        }
        self.column_crossings(xy, scratch);
        scratch.sort_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
        let mut i = 0;
        while i < scratch.len() {
            let sh = scratch[i].0;
            let mut j = i;
            while j < scratch.len() && scratch[j].0 == sh {
                j += 1;
            }
            let zs = &scratch[i..j];
            let mut k = 0;
            while k < zs.len() {
                let hi = zs[k].1;
                let lo = if k + 1 < zs.len() {
                    zs[k + 1].1
                } else {
                    self.shell_z[sh as usize][0]
                };
                if hi > lo {
                    out.push([lo, hi]);
                }
                k += 2;
            }
            i = j;
        }
    }

    fn shell_contains(&self, shell: u16, p: V3) -> bool {
        let z = self.shell_z[shell as usize];
        if p[2] < z[0] || p[2] > z[1] {
            return false;
        }
        let mut sc = Vec::new();
        self.column_crossings([p[0], p[1]], &mut sc);
        sc.retain(|c| c.0 == shell);
        let above = sc.iter().filter(|c| c.1 > p[2]).count();
        above % 2 == 1
    }

    /// True if `p` is inside the mesh (any shell; boundary points may go either way).
    pub fn contains(&self, p: V3) -> bool {
        if (0..3).any(|k| p[k] < self.bbox[k] || p[k] > self.bbox[k + 3]) {
            return false;
        }
        let (mut sc, mut iv) = (Vec::new(), Vec::new());
        self.column_inside([p[0], p[1]], &mut sc, &mut iv);
        iv.iter().any(|i| p[2] >= i[0] && p[2] <= i[1])
    }

    /// True if the segment a -> b passes through the mesh: it crosses a triangle (parry3d's ray cast over
    /// the BVH, within the segment), or lies wholly inside.
    pub fn segment_hits(&self, a: V3, b: V3) -> bool {
        let d = sub(b, a);
        for k in 0..3 {
            let (lo, hi) = (a[k].min(b[k]), a[k].max(b[k]));
            if hi < self.bbox[k] || lo > self.bbox[k + 3] {
                return false;
            }
        }
        let ray = Ray::new(Point::new(a[0], a[1], a[2]), Vector::new(d[0], d[1], d[2]));
        if self.trimesh.intersects_local_ray(&ray, 1.0) {
            return true;
        }
        self.contains(a)
    }

    /// For the vertical column at `xy` and a tower at `t`, the base heights whose straight segment to the
    /// tower crosses the mesh, appended to `out` (merged). Exact: in the vertical plane through the column and
    /// the tower each triangle cuts a segment; seen from the tower, a point (s, h) of that plane (s the
    /// fraction of the way to the tower) hides the column height (h - s z_t) / (1 - s), a central projection
    /// that maps the segment onto the interval between its end points' images.
    pub fn column_shadow(&self, xy: [f64; 2], t: V3, out: &mut Vec<[f64; 2]>) {
        let u = [t[0] - xy[0], t[1] - xy[1]];
        let l2 = u[0] * u[0] + u[1] * u[1];
        if l2 == 0.0 {
            return;
        }
        // Only the stretch of the 2-D segment over the mesh's box can meet a triangle: its box prunes the
        // triangles far tighter than the whole segment's box on a long diagonal ray.
        let (mut s0, mut s1) = (0.0f64, 1.0f64);
        for k in 0..2 {
            let d = t[k] - xy[k];
            if d == 0.0 {
                if xy[k] < self.bbox[k] || xy[k] > self.bbox[k + 3] {
                    return;
                }
                continue;
            }
            let (mut a, mut b) = ((self.bbox[k] - xy[k]) / d, (self.bbox[k + 3] - xy[k]) / d);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            s0 = s0.max(a);
            s1 = s1.min(b);
        }
        if s0 > s1 {
            return;
        }
        let (p0, p1) = (
            [xy[0] + s0 * u[0], xy[1] + s0 * u[1]],
            [xy[0] + s1 * u[0], xy[1] + s1 * u[1]],
        );
        // Widened by a millimetre: rounding in the clip must not drop a triangle touching the box's edge.
        let seg_bb = [
            p0[0].min(p1[0]) - 1e-3,
            p0[1].min(p1[1]) - 1e-3,
            p0[0].max(p1[0]) + 1e-3,
            p0[1].max(p1[1]) + 1e-3,
        ];
        let start = out.len();
        for tr in &self.tris {
            if tr.bb[2] < seg_bb[0]
                || tr.bb[0] > seg_bb[2]
                || tr.bb[3] < seg_bb[1]
                || tr.bb[1] > seg_bb[3]
            {
                continue;
            }
            let mut d = [0.0; 3];
            let mut w = [[0.0; 2]; 3];
            for k in 0..3 {
                w[k] = [tr.v[k][0] - xy[0], tr.v[k][1] - xy[1]];
                d[k] = u[0] * w[k][1] - u[1] * w[k][0];
            }
            let pos = d.map(|x| x >= 0.0);
            if pos[0] == pos[1] && pos[1] == pos[2] {
                continue;
            }
            // Only a triangle the column's vertical plane cuts needs its vertices' places along the segment
            // (same values as before: the division is merely skipped for the others).
            let s = w.map(|w| (u[0] * w[0] + u[1] * w[1]) / l2);
            let mut pts = [[0.0f64; 2]; 2];
            let mut m = 0;
            for (i, j) in [(0, 1), (1, 2), (2, 0)] {
                if pos[i] != pos[j] && m < 2 {
                    let f = d[i] / (d[i] - d[j]);
                    pts[m] = [
                        s[i] + f * (s[j] - s[i]),
                        tr.v[i][2] + f * (tr.v[j][2] - tr.v[i][2]),
                    ];
                    m += 1;
                }
            }
            if m < 2 {
                continue;
            }
            let [mut p, mut q] = pts;
            if p[0] > q[0] {
                std::mem::swap(&mut p, &mut q);
            }
            if q[0] < 0.0 || p[0] > S_MAX {
                continue;
            }
            let at = |p: [f64; 2], q: [f64; 2], s: f64| {
                if q[0] == p[0] {
                    p[1]
                } else {
                    p[1] + (s - p[0]) / (q[0] - p[0]) * (q[1] - p[1])
                }
            };
            if p[0] < 0.0 {
                p = [0.0, at(p, q, 0.0)];
            }
            if q[0] > S_MAX {
                q = [S_MAX, at(p, q, S_MAX)];
            }
            let proj = |c: [f64; 2]| (c[1] - c[0] * t[2]) / (1.0 - c[0]);
            let (zp, zq) = (proj(p), proj(q));
            out.push([zp.min(zq), zp.max(zq)]);
        }
        let mine = &mut out[start..];
        if mine.len() > 1 {
            mine.sort_by(|a, b| a[0].total_cmp(&b[0]));
            let mut w = start;
            for r in start + 1..out.len() {
                if out[r][0] <= out[w][1] {
                    out[w][1] = out[w][1].max(out[r][1]);
                } else {
                    w += 1;
                    out[w] = out[r];
                }
            }
            out.truncate(w + 1);
        }
    }

    /// True if `q` (on the plane of face `fi`) lies within the face's outer ring and outside its holes.
    pub fn face_contains(&self, fi: usize, q: V3) -> bool {
        let Some(f) = self.faces.get(fi) else {
            return false;
        };
        face_polygon_contains(f, q)
    }
}

/// Even-odd inclusion of `q` in a planar face (outer ring and holes), in the face's plane coordinates.
pub fn face_polygon_contains(f: &MeshFace, q: V3) -> bool {
    let (u, w) = plane_axes(f.normal);
    let p = [dot(q, u), dot(q, w)];
    let mut inside = false;
    for r in std::iter::once(&f.outer).chain(f.holes.iter()) {
        let n = r.len();
        let mut j = n - 1;
        for i in 0..n {
            let (a, b) = ([dot(r[i], u), dot(r[i], w)], [dot(r[j], u), dot(r[j], w)]);
            if (a[1] > p[1]) != (b[1] > p[1]) {
                let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
                if p[0] < x {
                    inside = !inside;
                }
            }
            j = i;
        }
    }
    inside
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A 10 x 8 m house with walls to 6 m and a gable roof rising along y to a 9 m ridge at y = 4.
    pub(crate) fn gable() -> Mesh {
        let (x0, x1, y0, y1, yr) = (0.0, 10.0, 0.0, 8.0, 4.0);
        let (zw, zr) = (6.0, 9.0);
        let poly = |r: Vec<V3>| RawPolygon {
            rings: vec![r],
            shell: 0,
        };
        let polys = vec![
            poly(vec![
                [x0, y0, 0.0],
                [x1, y0, 0.0],
                [x1, y1, 0.0],
                [x0, y1, 0.0],
            ]),
            poly(vec![
                [x0, y0, 0.0],
                [x1, y0, 0.0],
                [x1, y0, zw],
                [x0, y0, zw],
            ]),
            poly(vec![
                [x0, y1, 0.0],
                [x1, y1, 0.0],
                [x1, y1, zw],
                [x0, y1, zw],
            ]),
            poly(vec![
                [x0, y0, 0.0],
                [x0, y1, 0.0],
                [x0, y1, zw],
                [x0, yr, zr],
                [x0, y0, zw],
            ]),
            poly(vec![
                [x1, y0, 0.0],
                [x1, y1, 0.0],
                [x1, y1, zw],
                [x1, yr, zr],
                [x1, y0, zw],
            ]),
            poly(vec![[x0, y0, zw], [x1, y0, zw], [x1, yr, zr], [x0, yr, zr]]),
            poly(vec![[x0, y1, zw], [x1, y1, zw], [x1, yr, zr], [x0, yr, zr]]),
        ];
        let (m, rep) = Mesh::new(polys);
        assert_eq!(rep, MeshRepairs::default());
        m.unwrap()
    }

    #[test]
    fn gable_house_contains_under_the_roof_only_and_normals_point_out() {
        let m = gable();
        assert!(m.contains([5.0, 4.0, 8.5]));
        assert!(!m.contains([5.0, 1.0, 8.5]));
        assert!(m.contains([5.0, 1.0, 6.4]));
        assert!(!m.contains([5.0, 4.0, -0.5]));
        for f in &m.faces {
            let c = scale(
                f.outer.iter().fold([0.0; 3], |a, p| add(a, *p)),
                1.0 / f.outer.len() as f64,
            );
            assert!(!m.contains(add(c, scale(f.normal, 0.05))), "{f:?}");
        }
        let roofs = m
            .faces
            .iter()
            .filter(|f| f.class == SurfaceClass::Roof)
            .count();
        assert_eq!(roofs, 2);
        assert!(m.segment_hits([-5.0, 4.0, 8.0], [15.0, 4.0, 8.0]));
        assert!(!m.segment_hits([-5.0, 0.5, 8.0], [15.0, 0.5, 8.0]));
    }

    #[test]
    fn column_shadow_matches_segment_tests() {
        let m = gable();
        let t = [60.0, 30.0, 40.0];
        let mut hits = 0;
        for &(x, y) in &[(-20.0, -10.0), (-8.0, 2.0), (-30.0, -20.0), (-4.0, -3.0)] {
            let mut iv = Vec::new();
            m.column_shadow([x, y], t, &mut iv);
            for k in 0..200 {
                let z = -2.0 + 0.1 * k as f64;
                let hit = m.segment_hits([x, y, z], t);
                hits += usize::from(hit);
                let shadow = iv.iter().any(|i| z >= i[0] - 1e-6 && z <= i[1] + 1e-6);
                let near = iv
                    .iter()
                    .any(|i| (z - i[0]).abs() < 1e-3 || (z - i[1]).abs() < 1e-3);
                assert!(hit == shadow || near, "({x},{y},{z}) hit {hit} {iv:?}");
            }
        }
        assert!(hits > 100, "{hits}");
    }

    #[test]
    fn holes_are_kept_and_bad_faces_counted() {
        let sq = |z: f64, s: f64, o: f64| {
            vec![[o, o, z], [o + s, o, z], [o + s, o + s, z], [o, o + s, z]]
        };
        let polys = vec![
            RawPolygon {
                rings: vec![sq(5.0, 10.0, 0.0), sq(5.0, 2.0, 4.0)],
                shell: 0,
            },
            RawPolygon {
                rings: vec![sq(5.0, 10.0, 0.0), sq(5.0, 2.0, 4.0)],
                shell: 0,
            },
            RawPolygon {
                rings: vec![vec![[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]],
                shell: 0,
            },
            RawPolygon {
                rings: vec![vec![
                    [0.0, 0.0, 0.0],
                    [10.0, 0.0, 0.0],
                    [10.0, 10.0, 3.0],
                    [0.0, 10.0, 0.0],
                ]],
                shell: 0,
            },
        ];
        let (m, rep) = Mesh::new(polys);
        let m = m.unwrap();
        assert_eq!(rep.duplicate, 1);
        assert_eq!(rep.degenerate, 1);
        assert_eq!(rep.non_planar_split, 1);
        assert!(face_polygon_contains(&m.faces[0], [1.0, 1.0, 5.0]));
        assert!(!face_polygon_contains(&m.faces[0], [5.0, 5.0, 5.0]));
    }
}
