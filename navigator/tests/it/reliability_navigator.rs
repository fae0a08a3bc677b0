//! Issue 9, navigator faults at measurement level (`navigator::sim`): an untagged one-sample slip of the
//! UAV receiver (a clock step common to every tower), a +300 m step and an unflagged NLOS bias on one
//! tower, and the EKF under stress (collinear towers, tiny and huge R, NaN inputs, 10^6 epochs).
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use navigator::ekf::{Ekf, GnssFix, TowerMeas};
use navigator::model::{Cov, FilterConfig};
use navigator::navigate::NavRun;
use navigator::sim::{BiasStep, SimConfig};
use numerics::chi2::chi2_quantile;

/// One sample at 7.68 Msps in metres: what an untagged one-sample slip adds to every pseudorange.
const ONE_SAMPLE_7M68_M: f64 = 299_792_458.0 / 7.68e6;

use crate::sim_flight::{fly, truth_at, Flight};

fn run(f: &Flight) -> NavRun {
    crate::sim_flight::run(f, None, false)
}

/// Position NEES of each epoch after `skip_s`, and the fraction of epochs whose x and y errors are both
/// within 3 sigma.
fn consistency(f: &Flight, r: &NavRun, skip_s: f64) -> (Vec<f64>, f64) {
    let t0 = f.cfg.t0_s + skip_s;
    let mut nees = Vec::new();
    let (mut inside, mut n) = (0usize, 0usize);
    for e in r.epochs.iter().filter(|e| e.t_s >= t0) {
        let tr = truth_at(f, e.t_s);
        let d = (e.x.fixed_rows::<3>(0) - tr.fixed_rows::<3>(0)).into_owned();
        let p3 = e.p.fixed_view::<3, 3>(0, 0).into_owned();
        nees.push(d.dot(&p3.cholesky().unwrap().solve(&d)));
        let s = e.sigma_m();
        n += 1;
        inside += usize::from(d[0].abs() <= 3.0 * s[0] && d[1].abs() <= 3.0 * s[1]);
    }
    (nees, inside as f64 / n.max(1) as f64)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The mean of N NEES samples of 3 dof lies inside the two-sided 95% band of chi2(3N)/N (independent
/// samples assumed: a generous band for correlated filter errors, but one a biased filter leaves).
fn nees_band(n: usize) -> (f64, f64) {
    let k = 3.0 * n as f64;
    (
        chi2_quantile(0.025, k) / n as f64,
        chi2_quantile(0.975, k) / n as f64,
    )
}

#[test]
fn untagged_one_sample_slip_is_absorbed_as_a_common_clock_step() {
    let mut cfg = SimConfig::paper_default(91);
    let slip_t = cfg.t0_s + 30.0;
    // A slip of the UAV receiver's sample clock moves every tower's pseudorange by the same amount.
    cfg.biases = cfg
        .towers
        .iter()
        .map(|t| BiasStep {
            pci: t.pci,
            from_s: slip_t,
            bias_m: ONE_SAMPLE_7M68_M,
        })
        .collect();
    let f = fly(cfg);
    let r = run(&f);
    let after: Vec<_> = r.epochs.iter().filter(|e| e.t_s >= slip_t).collect();
    // Within one GNSS interval (1 s) every tower is in use again; no tower stays excluded.
    // Seen within the epoch of the slip: every tower in use at that very epoch, the step counted.
    let back = after
        .iter()
        .position(|e| e.used as usize == f.towers.len())
        .unwrap();
    let back_s = after[back].t_s - slip_t;
    println!(
        "slip of {ONE_SAMPLE_7M68_M:.2} m on every tower: all towers used {back_s:.2} s after it; \
         clock steps seen {}",
        r.counters.clock_steps
    );
    assert_eq!(back, 0, "towers back only after {back_s} s");
    assert_eq!(r.counters.clock_steps, 1);
    let late: Vec<_> = after.iter().filter(|e| e.t_s >= slip_t + 2.0).collect();
    let rejected: u32 = late.iter().map(|e| e.rejected).sum();
    assert!(
        rejected as f64 <= 0.01 * (late.len() * f.towers.len()) as f64,
        "{rejected} tower rejections after the slip settled"
    );
    // The step went into the clock, not the position: no 3-sigma position jump around the slip.
    for e in after.iter().take(20) {
        let tr = truth_at(&f, e.t_s);
        let s = e.sigma_m();
        for a in 0..3 {
            assert!(
                (e.x[a] - tr[a]).abs() <= 3.0 * s[a].max(0.5),
                "axis {a} at +{:.1} s: error {:.2} m, sigma {:.2} m",
                e.t_s - slip_t,
                e.x[a] - tr[a],
                s[a]
            );
        }
    }
}

#[test]
fn unflagged_nlos_tower_is_gated_and_nees_stays_in_band() {
    let mut cfg = SimConfig::paper_default(92);
    cfg.trajectory = navigator::sim::Trajectory::WhiteNoiseAccel {
        start_m: [0.0, 0.0, 50.0],
        velocity_mps: [5.0, 2.0, 0.0],
        q_m2ps3: [navigator::model::Q_ACCEL_M2PS3; 3],
        duration_s: 70.0,
    };
    // An NLOS tower the table does not know about: a +60 m excess path from 20 s to the end.
    let bad = cfg.towers[2].pci;
    cfg.biases = vec![BiasStep {
        pci: bad,
        from_s: cfg.t0_s + 20.0,
        bias_m: 60.0,
    }];
    let f = fly(cfg);
    let r = run(&f);
    let rej = r
        .rejections
        .iter()
        .filter(|x| x.pci == Some(bad) && x.t_s >= f.cfg.t0_s + 20.0)
        .count();
    let epochs_after = r
        .epochs
        .iter()
        .filter(|e| e.t_s >= f.cfg.t0_s + 20.0)
        .count();
    let others = r
        .rejections
        .iter()
        .filter(|x| x.pci.is_some_and(|p| p != bad))
        .count();
    println!("NLOS tower {bad}: rejected in {rej} of {epochs_after} epochs; other towers rejected {others} times");
    assert!(rej as f64 >= 0.99 * epochs_after as f64);
    let (nees, inside) = consistency(&f, &r, 5.0);
    let (lo, hi) = nees_band(nees.len());
    println!(
        "NEES mean {:.2} over {} epochs (band [{lo:.2}, {hi:.2}]), inside 3 sigma {:.3}",
        mean(&nees),
        nees.len(),
        inside
    );
    assert!((lo..=hi).contains(&mean(&nees)));
    assert!(inside >= 0.99);
}

// ---- EKF stress ----

fn assert_spd(p: &Cov, what: &str) {
    for i in 0..8 {
        for j in 0..8 {
            assert_eq!(
                p[(i, j)],
                p[(j, i)],
                "{what}: P not symmetric at ({i}, {j})"
            );
            assert!(p[(i, j)].is_finite(), "{what}: P({i}, {j}) = {}", p[(i, j)]);
        }
    }
    assert!(
        p.cholesky().is_some(),
        "{what}: P not positive definite: {p}"
    );
}

fn range(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Epochs of a UAV at `pos` (still) seeing `towers` with a clean differential pseudorange each, and a
/// GNSS fix every tenth epoch.
fn still_epochs(
    towers: &[[f64; 3]],
    pos: [f64; 3],
    n: usize,
) -> Vec<(f64, Option<GnssFix>, Vec<TowerMeas>)> {
    let base = [0.0, -50.0, 10.0];
    (0..n)
        .map(|k| {
            let t = 1000.0 + 0.1 * k as f64;
            let fix = (k % 10 == 0).then_some(GnssFix {
                t_s: t,
                pos_m: pos,
                sigma_h_m: 3.0,
                sigma_v_m: 5.0,
            });
            let meas = towers
                .iter()
                .enumerate()
                .map(|(i, &tw)| TowerMeas {
                    pci: i as u16,
                    tower_m: tw,
                    base_range_m: range(base, tw),
                    base_clock_m: 0.0,
                    drho_m: range(pos, tw) - range(base, tw),
                    receiver_var_m2: f64::NAN,
                })
                .collect();
            (t, fix, meas)
        })
        .collect()
}

fn run_ekf(
    cfg: FilterConfig,
    epochs: &[(f64, Option<GnssFix>, Vec<TowerMeas>)],
    what: &str,
) -> Ekf {
    let mut ekf = Ekf::new(cfg.validate().unwrap());
    for (t, fix, towers) in epochs {
        ekf.predict_to(*t).unwrap();
        ekf.update(fix.as_ref(), towers);
        if ekf.is_initialised() {
            assert_spd(ekf.covariance(), what);
        }
    }
    ekf
}

#[test]
fn ekf_stays_spd_with_collinear_towers() {
    // Every tower on the x axis through the UAV: the geometry leaves y, z and the clock poorly observed.
    let towers = [
        [500.0, 0.0, 50.0],
        [900.0, 0.0, 50.0],
        [-700.0, 0.0, 50.0],
        [-300.0, 0.0, 50.0],
    ];
    let ekf = run_ekf(
        FilterConfig::default(),
        &still_epochs(&towers, [10.0, 0.0, 50.0], 3000),
        "collinear",
    );
    assert!(range(ekf.position(), [10.0, 0.0, 50.0]) < 10.0);
}

#[test]
fn ekf_stays_spd_with_tiny_and_huge_measurement_noise() {
    let towers = [
        [500.0, 0.0, 50.0],
        [0.0, 900.0, 40.0],
        [-700.0, -300.0, 30.0],
    ];
    let e = still_epochs(&towers, [10.0, 20.0, 50.0], 2000);
    for (sigma2, what) in [(1e-12, "tiny R"), (1e12, "huge R")] {
        let cfg = FilterConfig {
            sigma_cell2_m2: sigma2,
            ..FilterConfig::default()
        };
        let ekf = run_ekf(cfg, &e, what);
        assert!(range(ekf.position(), [10.0, 20.0, 50.0]) < 10.0, "{what}");
    }
}

#[test]
fn ekf_ignores_nan_inputs_without_panicking() {
    let towers = [
        [500.0, 0.0, 50.0],
        [0.0, 900.0, 40.0],
        [-700.0, -300.0, 30.0],
    ];
    let mut e = still_epochs(&towers, [10.0, 20.0, 50.0], 1000);
    for (k, ep) in e.iter_mut().enumerate().skip(50) {
        match k % 4 {
            0 => ep.2[0].drho_m = f64::NAN,
            1 => ep.2[1].tower_m[0] = f64::NAN,
            2 => {
                if let Some(fix) = ep.1.as_mut() {
                    fix.pos_m[1] = f64::NAN;
                }
            }
            _ => ep.2[2].drho_m = f64::INFINITY,
        }
    }
    let ekf = run_ekf(FilterConfig::default(), &e, "NaN inputs");
    assert!(ekf.state().iter().all(|v| v.is_finite()));
    assert!(range(ekf.position(), [10.0, 20.0, 50.0]) < 10.0);
}

#[test]
fn ekf_runs_a_million_epochs_and_stays_spd() {
    let towers = [
        [800.0, 0.0, 30.0],
        [-700.0, 300.0, 25.0],
        [0.0, 900.0, 40.0],
        [100.0, -850.0, 35.0],
        [600.0, 650.0, 20.0],
        [-500.0, -600.0, 45.0],
    ];
    let pos = [10.0, 20.0, 50.0];
    let template = still_epochs(&towers, pos, 10);
    let mut ekf = Ekf::new(FilterConfig::default().validate().unwrap());
    for k in 0..1_000_000usize {
        let (_, fix, meas) = &template[k % 10];
        ekf.predict_to(1000.0 + 0.1 * k as f64).unwrap();
        let fix = fix.map(|f| GnssFix {
            t_s: 1000.0 + 0.1 * k as f64,
            ..f
        });
        ekf.update(fix.as_ref(), meas);
        if k % 100_000 == 0 {
            assert_spd(ekf.covariance(), "long run");
        }
    }
    assert_spd(ekf.covariance(), "after 10^6 epochs");
    assert!(range(ekf.position(), pos) < 5.0);
}
