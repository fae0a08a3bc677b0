//! Planar footprints (outer ring plus holes, even-odd rule) and the 2-D queries the planner needs on them:
//! point inclusion, the parameter intervals where a segment lies inside, validation of user polygons.

/// A 2-D point or vector in the local frame, metres.
pub type P2 = [f64; 2];

/// Distinct-point tolerance for footprint vertices, metres: far below any map's survey accuracy (cm), far
/// above f64 rounding at city coordinates.
pub const VERTEX_EPS_M: f64 = 1e-6;

/// A footprint: closed rings (no repeated closing vertex), even-odd filled. Ring 0 is the outer boundary.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    pub rings: Vec<Vec<P2>>,
    /// Axis-aligned bounding box `[xmin, ymin, xmax, ymax]`.
    pub bbox: [f64; 4],
}

/// Why a polygon was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolygonFault {
    /// Fewer than 3 distinct vertices in the outer ring.
    TooFewPoints,
    /// Two non-adjacent edges cross.
    SelfIntersecting,
    /// A coordinate is NaN or infinite.
    NonFinite,
}

fn cross(o: P2, a: P2, b: P2) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Strict (proper) crossing of segments ab and cd.
fn segments_cross(a: P2, b: P2, c: P2, d: P2) -> bool {
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    (d1 > 0.0) != (d2 > 0.0)
        && (d3 > 0.0) != (d4 > 0.0)
        && d1 != 0.0
        && d2 != 0.0
        && d3 != 0.0
        && d4 != 0.0
}

/// Removes consecutive duplicates and a closing vertex equal to the first.
pub fn clean_ring(ring: &[P2]) -> Vec<P2> {
    let mut out: Vec<P2> = Vec::with_capacity(ring.len());
    for &p in ring {
        if let Some(&q) = out.last() {
            if (p[0] - q[0]).abs() <= VERTEX_EPS_M && (p[1] - q[1]).abs() <= VERTEX_EPS_M {
                continue;
            }
        }
        out.push(p);
    }
    while out.len() > 1 {
        let (f, l) = (out[0], out[out.len() - 1]);
        if (f[0] - l[0]).abs() <= VERTEX_EPS_M && (f[1] - l[1]).abs() <= VERTEX_EPS_M {
            out.pop();
        } else {
            break;
        }
    }
    out
}

fn ring_area(r: &[P2]) -> f64 {
    let n = r.len();
    (0..n)
        .map(|i| {
            let (a, b) = (r[i], r[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}

fn ring_self_intersects(r: &[P2]) -> bool {
    let n = r.len();
    for i in 0..n {
        let (a, b) = (r[i], r[(i + 1) % n]);
        for j in (i + 2)..n {
            if i == 0 && j == n - 1 {
                continue; // adjacent through the closing edge
            }
            if segments_cross(a, b, r[j], r[(j + 1) % n]) {
                return true;
            }
        }
    }
    false
}

impl Footprint {
    /// Builds a footprint from raw rings (GeoJSON order: outer first), cleaning duplicates and validating.
    /// Holes with fewer than 3 distinct points are dropped (they enclose no area).
    pub fn new(raw: Vec<Vec<P2>>) -> Result<Footprint, PolygonFault> {
        let mut rings = Vec::with_capacity(raw.len());
        for (i, r) in raw.into_iter().enumerate() {
            if r.iter().any(|p| !p[0].is_finite() || !p[1].is_finite()) {
                return Err(PolygonFault::NonFinite);
            }
            let c = clean_ring(&r);
            let mut distinct = c.clone();
            distinct.sort_by(|p, q| p[0].total_cmp(&q[0]).then(p[1].total_cmp(&q[1])));
            distinct.dedup();
            if distinct.len() >= 3 && ring_self_intersects(&c) {
                return Err(PolygonFault::SelfIntersecting);
            }
            if distinct.len() < 3 || ring_area(&c).abs() <= VERTEX_EPS_M {
                if i == 0 {
                    return Err(PolygonFault::TooFewPoints);
                }
                continue;
            }
            rings.push(c);
        }
        if rings.is_empty() {
            return Err(PolygonFault::TooFewPoints);
        }
        let mut bbox = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in rings.iter().flatten() {
            bbox[0] = bbox[0].min(p[0]);
            bbox[1] = bbox[1].min(p[1]);
            bbox[2] = bbox[2].max(p[0]);
            bbox[3] = bbox[3].max(p[1]);
        }
        Ok(Footprint { rings, bbox })
    }

    /// Even-odd point inclusion (boundary points may go either way).
    pub fn contains(&self, p: P2) -> bool {
        if p[0] < self.bbox[0] || p[0] > self.bbox[2] || p[1] < self.bbox[1] || p[1] > self.bbox[3]
        {
            return false;
        }
        let mut inside = false;
        for r in &self.rings {
            let n = r.len();
            let mut j = n - 1;
            for i in 0..n {
                let (a, b) = (r[i], r[j]);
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

    /// The parameter intervals `[s0, s1]` of `a + s (b - a)`, `s` in [0, 1], that lie inside the footprint,
    /// appended to `out` (cleared first). Exact up to rounding: crossings of every edge, sorted, and the
    /// inside/outside state from the start point.
    pub fn segment_inside(&self, a: P2, b: P2, out: &mut Vec<[f64; 2]>, scratch: &mut Vec<f64>) {
        out.clear();
        let (bx0, by0) = (a[0].min(b[0]), a[1].min(b[1]));
        let (bx1, by1) = (a[0].max(b[0]), a[1].max(b[1]));
        if bx1 < self.bbox[0] || bx0 > self.bbox[2] || by1 < self.bbox[1] || by0 > self.bbox[3] {
            return;
        }
        scratch.clear();
        let d = [b[0] - a[0], b[1] - a[1]];
        for r in &self.rings {
            let n = r.len();
            for i in 0..n {
                let (c, e) = (r[i], r[(i + 1) % n]);
                // Edges whose box misses the segment's box cannot cross it (cheap for short steps).
                if c[0].max(e[0]) < bx0
                    || c[0].min(e[0]) > bx1
                    || c[1].max(e[1]) < by0
                    || c[1].min(e[1]) > by1
                {
                    continue;
                }
                let f = [e[0] - c[0], e[1] - c[1]];
                let den = d[0] * f[1] - d[1] * f[0];
                if den == 0.0 {
                    continue; // parallel: touching along an edge does not enter the interior
                }
                let w = [c[0] - a[0], c[1] - a[1]];
                let s = (w[0] * f[1] - w[1] * f[0]) / den;
                let t = (w[0] * d[1] - w[1] * d[0]) / den;
                // Half-open in t so that a crossing through a shared vertex counts once.
                if (0.0..1.0).contains(&t) && (0.0..=1.0).contains(&s) {
                    scratch.push(s);
                }
            }
        }
        let mut inside = self.contains(a);
        if scratch.is_empty() {
            if inside {
                out.push([0.0, 1.0]);
            }
            return;
        }
        scratch.sort_by(f64::total_cmp);
        let mut start = 0.0;
        for &s in scratch.iter() {
            if inside {
                if s > start {
                    out.push([start, s]);
                }
            } else {
                start = s;
            }
            inside = !inside;
        }
        if inside && start < 1.0 {
            out.push([start, 1.0]);
        }
    }

    /// Signed area of the outer ring (positive when counter-clockwise).
    pub fn outer_area(&self) -> f64 {
        ring_area(&self.rings[0])
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn square() -> Footprint {
        Footprint::new(vec![vec![
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [0.0, 0.0],
        ]])
        .unwrap()
    }

    #[test]
    fn segment_through_square_is_inside_on_the_middle_fifth() {
        let f = square();
        let (mut out, mut sc) = (Vec::new(), Vec::new());
        f.segment_inside([-10.0, 5.0], [40.0, 5.0], &mut out, &mut sc);
        assert_eq!(out.len(), 1);
        assert!((out[0][0] - 0.2).abs() < 1e-12 && (out[0][1] - 0.4).abs() < 1e-12);
        f.segment_inside([-10.0, 15.0], [40.0, 15.0], &mut out, &mut sc);
        assert!(out.is_empty());
    }

    #[test]
    fn hole_is_outside() {
        let f = Footprint::new(vec![
            vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]],
            vec![[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]],
        ])
        .unwrap();
        assert!(f.contains([1.0, 1.0]));
        assert!(!f.contains([5.0, 5.0]));
    }

    #[test]
    fn bow_tie_and_two_point_polygons_are_rejected() {
        let bow = Footprint::new(vec![vec![
            [0.0, 0.0],
            [10.0, 10.0],
            [10.0, 0.0],
            [0.0, 10.0],
        ]]);
        assert_eq!(bow.unwrap_err(), PolygonFault::SelfIntersecting);
        let two = Footprint::new(vec![vec![[0.0, 0.0], [1.0, 1.0], [0.0, 0.0], [1.0, 1.0]]]);
        assert!(two.is_err());
    }
}
