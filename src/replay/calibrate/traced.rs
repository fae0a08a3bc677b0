//! tau_min/tau_max fitted under the scenario's own traced channel: the receiver's bias at points the UAV can
//! fly, predicted by the first-order reflections the planner models (issue 18 item 5).
//!
//! Method. Points are drawn uniformly over the planning grid's horizontal bounds at the flight's altitudes
//! (uniform between the start's and the target's heights), outside every building of the planner's map. Each
//! (point, tower) pair whose first traced path is the clear line of sight and that the tracker would use is
//! one sample: the channel's full tap set as the replay builds it (the scenario's `[channel]`: order,
//! diffraction, ground, materials, polarisation), the receiver's bias
//! (`receiver::track::bias::multipath_bias_m`, first-path discriminator, the tower's N_RB), labelled harmful
//! when |bias| > b_max. The predictor is the planner's test at that point: some first-order specular
//! reflection of the tower off a face of the planner's map (its image, the reflection point on the face,
//! both legs clear with `[planner] blocked_reflections`) has tau = reflected minus direct length inside the
//! window. The window is searched on the synthetic calibration's grid by the same [`Criterion`].
//!
//! The channel is traced on the planner's map, not on a `[world]`: the calibration is what the planner can
//! know before the flight.

use super::{ratio, BestWindow, Criterion, TAU_RANGE_M, TAU_STEP_M};
use crate::replay::measurement::see_paths;
use crate::replay::scenario::{ChannelSpec, Scenario};
use crate::replay::{link_of, radios, ray_options, world};
use crate::{Error, Result};
use ::channel::{PathKind, RayPath, RayTracer, GROUND_ID};
use planner::building::V3;
use planner::index::{BuildingIndex, Scratch};
use planner::multipath::{exact_reflection, image};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Default number of (point, tower) pairs: at 15 PRB about 1 s of biases on two threads, and the harmful
/// class (a few hundred pairs on the campus) large enough that a 0.5 m step of the window moves F1 by
/// under a percent.
pub const DEFAULT_PAIRS: usize = 3000;
/// Bounds on `pairs`: fewer leaves the window to a handful of harmful pairs; more than the upper bound
/// takes many minutes at 100 PRB (~4.5 ms per bias).
pub const MIN_PAIRS: usize = 100;
pub const MAX_PAIRS: usize = 200_000;
/// Candidate points drawn per round of line-of-sight tests (traced in parallel, kept in draw order).
const BATCH_POINTS: usize = 1024;
/// Candidate points drawn before giving up, as a multiple of `pairs`: a scene where fewer than one point in
/// 50 sees a tower has no flight space to calibrate on.
const MAX_CANDIDATES_PER_PAIR: usize = 50;
/// Seed stream of the point draws, apart from the runs' noise streams that share `runs.seed`.
const SEED_STREAM: u64 = 0x7A5C_A11B;

/// What to calibrate (the scenario gives the map, towers, channel, altitudes and b_max).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TracedConfig {
    /// (point, tower) pairs in line of sight to draw.
    pub pairs: usize,
    pub seed: u64,
    #[serde(default)]
    pub criterion: Criterion,
}

impl Default for TracedConfig {
    fn default() -> Self {
        TracedConfig {
            pairs: DEFAULT_PAIRS,
            seed: 1,
            criterion: Criterion::F1,
        }
    }
}

impl TracedConfig {
    /// Rejects unusable pair counts.
    pub fn validate(&self) -> Result<()> {
        if !(MIN_PAIRS..=MAX_PAIRS).contains(&self.pairs) {
            return Err(Error::Invalid(format!(
                "pairs {} must be between {MIN_PAIRS} and {MAX_PAIRS}",
                self.pairs
            )));
        }
        Ok(())
    }
}

/// One classified (point, tower) pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TracedPoint {
    pub pci: u16,
    pub n_rb: u16,
    pub pos: V3,
    pub bias_m: f64,
    pub harmful: bool,
    /// Relative delays of the first-order reflections the planner models here, sorted, m.
    pub modelled_tau_m: Vec<f64>,
    /// Traced paths behind the line of sight, and how many of them the planner does not model (orders
    /// above one, the ground, diffraction).
    pub taps: usize,
    pub unmodelled_taps: usize,
}

/// The window and how well the planner's test predicts the harmful pairs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TracedCalibration {
    pub b_max_m: f64,
    /// False when no pair is harmful: there is nothing to fit, and the window is [0, 0).
    pub window_found: bool,
    pub tau_min_m: f64,
    pub tau_max_m: f64,
    /// The paper's precision and recall (harmless class against "no modelled tau inside the window").
    pub precision: f64,
    pub recall: f64,
    /// Precision and recall of the harmful class.
    pub harmful_precision: f64,
    pub harmful_recall: f64,
    pub accuracy: f64,
    /// Pairs classified (in line of sight and tracked).
    pub pairs: usize,
    pub harmful: usize,
    /// Harmful pairs with no modelled reflection inside the search range: no window can flag them.
    pub harmful_unmodelled: usize,
    /// Candidate points drawn (outside buildings) to find the pairs.
    pub candidates: usize,
    /// The altitudes drawn, m.
    pub altitude_m: [f64; 2],
    /// N_RB of each tower, in the scenario's order.
    pub n_rb: Vec<u16>,
    pub channel: ChannelSpec,
    pub seed: u64,
    pub criterion: Criterion,
    pub elapsed_s: f64,
    #[serde(skip)]
    pub points: Vec<TracedPoint>,
}

impl TracedCalibration {
    /// The five figures of `calibrate::scores` for the window `[tau_min, tau_max)` on these pairs.
    pub fn scores_of(&self, tau_min_m: f64, tau_max_m: f64) -> [f64; 5] {
        scores(&self.points, tau_min_m, tau_max_m)
    }
}

fn inside(p: &TracedPoint, lo: f64, hi: f64) -> bool {
    p.modelled_tau_m.iter().any(|&t| t >= lo && t < hi)
}

/// The paper's precision and recall, the harmful class's, and the accuracy of `[tau_min, tau_max)`.
pub fn scores(points: &[TracedPoint], tau_min_m: f64, tau_max_m: f64) -> [f64; 5] {
    let n = points.len();
    let harmful = points.iter().filter(|p| p.harmful).count();
    let flagged = points
        .iter()
        .filter(|p| inside(p, tau_min_m, tau_max_m))
        .count();
    let in_harmful = points
        .iter()
        .filter(|p| p.harmful && inside(p, tau_min_m, tau_max_m))
        .count();
    let out_harmless = n - harmful - (flagged - in_harmful);
    [
        ratio(out_harmless, n - flagged),
        ratio(out_harmless, n - harmful),
        ratio(in_harmful, flagged),
        ratio(in_harmful, harmful),
        ratio(out_harmless + in_harmful, n),
    ]
}

/// The window `[tau_min, tau_max)` on the [`TAU_STEP_M`] grid over [0, [`TAU_RANGE_M`]] that best predicts
/// the harmful pairs by `criterion`, a pair being flagged when any of its modelled delays falls inside (ties
/// to the narrower, then the lower window, as `calibrate::best_interval`); None when nothing is harmful.
pub fn best_window(points: &[(Vec<usize>, bool)], criterion: Criterion) -> Option<(f64, f64)> {
    let nb = (TAU_RANGE_M / TAU_STEP_M).round() as usize;
    let total1 = points.iter().filter(|p| p.1).count();
    if total1 == 0 {
        return None;
    }
    // For each lower edge, a pair is flagged by [lo, hi) iff its first bin at or above lo is below hi:
    // count the pairs by that first bin (nb = none), then sweep hi. Bins are sorted, so each pair's
    // cursor only moves forward as lo grows.
    let mut cursor = vec![0usize; points.len()];
    let mut best = BestWindow::default();
    let (mut n1, mut n0) = (vec![0usize; nb + 1], vec![0usize; nb + 1]);
    for lo in 0..nb {
        n1.iter_mut().for_each(|c| *c = 0);
        n0.iter_mut().for_each(|c| *c = 0);
        for (k, (bins, harmful)) in points.iter().enumerate() {
            while cursor[k] < bins.len() && bins[cursor[k]] < lo {
                cursor[k] += 1;
            }
            let first = bins.get(cursor[k]).copied().unwrap_or(nb).min(nb);
            if *harmful {
                n1[first] += 1;
            } else {
                n0[first] += 1;
            }
        }
        let (mut tp, mut fp) = (0usize, 0usize);
        for hi in lo + 1..=nb {
            tp += n1[hi - 1];
            fp += n0[hi - 1];
            best.consider(criterion, lo, hi, tp, fp, total1);
        }
    }
    best.window_m()
}

/// The grid bins (sorted, distinct) of the delays below [`TAU_RANGE_M`].
fn bins_of(taus: &[f64]) -> Vec<usize> {
    let mut b: Vec<usize> = taus
        .iter()
        .filter(|t| **t >= 0.0 && **t < TAU_RANGE_M)
        .map(|t| (t / TAU_STEP_M) as usize)
        .collect();
    b.sort_unstable();
    b.dedup();
    b
}

/// Whether the traced path is one the planner models: a single specular reflection off a building face.
fn modelled(p: &RayPath) -> bool {
    p.kind == PathKind::Specular && p.order == 1 && p.ids[0] != GROUND_ID
}

/// The planner's view of the flight space: its faces and the blocking index.
struct PlannerModel<'a> {
    s: &'a Scenario,
    faces: Vec<planner::building::Face>,
    index: BuildingIndex,
}

impl PlannerModel<'_> {
    /// Relative delays of the first-order reflections of `t` the planner models at `p`, sorted.
    fn taus(&self, t: V3, p: V3, scratch: &mut Scratch) -> Vec<f64> {
        let bs = &self.s.map.buildings;
        let blocked = self.s.file.planner.blocked_reflections;
        let mut out: Vec<f64> = self
            .faces
            .iter()
            .filter_map(|f| {
                let (img, a) = image(f, t);
                if a <= 0.0 {
                    return None;
                }
                let check = blocked.then_some((bs.as_slice(), &self.index, &mut *scratch));
                exact_reflection(f, &bs[f.building], t, p, 0.0, f64::INFINITY, check)
                    .then(|| planner::building::norm(planner::building::sub(img, p)))
                    .map(|r| r - planner::building::norm(planner::building::sub(t, p)))
            })
            .collect();
        out.sort_by(f64::total_cmp);
        out
    }
}

/// Calibrates the window for `s` under its own traced channel (deterministic for a seed; tracing and
/// biases run on rayon's pool, results kept in draw order).
pub fn calibrate_traced(s: &Scenario, cfg: &TracedConfig) -> Result<TracedCalibration> {
    cfg.validate()?;
    let t0 = std::time::Instant::now();
    let ch = &s.file.channel;
    let scene = world::scene_for_replay(&s.map, ch)?;
    let tracer = Arc::new(RayTracer::try_new(Arc::new(scene), ray_options(ch))?);
    let link = link_of(s);
    let towers = radios(s);
    if towers.is_empty() {
        return Err(Error::Invalid(
            "scenario table `towers`: no tower to calibrate against".into(),
        ));
    }
    let b = s.bounds;
    let f = &s.file.flight;
    let altitude_m = [f.start[2].min(f.target[2]), f.start[2].max(f.target[2])];

    // Candidate points in draw order, then the (point, tower) pairs in line of sight, batch by batch.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ SEED_STREAM);
    let max_candidates = cfg.pairs.saturating_mul(MAX_CANDIDATES_PER_PAIR);
    let mut candidates = 0usize;
    let mut drawn = 0usize;
    let mut los_pairs: Vec<(V3, usize)> = Vec::with_capacity(cfg.pairs);
    while los_pairs.len() < cfg.pairs {
        if drawn >= max_candidates {
            return Err(Error::Invalid(format!(
                "scenario: only {} of {} (point, tower) pairs in line of sight after {drawn} points drawn \
                 over the grid at {:.1}-{:.1} m: no flight space in view of a tower to calibrate on",
                los_pairs.len(),
                cfg.pairs,
                altitude_m[0],
                altitude_m[1]
            )));
        }
        let batch: Vec<V3> = (0..BATCH_POINTS)
            .map(|_| {
                let x = b[0] + (b[3] - b[0]) * rng.gen::<f64>();
                let y = b[1] + (b[4] - b[1]) * rng.gen::<f64>();
                let z = altitude_m[0] + (altitude_m[1] - altitude_m[0]) * rng.gen::<f64>();
                [x, y, z]
            })
            .collect();
        drawn += batch.len();
        let free: Vec<V3> = batch
            .into_iter()
            .filter(|p| !s.map.buildings.iter().any(|bd| bd.contains(*p)))
            .collect();
        let los: Vec<Vec<usize>> = free
            .par_iter()
            .map_init(Vec::new, |paths, &p| {
                (0..towers.len())
                    .filter(|&m| {
                        paths.clear();
                        tracer.trace(towers[m].pos, p, paths);
                        paths.first().is_some_and(|q| q.kind == PathKind::Los)
                    })
                    .collect()
            })
            .collect();
        for (p, ms) in free.iter().zip(los) {
            if los_pairs.len() >= cfg.pairs {
                break;
            }
            candidates += 1;
            for m in ms {
                los_pairs.push((*p, m));
            }
        }
    }
    los_pairs.truncate(cfg.pairs);

    let model = PlannerModel {
        s,
        faces: planner::table::faces(&s.map.buildings),
        index: BuildingIndex::new(&s.map.buildings),
    };
    let b_max = s.file.planner.b_max_m;
    let points: Vec<Option<TracedPoint>> = los_pairs
        .par_iter()
        .map_init(
            || (Vec::new(), Scratch::default()),
            |(paths, scratch), &(p, m)| -> Result<Option<TracedPoint>> {
                let tw = &towers[m];
                paths.clear();
                tracer.trace(tw.pos, p, paths);
                let Some(seen) = see_paths(paths, tw, p, &link)? else {
                    return Ok(None);
                };
                let bias_m = seen.bias_m;
                Ok(Some(TracedPoint {
                    pci: tw.pci,
                    n_rb: tw.n_rb,
                    pos: p,
                    bias_m,
                    // A NaN bias (an estimator failure) is harmful, as in the synthetic calibration.
                    harmful: bias_m.is_nan() || bias_m.abs() > b_max,
                    modelled_tau_m: model.taus(tw.pos, p, scratch),
                    taps: paths.len().saturating_sub(1),
                    unmodelled_taps: paths.iter().skip(1).filter(|q| !modelled(q)).count(),
                }))
            },
        )
        .collect::<Result<_>>()?;
    let points: Vec<TracedPoint> = points.into_iter().flatten().collect();
    let keyed: Vec<(Vec<usize>, bool)> = points
        .iter()
        .map(|p| (bins_of(&p.modelled_tau_m), p.harmful))
        .collect();
    let window = best_window(&keyed, cfg.criterion);
    let (tau_min_m, tau_max_m) = window.unwrap_or((0.0, 0.0));
    let [precision, recall, harmful_precision, harmful_recall, accuracy] =
        scores(&points, tau_min_m, tau_max_m);
    let harmful = points.iter().filter(|p| p.harmful).count();
    let harmful_unmodelled = keyed.iter().filter(|k| k.1 && k.0.is_empty()).count();
    Ok(TracedCalibration {
        b_max_m: b_max,
        window_found: window.is_some(),
        tau_min_m,
        tau_max_m,
        precision,
        recall,
        harmful_precision,
        harmful_recall,
        accuracy,
        pairs: points.len(),
        harmful,
        harmful_unmodelled,
        candidates,
        altitude_m,
        n_rb: towers.iter().map(|t| t.n_rb).collect(),
        channel: ch.clone(),
        seed: cfg.seed,
        criterion: cfg.criterion,
        elapsed_s: t0.elapsed().as_secs_f64(),
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::super::{best_interval, CalPoint};
    use super::*;

    /// With one modelled delay per pair the window search is the synthetic calibration's interval search.
    #[test]
    fn one_delay_per_pair_gives_the_synthetic_search() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let cal: Vec<CalPoint> = (0..600)
            .map(|_| {
                let tau_m = TAU_RANGE_M * rng.gen::<f64>();
                // Harmful mostly in 10-40 m, with noise either way.
                let harmful = ((10.0..40.0).contains(&tau_m)) ^ (rng.gen::<f64>() < 0.15);
                CalPoint {
                    tau_m,
                    amplitude: 0.5,
                    phase_rad: 0.0,
                    bias_m: 0.0,
                    harmful,
                }
            })
            .collect();
        let keyed: Vec<(Vec<usize>, bool)> = cal
            .iter()
            .map(|p| (bins_of(&[p.tau_m]), p.harmful))
            .collect();
        for c in [Criterion::F1, Criterion::MinErrors] {
            let w = best_window(&keyed, c);
            assert_eq!(w, best_interval(&cal, c), "{c:?}");
            let (lo, hi) = w.expect("harmful pairs exist");
            assert!(lo <= 12.0 && hi >= 38.0, "{c:?}: [{lo}, {hi})");
        }
    }

    /// A pair is flagged when ANY of its delays is inside: a harmful pair whose only in-band delay is its
    /// second one pulls the window there.
    #[test]
    fn any_delay_inside_flags_the_pair() {
        let mut keyed = Vec::new();
        for _ in 0..20 {
            keyed.push((bins_of(&[2.0, 50.2]), true)); // harmful, delays 2 m and 50.2 m
            keyed.push((bins_of(&[2.0]), false)); // harmless, delay 2 m only
            keyed.push((Vec::new(), false));
        }
        assert_eq!(best_window(&keyed, Criterion::F1), Some((50.0, 50.5)));
        assert_eq!(best_window(&[(vec![4], false)], Criterion::F1), None);
    }
}
