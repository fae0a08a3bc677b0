//! The replay's GNSS fixes: white noise of a fixed covariance (open sky, SPEC section 7's R_GNSS), or the
//! covariance of the satellites the map's buildings leave in view (`[gnss] sky = "map"`), with no fix below four.
//!
//! Sky view: nominal Walker constellations (GPS 24-slot, optionally Galileo), satellite directions at the
//! fix's UTC time seen from the map's latitude; a satellite counts when its ray from the UAV clears every
//! building (the ray tracer's own line-of-sight test). The fix covariance is the weighted least-squares one,
//! `(H^T W H)^-1` with elevation weights, scaled per axis so that the open sky gives exactly the configured
//! `sigma_h_m`/`sigma_v_m`: where the sky is open both models draw the same fixes. With `reflections` (the
//! default) the walls also reflect the satellites' signals (the ray tracer's image method, a far source in the
//! satellite's direction): a blocked satellite seen by reflection is tracked on it (NLOS, its excess path a
//! pseudorange bias), a direct one gets the code multipath error of its strongest echo ([`super::gnss_code`]);
//! the fix is offset by the least-squares image of those biases. Without it a blocked satellite is lost.

use super::flight::Trajectory;
use super::gnss_code::{code_error_m, Echo};
use ::channel::{fresnel_coefficient, PathKind, Polarisation, RayPath, RayTracer, GROUND_ID};
use geodesy::{geodetic_to_ecef, Geodetic};
use navigator::ekf::GnssFix;
use planner::building::V3;
use planner::map::{Frame, Map};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// Elevation mask, degrees: satellites lower than this are not used even in open sky (a common receiver
/// default; below it tropospheric and multipath errors grow fast, RTKLIB's default is 15, u-blox's 10).
pub const ELEVATION_MASK_DEG: f64 = 10.0;
/// A fix whose position dilution exceeds this is not output (receivers withhold such fixes; u-blox's
/// default PDOP mask is 25).
pub const MAX_PDOP: f64 = 25.0;
/// Length of the ray cast toward a satellite, m: longer than any map's extent, so a building anywhere on
/// the way is seen; the satellite itself is ~20 000 km away (its direction is what matters).
const SKY_RAY_M: f64 = 5000.0;
/// Latitude and longitude used when the map has no geodetic frame (synthetic maps): the University of
/// California, Riverside, where the paper's experiment flew (Section V).
pub const DEFAULT_SITE: (f64, f64) = (33.9737, -117.3281);
/// Rejection of left-hand circular polarisation by the receiver's right-hand patch antenna, dB: a single
/// wall reflection turns most of a satellite's RHCP into LHCP. 10 dB is a typical patch antenna's figure away
/// from zenith (Groves, "Principles of GNSS, inertial and multisensor integrated navigation", 2nd ed., 10.1).
pub const LHCP_REJECTION_DB: f64 = 10.0;
/// Weakest reflection a receiver keeps tracking without the direct signal, relative amplitude: 20 dB under
/// an open-sky 45 dB-Hz signal is the 25 dB-Hz tracking threshold of a consumer receiver.
pub const NLOS_MIN_AMPLITUDE: f64 = 0.1;
/// Earth's rotation rate, rad/s (WGS-84).
const OMEGA_EARTH: f64 = 7.292_115_146_7e-5;
/// Earth's gravitational parameter, m^3/s^2 (WGS-84).
const GM: f64 = 3.986_004_418e14;

/// What sky the GNSS receiver sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SkyModel {
    /// Every fix has the configured covariance (white noise per R_GNSS, SPEC section 7).
    #[default]
    Open,
    /// The map's buildings block satellites: the covariance follows the geometry of those in view.
    Map,
}

/// A nominal satellite constellation (Walker delta pattern).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Constellation {
    /// GPS baseline 24-slot constellation: 6 planes at 55 deg, semi-major axis 26 560 km (IS-GPS-200,
    /// SPS Performance Standard 2020, Table 3.1-1), modelled as Walker 24/6/2.
    Gps,
    /// Galileo: Walker 24/3/1 at 56 deg, 29 600 km (Galileo OS SIS ICD, section 2.3).
    Galileo,
}

impl Constellation {
    /// (planes, satellites, Walker phasing F, inclination deg, semi-major axis m, RAAN offset deg).
    fn walker(self) -> (usize, usize, usize, f64, f64, f64) {
        match self {
            Constellation::Gps => (6, 24, 2, 55.0, 26_560e3, 0.0),
            Constellation::Galileo => (3, 24, 1, 56.0, 29_600e3, 20.0),
        }
    }

    /// ECEF positions of every satellite at `t_s` (seconds of an arbitrary but fixed epoch: UNIX time).
    fn positions(self, t_s: f64, out: &mut Vec<V3>) {
        let (planes, sats, f, inc, a, raan0) = self.walker();
        let per = sats / planes;
        let n = (GM / (a * a * a)).sqrt();
        let (si, ci) = inc.to_radians().sin_cos();
        let theta = OMEGA_EARTH * t_s;
        for p in 0..planes {
            let raan = raan0.to_radians() + std::f64::consts::TAU * p as f64 / planes as f64;
            for k in 0..per {
                let u = std::f64::consts::TAU
                    * (k as f64 / per as f64 + (f * p) as f64 / sats as f64)
                    + n * t_s;
                let (su, cu) = u.sin_cos();
                // Orbit-plane to inertial, then inertial to Earth-fixed (rotation by -theta).
                let (so, co) = (raan - theta).sin_cos();
                out.push([
                    a * (co * cu - so * su * ci),
                    a * (so * cu + co * su * ci),
                    a * su * si,
                ]);
            }
        }
    }
}

/// The sky geometry of a route's fixes: seed-independent, computed once per route.
#[derive(Debug, Clone)]
pub struct GnssTrack {
    fixes: Vec<FixGeometry>,
    /// Fixes withheld (fewer than 4 satellites in view or PDOP above [`MAX_PDOP`]).
    pub outages: usize,
    /// Mean and minimum number of satellites used per fix (in open sky: all above the mask).
    pub mean_sats: f64,
    pub min_sats: usize,
    /// Mean of the fixes' horizontal sigma over the open-sky one (1 in open sky).
    pub mean_sigma_h_ratio: f64,
    /// Mean number of satellites per fix tracked on a reflection only (NLOS).
    pub mean_nlos_sats: f64,
    /// RMS and maximum horizontal position error of the fixes from reflections alone (before noise), m.
    pub rms_bias_h_m: f64,
    pub max_bias_h_m: f64,
}

#[derive(Debug, Clone, Copy)]
struct FixGeometry {
    t_s: f64,
    truth: V3,
    /// Lower Cholesky factor of the fix's position covariance (ENU, m); None = no fix.
    chol: Option<[[f64; 3]; 3]>,
    sigma_h_m: f64,
    sigma_v_m: f64,
    /// Position error of the fix from the satellites' reflections (ENU, m): the same in every run.
    bias: V3,
    /// Satellites of the fix tracked on a reflection only.
    nlos: usize,
}

/// Everything the sky model needs besides the trajectory.
#[derive(Debug, Clone, Copy)]
pub struct SkyConfig<'a> {
    pub model: SkyModel,
    pub constellations: &'a [Constellation],
    /// Geodetic site of the local frame's origin (latitude, longitude, degrees).
    pub site: (f64, f64),
    pub sigma_h_m: f64,
    pub sigma_v_m: f64,
    pub rate_hz: f64,
    /// Model reflected satellite signals (NLOS tracking and code multipath) with `model = Map`.
    pub reflections: bool,
}

/// The sky over the site and one fix's work buffers: the observer (ECEF), its ENU axes, the
/// satellites' positions, the ones received with their errors, and the tracer's paths.
struct Sky {
    obs: V3,
    enu: [V3; 3],
    sats: Vec<V3>,
    used: Vec<(V3, f64)>,
    errors: Vec<f64>,
    paths: Vec<::channel::RayPath>,
}

impl Sky {
    /// The fix at UNIX time `t_abs` and position `p` under the map: the satellites above the mask,
    /// those received (in line of sight, or by reflection with `cfg.reflections`) and the fix's
    /// geometry, offset by the received ones' errors.
    fn fix(&mut self, cfg: &SkyConfig, tracer: &RayTracer, t_abs: f64, p: V3) -> FixGeometry {
        self.sats.clear();
        for c in cfg.constellations {
            c.positions(t_abs, &mut self.sats);
        }
        // Directions (ENU unit vectors) and elevations of the satellites above the mask.
        let all: Vec<(V3, f64)> = self
            .sats
            .iter()
            .filter_map(|s| {
                let d = [s[0] - self.obs[0], s[1] - self.obs[1], s[2] - self.obs[2]];
                let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let e = [
                    dot3(self.enu[0], d) / l,
                    dot3(self.enu[1], d) / l,
                    dot3(self.enu[2], d) / l,
                ];
                let el = e[2].asin();
                (el >= ELEVATION_MASK_DEG.to_radians()).then_some((e, el))
            })
            .collect();
        self.used.clear();
        self.errors.clear();
        let mut nlos = 0;
        for &(e, el) in &all {
            let far = [
                p[0] + SKY_RAY_M * e[0],
                p[1] + SKY_RAY_M * e[1],
                p[2] + SKY_RAY_M * e[2],
            ];
            let seen = if cfg.reflections {
                observe(tracer, far, p, e, &mut self.paths)
            } else {
                (!tracer.segment_blocked(p, far)).then_some((0.0, false))
            };
            if let Some((err, is_nlos)) = seen {
                self.used.push((e, el));
                self.errors.push(err);
                nlos += usize::from(is_nlos);
            }
        }
        let mut g = FixGeometry::from_sky(cfg, &all, &self.used, t_abs, p);
        if g.chol.is_some() {
            g.bias = fix_offset(&self.used, &self.errors);
            g.nlos = nlos;
        }
        g
    }
}

impl GnssTrack {
    /// The geometry of every fix of `traj` at `rate_hz` over its duration; `t0_s` is the UNIX time of t = 0.
    pub fn new(cfg: &SkyConfig, traj: &Trajectory, t0_s: f64, tracer: &RayTracer) -> GnssTrack {
        let n = (traj.duration_s() * cfg.rate_hz).floor() as usize;
        let site = Geodetic {
            lat_deg: cfg.site.0,
            lon_deg: cfg.site.1,
            alt_m: 0.0,
        };
        let mut sky = Sky {
            obs: geodetic_to_ecef(site),
            enu: enu_rows(cfg.site.0, cfg.site.1),
            sats: Vec::new(),
            used: Vec::new(),
            errors: Vec::new(),
            paths: Vec::new(),
        };
        let open = FixGeometry::open(cfg);
        let (mut sum_nlos, mut sum_b2, mut max_b) = (0usize, 0.0, 0.0f64);
        let (mut outages, mut sum_sats, mut min_sats, mut sum_ratio, mut fixes_out) =
            (0, 0usize, usize::MAX, 0.0, 0usize);
        let fixes = (0..=n)
            .map(|k| {
                let t = k as f64 / cfg.rate_hz;
                let (p, _) = traj.at(t);
                let g = match cfg.model {
                    SkyModel::Open => FixGeometry {
                        t_s: t0_s + t,
                        truth: p,
                        ..open
                    },
                    SkyModel::Map => {
                        let g = sky.fix(cfg, tracer, t0_s + t, p);
                        if g.chol.is_some() {
                            sum_sats += sky.used.len();
                            min_sats = min_sats.min(sky.used.len());
                        }
                        g
                    }
                };
                match g.chol {
                    Some(_) => {
                        fixes_out += 1;
                        sum_ratio += g.sigma_h_m / cfg.sigma_h_m;
                        sum_nlos += g.nlos;
                        let bh = g.bias[0].hypot(g.bias[1]);
                        sum_b2 += bh * bh;
                        max_b = max_b.max(bh);
                    }
                    None => outages += 1,
                }
                g
            })
            .collect();
        let (mean_sats, min_sats) = match cfg.model {
            SkyModel::Open => (f64::NAN, 0),
            SkyModel::Map if fixes_out > 0 => (sum_sats as f64 / fixes_out as f64, min_sats),
            SkyModel::Map => (0.0, 0),
        };
        GnssTrack {
            fixes,
            outages,
            mean_sats,
            min_sats,
            mean_sigma_h_ratio: if fixes_out > 0 {
                sum_ratio / fixes_out as f64
            } else {
                f64::NAN
            },
            mean_nlos_sats: if fixes_out > 0 {
                sum_nlos as f64 / fixes_out as f64
            } else {
                f64::NAN
            },
            rms_bias_h_m: if fixes_out > 0 {
                (sum_b2 / fixes_out as f64).sqrt()
            } else {
                f64::NAN
            },
            max_bias_h_m: max_b,
        }
    }

    /// Number of fix times (withheld ones included).
    pub fn len(&self) -> usize {
        self.fixes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.fixes.is_empty()
    }

    /// The fixes of one run: the truth plus noise drawn from each fix's covariance. Three normals are drawn
    /// per fix, withheld or not, so that the noise of the other fixes does not depend on the sky.
    pub fn fixes(&self, seed: u64) -> Vec<GnssFix> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x0006_7355);
        self.fixes
            .iter()
            .filter_map(|g| {
                let z: [f64; 3] = [
                    StandardNormal.sample(&mut rng),
                    StandardNormal.sample(&mut rng),
                    StandardNormal.sample(&mut rng),
                ];
                let l = g.chol?;
                let mut pos = [
                    g.truth[0] + g.bias[0],
                    g.truth[1] + g.bias[1],
                    g.truth[2] + g.bias[2],
                ];
                for (i, row) in l.iter().enumerate() {
                    pos[i] += row[0] * z[0] + row[1] * z[1] + row[2] * z[2];
                }
                Some(GnssFix {
                    t_s: g.t_s,
                    pos_m: pos,
                    sigma_h_m: g.sigma_h_m,
                    sigma_v_m: g.sigma_v_m,
                })
            })
            .collect()
    }
}

impl FixGeometry {
    fn open(cfg: &SkyConfig) -> FixGeometry {
        FixGeometry {
            t_s: 0.0,
            truth: [0.0; 3],
            chol: Some([
                [cfg.sigma_h_m, 0.0, 0.0],
                [0.0, cfg.sigma_h_m, 0.0],
                [0.0, 0.0, cfg.sigma_v_m],
            ]),
            sigma_h_m: cfg.sigma_h_m,
            sigma_v_m: cfg.sigma_v_m,
            bias: [0.0; 3],
            nlos: 0,
        }
    }

    /// The fix from the satellites `used`, scaled per axis so that `all` (the open sky) gives the
    /// configured sigmas.
    fn from_sky(
        cfg: &SkyConfig,
        all: &[(V3, f64)],
        used: &[(V3, f64)],
        t_s: f64,
        truth: V3,
    ) -> Self {
        let none = FixGeometry {
            t_s,
            truth,
            chol: None,
            sigma_h_m: f64::NAN,
            sigma_v_m: f64::NAN,
            bias: [0.0; 3],
            nlos: 0,
        };
        let (Some(c_open), Some(c)) = (position_covariance(all), position_covariance(used)) else {
            return none;
        };
        if used.len() < 4 || (c[0][0] + c[1][1] + c[2][2]).sqrt() > MAX_PDOP {
            return none;
        }
        let kh = cfg.sigma_h_m / (0.5 * (c_open[0][0] + c_open[1][1])).sqrt();
        let kv = cfg.sigma_v_m / c_open[2][2].sqrt();
        let k = [kh, kh, kv];
        let mut s = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] = k[i] * k[j] * c[i][j];
            }
        }
        let Some(chol) = cholesky3(&s) else {
            return none;
        };
        FixGeometry {
            t_s,
            truth,
            chol: Some(chol),
            sigma_h_m: (0.5 * (s[0][0] + s[1][1])).sqrt(),
            sigma_v_m: s[2][2].sqrt(),
            bias: [0.0; 3],
            nlos: 0,
        }
    }
}

/// A face whose normal's up component exceeds this faces the sky (a roof): its reflections arrive from
/// below the antenna's horizon.
const UPWARD_FACE_NZ: f64 = 0.5;

/// How the receiver at `rx` sees the satellite in direction `e` (ENU unit vector) through the map, `far`
/// standing in for it: Some((code error m, tracked on a reflection only)), or None when it is lost. Wall
/// reflections only: a roof or the ground sends the signal up from below the antenna, which rejects it.
fn observe(
    tracer: &RayTracer,
    far: V3,
    rx: V3,
    e: V3,
    paths: &mut Vec<RayPath>,
) -> Option<(f64, bool)> {
    tracer.trace(far, rx, paths);
    let direct_m = {
        let d = [far[0] - rx[0], far[1] - rx[1], far[2] - rx[2]];
        dot3(d, d).sqrt()
    };
    let lhcp = 10f64.powf(-LHCP_REJECTION_DB / 20.0);
    let mut direct = false;
    let mut echoes = Vec::new();
    for path in paths.iter() {
        match path.kind {
            PathKind::Los => direct = true,
            PathKind::Specular if path.order == 1 && path.ids[0] != GROUND_ID => {
                let id = path.ids[0] as usize;
                let Some(f) = tracer.scene().faces.get(id) else {
                    continue;
                };
                // Upward faces (roofs) send the signal up from below the antenna.
                if f.normal[2] > UPWARD_FACE_NZ {
                    continue;
                }
                let eps = tracer.scene().face_permittivity(id).re;
                let cos_inc = dot3(f.normal, e).abs();
                let te = fresnel_coefficient(eps, cos_inc, Polarisation::Te);
                let tm = fresnel_coefficient(eps, cos_inc, Polarisation::Tm);
                // Same-sense (RHCP) and opposite-sense parts of the reflected field (this crate's TM sign:
                // TE = TM at normal incidence, where a reflection reverses the sense entirely).
                let co = 0.5 * (te - tm);
                let cross = 0.5 * (te + tm);
                let amplitude = (co.norm_sqr() + lhcp * lhcp * cross.norm_sqr()).sqrt();
                echoes.push(Echo {
                    excess_m: path.length_m - direct_m,
                    amplitude,
                });
            }
            // Through a building (penetration loss) a GNSS signal is lost; the ground is below the antenna.
            PathKind::Penetrating { .. } | PathKind::Specular | PathKind::Diffraction => {}
        }
    }
    if !direct {
        echoes.retain(|x| x.amplitude >= NLOS_MIN_AMPLITUDE);
    }
    code_error_m(direct, &echoes).map(|err| (err, !direct))
}

/// The position error (ENU, m) of a weighted least-squares fix with a receiver clock whose satellites `sats`
/// carry pseudorange errors `errors`: the position rows of `(H^T W H)^-1 H^T W b` (a common error goes to the clock).
fn fix_offset(sats: &[(V3, f64)], errors: &[f64]) -> V3 {
    if errors.iter().all(|&b| b == 0.0) {
        return [0.0; 3];
    }
    let mut n = [[0.0; 4]; 4];
    let mut r = [0.0; 4];
    for ((e, el), b) in sats.iter().zip(errors) {
        let w = elevation_weight(*el);
        let h = [-e[0], -e[1], -e[2], 1.0];
        for i in 0..4 {
            r[i] += w * h[i] * b;
            for j in 0..4 {
                n[i][j] += w * h[i] * h[j];
            }
        }
    }
    let Some(inv) = invert4(&n) else {
        return [0.0; 3];
    };
    let mut x = [0.0; 3];
    for (i, xi) in x.iter_mut().enumerate() {
        *xi = (0..4).map(|j| inv[i][j] * r[j]).sum();
    }
    x
}

/// Least-squares weight of a satellite at elevation `el` (rad): 1 / sigma^2 with sigma^2 = (1 + 1/sin^2 el) / 2
/// (the elevation model of RTKLIB with a = b: 1 at zenith).
fn elevation_weight(el: f64) -> f64 {
    let s = el.sin().max(1e-3);
    2.0 / (1.0 + 1.0 / (s * s))
}

/// The geodetic site (latitude, longitude, degrees) of the map's local origin: its ENU origin, the RD New
/// offset of a Dutch map, else [`DEFAULT_SITE`].
pub fn site_of(map: &Map) -> (f64, f64) {
    match &map.frame {
        Frame::Enu(f) => {
            let g = f.origin();
            (g.lat_deg, g.lon_deg)
        }
        Frame::Projected { crs, offset } if geodesy::rd::is_rd(crs) => {
            geodesy::rd::rd_to_wgs84(offset[0], offset[1])
        }
        _ => DEFAULT_SITE,
    }
}

/// Unit-UERE position covariance (ENU, m^2 per m^2 of zenith range variance) of a weighted least-squares
/// fix with a receiver clock; weights 1 / sigma^2 with sigma^2 = (1 + 1/sin^2 el) / 2 (the elevation model
/// of RTKLIB with a = b: 1 at zenith). None when fewer than four satellites or the geometry is singular.
fn position_covariance(sats: &[(V3, f64)]) -> Option<[[f64; 3]; 3]> {
    if sats.len() < 4 {
        return None;
    }
    let mut n = [[0.0; 4]; 4];
    for (e, el) in sats {
        let w = elevation_weight(*el);
        let h = [-e[0], -e[1], -e[2], 1.0];
        for i in 0..4 {
            for j in 0..4 {
                n[i][j] += w * h[i] * h[j];
            }
        }
    }
    let inv = invert4(&n)?;
    Some([
        [inv[0][0], inv[0][1], inv[0][2]],
        [inv[1][0], inv[1][1], inv[1][2]],
        [inv[2][0], inv[2][1], inv[2][2]],
    ])
}

/// Gauss-Jordan inverse of a symmetric positive definite 4x4; None when (near) singular.
fn invert4(m: &[[f64; 4]; 4]) -> Option<[[f64; 4]; 4]> {
    let mut a = *m;
    let mut inv = [[0.0; 4]; 4];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale = (0..4).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    for c in 0..4 {
        let p = (c..4).max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs()))?;
        if a[p][c].abs() <= 1e-12 * scale {
            return None;
        }
        a.swap(c, p);
        inv.swap(c, p);
        let d = a[c][c];
        for j in 0..4 {
            a[c][j] /= d;
            inv[c][j] /= d;
        }
        for r in 0..4 {
            if r != c {
                let f = a[r][c];
                for j in 0..4 {
                    a[r][j] -= f * a[c][j];
                    inv[r][j] -= f * inv[c][j];
                }
            }
        }
    }
    Some(inv)
}

/// Lower Cholesky factor of a 3x3 symmetric positive definite matrix.
fn cholesky3(a: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let mut l = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
            if i == j {
                let d = a[i][i] - s;
                // NaN fails too.
                if d.is_nan() || d <= 0.0 {
                    return None;
                }
                l[i][j] = d.sqrt();
            } else {
                l[i][j] = (a[i][j] - s) / l[j][j];
            }
        }
    }
    Some(l)
}

/// Rows of the ECEF -> ENU rotation at (lat, lon) degrees.
fn enu_rows(lat_deg: f64, lon_deg: f64) -> [V3; 3] {
    let (sp, cp) = lat_deg.to_radians().sin_cos();
    let (sl, cl) = lon_deg.to_radians().sin_cos();
    [
        [-sl, cl, 0.0],
        [-sp * cl, -sp * sl, cp],
        [cp * cl, cp * sl, sp],
    ]
}

fn dot3(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;
    use ::channel::RayOptions;
    use planner::building::{Building, Material};
    use planner::polygon::Footprint;

    fn tracer(buildings: Vec<Building>) -> RayTracer {
        let map = Map {
            buildings,
            frame: Frame::Local,
            skipped: Default::default(),
        };
        let scene = crate::replay::world::scene_from_map(
            &map,
            crate::replay::world::Permittivity::Real,
            None,
        )
        .unwrap();
        RayTracer::new(std::sync::Arc::new(scene), RayOptions::new(1.955e9))
    }

    /// Two brick slabs `height` m tall along x, 16 m apart (y in [-30, -8] and [8, 30]): a street canyon.
    fn canyon_walls(height: f64) -> Vec<Building> {
        [(8.0, 30.0), (-30.0, -8.0)]
            .iter()
            .map(|&(y0, y1)| Building {
                id: format!("slab {y0}"),
                footprint: Footprint::new(vec![vec![
                    [-500.0, y0],
                    [500.0, y0],
                    [500.0, y1],
                    [-500.0, y1],
                ]])
                .unwrap(),
                z_min: 0.0,
                z_max: height,
                material: Material::Brick,
                shape: planner::building::Shape::Prism,
            })
            .collect()
    }

    fn cfg(model: SkyModel, cons: &[Constellation]) -> SkyConfig<'_> {
        SkyConfig {
            model,
            constellations: cons,
            site: DEFAULT_SITE,
            sigma_h_m: 3.0,
            sigma_v_m: 5.0,
            rate_hz: 1.0,
            reflections: true,
        }
    }

    #[test]
    fn open_sky_sees_a_realistic_number_of_satellites_and_gives_the_configured_sigma() {
        let traj = Trajectory::new(&[[0.0, 0.0, 20.0], [100.0, 0.0, 20.0]], 10.0);
        let t = tracer(Vec::new());
        let gps = [Constellation::Gps];
        let g = GnssTrack::new(&cfg(SkyModel::Map, &gps), &traj, 1.8e9, &t);
        assert_eq!(g.outages, 0);
        // A 24-slot GPS constellation leaves 6-12 satellites above 10 degrees anywhere, any time.
        assert!((6.0..=12.0).contains(&g.mean_sats), "{}", g.mean_sats);
        assert!((g.mean_sigma_h_ratio - 1.0).abs() < 1e-9);
        let both = [Constellation::Gps, Constellation::Galileo];
        let g2 = GnssTrack::new(&cfg(SkyModel::Map, &both), &traj, 1.8e9, &t);
        assert!(
            g2.mean_sats > g.mean_sats + 4.0,
            "{} vs {}",
            g2.mean_sats,
            g.mean_sats
        );
    }

    #[test]
    fn the_open_model_draws_the_white_fixes_of_before_the_sky_model() {
        // Regression guard: `sky = "open"` must keep every earlier replay figure (same seed, same draws:
        // truth + sigma * N(0, 1) per axis, in x, y, z order).
        let traj = Trajectory::new(&[[0.0, 0.0, 20.0], [100.0, 0.0, 20.0]], 10.0);
        let t = tracer(Vec::new());
        let gps = [Constellation::Gps];
        let fixes = GnssTrack::new(&cfg(SkyModel::Open, &gps), &traj, 1.8e9, &t).fixes(7);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7 ^ 0x0006_7355);
        assert_eq!(fixes.len(), 11);
        for (k, f) in fixes.iter().enumerate() {
            let (p, _) = traj.at(k as f64);
            let z: [f64; 3] = [
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
            ];
            assert_eq!(f.t_s, 1.8e9 + k as f64);
            assert_eq!(
                f.pos_m,
                [p[0] + 3.0 * z[0], p[1] + 3.0 * z[1], p[2] + 5.0 * z[2]]
            );
            assert_eq!((f.sigma_h_m, f.sigma_v_m), (3.0, 5.0));
        }
        // The map model under an empty sky reports the configured sigmas too.
        let sky = GnssTrack::new(&cfg(SkyModel::Map, &gps), &traj, 1.8e9, &t).fixes(7);
        assert_eq!(sky.len(), fixes.len());
        for f in &sky {
            assert!((f.sigma_h_m - 3.0).abs() < 1e-9 && (f.sigma_v_m - 5.0).abs() < 1e-9);
        }
    }

    #[test]
    fn sky_covariance_draws_have_the_stated_sigma() {
        let traj = Trajectory::new(&[[0.0, 0.0, 20.0], [20000.0, 0.0, 20.0]], 10.0);
        let t = tracer(Vec::new());
        let gps = [Constellation::Gps];
        let g = GnssTrack::new(&cfg(SkyModel::Map, &gps), &traj, 1.8e9, &t);
        let mut se = 0.0;
        let mut n = 0.0;
        for seed in 0..5 {
            for (f, geo) in g.fixes(seed).iter().zip(&g.fixes) {
                se += (f.pos_m[0] - geo.truth[0]).powi(2) + (f.pos_m[1] - geo.truth[1]).powi(2);
                n += 2.0;
            }
        }
        let sd = (se / n).sqrt();
        assert!((sd - 3.0).abs() < 0.3, "horizontal per-axis sd {sd}");
    }

    #[test]
    fn a_street_canyon_loses_satellites_and_widens_the_fix() {
        // Two 40 m slabs 16 m apart along x: the UAV at 10 m between them sees only a strip of sky.
        let t = tracer(canyon_walls(40.0));
        let traj = Trajectory::new(&[[0.0, 0.0, 10.0], [50.0, 0.0, 10.0]], 5.0);
        let gps = [Constellation::Gps, Constellation::Galileo];
        let open = GnssTrack::new(&cfg(SkyModel::Map, &gps), &traj, 1.8e9, &tracer(Vec::new()));
        let canyon = GnssTrack::new(&cfg(SkyModel::Map, &gps), &traj, 1.8e9, &t);
        assert!(canyon.outages > 0 || canyon.mean_sats < 0.5 * open.mean_sats);
        assert!(
            canyon.outages > 0 || canyon.mean_sigma_h_ratio > 1.5,
            "outages {} ratio {}",
            canyon.outages,
            canyon.mean_sigma_h_ratio
        );
    }

    #[test]
    fn a_street_canyon_tracks_blocked_satellites_on_wall_reflections_and_biases_the_fix() {
        // The canyon of the test above, lower walls (20 m): the UAV at 10 m sees the low satellites across
        // the street only by reflection off the facing wall, whose excess path 2 w cos(el) |cos(az - normal)|
        // for a street w wide is tens of metres.
        let t = tracer(canyon_walls(20.0));
        let traj = Trajectory::new(&[[0.0, 0.0, 10.0], [50.0, 0.0, 10.0]], 5.0);
        let gps = [Constellation::Gps, Constellation::Galileo];
        let mut c = cfg(SkyModel::Map, &gps);
        let with = GnssTrack::new(&c, &traj, 1.8e9, &t);
        c.reflections = false;
        let without = GnssTrack::new(&c, &traj, 1.8e9, &t);
        eprintln!(
            "with: sats {} nlos {} bias rms {} max {}; without: sats {}",
            with.mean_sats,
            with.mean_nlos_sats,
            with.rms_bias_h_m,
            with.max_bias_h_m,
            without.mean_sats
        );
        assert!(with.mean_nlos_sats >= 1.0, "{}", with.mean_nlos_sats);
        assert!((with.mean_sats - without.mean_sats - with.mean_nlos_sats).abs() < 1e-9);
        assert!(with.rms_bias_h_m > 2.0, "{}", with.rms_bias_h_m);
        assert_eq!(without.rms_bias_h_m, 0.0);
        // The bias is across the street (y): the walls run along x.
        let f = with.fixes.iter().find(|g| g.chol.is_some()).unwrap();
        assert!(f.bias[1].abs() > f.bias[0].abs(), "{:?}", f.bias);
    }

    #[test]
    fn reflections_change_nothing_under_an_open_sky() {
        let traj = Trajectory::new(&[[0.0, 0.0, 20.0], [100.0, 0.0, 20.0]], 10.0);
        let t = tracer(Vec::new());
        let gps = [Constellation::Gps];
        let mut c = cfg(SkyModel::Map, &gps);
        let a = GnssTrack::new(&c, &traj, 1.8e9, &t).fixes(3);
        c.reflections = false;
        let b = GnssTrack::new(&c, &traj, 1.8e9, &t).fixes(3);
        assert_eq!(a, b);
    }
}
