//! Multipath volumes (paper III.B): the tower's image in a face, the boundary corners where tau = tau_max on
//! the rays from the image through the face corners, and the convex hull of both; plus the exact first-order
//! per-point test (reflection point on the face, tau in range) used by the refinements and as ground truth.
//!
//! Clipping: where `4 a cos(phi) - 2 tau_max <= 0` the ray from the image never reaches tau = tau_max (tau
//! tends to `2 a cos(phi)` from below), so the boundary corner is put where the ray leaves the grid bounds.

use crate::building::{add, dot, norm, scale, sub, Building, Face, V3};
use crate::hull::ConvexHull;
use crate::index::{BuildingIndex, Scratch};

/// Offset off a face used when testing the visibility of a point on it, metres: clears the face's own
/// building without reaching a neighbour.
pub const FACE_PROBE_M: f64 = 0.01;

/// A face's multipath volume for one tower.
#[derive(Debug, Clone)]
pub struct Volume {
    pub tower: usize,
    /// Index into the list of faces.
    pub face: usize,
    pub image: V3,
    pub hull: ConvexHull,
    /// How many boundary corners were clipped at the bounds.
    pub clipped: usize,
}

/// Why no volume was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoVolume {
    /// The tower is behind or in the face's plane.
    BackFacing,
    /// The face's centre is not in line of sight from the tower.
    Hidden,
    /// The hull is flat (tau_max near 0, grazing geometry).
    Degenerate,
}

/// Mirror image of `t` in the face plane and the distance `a` from `t` to the plane (> 0 if front-facing).
pub fn image(face: &Face, t: V3) -> (V3, f64) {
    let a = dot(face.normal, sub(t, face.origin));
    (sub(t, scale(face.normal, 2.0 * a)), a)
}

/// The paper's multipath volume of `face` for tower `t`; `bounds` = grid box used for clipping.
#[allow(clippy::too_many_arguments)]
pub fn volume(
    faces: &[Face],
    fi: usize,
    ti: usize,
    t: V3,
    tau_max: f64,
    bounds: (V3, V3),
    buildings: &[Building],
    index: &BuildingIndex,
    s: &mut Scratch,
) -> Result<Volume, NoVolume> {
    let face = &faces[fi];
    let (img, a) = image(face, t);
    if a <= 0.0 {
        return Err(NoVolume::BackFacing);
    }
    if !face_seen(face, t, buildings, index, s) {
        return Err(NoVolume::Hidden);
    }
    let mut pts = face.corners.clone();
    let mut clipped = 0;
    // A distance along any ray from the image beyond every grid point. Rays are cut there, not where
    // they leave the grid box: a ray through a corner on the box's boundary (a wall's foot at z = 0, a
    // face reaching above the altitude band) leaves it at once, and cutting it at the exit point
    // collapsed that boundary corner onto the face, shrinking the volume to a wedge or a flat hull.
    let mid = scale(add(bounds.0, bounds.1), 0.5);
    let reach = norm(sub(bounds.1, bounds.0)) + norm(sub(img, mid));
    for rb in &face.corners {
        let w = sub(*rb, img);
        let l = norm(w);
        if l == 0.0 {
            continue;
        }
        let u = scale(w, 1.0 / l);
        let cos_phi = dot(u, sub(t, img)) / (2.0 * a);
        let den = 4.0 * a * cos_phi - 2.0 * tau_max;
        let d = if den <= 0.0 {
            clipped += 1;
            reach.max(l)
        } else {
            // A finite corner beyond every grid point changes no label: cut it there too, which keeps
            // nearly parallel rays (den -> 0+) from making huge, ill-conditioned hulls.
            ((4.0 * a * a - tau_max * tau_max) / den).min(reach.max(l))
        };
        pts.push(add(img, scale(u, d)));
    }
    let hull = ConvexHull::new(&pts).ok_or(NoVolume::Degenerate)?;
    Ok(Volume {
        tower: ti,
        face: fi,
        image: img,
        hull,
        clipped,
    })
}

/// Fractions of the way from a face's centroid towards each corner and each edge's midpoint at which
/// `face_seen` probes it: halfway, and near the rim (5% in, so the probe stays on the face).
const FACE_SAMPLE_FRACTIONS: [f64; 2] = [0.5, 0.95];

/// Whether any part of `face` is in line of sight from `t`: its centroid, or a point towards a corner or an
/// edge's midpoint. A wall whose lower half lies in another building's shadow still reflects from its upper
/// half; judged by its centroid alone it was called hidden and got no volume (found by the replay: the
/// campus library wall, half behind the hall, reflecting into the hall's shadow with 6-16 m of bias).
fn face_seen(
    face: &Face,
    t: V3,
    buildings: &[Building],
    index: &BuildingIndex,
    s: &mut Scratch,
) -> bool {
    let n = face.corners.len();
    let c = face
        .corners
        .iter()
        .fold([0.0; 3], |acc, p| add(acc, scale(*p, 1.0 / n as f64)));
    let clear = |q: V3, s: &mut Scratch| {
        !index.segment_blocked(buildings, t, add(q, scale(face.normal, FACE_PROBE_M)), s)
    };
    if clear(c, s) {
        return true;
    }
    let rims = (0..n).flat_map(|i| {
        let (a, b) = (face.corners[i], face.corners[(i + 1) % n]);
        [a, scale(add(a, b), 0.5)]
    });
    for r in rims {
        for f in FACE_SAMPLE_FRACTIONS {
            if clear(add(c, scale(sub(r, c), f)), s) {
                return true;
            }
        }
    }
    false
}

/// The exact first-order test at `p`: the reflection of tower `t` off `face` reaches `p` through a point on
/// the face, with relative delay in `[tau_min, tau_max]`. With `check_blocked`, both legs must be clear.
#[allow(clippy::too_many_arguments)]
pub fn exact_reflection(
    face: &Face,
    building: &Building,
    t: V3,
    p: V3,
    tau_min: f64,
    tau_max: f64,
    check_blocked: Option<(&[Building], &BuildingIndex, &mut Scratch)>,
) -> bool {
    let (img, a) = image(face, t);
    let hp = dot(face.normal, sub(p, face.origin));
    if a <= 0.0 || hp <= 0.0 {
        return false;
    }
    let tau = norm(sub(img, p)) - norm(sub(t, p));
    if tau > tau_max || tau < tau_min {
        return false;
    }
    // Reflection point: where p -> img crosses the plane.
    let q = add(p, scale(sub(img, p), hp / (hp + a)));
    if !building.face_contains(face, q) {
        return false;
    }
    if let Some((bs, idx, s)) = check_blocked {
        let q_off = add(q, scale(face.normal, FACE_PROBE_M));
        if idx.segment_blocked(bs, t, q_off, s) || idx.segment_blocked(bs, q_off, p, s) {
            return false;
        }
    }
    true
}
