//! 3-D convex hull (incremental, O(n^2), enough for a face's corners and their boundary corners) in
//! half-space form, for the point-in-multipath-volume test. Flat or degenerate inputs give `None`, never a panic.

use crate::building::{cross, dot, norm, sub, V3};

/// Relative flatness tolerance: a point closer to a plane than this fraction of the input's extent counts as
/// on it. 1e-9 is far above f64 rounding on city-sized coordinates and far below any grid spacing.
const REL_EPS: f64 = 1e-9;

/// A convex polyhedron as `normal . x <= offset` half-spaces, with its vertices' bounding box.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvexHull {
    pub planes: Vec<(V3, f64)>,
    pub bbox_min: V3,
    pub bbox_max: V3,
    /// The points it was built from (its vertices and maybe interior points): the table bins a hull by
    /// the outline of their ground projection instead of its bounding box.
    pub points: Vec<V3>,
}

impl ConvexHull {
    /// The hull of `pts`, or `None` if they span no volume (fewer than 4 non-coplanar points, or non-finite).
    pub fn new(pts: &[V3]) -> Option<ConvexHull> {
        if pts.len() < 4 || pts.iter().flatten().any(|c| !c.is_finite()) {
            return None;
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in pts {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let eps = REL_EPS * norm(sub(hi, lo)).max(1.0);
        // Initial tetrahedron from extreme points.
        let i0 = 0;
        let i1 = far_from(pts, |p| norm(sub(p, pts[i0])))?;
        let axis = sub(pts[i1], pts[i0]);
        if norm(axis) <= eps {
            return None;
        }
        let i2 = far_from(pts, |p| norm(cross(axis, sub(p, pts[i0]))) / norm(axis))?;
        let n012 = cross(sub(pts[i1], pts[i0]), sub(pts[i2], pts[i0]));
        if norm(n012) <= eps * norm(axis) {
            return None;
        }
        let i3 = far_from(pts, |p| (dot(n012, sub(p, pts[i0])) / norm(n012)).abs())?;
        if (dot(n012, sub(pts[i3], pts[i0])) / norm(n012)).abs() <= eps {
            return None;
        }
        let inner = [0, 1, 2].map(|k| (pts[i0][k] + pts[i1][k] + pts[i2][k] + pts[i3][k]) / 4.0);
        let mut faces: Vec<[usize; 3]> = Vec::new();
        let orient = |f: [usize; 3]| -> [usize; 3] {
            let n = cross(sub(pts[f[1]], pts[f[0]]), sub(pts[f[2]], pts[f[0]]));
            if dot(n, sub(inner, pts[f[0]])) > 0.0 {
                [f[0], f[2], f[1]]
            } else {
                f
            }
        };
        for f in [[i0, i1, i2], [i0, i1, i3], [i0, i2, i3], [i1, i2, i3]] {
            faces.push(orient(f));
        }
        let dist = |f: &[usize; 3], p: V3| -> f64 {
            let n = cross(sub(pts[f[1]], pts[f[0]]), sub(pts[f[2]], pts[f[0]]));
            let l = norm(n);
            if l == 0.0 {
                0.0
            } else {
                dot(n, sub(p, pts[f[0]])) / l
            }
        };
        for (pi, &p) in pts.iter().enumerate() {
            if [i0, i1, i2, i3].contains(&pi) {
                continue;
            }
            let visible: Vec<bool> = faces.iter().map(|f| dist(f, p) > eps).collect();
            if !visible.iter().any(|&v| v) {
                continue;
            }
            let mut edges: Vec<(usize, usize)> = Vec::new();
            for (f, _) in faces.iter().zip(&visible).filter(|(_, v)| **v) {
                for e in 0..3 {
                    edges.push((f[e], f[(e + 1) % 3]));
                }
            }
            let horizon: Vec<(usize, usize)> = edges
                .iter()
                .copied()
                .filter(|&(a, b)| !edges.contains(&(b, a)))
                .collect();
            let mut kept: Vec<[usize; 3]> = faces
                .iter()
                .zip(&visible)
                .filter(|(_, v)| !**v)
                .map(|(f, _)| *f)
                .collect();
            for (a, b) in horizon {
                kept.push(orient([a, b, pi]));
            }
            faces = kept;
        }
        let mut planes = Vec::with_capacity(faces.len());
        for f in &faces {
            let n = cross(sub(pts[f[1]], pts[f[0]]), sub(pts[f[2]], pts[f[0]]));
            let l = norm(n);
            if l <= eps * eps {
                continue; // sliver facet: its neighbours bound the same region
            }
            let n = [n[0] / l, n[1] / l, n[2] / l];
            planes.push((n, dot(n, pts[f[0]])));
        }
        // Steepest planes first: the column tests end at the first plane that pushes the column's z range
        // empty, and a steep plane a column lies outside of does so alone (its bound is far off the
        // column's range). The tests' results do not depend on the order (a max and a min over the planes).
        planes.sort_by(|a, b| a.0[2].abs().total_cmp(&b.0[2].abs()));
        Some(ConvexHull {
            planes,
            bbox_min: lo,
            bbox_max: hi,
            points: pts.to_vec(),
        })
    }

    /// True if `p` is inside or on the hull (within `tol` metres).
    pub fn contains(&self, p: V3, tol: f64) -> bool {
        self.planes.iter().all(|(n, o)| dot(*n, p) <= o + tol)
    }

    /// The `[z_lo, z_hi]` of the hull's intersection with the vertical line at (x, y), if any.
    pub fn z_interval(&self, x: f64, y: f64, tol: f64) -> Option<(f64, f64)> {
        self.z_interval_within(x, y, tol, f64::NEG_INFINITY, f64::INFINITY)
    }

    /// [`ConvexHull::z_interval`] clipped to `[z_min, z_max]`, returning early once it is empty (most hulls
    /// tested against a column miss it).
    pub fn z_interval_within(
        &self,
        x: f64,
        y: f64,
        tol: f64,
        z_min: f64,
        z_max: f64,
    ) -> Option<(f64, f64)> {
        let (mut lo, mut hi) = (z_min, z_max);
        for (n, o) in &self.planes {
            let rhs = o + tol - n[0] * x - n[1] * y;
            if n[2].abs() < 1e-12 {
                if rhs < 0.0 {
                    return None;
                }
            } else if n[2] > 0.0 {
                hi = hi.min(rhs / n[2]);
            } else {
                lo = lo.max(rhs / n[2]);
            }
            if lo > hi {
                return None;
            }
        }
        (lo <= hi && lo.is_finite() && hi.is_finite()).then_some((lo, hi))
    }
}

fn far_from(pts: &[V3], f: impl Fn(V3) -> f64) -> Option<usize> {
    pts.iter()
        .enumerate()
        .map(|(i, p)| (i, f(*p)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|x| x.0)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn cube_hull_contains_inside_not_outside() {
        let mut pts = Vec::new();
        for x in [0.0, 2.0] {
            for y in [0.0, 2.0] {
                for z in [0.0, 2.0] {
                    pts.push([x, y, z]);
                }
            }
        }
        pts.push([1.0, 1.0, 1.0]);
        let h = ConvexHull::new(&pts).unwrap();
        assert!(h.contains([1.0, 1.5, 0.5], 1e-9));
        assert!(!h.contains([2.1, 1.0, 1.0], 1e-9));
        let (lo, hi) = h.z_interval(0.5, 0.5, 1e-9).unwrap();
        assert!((lo - 0.0).abs() < 1e-6 && (hi - 2.0).abs() < 1e-6);
        assert!(h.z_interval(3.0, 0.5, 1e-9).is_none());
    }

    #[test]
    fn flat_and_tiny_inputs_give_none() {
        let flat = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.5, 0.5, 0.0],
        ];
        assert!(ConvexHull::new(&flat).is_none());
        assert!(ConvexHull::new(&flat[..3]).is_none());
        assert!(ConvexHull::new(&[[0.0; 3]; 6]).is_none());
        assert!(ConvexHull::new(&[
            [f64::NAN, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0]
        ])
        .is_none());
    }
}
