//! Validation of the navigator against the measurement-level simulator (`navigator::sim`): consistency
//! (NEES), +-3 sigma coverage, fault rejection, table exclusion, GNSS-outage coasting and RTS gain.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use navigator::model::{FilterConfig, State};
use navigator::navigate::{navigate, Inputs, NavRun};
use navigator::sim::{BiasStep, SimConfig, Trajectory};
use navigator::table::{RowTable, TableRow};
use navigator::track::TrackRow;
use numerics::chi2::chi2_quantile;

use crate::sim_flight::{fly, run, truth_at, Flight};

/// Epochs skipped at the start of consistency statistics: the filter starts from a GNSS fix with velocity
/// and drift priors of 20 m/s and 30 m/s 1-sigma; 5 s lets those converge.
const TRANSIENT_EPOCHS: usize = 50;

#[test]
fn nees_is_inside_the_95pct_chi_square_band() {
    // Bar-Shalom, Li, Kirubarajan (2001) section 5.4.2: with R independent runs, R times the run-averaged
    // NEES of each epoch is chi-square(8 R); a consistent filter keeps ~95% of the epochs inside the
    // two-sided 95% band, and the time average near 8.
    let runs = 10u64;
    let mut per_epoch: Vec<f64> = Vec::new();
    for seed in 0..runs {
        let f = fly(SimConfig::paper_default(seed));
        let r = run(&f, None, false);
        assert!(r.epochs.len() >= 550);
        per_epoch.resize(r.epochs.len() - TRANSIENT_EPOCHS, 0.0);
        for (k, e) in r.epochs.iter().skip(TRANSIENT_EPOCHS).enumerate() {
            let err = e.x - truth_at(&f, e.t_s);
            per_epoch[k] += err.dot(&(e.p.cholesky().unwrap().solve(&err))) / runs as f64;
        }
    }
    let rf = runs as f64;
    let lo = chi2_quantile(0.025, 8.0 * rf) / rf;
    let hi = chi2_quantile(0.975, 8.0 * rf) / rf;
    let inside =
        per_epoch.iter().filter(|v| **v > lo && **v < hi).count() as f64 / per_epoch.len() as f64;
    let mean = per_epoch.iter().sum::<f64>() / per_epoch.len() as f64;
    eprintln!(
        "{} epochs x {runs} runs: run-averaged NEES inside [{lo:.3}, {hi:.3}] on {:.1}% of epochs, time mean {mean:.3}",
        per_epoch.len(),
        100.0 * inside
    );
    assert!(per_epoch.len() >= 500);
    assert!(
        mean > lo && mean < hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
    // 95% expected; consecutive epochs are correlated, so the fraction of one set of runs scatters
    // around it by a few percent.
    assert!(inside >= 0.90, "{inside}");
}

/// Fractions of epochs (after the transient) whose error lies inside +-3 sigma: per axis x, y, z, and on
/// x and y together (the paper's Fig. 8 criterion).
fn inside_3sigma(f: &Flight, r: &NavRun) -> ([f64; 3], f64) {
    let mut axis = [0usize; 3];
    let mut xy = 0usize;
    let mut n = 0usize;
    for e in r.epochs.iter().skip(TRANSIENT_EPOCHS) {
        let tr = truth_at(f, e.t_s);
        let s = e.sigma_m();
        n += 1;
        let ok: Vec<bool> = (0..3)
            .map(|i| (e.x[i] - tr[i]).abs() <= 3.0 * s[i])
            .collect();
        for i in 0..3 {
            axis[i] += usize::from(ok[i]);
        }
        xy += usize::from(ok[0] && ok[1]);
    }
    let n = n as f64;
    (axis.map(|a| a as f64 / n), xy as f64 / n)
}

fn long_flight(seed: u64, duration_s: f64) -> SimConfig {
    let mut cfg = SimConfig::paper_default(seed);
    if let Trajectory::WhiteNoiseAccel { duration_s: d, .. } = &mut cfg.trajectory {
        *d = duration_s;
    }
    cfg
}

#[test]
fn errors_inside_3_sigma_on_99pct_of_epochs() {
    // Four flights of 300 s (3000 epochs each; errors are correlated over ~1 s, so short flights give a
    // noisy fraction): every axis, and x and y together, inside +-3 sigma on >= 99% of all epochs.
    let (mut axis_sum, mut xy_sum, mut n) = ([0.0; 3], 0.0, 0.0);
    for seed in [42, 43, 44, 45] {
        let f = fly(long_flight(seed, 300.0));
        let r = run(&f, None, false);
        let (axis, xy) = inside_3sigma(&f, &r);
        eprintln!(
            "seed {seed}: inside +-3 sigma x {:.4} y {:.4} z {:.4}, x and y {:.4}",
            axis[0], axis[1], axis[2], xy
        );
        for i in 0..3 {
            axis_sum[i] += axis[i];
        }
        xy_sum += xy;
        n += 1.0;
    }
    let axis = axis_sum.map(|a| a / n);
    let xy = xy_sum / n;
    eprintln!(
        "all: x {:.4} y {:.4} z {:.4}, x and y {:.4}",
        axis[0], axis[1], axis[2], xy
    );
    assert!(
        axis.iter().all(|a| *a >= 0.99) && xy >= 0.99,
        "{axis:?} {xy}"
    );
}

#[test]
fn a_300m_step_on_one_tower_is_rejected_and_logged() {
    let mut cfg = SimConfig::paper_default(7);
    let bad = cfg.towers[2].pci;
    let t_step = cfg.t0_s + 20.0;
    cfg.biases.push(BiasStep {
        pci: bad,
        from_s: t_step,
        bias_m: 300.0,
    });
    let f = fly(cfg);
    let r = run(&f, None, false);
    let after: Vec<_> = r.epochs.iter().filter(|e| e.t_s >= t_step).collect();
    // Every epoch after the step rejects that tower; the good ones are kept but for the gate's false-alarm
    // rate (0.1% per measurement at the 0.999 gate: allow 1%).
    let mut good_rejected = 0u32;
    for e in &after {
        assert!(e.rejected >= 1, "t {}", e.t_s - f.cfg.t0_s);
        good_rejected += e.rejected - 1;
        assert_eq!(e.used + e.rejected, 6);
    }
    assert!(
        (good_rejected as f64) <= 0.01 * 5.0 * after.len() as f64,
        "{good_rejected} good measurements rejected in {} epochs",
        after.len()
    );
    let logged = r
        .rejections
        .iter()
        .filter(|x| x.pci == Some(bad) && x.t_s >= t_step)
        .count();
    assert_eq!(logged, after.len());
    // The same flight without the fault (identical noise draws): the solution must be as good.
    let mut clean_cfg = f.cfg.clone();
    clean_cfg.biases.clear();
    let clean = fly(clean_cfg);
    let rc = run(&clean, None, false);
    let after_step = |r: &NavRun| {
        rmse_2d(
            &f,
            r.epochs
                .iter()
                .filter(|e| e.t_s >= t_step)
                .map(|e| (e.t_s, e.x)),
        )
    };
    let (faulty, fault_free) = (after_step(&r), after_step(&rc));
    eprintln!("2-D RMSE after the step: {faulty:.3} m with the fault, {fault_free:.3} m without");
    assert!(faulty < 1.5 * fault_free, "{faulty} vs {fault_free}");
}

#[test]
fn towers_flagged_by_the_table_are_never_used() {
    let mut cfg = SimConfig::paper_default(3);
    let flagged = cfg.towers[0].pci;
    // A bias the gate might not catch on its own (2 sigma of the differential noise): only the table stops it.
    cfg.biases.push(BiasStep {
        pci: flagged,
        from_s: 0.0,
        bias_m: 6.0,
    });
    let f = fly(cfg);
    // A table on a 5 m grid over the flight's box (+-40 m), flagging the tower everywhere.
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for e in &f.epochs {
        for i in 0..3 {
            lo[i] = lo[i].min(e.truth[i] - 40.0);
            hi[i] = hi[i].max(e.truth[i] + 40.0);
        }
    }
    let mut rows = Vec::new();
    let mut x = lo[0];
    while x <= hi[0] {
        let mut y = lo[1];
        while y <= hi[1] {
            let mut z = lo[2];
            while z <= hi[2] {
                rows.push(TableRow {
                    pos_m: [x, y, z],
                    flagged: vec![flagged],
                });
                z += 5.0;
            }
            y += 5.0;
        }
        x += 5.0;
    }
    let table = RowTable::new(rows, f.towers.iter().map(|t| t.pci).collect());
    let r = run(&f, Some(&table), false);
    let total_excluded: u32 = r.epochs.iter().map(|e| e.excluded).sum();
    // Every epoch but the initialising one drops it.
    assert_eq!(total_excluded as usize, r.epochs.len() - 1);
    assert_eq!(r.counters.off_table_epochs, 0);
    for e in r.epochs.iter().skip(1) {
        assert!(e.used <= 5, "the flagged tower was used at {}", e.t_s);
        assert_eq!(e.used + e.excluded + e.rejected, 6);
    }
    assert_eq!(r.counters.tower_excluded, total_excluded as usize);
}

#[test]
fn coasts_on_cellular_alone_through_a_gnss_outage() {
    let mut cfg = SimConfig::paper_default(11);
    let (a, b) = (cfg.t0_s + 20.0, cfg.t0_s + 50.0);
    cfg.gnss_outages.push((a, b));
    let f = fly(cfg);
    let r = run(&f, None, false);
    let mut worst: f64 = 0.0;
    for e in r.epochs.iter().filter(|e| e.t_s >= a && e.t_s < b) {
        assert!(!e.gnss_used);
        assert_eq!(e.used + e.rejected, 6);
        let tr = truth_at(&f, e.t_s);
        worst = worst.max(((e.x[0] - tr[0]).powi(2) + (e.x[1] - tr[1]).powi(2)).sqrt());
    }
    eprintln!("max 2-D error in a 30 s GNSS outage: {worst:.2} m");
    assert!(r.counters.cellular_only_epochs >= 299);
    // Six towers of sigma 3.2 m around the UAV: a few metres, far from the drift of dead reckoning.
    assert!(worst < 10.0, "{worst}");
    let (axis, _) = inside_3sigma(&f, &r);
    eprintln!("inside +-3 sigma with the outage: {axis:?}");
    assert!(axis.iter().all(|a| *a >= 0.99), "{axis:?}");
}

fn rmse_2d(f: &Flight, xs: impl Iterator<Item = (f64, State)>) -> f64 {
    let mut s = 0.0;
    let mut n = 0;
    for (t, x) in xs {
        let tr = truth_at(f, t);
        s += (x[0] - tr[0]).powi(2) + (x[1] - tr[1]).powi(2);
        n += 1;
    }
    (s / n as f64).sqrt()
}

#[test]
fn rts_smoother_reduces_the_error() {
    let mut cfg = SimConfig::paper_default(5);
    cfg.trajectory = Trajectory::Waypoints {
        points: vec![[0.0, 0.0, 50.0], [300.0, 0.0, 50.0], [300.0, 300.0, 60.0]],
        speed_mps: 10.0,
    };
    let f = fly(cfg);
    let r = run(&f, None, true);
    let smoothed = navigator::smoother::rts(&r).unwrap();
    let skip = TRANSIENT_EPOCHS;
    let filt = rmse_2d(&f, r.epochs.iter().skip(skip).map(|e| (e.t_s, e.x)));
    let smo = rmse_2d(
        &f,
        r.epochs
            .iter()
            .zip(&smoothed)
            .skip(skip)
            .map(|(e, s)| (e.t_s, s.0)),
    );
    eprintln!(
        "2-D RMSE filter {filt:.3} m, RTS {smo:.3} m, gain {:.1}%",
        100.0 * (1.0 - smo / filt)
    );
    assert!(smo < 0.8 * filt, "filter {filt} smoother {smo}");
}

#[test]
fn off_the_table_the_policy_decides() {
    let f = fly(SimConfig::paper_default(8));
    let far = RowTable::new(
        vec![TableRow {
            pos_m: [1e5, 1e5, 0.0],
            flagged: vec![],
        }],
        vec![],
    );
    let gnss: Vec<_> = f.epochs.iter().filter_map(|e| e.gnss).collect();
    let uav: Vec<TrackRow> = f.epochs.iter().flat_map(|e| e.uav.clone()).collect();
    let base: Vec<TrackRow> = f.epochs.iter().flat_map(|e| e.base.clone()).collect();
    let inputs = Inputs {
        gnss: &gnss,
        uav: &uav,
        base: &base,
        towers: &f.towers,
        base_m: f.cfg.base_m,
        base_clock_m: f.cfg.base_clock_m,
        table: Some(&far),
    };
    let use_all = FilterConfig::default().validate().unwrap();
    let r = navigate(&inputs, &use_all, false).unwrap();
    assert_eq!(r.counters.off_table_epochs, r.epochs.len() - 1);
    assert!(r.counters.tower_used > 5 * (r.epochs.len() - 1));
    let exclude = FilterConfig {
        off_table: navigator::model::OffTablePolicy::ExcludeAll,
        ..FilterConfig::default()
    }
    .validate()
    .unwrap();
    let r = navigate(&inputs, &exclude, false).unwrap();
    assert_eq!(r.counters.tower_used, 0);
    assert_eq!(r.counters.tower_excluded, 6 * (r.epochs.len() - 1));
}
