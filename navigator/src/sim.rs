//! Measurement-level simulator: a truth trajectory, towers with clock offsets, a surveyed base, UAV clock per
//! the paper's model, GNSS noise and outages, per-tower bias steps; it writes what the receiver would.
//!
//! Pure and deterministic for a seed. Each epoch's frame is observed by the UAV and the base at the same
//! instant of true time (the microseconds of propagation are below the model's resolution), and the
//! pseudoranges follow SPEC section 3: `rho = range + c*(dt_rx - dt_tower)` wrapped into +-c*5.12 s.

use crate::ekf::GnssFix;
use crate::error::{Error, Result};
use crate::model::{State, CLK, DRIFT, Q_ACCEL_M2PS3, SIGMA_CELL2_M2, S_WDTDOT_PER_S, S_WDT_S};
use crate::track::{wrap_range_m, TrackRow};
use numerics::SPEED_OF_LIGHT_M_S as C;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The truth trajectory.
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    /// Straight legs between waypoints at a constant speed (velocity jumps at the corners).
    Waypoints {
        points: Vec<[f64; 3]>,
        speed_mps: f64,
    },
    /// The filter's own dynamics: white-noise acceleration with densities `q` (m^2/s^3) per axis, for
    /// consistency tests that need the truth to follow the model.
    WhiteNoiseAccel {
        start_m: [f64; 3],
        velocity_mps: [f64; 3],
        q_m2ps3: [f64; 3],
        duration_s: f64,
    },
}

/// A simulated tower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimTower {
    pub pci: u16,
    pub pos_m: [f64; 3],
    /// The tower's clock offset, s (cancels in the differencing).
    pub clock_offset_s: f64,
}

/// A bias added to one tower's UAV pseudoranges from a time on (multipath, a fault).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasStep {
    pub pci: u16,
    pub from_s: f64,
    pub bias_m: f64,
}

/// Simulator configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub seed: u64,
    /// UNIX time of the first epoch, s.
    pub t0_s: f64,
    /// Epoch interval, s (a multiple of the 10 ms frame).
    pub dt_s: f64,
    pub trajectory: Trajectory,
    pub towers: Vec<SimTower>,
    pub base_m: [f64; 3],
    /// The base's (known, constant) clock offset, m.
    pub base_clock_m: f64,
    /// UAV clock: initial bias (m) and drift (m/s), and the paper's spectral densities (s, 1/s).
    pub clock_bias0_m: f64,
    pub clock_drift0_mps: f64,
    pub s_wdt_s: f64,
    pub s_wdtdot_per_s: f64,
    /// One receiver's pseudorange noise variance, m^2.
    pub sigma_cell2_m2: f64,
    /// GNSS noise 1-sigma (horizontal per axis, vertical), m, a fix every `gnss_every` epochs.
    pub gnss_sigma_h_m: f64,
    pub gnss_sigma_v_m: f64,
    pub gnss_every: usize,
    /// Intervals [from, to) of UNIX time without GNSS.
    pub gnss_outages: Vec<(f64, f64)>,
    pub biases: Vec<BiasStep>,
}

impl SimConfig {
    /// The paper's Table I noise, six towers around a 1 km square, a 60 s flight of white-noise acceleration.
    pub fn paper_default(seed: u64) -> Self {
        let towers = [
            [800.0, 0.0, 30.0],
            [-700.0, 300.0, 25.0],
            [0.0, 900.0, 40.0],
            [100.0, -850.0, 35.0],
            [600.0, 650.0, 20.0],
            [-500.0, -600.0, 45.0],
        ]
        .iter()
        .enumerate()
        .map(|(i, p)| SimTower {
            pci: 10 + 7 * i as u16,
            pos_m: *p,
            clock_offset_s: 1e-6 * (i as f64 + 1.0),
        })
        .collect();
        SimConfig {
            seed,
            t0_s: 1_765_000_000.0,
            dt_s: 0.1,
            trajectory: Trajectory::WhiteNoiseAccel {
                start_m: [0.0, 0.0, 50.0],
                velocity_mps: [5.0, 2.0, 0.0],
                q_m2ps3: [Q_ACCEL_M2PS3; 3],
                duration_s: 60.0,
            },
            towers,
            base_m: [50.0, -40.0, 10.0],
            base_clock_m: 0.0,
            clock_bias0_m: 1234.5,
            clock_drift0_mps: 3.0,
            s_wdt_s: S_WDT_S,
            s_wdtdot_per_s: S_WDTDOT_PER_S,
            sigma_cell2_m2: SIGMA_CELL2_M2,
            gnss_sigma_h_m: 3.0,
            gnss_sigma_v_m: 5.0,
            gnss_every: 10,
            gnss_outages: Vec::new(),
            biases: Vec::new(),
        }
    }
}

/// One simulated epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct SimEpoch {
    pub t_s: f64,
    /// True state [r, v, c*dt, c*dt_dot].
    pub truth: State,
    pub gnss: Option<GnssFix>,
    pub uav: Vec<TrackRow>,
    pub base: Vec<TrackRow>,
}

fn gauss(rng: &mut Xoshiro256PlusPlus) -> f64 {
    StandardNormal.sample(rng)
}

/// A sample of the two-state process [[T^3/3, T^2/2], [T^2/2, T]] * s_drift + [[T, 0], [0, 0]] * s_bias.
fn two_state_noise(rng: &mut Xoshiro256PlusPlus, t: f64, s_bias: f64, s_drift: f64) -> (f64, f64) {
    let a = s_bias * t + s_drift * t * t * t / 3.0;
    let b = s_drift * t * t / 2.0;
    let d = s_drift * t;
    // Cholesky of [[a, b], [b, d]] (a > 0, and d - b^2/a = s_drift t / 4 * (...) > 0 for t > 0).
    let l11 = a.sqrt();
    let l21 = b / l11;
    let l22 = (d - l21 * l21).max(0.0).sqrt();
    let (g1, g2) = (gauss(rng), gauss(rng));
    (l11 * g1, l21 * g1 + l22 * g2)
}

fn check(what: &str, ok: bool) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::invalid("simulation", what.to_string()))
    }
}

/// Position and velocity along straight legs at `speed` at time `t` from the start (holds at the end).
fn along_waypoints(points: &[[f64; 3]], speed: f64, t: f64) -> ([f64; 3], [f64; 3]) {
    let mut remaining = t * speed;
    for w in points.windows(2) {
        let d = [w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if len <= 0.0 {
            continue;
        }
        if remaining <= len {
            let f = remaining / len;
            let u = [d[0] / len, d[1] / len, d[2] / len];
            return (
                [w[0][0] + f * d[0], w[0][1] + f * d[1], w[0][2] + f * d[2]],
                [u[0] * speed, u[1] * speed, u[2] * speed],
            );
        }
        remaining -= len;
    }
    (points[points.len() - 1], [0.0; 3])
}

fn polyline_length(points: &[[f64; 3]]) -> f64 {
    points
        .windows(2)
        .map(|w| {
            ((w[1][0] - w[0][0]).powi(2)
                + (w[1][1] - w[0][1]).powi(2)
                + (w[1][2] - w[0][2]).powi(2))
            .sqrt()
        })
        .sum()
}

fn norm3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Checks the configuration; returns the flight's duration, s.
fn check_config(cfg: &SimConfig) -> Result<f64> {
    check(
        "dt_s must be a positive multiple of 10 ms",
        cfg.dt_s > 0.0 && ((cfg.dt_s / 0.01).round() * 0.01 - cfg.dt_s).abs() < 1e-9,
    )?;
    check("gnss_every must be >= 1", cfg.gnss_every >= 1)?;
    check(
        "noise parameters must be finite and >= 0",
        [
            cfg.sigma_cell2_m2,
            cfg.gnss_sigma_h_m,
            cfg.gnss_sigma_v_m,
            cfg.s_wdt_s,
            cfg.s_wdtdot_per_s,
        ]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0),
    )?;
    Ok(match &cfg.trajectory {
        Trajectory::Waypoints { points, speed_mps } => {
            check(
                "at least 2 waypoints and a positive speed",
                points.len() >= 2 && *speed_mps > 0.0,
            )?;
            polyline_length(points) / speed_mps
        }
        Trajectory::WhiteNoiseAccel { duration_s, .. } => {
            check("positive duration", *duration_s > 0.0)?;
            *duration_s
        }
    })
}

/// One epoch's UAV and base rows for every tower at time `t` with the state `x`: ranges plus clocks,
/// the biases in force, and white noise of sigma_cell.
fn tower_rows(
    cfg: &SimConfig,
    rng: &mut Xoshiro256PlusPlus,
    t: f64,
    sfn: u16,
    x: &State,
) -> (Vec<TrackRow>, Vec<TrackRow>) {
    let sigma_cell = cfg.sigma_cell2_m2.sqrt();
    let r = [x[0], x[1], x[2]];
    let mut uav = Vec::with_capacity(cfg.towers.len());
    let mut base = Vec::with_capacity(cfg.towers.len());
    for tw in &cfg.towers {
        let bias: f64 = cfg
            .biases
            .iter()
            .filter(|b| b.pci == tw.pci && t >= b.from_s)
            .map(|b| b.bias_m)
            .sum();
        let tower_clock_m = C * tw.clock_offset_s;
        let rho_u = norm3(r, tw.pos_m) + x[CLK] - tower_clock_m + sigma_cell * gauss(rng) + bias;
        let rho_b = norm3(cfg.base_m, tw.pos_m) + cfg.base_clock_m - tower_clock_m
            + sigma_cell * gauss(rng);
        let row = |rho: f64| TrackRow {
            t_s: t,
            pci: tw.pci,
            sfn,
            frame_start_sample: 0.0,
            pseudorange_m: wrap_range_m(rho),
            doppler_hz: 0.0,
            cn0_dbhz: 45.0,
            locked: true,
            sigma_m: sigma_cell,
        };
        uav.push(row(rho_u));
        base.push(row(rho_b));
    }
    (uav, base)
}

/// Runs the simulation.
pub fn simulate(cfg: &SimConfig) -> Result<Vec<SimEpoch>> {
    let duration = check_config(cfg)?;
    let n_epochs = (duration / cfg.dt_s).floor() as usize + 1;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
    let (s_clk, s_drift) = (C * C * cfg.s_wdt_s, C * C * cfg.s_wdtdot_per_s);
    let mut x = State::zeros();
    match &cfg.trajectory {
        Trajectory::Waypoints { points, speed_mps } => {
            let (p, v) = along_waypoints(points, *speed_mps, 0.0);
            x.fixed_rows_mut::<3>(0).copy_from_slice(&p);
            x.fixed_rows_mut::<3>(3).copy_from_slice(&v);
        }
        Trajectory::WhiteNoiseAccel {
            start_m,
            velocity_mps,
            ..
        } => {
            x.fixed_rows_mut::<3>(0).copy_from_slice(start_m);
            x.fixed_rows_mut::<3>(3).copy_from_slice(velocity_mps);
        }
    }
    x[CLK] = cfg.clock_bias0_m;
    x[DRIFT] = cfg.clock_drift0_mps;
    let mut out = Vec::with_capacity(n_epochs);
    let frame0 = (cfg.t0_s / 0.01).round() as i64;
    let frames_per_epoch = (cfg.dt_s / 0.01).round() as i64;
    for k in 0..n_epochs {
        let t_rel = k as f64 * cfg.dt_s;
        let t = cfg.t0_s + t_rel;
        if k > 0 {
            let dt = cfg.dt_s;
            match &cfg.trajectory {
                Trajectory::Waypoints { points, speed_mps } => {
                    let (p, v) = along_waypoints(points, *speed_mps, t_rel);
                    x.fixed_rows_mut::<3>(0).copy_from_slice(&p);
                    x.fixed_rows_mut::<3>(3).copy_from_slice(&v);
                }
                Trajectory::WhiteNoiseAccel { q_m2ps3, .. } => {
                    for i in 0..3 {
                        let (dp, dv) = two_state_noise(&mut rng, dt, 0.0, q_m2ps3[i]);
                        x[i] += dt * x[i + 3] + dp;
                        x[i + 3] += dv;
                    }
                }
            }
            let (db, dd) = two_state_noise(&mut rng, dt, s_clk, s_drift);
            x[CLK] += dt * x[DRIFT] + db;
            x[DRIFT] += dd;
        }
        let r = [x[0], x[1], x[2]];
        let sfn = (frame0 + k as i64 * frames_per_epoch).rem_euclid(1024) as u16;
        let (uav, base) = tower_rows(cfg, &mut rng, t, sfn, &x);
        let in_outage = cfg.gnss_outages.iter().any(|(a, b)| t >= *a && t < *b);
        let gnss = (k % cfg.gnss_every == 0 && !in_outage).then(|| GnssFix {
            t_s: t,
            pos_m: [
                r[0] + cfg.gnss_sigma_h_m * gauss(&mut rng),
                r[1] + cfg.gnss_sigma_h_m * gauss(&mut rng),
                r[2] + cfg.gnss_sigma_v_m * gauss(&mut rng),
            ],
            sigma_h_m: cfg.gnss_sigma_h_m,
            sigma_v_m: cfg.gnss_sigma_v_m,
        });
        out.push(SimEpoch {
            t_s: t,
            truth: x,
            gnss,
            uav,
            base,
        });
    }
    Ok(out)
}
