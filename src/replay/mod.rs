//! The scenario replay: plans, flies the shortest and the planned route through a simulated city at
//! signal level (and at measurement level for Monte-Carlo runs), and compares their position errors.
//!
//! [`run`] is the whole job: thresholds (calibrated or fixed) -> plan -> the physical channel from the map
//! (ray tracer) -> measurement-level runs over seeds -> signal-level runs (I/Q through the receiver) ->
//! an [`Outcome`] that [`report`] writes as report.json, report.md and the plots.

pub mod calibrate;
pub mod channel;
pub mod figures;
pub mod flight;
pub mod gnss;
pub mod gnss_code;
pub mod link_state;
pub mod map_error;
pub mod measurement;
pub mod report;
pub mod scenario;
pub mod score;
pub mod signal;
pub mod world;

use crate::error::{Error, Result};
use ::channel::{Polarimetry, Polarisation, RayOptions, RayTracer, TxPolarisation};
use flight::{ClockTrack, Trajectory, FRAME_S};
use measurement::{Link, TowerRadio};
use navigator::accuracy::{Accuracy, EpochError};
use navigator::track::TrackRow;
use planner::building::V3;
use planner::config::{Algorithm, MultipathMode, PlannerConfig};
use rayon::prelude::*;
use scenario::{PolarisationSpec, Scenario, Thresholds};
use score::{score, truth_track, RunInputs, RunScore};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// UNIX time of every flight's start, whole seconds (2026-12-01T12:00:00Z): frames align to it.
pub const T0_UNIX_S: i64 = 1_796_126_400;
/// Capture beyond the flight's end, s: the tracker's last frame and the acquisition's margin.
const CAPTURE_TAIL_S: f64 = 0.2;
/// Table rows farther than this from both routes are not handed to the EKF, m: its lookup radius (10 m)
/// plus a margin for the estimate's error.
const TABLE_CORRIDOR_M: f64 = 30.0;
/// Seeds of signal-level runs start here above the scenario's seed, so they never repeat a
/// measurement-level run's noise.
const SIGNAL_SEED_OFFSET: u64 = 1_000_000;

/// Which route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Route {
    Shortest,
    Planned,
}

impl Route {
    pub const BOTH: [Route; 2] = [Route::Shortest, Route::Planned];
    pub fn name(self) -> &'static str {
        match self {
            Route::Shortest => "shortest",
            Route::Planned => "planned",
        }
    }
}

/// Overrides from the command line.
#[derive(Debug, Clone, Default)]
pub struct Options {
    pub monte_carlo: Option<usize>,
    pub signal: Option<usize>,
    /// Also fly the measurement-level runs under Table I's printed clock PSDs (the sensitivity row of
    /// report.md), unless the scenario's clock is that one.
    pub table_i_clock: bool,
    /// Also fly the measurement-level runs through the first-order channel
    /// ([`scenario::ChannelSpec::into_first_order`], the replay's channel before issue 18; the second
    /// sensitivity row of report.md), unless the scenario's channel is that one.
    pub first_order_channel: bool,
    /// The first seed (overrides runs.seed).
    pub seed: Option<u64>,
}

/// Progress reports: (stage, runs finished, runs in all levels).
pub type Progress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// The planner's tau thresholds actually used, and where they came from.
#[derive(Debug, Clone, Serialize)]
pub struct ThresholdsUsed {
    pub source: &'static str,
    pub tau_min_m: Option<f64>,
    pub tau_max_m: f64,
    pub calibration: Option<serde_json::Value>,
}

/// One graded run of one route.
#[derive(Debug, Clone, Serialize)]
pub struct RouteRun {
    pub seed: u64,
    pub accuracy: Accuracy,
    /// Differential pseudorange error (measured minus true range difference and clock), per epoch used.
    pub drho_error: ErrorStats,
    pub towers_used: usize,
    pub towers_excluded: usize,
    /// Towers the table flagged but the filter used: consistent with the unflagged ones within b_max.
    pub towers_reinstated: usize,
    pub towers_rejected: usize,
    #[serde(skip)]
    pub errors: Vec<EpochError>,
}

/// Mean, RMS and largest absolute value of a set of errors.
#[derive(Debug, Clone, Copy, Serialize, Default, PartialEq)]
pub struct ErrorStats {
    pub count: usize,
    pub mean_m: f64,
    pub rms_m: f64,
    pub max_abs_m: f64,
}

impl ErrorStats {
    pub fn of(v: &[f64]) -> ErrorStats {
        if v.is_empty() {
            return ErrorStats::default();
        }
        let n = v.len() as f64;
        ErrorStats {
            count: v.len(),
            mean_m: v.iter().sum::<f64>() / n,
            rms_m: (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
            max_abs_m: v.iter().fold(0.0f64, |m, x| m.max(x.abs())),
        }
    }
}

/// A route: its waypoints and the runs at both levels.
#[derive(Debug, Clone, Serialize)]
pub struct RouteOutcome {
    pub route: Route,
    pub length_m: f64,
    pub waypoints: Vec<V3>,
    pub duration_s: f64,
    pub measurement: Vec<RouteRun>,
    /// Measurement level, same seeds, under Table I's printed clock PSDs (empty when not run).
    pub table_i_clock: Vec<RouteRun>,
    /// Measurement level, same seeds, through the first-order channel (empty when not run).
    pub first_order_channel: Vec<RouteRun>,
    pub signal: Vec<RouteRun>,
    /// Epochs of the measurement-level channel track at which a tower was not received, per tower.
    pub epochs: usize,
    pub unseen_epochs: Vec<usize>,
    /// Signal level: the PCIs acquisition found (first signal run).
    pub acquired: Vec<u16>,
    /// The GNSS sky along the route.
    pub gnss: GnssSummary,
    /// The measurement level's channel along the route (seed-independent).
    #[serde(skip)]
    pub track: measurement::ChannelTrack,
    /// The towers' state as the receiver meets it, per epoch of `track`.
    #[serde(skip)]
    pub states: Vec<link_state::LinkState>,
}

/// What the GNSS receiver saw along a route (`[gnss] sky`).
#[derive(Debug, Clone, Serialize)]
pub struct GnssSummary {
    pub sky: gnss::SkyModel,
    pub fixes: usize,
    /// Fixes withheld: fewer than four satellites in view, or PDOP above [`gnss::MAX_PDOP`].
    pub outages: usize,
    /// Satellites used per fix (sky = "map"; null in open sky).
    pub mean_satellites: Option<f64>,
    pub min_satellites: Option<usize>,
    /// Mean horizontal sigma of the fixes over the open-sky one.
    pub mean_sigma_h_ratio: f64,
    /// Satellites per fix tracked on a wall reflection only (sky = "map" with reflections).
    pub mean_nlos_satellites: Option<f64>,
    /// Horizontal position error of the fixes from reflections alone, RMS and maximum, m.
    pub reflection_error_h_rms_m: Option<f64>,
    pub reflection_error_h_max_m: Option<f64>,
}

impl GnssSummary {
    fn of(sky: gnss::SkyModel, g: &gnss::GnssTrack) -> GnssSummary {
        let map = sky == gnss::SkyModel::Map;
        GnssSummary {
            sky,
            fixes: g.len() - g.outages,
            outages: g.outages,
            mean_satellites: map.then_some(g.mean_sats),
            min_satellites: map.then_some(g.min_sats),
            mean_sigma_h_ratio: g.mean_sigma_h_ratio,
            mean_nlos_satellites: map.then_some(g.mean_nlos_sats),
            reflection_error_h_rms_m: map.then_some(g.rms_bias_h_m),
            reflection_error_h_max_m: map.then_some(g.max_bias_h_m),
        }
    }
}

/// Timings, s.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    pub thresholds: f64,
    pub plan: f64,
    pub channel_tracks: f64,
    pub measurement_runs: f64,
    /// The measurement-level runs under Table I's printed clock.
    pub table_i_clock_runs: f64,
    /// The first-order channel's world, channel tracks and measurement-level runs.
    pub first_order_channel_runs: f64,
    pub signal_runs: f64,
    /// Samples synthesised and received per second of wall time (all captures of the signal level).
    pub signal_samples_per_s: f64,
    pub signal_samples: u64,
    /// Thread time of the signal level's captures by phase (summed over threads, so it can exceed the
    /// wall time `signal_runs`).
    pub signal_phases: signal::PhaseTimes,
    pub total: f64,
}

/// Everything a replay found.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub scenario: Scenario,
    pub thresholds: ThresholdsUsed,
    pub planner_config: PlannerConfig,
    pub plan: planner::planner::Plan,
    pub routes: Vec<RouteOutcome>,
    pub timings: Timings,
}

fn polarimetry(p: PolarisationSpec) -> Polarimetry {
    match p {
        PolarisationSpec::Te => Polarimetry::Scalar(Polarisation::Te),
        PolarisationSpec::Tm => Polarimetry::Scalar(Polarisation::Tm),
        PolarisationSpec::Average => Polarimetry::Scalar(Polarisation::Average),
        PolarisationSpec::Vertical => Polarimetry::Field(TxPolarisation::Vertical),
        PolarisationSpec::Horizontal => Polarimetry::Field(TxPolarisation::Horizontal),
        PolarisationSpec::Slant45 => Polarimetry::Field(TxPolarisation::Slant45),
    }
}

/// The material most buildings have (the calibration's material).
fn main_material(s: &Scenario) -> planner::building::Material {
    use planner::building::Material;
    let all = [
        Material::Brick,
        Material::Concrete,
        Material::Glass,
        Material::Wood,
        Material::Metal,
    ];
    all.into_iter()
        .max_by_key(|m| s.map.buildings.iter().filter(|b| b.material == *m).count())
        .unwrap_or_default()
}

fn thresholds(s: &Scenario) -> Result<ThresholdsUsed> {
    let p = &s.file.planner;
    match p.thresholds {
        Thresholds::Fixed => Ok(ThresholdsUsed {
            source: "fixed",
            tau_min_m: p.tau_min_m,
            tau_max_m: p.tau_max_m,
            calibration: None,
        }),
        Thresholds::Calibrated => {
            let cal = calibrate::calibrate(&synthetic_config(s))?;
            Ok(ThresholdsUsed {
                source: "calibrated",
                tau_min_m: Some(cal.tau_min_m).filter(|t| *t > 0.0),
                tau_max_m: cal.tau_max_m,
                calibration: serde_json::to_value(&cal).ok(),
            })
        }
        Thresholds::CalibratedTraced => {
            let cal = calibrate::traced::calibrate_traced(
                s,
                &calibrate::traced::TracedConfig {
                    seed: s.file.runs.seed,
                    ..calibrate::traced::TracedConfig::default()
                },
            )?;
            if !cal.window_found {
                // Nothing harmful in the map's own LOS pairs (e.g. a world whose planner map lost the
                // reflecting buildings): nothing to fit, so the planner keeps the receiver's envelope.
                let syn = calibrate::calibrate(&synthetic_config(s))?;
                return Ok(ThresholdsUsed {
                    source: "calibrated_traced_no_harmful_pair_synthetic",
                    tau_min_m: Some(syn.tau_min_m).filter(|t| *t > 0.0),
                    tau_max_m: syn.tau_max_m,
                    calibration: serde_json::to_value(&cal).ok(),
                });
            }
            Ok(ThresholdsUsed {
                source: "calibrated_traced",
                tau_min_m: Some(cal.tau_min_m).filter(|t| *t > 0.0),
                tau_max_m: cal.tau_max_m,
                calibration: serde_json::to_value(&cal).ok(),
            })
        }
    }
}

/// The synthetic calibration `thresholds = "calibrated"` runs for `s`: the narrowest tower bandwidth (it
/// has the widest harmful interval, which bounds the others'), the map's main material, the planner's
/// b_max, the runs' seed.
pub fn synthetic_config(s: &Scenario) -> calibrate::CalibrateConfig {
    let n_rb = s.file.towers.iter().map(|t| t.n_rb).min().unwrap_or(15);
    calibrate::CalibrateConfig {
        n_rb,
        material: main_material(s),
        b_max_m: s.file.planner.b_max_m,
        seed: s.file.runs.seed,
        ..calibrate::CalibrateConfig::default()
    }
}

fn planner_config(s: &Scenario, th: &ThresholdsUsed) -> Result<PlannerConfig> {
    let p = &s.file.planner;
    let cfg = PlannerConfig {
        tau_max_m: th.tau_max_m,
        tau_min_m: th.tau_min_m,
        multipath: if p.exact_tau {
            MultipathMode::HullExact
        } else {
            MultipathMode::Hull
        },
        blocked_reflections: p.blocked_reflections,
        lambda_bar_m2: p.lambda_bar_m2,
        gnss_sigma_h_m: s.file.gnss.sigma_h_m,
        gnss_sigma_v_m: s.file.gnss.sigma_v_m,
        sigma_cell2_m2: s.file.filter.sigma_cell2_m2,
        algorithm: Algorithm::Astar,
        smooth: p.smooth,
    };
    cfg.validate()
        .map_err(|e| Error::Invalid(format!("scenario table `planner`: {e}")))?;
    Ok(cfg)
}

/// The shortest route flown: the unconstrained grid path, string-pulled through free space when the
/// planned one is smoothed too (so both are flown the same way).
fn shortest_route(s: &Scenario, plan: &planner::planner::Plan) -> Vec<V3> {
    if !s.file.planner.smooth {
        return plan.shortest.clone();
    }
    let t = &plan.table;
    let free: Vec<bool> = (0..t.grid.len()).map(|i| t.is_free(i)).collect();
    let index = planner::index::BuildingIndex::new(&s.map.buildings);
    planner::planner::smooth(&plan.shortest, t, &free, &s.map, &index)
}

fn seg_dist(p: V3, a: V3, b: V3) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let l2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let f = if l2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1] + (p[2] - a[2]) * d[2]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    flight::dist(p, [a[0] + f * d[0], a[1] + f * d[1], a[2] + f * d[2]])
}

/// The planner's table as the EKF uses it: the free grid points near either route with their flags, and
/// the b_max the flags were computed for (the filter re-admits a flagged tower consistent within it).
fn nav_table(
    plan: &planner::planner::Plan,
    routes: &[&[V3]],
    b_max_m: f64,
) -> navigator::table::RowTable {
    let t = &plan.table;
    let pcis: Vec<u16> = t.towers.iter().map(|x| x.pci).collect();
    let near = |p: V3| {
        routes.iter().any(|r| {
            r.windows(2)
                .any(|w| seg_dist(p, w[0], w[1]) <= TABLE_CORRIDOR_M)
                || (r.len() == 1 && flight::dist(p, r[0]) <= TABLE_CORRIDOR_M)
        })
    };
    let rows = (0..t.grid.len())
        .filter(|&i| t.is_free(i))
        .filter_map(|i| {
            let p = t.grid.point(i);
            if !near(p) {
                return None;
            }
            let f = t.nlos(i) | t.multipath(i);
            Some(navigator::table::TableRow {
                pos_m: p,
                flagged: (0..pcis.len())
                    .filter(|m| f & (1 << m) != 0)
                    .map(|m| pcis[m])
                    .collect(),
            })
        })
        .collect();
    navigator::table::RowTable::new(rows, pcis).with_bias_bound(b_max_m)
}

/// The scenario's towers as the channel and the receiver see them.
pub fn radios(s: &Scenario) -> Vec<TowerRadio> {
    s.file
        .towers
        .iter()
        .map(|t| TowerRadio {
            pci: t.pci,
            pos: t.position,
            n_rb: t.n_rb,
            power_db: t.power_db,
            clock_offset_s: t.clock_offset_s,
        })
        .collect()
}

/// The UAV clock of a seed over `frames` frames.
fn clock(s: &Scenario, psd: ClockPsd, frames: usize, seed: u64) -> ClockTrack {
    let f = &s.file.flight;
    ClockTrack::new(
        frames,
        f.clock_bias_m,
        f.clock_drift_mps,
        psd.s_wdt_s,
        psd.s_wdtdot_per_s,
        seed,
    )
}

/// Differential pseudorange errors of the rows: `(rho_u - rho_b) - (|r - r_m| - |b - r_m| + c dt)`.
fn drho_errors(
    uav: &[TrackRow],
    base: &[TrackRow],
    towers: &[TowerRadio],
    traj: &Trajectory,
    clock: &ClockTrack,
    base_m: V3,
    base_clock_m: f64,
) -> Vec<f64> {
    let (paired, _) = navigator::pairing::pair(uav, base);
    paired
        .iter()
        .filter_map(|p| {
            let tw = towers.iter().find(|t| t.pci == p.pci)?;
            let t = p.t_s - T0_UNIX_S as f64;
            let r = traj.at(t).0;
            let truth =
                flight::dist(r, tw.pos) - flight::dist(base_m, tw.pos) + clock.at(t) - base_clock_m;
            Some(navigator::track::wrap_range_m(p.drho_m - truth))
        })
        .collect()
}

/// Keeps the rows of the frames on the navigator's epoch grid (every `per` frames from the start).
fn decimate(rows: Vec<TrackRow>, per: i64) -> Vec<TrackRow> {
    rows.into_iter()
        .filter(|r| {
            let k = ((r.t_s - T0_UNIX_S as f64) / FRAME_S).round() as i64;
            k.rem_euclid(per) == 0
        })
        .collect()
}

#[derive(Clone)]
struct RouteSetup {
    route: Route,
    traj: Arc<Trajectory>,
    truth: Vec<(f64, [f64; 3])>,
    table: Option<Arc<navigator::table::RowTable>>,
}

/// The simulated world a replay flies through: the ray-traced channel, the towers and the base.
struct World {
    tracer: Arc<RayTracer>,
    /// First-order tracer of the GNSS sky view.
    gnss_tracer: RayTracer,
    towers: Vec<TowerRadio>,
    nav_towers: Vec<navigator::navigate::TowerPosition>,
    link: Link,
    base_m: V3,
    base_clock_m: f64,
    base_seen: Vec<Option<measurement::Seen>>,
}

/// Everything the runs share: the world, both routes, their seed-independent channel and GNSS sky.
struct Flights<'a> {
    s: &'a Scenario,
    world: &'a World,
    setups: Vec<RouteSetup>,
    tracks: Vec<measurement::ChannelTrack>,
    gnss_tracks: Vec<gnss::GnssTrack>,
}

/// A UAV clock's power spectral densities (S_wdt s, S_wdtdot 1/s): the simulated clock's and the filter's.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ClockPsd {
    s_wdt_s: f64,
    s_wdtdot_per_s: f64,
}

impl ClockPsd {
    /// The paper's Table I as printed (navigator's defaults).
    const TABLE_I: ClockPsd = ClockPsd {
        s_wdt_s: navigator::model::S_WDT_S,
        s_wdtdot_per_s: navigator::model::S_WDTDOT_PER_S,
    };
    fn of(s: &Scenario) -> ClockPsd {
        ClockPsd {
            s_wdt_s: s.file.filter.s_wdt_s,
            s_wdtdot_per_s: s.file.filter.s_wdtdot_per_s,
        }
    }
}

/// How many runs at each level, checked before anything is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunCounts {
    pub measurement: usize,
    pub signal: usize,
    /// Measurement-level runs of the same flight under Table I's printed clock (0: not run).
    pub table_i_clock: usize,
    /// Measurement-level runs of the same flight through the first-order channel (0: not run).
    pub first_order_channel: usize,
}

impl RunCounts {
    /// The counts of `s` with the command line's overrides; a count of zero runs in all, or more than
    /// the limits, is an error naming the option.
    pub fn of(s: &Scenario, opts: &Options) -> Result<RunCounts> {
        let measurement = opts.monte_carlo.unwrap_or(s.file.runs.monte_carlo);
        let signal = opts.signal.unwrap_or(s.file.runs.signal);
        if opts.monte_carlo == Some(0) {
            return Err(Error::Invalid(
                "--runs 0: at least one measurement-level run (use --signal-runs for the signal level)"
                    .into(),
            ));
        }
        if measurement > scenario::MAX_RUNS {
            return Err(Error::Invalid(format!(
                "--runs {measurement}: at most {} measurement-level runs",
                scenario::MAX_RUNS
            )));
        }
        if signal > scenario::MAX_SIGNAL_RUNS {
            return Err(Error::Invalid(format!(
                "--signal-runs {signal}: at most {} signal-level runs",
                scenario::MAX_SIGNAL_RUNS
            )));
        }
        if measurement + signal == 0 {
            return Err(Error::Invalid(
                "runs: nothing to run (0 measurement-level and 0 signal-level runs)".into(),
            ));
        }
        let table_i_clock = if opts.table_i_clock && ClockPsd::of(s) != ClockPsd::TABLE_I {
            measurement
        } else {
            0
        };
        let first_order_channel = if opts.first_order_channel && !s.file.channel.is_first_order() {
            measurement
        } else {
            0
        };
        Ok(RunCounts {
            measurement,
            signal,
            table_i_clock,
            first_order_channel,
        })
    }

    fn total(&self) -> usize {
        self.measurement + self.signal + self.table_i_clock + self.first_order_channel
    }
}

/// Counts finished runs over all levels and reports them.
struct RunTicker<'a> {
    progress: Progress<'a>,
    done: std::sync::atomic::AtomicUsize,
    total: usize,
}

impl RunTicker<'_> {
    fn stage(&self, stage: &str) {
        let done = self.done.load(std::sync::atomic::Ordering::Relaxed);
        (self.progress)(stage, done, self.total);
    }
    fn tick(&self, stage: &str) {
        let done = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        (self.progress)(stage, done, self.total);
    }
}

/// The ray tracer, the towers and the base; the base must receive every tower (else no tower can be
/// differenced), checked before planning.
fn world(s: &Scenario) -> Result<World> {
    let ch = &s.file.channel;
    let opts_ray = ray_options(ch);
    // The channel and every LOS truth come from the world; the planner planned on `s.map`.
    let (world_map, foliage) = match &s.world {
        Some(w) => (&w.map, world::foliage(&w.vegetation)),
        None => (&s.map, Vec::new()),
    };
    let mut scene = world::scene_for_replay(world_map, ch)?;
    if !foliage.is_empty() {
        scene = scene.with_vegetation(::channel::Vegetation::new(foliage));
    }
    let scene = Arc::new(scene);
    let tracer = Arc::new(RayTracer::try_new(scene.clone(), opts_ray)?);
    // The GNSS sky view keeps first-order wall reflections whatever the LTE channel's model (its own
    // code-error model is built on them).
    let gnss_tracer = RayTracer::try_new(
        scene,
        RayOptions {
            max_order: 1,
            diffraction: false,
            ..opts_ray
        },
    )?;
    let towers = radios(s);
    let nav_towers = towers
        .iter()
        .map(|t| navigator::navigate::TowerPosition {
            pci: t.pci,
            pos_m: t.pos,
        })
        .collect();
    let link = link_of(s);
    let base_m = s.file.base.position;
    let base_seen = towers
        .iter()
        .map(|tw| measurement::see(&tracer, tw, base_m, &link))
        .collect::<Result<Vec<_>>>()?;
    for (tw, b) in towers.iter().zip(&base_seen) {
        if b.is_none() {
            return Err(Error::Invalid(format!(
                "scenario key `base.position`: the base does not receive tower PCI {} (no path)",
                tw.pci
            )));
        }
    }
    Ok(World {
        tracer,
        gnss_tracer,
        towers,
        nav_towers,
        link,
        base_m,
        base_clock_m: s.file.base.clock_m,
        base_seen,
    })
}

/// The tracer's options for the scenario's `[channel]` (one place, so the calibration traces what the
/// replay flies).
pub fn ray_options(ch: &scenario::ChannelSpec) -> RayOptions {
    RayOptions {
        carrier_hz: ch.carrier_hz,
        polarimetry: polarimetry(ch.polarisation),
        penetration_loss_db: ch.penetration_loss_db,
        blocked_reflections: ch.blocked_reflections,
        max_order: ch.max_order,
        diffraction: ch.diffraction,
        diffraction_coefficients: ch.diffraction_coefficients,
    }
}

/// The link budget and the tracker's SNR floor of the scenario.
pub fn link_of(s: &Scenario) -> Link {
    let ch = &s.file.channel;
    Link {
        carrier_hz: ch.carrier_hz,
        snr_db_at_reference: ch.snr_db_at_reference,
        reference_distance_m: ch.reference_distance_m,
        min_total_snr: receiver::track::TrackConfig::default().min_total_snr,
    }
}

/// Two routes no further apart than this everywhere are the same route, m.
const SAME_ROUTE_M: f64 = 1e-6;

fn same_route(a: &[V3], b: &[V3]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(p, q)| flight::dist(*p, *q) <= SAME_ROUTE_M)
}

/// Whether the planner's table flags a tower (NLOS or multipath) at a free grid point within `radius_m`
/// of the route (what the EKF's table lookup reaches).
fn flags_near(plan: &planner::planner::Plan, route: &[V3], radius_m: f64) -> bool {
    let t = &plan.table;
    (0..t.grid.len())
        .filter(|&i| t.is_free(i) && (t.nlos(i) | t.multipath(i)) != 0)
        .any(|i| {
            let p = t.grid.point(i);
            route
                .windows(2)
                .any(|w| seg_dist(p, w[0], w[1]) <= radius_m)
                || (route.len() == 1 && flight::dist(p, route[0]) <= radius_m)
        })
}

/// Plans, and sets up both routes (trajectory, graded truth, the table the EKF gets).
fn plan_routes(
    s: &Scenario,
    pcfg: &PlannerConfig,
) -> Result<(planner::planner::Plan, Vec<RouteSetup>)> {
    let f = &s.file.flight;
    let plan = planner::planner::plan(
        &s.map,
        &s.towers,
        f.start,
        f.target,
        s.bounds,
        s.file.grid.resolution_m,
        pcfg,
    )
    .map_err(|e| Error::Invalid(format!("planner: {e}")))?;
    let shortest = shortest_route(s, &plan);
    let planned = plan.waypoints.clone();
    // The same route is still a comparison when only the planned UAV's table flags towers along it
    // (the two filters differ); otherwise both UAVs fly the same flight and the replay has no question.
    let radius = s.file.filter.table_radius_m;
    let same_filter = s.file.planner.table_on_shortest || !flags_near(&plan, &planned, radius);
    if same_route(&shortest, &planned) && same_filter {
        return Err(Error::Invalid(format!(
            "scenario: the planned route is the shortest route ({:.1} m) and no tower is flagged along it: \
             nothing to compare, move `flight.start` / `flight.target` or the towers",
            plan.length_m
        )));
    }
    tracing::info!(
        "replay: planned {:.1} m, shortest {:.1} m",
        plan.length_m,
        Trajectory::new(&shortest, 1.0).length_m()
    );
    let table = Arc::new(nav_table(
        &plan,
        &[&shortest, &planned],
        s.file.planner.b_max_m,
    ));
    let t0 = T0_UNIX_S as f64;
    let setups = Route::BOTH
        .iter()
        .map(|&route| {
            let pts = match route {
                Route::Shortest => &shortest,
                Route::Planned => &planned,
            };
            let traj = Arc::new(
                Trajectory::new(pts, f.speed_mps)
                    .with_hover(f.hover_s)
                    .with_accel(f.accel_mps2),
            );
            let use_table = route == Route::Planned || s.file.planner.table_on_shortest;
            RouteSetup {
                route,
                // Graded from the end of the hover: the route, not the filter's start-up.
                truth: truth_track(&traj, t0)
                    .into_iter()
                    .filter(|(t, _)| *t >= t0 + traj.hover_s() - 1e-9)
                    .collect(),
                traj,
                table: use_table.then(|| table.clone()),
            }
        })
        .collect();
    Ok((plan, setups))
}

/// The seed-independent channel (measurement level) and GNSS sky along each route.
fn flights<'a>(s: &'a Scenario, world: &'a World, setups: Vec<RouteSetup>) -> Result<Flights<'a>> {
    let gn = &s.file.gnss;
    let t0 = T0_UNIX_S as f64;
    let sky = gnss::SkyConfig {
        model: gn.sky,
        constellations: &gn.constellations,
        site: gnss::site_of(&s.map),
        sigma_h_m: gn.sigma_h_m,
        sigma_v_m: gn.sigma_v_m,
        rate_hz: gn.rate_hz,
        reflections: gn.reflections,
    };
    let gnss_tracks = setups
        .par_iter()
        .map(|r| gnss::GnssTrack::new(&sky, &r.traj, t0, &world.gnss_tracer))
        .collect();
    let epoch_s = 1.0 / s.file.flight.epoch_rate_hz;
    let tracks = setups
        .par_iter()
        .map(|r| {
            measurement::channel_track(&world.tracer, &world.towers, &r.traj, epoch_s, &world.link)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Flights {
        s,
        world,
        setups,
        tracks,
        gnss_tracks,
    })
}

/// `runs` measurement-level runs of the routes `setups` (the scenario's own plan, with its own window)
/// through the first-order channel of the same link budget, under the scenario's clock: the world is
/// traced again, nothing is re-planned.
fn first_order_runs(
    s: &Scenario,
    setups: &[RouteSetup],
    runs: usize,
    ticker: &RunTicker<'_>,
) -> Result<Vec<Vec<RouteRun>>> {
    let mut s1 = s.clone();
    s1.file.channel = s.file.channel.clone().into_first_order();
    let w1 = world(&s1)?;
    let fl1 = flights(&s1, &w1, setups.to_vec())?;
    measurement_runs(
        &fl1,
        runs,
        ClockPsd::of(s),
        "measurement-level runs, first-order channel",
        ticker,
    )
}

/// `runs` measurement-level runs of both routes (seeds seed, seed + 1, ...) with the UAV clock and the
/// filter under `psd`; per route, sorted by seed.
fn measurement_runs(
    fl: &Flights<'_>,
    runs: usize,
    psd: ClockPsd,
    stage: &str,
    ticker: &RunTicker<'_>,
) -> Result<Vec<Vec<RouteRun>>> {
    let (s, w) = (fl.s, fl.world);
    let model = navigator::model::FilterConfig {
        s_wdt_s: psd.s_wdt_s,
        s_wdtdot_per_s: psd.s_wdtdot_per_s,
        ..s.file.filter.clone()
    }
    .validate()
    .map_err(|e| Error::Invalid(format!("scenario table `filter`: {e}")))?;
    let seed0 = s.file.runs.seed;
    ticker.stage(stage);
    // One job per seed (both routes): a finished job is a finished run.
    let per_seed = (0..runs as u64)
        .into_par_iter()
        .map(|k| {
            let seed = seed0 + k;
            let out = fl
                .setups
                .iter()
                .enumerate()
                .map(|(ri, r)| {
                    let track = &fl.tracks[ri];
                    let frames = (r.traj.duration_s() / FRAME_S).ceil() as usize + 2;
                    let clk = clock(s, psd, frames, seed);
                    let uav = measurement::uav_rows(track, &w.towers, &clk, T0_UNIX_S, seed);
                    let base = measurement::base_rows(
                        &w.base_seen,
                        &w.towers,
                        &track.t,
                        w.base_clock_m,
                        T0_UNIX_S,
                        seed,
                    );
                    let gnss = fl.gnss_tracks[ri].fixes(seed);
                    let sc = score(
                        &RunInputs {
                            gnss: &gnss,
                            uav: &uav,
                            base: &base,
                            towers: &w.nav_towers,
                            base_m: w.base_m,
                            base_clock_m: w.base_clock_m,
                            table: r.table.as_deref(),
                        },
                        &model,
                        &r.truth,
                    )?;
                    let errs = drho_errors(
                        &uav,
                        &base,
                        &w.towers,
                        &r.traj,
                        &clk,
                        w.base_m,
                        w.base_clock_m,
                    );
                    Ok(route_run(seed, sc, &errs))
                })
                .collect::<Result<Vec<_>>>();
            ticker.tick(stage);
            out
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(transpose(per_seed, fl.setups.len()))
}

/// Per-seed rows of per-route runs -> per-route columns in seed order.
fn transpose(rows: Vec<Vec<RouteRun>>, routes: usize) -> Vec<Vec<RouteRun>> {
    let mut cols = vec![Vec::with_capacity(rows.len()); routes];
    for row in rows {
        for (i, x) in row.into_iter().enumerate() {
            cols[i].push(x);
        }
    }
    cols
}

/// The captures of one signal-level run: one per UAV (both fly at once, as in the paper, each with
/// its own receiver and clock) and the base's, last.
fn signal_specs(fl: &Flights<'_>, seed: u64) -> (Vec<signal::CaptureSpec>, Vec<Arc<ClockTrack>>) {
    let (s, w) = (fl.s, fl.world);
    let ch = &s.file.channel;
    let dur = fl
        .setups
        .iter()
        .map(|r| r.traj.duration_s())
        .fold(0.0, f64::max)
        + CAPTURE_TAIL_S;
    let frames = (dur / FRAME_S).ceil() as usize + 2;
    let clocks: Vec<Arc<ClockTrack>> = (0..fl.setups.len())
        .map(|i| Arc::new(clock(s, ClockPsd::of(s), frames, seed + 7919 * i as u64)))
        .collect();
    let spec = |rx, clock, duration_s, seed| signal::CaptureSpec {
        towers: w.towers.clone(),
        rx,
        clock,
        duration_s,
        carrier_hz: ch.carrier_hz,
        snr_db_at_reference: ch.snr_db_at_reference,
        reference_distance_m: ch.reference_distance_m,
        t0_s: T0_UNIX_S,
        seed,
    };
    let mut specs: Vec<signal::CaptureSpec> = fl
        .setups
        .iter()
        .zip(&clocks)
        .map(|(r, c)| {
            spec(
                channel::Receiver::Flying(r.traj.clone()),
                c.clone(),
                r.traj.duration_s() + CAPTURE_TAIL_S,
                seed ^ (0x5A5A + r.route as u64),
            )
        })
        .collect();
    specs.push(spec(
        channel::Receiver::Fixed(w.base_m),
        Arc::new(ClockTrack::constant(w.base_clock_m)),
        dur,
        seed ^ 0xBA5E,
    ));
    (specs, clocks)
}

/// What the signal level gave: per route its runs, the PCIs the first run acquired, and the samples.
struct SignalRuns {
    runs: Vec<Vec<RouteRun>>,
    acquired: Vec<Vec<u16>>,
    samples: u64,
    phases: signal::PhaseTimes,
}

/// `runs` signal-level runs: I/Q synthesised through the ray-traced channel for both UAVs and the base,
/// acquired and tracked by the receiver, then scored. Every capture of every run is one parallel job
/// (results do not depend on the order: each capture has its own seed).
fn signal_runs(fl: &Flights<'_>, runs: usize, ticker: &RunTicker<'_>) -> Result<SignalRuns> {
    let (s, w) = (fl.s, fl.world);
    let seed0 = s.file.runs.seed + SIGNAL_SEED_OFFSET;
    let per = (s.file.flight.epoch_rate_hz.recip() / FRAME_S).round() as i64;
    let stage = "signal-level runs";
    ticker.stage(stage);
    let plans: Vec<(Vec<signal::CaptureSpec>, Vec<Arc<ClockTrack>>)> = (0..runs as u64)
        .map(|k| signal_specs(fl, seed0 + k))
        .collect();
    let per_run = plans.first().map_or(1, |p| p.0.len());
    let left: Vec<std::sync::atomic::AtomicUsize> = (0..runs)
        .map(|_| std::sync::atomic::AtomicUsize::new(per_run))
        .collect();
    let jobs: Vec<(usize, usize)> = (0..runs)
        .flat_map(|k| (0..per_run).map(move |i| (k, i)))
        .collect();
    let caps = jobs
        .par_iter()
        .map(|&(k, i)| {
            let c = signal::run_capture(&plans[k].0[i], &w.tracer, &|_, _| {})?;
            if left[k].fetch_sub(1, std::sync::atomic::Ordering::Relaxed) == 1 {
                ticker.tick(stage);
            }
            Ok(c)
        })
        .collect::<Result<Vec<_>>>()?;
    let mut out = SignalRuns {
        runs: vec![Vec::with_capacity(runs); fl.setups.len()],
        acquired: vec![Vec::new(); fl.setups.len()],
        samples: caps.iter().map(|c| c.samples).sum(),
        phases: signal::PhaseTimes::default(),
    };
    for c in &caps {
        out.phases += c.phases;
    }
    for (k, run_caps) in caps.chunks(per_run).enumerate() {
        let seed = seed0 + k as u64;
        let clocks = &plans[k].1;
        let base_rows = decimate(run_caps[fl.setups.len()].rows.clone(), per);
        for (i, r) in fl.setups.iter().enumerate() {
            let uav = decimate(run_caps[i].rows.clone(), per);
            if k == 0 {
                out.acquired[i] = run_caps[i].acquired.clone();
            }
            let gnss = fl.gnss_tracks[i].fixes(seed + i as u64);
            let sc = score(
                &RunInputs {
                    gnss: &gnss,
                    uav: &uav,
                    base: &base_rows,
                    towers: &w.nav_towers,
                    base_m: w.base_m,
                    base_clock_m: w.base_clock_m,
                    table: r.table.as_deref(),
                },
                &s.model,
                &r.truth,
            )?;
            let errs = drho_errors(
                &uav,
                &base_rows,
                &w.towers,
                &r.traj,
                &clocks[i],
                w.base_m,
                w.base_clock_m,
            );
            out.runs[i].push(route_run(seed, sc, &errs));
        }
    }
    Ok(out)
}

/// Runs the whole replay of `s`: thresholds -> plan -> channel -> measurement-level runs (and the
/// Table I clock's) -> signal-level runs -> the outcome.
pub fn run(mut s: Scenario, opts: &Options, progress: Progress<'_>) -> Result<Outcome> {
    let t_all = Instant::now();
    if let Some(seed) = opts.seed {
        s.file.runs.seed = seed;
    }
    let counts = RunCounts::of(&s, opts)?;
    let ticker = RunTicker {
        progress,
        done: std::sync::atomic::AtomicUsize::new(0),
        total: counts.total(),
    };
    let mut tm = Timings::default();
    ticker.stage("calibrating thresholds");
    let t = Instant::now();
    let th = thresholds(&s)?;
    tm.thresholds = t.elapsed().as_secs_f64();
    tracing::info!(
        "replay: thresholds {}: tau_min {:?} m, tau_max {:.1} m",
        th.source,
        th.tau_min_m,
        th.tau_max_m
    );
    let pcfg = planner_config(&s, &th)?;
    let w = world(&s)?;
    ticker.stage("planning");
    let t = Instant::now();
    let (plan, setups) = plan_routes(&s, &pcfg)?;
    tm.plan = t.elapsed().as_secs_f64();

    ticker.stage("tracing the channel");
    let t = Instant::now();
    let fl = flights(&s, &w, setups)?;
    tm.channel_tracks = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let mut meas = measurement_runs(
        &fl,
        counts.measurement,
        ClockPsd::of(&s),
        "measurement-level runs",
        &ticker,
    )?;
    tm.measurement_runs = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut table_i = if counts.table_i_clock > 0 {
        measurement_runs(
            &fl,
            counts.table_i_clock,
            ClockPsd::TABLE_I,
            "measurement-level runs, Table I's clock",
            &ticker,
        )?
    } else {
        vec![Vec::new(); fl.setups.len()]
    };
    tm.table_i_clock_runs = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let mut first_order = if counts.first_order_channel > 0 {
        first_order_runs(&s, &fl.setups, counts.first_order_channel, &ticker)?
    } else {
        vec![Vec::new(); fl.setups.len()]
    };
    tm.first_order_channel_runs = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let mut sig = signal_runs(&fl, counts.signal, &ticker)?;
    tm.signal_runs = t.elapsed().as_secs_f64();
    tm.signal_samples = sig.samples;
    tm.signal_phases = sig.phases;
    tm.signal_samples_per_s = if tm.signal_runs > 0.0 {
        sig.samples as f64 / tm.signal_runs
    } else {
        0.0
    };
    let b_max = s.file.planner.b_max_m;
    let mut routes = Vec::new();
    for (i, r) in fl.setups.iter().enumerate() {
        let track = &fl.tracks[i];
        let unseen = (0..w.towers.len())
            .map(|k| track.seen.iter().filter(|row| row[k].is_none()).count())
            .collect();
        let states = link_state::along(&w.tracer, &w.towers, &r.traj, track, b_max);
        routes.push(RouteOutcome {
            route: r.route,
            length_m: r.traj.length_m(),
            waypoints: r.traj.points().to_vec(),
            duration_s: r.traj.duration_s(),
            measurement: std::mem::take(&mut meas[i]),
            table_i_clock: std::mem::take(&mut table_i[i]),
            first_order_channel: std::mem::take(&mut first_order[i]),
            signal: std::mem::take(&mut sig.runs[i]),
            epochs: track.t.len(),
            unseen_epochs: unseen,
            acquired: std::mem::take(&mut sig.acquired[i]),
            gnss: GnssSummary::of(s.file.gnss.sky, &fl.gnss_tracks[i]),
            track: track.clone(),
            states,
        });
    }
    drop(fl);
    drop(w);
    tm.total = t_all.elapsed().as_secs_f64();
    Ok(Outcome {
        scenario: s,
        thresholds: th,
        planner_config: pcfg,
        plan,
        routes,
        timings: tm,
    })
}

fn route_run(seed: u64, sc: RunScore, drho: &[f64]) -> RouteRun {
    RouteRun {
        seed,
        accuracy: sc.accuracy,
        drho_error: ErrorStats::of(drho),
        towers_used: sc.counters.tower_used,
        towers_excluded: sc.counters.tower_excluded,
        towers_reinstated: sc.counters.tower_reinstated,
        towers_rejected: sc.counters.tower_rejected,
        errors: sc.errors,
    }
}
