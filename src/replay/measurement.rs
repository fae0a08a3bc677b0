//! The measurement level: the same ray-traced channel, but each pseudorange is the first path's length
//! plus the receiver's own multipath bias for the traced taps (`multipath_bias_m`, the tracker's
//! first-path discriminator), the clocks and white noise at the tracker's Cramer-Rao sigma. Cheap enough
//! for Monte-Carlo runs; the channel part (seed-independent) is computed once per route.

use super::channel::snapshot;
use super::flight::{dist, ClockTrack, Trajectory, FRAME_S};
use crate::error::Result;
use ::channel::RayTracer;
use navigator::track::{wrap_range_m, TrackRow};
use numerics::SPEED_OF_LIGHT_M_S;
use planner::building::V3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use receiver::track::bias::{multipath_bias_m, Discriminator};

/// Per-RE SNR of the tracker's first-path estimate: the frame's pilots of one port (TS 36.211 6.10.1:
/// 2 CRS symbols per slot, one pilot every 6 subcarriers = 2 per RB) over 20 slots.
const PILOTS_PER_RB_PER_FRAME: f64 = 2.0 * 2.0 * 20.0;

/// One tower as the measurement level sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TowerRadio {
    pub pci: u16,
    pub pos: V3,
    pub n_rb: u16,
    pub power_db: f64,
    pub clock_offset_s: f64,
}

/// The channel of one tower at one instant, as the receiver would measure it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    /// Length of the first arriving path plus the receiver's multipath bias, m.
    pub range_m: f64,
    /// The bias over the geometric range |r - r_m| (NLOS excess plus multipath), m.
    pub bias_m: f64,
    /// 1-sigma of the tracker's delay estimate, m.
    pub sigma_m: f64,
}

/// The seed-independent part of a route: per epoch and tower, what is seen (None: not tracked).
#[derive(Debug, Clone, Default)]
pub struct ChannelTrack {
    /// Flight time of each epoch, s.
    pub t: Vec<f64>,
    pub seen: Vec<Vec<Option<Seen>>>,
}

/// Link budget and receiver constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub carrier_hz: f64,
    pub snr_db_at_reference: f64,
    pub reference_distance_m: f64,
    /// The tracker's minimum summed pilot SNR (its `min_total_snr`).
    pub min_total_snr: f64,
}

/// What the receiver sees of `tower` at `rx`.
pub fn see(tracer: &RayTracer, tower: &TowerRadio, rx: V3, link: &Link) -> Result<Option<Seen>> {
    let mut paths = Vec::new();
    tracer.trace(tower.pos, rx, &mut paths);
    see_paths(&paths, tower, rx, link)
}

/// What the receiver sees of `tower` at `rx` through the traced `paths` (the calibration traces once and
/// also reads the paths' kinds).
pub fn see_paths(
    paths: &[::channel::RayPath],
    tower: &TowerRadio,
    rx: V3,
    link: &Link,
) -> Result<Option<Seen>> {
    let Some(s) = snapshot(paths, link.carrier_hz, link.reference_distance_m) else {
        return Ok(None);
    };
    let snr_re = 10f64.powf((link.snr_db_at_reference + tower.power_db) / 10.0) * s.power_rel;
    let total = snr_re * PILOTS_PER_RB_PER_FRAME * f64::from(tower.n_rb);
    if total < link.min_total_snr {
        return Ok(None);
    }
    let mp = multipath_bias_m(&s.taps, tower.n_rb, Discriminator::FirstPath)?;
    let range = s.first_length_m + mp;
    let num = receiver::lte::numerology::Numerology::new(
        tower.n_rb,
        receiver::lte::CyclicPrefix::Normal,
    )?;
    let n = num.fft_size as f64;
    // Cramer-Rao bound of a delay from pilots spread uniformly over the band (rms frequency n_sc/sqrt 12).
    let rms = num.n_sc() as f64 / 12f64.sqrt();
    let var = n * n / (8.0 * std::f64::consts::PI.powi(2) * total * rms * rms);
    Ok(Some(Seen {
        range_m: range,
        bias_m: range - dist(tower.pos, rx),
        sigma_m: var.sqrt() * SPEED_OF_LIGHT_M_S / num.sample_rate_hz(),
    }))
}

/// The channel track of a route at `epoch_s` intervals.
pub fn channel_track(
    tracer: &RayTracer,
    towers: &[TowerRadio],
    traj: &Trajectory,
    epoch_s: f64,
    link: &Link,
) -> Result<ChannelTrack> {
    let n = (traj.duration_s() / epoch_s).floor() as usize;
    let mut t = Vec::with_capacity(n + 1);
    let mut seen = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let tk = k as f64 * epoch_s;
        let rx = traj.at(tk).0;
        let row = towers
            .iter()
            .map(|tw| see(tracer, tw, rx, link))
            .collect::<Result<Vec<_>>>()?;
        t.push(tk);
        seen.push(row);
    }
    Ok(ChannelTrack { t, seen })
}

/// The frame number of flight time `t` for a capture starting at UNIX `t0_s` (whole seconds).
pub fn sfn_at(t0_s: i64, t: f64) -> u16 {
    let frame = t0_s * 100 + (t / FRAME_S).round() as i64;
    frame.rem_euclid(1024) as u16
}

fn row(t_s: f64, pci: u16, sfn: u16, rho: f64, sigma: f64) -> TrackRow {
    TrackRow {
        t_s,
        pci,
        sfn,
        frame_start_sample: 0.0,
        pseudorange_m: wrap_range_m(rho),
        doppler_hz: 0.0,
        cn0_dbhz: 0.0,
        locked: true,
        sigma_m: sigma,
    }
}

fn gauss(rng: &mut Xoshiro256PlusPlus) -> f64 {
    StandardNormal.sample(rng)
}

/// The UAV rows of one seed: `rho = range + bias + c*dt(t) + c*dt_tower + noise`.
pub fn uav_rows(
    track: &ChannelTrack,
    towers: &[TowerRadio],
    clock: &ClockTrack,
    t0_s: i64,
    seed: u64,
) -> Vec<TrackRow> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x0055_A0AF);
    let mut out = Vec::new();
    for (k, &t) in track.t.iter().enumerate() {
        for (m, tw) in towers.iter().enumerate() {
            let Some(s) = track.seen[k][m] else { continue };
            let rho = s.range_m
                + clock.at(t)
                + SPEED_OF_LIGHT_M_S * tw.clock_offset_s
                + s.sigma_m * gauss(&mut rng);
            out.push(row(
                t0_s as f64 + t,
                tw.pci,
                sfn_at(t0_s, t),
                rho,
                s.sigma_m,
            ));
        }
    }
    out
}

/// The base rows over the same epochs (a still receiver: one channel per tower).
pub fn base_rows(
    base: &[Option<Seen>],
    towers: &[TowerRadio],
    epochs: &[f64],
    base_clock_m: f64,
    t0_s: i64,
    seed: u64,
) -> Vec<TrackRow> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x00BA_5E00);
    let mut out = Vec::new();
    for &t in epochs {
        for (m, tw) in towers.iter().enumerate() {
            let Some(s) = base[m] else { continue };
            let rho = s.range_m
                + base_clock_m
                + SPEED_OF_LIGHT_M_S * tw.clock_offset_s
                + s.sigma_m * gauss(&mut rng);
            out.push(row(
                t0_s as f64 + t,
                tw.pci,
                sfn_at(t0_s, t),
                rho,
                s.sigma_m,
            ));
        }
    }
    out
}
