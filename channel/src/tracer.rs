//! The tracer: from a transmitter to a receiver over a [`Scene`], the line of sight (clear, or through
//! buildings with a penetration loss), specular reflections off faces and the ground to order N by the
//! image method with every leg checked for blocking, and first-order UTD diffraction on convex edges;
//! field vectors carried through every interaction (or the scalar coefficients of one polarisation).

use crate::cull::{box_meets_all, cone_sides, edge_may_reach, grown, hull_2d, Cell, HalfSpace};
use crate::error::{Error, Result};
use crate::material::{fresnel_coefficient_complex, fresnel_te_tm, Polarisation};
use crate::scene::{Edge, Scene};
use crate::utd::{coefficients, sionna_terms, WedgeGeometry};
use crate::vec3::{
    add, cadd, cdot, cross, cscale, dot, mirror, norm, scale, sub, theta_phi_hat, unit, C3, V3,
};
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex, OnceLock};

/// Speed of light, m/s (SPEC section 2): the workspace's one constant.
pub use numerics::SPEED_OF_LIGHT_M_S;

/// Highest reflection order accepted: the image tree grows as faces^order, and order 3 already costs
/// minutes per transmitter on a city tile.
pub const MAX_ORDER: usize = 3;

/// The id that stands for the ground plane in [`RayPath::ids`].
pub const GROUND_ID: u32 = u32::MAX;

/// Height above the ground at which "is a building standing here" is asked, metres.
const GROUND_PROBE_M: f64 = 1e-3;

/// A source or observer closer than this to a wedge's face plane (in angle, radians) is taken as on the face:
/// no diffraction (the coefficients are singular at grazing on the face itself).
const WEDGE_ANGLE_MARGIN_RAD: f64 = 1e-9;

/// Transmitters whose image trees are kept (towers of one scenario; a moving source is not cached).
const TREE_CACHE: usize = 16;

/// How far the receiver cells reach beyond the scene (and the transmitter), metres: receivers further out
/// try every candidate. Covers flights up to this far above the highest roof.
const DOMAIN_MARGIN_M: f64 = 200.0;

/// Slack on the transmitter's angle around an edge when edges it cannot illuminate are dropped, radians
/// (the exact test uses [`WEDGE_ANGLE_MARGIN_RAD`] on an angle computed to ~1e-15).
const EDGE_ANGLE_SLACK_RAD: f64 = 1e-6;

/// Faces whose box comes this close to the transmitter or to an edge are not counted as hiding the edge
/// (near them the blocking test's leg margin, not only the geometry, decides), metres.
const TOUCH_M: f64 = 1e-3;

/// The parts of an edge the transmitter sees are grown by this at both ends, metres: far above the
/// rounding of the cut points (~1e-12 m), far below the parts themselves.
const LIT_SLACK_M: f64 = 1e-6;

/// An edge cut in more pieces than this is taken as lit all along (bounds the one-off cost per tower).
const MAX_LIT_CUTS: usize = 4096;

/// The transmitter's polarisation in field mode (the receiver is vertical).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TxPolarisation {
    /// Field along theta-hat (an isotropic vertical antenna, Sionna RT's "V").
    #[default]
    Vertical,
    /// Field along phi-hat.
    Horizontal,
    /// (theta-hat + phi-hat) / sqrt 2.
    Slant45,
}

/// How coefficients act on the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Polarimetry {
    /// One scalar coefficient per interaction of the given polarisation (TE / soft, TM / hard, or their
    /// RMS); free-space amplitude otherwise. What the replay has always flown.
    Scalar(Polarisation),
    /// Field vectors through every reflection and diffraction: transmitter `tx`, vertical receiver, both
    /// isotropic.
    Field(TxPolarisation),
}

/// Which heuristic extends the perfectly conducting wedge's UTD coefficient to a lossy one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiffractionCoefficients {
    /// Luebbers (IEEE Trans. AP-32(1), 1984): the faces' Fresnel coefficients (soft: TE, hard: TM) weight the
    /// reflection-boundary terms D3 and D4; D1 and D2 are those of the perfect conductor. The usual choice
    /// in urban ray tracers, and what the replay flies.
    #[default]
    Luebbers,
    /// Sionna RT's variant: the faces' full reflection matrices, in the edge-fixed bases of their
    /// reflection shadow boundaries, weight `D1 - D4` (0-face) and `D2 - D3` (n-face), every polarisation;
    /// the 0-face is one the transmitter lights, and an n-face it does not light counts as -I. Field
    /// polarimetry only. For comparing with Sionna RT path by path (`bench/compare_sionna.py`).
    SionnaRt,
}

/// How the tracer models the channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayOptions {
    /// Carrier frequency, Hz.
    pub carrier_hz: f64,
    pub polarimetry: Polarimetry,
    /// LOS through buildings: None = fully blocked; Some(db) = attenuated by db per building crossed (ITU-R
    /// P.2109 ~ 10-20 dB).
    pub penetration_loss_db: Option<f64>,
    /// Keep reflections with a blocked leg (attenuated like the LOS, `penetration_loss_db` per building
    /// crossed; dropped anyway when that is None) or drop them.
    pub blocked_reflections: bool,
    /// Highest reflection order (ground included): 0 = LOS only.
    pub max_order: u8,
    /// First-order UTD diffraction on the scene's convex edges.
    pub diffraction: bool,
    /// The lossy-wedge coefficient diffraction uses.
    pub diffraction_coefficients: DiffractionCoefficients,
}

impl RayOptions {
    /// First-order reflections at `carrier_hz`, scalar [`Polarisation::Average`], no penetration, blocked
    /// reflections dropped, no diffraction.
    pub fn new(carrier_hz: f64) -> Self {
        RayOptions {
            carrier_hz,
            polarimetry: Polarimetry::Scalar(Polarisation::Average),
            penetration_loss_db: None,
            blocked_reflections: false,
            max_order: 1,
            diffraction: false,
            diffraction_coefficients: DiffractionCoefficients::Luebbers,
        }
    }

    /// Checks the values a user can get wrong (names the field).
    pub fn validate(&self) -> Result<()> {
        if !(self.carrier_hz.is_finite() && self.carrier_hz > 0.0) {
            return Err(Error::invalid(
                "carrier_hz",
                format!("{} is not a positive frequency", self.carrier_hz),
            ));
        }
        if let Some(db) = self.penetration_loss_db {
            if !(db.is_finite() && db >= 0.0) {
                return Err(Error::invalid(
                    "penetration_loss_db",
                    format!("{db} is not a loss in dB >= 0"),
                ));
            }
        }
        if self.diffraction_coefficients == DiffractionCoefficients::SionnaRt
            && !matches!(self.polarimetry, Polarimetry::Field(_))
        {
            return Err(Error::invalid(
                "diffraction_coefficients",
                "sionna_rt needs field polarimetry (reflection matrices, not scalar coefficients)",
            ));
        }
        if self.max_order as usize > MAX_ORDER {
            return Err(Error::invalid(
                "max_order",
                format!("{} is above the maximum {MAX_ORDER}", self.max_order),
            ));
        }
        Ok(())
    }

    /// The carrier wavelength, metres.
    pub fn wavelength_m(&self) -> f64 {
        SPEED_OF_LIGHT_M_S / self.carrier_hz
    }
}

/// What a path is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathKind {
    /// The clear line of sight.
    Los,
    /// The line of sight through `buildings` buildings, attenuated by the penetration loss.
    Penetrating { buildings: u32 },
    /// Specular reflections off the faces (and the ground, [`GROUND_ID`]) in [`RayPath::ids`].
    Specular,
    /// Diffraction on edge `ids[0]` (an index into [`Scene::edges`]).
    Diffraction,
}

/// One propagation path from the transmitter to the receiver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayPath {
    pub kind: PathKind,
    /// Number of interactions (reflections or the one diffraction).
    pub order: u8,
    /// Faces reflected on, in order (ground = [`GROUND_ID`]), or the edge diffracted on; `order` are used.
    pub ids: [u32; MAX_ORDER],
    /// The interaction points, in order; `order` are used.
    pub points: [V3; MAX_ORDER],
    /// Geometric length tx -> interactions -> rx, metres.
    pub length_m: f64,
    /// Complex amplitude WITHOUT the propagation phase exp(-j 2 pi L / lambda) (the consumer adds it, with
    /// the Doppler): free-space spreading, every coefficient, the receive projection, penetration loss.
    pub gain: Complex64,
}

impl RayPath {
    /// Propagation delay, seconds.
    pub fn delay_s(&self) -> f64 {
        self.length_m / SPEED_OF_LIGHT_M_S
    }

    /// The first interaction point (None for the LOS).
    pub fn first_point(&self) -> Option<V3> {
        (self.order > 0).then_some(self.points[0])
    }

    /// The interacting faces or edge.
    pub fn elements(&self) -> &[u32] {
        &self.ids[..self.order as usize]
    }

    /// Whether `other` is the same path (same kind and interacting elements) at another instant.
    pub fn same_path(&self, other: &RayPath) -> bool {
        let k = match (self.kind, other.kind) {
            (PathKind::Penetrating { .. }, PathKind::Penetrating { .. }) => true,
            (a, b) => a == b,
        };
        k && self.elements() == other.elements()
    }

    /// The path's kind as `cellnav trace` writes it: los, penetration, reflection (building faces only),
    /// ground (the ground only), reflection+ground (both), diffraction.
    pub fn label(&self) -> &'static str {
        match self.kind {
            PathKind::Los => "los",
            PathKind::Penetrating { .. } => "penetration",
            PathKind::Diffraction => "diffraction",
            PathKind::Specular => {
                let g = self.elements().iter().filter(|&&i| i == GROUND_ID).count();
                if g == 0 {
                    "reflection"
                } else if g == self.order as usize {
                    "ground"
                } else {
                    "reflection+ground"
                }
            }
        }
    }
}

/// One node of a transmitter's image tree: face `face` reflects the image of the parent.
#[derive(Debug, Clone, Copy)]
struct Node {
    face: u32,
    image: V3,
    parent: u32,
    depth: u8,
}

/// What is fixed by the transmitter: its images to `max_order`, the edges it can illuminate, and the
/// receiver cells that keep the candidates able to reach them (None: the scene has no extent).
#[derive(Debug)]
struct TxTree {
    tx: V3,
    nodes: Vec<Node>,
    /// Edges whose wedge exterior holds the transmitter, ascending.
    edges: Vec<u32>,
    /// Per scene edge, the parts [ta, tb] (metres along it) the transmitter may see.
    lit: Vec<Vec<(f64, f64)>>,
    cells: Option<Cell>,
}

/// A face's plane seen by the image method: the scene's faces and the ground alike.
#[derive(Debug, Clone, Copy)]
struct Plane {
    origin: V3,
    normal: V3,
}

/// The wave along a path: one scalar, or a complex field vector.
#[derive(Debug, Clone, Copy)]
enum Wave {
    Scalar(Complex64),
    Vector(C3),
}

/// Image-method and UTD ray tracer over a [`Scene`].
#[derive(Debug)]
pub struct RayTracer {
    scene: Arc<Scene>,
    opts: RayOptions,
    lambda: f64,
    k: f64,
    cache: Mutex<Vec<Arc<TxTree>>>,
    /// Per face, the convex hull of its rings lifted onto its plane (what the cell tests bound it by).
    hulls: OnceLock<Vec<Vec<V3>>>,
}

impl Clone for RayTracer {
    fn clone(&self) -> Self {
        RayTracer::new(self.scene.clone(), self.opts)
    }
}

/// Free-space amplitude lambda / (4 pi L); clamped at 1 (L below lambda/(4 pi), inside the near field
/// where the far-field formula does not hold) so that coincident points give a finite gain.
fn free_space(lambda: f64, l: f64) -> f64 {
    let four_pi_l = 4.0 * std::f64::consts::PI * l;
    if four_pi_l <= lambda {
        1.0
    } else {
        lambda / four_pi_l
    }
}

/// The transmitted field vector towards unit direction `k`.
fn tx_field(pol: TxPolarisation, k: V3) -> C3 {
    let (th, ph) = theta_phi_hat(k);
    let v = match pol {
        TxPolarisation::Vertical => th,
        TxPolarisation::Horizontal => ph,
        TxPolarisation::Slant45 => scale(add(th, ph), std::f64::consts::FRAC_1_SQRT_2),
    };
    cscale(v, Complex64::new(1.0, 0.0))
}

impl RayTracer {
    /// A tracer over `scene`. The options are used as given; call [`RayOptions::validate`] first (or use
    /// [`RayTracer::try_new`]) for user-supplied values.
    pub fn new(scene: Arc<Scene>, opts: RayOptions) -> Self {
        RayTracer {
            scene,
            lambda: opts.wavelength_m(),
            k: std::f64::consts::TAU / opts.wavelength_m(),
            opts,
            cache: Mutex::new(Vec::new()),
            hulls: OnceLock::new(),
        }
    }

    /// [`RayTracer::new`] after [`RayOptions::validate`].
    pub fn try_new(scene: Arc<Scene>, opts: RayOptions) -> Result<Self> {
        opts.validate()?;
        Ok(RayTracer::new(scene, opts))
    }

    pub fn options(&self) -> &RayOptions {
        &self.opts
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The shared scene.
    pub fn scene_arc(&self) -> &Arc<Scene> {
        &self.scene
    }

    /// Whether any face blocks the segment a->b.
    pub fn segment_blocked(&self, a: V3, b: V3) -> bool {
        self.scene.segment_blocked(a, b, &[])
    }

    fn plane(&self, id: u32) -> Plane {
        if id == GROUND_ID {
            let z = self.scene.ground.map_or(0.0, |g| g.z_m);
            Plane {
                origin: [0.0, 0.0, z],
                normal: [0.0, 0.0, 1.0],
            }
        } else {
            let p = &self.scene.prepared[id as usize];
            Plane {
                origin: p.origin,
                normal: p.normal,
            }
        }
    }

    fn permittivity(&self, id: u32) -> Complex64 {
        if id == GROUND_ID {
            self.scene.ground.map_or(Complex64::new(1.0, 0.0), |g| {
                self.scene.materials[g.material as usize].permittivity
            })
        } else {
            self.scene.face_permittivity(id as usize)
        }
    }

    /// Whether `q` (on the plane of `id`) lies on that face (the ground: where no building stands).
    fn on_face(&self, id: u32, q: V3) -> bool {
        if id == GROUND_ID {
            !self
                .scene
                .under_building([q[0], q[1], q[2] + GROUND_PROBE_M])
        } else {
            self.scene.prepared[id as usize].contains(q)
        }
    }

    /// Candidate faces for reflection (ground last when the scene has one).
    fn candidates(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.scene.faces.len() as u32).chain(self.scene.ground.map(|_| GROUND_ID))
    }

    fn build_tree(&self, tx: V3) -> TxTree {
        let mut nodes: Vec<Node> = Vec::new();
        let first_order = if self.opts.max_order >= 1 {
            self.scene.faces.len() + 1
        } else {
            0
        };
        for f in self.candidates().take(first_order) {
            let p = self.plane(f);
            if dot(sub(tx, p.origin), p.normal) > 0.0 {
                nodes.push(Node {
                    face: f,
                    image: mirror(tx, p.origin, p.normal),
                    parent: u32::MAX,
                    depth: 1,
                });
            }
        }
        let mut level_start = 0;
        for depth in 2..=self.opts.max_order {
            let level_end = nodes.len();
            for ni in level_start..level_end {
                let parent = nodes[ni];
                let pp = self.plane(parent.face);
                let beam = self.beam(parent.face, parent.image);
                for f in self.candidates() {
                    if f == parent.face {
                        continue;
                    }
                    let p = self.plane(f);
                    // The parent's image must face f, and f must reach into the parent face's front side.
                    if dot(sub(parent.image, p.origin), p.normal) <= 0.0 {
                        continue;
                    }
                    if f != GROUND_ID {
                        let front = |v: V3| dot(sub(v, pp.origin), pp.normal) > 0.0;
                        let verts = self.scene.faces[f as usize].rings[0].iter();
                        if !verts.clone().any(|&v| front(v)) {
                            continue;
                        }
                        if let Some(b) = &beam {
                            let outside = b.iter().any(|&(o, m)| {
                                self.scene.faces[f as usize].rings[0]
                                    .iter()
                                    .all(|&v| dot(sub(v, o), m) < 0.0)
                            });
                            if outside {
                                continue;
                            }
                        }
                    }
                    nodes.push(Node {
                        face: f,
                        image: mirror(parent.image, p.origin, p.normal),
                        parent: ni as u32,
                        depth,
                    });
                }
            }
            level_start = level_end;
        }
        let edges = self.lit_edges(tx);
        let mut lit = vec![Vec::new(); self.scene.edges.len()];
        let mut seen = Vec::new();
        for &ei in &edges {
            lit[ei as usize] = self.lit_parts(tx, &self.scene.edges[ei as usize]);
            if !lit[ei as usize].is_empty() {
                seen.push(ei);
            }
        }
        let cells = self.root_cell(tx, &nodes, &seen);
        TxTree {
            tx,
            nodes,
            edges,
            lit,
            cells,
        }
    }

    /// The parts of edge `e` that `tx` may see: the edge cut where the segment from tx to it can start or
    /// stop crossing a face (a face's plane, or a line of a face's boundary), each piece kept unless the
    /// tracer's own blocking test finds its middle blocked by a face that stays clear of tx and the edge;
    /// kept pieces grown by [`LIT_SLACK_M`].
    fn lit_parts(&self, tx: V3, e: &Edge) -> Vec<(f64, f64)> {
        let whole = vec![(0.0, e.len)];
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for k in 0..3 {
            lo[k] = tx[k].min(e.a[k]).min(e.b[k]);
            hi[k] = tx[k].max(e.a[k]).max(e.b[k]);
        }
        let mut cand = Vec::new();
        self.scene.bvh.in_box(lo, hi, &mut cand);
        let near = |b: &[f64; 6], p: V3| {
            (0..3).all(|k| b[k] - TOUCH_M <= p[k] && p[k] <= b[k + 3] + TOUCH_M)
        };
        let ebox = |b: &[f64; 6]| {
            (0..3).all(|k| {
                b[k] - TOUCH_M <= e.a[k].max(e.b[k]) && e.a[k].min(e.b[k]) <= b[k + 3] + TOUCH_M
            })
        };
        let mut exclude = vec![e.faces[0], e.faces[1]];
        let mut cuts = vec![0.0, e.len];
        for &f in &cand {
            if f == e.faces[0] || f == e.faces[1] {
                continue;
            }
            let p = &self.scene.prepared[f as usize];
            if near(&p.bbox, tx) || ebox(&p.bbox) {
                exclude.push(f);
                continue;
            }
            let ha = dot(sub(tx, p.origin), p.normal);
            let h0 = dot(sub(e.a, p.origin), p.normal);
            let h1 = dot(e.dir, p.normal);
            if h1 != 0.0 {
                cuts.push(-h0 / h1);
            }
            // c(t) = (ha q(t) - hq(t) tx) / (ha - hq(t)) on the face's plane; its side of a boundary line
            // changes where g(t) = m . (N(t) - p1 D(t)) (linear in t) vanishes.
            let (a0, a1) = p.ax;
            let nd = |t: f64| {
                let q = add(e.a, scale(e.dir, t));
                let hq = h0 + h1 * t;
                let n = sub(scale(q, ha), scale(tx, hq));
                ([n[a0], n[a1]], ha - hq)
            };
            let (n0, d0) = nd(0.0);
            let (n1, d1) = nd(e.len);
            for r in &p.rings2 {
                for i in 0..r.len() {
                    let (p1, p2) = (r[i], r[(i + 1) % r.len()]);
                    let m = [p1[1] - p2[1], p2[0] - p1[0]];
                    let g =
                        |n: [f64; 2], d: f64| m[0] * (n[0] - p1[0] * d) + m[1] * (n[1] - p1[1] * d);
                    let (g0, g1) = (g(n0, d0), g(n1, d1));
                    if g0 != g1 {
                        cuts.push(e.len * g0 / (g0 - g1));
                    }
                }
            }
        }
        cuts.retain(|t| t.is_finite() && *t >= 0.0 && *t <= e.len);
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        if cuts.len() > MAX_LIT_CUTS {
            return whole;
        }
        let mut out: Vec<(f64, f64)> = Vec::new();
        for w in cuts.windows(2) {
            let (t0, t1) = (w[0], w[1]);
            let mid = add(e.a, scale(e.dir, 0.5 * (t0 + t1)));
            if t1 > t0 && self.scene.segment_blocked(tx, mid, &exclude) {
                continue;
            }
            let (g0, g1) = ((t0 - LIT_SLACK_M).max(0.0), (t1 + LIT_SLACK_M).min(e.len));
            match out.last_mut() {
                Some(l) if l.1 >= g0 => l.1 = g1,
                _ => out.push((g0, g1)),
            }
        }
        out
    }

    /// Edges whose exterior may hold `tx` (the exact test in [`RayTracer::diffract`], with slack).
    fn lit_edges(&self, tx: V3) -> Vec<u32> {
        if !self.opts.diffraction {
            return Vec::new();
        }
        let mut out = Vec::new();
        for (ei, e) in self.scene.edges.iter().enumerate() {
            let d = sub(tx, e.a);
            let d = sub(d, scale(e.dir, dot(d, e.dir)));
            let mut a = dot(d, e.n0).atan2(dot(d, e.t0));
            if a < 0.0 {
                a += std::f64::consts::TAU;
            }
            let interior = a > e.n * std::f64::consts::PI + EDGE_ANGLE_SLACK_RAD
                && a < std::f64::consts::TAU - EDGE_ANGLE_SLACK_RAD;
            if !interior {
                out.push(ei as u32);
            }
        }
        out
    }

    /// The octree's root: the scene's extent (and the ground, and tx) grown by [`DOMAIN_MARGIN_M`].
    fn root_cell(&self, tx: V3, nodes: &[Node], edges: &[u32]) -> Option<Cell> {
        let e = self.scene.extent();
        if !(0..6).all(|k| e[k].is_finite()) {
            return None;
        }
        let mut lo = [e[0].min(tx[0]), e[1].min(tx[1]), e[2].min(tx[2])];
        let mut hi = [e[3].max(tx[0]), e[4].max(tx[1]), e[5].max(tx[2])];
        if let Some(g) = self.scene.ground {
            lo[2] = lo[2].min(g.z_m);
            hi[2] = hi[2].max(g.z_m);
        }
        for k in 0..3 {
            lo[k] -= DOMAIN_MARGIN_M;
            hi[k] += DOMAIN_MARGIN_M;
        }
        Some(Cell::new(
            lo,
            hi,
            0,
            (0..nodes.len() as u32).collect(),
            edges.to_vec(),
        ))
    }

    fn hulls(&self) -> &[Vec<V3>] {
        self.hulls.get_or_init(|| {
            self.scene
                .prepared
                .iter()
                .map(|p| {
                    let pts: Vec<[f64; 2]> = p.rings2.iter().flatten().copied().collect();
                    let (a0, a1) = p.ax;
                    let k = 3 - a0 - a1;
                    let (n, o) = (p.normal, p.origin);
                    hull_2d(pts)
                        .into_iter()
                        .map(|q| {
                            let mut v = [0.0; 3];
                            v[a0] = q[0];
                            v[a1] = q[1];
                            v[k] = o[k] - (n[a0] * (q[0] - o[a0]) + n[a1] * (q[1] - o[a1])) / n[k];
                            v
                        })
                        .collect()
                })
                .collect()
        })
    }

    /// The half-spaces every receiver of node `ni`'s path lies in: in front of its face, inside the cone
    /// from its image through the face's hull, and (mirrored in the face) inside its parent's region.
    fn region(&self, nodes: &[Node], ni: usize, out: &mut Vec<HalfSpace>) {
        let n = nodes[ni];
        let p = self.plane(n.face);
        out.push(HalfSpace::through(p.origin, p.normal));
        if n.face != GROUND_ID {
            cone_sides(n.image, &self.hulls()[n.face as usize], out);
        }
        if n.depth > 1 {
            let start = out.len();
            self.region(nodes, n.parent as usize, out);
            for h in &mut out[start..] {
                *h = h.mirrored(p.origin, p.normal);
            }
        }
    }

    /// The 8 children of `cell`, each with the candidates that can reach it.
    fn split(&self, tree: &TxTree, cell: &Cell) -> Vec<Cell> {
        let boxes = cell.child_boxes();
        let test = boxes.map(|(lo, hi)| grown(lo, hi));
        let mut nodes: [Vec<u32>; 8] = Default::default();
        let mut edges: [Vec<u32>; 8] = Default::default();
        let mut hs = Vec::new();
        for &ni in &cell.nodes {
            hs.clear();
            self.region(&tree.nodes, ni as usize, &mut hs);
            for (k, (lo, hi)) in test.iter().enumerate() {
                if box_meets_all(&hs, *lo, *hi) {
                    nodes[k].push(ni);
                }
            }
        }
        for &ei in &cell.edges {
            let e = &self.scene.edges[ei as usize];
            for (k, (lo, hi)) in test.iter().enumerate() {
                let reach = tree.lit[ei as usize]
                    .iter()
                    .any(|&(ta, tb)| edge_may_reach(e, tree.tx, ta, tb, *lo, *hi));
                if reach {
                    edges[k].push(ei);
                }
            }
        }
        boxes
            .into_iter()
            .zip(nodes.into_iter().zip(edges))
            .map(|((lo, hi), (n, e))| Cell::new(lo, hi, cell.depth + 1, n, e))
            .collect()
    }

    /// The side planes (point, inward normal) of the cone from `image` through face `id`, when the face's
    /// outer ring is convex (else None: no pruning).
    fn beam(&self, id: u32, image: V3) -> Option<Vec<(V3, V3)>> {
        if id == GROUND_ID {
            return None;
        }
        let ring = &self.scene.faces[id as usize].rings[0];
        let n = ring.len();
        let c = scale(
            ring.iter().fold([0.0; 3], |s, &v| add(s, v)),
            1.0 / n as f64,
        );
        let mut out = Vec::with_capacity(n);
        let nrm = self.scene.prepared[id as usize].normal;
        let mut sign = 0.0;
        for k in 0..n {
            let (a, b, c2) = (ring[k], ring[(k + 1) % n], ring[(k + 2) % n]);
            let t = dot(cross(sub(b, a), sub(c2, b)), nrm);
            if t.abs() > 1e-12 {
                if sign == 0.0 {
                    sign = t.signum();
                } else if t.signum() != sign {
                    return None;
                }
            }
        }
        for k in 0..n {
            let (a, b) = (ring[k], ring[(k + 1) % n]);
            let m = cross(sub(a, image), sub(b, image));
            let m = if dot(m, sub(c, image)) < 0.0 {
                scale(m, -1.0)
            } else {
                m
            };
            if norm(m) > 0.0 {
                out.push((image, m));
            }
        }
        Some(out)
    }

    fn tree(&self, tx: V3) -> Arc<TxTree> {
        if let Ok(c) = self.cache.lock() {
            if let Some(t) = c.iter().find(|t| t.tx == tx) {
                return t.clone();
            }
        }
        let t = Arc::new(self.build_tree(tx));
        if let Ok(mut c) = self.cache.lock() {
            if c.len() >= TREE_CACHE {
                c.remove(0);
            }
            c.push(t.clone());
        }
        t
    }

    /// Every path from tx to rx, replacing the content of `out`: the LOS (or penetrating LOS) first if
    /// present, then the others sorted by length.
    pub fn trace(&self, tx: V3, rx: V3, out: &mut Vec<RayPath>) {
        if self.opts.max_order == 0 && !self.opts.diffraction {
            return self.trace_exhaustive(tx, rx, out);
        }
        let pen_amp = self.los(tx, rx, out);
        let first = out.len();
        let tree = self.tree(tx);
        let split = |c: &Cell| self.split(&tree, c);
        let leaf = tree
            .cells
            .as_ref()
            .filter(|c| c.contains(rx))
            .map(|c| c.leaf(rx, &split));
        match leaf {
            Some(c) => {
                for &i in &c.nodes {
                    self.specular(tx, rx, &tree.nodes, i as usize, pen_amp, out);
                }
                for &ei in &c.edges {
                    if let Some(p) = self.diffract(tx, rx, ei, &self.scene.edges[ei as usize]) {
                        out.push(p);
                    }
                }
            }
            None => {
                for i in 0..tree.nodes.len() {
                    self.specular(tx, rx, &tree.nodes, i, pen_amp, out);
                }
                for &ei in &tree.edges {
                    if let Some(p) = self.diffract(tx, rx, ei, &self.scene.edges[ei as usize]) {
                        out.push(p);
                    }
                }
            }
        }
        out[first..].sort_by(|p, q| p.length_m.total_cmp(&q.length_m));
        self.through_foliage(tx, rx, out);
    }

    /// [`RayTracer::trace`] with every image-tree node and every edge tried (no culling): the reference the
    /// regression tests hold the culled tracer to, path for path.
    pub fn trace_exhaustive(&self, tx: V3, rx: V3, out: &mut Vec<RayPath>) {
        let pen_amp = self.los(tx, rx, out);
        let first = out.len();
        if self.opts.max_order >= 1 {
            if self.opts.max_order == 1 {
                for f in self.candidates() {
                    let p = self.plane(f);
                    if dot(sub(tx, p.origin), p.normal) <= 0.0 {
                        continue;
                    }
                    let node = Node {
                        face: f,
                        image: mirror(tx, p.origin, p.normal),
                        parent: u32::MAX,
                        depth: 1,
                    };
                    self.specular(tx, rx, &[node], 0, pen_amp, out);
                }
            } else {
                let tree = self.tree(tx);
                for i in 0..tree.nodes.len() {
                    self.specular(tx, rx, &tree.nodes, i, pen_amp, out);
                }
            }
        }
        if self.opts.diffraction {
            for (ei, e) in self.scene.edges.iter().enumerate() {
                if let Some(p) = self.diffract(tx, rx, ei as u32, e) {
                    out.push(p);
                }
            }
        }
        out[first..].sort_by(|p, q| p.length_m.total_cmp(&q.length_m));
        self.through_foliage(tx, rx, out);
    }

    /// Every path's amplitude times the loss of the vegetation volumes its legs cross (none: unchanged).
    fn through_foliage(&self, tx: V3, rx: V3, out: &mut [RayPath]) {
        if self.scene.vegetation.is_empty() {
            return;
        }
        for p in out.iter_mut() {
            let mut pts = [[0.0; 3]; MAX_ORDER + 2];
            pts[0] = tx;
            let n = p.order as usize;
            pts[1..=n].copy_from_slice(&p.points[..n]);
            pts[n + 1] = rx;
            p.gain *= self
                .scene
                .vegetation
                .amplitude(self.opts.carrier_hz, &pts[..n + 2]);
        }
    }

    /// Clears `out` and pushes the LOS (or the penetrating LOS) if any; returns the penetration amplitude
    /// per building.
    fn los(&self, tx: V3, rx: V3, out: &mut Vec<RayPath>) -> Option<f64> {
        out.clear();
        let pen_amp = self
            .opts
            .penetration_loss_db
            .map(|db| 10f64.powf(-db / 20.0));
        let l_los = norm(sub(rx, tx));
        let los_dir = unit(sub(rx, tx));
        let los_amp = |s: &Self| match (s.opts.polarimetry, los_dir) {
            (Polarimetry::Field(p), Some(k)) => {
                let e = tx_field(p, k);
                cdot(&e, theta_phi_hat(k).0)
            }
            _ => Complex64::new(1.0, 0.0),
        };
        if !self.scene.segment_blocked(tx, rx, &[]) {
            out.push(RayPath {
                kind: PathKind::Los,
                order: 0,
                ids: [0; MAX_ORDER],
                points: [[0.0; 3]; MAX_ORDER],
                length_m: l_los,
                gain: los_amp(self) * free_space(self.lambda, l_los),
            });
        } else if let Some(pa) = pen_amp {
            let n = self.scene.buildings_crossed(tx, rx, &[]).max(1);
            out.push(RayPath {
                kind: PathKind::Penetrating { buildings: n },
                order: 0,
                ids: [0; MAX_ORDER],
                points: [[0.0; 3]; MAX_ORDER],
                length_m: l_los,
                gain: los_amp(self) * (free_space(self.lambda, l_los) * pa.powi(n as i32)),
            });
        }
        pen_amp
    }

    /// The specular path of node `ni` (and its ancestors), if it exists and survives blocking.
    fn specular(
        &self,
        tx: V3,
        rx: V3,
        nodes: &[Node],
        ni: usize,
        pen_amp: Option<f64>,
        out: &mut Vec<RayPath>,
    ) {
        let node = nodes[ni];
        let d = node.depth as usize;
        let mut chain = [0usize; MAX_ORDER];
        let mut k = ni;
        for j in (0..d).rev() {
            chain[j] = k;
            k = nodes[k].parent as usize;
        }
        let mut ids = [0u32; MAX_ORDER];
        let mut points = [[0.0; 3]; MAX_ORDER];
        // Unfold backwards: the last point from the last image towards rx, then each earlier one from its
        // image towards the point after it.
        let mut target = rx;
        for j in (0..d).rev() {
            let n = nodes[chain[j]];
            let p = self.plane(n.face);
            let ht = dot(sub(target, p.origin), p.normal);
            if ht <= 0.0 {
                return;
            }
            let hi = dot(sub(n.image, p.origin), p.normal);
            let t = hi / (hi - ht);
            if !(t > 0.0 && t < 1.0) {
                return;
            }
            let mut q = add(n.image, scale(sub(target, n.image), t));
            if n.face == GROUND_ID {
                q[2] = p.origin[2];
            }
            if !self.on_face(n.face, q) {
                return;
            }
            ids[j] = n.face;
            points[j] = q;
            target = q;
        }
        // Legs, with the faces at their ends excluded.
        let mut blocked = false;
        let mut crossings = 0u32;
        let count = self.opts.blocked_reflections && pen_amp.is_some();
        for j in 0..=d {
            let a = if j == 0 { tx } else { points[j - 1] };
            let b = if j == d { rx } else { points[j] };
            let mut ex = [u32::MAX; 2];
            if j > 0 {
                ex[0] = ids[j - 1];
            }
            if j < d {
                ex[1] = ids[j];
            }
            if self.scene.segment_blocked(a, b, &ex) {
                blocked = true;
                if !count {
                    return;
                }
                crossings += self.scene.buildings_crossed(a, b, &ex);
            } else if count {
                crossings += self.scene.buildings_crossed(a, b, &ex);
            }
        }
        let att = if blocked {
            match pen_amp {
                Some(pa) => pa.powi(crossings.max(1) as i32),
                None => return,
            }
        } else {
            1.0
        };
        let l = norm(sub(rx, node.image));
        let mut wave = match self.opts.polarimetry {
            Polarimetry::Scalar(_) => Wave::Scalar(Complex64::new(1.0, 0.0)),
            Polarimetry::Field(p) => match unit(sub(points[0], tx)) {
                Some(k) => Wave::Vector(tx_field(p, k)),
                None => return,
            },
        };
        let mut from = tx;
        for j in 0..d {
            let to = if j + 1 < d { points[j + 1] } else { rx };
            let (Some(kin), Some(kout)) = (unit(sub(points[j], from)), unit(sub(to, points[j])))
            else {
                return;
            };
            let n = self.plane(ids[j]).normal;
            wave = self.reflect(wave, kin, kout, n, self.permittivity(ids[j]));
            from = points[j];
        }
        let last = unit(sub(rx, points[d - 1])).unwrap_or([0.0, 0.0, 1.0]);
        let amp = self.receive(wave, last);
        out.push(RayPath {
            kind: PathKind::Specular,
            order: d as u8,
            ids,
            points,
            length_m: l,
            gain: amp * (free_space(self.lambda, l) * att),
        });
    }

    fn receive(&self, wave: Wave, k: V3) -> Complex64 {
        match wave {
            Wave::Scalar(a) => a,
            Wave::Vector(e) => cdot(&e, theta_phi_hat(k).0),
        }
    }

    /// A specular reflection of `wave` travelling along `kin` off a plane of outward normal `n`.
    fn reflect(&self, wave: Wave, kin: V3, kout: V3, n: V3, eps: Complex64) -> Wave {
        let cos_i = -dot(kin, n);
        match (wave, self.opts.polarimetry) {
            (Wave::Scalar(a), Polarimetry::Scalar(pol)) => {
                Wave::Scalar(a * fresnel_coefficient_complex(eps, cos_i, pol))
            }
            (Wave::Vector(e), _) => {
                let (te, tm) = fresnel_te_tm(eps, cos_i);
                let perp = unit(cross(kin, n)).unwrap_or_else(|| any_perpendicular(kin));
                let par_in = cross(perp, kin);
                let par_out = cross(perp, kout);
                let e_perp = cdot(&e, perp) * te;
                let e_par = cdot(&e, par_in) * tm;
                Wave::Vector(cadd(cscale(perp, e_perp), cscale(par_out, e_par)))
            }
            (w, _) => w,
        }
    }

    /// The diffracted path on edge `e`, if tx and rx see its diffraction point from the wedge's exterior.
    fn diffract(&self, tx: V3, rx: V3, ei: u32, e: &Edge) -> Option<RayPath> {
        // Diffraction point: the shortest tx -> edge line -> rx path (Keller's cone, equal angles to the edge).
        let (ztx, zrx) = (dot(sub(tx, e.a), e.dir), dot(sub(rx, e.a), e.dir));
        let rho_t = norm(sub(sub(tx, e.a), scale(e.dir, ztx)));
        let rho_r = norm(sub(sub(rx, e.a), scale(e.dir, zrx)));
        if rho_t + rho_r <= 0.0 {
            return None;
        }
        let t = ztx + (zrx - ztx) * rho_t / (rho_t + rho_r);
        if !(t > 0.0 && t < e.len) {
            return None;
        }
        let q = add(e.a, scale(e.dir, t));
        let nn = e.n * std::f64::consts::PI;
        let angle = |p: V3| {
            let d = sub(p, q);
            let d = sub(d, scale(e.dir, dot(d, e.dir)));
            let mut a = dot(d, e.n0).atan2(dot(d, e.t0));
            if a < 0.0 {
                a += std::f64::consts::TAU;
            }
            a
        };
        let (phi_p, phi) = (angle(tx), angle(rx));
        let inside = |a: f64| a > WEDGE_ANGLE_MARGIN_RAD && a < nn - WEDGE_ANGLE_MARGIN_RAD;
        if !inside(phi_p) || !inside(phi) {
            return None;
        }
        let ex = [e.faces[0], e.faces[1]];
        // The receiver's leg first: the transmitter's is mostly clear on the edges culling keeps.
        if self.scene.segment_blocked(q, rx, &ex) || self.scene.segment_blocked(tx, q, &ex) {
            return None;
        }
        let (s_p, s) = (norm(sub(q, tx)), norm(sub(rx, q)));
        let ki = unit(sub(q, tx))?;
        let ko = unit(sub(rx, q))?;
        let beta0 = dot(ki, e.dir).clamp(-1.0, 1.0).acos();
        let g = WedgeGeometry {
            n: e.n,
            phi_p,
            phi,
            beta0,
            s_p,
            s,
            k: self.k,
        };
        // The reflection-boundary terms must cancel the jump of the reflected field the same tracer makes:
        // in scalar mode the hard term takes the scalar TM coefficient with its own sign.
        let scalar = matches!(self.opts.polarimetry, Polarimetry::Scalar(_));
        let coef = |face: u32, cos_i: f64| {
            let (te, tm) = fresnel_te_tm(self.scene.face_permittivity(face as usize), cos_i);
            (te, if scalar { -tm } else { tm })
        };
        let spread = (s_p / (s * (s + s_p))).sqrt() / s_p;
        if let (DiffractionCoefficients::SionnaRt, Polarimetry::Field(p)) =
            (self.opts.diffraction_coefficients, self.opts.polarimetry)
        {
            let amp = self.sionna_field(e, &g, ki, ko, tx_field(p, ki))?;
            return Some(diffraction_path(
                ei,
                q,
                s_p + s,
                amp * (spread * self.lambda / (4.0 * std::f64::consts::PI)),
            ));
        }
        let r0 = coef(e.faces[0], dot(ki, e.n0).abs());
        let rn = coef(e.faces[1], dot(ki, e.nn).abs());
        let (ds, dh) = coefficients(&g, r0, rn);
        let amp = match self.opts.polarimetry {
            Polarimetry::Scalar(Polarisation::Te) => ds,
            Polarimetry::Scalar(Polarisation::Tm) => dh,
            Polarimetry::Scalar(Polarisation::Average) => {
                let m = (0.5 * (ds.norm_sqr() + dh.norm_sqr())).sqrt();
                if ds.norm() > 0.0 {
                    ds * (m / ds.norm())
                } else {
                    Complex64::new(m, 0.0)
                }
            }
            Polarimetry::Field(p) => {
                let ei_field = tx_field(p, ki);
                let phi_in = scale(unit(cross(e.dir, ki))?, -1.0);
                let beta_in = cross(phi_in, ki);
                let phi_out = unit(cross(e.dir, ko))?;
                let beta_out = cross(phi_out, ko);
                let ed = cadd(
                    cscale(beta_out, -ds * cdot(&ei_field, beta_in)),
                    cscale(phi_out, -dh * cdot(&ei_field, phi_in)),
                );
                cdot(&ed, theta_phi_hat(ko).0)
            }
        };
        Some(diffraction_path(
            ei,
            q,
            s_p + s,
            amp * (spread * self.lambda / (4.0 * std::f64::consts::PI)),
        ))
    }

    /// The received (vertical) component of the field diffracted by `e` in Sionna RT's form
    /// ([`DiffractionCoefficients::SionnaRt`]), before spreading and free-space factors.
    fn sionna_field(
        &self,
        e: &Edge,
        g: &WedgeGeometry,
        ki: V3,
        ko: V3,
        ei: C3,
    ) -> Option<Complex64> {
        let pi = std::f64::consts::PI;
        // Sionna's 0-face is the face its ray hit, one the transmitter lights (phi' < pi); relabel when
        // ours is the other one (phi -> n pi - phi swaps D1 with D2 and D3 with D4, leaving the form).
        let lit0 = g.phi_p < pi;
        let (f0, fnn, n0, nn) = if lit0 {
            (e.faces[0], e.faces[1], e.n0, e.nn)
        } else {
            (e.faces[1], e.faces[0], e.nn, e.n0)
        };
        let g = if lit0 {
            *g
        } else {
            WedgeGeometry {
                phi_p: e.n * pi - g.phi_p,
                phi: e.n * pi - g.phi,
                ..*g
            }
        };
        let (d14, d23) = sionna_terms(&g);
        let phi_in = unit(cross(ki, e.dir))?;
        let a = [cdot(&ei, phi_in), cdot(&ei, cross(ki, phi_in))];
        let r0a = self.edge_basis_reflection(ki, n0, f0, e.dir, &ei)?;
        // An n-face the transmitter does not light (n pi > pi + phi') counts as -I.
        let rna = if e.n * pi > pi + g.phi_p {
            [-a[0], -a[1]]
        } else {
            self.edge_basis_reflection(ki, nn, fnn, e.dir, &ei)?
        };
        let c = [d14 * r0a[0] + d23 * rna[0], d14 * r0a[1] + d23 * rna[1]];
        // The components found in the shadow boundary's basis are taken as those of the outgoing one.
        let phi_out = unit(cross(e.dir, ko))?;
        let ed = cadd(cscale(phi_out, c[0]), cscale(cross(ko, phi_out), c[1]));
        Some(cdot(&ed, theta_phi_hat(ko).0))
    }

    /// `ei` reflected by the plane of `face` (outward normal `n`), in the edge-fixed basis (phi-hat,
    /// k x phi-hat) of the reflected direction.
    fn edge_basis_reflection(
        &self,
        ki: V3,
        n: V3,
        face: u32,
        edge: V3,
        ei: &C3,
    ) -> Option<[Complex64; 2]> {
        let (te, tm) = fresnel_te_tm(
            self.scene.face_permittivity(face as usize),
            dot(ki, n).abs(),
        );
        let kr = sub(ki, scale(n, 2.0 * dot(ki, n)));
        let s = unit(cross(ki, n)).unwrap_or_else(|| any_perpendicular(ki));
        let er = cadd(
            cscale(s, te * cdot(ei, s)),
            cscale(cross(kr, s), tm * cdot(ei, cross(ki, s))),
        );
        let phi_sb = unit(cross(edge, kr))?;
        Some([cdot(&er, phi_sb), cdot(&er, cross(kr, phi_sb))])
    }
}

fn diffraction_path(edge: u32, q: V3, length_m: f64, gain: Complex64) -> RayPath {
    let mut ids = [0u32; MAX_ORDER];
    ids[0] = edge;
    let mut points = [[0.0; 3]; MAX_ORDER];
    points[0] = q;
    RayPath {
        kind: PathKind::Diffraction,
        order: 1,
        ids,
        points,
        length_m,
        gain,
    }
}

fn any_perpendicular(k: V3) -> V3 {
    let a = if k[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    unit(cross(k, a)).unwrap_or([0.0, 0.0, 1.0])
}

/// The excess length of a path over the direct one, `L - |tx - rx|`, metres: the planner's relative delay
/// tau (SPEC section 5) for a first-order reflection.
pub fn excess_length_m(path: &RayPath, tx: V3, rx: V3) -> f64 {
    path.length_m - norm(sub(rx, tx))
}
