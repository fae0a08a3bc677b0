//! tau_min/tau_max by binary classification of the receiver's own multipath bias (paper section III.B,
//! Fig. 3-4): random single reflections, their bias through the tracker's delay estimator, and the delay
//! interval whose "tau inside" best predicts |bias| > b_max.
//!
//! Method. Each sample is one reflection beside a unit line of sight: relative delay tau uniform over
//! [0, [`TAU_RANGE_M`]] (stratified, one draw per stratum), amplitude `|Gamma(cos i)| * L / (L + tau)` with
//! the material's Fresnel coefficient ([`Polarisation::Average`]) at an incidence whose cosine is uniform
//! (directions uniform over the hemisphere) and a LOS length L uniform over [[`LOS_MIN_M`],
//! [`LOS_MAX_M`]] (the free-space ratio of the longer path), phase uniform. The bias is
//! `receiver::track::bias::multipath_bias_m` with the tracker's first-path discriminator; "harmful" means
//! |bias| > b_max. The interval is searched over a grid of [`TAU_STEP_M`] by [`Criterion`]: the harmful class's F1 by
//! default, or the paper's fewest misclassifications.

pub mod plot;
pub mod traced;

use crate::{Error, Result};
use ::channel::{fresnel_coefficient, Polarisation};
use planner::building::Material;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use receiver::track::bias::{multipath_bias_m, Discriminator, Tap};
use serde::{Deserialize, Serialize};

/// Upper end of the relative delays drawn, metres: beyond ~100 m the first-path estimator resolves a
/// reflection even at 1.4 MHz (6 PRB: 1/1.92 Msps = 156 m per sample, the paper's Fig. 3 spans 0-100 m for
/// 20 MHz), so larger delays would only add harmless samples.
pub const TAU_RANGE_M: f64 = 100.0;
/// Resolution of the threshold search, metres: well below the 3-10 m delay resolution of 20 MHz and finer.
pub const TAU_STEP_M: f64 = 0.5;
/// LOS lengths drawn for the free-space ratio L/(L + tau), metres: UAV-to-tower ranges of the paper's
/// urban scenario (a few hundred metres) and of the replay's scenes.
pub const LOS_MIN_M: f64 = 50.0;
pub const LOS_MAX_M: f64 = 500.0;
/// The LTE bandwidths (N_RB) the receiver supports (TS 36.104 Table 5.6-1).
pub const VALID_N_RB: [u16; 6] = [6, 15, 25, 50, 75, 100];
/// Bounds on `samples`: fewer than this leaves a threshold decided by a handful of points; more than the
/// upper bound takes hours at 100 PRB (measured ~2-13 ms per bias on this machine).
pub const MIN_SAMPLES: usize = 100;
pub const MAX_SAMPLES: usize = 2_000_000;

/// How the interval is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// The fewest misclassified samples (the paper's "binary classification"). With harmful reflections
    /// rare (wide bandwidths) it keeps only delays where most draws are harmful, a narrow and
    /// seed-sensitive interval.
    MinErrors,
    /// The best F1 score of the harmful class ("tau inside" predicts |bias| > b_max): balances missing
    /// harmful reflections against flagging harmless ones without being swamped by the many easy
    /// harmless samples at long delays.
    #[default]
    F1,
}

/// What to calibrate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrateConfig {
    /// Cell bandwidth in resource blocks (6, 15, 25, 50, 75 or 100).
    pub n_rb: u16,
    pub material: Material,
    /// Largest tolerated |bias|, metres (paper Table I: 4 m).
    pub b_max_m: f64,
    /// Number of random reflections.
    pub samples: usize,
    pub seed: u64,
    #[serde(default)]
    pub criterion: Criterion,
}

impl Default for CalibrateConfig {
    /// The paper's Table I setting: 3 MHz (15 PRB), brick, b_max 4 m.
    fn default() -> Self {
        CalibrateConfig {
            n_rb: 15,
            material: Material::Brick,
            b_max_m: 4.0,
            samples: 2000,
            seed: 1,
            criterion: Criterion::F1,
        }
    }
}

impl CalibrateConfig {
    /// Rejects bandwidths the receiver does not know, non-positive b_max and unusable sample counts.
    pub fn validate(&self) -> Result<()> {
        if !VALID_N_RB.contains(&self.n_rb) {
            return Err(Error::Invalid(format!(
                "n_rb {} is not an LTE bandwidth (one of 6, 15, 25, 50, 75, 100)",
                self.n_rb
            )));
        }
        if !(self.b_max_m.is_finite() && self.b_max_m > 0.0) {
            return Err(Error::Invalid(format!(
                "b_max {} m must be a positive number of metres",
                self.b_max_m
            )));
        }
        if !(MIN_SAMPLES..=MAX_SAMPLES).contains(&self.samples) {
            return Err(Error::Invalid(format!(
                "samples {} must be between {MIN_SAMPLES} and {MAX_SAMPLES}",
                self.samples
            )));
        }
        Ok(())
    }
}

/// One classified reflection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CalPoint {
    pub tau_m: f64,
    /// Amplitude relative to the LOS.
    pub amplitude: f64,
    pub phase_rad: f64,
    pub bias_m: f64,
    pub harmful: bool,
}

/// The thresholds and how well they classify.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    pub n_rb: u16,
    pub material: Material,
    pub b_max_m: f64,
    pub tau_min_m: f64,
    pub tau_max_m: f64,
    /// The paper's precision: the share of samples with |bias| <= b_max among those outside the interval.
    pub precision: f64,
    /// The paper's recall: the share of samples outside the interval among those with |bias| <= b_max.
    pub recall: f64,
    /// Precision and recall of the harmful class (inside the interval vs |bias| > b_max).
    pub harmful_precision: f64,
    pub harmful_recall: f64,
    /// Share of samples classified right.
    pub accuracy: f64,
    pub samples: usize,
    /// Samples with |bias| > b_max.
    pub harmful: usize,
    /// Largest harmful tau seen, metres (where the last harmful reflection was).
    pub max_harmful_tau_m: f64,
    pub seed: u64,
    pub criterion: Criterion,
    pub elapsed_s: f64,
    /// Every sample, for the plot.
    #[serde(skip)]
    pub points: Vec<CalPoint>,
}

/// The random reflections of `cfg` (no bias yet): deterministic for the seed.
fn draw(cfg: &CalibrateConfig) -> Vec<(f64, f64, f64)> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
    let eps = cfg.material.relative_permittivity();
    let n = cfg.samples;
    (0..n)
        .map(|i| {
            let tau = TAU_RANGE_M * (i as f64 + rng.gen::<f64>()) / n as f64;
            let cos_i: f64 = rng.gen();
            let los = LOS_MIN_M + (LOS_MAX_M - LOS_MIN_M) * rng.gen::<f64>();
            let gamma = fresnel_coefficient(eps, cos_i, Polarisation::Average).norm();
            let phase = std::f64::consts::TAU * rng.gen::<f64>();
            (tau, gamma * los / (los + tau), phase)
        })
        .collect()
}

/// The interval `[tau_min, tau_max]` (metres, on the grid of [`TAU_STEP_M`]) that best predicts the harmful
/// samples by `criterion` (ties go to the narrower, then the lower interval); `None` when no sample is
/// harmful.
pub fn best_interval(points: &[CalPoint], criterion: Criterion) -> Option<(f64, f64)> {
    let nb = (TAU_RANGE_M / TAU_STEP_M).round() as usize;
    // Per bin counts of harmful / harmless samples; bin k covers [k step, (k+1) step).
    let mut h1 = vec![0usize; nb];
    let mut h0 = vec![0usize; nb];
    for p in points {
        let k = ((p.tau_m / TAU_STEP_M) as usize).min(nb - 1);
        if p.harmful {
            h1[k] += 1;
        } else {
            h0[k] += 1;
        }
    }
    let total1: usize = h1.iter().sum();
    if total1 == 0 {
        return None;
    }
    let (mut c1, mut c0) = (vec![0usize; nb + 1], vec![0usize; nb + 1]);
    for k in 0..nb {
        c1[k + 1] = c1[k] + h1[k];
        c0[k + 1] = c0[k] + h0[k];
    }
    let mut best = BestWindow::default();
    for lo in 0..nb {
        for hi in lo + 1..=nb {
            best.consider(criterion, lo, hi, c1[hi] - c1[lo], c0[hi] - c0[lo], total1);
        }
    }
    best.window_m()
}

/// The best grid window `[lo, hi)` seen so far. Scores are compared as (cost, width): lower is better; F1 =
/// 2 TP / (2 TP + FP + FN) is maximised as the cost -F1; ties go to the narrower, then the first seen.
#[derive(Debug, Default)]
pub(crate) struct BestWindow(Option<(f64, usize, usize, usize)>);

impl BestWindow {
    /// Scores `[lo, hi)` flagging `tp` of the `total1` harmful samples and `fp` harmless ones.
    pub(crate) fn consider(
        &mut self,
        criterion: Criterion,
        lo: usize,
        hi: usize,
        tp: usize,
        fp: usize,
        total1: usize,
    ) {
        let fn_ = total1 - tp;
        let cost = match criterion {
            Criterion::MinErrors => (fp + fn_) as f64,
            Criterion::F1 => -(2.0 * tp as f64) / (2 * tp + fp + fn_) as f64,
        };
        let better = match self.0 {
            None => true,
            Some((c, w, _, _)) => cost < c || (cost == c && hi - lo < w),
        };
        if better {
            self.0 = Some((cost, hi - lo, lo, hi));
        }
    }

    /// The window in metres, None when nothing was considered.
    pub(crate) fn window_m(&self) -> Option<(f64, f64)> {
        self.0
            .map(|(_, _, lo, hi)| (lo as f64 * TAU_STEP_M, hi as f64 * TAU_STEP_M))
    }
}

/// The figures of the interval `[tau_min, tau_max)` on `points`: the paper's precision and recall (of the
/// harmless class), the harmful class's precision and recall, and the accuracy.
pub fn scores(points: &[CalPoint], tau_min_m: f64, tau_max_m: f64) -> [f64; 5] {
    let inside = |p: &CalPoint| p.tau_m >= tau_min_m && p.tau_m < tau_max_m;
    let count = |f: &dyn Fn(&CalPoint) -> bool| points.iter().filter(|p| f(p)).count();
    let n = points.len();
    let harmful = count(&|p| p.harmful);
    let out_harmless = count(&|p| !inside(p) && !p.harmful);
    let outside = count(&|p| !inside(p));
    let in_harmful = count(&|p| inside(p) && p.harmful);
    [
        ratio(out_harmless, outside),
        ratio(out_harmless, n - harmful),
        ratio(in_harmful, n - outside),
        ratio(in_harmful, harmful),
        ratio(out_harmless + in_harmful, n),
    ]
}

fn ratio(num: usize, den: usize) -> f64 {
    if den == 0 {
        0.0
    } else {
        num as f64 / den as f64
    }
}

/// Calibrates tau_min/tau_max for `cfg` (deterministic for a seed; the biases run on rayon's pool).
pub fn calibrate(cfg: &CalibrateConfig) -> Result<Calibration> {
    cfg.validate()?;
    let t0 = std::time::Instant::now();
    let draws = draw(cfg);
    let biases: Vec<f64> = draws
        .par_iter()
        .map(|&(tau, amp, phase)| {
            multipath_bias_m(
                &[Tap::from_excess(tau, amp, phase)],
                cfg.n_rb,
                Discriminator::FirstPath,
            )
        })
        .collect::<std::result::Result<_, _>>()?;
    let points: Vec<CalPoint> = draws
        .iter()
        .zip(&biases)
        .map(|(&(tau_m, amplitude, phase_rad), &bias_m)| CalPoint {
            tau_m,
            amplitude,
            phase_rad,
            bias_m,
            // A NaN bias (an estimator failure) is counted as harmful: the receiver cannot be trusted there.
            harmful: bias_m.is_nan() || bias_m.abs() > cfg.b_max_m,
        })
        .collect();
    let (tau_min_m, tau_max_m) = best_interval(&points, cfg.criterion).unwrap_or((0.0, 0.0));
    let [precision, recall, harmful_precision, harmful_recall, accuracy] =
        scores(&points, tau_min_m, tau_max_m);
    let harmful = points.iter().filter(|p| p.harmful).count();
    let max_harmful_tau_m = points
        .iter()
        .filter(|p| p.harmful)
        .map(|p| p.tau_m)
        .fold(0.0, f64::max);
    Ok(Calibration {
        n_rb: cfg.n_rb,
        material: cfg.material,
        b_max_m: cfg.b_max_m,
        tau_min_m,
        tau_max_m,
        precision,
        recall,
        harmful_precision,
        harmful_recall,
        accuracy,
        samples: points.len(),
        harmful,
        max_harmful_tau_m,
        seed: cfg.seed,
        criterion: cfg.criterion,
        elapsed_s: t0.elapsed().as_secs_f64(),
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(tau_m: f64, harmful: bool) -> CalPoint {
        CalPoint {
            tau_m,
            amplitude: 0.5,
            phase_rad: 0.0,
            bias_m: 0.0,
            harmful,
        }
    }

    #[test]
    fn interval_search_recovers_a_clean_band() {
        let pts: Vec<CalPoint> = (0..1000)
            .map(|i| {
                let tau = i as f64 * 0.1;
                pt(tau, (6.0..24.0).contains(&tau))
            })
            .collect();
        for c in [Criterion::MinErrors, Criterion::F1] {
            assert_eq!(best_interval(&pts, c), Some((6.0, 24.0)), "{c:?}");
            assert!(best_interval(&[pt(3.0, false)], c).is_none());
        }
    }

    #[test]
    fn bad_config_is_named() {
        let bad = |c: CalibrateConfig, word: &str| {
            let e = c.validate().expect_err("must be rejected").to_string();
            assert!(e.contains(word), "{e}");
        };
        let d = CalibrateConfig::default();
        bad(
            CalibrateConfig {
                n_rb: 20,
                ..d.clone()
            },
            "n_rb",
        );
        bad(
            CalibrateConfig {
                b_max_m: 0.0,
                ..d.clone()
            },
            "b_max",
        );
        bad(
            CalibrateConfig {
                b_max_m: f64::NAN,
                ..d.clone()
            },
            "b_max",
        );
        bad(CalibrateConfig { samples: 5, ..d }, "samples");
    }
}
