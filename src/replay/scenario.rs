//! The replay scenario: the TOML a user writes (serde structs that reject unknown keys) and its one-time
//! validation into typed values: the map, towers, base, flight, grid, thresholds, noise, filter and runs.

use super::gnss::{Constellation, SkyModel};
use crate::error::{Error, Result};
use planner::building::{Building, Material, V3};
use planner::map::{Frame, Map, SkipCounts};
use planner::polygon::Footprint;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The built-in default scenario (the paper's experiment): `scenarios/default.toml`, compiled in.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../scenarios/default.toml");

/// Paper Section V: the AT&T tower's carrier, Hz.
pub const PAPER_CARRIER_HZ: f64 = 1.955e9;
/// The most measurement-level runs accepted: beyond 1000 the means stop moving (their standard error is
/// under 3% of the spread) while the EKF time grows to many minutes.
pub const MAX_RUNS: usize = 1000;
/// The most signal-level runs accepted (each is a full I/Q synthesis and receiver pass).
pub const MAX_SIGNAL_RUNS: usize = 100;
/// Largest `[world]` height or shift sigma accepted, m: a map whose buildings are off by more than this is
/// not a map of the place (and larger draws would carry buildings across the grid).
pub const MAX_WORLD_SIGMA_M: f64 = 100.0;
/// Fastest UAV accepted, m/s: beyond ~40 m/s a multirotor is not what the paper's model describes.
pub const MAX_SPEED_MPS: f64 = 40.0;

/// The scenario file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub map: MapSpec,
    pub towers: Vec<TowerSpec>,
    pub base: BaseSpec,
    pub flight: FlightSpec,
    #[serde(default)]
    pub grid: GridSpec,
    #[serde(default)]
    pub planner: PlannerSpec,
    #[serde(default)]
    pub gnss: GnssSpec,
    /// The EKF's settings (navigator `FilterConfig`; the paper's Table I by default).
    #[serde(default)]
    pub filter: navigator::model::FilterConfig,
    #[serde(default)]
    pub channel: ChannelSpec,
    #[serde(default)]
    pub runs: RunsSpec,
    /// The world flown when it is not the planner's map (absent: the world is the map, exactly).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world: Option<WorldSpec>,
}

/// `[world]`: how the world the UAV flies through differs from the map the planner plans on
/// ([`super::map_error`]). Every key is optional; all zero and no vegetation is the map itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// 1-sigma of each building's height error, m (Gaussian, one draw per building).
    #[serde(default)]
    pub height_sigma_m: f64,
    /// 1-sigma of each building's footprint shift per horizontal axis, m (one draw per building and axis).
    #[serde(default)]
    pub shift_sigma_m: f64,
    /// Probability that a building of the world is absent from the planner's map, in [0, 1).
    #[serde(default)]
    pub missing_fraction: f64,
    /// The map file's vegetation (CityJSON PlantCover, SolitaryVegetationObject) as lossy volumes in the
    /// world's channel (Weissberger's foliage loss).
    #[serde(default = "default_world_vegetation")]
    pub vegetation: bool,
    /// Seed of the world's draws (independent of `runs.seed`).
    #[serde(default = "default_world_seed")]
    pub seed: u64,
}

fn default_world_vegetation() -> bool {
    true
}
fn default_world_seed() -> u64 {
    1
}

/// The buildings: a map file, inline buildings, or both.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    /// A GeoJSON / CityJSON / box-list file; a relative path is taken from the scenario file's folder.
    #[serde(default)]
    pub file: Option<PathBuf>,
    /// ENU origin [lat, lon, alt] for WGS-84 maps (default: the map's centroid at height 0).
    #[serde(default)]
    pub origin: Option<[f64; 3]>,
    /// Material given to every building of `file` (default: what the file says, else brick).
    #[serde(default)]
    pub material: Option<Material>,
    /// CityJSON LoD of `file` to use ("1", "2", "2.2"), as `cellnav plan --lod` (default: each building's
    /// highest).
    #[serde(default)]
    pub lod: Option<String>,
    #[serde(default)]
    pub buildings: Vec<BuildingSpec>,
}

/// One inline building: a box (`min`, `max`) or a footprint extruded from `z_min` to `height`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuildingSpec {
    #[serde(default)]
    pub id: Option<String>,
    #[serde(default)]
    pub min: Option<[f64; 3]>,
    #[serde(default)]
    pub max: Option<[f64; 3]>,
    #[serde(default)]
    pub footprint: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub height: Option<f64>,
    #[serde(default)]
    pub z_min: Option<f64>,
    #[serde(default)]
    pub material: Material,
}

/// One LTE tower.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TowerSpec {
    pub pci: u16,
    /// Local ENU position, m.
    pub position: [f64; 3],
    #[serde(default = "default_n_rb")]
    pub n_rb: u16,
    /// Transmit power relative to the reference, dB.
    #[serde(default)]
    pub power_db: f64,
    /// The tower's own clock offset, s (cancels in the base difference).
    #[serde(default)]
    pub clock_offset_s: f64,
}

fn default_n_rb() -> u16 {
    15
}

/// The base receiver (surveyed, GPS-disciplined).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseSpec {
    pub position: [f64; 3],
    /// Its known clock offset, m (0 for a GPS-disciplined base).
    #[serde(default)]
    pub clock_m: f64,
}

/// Start, target, altitude band, speed, the UAV clock and the navigator's rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightSpec {
    pub start: [f64; 3],
    pub target: [f64; 3],
    /// Altitude band of the grid [min, max], m.
    pub altitude_m: [f64; 2],
    pub speed_mps: f64,
    /// Navigator epochs per second (a divisor of the 100 Hz LTE frame rate).
    #[serde(default = "default_epoch_rate")]
    pub epoch_rate_hz: f64,
    /// UAV clock at the start: bias (m) and drift (m/s).
    #[serde(default = "default_clock_bias")]
    pub clock_bias_m: f64,
    #[serde(default = "default_clock_drift")]
    pub clock_drift_mps: f64,
    /// Seconds the UAV hovers over the start before flying the route (take-off and filter convergence:
    /// the EKF starts from a GNSS fix with its velocity unknown). Both routes hover alike; errors are
    /// graded over the route itself, from the end of the hover.
    #[serde(default = "default_hover")]
    pub hover_s: f64,
    /// Acceleration out of the hover and braking into the target, m/s^2 (0: the speed steps from 0 to
    /// `speed_mps`, which no airframe does and which the EKF's white-noise-acceleration model lags by
    /// metres for seconds, the same on both routes).
    #[serde(default = "default_accel")]
    pub accel_mps2: f64,
}

fn default_hover() -> f64 {
    5.0
}

/// A multirotor's gentle waypoint-mission acceleration, m/s^2 (about 0.2 g; DJI-class UAVs allow 3-5):
/// 12 m/s in 6 s. Within the filter's q = 20 m^2/s^3 (paper Table I) per second of flight.
fn default_accel() -> f64 {
    2.0
}

fn default_epoch_rate() -> f64 {
    10.0
}
fn default_clock_bias() -> f64 {
    1234.5
}
fn default_clock_drift() -> f64 {
    3.0
}

/// The planner's grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    pub resolution_m: f64,
    /// [x0, y0, x1, y1] (default: the map's extent plus `margin_m`).
    #[serde(default)]
    pub bounds_xy: Option<[f64; 4]>,
    #[serde(default = "default_margin")]
    pub margin_m: f64,
}

fn default_margin() -> f64 {
    20.0
}

impl Default for GridSpec {
    fn default() -> Self {
        GridSpec {
            resolution_m: 2.0,
            bounds_xy: None,
            margin_m: default_margin(),
        }
    }
}

/// Where the planner's tau thresholds come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Thresholds {
    /// `calibrate` for the towers' bandwidth and the map's main material at `b_max_m`.
    #[default]
    Calibrated,
    /// `calibrate::traced`: the window fitted to the receiver's bias under the scenario's own traced
    /// channel, predicted by the planner's first-order reflections.
    #[serde(rename = "calibrated_traced")]
    CalibratedTraced,
    /// `tau_max_m` (and `tau_min_m`) as given.
    Fixed,
}

/// The planner's thresholds and switches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSpec {
    pub thresholds: Thresholds,
    pub tau_max_m: f64,
    #[serde(default)]
    pub tau_min_m: Option<f64>,
    /// Paper Table I: b_max = 4 m (the calibration's harmful-bias threshold).
    pub b_max_m: f64,
    pub lambda_bar_m2: f64,
    pub smooth: bool,
    pub exact_tau: bool,
    pub blocked_reflections: bool,
    /// The EKF of the shortest route also drops the towers the table flags (the paper's shortest UAV did not).
    pub table_on_shortest: bool,
}

impl Default for PlannerSpec {
    fn default() -> Self {
        PlannerSpec {
            thresholds: Thresholds::Calibrated,
            tau_max_m: planner::config::TAU_MAX_M,
            tau_min_m: None,
            b_max_m: 4.0,
            lambda_bar_m2: planner::config::LAMBDA_BAR_M2,
            smooth: true,
            exact_tau: false,
            blocked_reflections: false,
            table_on_shortest: false,
        }
    }
}

/// GNSS fixes (`super::gnss`). Missing keys take their defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnssSpec {
    /// Horizontal per-axis and vertical 1-sigma of a fix under open sky, m.
    pub sigma_h_m: f64,
    pub sigma_v_m: f64,
    pub rate_hz: f64,
    /// "open": every fix has the sigmas above (white noise per R_GNSS); "map": the buildings block
    /// satellites and the fix covariance follows the ones left in view (no fix below four).
    pub sky: SkyModel,
    /// The constellations the receiver tracks with `sky = "map"`.
    pub constellations: Vec<Constellation>,
    /// With `sky = "map"`: the walls reflect the satellites' signals too (a blocked satellite seen by
    /// reflection is tracked with its excess path as a bias, a direct one gets its echo's code multipath;
    /// `replay::gnss_code`). false: a blocked satellite is simply lost.
    pub reflections: bool,
}

impl Default for GnssSpec {
    fn default() -> Self {
        GnssSpec {
            sigma_h_m: planner::config::GNSS_SIGMA_H_M,
            sigma_v_m: planner::config::GNSS_SIGMA_V_M,
            rate_hz: 1.0,
            sky: SkyModel::Open,
            constellations: vec![Constellation::Gps],
            reflections: true,
        }
    }
}

/// The physical channel and the signal level's link budget. Unset keys take the richer channel of
/// SPEC section 7 (reflections to order 2 with the ground, UTD diffraction, field polarisation, ITU
/// materials); [`ChannelSpec::first_order`] is the replay's channel before issue 18, kept for comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelSpec {
    pub carrier_hz: f64,
    /// Per-RE SNR of a tower of power 0 dB in free space at `reference_distance_m`, dB.
    pub snr_db_at_reference: f64,
    pub reference_distance_m: f64,
    /// LOS through buildings: absent = fully blocked; else dB per building crossed.
    #[serde(default)]
    pub penetration_loss_db: Option<f64>,
    /// Keep reflections whose own legs are blocked (attenuated like the LOS).
    pub blocked_reflections: bool,
    #[serde(default)]
    pub polarisation: PolarisationSpec,
    /// Highest reflection order of the tracer (ground reflections count), 0..=3.
    #[serde(default = "default_max_order")]
    pub max_order: u8,
    /// First-order UTD diffraction on the buildings' convex edges.
    #[serde(default = "yes")]
    pub diffraction: bool,
    /// The lossy-wedge diffraction coefficient: `luebbers` (default) or `sionna_rt` (field polarisations
    /// only; for comparing with Sionna RT).
    #[serde(default)]
    pub diffraction_coefficients: ::channel::DiffractionCoefficients,
    /// A flat ground reflector (medium-dry ground of ITU-R P.2040, none under buildings) at the map's
    /// lowest building base.
    #[serde(default = "yes")]
    pub ground: bool,
    /// Materials as ITU-R P.2040-3 Table 3 at the carrier (conductivity included) instead of the real
    /// permittivities.
    #[serde(default = "yes")]
    pub itu_materials: bool,
}

/// The default reflection order: SPEC section 7's "to second order".
pub const DEFAULT_MAX_ORDER: u8 = 2;

fn default_max_order() -> u8 {
    DEFAULT_MAX_ORDER
}

fn yes() -> bool {
    true
}

/// The reflection coefficients' polarisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PolarisationSpec {
    Te,
    Tm,
    /// The mean of the TE and TM coefficients' magnitudes per reflection (the first-order channel's).
    Average,
    /// Field vectors through every interaction: vertical transmitter, vertical receiver (the default).
    #[default]
    Vertical,
    /// Field vectors: horizontal transmitter, vertical receiver.
    Horizontal,
    /// Field vectors: +45 deg slant transmitter, vertical receiver.
    Slant45,
}

impl Default for ChannelSpec {
    fn default() -> Self {
        ChannelSpec {
            carrier_hz: PAPER_CARRIER_HZ,
            snr_db_at_reference: 20.0,
            reference_distance_m: 200.0,
            penetration_loss_db: None,
            blocked_reflections: false,
            polarisation: PolarisationSpec::Vertical,
            max_order: DEFAULT_MAX_ORDER,
            diffraction: true,
            diffraction_coefficients: ::channel::DiffractionCoefficients::Luebbers,
            ground: true,
            itu_materials: true,
        }
    }
}

impl ChannelSpec {
    /// Whether this is the first-order channel's physics (whatever the link budget).
    pub fn is_first_order(&self) -> bool {
        *self == self.clone().into_first_order()
    }

    /// The same link budget through the replay's channel before issue 18: first-order specular
    /// reflections with scalar (TE/TM-averaged) coefficients of the planner's own permittivities, no
    /// ground, no diffraction. The report's "first-order channel" row flies it.
    pub fn into_first_order(self) -> Self {
        ChannelSpec {
            polarisation: PolarisationSpec::Average,
            max_order: 1,
            diffraction: false,
            diffraction_coefficients: ::channel::DiffractionCoefficients::Luebbers,
            ground: false,
            itu_materials: false,
            ..self
        }
    }
}

/// How many runs, and the seed of the first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunsSpec {
    /// Measurement-level Monte-Carlo runs (seeds `seed`, `seed + 1`, ...).
    pub monte_carlo: usize,
    /// Signal-level runs (I/Q through the receiver).
    pub signal: usize,
    pub seed: u64,
}

impl Default for RunsSpec {
    fn default() -> Self {
        RunsSpec {
            monte_carlo: 20,
            signal: 1,
            seed: 1,
        }
    }
}

/// A validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub file: ScenarioFile,
    pub map: Map,
    pub towers: Vec<planner::table::Transmitter>,
    pub bounds: [f64; 6],
    pub model: navigator::model::Model,
    /// The world flown when `[world]` is given (else the world is `map`).
    pub world: Option<super::map_error::PerturbedWorld>,
}

fn bad(key: &str, what: impl std::fmt::Display) -> Error {
    Error::Invalid(format!("scenario key `{key}`: {what}"))
}

fn finite3(key: &str, p: [f64; 3]) -> Result<V3> {
    if p.iter().all(|v| v.is_finite()) {
        Ok(p)
    } else {
        Err(bad(key, format!("{p:?} is not finite")))
    }
}

fn positive(key: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(bad(key, format!("{v} must be a positive finite number")))
    }
}

/// Parses scenario TOML; `origin` names it in errors. Unknown keys and wrong types name the key, on one line.
pub fn parse(text: &str, origin: &str) -> Result<ScenarioFile> {
    toml::from_str::<ScenarioFile>(text).map_err(|e| {
        let msg = e.message().replace('\n', " ");
        let at = e
            .span()
            .map(|s| {
                let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
                format!(" (line {line})")
            })
            .unwrap_or_default();
        Error::Invalid(format!("{origin}{at}: {msg}"))
    })
}

fn inline_building(i: usize, b: &BuildingSpec) -> Result<Building> {
    let key = format!("map.buildings[{i}]");
    let (ring, z0, z1) = match (&b.min, &b.max, &b.footprint) {
        (Some(lo), Some(hi), None) => {
            let ok = (0..3).all(|k| lo[k].is_finite() && hi[k].is_finite() && hi[k] > lo[k]);
            if !ok {
                return Err(bad(&key, "needs finite min < max on every axis"));
            }
            (
                vec![
                    [lo[0], lo[1]],
                    [hi[0], lo[1]],
                    [hi[0], hi[1]],
                    [lo[0], hi[1]],
                ],
                lo[2],
                hi[2],
            )
        }
        (None, None, Some(fp)) => {
            let h = b
                .height
                .ok_or_else(|| bad(&key, "a footprint needs `height`"))?;
            let z0 = b.z_min.unwrap_or(0.0);
            if !(h.is_finite() && z0.is_finite() && h > z0) {
                return Err(bad(&key, "needs finite height > z_min"));
            }
            (fp.clone(), z0, h)
        }
        _ => {
            return Err(bad(
                &key,
                "give either `min` and `max` (a box) or `footprint` and `height`",
            ))
        }
    };
    let footprint =
        Footprint::new(vec![ring]).map_err(|e| bad(&key, format!("bad footprint: {e:?}")))?;
    Ok(Building {
        id: b.id.clone().unwrap_or_else(|| format!("b{i}")),
        footprint,
        z_min: z0,
        z_max: z1,
        material: b.material,
        shape: planner::building::Shape::Prism,
    })
}

/// Loads the map of a scenario whose file lives in `dir`.
fn load_map(spec: &MapSpec, dir: &Path) -> Result<Map> {
    let mut map = match &spec.file {
        Some(f) => {
            let path = if f.is_absolute() {
                f.clone()
            } else {
                dir.join(f)
            };
            let origin = match spec.origin {
                Some([lat, lon, alt]) => {
                    if !(lat.abs() <= 90.0 && lon.abs() <= 180.0 && alt.is_finite()) {
                        return Err(bad(
                            "map.origin",
                            "latitude must be within +-90 and longitude within +-180",
                        ));
                    }
                    Some(geodesy::Geodetic {
                        lat_deg: lat,
                        lon_deg: lon,
                        alt_m: alt,
                    })
                }
                None => None,
            };
            let opts = planner::map::LoadOptions {
                origin,
                lod: spec.lod.clone(),
            };
            let mut m = Map::load_with(&path, &opts)
                .map_err(|e| Error::Invalid(format!("scenario key `map.file`: {e}")))?;
            if let Some(mat) = spec.material {
                for b in &mut m.buildings {
                    b.material = mat;
                }
            }
            m
        }
        None => Map {
            buildings: Vec::new(),
            frame: Frame::Local,
            skipped: SkipCounts::default(),
        },
    };
    for (i, b) in spec.buildings.iter().enumerate() {
        map.buildings.push(inline_building(i, b)?);
    }
    if map.buildings.is_empty() {
        return Err(bad(
            "map",
            "no building: give `file` or `[[map.buildings]]`",
        ));
    }
    Ok(map)
}

fn describe(p: V3) -> String {
    format!("({:.1}, {:.1}, {:.1})", p[0], p[1], p[2])
}

/// Validates `[world]` and builds the planner's map and the world from the scenario's `map`; the towers
/// and the base must stand outside every building of the world too.
fn world_of(
    file: &ScenarioFile,
    w: &WorldSpec,
    map: Map,
    dir: &Path,
) -> Result<(Map, super::map_error::PerturbedWorld)> {
    for (key, v) in [
        ("world.height_sigma_m", w.height_sigma_m),
        ("world.shift_sigma_m", w.shift_sigma_m),
    ] {
        if !(v.is_finite() && (0.0..=MAX_WORLD_SIGMA_M).contains(&v)) {
            return Err(bad(
                key,
                format!("{v} must be a number from 0 to {MAX_WORLD_SIGMA_M} m"),
            ));
        }
    }
    if !(w.missing_fraction.is_finite() && (0.0..1.0).contains(&w.missing_fraction)) {
        return Err(bad(
            "world.missing_fraction",
            format!("{} must be in [0, 1)", w.missing_fraction),
        ));
    }
    let map_file = file.map.file.as_ref().map(|f| {
        if f.is_absolute() {
            f.clone()
        } else {
            dir.join(f)
        }
    });
    let (planner_map, world) = super::map_error::build(&map, w, map_file.as_deref())?;
    if !world.vegetation.is_empty() {
        ::channel::Vegetation::check_carrier(file.channel.carrier_hz).map_err(|e| {
            bad(
                "channel.carrier_hz",
                format!("with [world] vegetation: {e}"),
            )
        })?;
    }
    let mut points: Vec<(String, V3)> = file
        .towers
        .iter()
        .map(|t| (format!("tower PCI {}", t.pci), t.position))
        .collect();
    points.push(("the base".into(), file.base.position));
    for (what, p) in points {
        if let Some(b) = world.map.building_at(p) {
            return Err(bad(
                "world.seed",
                format!(
                    "{}: the perturbed world puts {what} at {} inside building {} (another seed or a smaller \
                     world.shift_sigma_m / world.height_sigma_m)",
                    w.seed,
                    describe(p),
                    world.map.buildings[b].id
                ),
            ));
        }
    }
    Ok((planner_map, world))
}

/// `[[towers]]`: 1 to MAX_TOWERS, distinct valid PCIs, standard bandwidths, sane power and clock, none
/// inside a building.
fn validate_towers(specs: &[TowerSpec], map: &Map) -> Result<Vec<planner::table::Transmitter>> {
    if specs.is_empty() || specs.len() > planner::table::MAX_TOWERS {
        return Err(bad(
            "towers",
            format!(
                "{} towers; need 1 to {}",
                specs.len(),
                planner::table::MAX_TOWERS
            ),
        ));
    }
    let mut towers = Vec::new();
    for (i, t) in specs.iter().enumerate() {
        let key = format!("towers[{i}]");
        let pos = finite3(&format!("{key}.position"), t.position)?;
        if t.pci > receiver::synth::config::MAX_PCI {
            return Err(bad(
                &format!("{key}.pci"),
                format!("{} is above 503", t.pci),
            ));
        }
        if towers
            .iter()
            .any(|x: &planner::table::Transmitter| x.pci == t.pci)
        {
            return Err(bad(
                &format!("{key}.pci"),
                format!("PCI {} appears twice", t.pci),
            ));
        }
        if !receiver::lte::numerology::STANDARD_N_RB.contains(&t.n_rb) {
            return Err(bad(
                &format!("{key}.n_rb"),
                format!("{} is not one of 6, 15, 25, 50, 75, 100", t.n_rb),
            ));
        }
        if !(t.power_db.is_finite() && t.power_db.abs() <= 60.0) {
            return Err(bad(&format!("{key}.power_db"), "must be within +-60 dB"));
        }
        if !(t.clock_offset_s.is_finite() && (0.0..1e-3).contains(&t.clock_offset_s)) {
            return Err(bad(
                &format!("{key}.clock_offset_s"),
                "must be in [0, 1 ms)",
            ));
        }
        if let Some(b) = map.building_at(pos) {
            return Err(bad(
                &format!("{key}.position"),
                format!(
                    "tower PCI {} at {} is inside building {}",
                    t.pci,
                    describe(pos),
                    map.buildings[b].id
                ),
            ));
        }
        towers.push(planner::table::Transmitter { pci: t.pci, pos });
    }
    Ok(towers)
}

/// `[base]`: a finite position outside every building and a finite clock.
fn validate_base(base: &BaseSpec, map: &Map) -> Result<()> {
    let pos = finite3("base.position", base.position)?;
    if let Some(b) = map.building_at(pos) {
        return Err(bad(
            "base.position",
            format!(
                "{} is inside building {}",
                describe(pos),
                map.buildings[b].id
            ),
        ));
    }
    if !base.clock_m.is_finite() {
        return Err(bad("base.clock_m", "must be finite"));
    }
    Ok(())
}

/// `[flight]`: returns (start, target, epoch rate in Hz).
fn validate_flight(f: &FlightSpec) -> Result<(V3, V3, f64)> {
    let start = finite3("flight.start", f.start)?;
    let target = finite3("flight.target", f.target)?;
    positive("flight.speed_mps", f.speed_mps)?;
    if !(f.accel_mps2.is_finite() && (0.0..=50.0).contains(&f.accel_mps2)) {
        return Err(bad(
            "flight.accel_mps2",
            "must be between 0 and 50 m/s^2 (0: no ramp)",
        ));
    }
    if !(f.hover_s.is_finite() && (0.0..=600.0).contains(&f.hover_s)) {
        return Err(bad("flight.hover_s", "must be between 0 and 600 s"));
    }
    if f.speed_mps > MAX_SPEED_MPS {
        return Err(bad(
            "flight.speed_mps",
            format!("above {MAX_SPEED_MPS} m/s"),
        ));
    }
    let rate = positive("flight.epoch_rate_hz", f.epoch_rate_hz)?;
    let frames = 100.0 / rate;
    if (frames - frames.round()).abs() > 1e-9 || frames < 1.0 {
        return Err(bad(
            "flight.epoch_rate_hz",
            format!("{rate} Hz must divide the 100 Hz LTE frame rate (100, 50, 20, 10, 5, 1, ...)"),
        ));
    }
    if !(f.clock_bias_m.is_finite() && f.clock_drift_mps.is_finite()) {
        return Err(bad("flight.clock_bias_m", "clock values must be finite"));
    }
    if f.clock_bias_m.abs() > 1.0e5 || f.clock_drift_mps.abs() > 300.0 {
        return Err(bad(
            "flight.clock_bias_m",
            "bias beyond +-100 km or drift beyond +-300 m/s (1 ppm) is not a GPS-disciplined receiver",
        ));
    }
    let [alo, ahi] = f.altitude_m;
    if !(alo.is_finite() && ahi.is_finite() && ahi > alo && alo >= 0.0) {
        return Err(bad("flight.altitude_m", "needs 0 <= min < max"));
    }
    Ok((start, target, rate))
}

/// `[grid]`: the planning volume [x0, y0, z0, x1, y1, z1], from `bounds_xy` or the map's extent plus
/// the margin, over the flight's altitude band.
fn grid_bounds(g: &GridSpec, map: &Map, [alo, ahi]: [f64; 2]) -> Result<[f64; 6]> {
    positive("grid.resolution_m", g.resolution_m)?;
    let xy = match g.bounds_xy {
        Some(b) => {
            if !(b.iter().all(|v| v.is_finite()) && b[2] > b[0] && b[3] > b[1]) {
                return Err(bad("grid.bounds_xy", "needs finite x0 < x1 and y0 < y1"));
            }
            b
        }
        None => {
            let m = g.margin_m;
            if !(m.is_finite() && m >= 0.0) {
                return Err(bad("grid.margin_m", "must be >= 0"));
            }
            let e = map.extent();
            [e[0] - m, e[1] - m, e[3] + m, e[4] + m]
        }
    };
    Ok([xy[0], xy[1], alo, xy[2], xy[3], ahi])
}

/// A flight end point inside the grid and outside every building.
fn check_endpoint(key: &str, p: V3, bounds: &[f64; 6], map: &Map) -> Result<()> {
    let inside = p[0] >= bounds[0]
        && p[0] <= bounds[3]
        && p[1] >= bounds[1]
        && p[1] <= bounds[4]
        && p[2] >= bounds[2]
        && p[2] <= bounds[5];
    if !inside {
        return Err(bad(
            key,
            format!(
                "{} is outside the map's grid {} .. {} (map extent plus grid.margin_m, altitude band)",
                describe(p),
                describe([bounds[0], bounds[1], bounds[2]]),
                describe([bounds[3], bounds[4], bounds[5]])
            ),
        ));
    }
    if let Some(b) = map.building_at(p) {
        return Err(bad(
            key,
            format!("{} is inside building {}", describe(p), map.buildings[b].id),
        ));
    }
    Ok(())
}

/// `[planner]`: positive thresholds, tau_min below tau_max.
fn validate_planner(p: &PlannerSpec) -> Result<()> {
    positive("planner.tau_max_m", p.tau_max_m)?;
    positive("planner.b_max_m", p.b_max_m)?;
    positive("planner.lambda_bar_m2", p.lambda_bar_m2)?;
    if let Some(t) = p.tau_min_m {
        if !(t.is_finite() && t >= 0.0 && t < p.tau_max_m) {
            return Err(bad("planner.tau_min_m", "must be in [0, tau_max_m)"));
        }
    }
    Ok(())
}

/// `[gnss]`: positive sigmas, a rate that divides the epoch rate, constellations for the map sky.
fn validate_gnss(gn: &GnssSpec, epoch_rate_hz: f64) -> Result<()> {
    positive("gnss.sigma_h_m", gn.sigma_h_m)?;
    positive("gnss.sigma_v_m", gn.sigma_v_m)?;
    let gr = positive("gnss.rate_hz", gn.rate_hz)?;
    if gn.sky == SkyModel::Map && gn.constellations.is_empty() {
        return Err(bad(
            "gnss.constellations",
            "sky = \"map\" needs at least one constellation (gps, galileo)",
        ));
    }
    let per = epoch_rate_hz / gr;
    if (per - per.round()).abs() > 1e-9 || per < 1.0 {
        return Err(bad(
            "gnss.rate_hz",
            format!("{gr} Hz must divide flight.epoch_rate_hz ({epoch_rate_hz} Hz)"),
        ));
    }
    Ok(())
}

/// `[channel]`: carrier, reference, SNR, reflection order and penetration loss in range.
fn validate_channel(c: &ChannelSpec) -> Result<()> {
    positive("channel.carrier_hz", c.carrier_hz)?;
    positive("channel.reference_distance_m", c.reference_distance_m)?;
    if !(c.snr_db_at_reference.is_finite() && c.snr_db_at_reference.abs() <= 80.0) {
        return Err(bad("channel.snr_db_at_reference", "must be within +-80 dB"));
    }
    if c.max_order as usize > ::channel::MAX_ORDER {
        return Err(bad(
            "channel.max_order",
            format!(
                "{} is above the maximum {}",
                c.max_order,
                ::channel::MAX_ORDER
            ),
        ));
    }
    if let Some(l) = c.penetration_loss_db {
        if !(l.is_finite() && l >= 0.0) {
            return Err(bad("channel.penetration_loss_db", "must be >= 0 dB"));
        }
    }
    Ok(())
}

/// `[runs]`: within the caps, at least one run.
fn validate_runs(r: &RunsSpec) -> Result<()> {
    if r.monte_carlo > MAX_RUNS {
        return Err(bad("runs.monte_carlo", format!("at most {MAX_RUNS}")));
    }
    if r.signal > MAX_SIGNAL_RUNS {
        return Err(bad("runs.signal", format!("at most {MAX_SIGNAL_RUNS}")));
    }
    if r.monte_carlo + r.signal == 0 {
        return Err(bad("runs", "at least one run (monte_carlo or signal)"));
    }
    Ok(())
}

impl Scenario {
    /// Validates a parsed scenario whose relative paths are taken from `dir`. Tables are checked in
    /// file order, so the first error reported is the first bad key a reader meets.
    pub fn from_file(file: ScenarioFile, dir: &Path) -> Result<Scenario> {
        let map = load_map(&file.map, dir)?;
        let towers = validate_towers(&file.towers, &map)?;
        validate_base(&file.base, &map)?;
        let (start, target, rate) = validate_flight(&file.flight)?;
        let bounds = grid_bounds(&file.grid, &map, file.flight.altitude_m)?;
        for (key, p) in [("flight.start", start), ("flight.target", target)] {
            check_endpoint(key, p, &bounds, &map)?;
        }
        validate_planner(&file.planner)?;
        validate_gnss(&file.gnss, rate)?;
        validate_channel(&file.channel)?;
        validate_runs(&file.runs)?;
        let model = file
            .filter
            .validate()
            .map_err(|e| Error::Invalid(format!("scenario table `filter`: {e}")))?;
        let (map, world) = match &file.world {
            None => (map, None),
            Some(w) => {
                let (planner_map, world) = world_of(&file, w, map, dir)?;
                (planner_map, Some(world))
            }
        };
        Ok(Scenario {
            file,
            map,
            towers,
            bounds,
            model,
            world,
        })
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Scenario> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file = parse(&text, &path.display().to_string())?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Scenario::from_file(file, dir)
    }

    /// The built-in default scenario (its map is inline, so no folder is needed).
    pub fn builtin_default() -> Result<Scenario> {
        let file = parse(DEFAULT_SCENARIO_TOML, "built-in default scenario")?;
        Scenario::from_file(file, Path::new("."))
    }

    /// The effective scenario as TOML (every default filled in).
    pub fn effective_toml(&self) -> String {
        toml::to_string_pretty(&self.file).unwrap_or_else(|e| format!("# not serialisable: {e}\n"))
    }

    /// The carrier wavelength, m.
    pub fn wavelength_m(&self) -> f64 {
        numerics::SPEED_OF_LIGHT_M_S / self.file.channel.carrier_hz
    }
}
