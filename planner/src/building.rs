//! Buildings as extruded footprints (prisms) with a material, and the planar faces that can reflect:
//! one wall per footprint edge and the roof. The planner's geometry works on these prisms only.

use crate::polygon::{Footprint, P2};
use serde::{Deserialize, Serialize};

/// A 3-D point or vector in the local ENU frame, metres.
pub type V3 = [f64; 3];

/// Building material, for the replay's Fresnel reflections.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Material {
    #[default]
    Brick,
    Concrete,
    Glass,
    Wood,
    Metal,
}

impl Material {
    /// Relative permittivity at 1-10 GHz: ITU-R P.2040-3 Table 3 (real part `a`; frequency exponent `b` = 0
    /// for these). Metal is a near-perfect conductor: a large value stands in for it.
    pub fn relative_permittivity(self) -> f64 {
        match self {
            Material::Brick => 3.91,
            Material::Concrete => 5.24,
            Material::Glass => 6.31,
            Material::Wood => 1.99,
            Material::Metal => 1.0e6,
        }
    }

    /// Parses OSM `building:material` / `material` values; unknown values give None (caller defaults).
    pub fn parse(s: &str) -> Option<Material> {
        match s.trim().to_ascii_lowercase().as_str() {
            "brick" | "bricks" | "masonry" | "stone" => Some(Material::Brick),
            "concrete" | "reinforced_concrete" | "cement_block" => Some(Material::Concrete),
            "glass" => Some(Material::Glass),
            "wood" | "timber_framing" => Some(Material::Wood),
            "metal" | "steel" | "aluminium" => Some(Material::Metal),
            _ => None,
        }
    }
}

/// One building: a footprint extruded from `z_min` to `z_max`.
#[derive(Debug, Clone, PartialEq)]
pub struct Building {
    /// The map's identifier of the feature (OSM id, CityJSON key, box index).
    pub id: String,
    pub footprint: Footprint,
    pub z_min: f64,
    pub z_max: f64,
    pub material: Material,
}

/// Which part of a building a face is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaceKind {
    /// Wall on edge `edge` of ring `ring`.
    Wall {
        ring: usize,
        edge: usize,
    },
    Roof,
}

/// A planar reflecting face with its outward unit normal.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    pub building: usize,
    pub kind: FaceKind,
    pub corners: Vec<V3>,
    pub normal: V3,
    /// A point of the face's plane (the first corner).
    pub origin: V3,
}

/// Offset used to probe which side of an edge is the building's interior, metres: small against any wall
/// length that survives footprint cleaning, large against rounding.
const SIDE_PROBE_M: f64 = 1e-4;

impl Building {
    /// True if `p` is inside the solid (boundary may go either way).
    pub fn contains(&self, p: V3) -> bool {
        p[2] >= self.z_min && p[2] <= self.z_max && self.footprint.contains([p[0], p[1]])
    }

    /// The walls (outward normals) and the roof of this building; index `b` is stored in each face.
    pub fn faces(&self, b: usize) -> Vec<Face> {
        let mut out = Vec::new();
        for (ri, ring) in self.footprint.rings.iter().enumerate() {
            let n = ring.len();
            for e in 0..n {
                let (p, q) = (ring[e], ring[(e + 1) % n]);
                let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
                let len = (dx * dx + dy * dy).sqrt();
                if len <= 0.0 {
                    continue;
                }
                let mut nrm = [dy / len, -dx / len];
                let mid: P2 = [0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])];
                if self.footprint.contains([
                    mid[0] + SIDE_PROBE_M * nrm[0],
                    mid[1] + SIDE_PROBE_M * nrm[1],
                ]) {
                    nrm = [-nrm[0], -nrm[1]];
                }
                let corners = vec![
                    [p[0], p[1], self.z_min],
                    [q[0], q[1], self.z_min],
                    [q[0], q[1], self.z_max],
                    [p[0], p[1], self.z_max],
                ];
                out.push(Face {
                    building: b,
                    kind: FaceKind::Wall { ring: ri, edge: e },
                    origin: corners[0],
                    corners,
                    normal: [nrm[0], nrm[1], 0.0],
                });
            }
        }
        let corners: Vec<V3> = self.footprint.rings[0]
            .iter()
            .map(|p| [p[0], p[1], self.z_max])
            .collect();
        out.push(Face {
            building: b,
            kind: FaceKind::Roof,
            origin: corners[0],
            corners,
            normal: [0.0, 0.0, 1.0],
        });
        out
    }

    /// True if point `q` (on the face's plane) lies within the face.
    pub fn face_contains(&self, face: &Face, q: V3) -> bool {
        match face.kind {
            FaceKind::Roof => self.footprint.contains([q[0], q[1]]),
            FaceKind::Wall { .. } => {
                if q[2] < self.z_min || q[2] > self.z_max {
                    return false;
                }
                let (a, b) = (face.corners[0], face.corners[1]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let t = ((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / (dx * dx + dy * dy);
                (0.0..=1.0).contains(&t)
            }
        }
    }
}

pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
